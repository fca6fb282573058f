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
A simulated PX4 SITL quadrotor that behaves on MAVLink as PX4 does (PX4_MAVLINK.md).

One :class:`SimVehicle` is one ``px4 -i <instance>``:

* **Ports** (§1, :func:`px4_ports`): the API link binds ``bind_host:14580+i`` and sends to
  ``127.0.0.1:14540+i`` (``14549`` for ``i > 9``) until a partner latches (the first
  sender on loopback at once, another host after 3 s), then to the partner. The GCS link
  binds ``18570+i`` and sends to ``14550``. Packets are accepted only once a partner is
  latched. ``bind_host`` defaults to 127.0.0.1 (PX4 binds every interface); every port
  can be overridden, and port 0 picks a free one (see :attr:`SimVehicle.ports`).
* **Ids**: sysid ``i + 1``, compid 1, MAVLink 2; HEARTBEAT at 1 Hz with
  ``MAV_TYPE_QUADROTOR``, ``MAV_AUTOPILOT_PX4``, PX4's base_mode flags and custom_mode.
* **Streams** (§3): the onboard-link set at PX4's default rates (:data:`ONBOARD_RATES_HZ`)
  and the GCS set with SITL's 50 Hz overrides (:data:`GCS_RATES_HZ`); each link keeps its
  own rates for ``SET_MESSAGE_INTERVAL``. A stream runs only while its source exists
  (no GPS_RAW_INT without GPS; targets only while armed).
* **Commands** (§4): COMMAND_LONG and COMMAND_INT to our sysid (or 0) and compid 1 (or
  0), each ACKed to the requester (every retry too): ARM_DISARM (pre-arm checks, 21196
  forces), DO_SET_MODE (and SET_MODE), NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH,
  DO_FLIGHTTERMINATION, SET/GET_MESSAGE_INTERVAL, REQUEST_MESSAGE,
  REQUEST_AUTOPILOT_CAPABILITIES; anything else is UNSUPPORTED. Commands for another
  system or component are ignored (counted).
* **Parameters** (§4): list/read/set with PX4's bytewise INT32 encoding and
  ``_HASH_CHECK``; controller parameters (``MPC_*``, ``MC_*``) take effect at once.
  MAVLink FTP serves ``@PARAM/param.pck`` (``?withdefaults=1``, ``start``, ``count``) as
  PX4 main's ``mavlink_ftp.cpp`` does (three server-numbered sessions per link); every
  other FTP request gets PX4's NAK at once (see :meth:`SimVehicle._on_file_transfer_protocol`).
* **Texts** (docs/sitl_ground_station.md): STATUSTEXT is chunked as PX4's stream does
  (:meth:`SimVehicle.statustext`), with PX4's wording, severity and trailing tab:
  "Armed by external command", "Takeoff detected", "Landing detected", "Disarmed by ...",
  "Landing at current position", "Returning to launch", the takeoff altitude texts, and
  mode rejections with PX4's display names (:data:`PX4_MODE_DISPLAY_NAMES`).
* **Takeoff** (:meth:`SimVehicle._takeoff_target`): ``takeoff_rule='minimum'`` (default)
  raises a low altitude to current + ``MIS_TAKEOFF_ALT`` as PX4 did before 2023;
  ``'default'`` is PX4 main. Latitude/longitude 0, 0 (MAVProxy's "unset") take off here.
* **Offboard** (§5): a stream of setpoints at > 2 Hz (gaps < 0.5 s) running for > 1 s
  makes offboard available; loss for ``COM_OF_LOSS_T`` triggers ``COM_OBL_RC_ACT``.
  SET_POSITION_TARGET_LOCAL_NED (frames LOCAL_NED and BODY_NED) and _GLOBAL_INT honour
  the type_mask ignore bits; SET_ATTITUDE_TARGET is flown as an acceleration.
* **External vision** (§6): VISION_POSITION_ESTIMATE and ODOMETRY (VISION/VIO/UNKNOWN/
  NAIVE) are fused per ``EKF2_EV_CTRL``; ATT_POS_MOCAP and ODOMETRY(MOCAP) go to PX4's
  mocap topic, which EKF2 does not fuse, so they are counted and ignored unless
  ``fuse_mocap=True``.
* **Time**: real time (optionally ``speedup`` times faster) on a background thread, or
  ``lockstep=True``: time moves only in :meth:`SimVehicle.step`.
* **Faults**: ``radio_up = False`` drops every datagram in and out (a cut link); the
  vehicle flies on as PX4 would without its offboard stream (``COM_OF_LOSS_T``).

Decisions where the contract is silent (each is tested):

* The vehicle boots disarmed in AUTO.LOITER (Hold) at the home position, on the ground.
* There is no RC: manual modes (MANUAL, ALTCTL, POSCTL, ACRO, STABILIZED) are
  TEMPORARILY_REJECTED, and the offboard-loss actions 0-2 (Position, Altitude, Stabilized)
  fall back to Hold, as PX4's fallback chain does without manual control. Return (3) and
  Land (4) hold for ``COM_FAIL_ACT_T`` first; Terminate (6) and Disarm (7) act at once.
  A hold-type offboard failsafe clears when setpoints come back (the vehicle returns to
  OFFBOARD); so does a pending Return/Land still in its hold delay.
* Arming is allowed in Hold, Takeoff and (with a live stream) Offboard, on the ground,
  with a valid local position. After an auto-disarm on the ground the mode becomes Hold.
* Estimator (a complementary filter in error-state form, ideal IMU): the estimate is the
  truth plus a position/velocity/yaw error. GPS (10 Hz, ``EKF2_GPS_CTRL``) and external
  vision pull the estimate onto each measurement with gains ``2 zeta w`` and ``w^2``
  (``w = 4 rad/s``, ``zeta = 1``) scaled by the time since that source's last sample;
  vision yaw with a 0.5 s time constant. The first vision sample when no position aiding
  was active resets the estimate onto it (as EKF2 does). Local position is valid while
  GPS is fused or vision was fused in the last 5 s (``EKF2_NOAID_TOUT``); the
  VISION_POSITION health bit wants vision within 1 s.
* PROTOCOL_VERSION is not in pymavlink's ``common`` dialect, so REQUEST_MESSAGE(300) is
  DENIED. The FTP capability bit stays off although the FTP server runs (PX4 sets it):
  QGC reads the bit and would then try component metadata, which the simulator lacks;
  MAVProxy and pymavlink's ``mavftp`` try FTP without looking at it.
* Commander prints a DO_SET_MODE rejection only for requests from component 190 (as PX4
  does); takeoff and return rejections are always printed, at most once per second.
"""

from collections import namedtuple
from dataclasses import dataclass, replace
import errno
import math
import selectors
import socket
import struct
import threading
import time
import zlib

import numpy as np

from ..core import dynamics as dyn
from ..core import frames
from ..core.errors import ConfigError
from ..mavlink.link import Codec, mavlink, px4_custom_mode, PX4_MODES

M = mavlink

#: PX4 SITL's default home (Zurich, as ``PX4_HOME_LAT/LON/ALT``): lat, lon [deg], alt [m].
DEFAULT_HOME = (47.397742, 8.545594, 488.0)

FORCE_ARM_MAGIC = 21196

#: Onboard (API) link default rates [Hz] (PX4 ``configure_streams_to_default``, onboard).
ONBOARD_RATES_HZ = {
    'HEARTBEAT': 1.0, 'HIGHRES_IMU': 50.0, 'LOCAL_POSITION_NED': 30.0, 'ATTITUDE': 100.0,
    'ALTITUDE': 10.0, 'ODOMETRY': 30.0, 'ATTITUDE_QUATERNION': 50.0, 'ATTITUDE_TARGET': 10.0,
    'BATTERY_STATUS': 0.5, 'ESTIMATOR_STATUS': 1.0, 'EXTENDED_SYS_STATE': 5.0,
    'GLOBAL_POSITION_INT': 50.0, 'GPS_RAW_INT': 10.0, 'GPS_GLOBAL_ORIGIN': 1.0,
    'HOME_POSITION': 0.5, 'POSITION_TARGET_LOCAL_NED': 10.0, 'SCALED_PRESSURE': 1.0,
    'SERVO_OUTPUT_RAW': 10.0, 'SYS_STATUS': 5.0, 'SYSTEM_TIME': 1.0, 'VFR_HUD': 10.0,
    'VIBRATION': 0.5,
}
#: GCS link rates [Hz] (PX4 ``normal`` mode plus SITL's overrides to 50 Hz).
GCS_RATES_HZ = {
    'HEARTBEAT': 1.0, 'ALTITUDE': 1.0, 'ATTITUDE': 50.0, 'ATTITUDE_QUATERNION': 50.0,
    'ATTITUDE_TARGET': 50.0, 'BATTERY_STATUS': 0.5, 'ESTIMATOR_STATUS': 0.5,
    'EXTENDED_SYS_STATE': 1.0, 'GLOBAL_POSITION_INT': 50.0, 'GPS_RAW_INT': 5.0,
    'HOME_POSITION': 0.5, 'LOCAL_POSITION_NED': 50.0, 'POSITION_TARGET_LOCAL_NED': 50.0,
    'SERVO_OUTPUT_RAW': 50.0, 'SYS_STATUS': 1.0, 'VFR_HUD': 4.0,
}

# SYS_STATUS sensor bits (MAV_SYS_STATUS_SENSOR).
_GYRO, _ACCEL, _MAG, _BARO = 0x1, 0x2, 0x4, 0x8
_GPS, _VISION = 0x20, 0x80
_RATE_CTL, _ATT_CTL, _YAW_CTL = 0x400, 0x800, 0x1000
_Z_CTL, _XY_CTL, _MOTORS = 0x2000, 0x4000, 0x8000
_AHRS, _BATTERY, _PREARM, _EXTENSION = 0x200000, 0x2000000, 0x10000000, 0x80000000

_INT32, _REAL32, _UINT32 = (M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_REAL32,
                            M.MAV_PARAM_TYPE_UINT32)

_MANUAL_MODES = frozenset({'MANUAL', 'ALTCTL', 'POSCTL', 'ACRO', 'STABILIZED'})
_AUTO_ALWAYS_REJECTED = frozenset({'AUTO.MISSION', 'AUTO.FOLLOW_TARGET', 'AUTO.PRECLAND',
                                   'POSCTL.ORBIT'})
# AUTO sub modes Commander's DO_SET_MODE switch does not know ("Unsupported auto mode").
_UNSUPPORTED_AUTO = frozenset({'AUTO.READY', 'AUTO.VTOL_TAKEOFF'})

#: The names PX4 shows for its modes in texts (commander ``ModeUtil/conversions.hpp``,
#: ``mode_util::nav_state_names``), e.g. "Switching to Position is currently not available".
PX4_MODE_DISPLAY_NAMES = {
    'MANUAL': 'Manual', 'ALTCTL': 'Altitude', 'POSCTL': 'Position', 'POSCTL.ORBIT': 'Orbit',
    'AUTO.TAKEOFF': 'Takeoff', 'AUTO.LOITER': 'Hold',
    'AUTO.MISSION': 'Mission', 'AUTO.RTL': 'Return', 'AUTO.LAND': 'Land',
    'AUTO.FOLLOW_TARGET': 'Follow Target', 'AUTO.PRECLAND': 'Precision Landing',
    'AUTO.VTOL_TAKEOFF': 'VTOL Takeoff', 'ACRO': 'Acro', 'OFFBOARD': 'Offboard',
    'STABILIZED': 'Stabilized',
}
TAKEOFF_RULES = ('minimum', 'default')
_ARMABLE_MODES = frozenset({'AUTO.LOITER', 'AUTO.TAKEOFF', 'OFFBOARD'})

_SP_GAP_S = 0.5         # > 2 Hz: consecutive setpoints less than 0.5 s apart
_SP_WARMUP_S = 1.0      # the stream must have run for > 1 s
_EV_HEALTH_S = 1.0      # VISION_POSITION healthy while fused this recently
_NOAID_TIMEOUT_S = 5.0  # EKF2_NOAID_TOUT: dead-reckoning keeps position valid this long
_CF_W = 4.0             # complementary-filter natural frequency [rad/s], damping 1
_YAW_TAU_S = 0.5
_PARTNER_REMOTE_DELAY_S = 3.0
_STATUSTEXT_CHUNK = 50        # STATUSTEXT.text is char[50]
_STATUSTEXT_MAX_BYTES = 126   # PX4 mavlink_log_s.text is char[127], NUL included
_NAN3 = (float('nan'),) * 3


def _param_table(instance, gps):
    ctrl = dyn.ControllerParams()
    table = [
        ('COM_OF_LOSS_T', _REAL32, 1.0), ('COM_OBL_RC_ACT', _INT32, 0),
        ('COM_FAIL_ACT_T', _REAL32, 5.0), ('COM_DISARM_LAND', _REAL32, 2.0),
        ('COM_DISARM_PRFLT', _REAL32, 10.0), ('COM_RC_IN_MODE', _INT32, 4),
        ('COM_ARM_WO_GPS', _INT32, 1), ('COM_RCL_EXCEPT', _INT32, 4),
        ('MIS_TAKEOFF_ALT', _REAL32, 2.5), ('MPC_TKO_SPEED', _REAL32, 1.5),
        ('MPC_LAND_SPEED', _REAL32, 0.7), ('MPC_XY_CRUISE', _REAL32, 5.0),
        ('RTL_RETURN_ALT', _REAL32, 60.0),
        ('EKF2_EV_CTRL', _INT32, 15), ('EKF2_GPS_CTRL', _INT32, 7 if gps else 0),
        ('EKF2_HGT_REF', _INT32, 1 if gps else 3),
        ('MAV_SYS_ID', _INT32, instance + 1), ('MAV_COMP_ID', _INT32, 1),
        ('MAV_TYPE', _INT32, M.MAV_TYPE_QUADROTOR), ('MAV_PROTO_VER', _INT32, 2),
        ('SYS_AUTOSTART', _INT32, 10016),
    ]
    for name, fld in dyn.PX4_PARAM_FIELDS.items():
        table.append((name, _REAL32, getattr(ctrl, fld)))
    return {name: [ptype, float(value)] for name, ptype, value in sorted(table)}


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


_Stream = namedtuple('_Stream', 'name msg_id')

# MAVLink FTP (https://mavlink.io/en/services/ftp.html; PX4 src/modules/mavlink/mavlink_ftp.h).
FTP_PAYLOAD_LEN = 251
FTP_HEADER_LEN = 12
FTP_MAX_DATA = FTP_PAYLOAD_LEN - FTP_HEADER_LEN  # 239, PX4 kMaxDataLength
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
_PARAM_PCK_PATH = '@PARAM/param.pck'
_PARAM_PCK_MAGIC, _PARAM_PCK_MAGIC_DEFAULTS = 0x671B, 0x671C


class _FtpSession:
    """One open FTP session: PX4's ``SessionInfo`` with a read-only ``param.pck`` file."""

    def __init__(self, sid, owner, data):
        self.id = sid
        self.owner = owner  # (sysid, compid) of the client that opened it
        self.data = data


class _FtpServer:
    """The MAVLink FTP server of one link (PX4 keeps one ``MavlinkFTP`` per instance)."""

    def __init__(self):
        self.sessions = []
        self.next_id = 0          # PX4 _next_session_id: the server picks session ids
        self.last_reply = None    # (reply seq, client, payload) of the last small reply
        self.last_request_t = -math.inf

    def find(self, sid, client):
        for ses in self.sessions:
            if ses.id == sid and ses.owner == client:
                return ses
        return None

    def allocate_id(self):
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


def param_pck(names, values, *, start=0, count=0, defaults=None,
              block_size=FTP_MAX_DATA):
    """
    Pack parameters as PX4 serves ``@PARAM/param.pck`` over MAVLink FTP.

    The format is ArduPilot's ``AP_Filesystem_Param`` one, as PX4 writes it
    (``src/modules/mavlink/mavlink_ftp_param.cpp``, ``ParamPckFile``): header ``<HHH``
    magic (0x671B, 0x671C with defaults), entries in this file, parameters in total; then
    per entry ``type | flags << 4`` (3 INT32, 4 FLOAT; flag 1 = a default follows),
    ``common_len | (name_len - 1) << 4`` (name bytes shared with the previous entry), the
    rest of the name, the value (4 bytes LE) and, with defaults, the default if it differs.
    Zero bytes before an entry pad it so that its value (and default) never straddle a
    read block of ``block_size`` bytes.

    Parameters
    ----------
    names : sequence of str
        Parameter names in PX4 order (sorted), at most 16 characters.
    values : mapping
        ``name -> (MAV_PARAM_TYPE, value)``; INT32 values are packed as int32, REAL32 as
        float32.
    start, count : int
        The ``?start=&count=`` query: first entry index, number of entries (0 = all).
    defaults : mapping, optional
        ``name -> value``; given, the file is the ``?withdefaults=1`` one.
    block_size : int
        The reader's block size (PX4 passes its FTP data size, 239).

    Returns
    -------
    bytes

    """
    total = len(names)
    if not 0 <= start < total or not 0 <= count < 0xFFFF or block_size < 1:
        raise ValueError(f'param.pck: start {start} / count {count} out of range for '
                         f'{total} parameters')
    chosen = list(names[start:start + count] if count else names[start:])
    out = bytearray(struct.pack('<HHH', _PARAM_PCK_MAGIC if defaults is None
                                else _PARAM_PCK_MAGIC_DEFAULTS, len(chosen), total))
    prev = b''
    for name in chosen:
        raw = name.encode('ascii')
        common = 0
        while common < min(len(raw), len(prev)) and raw[common] == prev[common]:
            common += 1
        rest = raw[common:]
        if not rest:  # the encoding cannot express an empty suffix
            common -= 1
            rest = raw[common:]
        if len(raw) > 16 or not rest:
            raise ValueError(f'param.pck: cannot pack parameter name {name!r}')
        ptype, value = values[name]
        fmt = '<i' if ptype == _INT32 else '<f'
        val = struct.pack(fmt, int(value) if ptype == _INT32 else float(value))
        extra = b''
        if defaults is not None:
            dval = struct.pack(fmt, int(defaults[name]) if ptype == _INT32
                               else float(defaults[name]))
            if dval != val:
                extra = dval
        ptag = 3 if ptype == _INT32 else 4
        entry = bytes([ptag | (0x10 if extra else 0), common | ((len(rest) - 1) << 4)]) \
            + rest + val + extra
        data_len = len(val) + len(extra)
        end_mod = (len(out) + len(entry)) % block_size
        if 0 < end_mod < data_len:
            out += bytes(data_len - end_mod)
        out += entry
        prev = raw
    return bytes(out)


def _has_parent_ref(path):
    """PX4 ``_validatePath``: a ``..`` path component is refused (FileProtected)."""
    return '..' in path.split('/')


def _parse_param_pck_query(path):
    """Return ``(start, count, with_defaults)`` of a param.pck path, or None if not one."""
    if path != _PARAM_PCK_PATH and not path.startswith(_PARAM_PCK_PATH + '?'):
        return None
    args = {'start': 0, 'count': 0, 'withdefaults': 0}
    query = path[len(_PARAM_PCK_PATH) + 1:]
    for item in filter(None, query.split('&')):
        key, _, val = item.partition('=')
        if key in args:
            # strtoul: leading digits, 0 if none
            digits = ''
            for ch in val:
                if not ch.isdigit():
                    break
                digits += ch
            args[key] = int(digits or '0')
    return args['start'], args['count'], args['withdefaults']


class _Link:
    """One MAVLink instance of the vehicle: socket, codec, partner and stream table."""

    def __init__(self, name, sock, codec, default_remote, default_rates, builders):
        self.name = name
        self.sock = sock
        self.codec = codec
        self.default_remote = default_remote
        self.partner = None
        self.candidates = {}
        self.defaults = {builders[n][0]: r for n, r in default_rates.items()}
        # msg_id -> [interval_s, next_due_s]
        self.streams = {}
        for msg_id, rate in self.defaults.items():
            self.streams[msg_id] = [1.0 / rate, 0.0]
        self.sent = 0
        # PX4 STATUSTEXT stream: one message id counter per link, 1..65535 (0 = unchunked).
        self.statustext_id = 1
        self.ftp = _FtpServer()

    @property
    def address(self):
        return self.sock.getsockname()

    def destination(self):
        return self.partner if self.partner is not None else self.default_remote


class _BackgroundRunner:
    """
    Start, stop and ``with`` of the real-time thread of a vehicle or a fleet.

    A subclass sets ``self._thread = None`` and ``self._stop = threading.Event()`` and
    defines ``_loop()`` (the real-time loop, until ``self._stop`` is set), the thread's
    name ``_thread_name`` and ``close()`` (called on leaving a ``with`` block).
    """

    # A class default, so that a constructor failing before it sets ``_thread`` can still
    # close() what it had opened and let its own error (the OSError of a busy port, on
    # which callers retry) through, not an AttributeError.
    _thread = None

    def _refuse_while_running(self):
        """Refuse a manual step while the thread advances the simulation."""
        if self._thread is not None:
            raise RuntimeError('step() while the real-time thread runs; call stop() first')

    def start(self):
        """Run in real time (times ``speedup``) on a background thread (no-op if running)."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name=self._thread_name,
                                        daemon=True)
        self._thread.start()

    def stop(self):
        """Stop the background thread (if running)."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join(timeout=5.0)
            self._thread = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class SimVehicle(_BackgroundRunner):
    """
    One simulated PX4 SITL quadrotor on MAVLink (see the module docstring for the rules).

    Parameters
    ----------
    instance : int
        PX4 instance ``i``: sysid ``i + 1`` and the ports of :func:`px4_ports`.
    bind_host : str
        Address both links bind (loopback by default; never 0.0.0.0 in tests).
    api_port, api_remote_port, gcs_port, gcs_remote_port : int, optional
        Override the instance's ports (0 binds a free port); see :attr:`ports`.
    remote_host : str
        Where the links send before a partner latches (PX4: 127.0.0.1).
    gcs : bool
        Run the GCS link (18570+i -> 14550).
    home : (3,) sequence
        Home and EKF origin: lat, lon [deg], alt [m AMSL].
    lockstep : bool
        Time moves only in :meth:`step`; otherwise :meth:`start` runs it in real time.
    speedup : float
        Real-time factor for :meth:`start`.
    physics_rate_hz : float
        Physics, controller and stream-scheduler rate.
    gps : bool
        Simulate a GPS (outdoor). Without it the vehicle needs external vision for a
        local position (``EKF2_GPS_CTRL`` = 0, ``EKF2_HGT_REF`` = 3).
    fuse_mocap : bool
        Also fuse ATT_POS_MOCAP and ODOMETRY(MOCAP), which PX4's EKF2 ignores.
    params : Mapping[str, float], optional
        PX4 parameter overrides at boot (unknown names raise ConfigError).
    quad : core.dynamics.QuadParams
        Airframe.
    signing_key : bytes, optional
        32-byte MAVLink 2 key: sign everything, accept only signed frames (and HEARTBEAT).
    start_pos_ned : (3,) sequence
        Initial position relative to home [m, NED] (``down`` 0 is the ground).
    rng : numpy.random.Generator, optional
        Noise source; with ``gps_noise_m`` > 0 the GPS is noisy.
    gps_noise_m : float
        GPS position noise standard deviation [m].
    takeoff_rule : {'minimum', 'default'}
        How NAV_TAKEOFF treats its altitude (see :meth:`_takeoff_target`): ``'minimum'``
        (PX4 up to the 2023 navigator rework: at least ``MIS_TAKEOFF_ALT`` above the
        current altitude, "Using minimum takeoff altitude"), or ``'default'`` (PX4 main: the
        altitude as given, ``MIS_TAKEOFF_ALT`` only when none is given).

    """

    def __init__(self, instance, *, bind_host='127.0.0.1', api_port=None,
                 api_remote_port=None, gcs_port=None, gcs_remote_port=None,
                 remote_host='127.0.0.1', gcs=True, home=DEFAULT_HOME, lockstep=False,
                 speedup=1.0, physics_rate_hz=100.0, gps=True, fuse_mocap=False, params=None,
                 quad=dyn.QuadParams(), signing_key=None, start_pos_ned=(0.0, 0.0, 0.0),
                 rng=None, gps_noise_m=0.0, takeoff_rule='minimum'):
        ports = px4_ports(instance)
        if takeoff_rule not in TAKEOFF_RULES:
            raise ConfigError('takeoff_rule', takeoff_rule, f'must be one of {TAKEOFF_RULES}')
        self.takeoff_rule = takeoff_rule
        self.instance = int(instance)
        self.sysid = self.instance + 1
        self.compid = 1
        self.lockstep = bool(lockstep)
        self.speedup = float(speedup)
        if not (self.speedup > 0.0 and math.isfinite(self.speedup)):
            raise ConfigError('speedup', speedup, 'must be a finite number > 0')
        rate = float(physics_rate_hz)
        if not (20.0 <= rate <= 2000.0):
            raise ConfigError('physics_rate_hz', physics_rate_hz, 'must be in [20, 2000]')
        self.dt = 1.0 / rate
        h = np.asarray(home, dtype=float)
        if h.shape != (3,) or not np.all(np.isfinite(h)) or abs(h[0]) > 90 or abs(h[1]) > 180:
            raise ConfigError('home', home, 'must be lat [-90, 90], lon [-180, 180], alt')
        self.origin = tuple(float(x) for x in h)
        self.gps = bool(gps)
        self.fuse_mocap = bool(fuse_mocap)
        self.quad = quad
        self._rng = rng if rng is not None else np.random.default_rng(self.instance)
        self.gps_noise_m = float(gps_noise_m)
        self.params = _param_table(self.instance, self.gps)
        self._param_defaults = {k: v[1] for k, v in self.params.items()}
        for name, value in dict(params or {}).items():
            if name not in self.params:
                raise ConfigError(f'params.{name}', value, 'is not a parameter of this vehicle')
            self.params[name][1] = float(value)
        self._param_names = sorted(self.params)
        self.ctrl = dyn.ControllerParams.from_px4(self._param_values())
        self._signing_key = signing_key

        self.stats = {'datagrams': 0, 'messages': 0, 'malformed': 0, 'ignored_target': 0,
                      'dropped_no_partner': 0, 'handler_errors': 0, 'sent': 0,
                      'mocap_ignored': 0, 'vision_fused': 0, 'rejected_setpoints': 0,
                      'send_errors': 0, 'overruns': 0, 'radio_dropped': 0,
                      'ftp_requests': 0, 'ftp_naks': 0}
        self.statustexts = []
        #: False cuts every link of the vehicle both ways (a radio out of range, a broken
        #: cable): a fault to inject, as a simulator's failure plugin would.
        self.radio_up = True

        self._builders = self._make_builders()
        self.links = []
        self._selector_keys = []
        try:
            self.api = self._open_link('api', bind_host,
                                       ports.api_local if api_port is None else api_port,
                                       (remote_host, ports.api_remote if api_remote_port
                                        is None else api_remote_port), ONBOARD_RATES_HZ)
            self.gcs = None
            if gcs:
                self.gcs = self._open_link('gcs', bind_host,
                                           ports.gcs_local if gcs_port is None else gcs_port,
                                           (remote_host, ports.gcs_remote if gcs_remote_port
                                            is None else gcs_remote_port), GCS_RATES_HZ)
        except OSError:
            self.close()
            raise

        # Vehicle state.
        self.t = 0.0
        self._boot_wall = time.time()
        p0 = np.asarray(start_pos_ned, dtype=float)
        self._truth = dyn.initial_state(p0, 0.0, quad=quad)
        self._err_p = np.zeros(3)
        self._err_v = np.zeros(3)
        self._err_yaw = 0.0
        self._last_gps = -1.0
        self._last_ev_pos = -math.inf
        self._last_ev = {}
        self.armed = False
        self.terminated = False
        self.nav = 'AUTO.LOITER'
        self.user_mode = 'AUTO.LOITER'
        self._failsafe = None
        self._hold_sp = dyn.Setpoint.hold(p0, 0.0)
        self._mode_data = {}
        self._armed_at = 0.0
        self._took_off = False
        self._landed_since = 0.0
        self._was_landed = bool(self._truth.landed)
        self._last_reject_print = -math.inf
        self._cmd_source = (0, 0)
        self._sp_last = -math.inf
        self._sp_stream_start = -math.inf
        self._sp_received = None
        self._offboard_sp = None
        self._home_ned = p0.copy()
        self._home_geo = self.origin
        self._battery = 1.0
        self._lock = threading.RLock()
        self._thread = None
        self._stop = threading.Event()
        self._closed = False
        self._geo_cache = None
        self._cache = {}

    # ------------------------------------------------------------------ links and I/O
    def _open_link(self, name, host, port, remote, rates):
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((host, int(port)))
        except OSError:
            sock.close()
            raise
        sock.setblocking(False)
        codec = Codec(self.sysid, self.compid, signing_key=self._signing_key,
                      link_id=len(self.links))
        link = _Link(name, sock, codec, remote, rates, self._builders)
        self.links.append(link)
        return link

    @property
    def ports(self):
        """Return ``{'api': (host, port), 'api_remote': ..., 'gcs': ..., 'gcs_remote': ...}``."""
        out = {'api': self.api.address, 'api_remote': self.api.default_remote}
        if self.gcs is not None:
            out.update(gcs=self.gcs.address, gcs_remote=self.gcs.default_remote)
        return out

    def partner(self, link='api'):
        """Return the latched partner address of ``link`` ('api' or 'gcs'), or None."""
        return self.api.partner if link == 'api' else self.gcs.partner

    def _drain(self, link, max_datagrams=256):
        for _ in range(max_datagrams):
            try:
                data, addr = link.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                # ICMP port-unreachable for an earlier send, reported on this socket.
                continue
            if not self.radio_up:
                self.stats['radio_dropped'] += 1
                continue
            self._on_datagram(link, data, addr)

    def poll(self):
        """Process every datagram waiting on the vehicle's sockets (non-blocking)."""
        for link in self.links:
            self._drain(link)

    def _on_datagram(self, link, data, addr):
        self.stats['datagrams'] += 1
        if link.partner is None:
            if addr[0].startswith('127.'):
                link.partner = addr
            else:
                first = link.candidates.setdefault(addr, self.t)
                if self.t - first >= _PARTNER_REMOTE_DELAY_S:
                    link.partner = addr
            if link.partner is None:
                self.stats['dropped_no_partner'] += 1
                return
        before = link.codec.bad_count
        msgs = link.codec.parse_buffer(data)
        self.stats['malformed'] += link.codec.bad_count - before
        for msg in msgs:
            self.stats['messages'] += 1
            handler = self._handlers.get(msg.get_msgId())
            if handler is None:
                continue
            try:
                handler(self, link, msg)
            except Exception:  # a hostile but well-formed message must not stop the sim.
                self.stats['handler_errors'] += 1

    def _send(self, link, msg, dest=None):
        if not self.radio_up:
            self.stats['radio_dropped'] += 1
            return
        try:
            data = link.codec.pack(msg)
        except Exception:
            self.stats['send_errors'] += 1
            return
        try:
            link.sock.sendto(data, dest or link.destination())
            self.stats['sent'] += 1
        except OSError as exc:
            if exc.errno not in (errno.ECONNREFUSED, errno.EAGAIN, errno.ENOBUFS):
                self.stats['send_errors'] += 1

    def _send_all(self, msg):
        for link in self.links:
            self._send(link, msg)

    def statustext(self, severity, text):
        """
        Send a text on every link as PX4's STATUSTEXT stream does; keep it in :attr:`statustexts`.

        PX4 (``src/modules/mavlink/streams/STATUSTEXT.hpp``, ``mavlink_log_s.text`` is
        ``char[127]``): the text is cut at 126 bytes and sent in chunks of 50 bytes. Every
        message of a link takes the next ``id`` of that link's counter (1..65535, never 0,
        which marks an unchunked text) and all its chunks share it, with ``chunk_seq``
        0, 1, ... The last chunk is NUL-padded: a text of exactly 50 or 100 bytes is followed
        by an empty chunk, so that a ground station knows it is complete. An empty text sends
        nothing.

        Parameters
        ----------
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
        raw = text.encode('utf-8', 'replace')[:_STATUSTEXT_MAX_BYTES]
        self.statustexts.append((self.t, severity, raw.decode('utf-8', 'ignore')))
        del self.statustexts[:-100]
        if not raw:
            return
        chunks = [raw[i:i + _STATUSTEXT_CHUNK] for i in range(0, len(raw), _STATUSTEXT_CHUNK)]
        if len(raw) % _STATUSTEXT_CHUNK == 0:
            chunks.append(b'')
        for link in self.links:
            msg_id = link.statustext_id
            link.statustext_id = msg_id % 0xFFFF + 1
            for seq, chunk in enumerate(chunks):
                self._send(link, M.MAVLink_statustext_message(severity, chunk, msg_id, seq))

    # ------------------------------------------------------------------ time
    def step(self, duration_s):
        """
        Advance simulated time by ``duration_s`` (lockstep), handling I/O every tick.

        Parameters
        ----------
        duration_s : float
            Whole ticks of ``1 / physics_rate_hz`` are run (at least one).

        """
        self._refuse_while_running()
        n = max(1, int(round(float(duration_s) / self.dt)))
        for _ in range(n):
            self.poll()
            self._tick()
        self.poll()

    def advance_to(self, t_s):
        """Run every tick due up to simulated time ``t_s`` (used by the real-time loop)."""
        while self.t + self.dt <= t_s + 1e-9:
            self._tick()

    @property
    def _thread_name(self):
        return f'sitl-{self.instance}'

    def _loop(self):
        _run_loop([self], self.speedup, self._stop, None)

    def close(self):
        """Stop and close the sockets."""
        self.stop()
        for link in self.links:
            link.sock.close()
        self._closed = True

    # ------------------------------------------------------------------ state access
    def true_state(self):
        """Return the ground-truth :class:`~infopath_ros.core.dynamics.QuadState` (NED/FRD)."""
        return self._truth

    def true_pose_enu(self):
        """Return the true ``(position [m, ENU], q_enu_flu [w, x, y, z])`` relative to home."""
        s = self._truth
        return frames.ned_to_enu(s.pos), frames.quat_ned_frd_to_enu_flu(s.q)

    def estimate(self):
        """Return the estimated state the controller flies on (NED/FRD)."""
        s = self._truth
        if self._estimate_exact():
            return s
        return replace(s, pos=s.pos + self._err_p, vel=s.vel + self._err_v, q=self._est_q())

    def _estimate_exact(self):
        return (self._err_yaw == 0.0 and not self._err_p.any() and not self._err_v.any())

    @property
    def mode(self):
        """Return the current PX4 mode name (the nav_state the HEARTBEAT reports)."""
        return self.nav

    @property
    def failsafe_active(self):
        """Return True while a failsafe overrides the user's mode."""
        return self._failsafe is not None

    def param(self, name):
        """Return the value of a PX4 parameter."""
        return self.params[name][1]

    def _param_values(self):
        return {k: v[1] for k, v in self.params.items()}

    # ------------------------------------------------------------------ estimator
    def _local_position_valid(self):
        gps_ok = self.gps and (int(self.param('EKF2_GPS_CTRL')) & 1)
        return bool(gps_ok or (self.t - self._last_ev_pos) < _NOAID_TIMEOUT_S)

    def _fuse_position(self, z, src, axes=(True, True, True)):
        """Complementary-filter correction towards a position measurement ``z`` [NED]."""
        est = self._truth.pos + self._err_p
        innov = np.where(axes, np.asarray(z, dtype=float) - est, 0.0)
        if not np.all(np.isfinite(innov)):
            return
        last = self._last_ev.get(src, -math.inf)
        d = min(self.t - last, 0.8 / (2 * _CF_W))
        self._last_ev[src] = self.t
        self._err_p = self._err_p + 2.0 * _CF_W * d * innov
        self._err_v = self._err_v + _CF_W * _CF_W * d * innov

    def _fuse_vision(self, src, pos, vel=None, yaw=None):
        ctrl = int(self.param('EKF2_EV_CTRL'))
        axes = (bool(ctrl & 1), bool(ctrl & 1), bool(ctrl & 2))
        if any(axes) and pos is not None and np.all(np.isfinite(pos)):
            if not self._local_position_valid():
                # EKF2 resets onto the first sample of a new aiding source.
                self._err_p = np.where(axes, np.asarray(pos) - self._truth.pos, self._err_p)
                self._err_v = np.zeros(3)
                self._last_ev[src] = self.t
            else:
                self._fuse_position(pos, src, axes)
            self._last_ev_pos = self.t
        if (ctrl & 4) and vel is not None and np.all(np.isfinite(vel)):
            innov = np.asarray(vel) - (self._truth.vel + self._err_v)
            self._err_v = self._err_v + 0.2 * innov
        if (ctrl & 8) and yaw is not None and math.isfinite(yaw):
            innov = float(frames.wrap_pi(yaw - (self._truth.yaw + self._err_yaw)))
            self._err_yaw += min(1.0, self.dt * 3.0 / _YAW_TAU_S) * innov
        self.stats['vision_fused'] += 1

    def _estimator_tick(self):
        # Velocity error integrates into position error (dead reckoning with a perfect IMU).
        self._err_p = self._err_p + self._err_v * self.dt
        if self.gps and self.t - self._last_gps >= 0.1 - 1e-9:
            self._last_gps = self.t
            gctrl = int(self.param('EKF2_GPS_CTRL'))
            if gctrl & 1:
                z = self._truth.pos.copy()
                if self.gps_noise_m > 0.0:
                    z = z + self._rng.normal(0.0, self.gps_noise_m, 3)
                self._fuse_position(z, 'gps', (True, True, bool(gctrl & 2)))
            if gctrl & 4:
                self._err_v = self._err_v * 0.5

    # ------------------------------------------------------------------ modes
    def _offboard_available(self):
        return (self.t - self._sp_last < _SP_GAP_S
                and self.t - self._sp_stream_start > _SP_WARMUP_S
                and self._local_position_valid())

    def _arm_check(self):
        """Return ``None`` when arming is allowed, else the PX4-style reason."""
        if not self._truth.landed:
            return 'vehicle not landed'
        if not self._local_position_valid():
            return 'no local position'
        if self.nav not in _ARMABLE_MODES:
            return f'not allowed in {PX4_MODE_DISPLAY_NAMES[self.nav]}'
        if self.nav == 'OFFBOARD' and not self._offboard_available():
            return 'no offboard signal'
        return None

    def _enter_mode(self, name, *, user=True, takeoff=_NAN3):
        est = self.estimate()
        if user:
            self.user_mode = name
            self._failsafe = None
        self.nav = name
        self._hold_sp = dyn.Setpoint.hold(est.pos, est.yaw)
        self._mode_data = {'entered': self.t, 'stage': 0}
        if name == 'OFFBOARD':
            # Setpoints before the switch only refreshed proof of life (PX4_MAVLINK §5).
            self._offboard_sp = None
        if name == 'AUTO.TAKEOFF':
            self._mode_data['target'] = self._takeoff_target(est, *takeoff)

    def _takeoff_target(self, est, alt_amsl, lat, lon):
        """
        Return the takeoff target [m, NED] for a requested AMSL altitude and lat/lon (NaN: none).

        Altitude, by :attr:`takeoff_rule` (both copy ``src/modules/navigator/takeoff.cpp``,
        ``Takeoff::set_takeoff_position``):

        * ``'minimum'`` (PX4 before PR #20908, 2023): the floor is the current altitude +
          ``MIS_TAKEOFF_ALT``. No altitude: climb to the floor, INFO "Using minimum takeoff
          altitude: 2.50 m". An altitude more than 0.1 m below the floor is raised to it
          with the same text as CRITICAL.
        * ``'default'`` (PX4 main): no altitude: current + ``MIS_TAKEOFF_ALT``, INFO "Using
          default takeoff altitude: 2.5 m"; an altitude is used as given.

        Both: a target below the current altitude becomes the current altitude, CRITICAL
        "Already higher than takeoff altitude".

        Position (``src/modules/navigator/navigator_main.cpp``, ``VEHICLE_CMD_NAV_TAKEOFF``):
        lat/lon both finite -> that point; otherwise the current position. A pair of exact
        zeros is the current position as well: MAVProxy and other MAVLink tools send 0 for
        "unset", and PX4 main treats a zero-initialised pair that way since PR #28792 (2026;
        older PX4 flew to 0 N 0 E, which this simulator does not copy).
        """
        cur_alt = self.origin[2] - float(est.pos[2])
        mis = self.param('MIS_TAKEOFF_ALT')
        if self.takeoff_rule == 'minimum':
            floor = cur_alt + mis
            if math.isfinite(alt_amsl):
                target = alt_amsl
                if target < floor:
                    if target < floor - 0.1:
                        self.statustext(M.MAV_SEVERITY_CRITICAL,
                                        f'Using minimum takeoff altitude: {mis:.2f} m\t')
                    target = floor
            else:
                target = floor
                self.statustext(M.MAV_SEVERITY_INFO,
                                f'Using minimum takeoff altitude: {mis:.2f} m\t')
        elif math.isfinite(alt_amsl):
            target = alt_amsl
        else:
            target = cur_alt + mis
            self.statustext(M.MAV_SEVERITY_INFO, f'Using default takeoff altitude: {mis:.1f} m\t')
        if target < cur_alt:
            target = cur_alt
            self.statustext(M.MAV_SEVERITY_CRITICAL, 'Already higher than takeoff altitude\t')
        north, east = float(est.pos[0]), float(est.pos[1])
        if math.isfinite(lat) and math.isfinite(lon) and not (lat == 0.0 and lon == 0.0):
            ned = frames.geodetic_to_ned(lat, lon, self.origin[2], *self.origin)
            north, east = float(ned[0]), float(ned[1])
        return np.array([north, east, self.origin[2] - target])

    def _reject_mode(self, name):
        """PX4 ``Commander::printRejectMode``: CRITICAL text, at most once per second."""
        if self.t - self._last_reject_print > 1.0:
            self._last_reject_print = self.t
            self.statustext(M.MAV_SEVERITY_CRITICAL, f'Switching to {PX4_MODE_DISPLAY_NAMES[name]}'
                                                     ' is currently not available\t')

    def _set_mode_request(self, name, *, announce=True):
        """
        Return the MAV_RESULT of a mode change request (and apply it if accepted).

        ``announce``: print PX4's rejection text (Commander prints it for DO_SET_MODE only
        when the request came from component 190, MAV_COMP_ID_MISSIONPLANNER).
        """
        if name in _UNSUPPORTED_AUTO:
            # Commander DO_SET_MODE: an AUTO sub mode outside its switch.
            self.statustext(M.MAV_SEVERITY_CRITICAL, 'Unsupported auto mode\t')
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        if (name in _MANUAL_MODES or name in _AUTO_ALWAYS_REJECTED
                or (name == 'OFFBOARD' and not self._offboard_available())
                or (name in ('AUTO.LOITER', 'AUTO.TAKEOFF', 'AUTO.RTL')
                    and not self._local_position_valid())):
            if announce:
                self._reject_mode(name)
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        if name == self.nav and self._failsafe is None:
            self.user_mode = name
            return M.MAV_RESULT_ACCEPTED
        self._enter_mode(name)
        return M.MAV_RESULT_ACCEPTED

    def _arm(self):
        self.armed = True
        self.terminated = False
        self._armed_at = self.t
        self._took_off = False
        if self._truth.landed:
            est = self.estimate()
            self._home_ned = est.pos.copy()
            lat, lon, alt = frames.ned_to_geodetic(est.pos, *self.origin)
            self._home_geo = (float(lat), float(lon), float(alt))
            if self.nav == 'AUTO.LOITER':
                self._hold_sp = dyn.Setpoint.hold(est.pos, est.yaw)

    def _disarm(self, reason):
        self.armed = False
        self._failsafe = None
        self.statustext(M.MAV_SEVERITY_INFO, f'Disarmed by {reason}\t')
        if self.nav in ('AUTO.LAND', 'AUTO.RTL', 'AUTO.TAKEOFF') and self._truth.landed:
            self._enter_mode('AUTO.LOITER')

    def _update_modes(self):
        t = self.t
        s = self._truth
        # Commander::landDetectorUpdate: the land detector's edges, announced while armed.
        if s.landed != self._was_landed:
            self._was_landed = bool(s.landed)
            if self.armed:
                self.statustext(M.MAV_SEVERITY_INFO, 'Landing detected\t' if s.landed
                                else 'Takeoff detected\t')
        if self.armed and not s.landed:
            self._took_off = True
        if self.armed:
            if s.landed:
                if self._landed_since is None:
                    self._landed_since = t
            else:
                self._landed_since = None
            prflt = self.param('COM_DISARM_PRFLT')
            land = self.param('COM_DISARM_LAND')
            if not self._took_off and prflt > 0 and t - self._armed_at > prflt:
                self._disarm('auto preflight disarming')
            elif (self._took_off and land > 0 and self._landed_since is not None
                  and t - self._landed_since > land):
                self._disarm('landing')
        # Offboard loss.
        lost = t - self._sp_last > self.param('COM_OF_LOSS_T')
        if self.nav == 'OFFBOARD' and lost:
            if not self.armed:
                self._enter_mode('AUTO.LOITER')
            else:
                self._start_failsafe()
        fs = self._failsafe
        if fs is not None:
            if not lost and fs['resumable'] and self.user_mode == 'OFFBOARD' and self.armed:
                self.statustext(M.MAV_SEVERITY_INFO, 'Offboard signal regained')
                self._failsafe = None
                self.nav = 'OFFBOARD'
                self._offboard_sp = self._sp_received
            elif fs['pending'] is not None and t - fs['t0'] >= self.param('COM_FAIL_ACT_T'):
                self._enter_mode(fs['pending'], user=False)
                fs['pending'] = None
                fs['resumable'] = False
        # Auto modes' own transitions.
        if self.nav == 'AUTO.TAKEOFF' and self.armed:
            target = self._mode_data['target']
            if abs(s.pos[2] + self._err_p[2] - target[2]) < 0.1:
                yaw = self._hold_sp.yaw
                self._enter_mode('AUTO.LOITER', user=self._failsafe is None)
                self._hold_sp = dyn.Setpoint.hold(target, yaw)
        if self.nav == 'AUTO.RTL' and self.armed:
            self._rtl_progress()

    def _start_failsafe(self):
        action = int(self.param('COM_OBL_RC_ACT'))
        self.statustext(M.MAV_SEVERITY_CRITICAL, 'Failsafe activated: no offboard signal')
        if action in (6, 7):
            self.armed = False
            if action == 6:
                self.terminated = True
            self._failsafe = None
            self.nav = 'AUTO.LOITER'
            return
        pending = {3: 'AUTO.RTL', 4: 'AUTO.LAND'}.get(action)
        self._enter_mode('AUTO.LOITER', user=False)
        self._failsafe = {'action': action, 'pending': pending, 't0': self.t,
                          'resumable': True}
        if pending is not None and self.param('COM_FAIL_ACT_T') <= 0.0:
            self._enter_mode(pending, user=False)
            self._failsafe['pending'] = None
            self._failsafe['resumable'] = False

    def _rtl_progress(self):
        md = self._mode_data
        est = self.estimate()
        home = self._home_ned
        rtl_d = min(est.pos[2], home[2] - self.param('RTL_RETURN_ALT'))
        if md['stage'] == 0:
            md['alt_d'] = rtl_d
            md['stage'] = 1
        if md['stage'] == 1 and abs(est.pos[2] - md['alt_d']) < 0.3:
            md['stage'] = 2
        if md['stage'] == 2 and math.hypot(est.pos[0] - home[0], est.pos[1] - home[1]) < 0.3 \
                and np.linalg.norm(est.vel) < 0.3:
            md['stage'] = 3

    def _mode_setpoint(self):
        """Return ``(setpoint, controller params)`` of the current mode."""
        ctrl = self.ctrl
        nav = self.nav
        if nav == 'OFFBOARD':
            sp = self._offboard_sp
            return (sp if sp is not None else self._hold_sp), ctrl
        if nav == 'AUTO.TAKEOFF':
            target = self._mode_data['target']
            tko = min(self.param('MPC_TKO_SPEED'), ctrl.z_vel_max_up)
            return (dyn.Setpoint.hold(target, self._hold_sp.yaw),
                    replace(ctrl, z_vel_max_up=tko))
        if nav == 'AUTO.LAND':
            hp = self._hold_sp.pos
            return (dyn.Setpoint(pos=[hp[0], hp[1], np.nan],
                                 vel=[np.nan, np.nan, self.param('MPC_LAND_SPEED')],
                                 yaw=self._hold_sp.yaw), ctrl)
        if nav == 'AUTO.RTL':
            md = self._mode_data
            home = self._home_ned
            yaw = self._hold_sp.yaw
            cruise = replace(ctrl, xy_vel_max=min(ctrl.xy_vel_max,
                                                  self.param('MPC_XY_CRUISE')))
            if md.get('stage', 0) <= 1:
                hp = self._hold_sp.pos
                return dyn.Setpoint.hold([hp[0], hp[1], md.get('alt_d', hp[2])], yaw), ctrl
            if md['stage'] == 2:
                return dyn.Setpoint.hold([home[0], home[1], md['alt_d']], yaw), cruise
            return (dyn.Setpoint(pos=[home[0], home[1], np.nan],
                                 vel=[np.nan, np.nan, self.param('MPC_LAND_SPEED')],
                                 yaw=yaw), ctrl)
        return self._hold_sp, ctrl

    # ------------------------------------------------------------------ the tick
    def _tick(self):
        with self._lock:
            self._update_modes()
            sp, ctrl = self._mode_setpoint()
            est = None if self._estimate_exact() else self.estimate()
            self._truth = dyn.step(self._truth, sp, self.dt, quad=self.quad, ctrl=ctrl,
                                   armed=self.armed and not self.terminated, estimate=est)
            self.t += self.dt
            self._estimator_tick()
            if self.armed:
                self._battery = max(0.5, self._battery - self.dt / 1200.0)
            self._cache = {}
            for link in self.links:
                for msg_id, st in link.streams.items():
                    if st[0] is None or self.t + 1e-9 < st[1]:
                        continue
                    st[1] = st[1] + st[0] if st[1] + st[0] > self.t else self.t + st[0]
                    msg = self._build(msg_id)
                    if msg is not None:
                        self._send(link, msg)

    def _build(self, msg_id):
        msg = self._cache.get(msg_id, False)
        if msg is False:
            msg = self._builders_by_id[msg_id](self)
            self._cache[msg_id] = msg
        return msg

    # ------------------------------------------------------------------ outgoing messages
    def _make_builders(self):
        table = {
            'HEARTBEAT': (0, SimVehicle._msg_heartbeat),
            'SYS_STATUS': (1, SimVehicle._msg_sys_status),
            'SYSTEM_TIME': (2, SimVehicle._msg_system_time),
            'GPS_RAW_INT': (24, SimVehicle._msg_gps_raw_int),
            'SCALED_PRESSURE': (29, SimVehicle._msg_scaled_pressure),
            'ATTITUDE': (30, SimVehicle._msg_attitude),
            'ATTITUDE_QUATERNION': (31, SimVehicle._msg_attitude_quaternion),
            'LOCAL_POSITION_NED': (32, SimVehicle._msg_local_position_ned),
            'GLOBAL_POSITION_INT': (33, SimVehicle._msg_global_position_int),
            'SERVO_OUTPUT_RAW': (36, SimVehicle._msg_servo_output_raw),
            'GPS_GLOBAL_ORIGIN': (49, SimVehicle._msg_gps_global_origin),
            'VFR_HUD': (74, SimVehicle._msg_vfr_hud),
            'ATTITUDE_TARGET': (83, SimVehicle._msg_attitude_target),
            'POSITION_TARGET_LOCAL_NED': (85, SimVehicle._msg_position_target_local_ned),
            'HIGHRES_IMU': (105, SimVehicle._msg_highres_imu),
            'AUTOPILOT_VERSION': (148, SimVehicle._msg_autopilot_version),
            'ALTITUDE': (141, SimVehicle._msg_altitude),
            'BATTERY_STATUS': (147, SimVehicle._msg_battery_status),
            'ESTIMATOR_STATUS': (230, SimVehicle._msg_estimator_status),
            'VIBRATION': (241, SimVehicle._msg_vibration),
            'HOME_POSITION': (242, SimVehicle._msg_home_position),
            'EXTENDED_SYS_STATE': (245, SimVehicle._msg_extended_sys_state),
            'ODOMETRY': (331, SimVehicle._msg_odometry),
        }
        self._builders_by_id = dict(table.values())
        return table

    def _time_boot_ms(self):
        return int(self.t * 1000.0) & 0xFFFFFFFF

    def _time_usec(self):
        return int(self.t * 1e6)

    def _base_mode(self):
        bm = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            bm |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if self.nav in _MANUAL_MODES or self.nav == 'POSCTL.ORBIT':
            bm |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
        elif self.nav == 'OFFBOARD':
            bm |= M.MAV_MODE_FLAG_STABILIZE_ENABLED
        elif self.nav.startswith('AUTO.'):
            bm |= (M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
                   | M.MAV_MODE_FLAG_GUIDED_ENABLED)
        return bm

    def custom_mode(self):
        """Return the HEARTBEAT custom_mode of the current mode."""
        return px4_custom_mode(*PX4_MODES[self.nav])

    def _system_status(self):
        if self.terminated:
            return M.MAV_STATE_FLIGHT_TERMINATION
        if self.armed:
            return M.MAV_STATE_CRITICAL if self._failsafe is not None else M.MAV_STATE_ACTIVE
        return M.MAV_STATE_STANDBY

    def _msg_heartbeat(self):
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                                           self._base_mode(), self.custom_mode(),
                                           self._system_status(), 3)

    def sensor_bits(self):
        """Return SYS_STATUS ``(present, enabled, health)`` without the extension bit."""
        present = _GYRO | _ACCEL | _MAG | _BARO | _AHRS | _BATTERY | _PREARM | _MOTORS
        present |= _RATE_CTL | _ATT_CTL | _YAW_CTL | _Z_CTL | _XY_CTL
        gps_on = self.gps and int(self.param('EKF2_GPS_CTRL')) != 0
        ev_on = int(self.param('EKF2_EV_CTRL')) != 0 and (not self.gps or self._last_ev)
        if gps_on:
            present |= _GPS
        if ev_on:
            present |= _VISION
        enabled = present & ~(_RATE_CTL | _ATT_CTL | _YAW_CTL | _Z_CTL | _XY_CTL | _MOTORS)
        if self.armed:
            enabled |= _RATE_CTL | _ATT_CTL | _YAW_CTL | _Z_CTL | _XY_CTL | _MOTORS
        health = present & ~(_PREARM | _VISION)
        if ev_on and self.t - self._last_ev_pos < _EV_HEALTH_S:
            health |= _VISION
        if self.armed or self._arm_check() is None:
            health |= _PREARM
        return present, enabled, health

    def _msg_sys_status(self):
        present, enabled, health = self.sensor_bits()
        volts = self._battery_voltage()
        return M.MAVLink_sys_status_message(
            present | _EXTENSION, enabled | _EXTENSION, health | _EXTENSION, 150,
            int(volts * 1000), int((10.0 if self.armed else 0.5) * 100),
            int(round(self._battery * 100)), 0, 0, 0, 0, 0, 0, 0, 0, 0)

    def _battery_voltage(self):
        return 4 * (3.5 + 0.7 * self._battery)

    def _msg_system_time(self):
        return M.MAVLink_system_time_message(int((self._boot_wall + self.t) * 1e6),
                                             self._time_boot_ms())

    def _geo(self, pos):
        key = tuple(pos.tolist())
        hit = self._geo_cache
        if hit is not None and hit[0] == key:
            return hit[1]
        lat, lon, alt = frames.ned_to_geodetic(pos, *self.origin)
        self._geo_cache = (key, (float(lat), float(lon), float(alt)))
        return self._geo_cache[1]

    def _msg_gps_raw_int(self):
        if not self.gps:
            return None
        s = self._truth
        lat, lon, alt = self._geo(s.pos)
        gs = math.hypot(s.vel[0], s.vel[1])
        cog = int(math.degrees(math.atan2(s.vel[1], s.vel[0])) % 360 * 100) if gs > 0.1 \
            else 65535
        return M.MAVLink_gps_raw_int_message(self._time_usec(), 3, int(lat * 1e7),
                                             int(lon * 1e7), int(alt * 1000), 90, 120,
                                             int(gs * 100), cog, 10, int(alt * 1000), 500,
                                             800, 200, 0, 0)

    def _msg_scaled_pressure(self):
        alt = self.origin[2] - self._truth.pos[2]
        p = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588
        return M.MAVLink_scaled_pressure_message(self._time_boot_ms(), p, 0.0, 2500, 0)

    def _msg_attitude(self):
        s = self._truth
        r, p, y = frames.quat_to_euler_one(self._est_q())
        return M.MAVLink_attitude_message(self._time_boot_ms(), r, p, y,
                                          *s.rate.tolist())

    def _est_q(self):
        if self._err_yaw == 0.0:
            return self._truth.q
        return frames.quat_multiply_one(_yaw_q(self._err_yaw), self._truth.q)

    def _msg_attitude_quaternion(self):
        q = self._est_q().tolist()
        return M.MAVLink_attitude_quaternion_message(self._time_boot_ms(), *q,
                                                     *self._truth.rate.tolist(), [0.0] * 4)

    def _msg_local_position_ned(self):
        s = self._truth
        p = (s.pos + self._err_p).tolist()
        v = (s.vel + self._err_v).tolist()
        return M.MAVLink_local_position_ned_message(self._time_boot_ms(), *p, *v)

    def _msg_global_position_int(self):
        s = self._truth
        p = s.pos + self._err_p
        v = s.vel + self._err_v
        lat, lon, alt = self._geo(p)
        hdg = int(math.degrees(frames.quat_to_euler_one(self._est_q())[2]) % 360 * 100) % 36000
        return M.MAVLink_global_position_int_message(
            self._time_boot_ms(), int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
            int((self._home_ned[2] - p[2]) * 1000), int(v[0] * 100), int(v[1] * 100),
            int(v[2] * 100), hdg)

    def _msg_servo_output_raw(self):
        pwm = int(1000 + 1000 * self._truth.thrust) if self.armed else 900
        return M.MAVLink_servo_output_raw_message(self._time_usec() & 0xFFFFFFFF, 0,
                                                  pwm, pwm, pwm, pwm, 0, 0, 0, 0,
                                                  0, 0, 0, 0, 0, 0, 0, 0)

    def _msg_gps_global_origin(self):
        lat, lon, alt = self.origin
        return M.MAVLink_gps_global_origin_message(int(lat * 1e7), int(lon * 1e7),
                                                   int(alt * 1000), self._time_usec())

    def _msg_vfr_hud(self):
        s = self._truth
        gs = math.hypot(s.vel[0], s.vel[1])
        hdg = int(math.degrees(s.yaw) % 360)
        return M.MAVLink_vfr_hud_message(gs, gs, hdg, int(round(s.thrust * 100)),
                                         self.origin[2] - s.pos[2] - self._err_p[2],
                                         -float(s.vel[2] + self._err_v[2]))

    def _msg_attitude_target(self):
        if not self.armed:
            return None
        s = self._truth
        return M.MAVLink_attitude_target_message(self._time_boot_ms(), 0, s.q_sp.tolist(),
                                                 *s.rate.tolist(), s.thrust)

    def _msg_position_target_local_ned(self):
        if not self.armed:
            return None
        sp, _ = self._mode_setpoint()
        s = self._truth
        pos = sp.pos
        vel = np.where(np.isnan(s.vel_sp), np.nan, s.vel_sp)
        acc = s.acc_sp
        mask = 0
        for bit, v in zip((1, 2, 4, 8, 16, 32, 64, 128, 256),
                          np.concatenate([pos, vel, acc])):
            if not math.isfinite(v):
                mask |= bit
        if not math.isfinite(sp.yaw):
            mask |= 1024
        if not math.isfinite(sp.yaw_rate):
            mask |= 2048
        return M.MAVLink_position_target_local_ned_message(
            self._time_boot_ms(), M.MAV_FRAME_LOCAL_NED, mask, *pos.tolist(), *vel.tolist(),
            *acc.tolist(), sp.yaw, sp.yaw_rate)

    def _msg_highres_imu(self):
        s = self._truth
        # Specific force in the body frame: R^T (a - g e_z).
        f_ned = s.acc - np.array([0.0, 0.0, dyn.GRAVITY])
        q_inv = s.q * np.array([1.0, -1.0, -1.0, -1.0])
        f_body = frames.quat_rotate_one(q_inv, f_ned)
        mag = frames.quat_rotate_one(q_inv, (0.21, 0.0, 0.43))
        alt = self.origin[2] - s.pos[2]
        p = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588
        return M.MAVLink_highres_imu_message(self._time_usec(), *f_body.tolist(),
                                             *s.rate.tolist(), *mag.tolist(), p, 0.0, alt,
                                             25.0, 0x1FFF, 0)

    def _msg_autopilot_version(self):
        caps = (M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION
                | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
        version = (1 << 24) | (15 << 16) | (0 << 8) | 255
        uid2 = list(struct.pack('<I', self.sysid)) + [0] * 14
        return M.MAVLink_autopilot_version_message(
            caps, version, version, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
            0x4958_5000_0000_0000 + self.sysid, uid2)

    def _msg_altitude(self):
        s = self._truth
        d = float(s.pos[2] + self._err_p[2])
        amsl = self.origin[2] - d
        return M.MAVLink_altitude_message(self._time_usec(), amsl, amsl, -d,
                                          self._home_ned[2] - d, float('nan'), float('nan'))

    def _msg_battery_status(self):
        cell = int(1000 * (3.5 + 0.7 * self._battery))
        cur = int((10.0 if self.armed else 0.5) * 100)
        return M.MAVLink_battery_status_message(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767,
            [cell] * 4 + [65535] * 6, cur, int((1 - self._battery) * 5000), -1,
            int(round(self._battery * 100)), 0, M.MAV_BATTERY_CHARGE_STATE_OK, [0] * 4, 0, 0)

    def _msg_estimator_status(self):
        flags = 0
        if self._local_position_valid():
            flags = (M.ESTIMATOR_ATTITUDE | M.ESTIMATOR_VELOCITY_HORIZ
                     | M.ESTIMATOR_VELOCITY_VERT | M.ESTIMATOR_POS_HORIZ_REL
                     | M.ESTIMATOR_POS_VERT_ABS)
            if self.gps:
                flags |= M.ESTIMATOR_POS_HORIZ_ABS
        else:
            flags = M.ESTIMATOR_ATTITUDE | M.ESTIMATOR_POS_VERT_ABS
        return M.MAVLink_estimator_status_message(self._time_usec(), flags, 0.1, 0.1, 0.1,
                                                  0.1, 0.0, 0.0, 0.5, 0.8)

    def _msg_vibration(self):
        return M.MAVLink_vibration_message(self._time_usec(), 0.01, 0.01, 0.01, 0, 0, 0)

    def _msg_home_position(self):
        lat, lon, alt = self._home_geo
        h = self._home_ned.tolist()
        return M.MAVLink_home_position_message(int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
                                               *h, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                               self._time_usec())

    def landed_state(self):
        """Return the MAV_LANDED_STATE EXTENDED_SYS_STATE reports."""
        if self._truth.landed:
            return M.MAV_LANDED_STATE_ON_GROUND
        if self.nav == 'AUTO.TAKEOFF':
            return M.MAV_LANDED_STATE_TAKEOFF
        if self.nav == 'AUTO.LAND' or (self.nav == 'AUTO.RTL'
                                       and self._mode_data.get('stage') == 3):
            return M.MAV_LANDED_STATE_LANDING
        return M.MAV_LANDED_STATE_IN_AIR

    def _msg_extended_sys_state(self):
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED,
                                                    self.landed_state())

    def _msg_odometry(self):
        s = self._truth
        p = (s.pos + self._err_p).tolist()
        v = (s.vel + self._err_v).tolist()
        nan21 = [float('nan')] * 21
        return M.MAVLink_odometry_message(self._time_usec(), M.MAV_FRAME_LOCAL_NED,
                                          M.MAV_FRAME_LOCAL_NED, *p, self._est_q().tolist(),
                                          *v, *s.rate.tolist(), nan21, nan21, 0,
                                          M.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100)

    # ------------------------------------------------------------------ incoming messages
    def _for_me(self, target_system, target_component):
        ok = (target_system in (0, self.sysid)) and (target_component in (0, self.compid))
        if not ok:
            self.stats['ignored_target'] += 1
        return ok

    def _ack(self, link, msg, command, result):
        self._send(link, M.MAVLink_command_ack_message(command, result, 0, 0,
                                                       msg.get_srcSystem(),
                                                       msg.get_srcComponent()))

    def _on_command(self, link, msg):
        if not self._for_me(msg.target_system, msg.target_component):
            return
        if msg.get_msgId() == M.MAVLINK_MSG_ID_COMMAND_INT:
            p = [msg.param1, msg.param2, msg.param3, msg.param4,
                 float('nan') if msg.x == 0x7FFFFFFF else msg.x * 1e-7,
                 float('nan') if msg.y == 0x7FFFFFFF else msg.y * 1e-7, msg.z]
        else:
            p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                 msg.param7]
        handler = _COMMANDS.get(msg.command)
        self._cmd_source = (msg.get_srcSystem(), msg.get_srcComponent())
        after = None
        if handler is None:
            result = M.MAV_RESULT_UNSUPPORTED
        else:
            try:
                out = handler(self, link, p)
            except (ValueError, OverflowError, TypeError):
                # NaN/inf where an integer is needed (e.g. a mode number): refuse, but ACK.
                self.stats['handler_errors'] += 1
                out = M.MAV_RESULT_DENIED
            result, after = out if isinstance(out, tuple) else (out, None)
        self._ack(link, msg, msg.command, result)
        if after is not None:
            after()

    def _cmd_arm(self, link, p):
        # MAVSDK sends NaN for unused parameters.
        force = math.isfinite(p[1]) and int(round(p[1])) == FORCE_ARM_MAGIC
        if p[0] == 1.0:
            if self.armed:
                return M.MAV_RESULT_ACCEPTED
            reason = None if force else self._arm_check()
            if reason is not None:
                self.statustext(M.MAV_SEVERITY_CRITICAL, f'Arming denied: {reason}')
                return M.MAV_RESULT_TEMPORARILY_REJECTED
            self._arm()
            # Commander::arm (reason command_external: the command came over MAVLink).
            self.statustext(M.MAV_SEVERITY_INFO, 'Armed by external command\t')
            return M.MAV_RESULT_ACCEPTED
        if p[0] == 0.0:
            if not self.armed:
                return M.MAV_RESULT_ACCEPTED
            if not self._truth.landed and not force:
                self.statustext(M.MAV_SEVERITY_CRITICAL, 'Disarming denied: not landed')
                return M.MAV_RESULT_TEMPORARILY_REJECTED
            self._disarm('external command')
            return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_DENIED

    def _cmd_set_mode(self, link, p):
        base = int(p[0])
        if not base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return M.MAV_RESULT_DENIED
        main, sub = int(p[1]), int(p[2])
        if main == 4 and sub == 0:
            sub = 4  # PX4: AUTO without a sub mode means Mission.
        name = _MODE_NAMES.get((main, sub))
        if name is None:
            if main == 4:
                self.statustext(M.MAV_SEVERITY_CRITICAL, 'Unsupported auto mode\t')
                return M.MAV_RESULT_TEMPORARILY_REJECTED
            return M.MAV_RESULT_DENIED
        # Commander prints the rejection of a DO_SET_MODE only for component 190.
        return self._set_mode_request(name, announce=self._cmd_source[1] == 190)

    def _cmd_takeoff(self, link, p):
        # Commander: switch to Takeoff or print the rejection; navigator sets the target.
        if not self._local_position_valid():
            self._reject_mode('AUTO.TAKEOFF')
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        lat, lon = float(p[4]), float(p[5])
        if abs(lat) > 90.0 or abs(lon) > 180.0:
            return M.MAV_RESULT_DENIED  # not a position on Earth
        self._enter_mode('AUTO.TAKEOFF', takeoff=(float(p[6]), lat, lon))
        if math.isfinite(p[3]):
            self._hold_sp = dyn.Setpoint.hold(self._hold_sp.pos, math.radians(p[3]))
        return M.MAV_RESULT_ACCEPTED

    def _cmd_land(self, link, p):
        self._enter_mode('AUTO.LAND')
        self.statustext(M.MAV_SEVERITY_INFO, 'Landing at current position\t')
        if math.isfinite(p[3]):
            self._hold_sp = dyn.Setpoint.hold(self._hold_sp.pos, math.radians(p[3]))
        return M.MAV_RESULT_ACCEPTED

    def _cmd_rtl(self, link, p):
        if not self._local_position_valid():
            self._reject_mode('AUTO.RTL')
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        self._enter_mode('AUTO.RTL')
        self.statustext(M.MAV_SEVERITY_INFO, 'Returning to launch\t')
        return M.MAV_RESULT_ACCEPTED

    def _cmd_terminate(self, link, p):
        if p[0] > 0.5:
            self.terminated = True
            self.armed = False
            self.statustext(M.MAV_SEVERITY_EMERGENCY, 'Flight termination active')
        return M.MAV_RESULT_ACCEPTED

    def _cmd_set_message_interval(self, link, p):
        msg_id, interval = int(p[0]), float(p[1])
        if msg_id not in self._builders_by_id:
            return M.MAV_RESULT_FAILED
        if interval < 0:
            link.streams[msg_id] = [None, 0.0]
        elif interval == 0:
            rate = link.defaults.get(msg_id)
            link.streams[msg_id] = [None if rate is None else 1.0 / rate, self.t]
        else:
            link.streams[msg_id] = [interval * 1e-6, self.t]
        return M.MAV_RESULT_ACCEPTED

    def _cmd_get_message_interval(self, link, p):
        msg_id = int(p[0])
        st = link.streams.get(msg_id)
        us = -1 if st is None or st[0] is None else int(round(st[0] * 1e6))
        if msg_id not in self._builders_by_id:
            us = 0
        return M.MAV_RESULT_ACCEPTED, lambda: self._send(
            link, M.MAVLink_message_interval_message(msg_id, us))

    def _cmd_request_message(self, link, p):
        msg_id = int(p[0])
        fn = self._builders_by_id.get(msg_id)
        if fn is None:
            return M.MAV_RESULT_DENIED
        msg = fn(self)
        if msg is None:
            return M.MAV_RESULT_DENIED
        return M.MAV_RESULT_ACCEPTED, lambda: self._send(link, msg)

    def _cmd_request_capabilities(self, link, p):
        if p[0] != 1.0:
            return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_ACCEPTED, lambda: self._send(link, self._msg_autopilot_version())

    def _on_set_mode(self, link, msg):
        if msg.target_system not in (0, self.sysid):
            self.stats['ignored_target'] += 1
            return
        main, sub = (msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF
        p = [float(msg.base_mode), float(main), float(sub)] + [0.0] * 4
        self._cmd_source = (msg.get_srcSystem(), msg.get_srcComponent())
        result = self._cmd_set_mode(link, p)
        self._ack(link, msg, M.MAV_CMD_DO_SET_MODE, result)

    # -- offboard setpoints
    def _accept_setpoint(self, sp):
        vals = np.concatenate([sp.pos, sp.vel, sp.acc, [sp.yaw, sp.yaw_rate]])
        if np.any(np.isinf(vals)) or not np.any(np.isfinite(vals[:9])):
            # Nothing to control, or an infinite field PX4 would also drop.
            self.stats['rejected_setpoints'] += 1
            return
        if self.t - self._sp_last >= _SP_GAP_S:
            self._sp_stream_start = self.t
        self._sp_last = self.t
        self._sp_received = sp
        if self.nav == 'OFFBOARD':
            self._offboard_sp = sp

    def _on_position_target_local(self, link, msg):
        if not self._for_me(msg.target_system, msg.target_component):
            return
        mask = msg.type_mask
        frame = msg.coordinate_frame
        if mask & 512 or frame not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_NED):
            self.stats['rejected_setpoints'] += 1
            self.statustext(M.MAV_SEVERITY_CRITICAL, 'SET_POSITION_TARGET_LOCAL_NED: '
                                                     f'unsupported frame {frame}'
                            if not mask & 512 else 'SET_POSITION_TARGET: force unsupported')
            return
        pos, vel, acc, yaw, yaw_rate = _unmask(mask, (msg.x, msg.y, msg.z),
                                               (msg.vx, msg.vy, msg.vz),
                                               (msg.afx, msg.afy, msg.afz), msg.yaw,
                                               msg.yaw_rate)
        if frame == M.MAV_FRAME_BODY_NED:
            if np.any(np.isfinite(pos)):
                self.stats['rejected_setpoints'] += 1
                return
            q = self._est_q()
            vel = frames.quat_rotate(q, np.nan_to_num(vel)) * np.where(np.isnan(vel), np.nan,
                                                                       1.0)
            acc = frames.quat_rotate(q, np.nan_to_num(acc)) * np.where(np.isnan(acc), np.nan,
                                                                       1.0)
        self._accept_setpoint(dyn.Setpoint(pos=pos, vel=vel, acc=acc, yaw=yaw,
                                           yaw_rate=yaw_rate))

    def _on_position_target_global(self, link, msg):
        if not self._for_me(msg.target_system, msg.target_component):
            return
        frame = msg.coordinate_frame
        if frame not in (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                         M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, M.MAV_FRAME_GLOBAL,
                         M.MAV_FRAME_GLOBAL_RELATIVE_ALT) or msg.type_mask & 512:
            self.stats['rejected_setpoints'] += 1
            return
        alt = msg.alt
        if frame != M.MAV_FRAME_GLOBAL_INT and frame != M.MAV_FRAME_GLOBAL:
            alt = self._home_geo[2] + alt
        ned = frames.geodetic_to_ned(msg.lat_int * 1e-7, msg.lon_int * 1e-7, alt,
                                     *self.origin)
        pos, vel, acc, yaw, yaw_rate = _unmask(msg.type_mask, ned, (msg.vx, msg.vy, msg.vz),
                                               (msg.afx, msg.afy, msg.afz), msg.yaw,
                                               msg.yaw_rate)
        self._accept_setpoint(dyn.Setpoint(pos=pos, vel=vel, acc=acc, yaw=yaw,
                                           yaw_rate=yaw_rate))

    def _on_attitude_target(self, link, msg):
        if not self._for_me(msg.target_system, msg.target_component):
            return
        if msg.type_mask & 128:
            self.stats['rejected_setpoints'] += 1
            return
        q = np.asarray(msg.q, dtype=float)
        n = np.linalg.norm(q)
        if not np.isfinite(n) or n < 1e-6:
            self.stats['rejected_setpoints'] += 1
            return
        q = q / n
        thrust = self.ctrl.thr_hover if msg.type_mask & 64 else float(msg.thrust)
        f = frames.quat_rotate(q, np.array([0.0, 0.0, -thrust * dyn.GRAVITY
                                            / self.ctrl.thr_hover]))
        acc = f + np.array([0.0, 0.0, dyn.GRAVITY])
        self._accept_setpoint(dyn.Setpoint(acc=acc, yaw=float(frames.quat_yaw(q))))

    # -- vision / mocap
    def _on_vision_position(self, link, msg):
        self._fuse_vision('vision', np.array([msg.x, msg.y, msg.z]), None, msg.yaw)

    def _on_mocap(self, link, msg):
        if not self.fuse_mocap:
            self.stats['mocap_ignored'] += 1
            return
        q = np.asarray(msg.q, dtype=float)
        yaw = float(frames.quat_yaw(q)) if np.linalg.norm(q) > 0.5 else None
        self._fuse_vision('mocap', np.array([msg.x, msg.y, msg.z]), None, yaw)

    def _on_odometry(self, link, msg):
        et = msg.estimator_type
        if et == M.MAV_ESTIMATOR_TYPE_MOCAP:
            if not self.fuse_mocap:
                self.stats['mocap_ignored'] += 1
                return
        elif et not in (M.MAV_ESTIMATOR_TYPE_VISION, M.MAV_ESTIMATOR_TYPE_VIO,
                        M.MAV_ESTIMATOR_TYPE_UNKNOWN, M.MAV_ESTIMATOR_TYPE_NAIVE):
            return
        pos = np.array([msg.x, msg.y, msg.z], dtype=float)
        q = np.asarray(msg.q, dtype=float)
        qok = np.all(np.isfinite(q)) and np.linalg.norm(q) > 0.5
        if msg.frame_id in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_FRD):
            q_ned = q if qok else None
        elif msg.frame_id in (M.MAV_FRAME_LOCAL_ENU, M.MAV_FRAME_LOCAL_FLU):
            pos = frames.enu_to_ned(pos)
            q_ned = frames.quat_enu_flu_to_ned_frd(q / np.linalg.norm(q)) if qok else None
        else:
            return
        vel = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
        cf = msg.child_frame_id
        if cf in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_FRD):
            pass
        elif cf in (M.MAV_FRAME_LOCAL_ENU, M.MAV_FRAME_LOCAL_FLU):
            vel = frames.enu_to_ned(vel)
        elif cf in (M.MAV_FRAME_BODY_FRD, M.MAV_FRAME_BODY_NED) and q_ned is not None:
            vel = frames.quat_rotate(q_ned, vel)
        else:
            vel = None
        yaw = float(frames.quat_yaw(q_ned)) if q_ned is not None else None
        self._fuse_vision('mocap' if et == M.MAV_ESTIMATOR_TYPE_MOCAP else 'vision', pos,
                          vel, yaw)

    # -- parameters
    def _param_msg(self, name):
        ptype, value = self.params[name]
        return M.MAVLink_param_value_message(name.encode(), _encode_param(ptype, value), ptype,
                                             len(self._param_names),
                                             self._param_names.index(name))

    def param_hash(self):
        """Return the ``_HASH_CHECK`` value: CRC32 over every name and value."""
        crc = 0
        for name in self._param_names:
            ptype, value = self.params[name]
            crc = zlib.crc32(name.encode(), crc)
            crc = zlib.crc32(struct.pack('<f', _encode_param(ptype, value)), crc)
        return crc

    def _on_param_request_list(self, link, msg):
        if not self._for_me(msg.target_system, msg.target_component):
            return
        for name in self._param_names:
            self._send(link, self._param_msg(name))

    def _on_param_request_read(self, link, msg):
        if not self._for_me(msg.target_system, msg.target_component):
            return
        if msg.param_index >= 0:
            if msg.param_index < len(self._param_names):
                self._send(link, self._param_msg(self._param_names[msg.param_index]))
            return
        name = _param_id(msg.param_id)
        if name == '_HASH_CHECK':
            value = struct.unpack('<f', struct.pack('<I', self.param_hash()))[0]
            # param_index is a uint16 on the wire: PX4's -1 arrives as 65535.
            self._send(link, M.MAVLink_param_value_message(b'_HASH_CHECK', value, _UINT32,
                                                           len(self._param_names), 65535))
        elif name in self.params:
            self._send(link, self._param_msg(name))

    def _on_param_set(self, link, msg):
        if not self._for_me(msg.target_system, msg.target_component):
            return
        name = _param_id(msg.param_id)
        if name not in self.params:
            self.statustext(M.MAV_SEVERITY_WARNING, f'unknown param: {name}')
            return
        ptype = self.params[name][0]
        value = _decode_param(ptype, msg.param_value)
        if not math.isfinite(value):
            self._send(link, self._param_msg(name))
            return
        old = self.params[name][1]
        self.params[name][1] = value
        if name in dyn.PX4_PARAM_FIELDS:
            try:
                self.ctrl = dyn.ControllerParams.from_px4(self._param_values())
            except ValueError:
                # The model cannot fly this value: keep the old one and echo it back.
                self.params[name][1] = old
        self._send_all(self._param_msg(name))

    # -- misc
    def _on_ping(self, link, msg):
        if msg.target_system == 0 and msg.target_component == 0:
            self._send(link, M.MAVLink_ping_message(msg.time_usec, msg.seq,
                                                    msg.get_srcSystem(),
                                                    msg.get_srcComponent()))

    def _on_timesync(self, link, msg):
        if msg.tc1 == 0:
            self._send(link, M.MAVLink_timesync_message(int(self.t * 1e9), msg.ts1))

    def _on_mission_request_list(self, link, msg):
        if not self._for_me(msg.target_system, msg.target_component):
            return
        self._send(link, M.MAVLink_mission_count_message(msg.get_srcSystem(),
                                                         msg.get_srcComponent(), 0,
                                                         msg.mission_type))

    # -- MAVLink FTP (PX4 src/modules/mavlink/mavlink_ftp.cpp, one session per link)
    def param_pck(self, path=_PARAM_PCK_PATH):
        """
        Return the bytes PX4 would serve for ``@PARAM/param.pck[?start=&count=&withdefaults=]``.

        Raises ValueError for another path or a query PX4 refuses (start past the end,
        count >= 65535, withdefaults not 0/1).
        """
        query = _parse_param_pck_query(path)
        if query is None:
            raise ValueError(f'{path!r} is not {_PARAM_PCK_PATH}[?start=&count=&withdefaults=]')
        start, count, with_defaults = query
        if with_defaults > 1:
            raise ValueError(f'param.pck: withdefaults must be 0 or 1, got {with_defaults}')
        return param_pck(self._param_names, self.params, start=start, count=count,
                         defaults=self._param_defaults if with_defaults else None)

    def _ftp_reply(self, link, dest, seq, session, opcode, req_opcode, offset, data=b'',
                   burst_complete=0):
        payload = _ftp_payload(seq, session, opcode, req_opcode, offset, data, burst_complete)
        srv = link.ftp
        if len(data) <= 4 and not (opcode == FTP_OP['Nak']
                                   and data[:1] == bytes([FTP_ERR['NoSessionsAvailable']])):
            # PX4 keeps its last small reply and resends it when the request is repeated.
            srv.last_reply = (seq & 0xFFFF, dest, payload)
        self._send(link, M.MAVLink_file_transfer_protocol_message(0, dest[0], dest[1],
                                                                  payload))

    def _on_file_transfer_protocol(self, link, msg):
        """
        Serve MAVLink FTP as PX4 main's ``MavlinkFTP`` (``src/modules/mavlink/mavlink_ftp.cpp``).

        The only file is the virtual ``@PARAM/param.pck`` (read-only here; PX4 also accepts
        an upload): Open/Read/Burst/Terminate/Reset work as in PX4, with up to three
        sessions per link whose ids the server allocates and which belong to the client
        that opened them. Every other request gets PX4's NAK at once: FileNotFound for
        other paths, FileProtected for writes (PX4 allows them only below its storage
        directory, which the simulator does not have), UnknownCommand for unknown opcodes.
        """
        if not self._for_me(msg.target_system, msg.target_component):
            return
        raw = bytes(msg.payload)
        seq, sid, opcode, size, _, _, _, offset = _FTP_HDR.unpack_from(raw)
        client = (msg.get_srcSystem(), msg.get_srcComponent())
        srv = link.ftp
        self.stats['ftp_requests'] += 1
        if self.t - srv.last_request_t > _FTP_IDLE_CLOSE_S and srv.sessions:
            srv.close()
        srv.last_request_t = self.t

        def reply(err, data=b'', reply_sid=sid, err_no=None):
            if err == 'None':
                self._ftp_reply(link, client, seq + 1, reply_sid, FTP_OP['Ack'], opcode, offset,
                                data)
                return
            self.stats['ftp_naks'] += 1
            body = bytes([FTP_ERR[err]]) if err_no is None else bytes([FTP_ERR[err], err_no])
            self._ftp_reply(link, client, seq + 1, sid, FTP_OP['Nak'], opcode, offset, body)

        if size > FTP_MAX_DATA:
            return reply('InvalidDataSize')
        last = srv.last_reply
        if last is not None and last[0] == (seq + 1) & 0xFFFF and last[1] == client:
            self._send(link, M.MAVLink_file_transfer_protocol_message(0, client[0], client[1],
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
            if _parse_param_pck_query(path) is None:
                return reply('FileNotFound')
            try:
                pck = self.param_pck(path)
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
            self._ftp_burst(link, ses, seq + 1, offset, size or FTP_MAX_DATA)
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

    def _ftp_burst(self, link, ses, seq, offset, block):
        """Stream a burst as PX4's ``MavlinkFTP::send``: ACK data packets, then NAK EOF."""
        while True:
            chunk = ses.data[offset:offset + block]
            if not chunk:
                self.stats['ftp_naks'] += 1
                self._ftp_reply(link, ses.owner, seq, ses.id, FTP_OP['Nak'],
                                FTP_OP['BurstReadFile'], offset, bytes([FTP_ERR['EOF']]),
                                burst_complete=1)
                return
            self._ftp_reply(link, ses.owner, seq, ses.id, FTP_OP['Ack'],
                            FTP_OP['BurstReadFile'], offset, chunk)
            seq += 1
            offset += len(chunk)

    def _on_setup_signing(self, link, msg):
        if not self._for_me(msg.target_system, msg.target_component):
            return
        from ..mavlink.link import setup_signing

        key = bytes(msg.secret_key)
        for lk in self.links:
            setup_signing(lk.codec.mav, key, link_id=self.links.index(lk),
                          timestamp=msg.initial_timestamp or None)


def _yaw_q(yaw):
    return np.array([math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)])


def _unmask(mask, pos, vel, acc, yaw, yaw_rate):
    """Apply SET_POSITION_TARGET type_mask ignore bits: ignored fields become NaN."""
    vals = np.array(list(pos) + list(vel) + list(acc), dtype=float)
    bits = np.array([1, 2, 4, 8, 16, 32, 64, 128, 256])
    vals = np.where(mask & bits, np.nan, vals)
    yaw = float('nan') if mask & 1024 else float(yaw)
    yaw_rate = float('nan') if mask & 2048 else float(yaw_rate)
    return vals[:3], vals[3:6], vals[6:], yaw, yaw_rate


def _param_id(raw):
    if isinstance(raw, bytes):
        raw = raw.decode('ascii', 'replace')
    return raw.split('\x00', 1)[0]


def _encode_param(ptype, value):
    """PX4 encodes integers bytewise in PARAM_VALUE.param_value."""
    if ptype == _INT32:
        return struct.unpack('<f', struct.pack('<i', int(value)))[0]
    return float(value)


def _decode_param(ptype, raw):
    if ptype == _INT32:
        return float(struct.unpack('<i', struct.pack('<f', raw))[0])
    return float(raw)


_MODE_NAMES = {v: k for k, v in PX4_MODES.items()}

_COMMANDS = {
    M.MAV_CMD_COMPONENT_ARM_DISARM: SimVehicle._cmd_arm,
    M.MAV_CMD_DO_SET_MODE: SimVehicle._cmd_set_mode,
    M.MAV_CMD_NAV_TAKEOFF: SimVehicle._cmd_takeoff,
    M.MAV_CMD_NAV_LAND: SimVehicle._cmd_land,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: SimVehicle._cmd_rtl,
    M.MAV_CMD_DO_FLIGHTTERMINATION: SimVehicle._cmd_terminate,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: SimVehicle._cmd_set_message_interval,
    M.MAV_CMD_GET_MESSAGE_INTERVAL: SimVehicle._cmd_get_message_interval,
    M.MAV_CMD_REQUEST_MESSAGE: SimVehicle._cmd_request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: SimVehicle._cmd_request_capabilities,
}

SimVehicle._handlers = {
    M.MAVLINK_MSG_ID_COMMAND_LONG: SimVehicle._on_command,
    M.MAVLINK_MSG_ID_COMMAND_INT: SimVehicle._on_command,
    M.MAVLINK_MSG_ID_SET_MODE: SimVehicle._on_set_mode,
    M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: SimVehicle._on_position_target_local,
    M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT: SimVehicle._on_position_target_global,
    M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET: SimVehicle._on_attitude_target,
    M.MAVLINK_MSG_ID_VISION_POSITION_ESTIMATE: SimVehicle._on_vision_position,
    M.MAVLINK_MSG_ID_ATT_POS_MOCAP: SimVehicle._on_mocap,
    M.MAVLINK_MSG_ID_ODOMETRY: SimVehicle._on_odometry,
    M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: SimVehicle._on_param_request_list,
    M.MAVLINK_MSG_ID_PARAM_REQUEST_READ: SimVehicle._on_param_request_read,
    M.MAVLINK_MSG_ID_PARAM_SET: SimVehicle._on_param_set,
    M.MAVLINK_MSG_ID_PING: SimVehicle._on_ping,
    M.MAVLINK_MSG_ID_TIMESYNC: SimVehicle._on_timesync,
    M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: SimVehicle._on_mission_request_list,
    M.MAVLINK_MSG_ID_SETUP_SIGNING: SimVehicle._on_setup_signing,
    M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: SimVehicle._on_file_transfer_protocol,
}


def _run_loop(vehicles, speedup, stop, duration_s, *, lockstep=False, on_advance=None):
    """
    Drive vehicles on one thread: a selector for the sockets, a deadline for the ticks.

    ``on_advance()``, if given, is called after every pass that advanced the simulated
    clock (the shared-state copy of :mod:`~infopath_ros.sitl.fleet_process`).
    """
    sel = selectors.DefaultSelector()
    for v in vehicles:
        for link in v.links:
            sel.register(link.sock, selectors.EVENT_READ, (v, link))
    try:
        t0_wall = time.monotonic()
        t0_sim = min(v.t for v in vehicles)
        dt = min(v.dt for v in vehicles)
        last_due = None
        while not stop.is_set():
            if lockstep:
                for v in vehicles:
                    v.poll()
                    v._tick()
                if on_advance is not None:
                    on_advance()
                now_sim = t0_sim + min(v.t - t0_sim for v in vehicles)
                if duration_s is not None and now_sim - t0_sim >= duration_s:
                    break
                continue
            now_sim = t0_sim + (time.monotonic() - t0_wall) * speedup
            if duration_s is not None and now_sim - t0_sim >= duration_s:
                for v in vehicles:
                    v.advance_to(t0_sim + duration_s)
                break
            for v in vehicles:
                if now_sim - v.t > 0.5:
                    # Far behind (CPU starved): skip ahead instead of a catch-up burst.
                    v.stats['overruns'] += 1
                    v.t = now_sim - dt
                v.advance_to(now_sim)
            next_due = min(v.t + v.dt for v in vehicles)
            if on_advance is not None and next_due != last_due:
                last_due = next_due
                on_advance()
            timeout = max(0.0, (next_due - now_sim) / speedup)
            for key, _ in sel.select(min(timeout, 0.1)):
                veh, link = key.data
                veh._drain(link)
    finally:
        sel.close()


class SimFleet(_BackgroundRunner):
    """
    Several :class:`SimVehicle` instances driven by one thread.

    Parameters
    ----------
    n : int
        Number of vehicles; instances ``first_instance .. first_instance + n - 1``.
    first_instance : int
        Instance number of the first vehicle.
    lockstep : bool
        Time moves only in :meth:`step` (or as fast as possible in :meth:`run`).
    speedup : float
        Real-time factor.
    **vehicle_kwargs
        Passed to every :class:`SimVehicle` (per-vehicle port overrides are refused when
        ``n > 1``).

    """

    def __init__(self, n, *, first_instance=0, lockstep=False, speedup=1.0,
                 **vehicle_kwargs):
        n = int(n)
        if n < 1:
            raise ConfigError('instances', n, 'must be >= 1')
        if n > 1:
            for k in ('api_port', 'gcs_port'):
                if vehicle_kwargs.get(k) not in (None, 0):
                    raise ConfigError(k, vehicle_kwargs[k], 'a fixed port needs n == 1')
        self.lockstep = bool(lockstep)
        self.speedup = float(speedup)
        self.vehicles = []
        try:
            for i in range(n):
                self.vehicles.append(SimVehicle(first_instance + i, lockstep=lockstep,
                                                speedup=speedup, **vehicle_kwargs))
        except Exception:
            self.close()
            raise
        self._thread = None
        self._stop = threading.Event()

    def __len__(self):
        return len(self.vehicles)

    def __getitem__(self, i):
        return self.vehicles[i]

    def step(self, duration_s):
        """Advance every vehicle by ``duration_s`` of simulated time, tick by tick."""
        self._refuse_while_running()
        dt = min(v.dt for v in self.vehicles)
        for _ in range(max(1, int(round(float(duration_s) / dt)))):
            for v in self.vehicles:
                v.poll()
                v._tick()
        for v in self.vehicles:
            v.poll()

    def run(self, duration_s=None, stop_event=None):
        """
        Run on the calling thread until ``duration_s`` of simulated time or ``stop_event``.

        In lockstep mode time runs as fast as the CPU allows.
        """
        _run_loop(self.vehicles, self.speedup, stop_event or self._stop, duration_s,
                  lockstep=self.lockstep)

    _thread_name = 'sitl-fleet'

    def _loop(self):
        self.run()

    def close(self):
        """Stop and close every vehicle."""
        self.stop()
        for v in self.vehicles:
            v.close()
