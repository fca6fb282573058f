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
Simulated time (team): publish ``/clock`` at ``rate`` times real time.

The clock starts at ``t = 0`` once every node of ``expected_nodes`` has said in its
``/diagnostics`` that every input topic has a matched publisher (the start barrier: a
late match would miss the first steps, and nobody's start-up time is charged to the
control loop) and every latched Bool of ``engaged_topics`` is True (``--backend mavlink``:
each vehicle's bridge says it flies offboard, so no follower starts behind a clock that
ran while its vehicle took off and then has to catch up), or after
``barrier_timeout_s`` (it then says who is missing). It says that it has started on
``clock_started`` (std_msgs/Bool, latched, once): the nodes on the system clock do not
read ``/clock``, and count a wait as a hold only from then (``ros.node``,
``clock_start_gate``); its own wait is logged as the start barrier's, not as a hold. It then
advances in ticks of ``dt`` (the control period) every ``dt / rate`` seconds of steady
time, so a lock step that cannot keep up makes the followers late (reported by them)
but never changes the result. Every other node runs with ``use_sim_time: true``.

A restarted clock (``infopath launch --respawn``) finds the run in progress from the
stamps of the latched diagnostics of the nodes on simulated time (key ``sim_time``;
their clocks stay at 0 until the first tick) and resumes at the newest of them, without
the barrier: time never goes back.

``/clock`` is the one topic that must be absolute (rclpy's time source reads it).
"""

import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Bool

from ..ros import conversions as cv
from ..ros.node import InfopathNode, OK, WARN
from ..ros.parameters import Param
from ..ros.qos import LATCHED, SENSOR
from ..ros.spin import run_node


PARAMS = (
    Param('rate', 1.0, 'Simulated seconds per real second', lo=1e-3, hi=1e4),
    Param('expected_nodes', [''], 'Fully qualified names of the nodes to wait for before '
          "the clock starts (['']: none)"),
    Param('engaged_topics', [''], 'Latched std_msgs/Bool topics that must be True before '
          "the clock starts (['']: none)"),
    Param('barrier_timeout_s', 60.0, 'Start anyway after this long [steady s]', lo=0.0,
          hi=3600.0),
)


class ClockNode(InfopathNode):
    """Publish ``/clock`` after a start barrier (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('clock', PARAMS, **kwargs)
        c = self.cfg
        self.expected = {n for n in c.expected_nodes if n}
        self.seen = set()
        self.started = False
        self.t0 = time.monotonic()
        self.ticks = 0
        self.pub = self.create_publisher(ClockMsg, '/clock', SENSOR)
        self.pub_started = self.create_publisher(Bool, 'clock_started', LATCHED)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, LATCHED)
        self.engaged = {t: False for t in c.engaged_topics if t}
        for t in self.engaged:
            self.subscribe(Bool, t, LATCHED, lambda m: bool(m.data),
                           lambda m, v, t=t: self.engaged.__setitem__(t, v))
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.resume_t = 0.0
        self.tick_timer = self.create_timer(c.dt / c.rate, self._tick, clock=self._steady)

    def _on_diag(self, msg):
        for st in msg.status:
            name = st.name.split(': ', 1)[-1]
            if any(kv.key == 'sim_time' and kv.value == 'true' for kv in st.values):
                # A simulated-time stamp after t = 0 is a run in progress (node time stays
                # 0 until the first tick): a restarted clock resumes there.
                self.resume_t = max(self.resume_t, cv.from_stamp(msg.header.stamp))
            if any(kv.key == 'inputs_matched' and kv.value == 'true' for kv in st.values):
                self.seen.add(name)

    def _tick(self):
        c = self.cfg
        if not self.started and self.resume_t > 0.0:
            self.ticks = int(round(self.resume_t / c.dt))
            self.started = True
            self.start_wall = time.monotonic()
            self.pub_started.publish(Bool(data=True))
            self.get_logger().warning(f'a run is in progress: resuming the clock at '
                                      f't = {self.ticks * c.dt:.2f} s (step {self.ticks})')
        if not self.started:
            missing = (self.expected - self.seen) | {t for t, v in self.engaged.items()
                                                     if not v}
            waited = time.monotonic() - self.t0
            if missing and waited < c.barrier_timeout_s:
                self.waiting(0, sorted(missing))
                return
            if missing:
                self.get_logger().warning(f'starting without {sorted(missing)}')
            self.started = True
            self.waiting(0, [])
            self.get_logger().info(f'clock started after {waited:.1f} s')
            self.start_wall = time.monotonic()
            self.pub_started.publish(Bool(data=True))
        self.ticks += 1
        self.pub.publish(ClockMsg(clock=cv.to_stamp(self.ticks * c.dt)))
        if self.ticks % 100 == 0:
            wall = time.monotonic() - self.start_wall
            self.note('sim_time_s', f'{self.ticks * c.dt:.3f}')
            self.note('real_time_factor', f'{self.ticks * c.dt / max(wall, 1e-9):.3f}')

    def stale_message(self, k, missing, waited):
        """Say that the start barrier waits: no step is due before the clock runs."""
        return f'the start barrier waits {waited:.1f} s for {", ".join(missing)}'

    def health(self):
        """Report whether the clock runs."""
        return (OK, f'running at x{self.cfg.rate}') if self.started else \
            (WARN, 'waiting for the start barrier')


def main(args=None):
    """Run the clock node."""
    return run_node(ClockNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
