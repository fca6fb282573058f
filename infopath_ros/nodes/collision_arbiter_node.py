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
Collision arbiter (team, centralised as in thesis ch. 7): zones, holds and refused moves.

A thin node over ``core.reshaping_zones.ReshapingArbiter`` (collision zones of the current
paths, flags, Algorithm 8 with the configured stopping policy, and the rule that keeps one
robot per zone while the paths reshape), called in the simulator's order
(``engine.Team.step``):

1. step ``k`` starts when every robot's ``progress`` (position, target) and
   ``speed_profile`` (or constant ``speeds``) and ``path`` of step ``k`` are in; from
   step 1 on, the positions are first checked against the invariant (``observe``);
2. in a shaping step each path controller sends the waypoint velocities it wants
   (``move_request``: PointCloud2 at its waypoints, ``ux, uy``); the arbiter refuses the
   moves that would put two robots in one zone (``filter_moves``) and answers each robot
   (``move_reply``: ``stopped`` per waypoint, 1 = refused);
3. with the paths of step ``k + 1`` it runs the arbiter for the coming flight
   (``flight_times``) and sends every follower its ``grant`` of step ``k`` (PointCloud2,
   one point: ``flight_s``, the seconds it may fly in this step: ``dt`` to go, less to
   stop at a zone's entering edge, 0 to hold).

Look-ahead (``look_ahead`` = L steps, 10 in every launched graph, 0 = off): the robots'
progress of step ``k + 1`` is a function of what the arbiter already holds after it
granted step ``k``: their positions, targets and waypoints reached of step ``k``, the path
of ``k + 1``, the speeds of step ``k`` and its own grant (``core.paths.advance_along``, the
followers' very computation). So the arbiter may begin step ``k + 1`` on its predicted
progress and grant it without waiting for the followers, and then ``k + 2`` on the
prediction of that, and so on: up to L steps after the newest progress every robot has
sent. A follower then finds the grant of its next step already there when that step comes
due, instead of after a round trip through this node (the late-cause tally of the loop
report: nearly every late control cycle of ch. 7 waited for its grant). The chain stops
by itself at every step whose inputs are not predictions: a move step (its requests come
from the path controllers, which read that step's real progress), a step whose path or
speed profile has not come yet (a move's or a solve's result), a coverage policy's
estimate step. Decision, L = 10: the largest ``shaping_every`` of the shipped scenarios
(ch. 5's), so that every step between two move steps is granted ahead; at most 50 (the
parameter's bound), so that the 100 grants of the writer's history still reach back to a
restarted follower's checkpoint (every 20 steps) from any grant the arbiter may have
given. The prediction has to come true: the robots' progress of every predicted step is
compared with it field by field, exactly, and one that differs (a follower that flew
something else) ends the node with ``core.errors.EXIT_UNRECOVERABLE`` (logged FATAL, never
restarted), since grants were given for positions the robots are not at. The grants are
the same as without the look-ahead, bit for bit (the same inputs, in the same order), so
the graph still equals the simulator (``test/test_graph.py``); ``test/test_nodes.py``
checks that the grants of the next L steps come before their progress and no more, and
that a progress off its prediction stops the node.

It publishes the zones for viewers (``zones``, PointCloud2 of points along every zone
share: ``x, y, robot, zone``) when they change. Time is accumulated step by step
(``t += dt``) exactly as in the simulator, so the policy sees the same times.

Sizes (SPEC is silent; decision): a robot's path keeps the number of waypoints of the
first path of it the arbiter accepts (reshaping moves waypoints, it never adds or removes
one), so a later ``waypoints`` of another size is dropped, and so is a ``move_request``
that has not one velocity per waypoint of that robot's path. A request that arrives
before any path of its robot is held until that path fixes the size, then checked. A
dropped input is counted and logged; the step waits for a good one (the arbiter never
guesses a velocity).

Coverage policies (All-Time, Time-Window; ``core.reshaping_zones.ReshapingArbiter.for_team``):
the arbiter also needs the points of interest (``pois``), the footprints (``rho``), the
consumption rates (``c``) and the team's mean estimate of ``phi`` there. So it subscribes
to every robot's ``estimate`` (PointCloud2 at the basis centres, ``a_hat``), and in every
step ``k`` with ``k % profile_every == 0`` (the steps of the simulator's
``Team._update_profile``) the estimates of step ``k`` are a required input of the step.
From them it forms ``phi`` exactly as the simulator does (same operations, same order, so
the same bits): ``ph = A_hat @ K(pois)^T`` over the ``(N, m)`` stack of the estimates, each
robot's values below ``POI_THRESHOLD`` of its largest set to 0, values at or above
``c_min`` clipped to ``(1 - 1e-6) c_min``, then the mean over robots. The arbiter is built
with the phi of step 0 and every ``flight_times`` of step ``k`` gets the phi of the last
such step ``<= k``. A coverage policy needs ``use_speed_profile`` (the scenario's
persistent section); without it the node refuses to start. Decision (the arbiter cannot see
the persistent nodes' LPs): the simulator keeps the phi of its last *successful* profile
solve, the node uses the estimates of every solve step whether its LP solved or not; the
two differ only after an LP failure (counted by the persistent nodes).

Restart (``infopath launch --respawn``): the checkpoint is the clock ``t`` and the
phase; a restarted arbiter rejoins at the step the robots hold at and builds the
arbiter afresh there (:meth:`CollisionArbiterNode.restore_state`). Safe (one robot per
zone holds at every step, so it holds there), but not bit for bit the uninterrupted
run when a robot was queued at an edge at the time.
"""

import numpy as np
from sensor_msgs.msg import PointCloud2

from .basis import BASIS_PARAMS, make_basis
from ..core.collision.reshaping_zones import ReshapingArbiter
from ..core.engine import estimate_at_pois
from ..core.errors import ConfigError, EXIT_UNRECOVERABLE
from ..core.field import Region
from ..core.paths import advance_along
from ..core.rules import completed_laps, phase_of_step, profile_solved, shaping_moves
from ..ros import conversions as cv
from ..ros.lockstep import basis_values, held_waypoints, PathSizes, read_held, StepStore
from ..ros.node import InfopathNode, OK
from ..ros.parameters import CHECKPOINT_PARAMS, floats, Param
from ..ros.qos import LATCHED, STATE
from ..ros.spin import run_node

#: Move requests held per robot while no path of it has come (see the module docstring).
EARLY_REQUESTS = 128

#: The policies that rank by coverage of the points of interest (need the estimates).
COVERAGE_POLICIES = ('all_time', 'time_window1', 'time_window3')
POLICIES = ('min_time', 'greedy') + COVERAGE_POLICIES

#: The topic under ``robot<j>`` of each store name ``<prefix><j>`` (what a wait names).
_TOPICS = {'progress': 'progress', 'path': 'waypoints', 'profile': 'speed_profile',
           'estimate': 'estimate', 'request': 'move_request'}


# The basis's region is also the projection of moved waypoints.
PARAMS = BASIS_PARAMS + CHECKPOINT_PARAMS + (
    Param('n_robots', 1, 'Robots in the team', lo=1, hi=200),
    Param('safety_radius', [0.1], 'Safety radius rho_safe of each robot [m]',
          check=floats(what='safety_radius', lo=0.0)),
    Param('policy', 'min_time', 'Stopping policy: ' + ', '.join(POLICIES),
          check=lambda v: None if v in POLICIES else f'must be one of {", ".join(POLICIES)}'),
    Param('continue_cost', 'sum', "Min-Time's rule for 'continue': 'sum', 'max' or 'min'",
          check=lambda v: None if v in ('sum', 'max', 'min') else 'must be sum, max or min'),
    Param('speed_bound', [1.0], 'Upper bound of every segment speed of each robot [m/s]',
          check=floats(what='speed_bound', lo=0.0)),
    Param('waypoint_speed_ratio', 0.9, 'Waypoint speed cap / robot speed (the largest '
          'waypoint move per step)', lo=0.0, lo_open=True, hi=1.0),
    Param('use_speed_profile', False, 'Robots fly speed_profile (else constant speeds)'),
    Param('speeds', [1.0], 'Constant speed of each robot [m/s] without speed profiles',
          check=floats(what='speeds', lo=0.0)),
    Param('learning_laps', 1, 'Laps every robot learns before shaping', lo=0, hi=100),
    Param('shaping_steps', 1000, 'Path-shaping steps', lo=0),
    Param('shaping_every', 1, 'The path controllers move (and send a move_request) on '
          'every this many shaping steps (core.engine.Team.step)', lo=1, hi=1000),
    Param('pois', [0.5, 0.5], 'Points of interest x0, y0, ... [m] (coverage policies)',
          check=floats(what='pois', even=True)),
    Param('rho', [0.1], 'Footprint radius of each robot [m] (coverage policies)',
          check=floats(what='rho', lo=0.0)),
    Param('c', [1.0], 'Consumption rate of each robot [field units / s] (coverage '
          'policies)', check=floats(what='c', lo=0.0)),
    Param('profile_every', 1, 'The persistent nodes re-solve every this many steps (the '
          'estimates of those steps give phi)', lo=1, hi=100000),
    Param('look_ahead', 10, "Grant up to this many steps after the robots' newest progress "
          'from their predicted progress, 0 = off (see the module docstring)', lo=0, hi=50),
    Param('zone_sample_m', 0.01, 'Spacing of the published zone points [m]', lo=1e-4,
          hi=10.0),
)


class CollisionArbiterNode(InfopathNode):
    """Run the team's collision arbiter in lock step (see the module docstring)."""

    LOOP = 'planning'

    def __init__(self, **kwargs):
        super().__init__('collision_arbiter', PARAMS, **kwargs)
        c = self.cfg
        self.N = c.n_robots
        self.region = Region(np.asarray(c.region, dtype=float).reshape(-1, 2))
        self.coverage = c.policy in COVERAGE_POLICIES
        self.phi = None
        if self.coverage:
            _, basis = make_basis(c)
            self.pois = np.asarray(c.pois, dtype=float).reshape(-1, 2)
            self.poi_basis = basis.evaluate(self.pois)
            self.centres = basis.centres
        self.k = 0
        self.t = 0.0
        self.arb = None
        self.sizes = None
        self.shaping_start = None
        self.pending = None
        self.store = StepStore()
        self.reached = None
        self._predicted = {}       # step -> every robot's predicted progress (look-ahead)
        self._real = {j: -1 for j in range(1, self.N + 1)}   # newest progress received
        self.sizes_of = PathSizes(self, 'move_request',
                                  lambda j, v: self._put(f'request{j}', v),
                                  lambda d: len(d['ux']), limit=EARLY_REQUESTS)
        self.zones_version = None
        self.pub_grant = {}
        self.pub_reply = {}
        for j in range(1, self.N + 1):
            self.pub_grant[j] = self.create_publisher(PointCloud2,
                                                      self.robot_topic(j, 'grant'), STATE)
            self.pub_reply[j] = self.create_publisher(PointCloud2,
                                                      self.robot_topic(j, 'move_reply'), STATE)
            self.subscribe(PointCloud2, self.robot_topic(j, 'progress'), STATE,
                           lambda m, j=j: (self.step_of(m), cv.cloud_from_msg(
                               m, fields=('x', 'y', 'target', 'reached', 'laps'), n=1,
                               field=f'robot{j}/progress')),
                           lambda m, v, j=j: self._put_progress(j, v))
            self.subscribe(PointCloud2, self.robot_topic(j, 'waypoints'), STATE,
                           lambda m, j=j: (self.step_of(m), held_waypoints(
                               m, self.step_of(m), n=self.sizes_of.get(j),
                               field=f'robot{j}/waypoints')),
                           lambda m, v, j=j: self._put_path(j, v))
            self.subscribe(PointCloud2, self.robot_topic(j, 'move_request'), STATE,
                           lambda m, j=j: (self.step_of(m), cv.cloud_from_msg(
                               m, fields=('ux', 'uy'), n=self.sizes_of.get(j),
                               field=f'robot{j}/move_request')),
                           lambda m, v, j=j: self.sizes_of.put(j, v))
            if c.use_speed_profile:
                self.subscribe(PointCloud2, self.robot_topic(j, 'speed_profile'), STATE,
                               lambda m, j=j: (self.step_of(m), read_held(
                                   m, self.step_of(m), ('speed',),
                                   field=f'robot{j}/speed_profile')),
                               lambda m, v, j=j: self._put_profile(j, v))
            if self.coverage:
                self.subscribe(PointCloud2, self.robot_topic(j, 'estimate'), STATE,
                               lambda m, j=j: (self.step_of(m), basis_values(
                                   m, self.centres, 'a_hat', f'robot{j}/estimate')),
                               lambda m, v, j=j: self._put(f'estimate{j}', v))
        self.pub_zones = self.create_publisher(PointCloud2, 'zones', LATCHED)
        self.enable_checkpoints()

    def checkpoint_state(self):
        """Return the clock and the phase of step ``k`` (``ros.node``; module notes)."""
        return {'t': np.float64(self.t), 'shaping_start': np.int64(
            -1 if self.shaping_start is None else self.shaping_start)}

    def restore_state(self, state):
        """
        Rejoin the team at the newest step every robot's progress is held for.

        The robots hold there, waiting for this node. The arbiter is built afresh on that
        step's paths and positions, which keep one robot per zone (the lost arbiter kept
        them so; the constructor checks it): flags and queues start anew, so a robot
        that was waiting at an edge asks again. The time is the checkpoint's plus ``dt``
        per step since, summed as the simulator sums it, and the phase comes from the
        checkpoint or from the laps of the steps since.
        """
        c = self.cfg
        k0 = int(state['k'])
        held = [set(self.store.steps(n)) for n in self._robots('progress')]
        common = set.intersection(*held) if held else set()
        k = max([i for i in common if i >= k0], default=k0)
        start = int(state['shaping_start'])
        self.shaping_start = None if start < 0 else start
        t = float(state['t'])
        for i in range(k0, k):
            if self.shaping_start is None and i in common:
                laps = [self.store.get(f'progress{j}', i)['laps'][0]
                        for j in range(1, self.N + 1)]
                _, self.shaping_start = phase_of_step(i, laps, None,
                                                      learning_laps=c.learning_laps,
                                                      shaping_steps=c.shaping_steps)
            t += c.dt
        self.k, self.t = k, t
        self.arb, self.pending = None, None
        self._predicted = {}
        self.store.prune(k)
        self._try_step()

    def check_params(self, v):
        """Refuse per-robot arrays of the wrong size, a coverage policy without profiles."""
        coverage = v['policy'] in COVERAGE_POLICIES
        keys = ('safety_radius', 'speed_bound') + (() if v['use_speed_profile']
                                                   else ('speeds',))
        for key in keys + (('rho', 'c') if coverage else ()):
            if len(v[key]) != v['n_robots']:
                return f'{key}: expected {v["n_robots"]} entries (one per robot)'
        if min(v['safety_radius']) <= 0:
            return 'safety_radius: must be > 0'
        if coverage:
            if not v['use_speed_profile']:
                return (f'policy: {v["policy"]!r} needs persistent sensing (its points of '
                        'interest and speed profiles; use_speed_profile is false)')
            if min(v['rho']) <= 0 or min(v['c']) <= 0:
                return 'rho, c: must be > 0 (coverage policies)'
        return None

    def _put(self, name, value):
        k, v = value
        self.store.put(name, k, v)
        self._try_step()

    def _put_progress(self, j, value):
        """Take robot ``j``'s progress; check it against its prediction (look-ahead)."""
        k, d = value
        if not self._came_true(j, k, d):
            return
        self._real[j] = max(self._real[j], int(k))
        self._put(f'progress{j}', value)

    def _came_true(self, j, k, d):
        """
        Return whether robot ``j``'s progress ``d`` of step ``k`` is its prediction, if any.

        Every progress of a predicted step is compared, whichever came first. One that
        differs ends the node (module docstring, Look-ahead).
        """
        want = self._predicted.get(k, {}).get(j)
        if want is None or all(np.array_equal(d[f], want[f]) for f in want):
            return True
        self.get_logger().fatal(
            f'robot {j} reports step {k} at x, y {d["x"][0]!r}, {d["y"][0]!r}, target '
            f'{d["target"][0]:g}, {d["reached"][0]:g} waypoints reached, where the arbiter '
            f'predicted {want["x"][0]!r}, {want["y"][0]!r}, target {want["target"][0]:g}, '
            f'{want["reached"][0]:g}: its follower flew something else than the grants '
            'say; the run cannot go on safely')
        self.finish(EXIT_UNRECOVERABLE)
        return False

    def _put_path(self, j, value):
        k, (path, until) = value
        self.sizes_of.path(j, len(path))
        self.store.put_held(f'path{j}', k, path, until)
        self._try_step()

    def _put_profile(self, j, value):
        k, (d, until) = value
        self.store.put_held(f'profile{j}', k, d['speed'], until)
        self._try_step()

    # -- the step -------------------------------------------------------------------------
    def _robots(self, prefix):
        return [f'{prefix}{j}' for j in range(1, self.N + 1)]

    def _topics(self, names):
        """Return the topics of store names (``path2``: ``robot2/waypoints``), for waits."""
        out = []
        for n in names:
            prefix = n.rstrip('0123456789')
            out.append(self.robot_topic(int(n[len(prefix):]), _TOPICS[prefix]))
        return out

    def _speeds(self, k):
        c = self.cfg
        if c.use_speed_profile:
            return np.concatenate([self.store.get(n, k) for n in self._robots('profile')])
        return np.repeat(np.asarray(c.speeds, dtype=float), self.sizes)

    def _try_step(self):
        c = self.cfg
        while True:
            k = self.k
            if self.pending is None:
                names = self._robots('progress') + self._robots('path')
                if c.use_speed_profile:
                    names += self._robots('profile')
                if self.coverage and profile_solved(k, c.profile_every):
                    names += self._robots('estimate')
                missing = self.store.missing(k, names)
                if missing and self._predict_into_store(k, missing):
                    missing = self.store.missing(k, names)
                if missing:
                    self.waiting(k, self._topics(missing))
                    return
                self._begin(k)
            if self.pending == 'request':
                missing = self.store.missing(k, self._robots('request'))
                if missing:
                    self.waiting(k, self._topics(missing))
                    return
                self._filter(k)
            missing = self.store.missing(k + 1, self._robots('path'))
            if missing:
                self.waiting(k, [f'{n} (step {k + 1})' for n in self._topics(missing)])
                return
            self.waiting(k, [])
            self._grant(k)

    def _predict_into_store(self, k, missing):
        """
        Fill in the robots' missing progress of step ``k`` from its prediction; return if so.

        Only when every missing input is a progress, the progress of step ``k - L`` of
        every robot has come (L = ``look_ahead`` steps ahead at most) and ``k`` was
        predicted.
        """
        if k not in self._predicted or min(self._real.values()) < k - self.cfg.look_ahead or \
                not all(n.startswith('progress') for n in missing):
            return False
        for n in missing:
            self.store.put(n, k, self._predicted[k][int(n[len('progress'):])])
        return True

    def _predict(self, k, W1, speeds, fly):
        """Predict every robot's progress of step ``k + 1`` (the followers' advance_along)."""
        pos, tgt, done = advance_along(self.pos, self.target, self.reached, W1, self.offsets,
                                       speeds, fly)
        laps = completed_laps(done, np.asarray(self.sizes))
        self._predicted[k + 1] = {
            j: {'x': pos[j - 1, :1].copy(), 'y': pos[j - 1, 1:].copy(),
                'target': np.array([float(tgt[j - 1])]),
                'reached': np.array([float(done[j - 1])]),
                'laps': np.array([float(laps[j - 1])])}
            for j in range(1, self.N + 1)}
        # A prediction is kept until every robot's progress of its step has been compared.
        for old in [i for i in self._predicted if i <= min(self._real.values())]:
            del self._predicted[old]
        for j in range(1, self.N + 1):         # a progress that came before its prediction
            got = self.store.get(f'progress{j}', k + 1)
            if got is not None and not self._came_true(j, k + 1, got):
                return

    def _begin(self, k):
        c = self.cfg
        prog = [self.store.get(n, k) for n in self._robots('progress')]
        pos = np.array([[p['x'][0], p['y'][0]] for p in prog])
        target = np.array([int(p['target'][0]) for p in prog], dtype=np.int64)
        self.reached = np.array([int(p['reached'][0]) for p in prog], dtype=np.int64)
        laps = [p['laps'][0] for p in prog]
        paths = [self.store.get(n, k) for n in self._robots('path')]
        self.pos, self.target = pos, target
        self.W = np.concatenate(paths)
        if self.coverage and profile_solved(k, c.profile_every):
            self.phi = self._team_phi(k)
        if self.arb is None:
            self.sizes = [len(p) for p in paths]
            self.offsets = np.concatenate([[0], np.cumsum(self.sizes)]).astype(np.int64)
            vbar = np.asarray(c.speed_bound, dtype=float)
            kw = {}
            if self.coverage:
                kw = {'pois': self.pois, 'footprint_radius': np.asarray(c.rho, dtype=float),
                      'c': np.asarray(c.c, dtype=float), 'phi': self.phi}
            try:
                self.arb = ReshapingArbiter(
                    self.W, self.offsets, pos, target, self._speeds(k),
                    safety_radii=np.asarray(c.safety_radius, dtype=float), dt=c.dt,
                    speed_bound=vbar, policy=c.policy, continue_cost=c.continue_cost,
                    waypoint_step=c.waypoint_speed_ratio * vbar * c.dt * c.shaping_every,
                    **kw)
            except ValueError as exc:
                raise ConfigError('collision', c.policy, str(exc)) from exc
            self._publish_zones()
        else:
            self.arb.observe(pos, target)
        phase, self.shaping_start = phase_of_step(k, laps, self.shaping_start,
                                                  learning_laps=c.learning_laps,
                                                  shaping_steps=c.shaping_steps)
        # The multi-rate schedule: moves (and so requests) on shaping steps 0, P, 2P, ...
        moves = shaping_moves(k - self.shaping_start if phase == 'shaping' else None,
                              c.shaping_every)
        self.pending = 'request' if moves else 'grant'

    def _team_phi(self, k):
        """Return the team's mean estimate of phi at the POIs from the estimates of step k."""
        # Team._update_profile and team_phi_estimate, operation for operation: one
        # (N, m) @ (m, P) product (a matrix-vector product per robot rounds differently).
        A = np.stack([self.store.get(n, k) for n in self._robots('estimate')])
        return estimate_at_pois(A, self.poi_basis, self.cfg.c)[0].mean(axis=0)

    def _filter(self, k):
        req = [self.store.get(n, k) for n in self._robots('request')]
        u = np.concatenate([np.column_stack([d['ux'], d['uy']]) for d in req])
        _, stopped = self.arb.filter_moves(self.W, u, self.pos, self.target, dt=self.cfg.dt,
                                           project=self.region.project)
        stamp = cv.stamp_of_step(k, epoch_s=self.cfg.epoch_s, dt=self.cfg.dt)
        for j in range(1, self.N + 1):
            a, b = self.offsets[j - 1], self.offsets[j]
            self.pub_reply[j].publish(cv.cloud_to_bytes(
                {'stopped': stopped[a:b].astype(float)}, stamp=stamp))
        self.note('moves_refused', int(stopped.sum()))
        self.pending = 'grant'

    def _grant(self, k):
        c = self.cfg
        W1 = np.concatenate([self.store.get(n, k + 1) for n in self._robots('path')])
        speeds = self._speeds(k)
        fly = self.arb.flight_times(W1, self.pos, self.target, speeds, t=self.t,
                                    phi=self.phi)
        if c.look_ahead > 0:
            self._predict(k, W1, speeds, fly)
        stamp = cv.stamp_of_step(k, epoch_s=c.epoch_s, dt=c.dt)
        for j in range(1, self.N + 1):
            self.pub_grant[j].publish(cv.cloud_to_bytes({'flight_s': [float(fly[j - 1])]},
                                                        stamp=stamp))
        held = int(np.count_nonzero(fly < c.dt))
        self.note('step', k)
        self.count_step(k)
        self.note('holding', held)
        self.note('stops', int(self.arb.stops.sum()))
        self._publish_zones()
        # The simulator's clock: a float sum of dt per step, not k * dt.
        self.t += c.dt
        self.pending = None
        self.store.prune(k)
        self.k = k + 1
        self.checkpoint(self.k)

    def _publish_zones(self):
        zones = self.arb.zones
        if zones is self.zones_version:
            return
        self.zones_version = zones
        self.pub_zones.publish(cv.zones_to_msg(
            zones, sample_m=self.cfg.zone_sample_m,
            stamp=cv.stamp_of_step(self.k, epoch_s=self.cfg.epoch_s, dt=self.cfg.dt)))
        self.note('zones', zones.n_zones)

    def health(self):
        """Report holds."""
        if self.arb is not None and self.arb.holding.any():
            return OK, f'step {self.k}, holding robots {np.flatnonzero(self.arb.holding) + 1}'
        return OK, f'step {self.k}'


def main(args=None):
    """Run the collision arbiter node."""
    return run_node(CollisionArbiterNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
