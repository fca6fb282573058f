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
The ``sitl`` process of ``--backend sitl``: N simulated PX4 vehicles and their true poses.

Runs the vehicles (:class:`~infopath_ros.sitl.SimVehicle`, instances
``first .. first + N - 1``, real time, one thread) and the ``sitl_truth`` node, which
publishes each vehicle's true pose as ``robot<r>/vehicle/pose`` (PoseStamped, STATE, ENU,
frame ``map``: xy in scenario units = metres / ``scale``, z in metres, yaw-only
orientation). The pose of step ``k`` is published when the follower's ``setpoint`` of
step ``k`` arrives, with its stamp, as the kinematic follower publishes ``vehicle/pose``
with its setpoint: the lock step stays paced by the followers and every node finds the
pose of every step. Every 0.1 s the newest step is republished with the current pose
(step 0 before any setpoint), so a truth process that starts after the follower's first
setpoint (a volatile topic) still gives the follower the fresh ``mocap/pose`` it waits
for.
The vehicles start on the ground under their robots' start points; each sends to its
bridge's port (``--bridge-ports``).

Usage: ``python -m infopath_ros.sitl.truth_node --first-instance I --scale S
--start x1,y1,x2,y2,... --bridge-ports p1,p2,... --epoch E --dt DT [--ros-args ...]``.
"""

import argparse
import math
import threading

from .vehicle import _run_loop, SimVehicle
from ..core import frames
from ..core.errors import ConfigError


def _floats(text):
    return [float(x) for x in text.split(',') if x.strip()]


def parse_args(argv):
    """Parse the process's own arguments; return ``(namespace, ros_args)``."""
    p = argparse.ArgumentParser(prog='python -m infopath_ros.sitl.truth_node')
    p.add_argument('--first-instance', type=int, default=0)
    p.add_argument('--scale', type=float, default=1.0)
    p.add_argument('--start', type=_floats, required=True)
    p.add_argument('--bridge-ports', type=lambda s: [int(x) for x in s.split(',')],
                   required=True)
    p.add_argument('--epoch', type=float, required=True)
    p.add_argument('--dt', type=float, default=0.01)
    ns, rest = p.parse_known_args(argv)
    if len(ns.start) % 2 or len(ns.start) // 2 != len(ns.bridge_ports):
        raise ConfigError('start', ns.start, 'needs one x, y pair per bridge port')
    if not (ns.scale > 0 and math.isfinite(ns.scale)):
        raise ConfigError('scale', ns.scale, 'must be a finite number > 0')
    return ns, rest


def make_vehicles(ns):
    """Create the vehicles (on the ground under the start points)."""
    out = []
    try:
        for r, port in enumerate(ns.bridge_ports):
            x, y = ns.start[2 * r] * ns.scale, ns.start[2 * r + 1] * ns.scale
            out.append(SimVehicle(ns.first_instance + r, gcs=False, api_remote_port=port,
                                  start_pos_ned=frames.enu_to_ned([x, y, 0.0])))
    except Exception:
        for v in out:
            v.close()
        raise
    return out


class TruthPublisher:
    """Publish the vehicles' true poses on the follower's steps (see the module docstring)."""

    def __init__(self, node, vehicles, *, scale, epoch_s, dt, republish_s=0.1):
        from geometry_msgs.msg import PoseStamped

        from ..qos import COMMAND, STATE

        self.node = node
        self.vehicles = vehicles
        self.scale = float(scale)
        self.epoch_s = float(epoch_s)
        self.dt = float(dt)
        self.pubs = [node.create_publisher(PoseStamped, f'robot{r}/vehicle/pose', STATE)
                     for r in range(1, len(vehicles) + 1)]
        self.last_stamp = [None] * len(vehicles)
        for r in range(len(vehicles)):
            node.create_subscription(PoseStamped, f'robot{r + 1}/setpoint',
                                     lambda m, r=r: self.on_setpoint(r, m), COMMAND)
        node.create_timer(float(republish_s), self.republish)

    def pose_msg(self, r, stamp):
        """Return robot ``r``'s (0-based) true pose as a PoseStamped stamped ``stamp``."""
        from .. import conversions as cv

        p, q = self.vehicles[r].true_pose_enu()
        return cv.pose_to_msg([p[0] / self.scale, p[1] / self.scale],
                              float(frames.quat_yaw(q)), stamp=stamp, z=float(p[2]))

    def on_setpoint(self, r, msg):
        """Publish the true pose of the step the follower has just published."""
        self.last_stamp[r] = msg.header.stamp
        self.pubs[r].publish(self.pose_msg(r, msg.header.stamp))

    def republish(self):
        """Republish each robot's newest step (step 0 before any setpoint) with the pose now."""
        from .. import conversions as cv

        for r, stamp in enumerate(self.last_stamp):
            if stamp is None:
                stamp = cv.stamp_of_step(0, epoch_s=self.epoch_s, dt=self.dt)
            self.pubs[r].publish(self.pose_msg(r, stamp))


def main(argv=None):
    """Run the vehicles and the truth publisher until SIGINT/SIGTERM."""
    import signal
    import sys

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    ns, rest = parse_args(sys.argv[1:] if argv is None else argv)
    vehicles = make_vehicles(ns)
    stop = threading.Event()
    thread = threading.Thread(target=_run_loop, args=(vehicles, 1.0, stop, None),
                              name='sitl-fleet', daemon=True)
    rclpy.init(args=['sitl_truth'] + rest, signal_handler_options=SignalHandlerOptions.NO)
    signals = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda s, f: signals.append(s))
    node = rclpy.create_node('sitl_truth')
    try:
        TruthPublisher(node, vehicles, scale=ns.scale, epoch_s=ns.epoch, dt=ns.dt)
        thread.start()
        while not signals and rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
    finally:
        stop.set()
        if thread.is_alive():
            thread.join(timeout=5.0)
        for v in vehicles:
            v.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
