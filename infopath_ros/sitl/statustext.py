# Copyright 2026 The infopath_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
STATUSTEXT as PX4's stream sends it (docs/sitl_ground_station.md).

PX4 ``src/modules/mavlink/streams/STATUSTEXT.hpp`` (``mavlink_log_s.text`` is
``char[127]``): a text is cut at 126 bytes and sent in chunks of 50 bytes that share one
``id`` of their link's counter (:attr:`~.links.Link.statustext_id`).
"""

from ..mavlink.link import mavlink as M

_CHUNK = 50        # STATUSTEXT.text is char[50]
_MAX_BYTES = 126   # PX4 mavlink_log_s.text is char[127], NUL included
_KEEP = 100        # texts kept in the log


class StatusTexts:
    """
    A vehicle's STATUSTEXT sender and the log of its last 100 texts.

    Parameters
    ----------
    send : callable
        ``send(link, msg)``: the vehicle's send.

    """

    def __init__(self, send):
        self._send = send
        #: ``(t [s], severity, text)`` of the last 100 texts.
        self.log = []

    def send(self, links, t, severity, text):
        """
        Send a text on every link as PX4's STATUSTEXT stream does; keep it in :attr:`log`.

        Every message of a link takes the next ``id`` of that link's counter (1..65535,
        never 0, which marks an unchunked text) and all its chunks share it, with
        ``chunk_seq`` 0, 1, ... The last chunk is NUL-padded: a text of exactly 50 or 100
        bytes is followed by an empty chunk, so that a ground station knows it is complete.
        An empty text sends nothing.

        Parameters
        ----------
        links : sequence of Link
            Where to send.
        t : float
            Simulated time [s], for the log.
        severity : int
            MAV_SEVERITY (0 emergency .. 7 debug).
        text : str
            The message; PX4 texts that also exist as events end in a tab, as PX4 sends them.

        """
        if not isinstance(text, str):
            raise TypeError(f'statustext text must be a str, not {type(text).__name__}')
        if isinstance(severity, bool) or not isinstance(severity, int) \
                or not 0 <= severity <= 7:
            raise ValueError(f'statustext severity must be an int MAV_SEVERITY 0..7, '
                             f'not {severity!r}')
        raw = text.encode('utf-8', 'replace')[:_MAX_BYTES]
        self.log.append((t, severity, raw.decode('utf-8', 'ignore')))
        del self.log[:-_KEEP]
        if not raw:
            return
        chunks = [raw[i:i + _CHUNK] for i in range(0, len(raw), _CHUNK)]
        if len(raw) % _CHUNK == 0:
            chunks.append(b'')
        for link in links:
            msg_id = link.statustext_id
            link.statustext_id = msg_id % 0xFFFF + 1
            for seq, chunk in enumerate(chunks):
                self._send(link, M.MAVLink_statustext_message(severity, chunk, msg_id, seq))
