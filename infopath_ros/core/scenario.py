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
Scenario files: schema, validation and the validated scenario.

A scenario (YAML, docs/scenarios.md) describes one experiment: the environment,
the gains named as in SPEC.md, the robots and their initial paths, and the phases. It
is validated completely before anything runs: an unknown key, a wrong type, an
out-of-range value, an empty or non-convex region, fewer than 3 waypoints - each is
refused with a :class:`~infopath_ros.core.errors.ConfigError` naming the dotted key and
the value.
"""

import copy
from dataclasses import dataclass
import math

import numpy as np

from .errors import ConfigError
from .field import (MAX_BASIS_SIDE, MAX_LENGTH, MIN_LENGTH, Region, TruncatedGaussianBasis,
                    weights_from_mapping)
from .paths import validate_path, zigzag

# Section -> allowed keys. Keeping them in one table makes "unknown key" exact.
_TOP_KEYS = {'name', 'description', 'dt', 'seed', 'environment', 'quadrature', 'controller',
             'adaptation', 'phases', 'robots', 'figures', 'persistent', 'collision'}
_ENV_KEYS = {'region', 'basis', 'weights'}
_BASIS_KEYS = {'grid', 'sigma', 'rho_trunc'}
_QUAD_KEYS = {'resolution'}
_CTRL_KEYS = {'K', 'W_s', 'W_n', 'waypoint_speed_ratio'}
_ADAPT_KEYS = {'gamma', 'Gamma', 'w', 'zeta', 'D_max', 'l_const', 'a_hat_init'}
_PHASE_KEYS = {'learning_laps', 'shaping_steps', 'shaping_every'}
_TEAM_KEYS = {'count', 'speed', 'path', 'jitter', 'starts'}
_ROBOT_KEYS = {'path', 'speed', 'start'}
_PATH_KEYS = {'waypoints', 'zigzag'}
_ZIGZAG_KEYS = {'n', 'box', 'rows', 'axis'}
_FIG_KEYS = {'shaping_snapshots', 'learning_snapshots'}
_PERSIST_KEYS = {'rho', 'rho_consume', 'c', 'v_min', 'v_max', 'pois', 'tau_dwell', 'profile_every',
                 'smooth', 'smooth_eps', 'switching', 'guard', 'shortest_period'}
_POI_KEYS = {'grid', 'points'}
_COLLISION_KEYS = {'robot_radius', 'safety_radius', 'policy', 'continue_cost'}
# Size limits. Decision (SPEC is silent): a value beyond them is a typo, not an experiment,
# and would exhaust memory or time before anything runs: MAX_POI_SIDE^2 = 10^4 points of
# interest; MAX_WAYPOINTS per path (and zig-zag passes); coordinates within +-1e6 m, where
# float differences of points still resolve 1e-10 m. The basis's own (MAX_BASIS_SIDE,
# MIN_LENGTH, MAX_LENGTH) are the basis schema's, in core.field.
MAX_POI_SIDE = 100
MAX_WAYPOINTS = 10000
MAX_COORDINATE = 1e6
#: Stopping policies of SPEC §7 (names as in ``core.arbiter.POLICIES``).
COLLISION_POLICIES = ('all_time', 'min_time', 'time_window1', 'time_window3', 'greedy')


@dataclass(frozen=True)
class CollisionConfig:
    """
    Collision and deadlock avoidance settings (SPEC §7).

    Attributes
    ----------
    robot_radius : (N,) ndarray
        Physical radius of each robot [m].
    safety_radius : (N,) ndarray
        Radius ``rho_safe_r`` of each robot's safety disk [m], ``>= robot_radius``.
    policy : str
        Stopping policy: one of ``COLLISION_POLICIES``.
    continue_cost : str
        How Min-Time combines the waits of several robots for "continue": ``'sum'``,
        ``'max'`` or ``'min'``.

    """

    robot_radius: np.ndarray
    safety_radius: np.ndarray
    policy: str
    continue_cost: str


@dataclass(frozen=True)
class PersistentConfig:
    """
    Persistent sensing settings (SPEC §6, SPEEDLP).

    Attributes
    ----------
    rho : (N,) ndarray
        Footprint radius of each robot [m], as the controller models it (the LPs (5.1)/(5.2),
        the margins, the switch).
    rho_consume : (N,) ndarray
        Footprint radius with which each robot consumes the simulated field ``Z`` (6.1)
        [m]; ``rho`` unless the scenario sets it. Thesis §7.2, p. 113: the controller used
        ``rho = 0.12`` while "a value of rho = 0.126 (5% increase) was used on the physical
        robot to consume the accumulation function".
    c : (N,) ndarray
        Consumption rate of each robot [field units / s], ``c > phi`` at every POI.
    v_min, v_max : (N,) ndarray
        Speed limits of each robot [m/s], ``0 < v_min < v_max``.
    pois : (m, 2) ndarray
        Points of interest [m]; the LPs use those with ``phi > 0`` (``phi_hat > 0``).
    tau_dwell : float
        Dwell time of the switching rule (3.4)/(5.4) [s].
    profile_every : int
        Re-solve the speed-profile LP every this many steps (paths and estimates change).
    smooth : bool
        Fly the OSQP-smoothed profile of SPEEDLP §8 instead of the LP vertex.
    smooth_eps : float
        Fraction of ``|S*|`` the smoothed profile may give up.
    switching : bool
        Use the persistent controller's switch ``I_i`` (Algorithms 3/6); False runs the
        plain informative controller on the same speed profiles (for comparison).
    guard : bool
        Also check each step's moves against the margin itself, not only its gradient
        (``engine.Team._guard``): the estimated margin then never drops through a move.
    shortest_period : bool
        Fly, of the profiles of maximal margin, the one with the shortest periods (a rule
        of the data, so its LPs can start from the last basis: ``speed_lp._solve_lps``,
        docs/speed_lp.md) instead of the vertex a cold dual simplex stops at.  Off by
        default: it changes the results.

    """

    rho: np.ndarray
    rho_consume: np.ndarray
    c: np.ndarray
    v_min: np.ndarray
    v_max: np.ndarray
    pois: np.ndarray
    tau_dwell: float
    profile_every: int
    smooth: bool
    smooth_eps: float
    switching: bool
    guard: bool = True
    shortest_period: bool = False


@dataclass(frozen=True)
class Gains:
    """
    Controller and adaptation gains, named as in SPEC.md §2-§4.

    ``K`` (2.17), ``W_s``/``W_n`` (2.1), ``gamma``, ``Gamma`` (diagonal, ``(m,)``),
    ``w`` (data weight while learning), ``zeta`` consensus gain, and the consensus
    weights ``l_rr'``: from ``D_max`` by (4.16), or the constant ``l_const`` the
    thesis uses (``D_max`` "very large").
    """

    K: float
    W_s: float
    W_n: float
    gamma: float
    Gamma: np.ndarray
    w: float
    zeta: float
    D_max: float
    l_const: float
    waypoint_speed_ratio: float


@dataclass(frozen=True)
class Scenario:
    """
    A validated scenario.

    Attributes
    ----------
    name : str
    dt : float
        Control and integration step [s].
    seed : int
    region : Region
    basis : TruncatedGaussianBasis
        A grid basis (``basis.shape``); ``core.field.basis_params`` gives the nodes'.
    a_true : (m,) ndarray
        The true parameters ``a``.
    resolution : int
        Quadrature lattice points per side.
    gains : Gains
    paths : list of (n_r, 2) ndarray
        Initial paths, robot by robot [m].
    speeds : (N,) ndarray
        Robot speeds along their paths [m/s]; with persistent sensing the speed profile
        decides and these are ``v_max`` (the speed before anything is learned).
    starts : (N,) int ndarray
        Index of the waypoint each robot starts on.
    a_hat_init : (m,) ndarray
        Initial estimate of every robot (thesis: zero).
    learning_laps : int
        Laps every robot flies on its fixed initial path with ``w > 0``.
    shaping_steps : int
        Path-shaping steps after learning.
    shaping_every : int
        The rate of path shaping (the multi-rate schedule, ``core.engine.Team.step``): the
        waypoints move on every ``shaping_every``-th shaping step, by that many steps'
        worth of motion; 1 (the thesis) moves them on every step.
    learning_snapshots, shaping_snapshots : tuple of int
        Steps (within the phase) drawn in the path figures.
    persistent : PersistentConfig or None
        Persistent sensing; None for the plain informative path controller, whose robots
        fly at their constant ``speeds``.
    collision : CollisionConfig or None
        Collision and deadlock avoidance; None for robots that ignore each other.
    raw : dict
        The scenario with every default filled in (written to summary.json).

    """

    name: str
    dt: float
    seed: int
    region: Region
    basis: TruncatedGaussianBasis
    a_true: np.ndarray
    resolution: int
    gains: Gains
    paths: list
    speeds: np.ndarray
    starts: np.ndarray
    a_hat_init: np.ndarray
    learning_laps: int
    shaping_steps: int
    learning_snapshots: tuple
    shaping_snapshots: tuple
    raw: dict
    persistent: object = None
    collision: object = None
    shaping_every: int = 1

    @property
    def n_robots(self):
        """Number of robots ``N``."""
        return len(self.paths)


def load_scenario(path, *, overrides=None):
    """
    Read and validate a scenario file.

    Parameters
    ----------
    path : str or os.PathLike
        A YAML file.
    overrides : dict, optional
        Dotted keys to replace before validation, e.g. ``{'phases.shaping_steps': 10}``.

    Returns
    -------
    Scenario

    """
    import yaml   # Only the file reader needs it; the core validates plain dicts.

    try:
        with open(path, encoding='utf-8') as f:
            data = yaml.safe_load(f)
    except OSError as exc:
        raise ConfigError('scenario', str(path), f'cannot read the file: {exc.strerror}') from exc
    except yaml.YAMLError as exc:
        # PyYAML's message spans several lines (with a caret drawing): keep one.
        raise ConfigError('scenario', str(path),
                          f'not valid YAML: {" ".join(str(exc).split())}') from exc
    if not isinstance(data, dict):
        raise ConfigError('scenario', str(path), 'the file must hold a mapping')
    data = copy.deepcopy(data)
    data.setdefault('name', _stem(path))
    for key, value in (overrides or {}).items():
        _set_dotted(data, key, value)
    return parse_scenario(data)


def parse_scenario(data):
    """
    Validate a scenario given as a plain mapping and build the :class:`Scenario`.

    Raises
    ------
    ConfigError
        On the first invalid entry, naming its dotted key and value. An array value
        (from the core's own checks) is reported as a list, so the message is one line.

    """
    try:
        return _parse_scenario(data)
    except ConfigError as exc:
        if isinstance(exc.value, (np.ndarray, np.generic)):
            raise ConfigError(exc.key, exc.value.tolist(), exc.reason) from None
        raise


def _parse_scenario(data):
    d = _mapping(data, 'scenario', _TOP_KEYS)
    raw = {}
    raw['name'] = _string(d.get('name', 'scenario'), 'name')
    raw['description'] = _string(d.get('description', ''), 'description')
    dt = raw['dt'] = _number(d.get('dt', 0.01), 'dt', lo=0, lo_open=True, hi=1.0)
    seed = raw['seed'] = _integer(d.get('seed', 0), 'seed', lo=0)

    env = _mapping(_required(d, 'environment', 'environment'), 'environment', _ENV_KEYS)
    region_raw = env.get('region', [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    corners = np.asarray(_number_array(region_raw, 'environment.region', bound=MAX_COORDINATE),
                         dtype=float)
    if corners.ndim == 2 and len(corners) > 1:
        # A zero-length edge has no normal: Region.halfplanes would divide by zero.
        same = np.flatnonzero(np.all(corners == np.roll(corners, -1, axis=0), axis=1))
        if same.size:
            i = min(int(same[0]) + 1, len(corners) - 1)
            raise ConfigError(f'environment.region[{i}]', corners[i].tolist(),
                              'repeats a neighbouring corner (do not close the polygon by '
                              'repeating the first corner)')
    region = Region(corners)
    # The basis's one check at scenario load (core.field: the basis schema).
    basis_d = _mapping(_required(env, 'basis', 'environment.basis'), 'environment.basis',
                       _BASIS_KEYS)
    grid = _int_list(_required(basis_d, 'grid', 'environment.basis.grid'),
                     'environment.basis.grid', length=2, lo=1, hi=MAX_BASIS_SIDE)
    sigma = _length(_required(basis_d, 'sigma', 'environment.basis.sigma'),
                    'environment.basis.sigma')
    rho_trunc = _length(_required(basis_d, 'rho_trunc', 'environment.basis.rho_trunc'),
                        'environment.basis.rho_trunc')
    basis = TruncatedGaussianBasis.grid(region, grid, sigma, rho_trunc)
    a_true = weights_from_mapping(_weights_as_floats(_required(env, 'weights',
                                                               'environment.weights')),
                                  basis.size)
    if not np.any(a_true > 0):
        raise ConfigError('environment.weights', env['weights'],
                          'at least one weight must be > 0 (an all-static field)')
    raw['environment'] = {
        'region': region.vertices.tolist(),
        'basis': {'grid': grid, 'sigma': sigma, 'rho_trunc': rho_trunc},
        'weights': {int(k): float(v) for k, v in env['weights'].items()},
    }

    quad = _mapping(d.get('quadrature', {}), 'quadrature', _QUAD_KEYS)
    resolution = _integer(quad.get('resolution', 128), 'quadrature.resolution', lo=4, hi=4096)
    raw['quadrature'] = {'resolution': resolution}

    ctrl = _mapping(_required(d, 'controller', 'controller'), 'controller', _CTRL_KEYS)
    K = _number(_required(ctrl, 'K', 'controller.K'), 'controller.K', lo=0, lo_open=True)
    W_s = _number(_required(ctrl, 'W_s', 'controller.W_s'), 'controller.W_s', lo=0, lo_open=True)
    W_n = _number(_required(ctrl, 'W_n', 'controller.W_n'), 'controller.W_n', lo=0, lo_open=True)
    ratio = _number(ctrl.get('waypoint_speed_ratio', 0.9), 'controller.waypoint_speed_ratio',
                    lo=0, lo_open=True, hi=1.0, hi_open=True)
    raw['controller'] = {'K': K, 'W_s': W_s, 'W_n': W_n, 'waypoint_speed_ratio': ratio}

    persist_raw = d.get('persistent')
    robots, paths, speeds, starts = _parse_robots(_required(d, 'robots', 'robots'), seed, region,
                                                  speed_required=persist_raw is None)
    raw['robots'] = robots
    n_robots = len(paths)

    ad = _mapping(_required(d, 'adaptation', 'adaptation'), 'adaptation', _ADAPT_KEYS)
    gamma = _number(_required(ad, 'gamma', 'adaptation.gamma'), 'adaptation.gamma',
                    lo=0, lo_open=True)
    Gamma_raw = ad.get('Gamma', 1.0)
    if isinstance(Gamma_raw, list):
        Gamma = np.asarray(_number_array(Gamma_raw, 'adaptation.Gamma'), dtype=float)
        if Gamma.shape != (basis.size,):
            raise ConfigError('adaptation.Gamma', Gamma_raw,
                              f'must be a number or a list of {basis.size} numbers')
    else:
        Gamma = np.full(basis.size, _number(Gamma_raw, 'adaptation.Gamma'))
    if np.any(Gamma <= 0):
        raise ConfigError('adaptation.Gamma', Gamma_raw, 'must be > 0 (positive definite)')
    w = _number(_required(ad, 'w', 'adaptation.w'), 'adaptation.w', lo=0, lo_open=True)
    zeta_raw = ad.get('zeta', 0.0) if n_robots == 1 else _required(ad, 'zeta', 'adaptation.zeta')
    zeta = _number(zeta_raw, 'adaptation.zeta', lo=0)
    D_max = ad.get('D_max')
    l_const = ad.get('l_const')
    if D_max is not None and l_const is not None:
        raise ConfigError('adaptation.l_const', l_const,
                          'give either D_max (weights from distances, (4.16)) or l_const, '
                          'not both')
    if D_max is None and l_const is None:
        if n_robots > 1:
            raise ConfigError('adaptation', sorted(ad),
                              'a team needs D_max or l_const for the consensus weights')
        l_const = 0.0
    if D_max is not None:
        D_max = _number(D_max, 'adaptation.D_max', lo=0, lo_open=True)
    else:
        l_const = _number(l_const, 'adaptation.l_const', lo=0)
        D_max = math.inf
    a0 = ad.get('a_hat_init', 0.0)
    a_hat_init = np.full(basis.size, _number(a0, 'adaptation.a_hat_init', lo=0))
    raw['adaptation'] = {'gamma': gamma, 'Gamma': Gamma.tolist() if isinstance(Gamma_raw, list)
                         else float(Gamma[0]), 'w': w, 'zeta': zeta,
                         'D_max': None if math.isinf(D_max) else D_max,
                         'l_const': None if not math.isinf(D_max) else l_const,
                         'a_hat_init': float(a0)}
    gains = Gains(K=K, W_s=W_s, W_n=W_n, gamma=gamma, Gamma=Gamma, w=w, zeta=zeta,
                  D_max=D_max, l_const=l_const if l_const is not None else 0.0,
                  waypoint_speed_ratio=ratio)

    ph = _mapping(d.get('phases', {}), 'phases', _PHASE_KEYS)
    learning_laps = _integer(ph.get('learning_laps', 1), 'phases.learning_laps', lo=0, hi=100)
    shaping_steps = _integer(ph.get('shaping_steps', 1000), 'phases.shaping_steps', lo=0)
    shaping_every = _integer(ph.get('shaping_every', 1), 'phases.shaping_every', lo=1, hi=1000)
    if shaping_every > 1 and K * dt >= 1.0:
        # core.engine.held_cell_block: each held step is a descent step of the held cells'
        # quadratic only if it is a damped Jacobi step, K dt < 1.
        raise ConfigError('phases.shaping_every', shaping_every,
                          f'needs gains.K * dt < 1 (K = {K:g}, dt = {dt:g})')
    raw['phases'] = {'learning_laps': learning_laps, 'shaping_steps': shaping_steps,
                     'shaping_every': shaping_every}

    fig = _mapping(d.get('figures', {}), 'figures', _FIG_KEYS)
    shaping_snaps = tuple(_int_list(fig.get('shaping_snapshots', [1, 15, 60, 200, 300, 1000]),
                                    'figures.shaping_snapshots', lo=0))
    learning_snaps = tuple(_int_list(fig.get('learning_snapshots', [1]),
                                     'figures.learning_snapshots', lo=0))
    raw['figures'] = {'shaping_snapshots': list(shaping_snaps),
                      'learning_snapshots': list(learning_snaps)}

    persistent = None
    if persist_raw is not None:
        persistent, raw['persistent'] = _parse_persistent(persist_raw, len(paths), region,
                                                          basis, a_true)
        speeds = persistent.v_max.copy()
    collision = None
    if d.get('collision') is not None:
        collision, raw['collision'] = _parse_collision(d['collision'], len(paths), speeds, dt)

    return Scenario(name=raw['name'], dt=dt, seed=seed, region=region, basis=basis,
                    a_true=a_true, resolution=resolution, gains=gains, paths=paths,
                    speeds=speeds, starts=starts, a_hat_init=a_hat_init,
                    learning_laps=learning_laps, shaping_steps=shaping_steps,
                    shaping_every=shaping_every, learning_snapshots=learning_snaps,
                    shaping_snapshots=shaping_snaps,
                    raw=raw, persistent=persistent, collision=collision)


def _parse_collision(spec, n_robots, top_speeds, dt):
    """Validate the ``collision`` section (SPEC §7)."""
    d = _mapping(spec, 'collision', _COLLISION_KEYS)
    radius = _per_robot(_required(d, 'robot_radius', 'collision.robot_radius'),
                        'collision.robot_radius', n_robots, lo=0, lo_open=True)
    safety = _per_robot(_required(d, 'safety_radius', 'collision.safety_radius'),
                        'collision.safety_radius', n_robots, lo=0, lo_open=True)
    small = np.flatnonzero(safety < radius)
    if small.size:
        raise ConfigError('collision.safety_radius', float(safety[small[0]]),
                          f'must be >= the robot radius ({float(radius[small[0]])})')
    # A robot must not jump over a safety disk in one step (tunnelling).
    step = top_speeds * dt
    jump = np.flatnonzero(step >= safety)
    if jump.size:
        r = int(jump[0])
        raise ConfigError('collision.safety_radius', float(safety[r]),
                          f'robot {r + 1} flies {step[r]:.4g} m per step (speed x dt), which '
                          'would tunnel through a safety disk: lower the speed or dt')
    policy = _string(d.get('policy', 'min_time'), 'collision.policy')
    if policy not in COLLISION_POLICIES:
        raise ConfigError('collision.policy', policy,
                          f'must be one of {", ".join(COLLISION_POLICIES)}')
    cont = _string(d.get('continue_cost', 'sum'), 'collision.continue_cost')
    if cont not in ('sum', 'max', 'min'):
        raise ConfigError('collision.continue_cost', cont, "must be 'sum', 'max' or 'min'")
    cfg = CollisionConfig(robot_radius=radius, safety_radius=safety, policy=policy,
                          continue_cost=cont)
    return cfg, {'robot_radius': radius.tolist(), 'safety_radius': safety.tolist(),
                 'policy': policy, 'continue_cost': cont}


def _per_robot(v, key, n, **limits):
    """Read a number or a list of ``n`` numbers (one per robot)."""
    if isinstance(v, list):
        if len(v) != n:
            raise ConfigError(key, v, f'must be a number or a list of {n} numbers (one per robot)')
        return np.array([_number(x, f'{key}[{i}]', **limits) for i, x in enumerate(v)])
    return np.full(n, _number(v, key, **limits))


def _parse_persistent(spec, n_robots, region, basis, a_true):
    """Validate the ``persistent`` section (SPEC §6)."""
    d = _mapping(spec, 'persistent', _PERSIST_KEYS)
    rho = _per_robot(_required(d, 'rho', 'persistent.rho'), 'persistent.rho', n_robots,
                     lo=0, lo_open=True)
    rho_consume = (rho if 'rho_consume' not in d else
                   _per_robot(d['rho_consume'], 'persistent.rho_consume', n_robots, lo=0,
                              lo_open=True))
    c = _per_robot(_required(d, 'c', 'persistent.c'), 'persistent.c', n_robots,
                   lo=0, lo_open=True)
    v_min = _per_robot(_required(d, 'v_min', 'persistent.v_min'), 'persistent.v_min', n_robots,
                       lo=0, lo_open=True)
    v_max = _per_robot(_required(d, 'v_max', 'persistent.v_max'), 'persistent.v_max', n_robots,
                       lo=0, lo_open=True)
    bad = np.flatnonzero(v_min >= v_max)
    if bad.size:
        raise ConfigError('persistent.v_min', float(v_min[bad[0]]),
                          f'must be < v_max ({float(v_max[bad[0]])}) (SPEEDLP §2.3)')
    pd = _mapping(_required(d, 'pois', 'persistent.pois'), 'persistent.pois', _POI_KEYS)
    if len(pd) != 1:
        raise ConfigError('persistent.pois', sorted(pd), "give exactly one of 'grid' or 'points'")
    if 'grid' in pd:
        nx, ny = _int_list(pd['grid'], 'persistent.pois.grid', length=2, lo=1,
                           hi=MAX_POI_SIDE)
        xmin, ymin, xmax, ymax = region.bounds
        xs = xmin + (np.arange(nx) + 0.5) * (xmax - xmin) / nx
        ys = ymin + (np.arange(ny) + 0.5) * (ymax - ymin) / ny
        gx, gy = np.meshgrid(xs, ys)
        pois = np.column_stack([gx.ravel(), gy.ravel()])
        pois = pois[region.contains(pois)]
        raw_pois = {'grid': [nx, ny]}
    else:
        pois = np.asarray(_number_array(pd['points'], 'persistent.pois.points',
                                        bound=MAX_COORDINATE), dtype=float)
        if pois.ndim != 2 or pois.shape[1] != 2:
            raise ConfigError('persistent.pois.points', pd['points'], 'must be a list of [x, y]')
        outside = np.flatnonzero(~region.contains(pois, tol=1e-9))
        if outside.size:
            raise ConfigError(f'persistent.pois.points[{outside[0]}]', pois[outside[0]].tolist(),
                              'points of interest must lie inside environment.region')
        raw_pois = {'points': pois.tolist()}
    phi = basis.evaluate(pois) @ a_true
    if not np.any(phi > 0):
        raise ConfigError('persistent.pois', raw_pois,
                          'no point of interest has phi > 0: there is nothing to sense')
    worst = float(phi.max())
    low = np.flatnonzero(c <= worst)
    if low.size:
        raise ConfigError('persistent.c', float(c[low[0]]),
                          f'must exceed phi at every point of interest (max phi = {worst:.4g}; '
                          'SPEC §6 requires c > phi)')
    tau_dwell = _number(d.get('tau_dwell', 0.009), 'persistent.tau_dwell', lo=0)
    every = _integer(d.get('profile_every', 1), 'persistent.profile_every', lo=1)
    smooth = d.get('smooth', False)
    switching = d.get('switching', True)
    guard = d.get('guard', True)
    shortest = d.get('shortest_period', False)
    for key, v in (('smooth', smooth), ('switching', switching), ('guard', guard),
                   ('shortest_period', shortest)):
        if not isinstance(v, bool):
            raise ConfigError(f'persistent.{key}', v, 'must be true or false')
    eps = _number(d.get('smooth_eps', 0.05), 'persistent.smooth_eps', lo=0, hi=1, hi_open=True)
    cfg = PersistentConfig(rho=rho, c=c, v_min=v_min, v_max=v_max, pois=pois,
                           tau_dwell=tau_dwell, profile_every=every, smooth=smooth,
                           smooth_eps=eps, switching=switching, guard=guard,
                           shortest_period=shortest, rho_consume=rho_consume)
    raw = {'rho': rho.tolist(), 'rho_consume': rho_consume.tolist(), 'c': c.tolist(),
           'v_min': v_min.tolist(),
           'v_max': v_max.tolist(), 'pois': raw_pois, 'tau_dwell': tau_dwell,
           'profile_every': every, 'smooth': smooth, 'smooth_eps': eps, 'switching': switching,
           'guard': guard, 'shortest_period': shortest}
    return cfg, raw


def _parse_robots(spec, seed, region, *, speed_required=True):
    """
    Expand the ``robots`` section: a list of robots, or a team template.

    With persistent sensing the speed profile sets the speed, so a ``speed`` there is
    refused rather than silently ignored.
    """
    if isinstance(spec, dict):
        team = _mapping(spec, 'robots', _TEAM_KEYS)
        count = _integer(_required(team, 'count', 'robots.count'), 'robots.count', lo=1, hi=200)
        speed = _speed(team, 'robots', speed_required)
        base = _path(_required(team, 'path', 'robots.path'), 'robots.path')
        jitter = _number(team.get('jitter', 0.0), 'robots.jitter', lo=0)
        rng = np.random.default_rng(seed)
        paths = []
        for r in range(count):
            p = base + (rng.normal(scale=jitter, size=base.shape) if jitter > 0 else 0.0)
            paths.append(region.project(p))
        if 'starts' in team:
            starts = _int_list(team['starts'], 'robots.starts', length=count, lo=0)
        else:
            # Spread the robots evenly along the (shared) path, as in fig. 4-5.
            starts = [int(r * len(base) // count) for r in range(count)]
        speeds = [speed] * count
        raw = {'count': count, 'jitter': jitter, 'starts': starts,
               'path': {'waypoints': base.tolist()}}
        if speed_required:
            raw['speed'] = speed
    elif isinstance(spec, list) and spec:
        paths, speeds, starts, raw_list = [], [], [], []
        for r, item in enumerate(spec):
            key = f'robots[{r}]'
            rd = _mapping(item, key, _ROBOT_KEYS)
            p = _path(_required(rd, 'path', f'{key}.path'), f'{key}.path')
            s = _speed(rd, key, speed_required)
            st = _integer(rd.get('start', 0), f'{key}.start', lo=0)
            paths.append(p)
            speeds.append(s)
            starts.append(st)
            raw_list.append({'path': {'waypoints': p.tolist()}, 'start': st})
            if speed_required:
                raw_list[-1]['speed'] = s
        raw = raw_list
    else:
        raise ConfigError('robots', spec,
                          'must be a non-empty list of robots or a team {count, speed, path}')
    for r, p in enumerate(paths):
        inside = region.contains(p, tol=1e-9)
        if not inside.all():
            i = int(np.flatnonzero(~inside)[0])
            raise ConfigError(f'robots[{r}].path[{i}]', p[i].tolist(),
                              'waypoints must lie inside environment.region')
        if starts[r] >= len(p):
            raise ConfigError(f'robots[{r}].start', starts[r],
                              f"must index one of the path's {len(p)} waypoints")
    return raw, paths, np.asarray(speeds, dtype=float), np.asarray(starts, dtype=np.int64)


def _speed(d, key, required):
    if not required:
        if 'speed' in d:
            raise ConfigError(f'{key}.speed', d['speed'],
                              'with persistent sensing the speed profile sets the speed: '
                              'give persistent.v_min and v_max instead')
        return float('nan')
    return _number(_required(d, 'speed', f'{key}.speed'), f'{key}.speed', lo=0, lo_open=True)


def _path(spec, key):
    d = _mapping(spec, key, _PATH_KEYS)
    if len(d) != 1:
        raise ConfigError(key, sorted(d), "give exactly one of 'waypoints' or 'zigzag'")
    if 'waypoints' in d:
        return validate_path(_number_array(d['waypoints'], f'{key}.waypoints',
                                           bound=MAX_COORDINATE), key=f'{key}.waypoints')
    z = _mapping(d['zigzag'], f'{key}.zigzag', _ZIGZAG_KEYS)
    box = _number_array(_required(z, 'box', f'{key}.zigzag.box'), f'{key}.zigzag.box',
                        bound=MAX_COORDINATE)
    n = _integer(_required(z, 'n', f'{key}.zigzag.n'), f'{key}.zigzag.n', lo=3,
                 hi=MAX_WAYPOINTS)
    rows = _integer(z.get('rows', 6), f'{key}.zigzag.rows', lo=2, hi=MAX_WAYPOINTS)
    return validate_path(zigzag(n, box, rows=rows, axis=z.get('axis', 'x'),
                                key=f'{key}.zigzag'), key=key)


# --- small typed readers; each names the dotted key of what it refuses -------------------

def _mapping(v, key, allowed):
    if not isinstance(v, dict):
        raise ConfigError(key, v, 'must be a mapping')
    for k in v:
        if k not in allowed:
            raise ConfigError(f'{key}.{k}' if key != 'scenario' else str(k), v[k],
                              f'unknown key (allowed: {", ".join(sorted(allowed))})')
    return v


def _required(d, k, key):
    if k not in d or d[k] is None:
        raise ConfigError(key, None, 'is required')
    return d[k]


def _string(v, key):
    if not isinstance(v, str):
        raise ConfigError(key, v, 'must be a string')
    return v


def _number(v, key, *, lo=None, hi=None, lo_open=False, hi_open=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(key, v, 'must be a number')
    try:
        v = float(v)
    except OverflowError:       # an integer beyond the float range (YAML reads any size)
        raise ConfigError(key, v, 'must be finite') from None
    if not math.isfinite(v):
        raise ConfigError(key, v, 'must be finite')
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise ConfigError(key, v, f'must be {">" if lo_open else ">="} {lo}')
    if hi is not None and (v > hi or (hi_open and v == hi)):
        raise ConfigError(key, v, f'must be {"<" if hi_open else "<="} {hi}')
    return v


def _length(v, key):
    """Read a length [m] in (0, MAX_LENGTH], at least MIN_LENGTH (its square must be normal)."""
    v = _number(v, key, lo=0, lo_open=True, hi=MAX_LENGTH)
    if v < MIN_LENGTH:
        raise ConfigError(key, v, f'must be >= {MIN_LENGTH} m')
    return v


def _integer(v, key, *, lo=None, hi=None):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        raise ConfigError(key, v, 'must be an integer')
    v = int(v)
    if lo is not None and v < lo:
        raise ConfigError(key, v, f'must be >= {lo}')
    if hi is not None and v > hi:
        raise ConfigError(key, v, f'must be <= {hi}')
    return v


def _int_list(v, key, *, length=None, lo=None, hi=None):
    if not isinstance(v, list):
        raise ConfigError(key, v, 'must be a list of integers')
    if length is not None and len(v) != length:
        raise ConfigError(key, v, f'must have {length} entries')
    return [_integer(x, f'{key}[{i}]', lo=lo, hi=hi) for i, x in enumerate(v)]


def _number_array(v, key, *, bound=None):
    """
    Read a non-empty list of numbers or of equally long lists of numbers.

    ``bound`` limits ``|x|`` (coordinates: see ``MAX_COORDINATE``).
    """
    if not isinstance(v, list) or not v:
        raise ConfigError(key, v, 'must be a non-empty list')
    lim = {} if bound is None else {'lo': -bound, 'hi': bound}
    nested = isinstance(v[0], list)
    out = []
    for i, x in enumerate(v):
        if isinstance(x, list) != nested or (nested and len(x) != len(v[0])):
            like = f'a list of {len(v[0])} numbers' if nested else 'a number'
            raise ConfigError(f'{key}[{i}]', x, f'must be {like}, like entry 0')
        if nested:
            out.append([_number(y, f'{key}[{i}][{j}]', **lim) for j, y in enumerate(x)])
        else:
            out.append(_number(x, f'{key}[{i}]', **lim))
    return out


def _weights_as_floats(mapping):
    """
    Return the ``weights`` mapping with integer values as floats (or refuse them).

    YAML reads integers of any size; beyond the float range they are not weights, and
    numpy cannot even test them for finiteness. Everything else is left to
    ``weights_from_mapping``.
    """
    if not isinstance(mapping, dict):
        return mapping
    out = {}
    for k, v in mapping.items():
        if isinstance(v, int) and not isinstance(v, bool):
            v = _number(v, f'environment.weights.{k}')
        out[k] = v
    return out


def _set_dotted(d, dotted, value):
    parts = dotted.split('.')
    cur = d
    for p in parts[:-1]:
        if not isinstance(cur.get(p), dict):
            cur[p] = {}
        cur = cur[p]
    cur[parts[-1]] = value


def _stem(path):
    import os
    return os.path.splitext(os.path.basename(str(path)))[0]
