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
Follower (per robot): move the robot along its path and publish the setpoint (Algorithm 1).

Every control step ``k -> k + 1`` the follower flies its setpoint along the path of step
``k + 1`` (the waypoints have just moved) for the step's flight time - ``dt``, or the
collision arbiter's ``grant`` of step ``k`` (``flight_s``: less to stop at a zone's
entering edge, 0 to hold) - at the segment speeds of step ``k`` (the constant ``speed``,
or ``speed_profile`` with persistent sensing), exactly as ``core.paths.advance_along``
moves the simulator's robots. It advances once the node clock reaches ``t_{k+1}``, so it
paces the whole lock step at the control rate (100 Hz with dt = 0.01 s). Its timer is
put on the step grid at start on the system clock (:meth:`FollowerNode._align`): it fires
``ALIGN_S`` after each step time, so a follower whose inputs are in advances at its step
time. On simulated time the clock's ticks are the step times already.

Backends (one setting, nothing downstream knows which runs):

* ``kinematic`` - an ideal vehicle: its pose is the setpoint. The follower also plays
  the vehicle and publishes ``vehicle/pose`` (the simulated truth that ``mocap`` and
  ``environment`` read).
* ``mavlink`` - the follower only publishes ``setpoint``; a MAVLink bridge flies it and a
  mocap system (or the bridge) publishes ``mocap/pose``. The follower holds (does not
  advance) and says so in its diagnostics while that pose is stale (``pose_timeout_s``)
  and, with ``wait_engaged``, until the bridge reports the vehicle ``engaged`` (armed in
  OFFBOARD); meanwhile it repeats its current setpoint every ``keepalive_s``, because
  PX4 needs a setpoint stream before it enters OFFBOARD and the bridge streams only what
  it has heard. A follower that is behind its step times (it held, or the graph was
  slow) catches up at most ``max_catchup`` times the clock's rate, so the setpoint never
  runs away from the vehicle faster than that.

Holding is safe in both: the setpoint stays where the robot is. Checkpoint
(``ros.node``): the position, target, waypoints reached and the path flown.

The control loop's statistics (``core.loops``, logged when the node stops and printed by
``infopath launch``): every cycle (step ``k -> k + 1``) and whether it was late (it
advanced more than ``dt`` after ``t_{k+1}`` on the node clock), and the longest hold: a
step due on the node clock (``t_{k+1}`` passed) whose inputs are missing, from when the
follower sees it so until it advances [steady s], with what it waited for last; and the
cause of each late cycle (``core.loops.HoldTally.cycle``: the inputs it waited for, or
behind, or woken late).

Smoothing (``smooth_steps`` N > 0; the SITL launcher sets it): the lock-step trajectory
turns its corners in zero time and stops dead at a hold, which no quadrotor can fly
(PX4 overshoots a 0.5 m/s dead stop by 0.3 m). The setpoint is instead the trailing mean
of that trajectory, the mean of the robot's positions of the ``N + 1`` steps ``k - N ..
k``. Its velocity is continuous and its acceleration at most ``|dv| / (N dt)`` for any
velocity change ``dv`` (a corner, a stop, a hold by the arbiter), and it is within
``core.paths.trailing_mean_offset_bound`` (``v_max dt N / 2``) of the robot's position,
the margin the launcher adds to the arbiter's safety radii. ``progress`` (what the
arbiter and the lock step see) is unchanged. Decision: a trailing, not a centred, mean:
a centred one needs the robot's future, which a hold of the arbiter or the end of a
phase changes without notice, and a prediction that turns out wrong is a dead stop
again (measured: 0.14 m overshoot at such a stop, against 0.025 m of offset saved). The
past positions are not checkpointed; a restored follower starts them at its restored
position.

Topics (relative; robot namespace): publishes ``progress`` (PointCloud2, one point:
``x, y`` [m], ``target`` (waypoint index), ``reached`` (waypoints reached, counts laps),
``laps``), with ``use_speed_profile`` the same message on ``progress/planning`` on the
steps its path controller may read it (:meth:`FollowerNode.path_controller_reads`:
decision, and why: the path controller reads a target on its move steps alone, one
step in ``shaping_every``, and a delivery costs about 300 us of CPU here),
``lap_status`` (PointCloud2, one point: ``done``, ``hold``, a held message: whether the
robot has flown its ``learning_laps``, for the path controllers' phase, see
:meth:`FollowerNode._publish_lap_status`), ``setpoint`` (PoseStamped), ``vehicle/pose``
(kinematic only); reads ``path``, ``speed_profile`` (optional), ``grant`` (optional),
``mocap/pose`` and ``engaged`` (std_msgs/Bool; mavlink only).
"""

import collections
import math
import time

from geometry_msgs.msg import PoseStamped
import numpy as np
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Bool

from ..core.errors import ConfigError
from ..core.loops import HoldTally
from ..core.paths import advance_along
from ..core.rules import completed_laps, laps_not_done_until
from ..ros import conversions as cv
from ..ros.lockstep import held_waypoints, positive_speeds, read_held, StepStore
from ..ros.node import InfopathNode, OK, WARN
from ..ros.parameters import CHECKPOINT_PARAMS, floats, Param
from ..ros.qos import COMMAND, LATCHED, SENSOR, STATE, TRACK
from ..ros.spin import run_node


PROGRESS_FIELDS = ('x', 'y', 'target', 'reached', 'laps')

#: The control timer fires this long after each step time [s] (``FollowerNode._align``):
#: a timer never fires early, and the margin keeps ``k * dt`` round-off from putting a
#: fire just before the step time, which would wait a whole period.
ALIGN_S = 2e-4
#: An alignment that fired later than ``ALIGN_S`` plus this [s] is tried again, this many
#: times in all.
ALIGN_TOLERANCE_S = 1e-3
ALIGN_TRIES = 10

#: How long a ``lap_status`` of a robot that has flown its laps holds [steps]: renewed
#: when it ends; every reader keeps a step's entry per step held (ros.lockstep).
DONE_HOLD = 1000


def lap_status(k, pos, target, reached, path, top_speed, *, learning_laps, dt):
    """
    Return ``(done, until)``: a robot's ``lap_status`` of step ``k`` and its hold's end.

    Not yet flown: ``False`` up to ``core.rules.laps_not_done_until``; flown: ``True``
    for ``DONE_HOLD`` steps (laps never decrease). What the follower publishes, and what
    a replay of a bag recorded without the topic computes from its ``progress``.
    """
    until = laps_not_done_until(k, pos, target, reached, path, top_speed,
                                learning_laps=learning_laps, dt=dt)
    return (True, int(k) + DONE_HOLD) if until is None else (False, until)


PARAMS = CHECKPOINT_PARAMS + (
    Param('initial_path', [0.0, 0.0, 1.0, 0.0, 1.0, 1.0], 'Initial path of this robot, '
          'x0, y0, x1, y1, ... [m, ENU map]', check=floats(what='initial_path', even=True)),
    Param('start', 0, 'Index of the waypoint the robot starts on', lo=0),
    Param('speed', 1.0, 'Speed along the path without a speed profile [m/s]', lo=0.0,
          lo_open=True, hi=100.0),
    Param('use_speed_profile', False, 'Fly the speed_profile topic (persistent sensing) '
          'instead of the constant speed'),
    Param('use_arbiter', False, 'Obey the collision arbiter: advance at most what grant '
          'allows in each step'),
    Param('backend', 'kinematic', "Vehicle backend: 'kinematic' (ideal vehicle) or "
          "'mavlink' (a bridge flies the setpoint)",
          check=lambda v: None if v in ('kinematic', 'mavlink')
          else "must be 'kinematic' or 'mavlink'"),
    Param('altitude_m', 1.0, 'Flight altitude of the setpoints [m, ENU z]', lo=0.0, hi=1000.0),
    Param('pose_timeout_s', 0.5, 'mavlink backend: hold when mocap/pose is older than '
          'this [node-clock s]', lo=0.01, hi=60.0, read_only=False),
    Param('pose_qos', 'state', "QoS of mocap/pose: 'state' (simulation) or 'sensor' "
          '(a real mocap driver)', check=lambda v: None if v in ('state', 'sensor')
          else "must be 'state' or 'sensor'"),
    Param('wait_engaged', True, "mavlink backend: hold until the bridge's 'engaged' is True"),
    Param('keepalive_s', 0.05, 'mavlink backend: repeat the current setpoint this often '
          'while holding [steady s]', lo=0.005, hi=0.45),
    Param('max_catchup', 2.0, 'mavlink backend: behind the step times, advance at most '
          'this many times the node clock rate (0 = no limit)', lo=0.0, hi=100.0),
    Param('learning_laps', 1, 'Laps every robot learns before shaping (lap_status)', lo=0,
          hi=100),
    Param('top_speed', 0.0, 'The fastest this robot flies [m/s] (v_max with persistent '
          'sensing): bounds when it can have flown its learning laps (lap_status); 0: '
          'unknown, each status holds one step', lo=0.0, hi=100.0),
    Param('smooth_steps', 0, 'The setpoint (and a kinematic vehicle) is the mean of the '
          "robot's positions of now and this many steps before (0: its position)",
          lo=0, hi=1000),
)


class FollowerNode(InfopathNode):
    """Advance the robot along its path at the control rate (see the module docstring)."""

    LOOP = 'control'

    def __init__(self, **kwargs):
        super().__init__('follower', PARAMS, robot_scoped=True, **kwargs)
        c = self.cfg
        path = np.asarray(c.initial_path, dtype=float).reshape(-1, 2)
        if len(path) < 3:
            raise ConfigError('initial_path', c.initial_path, 'needs >= 3 waypoints')
        if c.start >= len(path):
            raise ConfigError('start', c.start, f'must index one of {len(path)} waypoints')
        self.n = len(path)
        self.k = 0
        self.pos = path[c.start].copy()
        self.target = (c.start + 1) % self.n
        self.reached = 0
        self.store = StepStore()
        self.path_now = path
        self._past = collections.deque([self.pos.copy()] * c.smooth_steps,
                                       maxlen=c.smooth_steps)
        self.holds = HoldTally()
        self.pub_progress = self.create_publisher(PointCloud2, 'progress', TRACK)
        self.pub_progress_planning = (
            self.create_publisher(PointCloud2, 'progress/planning', STATE)
            if c.use_speed_profile else None)
        self.pub_laps = self.create_publisher(PointCloud2, 'lap_status', STATE)
        self._laps_until = -1       # the last step the published lap_status holds for
        self.pub_setpoint = self.create_publisher(PoseStamped, 'setpoint', COMMAND)
        self.pub_vehicle = (self.create_publisher(PoseStamped, 'vehicle/pose', TRACK)
                            if c.backend == 'kinematic' else None)
        self.subscribe(PointCloud2, 'waypoints', STATE,
                       lambda m: (self.step_of(m), held_waypoints(m, self.step_of(m), n=self.n)),
                       self._on_path)
        if c.use_speed_profile:
            self.subscribe(PointCloud2, 'speed_profile', STATE,
                           lambda m: (self.step_of(m), read_held(
                               m, self.step_of(m), ('speed',), n=self.n,
                               field='speed_profile')),
                           self._on_profile)
        if c.use_arbiter:
            self.subscribe(PointCloud2, 'grant', STATE,
                           lambda m: (self.step_of(m), cv.cloud_from_msg(
                               m, fields=('flight_s',), n=1, field='grant')['flight_s'][0]),
                           self._on_grant)
        self.pose_seen = None
        self.engaged = False
        # mavlink: no setpoint before the bridge's first 'engaged' tells a fresh start
        # (False) from a restart next to a flying vehicle (True), which must not be sent
        # back to the initial pose; it stays silent until its checkpoint is back (the
        # bridge keeps streaming the last setpoint it heard). Without wait_engaged (no
        # bridge of ours says 'engaged') the follower cannot tell, and streams at once.
        self._silent = c.backend == 'mavlink' and c.wait_engaged
        self._engaged_seen = False
        self._last_advance = None
        if c.backend == 'mavlink':
            self.subscribe(PoseStamped, 'mocap/pose', STATE if c.pose_qos == 'state' else SENSOR,
                           cv.pose_from_msg, self._on_pose)
            self.subscribe(Bool, 'engaged', LATCHED, lambda m: bool(m.data), self._on_engaged)
        self.timer = self.create_timer(c.dt, self._try_advance)
        self._aligns = 0
        # On simulated time the clock node ticks on the step grid itself (each tick is a
        # t_k), so a timer fires on t_k whatever its phase and there is nothing to align;
        # the alignment's phase test would misread a tick (0.03 % 0.01 is 0.0099...).
        self._aligner = (None if self.get_parameter('use_sim_time').value else
                         self.create_timer(self._to_next_step_s(), self._align))
        self.enable_checkpoints()
        self._publish_state()

    def checkpoint_state(self):
        """Return the robot's place on its path at step ``k`` (``ros.node``)."""
        return {'pos': self.pos, 'target': np.int64(self.target),
                'reached': np.int64(self.reached), 'path_now': self.path_now}

    def restore_state(self, state):
        """Take back a checkpoint, republish the robot's state and fly on."""
        self.k = int(state['k'])
        self.pos, self.path_now = state['pos'], state['path_now']
        self.target, self.reached = int(state['target']), int(state['reached'])
        # The loop's statistics are the restarted node's own cycles (not checkpointed:
        # a rate needs the times of the cycles counted).
        self._counted_k = self.k
        self._past.extend([self.pos.copy()] * self.cfg.smooth_steps)
        self._silent = False
        self._laps_until = -1       # republish: a restarted reader needs the current one
        self._publish_state()
        self._try_advance()

    # -- inputs ---------------------------------------------------------------------------
    def _on_path(self, msg, value):
        k, (path, until) = value
        self.store.put_held('waypoints', k, path, until)
        self._try_advance()

    def _on_profile(self, msg, value):
        k, (d, until) = value
        self.store.put_held('speed_profile', k, positive_speeds(d['speed']), until)
        self._try_advance()

    def _on_grant(self, msg, value):
        k, flight = value
        if not 0 <= flight <= self.cfg.dt * (1 + 1e-9):
            raise ValueError(f'grant.flight_s: must be in [0, dt], got {flight}')
        self.store.put('grant', k, float(flight))
        self._try_advance()

    def _on_pose(self, msg, value):
        self.pose_seen = (self.get_clock().now().nanoseconds * 1e-9, value[0])

    def _on_engaged(self, msg, value):
        if not self._engaged_seen:
            self._engaged_seen = True
            if value and self.restored_from is None and self.k == 0:
                self.get_logger().warning('the vehicle is already engaged: a restarted '
                                          'follower; silent until its checkpoint is back')
            else:
                self._silent = False
        if value != self.engaged:
            self.get_logger().info('vehicle engaged: following the path' if value
                                   else 'vehicle not engaged: holding')
        self.engaged = value
        self._try_advance()

    # -- the step -------------------------------------------------------------------------
    def _try_advance(self):
        while True:
            k = self.k
            # The step k -> k + 1 flies the path of k + 1 (the waypoints have moved) with
            # the speed profile of step k and the arbiter's grant of step k, as the
            # engine's advance_along after the waypoint update.
            missing = self.store.missing(k + 1, ['waypoints'])
            if self.cfg.use_speed_profile:
                missing += self.store.missing(k, ['speed_profile'])
            if self.cfg.use_arbiter:
                missing += self.store.missing(k, ['grant'])
            now = self.get_clock().now().nanoseconds * 1e-9
            mav = self.cfg.backend == 'mavlink'
            if not missing and mav:
                if self.pose_seen is None or now - self.pose_seen[0] > self.cfg.pose_timeout_s:
                    missing.append('mocap/pose')
                if self.cfg.wait_engaged and not self.engaged:
                    missing.append('engaged')
            if missing:
                self.waiting(k, missing)
                if now + 1e-9 >= self.step_time(k + 1):
                    self.holds.held(k, time.monotonic(), missing)
                self._keepalive()
                return
            self.waiting(k, [])
            if now + 1e-9 < self.step_time(k + 1):
                self._keepalive()
                return
            # The cap is on the node clock: with simulated time slower than real time
            # (a slow-motion flight) it is a multiple of the simulated rate.
            if mav and self.cfg.max_catchup > 0 and self._last_advance is not None and \
                    now - self._last_advance < self.cfg.dt / self.cfg.max_catchup - 1e-9:
                return
            self._advance(k)
            self._last_advance = now

    def _to_next_step_s(self):
        """Return the node-clock seconds to ``ALIGN_S`` after the next step time."""
        now = self.get_clock().now().nanoseconds * 1e-9
        return self.cfg.dt - (now - self.cfg.epoch_s) % self.cfg.dt + ALIGN_S

    def _align(self):
        """
        Put the control timer on the step grid: from now on it fires just after each ``t_k``.

        Decision, and why: a timer started at an arbitrary moment fires at a fixed phase
        ``phi`` in ``[0, dt)`` after every step time, so a follower whose inputs were in
        advanced ``phi`` late, published its progress that late, and left its arbiter
        ``dt - phi`` instead of ``dt`` for the grant of the next step. On the grid, every
        follower advances at its step time and the team's progress comes together.
        rcl timers do not drift, so one alignment holds; one that itself fired more than
        ``ALIGN_TOLERANCE_S`` late (a loaded start-up) tries again at the next step, up to
        ``ALIGN_TRIES`` times.
        """
        self._aligner.cancel()
        now = self.get_clock().now().nanoseconds * 1e-9
        phase = (now - self.cfg.epoch_s) % self.cfg.dt
        self._aligns += 1
        if phase > ALIGN_S + ALIGN_TOLERANCE_S and self._aligns < ALIGN_TRIES:
            self.destroy_timer(self._aligner)
            self._aligner = self.create_timer(self._to_next_step_s(), self._align)
            return
        self.timer.reset()
        self.note('timer_phase_ms', f'{1e3 * phase:.2f}')
        self._try_advance()

    def _keepalive(self):
        """Repeat the current setpoint (mavlink: the bridge streams what it hears)."""
        if self.cfg.backend == 'mavlink' and not self._silent and \
                time.monotonic() - self._last_publish >= self.cfg.keepalive_s:
            self.pub_setpoint.publish(self._setpoint_msg())
            self._last_publish = time.monotonic()

    def _advance(self, k):
        c = self.cfg
        path = self.store.get('waypoints', k + 1)
        speeds = (self.store.get('speed_profile', k) if c.use_speed_profile
                  else np.full(self.n, c.speed))
        flight = c.dt
        if c.use_arbiter:
            # The grant is the flight time of this step: dt to go, less to stop at a
            # zone's entering edge, 0 to hold.
            flight = self.store.get('grant', k)
        if c.smooth_steps:
            self._past.append(self.pos.copy())
        pos, tgt, done = advance_along(self.pos[None], np.array([self.target]),
                                       np.array([self.reached]), path,
                                       np.array([0, self.n]), speeds, flight)
        self.pos, self.target, self.reached = pos[0], int(tgt[0]), int(done[0])
        self.path_now = path
        self.k = k + 1
        self.store.prune(k)
        held_for = self.holds.moved(k, time.monotonic())
        late = self.get_clock().now().nanoseconds * 1e-9 - self.step_time(self.k) > c.dt
        self.count_step(self.k, late=late)
        self.holds.cycle(late, held_for)
        self._publish_state()
        self.checkpoint(self.k)

    def reference(self):
        """Return the setpoint position of the current step (see Smoothing above)."""
        if not self.cfg.smooth_steps:
            return self.pos
        return (np.sum(self._past, axis=0) + self.pos) / (self.cfg.smooth_steps + 1)

    def _setpoint_msg(self):
        """Return the setpoint of the current step (yaw towards the target waypoint)."""
        c = self.cfg
        d = self.path_now[self.target] - self.pos
        yaw = math.atan2(d[1], d[0]) if np.hypot(*d) > 1e-12 else 0.0
        return cv.pose_to_msg(self._reference, yaw, z=c.altitude_m,
                              stamp=cv.stamp_of_step(self.k, epoch_s=c.epoch_s, dt=c.dt))

    def _publish_state(self):
        c = self.cfg
        self._reference = self.reference()
        stamp = cv.stamp_of_step(self.k, epoch_s=c.epoch_s, dt=c.dt)
        laps = completed_laps(self.reached, self.n)
        progress = cv.cloud_to_bytes(
            {'x': [self.pos[0]], 'y': [self.pos[1]], 'target': [self.target],
             'reached': [self.reached], 'laps': [laps]}, stamp=stamp)
        self.pub_progress.publish(progress)
        if self.pub_progress_planning is not None and self.path_controller_reads(self.k):
            self.pub_progress_planning.publish(progress)
        if self.k > self._laps_until:
            self._publish_lap_status(stamp)
        sp = self._setpoint_msg()
        if not self._silent:
            self.pub_setpoint.publish(sp)
        if self.pub_vehicle is not None:
            self.pub_vehicle.publish(sp)
        self.note('step', self.k)
        self.note('laps', laps)
        self.note('late_cycles', f'{self.loop.late}/{self.loop.n}')
        self._last_publish = time.monotonic()

    def path_controller_reads(self, k):
        """
        Return whether the path controller may read the progress of step ``k`` (its target).

        It reads it on its move steps only (the waypoint speed cap, SPEC §8), and the
        step ``k`` of a move is one whose path of ``k + 1`` no waypoints held here cover
        (they hold up to the next move step, ``core.rules.path_held_until``; the test is
        ``StepStore.covers``, as in the adaptation's ``planners_read``). So the
        ``progress/planning`` of a step goes out when that path is not here yet; a step
        that moves nothing and whose path comes after its progress costs a delivery,
        never a step. See the module docstring.
        """
        return not self.store.covers(int(k) + 1, 'waypoints')

    def _publish_lap_status(self, stamp):
        """
        Publish whether the robot has flown its learning laps, held (``lap_status``).

        Not yet: ``done`` 0, holding up to the last step up to which it surely has not
        (``core.rules.laps_not_done_until``, at ``top_speed`` along the path it flies).
        Flown: ``done`` 1 (laps never decrease), holding ``DONE_HOLD`` steps at a time.
        """
        c = self.cfg
        done, until = lap_status(self.k, self.pos, self.target, self.reached, self.path_now,
                                 c.top_speed, learning_laps=c.learning_laps, dt=c.dt)
        self._laps_until = until
        self.pub_laps.publish(cv.cloud_to_bytes(
            {'done': [float(done)], 'hold': [float(until - self.k)]}, stamp=stamp))

    def health(self):
        """Report late control cycles."""
        if self.loop.n and self.loop.late > 0.01 * self.loop.n:
            return WARN, f'{self.loop.late} of {self.loop.n} control cycles late'
        return OK, f'step {self.k}'

    def loop_stats(self):
        """Return the control loop's statistics with the robot's longest hold and late causes."""
        return dict(super().loop_stats(), hold=self.holds.as_dict(),
                    late_causes=dict(self.holds.late_causes))


def main(args=None):
    """Run the follower node."""
    return run_node(FollowerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
