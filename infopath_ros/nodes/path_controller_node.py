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
Path controller (per robot, Algorithms 2/5; persistent 3/6): one agent per waypoint.

Step ``k`` (one robot's share of ``core.engine.Team.step``):

* the phase (``core.rules.phase_of_step``): learning while some robot has flown fewer
  than ``learning_laps`` laps (every robot's ``lap_status`` of step ``k``), then
  ``shaping_steps`` path-shaping steps, then done; from the first shaping step on it is
  a count of steps;
* learning: the path stays; ``b = 0``;
* shaping: the joint Voronoi partition (4.1) of *all* robots' waypoints of step ``k``
  (``core.partition.GridPartition``, updated incrementally), this robot's estimated cell
  masses and moments with its own estimate of step ``k`` (2.10)-(2.11), the control law
  ``core.engine.waypoint_control`` (2.17)/(4.10), capped at ``waypoint_speed_ratio``
  times the robot's speed (SPEC §8, ``core.rules.cap_waypoint_speed``), masked by the
  persistent switch ``I_i`` (``core.rules.switch_moves`` on ``dS_hat/dp_i . u_i`` from
  the ``margin_gradient`` of step ``k``) when ``persistent`` is on; ``b_r`` (4.14) with the
  velocities applied (``core.engine.adaptation_b``); the waypoints move by ``dt u``,
  projected onto the region;
* done (the final step ``K_L + shaping_steps``): nothing more. The path of the final step
  is the last one published, so the follower holds its robot there and the lock step
  holds the team: the graph, like the simulator, computes no step after the final one.
  Decision: so that the mission's final state cannot be lost. The mission reads it from
  per-step writers' histories (reliable, keep last 100); a keep-last writer that ran on
  overwrote what a starved reader had not taken (a restarted environment caught up
  hundreds of steps at once and pushed the final one out). With nothing computed after
  the final step (what its nodes publish is of the final step or the one after it)
  every history keeps it until the run ends, and a late or starved reader, or one
  created late, still gets it.

Publishes ``adaptation_b`` of step ``k`` (PointCloud2 at the basis centres, fields ``b,
hold``) and the path of step ``k + 1``: ``waypoints`` (PointCloud2 ``x, y, hold``, what the
lock step reads), ``path`` (nav_msgs/Path, for viewers) every ``path_every`` steps. Both
lock-step messages are held messages (``ros.lockstep``): published when they change, each
holding for ``hold`` steps after its own as far as the schedule is known
(``core.rules.path_held_until``, ``zero_b_held_until``); at rate 1 in shaping every step.
While learning they hold up to a step before which shaping cannot start
(``core.rules.shaping_no_earlier``, from every robot's ``lap_status``), renewed when that
hold ends; a move inside a published hold (a follower's ``top_speed`` below a speed it
flew) stops the node with an error.

With ``lyapunov`` (simulation: it needs the true parameters ``a_true``) it also publishes
this robot's share of the Lyapunov-like function V (SPEC §5, (4.19)) of the state of step
``k`` on ``lyapunov`` (PointCloud2, one point, fields ``V, H``, stamp ``t_k``), on every
step it computes the cell moments (the moving shaping steps) and from those moments, so
it costs a few dot products:

    H_r = sum_{i in r} [ (W_s / 2) (kq_i - 2 p_i . kl_i + |p_i|^2 km_i) . a
                         + (W_n / 2) |p_{i+1} - p_i|^2 ]                     (4.2)
    V_r = H_r + (1/2) (a_hat_r - a)^T Gamma^-1 (a_hat_r - a)

(``core.rules.locational_cost`` and ``core.rules.lyapunov``, which the simulator sums
over the team) with this robot's waypoints ``p_i`` and estimate ``a_hat_r`` of step
``k``. The sum over the robots is V of the whole team (``core.engine.Team.metrics``, the
state after ``k`` steps). Decision: nothing in the learning phase - the controller
computes no moments then (the paths stay, so H is constant there and V changes only
through the estimates).

Rates (the multi-rate schedule of ``core.engine.Team.step``, scenario key
``phases.shaping_every = P``): the waypoints move on the shaping steps ``0, P, 2P, ...``
only, each as far as ``P`` capped steps would move it with its cell held
(``core.engine.held_cell_block``, in place of the cap above), so the margin guard's
proposals and the collision arbiter's move request carry that move; ``b`` is taken with
the velocity applied on that step and is 0 on the others; in between nothing is
published: the last ``waypoints`` and the last (zero) ``b`` hold for those steps.
``P = 1`` is the thesis's step, and the simulator runs the same schedule, so the graph
still equals it.

Pacing: the node reads an input only on the steps it uses it. A move step needs every
robot's path, its own estimate (``estimate/planning``, sent by the adaptation on the
steps no ``b`` covers yet, ``adaptation_node``), with persistent sensing the margin
gradient and the profile (held), and with a speed profile its robot's target
(``progress/planning``, sent by the follower on the steps whose next path it does not
have yet, ``follower_node``). Learning needs every robot's ``lap_status`` (held). A
step that moves nothing in shaping needs nothing: the node runs on to the next move
step (or the final one, after which it computes nothing) and waits there, so the lock
step still paces it. Decision, and why: the own ``progress`` and ``estimate`` of every
step paced it before, two deliveries per robot and step at about 300 us of CPU each on
this machine, for inputs used on one step in ``P`` (docs/graph.md, "Messages nobody
needs").
"""

from nav_msgs.msg import Path
import numpy as np
from sensor_msgs.msg import PointCloud2

from .basis import BASIS_PARAMS, make_basis
from ..core.accumulation import SwitchState
from ..core.engine import adaptation_b, cell_masses, HeldBlock
from ..core.errors import ConfigError
from ..core.partition import GridPartition, QuadratureGrid
from ..core.rules import (current_speed, locational_cost, lyapunov, path_held_until,
                          phase_of_step, segments_near, shaping_moves, shaping_no_earlier,
                          switch_moves, zero_b_held_until)
from ..ros import conversions as cv
from ..ros.lockstep import basis_values, held_waypoints, read_held, StepStore
from ..ros.node import InfopathNode
from ..ros.parameters import CHECKPOINT_PARAMS, floats, Param
from ..ros.qos import STATE
from ..ros.spin import run_node


#: The longest hold of the learning phase's messages [steps]. While learning, a follower
#: whose waypoints hold flies on without its path controller, so the path controller may
#: fall behind it by up to this many steps; the inputs it has not taken must still be in
#: their histories (qos.STATE, the last 100 messages), and a restarted one is at most
#: this and its checkpoint's interval behind (docs/faults.md). Half of that depth: a
#: follower released for hundreds of steps ran so far ahead of a path controller still
#: starting up that the progress of step 1 (then read every step) had left its history
#: (a ch. 4 launch with ``--fast``), and the lock step waited for it for ever.
LEARNING_LEAD = 50

PARAMS = BASIS_PARAMS + CHECKPOINT_PARAMS + (
    Param('initial_path', [0.0, 0.0, 1.0, 0.0, 1.0, 1.0], 'Initial path of this robot, '
          'x0, y0, x1, y1, ... [m]', check=floats(what='initial_path', even=True)),
    Param('resolution', 128, 'Quadrature lattice points per side of the region box',
          lo=4, hi=4096),
    Param('K', 1.0, 'Waypoint gain K (2.17)', lo=0.0, lo_open=True, hi=1e9),
    Param('W_s', 1.0, 'Sensing weight W_s (2.1)', lo=0.0, lo_open=True, hi=1e12),
    Param('W_n', 1.0, 'Neighbour-distance weight W_n (2.1)', lo=0.0, lo_open=True, hi=1e12),
    Param('waypoint_speed_ratio', 0.9, 'Waypoint speed cap / robot speed (SPEC §8)', lo=0.0,
          lo_open=True, hi=1.0),
    Param('speed', 1.0, "Robot's speed for the waypoint speed cap [m/s] (v_max with "
          'persistent sensing)', lo=0.0, lo_open=True, hi=100.0),
    Param('learning_laps', 1, 'Laps every robot learns before shaping', lo=0, hi=100),
    Param('shaping_steps', 1000, 'Path-shaping steps, then the team holds', lo=0),
    Param('shaping_every', 1, 'Move the waypoints every this many shaping steps (see the '
          'module docstring)', lo=1, hi=1000),
    Param('use_speed_profile', False, "Cap waypoint speeds with the robot's current "
          'speed from speed_profile (persistent sensing) instead of speed'),
    Param('persistent', False, 'Persistent informative controller: switch waypoints off '
          'when their motion lowers the estimated margin (3.4)/(5.4)'),
    Param('tau_dwell', 0.009, 'Dwell time of the switch [s]', lo=0.0, hi=3600.0),
    Param('collision', False, 'Collision avoidance: the collision arbiter may refuse '
          'waypoint moves (move_request / move_reply)'),
    Param('guard', False, 'Margin guard: stop moves that would lower an estimated margin '
          "(the simulator's Team._guard; needs the persistent nodes)"),
    Param('pois', [0.5, 0.5], 'Points of interest x0, y0, ... [m] (guard)',
          check=floats(what='pois', even=True)),
    Param('guard_radius', 0.1, 'Largest footprint radius of the team [m] (guard)', lo=0.0,
          lo_open=True, hi=1e6),
    Param('altitude_m', 1.0, 'Altitude of the published path [m]', lo=0.0, hi=1000.0),
    Param('lyapunov', False, "Publish this robot's share of V (4.19) on 'lyapunov' "
          'whenever the cell moments are computed; needs the true a_true (simulation)'),
    Param('a_true', [1.0], 'True parameters a of phi = K^T a, one per basis function '
          '(lyapunov only: V is evaluated with the true phi, SPEC §5)',
          check=floats(what='a_true', lo=0.0)),
    Param('Gamma', [1.0], 'Diagonal of the adaptation gain Gamma, one entry per basis '
          "function (lyapunov only; the adaptation node's Gamma)",
          check=floats(what='Gamma', lo=1e-300)),
    Param('path_every', 10, 'Publish nav_msgs/Path every this many steps (the lock step '
          'reads the waypoints cloud of every step)', lo=1, hi=100000),
)


class PathControllerNode(InfopathNode):
    """Shape one robot's path over the joint partition (see the module docstring)."""

    LOOP = 'planning'

    def __init__(self, **kwargs):
        super().__init__('path_controller', PARAMS, robot_scoped=True, **kwargs)
        c = self.cfg
        self.region, self.basis = make_basis(c)
        self.m = self.basis.size
        self.r = c.robot
        self.path = np.asarray(c.initial_path, dtype=float).reshape(-1, 2)
        if len(self.path) < 3:
            raise ConfigError('initial_path', c.initial_path, 'needs >= 3 waypoints')
        self.n = len(self.path)
        idx = np.arange(self.n)
        self.nxt, self.prv = (idx + 1) % self.n, (idx - 1) % self.n
        self.k = 0
        self.shaping_start = None
        self.partition = None
        self.grid = None
        self.sizes = None
        self.switch = SwitchState.initial(self.n)
        self.store = StepStore()
        centres = self.basis.centres
        self._xy = {'x': centres[:, 0], 'y': centres[:, 1]}
        self.pub_path = self.create_publisher(Path, 'path', STATE)
        self.pub_waypoints = self.create_publisher(PointCloud2, 'waypoints', STATE)
        self.pub_b = self.create_publisher(PointCloud2, 'adaptation_b', STATE)
        if c.lyapunov:
            self.a_true = np.asarray(c.a_true, dtype=float)
            self.gamma = np.asarray(c.Gamma, dtype=float)
            self.pub_lyapunov = self.create_publisher(PointCloud2, 'lyapunov', STATE)
        self.guarding = None
        self.colliding = None
        self._last_path_k = -10 ** 9
        self._wp_until = -1        # the last step the published waypoints hold for
        self._learning_bound = None   # shaping_no_earlier of the step being finished
        self._b_until = -1         # and the published b
        self._moving_mask = np.ones(self.n, dtype=bool)
        self._block = None         # the move step's HeldBlock (core.engine)
        self.guard_store = StepStore()
        if c.collision:
            self.pub_request = self.create_publisher(PointCloud2, 'move_request', STATE)
            self.subscribe(PointCloud2, 'move_reply', STATE,
                           lambda msg: (self.step_of(msg), cv.cloud_from_msg(
                               msg, fields=('stopped',), n=self.n,
                               field='move_reply')['stopped']),
                           self._on_reply)
        if c.guard:
            self.pois = np.asarray(c.pois, dtype=float).reshape(-1, 2)
            self.pub_proposal = self.create_publisher(PointCloud2, 'proposal', STATE)
            for j in range(1, c.n_robots + 1):
                self.subscribe(PointCloud2, self.robot_topic(j, 'guard'), STATE,
                               lambda msg, j=j: (self.step_of(msg), _verdict(
                                   msg, len(self.pois), f'robot{j}/guard')),
                               lambda msg, v, j=j: self._on_verdict(j, v))
        # The phase: every robot's lap_status while learning (dropped once shaping begins,
        # see _phase). The own robot's target caps the moves with a speed profile: its
        # follower sends it on the steps this node may move on (progress/planning).
        if c.use_speed_profile:
            self.subscribe(PointCloud2, 'progress/planning', STATE,
                           lambda msg: (self.step_of(msg), cv.cloud_from_msg(
                               msg, fields=('target',), n=1, field='progress/planning')),
                           lambda msg, v: self._on_progress(v))
        self._lap_subs = []
        for j in range(1, c.n_robots + 1):
            self._lap_subs.append(self.subscribe(
                PointCloud2, self.robot_topic(j, 'lap_status'), STATE,
                lambda msg, j=j: self._held(msg, read_held(
                    msg, self.step_of(msg), ('done',), n=1, field=f'robot{j}/lap_status'),
                    'done'),
                lambda msg, v, j=j: self._on_lap_status(j, v)))
            if j != self.r:
                self.subscribe(PointCloud2, self.robot_topic(j, 'waypoints'), STATE,
                               lambda msg, j=j: self._held(msg, held_waypoints(
                                   msg, self.step_of(msg), field=f'robot{j}/waypoints')),
                               lambda msg, v, j=j: self._put(f'path{j}', v))
        self.subscribe(PointCloud2, 'estimate/planning', STATE,
                       lambda msg: (self.step_of(msg), basis_values(
                           msg, self.basis.centres, 'a_hat', 'estimate')),
                       lambda msg, v: self._put('estimate', v))
        if c.use_speed_profile:
            self.subscribe(PointCloud2, 'speed_profile', STATE,
                           lambda msg: self._held(msg, read_held(
                               msg, self.step_of(msg), ('speed',), n=self.n,
                               field='speed_profile'), 'speed'),
                           lambda msg, v: self._put('profile', v))
        if c.persistent:
            self.subscribe(PointCloud2, 'margin_gradient', STATE,
                           lambda msg: self._gradient(msg),
                           lambda msg, v: self._put('gradient', v))
        self.store.put(f'path{self.r}', 0, self.path)
        self.enable_checkpoints()
        self._publish_path()

    def checkpoint_state(self):
        """Return the path of step ``k``, the phase and the switches (``ros.node``)."""
        return {'path': self.path, 'shaping_start': np.int64(
                    -1 if self.shaping_start is None else self.shaping_start),
                'switch_on': self.switch.on, 'switch_t_up': self.switch.t_up,
                'moving_mask': self._moving_mask, 'last_path_k': np.int64(self._last_path_k)}

    def restore_state(self, state):
        """
        Take back a checkpoint, republish its path and shape on.

        The joint partition is rebuilt from the waypoints at the next moving step: the
        incremental one equals a fresh one in its labels exactly and in its moments to
        round-off (``core.partition.GridPartition.update``), so the recovered run agrees
        with an uninterrupted one to round-off, not bit for bit.
        """
        self.k = int(state['k'])
        self.path = state['path'].copy()
        start = int(state['shaping_start'])
        self.shaping_start = None if start < 0 else start
        if self.shaping_start is not None:
            self._drop_lap_status()
        self.switch = SwitchState(on=state['switch_on'].copy(), t_up=state['switch_t_up'].copy())
        self._moving_mask = state['moving_mask'].copy()
        self._last_path_k = int(state['last_path_k'])
        self._wp_until = self._b_until = -1     # republish: a restarted reader needs them
        self.partition = None
        self.store.put(f'path{self.r}', self.k, self.path)
        self._publish_path()
        self._try_step()

    def check_params(self, v):
        """Refuse a robot index outside the team and per-basis arrays of the wrong size."""
        if v['robot'] > v['n_robots']:
            return f'robot: {v["robot"]} > n_robots {v["n_robots"]}'
        if v['lyapunov']:
            m = v['basis_grid'][0] * v['basis_grid'][1]
            for key in ('a_true', 'Gamma'):
                if len(v[key]) != m:
                    return f'{key}: expected {m} entries (basis_grid), got {len(v[key])}'
        return None

    # -- inputs ---------------------------------------------------------------------------
    def _gradient(self, msg):
        k = self.step_of(msg)
        d, until = read_held(msg, k, ('dS_dx', 'dS_dy'), n=self.n, field='margin_gradient')
        return k, np.column_stack([d['dS_dx'], d['dS_dy']]), until

    def _held(self, msg, read, column=None):
        """Return ``(k, value, until)`` of a held message read as ``(value, until)``."""
        value, until = read
        return self.step_of(msg), value if column is None else value[column], until

    def _put(self, name, value):
        k, v, until = value if len(value) == 3 else (*value, value[0])
        self.store.put_held(name, k, v, until)
        self._try_step()

    def _on_progress(self, value):
        k, d = value
        self.store.put('target', k, int(d['target'][0]))
        self._try_step()

    def _on_lap_status(self, j, value):
        k, done, until = value
        # The value is (done, the last step of its hold): a robot not done yet surely is
        # not up to that step (core.rules.laps_not_done_until).
        self.store.put_held(f'laps{j}', k, (bool(done[0]), until), until)
        self._try_step()

    # -- the step -------------------------------------------------------------------------
    def _phase(self, k):
        """Return 'learning', 'shaping' or 'done' for step k (needs everyone's lap_status)."""
        c = self.cfg
        laps = None
        if self.shaping_start is None:
            # A robot that has flown its laps counts them all (phase_of_step's rule).
            laps = [c.learning_laps if self.store.get(f'laps{j}', k)[0] else 0
                    for j in range(1, c.n_robots + 1)]
        phase, start = phase_of_step(k, laps, self.shaping_start,
                                     learning_laps=c.learning_laps,
                                     shaping_steps=c.shaping_steps)
        if start is not None and self.shaping_start is None:
            self.shaping_start = start
            self._drop_lap_status()
        return phase

    def _drop_lap_status(self):
        """
        Unsubscribe from every robot's lap_status once the phase is fixed.

        Decision: after shaping begins the phase is a count of steps, and this node is
        paced by the inputs of its move steps (module docstring, Pacing). Decision, and
        why lap_status rather than
        the robots' progress: the progress of every robot every step cost a path
        controller N deliveries a step while learning (N^2 = 100 a step for ch. 5's
        team), the held lap_status one per robot and hold.
        """
        for sub in self._lap_subs:
            self.unsubscribe(sub)
        self._lap_subs = []

    def _try_step(self):
        c = self.cfg
        while self.guarding is None and self.colliding is None:
            k = self.k
            # Everyone's lap_status of step k until shaping begins gives the phase; after
            # it the phase is a count of steps. The inputs of a move step pace this node
            # with the team (the module docstring, Pacing).
            laps = ([f'laps{j}' for j in range(1, c.n_robots + 1)]
                    if self.shaping_start is None else [])
            missing = self.store.missing(k, laps)
            phase = None if missing else self._phase(k)
            moves = shaping_moves(k - self.shaping_start if phase == 'shaping' else None,
                                  c.shaping_every)
            if moves:
                names = [f'path{j}' for j in range(1, c.n_robots + 1)] + ['estimate']
                if c.use_speed_profile:
                    names += ['profile', 'target']
                if c.persistent:
                    names.append('gradient')
                missing = self.store.missing(k, names)
            if missing:
                self.waiting(k, [_topic_of(n) for n in missing])
                return
            self.waiting(k, [])
            self.note('phase', phase)
            if phase == 'done':
                return      # the team's final step: nothing after it (module docstring)
            if not moves:
                self._finish(k, np.zeros_like(self.path), None)
                continue
            u, km, kl = self._control(k)
            if not c.guard:
                self._after_moves(k, u, (km, kl))
                continue
            self.guarding = {'k': k, 'round': 0, 'u': u, 'moving': self._moving_mask.copy(),
                             'mom': (km, kl), 'stopped': True}
            self._propose()
        self._guard_check()

    def _no_earlier(self, k):
        """
        Return the step before which shaping cannot start, from the team at step ``k``.

        ``core.rules.shaping_no_earlier`` on the holds of the robots' ``lap_status`` of
        step ``k`` that have not flown their laps: so the waypoints and the zero ``b`` of
        the learning phase hold up to that step rather than one step, and the persistent
        nodes' profiles with them.
        """
        status = [self.store.get(f'laps{j}', k) for j in range(1, self.cfg.n_robots + 1)]
        return shaping_no_earlier(k, [until for done, until in status if not done])

    def _control(self, k):
        """Return the waypoint velocities of step k (2.17), capped and switched."""
        c = self.cfg
        paths = [self.store.get(f'path{j}', k) for j in range(1, c.n_robots + 1)]
        sizes = [len(p) for p in paths]
        allp = np.concatenate(paths)
        if self.partition is None or sizes != self.sizes:
            if self.grid is None:
                self.grid = QuadratureGrid.from_region(self.region, c.resolution)
            self.partition = GridPartition(self.grid, self.basis, allp)
            self.sizes = sizes
        else:
            self.partition.update(allp)
        off = int(np.sum(sizes[:self.r - 1]))
        sl = slice(off, off + self.n)
        km, kl = self.partition.km[sl], self.partition.kl[sl]
        a = self.store.get('estimate', k)
        p = self.path
        if c.lyapunov:
            self._publish_lyapunov(k, sl, a)
        # A per-waypoint row (as the engine's a_hat[robot_of]) keeps the einsum path.
        M_hat, L_hat = cell_masses(km, kl, np.tile(a, (self.n, 1)), c.W_s)
        # The cap uses the speed the robot flies now: its current segment's (SPEC §8).
        speed_now = c.speed
        if c.use_speed_profile:
            speed_now = float(current_speed(self.store.get('profile', k),
                                            [self.store.get('target', k)], [0, self.n])[0])
        # as the simulator's Team.step: the block of P held steps, restricted to the
        # waypoints the switch (and below, the guard) leaves moving
        self._block = HeldBlock(p, self.prv, self.nxt, M_hat, L_hat,
                                c.waypoint_speed_ratio * speed_now, K=c.K, W_n=c.W_n,
                                dt=c.dt, steps=c.shaping_every)
        u = self._block.velocity()
        moving = np.ones(self.n, dtype=bool)
        if c.persistent:
            moving, self.switch = switch_moves(self.store.get('gradient', k), u, self.switch,
                                               self.step_time(k), c.tau_dwell)
        self._block.restrict(u, moving)
        self._moving_mask = moving
        return u, km, kl

    def _publish_lyapunov(self, k, sl, a_hat):
        """
        Publish this robot's share of V and H of step ``k`` (module docstring, (4.2), (4.19)).

        The moments are those of the partition of step ``k`` that the control law uses. A
        value that overflows (absurd but finite parameters) is not published: a cloud
        must be finite, and the step must not fail over a diagnostic output.
        """
        c, part, p = self.cfg, self.partition, self.path
        with np.errstate(over='ignore', invalid='ignore'):
            H = locational_cost(part.kq[sl], part.kl[sl], part.km[sl], p, p[self.nxt],
                                self.a_true, W_s=c.W_s, W_n=c.W_n)
            V = lyapunov(H, a_hat, self.a_true, self.gamma)
        if not (np.isfinite(V) and np.isfinite(H)):
            self.note('lyapunov', f'step {k}: not finite, not published')
            return
        self.pub_lyapunov.publish(cv.cloud_to_bytes(
            {'V': [V], 'H': [H]}, stamp=cv.stamp_of_step(k, epoch_s=c.epoch_s, dt=c.dt)))
        self.note('V', f'{V:.9g}')

    def _finish(self, k, u, mom):
        """Apply the velocities of step k: publish b of step k and the path of k + 1."""
        c = self.cfg
        b = np.zeros(self.m)
        learning = self.shaping_start is None
        # Capped at LEARNING_LEAD steps ahead: the hold lets the followers fly on without
        # this node, and no further than its readers' histories reach.
        self._learning_bound = min(self._no_earlier(k), k + 1 + LEARNING_LEAD) \
            if learning else None
        if mom is not None:
            if k + 1 <= self._wp_until:
                raise RuntimeError(
                    f'step {k} moves the waypoints, but their last message said they '
                    f"hold until step {self._wp_until}: a follower's top_speed is below a "
                    'speed it flew')
            km, kl = mom
            b = adaptation_b(km, kl, self.path, u, c.W_s, np.array([0, self.n]))[0]
            self.path = self.region.project(self.path + c.dt * u)
            moving = np.any(u != 0, axis=1)
            self.note('waypoints_moving', f'{int(moving.sum())}/{self.n}')
        self.k = k + 1
        self.store.prune(k)
        self.store.put(f'path{self.r}', self.k, self.path)
        if k > self._b_until:
            # Held messages (ros.lockstep): a move's b holds for its step, the 0 of a step
            # that moves nothing up to the next move step.
            until = k if mom is not None else zero_b_held_until(
                k, self.shaping_start, shaping_every=c.shaping_every,
                shaping_steps=c.shaping_steps, no_earlier=self._learning_bound)
            self._b_until = until
            self.pub_b.publish(cv.cloud_to_bytes(
                {'x': self._xy['x'], 'y': self._xy['y'], 'b': b,
                 'hold': np.full(self.m, float(until - k))},
                stamp=cv.stamp_of_step(k, epoch_s=c.epoch_s, dt=c.dt)))
        self._publish_path()
        self.checkpoint(self.k)

    # -- the margin guard (the simulator's Team._guard, distributed) ----------------------
    def _propose(self):
        g = self.guarding
        c = self.cfg
        new = self.region.project(self.path + c.dt * g['u'])
        g['new'] = new
        n = self.n
        self.pub_proposal.publish(cv.cloud_to_bytes(
            {'x': new[:, 0], 'y': new[:, 1], 'round': np.full(n, g['round']),
             'moving': np.full(n, float(g['moving'].any())),
             'stopped': np.full(n, float(g['stopped']))},
            stamp=cv.stamp_of_step(g['k'], epoch_s=c.epoch_s, dt=c.dt)))

    def _on_verdict(self, j, value):
        k, d = value
        self.guard_store.put(f'verdict{j}:{int(d["round"][0])}', k, d)
        self._guard_check()

    def _guard_check(self):
        """
        Run the guard rounds of the pending step once every robot's messages are in.

        Round ``i``: every path controller proposes its moved path (with whether any of its
        waypoints still moves and whether it stopped one in round ``i - 1``), every
        persistent node answers whether its ``S_hat`` would drop, which POIs are then
        active, and the team's flags of the proposals it checked (any waypoint moving, any
        stopped). With all answers every controller takes the same decision the simulator
        takes for the whole team: accept (nobody's margin drops), stop the waypoints near
        the active POIs of the robots whose margin drops and propose again, or - no POI to
        blame, nothing stopped, three rounds used - stop every waypoint. Every verdict
        of a round was formed from the same proposals, so the flags are read from all of
        them (any).
        """
        c = self.cfg
        while self.guarding is not None:
            g = self.guarding
            k, i = g['k'], g['round']
            robots = range(1, c.n_robots + 1)
            names = [f'verdict{j}:{i}' for j in robots]
            missing = self.guard_store.missing(k, names)
            if missing:
                self.waiting(k, [f'robot{n[7:].split(":")[0]}/guard' for n in missing])
                return
            self.waiting(k, [])
            verdicts = [self.guard_store.get(f'verdict{j}:{i}', k) for j in robots]
            u = g['u']
            any_moving = any(v['moving'][0] > 0 for v in verdicts)
            any_stopped = any(v['stopped'][0] > 0 for v in verdicts)
            decision = None
            if not any_moving:
                decision = 'accept'              # nothing moves: u is 0 already
            elif not any_stopped:
                decision = 'stop all'
            else:
                bad = [v['bad'][0] > 0 for v in verdicts]
                if not any(bad):
                    decision = 'accept'
                else:
                    worse = np.zeros(len(self.pois), dtype=bool)
                    for v, is_bad in zip(verdicts, bad):
                        if is_bad:
                            worse |= v['active'] > 0
                    if not worse.any() or i == 2:
                        decision = 'stop all'
                    else:
                        near = segments_near(self.path, g['new'], self.pois[worse],
                                             c.guard_radius, self.nxt, self.prv)
                        stop = near & g['moving']
                        g['moving'] = g['moving'] & ~stop
                        self._block.restrict(u, g['moving'])     # as Team._guard
                        g['stopped'] = bool(stop.any())
                        g['round'] = i + 1
                        self._propose()
                        continue
            if decision == 'stop all':
                u[:] = 0.0
            self.guarding = None
            self.guard_store.prune(k + 1)
            self._after_moves(k, u, g['mom'])
            self._try_step()
            return

    # -- collision avoidance: the arbiter may refuse moves --------------------------------
    def _after_moves(self, k, u, mom):
        """Send the moves to the collision arbiter, or apply them."""
        if not self.cfg.collision:
            self._finish(k, u, mom)
            return
        self.colliding = {'k': k, 'u': u, 'mom': mom}
        self.pub_request.publish(cv.cloud_to_bytes(
            {'x': self.path[:, 0], 'y': self.path[:, 1], 'ux': u[:, 0], 'uy': u[:, 1]},
            stamp=cv.stamp_of_step(k, epoch_s=self.cfg.epoch_s, dt=self.cfg.dt)))
        self._collision_check()

    def _on_reply(self, msg, value):
        k, stopped = value
        self.store.put('reply', k, stopped)
        self._collision_check()
        self._try_step()

    def _collision_check(self):
        col = self.colliding
        if col is None:
            return
        stopped = self.store.get('reply', col['k'])
        if stopped is None:
            self.waiting(col['k'], ['move_reply'])
            return
        u = col['u']
        u[stopped > 0] = 0.0
        self.colliding = None
        self.note('moves_refused', int(np.count_nonzero(stopped)))
        self._finish(col['k'], u, col['mom'])

    def _publish_path(self):
        """
        Publish the path of step ``self.k``: ``waypoints`` when held no more, ``path`` less.

        The lock step reads the compact ``waypoints`` cloud, a held message (module
        docstring): sent when the last one's hold has ended, so every step at rate 1 and
        while learning, after each move on a schedule. The ``nav_msgs/Path`` (for
        viewers and outside consumers) goes out every ``path_every`` steps and whenever
        the path has changed since the last one, at most every ``path_every`` steps, and
        on the step shaping ends.
        """
        c = self.cfg
        stamp = cv.stamp_of_step(self.k, epoch_s=c.epoch_s, dt=c.dt)
        if self.k > self._wp_until:
            until = path_held_until(self.k, self.shaping_start, shaping_every=c.shaping_every,
                                    shaping_steps=c.shaping_steps,
                                    no_earlier=self._learning_bound)
            self._wp_until = until
            self.pub_waypoints.publish(cv.waypoints_to_bytes(self.path, stamp=stamp,
                                                             hold=until - self.k))
        last = self.shaping_start is not None and \
            self.k == self.shaping_start + c.shaping_steps
        if self.k - self._last_path_k >= c.path_every or last or self.k == 0:
            self.pub_path.publish(cv.path_to_msg(self.path, stamp=stamp, z=c.altitude_m))
            self._last_path_k = self.k
        self.note('step', self.k)
        self.count_step(self.k - 1)     # step k - 1 computed: due at t_{k-1}


def _verdict(msg, m, field):
    """
    Read a persistent node's guard verdict.

    Per POI ``active``; ``round``, ``bad`` and the team's flags ``moving``, ``stopped``
    (the same in every row; the first is used).
    """
    return cv.cloud_from_msg(msg, fields=('round', 'bad', 'active', 'moving', 'stopped'),
                             n=m, field=field)


def _topic_of(name):
    """Return the topic a StepStore name comes from (for diagnostics)."""
    for prefix, topic in (('laps', 'lap_status'), ('path', 'waypoints')):
        if name.startswith(prefix) and name[len(prefix):].isdigit():
            return f'robot{name[len(prefix):]}/{topic}'
    return {'estimate': 'estimate/planning', 'gradient': 'margin_gradient',
            'profile': 'speed_profile', 'target': 'progress/planning'}.get(name, name)


def main(args=None):
    """Run the path controller node."""
    return run_node(PathControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
