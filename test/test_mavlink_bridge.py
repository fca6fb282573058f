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

"""The MAVLink bridge (``infopath_ros.mavlink.bridge``) against a lockstep SimVehicle."""

import math
import os
import socket

from infopath_ros.mavlink.bridge import BridgeLink
from infopath_ros.mavlink.link import Codec, mavlink as mav
from infopath_ros.sitl import SimVehicle
import numpy as np
import pytest

# Instances 200.. + a per-process offset: apart from test_sitl_vehicle's 20..199 range and
# from concurrent runs of this file.
_BASE = 200 + (os.getpid() * 13) % 40
_next = [0]
DT = 0.01


def _instance():
    _next[0] += 1
    return _BASE + (_next[0] % 15)


def _ned_to_enu(v):
    # Independent of core.frames: ENU = (N->y, E->x, D->-z).
    v = np.asarray(v, dtype=float)
    return np.array([v[1], v[0], -v[2]])


def _rot(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


class Pair:
    """A bridge (udpin on an ephemeral port) and a lockstep vehicle that sends to it."""

    def __init__(self, *, vehicle_kw=None, **bridge_kw):
        for _ in range(30):
            inst = _instance()
            self.b = BridgeLink('udpin:127.0.0.1:0', target_sysid=inst + 1, **bridge_kw)
            try:
                self.v = self._vehicle(inst, vehicle_kw)
                break
            except OSError:
                self.b.close()
        else:
            raise RuntimeError('no free instance')
        self.inst = inst
        self.vehicle_kw = vehicle_kw
        self.t = 0.0  # the bridge's clock (= vehicle time while the vehicle runs)

    def _vehicle(self, inst, kw):
        return SimVehicle(inst, lockstep=True, gcs=False, api_remote_port=self.b.address[1],
                          **(kw or {}))

    def restart_vehicle(self):
        """Reboot: a fresh vehicle on the same instance (disarmed, in Hold, on the ground)."""
        self.v.close()
        self.v = self._vehicle(self.inst, self.vehicle_kw)
        self.v.t = self.t  # keep one clock for the test's bookkeeping

    def run(self, seconds, *, each=None, vehicle=True):
        """Advance ``seconds`` in DT ticks; ``each(t)`` feeds the bridge first."""
        for _ in range(int(round(seconds / DT))):
            if each is not None:
                each(self.t)
            self.b.tick(self.t)
            if vehicle:
                self.v.step(DT)
                self.t = self.v.t
            else:
                self.t += DT
            self.b.poll(self.t)

    def until(self, pred, timeout_s, *, each=None):
        """Run until ``pred()`` holds; return the time it took or None."""
        t0 = self.t
        while self.t - t0 < timeout_s:
            self.run(DT, each=each)
            if pred():
                return self.t - t0
        return None

    def close(self):
        self.b.close()
        self.v.close()


@pytest.fixture
def pair():
    p = Pair()
    yield p
    p.close()


def _hover(pair, x=0.0, y=0.0, yaw=0.0):
    return lambda t: pair.b.set_setpoint([x, y], yaw, t)


def test_arms_and_enters_offboard_by_px4_rules(pair):
    log = []
    first_sp = []

    def each(t):
        if not first_sp:
            first_sp.append(t)
        pair.b.set_setpoint([0.0, 0.0], 0.0, t)
        log.append((t, pair.v.mode, pair.v.armed))

    took = pair.until(lambda: pair.b.offboard_engaged, 6.0, each=each)
    assert took is not None, f'not engaged: {pair.b.events} {pair.b.stats}'
    t_off = next(t for t, m, _ in log if m == 'OFFBOARD')
    t_arm = next(t for t, _, a in log if a)
    # PX4: > 1 s of > 2 Hz stream before the switch, then arm in offboard; nothing refused.
    assert t_off - first_sp[0] > 1.0
    assert t_arm >= t_off
    assert pair.b.stats['refused'] == 0
    # One DO_SET_MODE, one ARM: each accepted command waits for the heartbeat that shows
    # its effect instead of being re-sent every poll (it was ~170 commands).
    assert pair.b.stats['commands_sent'] == 2, pair.b.stats
    assert pair.b.stats['setpoints_sent'] / (t_arm - first_sp[0]) >= 20.0
    level, _ = pair.b.health()
    assert level == 0


def test_follows_a_moving_setpoint_with_feedforward(pair):
    r, w, alt = 1.0, 0.5, 1.5  # a 1 m circle at 0.5 m/s

    def circle(t):
        pair.b.set_setpoint([r * math.cos(w * t), r * math.sin(w * t)], w * t + math.pi / 2,
                            t)

    assert pair.until(lambda: pair.b.offboard_engaged, 6.0, each=circle) is not None
    pair.run(6.0, each=circle)  # climb and settle onto the circle
    errs = []

    def record(t):
        circle(t)
        p = _ned_to_enu(pair.v.true_state().pos)
        errs.append(np.linalg.norm(p - [r * math.cos(w * t), r * math.sin(w * t), alt]))

    pair.run(10.0, each=record)
    p50, p99 = np.percentile(errs, [50, 99])
    assert p99 < 0.1 and p50 < 0.08, f'tracking error p50 {p50:.3f} m, p99 {p99:.3f} m'


def test_odometry_is_enu_flu_of_the_ned_truth(pair):
    def circle(t):
        pair.b.set_setpoint([math.cos(0.8 * t), math.sin(0.8 * t)], 0.3 * t, t)

    assert pair.until(lambda: pair.b.offboard_engaged, 6.0, each=circle) is not None
    pair.run(4.0, each=circle)
    for _ in range(5):
        pair.run(0.37, each=circle)
        s, o = pair.v.true_state(), pair.b.odometry
        # Samples are up to one stream period old (LOCAL_POSITION_NED at 30 Hz).
        lag = 1.5 / 30.0 * 1.2
        np.testing.assert_allclose(o.position, _ned_to_enu(s.pos), atol=lag * 1.2)
        np.testing.assert_allclose(o.velocity_enu, _ned_to_enu(s.vel), atol=0.1)
        # Body x (forward) and z (up in FLU, down in FRD) as seen in the world frames.
        r_ned = _rot(s.q)
        r_enu = _rot(o.q_enu_flu)
        np.testing.assert_allclose(r_enu[:, 0], _ned_to_enu(r_ned[:, 0]), atol=0.05)
        np.testing.assert_allclose(r_enu[:, 2], -_ned_to_enu(r_ned[:, 2]), atol=0.05)
        np.testing.assert_allclose(r_enu.T @ o.velocity_enu, o.velocity_flu, atol=1e-9)


def test_vision_is_forwarded_and_fused():
    p = Pair(vehicle_kw={'gps': False})
    try:
        offset = np.array([0.4, -0.3, 0.0])  # the mocap frame is offset from the truth

        def feed(t):
            pos, q = p.v.true_pose_enu()
            p.b.set_mocap(pos + offset, q, t)
            p.b.set_setpoint([0.0, 0.0], 0.0, t)

        took = p.until(lambda: p.b.offboard_engaged, 8.0, each=feed)
        assert took is not None, f'never engaged without GPS: {p.b.events}'
        assert p.v.stats['vision_fused'] > 0
        p.run(3.0, each=feed)
        rate = p.b.stats['vision_sent'] / p.t
        assert 28.0 <= rate <= 51.0, rate
        # The vehicle's estimate is in the vision frame: odometry = truth + offset.
        np.testing.assert_allclose(p.b.odometry.position, p.v.true_pose_enu()[0] + offset,
                                   atol=0.08)
        # And it flies in that frame: the truth sits at setpoint - offset.
        np.testing.assert_allclose(p.v.true_pose_enu()[0][:2], -offset[:2], atol=0.1)
    finally:
        p.close()


def test_link_loss_within_1s_and_reengage_after_restart(pair):
    hover = _hover(pair)
    assert pair.until(lambda: pair.b.offboard_engaged, 6.0, each=hover) is not None
    t_stop = pair.t
    pair.run(2.0, each=hover, vehicle=False)  # the vehicle stops: no more heartbeats
    lost = [t for t, e in pair.b.events if e == 'link lost']
    assert lost and lost[0] - t_stop <= 1.0 + 2 * DT, pair.b.events
    assert not pair.b.link_ok and pair.b.health()[0] == 2
    pair.restart_vehicle()
    assert not pair.v.armed
    took = pair.until(lambda: pair.b.offboard_engaged, 8.0, each=hover)
    assert took is not None, pair.b.events
    assert pair.v.mode == 'OFFBOARD' and pair.v.armed


def _mutations(rng, valid):
    out = [rng.bytes(int(rng.integers(1, 300))) for _ in range(100)]
    for _ in range(200):
        d = bytearray(valid[int(rng.integers(len(valid)))])
        kind = rng.integers(4)
        if kind == 0:
            d = d[:int(rng.integers(1, len(d)))]
        elif kind == 1:
            for _ in range(int(rng.integers(1, 4))):
                d[int(rng.integers(len(d)))] = int(rng.integers(256))
        elif kind == 2:
            d = d + rng.bytes(int(rng.integers(1, 40)))
        else:
            d = bytes([0xFD]) + bytes(d[1:6]) + rng.bytes(int(rng.integers(0, 300)))
        out.append(bytes(d))
    return out


def test_random_and_mutated_datagrams_do_not_crash_it(pair):
    rng = np.random.default_rng(7)
    hover = _hover(pair)
    assert pair.until(lambda: pair.b.offboard_engaged, 6.0, each=hover) is not None
    c = Codec(pair.v.sysid, 1)
    valid = [c.pack(mav.MAVLink_heartbeat_message(2, 12, 129, 6 << 16, 4, 3)),
             c.pack(mav.MAVLink_local_position_ned_message(1, 1, 2, 3, 4, 5, 6)),
             c.pack(mav.MAVLink_command_ack_message(176, 0)),
             c.pack(mav.MAVLink_sys_status_message(0, 0, 0, 0, 12000, -1, -1, 0, 0, 0, 0,
                                                   0, 0))]
    bad = _mutations(rng, valid)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for i in range(0, len(bad), 10):
            for d in bad[i:i + 10]:
                s.sendto(d, pair.b.address)
            pair.run(0.03, each=hover)
    finally:
        s.close()
    assert pair.b.stats['malformed'] > 100
    pair.run(0.5, each=hover)
    assert pair.b.offboard_engaged and pair.b.link_ok
    # A well-formed heartbeat of another system (disarmed, in Land) is ignored.
    other = Codec(pair.v.sysid + 1, 1)
    foreign = pair.b.stats['foreign']
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.sendto(other.pack(mav.MAVLink_heartbeat_message(2, 12, 0, (4 << 16) | (6 << 24),
                                                          3, 3)), pair.b.address)
        pair.run(0.1, each=hover)
    finally:
        s.close()
    assert pair.b.stats['foreign'] == foreign + 1
    assert pair.b.offboard_engaged and pair.b.mode == 'OFFBOARD'


def test_out_of_limit_setpoints_are_clamped_by_the_vehicle():
    pair = Pair(vehicle_kw={'params': {'MPC_XY_VEL_MAX': 3.0}})
    try:
        _clamped(pair)
    finally:
        pair.close()


def _clamped(pair):
    hover = _hover(pair)
    assert pair.until(lambda: pair.b.offboard_engaged, 6.0, each=hover) is not None
    pair.run(4.0, each=hover)
    vmax = pair.v.param('MPC_XY_VEL_MAX')
    speeds = []

    def far(t):
        pair.b.set_setpoint([60.0, 0.0], 0.0, t)  # a jump: ff clipped, vehicle clamps
        speeds.append(np.linalg.norm(pair.v.true_state().vel[:2]))

    pair.run(6.0, each=far)
    assert np.max(np.linalg.norm(pair.b.velocity_feedforward(pair.t))) <= 5.0 + 1e-9
    assert max(speeds) <= vmax * 1.05, (max(speeds), vmax)
    assert max(speeds) > 0.8 * vmax  # it did try to go: the clamp is active, not idle


def test_signing_key_must_match():
    """Same key: engages. No key or a wrong one on the bridge: refused. Keyless vehicle: PX4's."""
    key = bytes(range(32))
    p = Pair(signing_key=key, vehicle_kw={'signing_key': key})
    try:
        assert p.until(lambda: p.b.offboard_engaged, 6.0, each=_hover(p)) is not None
    finally:
        p.close()
    q = Pair(vehicle_kw={'signing_key': key})  # an unsigned bridge: commands refused
    try:
        q.run(4.0, each=_hover(q))
        assert q.b.link_ok and not q.v.armed and q.v.mode != 'OFFBOARD'
    finally:
        q.close()
    wrong = bytes(range(1, 33))
    r = Pair(signing_key=wrong, vehicle_kw={'signing_key': key})  # a wrongly signed one
    try:
        r.run(4.0, each=_hover(r))
        assert r.b.link_ok and not r.v.armed and r.v.mode != 'OFFBOARD'
    finally:
        r.close()
    # Without a key on the vehicle, PX4 takes signed and unsigned messages alike.
    u = Pair(signing_key=key)
    try:
        assert u.until(lambda: u.b.offboard_engaged, 6.0, each=_hover(u)) is not None
    finally:
        u.close()


@pytest.mark.parametrize('kw', [{'setpoint_rate_hz': 10.0}, {'vision_rate_hz': 60.0},
                                {'warmup_s': 0.5}, {'altitude_m': -1.0},
                                {'target_sysid': 0}, {'scale': math.nan}])
def test_bad_settings_are_refused_by_name(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        BridgeLink('udpin:127.0.0.1:0', **kw)


def test_stamped_setpoints_give_exact_feedforwards_whatever_their_arrival_jitter():
    """
    ``stamp_rate``: differences of the stamps, not of the jittery arrival times.

    A graph on simulated time at 0.1 x real time: 3 cm per 10 ms step of stamps is 0.3 m/s;
    arrivals 100 +- 40 ms apart. Without stamps the same stream gives wrong feed-forwards.
    """
    rng = np.random.default_rng(0)
    arrivals = 10.0 + np.cumsum(0.1 + rng.uniform(-0.04, 0.04, 12))
    stamped = BridgeLink('udpin:127.0.0.1:0', stamp_rate=0.1, ff_timeout_s=0.3)
    timed = BridgeLink('udpin:127.0.0.1:0', ff_timeout_s=0.3)
    try:
        worst = 0.0
        for k, now in enumerate(arrivals):
            for b in (stamped, timed):
                b.set_setpoint([0.03 * k, 0.0], 0.0, now, stamp=0.01 * k)
            if k >= 2:
                np.testing.assert_allclose(stamped.velocity_feedforward(now), [0.3, 0.0, 0.0],
                                           atol=1e-9)
                np.testing.assert_allclose(stamped.acceleration_feedforward(now), 0.0,
                                           atol=1e-9)
                worst = max(worst, abs(timed.velocity_feedforward(now)[0] - 0.3))
        assert worst > 0.05
        # Stale (no setpoint for longer than ff_timeout_s): no feed-forward either way.
        assert not np.any(stamped.velocity_feedforward(arrivals[-1] + 0.31))
    finally:
        stamped.close()
        timed.close()
    with pytest.raises(ValueError, match='stamp_rate'):
        BridgeLink('udpin:127.0.0.1:0', stamp_rate=0.0)


def test_repeated_setpoints_keep_the_feedforward_velocity_true(pair):
    """A holding follower repeats its setpoint; the next move's velocity is not inflated."""
    b = pair.b
    b.set_setpoint([0.0, 0.0], 0.0, 10.00)
    b.set_setpoint([0.0, 0.0], 0.0, 10.04)   # a keep-alive repeat, 40 ms later
    b.set_setpoint([0.03, 0.0], 0.0, 10.05)  # the next step: 3 cm in 50 ms
    np.testing.assert_allclose(b.velocity_feedforward(10.05), [0.6, 0.0, 0.0], atol=1e-9)
    # And while holding past the feed-forward timeout, no velocity is commanded.
    b.set_setpoint([0.03, 0.0], 0.0, 10.40)
    np.testing.assert_allclose(b.velocity_feedforward(10.40), 0.0)


def _received_types(pair, seconds, each=None):
    """Run ``seconds`` and return the types of the vehicle's messages the bridge decoded."""
    seen = []
    handle = pair.b._handle

    def spy(msg, now):
        seen.append(msg.get_type())
        return handle(msg, now)

    pair.b._handle = spy
    try:
        pair.run(seconds, each=each)
    finally:
        pair.b._handle = handle
    return seen


def test_unread_streams_are_switched_off_at_link_up_and_again_after_a_reboot():
    from collections import Counter

    from infopath_ros.mavlink.bridge import QUIET_STREAM_IDS, READ_STREAMS

    kept = set(READ_STREAMS) | {'HEARTBEAT', 'COMMAND_ACK'}
    loud = Pair(quiet_streams=False)
    quiet = Pair()
    try:
        # Without it: PX4's whole onboard set, ~390 messages a second, most unread.
        before = Counter(_received_types(loud, 2.0))
        assert sum(before.values()) / 2.0 > 300
        assert {'ATTITUDE', 'HIGHRES_IMU', 'GLOBAL_POSITION_INT'} <= set(before)
        assert loud.b.stats['stream_commands'] == 0
        # With it: after link-up only what the bridge reads still comes, at PX4's rates.
        quiet.run(1.0)
        assert quiet.b.link_ok
        assert quiet.b.stats['stream_commands'] == len(QUIET_STREAM_IDS)
        after = Counter(_received_types(quiet, 2.0))
        assert set(after) <= kept, set(after) - kept
        assert after['LOCAL_POSITION_NED'] / 2.0 == pytest.approx(30.0, abs=2.0)
        assert after['ATTITUDE_QUATERNION'] / 2.0 == pytest.approx(50.0, abs=2.0)
        # The vehicle says so (MAV_CMD_GET_MESSAGE_INTERVAL's state, independent of us).
        api = quiet.v.links[0]
        assert api.name == 'api' and api.streams[mav.MAVLINK_MSG_ID_ATTITUDE][0] is None
        assert all(api.streams[i][0] is None for i in QUIET_STREAM_IDS if i in api.streams)
        # A reboot inside the link timeout (the streams never stop): the bridge notices
        # the unread streams a second later and sends the switch-offs again.
        quiet.restart_vehicle()
        rebooted = Counter(_received_types(quiet, 3.0))
        assert quiet.b.link_ok and quiet.b.stats['link_losses'] == 0
        assert quiet.b.stats['stream_commands'] == 2 * len(QUIET_STREAM_IDS)
        assert set(Counter(_received_types(quiet, 1.0))) <= kept
        assert 'ATTITUDE' in rebooted
        # And it still engages and flies as before.
        took = quiet.until(lambda: quiet.b.offboard_engaged, 6.0, each=_hover(quiet))
        assert took is not None, quiet.b.events
    finally:
        loud.close()
        quiet.close()
