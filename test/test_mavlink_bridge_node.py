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

"""The mavlink_bridge ROS node against a real-time SimVehicle (loopback, one process)."""

import itertools
import math
import os
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from infopath_ros.core.errors import ConfigError
from infopath_ros.nodes.mavlink_bridge_node import MavlinkBridgeNode
from infopath_ros.ros import conversions as cv
from infopath_ros.ros.qos import COMMAND, LATCHED, SENSOR
from infopath_ros.sitl import SimVehicle
from nav_msgs.msg import Odometry
import pytest
import rclpy
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_msgs.msg import Bool

_ids = itertools.count()
# Apart from test_mavlink_bridge (200..254) and test_sitl_vehicle (20..199).
_INST = 160 + (os.getpid() * 7) % 30


@pytest.fixture(scope='module', autouse=True)
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


def _spin_until(ex, pred, timeout_s):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        ex.spin_once(timeout_sec=0.01)
    return bool(pred())


def test_bridge_node_engages_publishes_odometry_and_reports_link_loss():
    team = f'/bn{next(_ids)}_{os.getpid()}'
    inst = _INST + next(_ids)
    port = 25000 + (os.getpid() * 11 + inst) % 20000
    v = SimVehicle(inst, lockstep=False, gcs=False, api_remote_port=port)
    node = MavlinkBridgeNode(namespace=f'{team}/robot1', parameter_overrides=[
        Parameter('url', value=f'udpin:127.0.0.1:{port}'),
        Parameter('target_sysid', value=inst + 1), Parameter('altitude_m', value=1.2),
        Parameter('scale', value=2.0), Parameter('diagnostics_period_s', value=0.1)])
    h = rclpy.create_node(f'h{inst}', namespace=team)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    ex.add_node(h)
    links, odoms, diags = [], [], []
    h.create_subscription(Bool, 'robot1/link_ok', lambda m: links.append(m.data), LATCHED)
    h.create_subscription(Odometry, 'robot1/vehicle/odometry', odoms.append, SENSOR)
    h.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diags.extend(
        s for s in m.status if s.name == f'infopath: {node.get_fully_qualified_name()}'),
        LATCHED)
    pub = h.create_publisher(PoseStamped, 'robot1/setpoint', COMMAND)
    h.create_timer(0.02, lambda: pub.publish(cv.pose_to_msg(
        [0.5, 0.25], math.pi / 2, stamp=h.get_clock().now().to_msg(), z=1.0)))
    try:
        v.start()
        assert _spin_until(ex, lambda: links and links[-1], 3.0), links
        assert _spin_until(ex, lambda: node.link.offboard_engaged, 8.0), node.link.events
        # Climb to 1.2 m over the map point (0.5, 0.25) scaled by 2 m per unit.
        assert _spin_until(ex, lambda: abs(v.true_pose_enu()[0][2] - 1.2) < 0.05, 8.0)
        assert _spin_until(ex, lambda: abs(v.true_pose_enu()[0][0] - 1.0) < 0.05, 5.0)
        o = odoms[-1]
        assert o.header.frame_id == 'map' and o.child_frame_id == 'robot1/base_link'
        p = v.true_pose_enu()[0]
        assert abs(o.pose.pose.position.x - p[0] / 2) < 0.05
        assert abs(o.pose.pose.position.y - p[1] / 2) < 0.05
        assert abs(o.pose.pose.position.z - p[2]) < 0.05
        # Heading pi/2 ENU: q = (cos pi/4, 0, 0, sin pi/4).
        q = o.pose.pose.orientation
        assert abs(abs(q.w) - math.cos(math.pi / 4)) < 0.05 and abs(q.z) > 0.65
        assert _spin_until(ex, lambda: diags and diags[-1].level == DiagnosticStatus.OK, 2.0)
        keys = {kv.key: kv.value for kv in diags[-1].values}
        assert keys['armed'] == 'True' and keys['mode'] == 'OFFBOARD' and 'battery' in keys
        # The vehicle stops: link lost within link_timeout_s (1 s) of the last heartbeat.
        v.stop()
        t_stop = time.monotonic()
        assert _spin_until(ex, lambda: links[-1] is False, 2.5)
        assert time.monotonic() - t_stop <= 1.0 + 0.3
        assert _spin_until(ex, lambda: diags[-1].level == DiagnosticStatus.ERROR, 1.0)
        v.start()
        assert _spin_until(ex, lambda: links[-1] is True, 3.0)
        assert _spin_until(ex, lambda: node.link.offboard_engaged, 8.0), node.link.events
    finally:
        v.close()
        ex.remove_node(node)
        node.destroy_node()
        h.destroy_node()


@pytest.mark.parametrize('name,value', [('url', 'tcp:localhost:1'), ('setpoint_rate_hz', 5.0),
                                        ('mocap_rate_hz', 100.0),
                                        ('signing_key_file', '/nonexistent/key')])
def test_bridge_node_refuses_bad_parameters(name, value):
    # Ranges are refused by rclpy at declaration, checks by the node (ConfigError).
    with pytest.raises((ConfigError, InvalidParameterValueException), match=name):
        MavlinkBridgeNode(namespace=f'/bad{next(_ids)}',
                          parameter_overrides=[Parameter(name, value=value),
                                               Parameter('url', value='udpin:127.0.0.1:0')]
                          if name != 'url' else [Parameter(name, value=value)])


def test_polled_subscriptions_wait_for_the_loop_keep_order_remaps_and_validation():
    # The bridge's inputs are polled (InfopathNode.subscribe(polled=True)): no callback
    # runs until the node's loop calls take_polled, which then hands every message over
    # in arrival order through the same validation, under this node's remapped name.
    from infopath_ros.ros.node import InfopathNode

    team = f'/bp{next(_ids)}_{os.getpid()}'
    node = InfopathNode('polled_probe', (), namespace=f'{team}/robot1',
                        cli_args=['--ros-args', '-r', 'pose_in:=renamed'])
    h = rclpy.create_node(f'hp{next(_ids)}', namespace=team)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    ex.add_node(h)
    got = []
    sub = node.subscribe(PoseStamped, 'pose_in', COMMAND,
                         lambda m: float(cv.pose_from_msg(m)[0][0]),
                         lambda m, x: got.append(x), polled=True)
    pub = h.create_publisher(PoseStamped, 'robot1/renamed', COMMAND)
    try:
        assert sub.topic_name == f'{team}/robot1/renamed'
        assert sub not in list(node.subscriptions)   # nothing the executor wakes for
        assert _spin_until(ex, lambda: not node.unmatched_inputs(), 10.0)
        stamp = h.get_clock().now().to_msg()
        for x in (0.0, 1.0, math.nan, 3.0, 4.0):
            m = cv.pose_to_msg([0.0, 0.0], 0.0, stamp=stamp)
            m.pose.position.x = x
            pub.publish(m)
        _spin_until(ex, lambda: False, 0.3)
        assert got == []                           # waiting for the loop
        assert _spin_until(ex, lambda: node.take_polled() >= 0 and len(got) == 4
                           and 'pose_in' in node.drops, 5.0)
        assert got == [0.0, 1.0, 3.0, 4.0]
        assert node.drops['pose_in'][0] == 1 and 'finite' in node.drops['pose_in'][1]
        assert node.take_polled() == 0
    finally:
        ex.shutdown()
        node.destroy_node()
        h.destroy_node()
