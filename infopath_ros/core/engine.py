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
:func:`adaptation_step`, :func:`consensus_weights`) are plain functions so that the ROS
nodes call exactly what the in-process simulator calls.
"""

from dataclasses import dataclass

import numpy as np

from .partition import GridPartition, QuadratureGrid
from .paths import advance_along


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
    """The quantities of SPEC §5 for the state after a step."""

    t: float
    V: float
    H: float
    mean_waypoint_error_true: float
    mean_waypoint_error_est: float
    param_error_integral: float
    consensus_error: float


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
        self.target = (sc.starts + 1) % sizes
        self.reached = np.zeros(n_r, dtype=np.int64)
        self.robot_pos = self.waypoints[self.offsets[:-1] + sc.starts].copy()
        self.grid = QuadratureGrid.from_region(sc.region, resolution or sc.resolution)
        self.partition = GridPartition(self.grid, sc.basis, self.waypoints)
        self.last_u = np.zeros_like(self.waypoints)
        self._refresh_cells()

    # -- derived state ------------------------------------------------------------------
    @property
    def n_robots(self):
        """Number of robots."""
        return len(self.speeds)

    @property
    def laps(self):
        """Completed laps of every robot, ``(N,)``."""
        return self.reached // np.diff(self.offsets)

    def paths(self):
        """Return the current paths, one ``(n_r, 2)`` array per robot."""
        return [self.waypoints[a:b].copy() for a, b in zip(self.offsets[:-1], self.offsets[1:])]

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

        """
        sc, g, dt = self.scenario, self.gains, self.scenario.dt
        # Layer 1: measure at the robot's position; learning robots weigh data by w.
        k = self.basis.evaluate(self.robot_pos)
        phi = k @ self.a_true
        w_r = np.where(self.laps < sc.learning_laps, g.w, 0.0) if not shaping \
            else np.zeros(self.n_robots)
        self.param_err += dt * w_r * (np.einsum('rm,rm->r', k, self.a_hat) - phi) ** 2
        self.Lam += dt * w_r[:, None, None] * k[:, :, None] * k[:, None, :]
        self.lam += dt * w_r[:, None] * k * phi[:, None]

        # Layer 2: waypoint velocities, capped below the robot's speed (SPEC §8).
        if shaping:
            p = self.waypoints
            u, _ = waypoint_control(p, p[self.prv], p[self.nxt], self.M_hat, self.L_hat,
                                    K=g.K, W_n=g.W_n)
            vmax = g.waypoint_speed_ratio * self.speeds[self.robot_of]
            speed = np.linalg.norm(u, axis=1)
            # A positive rescaling keeps each u_i a descent direction, so V stays
            # non-increasing; b below uses the velocity actually applied.
            u *= np.minimum(1.0, vmax / np.maximum(speed, 1e-300))[:, None]
            if move_mask is not None:
                u[~np.asarray(move_mask, dtype=bool)] = 0.0
        else:
            u = np.zeros_like(self.waypoints)
        b = adaptation_b(self.partition.km, self.partition.kl, self.waypoints, u, g.W_s,
                         self.offsets)
        lw = consensus_weights(self.robot_pos, D_max=g.D_max, l_const=g.l_const)
        self.a_hat = adaptation_step(self.a_hat, self.Lam, self.lam, b, lw @ self.a_hat,
                                     lw.sum(axis=1), dt=dt, gamma=g.gamma, Gamma=g.Gamma,
                                     zeta=g.zeta)
        if shaping:
            self.waypoints = sc.region.project(self.waypoints + dt * u)
            self.partition.update(self.waypoints)
        self.last_u = u
        self.robot_pos, self.target, self.reached = advance_along(
            self.robot_pos, self.target, self.reached, self.waypoints, self.offsets,
            self.speeds * dt)
        self.t += dt
        self.steps += 1
        self._refresh_cells()
        return self.metrics()

    # -- SPEC §5 --------------------------------------------------------------------------
    def cost(self):
        """Return ``H`` (4.2) with the true ``phi`` on the quadrature grid."""
        part, g, p = self.partition, self.gains, self.waypoints
        second = part.kq - 2.0 * np.einsum('ic,icm->im', p, part.kl) \
            + (p ** 2).sum(axis=1)[:, None] * part.km
        sensing = 0.5 * g.W_s * float((second @ self.a_true).sum())
        path = 0.5 * g.W_n * float(((p[self.nxt] - p) ** 2).sum())
        return sensing + path

    def metrics(self):
        """Return the :class:`StepMetrics` of the current state."""
        g, p = self.gains, self.waypoints
        H = self.cost()
        a_tilde = self.a_hat - self.a_true
        V = H + 0.5 * float((a_tilde ** 2 / g.Gamma).sum())
        alpha = g.W_n * (p[self.nxt] + p[self.prv] - 2.0 * p)
        err_true = self.L_true - self.M_true[:, None] * p + alpha
        err_est = self.L_hat - self.M_hat[:, None] * p + alpha
        lw = consensus_weights(self.robot_pos, D_max=g.D_max, l_const=g.l_const)
        diff = np.linalg.norm(self.a_hat[:, None, :] - self.a_hat[None, :, :], axis=2)
        return StepMetrics(
            t=self.t, V=V, H=H,
            mean_waypoint_error_true=float(np.linalg.norm(err_true, axis=1).mean()),
            mean_waypoint_error_est=float(np.linalg.norm(err_est, axis=1).mean()),
            param_error_integral=float(self.param_err.mean()),
            consensus_error=float((lw * diff).sum()))

    def estimated_field(self, points, robot=0):
        """Return ``phi_hat_r`` of one robot at ``(k, 2)`` points."""
        return self.basis.evaluate(points) @ self.a_hat[robot]

    def true_field(self, points):
        """Return ``phi`` at ``(k, 2)`` points."""
        return self.basis.evaluate(points) @ self.a_true
