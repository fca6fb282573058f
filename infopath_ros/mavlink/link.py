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
The package's only door to pymavlink: connection strings, a pure-bytes codec, signing.

* :func:`parse_connection_string` / :func:`open_link`: ``udpin:HOST:PORT`` (listen),
  ``udpout:HOST:PORT`` (send first), ``serial:DEVICE[:BAUD]``; the MAVSDK spellings
  ``udpin://HOST:PORT``, ``udpout://HOST:PORT``, ``serial://DEVICE[:BAUD]`` and the
  deprecated ``udp://[HOST]:PORT`` (= ``udpin``) are accepted too.
* :class:`Codec`: MAVLink 2 (``common`` dialect) ``pack(msg) -> bytes`` and
  ``parse_buffer(data) -> [msg, ...]`` without sockets; malformed input is counted, never
  raised.
* :func:`load_signing_key` / :func:`setup_signing`: MAVLink 2 message signing
  (PX4_MAVLINK.md §4) from a 32-byte key file.
* PX4 custom modes (PX4_MAVLINK.md §2): :data:`PX4_MODES`, :func:`px4_custom_mode`,
  :func:`px4_mode_name`.

Frames: MAVLink carries PX4's NED/FRD; convert with :mod:`infopath_ros.core.frames`.
"""

from dataclasses import dataclass
import os
import re
import time

from pymavlink.dialects.v20 import common as mavlink

__all__ = ['mavlink', 'LinkSpec', 'parse_connection_string', 'open_link', 'Codec',
           'load_signing_key', 'setup_signing', 'signing_timestamp', 'PX4_MODES',
           'px4_custom_mode', 'px4_mode_name', 'px4_mode_from_custom',
           'PX4_ONBOARD_STREAMS']

#: PX4 ``main_mode``/``sub_mode`` pairs (``px4_custom_mode.h``) by the name QGC shows.
PX4_MODES = {
    'MANUAL': (1, 0), 'ALTCTL': (2, 0), 'POSCTL': (3, 0), 'POSCTL.ORBIT': (3, 1),
    'AUTO.READY': (4, 1), 'AUTO.TAKEOFF': (4, 2), 'AUTO.LOITER': (4, 3),
    'AUTO.MISSION': (4, 4), 'AUTO.RTL': (4, 5), 'AUTO.LAND': (4, 6),
    'AUTO.FOLLOW_TARGET': (4, 8), 'AUTO.PRECLAND': (4, 9), 'AUTO.VTOL_TAKEOFF': (4, 10),
    'ACRO': (5, 0), 'OFFBOARD': (6, 0), 'STABILIZED': (7, 0),
}
_MODE_BY_PAIR = {v: k for k, v in PX4_MODES.items()}

#: The messages PX4 streams by default on its onboard (API) link, 14580+i
#: (``configure_streams_to_default()``, PX4_MAVLINK.md section 3), those of pymavlink's
#: common dialect. A companion computer switches off what it does not read with
#: ``MAV_CMD_SET_MESSAGE_INTERVAL(id, -1)``, as MAVROS and MAVSDK set the rates of theirs.
PX4_ONBOARD_STREAMS = (
    'TIMESYNC', 'CAMERA_TRIGGER', 'HIGHRES_IMU', 'LOCAL_POSITION_NED', 'ATTITUDE',
    'ALTITUDE', 'DISTANCE_SENSOR', 'MOUNT_ORIENTATION', 'OBSTACLE_DISTANCE', 'ODOMETRY',
    'ADSB_VEHICLE', 'ATTITUDE_QUATERNION', 'ATTITUDE_TARGET', 'BATTERY_STATUS',
    'EFI_STATUS', 'ESTIMATOR_STATUS', 'EXTENDED_SYS_STATE', 'GIMBAL_DEVICE_ATTITUDE_STATUS',
    'GIMBAL_MANAGER_STATUS', 'GIMBAL_DEVICE_SET_ATTITUDE', 'GLOBAL_POSITION_INT',
    'GPS2_RAW', 'GPS_GLOBAL_ORIGIN', 'GPS_RAW_INT', 'GPS_STATUS', 'HOME_POSITION',
    'HYGROMETER_SENSOR', 'NAV_CONTROLLER_OUTPUT', 'OPEN_DRONE_ID_LOCATION',
    'OPTICAL_FLOW_RAD', 'ORBIT_EXECUTION_STATUS', 'PING', 'POSITION_TARGET_GLOBAL_INT',
    'POSITION_TARGET_LOCAL_NED', 'RAW_RPM', 'RC_CHANNELS', 'SCALED_PRESSURE',
    'SERVO_OUTPUT_RAW', 'SYS_STATUS', 'SYSTEM_TIME', 'VFR_HUD', 'VIBRATION', 'WIND_COV',
    'DEBUG', 'DEBUG_VECT', 'NAMED_VALUE_FLOAT',
)

# 2015-01-01T00:00:00Z, the signing epoch, in Unix seconds.
_SIGNING_EPOCH_S = 1420070400


def px4_custom_mode(main_mode, sub_mode=0):
    """
    Pack a PX4 mode into HEARTBEAT.custom_mode: ``(main << 16) | (sub << 24)``.

    Parameters
    ----------
    main_mode, sub_mode : int
        PX4 ``main_mode`` (1..) and ``sub_mode`` (0..255).

    Returns
    -------
    int

    """
    main_mode, sub_mode = int(main_mode), int(sub_mode)
    if not (0 <= main_mode <= 255 and 0 <= sub_mode <= 255):
        raise ValueError(f'main_mode and sub_mode must be bytes, got {main_mode}, {sub_mode}')
    return (main_mode << 16) | (sub_mode << 24)


def px4_mode_from_custom(custom_mode):
    """Return ``(main_mode, sub_mode)`` of a HEARTBEAT.custom_mode."""
    c = int(custom_mode)
    return (c >> 16) & 0xFF, (c >> 24) & 0xFF


def px4_mode_name(custom_mode):
    """Return the PX4 mode name of a custom_mode (e.g. ``'OFFBOARD'``), or ``None``."""
    main, sub = px4_mode_from_custom(custom_mode)
    return _MODE_BY_PAIR.get((main, sub), _MODE_BY_PAIR.get((main, 0)) if main != 4 else None)


@dataclass(frozen=True)
class LinkSpec:
    """
    A parsed connection string.

    Parameters
    ----------
    kind : {'udpin', 'udpout', 'serial'}
        ``udpin`` listens on ``host:port``; ``udpout`` sends to ``host:port`` first.
    host : str
        Address (UDP), ``''`` for serial.
    port : int
        UDP port, 0 for serial.
    device : str
        Serial device path, ``''`` for UDP.
    baud : int
        Serial baud rate (57600 when omitted), 0 for UDP.

    """

    kind: str
    host: str = ''
    port: int = 0
    device: str = ''
    baud: int = 0

    def pymavlink_url(self):
        """Return the string ``mavutil.mavlink_connection`` understands."""
        if self.kind == 'serial':
            return self.device
        return f'{self.kind}:{self.host}:{self.port}'


_UDP_RE = re.compile(r'^(udpin|udpout|udp)(?:://|:)(\[[^\]]*\]|[^:/]*):(\d+)$')


def parse_connection_string(url):
    """
    Parse a pymavlink- or MAVSDK-style connection string.

    Parameters
    ----------
    url : str
        e.g. ``'udpin:127.0.0.1:14540'``, ``'udpout://127.0.0.1:14580'``,
        ``'udp://:14540'`` (listen on all interfaces), ``'serial:/dev/ttyACM0:921600'``.

    Returns
    -------
    LinkSpec

    Raises
    ------
    ValueError
        If the string is not one of the accepted forms (the message quotes it).

    """
    if not isinstance(url, str):
        raise ValueError(f'connection string must be a str, got {url!r}')
    s = url.strip()
    m = _UDP_RE.match(s)
    if m:
        kind, host, port = m.group(1), m.group(2).strip('[]'), int(m.group(3))
        if not 0 <= port <= 65535:
            raise ValueError(f'connection string {url!r}: port {port} out of range')
        if kind == 'udp':
            kind = 'udpin'
        if not host:
            if kind == 'udpout':
                raise ValueError(f'connection string {url!r}: udpout needs a host')
            host = '0.0.0.0'
        return LinkSpec(kind=kind, host=host, port=port)
    for prefix in ('serial://', 'serial:'):
        if s.startswith(prefix):
            rest = s[len(prefix):]
            dev, sep, baud = rest.rpartition(':')
            if not sep or not baud.isdigit():
                dev, baud = rest, '57600'
            if not dev:
                raise ValueError(f'connection string {url!r}: no serial device')
            return LinkSpec(kind='serial', device=dev, baud=int(baud))
    raise ValueError(f'connection string {url!r} is not udpin:HOST:PORT, udpout:HOST:PORT '
                     'or serial:DEVICE[:BAUD]')


def open_link(url, *, source_system=255, source_component=190, signing_key=None,
              link_id=0, **kwargs):
    """
    Open a pymavlink connection (MAVLink 2, ``common`` dialect) from a connection string.

    Parameters
    ----------
    url : str
        See :func:`parse_connection_string`.
    source_system, source_component : int
        Our ids (255/190 = a ground station, as MAVSDK and QGC use).
    signing_key : bytes, optional
        32-byte MAVLink 2 signing key.
    link_id : int
        Signing link id.
    **kwargs
        Passed to ``mavutil.mavlink_connection``.

    Returns
    -------
    pymavlink.mavutil.mavfile

    """
    spec = parse_connection_string(url)
    # mavutil picks v1/v2 from this variable when the dialect is loaded.
    os.environ['MAVLINK20'] = '1'
    from pymavlink import mavutil

    mavutil.set_dialect('common')
    if spec.kind == 'serial':
        kwargs.setdefault('baud', spec.baud)
    conn = mavutil.mavlink_connection(spec.pymavlink_url(), source_system=source_system,
                                      source_component=source_component, **kwargs)
    if signing_key is not None:
        setup_signing(conn.mav, signing_key, link_id=link_id)
    return conn


def signing_timestamp(now_s=None):
    """Return a MAVLink signing timestamp (10 us units since 2015-01-01 UTC)."""
    t = time.time() if now_s is None else float(now_s)
    return int((t - _SIGNING_EPOCH_S) * 1e5)


def load_signing_key(path):
    """
    Read a 32-byte MAVLink 2 signing key from a file.

    The file holds either the 32 raw bytes or 64 hexadecimal digits (whitespace ignored).

    Parameters
    ----------
    path : str or os.PathLike
        Key file.

    Returns
    -------
    bytes

    Raises
    ------
    ValueError
        If the file is neither form.

    """
    with open(path, 'rb') as f:
        data = f.read()
    if len(data) == 32:
        return data
    text = re.sub(rb'\s+', b'', data)
    if len(text) == 64 and re.fullmatch(rb'[0-9a-fA-F]{64}', text):
        return bytes.fromhex(text.decode('ascii'))
    raise ValueError(f'signing key file {os.fspath(path)!r} must hold 32 raw bytes or 64 hex '
                     f'digits, got {len(data)} bytes')


def setup_signing(mav, key, *, link_id=0, sign_outgoing=True, allow_unsigned_ids=(0,),
                  timestamp=None):
    """
    Enable MAVLink 2 signing on a pymavlink ``MAVLink`` object.

    Parameters
    ----------
    mav : pymavlink MAVLink
        The protocol object (``conn.mav`` or :attr:`Codec.mav`).
    key : bytes
        32-byte secret key; all zero bytes disable signing (PX4_MAVLINK.md §4).
    link_id : int
        Our link id (0..255).
    sign_outgoing : bool
        Sign what we send.
    allow_unsigned_ids : iterable of int
        Message ids accepted unsigned (PX4's safety allow-list idea; HEARTBEAT by default).
    timestamp : int, optional
        Initial timestamp (10 us since 2015); defaults to now.

    """
    key = bytes(key)
    if len(key) != 32:
        raise ValueError(f'signing key must be 32 bytes, got {len(key)}')
    if not 0 <= int(link_id) <= 255:
        raise ValueError(f'link_id must be 0..255, got {link_id}')
    if key == bytes(32):
        mav.signing.secret_key = None
        mav.signing.sign_outgoing = False
        mav.signing.allow_unsigned_callback = None
        return
    allowed = frozenset(int(i) for i in allow_unsigned_ids)
    mav.signing.secret_key = key
    mav.signing.link_id = int(link_id)
    mav.signing.timestamp = signing_timestamp() if timestamp is None else int(timestamp)
    mav.signing.sign_outgoing = bool(sign_outgoing)
    mav.signing.allow_unsigned_callback = lambda _mav, msg_id: msg_id in allowed


class Codec:
    """
    MAVLink 2 encoder/decoder over bytes (no sockets, no files).

    Each instance keeps its own sequence number and parser, like one MAVLink channel.
    UDP carries whole frames, so :meth:`parse_buffer` discards a trailing partial frame
    at the end of each call (a truncated datagram cannot swallow the next one).

    Parameters
    ----------
    system_id, component_id : int
        Source ids of what :meth:`pack` produces.
    signing_key : bytes, optional
        32-byte key: sign outgoing frames and reject unsigned incoming ones (except the
        ids in ``allow_unsigned_ids``).
    link_id : int
        Signing link id.
    allow_unsigned_ids : iterable of int
        See :func:`setup_signing`.

    Attributes
    ----------
    bad_count : int
        Malformed frames and garbage runs seen by :meth:`parse_buffer`.
    good_count : int
        Messages decoded.

    """

    def __init__(self, system_id, component_id, *, signing_key=None, link_id=0,
                 allow_unsigned_ids=(0,)):
        if not (0 <= int(system_id) <= 255 and 0 <= int(component_id) <= 255):
            raise ValueError(f'system_id/component_id must be 0..255, got '
                             f'{system_id}/{component_id}')
        self.mav = mavlink.MAVLink(None, srcSystem=int(system_id),
                                   srcComponent=int(component_id))
        self.mav.robust_parsing = True
        if signing_key is not None:
            setup_signing(self.mav, signing_key, link_id=link_id,
                          allow_unsigned_ids=allow_unsigned_ids)
        self.bad_count = 0
        self.good_count = 0

    @property
    def system_id(self):
        """Return the source system id."""
        return self.mav.srcSystem

    def pack(self, msg):
        """
        Encode a message (e.g. ``mavlink.MAVLink_heartbeat_message(...)``) as one frame.

        Parameters
        ----------
        msg : pymavlink MAVLink_message

        Returns
        -------
        bytes

        """
        data = bytes(msg.pack(self.mav))
        # pymavlink advances the sequence only in send(); a channel counts every frame.
        self.mav.seq = (self.mav.seq + 1) % 256
        return data

    def reset_parser(self):
        """Forget any partial frame."""
        m = self.mav
        m.buf = bytearray()
        m.buf_index = 0
        m.expected_length = mavlink.HEADER_LEN_V1 + 2
        m.have_prefix_error = False

    def parse_buffer(self, data):
        """
        Decode every complete valid frame in ``data``.

        Parameters
        ----------
        data : bytes-like

        Returns
        -------
        list of pymavlink MAVLink_message
            Valid messages, in order; bad CRCs, unknown ids, bad signatures, garbage and
            truncated frames are counted in :attr:`bad_count` instead.

        """
        out = []
        try:
            msgs = self.mav.parse_buffer(bytes(data)) or []
        except Exception:  # pymavlink raises assorted errors on hostile input.
            self.bad_count += 1
            msgs = []
        for m in msgs:
            if isinstance(m, mavlink.MAVLink_bad_data) or m.get_type() == 'BAD_DATA':
                self.bad_count += 1
            else:
                out.append(m)
        if self.mav.buf_len() > 0:
            self.bad_count += 1
        self.reset_parser()
        self.good_count += len(out)
        return out
