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
Speed profiles for persistent sensing: the LPs of Smith, Schwager & Rus 2012.

Implements SPEEDLP.md: the max-margin LP-S in Charnes--Cooper form (§3.2, sparse
assembly §5.1) for one or many robots, the shortest-period recovery (§2.3), the margin
``S = -max_i s_i`` of any profile (SPEC (5.1)/(5.2)), its envelope-theorem gradient with
respect to the waypoints (§5.3) and to ``phi``, the single-robot min-peak LP-Z (§3.3)
and the flyable (smooth) profile QP of §8 (OSQP).

Conventions used throughout:

* ``paths`` is a list of ``N`` closed polylines, robot ``r`` with waypoints ``(n_r, 2)``
  [m, ENU]; segment ``j`` runs from waypoint ``j`` to ``j + 1`` (wrapping).  A single
  ``(n, 2)`` array is accepted as one robot.  One rectangular slowness basis piece per
  segment (§2.1): robot ``r`` flies segment ``j`` at constant speed ``v_rj`` [m/s];
  the slowness is ``alpha_rj = 1 / v_rj`` [s/m].
* ``pois`` ``(m, 2)`` [m], ``phi`` ``(m,)`` production rates [field units / s].
  **POIs with ``phi <= 0`` are dropped** from every margin (SPEEDLP §1.1: their field
  stays at zero whatever the robots do); they get ``lam = 0`` and ``dS/dphi = 0``.
  If no POI is left, the margin is ``+inf`` (nothing to keep bounded), the robots fly at
  ``v_max`` and every gradient is zero; the status is still ``OK``.
* ``c`` consumption rate [field units / s]: scalar, ``(N,)`` (per robot) or ``(N, m)``;
  for ``N = 1`` also ``(m,)``.  SPEC §6 requires ``c > phi`` at every kept POI for
  every robot; the solvers raise otherwise (``margin_of_profile`` only needs ``c > 0``).
* ``rho`` footprint radius [m]: scalar or ``(N,)``.
* ``v_min``, ``v_max`` [m/s]: scalar, ``(N,)`` per robot, a list of ``N`` per-segment
  ``(n_r,)`` arrays, or one flat ``(sum n_r,)`` array; ``0 < v_min < v_max``.
* **Uncovered POIs** (no robot's path enters their disk) force ``S <= -phi_i``; the LP
  still returns its exact optimum, and the result lists them in ``uncovered_pois``.  If
  such a POI is the active one the waypoint gradient is zero (SPEEDLP §5.3): waypoint
  descent cannot see it, so callers should check ``uncovered_pois``.
"""

import collections
import concurrent.futures
import dataclasses
from dataclasses import dataclass, field
import enum
import itertools
import threading
from typing import NamedTuple, Optional

import numpy as np
import osqp
from scipy import sparse
from scipy.optimize import linprog

from .accumulation import _broadcast_consumption
from .coverage import chord_pairs, covered_arcs
from .errors import ConfigError

try:        # the HiGHS binding scipy bundles (private; linprog is the fallback)
    from scipy.optimize._highspy import _core as _highs_core
except ImportError:         # pragma: no cover - depends on the scipy build
    _highs_core = None

__all__ = [
    'GuardVerdict', 'LPStatus', 'MarginGradient', 'MarginReport', 'SmoothProfile',
    'SpeedProfile', 'TeamProfiles', 'WarmStart', 'guard_margins', 'margin_gradient',
    'margin_lower_bounds',
    'margin_of_profile', 'smooth_profile',
    'solve_max_margin', 'solve_min_peak', 'steady_state_peaks', 'team_profiles',
]

_ACTIVE_TOL = 1e-9
_TIE_BREAK = 1e-3
_USE_DIRECT_HIGHS = True


class LPStatus(enum.IntEnum):
    """Outcome of an LP, mapped one to one from ``scipy.optimize.linprog`` codes."""

    OK = 0
    ITERATION_LIMIT = 1
    INFEASIBLE = 2
    UNBOUNDED = 3
    NUMERICAL = 4


class MarginGradient(NamedTuple):
    """
    Gradient of the optimal margin ``S*`` (SPEEDLP §5.3); unpacks as a 2-tuple.

    Attributes
    ----------
    waypoints : list of (n_r, 2) ndarray
        ``dS*/dp`` for every waypoint of every robot [field units / s / m].
    phi : (m,) ndarray
        ``dS*/dphi = -lam`` [1]; chain through ``phi_hat = K^T a_hat`` for ``dS*/da_hat``.

    """

    waypoints: list
    phi: np.ndarray


@dataclass(frozen=True)
class SpeedProfile:
    """
    A speed profile and the LP diagnostics that produced it.

    Attributes
    ----------
    status : LPStatus
        LP outcome; when not ``OK`` the numeric fields are NaN (same shapes).
    margin : float
        LP-S: the optimum ``S*`` [field units / s].  LP-Z: the margin of the returned
        profile (``>= sigma``).  ``+inf`` when no POI has ``phi > 0``.
    periods : (N,) ndarray
        Period ``T_r`` of each robot [s] (shortest-period rule of §2.3 for LP-S).
    speeds : list of (n_r,) ndarray
        Speed on each segment [m/s], within ``[v_min, v_max]``.
    alphas : list of (n_r,) ndarray
        Slowness ``1 / speed`` [s/m].
    y : list of (n_r,) ndarray
        Charnes--Cooper variables ``alpha / T`` [1/m]; ``y * segment length`` is the
        fraction of the period spent on each segment.
    lam : (m,) ndarray
        LP-S: duals of the margin rows, ``lam >= 0``, ``sum(lam) = 1``; 0 on dropped POIs.
        LP-Z: multipliers of its margin rows (not used by ``margin_gradient``).
    mu : (N,) ndarray
        LP-S: duals of the period rows ``l_r^T y_r = 1``.  LP-Z: zeros.
    s : (m,) ndarray
        ``s_i = phi_i - sum_r c_ri tau_ri / T_r`` (5.1) of this profile; NaN on dropped POIs.
    active_pois : (k,) ndarray of int
        POIs with ``lam > 1e-9`` (the arg-max set of ``s`` seen by the vertex).
    uncovered_pois : (k,) ndarray of int
        Kept POIs that no robot's footprint ever covers (``s_i = phi_i``).
    kept_pois : (m,) ndarray of bool
        POIs with ``phi > 0``.
    message : str
        Solver message.
    source : str
        ``'lp-s'`` or ``'lp-z'``.
    peaks : (m,) ndarray or None
        LP-Z only: predicted steady-state maximum of ``Z_i`` (SPEEDLP §3.3); 0 for
        POIs covered along the whole loop and for dropped POIs.
    peak : float or None
        LP-Z only: the optimum ``B*`` (``max(peaks)``).
    gradient : MarginGradient or None
        Filled by ``solve_max_margin(..., with_gradient=True)``.

    """

    status: LPStatus
    margin: float
    periods: np.ndarray
    speeds: list
    alphas: list
    y: list
    lam: np.ndarray
    mu: np.ndarray
    s: np.ndarray
    active_pois: np.ndarray
    uncovered_pois: np.ndarray
    kept_pois: np.ndarray
    message: str
    source: str = 'lp-s'
    peaks: Optional[np.ndarray] = None
    peak: Optional[float] = None
    gradient: Optional[MarginGradient] = field(default=None, repr=False)

    @property
    def ok(self):
        """Return True when the LP solved to optimality."""
        return self.status == LPStatus.OK


@dataclass(frozen=True)
class MarginReport:
    """
    The margin of a given speed profile (SPEC (5.1)/(5.2)).

    Attributes
    ----------
    margin : float
        ``S = -max_i s_i`` over the kept POIs [field units / s]; ``+inf`` if none.
    s : (m,) ndarray
        ``s_i`` for every POI (also the dropped ones, for information).
    tau : (N, m) ndarray
        Coverage time per period ``tau_ri`` [s].
    periods : (N,) ndarray
        ``T_r`` [s].
    kept_pois : (m,) ndarray of bool
        ``phi > 0``.
    uncovered_pois : (k,) ndarray of int
        Kept POIs no robot covers.

    """

    margin: float
    s: np.ndarray
    tau: np.ndarray
    periods: np.ndarray
    kept_pois: np.ndarray
    uncovered_pois: np.ndarray


@dataclass(frozen=True)
class SmoothProfile:
    """
    A flyable profile from the §8 QP, or the LP vertex when the QP is not accepted.

    Attributes
    ----------
    speeds, alphas : list of (n_r,) ndarray
        Speeds [m/s] and slowness [s/m] to fly.
    periods : (N,) ndarray
        ``T_r = l_r^T alpha_r`` of the flown profile [s].
    margin : float
        Margin actually achieved by the flown profile (``margin_of_profile``).
    target_margin : float
        ``S* - eps |S*|``, the margin the QP was asked to keep.
    used_qp : bool
        True when the OSQP solution is flown, False when the LP vertex is.
    qp_status : str
        OSQP's status string (``'not run'`` when the QP was skipped).
    lp : SpeedProfile
        The LP-S result the QP started from.
    message : str
        Why the QP answer was or was not accepted.

    """

    speeds: list
    alphas: list
    periods: np.ndarray
    margin: float
    target_margin: float
    used_qp: bool
    qp_status: str
    lp: SpeedProfile
    message: str


@dataclass(frozen=True)
class TeamProfiles:
    """
    Profiles flown when every robot solves LP-S with its own estimate (SPEEDLP §7.6).

    Attributes
    ----------
    speeds, alphas : list of (n_r,) ndarray
        Robot ``r`` flies component ``r`` of the LP solved with ``phi_hat_r``.
    periods : (N,) ndarray
        Period of each robot's flown profile [s].
    estimated_margins : (N,) ndarray
        ``S_hat_r``: optimum of robot ``r``'s own LP (SPEC (5.2)).
    profiles : list of SpeedProfile
        Robot ``r``'s full LP result (it contains a profile for every robot).
    gradients : list of (n_r, 2) ndarray or None
        ``dS_hat_r / dp`` for robot ``r``'s own waypoints, from its own LP (with
        ``with_gradient=True``).
    status : list of LPStatus
        Status of each robot's LP.

    """

    speeds: list
    alphas: list
    periods: np.ndarray
    estimated_margins: np.ndarray
    profiles: list
    gradients: Optional[list]
    status: list


# ---------------------------------------------------------------------------------------
# Input handling


@dataclass(frozen=True)
class _Team:
    paths: list
    n_seg: np.ndarray          # (N,)
    offset: np.ndarray         # (N + 1,) start of each robot's segments in the flat order
    robot: np.ndarray          # (J,) robot of each flat segment
    prev: np.ndarray           # (J,) flat index of the previous segment of the same robot
    p0: np.ndarray             # (J, 2)
    p1: np.ndarray             # (J, 2)
    seg_len: np.ndarray        # (J,)
    pois: np.ndarray           # (m, 2)
    rho: np.ndarray            # (N,)

    @property
    def n_robots(self):
        return len(self.paths)

    @property
    def n_pois(self):
        return self.pois.shape[0]

    def split(self, flat):
        return [np.array(flat[self.offset[r]:self.offset[r + 1]]) for r in range(self.n_robots)]

    def robot_sum(self, flat):
        return np.add.reduceat(flat, self.offset[:-1], axis=0)


def _check_finite(arr, name):
    if not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.isfinite(np.ravel(arr)))[0]
        raise ConfigError(f'{name}[{bad}]', np.ravel(arr)[bad], 'must be finite')


def _team(paths, pois, rho):
    if isinstance(paths, np.ndarray) and paths.ndim == 2:
        paths = [paths]
    if isinstance(paths, np.ndarray) and paths.ndim == 3:
        paths = list(paths)
    if not isinstance(paths, (list, tuple)) or len(paths) == 0:
        raise ConfigError('paths', paths, 'expected a non-empty list of (n_r, 2) arrays')
    arrs = []
    for r, p in enumerate(paths):
        w = np.asarray(p, dtype=float)
        if w.ndim != 2 or w.shape[1] != 2:
            raise ConfigError(f'paths[{r}]', f'shape {w.shape}', 'expected an (n, 2) array')
        if w.shape[0] < 3:
            raise ConfigError(f'paths[{r}]', f'{w.shape[0]} waypoints',
                              'a closed path needs at least 3 waypoints')
        arrs.append(w)
    n_seg = np.array([w.shape[0] for w in arrs])
    offset = np.concatenate([[0], np.cumsum(n_seg)])
    p0 = np.concatenate(arrs)
    if not np.isfinite(p0).all():           # one check for all; the message names the path
        for r, w in enumerate(arrs):
            _check_finite(w, f'paths[{r}]')
    # Each segment ends where the next begins, the last one of a path at its start (the
    # same values as rolling each path, without a roll per robot).
    nxt = np.arange(1, offset[-1] + 1)
    nxt[offset[1:] - 1] = offset[:-1]
    p1 = p0[nxt]
    seg_len = np.hypot(*(p1 - p0).T)
    robot = np.repeat(np.arange(len(arrs)), n_seg)
    prev = np.arange(offset[-1]) - 1
    prev[offset[:-1]] = offset[1:] - 1
    lengths = np.add.reduceat(seg_len, offset[:-1])
    for r in np.flatnonzero(lengths <= 0):
        raise ConfigError(f'paths[{r}]', 'all waypoints equal', 'the path has zero length')
    q = np.asarray(pois, dtype=float)
    if q.ndim != 2 or q.shape[1] != 2:
        raise ConfigError('pois', f'shape {q.shape}', 'expected an (m, 2) array')
    if q.shape[0] == 0:
        raise ConfigError('pois', 'an empty array', 'the POI set is empty')
    _check_finite(q, 'pois')
    rr = np.asarray(rho, dtype=float)
    if rr.ndim == 0:
        rr = np.full(len(arrs), float(rr))
    if rr.shape != (len(arrs),):
        raise ConfigError('rho', f'shape {rr.shape}', f'expected a scalar or ({len(arrs)},)')
    _check_finite(rr, 'rho')
    if np.any(rr <= 0):
        bad = int(np.flatnonzero(rr <= 0)[0])
        raise ConfigError(f'rho[{bad}]', float(rr[bad]), 'the footprint radius must be > 0')
    return _Team(arrs, n_seg, offset, robot, prev, p0, p1, seg_len, q, rr)


def _phi(phi, m, name='phi'):
    p = np.asarray(phi, dtype=float)
    if p.shape != (m,):
        raise ConfigError(name, f'shape {p.shape}', f'expected ({m},), one value per POI')
    _check_finite(p, name)
    return p


def _consumption(c, team, phi=None):
    cc = _broadcast_consumption(c, team.n_robots, team.n_pois)
    _check_finite(cc, 'c')
    if np.any(cc <= 0):
        r, i = np.argwhere(cc <= 0)[0]
        raise ConfigError(f'c[{r}, {i}]', float(cc[r, i]), 'the consumption rate must be > 0')
    if phi is not None:
        bad = cc <= phi[None, :]
        if np.any(bad):
            r, i = np.argwhere(bad)[0]
            raise ConfigError(f'c[{r}, {i}]', float(cc[r, i]),
                              f'SPEC §6 requires c > phi, but phi[{i}] = {phi[i]!r}')
    return cc


def _per_segment(v, team, name):
    n, total = team.n_robots, int(team.offset[-1])
    if isinstance(v, (list, tuple)) and len(v) == n and any(np.ndim(x) > 0 for x in v):
        parts = []
        for r, x in enumerate(v):
            a = np.asarray(x, dtype=float)
            if a.ndim == 0:
                a = np.full(team.n_seg[r], float(a))
            if a.shape != (team.n_seg[r],):
                raise ConfigError(f'{name}[{r}]', f'shape {a.shape}',
                                  f'expected a scalar or ({team.n_seg[r]},)')
            parts.append(a)
        out = np.concatenate(parts)
    else:
        a = np.asarray(v, dtype=float)
        if a.ndim == 0:
            out = np.full(total, float(a))
        elif a.shape == (n,):
            out = a[team.robot]
        elif a.shape == (total,):
            out = a.copy()
        else:
            raise ConfigError(name, f'shape {a.shape}',
                              f'expected a scalar, ({n},), ({total},) or a list of arrays')
    _check_finite(out, name)
    return out


def _speed_limits(v_min, v_max, team):
    lo = _per_segment(v_min, team, 'v_min')
    hi = _per_segment(v_max, team, 'v_max')
    if np.any(lo <= 0):
        j = int(np.flatnonzero(lo <= 0)[0])
        raise ConfigError(f'v_min[{j}]', float(lo[j]),
                          'must be > 0 (SPEEDLP §2.3: without it the robot parks)')
    if np.any(lo >= hi):
        j = int(np.flatnonzero(lo >= hi)[0])
        raise ConfigError(f'v_min[{j}]', float(lo[j]), f'must be < v_max[{j}] = {hi[j]!r}')
    return lo, hi


def _speeds(speeds, team, name='speeds'):
    v = _per_segment(speeds, team, name)
    if np.any(v <= 0):
        j = int(np.flatnonzero(v <= 0)[0])
        raise ConfigError(f'{name}[{j}]', float(v[j]), 'speeds must be > 0')
    return v


_GEOMETRY_CACHE = collections.OrderedDict()
_GEOMETRY_CACHE_SIZE = 8
_GEOMETRY_LOCK = threading.Lock()


def _geometry(team, *, with_derivatives=False, kappa_max=1e6):
    """
    Return the sparse chord pairs of every (POI, segment of any robot).

    The last few results are kept, keyed by the exact bytes of the segments, POIs and
    radii: while the paths do not move (the learning phase, every waypoint a guard
    stopped) every step's LP, gradient and margin of the flown profile share one
    geometry instead of recomputing it (``chord_pairs`` was 6 % of a ch. 7 run).  A
    result with derivatives also serves a request without.  The cached arrays are made
    read-only, so a caller that tried to change one would raise rather than corrupt the
    next step's geometry.
    """
    rho = team.rho[team.robot]
    key = (team.p0.tobytes(), team.p1.tobytes(), team.pois.tobytes(), rho.tobytes(),
           team.p0.shape, team.pois.shape, float(kappa_max))
    with _GEOMETRY_LOCK:
        geom = _GEOMETRY_CACHE.get(key)
        if geom is not None and (geom.d_p0 is not None or not with_derivatives):
            _GEOMETRY_CACHE.move_to_end(key)
            return geom
    geom = chord_pairs(team.p0, team.p1, team.pois, rho, with_derivatives=with_derivatives,
                       kappa_max=kappa_max)
    for f in dataclasses.fields(geom):
        arr = getattr(geom, f.name)
        if isinstance(arr, np.ndarray):
            arr.setflags(write=False)
    with _GEOMETRY_LOCK:           # the nodes' executors may run callbacks in threads
        _GEOMETRY_CACHE[key] = geom
        _GEOMETRY_CACHE.move_to_end(key)
        while len(_GEOMETRY_CACHE) > _GEOMETRY_CACHE_SIZE:
            _GEOMETRY_CACHE.popitem(last=False)
    return geom


def _directions(team):
    e = team.p1 - team.p0
    u = np.zeros_like(e)
    ok = team.seg_len > 0
    u[ok] = e[ok] / team.seg_len[ok, None]
    return u


def _uncovered(geom, kept):
    covered = np.bincount(geom.poi, minlength=kept.size) > 0
    return np.flatnonzero(kept & ~covered)


# ---------------------------------------------------------------------------------------
# Margin of a given profile


def margin_of_profile(paths, speeds, pois, phi, c, rho):
    """
    Compute the stability margin of any speed profile (SPEC (5.1)/(5.2), SPEEDLP §1.3).

    ``s_i = phi_i - sum_r c_ri tau_ri / T_r`` with ``T_r = sum_j l_rj / v_rj`` and
    ``tau_ri = sum_j M_rij / v_rj``; ``S = -max_i s_i`` over the POIs with ``phi > 0``.
    Independent of the LP: use it for true vs estimated margins and for the margin of
    the profile actually flown.  Only ``c > 0`` is required here.

    Parameters
    ----------
    paths : list of (n_r, 2) array_like
        Closed paths [m].
    speeds : scalar, (N,), list of (n_r,) or flat (sum n_r,) array_like
        Speed on every segment [m/s], ``> 0``.
    pois : (m, 2) array_like
        POIs [m].
    phi : (m,) array_like
        Production rates (true or estimated).
    c : float or array_like
        Consumption rates, see the module docstring.
    rho : float or (N,) array_like
        Footprint radius [m].

    Returns
    -------
    MarginReport
        ``margin``, per-POI ``s``, ``tau``, ``periods``, ``kept_pois``, ``uncovered_pois``.

    """
    team = _team(paths, pois, rho)
    p = _phi(phi, team.n_pois)
    cc = _consumption(c, team)
    v = _speeds(speeds, team)
    return _margin_from(team, _geometry(team), 1.0 / v, p, cc)


def _margin_from(team, geom, alpha, p, cc):
    n, m = team.n_robots, team.n_pois
    periods = team.robot_sum(team.seg_len * alpha)
    tau = np.bincount(team.robot[geom.seg] * m + geom.poi,
                      weights=geom.length * alpha[geom.seg], minlength=n * m).reshape(n, m)
    s = p - np.sum(cc * tau / periods[:, None], axis=0)
    kept = p > 0
    margin = float(-np.max(s[kept])) if kept.any() else float('inf')
    return MarginReport(margin, s, tau, periods, kept, _uncovered(geom, kept))


class GuardVerdict(NamedTuple):
    """
    The margin guard's answer for every row (see :func:`guard_margins`).

    Attributes
    ----------
    bad : (K,) ndarray of bool
        The moved paths would lower row ``k``'s optimum below its floor (a failed LP
        counts as bad).
    margins : (K,) ndarray
        The moved optimum where it was solved, else the certified lower bound.
    active : list of (k,) ndarray of int
        The POIs active in the moved solution of each bad row (empty for the others).
    solved : (K,) ndarray of bool
        Rows that needed an LP and got one (the others were certified by their last
        profile, or left undecided).
    decided : (K,) ndarray of bool
        Rows whose verdict is known: all of them, unless ``enough`` ended the solves
        early (an undecided row has ``bad`` False and its lower bound in ``margins``).

    """

    bad: np.ndarray
    margins: np.ndarray
    active: list
    solved: np.ndarray
    decided: np.ndarray


def guard_floors(s_hat):
    """
    Return the margin each robot's moved LP must keep: ``S_hat`` less a relative 1e-9.

    The slack absorbs the solver's tolerance, so a move that leaves the optimum where it
    is never counts as a drop; ``S_hat = +inf`` (nothing of interest yet) cannot be
    lowered, its floor is ``-inf``.  The one formula of the simulator's guard
    (``engine.Team._guard``) and the persistent node's.

    Parameters
    ----------
    s_hat : float or (K,) array_like
        The estimated margins now.

    Returns
    -------
    ndarray
        The floors, the shape of ``s_hat``.

    """
    s = np.asarray(s_hat, dtype=float)
    finite = np.isfinite(s)
    kept = np.where(finite, s, 0.0)
    return np.where(finite, kept - 1e-9 * np.maximum(1.0, np.abs(kept)), -np.inf)


def guard_margins(paths, pois, phi_rows, c, rho, v_min, v_max, *, floors, last=None,
                  warm=None, enough=None):
    """
    Answer the margin guard, whether the moved paths lower any robot's estimated margin.

    Row ``k`` is robot ``k``'s LP-S with its estimate ``phi_rows[k]``.  Its last optimal
    profile ``last[k]``, flown on the moved paths, is feasible there (SPEEDLP §9.2), so
    its margin there (``margin_lower_bounds``) bounds the moved optimum from below: where
    it is at or above ``floors[k]`` the row cannot be bad and needs no LP.  Only the other
    rows are solved (from ``warm``'s slot ``k``; rows with equal estimates share a
    solve).  The verdict does not depend on the certificate or the warm start: the
    optimal value is unique, and the active POIs come from the dual, which was unique
    on every LP measured (docs/speed_lp.md).

    Parameters
    ----------
    paths : list of (n_r, 2) array_like
        The moved paths [m].
    pois, c, rho, v_min, v_max
        As for ``solve_max_margin``.
    phi_rows : (K, m) array_like
        The estimate of each row (``c > phi`` at every kept POI).
    floors : (K,) array_like
        The margin each row must keep (``-inf``: nothing to keep).
    last : list of SpeedProfile, optional
        Each row's last optimal profile (None entries, or no list: no certificate).
    warm : WarmStart, optional
        Start each solved row from its slot's last basis.
    enough : callable, optional
        ``enough(k, active_k) -> bool``, called for every bad row in row order; True
        leaves the rows not yet solved undecided.  For a caller whose answer no further
        bad row can change (``engine.Team._guard``: in its last round one bad row stops
        every waypoint), so that it pays for no LP it does not read.

    Returns
    -------
    GuardVerdict

    """
    team = _team(paths, pois, rho)
    ph = np.asarray(phi_rows, dtype=float)
    if ph.ndim != 2 or ph.shape[1] != team.n_pois:
        raise ConfigError('phi_rows', f'shape {ph.shape}', f'expected (K, {team.n_pois})')
    _check_finite(ph, 'phi_rows')
    floors = np.asarray(floors, dtype=float)
    if floors.shape != (ph.shape[0],):
        raise ConfigError('floors', f'shape {floors.shape}', f'expected ({ph.shape[0]},)')
    if last is not None and len(last) != ph.shape[0]:
        raise ConfigError('last', f'{len(last)} profiles', f'expected {ph.shape[0]}, one a row')
    cc = _consumption(c, team, ph.max(axis=0))
    lo, hi = _speed_limits(v_min, v_max, team)
    geom = _geometry(team)
    margins = _lower_bounds(team, geom, last or [None] * len(ph), ph, cc)
    decided = margins >= floors
    solved = np.zeros(len(ph), dtype=bool)
    bad = np.zeros(len(ph), dtype=bool)
    active = [np.zeros(0, dtype=int) for _ in range(len(ph))]
    rows = [int(k) for k in np.flatnonzero(~decided)]
    # Rows with equal estimates share a solve: the first of each is solved (in threads
    # where set_lp_threads allows), in row order.
    firsts = {}
    for k in rows:
        firsts.setdefault(ph[k].tobytes(), k)
    unique = list(firsts.values())
    first = {}
    with _InOrder(lambda k: _solve_lps(team, geom, ph[k], cc, 1.0 / hi, 1.0 / lo,
                                       'highs-ds', warm=warm, slot=k), unique) as solves:
        results = iter(solves)
        for k in rows:
            key = ph[k].tobytes()
            if key not in first:
                first[key] = (next(results), k)
            elif warm is not None:
                warm._copy(first[key][1], k)
            prof = first[key][0]
            margins[k] = prof.margin
            solved[k] = decided[k] = True
            if not prof.margin >= floors[k]:    # NaN (a failed LP) counts as bad
                bad[k] = True
                active[k] = prof.active_pois
                if enough is not None and enough(k, active[k]):
                    break
    return GuardVerdict(bad, margins, active, solved, decided)


def margin_lower_bounds(paths, profiles, pois, phi_rows, c, rho):
    """
    Certify, without a solve, that moved paths keep each LP's optimum above a floor.

    SPEEDLP §9.2: robot ``k``'s last optimal profile (every robot's slowness
    ``alpha_k``, from ``profiles[k].alphas``), flown on the moved ``paths``, is a feasible
    point of the moved LP-S (its fractions ``y = alpha / (l'^T alpha)`` obey the same
    bounds), so its margin there bounds the moved optimum from below::

        S_lb,k = min_i ( sum_r c_ri (M'_r alpha_kr)_i / (l'_r^T alpha_kr) - phi_k,i )
               <= S*'_k

    over the POIs with ``phi_k,i > 0``.  One geometry for all rows, then one sparse
    product per row: no LP.

    Parameters
    ----------
    paths : list of (n_r, 2) array_like
        The moved paths [m].
    profiles : list of SpeedProfile
        An ``OK`` LP-S result per row (rows whose profile is None or not ``OK``, or was
        solved on paths of other sizes, get ``-inf``).
    pois : (m, 2) array_like
        POIs [m].
    phi_rows : (K, m) array_like
        The estimate each row's LP was solved with.
    c, rho
        As for ``solve_max_margin``.

    Returns
    -------
    (K,) ndarray
        ``S_lb,k``; ``+inf`` for a row with no POI of ``phi > 0``.

    """
    team = _team(paths, pois, rho)
    ph = np.asarray(phi_rows, dtype=float)
    if ph.ndim != 2 or ph.shape[1] != team.n_pois or ph.shape[0] != len(profiles):
        raise ConfigError('phi_rows', f'shape {ph.shape}',
                          f'expected ({len(profiles)}, {team.n_pois})')
    return _lower_bounds(team, _geometry(team), profiles, ph, _consumption(c, team))


def _lower_bounds(team, geom, profiles, ph, cc):
    out = np.full(len(profiles), -np.inf)
    for k, prof in enumerate(profiles):
        if prof is not None and prof.ok and [len(a) for a in prof.alphas] == list(team.n_seg):
            out[k] = _margin_from(team, geom, np.concatenate(prof.alphas), ph[k], cc).margin
    return out


# ---------------------------------------------------------------------------------------
# LP-S


def _nan_profile(team, status, message, kept, uncovered, source='lp-s'):
    nan = [np.full(k, np.nan) for k in team.n_seg]
    m = team.n_pois
    return SpeedProfile(status, float('nan'), np.full(team.n_robots, np.nan), nan,
                        [x.copy() for x in nan], [x.copy() for x in nan],
                        np.full(m, np.nan), np.full(team.n_robots, np.nan), np.full(m, np.nan),
                        np.zeros(0, dtype=int), uncovered, kept, message, source)


class _LPResult(NamedTuple):
    status: int
    x: Optional[np.ndarray]
    ub_marginals: Optional[np.ndarray]
    eq_marginals: Optional[np.ndarray]
    message: str
    iterations: int = 0


_HIGHS_OPTIONS = (('output_flag', False), ('presolve', 'off'), ('solver', 'simplex'),
                  ('simplex_strategy', 1))
_highs_local = threading.local()


def _highs_solver():
    """Return this thread's HiGHS instance, its options set once (passModel resets the rest)."""
    solver = getattr(_highs_local, 'solver', None)
    if solver is None:
        solver = _highs_core._Highs()
        for key, val in _HIGHS_OPTIONS:
            solver.setOptionValue(key, val)
        _highs_local.solver = solver
    return solver


_LP_THREADS = 1
_THREADS_FROM = 3
_POOL = None
_POOL_LOCK = threading.Lock()


def set_lp_threads(n):
    """
    Solve up to ``n`` independent LPs of one call at once (default 1: no threads).

    ``team_profiles`` (one LP per robot with its own estimate) and ``guard_margins``
    (one per uncertified row) then run their rows' solves, where there are at least
    three, in a pool of ``n`` threads: HiGHS releases the GIL while it runs, each thread
    has its own HiGHS instance, and a row's answer depends only on its inputs and its
    own warm slot, so the results are the same for every ``n``.  Returns the previous
    value.
    """
    global _LP_THREADS, _POOL
    n = int(n)
    if n < 1:
        raise ConfigError('lp_threads', n, 'must be >= 1')
    with _POOL_LOCK:
        old, _LP_THREADS = _LP_THREADS, n
        if _POOL is not None and n != old:
            _POOL.shutdown(wait=True)
            _POOL = None
    return old


def _pool():
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = concurrent.futures.ThreadPoolExecutor(
                max_workers=_LP_THREADS, thread_name_prefix='infopath-lp')
        return _POOL


class _InOrder:
    """
    ``fn(item)`` for each item, in order, up to ``set_lp_threads`` solves ahead.

    Iterate it inside ``with``: leaving the block (also by ``break``) waits for the
    solves still running, so none of them writes a warm slot after the caller returned.
    """

    def __init__(self, fn, items):
        self.fn, self.items = fn, list(items)
        self._pending = collections.deque()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        while self._pending:
            self._pending.popleft().exception()   # wait; an error was already raised
        return False

    def __iter__(self):
        # With two rows (ch. 7) handing them to threads cost more than the overlap of
        # the two HiGHS runs saved (ch. 7: 15.5 -> 18.0 s); from three on it pays.
        if _LP_THREADS <= 1 or len(self.items) < _THREADS_FROM:
            yield from map(self.fn, self.items)
            return
        pool = _pool()
        todo = iter(self.items)
        for item in itertools.islice(todo, _LP_THREADS):
            self._pending.append(pool.submit(self.fn, item))
        while self._pending:
            result = self._pending.popleft().result()
            nxt = next(todo, _InOrder)
            if nxt is not _InOrder:
                self._pending.append(pool.submit(self.fn, nxt))
            yield result


class _Matrix(NamedTuple):
    """A sparse LP matrix in canonical CSC form (sorted row indices, no duplicates)."""

    indptr: np.ndarray
    indices: np.ndarray
    data: np.ndarray
    shape: tuple

    @classmethod
    def from_triplets(cls, rows, cols, vals, shape):
        """
        Compress ``(row, col, value)`` triplets.

        The same arrays as ``scipy.sparse.csc_array((vals, (rows, cols)))``, whose
        construction was 12 % of a ch. 7 run; positions given twice are summed through
        scipy as it does.
        """
        order = np.lexsort((rows, cols))
        r, c = rows[order], cols[order]
        if r.size > 1 and np.any((r[1:] == r[:-1]) & (c[1:] == c[:-1])):
            a = sparse.csc_array((vals, (rows, cols)), shape=shape)
            return cls(a.indptr, a.indices, a.data, shape)
        indptr = np.zeros(shape[1] + 1, dtype=np.int32)
        np.cumsum(np.bincount(c, minlength=shape[1]), out=indptr[1:])
        return cls(indptr, r.astype(np.int32), np.asarray(vals, dtype=float)[order], shape)

    @classmethod
    def from_scipy(cls, a):
        """Take a ``scipy.sparse`` matrix."""
        a = sparse.csc_array(a)
        return cls(a.indptr, a.indices, a.data, a.shape)

    def scipy(self):
        """Return the matrix as a ``scipy.sparse.csc_array``."""
        return sparse.csc_array((self.data, self.indices, self.indptr), shape=self.shape)


class WarmStart:
    """
    The last optimal bases of a caller's LPs, so that the next solve starts from them.

    One store per caller and purpose (``engine.Team`` keeps one for the margin guard's
    trial LPs, a persistent node one for its robot's), one slot per robot row of
    ``team_profiles``.  A slot keeps the basis HiGHS ended with and the
    shape and kept-POI set of its LP; a solve whose LP has another shape or another kept
    set starts cold.  SPEEDLP §9.1: between two steps the LP changes little (learning:
    only ``p``; shaping: the chord lengths of the moved segments), so the dual simplex
    from the last optimal basis needs a few pivots where a cold solve needs 70-160.

    Attributes
    ----------
    warm, cold : int
        Solves that started from a kept basis, and solves that started cold.
    reused : int
        Warm solves answered by the kept basis itself, without HiGHS (only the row
        bounds had changed and its basic solution stayed feasible, ``_Kept.resolve``).
    iterations : int
        Simplex iterations of all solves (both stages).

    """

    def __init__(self):
        self._slots = {}
        self._asm = {}                  # slot -> (geometry, inputs, _Assembly)
        self._lock = threading.Lock()
        self.warm = 0
        self.cold = 0
        self.reused = 0
        self.iterations = 0

    def _get(self, slot, key):
        kept = self._slots.get(slot)
        return kept[1] if kept is not None and kept[0] == key else None

    def _put(self, slot, key, basis):
        self._slots[slot] = (key, basis)

    def _copy(self, src, dst):
        if src in self._slots:
            self._slots[dst] = self._slots[src]

    def _assembly(self, slot, geom, inputs):
        kept = self._asm.get(slot)
        return kept[2] if kept is not None and kept[0] is geom and kept[1] == inputs else None

    def _keep_assembly(self, slot, geom, inputs, asm):
        self._asm[slot] = (geom, inputs, asm)

    def clear(self):
        """Forget every basis (the next solves start cold)."""
        self._slots.clear()
        self._asm.clear()


_FEASIBILITY_TOL = 1e-9


def _layout(solver, x, row_value, col_lo, col_hi, lo, hi):
    """
    Return the basis HiGHS just ended with, as :meth:`_Kept.resolve` reads it.

    ``getBasicVariables`` numbers a column ``j >= 0`` and a row ``-1 - i``; a nonbasic
    column sits at the bound its value equals, a nonbasic row at the bound nearer its
    activity (one cheap call: converting the basis's status lists cost 0.2 ms).
    """
    bv = np.asarray(solver.getBasicVariables()[1])
    basic = np.sort(bv[bv >= 0])
    nonbasic = np.ones(x.size, dtype=bool)
    nonbasic[basic] = False
    at_hi = nonbasic & (x == col_hi)
    at_lo = nonbasic & ~at_hi & (x == col_lo)
    free = nonbasic & ~at_hi & ~at_lo
    basic_rows = np.zeros(lo.size, dtype=bool)
    basic_rows[-1 - bv[bv < 0]] = True
    fixed_rows = np.flatnonzero(~basic_rows)
    rv = row_value[fixed_rows]
    row_hi = np.abs(rv - hi[fixed_rows]) <= np.abs(rv - lo[fixed_rows])
    if free.any() or basic.size != fixed_rows.size or not basic.size:
        return None                         # a free nonbasic or an odd basis: HiGHS
    return at_hi, at_lo, basic, fixed_rows, row_hi


class _Kept:
    """
    An optimal basis of an LP, and what re-solving from it without HiGHS needs.

    SPEEDLP §9.1: where only the row bounds change (the learning phase: ``p``; a step
    whose paths did not move), the optimal basis stays dual feasible, and if its basic
    solution ``x_B = B^-1 (r - N x_N)`` is still primal feasible it is still optimal:
    HiGHS would stop there after no pivot.  :meth:`resolve` computes that solution with
    a sparse LU of ``B`` kept from the first re-solve; the duals are the kept ones (they
    depend on ``B`` and the costs only).  Any other change (the matrix, the costs, a
    column bound other than the second stage's margin floor) or a basic value outside
    its bounds by more than ``_FEASIBILITY_TOL`` returns None, and the caller runs HiGHS
    from the basis.
    """

    def __init__(self, A, cost, bounds, bases, dual, cost2=None, layouts=None):
        self.A, self.cost, self.bounds, self.cost2 = A, cost, bounds, cost2
        self.bases = bases                  # (first stage's, second stage's or None)
        self.dual = dual
        self._layouts = layouts or (None,) * len(bases)
        self._lu = [None] * len(bases)      # per stage: the layout and the LU of B
        self._cols = None                   # the column of every entry of A

    def same_lp(self, cost, A, bounds, cost2):
        if A is self.A and cost is self.cost and bounds is self.bounds \
                and cost2 is self.cost2:
            return True                     # the kept assembly (WarmStart._assembly)
        k = self.A
        if k.shape != A.shape or not (np.array_equal(k.indptr, A.indptr)
                                      and np.array_equal(k.indices, A.indices)
                                      and np.array_equal(k.data, A.data)):
            return False
        if not (np.array_equal(self.cost, cost) and np.array_equal(self.bounds, bounds)):
            return False
        if (cost2 is None) != (self.cost2 is None):
            return False
        return cost2 is None or np.array_equal(self.cost2, cost2)

    def _matvec(self, x):
        if self._cols is None:
            self._cols = np.repeat(np.arange(self.A.shape[1]), np.diff(self.A.indptr))
        return np.bincount(self.A.indices, weights=self.A.data * x[self._cols],
                           minlength=self.A.shape[0])

    def _factor(self, stage):
        if self._lu[stage] is None:
            self._lu[stage] = False         # no layout, or a singular B: HiGHS
            layout = self._layouts[stage]
            if layout is not None:
                at_hi, at_lo, basic, fixed_rows, row_hi = layout
                # B = A[fixed rows, basic columns], cut from the CSC arrays (scipy's
                # fancy indexing cost ten times more).
                ip, k = self.A.indptr, basic.size
                counts = ip[basic + 1] - ip[basic]
                first = np.cumsum(counts) - counts
                at = np.repeat(ip[basic] - first, counts) + np.arange(counts.sum())
                new_row = np.full(self.A.shape[0], -1)
                new_row[fixed_rows] = np.arange(k)
                rows = new_row[self.A.indices[at]]
                keep = rows >= 0
                indptr = np.zeros(k + 1, dtype=np.int32)
                np.cumsum(np.bincount(np.repeat(np.arange(k), counts)[keep], minlength=k),
                          out=indptr[1:])
                from scipy.sparse.linalg import splu
                try:
                    lu = splu(sparse.csc_array((self.A.data[at][keep], rows[keep], indptr),
                                               shape=(k, k)), permc_spec='COLAMD')
                except RuntimeError:        # singular (it should not be)
                    lu = None
                if lu is not None:
                    self._lu[stage] = layout + (lu,)
        return self._lu[stage]

    def _primal(self, stage, lo, hi, col_lo, col_hi):
        fac = self._factor(stage)
        if fac is False:
            return None
        at_hi, at_lo, basic, fixed_rows, row_hi, lu = fac
        x = np.where(at_hi, col_hi, np.where(at_lo, col_lo, 0.0))
        x[basic] = 0.0
        r = np.where(row_hi, hi[fixed_rows], lo[fixed_rows])
        if not (np.isfinite(x).all() and np.isfinite(r).all()):
            return None
        x[basic] = lu.solve(r - self._matvec(x)[fixed_rows])
        tol = _FEASIBILITY_TOL * (1.0 + np.abs(x))
        if np.any(x < col_lo - tol) or np.any(x > col_hi + tol):
            return None
        act = self._matvec(x)
        tol = _FEASIBILITY_TOL * (1.0 + np.abs(act))
        if np.any(act < lo - tol) or np.any(act > hi + tol):
            return None
        return x

    def resolve(self, n_ub, lo, hi, second):
        """Return the ``_LPResult`` of the kept basis on new row bounds, or None."""
        col_lo, col_hi = self.bounds[:, 0], self.bounds[:, 1]
        x = self._primal(0, lo, hi, col_lo, col_hi)
        if x is None:
            return None
        if second is not None:
            col = second[1]
            floor = x[col]
            col_lo2 = col_lo.copy()
            col_lo2[col] = floor
            x = self._primal(1, lo, hi, col_lo2, col_hi)
            if x is None:
                return None
            x[col] = floor
        d = self.dual
        return _LPResult(0, x, d[:n_ub], d[n_ub:], 'HiGHS dual simplex: Optimal (kept basis)',
                         0)


def _highs_direct(cost, A, n_ub, lo, hi, bounds, *, basis=None, second=None, keep=False):
    """
    Solve with the HiGHS dual simplex that scipy bundles, without linprog's wrapper.

    ``basis`` (a :class:`_Kept` of an LP of the same shape) starts the dual simplex
    from its first stage's basis; where the LP differs from the kept one only in its row
    bounds, :meth:`_Kept.resolve` may answer without HiGHS.  ``second = (cost2, col)``
    then solves a second stage: ``min cost2.x`` with column ``col`` (the margin) bounded
    below by the first stage's optimum, by the dual simplex from the kept second stage's
    basis or, without one, by the primal simplex from the first stage's optimal basis.
    Its primal replaces the first stage's (``x[col]`` set to that optimum), the duals
    stay the first stage's (``_solve_lps``).  Returns the result and the new
    :class:`_Kept` (with what :meth:`_Kept.resolve` needs only if ``keep``).
    """
    cost2 = None if second is None else second[0]
    basis2 = None
    if basis is not None:
        if basis.same_lp(cost, A, bounds, cost2):
            res = basis.resolve(n_ub, lo, hi, second)
            if res is not None:
                return res, basis
        basis, basis2 = basis.bases[0], (basis.bases[1] if len(basis.bases) > 1 else None)
    h = _highs_core
    solver = _highs_solver()
    n = cost.size
    # The array form of passModel: filling a HighsLp's members converted every array
    # element by element (0.2-0.5 ms per LP, as much as a warm solve).  HiGHS takes the
    # column starts without the final count, and an integrality array (all continuous).
    status = solver.passModel(
        n, lo.size, A.data.size, 1, 1, 0.0, cost, np.ascontiguousarray(bounds[:, 0]),
        np.ascontiguousarray(bounds[:, 1]), lo, hi, np.ascontiguousarray(A.indptr[:-1]),
        A.indices, A.data, _continuous(n))
    if status == h.HighsStatus.kError:
        raise RuntimeError('HiGHS refused the model')
    if basis is not None:
        solver.setBasis(basis)
    run = solver.run()
    model = solver.getModelStatus()
    iterations = solver.getInfo().simplex_iteration_count
    text = f'HiGHS dual simplex: {solver.modelStatusToString(model)}'
    code = 4 if run == h.HighsStatus.kError else _highs_codes().get(model, 4)
    if code != 0:
        return _LPResult(code, None, None, None, text, iterations), None
    sol = solver.getSolution()
    dual = np.asarray(sol.row_dual, dtype=float)
    x = np.asarray(sol.col_value, dtype=float)
    optimal = (solver.getBasis(),)
    col_lo, col_hi = bounds[:, 0], bounds[:, 1]
    layouts = (_layout(solver, x, np.asarray(sol.row_value, dtype=float), col_lo, col_hi,
                       lo, hi),) if keep else None
    if second is not None:
        col = second[1]
        floor = x[col]
        solver.changeColsCost(cost.size, np.arange(cost.size, dtype=np.int32), cost2)
        solver.changeColBounds(col, floor, np.inf)
        if basis2 is not None:
            # The last second stage's optimal basis stays dual feasible while its costs
            # (the geometry) stand still: the dual simplex from it, as for the first.
            solver.setBasis(basis2)
        else:
            solver.setOptionValue('simplex_strategy', 4)  # primal: this basis is feasible
        run = solver.run()
        solver.setOptionValue('simplex_strategy', 1)
        iterations += solver.getInfo().simplex_iteration_count
        if run == h.HighsStatus.kError or solver.getModelStatus() != h.HighsModelStatus.kOptimal:
            return _LPResult(4, None, None, None, 'HiGHS: the second stage failed',
                             iterations), None
        sol = solver.getSolution()
        x = np.asarray(sol.col_value, dtype=float)
        optimal += (solver.getBasis(),)
        if keep:
            col_lo = col_lo.copy()
            col_lo[col] = floor
            layouts += (_layout(solver, x, np.asarray(sol.row_value, dtype=float), col_lo,
                                col_hi, lo, hi),)
        x[col] = floor                      # the first stage's optimum, exactly
    kept = _Kept(A, cost, bounds, optimal, dual, cost2, layouts)
    return _LPResult(0, x, dual[:n_ub], dual[n_ub:], text, iterations), kept


_CODES = {}
_CONTINUOUS = {}


def _continuous(n):
    arr = _CONTINUOUS.get(n)
    if arr is None:
        arr = _CONTINUOUS[n] = np.zeros(n, dtype=np.int32)
    return arr


def _highs_codes():
    if not _CODES:
        h = _highs_core
        _CODES.update({h.HighsModelStatus.kOptimal: 0, h.HighsModelStatus.kIterationLimit: 1,
                       h.HighsModelStatus.kTimeLimit: 1, h.HighsModelStatus.kInfeasible: 2,
                       h.HighsModelStatus.kUnbounded: 3,
                       h.HighsModelStatus.kUnboundedOrInfeasible: 3})
    return _CODES


def _linprog(cost, A, n_ub, b_ub, b_eq, bounds, method, *, basis=None, second=None,
             keep=False):
    """
    Solve ``min cost.x`` s.t. ``A[:n_ub] x <= b_ub``, ``A[n_ub:] x = b_eq``, bounds.

    ``A`` is a :class:`_Matrix`, the inequality rows first.  For ``'highs-ds'`` the
    HiGHS dual simplex bundled with scipy is called directly when its binding is
    importable: linprog's Python wrapper cost ~1.4 ms of ~5.4 ms on the ch. 5 team
    (bench/bench_speed_lp.py) and the numbers are identical.  Any failure of that
    private binding falls back to ``scipy.optimize.linprog`` (which starts cold and
    solves ``second`` as a second LP).  HiGHS presolve is off: it costs more than it
    saves on these small LPs.  One HiGHS instance per thread serves every solve
    (``passModel`` replaces its model, basis and solution).  ``basis``, ``second`` and
    ``keep`` as for :func:`_highs_direct`.  Returns the result and the new :class:`_Kept` (None
    from the fallback).
    """
    b_ub = np.asarray(b_ub, dtype=float)
    if method == 'highs-ds' and _USE_DIRECT_HIGHS and _highs_core is not None:
        lo = np.concatenate([np.full(n_ub, -np.inf), b_eq])
        hi = np.concatenate([b_ub, b_eq])
        try:
            return _highs_direct(cost, A, n_ub, lo, hi, bounds, basis=basis, second=second,
                                 keep=keep)
        except (AttributeError, TypeError, RuntimeError, ValueError):
            _highs_local.solver = None       # a failed instance is not reused
    a = A.scipy()
    a_ub, a_eq = a[:n_ub], a[n_ub:]
    if a_eq.shape[0] == 0:
        a_eq = b_eq = None
    options = {'presolve': False} if method in ('highs-ds', 'highs') else None
    res = linprog(cost, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds,
                  method=method, options=options)
    if res.status != 0:
        return _LPResult(int(res.status), None, None, None, str(res.message)), None
    eq = np.zeros(0) if a_eq is None else np.asarray(res.eqlin.marginals, dtype=float)
    x = res.x
    if second is not None:
        cost2, col = second
        floor = x[col]
        bounds2 = np.array(bounds, dtype=float)
        bounds2[col, 0] = floor
        res2 = linprog(cost2, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds2,
                       method=method, options=options)
        if res2.status != 0:
            return _LPResult(4, None, None, None, 'the second stage failed'), None
        x = np.array(res2.x)
        x[col] = floor
    return _LPResult(0, x, np.asarray(res.ineqlin.marginals, dtype=float), eq,
                     str(res.message)), None


class _Assembly(NamedTuple):
    """LP-S's arrays that do not depend on ``p`` (``_assemble``)."""

    ki: np.ndarray
    mk: int
    rr: np.ndarray
    cj: np.ndarray
    cm: np.ndarray
    A: '_Matrix'
    n_ub: int
    n_v: int
    bounds: np.ndarray
    cost: np.ndarray
    cost2: Optional[np.ndarray]


def _assemble(team, geom, kept, cc, a, b, flown):
    """Assemble LP-S (SPEEDLP §3.2, §5.1) for the kept POIs, all but its right-hand side."""
    n_rob = team.n_robots
    n_y = int(team.offset[-1])
    ki = np.flatnonzero(kept)
    mk = ki.size
    # Margin-row entries c_ri M_r,ij on the covered pairs of kept POIs, rows renumbered.
    row_of = np.cumsum(kept) - 1
    use = kept[geom.poi]
    rr = row_of[geom.poi[use]]
    cj = geom.seg[use]
    cm = cc[team.robot[cj], geom.poi[use]] * geom.length[use]
    # Shifted Charnes--Cooper variables z = y - a t >= 0 turn the two bound rows per
    # segment (a t <= y <= b t, §3.2) into one row z <= (b - a) t, which halves the
    # rows HiGHS sees without changing the LP: x = [z, t, S].
    cma = np.bincount(rr * n_rob + team.robot[cj], weights=cm * a[cj],
                      minlength=mk * n_rob)                    # (mk, N) flat
    tpair = np.flatnonzero(cma)
    tr, tc = np.divmod(tpair, n_rob)
    n_v = n_y + n_rob + 1
    n_ub = mk + n_y
    col_t = n_y + team.robot
    jr = np.arange(n_y)
    # One matrix: the margin and bound rows (<=), then the period rows l_r^T y_r = 1.
    la = team.robot_sum(team.seg_len * a)
    rows = np.concatenate([rr, tr, np.arange(mk), mk + jr, mk + jr,
                           n_ub + team.robot, n_ub + np.arange(n_rob)])
    cols = np.concatenate([cj, n_y + tc, np.full(mk, n_v - 1), jr, col_t,
                           jr, n_y + np.arange(n_rob)])
    vals = np.concatenate([-cm, -cma[tpair], np.ones(mk), np.ones(n_y), a - b,
                           team.seg_len, la])
    A = _Matrix.from_triplets(rows, cols, vals, (n_ub + n_rob, n_v))
    bounds = np.zeros((n_v, 2))
    bounds[:, 1] = np.inf
    bounds[-1, 0] = -np.inf
    cost = np.zeros(n_v)
    cost[-1] = -1.0
    cost2 = None
    if flown:
        # Shortest periods first: max sum_r t_r l_r^T a (each term <= 1: t_r = 1 / T_r and
        # l_r^T a the period at v_max); then, to leave no freedom, the most consumption
        # (sum_i c (M y)_i scaled to <= 1 by the largest consumption rate), weighted
        # _TIE_BREAK, its ties broken by the flat segment index.
        weight = np.bincount(cj, weights=cm, minlength=n_y) / max(float(cc.max()), 1e-300)
        weight = _TIE_BREAK * weight * (1.0 + 1e-6 * np.arange(1, n_y + 1) / n_y)
        cost2 = np.concatenate([-weight, -(la + team.robot_sum(weight * a)), [0.0]])
    return _Assembly(ki, mk, rr, cj, cm, A, n_ub, n_v, bounds, cost, cost2)


def _solve_lps(team, geom, p, cc, a, b, method, *, warm=None, slot=0, flown=False):
    """
    Solve LP-S (SPEEDLP §3.2, assembly §5.1) on prepared geometry.

    ``warm`` (a :class:`WarmStart`) starts the dual simplex from the basis its ``slot``
    ended with, when the LP has the same shape and kept POIs, and keeps the new optimal
    basis there.  The optimal value is unique, so it does not depend on the start (to
    the solver's tolerance); the dual ``lam`` was unique on every LP of the thesis
    scenarios (the active POIs and the gradient's ``lam`` agree with a cold solve); the
    primal ``y`` was not (95 % of the ch. 7 LPs are dual degenerate: many profiles reach
    ``S*``).  So with ``flown=True`` the profile is chosen by a rule of the data alone,
    never by the solver's path: among the profiles of maximal margin, the one with the
    shortest periods, ``max sum_r t_r l_r^T a_r`` (``t_r = 1 / T_r``; every steady-state
    peak of the field grows with the period, SPEEDLP §2.3), plus ``1e-3`` times the
    team's consumption ``sum_r sum_i c_ri (M_r y_r)_i / max c`` so that no freedom is
    left (ties of it broken by ``1e-6 j / J`` on the flat segment index ``j``), subject
    to ``S >= S*`` (a second stage, solved from the first's optimal basis by the primal
    simplex).  The duals (``lam``, ``mu``; the gradient, SPEEDLP §5.3) stay the first
    stage's: any optimal primal with any optimal dual is a KKT pair of LP-S.  Without
    ``flown`` the profile is the first stage's vertex (what the simulator and the nodes
    fly today, and all the margin guard needs: the value and the active POIs).
    """
    n_rob, m = team.n_robots, team.n_pois
    n_y = int(team.offset[-1])
    kept = p > 0
    uncovered = _uncovered(geom, kept)
    if not kept.any():
        alpha = a.copy()
        periods = team.robot_sum(team.seg_len * alpha)
        y = alpha / periods[team.robot]
        return SpeedProfile(LPStatus.OK, float('inf'), periods, team.split(1.0 / alpha),
                            team.split(alpha), team.split(y), np.zeros(m), np.zeros(n_rob),
                            np.full(m, np.nan), np.zeros(0, dtype=int), uncovered, kept,
                            'no POI with phi > 0: the margin is +inf, flying at v_max')
    # The assembly depends on the geometry, the kept set, c and the speed limits, not on
    # p: a warm slot keeps it while they stand still (learning), ~0.15 ms a solve.
    inputs = (kept.tobytes(), cc.tobytes(), a.tobytes(), b.tobytes(), bool(flown))
    asm = warm._assembly(slot, geom, inputs) if warm is not None else None
    if asm is None:
        asm = _assemble(team, geom, kept, cc, a, b, flown)
        if warm is not None:
            warm._keep_assembly(slot, geom, inputs, asm)
    ki, mk, rr, cj, cm, A, n_ub, n_v, bounds, cost, cost2 = asm
    b_ub = np.concatenate([-p[ki], np.zeros(n_y)])
    b_eq = np.ones(n_rob)
    second = None
    key = (n_ub + n_rob, n_v, kept.tobytes())
    basis = warm._get(slot, key) if warm is not None else None
    if flown:
        second = (cost2, n_v - 1)
    res, optimal = _linprog(cost, A, n_ub, b_ub, b_eq, bounds, method, basis=basis,
                            second=second, keep=warm is not None)
    if warm is not None:
        with warm._lock:                # rows may be solved in threads (set_lp_threads)
            warm.iterations += res.iterations
            if basis is None:
                warm.cold += 1
            else:
                warm.warm += 1
                warm.reused += int(optimal is basis)
            if optimal is not None:
                warm._put(slot, key, optimal)
    status = LPStatus(res.status)
    if status != LPStatus.OK:
        return _nan_profile(team, status, res.message, kept, uncovered)
    x = res.x
    y = x[:n_y] + a * x[n_y:n_y + n_rob][team.robot]
    margin = float(x[-1])
    # Shortest period keeping the fractions (§2.3): T_r = max_j a_j / y_j over segments of
    # positive length (a zero-length segment takes no time, its speed does not matter).
    with np.errstate(divide='ignore'):
        ratio = np.where((team.seg_len > 0) & (y > 0), a / np.where(y > 0, y, 1.0), 0.0)
    periods = np.maximum.reduceat(ratio, team.offset[:-1])
    alpha = np.clip(y * periods[team.robot], a, b)
    lam = np.zeros(m)
    lam[ki] = -res.ub_marginals[:mk]
    mu = -res.eq_marginals
    s = np.full(m, np.nan)
    s[ki] = p[ki] - np.bincount(rr, weights=cm * y[cj], minlength=mk)
    active = np.flatnonzero(lam > _ACTIVE_TOL)
    return SpeedProfile(status, margin, periods, team.split(1.0 / alpha), team.split(alpha),
                        team.split(y), lam, mu, s, active, uncovered, kept, res.message)


def _gradient(team, geom, prof, cc):
    """Assemble dS*/dp (SPEEDLP §5.3) from the duals and the chord derivatives."""
    y = np.concatenate(prof.y)
    n_y = y.size
    w = prof.lam[geom.poi] * cc[team.robot[geom.seg], geom.poi]          # lam_i c_ri
    g_m0 = np.column_stack([np.bincount(geom.seg, weights=w * geom.d_p0[:, k],
                                        minlength=n_y) for k in range(2)])
    g_m1 = np.column_stack([np.bincount(geom.seg, weights=w * geom.d_p1[:, k],
                                        minlength=n_y) for k in range(2)])
    u = _directions(team)
    mu = prof.mu[team.robot][:, None]
    # dl_j/dP0 = -u_j, dl_j/dP1 = u_j; the period row enters the Lagrangian as -mu l^T y.
    g0 = (g_m0 + mu * u) * y[:, None]
    g1 = (g_m1 - mu * u) * y[:, None]
    grad = g0 + g1[team.prev]
    return MarginGradient(team.split(grad), -prof.lam.copy())


def solve_max_margin(paths, pois, phi, c, rho, v_min, v_max, *, method='highs-ds',
                     with_gradient=False, kappa_max=1e6, flown=False, warm=None):
    """
    Maximise the stability margin over rectangular-basis speed profiles (LP-S).

    Solves SPEEDLP §3.2 in Charnes--Cooper form, ``y_r = alpha_r / T_r``,
    ``t_r = 1 / T_r``::

        max S  s.t.  sum_r C_r M_r y_r - S 1 >= p,   l_r^T y_r = 1,
                     a_r t_r <= y_r <= b_r t_r,       a = 1/v_max, b = 1/v_min

    with HiGHS through ``scipy.optimize.linprog`` (sparse assembly §5.1).  Each robot
    then flies the shortest period that keeps its fractions, ``T_r = max_j a_j / y_j``
    (§2.3).  The optimum is exact for the span of the basis: a stable profile exists iff
    ``margin > 0``.  The LP is always feasible and bounded when ``0 < v_min < v_max``.

    Parameters
    ----------
    paths : list of (n_r, 2) array_like
        Closed paths [m] (module docstring).
    pois : (m, 2) array_like
        POIs [m], ``m >= 1``.
    phi : (m,) array_like
        Production rates (or an estimate ``phi_hat``); ``phi <= 0`` POIs are dropped.
    c : float or array_like
        Consumption rates, ``c > phi`` (module docstring).
    rho : float or (N,) array_like
        Footprint radius [m].
    v_min, v_max : float or array_like
        Speed limits [m/s] (module docstring).
    method : str, keyword-only
        ``linprog`` method; ``'highs-ds'`` (dual simplex) returns a vertex with clean duals.
    with_gradient : bool, keyword-only
        Also fill ``gradient`` (as ``margin_gradient``), reusing the geometry.
    kappa_max : float, keyword-only
        Tangency cap of the chord derivatives (``coverage`` module).
    flown : bool, keyword-only
        Return the profile ``team_profiles`` flies (the rule of ``_solve_lps``: of the
        profiles of maximal margin, the one that consumes the most) instead of the
        vertex HiGHS's dual simplex stops at.
    warm : WarmStart, optional
        Start from the basis of this store's slot 0 and keep the new one there.

    Returns
    -------
    SpeedProfile
        See the class; ``margin`` is ``S*``.

    Raises
    ------
    ConfigError
        Bad input (a ``ValueError`` naming the field and the value).

    """
    team = _team(paths, pois, rho)
    p = _phi(phi, team.n_pois)
    cc = _consumption(c, team, p)
    lo, hi = _speed_limits(v_min, v_max, team)
    geom = _geometry(team, with_derivatives=with_gradient, kappa_max=kappa_max)
    prof = _solve_lps(team, geom, p, cc, 1.0 / hi, 1.0 / lo, method, warm=warm, flown=flown)
    if with_gradient and prof.ok:
        prof = _replace(prof, gradient=_gradient(team, geom, prof, cc))
    return prof


def _replace(obj, **kw):
    return dataclasses.replace(obj, **kw)


def margin_gradient(paths, profile, pois, phi, c, rho, *, kappa_max=1e6):
    """
    Differentiate the optimal margin with respect to the waypoints and ``phi``.

    Envelope theorem on LP-S (SPEEDLP §5.3): only ``M_r`` and ``l_r`` depend on the
    waypoints, so with the HiGHS vertex duals ``lam``, ``mu`` and primal ``y``::

        dS*/dw_k = sum_i lam_i c_ri (dM_ik/dP0 y_k + dM_i,k-1/dP1 y_k-1)
                   - mu_r (-u_k y_k + u_k-1 y_k-1)

    and ``dS*/dphi = -lam``.  This is exact where the primal and dual optima are unique.
    Where the arg-max POI set changes (``lam`` spread over several POIs, SPEC Remark 3)
    it is the gradient of the vertex HiGHS returned, i.e. one one-sided derivative;
    near tangencies it is capped by ``kappa_max``; if the active POI is uncovered it is
    zero.

    Parameters
    ----------
    paths : list of (n_r, 2) array_like
        The paths ``profile`` was solved on [m].
    profile : SpeedProfile
        An ``OK`` LP-S result (``source == 'lp-s'``).
    pois, phi, c, rho
        As for ``solve_max_margin`` (``phi`` only fixes the kept set and is checked).
    kappa_max : float, keyword-only
        Tangency cap.

    Returns
    -------
    MarginGradient
        ``(waypoints, phi)``: list of ``(n_r, 2)`` arrays ``dS*/dp`` and ``(m,)``
        ``dS*/dphi``.

    """
    if not isinstance(profile, SpeedProfile) or profile.source != 'lp-s':
        raise ConfigError('profile', type(profile).__name__, 'expected an LP-S SpeedProfile')
    if not profile.ok:
        raise ConfigError('profile.status', profile.status.name,
                          'the gradient needs an optimal LP-S solution')
    team = _team(paths, pois, rho)
    p = _phi(phi, team.n_pois)
    cc = _consumption(c, team)
    if [len(y) for y in profile.y] != list(team.n_seg) or profile.lam.shape != p.shape:
        raise ConfigError('profile', 'shape mismatch', 'the profile was solved on other paths')
    if not np.array_equal(profile.kept_pois, p > 0):
        raise ConfigError('phi', 'kept set differs', 'profile was solved with another phi')
    geom = _geometry(team, with_derivatives=True, kappa_max=kappa_max)
    return _gradient(team, geom, profile, cc)


# ---------------------------------------------------------------------------------------
# Team: every robot with its own estimate


def team_profiles(paths, pois, phi_hat_per_robot, c, rho, v_min, v_max, *, method='highs-ds',
                  with_gradient=False, kappa_max=1e6, warm=None, flown=False):
    """
    Choose the profile each robot flies when the robots' estimates differ.

    Decision (SPEEDLP §7.6, open in the paper and the SPEC): robot ``r`` solves the joint
    LP-S with **its own** estimate ``phi_hat_r`` (it knows every path and every ``c``)
    and flies **its own component** of that solution; its estimated margin ``S_hat_r``
    (SPEC (5.2)) and its waypoint gradient come from the same LP.  No run-time
    communication is needed beyond the design data, and once the estimates reach
    consensus every robot solves the same LP, so the flown team profile is the joint
    LP-S optimum.  Before consensus the combination is not optimal for any single
    estimate; evaluate what it achieves with ``margin_of_profile(paths, speeds, ...)``.
    Robots with identical estimates share one solve.

    Which optimal profile (LP-S is dual degenerate on most steps: many profiles reach
    ``S*``): by default the vertex HiGHS's dual simplex stops at, which depends on where
    it starts (so a warm start can change it); with ``flown`` the rule of ``_solve_lps``
    (shortest periods among the profiles of maximal margin), a function of the data
    alone, so a warm-started solve and a cold one fly the same profile.

    Parameters
    ----------
    paths : list of (n_r, 2) array_like
        Closed paths of all ``N`` robots [m].
    pois : (m, 2) array_like
        POIs [m].
    phi_hat_per_robot : (N, m) array_like
        Row ``r``: robot ``r``'s estimate of ``phi`` at the POIs.
    c, rho, v_min, v_max
        As for ``solve_max_margin``.
    method : str, keyword-only
        ``linprog`` method.
    with_gradient : bool, keyword-only
        Also return ``dS_hat_r/dp`` of each robot's own waypoints.
    kappa_max : float, keyword-only
        Tangency cap.
    warm : WarmStart, optional
        Start every robot's solve from the basis its last solve in this store ended with
        (slot ``r``, robot ``r``'s row); None solves cold.
    flown : bool, keyword-only
        Choose the profile by the rule above (a second, warm-started stage).  False
        returns the first stage's vertex: the simulator's and the nodes' choice today
        (docs/speed_lp.md), and all the margin guard needs (margins and active POIs).

    Returns
    -------
    TeamProfiles
        See the class.

    """
    team = _team(paths, pois, rho)
    n, m = team.n_robots, team.n_pois
    ph = np.asarray(phi_hat_per_robot, dtype=float)
    if ph.shape != (n, m):
        raise ConfigError('phi_hat_per_robot', f'shape {ph.shape}', f'expected ({n}, {m})')
    _check_finite(ph, 'phi_hat_per_robot')
    # c must exceed every robot's estimate (SPEC §6); check all rows before solving.
    cc = _consumption(c, team, ph.max(axis=0))
    lo, hi = _speed_limits(v_min, v_max, team)
    geom = _geometry(team, with_derivatives=with_gradient, kappa_max=kappa_max)

    def solve(r):
        prof = _solve_lps(team, geom, ph[r], cc, 1.0 / hi, 1.0 / lo, method, warm=warm,
                          slot=r, flown=flown)
        if with_gradient and prof.ok:
            prof = _replace(prof, gradient=_gradient(team, geom, prof, cc))
        return prof

    # Robots with equal estimates share a solve (a scan of the rows, not
    # np.unique(axis=0): that was 7 % of a ch. 7 run for N = 2); the others are solved
    # in threads where set_lp_threads allows.
    firsts = {}
    for r, row in enumerate(ph):
        firsts.setdefault(row.tobytes(), r)
    with _InOrder(solve, firsts.values()) as solves:
        solved = dict(zip(firsts.values(), solves))
    first = {}
    profiles = []
    for r, row in enumerate(ph):
        key = row.tobytes()
        if key not in first:
            first[key] = (solved[r], r)
        elif warm is not None:
            # Robot r's slot holds the basis of the solve it flies, as a robot solving
            # alone (a persistent node) would keep it.
            warm._copy(first[key][1], r)
        profiles.append(first[key][0])
    speeds = [profiles[r].speeds[r].copy() for r in range(n)]
    alphas = [profiles[r].alphas[r].copy() for r in range(n)]
    periods = np.array([profiles[r].periods[r] for r in range(n)])
    margins = np.array([pr.margin for pr in profiles])
    grads = None
    if with_gradient:
        grads = [pr.gradient.waypoints[r].copy() if pr.gradient is not None
                 else np.full((team.n_seg[r], 2), np.nan) for r, pr in enumerate(profiles)]
    return TeamProfiles(speeds, alphas, periods, margins, profiles, grads,
                        [pr.status for pr in profiles])


# ---------------------------------------------------------------------------------------
# LP-Z: single-robot min-peak profile


def _interval_overlap(x, y, seg_start, seg_len, length):
    """Return overlaps of cyclic intervals with the segments (``0 <= x < L``, ``y - x <= L``)."""
    s0 = seg_start[None, :]
    s1 = (seg_start + seg_len)[None, :]
    x = x[:, None]
    y = y[:, None]
    first = np.clip(np.minimum(y, s1) - np.maximum(x, s0), 0.0, None)
    second = np.clip(np.minimum(y, s1 + length) - np.maximum(x, s0 + length), 0.0, None)
    return first + second


def _peak_rows(arcs, p, cvec, rows_for):
    """
    Build the rows ``X_(i,k,b)`` of SPEEDLP §3.3 (linear in the slowness ``alpha``).

    Row ``(i, k, b)`` is ``phi_i dt(s_out_(k-b) -> s_in_k) - c_i sum_l tau_il`` over the
    ``b - 1`` arcs strictly between; ``b = N_i`` is the window from the end of arc ``k``
    one period earlier.  Only the POIs in ``rows_for`` get rows.
    """
    length = arcs.length
    n = arcs.seg_len.size
    arc_w = _interval_overlap(arcs.s_in, arcs.s_out, arcs.seg_start, arcs.seg_len, length)
    counts = np.bincount(arcs.poi, minlength=p.size)
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    wx, wy, row_poi, sel_r, sel_a = [], [], [], [], []
    row = 0
    for i in np.flatnonzero(rows_for & (counts > 0)):
        n_i = counts[i]
        idx = first[i] + np.arange(n_i)
        for k in range(n_i):
            s_in = arcs.s_in[idx[k]]
            for b in range(1, n_i + 1):
                x = np.mod(arcs.s_out[idx[(k - b) % n_i]], length)
                wx.append(x)
                wy.append(x + np.mod(s_in - x, length))
                row_poi.append(i)
                for step in range(1, b):
                    sel_r.append(row)
                    sel_a.append(idx[(k - b + step) % n_i])
                row += 1
    if row == 0:
        return np.zeros((0, n)), np.zeros(0, dtype=int)
    row_poi = np.asarray(row_poi)
    win = _interval_overlap(np.asarray(wx), np.asarray(wy), arcs.seg_start, arcs.seg_len,
                            length)
    between = np.zeros((row, n))
    if sel_r:
        np.add.at(between, np.asarray(sel_r), arc_w[np.asarray(sel_a)])
    X = p[row_poi, None] * win - cvec[row_poi, None] * between
    return X, row_poi


def _single(path, name='path'):
    if isinstance(path, (list, tuple)) and len(path) == 1:
        path = path[0]
    w = np.asarray(path, dtype=float)
    if w.ndim != 2:
        raise ConfigError(name, f'shape {w.shape}', 'expected one (n, 2) closed path')
    return [w]


def steady_state_peaks(path, speeds, pois, phi, c, rho):
    """
    Predict the steady-state maximum of the field at each POI for one robot (§3.3).

    Uses the covered arcs and ``Z_i^max = max_(k, b) X_(i,k,b) alpha`` of SPEEDLP §3.3,
    exact for the periodic steady state reached under a stable profile (``s_i < 0``).

    Parameters
    ----------
    path : (n, 2) array_like
        One closed path [m].
    speeds : float or (n,) array_like
        Speed on each segment [m/s].
    pois, phi, c, rho
        As for ``solve_max_margin`` (``c`` scalar or ``(m,)``).

    Returns
    -------
    (m,) ndarray
        Peak of ``Z_i`` [field units]: ``0`` for dropped POIs (``phi <= 0``) and for POIs
        covered along the whole loop, ``inf`` where ``s_i >= 0`` (no steady state).

    """
    paths = _single(path)
    team = _team(paths, pois, rho)
    p = _phi(phi, team.n_pois)
    cc = _consumption(c, team)
    alpha = 1.0 / _speeds(speeds, team)
    rep = _margin_from(team, _geometry(team), alpha, p, cc)
    arcs = covered_arcs(team.paths[0], team.pois, float(team.rho[0]))
    kept = p > 0
    X, row_poi = _peak_rows(arcs, p, cc[0], kept & ~arcs.full)
    peaks = np.zeros(team.n_pois)
    if row_poi.size:
        np.maximum.at(peaks, row_poi, X @ alpha)
    peaks[kept & (rep.s >= 0)] = np.inf
    return peaks


def solve_min_peak(path, pois, phi, c, rho, v_min, v_max, *, margin, method='highs-ds'):
    """
    Minimise the steady-state peak of the field for one robot, keeping a margin (LP-Z).

    Solves SPEEDLP §3.3::

        min_(alpha, B) B   s.t.  X alpha <= B 1,
                                 c_i M_i alpha - (phi_i + sigma) l^T alpha >= 0  (all i),
                                 1/v_max <= alpha <= 1/v_min,   B >= 0

    with ``sigma = margin > 0`` (with ``sigma = 0`` the optimum sits on the stability
    boundary and an initial excess never decays, §3.3).  POIs covered along the whole
    loop keep their margin row but get no ``X`` rows (their field is zero); POIs with
    ``phi <= 0`` are dropped.  LP-Z is not scale-free, so the period is ``l^T alpha``.
    Single robot only (several robots have no periodic steady state, §3.3).

    Parameters
    ----------
    path : (n, 2) array_like
        One closed path [m].
    pois, phi, c, rho, v_min, v_max
        As for ``solve_max_margin`` (``c`` scalar or ``(m,)``).
    margin : float, keyword-only
        Required margin ``sigma > 0`` [field units / s], e.g. ``0.5 * S*``.  If it
        exceeds ``S*`` the LP is infeasible (status ``INFEASIBLE``).
    method : str, keyword-only
        ``linprog`` method.

    Returns
    -------
    SpeedProfile
        ``source = 'lp-z'``; ``peaks`` (predicted per POI), ``peak = B*``; ``margin`` is
        the margin of the returned profile; ``lam`` the margin-row multipliers.

    """
    paths = _single(path)
    team = _team(paths, pois, rho)
    p = _phi(phi, team.n_pois)
    cc = _consumption(c, team, p)
    lo, hi = _speed_limits(v_min, v_max, team)
    sigma = float(margin) if np.ndim(margin) == 0 else float('nan')
    if not (np.isfinite(sigma) and sigma > 0):
        raise ConfigError('margin', margin, 'LP-Z needs a required margin sigma > 0')
    a, b = 1.0 / hi, 1.0 / lo
    m, n = team.n_pois, int(team.offset[-1])
    geom = _geometry(team)
    M = geom.dense()
    kept = p > 0
    uncovered = _uncovered(geom, kept)
    if not kept.any():
        prof = _solve_lps(team, geom, p, cc, a, b, method)
        return _replace(prof, source='lp-z', peaks=np.zeros(m), peak=0.0)
    if uncovered.size:
        return _nan_profile(team, LPStatus.INFEASIBLE,
                            f'POIs {uncovered.tolist()} are never covered: no profile has a '
                            'positive margin', kept, uncovered, source='lp-z')
    arcs = covered_arcs(team.paths[0], team.pois, float(team.rho[0]))
    X, row_poi = _peak_rows(arcs, p, cc[0], kept & ~arcs.full)
    ki = np.flatnonzero(kept)
    marg = cc[0, ki, None] * M[ki] - (p[ki, None] + sigma) * team.seg_len[None, :]
    nx = X.shape[0]
    A = _Matrix.from_scipy(np.block([[X, -np.ones((nx, 1))],
                                     [-marg, np.zeros((ki.size, 1))]]))
    b_ub = np.zeros(nx + ki.size)
    bounds = np.column_stack([np.append(a, 0.0), np.append(b, np.inf)])
    cost = np.zeros(n + 1)
    cost[-1] = 1.0
    res, _ = _linprog(cost, A, A.shape[0], b_ub, np.zeros(0), bounds, method)
    status = LPStatus(res.status)
    if status != LPStatus.OK:
        return _nan_profile(team, status, res.message, kept, uncovered, source='lp-z')
    alpha = np.clip(res.x[:n], a, b)
    rep = _margin_from(team, geom, alpha, p, cc)
    peaks = np.zeros(m)
    if nx:
        np.maximum.at(peaks, row_poi, X @ alpha)
    lam = np.zeros(m)
    lam[ki] = -res.ub_marginals[nx:]
    s = np.where(kept, rep.s, np.nan)
    return SpeedProfile(status, rep.margin, rep.periods, team.split(1.0 / alpha),
                        team.split(alpha), team.split(alpha / rep.periods[0]), lam,
                        np.zeros(1), s, np.flatnonzero(lam > _ACTIVE_TOL), uncovered, kept,
                        res.message, source='lp-z', peaks=peaks, peak=float(res.x[-1]))


# ---------------------------------------------------------------------------------------
# Flyable profile (SPEEDLP §8)


def _osqp_csc(mat):
    # OSQP's C interface wants a scipy csc_matrix with int32 indices.
    out = sparse.csc_matrix(mat)
    out.indices = out.indices.astype(np.int32)
    out.indptr = out.indptr.astype(np.int32)
    return out


def smooth_profile(paths, profile, pois, phi, c, rho, v_min, v_max, *, eps=0.05,
                   weight=1e-2, delta=None, margin_tol=1e-3, max_iter=20000):
    """
    Smooth an LP-S vertex into a flyable profile that keeps most of the margin (§8).

    Solves with OSQP, periods ``T_r`` fixed from LP-S::

        min_alpha  sum_r sum_j (alpha_r,j+1 - alpha_r,j)^2 / d_rj
                   + weight_abs ||alpha - alpha*||^2
        s.t.       sum_r C_r M_r alpha_r / T_r >= p + S_target 1,
                   l_r^T alpha_r = T_r,   a_r <= alpha_r <= b_r,
                   |alpha_r,j+1 - alpha_r,j| <= delta_r        (if ``delta`` given)

    (cyclic in ``j``).  Decisions: ``d_rj = (l_rj + l_r,j+1) / 2`` is the distance between
    the two segment midpoints (SPEEDLP writes ``l_rj``, which is 0 on zero-length
    segments), floored at ``1e-9 L_r``; ``weight_abs = weight * median(1 / d)``; the kept
    margin is ``S_target = S* - eps |S*|`` (so "keep (1 - eps) of S*" also makes sense
    for ``S* < 0``).  The QP answer is **accepted only when OSQP reports 'solved'** and
    the margin it achieves (``margin_of_profile``, after clipping ``alpha`` into its
    bounds) is at least ``S_target - margin_tol max(|S*|, 1e-9)``; otherwise the LP
    vertex is flown.  ``used_qp`` says which; ``margin`` is always the margin of the
    profile actually returned, never the LP's.

    Parameters
    ----------
    paths, pois, phi, c, rho, v_min, v_max
        As for ``solve_max_margin`` (the same values ``profile`` was solved with).
    profile : SpeedProfile
        An ``OK`` LP-S result.
    eps : float, keyword-only
        Fraction of ``|S*|`` that may be given up, ``0 <= eps < 1``.
    weight : float, keyword-only
        Relative weight of staying near the LP vertex ``alpha*``, ``> 0``.
    delta : float or (N,) array_like, optional, keyword-only
        Largest slowness change between consecutive segments [s/m] (from an
        acceleration limit), or None.
    margin_tol : float, keyword-only
        Relative slack on the margin check of the OSQP answer.
    max_iter : int, keyword-only
        OSQP iteration limit.

    Returns
    -------
    SmoothProfile
        See the class.

    """
    if not isinstance(profile, SpeedProfile) or profile.source != 'lp-s' or not profile.ok:
        raise ConfigError('profile', getattr(profile, 'status', profile),
                          'expected an OK LP-S SpeedProfile')
    if not (np.isfinite(eps) and 0 <= eps < 1):
        raise ConfigError('eps', eps, 'must be in [0, 1)')
    if not (np.isfinite(weight) and weight > 0):
        raise ConfigError('weight', weight, 'must be > 0')
    team = _team(paths, pois, rho)
    p = _phi(phi, team.n_pois)
    cc = _consumption(c, team, p)
    lo, hi = _speed_limits(v_min, v_max, team)
    a, b = 1.0 / hi, 1.0 / lo
    if [len(x) for x in profile.alphas] != list(team.n_seg):
        raise ConfigError('profile', 'shape mismatch', 'the profile was solved on other paths')
    alpha_lp = np.concatenate(profile.alphas)
    n_y, n_rob = int(team.offset[-1]), team.n_robots
    geom = _geometry(team)
    s_star = profile.margin
    target = s_star - eps * abs(s_star) if np.isfinite(s_star) else -np.inf
    lp_rep = _margin_from(team, geom, alpha_lp, p, cc)

    def fallback(status, msg):
        return SmoothProfile(team.split(1.0 / alpha_lp), team.split(alpha_lp),
                             lp_rep.periods, lp_rep.margin, float(target), False, status,
                             profile, msg)

    nxt = np.arange(n_y) + 1
    nxt[team.offset[1:] - 1] = team.offset[:-1]
    lengths = team.robot_sum(team.seg_len)
    dist = np.maximum(0.5 * (team.seg_len + team.seg_len[nxt]), 1e-9 * lengths[team.robot])
    jr = np.arange(n_y)
    D = sparse.csc_array((np.concatenate([np.ones(n_y), -np.ones(n_y)]),
                          (np.concatenate([jr, jr]), np.concatenate([nxt, jr]))),
                         shape=(n_y, n_y))
    w = 1.0 / dist
    w_abs = weight * float(np.median(w))
    P = 2.0 * (D.T @ sparse.diags_array(w) @ D + w_abs * sparse.eye_array(n_y))
    q = -2.0 * w_abs * alpha_lp
    periods = profile.periods
    blocks, lows, ups = [], [], []
    kept = p > 0
    if np.isfinite(target) and kept.any():
        ki = np.flatnonzero(kept)
        use = kept[geom.poi]
        row_of = np.cumsum(kept) - 1
        cj = geom.seg[use]
        vals = cc[team.robot[cj], geom.poi[use]] * geom.length[use] / periods[team.robot[cj]]
        blocks.append(sparse.csc_array((vals, (row_of[geom.poi[use]], cj)),
                                       shape=(ki.size, n_y)))
        lows.append(p[ki] + target)
        ups.append(np.full(ki.size, np.inf))
    blocks.append(sparse.csc_array((team.seg_len, (team.robot, jr)), shape=(n_rob, n_y)))
    lows.append(periods)
    ups.append(periods)
    blocks.append(sparse.eye_array(n_y, format='csc'))
    lows.append(a)
    ups.append(b)
    if delta is not None:
        dl = np.asarray(delta, dtype=float)
        dl = np.broadcast_to(dl, (n_rob,)) if dl.ndim <= 1 else dl
        if dl.shape != (n_rob,) or not np.all(np.isfinite(dl)) or np.any(dl <= 0):
            raise ConfigError('delta', delta, f'expected a scalar or ({n_rob},) of values > 0')
        blocks.append(D)
        lows.append(-dl[team.robot])
        ups.append(dl[team.robot])
    A = sparse.vstack(blocks, format='csc')
    solver = osqp.OSQP()
    solver.setup(_osqp_csc(sparse.triu(P)), q, _osqp_csc(A), np.concatenate(lows),
                 np.concatenate(ups), verbose=False, polishing=True, eps_abs=1e-7,
                 eps_rel=1e-7, max_iter=int(max_iter))
    res = solver.solve(raise_error=False)
    status = str(res.info.status)
    if status != 'solved' or res.x is None or not np.all(np.isfinite(res.x)):
        return fallback(status, f'OSQP status {status!r}: flying the LP vertex')
    alpha = np.clip(res.x, a, b)
    rep = _margin_from(team, geom, alpha, p, cc)
    floor = target - margin_tol * max(abs(s_star), 1e-9) if np.isfinite(target) else -np.inf
    if rep.margin < floor:
        return fallback(status, f'OSQP margin {rep.margin:.6g} below {floor:.6g}: '
                        'flying the LP vertex')
    return SmoothProfile(team.split(1.0 / alpha), team.split(alpha), rep.periods, rep.margin,
                         float(target), True, status, profile, 'OSQP solution accepted')
