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
Fuzz every subscribed topic of every node with bad messages (issue 8).

Each node kind runs twice, alone, on the same inputs of a few lock steps: once with
only the good messages (the reference), once with, before every good message, a burst
of bad variants of it on the same topic: NaN and +-inf values, wrong frame, wrong and
zero point counts, renamed fields, a float32 field, a big-endian flag, truncated data,
off-grid stamps, non-unit and zero quaternions, a Path with too few poses, and a few
semantic ones (a negative speed, a grant longer than dt, a negative estimate).

Property: the node stays alive; its diagnostics count every bad message under
``dropped[<topic>]`` exactly once; and its outputs are bit for bit those of the
reference. Every lock-step input keeps the first value of a step (``StepStore``), so a
bad message that slipped through would change the output - equality is the check that
nothing derived from a bad input went out. The markers node, which converts only the
newest message of each topic at its own rate, is checked message by message instead.
"""

import math

from geometry_msgs.msg import PoseStamped
from infopath_ros.nodes.adaptation_node import AdaptationNode
from infopath_ros.nodes.arbiter_agent_node import ArbiterAgentNode
from infopath_ros.nodes.collision_arbiter_node import CollisionArbiterNode
from infopath_ros.nodes.environment_node import EnvironmentNode
from infopath_ros.nodes.follower_node import FollowerNode
from infopath_ros.nodes.markers_node import MarkersNode
from infopath_ros.nodes.mission_node import MissionNode
from infopath_ros.nodes.mocap_node import MocapNode
from infopath_ros.nodes.path_controller_node import PathControllerNode
from infopath_ros.nodes.persistent_node import PersistentNode
from infopath_ros.ros import conversions as cv
from infopath_ros.ros.qos import LATCHED, SENSOR, STATE
from nav_msgs.msg import Path
import numpy as np
import pytest
import rclpy
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import PointCloud2, PointField
from test_nodes import BASIS, basis_cloud, basis_formula, DT, Harness, progress_msg, stamp
from test_nodes import steps_of
from visualization_msgs.msg import MarkerArray

PATH1 = np.array([[0.2131, 0.1967], [0.8113, 0.2629], [0.7471, 0.8093], [0.2917, 0.7071]])
LOW = np.array([[0.05, 0.05], [0.35, 0.05], [0.35, 0.35], [0.05, 0.35]])     # robot 1
HIGH = LOW + 0.55                                                             # robot 2
CENTRES = basis_formula([0.5, 0.5])[1]


@pytest.fixture(scope='module', autouse=True)
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture
def h():
    harness = Harness()
    yield harness
    harness.close()


# -- bad variants of a message ----------------------------------------------------------

def _clone(msg):
    return deserialize_message(serialize_message(msg), type(msg))


def _table(msg):
    """Return the float64 table of one of the package's clouds (a copy)."""
    n = msg.width * msg.height
    return np.frombuffer(bytes(msg.data), '<f8').reshape(n, len(msg.fields)).copy()


def _with_table(msg, table):
    m = _clone(msg)
    m.width = len(table)
    m.row_step = m.point_step * m.width
    m.data = np.ascontiguousarray(table, dtype='<f8').tobytes()
    return m


def _off_grid(msg):
    m = _clone(msg)
    t = cv.from_stamp(m.header.stamp) + 0.3 * DT
    m.header.stamp = cv.to_stamp(t)
    return m


def _frame(msg):
    m = _clone(msg)
    m.header.frame_id = 'odom'
    return m


def cloud_variants(msg, rng, *, stamped, sized, extra=()):
    """Return ``[(label, bad message)]`` of a float64 PointCloud2 that a reader must drop."""
    tab = _table(msg)
    n, f = tab.shape
    out = []
    # A whole point of NaN / inf: whichever fields the reader reads, it meets one.
    nan = tab.copy()
    nan[rng.integers(n)] = math.nan
    out.append(('nan', _with_table(msg, nan)))
    inf = tab.copy()
    inf[rng.integers(n)] = rng.choice([math.inf, -math.inf])
    out.append(('inf', _with_table(msg, inf)))
    out.append(('frame', _frame(msg)))
    m = _clone(msg)
    for fld in m.fields:
        fld.name = fld.name + '_'
    out.append(('renamed fields', m))
    m = _clone(msg)
    for fld in m.fields:
        fld.datatype = PointField.FLOAT32
    out.append(('float32', m))
    m = _clone(msg)
    m.is_bigendian = True
    out.append(('big-endian', m))
    m = _clone(msg)
    m.data = bytes(m.data)[:-8]
    out.append(('truncated data', m))
    out.append(('no points', _with_table(msg, tab[:0])))
    if sized:
        out.append(('one point too many', _with_table(msg, np.vstack([tab, tab[-1:]]))))
    if stamped:
        out.append(('off-grid stamp', _off_grid(msg)))
    for label, fn in extra:
        out.append((label, fn(msg, tab)))
    return out


def pose_variants(msg, rng, *, stamped):
    """Return ``[(label, bad message)]`` of a PoseStamped that a reader must drop."""
    out = []
    for label, fn in (
            ('nan x', lambda m: setattr(m.pose.position, 'x', math.nan)),
            ('inf y', lambda m: setattr(m.pose.position, 'y', math.inf)),
            ('-inf z', lambda m: setattr(m.pose.position, 'z', -math.inf)),
            ('nan orientation', lambda m: setattr(m.pose.orientation, 'w', math.nan)),
            ('quaternion norm 2', lambda m: setattr(m.pose.orientation, 'w',
                                                    m.pose.orientation.w + 1.0)),
            ('zero quaternion', lambda m: [setattr(m.pose.orientation, a, 0.0)
                                           for a in 'wxyz'])):
        m = _clone(msg)
        fn(m)
        out.append((label, m))
    out.append(('frame', _frame(msg)))
    if stamped:
        out.append(('off-grid stamp', _off_grid(msg)))
    return out


def path_variants(msg, rng):
    """Return ``[(label, bad message)]`` of a nav_msgs/Path that a reader must drop."""
    out = [('frame', _frame(msg))]
    m = _clone(msg)
    m.poses[rng.integers(len(m.poses))].pose.position.x = math.nan
    out.append(('nan pose', m))
    m = _clone(msg)
    m.poses = m.poses[:2]
    out.append(('two poses', m))
    return out


def variants(msg, rng, flags):
    if isinstance(msg, PointCloud2):
        return cloud_variants(msg, rng, stamped=flags.get('stamped', True),
                              sized=flags.get('sized', True), extra=flags.get('extra', ()))
    if isinstance(msg, PoseStamped):
        return pose_variants(msg, rng, stamped=flags.get('stamped', True))
    return path_variants(msg, rng)


def _negative(column):
    def fn(msg, tab):
        t = tab.copy()
        t[0, column] = -abs(t[0, column]) - 1.0
        return _with_table(msg, t)
    return fn


# -- the diagnostics ----------------------------------------------------------------------

def drop_counts(h, node):
    """Return ``{team-relative topic: dropped count}`` from the node's newest status."""
    st = h.status(node)
    out = {}
    if st is None:
        return out
    rel_ns = node.get_namespace()[len(h.team):].strip('/')
    for kv in st.values:
        if not (kv.key.startswith('dropped[') and kv.key.endswith(']')):
            continue
        topic = kv.key[len('dropped['):-1]
        if topic.startswith(h.team + '/'):
            topic = topic[len(h.team) + 1:]
        elif rel_ns:
            topic = f'{rel_ns}/{topic}'
        out[topic] = int(kv.value.split(':')[0])
    return out


# -- the lock-step cases --------------------------------------------------------------------

def cloud(k, **columns):
    return cv.cloud_to_msg(columns, stamp=stamp(k))


def _adaptation_inputs(k):
    return [
        ('robot1/measurement', cloud(k, x=[0.3 + 0.01 * k], y=[0.6], phi=[7.0 + k]), {}),
        ('robot1/adaptation_b', basis_cloud(k, np.array([0.5, -0.2, 0.0, 0.1]) * (k + 1),
                                            'b', CENTRES), {}),
        ('robot1/lap_status', cloud(k, done=[0.0], hold=[0.0]), {}),
        ('robot2/estimate', basis_cloud(k, [1.0, 0.0, 2.0 + k, 0.5], 'a_hat', CENTRES),
         {'extra': [('negative estimate', _negative(2))]}),
        ('robot2/mocap/pose', cv.pose_to_msg([0.4, 0.5 + 0.01 * k], stamp=stamp(k)),
         {'stamped': False}),
    ]


def _pc_inputs(k):
    # The lap_status only give the phase: read until shaping begins (here at step 0).
    return [
        ('robot1/progress/planning', progress_msg(k, 0, target=1), {}),
        *([(f'robot{j}/lap_status', cv.cloud_to_msg({'done': [1.0], 'hold': [1000.0]},
                                                    stamp=stamp(k)), {}) for j in (1, 2)]
          if k == 0 else []),
        ('robot2/waypoints', cv.waypoints_to_msg(HIGH, stamp=stamp(k)), {'sized': False}),
        ('robot1/estimate/planning', basis_cloud(k, [5.0, 1.0, 0.0, 8.0 + k], 'a_hat', CENTRES),
         {'extra': [('negative estimate', _negative(2))]}),
        ('robot1/speed_profile', cloud(k, x=PATH1[:, 0], y=PATH1[:, 1],
                                       speed=[2.0, 2.5, 3.0, 2.0]), {}),
    ]


def _persistent_inputs(k):
    return [
        ('robot1/waypoints', cv.waypoints_to_msg(PATH1 * (1 - 0.01 * k), stamp=stamp(k)), {}),
        ('robot1/estimate/planning', basis_cloud(k, [5.0, 5.0, 5.0 + k, 5.0], 'a_hat', CENTRES),
         {'extra': [('negative estimate', _negative(2))]}),
    ]


def _arbiter_inputs(k):
    out = []
    for j, p in ((1, LOW), (2, HIGH)):
        out += [
            (f'robot{j}/progress', progress_msg(k, 0, target=1, xy=p[0]), {}),
            # The arbiter has no parameter that fixes the paths' sizes.
            (f'robot{j}/waypoints', cv.waypoints_to_msg(p, stamp=stamp(k)), {'sized': False}),
            (f'robot{j}/move_request', cloud(k, x=p[:, 0], y=p[:, 1], ux=np.zeros(4),
                                             uy=np.zeros(4)), {}),
        ]
    return out


def _agent_inputs(k):
    return [
        ('robot1/progress', progress_msg(k, 0, target=1, xy=LOW[0] + [0.01 * k, 0.0]), {}),
        ('robot1/speed_profile', cloud(k, x=LOW[:, 0], y=LOW[:, 1], speed=[0.5, 0.6, 0.7, 0.8]),
         {'extra': [('negative speed', _negative(2))]}),
    ]


def _follower_inputs(k):
    grant_too_long = (lambda msg, tab: _with_table(msg, tab * 0 + 2 * DT))
    return [
        ('robot1/waypoints', cv.waypoints_to_msg(LOW * (1 + 0.01 * k), stamp=stamp(k + 1)),
         {'stamped': True}),
        ('robot1/speed_profile', cloud(k, x=LOW[:, 0], y=LOW[:, 1],
                                       speed=[30.0, 20.0, 30.0, 25.0]),
         {'extra': [('negative speed', _negative(2))]}),
        ('robot1/grant', cloud(k, flight_s=[DT * (1 - 0.2 * k)]),
         {'extra': [('grant longer than dt', grant_too_long)]}),
        # Last: the mavlink backend advances only on a fresh mocap pose.
        ('robot1/mocap/pose', cv.pose_to_msg([0.1, 0.1, 1.0], stamp=stamp(k)),
         {'stamped': False}),
    ]


def _environment_inputs(k):
    p = [0.3 + 0.05 * k, 0.4]
    return [
        ('robot1/mocap/pose', cv.pose_to_msg(p, stamp=stamp(k)), {'stamped': False}),
        ('robot1/vehicle/pose', cv.pose_to_msg(p, stamp=stamp(k)), {}),
    ]


def _mocap_inputs(k):
    return [('robot1/vehicle/pose', cv.pose_to_msg([0.1 * k, 0.2, 1.0], 0.3, stamp=stamp(k)),
             {'stamped': False})]


POIS = np.array([[0.3, 0.4], [0.7, 0.6]])


def _mission_inputs(k):
    # Progress first: the mission subscribes to paths and estimates once it knows the
    # final step. It has no parameter that fixes the sizes of paths, estimates or POIs.
    unsized = {'sized': False}
    out = [(f'robot{j}/progress', progress_msg(k, 0), {}) for j in (1, 2)]
    for j, p in ((1, LOW), (2, HIGH)):
        out += [
            (f'robot{j}/vehicle/pose', cv.pose_to_msg(p[k % 4], stamp=stamp(k)), {}),
            (f'robot{j}/speed_profile', cloud(k, x=p[:, 0], y=p[:, 1], speed=[1.0] * 4,
                                              S_hat=[2.0 + j] * 4), unsized),
            (f'robot{j}/waypoints', cv.waypoints_to_msg(p, stamp=stamp(k)), unsized),
            (f'robot{j}/estimate', cloud(k, x=CENTRES[:, 0], y=CENTRES[:, 1],
                                         a_hat=[1.0 * j] * 4), unsized),
        ]
    out.append(('accumulation', cloud(k, x=POIS[:, 0], y=POIS[:, 1], phi=[1.0, 2.0],
                                      Z=[0.1 * k, 0.2 * k]), unsized))
    return out


def _bytes(msg):
    return (cv.from_stamp(msg.header.stamp), bytes(msg.data))


def _pose_key(msg):
    p, q = msg.pose.position, msg.pose.orientation
    return (cv.from_stamp(msg.header.stamp), p.x, p.y, p.z, q.w, q.x, q.y, q.z)


def _summary(node):
    return {k: v for k, v in node.summary.items() if k != 'wall_time_s'}


PERSISTENT_PARAMS = {'pois': POIS.ravel().tolist(), 'rho': [0.1], 'c': [50.0],
                     'v_min': [0.2], 'v_max': [2.0]}

#: name -> (node class, namespace, parameters, inputs(k), steps, outputs, done, final).
#: outputs: [(topic, type, qos, key of a message)]; done(outs, node) says the run is over.
CASES = {
    'adaptation': (
        AdaptationNode, 'robot1', dict(**BASIS, robot=1, n_robots=2, gamma=50.0,
                                       Gamma=[1.0, 2.0, 0.5, 1.0], w=3.0, zeta=2.0,
                                       D_max=5.0, l_const=0.0, a_hat_init=[0.1] * 4),
        _adaptation_inputs, 3, [('robot1/estimate', PointCloud2, STATE, _bytes)],
        lambda outs, node: {1, 2, 3} <= set(steps_of(outs[0])), None),
    'path_controller': (
        PathControllerNode, 'robot1', dict(**BASIS, robot=1, n_robots=2,
                                           initial_path=PATH1.ravel().tolist(),
                                           resolution=20, learning_laps=0, shaping_steps=3,
                                           use_speed_profile=True, K=20.0, W_s=30.0,
                                           W_n=2.0, speed=2.0),
        _pc_inputs, 3, [('robot1/waypoints', PointCloud2, STATE, _bytes),
                        ('robot1/adaptation_b', PointCloud2, STATE, _bytes)],
        lambda outs, node: {1, 2, 3} <= set(steps_of(outs[0])), None),
    'persistent': (
        PersistentNode, 'robot1', dict(**BASIS, robot=1, n_robots=1,
                                       initial_path=PATH1.ravel().tolist(), guard=False,
                                       **PERSISTENT_PARAMS),
        _persistent_inputs, 3, [('robot1/speed_profile', PointCloud2, STATE, _bytes),
                                ('robot1/margin_gradient', PointCloud2, STATE, _bytes)],
        lambda outs, node: {0, 1, 2} <= set(steps_of(outs[0])), None),
    'collision_arbiter': (
        # Its progress stands still against its grants: no look-ahead (which predicts
        # the followers' flight and stops the node when a progress is not that).
        CollisionArbiterNode, '', {'n_robots': 2, 'safety_radius': [0.05, 0.05],
                                   'speed_bound': [1.0, 1.0], 'speeds': [1.0, 1.0],
                                   'learning_laps': 0, 'shaping_steps': 2,
                                   'look_ahead': 0},
        _arbiter_inputs, 4, [('robot1/grant', PointCloud2, STATE, _bytes),
                             ('robot2/grant', PointCloud2, STATE, _bytes),
                             ('robot1/move_reply', PointCloud2, STATE, _bytes)],
        lambda outs, node: {0, 1, 2} <= set(steps_of(outs[1])), None),
    'arbiter_agent': (
        ArbiterAgentNode, 'robot1', {'robot': 1, 'n_robots': 2,
                                     'paths': np.concatenate([LOW, HIGH]).ravel().tolist(),
                                     'path_sizes': [4, 4], 'starts': [0, 0],
                                     'safety_radius': [0.05, 0.05], 'speed_bound': 1.0,
                                     'use_speed_profile': True},
        # One step: the agent starts at the newest progress of its first settle_s (a
        # restart's history comes in a burst), and a harness that sends three steps at
        # once looks like one.
        _agent_inputs, 1, [('robot1/grant', PointCloud2, STATE, _bytes)],
        lambda outs, node: steps_of(outs[0]) == [0], None),
    'follower': (
        FollowerNode, 'robot1', {'robot': 1, 'n_robots': 1,
                                 'initial_path': LOW.ravel().tolist(),
                                 'use_speed_profile': True, 'use_arbiter': True,
                                 'backend': 'mavlink', 'pose_timeout_s': 30.0,
                                 'wait_engaged': False, 'max_catchup': 0.0},
        _follower_inputs, 3, [('robot1/progress', PointCloud2, STATE, _bytes)],
        lambda outs, node: {1, 2, 3} <= set(steps_of(outs[0])), None),
    'environment': (
        EnvironmentNode, '', dict(**BASIS, n_robots=1, a_true=[10.0, 0.0, 5.0, 2.0],
                                  persistent=True, pois=POIS.ravel().tolist(), rho=[0.1],
                                  c=[50.0]),
        _environment_inputs, 3, [('robot1/measurement', PointCloud2, STATE, _bytes),
                                 ('accumulation', PointCloud2, STATE, _bytes)],
        lambda outs, node: len(outs[0]) >= 3 and {1, 2, 3} <= set(steps_of(outs[1])), None),
    'mocap': (
        MocapNode, '', {'n_robots': 1}, _mocap_inputs, 3,
        [('robot1/mocap/pose', PoseStamped, STATE, _pose_key)],
        lambda outs, node: len(outs[0]) >= 3, None),
    'mission': (
        MissionNode, '', {'n_robots': 2, 'learning_laps': 0, 'shaping_steps': 2,
                          'persistent': True, 'rho': [0.1, 0.1], 'c': [50.0, 50.0],
                          'safety_radii': [0.05]},
        _mission_inputs, 3, [], lambda outs, node: node.finished.done(), _summary),
}


def run_case(h, name, rng=None):
    """
    Run one case; with ``rng``, a burst of bad variants precedes every good message.

    Returns the outputs (keys of messages, per output topic), the final value and the node.
    """
    cls, ns, params, inputs, steps, outputs, done, final = CASES[name]
    node = h.start(cls, ns, diagnostics_period_s=0.05, log_throttle_s=60.0, **params)
    outs = [h.sub(typ, topic, qos) for topic, typ, qos, _ in outputs]
    pubs = {}
    expected = {}
    labels = {}
    for k in range(steps):
        for topic, msg, flags in inputs(k):
            if topic not in pubs:
                pubs[topic] = h.pub(type(msg), topic, STATE)
            bad = [] if rng is None else list(variants(msg, rng, flags))
            if bad:
                for label, m in bad:
                    pubs[topic].publish(m)
                expected[topic] = expected.get(topic, 0) + len(bad)
                labels.setdefault(topic, []).extend(label for label, _ in bad)
                ok = h.wait(lambda: drop_counts(h, node).get(topic, 0) >= expected[topic],
                            timeout=5.0)
                assert ok, (f'{name}: {topic}: {drop_counts(h, node).get(topic, 0)} of '
                            f'{expected[topic]} bad messages counted ({labels[topic]})')
            pubs[topic].publish(msg)
    assert h.wait(lambda: done(outs, node), timeout=10.0), \
        f'{name}: no output'
    h.spin_for(0.1)        # let any late output (there must be none) arrive
    if rng is not None:
        assert h.wait(lambda: drop_counts(h, node) == expected, timeout=2.0), \
            (name, drop_counts(h, node), expected)
    keys = [[key(m) for m in out] for out, (_, _, _, key) in zip(outs, outputs)]
    return keys, (final(node) if final else None), node


_REFERENCES = {}


def reference(name):
    """Return the outputs and final value of a case fed only good messages (cached)."""
    if name not in _REFERENCES:
        h = Harness()
        try:
            _REFERENCES[name] = run_case(h, name)[:2]
        finally:
            h.close()
    return _REFERENCES[name]


@pytest.mark.parametrize('name', sorted(CASES))
def test_bad_messages_are_dropped_counted_and_change_nothing(name):
    reference_out, ref_final = reference(name)
    fuzz_h = Harness()
    try:
        got, got_final, node = run_case(fuzz_h, name, np.random.default_rng([8, 3, len(name)]))
        assert got == reference_out, f'{name}: an output differs from the reference'
        assert got_final == ref_final
        # Still alive: the diagnostics keep coming after the bursts.
        fuzz_h.diag.clear()
        assert fuzz_h.wait(lambda: fuzz_h.status(node) is not None), name
    finally:
        fuzz_h.close()


# -- drop-only topics: the guard and collision protocol inputs -----------------------------

def test_guard_and_collision_inputs_of_the_path_controller_are_dropped(h):
    node = h.start(PathControllerNode, 'robot1', **BASIS, robot=1, n_robots=1,
                   initial_path=PATH1.ravel().tolist(), learning_laps=0, persistent=True,
                   guard=True, collision=True, pois=POIS.ravel().tolist(),
                   diagnostics_period_s=0.05, log_throttle_s=60.0)
    rng = np.random.default_rng(83)
    n = len(PATH1)
    good = {
        'robot1/move_reply': cloud(0, stopped=np.zeros(n)),
        'robot1/guard': cloud(0, x=POIS[:, 0], y=POIS[:, 1], round=[0.0, 0.0],
                              bad=[0.0, 0.0], active=[0.0, 0.0], moving=[1.0, 1.0],
                              stopped=[1.0, 1.0]),
        'robot1/margin_gradient': cloud(0, x=PATH1[:, 0], y=PATH1[:, 1], dS_dx=np.ones(n),
                                        dS_dy=np.ones(n)),
    }
    expected = {}
    # The proposals are not among its inputs: the verdicts carry the team's flags.
    assert not [t for t, _ in node._inputs if t.endswith('proposal')]
    for topic, msg in good.items():
        bad = list(variants(msg, rng, {'sized': True}))
        pub = h.pub(PointCloud2, topic)
        for _, m in bad:
            pub.publish(m)
        expected[topic] = len(bad)
        assert h.wait(lambda: drop_counts(h, node).get(topic, 0) >= expected[topic],
                      timeout=5.0), (topic, drop_counts(h, node))
    h.spin_for(0.1)
    assert drop_counts(h, node) == expected
    paths = h.sub(PointCloud2, 'robot1/waypoints')
    assert h.wait(lambda: paths) and steps_of(paths) == [0]      # nothing moved


def test_guard_proposals_of_the_persistent_node_are_dropped(h):
    node = h.start(PersistentNode, 'robot1', **BASIS, robot=1, n_robots=1,
                   initial_path=PATH1.ravel().tolist(), guard=True,
                   diagnostics_period_s=0.05, log_throttle_s=60.0, **PERSISTENT_PARAMS)
    guard = h.sub(PointCloud2, 'robot1/guard')
    n = len(PATH1)
    msg = cloud(0, x=PATH1[:, 0], y=PATH1[:, 1], round=np.zeros(n), moving=np.ones(n),
                stopped=np.ones(n))
    half = (lambda msg, tab: _with_table(msg, tab + [[0.0, 0.0, 0.5, 0.0, 0.0]]))
    extra = [('negative round', _negative(2)), ('half round', half)]
    bad = list(variants(msg, np.random.default_rng(84), {'extra': extra}))
    pub = h.pub(PointCloud2, 'robot1/proposal')
    for _, m in bad:
        pub.publish(m)
    assert h.wait(lambda: drop_counts(h, node).get('robot1/proposal', 0) == len(bad),
                  timeout=5.0), drop_counts(h, node)
    assert not guard                                        # no verdict on a bad proposal
    pub.publish(msg)
    assert h.wait(lambda: guard)                            # a good one is answered


def _persistent_pair(*, with_bad):
    """
    Run robot 1's persistent node of a team of 2 over steps 0 and 1 and one guard round.

    ``with_bad``: robot 2's proposal (and a copy of one point more) arrive before any path
    of robot 2, and a path of robot 2 of one point more precedes its good path of step 1.
    Returns the guard verdicts and profiles (stamp, bytes) and the drop counts.
    """
    params = dict(**BASIS, robot=1, n_robots=2, initial_path=PATH1.ravel().tolist(),
                  guard=True, pois=POIS.ravel().tolist(), rho=[0.1, 0.1], c=[50.0, 50.0],
                  v_min=[0.2, 0.2], v_max=[2.0, 2.0])
    h = Harness()
    try:
        node = h.start(PersistentNode, 'robot1', diagnostics_period_s=0.05,
                       log_throttle_s=60.0, **params)
        guard = h.sub(PointCloud2, 'robot1/guard')
        profiles = h.sub(PointCloud2, 'robot1/speed_profile')
        pub = {t: h.pub(PointCloud2, t) for t in ('robot1/waypoints', 'robot2/waypoints',
                                                  'robot1/estimate/planning', 'robot1/proposal',
                                                  'robot2/proposal')}
        n = len(HIGH)

        def proposal(path):
            return cloud(0, x=path[:, 0], y=path[:, 1], round=np.zeros(len(path)),
                         moving=np.ones(len(path)), stopped=np.ones(len(path)))
        moved2 = HIGH + [[0.02, -0.02]] * n
        if with_bad:
            pub['robot2/proposal'].publish(proposal(np.vstack([moved2, moved2[-1:]])))
            pub['robot2/proposal'].publish(proposal(moved2))
            assert h.wait(lambda: len(node.sizes_of.early.get(2, [])) == 2, timeout=5.0)
            assert not guard and not drop_counts(h, node)
        for k in (0, 1):
            pub['robot1/waypoints'].publish(cv.waypoints_to_msg(PATH1, stamp=stamp(k)))
            if with_bad and k == 1:
                five = np.vstack([HIGH, [[0.95, 0.7]]])        # a valid path, one point more
                pub['robot2/waypoints'].publish(cv.waypoints_to_msg(five, stamp=stamp(k)))
            pub['robot2/waypoints'].publish(cv.waypoints_to_msg(HIGH, stamp=stamp(k)))
            pub['robot1/estimate/planning'].publish(
                basis_cloud(k, [5.0, 5.0, 5.0 + k, 5.0], 'a_hat', CENTRES))
            assert h.wait(lambda: k in steps_of(profiles), timeout=5.0), k
            if k == 0:
                if not with_bad:
                    pub['robot2/proposal'].publish(proposal(moved2))
                pub['robot1/proposal'].publish(proposal(PATH1 + [[0.01, 0.01]] * n))
                assert h.wait(lambda: guard, timeout=5.0)
        h.spin_for(0.1)
        want = {'robot2/proposal': 1, 'robot2/waypoints': 1} if with_bad else {}
        assert h.wait(lambda: drop_counts(h, node) == want, timeout=2.0), drop_counts(h, node)
        assert not node.sizes_of.early
        return [_bytes(m) for m in guard], [_bytes(m) for m in profiles]
    finally:
        h.close()


def test_persistent_checks_early_proposals_and_later_paths_against_the_first_path():
    # A proposal of another robot ahead of any path of it is held, then checked against
    # that path's size; a later path of another size is dropped. The verdict and the
    # profiles are those of a run fed only the good messages in the usual order.
    got = _persistent_pair(with_bad=True)
    ref = _persistent_pair(with_bad=False)
    assert len(ref[0]) == 1 and len(ref[1]) == 2
    assert got == ref


def test_the_arbiter_checks_early_requests_and_later_paths_against_the_first_path():
    # A move_request that comes before any path of its robot has no size to be checked
    # against: it is held, then checked once the path fixes the size. A later path of
    # another size is dropped. Either way the grants and replies are the reference's.
    reference_out, _ = reference('collision_arbiter')
    cls, ns, params, inputs, steps, outputs, done, _ = CASES['collision_arbiter']
    h = Harness()
    try:
        node = h.start(cls, ns, diagnostics_period_s=0.05, log_throttle_s=60.0, **params)
        outs = [h.sub(typ, topic, qos) for topic, typ, qos, _ in outputs]
        pubs = {}

        def publish(topic, msg):
            if topic not in pubs:
                pubs[topic] = h.pub(type(msg), topic, STATE)
            pubs[topic].publish(msg)

        for k in range(steps):
            msgs = inputs(k)
            if k == 0:
                req = next(m for t, m, _ in msgs if t == 'robot2/move_request')
                tab = _table(req)
                publish('robot2/move_request', _with_table(req, np.vstack([tab, tab[-1:]])))
                publish('robot2/move_request', req)
                assert h.wait(lambda: len(node.sizes_of.early.get(2, [])) == 2, timeout=5.0)
                assert drop_counts(h, node).get('robot2/move_request', 0) == 0
            if k == 1:
                five = np.vstack([LOW, [[0.2, 0.02]]])        # a valid path, one point more
                publish('robot1/waypoints', cv.waypoints_to_msg(five, stamp=stamp(k)))
            for topic, msg, _ in msgs:
                publish(topic, msg)
        assert h.wait(lambda: done(outs, node), timeout=10.0)
        h.spin_for(0.1)
        want = {'robot2/move_request': 1, 'robot1/waypoints': 1}
        assert h.wait(lambda: drop_counts(h, node) == want, timeout=2.0), drop_counts(h, node)
        assert not node.sizes_of.early
        assert [[key(m) for m in out] for out, (*_, key) in zip(outs, outputs)] == reference_out
    finally:
        h.close()


# -- markers: the newest message of each topic, converted at the marker rate ----------------

def test_markers_drop_bad_inputs_and_draw_nothing_from_them(h):
    node = h.start(MarkersNode, n_robots=1, period_s=0.05, persistent=True, collision=True,
                   rho=[0.1], diagnostics_period_s=0.05, log_throttle_s=60.0)
    arrays = h.sub(MarkerArray, 'markers', SENSOR)
    rng = np.random.default_rng(85)
    good = {
        'robot1/path': (Path, cv.path_to_msg(LOW, stamp=stamp(0)), 'paths', {}),
        'robot1/mocap/pose': (PoseStamped, cv.pose_to_msg([0.2, 0.3, 1.0], stamp=stamp(0)),
                              'vehicles', {'stamped': False}),
        'accumulation': (PointCloud2, cloud(0, x=POIS[:, 0], y=POIS[:, 1], Z=[1.0, 2.0]),
                         'pois', {'stamped': False, 'sized': False,
                                  'extra': [('negative Z', _negative(2))]}),
        'zones': (PointCloud2, cloud(0, x=[0.1, 0.2], y=[0.1, 0.1], robot=[1.0, 1.0],
                                     zone=[0.0, 0.0]), 'zones',
                  {'stamped': False, 'sized': False}),
    }

    def drawn(pub, m, ns):
        # Best effort: publish again until a marker array drawn after it shows it.
        pub.publish(m)
        return bool(arrays) and ns in {mk.ns for mk in arrays[-1].markers}

    for topic, (typ, msg, ns, flags) in good.items():
        pub = h.pub(typ, topic, LATCHED if topic == 'zones' else SENSOR)  # as published
        bad = [(label, m) for label, m in variants(msg, rng, flags)
               if not (topic == 'zones' and label == 'no points')]   # no zones: valid
        for label, m in bad:
            assert h.wait(lambda: drawn(pub, msg, ns), timeout=5.0), topic   # the good one
            count = drop_counts(h, node).get(topic, 0)

            def dropped():
                pub.publish(m)
                return drop_counts(h, node).get(topic, 0) > count
            assert h.wait(dropped, timeout=5.0), (topic, label)
            # The bad message replaced the good one and was dropped: the markers built
            # from then on draw nothing of that topic (not the old value either).
            before = len(arrays)
            assert h.wait(lambda: len(arrays) > before, timeout=5.0)
            assert ns not in {mk.ns for mk in arrays[-1].markers}, (topic, label)
    finite = [v for mk in arrays[-1].markers for p in mk.points for v in (p.x, p.y, p.z)]
    assert np.all(np.isfinite(finite))


def test_markers_outlive_bytes_that_do_not_deserialise_and_a_failed_drawing(h, monkeypatch):
    # Neither can come from a well-typed publisher, so they are put in place directly:
    # raw bytes that are not a PointCloud2 (rclpy raises RuntimeError, not ValueError),
    # and a drawing that raises. Each is one drop of its topic; the timer goes on and
    # the other topics are drawn.
    node = h.start(MarkersNode, n_robots=1, period_s=0.05, persistent=True, collision=True,
                   rho=[0.1], diagnostics_period_s=0.05, log_throttle_s=60.0)
    arrays = h.sub(MarkerArray, 'markers', SENSOR)
    pose = h.pub(PoseStamped, 'robot1/mocap/pose', SENSOR)
    acc = h.pub(PointCloud2, 'accumulation', SENSOR)

    def drawn(ns):
        pose.publish(cv.pose_to_msg([0.2, 0.3, 1.0], stamp=stamp(0)))
        acc.publish(cloud(0, x=POIS[:, 0], y=POIS[:, 1], Z=[1.0, 2.0]))
        return bool(arrays) and ns <= {mk.ns for mk in arrays[-1].markers}
    assert h.wait(lambda: drawn({'vehicles', 'pois'}), timeout=5.0)
    h.spin_for(0.2)                                 # nothing more in flight
    node.raw['accumulation'] = b'\x00\x01\x00\x00\xff\xff\xff\xff'
    assert h.wait(lambda: drop_counts(h, node).get('accumulation') == 1, timeout=5.0)

    def broken(*args):
        raise ZeroDivisionError('a drawing bug')
    monkeypatch.setattr(node, '_pois', broken)
    assert h.wait(lambda: drawn({'vehicles'}) and drop_counts(h, node).get('accumulation') == 2,
                  timeout=5.0), drop_counts(h, node)
    before = len(arrays)
    h.spin_for(0.2)                                 # the timer is still running
    assert len(arrays) > before
    assert 'pois' not in {mk.ns for mk in arrays[-1].markers}
    assert {'vehicles', 'footprints', 'region'} <= {mk.ns for mk in arrays[-1].markers}
    assert 'ZeroDivisionError' in node.drops['accumulation'][1]


def test_a_message_that_slipped_through_would_change_the_output(h, monkeypatch):
    # The premise of the differential check: a lock-step node keeps the first message
    # of a step, so an accepted message ahead of the good one changes what it publishes.
    def inputs(k):
        first = cloud(k, x=[0.3 + 0.01 * k], y=[0.6], phi=[9.0 + k])   # valid, different
        return [('robot1/measurement', first, {})] + _adaptation_inputs(k)
    monkeypatch.setitem(CASES, 'slipped', CASES['adaptation'][:3] + (inputs,)
                        + CASES['adaptation'][4:])
    got = run_case(h, 'slipped')[0]
    ref = reference('adaptation')[0]
    assert got[0][0] == ref[0][0]                # step 0: the initial estimate
    assert got[0][1:] != ref[0][1:]              # every later step differs
