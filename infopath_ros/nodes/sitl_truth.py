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
The ``sitl`` process of ``--backend mavlink``: N simulated PX4 vehicles and their true poses.

Runs the vehicles (:class:`~infopath_ros.sitl.SimVehicle`, instances
``first .. first + N - 1``, real time, one thread of a child process of their own,
:mod:`~infopath_ros.sitl.fleet_process`) and the ``sitl_truth`` node, which samples each
vehicle's true pose (ENU, frame ``map``: xy in scenario units = metres / ``scale``, z in
metres, yaw-only orientation) when the follower's ``setpoint`` of step ``k`` arrives
(the setpoints are taken every 10 ms, one step of the control rate:
:class:`~infopath_ros.ros.polled.PolledSubscriptions`),
with its stamp, as the kinematic follower publishes its pose with its setpoint: the lock
step stays paced by the followers and every node finds the pose of every step. It
publishes

* ``robot<r>/mocap/pose`` (PoseStamped, SENSOR): the simulated mocap of the vehicle,
  sampled by :class:`~infopath_ros.core.mocap.MocapModel` with the scenario's mocap
  settings (the ``mocap`` node's parameters ``rate_hz``, ``noise_std_m``,
  ``noise_std_yaw_rad``, ``latency_s``, ``seed``; the delay on the node clock, so with
  latency the launcher gives this node ``use_sim_time``), as a simulator's mocap plugin
  does.
  Why here and not in the ``mocap`` node: relaying the truth through a node of its own
  cost a publication and a delivery more per robot and step (2000 rclpy events a
  second at 10 robots; ``bench/bench_bridge.py``'s 10 vehicles + 10 bridges used 184 %
  of the 2 cores with the relay, 153-171 % without, in two runs each);
* ``robot<r>/vehicle/pose`` (PoseStamped, STATE): the truth itself, for the
  ``environment`` (the accumulation field), from the first time it has a subscriber on
  (nobody reads it in a bench of vehicles and bridges alone).

Every 0.1 s (steady clock) the newest step is republished with the current pose (step 0
before any setpoint), so a truth process that starts after the follower's first
setpoint (a volatile topic) still gives the follower the fresh ``mocap/pose`` it waits
for.
The mocap loop's statistics (``core.loops``: every robot's new step sampled, not the
republished ones) are logged when it stops, as every loop node's (``ros.node``).
The vehicles start on the ground under their robots' start points; each sends to its
bridge's port (``bridge_ports``). Fault injection: ``sitl/radio``
(std_msgs/Int32MultiArray ``[r, 0]`` / ``[r, 1]``, latched) cuts and restores robot
``r``'s vehicle link both ways. If the vehicles' process dies, so does this one (exit
code 1, logged), and the launcher reports it.

Usage: ``python -m infopath_ros.nodes.sitl_truth --ros-args --params-file F`` (or ``-p``):
ROS parameters as every node of the graph has (:data:`PARAMS`: ``first_instance``,
``scale``, ``start_xy``, ``bridge_ports``, ``epoch_s``, ``dt`` and the mocap's); a bad
one is logged as fatal, naming it and its value, and the process exits 1 before any
vehicle starts. Not a registry executable: ``graph.sitl`` starts it (``python -m``), and
there is no node class to compose (the vehicles' process is part of it).
"""

import json
import math
import sys
import time
from types import SimpleNamespace

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Int32MultiArray

from .mocap_node import PARAMS as MOCAP_PARAMS
from ..core.errors import ConfigError
from ..core.loops import LOOP_STATS, LoopTally
from ..core.mocap import MocapModel
from ..ros import conversions as cv
from ..ros.node import declare_params
from ..ros.parameters import COMMON_PARAMS, floats, Param
from ..ros.polled import PolledSubscriptions
from ..ros.qos import COMMAND, LATCHED, SENSOR, STATE
from ..ros.spin import DONE, spin, stop_process_on_signals
from ..sitl.fleet_process import FleetProcess

_MOCAP = ('rate_hz', 'noise_std_m', 'noise_std_yaw_rad', 'latency_s', 'seed')


def _ports(value):
    bad = [p for p in value if not 1 <= p <= 65535]
    return f'ports must be 1..65535, got {bad}' if bad else None


#: The node's parameters: the vehicles', the lock-step grid's, the mocap node's model.
PARAMS = tuple(p for p in COMMON_PARAMS if p.name in ('dt', 'epoch_s')) + (
    Param('first_instance', 0, 'PX4 instance of the first vehicle (sysid = instance + 1)',
          lo=0, hi=35000),
    Param('scale', 1.0, 'Vehicle metres per scenario unit in x and y', lo=0.0, lo_open=True,
          hi=1e4),
    Param('start_xy', [0.0, 0.0], "x, y of each vehicle's start point [scenario units]; it "
          'starts on the ground under it', check=floats(what='start_xy', even=True)),
    Param('bridge_ports', [14540], "UDP port of each vehicle's bridge on 127.0.0.1 (one per "
          'vehicle, with its start point)', check=_ports),
) + tuple(p for p in MOCAP_PARAMS if p.name in _MOCAP)


def read_settings(node):
    """
    Declare and check :data:`PARAMS` on ``node``; return ``(fleet, mocap model, values)``.

    ``fleet`` is what :class:`~infopath_ros.sitl.fleet_process.FleetProcess` reads
    (``first_instance``, ``scale``, ``start``, ``bridge_ports``).

    Raises
    ------
    ConfigError
        A bad parameter, named with its value (also a start point without its port).

    """
    c = declare_params(node, PARAMS)
    if len(c['start_xy']) != 2 * len(c['bridge_ports']):
        raise ConfigError(f'{node.get_fully_qualified_name()}.start_xy', c['start_xy'],
                          f'needs one x, y pair per bridge port ({len(c["bridge_ports"])})')
    try:
        mocap = MocapModel(len(c['bridge_ports']), **{k: c[k] for k in _MOCAP})
    except ConfigError as exc:
        raise ConfigError(f'{node.get_fully_qualified_name()}.{exc.key}', exc.value,
                          exc.reason) from None
    fleet = SimpleNamespace(first_instance=c['first_instance'], scale=c['scale'],
                            start=c['start_xy'], bridge_ports=c['bridge_ports'])
    return fleet, mocap, c


class TruthPublisher:
    """Publish the vehicles' true poses on the follower's steps (see the module docstring)."""

    def __init__(self, node, vehicles, *, scale, epoch_s, dt, republish_s=0.1, mocap=None,
                 poll_s=0.01):
        self.node = node
        self.vehicles = vehicles
        self.scale = float(scale)
        self.epoch_s = float(epoch_s)
        self.dt = float(dt)
        # Why raw: see conversions.PoseStampedCodec (1000 setpoints and poses a second at 10
        # robots, in the process the vehicles' real-time loop shared, measured with cProfile).
        self._codec = cv.PoseStampedCodec(cv.FRAME)
        # No QoS-event handlers: rclpy's default ones (incompatible QoS / type warnings)
        # are two waitables per entity that the executor re-adds to its wait set on every
        # wake, 40 of them at 10 robots, which cost more than the callbacks (cProfile).
        # Both ends of these topics take their QoS from ``infopath_ros.ros.qos``.
        quiet_pub = PublisherEventCallbacks(use_default_callbacks=False)
        quiet_sub = SubscriptionEventCallbacks(use_default_callbacks=False)
        self.pubs = [node.create_publisher(PoseStamped, f'robot{r}/vehicle/pose', STATE,
                                           event_callbacks=quiet_pub)
                     for r in range(1, len(vehicles) + 1)]
        self.mocap_pubs = [node.create_publisher(PoseStamped, f'robot{r}/mocap/pose', SENSOR,
                                                 event_callbacks=quiet_pub)
                           for r in range(1, len(vehicles) + 1)]
        self.mocap = MocapModel(len(vehicles)) if mocap is None else mocap
        self.truth_read = [False] * len(vehicles)   # vehicle/pose has had a subscriber
        self.last_stamp = [None] * len(vehicles)
        self.loop = LoopTally(streams=len(vehicles))
        # Polled every poll_s (PolledSubscriptions): one wake per 10 ms, as one robot's
        # setpoints cost before, instead of one per setpoint (1000 a second at 10 robots);
        # a pose goes out at most 10 ms later. Raw: only the stamp is read, and the pose
        # is sent serialized.
        self._polled = PolledSubscriptions(node)
        for r in range(len(vehicles)):
            self._polled.create(PoseStamped, f'robot{r + 1}/setpoint',
                                lambda m, r=r: self.on_setpoint(r, m), COMMAND,
                                event_callbacks=quiet_sub, raw=self._codec.ok)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        node.create_timer(float(poll_s), self._polled.take, clock=steady)
        node.create_timer(float(republish_s), self.republish, clock=steady)
        if self.mocap.latency_s > 0:
            # The delay is on the node clock (simulated time with use_sim_time).
            node.create_timer(max(self.dt / 4, 1e-3), self.flush)
        node.create_subscription(Int32MultiArray, 'sitl/radio', self.on_radio, LATCHED)

    def close(self):
        """Destroy the setpoint subscriptions' helper node."""
        self._polled.close()

    def on_radio(self, msg):
        """Cut (``[r, 0]``) or restore (``[r, 1]``) robot ``r``'s vehicle link (a fault)."""
        if len(msg.data) != 2 or not 1 <= msg.data[0] <= len(self.vehicles):
            self.node.get_logger().warning(f'sitl/radio: expected [robot 1..'
                                           f'{len(self.vehicles)}, 0 or 1], got '
                                           f'{list(msg.data)}; ignored')
            return
        r, up = int(msg.data[0]), bool(msg.data[1])
        self.vehicles[r - 1].radio_up = up
        self.node.get_logger().warning(f'robot{r}: vehicle link {"restored" if up else "cut"}')

    def true_pose(self, r):
        """
        Return robot ``r``'s (0-based) true pose ``(x, y, z, yaw)`` in the ``map`` frame.

        ``x, y`` in scenario units (ENU metres / ``scale``), ``z`` in metres, yaw the
        Z-Y-X yaw of the ENU/FLU attitude. Scalar maths on the NED/FRD truth, the same
        as :meth:`SimVehicle.true_pose_enu` then :func:`frames.quat_yaw` (tested): ENU
        is ``(east, north, -down)``, and the body x axis (FLU and FRD share it) has NED
        components ``(1 - 2 (y^2 + z^2), 2 (x y + w z))`` (north, east), so the ENU yaw is
        ``atan2(north, east)``.

        Raises
        ------
        ValueError
            The truth is not finite (as ``conversions.pose_to_msg``).

        """
        s = self.vehicles[r].true_state()
        n, e, d = s.pos.tolist()
        w, x, y, z = s.q.tolist()
        yaw = math.atan2(1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z))
        out = (e / self.scale, n / self.scale, -d, yaw)
        if not all(map(math.isfinite, out)):
            raise ValueError(f'robot{r + 1} true pose: not finite: {out}')
        return out

    def _encode(self, sec, nanosec, pos, yaw):
        """Return a PoseStamped of ``pos`` and yaw, serialized if the codec can."""
        if not self._codec.ok:
            return cv.pose_to_msg(pos, yaw, stamp=Time(sec=sec, nanosec=nanosec))
        return self._codec.encode(sec, nanosec, pos[0], pos[1], pos[2], math.cos(0.5 * yaw),
                                  0.0, 0.0, math.sin(0.5 * yaw))

    def _publish(self, r, sec, nanosec):
        x, y, z, yaw = self.true_pose(r)
        pos = (x, y, z)
        if self.truth_read[r] or self.pubs[r].get_subscription_count() > 0:
            self.truth_read[r] = True
            self.pubs[r].publish(self._encode(sec, nanosec, pos, yaw))
        t = sec + nanosec * 1e-9
        sample = self.mocap.capture(r, t, pos, yaw)
        if sample is None:
            return
        if self.mocap.latency_s > 0:
            self.mocap.hold(t, (r, sec, nanosec) + sample)
            self.flush()
        else:
            self.mocap_pubs[r].publish(self._encode(sec, nanosec, *sample))

    def flush(self):
        """Publish the mocap samples whose latency has passed on the node clock."""
        for r, sec, nanosec, pos, yaw in self.mocap.due(
                self.node.get_clock().now().nanoseconds * 1e-9):
            self.mocap_pubs[r].publish(self._encode(sec, nanosec, pos, yaw))

    def on_setpoint(self, r, msg):
        """Publish the true pose of the step the follower has just published."""
        if isinstance(msg, bytes):
            sec, nanosec = self._codec.stamp(msg)
        else:
            sec, nanosec = int(msg.header.stamp.sec), int(msg.header.stamp.nanosec)
        new = self.last_stamp[r] is not None and (sec, nanosec) > self.last_stamp[r]
        self.last_stamp[r] = (sec, nanosec)
        self._publish(r, sec, nanosec)
        if new:         # not a keep-alive repeat, nor step 0 (sent before the clock runs)
            self.loop.add(time.monotonic())

    def loop_stats(self):
        """Return the mocap loop's statistics (``core.loops.loop_report``)."""
        return dict(self.loop.as_dict(), node=self.node.get_fully_qualified_name(),
                    loop='mocap')

    def republish(self):
        """Republish each robot's newest step (step 0 before any setpoint) with the pose now."""
        for r, stamp in enumerate(self.last_stamp):
            if stamp is None:
                st = cv.stamp_of_step(0, epoch_s=self.epoch_s, dt=self.dt)
                stamp = (int(st.sec), int(st.nanosec))
            self._publish(r, *stamp)


def main(argv=None):
    """Run the vehicles (a child process) and the truth publisher until SIGINT/SIGTERM."""
    # From here a signal ends the start-up too (ros.spin.SignalStop, exit 0): the finally
    # below stops the vehicles.
    stop_process_on_signals()
    code = 0
    node = executor = truth = fleet = None
    try:
        rclpy.init(args=['sitl_truth'] + (sys.argv[1:] if argv is None else list(argv)),
                   signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node('sitl_truth')
        try:
            ns, mocap, c = read_settings(node)
        except ConfigError as exc:
            node.get_logger().fatal(f'bad parameter: {exc}')
            return 1
        try:
            fleet = FleetProcess(ns)
        except (OSError, RuntimeError) as exc:
            node.get_logger().fatal(f'the vehicles did not start: {exc}')
            return 1
        # One executor for the node's life: rclpy.spin_once(node) adds and removes the node
        # on the global executor every call, which wakes and rebuilds its wait set each time.
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        truth = TruthPublisher(node, fleet.vehicles, scale=c['scale'], epoch_s=c['epoch_s'],
                               dt=c['dt'], mocap=mocap)
        if spin(executor, until=lambda: not fleet.alive()) == DONE:
            node.get_logger().fatal(f'the vehicles process exited (code '
                                    f'{fleet.process.exitcode}): no vehicle flies')
            code = 1
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if fleet is not None:
            fleet.close()
        if truth is not None:
            truth.node.get_logger().info(f'{LOOP_STATS}{json.dumps(truth.loop_stats())}')
            truth.close()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    raise SystemExit(main())
