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
The parameter server of a simulated PX4 vehicle (PX4_MAVLINK.md §4) and ``param.pck``.

:class:`ParamServer` holds the vehicle's PX4 parameters and answers the MAVLink
parameter protocol: PARAM_REQUEST_LIST, PARAM_REQUEST_READ (by index, by name, and
``_HASH_CHECK``) and PARAM_SET, with PX4's bytewise INT32 encoding; a controller
parameter (``MPC_*``, ``MC_*``) takes effect at once. :func:`param_pck` packs the
parameters as PX4 serves ``@PARAM/param.pck`` over MAVLink FTP (:mod:`.ftp`).
"""

import math
import struct
import zlib

from ..core import dynamics as dyn
from ..core.errors import ConfigError
from ..mavlink.link import mavlink as M

INT32, REAL32, UINT32 = (M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_REAL32,
                         M.MAV_PARAM_TYPE_UINT32)

PARAM_PCK_PATH = '@PARAM/param.pck'
_PARAM_PCK_MAGIC, _PARAM_PCK_MAGIC_DEFAULTS = 0x671B, 0x671C
#: PX4's FTP data size (kMaxDataLength: a 251-byte payload less its 12-byte header).
FTP_MAX_DATA = 239


def param_table(instance, gps):
    """Return PX4's boot parameters of ``px4 -i instance``: ``name -> [MAV_PARAM_TYPE, value]``."""
    ctrl = dyn.ControllerParams()
    table = [
        ('COM_OF_LOSS_T', REAL32, 1.0), ('COM_OBL_RC_ACT', INT32, 0),
        ('COM_FAIL_ACT_T', REAL32, 5.0), ('COM_DISARM_LAND', REAL32, 2.0),
        ('COM_DISARM_PRFLT', REAL32, 10.0), ('COM_RC_IN_MODE', INT32, 4),
        ('COM_ARM_WO_GPS', INT32, 1), ('COM_RCL_EXCEPT', INT32, 4),
        ('MIS_TAKEOFF_ALT', REAL32, 2.5), ('MPC_TKO_SPEED', REAL32, 1.5),
        ('MPC_LAND_SPEED', REAL32, 0.7), ('MPC_XY_CRUISE', REAL32, 5.0),
        ('RTL_RETURN_ALT', REAL32, 60.0),
        ('EKF2_EV_CTRL', INT32, 15), ('EKF2_GPS_CTRL', INT32, 7 if gps else 0),
        ('EKF2_HGT_REF', INT32, 1 if gps else 3),
        ('MAV_SYS_ID', INT32, instance + 1), ('MAV_COMP_ID', INT32, 1),
        ('MAV_TYPE', INT32, M.MAV_TYPE_QUADROTOR), ('MAV_PROTO_VER', INT32, 2),
        ('SYS_AUTOSTART', INT32, 10016),
    ]
    for name, fld in dyn.PX4_PARAM_FIELDS.items():
        table.append((name, REAL32, getattr(ctrl, fld)))
    return {name: [ptype, float(value)] for name, ptype, value in sorted(table)}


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
        fmt = '<i' if ptype == INT32 else '<f'
        val = struct.pack(fmt, int(value) if ptype == INT32 else float(value))
        extra = b''
        if defaults is not None:
            dval = struct.pack(fmt, int(defaults[name]) if ptype == INT32
                               else float(defaults[name]))
            if dval != val:
                extra = dval
        ptag = 3 if ptype == INT32 else 4
        entry = bytes([ptag | (0x10 if extra else 0), common | ((len(rest) - 1) << 4)]) \
            + rest + val + extra
        data_len = len(val) + len(extra)
        end_mod = (len(out) + len(entry)) % block_size
        if 0 < end_mod < data_len:
            out += bytes(data_len - end_mod)
        out += entry
        prev = raw
    return bytes(out)


def parse_param_pck_query(path):
    """Return ``(start, count, with_defaults)`` of a param.pck path, or None if not one."""
    if path != PARAM_PCK_PATH and not path.startswith(PARAM_PCK_PATH + '?'):
        return None
    args = {'start': 0, 'count': 0, 'withdefaults': 0}
    query = path[len(PARAM_PCK_PATH) + 1:]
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


class ParamServer:
    """
    A vehicle's PX4 parameters and the MAVLink parameter protocol over its links.

    Parameters
    ----------
    vehicle : SimVehicle
        Its links (replies, PARAM_SET's broadcast), target check and STATUSTEXT.
    overrides : Mapping[str, float], optional
        Values at boot (unknown names raise ConfigError).

    """

    def __init__(self, vehicle, overrides=None):
        self.vehicle = vehicle
        self.table = param_table(vehicle.instance, vehicle.gps)
        self.defaults = {k: v[1] for k, v in self.table.items()}
        for name, value in dict(overrides or {}).items():
            if name not in self.table:
                raise ConfigError(f'params.{name}', value, 'is not a parameter of this vehicle')
            self.table[name][1] = float(value)
        self.names = sorted(self.table)
        self.ctrl = dyn.ControllerParams.from_px4(self.values())

    def __getitem__(self, name):
        """Return the value of a PX4 parameter."""
        return self.table[name][1]

    def values(self):
        """Return ``name -> value`` of every parameter."""
        return {k: v[1] for k, v in self.table.items()}

    def hash_check(self):
        """Return the ``_HASH_CHECK`` value: CRC32 over every name and value."""
        crc = 0
        for name in self.names:
            ptype, value = self.table[name]
            crc = zlib.crc32(name.encode(), crc)
            crc = zlib.crc32(struct.pack('<f', _encode(ptype, value)), crc)
        return crc

    def pck(self, path=PARAM_PCK_PATH):
        """
        Return the bytes PX4 would serve for ``@PARAM/param.pck[?start=&count=&withdefaults=]``.

        Raises ValueError for another path or a query PX4 refuses (start past the end,
        count >= 65535, withdefaults not 0/1).
        """
        query = parse_param_pck_query(path)
        if query is None:
            raise ValueError(f'{path!r} is not {PARAM_PCK_PATH}[?start=&count=&withdefaults=]')
        start, count, with_defaults = query
        if with_defaults > 1:
            raise ValueError(f'param.pck: withdefaults must be 0 or 1, got {with_defaults}')
        return param_pck(self.names, self.table, start=start, count=count,
                         defaults=self.defaults if with_defaults else None)

    def _msg(self, name):
        ptype, value = self.table[name]
        return M.MAVLink_param_value_message(name.encode(), _encode(ptype, value), ptype,
                                             len(self.names), self.names.index(name))

    def on_request_list(self, link, msg):
        """PARAM_REQUEST_LIST: every parameter, in order."""
        v = self.vehicle
        if not v.for_me(msg.target_system, msg.target_component):
            return
        for name in self.names:
            v.send(link, self._msg(name))

    def on_request_read(self, link, msg):
        """PARAM_REQUEST_READ: one parameter by index or name, or ``_HASH_CHECK``."""
        v = self.vehicle
        if not v.for_me(msg.target_system, msg.target_component):
            return
        if msg.param_index >= 0:
            if msg.param_index < len(self.names):
                v.send(link, self._msg(self.names[msg.param_index]))
            return
        name = _param_id(msg.param_id)
        if name == '_HASH_CHECK':
            value = struct.unpack('<f', struct.pack('<I', self.hash_check()))[0]
            # param_index is a uint16 on the wire: PX4's -1 arrives as 65535.
            v.send(link, M.MAVLink_param_value_message(b'_HASH_CHECK', value, UINT32,
                                                       len(self.names), 65535))
        elif name in self.table:
            v.send(link, self._msg(name))

    def on_set(self, link, msg):
        """PARAM_SET: store and echo on every link (a value the model cannot take: the old one)."""
        v = self.vehicle
        if not v.for_me(msg.target_system, msg.target_component):
            return
        name = _param_id(msg.param_id)
        if name not in self.table:
            v.statustext(M.MAV_SEVERITY_WARNING, f'unknown param: {name}')
            return
        ptype = self.table[name][0]
        value = _decode(ptype, msg.param_value)
        if not math.isfinite(value):
            v.send(link, self._msg(name))
            return
        old = self.table[name][1]
        self.table[name][1] = value
        if name in dyn.PX4_PARAM_FIELDS:
            try:
                self.ctrl = dyn.ControllerParams.from_px4(self.values())
            except ValueError:
                # The model cannot fly this value: keep the old one and echo it back.
                self.table[name][1] = old
        v.send_all(self._msg(name))


def _param_id(raw):
    if isinstance(raw, bytes):
        raw = raw.decode('ascii', 'replace')
    return raw.split('\x00', 1)[0]


def _encode(ptype, value):
    """PX4 encodes integers bytewise in PARAM_VALUE.param_value."""
    if ptype == INT32:
        return struct.unpack('<f', struct.pack('<i', int(value)))[0]
    return float(value)


def _decode(ptype, raw):
    if ptype == INT32:
        return float(struct.unpack('<i', struct.pack('<f', raw))[0])
    return float(raw)
