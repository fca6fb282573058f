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
The MAVLink FTP server of a simulated PX4 vehicle, as PX4 main's ``mavlink_ftp.cpp``.

MAVLink FTP (https://mavlink.io/en/services/ftp.html; PX4 ``src/modules/mavlink/
mavlink_ftp.h``): each link has its :class:`FtpSessions` (PX4 keeps one ``MavlinkFTP``
per MAVLink instance, three server-numbered sessions); :class:`FtpService` answers the
FILE_TRANSFER_PROTOCOL requests of every link. The only file is the virtual
``@PARAM/param.pck`` (:meth:`.param_server.ParamServer.pck`).
"""

import errno
import math
import struct

from .param_server import FTP_MAX_DATA, parse_param_pck_query
from ..mavlink.link import mavlink as M

FTP_PAYLOAD_LEN = 251
FTP_HEADER_LEN = 12
FTP_OP = {'None': 0, 'TerminateSession': 1, 'ResetSessions': 2, 'ListDirectory': 3,
          'OpenFileRO': 4, 'ReadFile': 5, 'CreateFile': 6, 'WriteFile': 7, 'RemoveFile': 8,
          'CreateDirectory': 9, 'RemoveDirectory': 10, 'OpenFileWO': 11, 'TruncateFile': 12,
          'Rename': 13, 'CalcFileCRC32': 14, 'BurstReadFile': 15, 'ListDirectoryWithTime': 16,
          'Ack': 128, 'Nak': 129}
FTP_ERR = {'None': 0, 'Fail': 1, 'FailErrno': 2, 'InvalidDataSize': 3, 'InvalidSession': 4,
           'NoSessionsAvailable': 5, 'EOF': 6, 'UnknownCommand': 7, 'FileExists': 8,
           'FileProtected': 9, 'FileNotFound': 10}
_FTP_HDR = struct.Struct('<HBBBBBBI')  # seq, session, opcode, size, req_opcode, burst, pad, offset
FTP_MAX_SESSIONS = 3       # PX4 mavlink_ftp.h kMaxSessions, per MAVLink instance
_FTP_IDLE_CLOSE_S = 30.0   # PX4 closes every session after 30 s without a request


class _FtpSession:
    """One open FTP session: PX4's ``SessionInfo`` with a read-only ``param.pck`` file."""

    def __init__(self, sid, owner, data):
        self.id = sid
        self.owner = owner  # (sysid, compid) of the client that opened it
        self.data = data


class FtpSessions:
    """The FTP state of one link: its open sessions, its last small reply (for a retry)."""

    def __init__(self):
        self.sessions = []
        self.next_id = 0          # PX4 _next_session_id: the server picks session ids
        self.last_reply = None    # (reply seq, client, payload) of the last small reply
        self.last_request_t = -math.inf

    def find(self, sid, client):
        """Return the session ``sid`` of ``client``, or None."""
        for ses in self.sessions:
            if ses.id == sid and ses.owner == client:
                return ses
        return None

    def allocate_id(self):
        """Return the next session id no open session has."""
        used = {ses.id for ses in self.sessions}
        while self.next_id in used:
            self.next_id = (self.next_id + 1) & 0xFF
        sid = self.next_id
        self.next_id = (self.next_id + 1) & 0xFF
        return sid

    def close(self, ses=None):
        """Close one session (or all); as in PX4 this drops the cached reply."""
        self.sessions = [] if ses is None else [x for x in self.sessions if x is not ses]
        self.last_reply = None


def _ftp_payload(seq, session, opcode, req_opcode, offset, data=b'', burst_complete=0):
    """Pack an FTP payload (header + data, NUL-padded to 251 bytes) as a list of ints."""
    if len(data) > FTP_MAX_DATA:
        raise ValueError(f'FTP data of {len(data)} bytes exceeds {FTP_MAX_DATA}')
    raw = _FTP_HDR.pack(seq & 0xFFFF, session, opcode, len(data), req_opcode, burst_complete,
                        0, offset) + bytes(data)
    return list(raw.ljust(FTP_PAYLOAD_LEN, b'\0'))


def _has_parent_ref(path):
    """PX4 ``_validatePath``: a ``..`` path component is refused (FileProtected)."""
    return '..' in path.split('/')


class FtpService:
    """
    Serve MAVLink FTP on a vehicle's links (each link's state is its ``ftp`` :class:`FtpSessions`).

    Parameters
    ----------
    vehicle : SimVehicle
        Its clock, links, target check, counters and ``param_pck``.

    """

    def __init__(self, vehicle):
        self.vehicle = vehicle

    def _reply(self, link, dest, seq, session, opcode, req_opcode, offset, data=b'',
               burst_complete=0):
        payload = _ftp_payload(seq, session, opcode, req_opcode, offset, data, burst_complete)
        srv = link.ftp
        if len(data) <= 4 and not (opcode == FTP_OP['Nak']
                                   and data[:1] == bytes([FTP_ERR['NoSessionsAvailable']])):
            # PX4 keeps its last small reply and resends it when the request is repeated.
            srv.last_reply = (seq & 0xFFFF, dest, payload)
        self.vehicle.send(link, M.MAVLink_file_transfer_protocol_message(0, dest[0], dest[1],
                                                                         payload))

    def on_file_transfer_protocol(self, link, msg):
        """
        Serve MAVLink FTP as PX4 main's ``MavlinkFTP`` (``src/modules/mavlink/mavlink_ftp.cpp``).

        The only file is the virtual ``@PARAM/param.pck`` (read-only here; PX4 also accepts
        an upload): Open/Read/Burst/Terminate/Reset work as in PX4, with up to three
        sessions per link whose ids the server allocates and which belong to the client
        that opened them. Every other request gets PX4's NAK at once: FileNotFound for
        other paths, FileProtected for writes (PX4 allows them only below its storage
        directory, which the simulator does not have), UnknownCommand for unknown opcodes.
        """
        v = self.vehicle
        if not v.for_me(msg.target_system, msg.target_component):
            return
        raw = bytes(msg.payload)
        seq, sid, opcode, size, _, _, _, offset = _FTP_HDR.unpack_from(raw)
        client = (msg.get_srcSystem(), msg.get_srcComponent())
        srv = link.ftp
        v.stats['ftp_requests'] += 1
        if v.t - srv.last_request_t > _FTP_IDLE_CLOSE_S and srv.sessions:
            srv.close()
        srv.last_request_t = v.t

        def reply(err, data=b'', reply_sid=sid, err_no=None):
            if err == 'None':
                self._reply(link, client, seq + 1, reply_sid, FTP_OP['Ack'], opcode, offset,
                            data)
                return
            v.stats['ftp_naks'] += 1
            body = bytes([FTP_ERR[err]]) if err_no is None else bytes([FTP_ERR[err], err_no])
            self._reply(link, client, seq + 1, sid, FTP_OP['Nak'], opcode, offset, body)

        if size > FTP_MAX_DATA:
            return reply('InvalidDataSize')
        last = srv.last_reply
        if last is not None and last[0] == (seq + 1) & 0xFFFF and last[1] == client:
            v.send(link, M.MAVLink_file_transfer_protocol_message(0, client[0], client[1],
                                                                  last[2]))
            return None
        srv.last_reply = None
        data = raw[FTP_HEADER_LEN:FTP_HEADER_LEN + size]
        path = data.split(b'\0', 1)[0].decode('ascii', 'replace')
        ses = srv.find(sid, client)
        if opcode == FTP_OP['None']:
            return reply('None', data)
        if opcode == FTP_OP['ResetSessions']:
            srv.close()  # every session of every client, as the protocol specifies
            return reply('None')
        if opcode == FTP_OP['TerminateSession']:
            if ses is None:
                return reply('InvalidSession')
            srv.close(ses)
            return reply('None')
        if opcode in (FTP_OP['OpenFileRO'], FTP_OP['CreateFile'], FTP_OP['OpenFileWO']):
            if len(srv.sessions) >= FTP_MAX_SESSIONS:
                return reply('NoSessionsAvailable')
            if opcode != FTP_OP['OpenFileRO'] or _has_parent_ref(path):
                return reply('FileProtected')
            if parse_param_pck_query(path) is None:
                return reply('FileNotFound')
            try:
                pck = v.param_pck(path)
            except ValueError:
                return reply('FailErrno', err_no=errno.EINVAL)
            ses = _FtpSession(srv.allocate_id(), client, pck)
            srv.sessions.append(ses)
            return reply('None', struct.pack('<I', len(pck)), reply_sid=ses.id)
        if opcode == FTP_OP['ReadFile']:
            if ses is None:
                return reply('InvalidSession')
            chunk = ses.data[offset:offset + size]  # PX4 reads the size asked for
            return reply('None', chunk) if chunk else reply('EOF')
        if opcode == FTP_OP['BurstReadFile']:
            if ses is None:
                return reply('InvalidSession')
            self._burst(link, ses, seq + 1, offset, size or FTP_MAX_DATA)
            return None
        if opcode == FTP_OP['WriteFile']:
            return reply('InvalidSession' if ses is None else 'FileProtected')
        if opcode in (FTP_OP['RemoveFile'], FTP_OP['CreateDirectory'],
                      FTP_OP['RemoveDirectory'], FTP_OP['TruncateFile'], FTP_OP['Rename']):
            return reply('FileProtected')
        if opcode in (FTP_OP['ListDirectory'], FTP_OP['ListDirectoryWithTime'],
                      FTP_OP['CalcFileCRC32']):
            return reply('FileProtected' if _has_parent_ref(path) else 'FileNotFound')
        return reply('UnknownCommand')

    def _burst(self, link, ses, seq, offset, block):
        """Stream a burst as PX4's ``MavlinkFTP::send``: ACK data packets, then NAK EOF."""
        while True:
            chunk = ses.data[offset:offset + block]
            if not chunk:
                self.vehicle.stats['ftp_naks'] += 1
                self._reply(link, ses.owner, seq, ses.id, FTP_OP['Nak'],
                            FTP_OP['BurstReadFile'], offset, bytes([FTP_ERR['EOF']]),
                            burst_complete=1)
                return
            self._reply(link, ses.owner, seq, ses.id, FTP_OP['Ack'],
                        FTP_OP['BurstReadFile'], offset, chunk)
            seq += 1
            offset += len(chunk)
