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
Simulated motion capture (team, simulation only): publish each robot's pose as a mocap does.

Reads every robot's true ``robot<j>/vehicle/pose`` and publishes ``robot<j>/mocap/pose``
(``geometry_msgs/PoseStamped``, ENU, frame ``map``), the topic a real mocap driver
publishes on hardware. Which poses are sampled, their noise and their delay are
:class:`infopath_ros.core.mocap.MocapModel`'s (``rate_hz``, ``noise_std_m``,
``noise_std_yaw_rad``, ``latency_s``, ``seed``; the delay on the node clock). With
``--backend mavlink`` the ``sitl`` process samples its vehicles with the same model and
this node is not started.

With zero noise and latency and ``rate_hz = 0`` the mocap pose *is* the vehicle pose,
which the equivalence with the in-process simulator needs.

Its loop's statistics (``core.loops``, logged when it stops): every pose published, per
robot.
"""

import time

from geometry_msgs.msg import PoseStamped

from ..core.loops import LoopTally
from ..core.mocap import MocapModel
from ..ros import conversions as cv
from ..ros.node import InfopathNode
from ..ros.parameters import Param
from ..ros.qos import SENSOR, STATE
from ..ros.spin import run_node


PARAMS = (
    Param('n_robots', 1, 'Robots in the team', lo=1, hi=200),
    Param('rate_hz', 0.0, 'Sample rate [Hz]; 0 = every vehicle pose (the control rate)',
          lo=0.0, hi=10000.0),
    Param('noise_std_m', 0.0, 'Standard deviation of the position noise [m]', lo=0.0,
          hi=10.0, read_only=False),
    Param('noise_std_yaw_rad', 0.0, 'Standard deviation of the yaw noise [rad]', lo=0.0,
          hi=3.2, read_only=False),
    Param('latency_s', 0.0, 'Delay between capture and publication [s]', lo=0.0, hi=10.0),
    Param('seed', 0, 'Seed of the noise generator', lo=0),
    Param('pose_qos', 'state', "QoS of mocap/pose: 'state' (the lock step needs every "
          "sample) or 'sensor' (best-effort, as real drivers)",
          check=lambda v: None if v in ('state', 'sensor') else "must be 'state' or 'sensor'"),
)


class MocapNode(InfopathNode):
    """Relay vehicle poses as mocap poses with rate, noise and latency."""

    LOOP = 'mocap'

    def __init__(self, **kwargs):
        super().__init__('mocap', PARAMS, **kwargs)
        c = self.cfg
        qos = STATE if c.pose_qos == 'state' else SENSOR
        self.model = MocapModel(c.n_robots, rate_hz=c.rate_hz, noise_std_m=c.noise_std_m,
                                noise_std_yaw_rad=c.noise_std_yaw_rad, latency_s=c.latency_s,
                                seed=c.seed)
        self.pubs = []
        for j in range(1, c.n_robots + 1):
            self.pubs.append(self.create_publisher(PoseStamped,
                                                   self.robot_topic(j, 'mocap/pose'), qos))
            self.subscribe(PoseStamped, self.robot_topic(j, 'vehicle/pose'), STATE,
                           lambda m, j=j: cv.pose_from_msg(m, field=f'robot{j}/vehicle/pose'),
                           lambda m, v, j=j: self._on_vehicle(j, m, v))
        self.published = 0
        self.loop = LoopTally(streams=c.n_robots)
        # The delay queue needs a timer only with latency (a 400 Hz timer costs CPU).
        self.timer = self.create_timer(max(c.dt / 4, 1e-3), self._flush) \
            if c.latency_s > 0 else None

    def on_params_changed(self):
        """Give the model the noise, which is tunable at runtime."""
        self.model.noise_std_m = self.cfg.noise_std_m
        self.model.noise_std_yaw_rad = self.cfg.noise_std_yaw_rad

    def _on_vehicle(self, j, msg, value):
        t = cv.from_stamp(msg.header.stamp)
        sample = self.model.capture(j - 1, t, *value)
        if sample is None:
            return
        out = cv.pose_to_msg(*sample, stamp=msg.header.stamp)
        if self.cfg.latency_s <= 0:
            self.pubs[j - 1].publish(out)
            self.published += 1
            if self.step_of(msg) >= 1:      # step 0 is published at start-up
                self.loop.add(time.monotonic())
            return
        self.model.hold(t, (j, out))
        self._flush()

    def _flush(self):
        now = self.get_clock().now().nanoseconds * 1e-9
        for j, out in self.model.due(now):
            self.pubs[j - 1].publish(out)
            self.published += 1
            if self.step_of(out) >= 1:
                self.loop.add(time.monotonic())
        self.note('published', self.published)
        self.note('queued', self.model.held)


def main(args=None):
    """Run the mocap node."""
    return run_node(MocapNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
