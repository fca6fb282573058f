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
The stopping-policy study of thesis §6.6: batched multi-robot traversal under the arbiter.

Every instance (a trajectory set, a case of random POIs with its stabilising speed profile,
and a stopping policy) is simulated for ``steps`` steps of ``dt`` seconds. The instances of
all sets (sharing ``dt`` and ``n_pois``) are advanced together as one numpy array
``(B, W)`` of unrolled arc lengths (``W`` the largest robot count; smaller teams are
padded with slots that never reach an arbiter and are left out of every measurement), so
the per-step Python cost is paid once for the whole study rather than once per set. The
Python :class:`Arbiter` of an instance runs only in the steps in which one of its robots
reaches an entering edge or passes an exit edge while someone waits (found vectorised from
the arbiter's ``next_entry_x`` / ``next_release_x``). :func:`run_study` splits the *cases*
(not the sets) across worker processes, so the workers are equally loaded.

Measurements are independent of the arbiter's bookkeeping: separation and collisions come
from the robots' positions on the plane, stops and stalls from their motion, standing time
from the profile clock, and the empirical margin (SPEC §7, All-Time's ``V(q)`` with the
true ``phi``) from coverage accumulated per POI:
``min_q [-phi(q) + sum_k c_k coverage_k(q) / elapsed]``.

Kinematics. Each robot follows its piecewise-constant speed profile exactly (segment
boundaries inside a step are honoured): an internal profile clock ``tau_r`` advances by
``dt`` while the robot moves and stops while it waits. Coverage over a step is that of the
position at its start (left Riemann sum, as in the arbiter). ``v_max dt`` must not exceed
the smallest safety radius (no tunnelling through another robot between samples).

Cost. 40-55 % of the full study's time is the arbiter's per-event Python
(``Arbiter.step_lists``, ~20-40 us per call, ~630,000 calls; ``_decide`` of All-Time and
Time-Window with their coverage look-ahead is the largest part); the rest is the batched
per-step numpy and the measurements.

Ranking vs the thesis. The thesis ranks All-Time first and Min-Time second (figs. 6-6,
6-7); on our sets Min-Time has the most first places and wins the head-to-head.
``bench/thesis_policy.py`` reruns the study one factor at a time -- Min-Time's
``continue_cost`` (Algorithm 9), All-Time's readings (``all_time_form``,
``all_time_combine``, ``count_standing``; Algorithm 10, (6.7)), the tie rule of the
first-place count and random trajectory sets (:func:`random_trajectory_set`) -- and its
tables, with what they show, are in docs/thesis.md ("Why ch. 6's ranking differs"). In
short: exact ties (the policies took the same decisions, or none that changed the worst
POI) decide the first-place counts, which the study shares among the tied policies
(:func:`rank_policies`); no reading of the policies turns the head-to-head, and on
random sets it goes either way. The production rates (uniform in ``phi_range``) and POI
placement of the thesis are not given; we did not tune them.
"""

from dataclasses import dataclass, field

import numpy as np

from .arbiter import Arbiter, POLICIES
from .zones import (as_closed_path, compute_collision_zones, draw_free_starts, path_point,
                    PathTiming)

__all__ = [
    'TrajectorySet', 'StudyCase', 'InstanceResult', 'parse_collision_sets',
    'load_collision_sets', 'shape_waypoints', 'random_trajectory_set', 'make_cases',
    'simulate_set',
    'simulate_sets',
    'check_step', 'empirical_margin', 'run_study', 'rank_policies',
]


@dataclass(frozen=True)
class TrajectorySet:
    """
    One trajectory set of the study (thesis fig. 6-5) and its physical parameters.

    Attributes
    ----------
    name : str
        Set name.
    paths : tuple of (n_r, 2) ndarray
        Closed paths [m].
    robot_radius : float
        Robot body radius [m].
    safety_factor : float
        ``rho_safe = safety_factor * robot_radius`` (1.25 in the thesis).
    v_min, v_max : float
        Speed limits [m/s].
    dt : float
        Simulation step [s].
    footprint_radius : float
        Sensor footprint ``rho`` [m].
    consumption : float
        Consumption rate ``c`` of every robot [units/s].
    phi_range : tuple of float
        Production rates are drawn uniformly from this range [units/s].
    n_pois : int
        POIs per case.

    """

    name: str
    paths: tuple
    robot_radius: float
    safety_factor: float
    v_min: float
    v_max: float
    dt: float
    footprint_radius: float
    consumption: float
    phi_range: tuple
    n_pois: int

    @property
    def safety_radius(self):
        """Safety-disk radius ``rho_safe`` [m]."""
        return self.safety_factor * self.robot_radius


@dataclass(frozen=True)
class StudyCase:
    """
    One test case: POIs, production rates, speed profile and start positions.

    Attributes
    ----------
    pois : (m, 2) ndarray
        POIs [m].
    phi : (m,) ndarray
        Production rates [units/s].
    speeds : tuple of (n_r,) ndarray
        Speed per segment [m/s].
    periods : (N,) ndarray
        Periods ``T_r`` [s].
    lp_margin : float
        Margin ``S`` of the speed profile without stops (SPEC (5.1)).
    starts : (N,) ndarray
        Start arc lengths [m], outside every zone and collision-free.
    speed_source : str
        ``'speed_lp'`` or ``'constant'`` (fallback).

    """

    pois: np.ndarray
    phi: np.ndarray
    speeds: tuple
    periods: np.ndarray
    lp_margin: float
    starts: np.ndarray
    speed_source: str


@dataclass
class InstanceResult:
    """Measurements of one simulated instance (see the module docstring)."""

    case: int
    policy: str
    collisions: int
    deadlocks: int
    graph_cycles: int
    min_separation: float
    separation_limit: float
    empirical_margin: float
    lp_margin: float
    stops: int
    max_stop_s: float
    decisions: int
    stopped_s: float = 0.0
    trace: np.ndarray = field(default=None, repr=False)


# -- configuration ----------------------------------------------------------------------
def shape_waypoints(spec, n, *, key='shape'):
    """
    Return the closed waypoint list of a named shape.

    Parameters
    ----------
    spec : dict
        ``{'shape': 'circle', 'center': [x, y], 'radius': r}``,
        ``{'shape': 'ellipse', 'center': ..., 'axes': [a, b], 'angle_deg': g}``,
        ``{'shape': 'figure8', 'center': ..., 'size': [a, b], 'angle_deg': g}`` (lemniscate
        of Gerono ``(a sin t, b sin t cos t)``), or ``{'waypoints': [[x, y], ...]}``
        (explicitly closed: the last equals the first). Optional ``'clockwise': bool`` and
        ``'phase'`` (fraction of the curve parameter at waypoint 0).
    n : int
        Number of waypoints of a named shape.

    Returns
    -------
    (n, 2) ndarray
        Waypoints [m], without the closing repeat.

    """
    if 'waypoints' in spec:
        return as_closed_path(spec['waypoints'], explicit_closure=True, name=key)
    kind = spec.get('shape')
    c = np.asarray(spec.get('center', [0.5, 0.5]), dtype=float)
    t = 2 * np.pi * (np.arange(n) / n + float(spec.get('phase', 0.0)))
    if spec.get('clockwise', False):
        t = -t
    if kind == 'circle':
        r = float(spec['radius'])
        xy = np.stack([r * np.cos(t), r * np.sin(t)], 1)
    elif kind in ('ellipse', 'figure8'):
        a, b = (float(v) for v in spec['axes' if kind == 'ellipse' else 'size'])
        if kind == 'ellipse':
            xy = np.stack([a * np.cos(t), b * np.sin(t)], 1)
        else:
            xy = np.stack([a * np.sin(t), b * np.sin(t) * np.cos(t)], 1)
    else:
        raise ValueError(f'{key}: unknown shape {kind!r} (circle, ellipse, figure8 or '
                         'waypoints)')
    g = np.deg2rad(float(spec.get('angle_deg', 0.0)))
    rot = np.array([[np.cos(g), -np.sin(g)], [np.sin(g), np.cos(g)]])
    return as_closed_path(c + xy @ rot.T, name=key)


def parse_collision_sets(data):
    """
    Build the trajectory sets from a mapping (the parsed ``collision_sets.yaml``).

    Parameters
    ----------
    data : dict
        ``{'defaults': {...}, 'sets': [{'name': ..., 'robots': [shape, ...], ...}]}``;
        a set's keys override the defaults.

    Returns
    -------
    list of TrajectorySet

    """
    if not isinstance(data, dict) or 'sets' not in data:
        raise ValueError("collision sets: need a mapping with a 'sets' list")
    dflt = dict(data.get('defaults', {}))
    out = []
    for i, s in enumerate(data['sets']):
        p = dict(dflt)
        p.update({k: v for k, v in s.items() if k != 'robots'})
        name = str(p.get('name', f'set{i + 1}'))
        nwp = int(p.get('waypoints', 60))
        robots = s.get('robots') or []
        if len(robots) < 2:
            raise ValueError(f'sets[{i}].robots: need at least 2 robots, got {len(robots)}')
        paths = tuple(shape_waypoints(rs, nwp, key=f'sets[{i}].robots[{j}]')
                      for j, rs in enumerate(robots))
        try:
            ts = TrajectorySet(
                name=name, paths=paths, robot_radius=float(p['robot_radius']),
                safety_factor=float(p.get('safety_factor', 1.25)),
                v_min=float(p['v_min']), v_max=float(p['v_max']), dt=float(p['dt']),
                footprint_radius=float(p['footprint_radius']),
                consumption=float(p['consumption']),
                phi_range=tuple(float(v) for v in p['phi_range']),
                n_pois=int(p.get('n_pois', 10)))
        except KeyError as exc:
            raise ValueError(f'sets[{i}]: missing key {exc.args[0]!r}') from exc
        check_step(ts)
        out.append(ts)
    return out


def load_collision_sets(path):
    """Read :func:`parse_collision_sets` input from a YAML file."""
    import yaml   # Only the file reader needs it; the core parses plain mappings.

    with open(path, encoding='utf-8') as f:
        return parse_collision_sets(yaml.safe_load(f))


def random_trajectory_set(template, n_robots, rng, *, name=None, max_tries=1000):
    """
    Draw a random trajectory set in the manner fig. 6-5 describes (thesis §6.6.1).

    The thesis's six sets are closed paths of 2-4 robots (circles, ellipses and figure-
    eights crossing each other in one square), with no coordinates in the text. Each robot
    here gets a closed shape of :func:`shape_waypoints`: a circle, an ellipse or a
    figure-eight (probabilities 0.4, 0.4, 0.2), its centre uniform in ``[0.3, 0.7]^2``,
    its size uniform in ``[0.1, 0.3]`` per axis, its angle uniform, its direction and
    phase random, redrawn until it stays in ``[0.02, 0.98]^2``. A set is redrawn until
    every robot's path meets another's safety disk (every robot has a collision zone),
    :func:`compute_collision_zones` accepts it (Remark 5), no robot spends more than half
    its path in zones, and collision-free starts exist (:func:`draw_free_starts`, tried
    with a generator of its own so ``rng`` draws only the shapes).

    Parameters
    ----------
    template : TrajectorySet
        Physical parameters (radii, speeds, ``dt``, footprint, consumption, POIs) to keep.
    n_robots : int
        Robots, >= 2.
    rng : numpy.random.Generator
        Random source.
    name : str, optional
        Set name (default ``'random<n_robots>'``).
    max_tries : int
        Set draws allowed.

    Returns
    -------
    TrajectorySet

    """
    n_robots = int(n_robots)
    if n_robots < 2:
        raise ValueError(f'n_robots: need at least 2, got {n_robots}')
    nwp = max(len(p) for p in template.paths)
    for _ in range(int(max_tries)):
        paths = []
        while len(paths) < n_robots:
            kind = rng.choice(['circle', 'ellipse', 'figure8'], p=[0.4, 0.4, 0.2])
            a, b = rng.uniform(0.1, 0.3, 2)
            spec = {'shape': kind, 'center': rng.uniform(0.3, 0.7, 2).tolist(),
                    'angle_deg': float(rng.uniform(0, 180)),
                    'clockwise': bool(rng.integers(2)), 'phase': float(rng.uniform())}
            if kind == 'circle':
                spec['radius'] = float(a)
            else:
                spec['axes' if kind == 'ellipse' else 'size'] = [float(a), float(b)]
            p = shape_waypoints(spec, nwp)
            if p.min() >= 0.02 and p.max() <= 0.98:
                paths.append(p)
        try:
            zones = compute_collision_zones(paths, template.safety_radius)
        except ValueError:
            continue
        inside = [float(np.sum(zones.ends[r] - zones.starts[r])) / zones.lengths[r]
                  for r in range(n_robots)]
        if (zones.n_zones and all(len(zones.starts[r]) for r in range(n_robots))
                and max(inside) <= 0.5
                and draw_free_starts(zones, np.random.default_rng(0), max_tries=2000)
                is not None):
            return TrajectorySet(
                name=name or f'random{n_robots}', paths=tuple(paths),
                robot_radius=template.robot_radius, safety_factor=template.safety_factor,
                v_min=template.v_min, v_max=template.v_max, dt=template.dt,
                footprint_radius=template.footprint_radius,
                consumption=template.consumption, phi_range=template.phi_range,
                n_pois=template.n_pois)
    raise ValueError(f'random_trajectory_set: no crossing set of {n_robots} robots in '
                     f'{max_tries} draws')


def check_step(tset):
    """
    Refuse a step that could tunnel: ``v_max * dt`` larger than the safety radius.

    Parameters
    ----------
    tset : TrajectorySet
        The set.

    Raises
    ------
    ValueError
        Naming the set and the offending values.

    """
    for k in ('robot_radius', 'safety_factor', 'v_min', 'v_max', 'dt', 'footprint_radius',
              'consumption'):
        v = getattr(tset, k)
        if not np.isfinite(v) or v <= 0:
            raise ValueError(f'{tset.name}.{k}: must be finite and > 0, got {v}')
    if tset.v_min >= tset.v_max:
        raise ValueError(f'{tset.name}: v_min {tset.v_min} must be < v_max {tset.v_max}')
    if tset.v_max * tset.dt > tset.safety_radius:
        raise ValueError(
            f'{tset.name}: a step v_max*dt = {tset.v_max * tset.dt:.4g} m is longer than '
            f'the safety radius {tset.safety_radius:.4g} m (robots could tunnel through '
            'each other between samples); lower dt or v_max')


# -- cases --------------------------------------------------------------------------------
def _solve_speeds(tset, pois, phi):
    """Return (speeds, periods, margin, source) from speed_lp, or a constant fallback."""
    try:
        from ..speed_lp import solve_max_margin
    except ImportError:      # The LP module is optional for this study.
        solve_max_margin = None
    if solve_max_margin is not None:
        prof = solve_max_margin(list(tset.paths), pois, phi, tset.consumption,
                                tset.footprint_radius, tset.v_min, tset.v_max)
        if getattr(prof, 'ok', True):
            return ([np.asarray(v, dtype=float) for v in prof.speeds],
                    np.asarray(prof.periods, dtype=float), float(prof.margin), 'speed_lp')
    speeds = [np.full(len(p), tset.v_max) for p in tset.paths]
    tm = PathTiming(tset.paths, speeds, pois=pois, footprint_radius=tset.footprint_radius)
    tau = np.array([tm.coverage(r, tm.lengths[r]) for r in range(len(speeds))])
    margin = float(np.min(np.sum(tset.consumption * tau / tm.periods[:, None], 0) - phi))
    return speeds, tm.periods, margin, 'constant'


def make_cases(tset, zones, n_cases, rng, *, max_tries=200):
    """
    Draw the study's random cases for one trajectory set.

    Each case has ``tset.n_pois`` POIs, each placed uniformly in the footprint-radius disk
    (0.9 rho) around a uniformly drawn point of a uniformly drawn path (uniform points in
    the square would mostly be uncovered, hence unstable, and the thesis's cases all had a
    stabilising profile), production rates uniform in ``phi_range``, the max-margin speed
    profile of ``speed_lp`` (cases whose margin is not positive are redrawn), and start
    positions uniform on the paths, outside every zone and collision-free.

    Parameters
    ----------
    tset : TrajectorySet
        The set.
    zones : CollisionZones
        Its zones.
    n_cases : int
        Number of cases.
    rng : numpy.random.Generator
        Random source.
    max_tries : int
        Redraws allowed per case.

    Returns
    -------
    list of StudyCase

    """
    n = len(tset.paths)
    lengths = zones.lengths
    cases = []
    for _ in range(n_cases):
        for _try in range(max_tries):
            rr = rng.integers(0, n, tset.n_pois)
            base = np.array([path_point(tset.paths[r], rng.uniform(0, lengths[r]))
                             for r in rr])
            ang = rng.uniform(0, 2 * np.pi, tset.n_pois)
            rad = 0.9 * tset.footprint_radius * np.sqrt(rng.uniform(0, 1, tset.n_pois))
            pois = base + rad[:, None] * np.stack([np.cos(ang), np.sin(ang)], 1)
            phi = rng.uniform(*tset.phi_range, tset.n_pois)
            speeds, periods, margin, src = _solve_speeds(tset, pois, phi)
            if margin > 0:
                break
        else:
            raise ValueError(f'{tset.name}: no stabilising case found in {max_tries} draws')
        st = draw_free_starts(zones, rng)
        if st is None:
            raise ValueError(f'{tset.name}: no collision-free start found')
        cases.append(StudyCase(pois=pois, phi=phi, speeds=tuple(speeds), periods=periods,
                               lp_margin=margin, starts=st, speed_source=src))
    return cases


def empirical_margin(phi, c, coverage, elapsed):
    """
    Return ``min_q [-phi(q) + sum_k c_k coverage_k(q) / elapsed]`` (SPEC §7, V(q)).

    Parameters
    ----------
    phi : (..., m) array_like
        Production rates.
    c : float or (..., N) array_like
        Consumption rates per robot.
    coverage : (..., N, m) array_like
        Total coverage time per robot and POI [s].
    elapsed : float
        Elapsed time [s], > 0.

    Returns
    -------
    ndarray
        Shape ``(...)``.

    """
    cov = np.asarray(coverage, dtype=float)
    cc = np.broadcast_to(np.asarray(c, dtype=float), cov.shape[:-1])[..., None]
    return np.min(-np.asarray(phi, dtype=float) + np.sum(cc * cov, -2) / elapsed, -1)


# -- batched simulation -------------------------------------------------------------------
def _row_any(mask):
    """Return ``mask.any(axis=1)`` of a C-contiguous bool array of width 4 or 8 as one view."""
    w = mask.shape[1]
    if w == 4:
        return mask.view(np.uint32).ravel() != 0
    if w == 8:
        return mask.view(np.uint64).ravel() != 0
    return mask.any(axis=1)


def _has_cycle(waits_for):
    """Return whether an out-degree-1 graph (``waits_for[r]``, -1: none) has a cycle."""
    n = len(waits_for)
    for s in range(n):
        k = s
        for _ in range(n):
            k = waits_for[k]
            if k < 0:
                break
        else:          # n hops without reaching a sink: a node repeated
            return True
    return False


class _Paths:
    """
    Arc-length geometry of one set's paths, for positions on the plane.

    Robot r's segment arrays are padded to ``nmax`` segments (padding repeats the end
    values, so it is never selected); lookups use one ``searchsorted`` on the rows laid end
    to end (``r * big_l`` apart) and flat ``take`` gathers (cheaper than fancy indexing).
    """

    def __init__(self, paths):
        segs = []
        for p in paths:
            A = np.asarray(p, dtype=float)
            d = np.roll(A, -1, 0) - A
            la = np.linalg.norm(d, axis=1)
            segs.append((A, d / la[:, None], la))
        self.N = N = len(segs)
        self.nseg = np.array([s[2].size for s in segs])
        self.nmax = nmax = int(self.nseg.max())
        self.L = np.array([s[2].sum() for s in segs])
        self.scum = np.empty((N, nmax + 1))
        A_ = np.zeros((N, nmax, 2))
        u_ = np.zeros((N, nmax, 2))
        for r, (A, u, la) in enumerate(segs):
            c = np.concatenate([[0.0], np.cumsum(la)])
            self.scum[r] = np.concatenate([c, np.full(nmax - la.size, c[-1])])
            A_[r, :la.size], u_[r, :la.size] = A, u
        self.big_l = float(self.L.max()) + 1.0
        r = np.arange(N)
        self.key_off = self.big_l * r
        self.sflat = (self.scum + self.key_off[:, None]).ravel()
        self.sflat0 = self.scum.ravel()
        self.sbase = r * (nmax + 1)
        self.sbase1 = self.sbase + 1        # searchsorted 'right' minus one
        self.abase = r * nmax
        self.jmax = self.nseg - 1
        self.Ax, self.Ay = A_[..., 0].ravel(), A_[..., 1].ravel()
        self.ux, self.uy = u_[..., 0].ravel(), u_[..., 1].ravel()

    def xy(self, x):
        """Return the plane coordinates ``X, Y`` (..., N) of unrolled arc lengths (..., N)."""
        p = np.mod(x, self.L)
        j = np.searchsorted(self.sflat, p + self.key_off, side='right') - self.sbase1
        np.clip(j, 0, self.jmax, out=j)
        off = p - self.sflat0.take(j + self.sbase)
        k = j + self.abase
        return (self.Ax.take(k) + off * self.ux.take(k),
                self.Ay.take(k) + off * self.uy.take(k))


class _Batch:
    """
    Per-slot speed profiles of a batch of instances of several sets, flattened.

    Slot ``(b, r)`` of the ``(B, W)`` state is robot r of instance b; slots beyond the
    instance's robot count are padding that follow the instance's robot 0 profile and never
    reach the arbiter. ``x_from_tau`` maps a profile clock to the unrolled arc length
    under the piecewise-constant profile, ``tau_from_x`` is its inverse.

    ``x_from_tau`` keeps each slot's current segment and checks it with two gathers
    (the clock moves less than one segment per step), falling back to the next segment and
    then to a full row comparison; the segment is exactly the one ``searchsorted`` on the
    slot's own clock row would give, which a ``searchsorted`` on all rows laid end to end
    (the former method) reproduced up to the rounding of the row offsets (~1e-12 s).
    """

    def __init__(self, geoms, gid, speeds, width):
        B, W = len(gid), int(width)
        nmax = max(g.nmax for g in geoms)
        scum_p, L_p, nseg_p, poff = [], [], [], []
        for g in geoms:
            poff.append(len(L_p))
            for r in range(g.N):
                row = g.scum[r]
                scum_p.append(np.concatenate([row, np.full(nmax - g.nmax, row[-1])]))
                L_p.append(g.L[r])
                nseg_p.append(g.nseg[r])
        scum_p, L_p, nseg_p = np.array(scum_p), np.array(L_p), np.array(nseg_p)
        self.nrob = np.array([geoms[g].N for g in gid])
        rr = np.arange(W)[None, :].repeat(B, 0)
        rr[rr >= self.nrob[:, None]] = 0                                 # padding: robot 0
        self.pid = np.asarray(poff)[np.asarray(gid)][:, None] + rr       # (B, W)
        self.B, self.W, self.nmax = B, W, nmax
        self.scum_p = scum_p
        self.L = L_p[self.pid]
        self.nseg = nseg_p[self.pid]
        self.jmax = self.nseg - 1
        v = np.ones((B, W, nmax))
        for b in range(B):
            for r in range(W):
                sp = speeds[b][rr[b, r]]
                v[b, r, :sp.size] = sp
        self.v = v
        la_pad = np.diff(scum_p[self.pid], axis=2)                       # (B, W, nmax)
        self.tcum = np.concatenate([np.zeros((B, W, 1)), np.cumsum(la_pad / v, axis=2)],
                                   axis=2)
        self.T = self.tcum[:, :, -1]
        row = np.arange(B)[:, None] * W + np.arange(W)[None, :]
        self.tbase = row * (nmax + 1)
        self.vbase = row * nmax
        self.sbase = self.pid * (nmax + 1)
        self.tflat0 = self.tcum.ravel()
        self.sflat0 = scum_p.ravel()
        self.vflat = v.ravel()
        # Bounds that accept segment j for a clock phase: [tcum_j, tcum_{j+1}), open at
        # both ends of the profile (searchsorted then clip does the same there).
        lo = self.tcum.copy()
        lo[:, :, 0] = -np.inf
        hi = np.full_like(self.tcum, np.inf)
        hi[:, :, :-1] = self.tcum[:, :, 1:]
        jj = np.arange(nmax + 1)[None, None, :]
        hi[jj >= self.jmax[:, :, None]] = np.inf
        self.lo_chk, self.hi_chk = lo.ravel(), hi.ravel()
        self.tcum2 = self.tcum.reshape(B * W, nmax + 1)
        self.jt = np.zeros((B, W), dtype=np.intp)
        self._jtf, self._tbf, self._jmf = self.jt.ravel(), self.tbase.ravel(), \
            self.jmax.ravel()
        self._sbf, self._vbf = self.sbase.ravel(), self.vbase.ravel()
        # The current segment's values per slot (gathered only when a slot changes
        # segment, so a step reads contiguous arrays).
        self._seg = np.zeros((5, B, W))
        self._load(np.arange(B * W))

    def _load(self, flat):
        """Gather the segment values of the slots ``flat`` (flat indices) for ``jt``."""
        j = self._jtf[flat]
        it = j + self._tbf[flat]
        sg = self._seg.reshape(5, -1)
        sg[0, flat] = self.lo_chk.take(it)
        sg[1, flat] = self.hi_chk.take(it)
        sg[2, flat] = self.tflat0.take(it)
        sg[3, flat] = self.sflat0.take(j + self._sbf[flat])
        sg[4, flat] = self.vflat.take(j + self._vbf[flat])

    def x_from_tau(self, tau):
        """Return the unrolled arc lengths (B, W) reached at profile clock ``tau``."""
        laps = np.floor(tau / self.T)
        ph = tau - laps * self.T
        lo, hi, t0, s0, v = self._seg
        ok = (lo <= ph) & (ph < hi)
        if not ok.all():
            jtf, phf = self._jtf, ph.ravel()
            bad = np.flatnonzero(~ok)
            jb = jtf[bad] + 1
            phb = phf[bad]
            ib = jb + self._tbf[bad]
            ok1 = (jb <= self._jmf[bad]) & (self.lo_chk.take(ib) <= phb) \
                & (phb < self.hi_chk.take(ib))
            jtf[bad[ok1]] = jb[ok1]
            rest = bad[~ok1]
            if rest.size:
                jr = np.sum(self.tcum2[rest] <= phf[rest, None], axis=1) - 1
                jtf[rest] = np.clip(jr, 0, self._jmf[rest])
            self._load(bad)
        return laps * self.L + s0 + (ph - t0) * v

    def tau_from_x(self, b, r, x):
        """Return the profile clock of selected (instance, slot, unrolled x) triples."""
        L = self.L[b, r]
        laps = np.floor(x / L)
        p = x - laps * L
        j = np.sum(self.scum_p[self.pid[b, r]] <= p[:, None], axis=1) - 1
        j = np.clip(j, 0, self.jmax[b, r])
        return laps * self.T[b, r] + self.tcum[b, r, j] + (p - self.scum_p[self.pid[b, r], j]) \
            / self.v[b, r, j]


def simulate_set(tset, cases, policies, *, steps, zones=None, trace=(), stall_factor=3.0,
                 continue_cost='sum', all_time_form='edge', all_time_combine='max',
                 count_standing=True, progress=None):
    """
    Simulate every (case, policy) instance of one trajectory set, batched.

    Coverage is exact in continuous time: while moving, robot r's coverage time of each
    POI is the profile's cumulative coverage between its positions
    (:meth:`PathTiming.coverage`); while standing at a stop point, it is the standing time
    where its footprint covers the POI. The All-Time and Time-Window policies get the same
    quantities (``tau`` so far / within the window) at their decisions.

    Parameters
    ----------
    tset : TrajectorySet
        The set (paths, radii, limits, ``dt``).
    cases : sequence of StudyCase
        The cases (:func:`make_cases`).
    policies : sequence of str
        Policies (:data:`infopath_ros.core.collision.arbiter.POLICIES`).
    steps : int
        Number of steps.
    zones : CollisionZones, optional
        Precomputed zones (computed with ``tset.safety_radius`` otherwise).
    trace : iterable of int
        Case indices whose positions are recorded (every policy), ``(steps, N, 2)``.
    stall_factor : float
        A robot stopped without a break for longer than ``stall_factor * sum_r T_r`` is
        counted as deadlocked (independent of the arbiter's deadlock graph).
    continue_cost : str
        Min-Time's rule (:func:`infopath_ros.core.collision.arbiter.rank_min_time`).
    all_time_form, all_time_combine : str
        All-Time's and Time-Window's readings of (6.7) and of Algorithm 10's line 14
        (:func:`infopath_ros.core.collision.arbiter.rank_all_time`).
    count_standing : bool
        Whether the coverage so far that All-Time and Time-Window see, ``tau_r(q)``
        ("the total coverage time on point q by robot r", §6.4.2), includes the time r
        stood still with q in its footprint (default) or only the time it moved. The
        measured margin always includes it.
    progress : callable, optional
        Called as ``progress(k)`` after every ``k`` steps done (for a progress bar).

    Returns
    -------
    list of InstanceResult
        One per instance, case-major then policy.

    """
    return simulate_sets([(tset, cases, zones, trace)], policies, steps=steps,
                         stall_factor=stall_factor, continue_cost=continue_cost,
                         all_time_form=all_time_form, all_time_combine=all_time_combine,
                         count_standing=count_standing, progress=progress)[0]


def simulate_sets(groups, policies, *, steps, stall_factor=3.0, continue_cost='sum',
                  all_time_form='edge', all_time_combine='max', count_standing=True,
                  progress=None):
    """
    Simulate the (case, policy) instances of several trajectory sets in one batch.

    All instances advance together as one ``(B, W)`` array (``W`` the largest robot count,
    rounded up to 4 or 8 so a row's "any" is one integer view); an instance with fewer
    robots has padding slots that never reach its arbiter and are left out of every
    measurement. Each instance's result is the same as :func:`simulate_set` of its set
    alone: every batched operation is element-wise per slot or a reduction over one
    instance's own robots.

    Parameters
    ----------
    groups : sequence of tuple
        ``(tset, cases, zones, trace)`` per set, as the arguments of :func:`simulate_set`
        (``zones`` may be ``None``). All sets must share ``dt`` and ``n_pois``.
    policies : sequence of str
        Policies, run for every case of every set.
    steps : int
        Number of steps.
    stall_factor, continue_cost, all_time_form, all_time_combine, count_standing, progress
        As in :func:`simulate_set`.

    Returns
    -------
    list of list of InstanceResult
        Per group, one result per instance, case-major then policy.

    """
    for p in policies:
        if p not in POLICIES:
            raise ValueError(f'policies: unknown policy {p!r}; known: {POLICIES}')
    if int(steps) < 1:
        raise ValueError(f'steps: must be >= 1, got {steps}')
    steps = int(steps)
    groups = [tuple(g) for g in groups]
    if not groups:
        return []
    for g in groups:
        check_step(g[0])
    dt, m = groups[0][0].dt, groups[0][0].n_pois
    for g in groups:
        if g[0].dt != dt or g[0].n_pois != m:
            raise ValueError(f'{g[0].name}: dt {g[0].dt} and n_pois {g[0].n_pois} must equal '
                             f'those of {groups[0][0].name} ({dt}, {m}) to share a batch')
    geoms, gid, case_of, pol_of, tm_of, arbs, nrob = [], [], [], [], [], [], []
    starts, lim_of, stall_lim, lp_of, g_rows = [], [], [], [], []
    for gi, (tset, cases, zones, _) in enumerate(groups):
        n = len(tset.paths)
        if zones is None:
            zones = compute_collision_zones(tset.paths, tset.safety_radius)
        geoms.append(_Paths(zones.paths))
        timings = [PathTiming(zones.paths, c.speeds, pois=c.pois,
                              footprint_radius=tset.footprint_radius) for c in cases]
        cons = np.full(n, tset.consumption)
        lo = len(gid)
        for ci, c in enumerate(cases):
            for p in policies:
                gid.append(gi)
                case_of.append(ci)
                pol_of.append(p)
                tm_of.append(timings[ci])
                nrob.append(n)
                arbs.append(Arbiter(zones, timings[ci], p, starts=c.starts, phi=c.phi,
                                    c=cons, continue_cost=continue_cost,
                                    all_time_form=all_time_form,
                                    all_time_combine=all_time_combine))
                starts.append(c.starts)
                lim_of.append(2.0 * tset.safety_radius)
                stall_lim.append(stall_factor * c.periods.sum())
                lp_of.append(c.lp_margin)
        g_rows.append((lo, len(gid)))
    B = len(gid)
    nmax_r = max(nrob) if nrob else 1
    W = 4 if nmax_r <= 4 else 8 if nmax_r <= 8 else nmax_r
    speeds = [groups[gid[b]][1][case_of[b]].speeds for b in range(B)]
    bat = _Batch(geoms, gid, speeds, W)
    x0 = np.zeros((B, W))
    for b in range(B):
        x0[b, :nrob[b]] = starts[b]
    x = x0.copy()
    bi, ri = np.nonzero(np.ones((B, W), dtype=bool))
    tau = bat.tau_from_x(bi, ri, x.ravel()).reshape(B, W)
    tau0 = tau.copy()
    f0 = [[tm_of[b].coverage(r, x0[b, r]) for r in range(nrob[b])] for b in range(B)]
    inf = np.inf
    pad_inf = [[inf] * (W - k) for k in range(W + 1)]
    pad_false = [[False] * (W - k) for k in range(W + 1)]
    # Entering edges of robots that are not waiting (a waiting robot's own edge does not
    # trigger), and release edges of instances in which someone waits.
    ent = np.full((B, W), inf)
    for b in range(B):
        ent[b, :nrob[b]] = arbs[b].next_entry_x
    rel = np.full((B, W), inf)
    wait = np.zeros((B, W), dtype=bool)
    stop_x = np.full((B, W), inf)
    stand_tot = np.zeros((B, W))          # current standing episode's length [s]
    stand_beg = np.zeros((B, W))
    stand_cov = np.zeros((B, W, m))       # coverage while standing, finished episodes
    episodes = [[] for _ in range(B)]     # window instances: (r, t0, t1, covers)
    win = [b for b in range(B) if arbs[b].window_s is not None]
    win_set = set(win)
    win_col = {b: i for i, b in enumerate(win)}
    wsteps = {b: max(1, int(np.ceil(arbs[b].window_s / dt))) for b in win}
    wmax = max(wsteps.values()) + 1 if win else 1
    xring = np.zeros((wmax, len(win), W)) if win else None
    win_idx = np.asarray(win, dtype=np.intp)
    lim = np.asarray(lim_of)
    min_sep = np.full(B, inf)
    collisions = np.zeros(B, dtype=int)
    run = np.zeros((B, W))
    max_run = np.zeros((B, W))
    stall_lim = np.asarray(stall_lim)
    stalled = np.zeros((B, W), dtype=bool)
    cycles = np.zeros(B, dtype=int)
    # Traces: per group, the rows of its traced cases.
    tr_rows, tr = [], []
    for gi, (tset, cases, _, trace) in enumerate(groups):
        lo, hi = g_rows[gi]
        tc = {int(c) for c in trace}
        rows = [b - lo for b in range(lo, hi) if case_of[b] in tc]
        tr_rows.append(rows)
        tr.append(np.zeros((len(rows), steps, len(tset.paths), 2), dtype=np.float32)
                  if rows else None)
    pairs = [np.triu_indices(len(g[0].paths), 1) for g in groups]
    tick = max(1, steps // 100)
    stand_any = False

    def covers(b, r, xv):
        return tm_of[b].covers(r, xv)

    def coverage_so_far(b, t, k):
        """Coverage (N, m) of instance b over [0, t] (or its window) and the elapsed."""
        tm = tm_of[b]
        xb = x[b]
        n = nrob[b]
        if not count_standing:
            if b not in win_set:
                return np.array([tm.coverage(r, xb[r]) - f0[b][r] for r in range(n)]), t
            k0 = max(0, k - wsteps[b])
            x_then = xring[k0 % wmax, win_col[b]] if k0 > 0 else x0[b]
            return (np.array([tm.coverage(r, xb[r]) - tm.coverage(r, x_then[r])
                              for r in range(n)]), t - k0 * dt)
        ongoing = [stand_tot[b, r] * covers(b, r, xb[r]) if stand_tot[b, r] > 0 else 0.0
                   for r in range(n)]
        if b not in win_set:
            tau_b = np.array([tm.coverage(r, xb[r]) - f0[b][r] + stand_cov[b, r]
                              + ongoing[r] for r in range(n)])
            return tau_b, t
        wb = wsteps[b]
        k0 = max(0, k - wb)
        t_lo = k0 * dt
        x_then = xring[k0 % wmax, win_col[b]] if k0 > 0 else x0[b]
        tau_b = np.array([tm.coverage(r, xb[r]) - tm.coverage(r, x_then[r])
                          for r in range(n)])
        for r, a0, a1, cv in episodes[b]:
            ov = min(a1, t) - max(a0, t_lo)
            if ov > 0:
                tau_b[r] += ov * cv
        for r in range(n):
            if stand_tot[b, r] > 0:
                ov = t - max(stand_beg[b, r], t_lo)
                if ov > 0:
                    tau_b[r] += ov * covers(b, r, xb[r])
        return tau_b, t - t_lo

    chunk = 200
    xbuf = np.empty((chunk, B, W))
    mbuf = np.empty((chunk, B, W), dtype=bool)

    def measure(cnt, k_end):
        """Separation, collisions, traces and stop runs of the buffered steps."""
        nonlocal run
        for gi, geo in enumerate(geoms):
            lo, hi = g_rows[gi]
            if hi == lo:
                continue
            n = geo.N
            X, Y = geo.xy(xbuf[:cnt, lo:hi, :n])                        # (cnt, Bg, n)
            i0, i1 = pairs[gi]
            dx = X[:, :, i0] - X[:, :, i1]
            dy = Y[:, :, i0] - Y[:, :, i1]
            d = np.sqrt(np.min(dx * dx + dy * dy, axis=2))               # (cnt, Bg)
            np.minimum(min_sep[lo:hi], d.min(axis=0), out=min_sep[lo:hi])
            collisions[lo:hi] += np.sum(d <= lim[lo:hi], axis=0)
            if tr_rows[gi]:
                rows = tr_rows[gi]
                tr[gi][:, k_end - cnt:k_end] = np.swapaxes(
                    np.stack([X[:, rows], Y[:, rows]], axis=-1), 0, 1)
        # Stop runs: time since the last step in which the robot moved.
        idx = np.arange(cnt)[:, None, None]
        last = np.maximum.accumulate(np.where(mbuf[:cnt], idx, -1), axis=0)
        runs = np.where(last >= 0, (idx - last) * dt, run[None] + (idx + 1) * dt)
        rmax = runs.max(axis=0)
        np.maximum(max_run, rmax, out=max_run)
        stalled[:] |= rmax > stall_lim[:, None]
        run = runs[-1]

    n_wait = 0
    for k in range(steps):
        t = k * dt
        kc = k % chunk
        xbuf[kc] = x
        if win:
            xring[k % wmax] = x[win_idx]
        # Requested motion: the profile clock runs on by dt.
        tau_req = tau + dt
        adv = bat.x_from_tau(tau_req) - x
        np.maximum(adv, 0.0, out=adv)
        # The arbiter runs where a robot reaches an entering edge, or passes an exit
        # edge while someone waits (flags are otherwise lowered lazily at the next call).
        if n_wait:
            trig = _row_any((x + adv >= ent) | (x >= rel))
            out = np.minimum(np.maximum(stop_x - x, 0.0), adv)
        else:
            trig = _row_any(x + adv >= ent)
            out = adv.copy()
        bs = np.flatnonzero(trig)
        if bs.size:
            advl, xl = adv[bs].tolist(), x[bs].tolist()
            outs, ents, rels, waits = [], [], [], []
            for i, b in enumerate(bs.tolist()):
                a = arbs[b]
                n = nrob[b]
                cb = None if a.policy in ('greedy', 'min_time') else \
                    (lambda b=b, t=t, k=k: coverage_so_far(b, t, k))
                if n == W:
                    outs.append(a.step_lists(t, advl[i], xl[i], cb))
                else:
                    ai = advl[i]
                    outs.append(a.step_lists(t, ai[:n], xl[i][:n], cb) + ai[n:])
                wm = a.waiting_mask
                ne = a.next_entry_x
                if True in wm:
                    ents.append([inf if w else e for e, w in zip(ne, wm)] + pad_inf[n])
                    rels.append(a.next_release_x + pad_inf[n])
                else:
                    ents.append(ne + pad_inf[n])
                    rels.append(pad_inf[0])
                if max(a.waits_for) >= 0 and _has_cycle(a.waits_for):
                    cycles[b] += 1
                waits.append(wm + pad_false[n])
            out[bs] = outs
            ent[bs] = ents
            rel[bs] = rels
            wb_ = np.array(waits)
            n_wait += int(wb_.sum()) - int(wait[bs].sum())
            wait[bs] = wb_
            stop_x[bs] = np.where(wb_, x[bs] + out[bs], inf)
        full = out >= adv
        moving = out > 1e-12
        mbuf[kc] = moving
        x_new = x + out
        all_full = full.all()
        if all_full:
            tau_new = tau_req
        else:
            tau_new = np.where(full, tau_req, tau)
            part = ~full & moving
            if part.any():
                pb, pr = np.nonzero(part)
                tau_new[pb, pr] = bat.tau_from_x(pb, pr, x_new[pb, pr])
        # Standing: flush episodes of robots that move again, then add this step's.
        if stand_any:
            flush = moving & (stand_tot > 0)
            if flush.any():
                for b, r in zip(*np.nonzero(flush)):
                    cv = covers(b, r, x[b, r])
                    stand_cov[b, r] += stand_tot[b, r] * cv
                    if b in win_set:
                        episodes[b].append((r, stand_beg[b, r], t, cv))
                stand_tot[flush] = 0.0
        if not all_full:
            stand = np.where(full, 0.0, dt - (tau_new - tau))
            new_ep = (stand > 0) & (stand_tot == 0)
            stand_beg[new_ep] = t + dt - stand[new_ep]
            stand_tot += stand
        stand_any = bool((stand_tot > 0).any())
        x, tau = x_new, tau_new
        if kc == chunk - 1 or k == steps - 1:
            measure(kc + 1, k + 1)
        if progress is not None and (k + 1) % tick == 0:
            progress(tick)
    if progress is not None and steps % tick:
        progress(steps % tick)
    elapsed = steps * dt
    # The profile clock runs only while a robot moves, so the rest is standing time.
    stopped = elapsed - (tau - tau0)
    results = []
    for gi, (tset, cases, _, _) in enumerate(groups):
        lo, hi = g_rows[gi]
        n = len(tset.paths)
        total = np.empty((hi - lo, n, m))
        for b in range(lo, hi):
            for r in range(n):
                total[b - lo, r] = (tm_of[b].coverage(r, x[b, r]) - f0[b][r]
                                    + stand_cov[b, r]
                                    + (stand_tot[b, r] * covers(b, r, x[b, r])
                                       if stand_tot[b, r] > 0 else 0.0))
        phi = np.array([cases[case_of[b]].phi for b in range(lo, hi)])
        margin = empirical_margin(phi, tset.consumption, total, elapsed)
        res = []
        for b in range(lo, hi):
            nb = nrob[b]
            res.append(InstanceResult(
                case=int(case_of[b]), policy=pol_of[b], collisions=int(collisions[b]),
                deadlocks=int(stalled[b, :nb].sum()), graph_cycles=int(cycles[b]),
                min_separation=float(min_sep[b]), separation_limit=float(lim[b]),
                empirical_margin=float(margin[b - lo]), lp_margin=lp_of[b],
                stops=int(arbs[b].stops.sum()), max_stop_s=float(max_run[b, :nb].max()),
                decisions=int(arbs[b].decisions),
                stopped_s=float(np.sum(stopped[b, :nb])),
                trace=(tr[gi][tr_rows[gi].index(b - lo)] if (b - lo) in tr_rows[gi]
                       else None)))
        results.append(res)
    return results


# -- the study ----------------------------------------------------------------------------
def _draw_task(args):
    """Draw the cases of one set (a picklable unit of work)."""
    tset, set_index, n_cases, seed = args
    zones = compute_collision_zones(tset.paths, tset.safety_radius)
    # Cases depend only on (seed, set) so they are the same however the work is split.
    return make_cases(tset, zones, n_cases, np.random.default_rng([seed, set_index]))


def _sim_task(args):
    """Simulate cases ``lo..hi`` of every set, batched (a picklable unit of work)."""
    sets, cases, lo, hi, policies, steps, trace_cases, options = args
    batches = {}
    for i, ts in enumerate(sets):       # one batch per (dt, n_pois); usually one in all
        batches.setdefault((ts.dt, ts.n_pois), []).append(i)
    trace = [c - lo for c in trace_cases if lo <= c < hi]
    out = {}
    for idx in batches.values():
        groups = [(sets[i], cases[i],
                   compute_collision_zones(sets[i].paths, sets[i].safety_radius), trace)
                  for i in idx]
        for i, res in zip(idx, simulate_sets(groups, policies, steps=steps, **options)):
            for r in res:
                r.case += lo
            out[i] = res
    return out, sorted({c.speed_source for cs in cases for c in cs})


def run_study(sets, *, n_cases, steps, policies=POLICIES, seed=0, jobs=1, trace_cases=(),
              split=1, progress=None, **options):
    """
    Run the stopping-policy study (thesis §6.6.1) over several trajectory sets.

    The cases of each set are drawn first (one task per set); then the cases are split
    into ``jobs * split`` equal ranges, and each task simulates its range of *every* set
    in one batch (:func:`simulate_sets`), so the tasks are equally heavy and each pays the
    per-step Python cost once, not once per set.

    Parameters
    ----------
    sets : sequence of TrajectorySet
        Trajectory sets.
    n_cases : int
        Random cases per set (100 in the thesis).
    steps : int
        Steps per instance (10,000 in the thesis).
    policies : sequence of str
        Policies to compare.
    seed : int
        Seed; case ``c`` of set ``i`` depends only on ``(seed, i)``.
    jobs : int
        Worker processes (``1``: run in this process).
    trace_cases : iterable of int
        Case indices whose positions are returned (every set and policy).
    split : int
        Case ranges per worker (``1`` is the fastest; results do not depend on it).
    progress : callable, optional
        Called as ``progress(instances_done)`` after each task.
    **options
        The policies' readings, passed to :func:`simulate_sets`: ``continue_cost``
        (Min-Time, Algorithm 9), ``all_time_form``, ``all_time_combine`` (All-Time,
        Algorithm 10 and (6.7)) and ``count_standing`` (its ``tau_r(q)``).

    Returns
    -------
    dict
        ``{set name: [InstanceResult, ...]}`` in set order, and ``'_speed_sources'``: the
        set of speed-profile sources used (``'speed_lp'`` or ``'constant'``).

    """
    n_cases, steps, jobs, split = int(n_cases), int(steps), int(jobs), int(split)
    if n_cases < 1 or steps < 1 or jobs < 1 or split < 1:
        raise ValueError(f'n_cases, steps, jobs and split must be >= 1, got '
                         f'{n_cases}, {steps}, {jobs}, {split}')
    sets = list(sets)
    for ts in sets:
        check_step(ts)
    policies = tuple(policies)
    for p in policies:
        if p not in POLICIES:
            raise ValueError(f'policies: unknown policy {p!r}; known: {POLICIES}')
    known = {'continue_cost', 'all_time_form', 'all_time_combine', 'count_standing'}
    if set(options) - known:
        raise ValueError(f'run_study: unknown options {sorted(set(options) - known)}; '
                         f'known: {sorted(known)}')
    draws = [(ts, i, n_cases, int(seed)) for i, ts in enumerate(sets)]
    edges = np.linspace(0, n_cases, min(jobs * split, n_cases) + 1).astype(int)
    trace_cases = tuple(int(c) for c in trace_cases)

    def sim_tasks(cases):
        return [(sets, [cs[lo:hi] for cs in cases], int(lo), int(hi), policies, steps,
                 trace_cases, options) for lo, hi in zip(edges[:-1], edges[1:])]

    out = {ts.name: [] for ts in sets}
    sources = set()

    def collect(item):
        res, src = item
        for i, r in res.items():
            out[sets[i].name].extend(r)
        sources.update(src)
        if progress is not None:
            progress(sum(len(r) for r in res.values()))

    if jobs == 1:
        cases = [_draw_task(d) for d in draws]
        for task in sim_tasks(cases):
            collect(_sim_task(task))
    else:
        import concurrent.futures as cf
        with cf.ProcessPoolExecutor(max_workers=jobs) as ex:
            cases = list(ex.map(_draw_task, draws))
            for item in ex.map(_sim_task, sim_tasks(cases)):
                collect(item)
    for name in out:
        out[name].sort(key=lambda r: (r.case, policies.index(r.policy)))
    out['_speed_sources'] = sorted(sources)
    return out


def rank_policies(margins, *, tol=1e-12):
    """
    Rank policies per case by empirical margin (thesis fig. 6-6) and compare pairs (6-7).

    Ties (margins within ``tol``, e.g. runs in which the policies took the same
    decisions) share the best rank (competition ranking 1, 1, 3, ...).

    Parameters
    ----------
    margins : (C, P) array_like
        Empirical margin of each case under each policy.
    tol : float
        Tie tolerance.

    Returns
    -------
    ranks : (C, P) int ndarray
        Rank 1..P of each policy in each case.
    counts : (P, P) int ndarray
        ``counts[p, k]``: cases in which policy p ranked ``k + 1``.
    wins : (P, P) int ndarray
        ``wins[p, q]``: cases in which policy p's margin beat q's by more than ``tol``.

    """
    M = np.asarray(margins, dtype=float)
    if M.ndim != 2:
        raise ValueError(f'margins: need a (cases, policies) array, got shape {M.shape}')
    better = M[:, None, :] > M[:, :, None] + tol           # [c, p, q]: q beats p
    ranks = 1 + better.sum(axis=2)
    P = M.shape[1]
    counts = np.stack([np.bincount(ranks[:, p] - 1, minlength=P) for p in range(P)])
    wins = np.sum(M[:, :, None] > M[:, None, :] + tol, axis=0)
    return ranks, counts, wins
