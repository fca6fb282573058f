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
Contract tests of the simulated PX4 SITL vehicle (PX4_MAVLINK.md), over real UDP on 127.0.0.1.

The client side is plain pymavlink (not the package's codec), so the vehicle is checked
against an independent implementation of the protocol. Almost every test runs the vehicle
in lockstep: the test advances simulated time and reads what arrived, so nothing depends
on sleeps or on machine load. The MAVSDK test runs in real time with wall-clock timeouts.

Ports: other test runs may share the machine, so each test picks instance numbers from a
range derived from the pid and moves on when a port is taken; clients bind port 0 and
the vehicle is pointed at them (``api_remote_port``), which the contract allows because
the vehicle replies to whoever latched as its partner.
"""

import json
import math
import os
import socket
import struct
import subprocess
import sys
import textwrap

from _fixtures import Instances, MavClient as Client, sim_vehicle, SitlRig
from infopath_ros.sitl import px4_ports, SimFleet, SimVehicle
import numpy as np
from pymavlink.dialects.v20 import common as mav
import pytest

_INSTANCES = Instances(20, 180, 37)


def _vehicle(client=None, **kw):
    """Create a vehicle on the next free instance of this file's range."""
    return sim_vehicle(_INSTANCES, client, **kw)


def test_a_busy_port_is_an_oserror_for_a_vehicle_and_a_fleet():
    """The constructors' clean-up after a failed bind lets the OSError through (callers retry)."""
    held = _vehicle()
    try:
        with pytest.raises(OSError):
            SimVehicle(held.instance, gcs=False, lockstep=True)
        with pytest.raises(OSError):
            SimFleet(1, first_instance=held.instance, gcs=False, lockstep=True)
    finally:
        held.close()


class Rig(SitlRig):
    """A lockstep vehicle of this file's instances and a latched client."""

    instances = _INSTANCES

    def command(self, cmd, *params, target=None, each=None, use_int=False):
        p = list(params) + [0.0] * (7 - len(params))
        ts = self.v.sysid if target is None else target
        if use_int:
            msg = mav.MAVLink_command_int_message(ts, 1, 0, cmd, 0, 0, p[0], p[1], p[2], p[3],
                                                  int(p[4]), int(p[5]), p[6])
        else:
            msg = mav.MAVLink_command_long_message(ts, 1, cmd, 0, *p)
        self.c.send(msg, self.addr)
        return self.wait(lambda m: m.get_type() == 'COMMAND_ACK' and m.command == cmd, 1.0,
                         each=each)

    def setpoint(self, x, y, z, yaw=0.0, mask=2552, frame=1, vel=(0.0, 0.0, 0.0)):
        return lambda: self.c.send(mav.MAVLink_set_position_target_local_ned_message(
            0, self.v.sysid, 1, frame, mask, x, y, z, *vel, 0.0, 0.0, 0.0, yaw, 0.0),
            self.addr)

    def heartbeat(self):
        hb = self.c.of('HEARTBEAT')
        return hb[-1] if hb else None


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def _arm_and_offboard(r, sp):
    ack = r.command(400, 1.0)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    r.run(1.3, each=sp)
    ack = r.command(176, 1 | 128, 6, 0, each=sp)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    return ack


def test_px4_port_formula():
    # px4-rc.mavlink: API 14580+i -> 14540+i (14549 beyond 9), GCS 18570+i -> 14550.
    for i in (0, 1, 9):
        p = px4_ports(i)
        assert (p.api_local, p.api_remote, p.gcs_local, p.gcs_remote) == \
            (14580 + i, 14540 + i, 18570 + i, 14550)
    for i in (10, 42):
        assert px4_ports(i).api_remote == 14549


def test_default_ports_push_to_14540_plus_i_from_14580_plus_i():
    # Uses the real default ports of an instance 0..9 whose ports are free on this machine.
    for i in [(os.getpid() + k) % 10 for k in range(10)]:
        try:
            c = Client(port=14540 + i)
        except OSError:
            continue
        try:
            v = SimVehicle(i, lockstep=True, gcs=True, gcs_remote_port=c.port)
        except OSError:
            c.close()
            continue
        break
    else:
        pytest.skip('every PX4 instance 0..9 port pair is in use on this machine')
    try:
        for _ in range(30):
            v.step(0.05)
            c.drain()
        assert v.ports['api'] == ('127.0.0.1', 14580 + i)
        assert ('127.0.0.1', 14580 + i) in c.sources
        assert ('127.0.0.1', 18570 + i) in c.sources  # the GCS link, redirected here
        assert {m.get_srcSystem() for m in c.of('HEARTBEAT')} == {i + 1}
    finally:
        v.close()
        c.close()


def test_partner_latching_and_mavlink2(rig):
    # Before anything is received the vehicle pushes to the remote port (our first client).
    other = Client()
    try:
        v = rig.v
        assert v.partner() == ('127.0.0.1', rig.c.port)
        assert all(d[0] == 0xFD for d in rig.c.raw)  # MAVLink 2 frames only
        v2 = _vehicle(rig.c)
        try:
            v2.step(1.2)
            rig.c.drain()
            assert v2.partner() is None
            assert any(m.get_srcSystem() == v2.sysid for m in rig.c.of('HEARTBEAT'))
            # Another sender latches at once (loopback) and then gets the traffic.
            other.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), v2.ports['api'])
            v2.step(0.05)
            assert v2.partner() == ('127.0.0.1', other.port)
            rig.c.drain()
            n_before = sum(m.get_srcSystem() == v2.sysid for m in rig.c.msgs)
            for _ in range(30):
                v2.step(0.05)
                rig.c.drain()
                other.drain()
            assert sum(m.get_srcSystem() == v2.sysid for m in rig.c.msgs) == n_before
            assert other.of('HEARTBEAT')
        finally:
            v2.close()
    finally:
        other.close()


def test_heartbeat_fields_and_rate(rig):
    rig.run(5.0)
    hbs = rig.c.of('HEARTBEAT')
    assert 4 <= len(hbs) <= 6
    hb = hbs[-1]
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (rig.v.sysid, 1)
    assert (hb.type, hb.autopilot, hb.mavlink_version) == (2, 12, 3)
    # Disarmed Hold: CUSTOM|AUTO|GUIDED|STABILIZE = 29, custom (4, 3) = 50593792, STANDBY.
    assert (hb.base_mode, hb.custom_mode, hb.system_status) == (29, 50593792, 3)


def test_onboard_stream_rates_match_px4_defaults(rig):
    assert rig.command(400, 1.0).result == 0
    rig.c.msgs.clear()
    rig.run(10.0)
    counts = {}
    for m in rig.c.msgs:
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    # PX4_MAVLINK.md §3, onboard link: rate [Hz] over 10 s.
    expect = {'HEARTBEAT': 1, 'ATTITUDE': 100, 'LOCAL_POSITION_NED': 30, 'ODOMETRY': 30,
              'ATTITUDE_QUATERNION': 50, 'GLOBAL_POSITION_INT': 50, 'HIGHRES_IMU': 50,
              'SYS_STATUS': 5, 'EXTENDED_SYS_STATE': 5, 'ESTIMATOR_STATUS': 1,
              'BATTERY_STATUS': 0.5, 'HOME_POSITION': 0.5, 'ALTITUDE': 10,
              'POSITION_TARGET_LOCAL_NED': 10, 'ATTITUDE_TARGET': 10, 'VFR_HUD': 10}
    for name, hz in expect.items():
        assert abs(counts.get(name, 0) - 10 * hz) <= max(1, 0.02 * 10 * hz), (name, counts)


def test_arm_disarm_acks_and_prearm_checks(rig):
    ack = rig.command(400, 1.0)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    assert (ack.target_system, ack.target_component) == (255, 190)
    hb = rig.wait(lambda m: m.get_type() == 'HEARTBEAT', 1.5)
    assert (hb.base_mode, hb.system_status) == (29 | 128, 4)
    assert rig.command(400, 1.0).result == mav.MAV_RESULT_ACCEPTED  # already armed
    assert rig.command(400, 2.0).result == mav.MAV_RESULT_DENIED
    assert rig.command(400, 0.0).result == mav.MAV_RESULT_ACCEPTED
    # Take off, then a disarm in the air is refused unless forced.
    assert rig.command(400, 1.0).result == 0
    assert rig.command(22, 0, 0, 0, math.nan, math.nan, math.nan, math.nan).result == 0
    rig.run(3.0)
    assert -rig.v.true_state().pos[2] > 1.0
    assert rig.command(400, 0.0).result == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert rig.command(400, 0.0, 21196).result == mav.MAV_RESULT_ACCEPTED
    assert not rig.v.armed


def test_prearm_failure_without_position_and_force_arm():
    r = Rig(gps=False)
    try:
        r.run(1.0)
        st = r.c.of('SYS_STATUS')[-1]
        assert not st.onboard_control_sensors_health & 0x10000000
        assert not st.onboard_control_sensors_present & 0x20
        assert st.onboard_control_sensors_present & 0x80000000
        assert r.command(400, 1.0).result == mav.MAV_RESULT_TEMPORARILY_REJECTED
        assert any('Arming denied' in m.text for m in r.c.of('STATUSTEXT'))
        assert r.command(400, 1.0, 21196).result == mav.MAV_RESULT_ACCEPTED
    finally:
        r.close()


def test_sys_status_health_bits_as_px4(rig):
    rig.run(1.0)
    st = rig.c.of('SYS_STATUS')[-1]
    want = 0x1 | 0x2 | 0x4 | 0x20 | 0x10000000  # gyro, accel, mag, GPS, pre-arm
    for f in ('present', 'enabled', 'health'):
        assert getattr(st, f'onboard_control_sensors_{f}') & want == want
        assert getattr(st, f'onboard_control_sensors_{f}') & 0x80000000
    assert st.battery_remaining == 100 and st.voltage_battery > 14000


def test_unknown_command_other_target_and_broadcast(rig):
    assert rig.command(31000).result == mav.MAV_RESULT_UNSUPPORTED
    before = rig.v.stats['ignored_target']
    assert rig.command(400, 1.0, target=rig.v.sysid + 1) is None
    assert not rig.v.armed and rig.v.stats['ignored_target'] == before + 1
    assert rig.command(400, 1.0, target=0).result == mav.MAV_RESULT_ACCEPTED
    # COMMAND_INT works too; NaN in an integer parameter is refused, still ACKed.
    assert rig.command(176, 1, math.nan, 0).result == mav.MAV_RESULT_DENIED
    assert rig.command(20, use_int=True).result == mav.MAV_RESULT_ACCEPTED


def test_offboard_needs_a_stream_above_2hz_for_over_1s(rig):
    assert rig.command(176, 1, 6, 0).result == mav.MAV_RESULT_TEMPORARILY_REJECTED
    sp = rig.setpoint(0.0, 0.0, -2.0)
    rig.run(0.6, each=sp, every_s=0.1)  # 10 Hz, but only 0.6 s
    assert rig.command(176, 1, 6, 0, each=sp).result == mav.MAV_RESULT_TEMPORARILY_REJECTED
    rig.run(0.6, each=sp, every_s=0.1)
    assert rig.command(176, 1, 6, 0, each=sp).result == mav.MAV_RESULT_ACCEPTED
    hb = rig.wait(lambda m: m.get_type() == 'HEARTBEAT', 1.5, each=sp)
    assert (hb.custom_mode, hb.base_mode) == (393216, 1 | 16)


def test_offboard_refused_with_a_slow_stream(rig):
    sp = rig.setpoint(0.0, 0.0, -2.0)
    rig.run(3.0, each=sp, every_s=0.6)  # 1.7 Hz
    assert rig.command(176, 1, 6, 0).result == mav.MAV_RESULT_TEMPORARILY_REJECTED


def test_offboard_position_hop_with_mask_2552(rig):
    sp = rig.setpoint(1.0, 1.0, -2.0, yaw=0.5)
    _arm_and_offboard(rig, sp)
    hb = rig.wait(lambda m: m.get_type() == 'HEARTBEAT', 1.5, each=sp)
    assert hb.base_mode == 145 and hb.custom_mode == 393216
    rig.run(8.0, each=sp)
    s = rig.v.true_state()
    np.testing.assert_allclose(s.pos, [1.0, 1.0, -2.0], atol=0.05)
    np.testing.assert_allclose(s.yaw, 0.5, atol=0.01)
    lp = rig.c.of('LOCAL_POSITION_NED')[-1]
    np.testing.assert_allclose([lp.x, lp.y, lp.z], s.pos, atol=0.05)


def test_type_mask_velocity_and_clamping(rig):
    # Velocity + yaw-rate (1479): positions ignored; 30 m/s clamps to MPC_XY_VEL_MAX = 4.
    rig.c.send(mav.MAVLink_param_set_message(rig.v.sysid, 1, b'MPC_XY_VEL_MAX', 4.0, 9),
               rig.addr)
    pv = rig.wait(lambda m: m.get_type() == 'PARAM_VALUE', 1.0)
    assert pv.param_id == 'MPC_XY_VEL_MAX' and pv.param_value == 4.0
    hop = rig.setpoint(0.0, 0.0, -3.0)
    _arm_and_offboard(rig, hop)
    rig.run(5.0, each=hop)
    vel_cmd = rig.setpoint(99.0, 99.0, 99.0, mask=1479, vel=(30.0, 0.0, 0.0))
    speeds = []
    for _ in range(60):
        rig.run(0.1, each=vel_cmd)
        speeds.append(rig.v.true_state().vel.copy())
    speeds = np.array(speeds)
    assert np.hypot(speeds[:, 0], speeds[:, 1]).max() <= 4.0 * 1.1
    np.testing.assert_allclose(speeds[-1], [4.0, 0.0, 0.0], atol=0.1)
    # Ignored position fields (99, 99, 99) were not flown: still near 3 m altitude.
    assert abs(rig.v.true_state().pos[2] + 3.0) < 0.2
    # FORCE (512) and an unsupported frame are rejected and stop nothing else.
    before = rig.v.stats['rejected_setpoints']
    rig.setpoint(0, 0, -3, mask=2552 | 512)()
    rig.setpoint(0, 0, -3, frame=mav.MAV_FRAME_GLOBAL)()
    rig.run(0.1, each=vel_cmd)
    assert rig.v.stats['rejected_setpoints'] == before + 2


def test_offboard_loss_failsafe_after_com_of_loss_t(rig):
    sp = rig.setpoint(0.0, 0.0, -2.5)
    _arm_and_offboard(rig, sp)
    rig.run(6.0, each=sp)
    pos0 = rig.v.true_state().pos.copy()
    rig.run(0.9)  # COM_OF_LOSS_T = 1.0 s: not yet
    assert rig.v.mode == 'OFFBOARD'
    rig.run(0.3)
    assert rig.v.mode == 'AUTO.LOITER' and rig.v.failsafe_active
    hb = rig.wait(lambda m: m.get_type() == 'HEARTBEAT', 1.5)
    assert (hb.custom_mode, hb.system_status) == (50593792, mav.MAV_STATE_CRITICAL)
    rig.run(3.0)
    np.testing.assert_allclose(rig.v.true_state().pos, pos0, atol=0.1)  # holds
    # Setpoints again: the failsafe clears and the vehicle is back in offboard.
    rig.run(0.5, each=sp)
    assert rig.v.mode == 'OFFBOARD' and not rig.v.failsafe_active


@pytest.mark.parametrize('act, delay, mode', [(4, 0.0, 'AUTO.LAND'), (4, 2.0, 'AUTO.LAND'),
                                              (3, 0.0, 'AUTO.RTL'), (7, 0.0, None)])
def test_offboard_loss_action_com_obl_rc_act(act, delay, mode):
    r = Rig(params={'COM_OBL_RC_ACT': act, 'COM_FAIL_ACT_T': delay, 'COM_OF_LOSS_T': 0.5})
    try:
        sp = r.setpoint(0.0, 0.0, -2.5)
        _arm_and_offboard(r, sp)
        r.run(5.0, each=sp)
        r.run(0.6)
        if mode is None:
            assert not r.v.armed  # 7 = disarm
            return
        if delay > 0:
            assert r.v.mode == 'AUTO.LOITER'
            r.run(delay)
        assert r.v.mode == mode
        if mode == 'AUTO.LAND':
            r.run(8.0)
            assert r.v.true_state().landed
    finally:
        r.close()


def test_takeoff_land_and_auto_disarm_with_landed_states(rig):
    assert rig.command(400, 1.0).result == 0
    assert rig.command(22, 0, 0, 0, math.nan, math.nan, math.nan, math.nan,
                       use_int=False).result == 0
    hb = rig.wait(lambda m: m.get_type() == 'HEARTBEAT', 1.5)
    assert hb.custom_mode == 33816576
    rig.run(1.0)
    assert rig.c.of('EXTENDED_SYS_STATE')[-1].landed_state == mav.MAV_LANDED_STATE_TAKEOFF
    rig.run(5.0)
    np.testing.assert_allclose(rig.v.true_state().pos[2], -2.5, atol=0.15)  # MIS_TAKEOFF_ALT
    assert rig.v.mode == 'AUTO.LOITER'
    assert rig.c.of('EXTENDED_SYS_STATE')[-1].landed_state == mav.MAV_LANDED_STATE_IN_AIR
    assert rig.command(21, 0, 0, 0, math.nan).result == 0
    hb = rig.wait(lambda m: m.get_type() == 'HEARTBEAT', 1.5)
    assert hb.custom_mode == 100925440
    rig.run(1.0)
    assert rig.c.of('EXTENDED_SYS_STATE')[-1].landed_state == mav.MAV_LANDED_STATE_LANDING
    for _ in range(100):
        rig.run(0.05)
        if rig.v.true_state().landed:
            break
    assert rig.v.true_state().landed and rig.v.armed
    rig.run(1.8)
    assert rig.v.armed
    rig.run(0.4)  # COM_DISARM_LAND = 2 s
    assert not rig.v.armed
    assert rig.c.of('EXTENDED_SYS_STATE')[-1].landed_state == mav.MAV_LANDED_STATE_ON_GROUND


def test_return_to_launch_climbs_returns_and_lands():
    r = Rig(params={'RTL_RETURN_ALT': 4.0})
    try:
        sp = r.setpoint(6.0, -4.0, -2.0)
        _arm_and_offboard(r, sp)
        r.run(10.0, each=sp)
        assert r.command(20).result == 0
        hb = r.wait(lambda m: m.get_type() == 'HEARTBEAT', 1.5)
        assert hb.custom_mode == 84148224
        zmin = 0.0
        for _ in range(40):
            r.run(0.5)
            zmin = min(zmin, r.v.true_state().pos[2])
        assert zmin < -3.8
        s = r.v.true_state()
        assert s.landed
        np.testing.assert_allclose(s.pos[:2], [0.0, 0.0], atol=0.3)
    finally:
        r.close()


def test_manual_modes_are_refused_without_rc(rig):
    for main in (1, 2, 3, 5, 7):
        assert rig.command(176, 1, main, 0).result == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert rig.command(176, 1, 4, 4).result == mav.MAV_RESULT_TEMPORARILY_REJECTED  # mission
    assert rig.command(176, 0, 4, 3).result == mav.MAV_RESULT_DENIED  # no custom flag
    assert rig.command(176, 1, 4, 3).result == mav.MAV_RESULT_ACCEPTED
    # Legacy SET_MODE maps onto DO_SET_MODE.
    rig.c.send(mav.MAVLink_set_mode_message(rig.v.sysid, 1, (6 << 16)), rig.addr)
    ack = rig.wait(lambda m: m.get_type() == 'COMMAND_ACK', 1.0)
    assert ack.command == 176 and ack.result == mav.MAV_RESULT_TEMPORARILY_REJECTED


def test_fleet_side_by_side_keeps_ids_and_ports_apart():
    sink = Client()
    clients = [Client() for _ in range(3)]
    fleet = None
    for _ in range(20):
        first = _INSTANCES.take(3)
        try:
            fleet = SimFleet(3, first_instance=first, lockstep=True, gcs=False,
                             api_remote_port=sink.port)
            break
        except OSError:
            continue
    try:
        for c, v in zip(clients, fleet):
            c.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), v.ports['api'])
        fleet.step(0.02)
        c0, v0 = clients[0], fleet[0]
        c0.send(mav.MAVLink_command_long_message(v0.sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
                v0.ports['api'])
        for _ in range(40):
            fleet.step(0.05)
            for c in clients + [sink]:
                c.drain()
        for k, (c, v) in enumerate(zip(clients, fleet)):
            assert {m.get_srcSystem() for m in c.msgs} == {v.sysid}
            assert v.sysid == v.instance + 1 and v.ports['api'][1] == 14580 + v.instance
            assert v.armed == (k == 0)
        assert len({v.ports['api'] for v in fleet}) == 3
    finally:
        if fleet is not None:
            fleet.close()
        for c in clients + [sink]:
            c.close()


def _param_float_to_int(x):
    return struct.unpack('<i', struct.pack('<f', x))[0]


def test_param_protocol(rig):
    rig.c.send(mav.MAVLink_param_request_list_message(rig.v.sysid, 1), rig.addr)
    rig.run(0.2)
    pv = rig.c.of('PARAM_VALUE')
    n = pv[0].param_count
    assert len(pv) == n and sorted(p.param_index for p in pv) == list(range(n))
    by_name = {p.param_id: p for p in pv}
    for name in ('COM_OF_LOSS_T', 'COM_OBL_RC_ACT', 'MPC_XY_VEL_MAX', 'MPC_Z_VEL_MAX_UP',
                 'MPC_Z_VEL_MAX_DN', 'MPC_ACC_HOR', 'MPC_TILTMAX_AIR', 'MAV_SYS_ID'):
        assert name in by_name
    assert by_name['COM_OF_LOSS_T'].param_value == 1.0
    assert by_name['COM_OBL_RC_ACT'].param_type == mav.MAV_PARAM_TYPE_INT32
    assert _param_float_to_int(by_name['MAV_SYS_ID'].param_value) == rig.v.sysid
    # Read by index and by name.
    rig.c.msgs.clear()
    rig.c.send(mav.MAVLink_param_request_read_message(rig.v.sysid, 1, b'', 3), rig.addr)
    rig.c.send(mav.MAVLink_param_request_read_message(rig.v.sysid, 1, b'MPC_ACC_HOR', -1),
               rig.addr)
    rig.c.send(mav.MAVLink_param_request_read_message(rig.v.sysid, 1, b'NO_SUCH', -1),
               rig.addr)
    rig.c.send(mav.MAVLink_param_request_read_message(rig.v.sysid, 1, b'_HASH_CHECK', -1),
               rig.addr)
    rig.run(0.1)
    got = rig.c.of('PARAM_VALUE')
    assert [p.param_index for p in got[:2]] == [3, by_name['MPC_ACC_HOR'].param_index]
    assert len(got) == 3 and got[2].param_id == '_HASH_CHECK'
    h0 = got[2].param_value
    # Set an INT32 (bytewise) and a REAL32; the echo is the acknowledgement.
    rig.c.msgs.clear()
    raw = struct.unpack('<f', struct.pack('<i', 4))[0]
    rig.c.send(mav.MAVLink_param_set_message(rig.v.sysid, 1, b'COM_OBL_RC_ACT', raw, 6),
               rig.addr)
    rig.c.send(mav.MAVLink_param_set_message(rig.v.sysid, 1, b'COM_OF_LOSS_T', 2.5, 9),
               rig.addr)
    rig.c.send(mav.MAVLink_param_request_read_message(rig.v.sysid, 1, b'_HASH_CHECK', -1),
               rig.addr)
    rig.run(0.1)
    got = rig.c.of('PARAM_VALUE')
    assert _param_float_to_int(got[0].param_value) == 4 and got[1].param_value == 2.5
    assert rig.v.param('COM_OBL_RC_ACT') == 4 and rig.v.param('COM_OF_LOSS_T') == 2.5
    assert got[2].param_value != h0


def test_set_and_get_message_interval(rig):
    def rate(seconds=4.0):
        rig.c.msgs.clear()
        rig.run(seconds)
        return len(rig.c.of('ATTITUDE')) / seconds

    assert abs(rate() - 100) <= 1
    assert rig.command(511, 30, 100000).result == mav.MAV_RESULT_ACCEPTED
    assert abs(rate() - 10) <= 0.5
    rig.c.send(mav.MAVLink_command_long_message(rig.v.sysid, 1, 510, 0, 30, 0, 0, 0, 0, 0, 0),
               rig.addr)
    mi = rig.wait(lambda m: m.get_type() == 'MESSAGE_INTERVAL', 1.0)
    assert (mi.message_id, mi.interval_us) == (30, 100000)
    assert rig.command(511, 30, -1).result == mav.MAV_RESULT_ACCEPTED
    assert rate() == 0
    assert rig.command(511, 30, 0).result == mav.MAV_RESULT_ACCEPTED
    assert abs(rate() - 100) <= 1
    assert rig.command(511, 245, 1e6).result == mav.MAV_RESULT_ACCEPTED  # MAVSDK's request
    assert rig.command(511, 253, 1e5).result == mav.MAV_RESULT_FAILED  # no such stream


def test_request_message(rig):
    ack = rig.command(512, 148)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    rig.run(0.1)
    av = rig.c.of('AUTOPILOT_VERSION')[-1]
    assert av.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert not av.capabilities & mav.MAV_PROTOCOL_CAPABILITY_FTP
    rig.c.msgs.clear()
    assert rig.command(512, 242).result == mav.MAV_RESULT_ACCEPTED
    rig.run(0.05)
    home = rig.c.of('HOME_POSITION')[0]
    # Sent on request, not by the 0.5 Hz stream (whose last copy is older than 0.1 s).
    assert rig.v.t - home.time_usec * 1e-6 < 0.1
    assert (home.latitude, home.longitude) == (473977420, 85455940)
    assert rig.command(512, 300).result == mav.MAV_RESULT_DENIED
    rig.c.msgs.clear()
    assert rig.command(520, 1).result == mav.MAV_RESULT_ACCEPTED
    rig.run(0.05)
    assert len(rig.c.of('AUTOPILOT_VERSION')) == 1


def _vision_stream(r, offset, msg_kind='vision'):
    def send():
        s = r.v.true_state()
        p = s.pos + offset
        if msg_kind == 'vision':
            m = mav.MAVLink_vision_position_estimate_message(int(r.v.t * 1e6), *p, 0, 0, 0,
                                                             [math.nan] * 21, 0)
        elif msg_kind == 'odom_enu':
            # The same pose sent in ENU/FLU (frame_id LOCAL_ENU, child LOCAL_ENU).
            from infopath_ros.core import frames
            pe = frames.ned_to_enu(p)
            q = frames.quat_ned_frd_to_enu_flu(s.q)
            m = mav.MAVLink_odometry_message(int(r.v.t * 1e6), 4, 4, *pe, q.tolist(),
                                             math.nan, math.nan, math.nan, 0, 0, 0,
                                             [math.nan] * 21, [math.nan] * 21, 0, 2, 100)
        else:
            m = mav.MAVLink_att_pos_mocap_message(int(r.v.t * 1e6), s.q.tolist(), *p,
                                                  [math.nan] * 21)
        r.c.send(m, r.addr)
    return send


@pytest.mark.parametrize('kind', ['vision', 'odom_enu'])
def test_vision_input_gives_a_local_position_indoors(kind):
    r = Rig(gps=False)
    try:
        offset = np.array([1.0, -2.0, 0.0])
        r.run(0.5)
        assert r.command(400, 1.0).result == mav.MAV_RESULT_TEMPORARILY_REJECTED
        feed = _vision_stream(r, offset, kind)
        r.run(2.0, each=feed, every_s=1 / 30)
        lp = r.c.of('LOCAL_POSITION_NED')[-1]
        np.testing.assert_allclose([lp.x, lp.y, lp.z], r.v.true_state().pos + offset,
                                   atol=0.02)
        st = r.c.of('SYS_STATUS')[-1]
        for f in ('present', 'enabled', 'health'):
            assert getattr(st, f'onboard_control_sensors_{f}') & 0x80
        assert st.onboard_control_sensors_health & 0x10000000
        assert r.command(400, 1.0, each=feed).result == mav.MAV_RESULT_ACCEPTED
        # Offboard in the vision frame: the truth ends at target - offset.
        sp = r.setpoint(0.0, 0.0, -1.5)
        r.run(1.3, each=lambda: (feed(), sp()), every_s=1 / 30)
        assert r.command(176, 1, 6, 0, each=lambda: (feed(), sp())).result == 0
        r.run(8.0, each=lambda: (feed(), sp()), every_s=1 / 30)
        np.testing.assert_allclose(r.v.true_state().pos, np.array([0, 0, -1.5]) - offset,
                                   atol=0.1)
        # Vision lost: health bit drops after 1 s.
        r.run(1.5, each=sp)
        assert not r.c.of('SYS_STATUS')[-1].onboard_control_sensors_health & 0x80
    finally:
        r.close()


def test_att_pos_mocap_is_not_fused_unless_asked():
    for fuse in (False, True):
        r = Rig(gps=False, fuse_mocap=fuse)
        try:
            r.run(1.0, each=_vision_stream(r, np.zeros(3), 'mocap'), every_s=1 / 30)
            assert (r.v.stats['mocap_ignored'] > 0) == (not fuse)
            accepted = r.command(400, 1.0).result == mav.MAV_RESULT_ACCEPTED
            assert accepted == fuse
        finally:
            r.close()


def test_real_time_mode_runs_at_wall_clock():
    c = Client()
    v = _vehicle(c, lockstep=False)
    try:
        import time
        v.start()
        t0 = time.monotonic()
        hb = []
        while time.monotonic() - t0 < 10.0 and len(hb) < 3:
            c.drain()
            hb = c.of('HEARTBEAT')
            time.sleep(0.01)
        elapsed = time.monotonic() - t0
        assert len(hb) >= 3
        # Three 1 Hz heartbeats (the first at t = 0) need about two seconds of wall clock.
        assert 1.5 < elapsed < 4.0
        with pytest.raises(RuntimeError):
            v.step(0.1)
    finally:
        v.close()
        c.close()


def test_signing_rejects_unsigned_commands():
    from infopath_ros.mavlink.link import setup_signing

    key = bytes(range(32))
    r = Rig(signing_key=key)
    try:
        r.run(1.2)
        assert r.c.of('HEARTBEAT')  # unsigned HEARTBEAT latched the partner (allow-list)
        assert all(d[2] & 0x01 for d in r.c.raw)  # every frame signed
        assert r.command(400, 1.0) is None and not r.v.armed
        setup_signing(r.c.mav, key, link_id=1)
        assert r.command(400, 1.0).result == mav.MAV_RESULT_ACCEPTED
    finally:
        r.close()


def _mutations(rng, valid):
    out = [rng.bytes(int(rng.integers(1, 300))) for _ in range(150)]
    for frame in valid:
        b = bytearray(frame)
        for _ in range(4):
            f = bytearray(b)
            for _ in range(int(rng.integers(1, 4))):
                i = int(rng.integers(0, len(f)))
                f[i] ^= 1 << int(rng.integers(0, 8))
            out.append(bytes(f))
        out.append(bytes(b[:int(rng.integers(1, len(b)))]))            # truncated
        bad = bytearray(b)
        bad[-1] ^= 0xFF
        out.append(bytes(bad))                                           # bad CRC
        wl = bytearray(b)
        wl[1] = int(rng.integers(0, 256))
        out.append(bytes(wl))                                            # wrong length
        out.append(bytes(b) + rng.bytes(int(rng.integers(1, 40))))        # trailing junk
        out.append(bytes(b[:len(b) // 2]) + bytes(b))                     # spliced
    return out


def test_fuzz_never_crashes_and_the_vehicle_keeps_answering(rig):
    rng = np.random.default_rng(0)
    m = mav.MAVLink(None, 255, 190)
    sid = rig.v.sysid
    valid = [mav.MAVLink_command_long_message(sid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(m),
             mav.MAVLink_set_position_target_local_ned_message(
                 0, sid, 1, 1, 2552, 1, 2, -3, 0, 0, 0, 0, 0, 0, 0.3, 0).pack(m),
             mav.MAVLink_param_set_message(sid, 1, b'MPC_XY_VEL_MAX', 3.0, 9).pack(m),
             mav.MAVLink_odometry_message(0, 1, 1, 1, 2, 3, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0,
                                          [0] * 21, [0] * 21, 0, 2, 100).pack(m),
             mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(m)]
    datagrams = _mutations(rng, valid)
    # Well-formed messages with hostile values: NaN, inf, huge numbers.
    for val in (math.nan, math.inf, -math.inf, 1e30, -1e38):
        datagrams.append(mav.MAVLink_command_long_message(sid, 1, 176, 0, 1, val, val, 0, 0, 0,
                                                          0).pack(m))
        datagrams.append(mav.MAVLink_command_long_message(sid, 1, 511, 0, val, val, 0, 0, 0,
                                                          0, 0).pack(m))
        datagrams.append(mav.MAVLink_set_position_target_local_ned_message(
            0, sid, 1, 1, 0, val, val, val, val, val, val, val, val, val, val, val).pack(m))
        datagrams.append(mav.MAVLink_vision_position_estimate_message(
            0, val, val, val, val, val, val, [val] * 21, 0).pack(m))
        datagrams.append(mav.MAVLink_param_set_message(sid, 1, b'MPC_ACC_HOR', val,
                                                       9).pack(m))
    for k, d in enumerate(datagrams):
        rig.c.send_raw(d, rig.addr)
        if k % 20 == 0:
            rig.v.step(0.01)
    rig.run(1.0)
    assert rig.v.stats['malformed'] > 100
    assert np.all(np.isfinite(rig.v.true_state().pos))
    assert np.isfinite(rig.v.param('MPC_ACC_HOR'))
    # Still alive: heartbeats keep coming and a command is answered.
    rig.c.msgs.clear()
    rig.run(1.5)
    assert rig.c.of('HEARTBEAT')
    ack = rig.command(400, 0.0, 21196)
    assert ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED


_MAVSDK_SCRIPT = textwrap.dedent("""
    import asyncio, json, os, sys
    from mavsdk.asyncio import Mavsdk, Configuration, ComponentType
    from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
    from mavsdk.logging import log_subscribe

    log_subscribe(lambda *a, **k: True)
    out = {}

    async def main(port):
        m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        await m.add_any_connection(f'udpin://127.0.0.1:{port}')
        system = await m.first_autopilot(timeout_s=20.0)
        out['connected'] = system is not None
        tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        health = None
        for _ in range(100):
            await asyncio.sleep(0.1)
            h = await tel.health()
            if h is not None and h.is_local_position_ok and h.is_armable \\
                    and h.is_home_position_ok and h.is_global_position_ok:
                health = h
                break
        out['health'] = None if health is None else {
            k: bool(getattr(health, k)) for k in ('is_local_position_ok', 'is_armable',
                                                  'is_global_position_ok',
                                                  'is_home_position_ok',
                                                  'is_gyrometer_calibration_ok')}
        await act.arm()
        out['armed'] = True
        await off.set_position_ned(PositionNedYaw(0.0, 0.0, 0.0, 0.0))
        await asyncio.sleep(1.5)
        await off.start()
        out['offboard'] = True
        await off.set_position_ned(PositionNedYaw(1.0, 1.0, -2.0, 0.0))
        settled = 0
        for _ in range(200):
            await asyncio.sleep(0.1)
            pv = await tel.position_velocity_ned()
            if pv is not None:
                p = [pv.position.north_m, pv.position.east_m, pv.position.down_m]
                out['pos'] = p
                near = max(abs(p[0] - 1), abs(p[1] - 1), abs(p[2] + 2)) < 0.05
                settled = settled + 1 if near else 0
                if settled >= 10:
                    break
        out['flight_mode'] = FlightMode(int(await tel.flight_mode())).name
        print('RESULT ' + json.dumps(out), flush=True)

    try:
        asyncio.run(main(int(sys.argv[1])))
    except Exception as exc:
        out['error'] = repr(exc)
        print('RESULT ' + json.dumps(out), flush=True)
    os._exit(0)
""")


def test_real_mavsdk_connects_arms_and_flies_an_offboard_hop(tmp_path):
    pytest.importorskip('mavsdk', reason='install the test extras (mavsdk)')
    # A free port for MAVSDK to listen on: bind, read it, release it (a short race).
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(('127.0.0.1', 0))
    port = probe.getsockname()[1]
    probe.close()
    c = Client()
    v = _vehicle(c, lockstep=False, api_remote_port=port)
    c.close()
    script = tmp_path / 'mavsdk_hop.py'
    script.write_text(_MAVSDK_SCRIPT)
    try:
        v.start()
        proc = subprocess.run([sys.executable, str(script), str(port)], capture_output=True,
                              text=True, timeout=90)
        lines = [ln for ln in proc.stdout.splitlines() if ln.startswith('RESULT ')]
        assert lines, proc.stdout + proc.stderr
        out = json.loads(lines[-1][7:])
        assert 'error' not in out, (out, v.statustexts, v.stats)
        assert out['connected'] and out['armed'] and out['offboard']
        assert out['health'] is not None and all(out['health'].values()), out
        assert out['flight_mode'] == 'OFFBOARD'  # MAVSDK's watchdog did not stop the stream
        np.testing.assert_allclose(out['pos'], [1.0, 1.0, -2.0], atol=0.05)
        np.testing.assert_allclose(v.true_state().pos, [1.0, 1.0, -2.0], atol=0.06)
        assert v.partner()[1] == port
    finally:
        v.close()


def test_cli_runs_a_lockstep_fleet_and_reports_usage_errors(capsys):
    import argparse

    from infopath_ros.cli import sitl as cli

    parser = cli.add_arguments(argparse.ArgumentParser())
    for _ in range(20):
        first = _INSTANCES.take(2)
        args = parser.parse_args(['--instances', '2', '--first-instance', str(first),
                                  '--lockstep', '--duration', '2', '--no-gcs'])
        rc = cli.run(args)
        if rc != 1:
            break
    assert rc == 0
    out = capsys.readouterr().out
    assert f'sysid {first + 1}' in out and f'sysid {first + 2}' in out
    assert 'for 2.0 s simulated' in out
    assert cli.run(parser.parse_args(['--instances', '0'])) == 2


_ROS_ROOTS = ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'geometry_msgs', 'std_msgs',
              'launch', 'launch_ros', 'rosidl_runtime_py')

_CHILD_WITHOUT_ROS = textwrap.dedent("""
    import multiprocessing, os, sys
    from infopath_ros.sitl import fleet, fleet_process, vehicle
    before = sorted({m.split('.')[0] for m in sys.modules})
    replies = []
    for instance in map(int, sys.argv[1:]):
        recv, send = multiprocessing.Pipe(duplex=False)
        rows = multiprocessing.RawArray('d', [float('nan')] * len(fleet_process.FIELDS))
        control = multiprocessing.RawArray('B', [1, 1])   # stop at once, radio up
        ns = {'first_instance': instance, 'scale': 1.0, 'start': [0.0, 0.0],
              'bridge_ports': [9]}
        fleet_process._child_main(send, ns, rows, control, multiprocessing.Lock(),
                                  os.getppid())
        replies.append(recv.recv()[0])
        if replies[-1] == 'ok':
            break
    print(replies[-1], rows[0] == 0.0 and rows[4] == 1.0)   # t, qw of the copy
    print(','.join(before))
    print(','.join(sorted({m.split('.')[0] for m in sys.modules})))
    print('infopath_ros.nodes.sitl_truth' in sys.modules)
""")


def test_the_vehicles_and_their_process_load_no_ros():
    """
    sitl.vehicle, sitl.fleet and sitl.fleet_process, and the vehicles' child, import no ROS.

    The child (:func:`fleet_process._child_main`, run here in a fresh interpreter with its
    stop byte set) creates its vehicles with :func:`fleet.make_vehicles`, not through the
    ``sitl_truth`` ROS node's module.
    """
    candidates = [str(_INSTANCES.take()) for _ in range(5)]
    out = subprocess.run([sys.executable, '-c', _CHILD_WITHOUT_ROS, *candidates],
                         capture_output=True, text=True, timeout=120,
                         cwd=os.path.join(os.path.dirname(__file__), '..'))
    assert out.returncode == 0, out.stderr
    reply, imported, after, truth_node = out.stdout.splitlines()
    assert reply == 'ok True', out.stdout   # the child ran and copied its vehicle's truth
    for roots in (imported.split(','), after.split(',')):
        assert 'infopath_ros' in roots and 'pymavlink' in roots
        assert not set(roots) & set(_ROS_ROOTS), set(roots) & set(_ROS_ROOTS)
    assert truth_node == 'False'
