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
Tests of ``infopath_ros.mavlink.link``: codec, signing, connection strings, PX4 modes.

In-memory round trips, hostile bytes and key files.

Only the loopback test opens sockets (127.0.0.1, port 0).
"""

import math
import struct

from infopath_ros.mavlink import link as ml
from infopath_ros.mavlink.link import mavlink as M
import numpy as np
import pytest


def _messages():
    return [M.MAVLink_heartbeat_message(2, 12, 81, 196608, 3, 3),
            M.MAVLink_attitude_message(123, 0.1, -0.2, 3.0, 0.01, 0.02, -0.03),
            M.MAVLink_set_position_target_local_ned_message(
                5, 1, 1, 1, 2552, 1.0, 2.0, -3.0, 0, 0, 0, 0, 0, 0, 0.5, 0),
            M.MAVLink_command_long_message(1, 1, 400, 0, 1, 21196, 0, 0, 0, 0, 0),
            M.MAVLink_odometry_message(7, 1, 1, 1, 2, 3, [1, 0, 0, 0], 0.1, 0.2, 0.3, 0, 0, 0,
                                       [math.nan] * 21, [math.nan] * 21, 0, 8, 100)]


def test_pack_parse_round_trip_is_mavlink2_with_increasing_sequence():
    tx, rx = ml.Codec(3, 1), ml.Codec(255, 190)
    frames = [tx.pack(m) for m in _messages()]
    assert all(f[0] == 0xFD for f in frames)  # MAVLink 2 magic
    assert [f[4] for f in frames] == list(range(len(frames)))  # seq
    out = rx.parse_buffer(b''.join(frames))
    assert [m.get_type() for m in out] == [m.get_type() for m in _messages()]
    assert all((m.get_srcSystem(), m.get_srcComponent()) == (3, 1) for m in out)
    sp = out[2]
    assert (sp.type_mask, sp.x, sp.y, sp.z, sp.yaw) == (2552, 1.0, 2.0, -3.0, 0.5)
    # Independent check of the wire layout: HEARTBEAT's payload is custom_mode (uint32)
    # first, then type, autopilot, base_mode, system_status, mavlink_version.
    hb = frames[0]
    assert hb[7:10] == b'\x00\x00\x00'  # msg id 0, 24-bit little endian
    assert struct.unpack('<IBBBBB', hb[10:19]) == (196608, 2, 12, 81, 3, 3)
    assert rx.bad_count == 0 and rx.good_count == len(frames)


def test_parse_counts_garbage_truncation_and_bad_crc_without_raising():
    tx, rx = ml.Codec(1, 1), ml.Codec(255, 190)
    good = tx.pack(_messages()[1])
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    assert rx.parse_buffer(bytes(bad_crc)) == [] and rx.bad_count >= 1
    n = rx.bad_count
    assert rx.parse_buffer(good[:9]) == [] and rx.bad_count > n
    # A truncated datagram must not swallow the next one.
    assert [m.get_type() for m in rx.parse_buffer(good)] == ['ATTITUDE']
    n = rx.bad_count
    assert [m.get_type() for m in rx.parse_buffer(b'\x00garbage' + good)] == ['ATTITUDE']
    assert rx.bad_count > n
    rng = np.random.default_rng(0)
    for _ in range(300):
        rx.parse_buffer(rng.bytes(int(rng.integers(0, 400))))
    assert [m.get_type() for m in rx.parse_buffer(good)] == ['ATTITUDE']


def test_signing_round_trip_and_rejections():
    key = bytes(range(32))
    tx = ml.Codec(1, 1, signing_key=key, link_id=2)
    same = ml.Codec(255, 190, signing_key=key)
    other = ml.Codec(255, 190, signing_key=bytes(32 * [7]))
    unsigned_tx = ml.Codec(1, 1)
    f = tx.pack(_messages()[3])
    assert f[2] & 0x01 and len(f) == len(unsigned_tx.pack(_messages()[3])) + 13
    assert f[-13] == 2  # link id
    assert [m.get_type() for m in same.parse_buffer(f)] == ['COMMAND_LONG']
    assert other.parse_buffer(f) == [] and other.bad_count == 1
    # Unsigned frames are refused except the allow-list (HEARTBEAT).
    assert same.parse_buffer(unsigned_tx.pack(_messages()[3])) == []
    assert [m.get_type() for m in same.parse_buffer(unsigned_tx.pack(_messages()[0]))] == \
        ['HEARTBEAT']
    # An all-zero key disables signing.
    off = ml.Codec(1, 1, signing_key=bytes(32))
    assert not off.pack(_messages()[0])[2] & 0x01
    with pytest.raises(ValueError, match='32 bytes'):
        ml.Codec(1, 1, signing_key=b'short')


def test_signing_timestamp_epoch():
    assert ml.signing_timestamp(1420070400.0) == 0
    assert ml.signing_timestamp(1420070401.0) == 100000  # 10 us units


def test_load_signing_key_raw_and_hex(tmp_path):
    key = bytes(range(100, 132))
    raw = tmp_path / 'raw.key'
    raw.write_bytes(key)
    hexf = tmp_path / 'hex.key'
    hexf.write_text(key.hex()[:30] + '\n' + key.hex()[30:] + '\n')
    assert ml.load_signing_key(raw) == key
    assert ml.load_signing_key(hexf) == key
    bad = tmp_path / 'bad.key'
    bad.write_text('not a key')
    with pytest.raises(ValueError, match='bad.key'):
        ml.load_signing_key(bad)


@pytest.mark.parametrize('url, spec', [
    ('udpin:127.0.0.1:14540', ml.LinkSpec('udpin', '127.0.0.1', 14540)),
    ('udpin://127.0.0.1:14541', ml.LinkSpec('udpin', '127.0.0.1', 14541)),
    ('udpout:localhost:14580', ml.LinkSpec('udpout', 'localhost', 14580)),
    ('udpout://10.0.0.2:14581', ml.LinkSpec('udpout', '10.0.0.2', 14581)),
    ('udp://:14540', ml.LinkSpec('udpin', '0.0.0.0', 14540)),
    ('serial:/dev/ttyACM0:921600', ml.LinkSpec('serial', device='/dev/ttyACM0', baud=921600)),
    ('serial:///dev/ttyUSB1:57600', ml.LinkSpec('serial', device='/dev/ttyUSB1', baud=57600)),
    ('serial:/dev/ttyS0', ml.LinkSpec('serial', device='/dev/ttyS0', baud=57600)),
])
def test_connection_strings(url, spec):
    got = ml.parse_connection_string(url)
    assert got == spec
    if spec.kind != 'serial':
        assert got.pymavlink_url() == f'{spec.kind}:{spec.host}:{spec.port}'


@pytest.mark.parametrize('url', ['tcp:1.2.3.4:5', 'udpin:127.0.0.1', 'udpout::14540',
                                 'udpin:127.0.0.1:70000', 'serial:', 42])
def test_bad_connection_strings_raise(url):
    with pytest.raises(ValueError, match='connection string'):
        ml.parse_connection_string(url)


def test_open_link_udpout_to_udpin_on_loopback():
    server = ml.open_link('udpin:127.0.0.1:0', source_system=1, source_component=1)
    try:
        port = server.port.getsockname()[1]
        client = ml.open_link(f'udpout:127.0.0.1:{port}')
        try:
            client.mav.heartbeat_send(6, 8, 0, 0, 4)
            msg = server.recv_match(type='HEARTBEAT', blocking=True, timeout=5)
            assert msg is not None and msg.get_srcSystem() == 255
            assert server.WIRE_PROTOCOL_VERSION == '2.0'
        finally:
            client.close()
    finally:
        server.close()


def test_px4_custom_modes_match_the_contract_table():
    # PX4_MAVLINK.md §2, the decimals HEARTBEAT carries.
    table = {'MANUAL': 65536, 'ALTCTL': 131072, 'POSCTL': 196608, 'POSCTL.ORBIT': 16973824,
             'AUTO.READY': 17039360, 'AUTO.TAKEOFF': 33816576, 'AUTO.LOITER': 50593792,
             'AUTO.MISSION': 67371008, 'AUTO.RTL': 84148224, 'AUTO.LAND': 100925440,
             'AUTO.FOLLOW_TARGET': 134479872, 'AUTO.PRECLAND': 151257088,
             'AUTO.VTOL_TAKEOFF': 168034304, 'ACRO': 327680, 'OFFBOARD': 393216,
             'STABILIZED': 458752}
    for name, value in table.items():
        assert ml.px4_custom_mode(*ml.PX4_MODES[name]) == value
        assert ml.px4_mode_name(value) == name
        assert ml.px4_custom_mode(*ml.px4_mode_from_custom(value)) == value
    with pytest.raises(ValueError):
        ml.px4_custom_mode(256, 0)
