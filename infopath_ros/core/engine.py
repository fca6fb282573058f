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
The informative-path engine: waypoint control, adaptation with consensus, traversal.

One :class:`Team` advances every robot of a scenario by one step ``dt``:

* layer 1 (per robot, Algorithms 1/4): the robot flies its closed path at its speed,
  measures ``phi`` at its position and updates its estimate ``a_hat`` by the adaptation
  law with projection and consensus, (4.11)-(4.17);
* layer 2 (per waypoint, Algorithms 2/5): every waypoint moves by the control law
  (2.17)/(4.10) over the joint Voronoi partition of all waypoints (4.1).

The per-robot pieces (:func:`waypoint_control`, :func:`adaptation_b`,
:func:`adaptation_step`, :func:`consensus_weights` here, the phase, the measurement
integrals, the speed cap, the switch, the guard's segments and ``H``/``V`` in
``core.rules``) are plain functions so that the ROS nodes call exactly what the
in-process simulator calls.
"""

import collections
from dataclasses import dataclass

import numpy as np

from .accumulation import coverage_indicators, simulate_accumulation, SwitchState
from .collision.reshaping_zones import ReshapingArbiter
from .partition import GridPartition, QuadratureGrid
from .paths import advance_along
from .rules import (cap_waypoint_speed, completed_laps, current_speed, learning_weight,
                    locational_cost, lyapunov, measurement_update, profile_solved,
                    segments_near, shaping_moves, switch_moves)
from .speed_lp import (guard_floors, guard_margins, margin_of_profile, smooth_profile,
                       team_profiles, WarmStart)


#: Relative threshold on ``phi_hat`` below which a point is not of interest (see
#: :func:`estimate_at_pois`).
POI_THRESHOLD = 1e-3


def cell_masses(km, kl, a_rows, W_s):
    """
    Return the masses and first moments of the cells for given parameters.

    ``M_i = W_s INT_{V_i} K^T a`` and ``L_i = W_s INT_{V_i} q K^T a`` ((2.2)-(2.3), or
    the estimated (2.10)-(2.11) with ``a_rows`` the estimate of each waypoint's robot).

    Parameters
    ----------
    km : (n, m) ndarray
        ``INT_{V_i} K dq``.
    kl : (n, 2, m) ndarray
        ``INT_{V_i} q K^T dq``.
    a_rows : (m,) or (n, m) ndarray
        Parameters, one row per waypoint or one vector for all.
    W_s : float
        Sensing weight.

    Returns
    -------
    M : (n,) ndarray
    L : (n, 2) ndarray

    """
    a = np.asarray(a_rows, dtype=float)
    if a.ndim == 1:
        return W_s * (km @ a), W_s * (kl @ a)
    return W_s * np.einsum('im,im->i', km, a), W_s * np.einsum('icm,im->ic', kl, a)


def estimate_at_pois(a_hat, poi_basis, c):
    """
    Return the robots' estimates of phi at the points of interest, as the speed LPs take them.

    ``a_hat @ poi_basis.T`` (one ``(N, m) @ (m, P)`` product: every caller forms the whole
    team's rows, so the rounding is the same everywhere), then the two readings of the
    model: "points of interest satisfy phi_hat(q) > 0" (3.2) with a tolerance - values
    below ``POI_THRESHOLD`` times a robot's largest count as 0 (an estimate of a zero
    parameter converges to 0 from above and leaves values of 1e-7 that no path needs to
    cover) - and ``c > phi`` (SPEC §6): values at or above ``min(c)`` are clipped just
    below it.

    Parameters
    ----------
    a_hat : (N, m) array_like
        Every robot's parameter estimate.
    poi_basis : (P, m) array_like
        The basis at the points of interest.
    c : array_like
        Consumption rates (their minimum bounds the estimates).

    Returns
    -------
    ph : (N, P) ndarray
    clipped : bool
        Some value was clipped.

    """
    ph = np.asarray(a_hat, dtype=float) @ np.asarray(poi_basis, dtype=float).T
    ph = np.where(ph > POI_THRESHOLD * ph.max(axis=1, keepdims=True), ph, 0.0)
    ceiling = (1.0 - 1e-6) * float(np.min(c))
    clipped = bool(np.any(ph >= ceiling))
    return (np.minimum(ph, ceiling) if clipped else ph), clipped


def waypoint_control(p, p_prev, p_next, M_hat, L_hat, *, K, W_n):
    """
    Compute the waypoint control law (2.17)/(4.10).

    ``alpha_i = W_n (p_{i+1} + p_{i-1} - 2 p_i)``, ``beta_i = M_hat_i + 2 W_n`` and
    ``u_i = K (M_hat_i e_hat_i + alpha_i) / beta_i`` with
    ``M_hat_i e_hat_i = L_hat_i - M_hat_i p_i`` (no division by the mass, so an empty
    cell is handled exactly: it only feels its path neighbours).

    Parameters
    ----------
    p, p_prev, p_next : (n, 2) ndarray
        Waypoints and their path neighbours [m].
    M_hat : (n,) ndarray
        Estimated cell masses.
    L_hat : (n, 2) ndarray
        Estimated first moments.
    K, W_n : float
        Gains.

    Returns
    -------
    u : (n, 2) ndarray
        Waypoint velocities [m/s].
    err : (n, 2) ndarray
        ``M_hat e_hat + alpha``, whose norm is the estimated waypoint error (SPEC §5).

    """
    alpha = W_n * (p_next + p_prev - 2.0 * p)
    err = L_hat - M_hat[:, None] * p + alpha
    beta = M_hat + 2.0 * W_n
    return K * err / beta[:, None], err


def held_cell_block(p, prv, nxt, M_hat, L_hat, vmax, *, K, W_n, dt, steps, moving=None):
    """
    Return the velocity that moves the waypoints in one step as far as ``steps`` held steps.

    The multi-rate schedule (``Team.step``) moves the waypoints on every ``steps``-th
    shaping step only and holds the cells (the partition, the expensive part: ``M_hat``,
    ``L_hat``) in between. The block is ``steps`` capped explicit Euler steps of the law
    (2.17)/(4.10), :func:`waypoint_control` then ``core.rules.cap_waypoint_speed`` with
    ``vmax``, each with the path neighbours ``p_{i-1}, p_{i+1}`` of that step and the cells
    held; the returned velocity is the block's displacement over one step ``dt``.
    ``steps = 1`` is the thesis's step, bit for bit.

    Decision, measured (``bench/bench_rates.py``): the neighbours are updated inside the
    block. A first version moved each waypoint towards its cell's point with the
    neighbours held too (one Jacobi sweep per block): the chain coupling ``W_n`` then got
    one sweep per P steps instead of one per step, and a deterministic scenario (ch. 2,
    P = 10) ended shaping with a V 15 % higher and paths 0.19 m from rate 1's. Why the
    block keeps V non-increasing: with the cells held, each step is a damped Jacobi step
    (``K dt < 1``, which ``core.scenario`` checks when ``steps > 1``) on the quadratic
    ``H~`` of the held cells, so ``H~`` does not rise through the block; at its start
    ``H~ = H``, and after it the Voronoi cells (the nearest-waypoint assignment) give
    ``H <= H~``.

    Parameters
    ----------
    p : (n, 2) ndarray
        Waypoints [m].
    prv, nxt : (n,) ndarray of int
        Indices of each waypoint's path neighbours in ``p``.
    M_hat, L_hat : ndarray
        The held cells' estimated masses and first moments (:func:`cell_masses`).
    vmax : float or (n,) array_like
        Cap per waypoint [m/s], held over the block.
    K, W_n, dt : float
        Gains and the step [s].
    steps : int
        ``P >= 1``.
    moving : (n,) bool ndarray, optional
        The waypoints that move (default: all). The others stay where they are through
        the whole block, so the ones that move see them there: the switch and the
        margin guard stop waypoints, and a block computed with a stopped neighbour
        moving would not be the law's move for the path flown.

    Returns
    -------
    (n, 2) ndarray
        A new array; 0 on the rows not moving.

    """
    u, _ = waypoint_control(p, p[prv], p[nxt], M_hat, L_hat, K=K, W_n=W_n)
    u = cap_waypoint_speed(u, vmax)
    still = None if moving is None else ~np.asarray(moving, dtype=bool)
    if still is not None:
        u[still] = 0.0
    if steps == 1:
        return u
    q = p + dt * u
    for _ in range(int(steps) - 1):
        v, _ = waypoint_control(q, q[prv], q[nxt], M_hat, L_hat, K=K, W_n=W_n)
        v = cap_waypoint_speed(v, vmax)
        if still is not None:
            v[still] = 0.0
        q = q + dt * v
    return (q - p) / dt


class HeldBlock:
    """
    One move step's block (:func:`held_cell_block`) and how a stop changes it.

    The simulator's ``Team.step`` and a path controller build one per move step and ask
    it for the velocity of all the waypoints, then, whenever the switch or the margin
    guard stops some, :meth:`restrict` the velocity to the waypoints left moving: at
    ``steps = 1`` that only zeroes the stopped rows (the thesis's step, bit for bit, and
    no second evaluation of the law); for a longer block the stopped waypoints must stay
    put through it and their neighbours must see them there, so the block is rebuilt.
    """

    def __init__(self, p, prv, nxt, M_hat, L_hat, vmax, *, K, W_n, dt, steps):
        self._args = (p, prv, nxt, M_hat, L_hat, vmax)
        self._kw = {'K': K, 'W_n': W_n, 'dt': dt, 'steps': steps}
        self.steps = steps

    def velocity(self, moving=None):
        """Return the block's velocity with the waypoints of ``moving`` moving (all)."""
        return held_cell_block(*self._args, **self._kw, moving=moving)

    def restrict(self, u, moving):
        """Make ``u`` (this block's velocity, in place) the move of ``moving`` only."""
        if self.steps == 1 or moving.all():
            u[~moving] = 0.0
        else:
            u[:] = self.velocity(moving)


def adaptation_b(km, kl, p, u, W_s, offsets):
    """
    Compute ``b_r`` of (2.21)/(4.14) for every robot.

    ``b_r = sum_i INT_{V_i^r} W_s K(q) (q - p_i)^T dq u_i``, written with the cell moments
    as ``W_s sum_i (kl_i^T u_i - km_i (p_i . u_i))``.

    Parameters
    ----------
    km, kl : ndarray
        Cell moments (see :func:`cell_masses`).
    p, u : (n, 2) ndarray
        Waypoints [m] and the velocities they actually move with [m/s].
    W_s : float
    offsets : (N + 1,) int ndarray
        Robot ``r`` owns waypoints ``offsets[r]:offsets[r + 1]``.

    Returns
    -------
    (N, m) ndarray

    """
    per_wp = np.einsum('icm,ic->im', kl, u) - km * np.einsum('ic,ic->i', p, u)[:, None]
    return W_s * np.add.reduceat(per_wp, offsets[:-1], axis=0)


def consensus_weights(robot_pos, *, D_max, l_const):
    """
    Return the consensus weights ``l_rr'`` (4.16) as an ``(N, N)`` matrix.

    ``l_rr' = D_max - ||p_r - p_r'||`` inside ``D_max``, else 0; with ``D_max`` infinite
    (the thesis's "very large" ``D_max``) every pair gets the constant ``l_const``. The
    diagonal is 0.
    """
    pos = np.asarray(robot_pos, dtype=float)
    n = len(pos)
    if np.isinf(D_max):
        lw = np.full((n, n), float(l_const))
    else:
        d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=2)
        lw = np.maximum(D_max - d, 0.0)
    np.fill_diagonal(lw, 0.0)
    return lw


def adaptation_step(a_hat, Lam, lam, b, neighbour_sum, degree, *, dt, gamma, Gamma, zeta):
    """
    Advance the estimates by one step of the adaptation law (4.15)-(4.17).

    The law is ``d a_hat/dt = Gamma (a_pre - I_proj a_pre)`` with
    ``a_pre = -b - gamma (Lambda a_hat - lambda) - zeta sum_r' l_rr' (a_hat - a_hat_r')``.
    SPEC §4's numerical note: ``dt gamma lambda_max(Lambda)`` exceeds 2 during learning,
    so an explicit Euler step is unstable. This step is semi-implicit: the robot's own
    terms (``Lambda a_hat`` and its consensus pull ``zeta deg a_hat``) are taken at the
    new time, the inputs ``b``, ``lambda`` and the neighbours' estimates at the old:

        (Gamma^-1 / dt + gamma Lambda + zeta deg I) a_new
            = Gamma^-1 a / dt + gamma lambda - b + zeta sum_r' l_rr' a_r'

    It is unconditionally stable for any ``dt``, any ``Lambda`` and any consensus
    weights (the consensus part is a convex combination with the neighbours). The
    projection ``I_proj`` that keeps ``a_hat >= 0`` becomes, in discrete time, the
    projection onto the non-negative orthant in the ``Gamma^-1`` metric, which for a
    diagonal ``Gamma`` is ``max(a, 0)``; it only moves an estimate towards ``a >= 0``, so
    it never increases ``||a_tilde||``.

    Parameters
    ----------
    a_hat : (N, m) ndarray
        Estimates ``a_hat_r(t)``.
    Lam : (N, m, m) ndarray
        ``Lambda_r`` already including this step's measurement (4.11).
    lam : (N, m) ndarray
        ``lambda_r`` likewise (4.12).
    b : (N, m) ndarray
        (4.14).
    neighbour_sum : (N, m) ndarray
        ``sum_r' l_rr' a_hat_r'``.
    degree : (N,) ndarray
        ``sum_r' l_rr'``.
    dt : float
        Step [s].
    gamma, zeta : float
        Gains.
    Gamma : (m,) ndarray
        Diagonal of ``Gamma``.

    Returns
    -------
    (N, m) ndarray
        ``a_hat_r(t + dt)``, all entries ``>= 0``.

    """
    a_hat = np.asarray(a_hat, dtype=float)
    n, m = a_hat.shape
    ginv = 1.0 / np.asarray(Gamma, dtype=float)
    lhs = gamma * np.asarray(Lam, dtype=float)
    diag = ginv[None, :] / dt + zeta * np.asarray(degree, dtype=float)[:, None]
    idx = np.arange(m)
    lhs = lhs.copy()
    lhs[:, idx, idx] += diag
    rhs = ginv * a_hat / dt + gamma * lam - b + zeta * neighbour_sum
    a_new = np.linalg.solve(lhs, rhs[..., None])[..., 0]
    return np.maximum(a_new, 0.0)


@dataclass
class StepMetrics:
    """
    The quantities of SPEC §5 for the state after a step.

    The persistent-sensing fields are None without persistent sensing: ``margin_true``
    is the true margin ``S`` of the profiles actually flown, ``margin_est`` each robot's
    estimated margin ``S_hat_r`` (the optimum of its own LP), ``Z_mean``/``Z_max`` the
    accumulation field over the points of interest, and
    ``mean_waypoint_error_moving_true``/``_est`` the waypoint error the thesis plots for
    the persistent controller (chs. 3, 5, 7: "the mean of the quantity I_i ||M_i e_i +
    alpha_i||", §3.4.2): the mean over all waypoints of that error times ``I_i``, 1 for
    the waypoints that moved in the step.  Decision: ``I_i`` is the set that moved: the
    switch (3.4)/(5.4) and, beyond the thesis, the margin guard's and the collision
    filter's stops, so that the quantity is that of the dynamics actually run (Theorem 2
    (i) says it tends to 0).  In learning the switch does not run and ``I_i = 1``, as
    ``moving_fraction`` reports.
    """

    t: float
    V: float
    H: float
    mean_waypoint_error_true: float
    mean_waypoint_error_est: float
    param_error_integral: float
    consensus_error: float
    margin_true: float = None
    margin_est: np.ndarray = None
    Z_mean: float = None
    Z_max: float = None
    moving_fraction: float = None
    mean_waypoint_error_moving_true: float = None
    mean_waypoint_error_moving_est: float = None
    # Collision avoidance (None without a scenario ``collision`` section): the smallest
    # distance between two robot centres minus the sum of their safety radii [m] (from
    # the positions, not the arbiter's bookkeeping), the robots held in this step, the
    # stops so far (all robots) and the waypoint moves refused in this step.
    min_separation: float = None
    holding: int = None
    collision_stops: int = None
    moves_refused: int = None


class Team:
    """
    The state of a whole team and its step (the in-process simulator's engine).

    Parameters
    ----------
    scenario : Scenario
        A validated scenario (``infopath_ros.core.scenario``).
    resolution : int, optional
        Override of the quadrature resolution.

    """

    def __init__(self, scenario, *, resolution=None):
        self.scenario = sc = scenario
        self.gains = sc.gains
        self.basis = sc.basis
        self.a_true = sc.a_true
        sizes = np.array([len(p) for p in sc.paths])
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.robot_of = np.repeat(np.arange(sc.n_robots), sizes)
        local = np.arange(self.offsets[-1]) - self.offsets[self.robot_of]
        self.nxt = self.offsets[self.robot_of] + (local + 1) % sizes[self.robot_of]
        self.prv = self.offsets[self.robot_of] + (local - 1) % sizes[self.robot_of]
        self.waypoints = np.concatenate(sc.paths).astype(float)
        self.speeds = sc.speeds.astype(float)
        n_r, m = sc.n_robots, sc.basis.size
        self.a_hat = np.tile(sc.a_hat_init, (n_r, 1)).astype(float)
        self.Lam = np.zeros((n_r, m, m))
        self.lam = np.zeros((n_r, m))
        self.param_err = np.zeros(n_r)
        self.t = 0.0
        self.steps = 0
        self.shaping_steps_done = 0
        self.target = (sc.starts + 1) % sizes
        self.reached = np.zeros(n_r, dtype=np.int64)
        self.robot_pos = self.waypoints[self.offsets[:-1] + sc.starts].copy()
        self.segment_speed = np.repeat(self.speeds, sizes)
        self.grid = QuadratureGrid.from_region(sc.region, resolution or sc.resolution)
        self.partition = GridPartition(self.grid, sc.basis, self.waypoints)
        self.last_u = np.zeros_like(self.waypoints)
        self.moving = np.ones(len(self.waypoints), dtype=bool)
        self.persistent = pc = sc.persistent
        if pc is not None:
            self.poi_basis = sc.basis.evaluate(pc.pois)
            self.phi_poi = self.poi_basis @ sc.a_true
            self.Z = np.zeros(len(pc.pois))
            self.switch = SwitchState.initial(len(self.waypoints))
            self.margin_grad = np.zeros_like(self.waypoints)
            self.lp_failures = 0
            self.estimate_clipped = 0
            # The guard's trial LPs start from the last basis of their kind
            # (speed_lp.WarmStart), as a persistent node's do: they read only the value
            # and the active POIs, which do not depend on the start.  One store per
            # round: round k's moved paths are closest to the last step's round k (the
            # moves stopped in earlier rounds differ), so fewer pivots (docs/speed_lp.md).
            self._warm_guard = collections.defaultdict(WarmStart)
            self._warm_profile = WarmStart() if pc.shortest_period else None
            self.guard_rows_solved = 0      # guard LPs solved (the others were certified)
            self._update_profile()
        self._refresh_cells()
        # -- collision avoidance hook (core/collision/reshaping_zones.py) -------------------
        self.collision = None
        if sc.collision is not None:
            self.collision = ReshapingArbiter.for_team(self)
        # -- end collision avoidance hook --------------------------------------------------

    # -- derived state ------------------------------------------------------------------
    @property
    def n_robots(self):
        """Number of robots."""
        return len(self.speeds)

    @property
    def laps(self):
        """Completed laps of every robot, ``(N,)``."""
        return completed_laps(self.reached, np.diff(self.offsets))

    def paths(self):
        """Return the current paths, one ``(n_r, 2)`` array per robot."""
        return [self.waypoints[a:b].copy() for a, b in zip(self.offsets[:-1], self.offsets[1:])]

    def current_speed(self):
        """Return the speed each robot flies now (that of its current segment), ``(N,)``."""
        return current_speed(self.segment_speed, self.target, self.offsets)

    def _update_profile(self):
        """
        Re-solve the speed profiles for the current paths and estimates (SPEEDLP §3.2).

        Each robot solves the joint LP-S with its own estimate ``phi_hat_r`` at the points
        of interest and flies its own component (``team_profiles``, SPEEDLP §7.6). An
        estimate at or above a robot's consumption rate violates the model's ``c > phi``
        (SPEC §6); such values are clipped just below ``c`` for the LP and counted in
        ``estimate_clipped``. If an LP does not solve, the robots keep the profile they
        fly and ``lp_failures`` counts it. The true margin reported is always that of the
        profile actually flown (``margin_of_profile`` with the true ``phi``). Estimated
        values below ``POI_THRESHOLD`` times the robot's largest one count as 0.
        """
        pc = self.persistent
        paths = self.paths()
        ph, clipped = estimate_at_pois(self.a_hat, self.poi_basis, pc.c)
        self.estimate_clipped += int(clipped)
        # By default the flown profile is the cold dual simplex's vertex; with
        # persistent.shortest_period the data's rule, warm-started (it changes the
        # results, docs/speed_lp.md, so it is not the default).
        tp = team_profiles(paths, pc.pois, ph, pc.c, pc.rho, pc.v_min, pc.v_max,
                           with_gradient=pc.switching, flown=pc.shortest_period,
                           warm=self._warm_profile)
        if not all(st == 0 for st in tp.status):
            self.lp_failures += 1
            return
        self._lp = tp
        self._ph = ph
        speeds = tp.speeds
        if pc.smooth:
            speeds = [smooth_profile(paths, tp.profiles[r], pc.pois, ph[r], pc.c, pc.rho,
                                     pc.v_min, pc.v_max, eps=pc.smooth_eps).speeds[r]
                      for r in range(self.n_robots)]
        self.segment_speed = np.concatenate(speeds)
        self.S_hat = np.asarray(tp.estimated_margins, dtype=float)
        if pc.switching:
            self.margin_grad = np.concatenate(tp.gradients)
        report = margin_of_profile(paths, speeds, pc.pois, self.phi_poi, pc.c, pc.rho)
        self.margin_true = float(report.margin)
        self.periods = np.asarray(report.periods, dtype=float)

    def _refresh_cells(self):
        """Recompute the estimated and true cell quantities of the current partition."""
        part, g = self.partition, self.gains
        a_rows = self.a_hat[self.robot_of]
        self.M_hat, self.L_hat = cell_masses(part.km, part.kl, a_rows, g.W_s)
        self.M_true, self.L_true = cell_masses(part.km, part.kl, self.a_true, g.W_s)

    # -- one step -------------------------------------------------------------------------
    def step(self, *, shaping, move_mask=None):
        """
        Advance the team by ``dt``.

        Parameters
        ----------
        shaping : bool
            False in the learning phase (paths fixed); True in path shaping.
        move_mask : (n,) bool ndarray, optional
            Waypoints allowed to move (the persistent controller's ``I_i``); all if None.

        Returns
        -------
        StepMetrics
            For the state after the step.

        Notes
        -----
        The multi-rate schedule (beyond the thesis, which moves every waypoint on every
        step): with ``phases.shaping_every = P`` the waypoints move on the shaping steps
        ``0, P, 2P, ...`` of the phase only, each as far as ``P`` capped steps of
        (2.17)/(4.10) would move it with its cell held (:func:`held_cell_block`),
        and the switch, the margin guard and the collision filter check that move. ``b``
        (4.14) is taken with the velocity applied, so the adaptation integrates the
        block's ``INT b dt``; on the steps in between ``b = 0``, the partition and the
        paths stand still and ``moving`` (the ``I_i`` of the metrics) keeps the last
        move's. ``P = 1`` is the thesis's step exactly. The ROS graph's path controllers
        and collision arbiter run the same schedule (``nodes/path_controller_node.py``).

        """
        sc, g, dt = self.scenario, self.gains, self.scenario.dt
        # Layer 1: measure at the robot's position; learning robots weigh data by w.
        k = self.basis.evaluate(self.robot_pos)
        phi = k @ self.a_true
        w_r = learning_weight(self.laps, w=g.w, learning_laps=sc.learning_laps) \
            if not shaping else np.zeros(self.n_robots)
        self.Lam, self.lam, self.param_err = measurement_update(
            self.Lam, self.lam, self.param_err, k, phi, self.a_hat, w_r, dt)

        # Layer 2: waypoint velocities, capped below the speed the robot flies now (SPEC
        # §8: the waypoints must not outrun it).
        moves = shaping_moves(self.shaping_steps_done if shaping else None, sc.shaping_every)
        if shaping:
            self.shaping_steps_done += 1
        if moves:
            p = self.waypoints
            # b below uses the velocity actually applied; with shaping_every = P > 1 the
            # move of P held steps (the Notes).
            block = HeldBlock(p, self.prv, self.nxt, self.M_hat, self.L_hat,
                              g.waypoint_speed_ratio * self.current_speed()[self.robot_of],
                              K=g.K, W_n=g.W_n, dt=dt, steps=sc.shaping_every)
            u = block.velocity()
            moving = np.ones(len(p), dtype=bool)
            if self.persistent is not None and self.persistent.switching:
                # (3.3)-(3.4)/(5.3)-(5.4): stop a waypoint whose move would lower S_hat.
                moving, self.switch = switch_moves(self.margin_grad, u, self.switch, self.t,
                                                   self.persistent.tau_dwell)
            if move_mask is not None:
                moving &= np.asarray(move_mask, dtype=bool)
            block.restrict(u, moving)
            if self.persistent is not None and self.persistent.guard:
                moving = self._guard(u, moving, block=block)
            # -- collision avoidance hook: refuse moves that break one robot per zone ----
            # Stopping a subset of checked moves gives paths neither check has seen, so
            # the collision filter and the margin guard alternate until both accept the
            # same moves (each pass only stops moves, so this ends; with every move
            # stopped both hold trivially). Here a refused row is zeroed and the block is
            # not rebuilt: the arbiter answers one request per move step, and the rows it
            # accepted are the moves it checked.
            while self.collision is not None:
                u, refused = self.collision.filter_moves(
                    self.waypoints, u, self.robot_pos, self.target, dt=dt,
                    project=sc.region.project)
                moving = moving & ~refused
                if not refused.any() or self.persistent is None or not self.persistent.guard:
                    break
                before = moving
                moving = self._guard(u, moving)
                if np.array_equal(moving, before):
                    break
            # -- end collision avoidance hook ---------------------------------------------
            self.moving = moving
        else:
            u = np.zeros_like(self.waypoints)
        b = adaptation_b(self.partition.km, self.partition.kl, self.waypoints, u, g.W_s,
                         self.offsets)
        lw = consensus_weights(self.robot_pos, D_max=g.D_max, l_const=g.l_const)
        self.a_hat = adaptation_step(self.a_hat, self.Lam, self.lam, b, lw @ self.a_hat,
                                     lw.sum(axis=1), dt=dt, gamma=g.gamma, Gamma=g.Gamma,
                                     zeta=g.zeta)
        if moves:
            self.waypoints = sc.region.project(self.waypoints + dt * u)
            self.partition.update(self.waypoints)
        self.last_u = u
        if self.persistent is not None:
            self._accumulate(dt)
        fly = dt
        # -- collision avoidance hook: the arbiter's go/hold scales each flight time -------
        if self.collision is not None:
            fly = self.collision.flight_times(
                self.waypoints, self.robot_pos, self.target, self.segment_speed, t=self.t,
                phi=self._collision_phi())
        # -- end collision avoidance hook -------------------------------------------------
        self.robot_pos, self.target, self.reached = advance_along(
            self.robot_pos, self.target, self.reached, self.waypoints, self.offsets,
            self.segment_speed, fly)
        # -- collision avoidance hook: verify the invariant on the new positions ----------
        if self.collision is not None:
            self.collision.observe(self.robot_pos, self.target)
        # -- end collision avoidance hook -------------------------------------------------
        self.t += dt
        self.steps += 1
        self._refresh_cells()
        if self.persistent is not None and profile_solved(self.steps,
                                                          self.persistent.profile_every):
            self._update_profile()
        return self.metrics()

    def _guard(self, u, moving, *, rounds=3, block=None):
        """
        Stop the waypoint moves that would lower an estimated margin (beyond the thesis).

        The switch (3.4)/(5.4) looks at the gradient of ``S_hat`` at the active points of
        interest only. In discrete time a move can still lower the margin: a point that
        is not active now (a footprint about to lose it, where the chord length has an
        infinite slope) overtakes the maximum within one step; SPEEDLP §5.3 names this.
        The guard checks the moves against the margin itself: every robot re-solves its
        LP on the moved paths with its current estimate, and if some ``S_hat_r`` would
        drop, the waypoints whose segments reach the points of interest active in that
        robot's new solution are stopped and the check repeats (``rounds`` times, then
        every waypoint stops, which leaves the margin exactly as it is). So a step never
        lowers ``S_hat_r`` through the paths; it changes only as the estimate itself
        changes. ``u`` is modified in place: the stopped rows zeroed, or, with ``block``
        (the step's :class:`HeldBlock`), restricted to the waypoints left moving.

        Returns
        -------
        (n,) bool ndarray
            The waypoints still moving.

        """
        pc, dt = self.persistent, self.scenario.dt
        old = self.waypoints
        floor = guard_floors(self.S_hat)
        radius = float(pc.rho.max())
        for rnd in range(rounds):
            if not moving.any():
                return moving
            new = self.scenario.region.project(old + dt * u)
            paths = [new[a:b] for a, b in zip(self.offsets[:-1], self.offsets[1:])]
            worse = np.zeros(len(pc.pois), dtype=bool)
            stop = np.zeros_like(moving)

            def enough(k, active, last_round=rnd == rounds - 1):
                # The rows not yet solved cannot change the answer once every moving
                # waypoint stops: in the last round one bad row does that, in the
                # others the segments near the bad rows' active POIs may cover them.
                if last_round:
                    return True
                fresh = active[~worse[active]]
                worse[fresh] = True
                if fresh.size:
                    stop[:] |= segments_near(old, new, pc.pois[fresh], radius, self.nxt,
                                             self.prv) & moving
                return np.array_equal(stop, moving)

            # SPEEDLP §9.2: a robot whose last profile keeps its floor on the moved paths
            # needs no LP (guard_margins); the verdicts are those of cold LPs.
            verdict = guard_margins(paths, pc.pois, self._ph, pc.c, pc.rho, pc.v_min,
                                    pc.v_max, floors=floor, last=self._lp.profiles,
                                    warm=self._warm_guard[rnd], enough=enough)
            self.guard_rows_solved += int(verdict.solved.sum())
            if not verdict.bad.any():
                return moving
            # stop: the waypoints one of whose segments (before or after the move)
            # reaches a POI active in a bad row's new solution.
            if not worse.any() or not stop.any():
                break
            moving = moving & ~stop
            if block is None:
                u[stop] = 0.0
            else:
                block.restrict(u, moving)
        moving = np.zeros_like(moving)
        u[:] = 0.0
        return moving

    def _accumulate(self, dt):
        """
        Advance the accumulation field (6.1) over the step.

        Coverage is taken at the robots' positions at the start of the step and held for
        ``dt``, so the projected dynamics are exactly the Lindley recursion
        ``Z <- max(0, Z + dt (phi - sum_r c_r 1[covered]))`` (SPEEDLP §5.2): one step of
        ``core.accumulation.simulate_accumulation``, as the environment node takes it.
        The footprints are those the field is consumed with, ``rho_consume`` (thesis §7.2:
        0.126 on the robots against the controller's 0.12; ``rho`` by default).
        """
        pc = self.persistent
        covered = coverage_indicators(self.robot_pos[None], pc.pois, pc.rho_consume)
        self.Z = simulate_accumulation(self.phi_poi, pc.c, covered, dt, z0=self.Z)[1]

    # -- SPEC §5 --------------------------------------------------------------------------
    def cost(self):
        """Return ``H`` (4.2) with the true ``phi`` on the quadrature grid."""
        part, g, p = self.partition, self.gains, self.waypoints
        return locational_cost(part.kq, part.kl, part.km, p, p[self.nxt], self.a_true,
                               W_s=g.W_s, W_n=g.W_n)

    def metrics(self):
        """Return the :class:`StepMetrics` of the current state."""
        g, p = self.gains, self.waypoints
        H = self.cost()
        V = lyapunov(H, self.a_hat, self.a_true, g.Gamma)
        _, err_true = waypoint_control(p, p[self.prv], p[self.nxt], self.M_true, self.L_true,
                                       K=g.K, W_n=g.W_n)
        _, err_est = waypoint_control(p, p[self.prv], p[self.nxt], self.M_hat, self.L_hat,
                                      K=g.K, W_n=g.W_n)
        lw = consensus_weights(self.robot_pos, D_max=g.D_max, l_const=g.l_const)
        diff = np.linalg.norm(self.a_hat[:, None, :] - self.a_hat[None, :, :], axis=2)
        out = StepMetrics(
            t=self.t, V=V, H=H,
            mean_waypoint_error_true=float(np.linalg.norm(err_true, axis=1).mean()),
            mean_waypoint_error_est=float(np.linalg.norm(err_est, axis=1).mean()),
            param_error_integral=float(self.param_err.mean()),
            consensus_error=float((lw * diff).sum()))
        if self.persistent is not None:
            out.margin_true = self.margin_true
            out.margin_est = self.S_hat.copy()
            out.Z_mean = float(self.Z.mean())
            out.Z_max = float(self.Z.max())
            out.moving_fraction = float(self.moving.mean())
            on = self.moving.astype(float)
            out.mean_waypoint_error_moving_true = float(
                (on * np.linalg.norm(err_true, axis=1)).mean())
            out.mean_waypoint_error_moving_est = float(
                (on * np.linalg.norm(err_est, axis=1)).mean())
        # -- collision avoidance metrics ---------------------------------------------------
        if self.collision is not None:
            out.min_separation = self.min_separation()
            out.holding = int(self.collision.holding.sum())
            out.collision_stops = int(self.collision.stops.sum())
            out.moves_refused = int(self.collision.refused)
        # -- end collision avoidance metrics -----------------------------------------------
        return out

    # -- collision avoidance helpers (issue 4) --------------------------------------------
    def min_separation(self):
        """
        Return ``min_{r<r'} |x_r - x_r'| - rho_safe_r - rho_safe_r'`` [m] from the positions.

        Positive when no two safety disks overlap; ``inf`` for a single robot. Needs the
        scenario's ``collision`` section (for the safety radii).
        """
        rho = self.scenario.collision.safety_radius
        pos = self.robot_pos
        d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=2) - rho[:, None] - rho
        iu = np.triu_indices(len(pos), 1)
        return float(d[iu].min()) if iu[0].size else float('inf')

    def _collision_phi(self):
        """Return the mean estimate of phi at the POIs for All-Time (None otherwise)."""
        if self.persistent is None or not getattr(self.collision, '_coverage', False):
            return None
        return self._ph.mean(axis=0) if hasattr(self, '_ph') else None
    # -- end collision avoidance helpers ---------------------------------------------------

    def estimated_field(self, points, robot=0):
        """Return ``phi_hat_r`` of one robot at ``(k, 2)`` points."""
        return self.basis.evaluate(points) @ self.a_hat[robot]

    def true_field(self, points):
        """Return ``phi`` at ``(k, 2)`` points."""
        return self.basis.evaluate(points) @ self.a_true
