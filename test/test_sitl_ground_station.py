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
The simulated PX4 as a ground station (MAVProxy, pymavlink scripts, QGC) sees it.

Each test copies one PX4 behaviour and names the PX4 source file it comes from
(PX4-Autopilot ``main`` unless it says otherwise): takeoff altitude and position,
STATUSTEXT chunking, the texts Commander and Navigator send, mode names in rejections,
and the MAVLink FTP server (``@PARAM/param.pck``). The last test drives the simulator
with pymavlink's ``mavutil`` and ``mavftp`` as a ground-station session.

Everything runs on 127.0.0.1. Most tests run the vehicle in lockstep: the test advances
simulated time and reads what arrived. The client is plain pymavlink.
"""

import errno
import math
import struct
import time

from _fixtures import Instances, MavClient as Client, sim_vehicle, SitlRig
from infopath_ros.core.errors import ConfigError
from infopath_ros.sitl import SimVehicle
from infopath_ros.sitl.vehicle import param_pck, PX4_MODE_DISPLAY_NAMES
import numpy as np
from pymavlink import mavftp, mavutil
from pymavlink.dialects.v20 import common as mav
import pytest

_INSTANCES = Instances(30, 160, 53)

HOME_ALT = 488.0  # DEFAULT_HOME altitude [m AMSL]
HOLD = 50593792   # custom_mode of AUTO.LOITER
INFO, CRITICAL = mav.MAV_SEVERITY_INFO, mav.MAV_SEVERITY_CRITICAL


def _vehicle(client=None, **kw):
    """Create a vehicle on the next free instance of this file's range."""
    return sim_vehicle(_INSTANCES, client, **kw)


class Rig(SitlRig):
    """A lockstep vehicle of this file's instances and a latched client (compid 190)."""

    instances = _INSTANCES

    def command(self, cmd, *params, use_int=False, x=0, y=0):
        p = list(params) + [0.0] * (7 - len(params))
        if use_int:
            msg = mav.MAVLink_command_int_message(self.v.sysid, 1, 0, cmd, 0, 0, *p[:4], x, y,
                                                  p[6])
        else:
            msg = mav.MAVLink_command_long_message(self.v.sysid, 1, cmd, 0, *p)
        self.c.send(msg, self.addr)
        return self.wait(lambda m: m.get_type() == 'COMMAND_ACK' and m.command == cmd, 1.0)

    def new_texts(self, since):
        return self.c.texts()[since:]


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def _climb(r, seconds=6.0):
    """Run and return the highest true altitude above the start [m] and the xy excursion."""
    top, xy = 0.0, 0.0
    for _ in range(int(seconds / 0.1)):
        r.run(0.1)
        s = r.v.true_state()
        top = max(top, -float(s.pos[2]))
        xy = max(xy, float(np.hypot(*s.pos[:2])))
    return top, xy


def _take_off(r, alt, text, seconds):
    """
    Arm, take off to ``alt`` [m AMSL] (NaN: none) and return the highest altitude reached.

    Asserts that the takeoff-altitude texts are ``text`` alone (None: no such text).
    """
    assert r.command(400, 1.0).result == mav.MAV_RESULT_ACCEPTED
    assert r.command(22, 0, 0, 0, math.nan, math.nan, math.nan, alt).result == 0
    texts = [t for t in r.c.texts() if 'takeoff altitude' in t[1]]
    assert texts == ([text] if text else []), (alt, texts)
    return _climb(r, seconds)[0]


# ---------------------------------------------------------------------------- takeoff
def test_takeoff_below_the_minimum_is_raised_to_mis_takeoff_alt(rig):
    """
    PX4 src/modules/navigator/takeoff.cpp (Takeoff::set_takeoff_position, before PR #20908).

    An AMSL altitude below current + MIS_TAKEOFF_ALT (by more than 0.1 m) is raised to it
    with CRITICAL "Using minimum takeoff altitude: 2.50 m"; MAVProxy's ``takeoff 5`` sends
    5 m, which in PX4's AMSL frame is below the ground at 488 m.
    """
    assert rig.command(400, 1.0).result == mav.MAV_RESULT_ACCEPTED
    n = len(rig.c.texts())
    ack = rig.command(22, 0, 0, 0, 0, 0, 0, 5.0)  # MAVProxy: lat/lon 0, alt 5
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    assert (CRITICAL, 'Using minimum takeoff altitude: 2.50 m\t') in rig.new_texts(n)
    top, xy = _climb(rig)
    np.testing.assert_allclose(top, 2.5, atol=0.2)
    assert xy < 0.2
    assert rig.v.mode == 'AUTO.LOITER' and rig.v.armed
    np.testing.assert_allclose(-rig.v.true_state().pos[2], 2.5, atol=0.15)


def test_takeoff_altitudes_at_or_above_the_minimum_and_none():
    """
    PX4 src/modules/navigator/takeoff.cpp (before PR #20908): the three altitude cases.

    No altitude (NaN): the minimum, with the text at INFO. An altitude within 0.1 m below
    the minimum: raised silently. An altitude above it: flown as given.
    """
    for alt, want, text in ((math.nan, 2.5, (INFO, 'Using minimum takeoff altitude: 2.50 m\t')),
                            (HOME_ALT + 2.45, 2.5, None),
                            (HOME_ALT + 6.0, 6.0, None)):
        r = Rig()
        try:
            np.testing.assert_allclose(_take_off(r, alt, text, 8.0), want, atol=0.2)
        finally:
            r.close()


def test_takeoff_rule_default_copies_px4_main():
    """
    PX4 src/modules/navigator/takeoff.cpp (main): MIS_TAKEOFF_ALT is a default, not a floor.

    NaN: current + MIS_TAKEOFF_ALT with INFO "Using default takeoff altitude: 2.5 m". An
    altitude below the current one: CRITICAL "Already higher than takeoff altitude" and
    the vehicle stays on the ground. An altitude 1 m up: 1 m.
    """
    with pytest.raises(ConfigError, match='takeoff_rule'):
        SimVehicle(0, takeoff_rule='max', lockstep=True, gcs=False)
    for alt, want, text in ((math.nan, 2.5, (INFO, 'Using default takeoff altitude: 2.5 m\t')),
                            (5.0, 0.0, (CRITICAL, 'Already higher than takeoff altitude\t')),
                            (HOME_ALT + 1.0, 1.0, None)):
        r = Rig(takeoff_rule='default')
        try:
            np.testing.assert_allclose(_take_off(r, alt, text, 6.0), want, atol=0.2)
            if want == 0.0:
                assert r.v.true_state().landed
        finally:
            r.close()


@pytest.mark.parametrize('use_int', [False, True])
def test_takeoff_at_lat_lon_zero_is_a_takeoff_here(use_int):
    """
    PX4 src/modules/navigator/navigator_main.cpp (VEHICLE_CMD_NAV_TAKEOFF) and PR #28792.

    Decision: lat/lon both exactly 0 (what MAVProxy sends) mean "current position", like
    NaN, as PX4 main does since PR #28792; older PX4 flew to 0 N 0 E. COMMAND_INT x = y = 0
    is the same pair. A real pair is a target; a latitude beyond 90 deg is DENIED.
    """
    r = Rig()
    try:
        assert r.command(400, 1.0).result == mav.MAV_RESULT_ACCEPTED
        assert r.command(22, 0, 0, 0, 0, 0, 0, math.nan, use_int=use_int).result == 0
        top, xy = _climb(r, 5.0)
        np.testing.assert_allclose(top, 2.5, atol=0.2)
        assert xy < 0.2
        assert max(math.hypot(m.vx, m.vy) for m in r.c.of('GLOBAL_POSITION_INT')) < 30  # cm/s
        assert r.command(22, 0, 0, 0, math.nan, 91.0, 8.5, math.nan, use_int=use_int,
                         x=910_000_000, y=85_000_000).result == mav.MAV_RESULT_DENIED
    finally:
        r.close()
    r = Rig()
    try:
        lat0, lon0, _ = r.v.origin
        lat = lat0 + 4.0 / 111_200.0  # about 4 m north
        assert r.command(400, 1.0).result == 0
        assert r.command(22, 0, 0, 0, math.nan, lat, lon0, math.nan, use_int=use_int,
                         x=int(round(lat * 1e7)), y=int(round(lon0 * 1e7))).result == 0
        r.run(10.0)
        # COMMAND_LONG carries lat/lon as float32: about 0.4 m resolution at 47 deg
        np.testing.assert_allclose(r.v.true_state().pos[:2], [4.0, 0.0], atol=0.5)
    finally:
        r.close()


# ---------------------------------------------------------------------------- texts
def _chunks_by_id(msgs):
    out = {}
    for m in msgs:
        out.setdefault(m.id, []).append(m)
    return out


def test_statustext_is_chunked_like_px4s_stream(rig):
    """
    PX4 src/modules/mavlink/streams/STATUSTEXT.hpp (and MavlinkStatustextStreamTest.cpp).

    One id per message from a per-link counter that never uses 0, shared by its chunks;
    chunk_seq 0, 1, ...; the last chunk is NUL-padded, so 50 and 100 bytes get an empty
    chunk after them; 126 bytes at most (mavlink_log_s.text is char[127]); empty: nothing.
    """
    texts = ['short', 'a' * 50, 'b' * 100, 'c' * 100 + 'tail', 'd' * 51, 'e' * 200, '']
    for t in texts:
        rig.v.statustext(INFO, t)
    rig.v.step(0.02)
    msgs = [m for m in rig.c.drain() if m.get_type() == 'STATUSTEXT']
    groups = _chunks_by_id(msgs)
    assert len(groups) == 6 and 0 not in groups  # nothing for the empty text
    ids = [m.id for m in msgs]
    assert ids == sorted(ids) and len(set(ids)) == 6  # consecutive messages, new ids
    want_counts = [1, 2, 3, 3, 2, 3]
    for (mid, chunks), t, n in zip(sorted(groups.items()), texts, want_counts):
        assert [c.chunk_seq for c in chunks] == list(range(n)), t
        assert all(len(c.text) == 50 for c in chunks[:-1])
        assert len(chunks[-1].text) < 50  # NUL-terminated
        assert ''.join(c.text for c in chunks) == t[:126], t
    # the counter wraps from 65535 to 1, never 0
    rig.v.api.statustext_id = 0xFFFF
    rig.v.statustext(INFO, 'x')
    rig.v.statustext(INFO, 'y')
    rig.v.step(0.02)
    assert [m.id for m in rig.c.drain() if m.get_type() == 'STATUSTEXT'] == [0xFFFF, 1]
    with pytest.raises(ValueError, match='severity'):
        rig.v.statustext(9, 'x')
    with pytest.raises(TypeError, match='str'):
        rig.v.statustext(INFO, b'x')


def test_commander_texts_through_a_flight(rig):
    """
    PX4 src/modules/commander/Commander.cpp: arm(), disarm(), landDetectorUpdate(), NAV_LAND.

    INFO "Armed by external command", "Takeoff detected", "Landing at current position",
    "Landing detected", "Disarmed by landing", in that order (PX4 ends them with a tab).
    """
    n = len(rig.c.texts())
    assert rig.command(400, 1.0).result == 0
    assert rig.command(22, 0, 0, 0, math.nan, math.nan, math.nan, math.nan).result == 0
    rig.run(5.0)
    assert rig.command(21, 0, 0, 0, math.nan).result == 0
    rig.wait(lambda m: m.get_type() == 'HEARTBEAT' and not m.base_mode & 128, 15.0)
    assert not rig.v.armed
    got = rig.new_texts(n)
    assert got == [(INFO, 'Armed by external command\t'),
                   (INFO, 'Using minimum takeoff altitude: 2.50 m\t'),
                   (INFO, 'Takeoff detected\t'),
                   (INFO, 'Landing at current position\t'),
                   (INFO, 'Landing detected\t'),
                   (INFO, 'Disarmed by landing\t')], got


def test_mode_rejections_name_modes_as_px4_shows_them():
    """
    PX4 Commander.cpp printRejectMode and commander/ModeUtil/conversions.hpp nav_state_names.

    CRITICAL "Switching to <Position|Offboard|Mission|Takeoff|Return|...> is currently not
    available", at most once per second; for DO_SET_MODE only when the sender is component
    190 (MAV_COMP_ID_MISSIONPLANNER). Unknown AUTO sub modes: "Unsupported auto mode".
    """
    assert PX4_MODE_DISPLAY_NAMES['POSCTL'] == 'Position'
    assert PX4_MODE_DISPLAY_NAMES['AUTO.LOITER'] == 'Hold'
    r = Rig()
    try:
        def reject(main, sub=0):
            n = len(r.c.texts())
            ack = r.command(176, 1, main, sub)
            assert ack.result == mav.MAV_RESULT_TEMPORARILY_REJECTED, (main, sub)
            return r.new_texts(n)

        assert reject(3) == [(CRITICAL, 'Switching to Position is currently not available\t')]
        assert reject(2) == []  # within 1 s of the last one
        r.run(1.05)
        assert reject(2) == [(CRITICAL, 'Switching to Altitude is currently not available\t')]
        r.run(1.05)
        assert reject(6) == [(CRITICAL, 'Switching to Offboard is currently not available\t')]
        r.run(1.05)
        assert reject(4, 4) == [(CRITICAL, 'Switching to Mission is currently not available\t')]
        assert reject(4, 1) == [(CRITICAL, 'Unsupported auto mode\t')]
        assert reject(4, 7) == [(CRITICAL, 'Unsupported auto mode\t')]
        for _, text in r.c.texts():
            assert 'POSCTL' not in text and 'AUTO.' not in text and 'ALTCTL' not in text
    finally:
        r.close()
    r = Rig(compid=0)  # e.g. MAVProxy's default component: Commander stays silent
    try:
        assert r.command(176, 1, 3, 0).result == mav.MAV_RESULT_TEMPORARILY_REJECTED
        assert not any('Switching' in t for _, t in r.c.texts())
    finally:
        r.close()
    r = Rig(gps=False)  # no position: Takeoff and Return cannot run
    try:
        assert r.command(22, 0, 0, 0, math.nan, math.nan, math.nan, math.nan).result == \
            mav.MAV_RESULT_TEMPORARILY_REJECTED
        r.run(1.05)
        assert r.command(20).result == mav.MAV_RESULT_TEMPORARILY_REJECTED
        assert r.c.texts()[-2:] == [
            (CRITICAL, 'Switching to Takeoff is currently not available\t'),
            (CRITICAL, 'Switching to Return is currently not available\t')]
        n = len(r.c.texts())
        assert r.command(400, 1.0).result == mav.MAV_RESULT_TEMPORARILY_REJECTED
        assert r.new_texts(n) == [(CRITICAL, 'Arming denied: no local position')]
    finally:
        r.close()


# ---------------------------------------------------------------------------- FTP
class Ftp:
    """Raw MAVLink FTP requests against a rig."""

    def __init__(self, rig):
        self.r = rig
        self.seq = 10

    def request(self, opcode, data=b'', *, session=0, offset=0, size=None, seq=None,
                target=None):
        seq = self.seq if seq is None else seq
        self.seq = seq + 1
        hdr = struct.pack('<HBBBBBBI', seq, session, opcode, len(data) if size is None else size,
                          0, 0, 0, offset)
        payload = list((hdr + data).ljust(251, b'\0'))
        ts = self.r.v.sysid if target is None else target
        self.r.c.send(mav.MAVLink_file_transfer_protocol_message(0, ts, 1, payload),
                      self.r.addr)
        self.r.v.step(0.02)
        return [self.parse(m) for m in self.r.c.drain()
                if m.get_type() == 'FILE_TRANSFER_PROTOCOL']

    @staticmethod
    def parse(m):
        raw = bytes(m.payload)
        seq, session, opcode, size, req, burst, _, offset = struct.unpack_from('<HBBBBBBI', raw)
        return {'seq': seq, 'session': session, 'opcode': opcode, 'size': size, 'req': req,
                'burst': burst, 'offset': offset, 'data': raw[12:12 + size],
                'target': (m.target_system, m.target_component), 'raw': raw}


def test_ftp_naks_carry_px4s_header_and_error_codes(rig):
    """
    PX4 src/modules/mavlink/mavlink_ftp.cpp (_process_request): NAKs as PX4 sends them.

    seq + 1, the request's session, the request's opcode in req_opcode, opcode NAK (129),
    size 1 and data[0] the error (size 2 with errno for FailErrno), addressed to the
    requester; one reply per request, at once. Writes are FileProtected (PX4 allows them
    only below its storage directory), other paths FileNotFound, ".." FileProtected.
    """
    ftp = Ftp(rig)
    cases = [
        (4, b'/fs/microsd/etc/config.txt', {}, [10]),    # OpenFileRO: FileNotFound
        (4, b'/fs/microsd/../etc/passwd', {}, [9]),      # path traversal: FileProtected
        (5, b'', {'size': 80}, [4]),                     # ReadFile without a session
        (15, b'', {'session': 2}, [4]),                  # BurstReadFile without a session
        (1, b'', {}, [4]),                               # TerminateSession: none open
        (3, b'/fs/microsd', {}, [10]),                   # ListDirectory
        (14, b'/fs/microsd/params', {}, [10]),           # CalcFileCRC32
        (6, b'@PARAM/param.pck', {}, [9]),               # CreateFile (upload): protected
        (8, b'/fs/microsd/params', {}, [9]),             # RemoveFile
        (7, b'x', {'session': 1}, [4]),                  # WriteFile without a session
        (99, b'', {'session': 3}, [7]),                  # unknown opcode
        (4, b'', {'size': 240}, [3]),                    # size beyond 239
        (4, b'@PARAM/param.pck?withdefaults=2', {}, [2, errno.EINVAL]),  # bad query
    ]
    for opcode, data, kw, err in cases:
        seq = ftp.seq
        replies = ftp.request(opcode, data, **kw)
        assert len(replies) == 1, (opcode, replies)
        rep = replies[0]
        assert rep['seq'] == seq + 1 and rep['opcode'] == 129 and rep['req'] == opcode
        assert rep['session'] == kw.get('session', 0)
        assert rep['size'] == len(err) and list(rep['data']) == err, (opcode, rep)
        assert rep['target'] == (255, 190)
    assert ftp.request(4, b'@PARAM/param.pck', target=rig.v.sysid + 1) == []  # not ours
    assert ftp.request(0)[0]['opcode'] == 128  # None: ACK
    assert rig.v.stats['ftp_naks'] == len(cases)


def _pck_entries(raw):
    """Walk a param.pck: ``[(value offset, has-default flag)]`` per entry."""
    out, i = [], 6
    while i < len(raw):
        if raw[i] == 0:  # padding
            i += 1
            continue
        flag = raw[i] >> 4 & 1
        vofs = i + 2 + (raw[i + 1] >> 4) + 1
        out.append((vofs, flag))
        i = vofs + 4 + 4 * flag
    return out


def _open(ftp, path):
    rep = ftp.request(4, path.encode())
    assert len(rep) == 1 and rep[0]['opcode'] == 128 and rep[0]['size'] == 4, rep
    return rep[0]['session'], struct.unpack('<I', rep[0]['data'])[0]


def _download(ftp, path, *, burst):
    sid, size = _open(ftp, path)
    data = b''
    if burst:
        seq = ftp.seq
        reps = ftp.request(15, session=sid, offset=0, size=80)
        assert [x['seq'] for x in reps] == list(range(seq + 1, seq + 1 + len(reps)))
        assert all(x['req'] == 15 and x['session'] == sid for x in reps)
        *chunks, eof = reps
        assert eof['opcode'] == 129 and list(eof['data']) == [6] and eof['offset'] == size
        assert eof['burst'] == 1
        for x in chunks:
            assert x['opcode'] == 128 and x['offset'] == len(data) and x['size'] == \
                min(80, size - len(data))
            data += x['data']
    else:
        while True:
            rep = ftp.request(5, session=sid, offset=len(data), size=239)[0]
            if rep['opcode'] == 129:
                assert list(rep['data']) == [6]  # EOF
                break
            data += rep['data']
    assert len(data) == size
    assert ftp.request(1, session=sid)[0]['opcode'] == 128  # TerminateSession
    return data


@pytest.mark.parametrize('burst', [False, True])
def test_ftp_serves_param_pck_as_px4_does(rig, burst):
    """
    PX4 mavlink_ftp.cpp + mavlink_ftp_param.cpp (ParamPckFile, ArduPilot's param.pck format).

    Open returns a server-chosen session and the size; ReadFile/BurstReadFile return the
    file (burst packets of the asked size, consecutive seq, then NAK EOF with
    burst_complete). pymavlink's own decoder reads it: every parameter with its value
    (INT32 as int32).
    """
    ftp = Ftp(rig)
    data = _download(ftp, '@PARAM/param.pck', burst=burst)
    pdata = mavftp.MAVFTP.ftp_param_decode(data)
    assert pdata is not None
    got = {name.decode(): (value, ptype) for name, value, ptype in pdata.params}
    assert sorted(got) == sorted(rig.v.params)
    for name, (ptype, value) in rig.v.params.items():
        want_type = 3 if ptype == mav.MAV_PARAM_TYPE_INT32 else 4
        assert got[name][1] == want_type, name
        np.testing.assert_allclose(got[name][0], value, rtol=1e-6, err_msg=name)
    magic, num, total = struct.unpack_from('<HHH', data)
    assert (magic, num, total) == (0x671B, len(rig.v.params), len(rig.v.params))
    assert data == rig.v.param_pck()


def test_ftp_param_pck_queries_defaults_sessions_and_retries(rig):
    """
    PX4 mavlink_ftp_param.cpp (?start=&count=&withdefaults=) and mavlink_ftp.cpp sessions.

    withdefaults=1: magic 0x671C and a default only where the value differs; start/count
    select entries. Three sessions per link, ids chosen by the server, each usable only by
    the client that opened it; a fourth open finds none (and that NAK is not cached). A
    repeated request (same seq) gets the cached reply again. Padding keeps every value
    inside one read block.
    """
    ftp = Ftp(rig)
    rig.c.send(mav.MAVLink_param_set_message(rig.v.sysid, 1, b'MPC_XY_CRUISE', 3.0,
                                             mav.MAV_PARAM_TYPE_REAL32), rig.addr)
    rig.v.step(0.02)
    pdata = mavftp.MAVFTP.ftp_param_decode(
        _download(ftp, '@PARAM/param.pck?withdefaults=1', burst=True))
    values = {n.decode(): v for n, v, _ in pdata.params}
    defaults = {n.decode(): v for n, v, _ in pdata.defaults}
    assert values['MPC_XY_CRUISE'] == 3.0 and defaults['MPC_XY_CRUISE'] == 5.0
    assert all(defaults[n] == values[n] for n in values if n != 'MPC_XY_CRUISE')
    raw = rig.v.param_pck('@PARAM/param.pck?withdefaults=1')
    with_default = [vofs for vofs, flag in _pck_entries(raw) if flag]
    assert struct.unpack_from('<H', raw)[0] == 0x671C and len(with_default) == 1
    assert struct.unpack_from('<ff', raw, with_default[0]) == (3.0, 5.0)
    names = sorted(rig.v.params)
    part = mavftp.MAVFTP.ftp_param_decode(rig.v.param_pck('@PARAM/param.pck?start=2&count=3'))
    assert [n.decode() for n, _, _ in part.params] == names[2:5]
    for bad in ('@PARAM/param.pck?withdefaults=2', f'@PARAM/param.pck?start={len(names)}',
                '/fs/microsd/params'):
        with pytest.raises(ValueError):
            rig.v.param_pck(bad)
    # sessions
    sids = [_open(ftp, '@PARAM/param.pck')[0] for _ in range(3)]
    assert len(set(sids)) == 3
    seq, naks = ftp.seq, rig.v.stats['ftp_naks']
    full = ftp.request(4, b'@PARAM/param.pck', seq=seq)
    assert list(full[0]['data']) == [5]  # NoSessionsAvailable
    again = ftp.request(4, b'@PARAM/param.pck', seq=seq)
    assert list(again[0]['data']) == [5]
    assert rig.v.stats['ftp_naks'] == naks + 2  # processed again, not the cached reply
    other = Client(compid=191)
    try:
        hdr = struct.pack('<HBBBBBBI', 1, sids[0], 5, 239, 0, 0, 0, 0)
        other.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), rig.addr)
        other.sock.sendto(mav.MAVLink_file_transfer_protocol_message(
            0, rig.v.sysid, 1, list(hdr.ljust(251, b'\0'))).pack(other.mav), rig.addr)
        rig.v.step(0.02)
        # the vehicle answers its latched partner's port; the NAK names the other client
        naks = [Ftp.parse(m) for m in rig.c.drain() if m.get_type() == 'FILE_TRANSFER_PROTOCOL']
        assert [(x['target'], list(x['data'])) for x in naks] == [((255, 191), [4])]
    finally:
        other.close()
    seq = ftp.seq
    first = ftp.request(1, session=sids[0], seq=seq)
    second = ftp.request(1, session=sids[0], seq=seq)  # the ACK was "lost": same reply
    assert first[0]['opcode'] == 128 and second[0]['raw'] == first[0]['raw']
    assert list(ftp.request(1, session=sids[0])[0]['data']) == [4]  # now closed
    assert ftp.request(2)[0]['opcode'] == 128  # ResetSessions closes the others
    assert list(ftp.request(1, session=sids[1])[0]['data']) == [4]
    # padding: with 16-byte blocks no value crosses a block boundary
    small = param_pck(names, rig.v.params, block_size=16)
    assert mavftp.MAVFTP.ftp_param_decode(small) is not None
    entries = _pck_entries(small)
    assert len(entries) == len(names)
    assert all(vofs // 16 == (vofs + 3) // 16 for vofs, _ in entries)
    assert len(small) > len(param_pck(names, rig.v.params))  # some padding was needed


# ---------------------------------------------------------------------------- session
def test_mavutil_ground_station_session():
    """
    A pymavlink mavutil/mavftp ground station: connect, params over FTP, arm, takeoff, land.

    The sequence a MAVProxy user sees from PX4 (Commander.cpp, navigator takeoff.cpp,
    mavlink_ftp.cpp): HEARTBEAT, param.pck via FTP with every parameter, "Armed by external
    command", NAV_TAKEOFF to 5 m (MAVProxy's lat/lon 0) ACCEPTED, "Using minimum takeoff
    altitude: 2.50 m", "Takeoff detected", Hold at 2.5 m, "Landing at current position",
    "Landing detected", "Disarmed by landing". Real time at 2x; wall-clock timeouts.
    """
    conn = mavutil.mavlink_connection('udpin:127.0.0.1:0', source_system=255,
                                      source_component=190)
    port = conn.port.getsockname()[1]
    holder = Client()
    v = _vehicle(holder, lockstep=False, speedup=2.0, api_remote_port=port)
    holder.close()
    seen = []

    def recv(types, pred=lambda m: True, timeout=20.0):
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            m = conn.recv_match(blocking=True, timeout=0.2)
            if m is None:
                continue
            if m.get_type() == 'STATUSTEXT':
                seen.append(m.text)
            if m.get_type() in types and pred(m):
                return m
        raise AssertionError(f'no {types} within {timeout} s; texts {seen}')

    def text(prefix, timeout=20.0):
        # The text may have come before the ACK that recv() waited for.
        if not any(t.startswith(prefix) for t in seen):
            recv(['STATUSTEXT'], lambda m: m.text.startswith(prefix), timeout)

    try:
        v.start()
        hb = conn.wait_heartbeat(timeout=10)
        assert hb is not None and hb.autopilot == mav.MAV_AUTOPILOT_PX4
        assert conn.target_system == v.sysid and hb.get_srcComponent() == 1
        files = {}
        ftp = mavftp.MAVFTP(conn, v.sysid, 1)
        ftp.cmd_get(['@PARAM/param.pck'], callback=lambda fh: files.update(pck=fh.read()))
        ret = ftp.process_ftp_reply('OpenFileRO', timeout=10)
        assert ret.error_code == mavftp.FtpError.Success, ret.error_code
        pdata = mavftp.MAVFTP.ftp_param_decode(files['pck'])
        params = {n.decode(): val for n, val, _ in pdata.params}
        assert sorted(params) == sorted(v.params)
        np.testing.assert_allclose(params['MIS_TAKEOFF_ALT'], 2.5)
        assert params['MAV_SYS_ID'] == v.sysid

        conn.mav.command_long_send(v.sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        ack = recv(['COMMAND_ACK'], lambda m: m.command == 400)
        assert ack.result == mav.MAV_RESULT_ACCEPTED
        conn.mav.command_long_send(v.sysid, 1, 22, 0, 0, 0, 0, 0, 0, 0, 5.0)
        ack = recv(['COMMAND_ACK'], lambda m: m.command == 22)
        assert ack.result == mav.MAV_RESULT_ACCEPTED
        text('Using minimum takeoff altitude')
        recv(['HEARTBEAT'], lambda m: m.custom_mode == HOLD and m.base_mode & 128)
        gp = recv(['GLOBAL_POSITION_INT'])
        np.testing.assert_allclose(gp.relative_alt / 1000.0, 2.5, atol=0.2)
        conn.mav.command_long_send(v.sysid, 1, 21, 0, 0, 0, 0, math.nan, 0, 0, 0)
        ack = recv(['COMMAND_ACK'], lambda m: m.command == 21)
        assert ack.result == mav.MAV_RESULT_ACCEPTED
        recv(['HEARTBEAT'], lambda m: not m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED,
             timeout=30.0)
        text('Disarmed by', timeout=5.0)
        order = ['Armed by external command', 'Using minimum takeoff altitude: 2.50 m',
                 'Takeoff detected', 'Landing at current position', 'Landing detected',
                 'Disarmed by landing']
        assert [t.rstrip('\t') for t in seen] == order, seen
    finally:
        v.close()
        conn.close()
