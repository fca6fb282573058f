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
Mission supervisor (team): the phase, the end of the run, and its summary.

It follows every robot's ``progress``: learning lasts until every robot has flown
``learning_laps`` laps (step ``K_L``), then ``shaping_steps`` shaping steps follow. It
publishes ``phase`` (std_msgs/String, latched: ``learning``, ``shaping``, ``done``), watches
the distance between every two robots' poses at every step (``pose_topic``; the safety
distance of a pair is the sum of their ``safety_radii``), and at step ``K_L +
shaping_steps`` - or at ``duration_s`` of mission time, whichever comes first - writes
``summary_path`` (JSON: final paths and estimates of every robot, learning steps,
closest approach, safety violations) and ends its process with exit code 0, which ends a
launched run; a run stopped before (Ctrl-C, SIGTERM) writes it too, marked
incomplete. Every ``progress_log_s`` of wall time it logs the step it has reached and
the pace, so that a slow run and a stuck one tell themselves apart in the log.
With ``pose_topic`` ``progress`` the poses are the robots' positions in their
``progress`` (the launcher's choice for the kinematic backend without smoothing, whose
vehicle *is* that position: ``vehicle/pose`` carries the same numbers). Decision: that
saves the mission N deliveries a step, about 300 us of CPU each for the publisher and
this reader together.

It also keeps the newest checkpoint of every node of ``keep_checkpoints`` for a
restarted node to take back (``ros.node``).

Its per-step inputs are polled (``ros.polled``): they wait in their 1000-deep histories
(``TRACK``) and a steady timer takes every waiting message each ``poll_period_s``
(50 ms), in arrival order per topic. Decision: an observer needs every step, not every
step at once, and an executor wake per message cost it 2N + 1 wakes a step (about 200 us
each here: ``bench/bench_rclpy_floor.py``); the summary, ``margins`` and the end of the
run come at most one period later.

A per-step input step that fell out of its writer's history (a later one came) is
skipped and counted in ``steps_lost``, never waited for. The final state is the
exception: the team holds at the final step (``path_controller``), so it stays in every
history and the mission waits for it (:meth:`MissionNode._subscribe_final`).

With ``track_setpoints`` (the ``mavlink`` backend: SITL, hardware) it also reads every robot's
``setpoint`` and reports the tracking error of the vehicles: for every step ``k`` the
horizontal distance between the pose of step ``k`` (``pose_topic``: the mocap pose of the
vehicle when the setpoint of step ``k`` reached it) and the setpoint of step ``k``, in map
units; the summary gives its p50, p99 and max per robot (``tracking_error``). The same
for the pose against the robot's lock-step position of step ``k`` (``progress``: where the
arbiter plans it to be) is ``plan_offset``: how far real vehicles are from where the
arbiter's safety distances hold (the tracking error plus the setpoint's smoothing).

A restarted mission (``infopath launch --respawn``) carries on from ``state_dir``: every
``state_period_s`` it writes its tallies (the steps it has reached, the phase and where
shaping began, closest approach, violations, steps lost, tracking errors) to
``mission.npz`` and the newest checkpoint it keeps of every node to
``checkpoints/<node>.npz``, each file replaced atomically, all under this run's
``run_id`` (the files: ``nodes.checkpoints``; the tracking errors: ``nodes.tracking``).
A mission that finds files of its ``run_id`` takes its tallies back, serves the
checkpoints on ``<node>/restore`` at once (so nodes restarted with it, e.g. the whole
team process, recover too), and reads the steps since from the 1000-step histories.
Files of another run are removed. Without it, a mission restarted after the first 1000 steps
had lost where shaping began and every tally before. Decision: the tallies are whole
arrays rewritten each period (a 30-minute 10-robot soak writes under 2 MB).

The progress watchdog (``stall_timeout_s``, ``infopath launch --stall-timeout``): when the
step ``kp`` has been held that long [wall s], counted once it is due on the mission's
clock (``t_k`` passed: the system clock, or the simulated one, whose start barrier does
not count) and since the last node of ``expected_nodes`` was first heard from (a graph
still coming up is not stalled), the mission logs the stall report
(:func:`~infopath_ros.nodes.stall.stall_report`: every node waiting, at which step, for
which inputs, who publishes them in the ROS graph and whether the waiting reader matched
them; the expected nodes never heard from), writes it into the summary (``stalled``) and
exits with ``core.errors.EXIT_STALLED``. It reads ``/diagnostics`` for it only while the
run comes up (until every expected node was heard from) and while a step is held for
``stale_timeout_s``. At ``duration_s`` a step due and not done for that long (also while
nodes still come up) is not the end: the run ends when it moves, or with the report.
Decision: the timeout is wall time, not simulated time, and need not scale with a
``--sim-time`` rate: only a due step counts as held, so a slow clock never looks like a
stall, and a step that is due waits for computation and messages alone, whose time does
not depend on the rate.

A robot's per-step input that stops while another robot's goes on (``progress``, the
poses, the setpoints: :func:`cut_off`, ``renew_after_s``) means that this observer no longer
hears that robot's publisher, since the lock step keeps the robots within a few steps of
each other. The mission then renews its polled subscriptions on a new DDS participant
(``PolledSubscriptions.renew``: Fast DDS can lose a process's shared-memory path to a
participant for good after the participant's process was stopped for over 1 s), logs which
input stopped where, and counts it in the summary (``subscriptions_renewed``). The new
subscriptions get the writers' 1000-step histories back (``TRACK``); the steps already
taken come again and are dropped (each input's steps come in order, so a step not newer
than the newest taken is a repeat).

The mission node decides nothing the robots need: they derive the phase themselves from
the same ``progress`` messages, so every robot's nodes can run on its own computer.
"""

import json
import math
import os
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
from rclpy.exceptions import InvalidTopicNameException
from rclpy.validate_topic_name import validate_topic_name
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float64, Float64MultiArray, String, UInt8MultiArray

from .checkpoints import MissionFiles, write_atomic
from .stall import stall_report
from .tracking import TrackingError
from ..core.errors import EXIT_STALLED
from ..core.rules import learning_done
from ..ros import conversions as cv
from ..ros.lockstep import held_fields, held_until, held_waypoints, StepStore
from ..ros.node import InfopathNode, OK
from ..ros.parameters import floats, Param
from ..ros.qos import COMMAND, LATCHED, SENSOR, TRACK, with_depth
from ..ros.spin import run_node


def _relative_topic(name):
    """Return why ``name`` is not a relative ROS topic name (``robot<r>/<name>``), or None."""
    if not isinstance(name, str):
        return f'pose_topic: expected a topic name, got {name!r}'
    if name.startswith(('/', '~')) or '{' in name or '//' in name or name.endswith('/'):
        return f'pose_topic: expected a relative topic name like vehicle/pose, got {name!r}'
    try:
        validate_topic_name(name)
    except InvalidTopicNameException as exc:
        # rclpy's message draws a caret on further lines: keep the first.
        return f'pose_topic: {str(exc).splitlines()[0].rstrip(": ")} ({name!r})'
    return None


#: Steps one robot's per-step input must trail another robot's to count as cut off
#: (:func:`cut_off`): the lock step keeps the robots within a few steps of each other.
RENEW_LAG = 50


def cut_off(newest, now, after_s, lag=RENEW_LAG):
    """
    Return the inputs of one per-step stream that stopped while another robot's went on.

    ``newest`` maps each robot's input of the stream to ``(k, t)``: the newest step taken
    of it, and when [steady s]. An input at least ``lag`` steps behind the newest of
    them that has not moved for ``after_s`` or longer is cut off: its writer has sent
    steps that this reader did not get. Inputs never heard from are not in ``newest``
    (the stall watchdog names those); with one robot nothing compares.
    """
    if len(newest) < 2:
        return []
    top = max(k for k, _ in newest.values())
    return sorted(n for n, (k, t) in newest.items() if top - k >= lag and now - t >= after_s)


def _gone(steps, k):
    """
    Tell whether step ``k`` will never arrive on an input of which ``steps`` are held.

    A reliable reader gets one writer's samples in order, so a step that is missing while
    a later one is held fell out of the writer's history (an observer more than the
    history depth behind) and is lost for good.
    """
    return max(steps, default=-1) > k


def _cloud(msg, fields, field, *, min_points, k=None):
    """
    Read a cloud whose size the mission does not know, refusing fewer than ``min_points``.

    The mission has no parameter that fixes the sizes of paths, estimates or POIs; an
    empty one would end in an IndexError (``S_hat[0]``) or an empty summary entry. With
    ``k`` (its step) it is a held message (``ros.lockstep``): returns ``(columns, until)``.
    """
    d = cv.cloud_from_msg(msg, fields=fields if k is None else held_fields(msg, fields),
                          field=field)
    got = len(d[fields[0]])
    if got < min_points:
        raise ValueError(f'{field}: expected >= {min_points} points, got {got}')
    return d if k is None else (d, held_until(d, k, field))


PARAMS = (
    Param('n_robots', 1, 'Robots in the team', lo=1, hi=200),
    Param('learning_laps', 1, 'Laps every robot learns before shaping', lo=0, hi=100),
    Param('shaping_steps', 1000, 'Path-shaping steps of the mission', lo=0),
    Param('duration_s', 0.0, 'End the mission after this much mission time [s]; 0 = at '
          'the end of path shaping', lo=0.0),
    Param('summary_path', '', "Where to write the JSON summary ('' = nowhere)"),
    Param('safety_radii', [0.0], 'Safety radius of each robot [m] (one entry: all)',
          check=floats(what='safety_radii', lo=0.0)),
    Param('pose_topic', 'vehicle/pose', "Per-robot pose topic to watch ('vehicle/pose' in "
          "simulation, 'mocap/pose' on hardware, 'progress': the robot's lock-step position, "
          'read from its progress with no other subscription), relative to robot<r>',
          check=_relative_topic),
    Param('persistent', False, 'Follow persistent sensing: margins, accumulation field'),
    Param('poll_period_s', 0.05, 'Take the waiting per-step inputs every this many '
          'seconds [steady s]', lo=0.001, hi=1.0),
    Param('margin_every', 10, 'Publish margin_true every this many steps', lo=1, hi=100000),
    Param('rho', [0.1], 'Footprint radius of each robot [m] (true margin)',
          check=floats(what='rho', lo=0.0)),
    Param('c', [1.0], 'Consumption rate of each robot (true margin)',
          check=floats(what='c', lo=0.0)),
    Param('keep_checkpoints', [''], 'Nodes whose checkpoints to keep, relative names '
          "like 'robot1/adaptation' (['']: none; see ros.node)"),
    Param('progress_log_s', 10.0, 'Log the step, phase and pace every this many seconds '
          'of wall time (0: never)', lo=0.0, hi=86400.0),
    Param('track_setpoints', False, 'Measure the tracking error pose vs setpoint of every '
          'step (vehicles that fly their setpoints: sitl, hardware)'),
    Param('state_dir', '', "Directory of the mission's state and kept checkpoints, for a "
          "restarted mission ('' = none)"),
    Param('run_id', '', 'This run: state of another run_id in state_dir is not taken'),
    Param('state_period_s', 1.0, 'Write the state every this many seconds [steady s]',
          lo=0.05, hi=3600.0),
    Param('stall_timeout_s', 60.0, 'End the run with exit code 4 and a report when the '
          "mission's step is held this long [wall s] while due (0: never)", lo=0.0,
          hi=86400.0),
    Param('expected_nodes', [''], "The run's nodes, relative names like 'robot1/follower' "
          "(['']: not known): the stall report names those never heard from"),
    Param('renew_after_s', 2.0, 'Renew the per-step subscriptions on a new DDS participant '
          "when a robot's input has stood still this long [wall s] while another robot's "
          f'is {RENEW_LAG} steps ahead (0: never)', lo=0.0, hi=3600.0),
)

#: The mission's scalar tallies written to ``mission.npz`` (see the module docstring).
TALLIES = ('kp', 'kpose', 'kprof', 'min_dist', 'min_dist_step', 'violations',
           'phase_start_uncertain', 't_wall0')
#: And the rest of ``mission.npz`` (the tracking errors, ``track_<r>_<ref>``, may be absent).
STATE_KEYS = ('run_id', 'shaping_start', 'lost_names', 'lost_counts', 'laps_names',
              'laps_values')


class MissionNode(InfopathNode):
    """Follow the phases, check separation, write the summary, end the run."""

    def __init__(self, **kwargs):
        super().__init__('mission', PARAMS, **kwargs)
        c = self.cfg
        self.N = c.n_robots
        rad = np.broadcast_to(np.asarray(c.safety_radii, dtype=float), (self.N,))
        self.safety = rad[:, None] + rad[None, :]
        self.store = StepStore()
        self.pose_store = StepStore()
        self.kp = 0
        self.kpose = 0
        self.kprof = 0
        self.shaping_start = None
        self.phase = None
        self.min_dist = np.inf
        self.min_dist_step = -1
        self.violations = 0
        self.steps_lost = {}
        self._lost_logged = {}
        self.last_laps = {}
        self.phase_start_uncertain = False
        self.paths = {}
        self.estimates = {}
        self.final_subs = False
        self.t_wall0 = time.monotonic()
        self._newest = {}               # (topic, robot) -> (newest step taken, when)
        self._renewed_t = -math.inf
        self._rematch = []              # renewed subscriptions not matched again yet
        self.pub_phase = self.create_publisher(String, 'phase', LATCHED)
        # Polled one period late: the mocap and setpoint readers keep as deep a history
        # as the TRACK ones (their writers' depth is theirs).
        qos = TRACK if c.pose_topic == 'vehicle/pose' else with_depth(SENSOR, TRACK.depth)
        for j in range(1, self.N + 1):
            self.subscribe(PointCloud2, self.robot_topic(j, 'progress'), TRACK,
                           lambda m, j=j: (self.step_of(m), cv.cloud_from_msg(
                               m, fields=('x', 'y', 'laps'), n=1,
                               field=f'robot{j}/progress')),
                           lambda m, v, j=j: self._on_progress(j, v), polled=True)
            if c.pose_topic != 'progress':
                self.subscribe(PoseStamped, self.robot_topic(j, c.pose_topic), qos,
                               lambda m: (self.step_of(m), cv.pose_from_msg(m)[0][:2]),
                               lambda m, v, j=j: self._fresh(c.pose_topic, j, v[0])
                               and self._on_pose(j, v), polled=True)
        self.profiles = {}
        self.accum = {}
        self.track = {(j, ref): TrackingError() for j in range(1, self.N + 1)
                      for ref in ('setpoint', 'progress')}
        if c.track_setpoints:
            for j in range(1, self.N + 1):
                self.subscribe(PoseStamped, self.robot_topic(j, 'setpoint'),
                               with_depth(COMMAND, TRACK.depth),
                               lambda m: (self.step_of(m), cv.pose_from_msg(m)[0][:2]),
                               lambda m, v, j=j: self._fresh('setpoint', j, v[0])
                               and self._on_tracked((j, 'setpoint'), 1, v), polled=True)
        if c.persistent:
            self.pub_margins = self.create_publisher(Float64MultiArray, 'margins', LATCHED)
            self.pub_margin_true = self.create_publisher(Float64, 'margin_true', LATCHED)
            for j in range(1, self.N + 1):
                self.subscribe(PointCloud2, self.robot_topic(j, 'speed_profile'), TRACK,
                               lambda m, j=j: (self.step_of(m), *_cloud(
                                   m, ('x', 'y', 'speed', 'S_hat'),
                                   f'robot{j}/speed_profile', min_points=3,
                                   k=self.step_of(m))),
                               lambda m, v, j=j: self._on_profile(j, v), polled=True)
            self.subscribe(PointCloud2, 'accumulation', TRACK,
                           lambda m: (self.step_of(m), _cloud(
                               m, ('x', 'y', 'phi', 'Z'), 'accumulation', min_points=1)),
                           lambda m, v: self._keep(self.accum, 0, v), polled=True)
        self.files = (MissionFiles(c.state_dir, c.run_id, TALLIES + STATE_KEYS)
                      if c.state_dir else None)
        self._keep_checkpoints([n for n in c.keep_checkpoints if n])
        self._set_phase('learning')
        self._restore_files()
        if c.state_dir:
            self.create_timer(c.state_period_s, self._write_state, clock=self._steady)
        self.end_timer = self.create_timer(0.05, self._check_end)
        self.create_timer(c.poll_period_s, self.take_polled, clock=self._steady)
        self._logged = (self.t_wall0, 0)
        # The progress watchdog (module docstring). What the nodes say on /diagnostics is
        # read while the run comes up and while a step is held, not in between.
        ns = self.get_namespace().rstrip('/')
        self.expected = [f'{ns}/{n.strip("/")}' for n in c.expected_nodes if n]
        self._prefix = f'{ns}/'
        self._statuses = {}             # node -> (its newest key/values, when received)
        self._diag_sub = None
        self._listen_t = math.inf
        self._due_since = None          # steady time since the step is due and not done
        self._heard_new_t = -math.inf   # when a node was last heard for the first time
        self._watch_k = None
        self._over = 0
        self._end_held = False
        if c.stall_timeout_s > 0:
            self.create_timer(min(1.0, c.stall_timeout_s / 4), self._watch,
                              clock=self._steady)
            if self.expected:
                self._listen()
        if c.progress_log_s > 0:
            self.create_timer(c.progress_log_s, self._log_progress, clock=self._steady)
        if c.renew_after_s > 0 and self.N > 1:
            self.create_timer(min(0.5, c.renew_after_s / 4), self._check_cut_off,
                              clock=self._steady)

    def check_params(self, v):
        """Refuse safety radii that are neither one for all robots nor one per robot."""
        if len(v['safety_radii']) not in (1, v['n_robots']):
            return (f'safety_radii: expected 1 or {v["n_robots"]} entries (n_robots), '
                    f'got {len(v["safety_radii"])}')
        return None

    def _subscribe_final(self):
        """
        Subscribe to the paths and estimates, near the end of the mission.

        They are only needed at the final step, and transient-local history (100 steps)
        brings the recent ones on subscription; reading every step of them from the start
        would cost the most expensive deserialisations of the graph for nothing.

        Decision: the final state cannot be lost because the team computes no step after
        the final one (``path_controller``: the followers hold there), so every writer's
        history keeps it until the run ends, however late or starved this reader is; the
        mission waits for it, naming what it waits for (``waiting``), and never counts it
        lost. Deeper readers alone did not do it: a reliable keep-last *writer* overwrites
        what a late reader has not taken, and a CI run lost the final step of a
        restarted environment that caught up hundreds of steps at once. The readers
        keep 1000 steps (``TRACK``) all the same: the mission's own queue must not drop it
        either (a CI run, the mission starved for more than 100 steps).
        """
        if self.final_subs:
            return
        self.final_subs = True
        for j in range(1, self.N + 1):
            self.subscribe(PointCloud2, self.robot_topic(j, 'waypoints'), TRACK,
                           lambda m, j=j: (self.step_of(m), *held_waypoints(
                               m, self.step_of(m), field=f'robot{j}/waypoints')),
                           lambda m, v, j=j: self._keep(self.paths, j, v), polled=True)
            self.subscribe(PointCloud2, self.robot_topic(j, 'estimate'), TRACK,
                           lambda m, j=j: (self.step_of(m), _cloud(
                               m, ('a_hat',), f'robot{j}/estimate', min_points=1)['a_hat']),
                           lambda m, v, j=j: self._keep(self.estimates, j, v), polled=True)

    def _set_phase(self, phase):
        if phase != self.phase:
            self.phase = phase
            self.pub_phase.publish(String(data=phase))
            self.get_logger().info(f'phase: {phase} (step {self.kp})')
            self.note('phase', phase)

    def _keep_checkpoints(self, names):
        """
        Keep the newest checkpoint of every node of ``names`` and serve it back.

        The mission is the team's observer and runs outside every robot: a robot node
        that dies and restarts finds its state here (``<node>/restore``, latched). A
        restarted mission gets the newest checkpoints again from the nodes' latched
        ``~/checkpoint``.
        """
        self._restore_pubs = {}
        for name in names:
            pub = self.create_publisher(UInt8MultiArray, f'{name}/restore', LATCHED)
            self._restore_pubs[name] = pub
            self.create_subscription(UInt8MultiArray, f'{name}/checkpoint',
                                     lambda m, name=name, pub=pub: self._on_checkpoint(
                                         name, pub, m), LATCHED)

    def _on_checkpoint(self, name, pub, msg):
        pub.publish(msg)
        if self.files is not None:
            self.files.keep(name, msg.data)

    # -- state of a restarted mission -------------------------------------------------------
    def _write_state(self):
        """Write the tallies and the newest kept checkpoints (``nodes.checkpoints``)."""
        state = {f: np.asarray(getattr(self, f)) for f in TALLIES}
        state.update(shaping_start=np.int64(-1 if self.shaping_start is None
                                            else self.shaping_start),
                     lost_names=np.asarray(list(self.steps_lost), dtype=str),
                     lost_counts=np.asarray(list(self.steps_lost.values()), dtype=np.int64),
                     laps_names=np.asarray(list(self.last_laps), dtype=str),
                     laps_values=np.asarray(list(self.last_laps.values()), dtype=float))
        for (j, ref), track in self.track.items():
            state[f'track_{j}_{ref}'] = np.asarray(track.errors, dtype=float)
        try:
            self.files.write(state)
        except OSError as exc:
            self.reject('state_dir', ValueError(f'state_dir: cannot write the state ({exc})'))

    def _restore_files(self):
        """Take back the tallies and serve the checkpoints of this run (module docstring)."""
        c = self.cfg
        if self.files is None:
            return
        try:
            state = self.files.read()
        except ValueError as exc:
            self.get_logger().warning(f'state_dir: {self.files.state_path} is not a mission '
                                      f'state ({exc}); starting afresh')
            state = None
        if state is None:
            # A fresh run: whatever another run left here is never taken.
            self.files.clear()
            return
        for f in TALLIES:
            setattr(self, f, state[f].item())
        k0 = int(state['shaping_start'])
        self.shaping_start = None if k0 < 0 else k0
        self.steps_lost = dict(zip(state['lost_names'].tolist(),
                                   state['lost_counts'].tolist()))
        self.last_laps = dict(zip(state['laps_names'].tolist(),
                                  state['laps_values'].tolist()))
        for (j, ref), track in self.track.items():
            track.errors.extend(state.get(f'track_{j}_{ref}', np.zeros(0)).tolist())
        served = []
        for name, pub in self._restore_pubs.items():
            data = self.files.checkpoint(name)
            if data is None:
                continue
            pub.publish(UInt8MultiArray(data=data))
            served.append(name)
        if self.shaping_start is not None:
            self._set_phase('shaping')
        self.get_logger().warning(
            f'a run in progress: took back the tallies of step {self.kp} (phase {self.phase})'
            f' and served {len(served)} checkpoints from {c.state_dir}')

    def _log_progress(self):
        # A run that is slow and one that is stuck look alike in a log without this line.
        now = time.monotonic()
        t, k = self._logged
        pace = (self.kp - k) * self.cfg.dt / max(now - t, 1e-9)
        self._logged = (now, self.kp)
        newest = [self.store.latest(f'laps{j}') for j in range(1, self.N + 1)]
        ahead = max((n[0] for n in newest if n is not None), default=-1)
        self.get_logger().info(f'step {self.kp} ({self.phase}; newest progress: step '
                               f'{ahead}), {pace:.2f}x real time over the last '
                               f'{now - t:.0f} s')

    def _keep(self, table, j, value):
        """
        Keep step ``k`` of a final-state stream, and prune what the mission no longer needs.

        Pruning goes by the mission's own progress, never by the newest sample: these
        streams can run far ahead of a starved mission's progress (a CI run lost the final
        step when they ran 173 steps ahead and a prune by the newest sample dropped it),
        and the final step is never pruned. ``value`` is ``(k, v)`` or, of a held message
        (``ros.lockstep``), ``(k, v, until)``: kept for every step from ``k`` to ``until``.
        """
        k, v, until = value if len(value) == 3 else (*value, value[0])
        t = table.setdefault(j, {})
        for i in range(k, until + 1):
            t[i] = v
        floor = min(k, self.kp) - 64
        kf = self.final_step()
        if min(table[j]) < floor:
            for old in [i for i in table[j] if i < floor and i != kf]:
                del table[j][old]
        self._check_end()

    def _lost(self, stream, k, names):
        """Count and log (rate-limited) a step that will never arrive on some inputs."""
        self.steps_lost[stream] = self.steps_lost.get(stream, 0) + 1
        self.note('steps_lost', ', '.join(f'{s}: {n}' for s, n in self.steps_lost.items()))
        now = time.monotonic()
        if now - self._lost_logged.get(stream, -math.inf) >= self.cfg.log_throttle_s:
            self._lost_logged[stream] = now
            self.get_logger().warning(
                f'step {k} of {", ".join(names)} is lost (its publisher has sent later '
                f'steps; this observer fell behind its history): skipped '
                f'({self.steps_lost[stream]} {stream} steps lost so far)')

    def _ready(self, stream, k, held):
        """
        Return the inputs of step ``k`` that are lost (``[]``: none), or None to wait.

        ``held`` maps each input to the steps held of it; a missing step of an input
        whose later steps are held never comes (:func:`_gone`), and is counted lost.
        """
        missing = [n for n, steps in held.items() if k not in steps]
        if not all(_gone(held[n], k) for n in missing):
            return None
        if missing:
            self._lost(stream, k, missing)
        return missing

    def _fresh(self, topic, j, k):
        """
        Tell whether step ``k`` is newer than every step taken of robot ``j``'s ``topic``.

        One writer's steps come in order, so an older one is a repeat: of a holding
        follower, or the history a renewed subscription gets back (module docstring).
        """
        key = (topic, j)
        if k <= self._newest.get(key, (-1, 0.0))[0]:
            return False
        self._newest[key] = (k, time.monotonic())
        return True

    def _check_cut_off(self):
        """
        Renew the polled subscriptions when a robot's input is cut off (:func:`cut_off`).

        After a renewal the inputs that were cut off must match their publishers again
        (discovery of the new participant) before ``renew_after_s`` counts anew: a loaded
        host that discovers slowly would otherwise renew again and again.
        """
        now, after = time.monotonic(), self.cfg.renew_after_s
        if self._rematch:
            if any(sub.get_publisher_count() == 0 for sub in self._rematch):
                return
            self._rematch = []
            self._renewed_t = now
            self._newest = {key: (k, now) for key, (k, _) in self._newest.items()}
        if now - self._renewed_t < after:
            return
        topics = {}
        for (topic, j), v in self._newest.items():
            topics.setdefault(topic, {})[j] = v
        for topic, newest in topics.items():
            cut = cut_off(newest, now, after)
            if not cut:
                continue
            top = max(newest, key=lambda j: newest[j][0])
            n = self._polled.renew()
            names = {self.resolve_topic_name(self.robot_topic(j, topic)) for j in cut}
            self._rematch = [sub for sub in self._polled.subs if sub.topic_name in names]
            self.note('subscriptions_renewed', n)
            stopped = ', '.join(f'robot{j}/{topic} at step {newest[j][0]} for '
                                f'{now - newest[j][1]:.1f} s' for j in cut)
            self.get_logger().warning(
                f'{stopped}, while robot{top}/{topic} is at step {newest[top][0]}: this '
                f'observer no longer hears that publisher; renewed its per-step '
                f'subscriptions on a new DDS participant ({n} so far)')
            return

    def _on_progress(self, j, value):
        k, cloud = value
        if not self._fresh('progress', j, k):
            return
        laps = cloud['laps'][0]
        if self.cfg.track_setpoints:
            self._on_tracked((j, 'progress'), 1, (k, np.array([cloud['x'][0], cloud['y'][0]])))
        self.store.put(f'laps{j}', k, laps)
        if self.cfg.pose_topic == 'progress':
            self._on_pose(j, (k, np.array([cloud['x'][0], cloud['y'][0]])))
        names = [f'laps{i}' for i in range(1, self.N + 1)]
        k0 = self.kp
        while (missing := self._ready('progress', self.kp,
                                      {n: self.store.steps(n) for n in names})) is not None:
            if self.shaping_start is None:
                self._phase_of_step(names, missing)
            for n in names:
                if n not in missing:
                    self.last_laps[n] = self.store.get(n, self.kp)
            self.kp += 1
        if self.kp != k0:
            self._due_since = None
        self.store.prune(self.kp - 1)
        self.waiting(self.kp, [self.robot_topic(int(n[4:]), 'progress')
                               for n in self.store.missing(self.kp, names)])
        self._check_end()

    def _phase_of_step(self, names, missing):
        """
        Start shaping at step ``kp`` once every robot has flown ``learning_laps`` laps.

        A lost step of a robot is bounded by its laps before (last seen) and after (the
        next step held): laps never decrease. Decision when the bounds straddle the
        threshold: shaping starts at the earliest possible step, and the summary says
        ``phase_start_uncertain``.
        """
        L = self.cfg.learning_laps
        lo, hi = [], []
        for n in names:
            if n in missing:
                lo.append(self.last_laps.get(n, 0.0))
                hi.append(self.store.get(n, min(i for i in self.store.steps(n)
                                                if i > self.kp)))
            else:
                lo.append(self.store.get(n, self.kp))
                hi.append(lo[-1])
        if not learning_done(hi, L):
            return
        if not learning_done(lo, L):
            self.phase_start_uncertain = True
            self.get_logger().warning(f'the step learning ended is lost; shaping is taken '
                                      f'to start at step {self.kp}, the earliest possible')
        self.shaping_start = self.kp
        self._set_phase('shaping')

    def _on_tracked(self, key, which, value):
        """Pair the pose (``which`` 0) and the reference (1) of a step (``nodes.tracking``)."""
        self.track[key].add(which, *value)

    def tracking_error(self, ref='setpoint'):
        """Return per robot the pose's distance to ``ref``: ``p50``, ``p99``, ``max``, ``n``."""
        return [self.track[j, ref].summary() for j in range(1, self.N + 1)]

    def _on_pose(self, j, value):
        k, pos = value
        if self.cfg.track_setpoints:
            self._on_tracked((j, 'setpoint'), 0, value)
            self._on_tracked((j, 'progress'), 0, value)
        self.pose_store.put(f'pose{j}', k, pos)
        names = [f'pose{i}' for i in range(1, self.N + 1)]
        while (missing := self._ready('pose', self.kpose, {
                n: self.pose_store.steps(n) for n in names})) is not None:
            if not missing and self.N > 1:
                p = np.array([self.pose_store.get(n, self.kpose) for n in names])
                d = np.linalg.norm(p[:, None] - p[None], axis=2)
                iu = np.triu_indices(self.N, 1)
                dmin = float(d[iu].min())
                if dmin < self.min_dist:
                    self.min_dist, self.min_dist_step = dmin, self.kpose
                self.violations += int(np.count_nonzero(d[iu] < self.safety[iu] - 1e-9))
            self.kpose += 1
            self.pose_store.prune(self.kpose)
        self.note('min_distance_m', f'{self.min_dist:.4f}')
        self.note('safety_violations', self.violations)

    def _on_profile(self, j, value):
        self._keep(self.profiles, j, value)
        while (missing := self._ready('speed_profile', self.kprof, {
                f'robot{i}/speed_profile': self.profiles.get(i, {})
                for i in range(1, self.N + 1)})) is not None:
            k = self.kprof
            if missing:
                self.kprof += 1
                continue
            profs = [self.profiles[i][k] for i in range(1, self.N + 1)]
            s_hat = np.array([p['S_hat'][0] for p in profs])
            self.pub_margins.publish(cv.array_to_multiarray(s_hat, ('robot',)))
            self.note('S_hat', ', '.join(f'{x:.4g}' for x in s_hat))
            # The true margin costs a chord-length table: every margin_every steps.
            if k in self.accum.get(0, {}) and k % self.cfg.margin_every == 0:
                true = self.true_margin(k)
                if true is not None:
                    self.pub_margin_true.publish(Float64(data=float(true)))
                    self.note('margin_true', f'{true:.6g}')
            self.kprof += 1

    def true_margin(self, k):
        """Return the true margin of the profiles flown at step k (SPEC (5.1))."""
        acc = self.accum.get(0, {}).get(k)
        profs = [self.profiles.get(i, {}).get(k) for i in range(1, self.N + 1)]
        if acc is None or any(p is None for p in profs):
            return None
        from ..core.speed_lp import margin_of_profile

        paths = [np.column_stack([p['x'], p['y']]) for p in profs]
        speeds = [p['speed'] for p in profs]
        pois = np.column_stack([acc['x'], acc['y']])
        rep = margin_of_profile(paths, speeds, pois, acc['phi'], np.asarray(self.cfg.c),
                                np.asarray(self.cfg.rho))
        return float(rep.margin)

    def final_step(self):
        """Return the step of the mission's final state, or None while learning."""
        if self.shaping_start is None:
            return None
        return self.shaping_start + self.cfg.shaping_steps

    def _check_end(self):
        if self.finished.done():
            return
        c = self.cfg
        kf = self.final_step()
        if kf is not None and self.kp >= kf - 50:
            self._subscribe_final()
        if kf is not None and kf < self.kp:
            # What waits in the polled histories first: the last steps' poses and
            # setpoints belong in the summary's tracking pairs (a CI run ended one
            # setpoint short of its poses, taken 50 ms later than they came). Inside a
            # take (this runs from its callbacks too) the take ends first: the next
            # check decides.
            if self._polled.taking:
                return
            self.take_polled()
            need = [(self.paths, 'waypoints'), (self.estimates, 'estimate')]
            if c.persistent:
                need.append((self.profiles, 'speed_profile'))
            tables = [(t, j, self.robot_topic(j, name)) for t, name in need
                      for j in range(1, self.N + 1)]
            if c.persistent:
                tables.append((self.accum, 0, 'accumulation'))
            missing = [name for t, j, name in tables if kf not in t.get(j, {})]
            if not missing:
                self.waiting(kf, [])
                self._end(kf, complete=True)
                return
            # Never counted lost, also when a later step came first (a reader created
            # late, on another host, once took step 191 before 190): the team holds at
            # the final step, so every writer's history keeps it (_subscribe_final).
            self.waiting(kf, missing)
        if c.duration_s > 0:
            now = self.get_clock().now().nanoseconds * 1e-9
            if now >= c.epoch_s + c.duration_s - 0.5:
                self._subscribe_final()
            if now >= c.epoch_s + c.duration_s:
                # The step's stillness, also while the graph is still coming up: a run
                # whose duration ran out before all its nodes were up was not progressing.
                held = self.still_s()
                if c.stall_timeout_s > 0 and held >= c.stale_timeout_s:
                    # Held at the end: ended by the step moving (exit 0) or by the
                    # watchdog (the stall report), not by the clock alone.
                    if not self._end_held:
                        self.get_logger().warning(
                            f'the run reached its duration with step {self.kp} held for '
                            f'{held:.1f} s: ending when it moves, or with the stall '
                            f'report after {c.stall_timeout_s:g} s held')
                    self._end_held = True
                    return
                self._end(None, complete=False)

    # -- the progress watchdog --------------------------------------------------------------
    def still_s(self):
        """Return how long the step has been due and not done [wall s] (0: not due)."""
        return 0.0 if self._due_since is None else time.monotonic() - self._due_since

    def held_s(self):
        """Return how long the step has been held [wall s]: still, and no node new since."""
        if self._due_since is None:
            return 0.0
        return time.monotonic() - max(self._due_since, self._heard_new_t)

    def _listen(self):
        """Read every node's ``/diagnostics`` (its newest status comes at once: latched)."""
        if self._diag_sub is None:
            self._listen_t = time.monotonic()
            # TRACK's depth: one latched status from each of up to 1000 writers at once.
            self._diag_sub = self.create_subscription(DiagnosticArray, '/diagnostics',
                                                      self._on_diag, TRACK)

    def _unlisten(self):
        if self._diag_sub is not None:
            self.destroy_subscription(self._diag_sub)
            self._diag_sub = None
            self._listen_t = math.inf

    def _on_diag(self, msg):
        for st in msg.status:
            if not st.name.startswith('infopath: '):
                continue
            node = st.name[len('infopath: '):]
            if not node.startswith(self._prefix):
                continue                # not this run's (another team namespace)
            if node not in self._statuses:
                self._heard_new_t = time.monotonic()    # the graph is still coming up
            self._statuses[node] = ({kv.key: kv.value for kv in st.values}, time.monotonic())

    def _watch(self):
        """
        Tell a held step from a slow one; end the run with the stall report after the timeout.

        The step counts as held once it is due on the run's clock (``t_k`` passed: not
        while step 0 waits for its epoch or a simulated clock for its start barrier), from
        then on or the last node heard from for the first time, whichever is later. The
        verdict takes two ticks past the timeout: a process starved that long first
        takes the messages queued meanwhile.
        """
        c = self.cfg
        if self._watch_k != self.kp:
            self._watch_k, self._due_since, self._over = self.kp, None, 0
            if self._diag_sub is not None and set(self.expected) <= set(self._statuses):
                self._unlisten()
            return
        if self.get_clock().now().nanoseconds * 1e-9 <= self.step_time(self.kp):
            self._due_since, self._over = None, 0
            return
        if self._due_since is None:
            self._due_since = time.monotonic()
            return
        held = self.held_s()
        if held >= min(c.stale_timeout_s, c.stall_timeout_s / 2):
            self._listen()
        if held < c.stall_timeout_s:
            self._over = 0
            return
        self._over += 1
        if self._over >= 2:
            self._stalled(held)

    def _stalled(self, held):
        """Log the stall report, write it into the summary, end with ``EXIT_STALLED``."""
        me = self.get_fully_qualified_name()
        fresh = {n: kv for n, (kv, t) in self._statuses.items() if t >= self._listen_t}
        fresh[me] = {}
        if self._wait is not None:
            k, names, since = self._wait
            fresh[me] = {'waiting_step': str(k), 'waiting_for': ', '.join(names),
                         'waiting_s': f'{time.monotonic() - since:.1f}',
                         'unmatched_inputs': ', '.join(self.unmatched_inputs())}
        known = {t for t, _ in self.get_topic_names_and_types()}

        def publishers(topic):
            if topic not in known:
                return None
            return [f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                    for i in self.get_publishers_info_by_topic(topic)]

        report = stall_report(step=self.kp, held_s=held, timeout_s=self.cfg.stall_timeout_s,
                              statuses=fresh, heard=set(self._statuses) | {me},
                              expected=self.expected, publishers=publishers,
                              at_duration_end=self._end_held)
        for line in report['lines']:
            self.get_logger().error(line)
        self._end(None, complete=False, stalled=report)

    def _end(self, kf, *, complete, stalled=None):
        self._set_phase('done')
        summary = {
            'complete': complete,
            'learning_steps': self.shaping_start,
            'shaping_steps': self.cfg.shaping_steps if complete else None,
            'final_step': kf,
            'steps_seen': self.kp,
            'robots': [],
            'min_distance_m': self.min_dist if np.isfinite(self.min_dist) else None,
            'min_distance_step': self.min_dist_step,
            'safety_violations': self.violations,
            'margins_est': None, 'margin_true': None, 'Z': None,
            'wall_time_s': time.monotonic() - self.t_wall0,
            'tracking_error': self.tracking_error() if self.cfg.track_setpoints else None,
            'plan_offset': (self.tracking_error('progress') if self.cfg.track_setpoints
                            else None),
            'steps_lost': dict(self.steps_lost),
            'subscriptions_renewed': self._polled.renewals,
            'phase_start_uncertain': self.phase_start_uncertain,
            'stalled': stalled,
        }
        if self.cfg.persistent and complete:
            summary['margins_est'] = [float(self.profiles[j][kf]['S_hat'][0])
                                      for j in range(1, self.N + 1)]
            summary['margin_true'] = self.true_margin(kf)
            summary['Z'] = self.accum[0][kf]['Z'].tolist()
        for j in range(1, self.N + 1):
            paths, ests = self.paths.get(j, {}), self.estimates.get(j, {})
            kj = kf if complete else (max(paths) if paths else None)
            ke = kf if complete else (max(ests) if ests else None)
            summary['robots'].append({
                'final_path': paths[kj].tolist() if kj is not None else None,
                'a_hat': ests[ke].tolist() if ke is not None else None})
        if self.cfg.summary_path:
            d = os.path.dirname(os.path.abspath(self.cfg.summary_path))
            os.makedirs(d, exist_ok=True)
            write_atomic(self.cfg.summary_path,
                         lambda f: f.write(json.dumps(summary, indent=1).encode()))
        how = 'stopped (the graph made no progress)' if stalled else \
            'complete' if complete else 'ended'
        self.get_logger().info(f'mission {how} at step {kf if complete else self.kp}; '
                               f'closest approach {self.min_dist:.4f} m, {self.violations} '
                               f'safety violations')
        self.summary = summary
        self.finish(EXIT_STALLED if stalled else 0)

    def on_shutdown(self):
        """Write the summary of a run stopped before its end (Ctrl-C, SIGTERM), incomplete."""
        if not self.finished.done():
            self._end(None, complete=False)

    def health(self):
        """Report the phase and separation."""
        return OK, f'{self.phase}, step {self.kp}'


def main(args=None):
    """Run the mission node."""
    return run_node(MissionNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
