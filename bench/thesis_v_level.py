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
Why V's level differs from the thesis (issue #20 item 1): V and its parts under each reading.

``V = H + (1/2) a_tilde^T Gamma^-1 a_tilde`` (2.25)/(4.19). The thesis's V after the
learning lap is 876 (ch. 2, fig. 2-6) where ours is 2.5, and it barely moves in path
shaping. This script computes, on ch. 2 (``config/ch2_single_ipc.yaml``), V and its
parts after learning under each candidate reading of the thesis, and prints them as
Markdown tables with the date and commit:

* (a) today's model (the engine as it runs);
* (b) the thesis's "7 x 7 grid per Voronoi region, summing contributions of the
  integrand" (p. 40) read without an area element: every cell moment, hence ``H``,
  ``M_i``, ``L_i`` and ``b``, times ``49 / |V_i|`` (from the engine's partition), and
  literally (``bench/reference_cells.py``'s 7 x 7 midpoint lattice over the cell's box,
  each kept point weighted 1); with a full path-shaping run under (b);
* (c) parameter space: what the thesis's V implies for ``||a_tilde||``, and the
  smallest field error any estimate that far from ``a`` can have;
* (d) persistent excitation: the rank and spectrum of ``Lambda`` (4.11) after the lap,
  and how many of its weakest directions would have to be unobservable to leave the
  thesis's ``a_tilde``;
* (e) the integration scheme (the engine's semi-implicit step, explicit Euler, the
  exact exponential of each step) and the gains ``gamma``, ``w``, ``Gamma``: the factor
  on ``gamma w`` the thesis's level needs, the ``(gamma, w)`` that meets both its V and
  its integral parameter error, and a path-shaping run with them;
* (f) the estimate frozen through path shaping (no adaptation once ``w = 0``);
* the same on zig-zag learning paths of 4 to 8 rows flown in the same time (the
  thesis's path has no coordinates in the text);

then ch. 3's learning lap for ``gamma`` from 1/100 to 100 times the stated one, and,
for every chapter, ``H`` on the initial paths under today's model and under (b)
against the thesis's V after learning (paths do not move while learning, and
``a_tilde`` enters V as a square, so reading (b) needs ``H_b <= V``). Usage::

    python bench/thesis_v_level.py [--no-shaping] [--markdown FILE]

The tables are pasted verbatim in ``docs/thesis.md`` ("Why V's level differs").
"""

import argparse
import copy
import os
import sys

import numpy as np

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(_HERE))     # run from a checkout, package not installed
sys.path.insert(0, _HERE)

from infopath_ros.core.engine import adaptation_step, Team  # noqa: E402,I100
from infopath_ros.core.partition import QuadratureGrid  # noqa: E402
from infopath_ros.core.rules import learning_done, locational_cost  # noqa: E402
from infopath_ros.core.scenario import load_scenario, parse_scenario  # noqa: E402
from infopath_ros.core.voronoi import voronoi_polygons  # noqa: E402
from infopath_ros.resources import emit_table, provenance  # noqa: E402
from reference_cells import cell_points  # noqa: E402,I100

CONFIG = os.path.join(os.path.dirname(_HERE), 'config')

#: Points per Voronoi cell of the thesis's quadrature (section 2.5.1, p. 40).
CELL_POINTS = 49

#: The thesis's ch. 2 values, read off the figures' axis ticks (OCR of Soltero 2012).
THESIS_CH2 = {
    'V0_top': (8000.0, 'fig. 2-3, p. 41 (top tick of the V axis, learning)'),
    'V_after': (876.0, 'fig. 2-6, p. 43 (top tick of the V axis, shaping: 872 ... 876)'),
    'V_end': (872.0, 'fig. 2-6, p. 43 (bottom tick)'),
    'I_top': (40.0, 'fig. 2-2, p. 41 (top tick of the integral parameter error axis)'),
}

#: The tick under the top one on the V axis of fig. 2-3 (p. 41).
THESIS_V0_NEXT_TICK = 6000.0

#: Zig-zag rows of the learning-path variants (the shipped path has 6).
ROWS = (4, 5, 6, 7, 8)

#: The thesis's V over path shaping (the figure's top tick: its value after learning),
#: per chapter, with the V-axis top of the learning figure where the OCR keeps it.
THESIS_AFTER_LEARNING = {
    'ch2_single_ipc': (876.0, 'fig. 2-6, p. 43'),
    'ch3_single_pic': (46.0, 'fig. 3-6, p. 55'),
    'ch4_multi_ipc': (1.36e4, 'fig. 4-7, p. 73'),
    'ch5_multi_pic': (5400.0, 'fig. 5-6, p. 87'),
    'ch7_hardware': (3995.0, 'fig. 7-9, p. 115'),
}
THESIS_V0_TOP = {
    'ch2_single_ipc': (8000.0, 'fig. 2-3, p. 41'),
    'ch3_single_pic': (600.0, 'fig. 3-3, p. 53'),
}


# -- the learning lap ---------------------------------------------------------------------
def learning_lap(scenario):
    """
    Run the learning phase of ``scenario`` with the engine; record what the law saw.

    Returns
    -------
    team : Team
        After the lap.
    basis : (S, N, m) ndarray
        ``K(p_r)`` at every step (the measurement of (4.11)-(4.12)).
    weight : (S, N) ndarray
        ``w_r`` of every step.
    V0 : float
        V before the first step.

    """
    from infopath_ros.core.rules import learning_weight
    team = Team(scenario)
    V0 = team.metrics().V
    basis, weight = [], []
    while not learning_done(team.laps, scenario.learning_laps):
        basis.append(scenario.basis.evaluate(team.robot_pos))
        weight.append(learning_weight(team.laps, w=scenario.gains.w,
                                      learning_laps=scenario.learning_laps))
        team.step(shaping=False)
    return team, np.array(basis), np.array(weight), V0


def replay(basis, weight, a, *, dt, gamma, Gamma, scheme='semi'):
    """
    Integrate one robot's learning-phase adaptation law again from ``a_hat = 0``.

    In learning ``u = 0``, so ``b = 0`` and (2.22)-(2.23) read ``d a_hat/dt = Gamma
    (-gamma (Lambda a_hat - lambda))`` projected onto ``a_hat >= 0``, with ``Lambda``,
    ``lambda`` of (2.18)-(2.19) and the integral parameter error (SPEC §5) accumulated
    as ``core.rules.measurement_update`` does. ``scheme``: ``'semi'`` the engine's
    ``adaptation_step``; ``'explicit'`` explicit Euler; ``'exact'`` the exact solution
    of each step with ``Lambda`` held (noiseless data: ``lambda = Lambda a``, so
    ``a_tilde <- Gamma^1/2 expm(-dt gamma Gamma^1/2 Lambda Gamma^1/2) Gamma^-1/2 a_tilde``),
    then the projection.

    Returns
    -------
    a_hat : (m,) ndarray
    Lam : (m, m) ndarray
    param_err : float

    """
    m = len(a)
    g = np.asarray(Gamma, dtype=float) * np.ones(m)
    sq = np.sqrt(g)
    a_hat, Lam, lam, err = np.zeros(m), np.zeros((m, m)), np.zeros(m), 0.0
    for k, w in zip(basis, weight):
        phi = k @ a
        err += dt * w * (k @ a_hat - phi) ** 2
        Lam = Lam + dt * w * np.outer(k, k)
        lam = lam + dt * w * k * phi
        if scheme == 'semi':
            a_hat = adaptation_step(a_hat[None], Lam[None], lam[None], np.zeros((1, m)),
                                    np.zeros((1, m)), np.zeros(1), dt=dt, gamma=gamma,
                                    Gamma=g, zeta=0.0)[0]
        elif scheme == 'explicit':
            a_hat = np.maximum(a_hat - dt * g * gamma * (Lam @ a_hat - lam), 0.0)
        elif scheme == 'exact':
            ev, vec = np.linalg.eigh(sq[:, None] * Lam * sq[None, :])
            prop = (vec * np.exp(-dt * gamma * ev)) @ vec.T
            a_hat = np.maximum(a + sq * (prop @ ((a_hat - a) / sq)), 0.0)
        else:
            raise ValueError(f'scheme: expected semi, explicit or exact, got {scheme!r}')
    return a_hat, Lam, err


def half_norm(a_tilde, Gamma):
    """Return ``(1/2) a_tilde^T Gamma^-1 a_tilde`` (diagonal ``Gamma``)."""
    return 0.5 * float((np.asarray(a_tilde) ** 2 / Gamma).sum())


def gram(scenario):
    """Return ``G = INT_Q K K^T dq`` on the scenario's quadrature grid."""
    grid = QuadratureGrid.from_region(scenario.region, scenario.resolution)
    k = scenario.basis.evaluate(grid.points)
    return (k * grid.weights[:, None]).T @ k


def field_error(G, a_tilde, a):
    """Return the relative L2 error of ``K^T a_hat`` over Q: ``sqrt(a~ G a~ / a G a)``."""
    return float(np.sqrt(a_tilde @ G @ a_tilde / (a @ G @ a)))


# -- reading (b): the 7 x 7 sum without an area element -----------------------------------
def cell_scale(area):
    """Return ``49 / |V_i|`` per cell (0 for an empty cell, which holds no points)."""
    area = np.asarray(area, dtype=float)
    return np.divide(CELL_POINTS, area, out=np.zeros_like(area), where=area > 0)


class ScaledPartition:
    """
    A ``GridPartition`` whose moments are summed as the thesis may have: 49 points, no area.

    ``INT_{V_i} f ~= sum of 49 samples = (49 / |V_i|) INT_{V_i} f``: every moment of cell
    ``i`` (``km``, ``kl``, ``kq``) times ``49 / |V_i|``, so ``H``, ``M_i``, ``L_i`` and
    ``b`` are those of reading (b). ``update`` moves the sites of the wrapped partition.
    """

    def __init__(self, partition):
        self._part = partition

    def update(self, positions):
        """Move the sites (``GridPartition.update``)."""
        self._part.update(positions)

    @property
    def area(self):
        """The cell areas (unscaled)."""
        return self._part.area

    @property
    def km(self):
        """``(49 / |V_i|) INT_{V_i} K``."""
        return cell_scale(self._part.area)[:, None] * self._part.km

    @property
    def kl(self):
        """``(49 / |V_i|) INT_{V_i} q K^T``."""
        return cell_scale(self._part.area)[:, None, None] * self._part.kl

    @property
    def kq(self):
        """``(49 / |V_i|) INT_{V_i} |q|^2 K``."""
        return cell_scale(self._part.area)[:, None] * self._part.kq


def literal_cost(team, a):
    """
    Return ``H`` with the thesis's quadrature read literally: 7 x 7 lattice, weight 1.

    Exact clipped cells, per cell the 7 x 7 midpoint lattice over its bounding box with
    the points inside kept (``reference_cells.cell_points``), each contributing its
    integrand ``(W_s / 2) ||q - p_i||^2 phi(q)`` with weight 1; plus the path term.
    Independent of the engine's partition.
    """
    sc, g, p = team.scenario, team.gains, team.waypoints
    sensing = 0.0
    for i, poly in enumerate(voronoi_polygons(p, sc.region)):
        if len(poly) < 3:
            continue
        q, _ = cell_points(poly)
        sensing += float((((q - p[i]) ** 2).sum(axis=1) * (sc.basis.evaluate(q) @ a)).sum())
    return 0.5 * g.W_s * sensing + 0.5 * g.W_n * float(((p[team.nxt] - p) ** 2).sum())


def cost_parts(team, a, partition=None):
    """Return ``(H, sensing, path)`` of the team's waypoints (4.2) on ``partition``."""
    part = partition or team.partition
    g, p = team.gains, team.waypoints
    H = locational_cost(part.kq, part.kl, part.km, p, p[team.nxt], a, W_s=g.W_s, W_n=g.W_n)
    path = 0.5 * g.W_n * float(((p[team.nxt] - p) ** 2).sum())
    return H, H - path, path


# -- runs ---------------------------------------------------------------------------------
def shaping_run(scenario, *, scaled=False, frozen=False):
    """
    Run the learning lap and the path shaping of ``scenario``; return V's summary.

    ``scaled``: the engine's partition replaced by :class:`ScaledPartition` (reading (b):
    ``H``, the control law's ``M_hat``, ``L_hat`` and ``b`` all from the 49-point sums).
    ``frozen``: the estimate held at its value after learning through shaping (no
    adaptation at all once ``w = 0``; the thesis's law (2.22) keeps
    ``gamma (Lambda a_hat - lambda)`` and ``b``).

    Returns
    -------
    dict
        ``V_after`` (after learning), ``V_end``, ``drop`` (fraction of ``V_after``),
        ``rise`` (largest one-step rise of V in shaping), ``H_after``, ``H_end``,
        ``half_after``.

    """
    team = Team(scenario)
    if scaled:
        team.partition = ScaledPartition(team.partition)
        team._refresh_cells()
    while not learning_done(team.laps, scenario.learning_laps):
        team.step(shaping=False)
    m = team.metrics()
    held = team.a_hat.copy()
    V = [m.V]
    out = {'V_after': m.V, 'H_after': m.H, 'half_after': m.V - m.H}
    for _ in range(scenario.shaping_steps):
        m = team.step(shaping=True)
        if frozen:
            team.a_hat = held.copy()
            team._refresh_cells()
            m = team.metrics()
        V.append(m.V)
    out.update(V_end=V[-1], H_end=m.H, drop=(V[0] - V[-1]) / V[0],
               rise=float(np.max(np.diff(V))))
    return out


def solve_product(basis, weight, a, target, *, dt, gamma, Gamma):
    """
    Return the factor ``s`` on ``gamma w`` that leaves ``(1/2)|a_tilde|^2 = target``.

    After the lap ``a_tilde`` depends on ``gamma`` and ``w`` only through their product
    (``Lambda``, ``lambda`` are linear in ``w``): bisection on ``log s`` with the
    engine's step.
    """
    def half(s):
        a_hat, _, _ = replay(basis, weight * s, a, dt=dt, gamma=gamma, Gamma=Gamma)
        return half_norm(a_hat - a, Gamma)

    lo, hi = -8.0, 0.0                  # log10 s: half(1e-8) ~ |a|^2/2, half(1) ~ 0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if half(10 ** mid) > target else (lo, mid)
    return 10 ** (0.5 * (lo + hi))


def weakest_directions(Lam, a, target):
    """
    Return how many of ``Lambda``'s weakest eigenvectors must hold ``a`` for ``target``.

    ``(1/2)|P_k a|^2`` with ``P_k`` the projector on the ``k`` eigenvectors of smallest
    eigenvalue is what remains of ``a_tilde(0) = -a`` if the estimate converged only in
    the other directions; the smallest ``k`` with ``(1/2)|P_k a|^2 >= target`` (``m + 1``
    if none).
    """
    _, vec = np.linalg.eigh(Lam)
    part = 0.5 * np.cumsum((vec.T @ a) ** 2)
    hit = np.flatnonzero(part >= target)
    return int(hit[0]) + 1 if hit.size else len(a) + 1


# -- ch. 2 -------------------------------------------------------------------------------
def ch2_scenario(rows=None, overrides=None):
    """
    Return the ch. 2 scenario, optionally on a zig-zag of ``rows`` rows.

    With ``rows`` the speed is set so that the lap takes as long as the shipped one
    (165 steps), so only the shape of the learning path changes.
    """
    path = os.path.join(CONFIG, 'ch2_single_ipc.yaml')
    if rows is None:
        return load_scenario(path, overrides=overrides)
    import yaml
    with open(path, encoding='utf-8') as fh:
        data = yaml.safe_load(fh)
    base = parse_scenario(copy.deepcopy(data))
    robot = data['robots'][0]
    robot['path']['zigzag']['rows'] = int(rows)
    shape = parse_scenario(copy.deepcopy(data)).paths[0]
    length = float(np.linalg.norm(np.roll(shape, -1, axis=0) - shape, axis=1).sum())
    p0 = base.paths[0]
    length0 = float(np.linalg.norm(np.roll(p0, -1, axis=0) - p0, axis=1).sum())
    robot['speed'] = float(base.speeds[0]) * length / length0
    for key, value in (overrides or {}).items():
        *parents, leaf = key.split('.')
        node = data
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return parse_scenario(data)


def gamma_sweep(basis, weight, a, *, dt, gamma, Gamma, factors):
    """
    Return ``I`` and ``(1/2)|a_tilde|^2`` after the lap for ``gamma`` times each factor.

    ``w`` stays as stated; both schemes ``'semi'`` (the engine's) and ``'exact'``.

    Returns
    -------
    dict
        scheme -> ``(I, half)``, two ``(len(factors),)`` arrays.

    """
    out = {}
    for scheme in ('semi', 'exact'):
        I, half = [], []
        for f in factors:
            a_hat, _, err = replay(basis, weight, a, dt=dt, gamma=gamma * f, Gamma=Gamma,
                                   scheme=scheme)
            I.append(err)
            half.append(half_norm(a_hat - a, Gamma))
        out[scheme] = (np.array(I), np.array(half))
    return out


def ch2_numbers(shaping=True):
    """
    Compute every reading on ch. 2.

    Returns
    -------
    dict
        The numbers the tables show (see :func:`ch2_lines`).

    """
    sc = ch2_scenario()
    g, a, dt = sc.gains, sc.a_true, sc.dt
    team, basis, weight, V0 = learning_lap(sc)
    b1, w1 = basis[:, 0], weight[:, 0]
    G = gram(sc)
    d = {'steps': len(basis), 'dt': dt, 'gamma': g.gamma, 'w': g.w,
         'Gamma': float(g.Gamma.mean()), 'V0': V0, 'a_norm': float(np.linalg.norm(a)),
         'half_a': half_norm(a, g.Gamma), 'shaping_steps': sc.shaping_steps}
    d['H'], d['sensing'], d['path'] = cost_parts(team, a)
    a_t = team.a_hat[0] - a
    d['half'], d['a_tilde'] = half_norm(a_t, g.Gamma), float(np.linalg.norm(a_t))
    d['I'] = float(team.param_err[0])
    d['field'] = field_error(G, a_t, a)
    Lam = team.Lam[0]
    d['eig'] = np.linalg.eigvalsh(Lam)
    d['rank'] = int(np.linalg.matrix_rank(Lam))
    d['schemes'] = {}
    for s in ('semi', 'explicit', 'exact'):
        a_hat, _, err = replay(b1, w1, a, dt=dt, gamma=g.gamma, Gamma=g.Gamma, scheme=s)
        d['schemes'][s] = {'half': half_norm(a_hat - a, g.Gamma),
                           'a_tilde': float(np.linalg.norm(a_hat - a)), 'I': err,
                           'a_hat': a_hat}

    th = {k: v[0] for k, v in THESIS_CH2.items()}
    # Bounds that need no model of H: paths are fixed in learning, V = H + half >= H.
    d['H_max'] = th['V0_top'] - d['half_a']
    d['half_min'] = th['V_after'] - d['H_max']
    d['half_c'] = th['V_after'] - d['H']
    d['norm_c'] = float(np.sqrt(2 * d['half_c'] * d['Gamma']))
    G_min = float(np.linalg.eigvalsh(G)[0])
    d['field_c'] = float(np.sqrt(G_min * d['norm_c'] ** 2 / (a @ G @ a)))
    # A direction holds a_tilde through shaping (decay <= 1 - V_end / V_after) only if
    # exp(-2 gamma lambda T_s) >= V_end / V_after: the largest such lambda.
    T_s = sc.shaping_steps * dt
    d['lam_hold'] = -np.log(th['V_end'] / th['V_after']) / (2 * g.gamma * T_s)
    d['k_min'] = weakest_directions(Lam, a, d['half_min'])
    d['k_c'] = weakest_directions(Lam, a, d['half_c'])

    # (b): the 49-point sums, on the engine's partition and literally.
    d['H_b'], d['sensing_b'], _ = cost_parts(team, a, ScaledPartition(team.partition))
    d['H_lit'] = literal_cost(team, a)

    # (e): gamma alone (w as stated).
    factors = 10.0 ** np.linspace(-3, 4, 57)
    sweep = gamma_sweep(b1, w1, a, dt=dt, gamma=g.gamma, Gamma=g.Gamma, factors=factors)
    d['sweep'] = {}
    for scheme, (I, half) in sweep.items():
        big = np.flatnonzero(half >= d['half_min'])
        small = np.flatnonzero(I <= th['I_top'])
        d['sweep'][scheme] = {
            'monotone': bool(np.all(np.diff(I) <= 1e-9 * I[0])
                             and np.all(np.diff(half) <= 1e-9 * half[0])),
            'gamma_V': g.gamma * factors[big[-1]], 'I_at_gamma_V': float(I[big[-1]]),
            'gamma_I': g.gamma * factors[small[0]], 'half_at_gamma_I': float(half[small[0]])}
    # (e): gamma w scaled to the thesis's V (their product is what matters), then the
    # (gamma, w) pair that also meets its integral parameter error.
    s_need = solve_product(b1, w1, a, d['half_c'], dt=dt, gamma=g.gamma, Gamma=g.Gamma)
    a_s, _, I_s = replay(b1, w1 * s_need, a, dt=dt, gamma=g.gamma, Gamma=g.Gamma)
    f_s = I_s / (g.w * s_need)
    d['s_need'] = s_need
    d['I_gamma_only'] = g.w * f_s
    d['I_w_only'] = g.w * s_need * f_s
    d['w_pair'] = th['I_top'] / f_s
    d['gamma_pair'] = g.gamma * g.w * s_need / d['w_pair']
    d['field_pair'] = field_error(G, a_s - a, a)
    d['Gamma_range'] = (d['half_a'] / (th['V0_top'] - d['H']),
                        d['half_a'] / (THESIS_V0_NEXT_TICK - d['H']))

    # The learning path: other zig-zags flown in the same time.
    d['rows'] = {}
    for rows in ROWS:
        sc_r = ch2_scenario(rows)
        t_r, b_r, _, _ = learning_lap(sc_r)
        d['rows'][rows] = {
            'steps': len(b_r), 'H': cost_parts(t_r, a)[0],
            'H_b': cost_parts(t_r, a, ScaledPartition(t_r.partition))[0],
            'H_lit': literal_cost(t_r, a),
            'half': half_norm(t_r.a_hat[0] - a, g.Gamma), 'I': float(t_r.param_err[0]),
            'lam_min': float(np.linalg.eigvalsh(t_r.Lam[0])[0])}
        if shaping:
            d['rows'][rows]['run_b'] = shaping_run(sc_r, scaled=True)

    d['runs'] = {}
    if shaping:
        d['runs']['a'] = shaping_run(sc)
        d['runs']['b'] = shaping_run(sc, scaled=True)
        d['runs']['e'] = shaping_run(ch2_scenario(overrides={
            'adaptation.gamma': float(d['gamma_pair']), 'adaptation.w': float(d['w_pair'])}))
        d['runs']['f'] = shaping_run(ch2_scenario(overrides={
            'adaptation.gamma': float(d['gamma_pair']), 'adaptation.w': float(d['w_pair'])}),
            frozen=True)
        d['runs']['f_stated'] = shaping_run(sc, frozen=True)
    return d


def fmt(x, digits=4):
    """Format a number for the table (significant digits)."""
    return f'{x:.{digits}g}'


def ch2_lines(d):
    """Return the Markdown lines of the ch. 2 tables from :func:`ch2_numbers`."""
    th = {k: v[0] for k, v in THESIS_CH2.items()}
    cite = {k: v[1] for k, v in THESIS_CH2.items()}

    def drop(key):
        r = d['runs'].get(key) if isinstance(key, str) else key
        if r is None:
            return '(not run)'
        mono = 'non-increasing' if r['rise'] <= 1e-9 * abs(r['V_after']) else \
            f'rises by up to {r["rise"]:.2g}'
        return f'{100 * r["drop"]:.2f} % ({fmt(r["V_after"])} → {fmt(r["V_end"])}; {mono})'

    thesis_drop = 100 * (th['V_after'] - th['V_end']) / th['V_after']
    ev = d['eig']
    sw = d['sweep']
    lines = [
        '### Chapter 2: V after the learning lap under each reading',
        '',
        f'`config/ch2_single_ipc.yaml`: {d["steps"]} learning steps of {d["dt"]} s, then '
        f'{d["shaping_steps"]} shaping steps; gamma = {fmt(d["gamma"])}, w = {fmt(d["w"])}, '
        f'Gamma = {fmt(d["Gamma"])} I; (1/2) a^T Gamma^-1 a = {fmt(d["half_a"])}, \\|a\\| = '
        f'{fmt(d["a_norm"])}. V before learning: ours {fmt(d["V0"])}, thesis ≤ '
        f'{fmt(th["V0_top"])} ({cite["V0_top"]}).',
        '',
        '| reading | V after learning | H | (1/2) a~^T Gamma^-1 a~ (\\|a~\\|) '
        '| integral parameter error | V over shaping | verdict |',
        '|---|---|---|---|---|---|---|',
        f'| thesis | {fmt(th["V_after"])} ({cite["V_after"]}) | ≤ {fmt(d["H_max"])} if V0 ≤ '
        f'{fmt(th["V0_top"])} (paths fixed in learning) | ≥ {fmt(d["half_min"])} '
        f'(\\|a~\\| ≥ {fmt(np.sqrt(2 * d["half_min"]))}) if V0 ≤ {fmt(th["V0_top"])} '
        f'| ≤ {fmt(th["I_top"])} ({cite["I_top"]}) | falls ≤ {thesis_drop:.2f} %, '
        f'non-increasing ({cite["V_end"]}) | — |',
        f'| (a) today (semi-implicit step) | {fmt(d["H"] + d["half"])} | {fmt(d["H"])} '
        f'(sensing {fmt(d["sensing"])}, path {fmt(d["path"])}) | {d["half"]:.2e} '
        f'({d["a_tilde"]:.1e}) | {fmt(d["I"])} | {drop("a")} | differs: the estimate '
        f'converges, V = H |',
    ]
    for s, label in (('explicit', 'explicit Euler'), ('exact', 'exact exponential step')):
        x = d['schemes'][s]
        lines.append(f'| (a) {label} | {fmt(d["H"] + x["half"])} | {fmt(d["H"])} '
                     f'| {x["half"]:.2e} ({x["a_tilde"]:.1e}) | {fmt(x["I"])} | — '
                     f'| differs as (a): the scheme does not matter |')
    v0b = d['half_a'] + d['H_b']
    runs_b = [r['run_b'] for r in d['rows'].values() if 'run_b' in r]
    b_paths = ''
    if runs_b:
        drops = [100 * r['drop'] for r in runs_b]
        rising = sum(r['rise'] > 1e-9 * abs(r['V_after']) for r in runs_b)
        b_paths = (f'on the {len(runs_b)} paths below V falls {min(drops):.0f} … '
                   f'{max(drops):.0f} % in shaping and rises on {rising} of them; ')
    v0l = d['half_a'] + d['H_lit']
    lines += [
        f'| (b) 49/\\|V_i\\| per cell (engine partition) | {fmt(d["H_b"] + d["half"])} '
        f'| {fmt(d["H_b"])} (sensing {fmt(d["sensing_b"])}) | {d["half"]:.2e} '
        f'| {fmt(d["I"])} (learning has u = 0: unchanged) | {drop("b")} | differs: '
        f'{b_paths}H_b > {fmt(th["V_after"])} on this path although V ≥ H; V0 = '
        f'{fmt(v0b)} |',
        "| (b) literal: 7 x 7 lattice on the cell's box, weight 1 "
        f'| {fmt(d["H_lit"] + d["half"])} | {fmt(d["H_lit"])} | {d["half"]:.2e} '
        f'| {fmt(d["I"])} | — | differs: H_b > {fmt(th["V_after"])}; V0 = {fmt(v0l)} |',
        f'| (c) parameter space: the thesis\'s V with our H | {fmt(th["V_after"])} '
        f'| {fmt(d["H"])} | {fmt(d["half_c"])} (\\|a~\\| = {fmt(d["norm_c"])}) | — | — '
        f'| every estimate that far from a has a field error ≥ {100 * d["field_c"]:.0f} % '
        f'over Q (ours after learning: {100 * d["field"]:.1g} %) |',
        f'| (d) excitation: Lambda after the lap | — | — | rank {d["rank"]} of {len(ev)}, '
        f'eigenvalues {ev[0]:.2g} … {ev[-1]:.2g} s (dt gamma lambda_max = '
        f'{d["dt"] * d["gamma"] * ev[-1]:.2f}) | — | a direction keeps a~ through shaping '
        f'(≤ {thesis_drop:.2f} % decay of V) only if lambda ≤ {d["lam_hold"]:.2g} s '
        f'| differs: no such direction; to keep (1/2) a~^T a~ ≥ {fmt(d["half_min"])} the '
        f'estimate would have to learn nothing along the {d["k_min"]} weakest of '
        f'{len(ev)} directions ({d["k_c"]} for {fmt(d["half_c"])}) |',
    ]
    for scheme, label in (('semi', 'engine step'), ('exact', 'exact step')):
        x = sw[scheme]
        lines.append(
            f'| (e) gamma alone, w = {fmt(d["w"])} ({label}, gamma x 1e-3 … 1e4) | — | '
            f'{fmt(d["H"])} | ≥ {fmt(d["half_min"])} only for gamma ≤ {fmt(x["gamma_V"], 3)} '
            f'| ≤ {fmt(th["I_top"])} only for gamma ≥ {fmt(x["gamma_I"], 3)} (I = '
            f'{fmt(x["I_at_gamma_V"])} at gamma = {fmt(x["gamma_V"], 3)}; a~ part '
            f'{x["half_at_gamma_I"]:.2g} at gamma = {fmt(x["gamma_I"], 3)}) | — '
            f'| differs: no gamma meets both ({"both" if x["monotone"] else "not both"} '
            f'monotone in gamma) |')
    lines += [
        f'| (e) gamma w x {d["s_need"]:.3g}: w = {fmt(d["w"])}, gamma = '
        f'{fmt(d["gamma"] * d["s_need"])} | {fmt(th["V_after"])} | {fmt(d["H"])} '
        f'| {fmt(d["half_c"])} | {fmt(d["I_gamma_only"])} | — | differs: I '
        f'{d["I_gamma_only"] / th["I_top"]:.2g} x the thesis\'s |',
        f'| (e) gamma w x {d["s_need"]:.3g}: gamma = {fmt(d["gamma"])}, w = '
        f'{fmt(d["w"] * d["s_need"])} | {fmt(th["V_after"])} | {fmt(d["H"])} '
        f'| {fmt(d["half_c"])} | {fmt(d["I_w_only"])} | — | differs: I '
        f'{d["I_w_only"] / th["I_top"]:.2g} x the thesis\'s top tick |',
        f'| (e) gamma = {fmt(d["gamma_pair"])}, w = {fmt(d["w_pair"])} (both fitted) '
        f'| {fmt(th["V_after"])} | {fmt(d["H"])} | {fmt(d["half_c"])} | {fmt(th["I_top"])} '
        f'| {drop("e")} | differs: field error after learning '
        f'{100 * d["field_pair"]:.0f} %; gamma (Lambda a - lambda) stays on after w = 0 |',
        f'| (f) as the fitted (e), the estimate frozen in shaping | {fmt(th["V_after"])} '
        f'| {fmt(d["H"])} | {fmt(d["half_c"])} | {fmt(th["I_top"])} | {drop("f")} '
        "| the thesis's V, I and flat shaping, but not its gains (2000, 30), its "
        f'law (2.22) in shaping, nor a converged field ({100 * d["field_pair"]:.0f} %) |',
        f'| (f) stated gains, the estimate frozen in shaping | {fmt(d["H"] + d["half"])} '
        f'| {fmt(d["H"])} | {d["half"]:.2e} | {fmt(d["I"])} | {drop("f_stated")} '
        f'| differs as (a): nothing is left to freeze |',
        '',
        f'Gamma: with Gamma = g I, V0 = (1/2) a^T a / g + H lies between the top tick '
        f'{fmt(th["V0_top"])} and the one under it ({fmt(THESIS_V0_NEXT_TICK)}) only for g '
        f'in [{d["Gamma_range"][0]:.3f}, {d["Gamma_range"][1]:.3f}).',
        '',
        '#### The learning path: zig-zags of other row counts, flown in the same time',
        '',
        '| rows | learning steps | H today | H (b) 49/\\|V_i\\| | H (b) literal '
        '| (1/2) a~^T a~ after learning | integral parameter error | smallest eigenvalue '
        'of Lambda [s] | V over shaping under (b) |',
        '|---|---|---|---|---|---|---|---|---|',
    ]
    for rows, r in d['rows'].items():
        lines.append(f'| {rows} | {r["steps"]} | {fmt(r["H"])} | {fmt(r["H_b"])} '
                     f'| {fmt(r["H_lit"])} | {r["half"]:.2g} | {fmt(r["I"])} '
                     f'| {r["lam_min"]:.2g} | {drop(r.get("run_b"))} |')
    return lines


#: ch. 3's integral parameter error axis (fig. 3-2, p. 53): its top tick.
THESIS_CH3_I_TOP = (2.0, 'fig. 3-2, p. 53')

#: Factors on ch. 3's gamma for the sweep (each a full learning lap: the speed profile
#: the robot flies depends on its estimate, so the lap cannot be replayed).
CH3_FACTORS = tuple(10.0 ** np.linspace(-2, 2, 9))


def ch3_numbers(factors=CH3_FACTORS):
    """
    Return ch. 3's learning lap under the stated gains and with ``gamma`` times each factor.

    Returns
    -------
    dict
        ``target`` (the thesis's V after learning minus our ``H``), ``gamma``, ``w``,
        ``factors``, and per factor ``half``, ``I``; ``H``, ``rank``, ``lam_min`` of
        the stated gains (factor 1, which must be in ``factors``).

    """
    path = os.path.join(CONFIG, 'ch3_single_pic.yaml')
    sc = load_scenario(path)
    d = {'gamma': sc.gains.gamma, 'w': sc.gains.w, 'factors': list(factors),
         'half': [], 'I': []}
    for f in factors:
        sc_f = load_scenario(path, overrides={'adaptation.gamma': sc.gains.gamma * f})
        team, basis, _, _ = learning_lap(sc_f)
        d['half'].append(half_norm(team.a_hat[0] - sc.a_true, sc.gains.Gamma))
        d['I'].append(float(team.param_err[0]))
        if np.isclose(f, 1.0):
            d['steps'] = len(basis)
            d['H'] = team.cost()
            d['rank'] = int(np.linalg.matrix_rank(team.Lam[0]))
            d['lam_min'] = float(np.linalg.eigvalsh(team.Lam[0])[0])
    d['half'], d['I'] = np.array(d['half']), np.array(d['I'])
    d['target'] = THESIS_AFTER_LEARNING['ch3_single_pic'][0] - d['H']
    return d


def ch3_lines(d):
    """Return the Markdown lines of the ch. 3 sweep from :func:`ch3_numbers`."""
    I_top, I_cite = THESIS_CH3_I_TOP
    V_th, V_cite = THESIS_AFTER_LEARNING['ch3_single_pic']
    lines = [
        '### Chapter 3: gamma alone, w as stated (a full learning lap each)',
        '',
        f'`config/ch3_single_pic.yaml`: {d["steps"]} learning steps, gamma = '
        f'{fmt(d["gamma"])}, w = {fmt(d["w"])}; our H on the initial path {fmt(d["H"])}, so '
        "the thesis's V after learning, "
        f'{fmt(V_th)} ({V_cite}), needs (1/2) a~^T a~ = '
        f'{fmt(d["target"])}; its integral parameter error stays under {fmt(I_top)} '
        f'({I_cite}). Lambda after the stated lap: rank {d["rank"]} of 25, smallest '
        f'eigenvalue {d["lam_min"]:.2g} s.',
        '',
        '| gamma | (1/2) a~^T a~ after learning | integral parameter error | both the '
        "thesis's? |",
        '|---|---|---|---|',
    ]
    for f, half, I in zip(d['factors'], d['half'], d['I']):
        both = 'yes' if half >= d['target'] and I <= I_top else 'no'
        stated = ' (stated)' if np.isclose(f, 1.0) else ''
        lines.append(f'| {fmt(d["gamma"] * f, 3)}{stated} | {half:.3g} | {fmt(I)} | {both} |')
    return lines


def chapters():
    """Return the Markdown lines of ``H`` on every chapter's initial paths, (a) and (b)."""
    lines = [
        '### Every chapter: H on the initial paths (fixed while learning)',
        '',
        '| scenario | (1/2) sum_r a^T Gamma^-1 a | H today | H (b) 49/\\|V_i\\| '
        '| H (b) literal 7 x 7 | H (b), basis without 1/(2 pi sigma^2) '
        '| thesis V after learning | (b) possible (H_b ≤ V)? | thesis V0 axis top '
        '| V0 under (b) |',
        '|---|---|---|---|---|---|---|---|---|---|',
    ]
    for name in sorted(THESIS_AFTER_LEARNING):
        sc = load_scenario(os.path.join(CONFIG, f'{name}.yaml'))
        team = Team(sc)
        H, _, _ = cost_parts(team, sc.a_true)
        H_b, sens_b, path = cost_parts(team, sc.a_true, ScaledPartition(team.partition))
        H_lit = literal_cost(team, sc.a_true)
        # K is linear in its constant: without it, the sensing part times 2 pi sigma^2.
        H_raw = path + sens_b / sc.basis.norm
        half = sc.n_robots * half_norm(sc.a_true, sc.gains.Gamma)
        V_th, cite = THESIS_AFTER_LEARNING[name]
        H_low = min(H_b, H_lit, H_raw)
        ok = 'yes' if H_low <= V_th else 'no'
        top = THESIS_V0_TOP.get(name)
        top_s = f'{fmt(top[0])} ({top[1]})' if top else '(OCR unreadable)'
        v0 = half + H_low
        v0_s = f'{fmt(v0)}' + ((' > top' if v0 > top[0] else ' ≤ top') if top else '')
        lines.append(f'| {name} | {fmt(half)} | {fmt(H)} | {fmt(H_b)} | {fmt(H_lit)} '
                     f'| {fmt(H_raw)} | {fmt(V_th)} ({cite}) | {ok} | {top_s} | {v0_s} |')
    return lines


def main(argv=None):
    """Print the tables (and append them to ``--markdown``)."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--no-shaping', action='store_true',
                    help='skip the ch. 2 path-shaping runs (about 80 s)')
    ap.add_argument('--markdown', help='append the tables to this file')
    args = ap.parse_args(argv)
    lines = (ch2_lines(ch2_numbers(shaping=not args.no_shaping)) + ['']
             + ch3_lines(ch3_numbers()) + [''] + chapters())
    p = provenance()
    text = '\n'.join(lines) + (f'\n\n(generated by bench/thesis_v_level.py, {p["date"]}, '
                               f'commit {p["commit"]})\n')
    emit_table(text, args.markdown)
    return 0


if __name__ == '__main__':
    sys.exit(main())
