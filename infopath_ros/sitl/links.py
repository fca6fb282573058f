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
The MAVLink links of a simulated PX4 vehicle: PX4 SITL's ports and partner latching (§1).

The API link binds ``bind_host:14580+i`` and sends to ``127.0.0.1:14540+i`` (``14549``
for ``i > 9``) until a partner latches (the first sender on loopback at once, another
host after 3 s), then to the partner. The GCS link binds ``18570+i`` and sends to
``14550``. Packets are accepted only once a partner is latched. A :class:`Link` also
holds what PX4 keeps per MAVLink instance: the stream table, the STATUSTEXT id counter
and the FTP sessions.
"""

from dataclasses import dataclass
import socket

from .ftp import FtpSessions
from ..core.errors import ConfigError

_PARTNER_REMOTE_DELAY_S = 3.0


@dataclass(frozen=True)
class PX4Ports:
    """
    The UDP ports of one PX4 SITL instance (PX4_MAVLINK.md §1).

    Parameters
    ----------
    api_local, api_remote : int
        Offboard/API link: PX4 binds ``14580+i`` and sends to ``14540+i`` (14549 for i > 9).
    gcs_local, gcs_remote : int
        GCS link: binds ``18570+i``, sends to 14550.

    """

    api_local: int
    api_remote: int
    gcs_local: int
    gcs_remote: int


def px4_ports(instance):
    """
    Return PX4 SITL's ports for ``px4 -i instance`` (``px4-rc.mavlink``).

    Parameters
    ----------
    instance : int
        0-based instance number.

    Returns
    -------
    PX4Ports

    """
    i = int(instance)
    if i < 0 or i > 254:
        raise ConfigError('instance', instance, 'must be an integer in 0..254 (sysid i+1)')
    return PX4Ports(api_local=14580 + i, api_remote=14540 + i if i <= 9 else 14549,
                    gcs_local=18570 + i, gcs_remote=14550)


class Link:
    """
    One MAVLink instance of the vehicle: socket, codec, partner and stream table.

    Parameters
    ----------
    name : str
        ``'api'`` or ``'gcs'``.
    sock : socket.socket
        The bound, non-blocking UDP socket.
    codec : infopath_ros.mavlink.link.Codec
        Packs and parses this link's frames.
    default_remote : (str, int)
        Where to send until a partner latches.
    default_rates : Mapping[int, float]
        ``msg_id -> rate [Hz]`` of the streams at boot (and for interval 0).

    """

    def __init__(self, name, sock, codec, default_remote, default_rates):
        self.name = name
        self.sock = sock
        self.codec = codec
        self.default_remote = default_remote
        self.partner = None
        self.candidates = {}
        self.defaults = dict(default_rates)
        #: msg_id -> [interval_s (None: off), next_due_s]
        self.streams = {msg_id: [1.0 / rate, 0.0] for msg_id, rate in self.defaults.items()}
        #: PX4's STATUSTEXT stream: one message id counter per link, 1..65535 (0 = unchunked).
        self.statustext_id = 1
        self.ftp = FtpSessions()

    @classmethod
    def bind(cls, name, host, port, default_remote, codec, default_rates):
        """Bind ``host:port`` (0: a free port) and return the link; OSError if taken."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((host, int(port)))
        except OSError:
            sock.close()
            raise
        sock.setblocking(False)
        return cls(name, sock, codec, default_remote, default_rates)

    @property
    def address(self):
        """Return the bound ``(host, port)``."""
        return self.sock.getsockname()

    def destination(self):
        """Return where to send: the partner, else the default remote."""
        return self.partner if self.partner is not None else self.default_remote

    def latch(self, addr, t):
        """
        Return whether a datagram from ``addr`` at time ``t`` [s] is accepted.

        Without a partner, a loopback sender latches at once, another host once it has
        been sending for 3 s; until then its datagrams are refused.
        """
        if self.partner is None:
            if addr[0].startswith('127.'):
                self.partner = addr
            else:
                first = self.candidates.setdefault(addr, t)
                if t - first >= _PARTNER_REMOTE_DELAY_S:
                    self.partner = addr
        return self.partner is not None
