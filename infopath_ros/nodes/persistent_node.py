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
Persistent sensing (per robot): speed profile, estimated margin and its gradient.

Step ``j`` (every ``profile_every``-th, as the simulator's ``Team._update_profile``): with
every robot's path of step ``j`` and this robot's estimate of step ``j``, robot ``r``
solves the joint max-margin LP-S (``core.speed_lp.team_profiles``, SPEEDLP §3.2/§7.6)
with **its own** estimate ``phi_hat_r`` at the points of interest and flies its own
component. As in the simulator, estimates below ``POI_THRESHOLD`` of the robot's largest
count as 0 and estimates at or above ``c`` are clipped just below it. Publishes:

* ``speed_profile`` (PointCloud2 at this robot's waypoints ``x, y``: ``speed`` [m/s] of the
  segment starting there, ``S_hat`` the estimated margin (SPEC (5.2)) and ``period`` [s]
  in every row);
* ``margin_gradient`` (PointCloud2 at the waypoints: ``dS_dx, dS_dy``, the envelope
  gradient of ``S_hat_r`` w.r.t. this robot's waypoints, SPEEDLP §5.3) for the switch.

Between solves, and when the LP does not solve, the last profile is kept. Both are held
messages (``ros.lockstep``, column ``hold``): published on the solve steps and when this
robot's path changes (its ``waypoints`` end their hold), each holding until the step
before the next solve (``core.rules.profile_held_until``) or the end of that path's hold,
whichever comes first; at ``profile_every = 1``, every step. Decision: a robot whose
own LP fails keeps its own profile (the simulator, which solves all at once, keeps every
robot's profile when any LP fails).

Margin guard (``guard``, the simulator's ``Team._guard``): in a shaping step the path
controllers publish their proposed moved paths (``proposal``, rounds 0..2); this node
re-solves its LP on all proposals with the estimate of its last solve and publishes
``guard`` (PointCloud2 at the POIs: ``active`` - the POIs active in the new solution - and
in every row ``bad`` (1 if ``S_hat_r`` would drop), ``round``, and the team's flags of the
round's proposals, ``moving`` (1 if any waypoint of the team still moves) and ``stopped``
(1 in round 0, or if a controller stopped a waypoint in the round before)). The path
controllers decide from the verdicts alone (the flags spare each of them reading every
robot's proposal: N² deliveries a round), stop the waypoints near the POIs of the bad
robots and propose again (see ``path_controller_node``).

Sizes (SPEC is silent; decision): this robot's path has the waypoints of
``initial_path``; another robot's path keeps those of the first path of it the node
accepts (reshaping moves waypoints, it never adds or removes one). A ``waypoints`` of
another size is dropped, counted and logged, and so is a ``proposal`` that is not a moved
path of its robot (that size, so at least 3 points) with a whole ``round`` >= 0; the node
keeps its last profile and verdicts. A proposal that arrives before any path of its robot
is held until that path fixes the size, then checked.
"""

import collections

import numpy as np
from sensor_msgs.msg import PointCloud2

from .basis import BASIS_PARAMS, make_basis
from ..core.engine import estimate_at_pois
from ..core.rules import profile_held_until, profile_solved
from ..core.speed_lp import guard_floors, guard_margins, smooth_profile, team_profiles, WarmStart
from ..ros import conversions as cv
from ..ros.lockstep import basis_values, held_waypoints, PathSizes, StepStore
from ..ros.node import InfopathNode, OK, WARN
from ..ros.parameters import CHECKPOINT_PARAMS, floats, Param
from ..ros.qos import STATE
from ..ros.spin import run_node

#: Proposals held per robot while no path of it has come (see the module docstring).
EARLY_PROPOSALS = 128


PARAMS = BASIS_PARAMS + CHECKPOINT_PARAMS + (
    Param('initial_path', [0.0, 0.0, 1.0, 0.0, 1.0, 1.0], 'Initial path of this robot '
          '[m]', check=floats(what='initial_path', even=True)),
    Param('pois', [0.5, 0.5], 'Points of interest x0, y0, ... [m]',
          check=floats(what='pois', even=True)),
    Param('rho', [0.1], 'Footprint radius of each robot [m]', check=floats(what='rho', lo=0.0)),
    Param('c', [1.0], 'Consumption rate of each robot [field units / s]',
          check=floats(what='c', lo=0.0)),
    Param('v_min', [0.1], 'Lowest speed of each robot [m/s]',
          check=floats(what='v_min', lo=0.0)),
    Param('v_max', [1.0], 'Highest speed of each robot [m/s]',
          check=floats(what='v_max', lo=0.0)),
    Param('profile_every', 1, 'Re-solve the speed profile every this many steps', lo=1,
          hi=100000),
    Param('smooth', False, 'Fly the smoothed (OSQP) profile of SPEEDLP §8'),
    Param('smooth_eps', 0.05, 'Fraction of the margin the smoothed profile may give up',
          lo=0.0, hi=1.0),
    Param('switching', True, 'Compute the margin gradient for the switch (3.4)/(5.4)'),
    Param('guard', True, "Answer the path controllers' margin-guard proposals"),
    Param('shortest_period', False, 'Fly the max-margin profile with the shortest periods '
          '(warm-started) instead of the cold dual simplex vertex'),
    Param('learning_laps', 1, 'Laps every robot learns (informational)', lo=0, hi=100),
    Param('shaping_steps', 1000, 'Path-shaping steps (informational)', lo=0),
)


class PersistentNode(InfopathNode):
    """Solve this robot's speed profile in lock step (see the module docstring)."""

    LOOP = 'planning'

    def __init__(self, **kwargs):
        super().__init__('persistent', PARAMS, robot_scoped=True, **kwargs)
        c = self.cfg
        self.region, self.basis = make_basis(c)
        self.r = c.robot
        self.pois = np.asarray(c.pois, dtype=float).reshape(-1, 2)
        self.poi_basis = self.basis.evaluate(self.pois)
        self.cc = np.asarray(c.c, dtype=float)
        self.rho = np.asarray(c.rho, dtype=float)
        self.vmin = np.asarray(c.v_min, dtype=float)
        self.vmax = np.asarray(c.v_max, dtype=float)
        self.n = len(c.initial_path) // 2
        self.k = 0
        self.speeds = np.full(self.n, self.vmax[self.r - 1])
        self.grad = np.zeros((self.n, 2))
        self.S_hat = np.inf
        self.period = np.nan
        self.ph = np.zeros(len(self.pois))
        # As engine.Team: the guard's trial LPs start from the last basis of their kind
        # (one store per round), and the last profile certifies moves without an LP.
        self.warm_guard = collections.defaultdict(WarmStart)
        self.warm_profile = WarmStart() if c.shortest_period else None
        self.last_profile = None
        self.lp_failures = 0
        self.clipped = 0
        self.store = StepStore()
        self._until = -1        # the last step the published profile holds for
        self.guard_store = StepStore()
        self.sizes_of = PathSizes(self, 'proposal', self._on_proposal, lambda d: len(d['x']),
                                  limit=EARLY_PROPOSALS, known={self.r: self.n})
        self.pub_profile = self.create_publisher(PointCloud2, 'speed_profile', STATE)
        self.pub_grad = self.create_publisher(PointCloud2, 'margin_gradient', STATE)
        self.pub_guard = self.create_publisher(PointCloud2, 'guard', STATE)
        for j in range(1, c.n_robots + 1):
            self.subscribe(PointCloud2, self.robot_topic(j, 'waypoints'), STATE,
                           lambda msg, j=j: (self.step_of(msg), held_waypoints(
                               msg, self.step_of(msg), n=self.sizes_of.get(j),
                               field=f'robot{j}/waypoints')),
                           lambda msg, v, j=j: self._put_path(j, v))
            if c.guard:
                self.subscribe(PointCloud2, self.robot_topic(j, 'proposal'), STATE,
                               lambda msg, j=j: (self.step_of(msg), self._proposal(msg, j)),
                               lambda msg, v, j=j: self.sizes_of.put(j, v))
        self.subscribe(PointCloud2, 'estimate/planning', STATE,
                       lambda msg: (self.step_of(msg), basis_values(
                           msg, self.basis.centres, 'a_hat', 'estimate')),
                       lambda msg, v: self._put('estimate', v))
        self.enable_checkpoints()

    def checkpoint_state(self):
        """Return the profile of the last solve and the counters (``ros.node``)."""
        return {'speeds': self.speeds, 'grad': self.grad, 'S_hat': np.float64(self.S_hat),
                'period': np.float64(self.period), 'ph': self.ph,
                'lp_failures': np.int64(self.lp_failures), 'clipped': np.int64(self.clipped)}

    def restore_state(self, state):
        """Take back a checkpoint and solve on from its step."""
        self.k = int(state['k'])
        self.speeds, self.grad, self.ph = state['speeds'], state['grad'], state['ph']
        self.S_hat, self.period = float(state['S_hat']), float(state['period'])
        self.lp_failures, self.clipped = int(state['lp_failures']), int(state['clipped'])
        self._until = -1        # republish: a restarted reader needs the current profile
        self._try_step()

    def check_params(self, v):
        """Refuse per-robot arrays of the wrong size and v_min >= v_max."""
        for key in ('rho', 'c', 'v_min', 'v_max'):
            if len(v[key]) != v['n_robots']:
                return f'{key}: expected {v["n_robots"]} entries (one per robot)'
        if any(lo >= hi for lo, hi in zip(v['v_min'], v['v_max'])):
            return 'v_min: must be < v_max for every robot (SPEEDLP §2.3)'
        if min(v['rho']) <= 0 or min(v['v_min']) <= 0:
            return 'rho, v_min: must be > 0'
        if v['robot'] > v['n_robots']:
            return f'robot: {v["robot"]} > n_robots {v["n_robots"]}'
        return None

    # -- inputs ---------------------------------------------------------------------------
    def _put(self, name, value):
        k, v = value
        self.store.put(name, k, v)
        self._try_step()

    def _put_path(self, j, value):
        k, (path, until) = value
        self.sizes_of.path(j, len(path))
        self.store.put_held(f'path{j}', k, path, until)
        if j == self.r:
            self.store.put_held('until', k, until, until)
        self._try_step()

    def _proposal(self, msg, j):
        """Read robot ``j``'s proposal; check its size when that robot's size is known."""
        field = f'robot{j}/proposal'
        d = cv.cloud_from_msg(msg, fields=('x', 'y', 'round', 'moving', 'stopped'),
                              n=self.sizes_of.get(j), field=field)
        if len(d['x']) < 3:
            raise ValueError(f'{field}: a moved path needs >= 3 waypoints, got {len(d["x"])}')
        rnd = d['round'][0]
        if rnd < 0 or rnd != np.floor(rnd):
            raise ValueError(f'{field}.round: expected a whole number >= 0, got {rnd}')
        return d

    def _try_step(self):
        c = self.cfg
        while True:
            k = self.k
            solve = profile_solved(k, c.profile_every)
            # The estimate only on a solve step: the adaptation sends it to the planners
            # (estimate/planning) only on the steps they may use it.
            names = [f'path{j}' for j in range(1, c.n_robots + 1)]
            names += ['estimate'] if solve else []
            missing = self.store.missing(k, names)
            if missing:
                self.waiting(k, [n.replace('path', 'robot') + '/waypoints' if n != 'estimate'
                                 else 'estimate/planning' for n in missing])
                return
            self.waiting(k, [])
            if solve:
                paths = [self.store.get(f'path{j}', k) for j in range(1, c.n_robots + 1)]
                self._solve(paths, self.store.get('estimate', k))
            if k > self._until:
                # Held messages (ros.lockstep): the profile and its gradient hold until the
                # next solve or until this robot's path changes, whichever comes first.
                self._until = min(profile_held_until(k, c.profile_every),
                                  self.store.get('until', k, k))
                self._publish(k, self._until - k)
            self._count(k)
            self.store.prune(k)
            self.k = k + 1
            self.checkpoint(self.k)

    # -- the LP ---------------------------------------------------------------------------
    def _solve(self, paths, a_hat):
        """Re-solve this robot's profile (``Team._update_profile``, robot r's share)."""
        c = self.cfg
        r = self.r - 1
        # The simulator forms every robot's row at once, (N, m) @ (m, P); the same shapes
        # give the same rounding (a matrix-vector product rounds differently, and the LP
        # turns 1e-16 into 1e-13 in the speeds).
        ph, clipped = estimate_at_pois(np.tile(a_hat, (c.n_robots, 1)), self.poi_basis, self.cc)
        ph = ph[r]
        self.clipped += int(clipped)
        rows = np.tile(ph, (c.n_robots, 1))
        tp = team_profiles(paths, self.pois, rows, self.cc, self.rho, self.vmin, self.vmax,
                           with_gradient=c.switching, flown=c.shortest_period,
                           warm=self.warm_profile)
        if tp.status[r] != 0:
            self.lp_failures += 1
            return
        self.ph = ph
        self.last_profile = tp.profiles[r]
        speeds = tp.speeds[r]
        if c.smooth:
            speeds = smooth_profile(paths, tp.profiles[r], self.pois, ph, self.cc, self.rho,
                                    self.vmin, self.vmax, eps=c.smooth_eps).speeds[r]
        self.speeds = np.asarray(speeds, dtype=float)
        self.S_hat = float(tp.estimated_margins[r])
        self.period = float(tp.periods[r])
        if c.switching:
            self.grad = np.asarray(tp.gradients[r], dtype=float)

    def _publish(self, k, hold):
        c = self.cfg
        stamp = cv.stamp_of_step(k, epoch_s=c.epoch_s, dt=c.dt)
        path = self.store.get(f'path{self.r}', k)
        if path is None:
            path = np.asarray(c.initial_path, dtype=float).reshape(-1, 2)
        n = len(path)
        s_hat = self.S_hat if np.isfinite(self.S_hat) else 1e300
        self.pub_profile.publish(cv.cloud_to_bytes(
            {'x': path[:, 0], 'y': path[:, 1], 'speed': self.speeds,
             'S_hat': np.full(n, s_hat),
             'period': np.full(n, self.period if np.isfinite(self.period) else 0.0),
             'hold': np.full(n, float(hold))}, stamp=stamp))
        self.pub_grad.publish(cv.cloud_to_bytes(
            {'x': path[:, 0], 'y': path[:, 1], 'dS_dx': np.nan_to_num(self.grad[:, 0]),
             'dS_dy': np.nan_to_num(self.grad[:, 1]), 'hold': np.full(n, float(hold))},
            stamp=stamp))

    def _count(self, k):
        self.note('step', k)
        self.count_step(k - 1)      # paths and estimate of step k: due at t_{k-1}
        self.note('S_hat', f'{self.S_hat:.6g}')
        self.note('lp_failures', self.lp_failures)
        self.note('estimate_clipped_steps', self.clipped)

    # -- the guard ------------------------------------------------------------------------
    def _on_proposal(self, j, value):
        k, d = value
        rnd = int(d['round'][0])
        self.guard_store.put(f'{j}:{rnd}', k, d)
        c = self.cfg
        names = [f'{i}:{rnd}' for i in range(1, c.n_robots + 1)]
        if self.guard_store.missing(k, names):
            return
        props = [self.guard_store.get(n, k) for n in names]
        bad, active = 0.0, np.zeros(len(self.pois))
        moving = any(p['moving'][0] > 0 for p in props)
        stopped = rnd == 0 or any(p['stopped'][0] > 0 for p in props)
        # The path controllers skip the verdict when nothing moves or nothing was stopped
        # (the simulator's early exits); answer anyway so that nobody waits.
        if moving and stopped:
            paths = [np.column_stack([p['x'], p['y']]) for p in props]
            # The bound of the last profile on the moved paths answers "no drop" as the
            # LP would (Team._guard); after a restore there is no last profile yet.
            verdict = guard_margins(paths, self.pois, self.ph[None], self.cc, self.rho,
                                    self.vmin, self.vmax, floors=guard_floors([self.S_hat]),
                                    last=[self.last_profile], warm=self.warm_guard[rnd])
            if verdict.bad[0]:
                bad = 1.0
                active[np.asarray(verdict.active[0], dtype=int)] = 1.0
        m = len(self.pois)
        self.pub_guard.publish(cv.cloud_to_bytes(
            {'x': self.pois[:, 0], 'y': self.pois[:, 1], 'active': active,
             'bad': np.full(m, bad), 'round': np.full(m, rnd),
             'moving': np.full(m, float(moving)), 'stopped': np.full(m, float(stopped))},
            stamp=cv.stamp_of_step(k, epoch_s=c.epoch_s, dt=c.dt)))
        self.guard_store.prune(k)

    def health(self):
        """Report LP failures."""
        if self.lp_failures:
            return WARN, f'{self.lp_failures} LP failures (kept the last profile)'
        return OK, f'step {self.k}, S_hat {self.S_hat:.4g}'


def main(args=None):
    """Run the persistent-sensing node."""
    return run_node(PersistentNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
