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
Tests of the informative-path engine against what the thesis proves (Theorems 1-3).

Tolerance for "V non-increasing": V is evaluated on the same quadrature grid, with the
same nearest-waypoint labels, that the controller integrates over, so the quadrature
error is common to both and cancels out of the monotonicity; what remains is float
round-off of sums of ~1e5 terms, hence ``dV <= 1e-10 * max|V|``. Discrete time is not
given slack: with ``K dt <= 1`` every step is a damped Jacobi step on a quadratic whose
Hessian is bounded by twice its diagonal, which cannot increase H (docs/numerics.md).
"""

import math
import os

from infopath_ros.core.engine import (
    adaptation_b, adaptation_step, cell_masses, consensus_weights, held_cell_block, Team,
    waypoint_control)
from infopath_ros.core.errors import ConfigError
from infopath_ros.core.paths import (advance_along, path_length, trailing_mean_offset_bound,
                                     zigzag)
from infopath_ros.core.rules import cap_waypoint_speed
from infopath_ros.core.scenario import load_scenario, parse_scenario
from infopath_ros.sim.runner import run
import numpy as np
import pytest

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')
V_TOL = 1e-10


def random_scenario(seed, *, steps=150, resolution=64):
    rng = np.random.default_rng(seed)
    n_robots = int(rng.integers(1, 4))
    idx = rng.choice(25, size=5, replace=False) + 1
    return parse_scenario({
        'name': f'random{seed}', 'seed': seed,
        'environment': {'basis': {'grid': [5, 5], 'sigma': 0.4, 'rho_trunc': 0.2},
                        'weights': {int(i): float(rng.uniform(20, 90)) for i in idx}},
        'quadrature': {'resolution': resolution},
        'controller': {'K': float(rng.uniform(30, 95)), 'W_s': float(rng.uniform(50, 500)),
                       'W_n': float(rng.uniform(2, 50))},
        'adaptation': {'gamma': 2000.0, 'w': float(rng.uniform(3, 30)), 'zeta': 10.0,
                       'l_const': 1.0},
        'phases': {'shaping_steps': steps},
        'robots': {'count': n_robots, 'speed': 4.0, 'jitter': 0.01,
                   'path': {'zigzag': {'n': int(rng.integers(15, 40)),
                                       'box': [[0.05, 0.05], [0.95, 0.95]], 'rows': 6}}},
    })


@pytest.fixture(scope='module')
def ch2():
    return run(load_scenario(os.path.join(CONFIG, 'ch2_single_ipc.yaml')), quiet=True,
               figures=False)


@pytest.fixture(scope='module')
def ch4():
    sc = load_scenario(os.path.join(CONFIG, 'ch4_multi_ipc.yaml'),
                       overrides={'quadrature.resolution': 128, 'phases.shaping_steps': 400})
    return run(sc, quiet=True, figures=False)


@pytest.fixture(scope='module', params=[0, 1, 2])
def randomized(request):
    return run(random_scenario(request.param), quiet=True, figures=False)


def _phase(summary, phase, key):
    return np.array([r[key] for r in summary['history'] if r['phase'] == phase])


def _assert_v_non_increasing(summary):
    V = np.array([r['V'] for r in summary['history']])
    dv = np.diff(V)
    assert dv.max() <= V_TOL * np.abs(V).max(), f'V rose by {dv.max():.3g} at step {dv.argmax()}'
    # and it really decreases in both phases (not a flat line that passes trivially)
    learn, shape = _phase(summary, 'learning', 'V'), _phase(summary, 'shaping', 'V')
    assert learn[-1] < 0.5 * learn[0]
    assert shape[-1] < learn[-1]


def test_v_non_increasing_ch2(ch2):
    _assert_v_non_increasing(ch2)


def test_v_non_increasing_ch4(ch4):
    _assert_v_non_increasing(ch4)


def test_v_non_increasing_randomized(randomized):
    _assert_v_non_increasing(randomized)


@pytest.mark.parametrize('name', ['ch4_6_1_wn_case1', 'ch4_6_2_initial_case2'])
def test_v_non_increasing_other_thesis_scenarios(name):
    sc = load_scenario(os.path.join(CONFIG, f'{name}.yaml'),
                       overrides={'phases.shaping_steps': 200, 'quadrature.resolution': 96})
    _assert_v_non_increasing(run(sc, quiet=True, figures=False))


def test_estimate_converges_over_swept_area(ch2, ch4, randomized):
    """Theorem 1/3 (ii): phi_hat -> phi where the robots sampled (relative L2 error)."""
    # ch2 learns to 2e-6 in its lap; ch4 (w = 10, a tenth of the data weight per robot)
    # to about 1 % in its lap, then on down (2e-4 after 400 shaping steps, 3e-8 after
    # the scenario's 1360) as the adaptation goes on with the data it has.
    assert max(ch2['field_error_after_learning']['swept_area']) < 1e-4
    assert max(ch2['field_error_final']['swept_area']) < 1e-4
    assert max(ch4['field_error_after_learning']['swept_area']) < 0.02
    assert max(ch4['field_error_final']['swept_area']) < 0.05 * max(
        ch4['field_error_after_learning']['swept_area'])
    pe = _phase(randomized, 'learning', 'param_error_integral')
    assert np.all(np.diff(pe) >= -1e-12)          # an integral of squares: non-decreasing
    err = randomized['field_error_after_learning']['swept_area']
    assert max(err) < 0.1, err       # one lap with w as low as 3: 7 % at worst seen
    assert max(randomized['field_error_final']['swept_area']) <= max(err) + 1e-12


def test_integral_parameter_error_reaches_a_limit(ch2):
    """Theorem 1 (ii): the integrand -> 0, so the integral levels off within the lap."""
    pe = _phase(ch2, 'learning', 'param_error_integral')
    assert pe[-1] > 0
    assert pe[-1] - pe[-20] < 1e-6 * pe[-1]


def test_consensus_error_goes_to_zero(ch4, randomized):
    """Theorem 3 (iii)."""
    c = np.array([r['consensus_error'] for r in ch4['history']])
    assert c.max() > 1.0
    assert c[-1] < 1e-3 * c.max()
    c = np.array([r['consensus_error'] for r in randomized['history']])
    if c.max() > 0:
        assert c[-1] < 1e-2 * c.max()


def test_mean_waypoint_error_goes_to_zero(ch2, ch4):
    """Theorem 1/3 (i): ||M_hat e_hat + alpha|| -> 0 during path shaping."""
    for s in (ch2, ch4):
        est = _phase(s, 'shaping', 'mean_waypoint_error_est')
        true = _phase(s, 'shaping', 'mean_waypoint_error_true')
        assert est[-1] < 0.01 * est[0]
        assert true[-1] < 0.01 * true[0]


def _dynamic_fraction(sc, path):
    return float(np.mean(sc.basis.evaluate(path) @ sc.a_true > 0))


def test_final_paths_visit_dynamic_and_avoid_static_regions(ch2):
    """
    Figs. 2-7/4-10: the final path goes through every dynamic region and avoids the rest.

    Criterion: (a) at least 95 % of the final waypoints lie where phi > 0 (up from the
    initial zig-zag's share), and (b) every basis function with a(j) > 0 has a waypoint
    within rho_trunc of its centre.
    """
    sc = load_scenario(os.path.join(CONFIG, 'ch2_single_ipc.yaml'))
    final = np.array(ch2['robots'][0]['final_path'])
    initial = np.array(ch2['robots'][0]['initial_path'])
    assert _dynamic_fraction(sc, initial) < 0.4
    assert _dynamic_fraction(sc, final) >= 0.95
    for j in np.flatnonzero(sc.a_true > 0):
        d = np.linalg.norm(final - sc.basis.centres[j], axis=1).min()
        assert d < sc.basis.rho_trunc, f'basis {j + 1} not visited ({d:.3f} m away)'


def test_wn_study_static_regions_avoided():
    """
    4.6.1: both robots' paths move onto the two dynamic strips (figs. 4-10/4-11).

    A closed path has to cross the static band between the strips, so the criterion is
    relative: the share of waypoints where phi > 0 rises from under a half to over
    three quarters.
    """
    sc = load_scenario(os.path.join(CONFIG, 'ch4_6_1_wn_case2.yaml'),
                       overrides={'phases.shaping_steps': 500, 'quadrature.resolution': 96})
    s = run(sc, quiet=True, figures=False)
    for r in s['robots']:
        assert _dynamic_fraction(sc, np.array(r['initial_path'])) < 0.5
        assert _dynamic_fraction(sc, np.array(r['final_path'])) > 0.75


# --- the pieces, against independent computations ------------------------------------

def _brute_labels(points, sites):
    d = ((points[:, None, :] - sites[None, :, :]) ** 2).sum(axis=2)
    return np.argmin(d, axis=1)


def test_cost_and_b_match_brute_force_quadrature():
    """H (4.2) and b (4.14) from the cell moments equal direct sums over the grid."""
    sc = random_scenario(4, resolution=48)
    team = Team(sc)
    rng = np.random.default_rng(4)
    team.waypoints = sc.region.project(team.waypoints + rng.normal(scale=0.03,
                                                                   size=team.waypoints.shape))
    team.partition.update(team.waypoints)
    pts, wts = team.grid.points, team.grid.weights
    lab = _brute_labels(pts, team.waypoints)
    phi = team.true_field(pts)
    p = team.waypoints
    h_sense = 0.5 * sc.gains.W_s * np.sum(wts * ((pts - p[lab]) ** 2).sum(axis=1) * phi)
    h_path = 0.5 * sc.gains.W_n * np.sum((p[team.nxt] - p) ** 2)
    assert team.cost() == pytest.approx(h_sense + h_path, rel=1e-10)
    u = rng.normal(size=p.shape)
    b = adaptation_b(team.partition.km, team.partition.kl, p, u, sc.gains.W_s, team.offsets)
    kq = team.basis.evaluate(pts)
    proj = ((pts - p[lab]) * u[lab]).sum(axis=1) * wts
    ref = np.zeros_like(b)
    for r in range(team.n_robots):
        sel = team.robot_of[lab] == r
        ref[r] = sc.gains.W_s * kq[sel].T @ proj[sel]
    np.testing.assert_allclose(b, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    M, L = cell_masses(team.partition.km, team.partition.kl, sc.a_true, sc.gains.W_s)
    np.testing.assert_allclose(M, sc.gains.W_s * np.bincount(lab, wts * phi, len(p)), rtol=1e-9)


def test_control_law_is_zero_at_an_informative_path_fixed_point():
    """u_i = 0 exactly when M e + alpha = 0 (2.17), and u points along it otherwise."""
    rng = np.random.default_rng(0)
    p = rng.random((6, 2))
    prev, nxt = np.roll(p, 1, axis=0), np.roll(p, -1, axis=0)
    M = rng.uniform(0.5, 2.0, 6)
    alpha = 5.0 * (nxt + prev - 2 * p)
    L = M[:, None] * p - alpha                 # so M e + alpha = 0
    u, err = waypoint_control(p, prev, nxt, M, L, K=50, W_n=5.0)
    np.testing.assert_allclose(u, 0, atol=1e-12)
    L2 = L + rng.normal(size=L.shape)
    u, err = waypoint_control(p, prev, nxt, M, L2, K=50, W_n=5.0)
    np.testing.assert_allclose(u, 50 * err / (M + 10.0)[:, None])


def test_adaptation_step_is_stable_for_any_dt_and_keeps_a_hat_non_negative():
    """SPEC §4 note: dt gamma lambda_max >> 2 must not blow up; a_tilde never grows."""
    rng = np.random.default_rng(1)
    m = 6
    a = rng.uniform(0, 50, m)
    a[2] = 0.0
    X = rng.random((40, m))
    Lam = (X.T @ X)[None] * 10.0
    lam = (Lam[0] @ a)[None]
    ahat = np.zeros((1, m))
    for dt in (1e-3, 1e-2, 1.0):
        assert dt * 2000 * np.linalg.eigvalsh(Lam[0]).max() > 2   # explicit Euler would diverge
        x = ahat.copy()
        norms = [np.linalg.norm(x - a)]
        for _ in range(50):
            x = adaptation_step(x, Lam, lam, np.zeros((1, m)), np.zeros((1, m)), np.zeros(1),
                                dt=dt, gamma=2000.0, Gamma=np.ones(m), zeta=0.0)
            assert np.all(x >= 0)
            norms.append(np.linalg.norm(x - a))
        assert np.all(np.diff(norms) <= 1e-9)
        np.testing.assert_allclose(x[0], a, atol=1e-6 * a.max())


def test_adaptation_step_matches_exact_linear_solution():
    """With a_hat > 0 throughout, the step is backward Euler of d a/dt = -gamma Lam (a - a*)."""
    m = 3
    Lam = np.diag([1.0, 2.0, 3.0])[None]
    a_star = np.array([5.0, 6.0, 7.0])
    x0 = np.array([[10.0, 10.0, 10.0]])
    dt, gamma = 0.01, 2.0
    x = adaptation_step(x0, Lam, (Lam[0] @ a_star)[None], np.zeros((1, m)),
                        np.zeros((1, m)), np.zeros(1), dt=dt, gamma=gamma, Gamma=np.ones(m),
                        zeta=0.0)
    expected = a_star + (x0[0] - a_star) / (1 + dt * gamma * np.diag(Lam[0]))
    np.testing.assert_allclose(x[0], expected, rtol=1e-12)


def test_consensus_is_a_contraction_for_any_gain():
    rng = np.random.default_rng(2)
    A = rng.uniform(0, 10, (5, 4))
    lw = consensus_weights(rng.random((5, 2)), D_max=np.inf, l_const=1.0)
    assert np.all(np.diag(lw) == 0) and np.all(lw[~np.eye(5, dtype=bool)] == 1.0)
    spread = np.ptp(A, axis=0)
    for zeta in (1.0, 1e3, 1e6):
        B = adaptation_step(A, np.zeros((5, 4, 4)), np.zeros((5, 4)), np.zeros((5, 4)),
                            lw @ A, lw.sum(axis=1), dt=0.01, gamma=1.0, Gamma=np.ones(4),
                            zeta=zeta)
        assert np.all(np.ptp(B, axis=0) <= spread + 1e-12)
    pos = np.array([[0.0, 0.0], [0.3, 0.0], [2.0, 0.0]])
    lw = consensus_weights(pos, D_max=0.5, l_const=0.0)
    np.testing.assert_allclose(lw, [[0, 0.2, 0], [0.2, 0, 0], [0, 0, 0]])


def test_robot_traversal_flies_exact_distance_and_counts_laps():
    p = zigzag(10, [[0, 0], [1, 1]], rows=4)
    offsets = np.array([0, 10])
    L = path_length(p)
    pos, tgt, done = p[:1].copy(), np.array([1]), np.array([0])
    flown = 0.0
    step = L / 37.3
    speed = np.full(10, 2.0)
    for _ in range(75):
        new, tgt, done = advance_along(pos, tgt, done, p, offsets, speed, step / 2.0)
        flown += step
        pos = new
    assert done[0] // 10 == int(flown // L)       # two laps and a bit
    # the robot is on the path, at arc length flown mod L from the start
    s = flown % L
    seg = np.linalg.norm(np.roll(p, -1, 0) - p, axis=1)
    cum = np.concatenate([[0], np.cumsum(seg)])
    j = np.searchsorted(cum, s) - 1
    expect = p[j] + (s - cum[j]) / seg[j] * (p[(j + 1) % 10] - p[j])
    np.testing.assert_allclose(pos[0], expect, atol=1e-9)


def test_traversal_keeps_each_segments_speed():
    """With a speed per segment the lap time is sum(l_j / v_j), exactly."""
    p = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    v = np.array([1.0, 2.0, 4.0, 0.5])          # segment j: waypoint j -> j + 1
    lap = float(np.sum(1.0 / v))
    pos, tgt, done = p[:1].copy(), np.array([1]), np.array([0])
    pos, tgt, done = advance_along(pos, tgt, done, p, np.array([0, 4]), v, lap - 1e-9)
    assert done[0] == 3 and tgt[0] == 0
    np.testing.assert_allclose(pos[0], [0.0, 0.0], atol=1e-8)
    # Half a second on segment 3 (speed 0.5) from its start covers 0.25 m.
    pos, tgt, done = p[3:4].copy(), np.array([0]), np.array([0])
    pos, _, _ = advance_along(pos, tgt, done, p, np.array([0, 4]), v, 0.5)
    np.testing.assert_allclose(pos[0], [0.0, 0.75])
    # A robot given no time holds.
    pos2, tgt2, _ = advance_along(pos, np.array([0]), done, p, np.array([0, 4]), v, 0.0)
    np.testing.assert_array_equal(pos2, pos)


def test_a_trailing_mean_stays_within_its_offset_bound():
    """|mean of x(t - j dt), j = 0..N - x(t)| <= v dt N / 2, tight flying straight."""
    rng = np.random.default_rng(2)
    dt, vmax = 0.01, 2.0
    for n in (1, 4, 9):
        bound = trailing_mean_offset_bound(vmax, dt, n)
        for _ in range(50):
            # A random walk at speeds <= vmax, holds and reversals included.
            steps = rng.normal(size=(n, 2))
            steps *= (vmax * dt * rng.choice([0.0, 0.5, 1.0], n) / np.hypot(*steps.T))[:, None]
            x = np.vstack([np.zeros((1, 2)), np.cumsum(steps, axis=0)])
            assert np.hypot(*(x.mean(axis=0) - x[-1])) <= bound + 1e-15
        line = np.arange(n + 1) * vmax * dt
        assert abs(line.mean() - line[-1]) == pytest.approx(bound)


def test_engine_is_deterministic():
    a = run(random_scenario(7, steps=30), quiet=True, figures=False)
    b = run(random_scenario(7, steps=30), quiet=True, figures=False)
    assert a['history'][-1] == b['history'][-1]
    assert a['robots'][0]['final_path'] == b['robots'][0]['final_path']


@pytest.mark.parametrize('P', [3, 7])
def test_the_multi_rate_schedule_moves_in_blocks_and_keeps_v_non_increasing(P):
    """
    ``phases.shaping_every = P``: the waypoints move on shaping steps 0, P, 2P, ... only.

    Each block lands where P capped steps with the cells held would (the held-cell rule is
    tested in test_core_rules), the paths stand still in between, and V stays
    non-increasing over the whole run on the randomized scenarios.
    """
    sc = random_scenario(4, steps=5 * P)
    sc_p = parse_scenario(dict(sc.raw, phases=dict(sc.raw['phases'], shaping_every=P)))
    assert sc_p.shaping_every == P
    team = Team(sc_p)
    while not team.laps.min() >= 1:
        team.step(shaping=False)
    moved = []
    V = [team.metrics().V]
    for _ in range(5 * P):
        before = team.waypoints.copy()
        V.append(team.step(shaping=True).V)
        moved.append(bool(np.any(team.waypoints != before)))
    assert moved == [j % P == 0 for j in range(5 * P)]
    assert np.diff(V).max() <= V_TOL * np.abs(V).max()
    assert V[-1] < V[0]


def test_the_schedule_is_validated():
    sc = random_scenario(4)
    with pytest.raises(ConfigError, match='phases.shaping_every'):
        parse_scenario(dict(sc.raw, phases=dict(sc.raw['phases'], shaping_every=0)))
    # held steps must stop short of the cell's point: K dt < 1
    fast = dict(sc.raw, phases=dict(sc.raw['phases'], shaping_every=2),
                controller=dict(sc.raw['controller'], K=150.0))
    with pytest.raises(ConfigError, match='K \\* dt < 1'):
        parse_scenario(fast)
    fast['phases']['shaping_every'] = 1
    assert parse_scenario(fast).shaping_every == 1   # rate 1: the thesis's Euler step


def _held_block_by_hand(p, M, L, vmax, K, W_n, dt, steps, moving=None):
    """Step the block of (2.17) waypoint by waypoint on one closed path (a plain loop)."""
    n = len(p)
    moving = np.ones(n, dtype=bool) if moving is None else moving
    q = [np.array(x, dtype=float) for x in p]
    F = []
    for _ in range(steps):
        F.append(sum(0.5 * M[i] * q[i] @ q[i] - L[i] @ q[i] for i in range(n))
                 + 0.5 * W_n * sum((q[(i + 1) % n] - q[i]) @ (q[(i + 1) % n] - q[i])
                                   for i in range(n)))
        new = []
        for i in range(n):
            err = L[i] - M[i] * q[i] + W_n * (q[(i + 1) % n] + q[i - 1] - 2.0 * q[i])
            u = K * err / (M[i] + 2.0 * W_n)
            speed = math.hypot(*u)
            if speed > vmax[i]:
                u = u * (vmax[i] / speed)
            new.append(q[i] + dt * u if moving[i] else q[i])
        q = new
    return (np.array(q) - p) / dt, F


def test_a_held_block_is_its_capped_steps_with_the_cells_held_and_descends():
    """
    ``held_cell_block`` against the law (2.17) stepped by hand with the cells held.

    Bit for bit the thesis's capped step at P = 1; for P > 1 the steps of a plain loop with
    each step's path neighbours, and the held cells' quadratic
    ``F = sum 1/2 M |p|^2 - L.p + W_n/2 sum |p_{i+1} - p_i|^2`` (whose negative gradient
    over ``beta_i`` is the law) never rises through the block (K dt < 1).
    """
    rng = np.random.default_rng(3)
    n, K, W_n, dt = 30, 90.0, 0.3, 0.01
    p = rng.uniform(0, 1, (n, 2))
    M = rng.choice([0.0, 1e-3, 0.5, 3.0], n)          # an empty cell feels its neighbours only
    L = M[:, None] * (p + rng.normal(scale=0.2, size=(n, 2)))
    vmax = rng.uniform(0.05, 2.0, n)
    prv, nxt = np.roll(np.arange(n), 1), np.roll(np.arange(n), -1)
    u1, _ = waypoint_control(p, p[prv], p[nxt], M, L, K=K, W_n=W_n)
    np.testing.assert_array_equal(
        held_cell_block(p, prv, nxt, M, L, vmax, K=K, W_n=W_n, dt=dt, steps=1),
        cap_waypoint_speed(u1, vmax))
    for steps in (2, 5, 17):
        block = held_cell_block(p, prv, nxt, M, L, vmax, K=K, W_n=W_n, dt=dt, steps=steps)
        ref, F = _held_block_by_hand(p, M, L, vmax, K, W_n, dt, steps)
        np.testing.assert_allclose(block, ref, rtol=0, atol=1e-10)
        assert np.all(np.diff(F) <= 1e-12 * max(1.0, abs(F[0])))
        assert np.all(np.linalg.norm(block, axis=1) <= steps * vmax * (1 + 1e-12))
        # stopped waypoints stay put for the whole block, and the others see them there
        mask = rng.uniform(size=n) < 0.6
        held = held_cell_block(p, prv, nxt, M, L, vmax, K=K, W_n=W_n, dt=dt, steps=steps,
                               moving=mask)
        ref, F = _held_block_by_hand(p, M, L, vmax, K, W_n, dt, steps, moving=mask)
        assert not held[~mask].any()
        np.testing.assert_allclose(held, ref, rtol=0, atol=1e-10)
        assert np.all(np.diff(F) <= 1e-12 * max(1.0, abs(F[0])))
