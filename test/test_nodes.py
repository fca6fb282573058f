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
Every node alone: publish its inputs, wait (with timeouts, spinning) for its outputs.

Each test gives its nodes their own team namespace (``/t<N>``), so transient-local
messages of one test never reach another. Expected values are computed here
independently: the basis by its formula (2.28), the adaptation step by solving the
semi-implicit system directly, the waypoint law with a brute-force Voronoi labelling.
"""

import io
import itertools
import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from infopath_ros.core.errors import ConfigError
from infopath_ros.core.paths import steps_before_reaching, trailing_mean_offset_bound
from infopath_ros.nodes.adaptation_node import AdaptationNode
from infopath_ros.nodes.clock_node import ClockNode
from infopath_ros.nodes.environment_node import EnvironmentNode
from infopath_ros.nodes.follower_node import FollowerNode
from infopath_ros.nodes.markers_node import MarkersNode
from infopath_ros.nodes.mission_node import cut_off, MissionNode
from infopath_ros.nodes.mocap_node import MocapNode
from infopath_ros.nodes.path_controller_node import LEARNING_LEAD, PathControllerNode
from infopath_ros.nodes.persistent_node import PersistentNode
from infopath_ros.ros import conversions as cv
from infopath_ros.ros.lockstep import held_until
from infopath_ros.ros.polled import PolledSubscriptions
from infopath_ros.ros.qos import COMMAND, LATCHED, SENSOR, STATE, TRACK
from nav_msgs.msg import Path
import numpy as np
import pytest
from rcl_interfaces.msg import Log
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Bool, String, UInt8MultiArray
from visualization_msgs.msg import MarkerArray


DT = 0.01
SQUARE = [0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0]
_ids = itertools.count()


@pytest.fixture(scope='module', autouse=True)
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


class Harness:
    """A test node plus the node(s) under test on one executor."""

    def __init__(self):
        self.team = f'/t{next(_ids)}'
        self.node = rclpy.create_node(f'harness{self.team[2:]}', namespace=self.team)
        self.ex = SingleThreadedExecutor()
        self.ex.add_node(self.node)
        self.nodes = []
        self.got = {}
        self.diag = {}
        self.logs = []
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, LATCHED)
        rosout_qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(Log, '/rosout', self.logs.append, rosout_qos)

    def start(self, cls, ns='', **params):
        """Create a node under test in ``<team>/<ns>`` with parameter overrides."""
        namespace = f'{self.team}/{ns}' if ns else self.team
        node = cls(namespace=namespace,
                   parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        self.ex.add_node(node)
        self.nodes.append(node)
        return node

    def _on_diag(self, msg):
        for st in msg.status:
            self.diag[st.name] = st

    def status(self, node):
        """Return the newest DiagnosticStatus of a node under test."""
        return self.diag.get(f'infopath: {node.get_fully_qualified_name()}')

    def pub(self, msg_type, topic, qos=STATE):
        return self.node.create_publisher(msg_type, f'{self.team}/{topic}', qos)

    def sub(self, msg_type, topic, qos=STATE):
        out = self.got.setdefault(topic, [])
        self.node.create_subscription(msg_type, f'{self.team}/{topic}', out.append, qos)
        return out

    def wait(self, predicate, timeout=10.0):
        """Spin until ``predicate()`` or ``timeout``; return its last value."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            self.ex.spin_once(timeout_sec=0.02)
        return bool(predicate())

    def spin_for(self, seconds):
        """Spin for a while (only to show that something does *not* happen)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.02)

    def close(self):
        for n in self.nodes:
            self.ex.remove_node(n)
            n.destroy_node()
        self.node.destroy_node()


@pytest.fixture
def h():
    harness = Harness()
    yield harness
    harness.close()


def stamp(k):
    return cv.stamp_of_step(k, epoch_s=0.0, dt=DT)


def steps_of(msgs):
    return [cv.step_of_stamp(m.header.stamp, epoch_s=0.0, dt=DT) for m in msgs]


def basis_formula(points, grid=(2, 2), sigma=0.4, rho=0.5, box=(0.0, 0.0, 1.0, 1.0)):
    """(2.28) written out: truncated Gaussians at the centres of a grid of squares."""
    x0, y0, x1, y1 = box
    nx, ny = grid
    cx = x0 + (np.arange(nx) + 0.5) * (x1 - x0) / nx
    cy = y0 + (np.arange(ny) + 0.5) * (y1 - y0) / ny
    centres = np.array([(x, y) for y in cy for x in cx])
    p = np.atleast_2d(points)
    d2 = ((p[:, None, :] - centres[None]) ** 2).sum(axis=2)
    g = np.exp(-d2 / (2 * sigma ** 2)) / (2 * math.pi * sigma ** 2)
    gt = math.exp(-rho ** 2 / (2 * sigma ** 2)) / (2 * math.pi * sigma ** 2)
    return np.where(d2 < rho ** 2, np.maximum(g - gt, 0.0), 0.0), centres


BASIS = {'region': SQUARE, 'basis_grid': [2, 2], 'basis_sigma': 0.4, 'basis_rho_trunc': 0.5}


def progress_msg(k, laps, target=1, xy=(0.0, 0.0)):
    return cv.cloud_to_msg({'x': [xy[0]], 'y': [xy[1]], 'target': [target],
                            'reached': [laps * 4], 'laps': [laps]}, stamp=stamp(k))


def lap_status_msg(k, done, hold=0):
    """Return a follower's lap_status of step ``k`` (laps flown or not), held ``hold``."""
    return cv.cloud_to_msg({'done': [float(done)], 'hold': [float(hold)]}, stamp=stamp(k))


def basis_cloud(k, values, name, centres):
    return cv.cloud_to_msg({'x': centres[:, 0], 'y': centres[:, 1], name: values},
                           stamp=stamp(k))


def dropped(h, node, topic):
    st = h.status(node)
    return st is not None and any(kv.key == f'dropped[{topic}]' for kv in st.values)


# -- follower -------------------------------------------------------------------------------

def test_follower_flies_the_path_across_a_corner(h):
    node = h.start(FollowerNode, 'robot1', initial_path=SQUARE, start=0, speed=60.0)
    progress = h.sub(PointCloud2, 'robot1/progress')
    vehicle = h.sub(PoseStamped, 'robot1/vehicle/pose')
    assert h.wait(lambda: 0 in steps_of(progress))
    path_pub = h.pub(PointCloud2, 'robot1/waypoints')
    sq = np.array(SQUARE).reshape(-1, 2)
    for k in (1, 2):
        path_pub.publish(cv.waypoints_to_msg(sq, stamp=stamp(k)))
    assert h.wait(lambda: 2 in steps_of(progress))
    last = cv.cloud_from_msg(progress[-1], fields=('x', 'y', 'target', 'reached'))
    # 0.6 m per step: after 1.2 m the robot is 0.2 m up the second side.
    np.testing.assert_allclose([last['x'][0], last['y'][0]], [1.0, 0.2], atol=1e-12)
    assert last['target'][0] == 2 and last['reached'][0] == 1
    assert h.wait(lambda: len(vehicle) >= 3)
    pos, _ = cv.pose_from_msg(vehicle[-1])
    np.testing.assert_allclose(pos[:2], [1.0, 0.2], atol=1e-12)
    assert node.k == 2


def test_follower_sends_its_path_controller_the_progress_of_its_move_steps_alone(h):
    """
    ``progress/planning``: the steps whose next path the follower does not have yet.

    The path controller moves on steps 0, 3, 6 here: the path of step 1 holds up to 3,
    the path of 4 up to 6. So the follower at step 1 or 2 holds the next path, and at
    0, 3 and 6 it does not: exactly the move steps, where the path controller reads the
    target. ``progress`` has every step, and a planning message is byte for byte the
    progress of its step.
    """
    h.start(FollowerNode, 'robot1', initial_path=SQUARE, start=0, speed=1.0,
            use_speed_profile=True)
    progress = h.sub(PointCloud2, 'robot1/progress')
    planning = h.sub(PointCloud2, 'robot1/progress/planning')
    sq = np.array(SQUARE).reshape(-1, 2)
    h.pub(PointCloud2, 'robot1/speed_profile').publish(cv.cloud_to_msg(
        {'x': sq[:, 0], 'y': sq[:, 1], 'speed': np.full(4, 1.0), 'hold': np.full(4, 100.0)},
        stamp=stamp(0)))
    path_pub = h.pub(PointCloud2, 'robot1/waypoints')
    for k in (1, 4):
        path_pub.publish(cv.waypoints_to_bytes(sq, stamp=stamp(k), hold=2))
        assert h.wait(lambda: k + 2 in steps_of(progress)), k
    h.spin_for(0.2)
    assert steps_of(progress) == list(range(7))
    assert steps_of(planning) == [0, 3, 6]
    by_step = dict(zip(steps_of(progress), progress))
    for m in planning:
        assert bytes(m.data) == bytes(by_step[steps_of([m])[0]].data)


def test_the_control_timer_fires_just_after_each_step_time(h):
    """
    The follower's timer is put on the step grid: its next fire is ALIGN_S after a t_k.

    An alignment that itself fired late is tried again (at most ALIGN_TRIES times), so on
    a loaded machine the phase may stay off only after every try failed.
    """
    from infopath_ros.nodes import follower_node as fn

    dt, epoch = 0.01, 1234.5678          # an epoch off the second's grid
    node = h.start(FollowerNode, 'robot1', initial_path=SQUARE, dt=dt, epoch_s=epoch)
    assert h.wait(lambda: node._aligner.is_canceled())
    now = node.get_clock().now().nanoseconds * 1e-9
    t_next = now + node.timer.time_until_next_call() * 1e-9
    phase = (t_next - epoch) % dt
    assert phase <= fn.ALIGN_S + fn.ALIGN_TOLERANCE_S + 1e-4 or node._aligns == fn.ALIGN_TRIES
    assert phase >= fn.ALIGN_S - 1e-4 or node._aligns == fn.ALIGN_TRIES


def _on_square(s):
    """Return the point at arc length ``s`` along SQUARE (side 1, counter-clockwise from 0, 0)."""
    corners = np.array(SQUARE + SQUARE[:2]).reshape(-1, 2)
    s = s % 4.0
    i = int(s)
    return corners[i] + (s - i) * (corners[i + 1] - corners[i])


def test_a_smoothed_setpoint_is_the_mean_of_the_robots_last_positions(h):
    """
    ``smooth_steps`` N: setpoint_k = mean of the robot's positions of steps k - N .. k.

    Its start stands for the steps before 0. Checked against the square's arc length in
    closed form, through a corner and a hold of the arbiter, and against the offset bound.
    """
    v, n = 30.0, 4
    h.start(FollowerNode, 'robot1', initial_path=SQUARE, start=0, speed=v,
            use_arbiter=True, smooth_steps=n)
    progress = h.sub(PointCloud2, 'robot1/progress')
    vehicle = h.sub(PoseStamped, 'robot1/vehicle/pose')
    path_pub = h.pub(PointCloud2, 'robot1/waypoints')
    grant_pub = h.pub(PointCloud2, 'robot1/grant')
    sq = np.array(SQUARE).reshape(-1, 2)
    steps = 16
    held = set(range(6, 12))       # grants 0: the robot stands at steps 6 .. 12
    for k in range(steps):
        path_pub.publish(cv.waypoints_to_msg(sq, stamp=stamp(k + 1)))
        grant_pub.publish(cv.cloud_to_msg({'flight_s': [0.0 if k in held else DT]},
                                          stamp=stamp(k)))
    every = set(range(steps + 1))
    assert h.wait(lambda: every <= set(steps_of(progress)) and every <= set(steps_of(vehicle)),
                  timeout=10.0)
    s, arc = 0.0, []
    for k in range(steps + 1):
        arc.append(s)
        s += 0.0 if k in held else v * DT
    xs = {k: cv.cloud_from_msg(m, fields=('x', 'y')) for k, m in zip(steps_of(progress),
                                                                     progress)}
    sps = {k: cv.pose_from_msg(m)[0][:2] for k, m in zip(steps_of(vehicle), vehicle)}
    bound = trailing_mean_offset_bound(v, DT, n)
    for k in range(steps + 1):
        x = _on_square(arc[k])
        np.testing.assert_allclose([xs[k]['x'][0], xs[k]['y'][0]], x, atol=1e-9)
        window = [_on_square(arc[max(k - j, 0)]) for j in range(n + 1)]
        np.testing.assert_allclose(sps[k], np.mean(window, axis=0), atol=1e-9,
                                   err_msg=f'step {k}')
        assert np.hypot(*(sps[k] - x)) <= bound + 1e-12
    # The corner at (1, 0) is reached at step 3 + 1/3: the setpoint cuts it.
    assert sps[5][0] < 1.0 and sps[5][1] > 0
    # Held: the setpoint comes to rest on the robot N steps into the hold, not before.
    x6 = xs[6]['x'].tolist() + xs[6]['y'].tolist()
    np.testing.assert_allclose(sps[6 + n], x6, atol=1e-9)
    assert np.hypot(*(sps[6 + n - 1] - x6)) > 1e-3


def test_mavlink_follower_streams_its_setpoint_until_engaged_then_catches_up_capped(h):
    """
    Hold until the bridge says ``engaged``, then catch up at most 2x real time.

    Meanwhile the mavlink backend repeats its setpoint (PX4's pre-offboard stream).
    """
    node = h.start(FollowerNode, 'robot1', initial_path=SQUARE, start=0, speed=60.0,
                   backend='mavlink', pose_timeout_s=30.0, keepalive_s=0.02, max_catchup=2.0,
                   diagnostics_period_s=0.05)
    setpoints = h.sub(PoseStamped, 'robot1/setpoint', COMMAND)
    path_pub = h.pub(PointCloud2, 'robot1/waypoints')
    pose_pub = h.pub(PoseStamped, 'robot1/mocap/pose')
    engaged_pub = h.pub(Bool, 'robot1/engaged', LATCHED)
    sq = np.array(SQUARE).reshape(-1, 2)
    steps = 30
    for k in range(1, steps + 1):
        path_pub.publish(cv.waypoints_to_msg(sq, stamp=stamp(k)))
    pose_pub.publish(cv.pose_to_msg([0.0, 0.0, 1.0], stamp=stamp(0)))
    # Nothing before the bridge's first word (it could be a restart next to a flying
    # vehicle); the bridge says 'not engaged' when it starts.
    h.spin_for(0.3)
    assert not setpoints
    engaged_pub.publish(Bool(data=False))
    # Not engaged: the step-0 setpoint repeats (every keepalive_s), the robot holds.
    assert h.wait(lambda: len(setpoints) >= 10, timeout=5.0)
    assert set(steps_of(setpoints)) == {0} and node.k == 0
    assert h.wait(lambda: 'engaged' in {kv.key: kv.value for kv in
                                        h.status(node).values}.get('waiting_for', ''))
    engaged_pub.publish(Bool(data=True))
    t0 = time.monotonic()
    assert h.wait(lambda: node.k == steps, timeout=10.0)
    wall = time.monotonic() - t0
    # Epoch 0 is long past: every step is "late", yet no faster than 2x real time.
    assert wall >= (steps - 1) * DT / 2.0 - 1e-3, wall


def test_a_restarted_mavlink_follower_never_sends_the_vehicle_back_to_its_start(h):
    """
    First word from the bridge is 'engaged': a restart beside a flying vehicle.

    The follower sends no setpoint (the initial pose would fly the vehicle back) until
    its checkpoint is back; then it streams the restored state.
    """
    import io

    from std_msgs.msg import UInt8MultiArray

    node = h.start(FollowerNode, 'robot1', initial_path=SQUARE, start=0, speed=1.0,
                   backend='mavlink', pose_timeout_s=30.0, keepalive_s=0.02)
    setpoints = h.sub(PoseStamped, 'robot1/setpoint', COMMAND)
    h.pub(Bool, 'robot1/engaged', LATCHED).publish(Bool(data=True))
    h.spin_for(0.5)
    assert not setpoints and node.k == 0
    buf = io.BytesIO()
    np.savez(buf, k=np.int64(120), pos=np.array([0.5, 0.0]), target=np.int64(1),
             reached=np.int64(4), path_now=np.array(SQUARE).reshape(-1, 2))
    h.pub(UInt8MultiArray, 'robot1/follower/restore', LATCHED).publish(
        UInt8MultiArray(data=buf.getvalue()))
    assert h.wait(lambda: len(setpoints) > 0)
    assert node.k == 120 and node.restored_from == 120
    assert steps_of(setpoints)[0] == 120
    np.testing.assert_allclose(cv.pose_from_msg(setpoints[0])[0][:2], [0.5, 0.0])


def test_a_malformed_or_old_checkpoint_is_not_taken(h):
    """
    Not an .npz, no 'k', other sizes: refused and counted; an old checkpoint: ignored.

    A checkpoint the node is not behind ends its reading of ``~/restore`` (``ros.node``:
    all that can come after it is the mission's echo of its own checkpoints).
    """
    import io

    from std_msgs.msg import UInt8MultiArray

    node = h.start(AdaptationNode, 'robot1', **BASIS, robot=1, n_robots=1, gamma=1.0,
                   Gamma=[1.0] * 4, w=1.0, a_hat_init=[0.0] * 4)
    pub = h.pub(UInt8MultiArray, 'robot1/adaptation/restore', LATCHED)
    pub.publish(UInt8MultiArray(data=b'not a checkpoint'))
    assert h.wait(lambda: node.drops.get('~/restore', (0,))[0] == 1)
    buf = io.BytesIO()
    np.savez(buf, a_hat=np.ones(4))
    pub.publish(UInt8MultiArray(data=buf.getvalue()))
    assert h.wait(lambda: node.drops.get('~/restore', (0,))[0] == 2)
    # Another basis (9 functions, not 4): refused, not taken.
    buf = io.BytesIO()
    np.savez(buf, k=np.int64(40), a_hat=np.full(9, 7.0), Lam=np.eye(9), lam=np.ones(9),
             param_err=np.float64(0), learned=np.bool_(False))
    pub.publish(UInt8MultiArray(data=buf.getvalue()))
    assert h.wait(lambda: node.drops.get('~/restore', (0,))[0] == 3)
    assert node.restored_from is None and node.k == 0 and 'a_hat' in node.drops['~/restore'][1]
    assert pub.get_subscription_count() == 1        # still reading: nothing taken yet
    buf = io.BytesIO()
    np.savez(buf, k=np.int64(0), a_hat=np.full(4, 7.0), Lam=np.eye(4), lam=np.ones(4),
             param_err=np.float64(0), learned=np.bool_(False))
    pub.publish(UInt8MultiArray(data=buf.getvalue()))
    assert h.wait(lambda: pub.get_subscription_count() == 0)
    assert node.restored_from is None and not np.any(node.a_hat == 7.0)


def test_follower_holds_and_reports_a_stale_path(h):
    node = h.start(FollowerNode, 'robot1', initial_path=SQUARE, speed=1.0,
                   stale_timeout_s=0.2, diagnostics_period_s=0.05)
    progress = h.sub(PointCloud2, 'robot1/progress')
    assert h.wait(lambda: (st := h.status(node)) is not None and st.level == b'\x03'
                  and 'waypoints' in st.message and progress)
    assert steps_of(progress) == [0] and node.k == 0           # held at the start


def test_follower_drops_a_nan_path_and_logs_it(h):
    node = h.start(FollowerNode, 'robot1', initial_path=SQUARE, speed=1.0,
                   diagnostics_period_s=0.05)
    progress = h.sub(PointCloud2, 'robot1/progress')
    path_pub = h.pub(PointCloud2, 'robot1/waypoints')
    bad = cv.waypoints_to_msg(np.array(SQUARE).reshape(-1, 2), stamp=stamp(1))
    data = bytearray(bad.data)
    data[16 * 2:16 * 2 + 8] = np.array([math.nan]).tobytes()    # x of waypoint 2
    bad.data = bytes(data)
    path_pub.publish(bad)
    assert h.wait(lambda: dropped(h, node, 'waypoints'))
    assert h.wait(lambda: any('dropped a message on waypoints' in m.msg and 'x[2]' in m.msg
                              for m in h.logs) and progress)
    h.spin_for(0.2)
    assert steps_of(progress) == [0]
    good = cv.waypoints_to_msg(np.array(SQUARE).reshape(-1, 2), stamp=stamp(1))
    path_pub.publish(good)
    assert h.wait(lambda: 1 in steps_of(progress))
    vals = cv.cloud_from_msg(progress[-1], fields=('x', 'y'))
    np.testing.assert_allclose([vals['x'][0], vals['y'][0]], [DT * 1.0, 0.0], atol=1e-12)


def test_follower_refuses_parameters_with_a_reason(h):
    node = h.start(FollowerNode, 'robot1', initial_path=SQUARE)
    res = node.set_parameters([Parameter('pose_timeout_s', value=-1.0)])[0]
    assert not res.successful and 'pose_timeout_s' in res.reason
    res = node.set_parameters([Parameter('speed', value=2.0)])[0]
    assert not res.successful and 'read-only' in res.reason
    res = node.set_parameters([Parameter('stale_timeout_s', value=0.5)])[0]
    assert res.successful and node.cfg.stale_timeout_s == 0.5
    with pytest.raises(Exception, match='backend|kinematic'):
        h.start(FollowerNode, 'robot2', initial_path=SQUARE, backend='warp')
    with pytest.raises(ConfigError, match='start'):
        h.start(FollowerNode, 'robot3', initial_path=SQUARE, start=9)


# -- mocap and environment -------------------------------------------------------------------

def test_mocap_relays_at_its_rate(h):
    h.start(MocapNode, n_robots=1, rate_hz=50.0)
    out = h.sub(PoseStamped, 'robot1/mocap/pose')
    pub = h.pub(PoseStamped, 'robot1/vehicle/pose')
    for k in range(6):
        pub.publish(cv.pose_to_msg([0.1 * k, 0.2, 1.0], 0.3, stamp=stamp(k)))
    assert h.wait(lambda: len(out) >= 3)
    h.spin_for(0.2)
    # 50 Hz out of a 100 Hz stream: every other sample, the capture stamp kept.
    assert steps_of(out) == [0, 2, 4]
    for m, k in zip(out, (0, 2, 4)):
        pos, yaw = cv.pose_from_msg(m)
        np.testing.assert_array_equal(pos, [0.1 * k, 0.2, 1.0])


def test_mocap_noise_has_the_configured_spread(h):
    h.start(MocapNode, n_robots=1, noise_std_m=0.01, seed=3)
    out = h.sub(PoseStamped, 'robot1/mocap/pose')
    pub = h.pub(PoseStamped, 'robot1/vehicle/pose')
    for k in range(80):
        pub.publish(cv.pose_to_msg([0.5, 0.5, 1.0], stamp=stamp(k)))
    assert h.wait(lambda: len(out) >= 80)
    err = np.array([cv.pose_from_msg(m)[0] for m in out]) - [0.5, 0.5, 1.0]
    # 240 samples of N(0, 0.01^2): the sample std is within 20 % with overwhelming odds.
    assert 0.008 < err.std() < 0.012 and abs(err.mean()) < 0.003


def test_environment_measures_the_true_field(h):
    a_true = [10.0, 0.0, 5.0, 2.0]
    node = h.start(EnvironmentNode, **BASIS, n_robots=2, a_true=a_true)
    out = h.sub(PointCloud2, 'robot2/measurement')
    pub = h.pub(PoseStamped, 'robot2/mocap/pose')
    pts = np.random.default_rng(5).uniform(size=(4, 2))
    for k, p in enumerate(pts):
        pub.publish(cv.pose_to_msg(p, stamp=stamp(k)))
    assert h.wait(lambda: len(out) == 4)
    K, _ = basis_formula(pts)
    for m, p, expected in zip(out, pts, K @ a_true):
        d = cv.cloud_from_msg(m, fields=('x', 'y', 'phi'), n=1)
        np.testing.assert_allclose([d['x'][0], d['y'][0]], p, atol=0)
        np.testing.assert_allclose(d['phi'][0], expected, rtol=1e-12)
    bad = cv.pose_to_msg([0.5, 0.5], stamp=stamp(9))
    bad.pose.position.x = math.inf
    pub.publish(bad)
    assert h.wait(lambda: dropped(h, node, 'robot2/mocap/pose'))
    assert len(out) == 4


def test_environment_publishes_the_truth_once_latched(h):
    a_true = [10.0, 0.0, 5.0, 2.0]
    h.start(EnvironmentNode, **BASIS, n_robots=1, a_true=a_true)
    h.spin_for(0.2)                        # a late subscriber still gets it (latched)
    truth = h.sub(PointCloud2, 'field_truth', LATCHED)
    assert h.wait(lambda: truth)
    h.spin_for(0.2)
    assert len(truth) == 1 and steps_of(truth) == [0]
    d = cv.cloud_from_msg(truth[0], fields=('x', 'y', 'a'), n=4)
    np.testing.assert_array_equal(np.column_stack([d['x'], d['y']]), basis_formula([0, 0])[1])
    np.testing.assert_array_equal(d['a'], a_true)


def test_a_restarted_environment_takes_z_back_from_its_checkpoint(h):
    """
    The Z of a node restored from the checkpoint of step 50 equals the uninterrupted one.

    A second node (namespace ``copy``) gets the first one's checkpoint of step 50 on its
    ``restore`` and only the poses from step 40 on (older ones would have fallen out of
    a history); at step 60 both have the same Z, bit for bit, and the copy says so.
    """
    import io

    from std_msgs.msg import UInt8MultiArray

    params = dict(**BASIS, n_robots=1, a_true=[10.0, 0.0, 5.0, 2.0], persistent=True,
                  pois=[0.2, 0.2, 0.8, 0.8, 0.5, 0.1], rho=[0.15], c=[20.0],
                  checkpoint_every=50)
    first = h.start(EnvironmentNode, **params)
    copy = h.start(EnvironmentNode, 'copy', **params)
    ckpts = h.sub(UInt8MultiArray, 'environment/checkpoint', LATCHED)
    restore = h.pub(UInt8MultiArray, 'copy/environment/restore', LATCHED)
    poses = [h.pub(PoseStamped, f'{ns}robot1/vehicle/pose', STATE) for ns in ('', 'copy/')]
    path = np.column_stack([np.linspace(0.1, 0.9, 61), np.linspace(0.2, 0.8, 61)])
    for k in range(61):
        poses[0].publish(cv.pose_to_msg(path[k], stamp=stamp(k)))
    assert h.wait(lambda: first.kz == 61)
    assert h.wait(lambda: ckpts)
    with np.load(io.BytesIO(bytes(ckpts[-1].data)), allow_pickle=False) as z:
        assert int(z['k']) == 50
    restore.publish(ckpts[-1])
    assert h.wait(lambda: copy.restored_from == 50)
    for k in range(40, 61):
        poses[1].publish(cv.pose_to_msg(path[k], stamp=stamp(k)))
    assert h.wait(lambda: copy.kz == 61)
    np.testing.assert_array_equal(copy.Z, first.Z)
    assert first.Z.max() > 0


def test_environment_refuses_a_wrong_sized_a_true(h):
    with pytest.raises(ConfigError, match='a_true: expected 4 entries'):
        h.start(EnvironmentNode, **BASIS, n_robots=1, a_true=[1.0, 2.0])


# -- adaptation -------------------------------------------------------------------------------

def test_adaptation_step_matches_the_semi_implicit_law(h):
    gamma, w, zeta, l_const = 50.0, 3.0, 2.0, 1.5
    Gamma = [1.0, 2.0, 0.5, 1.0]
    a0 = [0.1, 0.2, 0.3, 0.4]
    h.start(AdaptationNode, 'robot1', **BASIS, robot=1, n_robots=2, gamma=gamma, Gamma=Gamma,
            w=w, zeta=zeta, l_const=l_const, a_hat_init=a0, learning_laps=1)
    est = h.sub(PointCloud2, 'robot1/estimate')
    p = np.array([0.3, 0.6])
    K, centres = basis_formula(p)
    phi = 7.0
    b = np.array([0.5, -0.2, 0.0, 0.1])
    a_nb = np.array([1.0, 0.0, 2.0, 0.5])
    h.pub(PointCloud2, 'robot1/measurement').publish(
        cv.cloud_to_msg({'x': [p[0]], 'y': [p[1]], 'phi': [phi]}, stamp=stamp(0)))
    h.pub(PointCloud2, 'robot1/adaptation_b').publish(basis_cloud(0, b, 'b', centres))
    h.pub(PointCloud2, 'robot1/lap_status').publish(lap_status_msg(0, False))
    h.pub(PointCloud2, 'robot2/estimate').publish(basis_cloud(0, a_nb, 'a_hat', centres))
    assert h.wait(lambda: 1 in steps_of(est))
    got = cv.cloud_from_msg(est[-1], fields=('a_hat',))['a_hat']
    # (Gamma^-1/dt + gamma Lam + zeta l I) a1 = Gamma^-1 a0/dt + gamma lam - b + zeta l a_nb
    k = K[0]
    Lam = DT * w * np.outer(k, k)
    lam = DT * w * k * phi
    ginv = 1.0 / np.array(Gamma)
    A = np.diag(ginv / DT + zeta * l_const) + gamma * Lam
    rhs = ginv * np.array(a0) / DT + gamma * lam - b + zeta * l_const * a_nb
    np.testing.assert_allclose(got, np.maximum(np.linalg.solve(A, rhs), 0.0), rtol=1e-12,
                               atol=1e-14)


def test_adaptation_sends_its_planners_the_estimates_of_their_steps_alone(h):
    """
    ``estimate/planning`` carries the steps the path controller may move on and the solve steps.

    The schedule of this test: moves on steps 0, 3, 6, 9 (``b`` of its own step), and
    the zero ``b`` of the steps between sent ahead, right after the move's (as a path
    controller that ran ahead does). So a step is uncovered by a ``b`` exactly on the
    move steps, and with ``profile_every = 4`` the solve steps 0, 4, 8, 12 are added:
    the brute-force set below. Every step is on ``estimate``, and a planning message is
    that step's estimate, byte for byte.
    """
    node = h.start(AdaptationNode, 'robot1', **BASIS, robot=1, n_robots=1, gamma=5.0,
                   Gamma=[1.0] * 4, w=1.0, a_hat_init=[0.1, 0.2, 0.3, 0.4],
                   learning_laps=1, profile_every=4)
    est = h.sub(PointCloud2, 'robot1/estimate')
    planning = h.sub(PointCloud2, 'robot1/estimate/planning')
    _, centres = basis_formula([0.5, 0.5])
    meas = h.pub(PointCloud2, 'robot1/measurement')
    bs = h.pub(PointCloud2, 'robot1/adaptation_b')
    h.pub(PointCloud2, 'robot1/lap_status').publish(lap_status_msg(0, False, hold=1000))

    def b_msg(k, b, hold):
        return cv.cloud_to_msg({'x': centres[:, 0], 'y': centres[:, 1], 'b': b,
                                'hold': np.full(4, float(hold))}, stamp=stamp(k))

    moves, last = (0, 3, 6, 9), 12
    for k in range(last):
        if k in moves:
            bs.publish(b_msg(k, np.full(4, 0.01 * (k + 1)), 0))
            bs.publish(b_msg(k + 1, np.zeros(4), 1))        # ahead: covers k + 1, k + 2
            assert h.wait(lambda: node.store.get('b', k + 2) is not None), k
        meas.publish(cv.cloud_to_msg({'x': [0.3], 'y': [0.6], 'phi': [7.0]}, stamp=stamp(k)))
        assert h.wait(lambda: k + 1 in steps_of(est)), k
    h.spin_for(0.2)
    assert steps_of(est) == list(range(last + 1))
    want = sorted({j for j in range(last + 1) if j in moves or j == last} |
                  {j for j in range(last + 1) if j % 4 == 0})
    assert steps_of(planning) == want == [0, 3, 4, 6, 8, 9, 12]
    by_step = dict(zip(steps_of(est), est))
    for m in planning:
        same = by_step[steps_of([m])[0]]
        assert bytes(m.data) == bytes(same.data) and m.fields == same.fields


def test_adaptation_weighs_data_by_its_own_laps_alone(h):
    """Its robot has flown its lap, robot 2 has not: w_r = 0, from its own lap_status."""
    gamma, w, zeta, l_const = 50.0, 3.0, 2.0, 1.5
    Gamma, a0 = [1.0, 2.0, 0.5, 1.0], [0.1, 0.2, 0.3, 0.4]
    node = h.start(AdaptationNode, 'robot1', **BASIS, robot=1, n_robots=2, gamma=gamma,
                   Gamma=Gamma, w=w, zeta=zeta, l_const=l_const, a_hat_init=a0,
                   learning_laps=1)
    assert [t for t, _ in node._inputs if t.endswith(('progress', 'lap_status'))] \
        == ['lap_status']
    est = h.sub(PointCloud2, 'robot1/estimate')
    K, centres = basis_formula([0.3, 0.6])
    b = np.array([0.5, -0.2, 0.0, 0.1])
    a_nb = np.array([1.0, 0.0, 2.0, 0.5])
    h.pub(PointCloud2, 'robot1/measurement').publish(
        cv.cloud_to_msg({'x': [0.3], 'y': [0.6], 'phi': [7.0]}, stamp=stamp(0)))
    h.pub(PointCloud2, 'robot1/adaptation_b').publish(basis_cloud(0, b, 'b', centres))
    h.pub(PointCloud2, 'robot1/lap_status').publish(lap_status_msg(0, True, hold=1000))
    h.pub(PointCloud2, 'robot2/estimate').publish(basis_cloud(0, a_nb, 'a_hat', centres))
    assert h.wait(lambda: 1 in steps_of(est))
    got = cv.cloud_from_msg(est[-1], fields=('a_hat',))['a_hat']
    ginv = 1.0 / np.array(Gamma)                   # the law with w_r = 0: no data term
    A = np.diag(ginv / DT + zeta * l_const)
    rhs = ginv * np.array(a0) / DT - b + zeta * l_const * a_nb
    np.testing.assert_allclose(got, np.maximum(np.linalg.solve(A, rhs), 0.0), rtol=1e-12,
                               atol=1e-14)
    assert node.learned and np.all(node.Lam == 0.0)
    # Learned for good: no lap_status read any more, and step 1 needs none.
    assert not [t for t, _ in node._inputs if t.endswith('lap_status')]
    h.pub(PointCloud2, 'robot1/measurement').publish(
        cv.cloud_to_msg({'x': [0.3], 'y': [0.6], 'phi': [7.0]}, stamp=stamp(1)))
    h.pub(PointCloud2, 'robot1/adaptation_b').publish(basis_cloud(1, b, 'b', centres))
    h.pub(PointCloud2, 'robot2/estimate').publish(basis_cloud(1, a_nb, 'a_hat', centres))
    assert h.wait(lambda: 2 in steps_of(est))
    assert np.all(node.Lam == 0.0)


def test_adaptation_drops_bad_input_and_holds(h):
    node = h.start(AdaptationNode, 'robot1', **BASIS, robot=1, n_robots=1, gamma=1.0,
                   Gamma=[1.0] * 4, w=1.0, a_hat_init=[0.0] * 4, stale_timeout_s=0.2,
                   diagnostics_period_s=0.05)
    est = h.sub(PointCloud2, 'robot1/estimate')
    _, centres = basis_formula([0.5, 0.5])
    h.pub(PointCloud2, 'robot1/measurement').publish(
        cv.cloud_to_msg({'x': [0.5], 'y': [0.5], 'phi': [1.0]}, stamp=stamp(0)))
    h.pub(PointCloud2, 'robot1/lap_status').publish(lap_status_msg(0, False))
    bpub = h.pub(PointCloud2, 'robot1/adaptation_b')
    bpub.publish(basis_cloud(0, np.zeros(3), 'b', centres[:3]))            # wrong size
    assert h.wait(lambda: dropped(h, node, 'adaptation_b'))
    assert h.wait(lambda: (st := h.status(node)) is not None and st.level == b'\x03'
                  and 'for adaptation_b; holding' in st.message and est)
    assert steps_of(est) == [0]
    bpub.publish(basis_cloud(0, np.zeros(4), 'b', centres))
    assert h.wait(lambda: 1 in steps_of(est))
    assert np.all(np.isfinite(cv.cloud_from_msg(est[-1], fields=('a_hat',))['a_hat']))


def test_adaptation_reads_the_neighbours_poses_only_when_d_max_needs_them(h):
    """D_max = 0 (l_const for every pair): no mocap subscription; D_max > 0: the step waits."""
    kw = dict(BASIS, n_robots=2, gamma=1.0, Gamma=[1.0] * 4, w=1.0, zeta=1.0,
              a_hat_init=[0.0] * 4)
    const = h.start(AdaptationNode, 'robot1', robot=1, l_const=1.0, **kw)
    ranged = h.start(AdaptationNode, 'robot2', robot=2, D_max=0.5, stale_timeout_s=0.2,
                     diagnostics_period_s=0.05, **kw)
    topics = {n: {s.topic_name for s in n.subscriptions} for n in (const, ranged)}
    assert not any(t.endswith('/robot2/mocap/pose') for t in topics[const])
    assert any(t.endswith('/robot1/mocap/pose') for t in topics[ranged])
    est = h.sub(PointCloud2, 'robot2/estimate')
    _, centres = basis_formula([0.5, 0.5])
    h.pub(PointCloud2, 'robot2/measurement').publish(
        cv.cloud_to_msg({'x': [0.5], 'y': [0.5], 'phi': [1.0]}, stamp=stamp(0)))
    h.pub(PointCloud2, 'robot2/adaptation_b').publish(basis_cloud(0, np.zeros(4), 'b', centres))
    h.pub(PointCloud2, 'robot2/lap_status').publish(lap_status_msg(0, False))
    h.pub(PointCloud2, 'robot1/estimate').publish(basis_cloud(0, np.ones(4), 'a_hat', centres))
    assert h.wait(lambda: est and (st := h.status(ranged)) is not None
                  and 'robot1/mocap/pose' in st.message)
    assert 1 not in steps_of(est)
    h.pub(PoseStamped, 'robot1/mocap/pose').publish(
        cv.pose_to_msg([0.6, 0.5, 1.0], stamp=stamp(0)))
    assert h.wait(lambda: 1 in steps_of(est))


def test_adaptation_refuses_a_wrong_sized_gamma(h):
    with pytest.raises(ConfigError, match='Gamma: expected 4 entries'):
        h.start(AdaptationNode, 'robot1', **BASIS, Gamma=[1.0, 1.0], a_hat_init=[0.0] * 4)


# -- path controller --------------------------------------------------------------------------

def _brute_force_step(path, a, *, K, W_s, W_n, waypoint_speed_ratio, speed, res):
    """Step the waypoint law (2.17) with a brute-force Voronoi labelling of a midpoint grid."""
    xs = (np.arange(res) + 0.5) / res
    q = np.array([(x, y) for y in xs for x in xs])
    wq = 1.0 / res ** 2
    owner = np.argmin(((q[:, None] - path[None]) ** 2).sum(axis=2), axis=1)
    phi = basis_formula(q)[0] @ a
    n = len(path)
    M = np.array([W_s * wq * phi[owner == i].sum() for i in range(n)])
    L = np.array([W_s * wq * (q[owner == i] * phi[owner == i, None]).sum(axis=0)
                  for i in range(n)])
    alpha = W_n * (np.roll(path, -1, axis=0) + np.roll(path, 1, axis=0) - 2 * path)
    u = K * (L - M[:, None] * path + alpha) / (M + 2 * W_n)[:, None]
    sp = np.linalg.norm(u, axis=1)
    u *= np.minimum(1.0, waypoint_speed_ratio * speed / np.maximum(sp, 1e-300))[:, None]
    return np.clip(path + DT * u, 0.0, 1.0)


def test_path_controller_learning_then_shaping(h):
    # Off the lattice's symmetry lines, so no grid point is equidistant from two sites.
    path = np.array([[0.2131, 0.1967], [0.8113, 0.2629], [0.7471, 0.8093], [0.2917, 0.7071]])
    a = np.array([5.0, 1.0, 0.0, 8.0])
    gains = {'K': 20.0, 'W_s': 30.0, 'W_n': 2.0, 'waypoint_speed_ratio': 0.9, 'speed': 2.0}
    h.start(PathControllerNode, 'robot1', **BASIS, robot=1, n_robots=1,
            initial_path=path.ravel().tolist(), resolution=40, learning_laps=1,
            shaping_steps=1, **gains)
    paths = h.sub(PointCloud2, 'robot1/waypoints')
    viewer_paths = h.sub(Path, 'robot1/path')
    bs = h.sub(PointCloud2, 'robot1/adaptation_b')
    laps = h.pub(PointCloud2, 'robot1/lap_status')
    laps.publish(lap_status_msg(0, False))                   # learning: the path stays
    assert h.wait(lambda: 1 in steps_of(paths) and bs)
    np.testing.assert_array_equal(cv.waypoints_from_msg(paths[-1]), path)
    np.testing.assert_array_equal(cv.cloud_from_msg(bs[-1], fields=('b',))['b'], 0.0)
    laps.publish(lap_status_msg(1, True, hold=1000))         # shaping needs the estimate
    h.spin_for(0.2)
    assert 2 not in steps_of(paths)
    _, centres = basis_formula([0.5, 0.5])
    h.pub(PointCloud2, 'robot1/estimate/planning').publish(basis_cloud(1, a, 'a_hat', centres))
    assert h.wait(lambda: 2 in steps_of(paths))
    expected = _brute_force_step(path, a, res=40, **gains)
    np.testing.assert_allclose(cv.waypoints_from_msg(paths[-1]), expected, atol=1e-12)
    # Step 2 is the final one: nothing after it, so the team holds there.
    h.spin_for(0.3)
    assert steps_of(paths) == [0, 1, 2] and steps_of(bs) == [0, 1]
    # The viewers' nav_msgs/Path: step 0 and the step shaping ended (2), the same path.
    assert h.wait(lambda: 2 in steps_of(viewer_paths))
    assert steps_of(viewer_paths) == [0, 2]
    np.testing.assert_array_equal(cv.path_from_msg(viewer_paths[-1]),
                                  cv.waypoints_from_msg(paths[-1]))


def test_path_controller_holds_the_learning_paths_up_to_the_earliest_shaping_start(h):
    """
    The robots' lap_status bound the shaping start: the learning messages hold up to it.

    Robot 1 surely has not flown its laps up to step 20, robot 2 up to step 30, so
    shaping cannot start before 31 (core.rules.shaping_no_earlier): the path of step 1
    holds up to it and b up to the step before, and nothing is republished while that
    hold lasts, though the path controller computes every step. The next bound (their
    statuses renewed: 320, 330) is far ahead, and each hold stops LEARNING_LEAD steps
    on. No progress is sent: while learning the lap_status alone pace the node, which
    computes up to the end of robot 1's status (step 321) and waits there.
    """
    node = h.start(PathControllerNode, 'robot1', **BASIS, robot=1, n_robots=2,
                   initial_path=SQUARE, learning_laps=1, shaping_steps=5)
    paths = h.sub(PointCloud2, 'robot1/waypoints')
    bs = h.sub(PointCloud2, 'robot1/adaptation_b')
    h.pub(PointCloud2, 'robot2/waypoints').publish(cv.waypoints_to_bytes(
        np.asarray(SQUARE).reshape(-1, 2) + 0.05, stamp=stamp(0), hold=1000))
    laps = {j: h.pub(PointCloud2, f'robot{j}/lap_status') for j in (1, 2)}
    laps[1].publish(lap_status_msg(0, False, hold=20))
    laps[2].publish(lap_status_msg(0, False, hold=30))
    assert h.wait(lambda: 1 in steps_of(paths) and 0 in steps_of(bs) and node.k == 21)

    def until(msgs, k, field):
        return held_until(cv.cloud_from_msg(msgs[steps_of(msgs).index(k)], fields=('hold',)),
                          k, field)

    assert until(paths, 1, 'waypoints') == 31 and until(bs, 0, 'b') == 30
    laps[1].publish(lap_status_msg(21, False, hold=300))
    laps[2].publish(lap_status_msg(31, False, hold=300))
    assert h.wait(lambda: node.k == 322)
    h.spin_for(0.2)
    assert node.k == 322
    # Renewed when each hold ends, LEARNING_LEAD steps at a time, the last up to the
    # shaping start's bound 332.
    assert steps_of(paths) == [0, 1, 32, 83, 134, 185, 236, 287]
    assert steps_of(bs) == [0, 31, 82, 133, 184, 235, 286]
    assert until(paths, 32, 'waypoints') == 31 + 1 + LEARNING_LEAD
    assert until(bs, 31, 'b') == 31 + LEARNING_LEAD
    assert until(paths, 287, 'waypoints') == 332 and until(bs, 286, 'b') == 331


def test_follower_says_when_its_robot_cannot_have_flown_its_laps(h):
    """
    lap_status: not done, held up to the step before the robot could have ended its lap.

    core.paths.steps_before_reaching at the top speed along the path from the start
    waypoint, computed here; with ``learning_laps`` 0 the laps are flown from step 0.
    """
    laps = h.sub(PointCloud2, 'robot1/lap_status')
    h.start(FollowerNode, 'robot1', robot=1, n_robots=1, initial_path=SQUARE, start=0,
            speed=0.5, top_speed=0.5, learning_laps=2)
    assert h.wait(lambda: laps)
    path = np.asarray(SQUARE).reshape(-1, 2)
    d = cv.cloud_from_msg(laps[0], fields=('done', 'hold'))
    assert steps_of(laps) == [0] and d['done'][0] == 0.0
    s = steps_before_reaching(path[0], 1, path, 2 * len(path), 0.5, DT)
    assert s > 100 and d['hold'][0] == s - 1
    done = h.sub(PointCloud2, 'robot9/lap_status')
    h.start(FollowerNode, 'robot9', robot=1, n_robots=1, initial_path=SQUARE, start=0,
            speed=0.5, top_speed=0.5, learning_laps=0)
    assert h.wait(lambda: done)
    assert cv.cloud_from_msg(done[0], fields=('done',))['done'][0] == 1.0


def test_path_controller_reads_every_robots_lap_status_until_shaping_begins(h):
    node = h.start(PathControllerNode, 'robot1', **BASIS, robot=1, n_robots=2,
                   initial_path=SQUARE, learning_laps=1, shaping_steps=0)
    paths = h.sub(PointCloud2, 'robot1/waypoints')
    laps = {j: h.pub(PointCloud2, f'robot{j}/lap_status') for j in (1, 2)}
    laps[1].publish(lap_status_msg(0, True, hold=1000))
    h.spin_for(0.2)
    assert steps_of(paths) == [0]                   # the phase needs robot 2's laps
    laps[2].publish(lap_status_msg(0, False))
    assert h.wait(lambda: 1 in steps_of(paths))     # robot 2 learns: still learning
    assert node.shaping_start is None
    laps[2].publish(lap_status_msg(1, True, hold=1000))
    assert h.wait(lambda: node.shaping_start == 1)
    # The phase is fixed now: no robot's lap_status is an input or awaited any more, and
    # no robot's progress ever was (without a speed profile a move needs no target).
    assert not [t for t, _ in node._inputs if t.endswith('lap_status')]
    assert not [t for t, _ in node._inputs if 'progress' in t]
    # And step 1 is the final one (no shaping steps): the path of step 1 is the last.
    h.spin_for(0.3)
    assert steps_of(paths) == [0, 1] and node.k == 1


def test_path_controller_drops_a_foreign_estimate(h):
    node = h.start(PathControllerNode, 'robot1', **BASIS, robot=1, n_robots=1,
                   initial_path=SQUARE, learning_laps=0, diagnostics_period_s=0.05)
    paths = h.sub(PointCloud2, 'robot1/waypoints')
    centres = np.array([[0.1, 0.1], [0.9, 0.1], [0.1, 0.9], [0.9, 0.9]])   # not the basis
    h.pub(PointCloud2, 'robot1/estimate/planning').publish(
        basis_cloud(0, np.ones(4), 'a_hat', centres))
    assert h.wait(lambda: dropped(h, node, 'estimate/planning') and paths)
    h.spin_for(0.2)
    assert steps_of(paths) == [0]


# -- persistent -------------------------------------------------------------------------------

def test_persistent_profile_is_the_lp_optimum(h):
    from infopath_ros.core.speed_lp import margin_of_profile

    path = np.array([[0.2, 0.2], [0.8, 0.2], [0.8, 0.8], [0.2, 0.8]])
    pois = np.array([[0.2, 0.5], [0.8, 0.5], [0.5, 0.2]])
    a = np.array([5.0, 5.0, 5.0, 5.0])
    prm = dict(**BASIS, robot=1, n_robots=1, initial_path=path.ravel().tolist(),
               pois=pois.ravel().tolist(), rho=[0.1], c=[40.0], v_min=[0.2], v_max=[2.0],
               guard=False)
    h.start(PersistentNode, 'robot1', **prm)
    prof = h.sub(PointCloud2, 'robot1/speed_profile')
    grad = h.sub(PointCloud2, 'robot1/margin_gradient')
    h.pub(PointCloud2, 'robot1/waypoints').publish(cv.waypoints_to_msg(path, stamp=stamp(0)))
    _, centres = basis_formula([0.5, 0.5])
    h.pub(PointCloud2, 'robot1/estimate/planning').publish(basis_cloud(0, a, 'a_hat', centres))
    assert h.wait(lambda: prof and grad)
    d = cv.cloud_from_msg(prof[-1], fields=('x', 'y', 'speed', 'S_hat'), n=4)
    assert np.all(d['speed'] >= 0.2 - 1e-9) and np.all(d['speed'] <= 2.0 + 1e-9)
    # Independent evaluation of the flown profile's margin (SPEC (5.1)) with phi_hat.
    phi_hat = basis_formula(pois)[0] @ a
    rep = margin_of_profile([path], [d['speed']], pois, phi_hat, 40.0, 0.1)
    np.testing.assert_allclose(d['S_hat'][0], rep.margin, rtol=1e-7)
    # Slower is never worse for coverage: v_min everywhere cannot beat the LP optimum.
    slow = margin_of_profile([path], [np.full(4, 0.2)], pois, phi_hat, 40.0, 0.1)
    assert d['S_hat'][0] >= slow.margin - 1e-9


# -- mission, clock, markers ------------------------------------------------------------------

def publish_final_state(h, k, robots):
    """Publish robot j's path (SQUARE scaled by j) and estimate (all j) of step k."""
    _, centres = basis_formula([0.5, 0.5])
    sq = np.array(SQUARE).reshape(-1, 2)
    for j in robots:
        h.pub(PointCloud2, f'robot{j}/waypoints').publish(
            cv.waypoints_to_msg(sq * j, stamp=stamp(k)))
        h.pub(PointCloud2, f'robot{j}/estimate').publish(
            basis_cloud(k, np.full(4, float(j)), 'a_hat', centres))
    return sq


@pytest.mark.parametrize('pose_topic', ['vehicle/pose', 'progress'])
def test_mission_phases_summary_and_end(h, tmp_path, pose_topic):
    """
    With ``pose_topic`` ``progress`` the distances are the progress positions'.

    The vehicle poses are then 2 m apart, the progress positions 0.5 m: a mission that
    read the poses would find no violation.
    """
    out = tmp_path / 'summary.json'
    node = h.start(MissionNode, n_robots=2, learning_laps=1, shaping_steps=1,
                   summary_path=str(out), safety_radii=[0.3], pose_topic=pose_topic)
    phase = h.sub(String, 'phase', LATCHED)
    pp = [h.pub(PointCloud2, f'robot{j}/progress') for j in (1, 2)]
    vp = [h.pub(PoseStamped, f'robot{j}/vehicle/pose') for j in (1, 2)]
    apart = 0.5 if pose_topic == 'vehicle/pose' else 2.0
    for k, laps in ((0, (0, 0)), (1, (1, 0)), (2, (1, 1)), (3, (1, 1)), (4, (1, 1))):
        for j in (0, 1):
            pp[j].publish(progress_msg(k, laps[j], xy=(0.1 * k, 0.5 * j)))
            vp[j].publish(cv.pose_to_msg([0.1 * k, apart * j], stamp=stamp(k)))
    assert h.wait(lambda: any(m.data == 'shaping' for m in phase))
    assert node.shaping_start == 2 and node.final_step() == 3
    sq = publish_final_state(h, 3, (1, 2))
    assert h.wait(lambda: node.finished.done())
    import json

    s = json.loads(out.read_text())
    assert s['complete'] and s['learning_steps'] == 2 and s['final_step'] == 3
    np.testing.assert_array_equal(s['robots'][1]['final_path'], sq * 2)
    assert s['robots'][0]['a_hat'] == [1.0] * 4
    # Robots 0.5 m apart with radii 0.3 + 0.3: every step is a violation.
    assert s['min_distance_m'] == pytest.approx(0.5) and s['safety_violations'] == 5


def test_mission_keeps_the_final_step_while_the_paths_run_ahead_of_its_progress(h, tmp_path):
    """
    The final-state streams 120 steps ahead of the mission's own progress: nothing lost.

    A CI run (a node killed and restarted, the mission starved) lost the final step: the
    paths and estimates ran 173 steps ahead of the mission's progress, and pruning them
    by their newest step dropped the final one before the progress reached it.
    """
    out = tmp_path / 'summary.json'
    node = h.start(MissionNode, n_robots=2, learning_laps=1, shaping_steps=1,
                   summary_path=str(out), safety_radii=[0.01])
    pp = [h.pub(PointCloud2, f'robot{j}/progress') for j in (1, 2)]
    vp = [h.pub(PoseStamped, f'robot{j}/vehicle/pose') for j in (1, 2)]

    def progress(ks):
        for k in ks:
            for j in (0, 1):
                pp[j].publish(progress_msg(k, 0 if k == 0 else 1))
                vp[j].publish(cv.pose_to_msg([0.1 * k, 0.5 * j], stamp=stamp(k)))

    progress(range(2))
    assert h.wait(lambda: node.final_step() == 2 and node.final_subs)
    _, centres = basis_formula([0.5, 0.5])
    sq = np.array(SQUARE).reshape(-1, 2)
    wp = [h.pub(PointCloud2, f'robot{j}/waypoints') for j in (1, 2)]
    est = [h.pub(PointCloud2, f'robot{j}/estimate') for j in (1, 2)]
    assert h.wait(lambda: all(p.get_subscription_count() > 0 for p in wp + est))
    for k in range(2, 122):
        for j in (1, 2):
            wp[j - 1].publish(cv.waypoints_to_msg(sq * j * (1 + 1e-3 * k), stamp=stamp(k)))
            est[j - 1].publish(basis_cloud(k, np.full(4, float(j + k)), 'a_hat', centres))
    assert h.wait(lambda: all(max(node.paths.get(j, {0: 0})) == 121 for j in (1, 2)))
    assert not node.finished.done()              # the progress has not reached step 2
    progress(range(2, 4))
    assert h.wait(lambda: node.finished.done())
    import json

    s = json.loads(out.read_text())
    assert s['complete'] and s['final_step'] == 2, s
    np.testing.assert_allclose(s['robots'][1]['final_path'], sq * 2 * 1.002)
    assert s['robots'][0]['a_hat'] == [3.0] * 4
    assert node.steps_lost.get('final', 0) == 0


def test_mission_keeps_1000_steps_of_what_its_final_state_needs(h):
    """A starved mission must not lose the final step from its own readers' queues."""
    node = h.start(MissionNode, n_robots=2, learning_laps=1, shaping_steps=1,
                   persistent=True, rho=[0.1, 0.1], c=[50.0, 50.0], safety_radii=[0.3])
    node._subscribe_final()
    depth = {t.split('/')[-1]: s.qos_profile.depth for t, s in node._inputs}
    for name in ('waypoints', 'estimate', 'speed_profile', 'accumulation', 'progress'):
        assert depth[name] == 1000, (name, depth)


def test_mission_skips_lost_steps_instead_of_waiting_for_ever(h, tmp_path):
    """
    A step that fell out of a publisher's history (a later one arrived) is skipped, counted.

    The mission is an observer: nothing throttles the team to its pace, and a starved
    mission once waited for ever for a step that could no longer come (CI timed out
    after 240 s at step 0 of its log). Robot 2's progress of steps 2 and 3 and its pose
    of step 3 are lost; its laps cross 1 inside the gap, so the phase change is uncertain
    and taken at the earliest possible step, 2.
    """
    out = tmp_path / 'summary.json'
    node = h.start(MissionNode, n_robots=2, learning_laps=1, shaping_steps=2,
                   summary_path=str(out), safety_radii=[0.1])
    pp = [h.pub(PointCloud2, f'robot{j}/progress') for j in (1, 2)]
    vp = [h.pub(PoseStamped, f'robot{j}/vehicle/pose') for j in (1, 2)]
    laps = {1: [0, 1, 1, 1, 1, 1, 1], 2: [0, 0, None, None, 1, 1, 1]}
    for k in range(7):
        for j in (1, 2):
            if laps[j][k] is not None:
                pp[j - 1].publish(progress_msg(k, laps[j][k]))
            if not (j == 2 and k == 3):
                vp[j - 1].publish(cv.pose_to_msg([0.1 * k, 0.5 * j], stamp=stamp(k)))
    assert h.wait(lambda: node.kp == 7 and node.kpose == 7), (node.kp, node.kpose)
    assert node.shaping_start == 2 and node.phase_start_uncertain
    assert node.steps_lost == {'progress': 2, 'pose': 1}
    publish_final_state(h, 4, (1, 2))
    assert h.wait(lambda: node.finished.done())
    import json

    s = json.loads(out.read_text())
    assert s['complete'] and s['final_step'] == 4 and s['learning_steps'] == 2
    assert s['steps_lost'] == {'progress': 2, 'pose': 1} and s['phase_start_uncertain']
    assert any('is lost' in m.msg for m in h.logs)


def test_a_held_step_ends_the_mission_with_the_stall_report(h, tmp_path):
    """
    A held step ends the mission after the timeout, with a report of who waits for what.

    Robot 2 never gets a path, so the team's step is held; the mission exits with
    ``EXIT_STALLED``. Both followers are real nodes; robot 1's path comes for steps 1-3,
    robot 2's never (no publisher), and robot 2's path controller, listed in the run,
    never starts.
    """
    import json

    from infopath_ros.core.errors import EXIT_STALLED

    out = tmp_path / 'summary.json'
    fol = [h.start(FollowerNode, f'robot{j}', initial_path=SQUARE, start=0, speed=1.0,
                   robot=j, n_robots=2) for j in (1, 2)]
    node = h.start(MissionNode, n_robots=2, learning_laps=1, shaping_steps=1,
                   summary_path=str(out), stall_timeout_s=1.5,
                   expected_nodes=['robot1/follower', 'robot2/follower',
                                   'robot2/path_controller'])
    wp = h.pub(PointCloud2, 'robot1/waypoints')
    sq = np.array(SQUARE).reshape(-1, 2)
    for k in (1, 2, 3):
        wp.publish(cv.waypoints_to_msg(sq, stamp=stamp(k)))
    assert h.wait(lambda: fol[0].k == 3 and node.kp == 1)
    t0 = time.monotonic()
    assert h.wait(lambda: node.finished.done(), timeout=30.0)
    assert time.monotonic() - t0 >= 1.5 - 0.1
    assert node.exit_code == EXIT_STALLED and node.kp == 1
    s = json.loads(out.read_text())
    rep = s['stalled']
    assert not s['complete'] and rep['step'] == 1 and rep['held_s'] >= 1.5
    team = h.team
    waits = {w['node']: w for w in rep['waiting']}
    # Furthest behind first: robot 2's follower holds at step 0 for its path.
    assert rep['waiting'][0]['node'] == f'{team}/robot2/follower'
    (inp,) = waits[f'{team}/robot2/follower']['inputs']
    assert inp['name'] == 'waypoints' and inp['topic'] == f'{team}/robot2/waypoints'
    assert inp['publishers'] == [] and waits[f'{team}/robot2/follower']['step'] == 0
    assert rep['unpublished'] == {f'{team}/robot2/waypoints': [f'{team}/robot2/follower']}
    # The mission waits for robot 2's progress of step 1, whose publisher is that follower.
    (mine,) = waits[f'{team}/mission']['inputs']
    assert mine['topic'] == f'{team}/robot2/progress'
    assert mine['publishers'] == [f'{team}/robot2/follower'] and mine['matched']
    assert f'{team}/robot1/follower' not in waits or waits[f'{team}/robot1/follower'][
        'step'] == 3
    assert rep['silent'] == [f'{team}/robot2/path_controller']
    text = '\n'.join(rep['lines'])
    assert f'no publisher in the graph: {team}/robot2/waypoints' in text
    assert f'{team}/robot2/path_controller' in text.splitlines()[-1]
    assert h.wait(lambda: any('the graph stopped making progress' in m.msg for m in h.logs))


@pytest.mark.parametrize('moves', [True, False])
def test_a_step_held_at_the_duration_waits_for_the_watchdog(h, tmp_path, moves):
    """
    The duration passes while the step is held: the end waits for the step or the watchdog.

    The mission ends when the step moves (exit 0, as a run that reaches its duration) or,
    if it does not, with the stall report. A node that comes up late restarts the
    watchdog's count but does not let the duration end a run that is not moving (ch. 5,
    one process per node on a loaded machine: the duration ran out while its nodes still
    started, and the run ended at step 1 with exit 0).
    """
    import json

    from infopath_ros.core.errors import EXIT_STALLED

    out = tmp_path / 'summary.json'
    clock = h.node.create_publisher(ClockMsg, '/clock', SENSOR)
    node = h.start(MissionNode, n_robots=1, learning_laps=1, shaping_steps=1,
                   summary_path=str(out), duration_s=1.0, stall_timeout_s=2.0,
                   stale_timeout_s=0.3, use_sim_time=True, expected_nodes=['robot2/follower'])
    pp = h.pub(PointCloud2, 'robot1/progress')

    def tick(t):
        clock.publish(ClockMsg(clock=cv.to_stamp(t)))

    assert h.wait(lambda: clock.get_subscription_count() > 0)
    tick(0.2)
    for k in range(5):
        pp.publish(progress_msg(k, 0))
    assert h.wait(lambda: node.kp == 5)
    assert h.wait(lambda: node.held_s() > 0.4)      # step 5 (t = 0.05) is due, held
    h.start(FollowerNode, 'robot2', initial_path=SQUARE, start=0, speed=1.0, robot=2,
            n_robots=2)                             # a node of the run comes up late
    assert h.wait(lambda: node.held_s() < node.still_s() - 0.3)
    tick(1.5)                                       # past the duration
    assert h.wait(lambda: any('reached its duration with step 5 held' in m.msg
                              for m in h.logs))
    assert not node.finished.done()
    if moves:
        pp.publish(progress_msg(5, 0))
    assert h.wait(lambda: node.finished.done(), timeout=20.0)
    s = json.loads(out.read_text())
    assert not s['complete']
    if moves:
        assert node.exit_code == 0 and s['stalled'] is None and s['steps_seen'] == 6
    else:
        assert node.exit_code == EXIT_STALLED and s['stalled']['at_duration_end']
        assert s['stalled']['step'] == 5


def test_a_slow_clock_is_not_a_stall(h):
    """A step the simulated clock has not reached is not held, however long it takes."""
    clock = h.node.create_publisher(ClockMsg, '/clock', SENSOR)
    node = h.start(MissionNode, n_robots=1, learning_laps=1, shaping_steps=1,
                   stall_timeout_s=0.5, use_sim_time=True)
    pp = h.pub(PointCloud2, 'robot1/progress')
    assert h.wait(lambda: clock.get_subscription_count() > 0)
    clock.publish(ClockMsg(clock=cv.to_stamp(0.02)))
    for k in range(2):
        pp.publish(progress_msg(k, 0))
    assert h.wait(lambda: node.kp == 2)
    h.spin_for(2.0)                  # t = 0.02 = t_2: step 2 is not due yet
    assert not node.finished.done()
    clock.publish(ClockMsg(clock=cv.to_stamp(0.03)))
    assert h.wait(lambda: node.finished.done(), timeout=20.0)
    assert node.summary['stalled']['step'] == 2


def test_the_mission_waits_for_its_final_state_and_never_counts_it_lost(h, tmp_path):
    """
    Step 2 came before step 1, the final one: the mission waits for it, naming it.

    The team holds at its final step (``path_controller``), so the final state stays in
    every writer's history and comes late, never not at all (a reader created late, on
    another host, once took step 191 before 190). Before the hold, a restarted
    environment's burst of catch-up steps overwrote it in a writer's history and a CI
    run ended incomplete.
    """
    out = tmp_path / 'summary.json'
    node = h.start(MissionNode, n_robots=1, learning_laps=0, shaping_steps=1,
                   summary_path=str(out), stale_timeout_s=0.2)
    pp = h.pub(PointCloud2, 'robot1/progress')
    for k in range(3):
        pp.publish(progress_msg(k, 0))
    assert h.wait(lambda: node.kp == 3)
    assert node.final_step() == 1
    publish_final_state(h, 2, (1,))
    assert h.wait(lambda: 2 in node.paths.get(1, {}) and 2 in node.estimates.get(1, {}))
    h.spin_for(2.5)
    assert not node.finished.done()
    k, missing, _ = node.stale()
    assert k == 1 and sorted(missing) == ['robot1/estimate', 'robot1/waypoints'], missing
    publish_final_state(h, 1, (1,))
    assert h.wait(lambda: node.finished.done())
    import json

    s = json.loads(out.read_text())
    assert s['complete'] and s['final_step'] == 1 and s['steps_lost'] == {}, s


def test_a_restarted_mission_takes_back_its_tallies_and_serves_the_checkpoints(h, tmp_path):
    """
    ``state_dir``: a mission started again in the same run carries on where it was.

    Its tallies (steps reached, where shaping began, closest approach, violations) come
    back from ``mission.npz`` and the checkpoints it kept are served at once; a mission
    of another ``run_id`` takes nothing and removes what it found.
    """
    state = tmp_path / 'state'
    kw = {'n_robots': 2, 'learning_laps': 1, 'shaping_steps': 50, 'safety_radii': [0.3],
          'state_dir': str(state), 'run_id': 'run-a', 'state_period_s': 0.05,
          'keep_checkpoints': ['robot1/follower']}
    node = h.start(MissionNode, **kw)
    pp = [h.pub(PointCloud2, f'robot{j}/progress', TRACK) for j in (1, 2)]
    vp = [h.pub(PoseStamped, f'robot{j}/vehicle/pose', TRACK) for j in (1, 2)]
    gap = {3: 0.4}                                   # closest (and a violation) at step 3
    for k, laps in enumerate(((0, 0), (1, 0), (1, 1), (1, 1), (1, 1), (1, 1))):
        for j in (0, 1):
            pp[j].publish(progress_msg(k, laps[j]))
            vp[j].publish(cv.pose_to_msg([0.0, gap.get(k, 1.0) * j], stamp=stamp(k)))
    blob = io.BytesIO()
    np.savez(blob, k=np.int64(20), pos=np.zeros(2))
    h.pub(UInt8MultiArray, 'robot1/follower/checkpoint', LATCHED).publish(
        UInt8MultiArray(data=blob.getvalue()))
    saved = state / 'checkpoints' / 'robot1__follower.npz'

    def written():
        if not saved.exists() or not (state / 'mission.npz').exists():
            return False
        with np.load(state / 'mission.npz') as z:
            return int(z['kp']) == 6 and int(z['kpose']) == 6
    assert h.wait(written), (node.kp, node.kpose)
    assert saved.read_bytes() == blob.getvalue()
    h.ex.remove_node(node)
    node.destroy_node()

    again = h.start(MissionNode, **kw)
    restores = h.sub(UInt8MultiArray, 'robot1/follower/restore', LATCHED)
    assert h.wait(lambda: restores and bytes(restores[-1].data) == blob.getvalue())
    h.spin_for(0.3)                  # the publishers' histories bring steps 0..5 again
    assert (again.kp, again.kpose, again.shaping_start, again.phase) == (6, 6, 2, 'shaping')
    assert (again.min_dist, again.min_dist_step, again.violations) == (0.4, 3, 1)
    h.ex.remove_node(again)
    again.destroy_node()

    other = h.start(MissionNode, **dict(kw, run_id='run-b'))
    assert other.kp == 0 and other.shaping_start is None
    assert not saved.exists() and not (state / 'mission.npz').exists()
    h.ex.remove_node(other)
    other.destroy_node()
    # Not a mission state (a truncated file, another npz): a fresh start, no traceback.
    for bad in (b'PK\x03\x04 truncated', blob.getvalue()):
        (state / 'mission.npz').write_bytes(bad)
        fresh = h.start(MissionNode, **kw)
        assert fresh.kp == 0 and not (state / 'mission.npz').exists()
        h.ex.remove_node(fresh)
        fresh.destroy_node()


def test_mission_tracking_error_pairs_each_steps_first_pose_and_setpoint(h):
    """
    One sample per step, whatever repeats: |pose_k - setpoint_k| of the first of each.

    And the plan offset: |pose_k - progress_k|, the lock-step position of step k.
    """
    node = h.start(MissionNode, n_robots=1, learning_laps=5, shaping_steps=1,
                   pose_topic='mocap/pose', track_setpoints=True)
    poses = h.pub(PoseStamped, 'robot1/mocap/pose', SENSOR)
    sps = h.pub(PoseStamped, 'robot1/setpoint', COMMAND)
    progress = h.pub(PointCloud2, 'robot1/progress', TRACK)
    track = node.track[1, 'setpoint']
    # Both topics are volatile: a warm-up step (100), repeated until the node has its
    # sample, makes sure the two are connected before the steps that are checked, which
    # come after it (each input's steps come in order: an older one is a repeat).
    warm = cv.pose_to_msg([0.0, 0.0], stamp=stamp(100))
    assert h.wait(lambda: (sps.publish(warm), poses.publish(warm),
                           len(track.errors) == 1)[-1], timeout=10.0)
    expected, offsets = [], []
    for k in range(101, 107):
        sp, truth = np.array([0.1 * k, 0.0]), np.array([0.1 * k - 0.01 * k, 0.02])
        plan = sp + [0.0, -0.03 * k]
        expected.append(float(np.hypot(*(truth - sp))))
        offsets.append(float(np.hypot(*(truth - plan))))
        progress.publish(progress_msg(k, 0, xy=plan))
        first, later = (poses, sps) if k % 2 else (sps, poses)
        msg = {poses: cv.pose_to_msg(truth, stamp=stamp(k)),
               sps: cv.pose_to_msg(sp, stamp=stamp(k))}
        first.publish(msg[first])
        later.publish(msg[later])
        # Repeats of the step (a holding follower, a republishing truth): not new samples.
        sps.publish(cv.pose_to_msg(sp + 1.0, stamp=stamp(k)))
        poses.publish(cv.pose_to_msg(truth - 1.0, stamp=stamp(k)))
        # Let the node take them (its queues keep the last 10 per topic).
        assert h.wait(lambda: k in track.done, timeout=5.0)
    assert h.wait(lambda: len(track.errors) == 7), (node.track, node.drops)
    assert h.wait(lambda: len(node.track[1, 'progress'].errors) == 6)
    h.spin_for(0.2)
    te = node.tracking_error()[0]
    assert te['n'] == 7
    np.testing.assert_allclose(sorted(track.errors), sorted([0.0] + expected), atol=1e-12)
    assert te['max'] == pytest.approx(max(expected))
    np.testing.assert_allclose(node.track[1, 'progress'].errors, offsets, atol=1e-12)
    assert node.tracking_error('progress')[0]['max'] == pytest.approx(max(offsets))


def test_clock_starts_after_the_barrier(h):
    h.start(ClockNode, rate=1.0, expected_nodes=[f'{h.team}/nobody'], barrier_timeout_s=0.5)
    ticks = []
    h.node.create_subscription(ClockMsg, '/clock', ticks.append, SENSOR)
    t0 = time.monotonic()
    assert h.wait(lambda: any(cv.from_stamp(m.clock) > 0 for m in ticks), timeout=5.0)
    assert time.monotonic() - t0 >= 0.4        # it waited for the (missing) node first
    assert h.wait(lambda: max(cv.from_stamp(m.clock) for m in ticks) >= 0.1)
    times = [cv.from_stamp(m.clock) for m in ticks if cv.from_stamp(m.clock) > 0]
    steps = np.diff(times)
    np.testing.assert_allclose(steps, DT, atol=1e-9)     # ticks of exactly dt


def test_clock_waits_until_every_vehicle_is_engaged(h):
    """``engaged_topics``: no tick while one bridge's ``engaged`` is missing or False."""
    node = h.start(ClockNode, rate=1.0, engaged_topics=['robot1/engaged', 'robot2/engaged'])
    ticks = []
    h.node.create_subscription(ClockMsg, '/clock', ticks.append, SENSOR)
    one, two = (h.pub(Bool, f'robot{r}/engaged', LATCHED) for r in (1, 2))
    one.publish(Bool(data=True))
    two.publish(Bool(data=False))
    assert h.wait(lambda: node.engaged == {'robot1/engaged': True, 'robot2/engaged': False})
    h.spin_for(0.3)
    assert not ticks and not node.started
    two.publish(Bool(data=True))
    assert h.wait(lambda: any(cv.from_stamp(m.clock) > 0 for m in ticks), timeout=5.0)
    # It says so once, latched, for the nodes that do not read /clock.
    started = h.sub(Bool, 'clock_started', LATCHED)
    assert h.wait(lambda: started) and started[-1].data


def test_a_wait_before_the_clock_starts_or_its_step_is_due_is_no_hold(h):
    """
    ``stale()`` counts a wait from the clock's start (gated) or from ``t_k`` (system clock).

    The README's main job logged step 1 'holding' at start-up: nodes on the system clock
    counted the start barrier as a hold.
    """
    gated = h.start(MocapNode, clock_start_gate=True, stale_timeout_s=0.05)
    gated.waiting(1, ['robot1/vehicle/pose'])
    t_wait = time.monotonic()
    h.spin_for(0.3)
    assert gated.stale() is None                # the clock has not started: no hold
    h.pub(Bool, 'clock_started', LATCHED).publish(Bool(data=True))
    assert h.wait(lambda: gated.stale() is not None)
    # Counted from the clock's start, at least 0.3 s after the wait began.
    assert gated.stale()[2] < time.monotonic() - t_wait - 0.2
    # On the system clock: not before step 1 is due (in an hour), at once after it was.
    later = h.start(MocapNode, epoch_s=float(int(time.time())) + 3600.0, stale_timeout_s=0.05)
    past = h.start(MocapNode, epoch_s=float(int(time.time())) - 10.0, stale_timeout_s=0.05)
    for node in (later, past):
        node.waiting(1, ['robot1/vehicle/pose'])
    assert h.wait(lambda: past.stale() is not None)
    h.spin_for(0.2)
    assert later.stale() is None


def test_markers_draw_paths_and_vehicles(h):
    h.start(MarkersNode, n_robots=2, period_s=0.05)
    arrays = h.sub(MarkerArray, 'markers', SENSOR)
    sq = np.array(SQUARE).reshape(-1, 2)
    h.pub(Path, 'robot2/path').publish(cv.path_to_msg(sq * 0.5, stamp=stamp(0)))
    pose = h.pub(PoseStamped, 'robot1/mocap/pose', SENSOR)

    def drawn():
        pose.publish(cv.pose_to_msg([0.2, 0.3, 1.0], stamp=stamp(0)))
        return arrays and {'paths', 'vehicles'} <= {m.ns for m in arrays[-1].markers}
    assert h.wait(drawn)
    path = next(m for m in arrays[-1].markers if m.ns == 'paths')
    assert path.id == 2 and len(path.points) == 5          # closed: the first repeats
    veh = next(m for m in arrays[-1].markers if m.ns == 'vehicles')
    assert (veh.pose.position.x, veh.pose.position.y) == (0.2, 0.3)


def test_a_take_asked_for_by_its_own_callback_does_not_recurse(h):
    """A polled callback that asks for a take (the mission's end check) gets 0; all come once."""
    polled = PolledSubscriptions(h.node)
    got, inner = [], []

    def on_msg(msg):
        got.append(msg.data)
        inner.append(polled.take())
    sub = polled.create(String, f'{h.team}/polled', on_msg, STATE)
    pub = h.pub(String, 'polled')
    try:
        assert h.wait(lambda: sub.get_publisher_count() > 0)
        for i in range(5):
            pub.publish(String(data=str(i)))
        assert h.wait(lambda: polled.take() >= 0 and len(got) == 5)
        assert got == ['0', '1', '2', '3', '4'] and inner == [0] * 5
        assert not polled.taking
    finally:
        polled.close()


def test_renewed_polled_subscriptions_are_a_new_participant_and_get_the_history_back(h):
    """
    ``renew``: what waits is taken first; then a new participant, the history again.

    The same subscription objects stay valid (their publisher count is read through
    them), the new helper lives in a context of its own, and the transient-local history
    of the writer comes again on it before the messages published after the renewal.
    """
    polled = PolledSubscriptions(h.node)
    got = []
    sub = polled.create(String, f'{h.team}/polled', lambda m: got.append(int(m.data)), STATE)
    pub = h.pub(String, 'polled')
    try:
        assert h.wait(lambda: sub.get_publisher_count() > 0)
        for i in range(5):
            pub.publish(String(data=str(i)))
        assert h.wait(lambda: pub.wait_for_all_acked(Duration(seconds=0.1)))
        assert polled.renew() == 1 and got == [0, 1, 2, 3, 4]    # taken before it went
        assert polled._context is not None and polled._context is not h.node.context
        assert polled._helper.context is polled._context
        assert h.wait(lambda: sub.get_publisher_count() > 0)
        for i in range(5, 8):
            pub.publish(String(data=str(i)))
        assert h.wait(lambda: polled.take() >= 0 and got[-1:] == [7])
        assert got == [0, 1, 2, 3, 4] + list(range(8))
        first = polled._context
        assert polled.renew() == 2 and not first.ok()            # the old one shut down
        assert polled.destroy(sub) and polled.subs == []
    finally:
        context = polled._context
        polled.close()
        assert context is None or not context.ok()


def test_cut_off_names_an_input_that_stopped_while_another_robots_went_on():
    """The rule of the mission's renewal: far behind, and still for long enough."""
    assert cut_off({1: (300, 0.0), 2: (80, 0.0)}, now=2.0, after_s=2.0) == [2]
    assert cut_off({1: (300, 0.0), 2: (80, 0.5)}, now=2.0, after_s=2.0) == []   # moved
    assert cut_off({1: (129, 0.0), 2: (80, 0.0)}, now=5.0, after_s=2.0) == []   # < lag
    assert cut_off({1: (131, 0.0), 2: (80, 0.0), 3: (81, 0.0)}, now=5.0,
                   after_s=2.0) == [2, 3]
    assert cut_off({1: (80, 0.0), 2: (80, 0.0)}, now=9.0, after_s=2.0) == []    # all held
    assert cut_off({1: (300, 0.0)}, now=9.0, after_s=2.0) == []                 # one robot


def test_mission_renews_its_subscriptions_when_one_robots_progress_stops(h, tmp_path):
    """
    Robot 2's progress stops reaching the mission at step 30 while robot 1's goes on.

    The fault a CI run showed (the mission paused 4 s, two writers' processes silent to
    it afterwards) is made here at the mission's own handler, which drops robot 2's steps
    after 30 until the mission renews its subscriptions. The mission names the input,
    renews once, takes steps 31-99 of robot 2 from its writer's history, loses none and
    completes.
    """
    out = tmp_path / 'summary.json'
    node = h.start(MissionNode, n_robots=2, learning_laps=1, shaping_steps=1,
                   summary_path=str(out), safety_radii=[0.01], pose_topic='progress',
                   renew_after_s=0.5)
    take = node._on_progress

    def deaf(j, v):
        if not (j == 2 and v[0] > 30 and node._polled.renewals == 0):
            take(j, v)
    node._on_progress = deaf
    rematch = []

    def renewed():
        if node._rematch:
            rematch.append([sub.topic_name for sub in node._rematch])
        return node._polled.renewals == 1 and node.kp == 100
    pp = [h.pub(PointCloud2, f'robot{j}/progress') for j in (1, 2)]
    assert h.wait(lambda: all(p.get_subscription_count() > 0 for p in pp))
    for k in range(100):
        for j in (0, 1):
            pp[j].publish(progress_msg(k, 0 if k < 99 else 1, xy=(0.1 * k, 0.5 * j)))
    assert h.wait(renewed, timeout=20.0), \
        (node._polled.renewals, node.kp, node._newest, node.steps_lost)
    warned = [m.msg for m in h.logs if 'renewed its per-step subscriptions' in m.msg]
    assert warned and warned[0].startswith('robot2/progress at step 30 for '), warned
    assert 'while robot1/progress is at step 99' in warned[0]
    assert node.shaping_start == 99 and not node.steps_lost
    # It waited for robot 2's renewed subscription to match before counting again.
    assert rematch and rematch[0] == [f'{h.team}/robot2/progress'], rematch
    sq = publish_final_state(h, 100, (1, 2))
    for j in (0, 1):
        pp[j].publish(progress_msg(100, 1))
    assert h.wait(lambda: node.finished.done())
    import json

    s = json.loads(out.read_text())
    assert s['complete'] and s['subscriptions_renewed'] == 1 and s['steps_lost'] == {}
    np.testing.assert_array_equal(s['robots'][1]['final_path'], sq * 2)


def test_markers_take_the_newest_pose_and_the_zones_latched_before_they_started(h):
    # The zones are published once, before the markers node exists (the arbiter does so
    # at its start): the latched reader still gets them.
    zones = h.pub(PointCloud2, 'zones', LATCHED)
    zones.publish(cv.cloud_to_msg({'x': [0.1, 0.2], 'y': [0.1, 0.1], 'robot': [1.0, 1.0],
                                   'zone': [0.0, 0.0]}, stamp=stamp(0)))
    node = h.start(MarkersNode, n_robots=1, period_s=0.2, collision=True)
    arrays = h.sub(MarkerArray, 'markers', SENSOR)
    pose = h.pub(PoseStamped, 'robot1/mocap/pose', SENSOR)
    assert h.wait(lambda: arrays and 'zones' in {m.ns for m in arrays[-1].markers})
    # A burst between two marker periods: only the newest pose waits, and it is drawn.
    sub = next(s for s in node._polled.subs if s.topic_name.endswith('/robot1/mocap/pose'))
    assert h.wait(lambda: sub.get_publisher_count() > 0)
    seen = len(arrays)
    for i in range(20):
        pose.publish(cv.pose_to_msg([0.01 * i, 0.3, 1.0], stamp=stamp(i)))
    assert h.wait(lambda: len(arrays) > seen + 1)
    veh = next(m for m in arrays[-1].markers if m.ns == 'vehicles')
    assert veh.pose.position.x == pytest.approx(0.19)


def test_path_controllers_publish_shares_of_v_that_sum_to_the_simulators_v(h):
    """
    Two path controllers in lock step: their ``lyapunov`` shares sum to ``Team``'s V.

    The controllers get the parameters the launcher gives them (``params.build_graph``),
    the progress and estimates of ``core.engine.Team`` at every step, and each other's
    waypoints (which they publish themselves). At every step ``k`` the sum over the robots
    of the published V (and H) must equal the simulator's V (and H) of the state after
    ``k`` steps to 1e-9 relative (both sum the same moments, in another order).
    """
    import os

    from infopath_ros.core.engine import Team
    from infopath_ros.core.scenario import load_scenario
    from infopath_ros.graph.build import build_graph, GraphOptions

    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')
    sc = load_scenario(os.path.join(root, 'config', 'ch4_6_1_wn_case1.yaml'), overrides={
        'phases.learning_laps': 0, 'phases.shaping_steps': 4, 'adaptation.a_hat_init': 30.0})
    team = Team(sc, resolution=24)
    rng = np.random.default_rng(71)
    # Different estimates per robot, so each share's estimate term is its own.
    team.a_hat = rng.uniform(0.0, 100.0, size=team.a_hat.shape)
    team._refresh_cells()                  # the estimated cell masses of these estimates
    specs = [s for s in build_graph(sc, GraphOptions(resolution=24))
             if s.executable == 'path_controller']
    for s in specs:
        prm = {k: v for k, v in s.parameters.items() if k != 'use_sim_time'}
        assert prm['lyapunov'] and prm['a_true'] == sc.a_true.tolist()
        h.start(PathControllerNode, s.namespace, **prm)
    shares = [h.sub(PointCloud2, f'robot{r}/lyapunov') for r in (1, 2)]
    progress = [h.pub(PointCloud2, f'robot{r}/progress') for r in (1, 2)]
    estimate = [h.pub(PointCloud2, f'robot{r}/estimate/planning') for r in (1, 2)]
    for r in (1, 2):        # no learning laps: the followers say so at step 0
        h.pub(PointCloud2, f'robot{r}/lap_status').publish(lap_status_msg(0, True, hold=1000))
    centres = sc.basis.centres
    for k in range(sc.shaping_steps):
        want = team.metrics()
        for r in (0, 1):
            progress[r].publish(progress_msg(k, 0))
            estimate[r].publish(basis_cloud(k, team.a_hat[r], 'a_hat', centres))
        assert h.wait(lambda: all(k in steps_of(s) for s in shares)), k
        got = [cv.cloud_from_msg(s[-1], fields=('V', 'H'), n=1) for s in shares]
        assert all(steps_of(s) == list(range(k + 1)) for s in shares)
        np.testing.assert_allclose(sum(g['V'][0] for g in got), want.V, rtol=1e-9)
        np.testing.assert_allclose(sum(g['H'][0] for g in got), want.H, rtol=1e-9)
        # Each share: its H plus its own estimate term (Gamma = I here).
        for r, g in enumerate(got):
            a_tilde = team.a_hat[r] - sc.a_true
            np.testing.assert_allclose(g['V'][0] - g['H'][0], 0.5 * a_tilde @ a_tilde,
                                       rtol=1e-9)
        team.step(shaping=True)


# -- collision arbiter, coverage policies -----------------------------------------------------

ARB_PATHS = (np.array([[0.3, 0.5], [0.9, 0.5], [0.9, 0.8], [0.3, 0.8]]),
             np.array([[0.5, 0.3], [0.5, 0.9], [0.2, 0.9], [0.2, 0.3]]))
ARB_POIS = np.array([[0.57, 0.6], [0.82, 0.22]])


def _all_time_reference(phis):
    """Grants, positions and targets of a ReshapingArbiter driven directly, phi per step."""
    from infopath_ros.core.collision.reshaping_zones import ReshapingArbiter
    from infopath_ros.core.paths import advance_along

    W, off = np.concatenate(ARB_PATHS), np.array([0, 4, 8])
    pos, tgt, reached = np.array([[0.38, 0.5], [0.5, 0.38]]), np.array([1, 1]), np.zeros(2, int)
    spd = np.ones(8)
    arb = ReshapingArbiter(W, off, pos, tgt, spd, safety_radii=[0.03, 0.03], dt=DT,
                           speed_bound=[1.0, 1.0], policy='all_time',
                           waypoint_step=[0.9 * DT, 0.9 * DT], pois=ARB_POIS,
                           footprint_radius=[0.1, 0.1], c=[50.0, 50.0], phi=phis[0])
    out, t = [], 0.0
    for k, phi in enumerate(phis):
        if k:
            arb.observe(pos, tgt)
        fly = arb.flight_times(W, pos, tgt, spd, t=t, phi=phi)
        out.append((fly, pos, tgt))
        pos, tgt, reached = advance_along(pos, tgt, reached, W, off, spd, fly)
        t += DT
    return out


#: Estimates of robots 1 and 2 that make All-Time hold robot 1 (A) or robot 2 (B) when
#: their paths meet (step 5).
EST_A = ([0.0, 0.0, 0.0, 20.0], [0.0, 0.0, 0.0, 10.0])
EST_B = ([0.0, 20.0, 0.0, 0.0], [0.0, 10.0, 0.0, 0.0])


@pytest.mark.parametrize('before,after,held', [(EST_A, EST_A, 0), (EST_B, EST_B, 1),
                                               (EST_A, EST_B, 1), (EST_B, EST_A, 0)])
def test_all_time_arbiter_ranks_by_the_teams_estimates_of_the_step(h, before, after, held):
    """
    All-Time: the node's grants are the arbiter's with the mean estimate of each step.

    The estimates change between steps 4 and 5, where the robots meet: a node that used
    another step's estimates (or none) would hold the other robot.
    """
    from infopath_ros.nodes.collision_arbiter_node import CollisionArbiterNode

    steps, meet = 9, 5
    K, centres = basis_formula(ARB_POIS)
    est = [before if k < meet else after for k in range(steps)]
    # The engine's phi (Team._update_profile): per robot a_hat @ K(pois)^T, mean over the
    # robots (here no value is below 1e-3 of its robot's largest but 0, none reaches c).
    phis = [(np.array(e) @ K.T).mean(axis=0) for e in est]
    ref = _all_time_reference(phis)
    flown = np.array([r[0] for r in ref])
    assert np.all(flown[meet:, held] == 0) and np.all(flown[:, 1 - held] == DT)
    node = h.start(CollisionArbiterNode, **BASIS, n_robots=2, safety_radius=[0.03, 0.03],
                   policy='all_time', speed_bound=[1.0, 1.0], use_speed_profile=True,
                   learning_laps=0, shaping_steps=0, pois=ARB_POIS.ravel().tolist(),
                   rho=[0.1, 0.1], c=[50.0, 50.0])
    grants = {j: h.sub(PointCloud2, f'robot{j}/grant') for j in (1, 2)}
    pubs = {(j, t): h.pub(PointCloud2, f'robot{j}/{t}') for j in (1, 2)
            for t in ('progress', 'waypoints', 'speed_profile', 'estimate')}
    for j in (1, 2):
        pubs[j, 'waypoints'].publish(cv.waypoints_to_msg(ARB_PATHS[j - 1], stamp=stamp(0)))
    for k, (_, pos, tgt) in enumerate(ref):
        for j in (1, 2):
            p = ARB_PATHS[j - 1]
            pubs[j, 'progress'].publish(progress_msg(k, 0, target=int(tgt[j - 1]),
                                                     xy=pos[j - 1]))
            pubs[j, 'speed_profile'].publish(cv.cloud_to_msg(
                {'x': p[:, 0], 'y': p[:, 1], 'speed': np.ones(4)}, stamp=stamp(k)))
            pubs[j, 'estimate'].publish(basis_cloud(k, est[k][j - 1], 'a_hat', centres))
            pubs[j, 'waypoints'].publish(cv.waypoints_to_msg(p, stamp=stamp(k + 1)))
        assert h.wait(lambda: all(k in steps_of(grants[j]) for j in (1, 2))), f'step {k}'
    np.testing.assert_allclose(node.phi, phis[-1], rtol=1e-12, atol=0)
    for j in (1, 2):
        got = {s: cv.cloud_from_msg(m, fields=('flight_s',), n=1)['flight_s'][0]
               for s, m in zip(steps_of(grants[j]), grants[j])}
        np.testing.assert_allclose([got[k] for k in range(steps)], flown[:, j - 1],
                                   atol=1e-12, rtol=0, err_msg=f'robot {j}')


@pytest.mark.parametrize('ahead', [1, 3])
def test_the_arbiter_grants_the_next_steps_before_their_progress_and_checks_them(h, ahead):
    """
    Look-ahead: with the progress of step k in, the grants up to k + L come before theirs.

    The grants are a Min-Time ReshapingArbiter's driven directly (the reference), the
    arbiter is never more than L steps ahead of the progress it has, and a progress that
    is not what the grants predict stops the node (EXIT_UNRECOVERABLE), also one of a
    step the arbiter has gone past.
    """
    from infopath_ros.core.collision.reshaping_zones import ReshapingArbiter
    from infopath_ros.core.errors import EXIT_UNRECOVERABLE
    from infopath_ros.core.paths import advance_along
    from infopath_ros.nodes.collision_arbiter_node import CollisionArbiterNode

    W, off = np.concatenate(ARB_PATHS), np.array([0, 4, 8])
    pos, tgt, done = np.array([[0.38, 0.5], [0.5, 0.38]]), np.array([1, 1]), np.zeros(2, int)
    spd = np.ones(8)
    ref = ReshapingArbiter(W, off, pos, tgt, spd, safety_radii=[0.03, 0.03], dt=DT,
                           speed_bound=[1.0, 1.0], policy='min_time',
                           waypoint_step=[0.9 * DT, 0.9 * DT])
    states, t = [], 0.0
    for k in range(ahead + 3):
        if k:
            ref.observe(pos, tgt)
        fly = ref.flight_times(W, pos, tgt, spd, t=t)
        states.append((pos, tgt, done, fly))
        pos, tgt, done = advance_along(pos, tgt, done, W, off, spd, fly)
        t += DT
    node = h.start(CollisionArbiterNode, **BASIS, n_robots=2, safety_radius=[0.03, 0.03],
                   policy='min_time', speed_bound=[1.0, 1.0], speeds=[1.0, 1.0],
                   learning_laps=0, shaping_steps=0, look_ahead=ahead)
    grants = {j: h.sub(PointCloud2, f'robot{j}/grant') for j in (1, 2)}
    prog = {j: h.pub(PointCloud2, f'robot{j}/progress') for j in (1, 2)}
    for j in (1, 2):
        h.pub(PointCloud2, f'robot{j}/waypoints').publish(
            cv.waypoints_to_bytes(ARB_PATHS[j - 1], stamp=stamp(0), hold=1000))

    def send(k, dx=0.0):
        p, g, d, _ = states[k]
        for j in (1, 2):
            prog[j].publish(cv.cloud_to_msg(
                {'x': [p[j - 1, 0] + dx], 'y': [p[j - 1, 1]], 'target': [g[j - 1]],
                 'reached': [d[j - 1]], 'laps': [d[j - 1] // 4]}, stamp=stamp(k)))

    def granted(k):
        return all(k in steps_of(grants[j]) for j in (1, 2))

    for k in (0, 1):
        send(k)
        assert h.wait(lambda: granted(k + ahead)), k      # L steps ahead of the progress
        h.spin_for(0.2)
        assert all(max(steps_of(grants[j])) == k + ahead for j in (1, 2)), k   # no more
    for j in (1, 2):
        got = [cv.cloud_from_msg(m, fields=('flight_s',), n=1)['flight_s'][0]
               for m in grants[j]]
        np.testing.assert_array_equal(got, [states[k][3][j - 1] for k in range(ahead + 2)])
    assert not node.finished.done()
    send(2, dx=1e-3)                                       # not where the grants put it
    assert h.wait(lambda: node.finished.done())
    assert node.exit_code == EXIT_UNRECOVERABLE
    assert h.wait(lambda: any('flew something else' in m.msg for m in h.logs))


def test_coverage_arbiter_refuses_to_run_without_speed_profiles(h):
    from infopath_ros.nodes.collision_arbiter_node import CollisionArbiterNode

    with pytest.raises(ConfigError, match='time_window1.*needs persistent sensing'):
        h.start(CollisionArbiterNode, n_robots=1, policy='time_window1',
                use_speed_profile=False)
    with pytest.raises(ConfigError, match='rho: expected 2 entries'):
        h.start(CollisionArbiterNode, **BASIS, n_robots=2, safety_radius=[0.03, 0.03],
                policy='all_time', speed_bound=[1.0, 1.0], use_speed_profile=True,
                rho=[0.1], c=[50.0, 50.0])


# -- arbiter agents (distributed arbitration) ----------------------------------------------

def _agents(h, **params):
    from infopath_ros.nodes.arbiter_agent_node import ArbiterAgentNode

    flat = np.concatenate(ARB_PATHS).ravel().tolist()
    return [h.start(ArbiterAgentNode, ns=f'robot{j}', robot=j, n_robots=2, paths=flat,
                    path_sizes=[4, 4], starts=[0, 0], safety_radius=[0.03, 0.03],
                    speed_bound=1.0, seed=j, **params) for j in (1, 2)]


def _progress(k, pos, tgt, reached):
    return cv.cloud_to_msg({'x': [pos[0]], 'y': [pos[1]], 'target': [tgt],
                            'reached': [reached], 'laps': [reached // 4]}, stamp=stamp(k))


@pytest.mark.parametrize('policy,drop', [('greedy', 0.0), ('min_time', 0.0),
                                         ('min_time', 0.3)])
def test_arbiter_agents_keep_crossing_robots_apart_by_message_alone(h, policy, drop):
    """
    Two agents, no central arbiter, robots on crossing paths that meet at once.

    The harness plays both followers (advance_along with each grant). Checked from the
    positions alone: the safety disks never overlap, both robots keep lapping, one of
    them was held; with 30 % of the messages lost on purpose as well.
    """
    from infopath_ros.core.paths import advance_along

    nodes = _agents(h, policy=policy, drop_prob=drop)
    grants = {j: h.sub(PointCloud2, f'robot{j}/grant') for j in (1, 2)}
    pubs = {j: h.pub(PointCloud2, f'robot{j}/progress') for j in (1, 2)}
    W, off, spd = np.concatenate(ARB_PATHS), np.array([0, 4, 8]), np.ones(8)
    pos = np.array([ARB_PATHS[0][0], ARB_PATHS[1][0]])
    tgt, reached = np.array([1, 1]), np.zeros(2, dtype=np.int64)
    dist, cut = [], 0
    for k in range(400):
        for j in (1, 2):
            pubs[j].publish(_progress(k, pos[j - 1], int(tgt[j - 1]), int(reached[j - 1])))
        assert h.wait(lambda: all(k in steps_of(grants[j]) for j in (1, 2))), f'step {k}'
        fly = np.array([cv.cloud_from_msg(grants[j][steps_of(grants[j]).index(k)],
                                          fields=('flight_s',), n=1)['flight_s'][0]
                        for j in (1, 2)])
        assert np.all((fly >= 0) & (fly <= DT))
        cut += int(np.any(fly < DT))
        pos, tgt, reached = advance_along(pos, tgt, reached, W, off, spd, fly)
        dist.append(float(np.linalg.norm(pos[0] - pos[1])))
    assert min(dist) > 0.06                           # rho_1 + rho_2
    assert cut > 0 and np.all(reached >= 4)           # held at a crossing, still lapping
    s = [n.summary() for n in nodes]
    assert all(x['overruns'] == 0 for x in s)
    assert all(x['sent']['request'] > 0 and x['received']['grant'] > 0 for x in s)
    assert (sum(x['lost_on_purpose'] for x in s) > 0) == (drop > 0)


def test_arbiter_agent_refuses_bad_messages_and_a_place_off_its_path(h):
    from std_msgs.msg import Float64MultiArray

    from infopath_ros.core.collision.distributed_arbiter import messages_to_array, Message
    from infopath_ros.nodes.arbiter_agent_node import MESSAGE_LABELS
    from infopath_ros.ros.qos import PROTOCOL

    node = _agents(h, use_speed_profile=True)[0]
    grants = h.sub(PointCloud2, 'robot1/grant')
    msgs = h.pub(Float64MultiArray, 'arbiter/messages', PROTOCOL)
    rows = messages_to_array([Message(kind='release', src=1, dst=0, seq=1, t=0.0, zone=0)])
    rows[0, 4] = np.nan
    topic = f'{h.team}/arbiter/messages'
    assert h.wait(lambda: msgs.get_subscription_count() >= 2)
    msgs.publish(cv.array_to_multiarray(np.zeros((1, 3)), MESSAGE_LABELS))
    assert h.wait(lambda: node.drops.get(topic, (0,))[0] == 1)
    assert 'expected shape' in node.drops[topic][1]
    bad = Float64MultiArray(data=rows.ravel().tolist())
    bad.layout = cv.array_to_multiarray(np.zeros((1, 16)), MESSAGE_LABELS).layout
    msgs.publish(bad)
    assert h.wait(lambda: node.drops.get(topic, (0,))[0] == 2)
    # A place 0.1 m off the path: refused, no grant; the right one then gets its grant
    # (with the step's speed profile, which came once and is kept).
    profile = h.pub(PointCloud2, 'robot1/speed_profile')
    p = ARB_PATHS[0]
    profile.publish(cv.cloud_to_msg({'x': p[:, 0], 'y': p[:, 1], 'speed': np.ones(4)},
                                    stamp=stamp(0)))
    prog = h.pub(PointCloud2, 'robot1/progress')
    prog.publish(_progress(0, (0.4, 0.6), 1, 0))
    assert h.wait(lambda: dropped(h, node, 'progress'))
    assert 'off segment 0' in node.drops['progress'][1] and not grants
    prog.publish(_progress(0, (0.3, 0.5), 1, 0))
    assert h.wait(lambda: steps_of(grants) == [0])


def test_a_restarted_arbiter_agent_rejoins_where_its_robot_is_and_keeps_its_zone(h):
    """
    A restarted agent starts at the newest of its robot's places, keeping its zone.

    It gets them as a burst of history: no grant for the older steps, the zone its
    robot is inside held, so the other robot waits at the edge; from the positions:
    never closer than 0.06 m.
    """
    from infopath_ros.core.paths import advance_along

    nodes = _agents(h, policy='greedy')
    grants = {j: h.sub(PointCloud2, f'robot{j}/grant') for j in (1, 2)}
    pubs = {j: h.pub(PointCloud2, f'robot{j}/progress') for j in (1, 2)}
    # Robot 1 reaches the crossing (0.5, 0.5) at step 5, robot 2 is 0.1 m short of it at
    # step 3; each agent hears only these histories, all at once.
    for k in range(6):
        pubs[1].publish(_progress(k, (0.3 + 0.04 * k, 0.5), 1, 0))
    for k in range(4):
        pubs[2].publish(_progress(k, (0.5, 0.3 + 0.0333 * k), 1, 0))
    assert h.wait(lambda: grants[1] and grants[2])
    assert steps_of(grants[1]) == [5] and steps_of(grants[2]) == [3]
    assert nodes[0].lsa.agent.held and nodes[0].lsa.x == pytest.approx(0.2)
    W, off, spd = np.concatenate(ARB_PATHS), np.array([0, 4, 8]), np.ones(8)
    pos, tgt, reached = np.array([[0.5, 0.5], [0.5, 0.3999]]), np.array([1, 1]), np.zeros(2)
    step, cut, dist = [5, 3], 0, []
    for _ in range(60):
        fly = []
        for j in (1, 2):
            assert h.wait(lambda: step[j - 1] in dict(zip(steps_of(grants[j]), grants[j]))), j
            got = dict(zip(steps_of(grants[j]), grants[j]))
            fly.append(cv.cloud_from_msg(got[step[j - 1]], fields=('flight_s',),
                                         n=1)['flight_s'][0])
        cut += int(fly[1] < DT)
        pos, tgt, reached = advance_along(pos, tgt, reached.astype(np.int64), W, off, spd,
                                          np.array(fly))
        dist.append(float(np.linalg.norm(pos[0] - pos[1])))
        step = [s + 1 for s in step]
        for j in (1, 2):
            pubs[j].publish(_progress(step[j - 1], pos[j - 1], int(tgt[j - 1]),
                                      int(reached[j - 1])))
    assert cut > 0 and min(dist) > 0.06
    assert all(n.summary()['overruns'] == 0 for n in nodes)


def test_a_restarted_agent_settles_on_the_newest_step_of_a_burst_not_yet_handled(h):
    """
    The settle timer falls due with most of the burst still queued: the newest step wins.

    An executor runs a ready timer before ready subscriptions, so a loaded restarted
    agent once took the first steps of its robot's history for its place (a CI run: the
    agent waiting at step 1, the team at 121). Here both robots' histories (steps 0-120,
    the followers' ``TRACK`` writers) are there before the agents start, and the timer
    is made due after the first message is handled: one grant, of step 120.
    """
    pubs = {j: h.pub(PointCloud2, f'robot{j}/progress', TRACK) for j in (1, 2)}
    for k in range(121):
        for j in (1, 2):
            pubs[j].publish(_progress(k, ARB_PATHS[j - 1][0], 1, 0))
    nodes = _agents(h, settle_s=0.05)
    grants = h.sub(PointCloud2, 'robot1/grant')
    assert h.wait(lambda: nodes[0].newest is not None)
    time.sleep(0.2)                     # the settle timer is due, the burst still queued
    assert h.wait(lambda: nodes[0].k is not None and grants)
    h.spin_for(0.3)
    assert steps_of(grants) == [120] and nodes[0].k == 121


def test_an_agent_restarted_with_its_follower_stops_the_run_unrecoverably(h):
    """
    An agent whose robot is far behind the team ends the run, granting nothing.

    The follower restarted from its checkpoint and would fly steps again that the lost
    agent granted. The agent says so and ends with EXIT_UNRECOVERABLE (never restarted).
    """
    from infopath_ros.core.errors import EXIT_UNRECOVERABLE

    nodes = _agents(h)
    grants = h.sub(PointCloud2, 'robot1/grant')
    pubs = {j: h.pub(PointCloud2, f'robot{j}/progress') for j in (1, 2)}
    for k in range(40):
        pubs[2].publish(_progress(k, (0.5, 0.3 + 0.001 * k), 1, 0))
    assert h.wait(lambda: nodes[1].k == 40)           # started at 39, granted it
    pubs[1].publish(_progress(30, (0.31, 0.5), 1, 0))
    assert h.wait(lambda: nodes[0].finished.done())
    assert nodes[0].exit_code == EXIT_UNRECOVERABLE and not grants
    assert h.wait(lambda: any('its follower restarted from a checkpoint' in m.msg
                              for m in h.logs))


def test_robot_1s_agent_shows_the_teams_zones(h):
    """The zones cloud: both robots' shares, every point within rho_1 + rho_2 of the other path."""
    zones = h.sub(PointCloud2, 'zones', LATCHED)
    _agents(h)
    assert h.wait(lambda: zones)
    assert len(zones) == 1                                  # robot 2's agent shows none
    d = cv.cloud_from_msg(zones[0], fields=('x', 'y', 'robot', 'zone'))
    assert set(d['robot']) == {1.0, 2.0} and len(d['x']) > 10

    def distance_to_path(p, path):
        a, b = path, np.roll(path, -1, axis=0)
        u = b - a
        s = np.clip(((p - a) * u).sum(axis=1) / (u * u).sum(axis=1), 0.0, 1.0)
        return np.min(np.linalg.norm(p - (a + s[:, None] * u), axis=1))

    for x, y, r in zip(d['x'], d['y'], d['robot']):
        other = ARB_PATHS[1 if r == 1.0 else 0]
        assert distance_to_path(np.array([x, y]), other) <= 0.06 + 1e-6
