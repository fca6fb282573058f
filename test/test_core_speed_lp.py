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

"""Tests of the speed-profile LPs (SPEEDLP §2-§9, SPEC §6)."""

import dataclasses
import os

from _fixtures import circle, single_instance, two_instance
from infopath_ros.core import engine as engine_module
from infopath_ros.core.accumulation import simulate_profiles
from infopath_ros.core.coverage import chord_lengths, covered_arcs
from infopath_ros.core.engine import Team
from infopath_ros.core.errors import ConfigError
from infopath_ros.core.rules import segments_near
from infopath_ros.core.scenario import load_scenario
from infopath_ros.core.speed_lp import (
    guard_floors, guard_margins, LPStatus, margin_gradient, margin_lower_bounds, margin_of_profile,
    set_lp_threads, smooth_profile, solve_max_margin, solve_min_peak, SpeedProfile,
    steady_state_peaks, team_profiles, WarmStart,
)
import numpy as np
import osqp
import pytest
from scipy import sparse
from scipy.optimize import linprog

CONFIG = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'config')


def _solve(inst, **kw):
    return solve_max_margin(inst['paths'], inst['pois'], inst['phi'], inst['c'], inst['rho'],
                            inst['v_min'], inst['v_max'], **kw)


def _fd_margin_gradient(inst, coords, step=1e-6):
    out = []
    for r, k, d in coords:
        vals = []
        for sgn in (1, -1):
            paths = [p.copy() for p in inst['paths']]
            paths[r][k, d] += sgn * step
            vals.append(_solve(dict(inst, paths=paths)).margin)
        out.append((vals[0] - vals[1]) / (2 * step))
    return np.array(out)


# ---------------------------------------------------------------------------------------
# LP-S: optimum, qualitative claims of §6, duals


def test_lp_beats_uniform_vmax_and_its_margin_is_the_flown_margin():
    """§6: uniform v_max is unstable (S < 0), the LP's profile has S* > 0 (to 1e-12)."""
    inst = single_instance()
    prof = _solve(inst)
    assert prof.status == LPStatus.OK and prof.ok and prof.source == 'lp-s'
    uni = margin_of_profile(inst['paths'], 1.0, inst['pois'], inst['phi'], 12.0, 0.1)
    assert uni.margin < 0 < prof.margin
    flown = margin_of_profile(inst['paths'], prof.speeds, inst['pois'], inst['phi'], 12.0,
                              0.1)
    np.testing.assert_allclose(flown.margin, prof.margin, atol=1e-12)
    np.testing.assert_allclose(flown.periods, prof.periods, rtol=1e-12)
    np.testing.assert_allclose(flown.s, prof.s, atol=1e-12)
    v = prof.speeds[0]
    assert np.all(v >= 0.1 - 1e-12) and np.all(v <= 1.0 + 1e-12)
    # Shortest-period rule (§2.3): some segment runs at exactly v_max.
    np.testing.assert_allclose(v.max(), 1.0, atol=1e-12)
    np.testing.assert_allclose(prof.alphas[0], 1.0 / v, rtol=1e-15)


def test_scale_invariance_of_the_margin():
    """§2.3: scaling both speed limits by 3 leaves S* unchanged to 1e-9; T scales by 1/3."""
    inst = single_instance(seed=2)
    base = _solve(inst)
    fast = _solve(dict(inst, v_min=0.3, v_max=3.0))
    assert abs(fast.margin - base.margin) < 1e-9
    np.testing.assert_allclose(fast.periods, base.periods / 3, rtol=1e-9)


def _brute_margin(w, path, pois, phi, c, rho, a, b):
    """Margin of period fractions w (rows), NaN where no period obeys the limits."""
    M = chord_lengths(path, pois, rho)
    seg = np.linalg.norm(np.roll(path, -1, axis=0) - path, axis=1)
    with np.errstate(divide='ignore'):
        t_lo = np.max(a * seg / w, axis=1)
        t_hi = np.min(b * seg / w, axis=1)
    marg = np.min(w @ (c * M / seg[None, :]).T - phi[None, :], axis=1)
    return np.where(t_lo <= t_hi * (1 + 1e-9), marg, np.nan)


def test_lp_optimum_matches_brute_force_grid_on_a_tiny_instance():
    """1 robot, 4 segments: no grid point beats S*; the best one is within 0.03 of S*."""
    path = np.array([[0.2, 0.2], [0.8, 0.2], [0.8, 0.6], [0.2, 0.7]])
    pois = np.array([[0.5, 0.25], [0.8, 0.45], [0.3, 0.68], [0.21, 0.4]])
    phi = np.array([1.0, 0.7, 1.3, 0.4])
    c, rho, vmin, vmax = 6.0, 0.12, 0.2, 1.0
    prof = solve_max_margin([path], pois, phi, c, rho, vmin, vmax)
    step = 1.0 / 120
    g = np.arange(1, 120) * step
    w1, w2, w3 = np.meshgrid(g, g, g, indexing='ij')
    w = np.c_[w1.ravel(), w2.ravel(), w3.ravel()]
    w = np.c_[w, 1 - w.sum(axis=1)]
    w = w[w[:, 3] > 0]
    vals = _brute_margin(w, path, pois, phi, c, rho, 1 / vmax, 1 / vmin)
    best = np.nanmax(vals)
    assert best <= prof.margin + 1e-12
    # |dS| <= c max(M/l) ||dw||_1 <= c * 4 step = 0.2; the grid is far finer in practice.
    assert prof.margin - best < 0.03
    # The LP's own fractions are feasible and give exactly S*.
    seg = np.linalg.norm(np.roll(path, -1, axis=0) - path, axis=1)
    frac = prof.y[0] * seg
    np.testing.assert_allclose(frac.sum(), 1.0, atol=1e-12)
    exact = _brute_margin(frac[None], path, pois, phi, c, rho, 1 / vmax, 1 / vmin)
    np.testing.assert_allclose(exact[0], prof.margin, atol=1e-9)


def _osqp_lp(inst):
    """LP-S in the plain (unshifted) Charnes-Cooper form of §3.2, solved by OSQP (§5.1)."""
    paths, pois, phi = inst['paths'], inst['pois'], inst['phi']
    n_rob = len(paths)
    cc = np.broadcast_to(np.asarray(inst['c'], dtype=float), (n_rob,))
    Ms = [sparse.csc_matrix(chord_lengths(p, pois, inst['rho']) * cc[r])
          for r, p in enumerate(paths)]
    segs = [np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1) for p in paths]
    n_y = sum(len(s) for s in segs)
    nv = n_y + n_rob + 1
    m = len(pois)
    amar = sparse.hstack([sparse.hstack(Ms), sparse.csc_matrix((m, n_rob)),
                          sparse.csc_matrix(-np.ones((m, 1)))])
    aper = sparse.lil_matrix((n_rob, nv))
    afast = sparse.lil_matrix((n_y, nv))
    aslow = sparse.lil_matrix((n_y, nv))
    j0 = 0
    for r, s in enumerate(segs):
        idx = np.arange(j0, j0 + len(s))
        aper[r, idx] = s
        afast[idx, idx] = 1.0
        aslow[idx, idx] = 1.0
        afast[idx, n_y + r] = -1.0 / inst['v_max']
        aslow[idx, n_y + r] = -1.0 / inst['v_min']
        j0 += len(s)
    pos = sparse.hstack([sparse.eye(n_y + n_rob), sparse.csc_matrix((n_y + n_rob, 1))])
    A = sparse.vstack([amar, aper, afast, aslow, pos]).tocsc()
    A.indices = A.indices.astype(np.int32)
    A.indptr = A.indptr.astype(np.int32)
    lo = np.r_[phi, np.ones(n_rob), np.zeros(n_y), np.full(n_y, -np.inf), np.zeros(n_y + n_rob)]
    hi = np.r_[np.full(m, np.inf), np.ones(n_rob), np.full(n_y, np.inf), np.zeros(n_y),
               np.full(n_y + n_rob, np.inf)]
    q = np.zeros(nv)
    q[-1] = -1
    P = sparse.csc_matrix((nv, nv))
    P.indices = P.indices.astype(np.int32)
    P.indptr = P.indptr.astype(np.int32)
    solver = osqp.OSQP()
    solver.setup(P, q, A, lo, hi, verbose=False, eps_abs=1e-4, eps_rel=1e-4, rho=0.1,
                 polishing=True, polish_refine_iter=20, delta=1e-9, max_iter=100000)
    res = solver.solve(raise_error=False)
    return res, -res.y[:m], res.y[m:m + n_rob]


def test_lp_optimum_and_duals_match_an_independent_osqp_solve():
    """OSQP (polished) on the plain LP: |dS| < 1e-8, |d lam| < 1e-6, |d mu| < 1e-6."""
    inst = single_instance()
    prof = _solve(inst)
    res, lam, mu = _osqp_lp(inst)
    assert res.info.status == 'solved' and res.info.status_polish == 1
    assert abs(-res.info.obj_val - prof.margin) < 1e-8
    np.testing.assert_allclose(lam, prof.lam, atol=1e-6)
    np.testing.assert_allclose(mu, prof.mu, atol=1e-6)


def test_dual_identities():
    """sum(lam) = 1, strong duality S* = sum(mu) - phi.lam, complementary slackness."""
    for inst in (single_instance(), two_instance()):
        prof = _solve(inst)
        assert np.all(prof.lam >= -1e-12)
        np.testing.assert_allclose(prof.lam.sum(), 1.0, atol=1e-9)
        np.testing.assert_allclose(prof.mu.sum() - inst['phi'] @ prof.lam, prof.margin,
                                   atol=1e-9)
        active = prof.lam > 1e-9
        np.testing.assert_allclose(prof.s[active], -prof.margin, atol=1e-9)
        assert set(prof.active_pois) == set(np.flatnonzero(active))


def test_margin_derivative_wrt_phi_is_minus_lambda():
    """dS*/dphi = -lam vs central FD of re-solved LPs (h = 1e-6): abs error < 1e-6."""
    inst = single_instance()
    prof = _solve(inst, with_gradient=True)
    np.testing.assert_allclose(prof.gradient.phi, -prof.lam, rtol=0, atol=0)
    fd = []
    for i in range(len(inst['phi'])):
        vals = []
        for sgn in (1, -1):
            ph = inst['phi'].copy()
            ph[i] += sgn * 1e-6
            vals.append(_solve(dict(inst, phi=ph)).margin)
        fd.append((vals[0] - vals[1]) / 2e-6)
    np.testing.assert_allclose(fd, -prof.lam, atol=1e-6)


def test_waypoint_gradient_matches_finite_differences_single_robot():
    """Envelope gradient vs central FD of re-solved LPs (h = 1e-6): relative error < 1e-6."""
    inst = single_instance()
    prof = _solve(inst, with_gradient=True)
    grad = prof.gradient.waypoints[0]
    coords = [(0, k, d) for k in range(40) for d in range(2)]
    fd = _fd_margin_gradient(inst, coords).reshape(40, 2)
    assert np.linalg.norm(fd) > 0.1
    assert np.linalg.norm(grad - fd) / np.linalg.norm(fd) < 1e-6
    # The stand-alone function gives the same numbers.
    again = margin_gradient(inst['paths'], prof, inst['pois'], inst['phi'], 12.0, 0.1)
    np.testing.assert_allclose(again.waypoints[0], grad, rtol=0, atol=1e-15)


def test_waypoint_gradient_matches_finite_differences_two_robots():
    """Two robots with different c: gradient vs FD on 24 coordinates, relative error < 1e-6."""
    inst = two_instance()
    prof = _solve(inst, with_gradient=True)
    rng = np.random.default_rng(5)
    coords = [(int(r), int(k), int(d)) for r, k, d in
              zip(rng.integers(0, 2, 24), rng.integers(0, 40, 24), rng.integers(0, 2, 24))]
    fd = _fd_margin_gradient(inst, coords)
    an = np.array([prof.gradient.waypoints[r][k, d] for r, k, d in coords])
    assert np.linalg.norm(fd) > 0.01
    assert np.linalg.norm(an - fd) / np.linalg.norm(fd) < 1e-6
    flown = margin_of_profile(inst['paths'], prof.speeds, inst['pois'], inst['phi'],
                              inst['c'], 0.1)
    np.testing.assert_allclose(flown.margin, prof.margin, atol=1e-12)


def test_c_per_robot_per_poi_matches_scalar_broadcast():
    """Give the same optimum (1e-12) with c as (N, m) equal to the per-robot values."""
    inst = two_instance()
    a = _solve(inst)
    b = _solve(dict(inst, c=np.repeat(inst['c'][:, None], 10, axis=1)))
    assert abs(a.margin - b.margin) < 1e-12


def test_per_segment_speed_limits_are_respected():
    """A slower v_max on a few segments is obeyed by the LP's profile."""
    inst = single_instance()
    vmax = np.ones(40)
    vmax[5:15] = 0.4
    prof = _solve(dict(inst, v_max=[vmax]))
    assert np.all(prof.speeds[0][5:15] <= 0.4 + 1e-12)
    flat = _solve(dict(inst, v_max=vmax))
    np.testing.assert_allclose(flat.margin, prof.margin, atol=1e-12)
    base = _solve(inst)
    assert prof.margin <= base.margin + 1e-12


# ---------------------------------------------------------------------------------------
# Dropped and uncovered POIs


def test_pois_with_nonpositive_phi_are_dropped():
    """Adding POIs with phi = 0 and phi < 0 leaves S* unchanged; they get lam = 0."""
    inst = single_instance()
    base = _solve(inst)
    pois = np.vstack([inst['pois'], [[0.85, 0.5], [0.5, 0.85]]])
    phi = np.r_[inst['phi'], 0.0, -1.0]
    prof = _solve(dict(inst, pois=pois, phi=phi))
    np.testing.assert_allclose(prof.margin, base.margin, atol=1e-12)
    assert np.all(prof.lam[-2:] == 0) and not prof.kept_pois[-2:].any()
    assert np.all(np.isnan(prof.s[-2:]))


def test_no_positive_phi_gives_infinite_margin_and_vmax():
    """All phi <= 0: status OK, margin +inf, v_max everywhere, zero gradient."""
    inst = single_instance()
    prof = _solve(dict(inst, phi=np.zeros(10)), with_gradient=True)
    assert prof.ok and prof.margin == np.inf
    np.testing.assert_allclose(prof.speeds[0], 1.0)
    assert np.all(prof.gradient.waypoints[0] == 0)


def test_uncovered_poi_is_flagged_and_forces_the_margin():
    """A POI no path reaches forces S* = -phi_far exactly; it is flagged; gradient is zero."""
    inst = single_instance()
    pois = np.vstack([inst['pois'], [[0.5, 0.5]]])      # circle centre, 0.35 > rho away
    phi = np.r_[inst['phi'], 0.9]
    prof = _solve(dict(inst, pois=pois, phi=phi), with_gradient=True)
    assert list(prof.uncovered_pois) == [10]
    np.testing.assert_allclose(prof.margin, -0.9, atol=1e-12)
    np.testing.assert_allclose(prof.lam[10], 1.0, atol=1e-12)
    np.testing.assert_allclose(prof.gradient.waypoints[0], 0.0, atol=1e-12)
    rep = margin_of_profile(inst['paths'], prof.speeds, pois, phi, 12.0, 0.1)
    assert list(rep.uncovered_pois) == [10] and rep.margin == pytest.approx(-0.9, abs=1e-12)


# ---------------------------------------------------------------------------------------
# LP-Z and predicted peaks


def test_min_peak_lp_keeps_the_margin_and_predicts_simulated_peaks():
    """LP-Z, sigma = 0.5 S*: margin >= sigma; predicted peaks vs simulation within 1e-3."""
    inst = single_instance()
    s_star = _solve(inst).margin
    sigma = 0.5 * s_star
    prof = solve_min_peak(inst['paths'][0], inst['pois'], inst['phi'], 12.0, 0.1, 0.1, 1.0,
                          margin=sigma)
    assert prof.ok and prof.source == 'lp-z'
    assert prof.margin >= sigma - 1e-9
    np.testing.assert_allclose(prof.peak, prof.peaks.max(), rtol=1e-9)
    period = prof.periods[0]
    _, z = simulate_profiles(inst['paths'], prof.speeds, inst['pois'], inst['phi'], 12.0,
                             0.1, t_end=12 * period, dt=period / 5000)
    sim_peaks = z[-5000:].max(axis=0)
    # Discretisation: a peak is missed by at most phi * dt per step, plus coverage timing.
    np.testing.assert_allclose(sim_peaks, prof.peaks, atol=1e-3 * prof.peak)
    # The stand-alone predictor agrees with the LP's peaks.
    np.testing.assert_allclose(
        steady_state_peaks(inst['paths'][0], prof.speeds[0], inst['pois'], inst['phi'],
                           12.0, 0.1), prof.peaks, rtol=1e-9)


def test_min_peak_is_never_worse_than_the_max_margin_profile():
    """LP-Z with sigma < S* has peak <= the LP-S profile's peak; sigma > S* is infeasible."""
    inst = single_instance()
    lps = _solve(inst)
    lps_peak = steady_state_peaks(inst['paths'][0], lps.speeds[0], inst['pois'], inst['phi'],
                                  12.0, 0.1).max()
    peaks = []
    for f in (0.25, 0.5, 0.999):
        z = solve_min_peak(inst['paths'][0], inst['pois'], inst['phi'], 12.0, 0.1, 0.1, 1.0,
                           margin=f * lps.margin)
        assert z.ok
        peaks.append(z.peak)
    assert peaks[-1] <= lps_peak + 1e-9
    assert np.all(np.diff(peaks) >= -1e-9)          # more margin costs peak (§3.3 table)
    bad = solve_min_peak(inst['paths'][0], inst['pois'], inst['phi'], 12.0, 0.1, 0.1, 1.0,
                         margin=1.01 * lps.margin)
    assert bad.status == LPStatus.INFEASIBLE and np.isnan(bad.margin)


def test_peaks_of_a_multi_arc_path_match_simulation():
    """Zig-zag path covering POIs twice per loop (multi-arc X rows): peaks within 1e-3."""
    wp = [[0.1, 0.1], [0.9, 0.1], [0.9, 0.3], [0.1, 0.3], [0.1, 0.5], [0.9, 0.5],
          [0.9, 0.7], [0.1, 0.7], [0.1, 0.9], [0.9, 0.9], [0.97, 0.9], [0.97, 0.03],
          [0.1, 0.03]]
    path = np.array(wp, dtype=float)
    g = np.linspace(0.1, 0.9, 6)
    pois = np.array([[x, y] for y in g for x in g])
    rng = np.random.default_rng(11)
    phi = rng.uniform(0.5, 1.5, len(pois))
    prof = solve_max_margin([path], pois, phi, 40.0, 0.12, 0.1, 1.0)
    counts = covered_arcs(path, pois, 0.12).count(len(pois))
    assert prof.margin > 0 and counts.max() >= 2
    pred = steady_state_peaks(path, prof.speeds[0], pois, phi, 40.0, 0.12)
    period = prof.periods[0]
    _, z = simulate_profiles([path], prof.speeds, pois, phi, 40.0, 0.12, t_end=6 * period,
                             dt=period / 8000)
    np.testing.assert_allclose(z[-8000:].max(axis=0), pred, atol=1e-3 * pred.max())


# ---------------------------------------------------------------------------------------
# Smoothing QP


def test_smooth_profile_keeps_the_margin_and_is_smoother():
    """OSQP accepted: margin >= (1-eps) S* - 1e-3 S*, periods kept, less total variation."""
    inst = single_instance()
    lp = _solve(inst)
    sm = smooth_profile(inst['paths'], lp, inst['pois'], inst['phi'], 12.0, 0.1, 0.1, 1.0,
                        eps=0.05)
    assert sm.used_qp and sm.qp_status == 'solved'
    assert sm.margin >= 0.95 * lp.margin - 1e-3 * lp.margin
    assert sm.margin <= lp.margin + 1e-9
    flown = margin_of_profile(inst['paths'], sm.speeds, inst['pois'], inst['phi'], 12.0, 0.1)
    np.testing.assert_allclose(flown.margin, sm.margin, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sm.periods, lp.periods, rtol=1e-5)
    tv = np.abs(np.diff(np.r_[sm.alphas[0], sm.alphas[0][0]])).sum()
    tv_lp = np.abs(np.diff(np.r_[lp.alphas[0], lp.alphas[0][0]])).sum()
    assert tv < 0.8 * tv_lp
    v = sm.speeds[0]
    assert np.all(v >= 0.1 - 1e-12) and np.all(v <= 1.0 + 1e-12)
    # An acceleration-style limit on consecutive slowness changes is obeyed.
    lim = smooth_profile(inst['paths'], lp, inst['pois'], inst['phi'], 12.0, 0.1, 0.1, 1.0,
                         eps=0.2, delta=3.0)
    if lim.used_qp:
        a = lim.alphas[0]
        assert np.abs(np.roll(a, -1) - a).max() <= 3.0 + 1e-4


def test_smooth_profile_falls_back_to_the_lp_vertex_when_osqp_fails():
    """OSQP stopped after 1 iteration: the LP vertex is flown and its margin reported."""
    inst = single_instance()
    lp = _solve(inst)
    sm = smooth_profile(inst['paths'], lp, inst['pois'], inst['phi'], 12.0, 0.1, 0.1, 1.0,
                        max_iter=1)
    assert not sm.used_qp and sm.qp_status != 'solved'
    np.testing.assert_allclose(sm.speeds[0], lp.speeds[0], rtol=0, atol=0)
    np.testing.assert_allclose(sm.margin, lp.margin, atol=1e-12)


# ---------------------------------------------------------------------------------------
# Team with differing estimates


def test_team_profiles_fly_own_component_of_own_estimate():
    """Robot r flies component r of the LP solved with phi_hat_r; gradients from that LP."""
    inst = two_instance()
    rng = np.random.default_rng(8)
    est = np.vstack([inst['phi'], inst['phi'] * rng.uniform(0.7, 1.3, 10)])
    team = team_profiles(inst['paths'], inst['pois'], est, inst['c'], 0.1, 0.1, 1.0,
                         with_gradient=True)
    for r in range(2):
        own = _solve(dict(inst, phi=est[r]), with_gradient=True)
        np.testing.assert_allclose(team.speeds[r], own.speeds[r], rtol=1e-12)
        np.testing.assert_allclose(team.estimated_margins[r], own.margin, atol=1e-12)
        np.testing.assert_allclose(team.gradients[r], own.gradient.waypoints[r], atol=1e-12)
        np.testing.assert_allclose(team.periods[r], own.periods[r], rtol=1e-12)
    # With agreeing estimates the team flies the joint optimum.
    same = team_profiles(inst['paths'], inst['pois'], np.vstack([inst['phi']] * 2),
                         inst['c'], 0.1, 0.1, 1.0)
    joint = _solve(inst)
    for r in range(2):
        np.testing.assert_allclose(same.speeds[r], joint.speeds[r], rtol=1e-12)
    flown = margin_of_profile(inst['paths'], same.speeds, inst['pois'], inst['phi'],
                              inst['c'], 0.1)
    np.testing.assert_allclose(flown.margin, joint.margin, atol=1e-12)


# ---------------------------------------------------------------------------------------
# Validation and purity


@pytest.mark.parametrize('change, field', [
    ({'v_min': 0.0}, 'v_min'),
    ({'v_min': -0.1}, 'v_min'),
    ({'v_min': 1.0}, 'v_min'),
    ({'v_min': 1.5}, 'v_min'),
    ({'v_max': np.inf}, 'v_max'),
    ({'v_max': np.ones(7)}, 'v_max'),
    ({'c': 1.2}, r'c\[0, '),
    ({'c': np.ones((2, 10))}, 'c'),
    ({'c': -1.0}, 'c'),
    ({'rho': 0.0}, 'rho'),
    ({'rho': np.nan}, 'rho'),
    ({'pois': np.zeros((0, 2)), 'phi': np.zeros(0)}, 'pois'),
    ({'pois': np.zeros((10, 3))}, 'pois'),
    ({'phi': np.ones(9)}, 'phi'),
    ({'phi': np.r_[np.nan, np.ones(9)]}, 'phi'),
    ({'paths': [np.zeros((2, 2))]}, r'paths\[0\]'),
    ({'paths': [np.full((5, 2), np.nan)]}, r'paths\[0\]'),
    ({'paths': [np.zeros((5, 3))]}, r'paths\[0\]'),
    ({'paths': []}, 'paths'),
])
def test_bad_inputs_raise_naming_the_field(change, field):
    """Every bad input raises a ValueError (ConfigError) whose message names the field."""
    inst = dict(single_instance(), **change)
    with pytest.raises(ValueError, match=field):
        _solve(inst)


def test_bad_inputs_of_the_other_entry_points():
    """LP-Z margin, smoothing eps, gradient of a non-LP-S profile, team estimate shape."""
    inst = single_instance()
    lp = _solve(inst)
    with pytest.raises(ConfigError, match='margin'):
        solve_min_peak(inst['paths'][0], inst['pois'], inst['phi'], 12.0, 0.1, 0.1, 1.0,
                       margin=0.0)
    with pytest.raises(ConfigError, match='eps'):
        smooth_profile(inst['paths'], lp, inst['pois'], inst['phi'], 12.0, 0.1, 0.1, 1.0,
                       eps=1.0)
    z = solve_min_peak(inst['paths'][0], inst['pois'], inst['phi'], 12.0, 0.1, 0.1, 1.0,
                       margin=0.1)
    with pytest.raises(ConfigError, match='profile'):
        margin_gradient(inst['paths'], z, inst['pois'], inst['phi'], 12.0, 0.1)
    with pytest.raises(ConfigError, match='phi_hat_per_robot'):
        team_profiles(inst['paths'], inst['pois'], inst['phi'], 12.0, 0.1, 0.1, 1.0)
    with pytest.raises(ConfigError, match='speeds'):
        margin_of_profile(inst['paths'], -1.0, inst['pois'], inst['phi'], 12.0, 0.1)
    assert isinstance(lp, SpeedProfile)


def test_inputs_are_not_mutated():
    """Paths, POIs, phi and limit arrays come back unchanged."""
    inst = two_instance()
    vmax = [np.ones(40), np.ones(40)]
    copies = [p.copy() for p in inst['paths']], inst['pois'].copy(), inst['phi'].copy()
    prof = _solve(dict(inst, v_max=vmax), with_gradient=True)
    smooth_profile(inst['paths'], prof, inst['pois'], inst['phi'], inst['c'], 0.1, 0.1, vmax)
    for a, b in zip(inst['paths'], copies[0]):
        assert np.array_equal(a, b)
    assert np.array_equal(inst['pois'], copies[1]) and np.array_equal(inst['phi'], copies[2])
    assert all(np.array_equal(v, np.ones(40)) for v in vmax)


def test_direct_highs_path_agrees_with_linprog(monkeypatch):
    """The bundled-HiGHS fast path and scipy.optimize.linprog give the same LP answers."""
    import infopath_ros.core.speed_lp as mod
    inst = two_instance()
    fast = _solve(inst, with_gradient=True)
    single = single_instance()
    z_fast = solve_min_peak(single['paths'][0], single['pois'], single['phi'], 12.0, 0.1,
                            0.1, 1.0, margin=0.2)
    bad_fast = solve_min_peak(single['paths'][0], single['pois'], single['phi'], 12.0, 0.1,
                              0.1, 1.0, margin=5.0)
    assert fast.message.startswith('HiGHS dual simplex')
    monkeypatch.setattr(mod, '_USE_DIRECT_HIGHS', False)
    slow = _solve(inst, with_gradient=True)
    assert not slow.message.startswith('HiGHS dual simplex')
    assert abs(fast.margin - slow.margin) < 1e-12
    np.testing.assert_allclose(fast.lam, slow.lam, atol=1e-12)
    np.testing.assert_allclose(fast.mu, slow.mu, atol=1e-12)
    for a, b in zip(fast.gradient.waypoints, slow.gradient.waypoints):
        np.testing.assert_allclose(a, b, atol=1e-10)
    z_slow = solve_min_peak(single['paths'][0], single['pois'], single['phi'], 12.0, 0.1,
                            0.1, 1.0, margin=0.2)
    assert abs(z_fast.peak - z_slow.peak) < 1e-9
    bad_slow = solve_min_peak(single['paths'][0], single['pois'], single['phi'], 12.0, 0.1,
                              0.1, 1.0, margin=5.0)
    assert bad_fast.status == bad_slow.status == LPStatus.INFEASIBLE


def test_zero_length_segment_changes_nothing():
    """A duplicated waypoint (zero-length segment) leaves S*, periods and gradients intact."""
    inst = single_instance()
    base = _solve(inst, with_gradient=True)
    path = np.insert(inst['paths'][0], 7, inst['paths'][0][7], axis=0)
    dup = _solve(dict(inst, paths=[path]), with_gradient=True)
    assert abs(dup.margin - base.margin) < 1e-9
    np.testing.assert_allclose(dup.periods, base.periods, rtol=1e-9)
    g = dup.gradient.waypoints[0]
    assert np.all(np.isfinite(g))
    # The two copies together carry the original waypoint's gradient.
    np.testing.assert_allclose(g[7] + g[8], base.gradient.waypoints[0][7], atol=1e-8)
    np.testing.assert_allclose(np.delete(g, [7, 8], axis=0),
                               np.delete(base.gradient.waypoints[0], 7, axis=0), atol=1e-8)


def test_lp_matrix_is_scipys_canonical_csc():
    """The direct CSC assembly gives scipy's arrays, zeros kept and duplicates summed."""
    from infopath_ros.core.speed_lp import _Matrix

    rng = np.random.default_rng(7)
    for dup in (False, True):
        pos = rng.choice(40 * 30, size=300, replace=False)
        rows, cols = np.divmod(pos, 30)
        vals = rng.normal(size=300)
        vals[::17] = 0.0                        # explicit zeros stay, as in scipy
        if dup:
            rows, cols = np.append(rows, rows[:5]), np.append(cols, cols[:5])
            vals = np.append(vals, np.ones(5))
        mine = _Matrix.from_triplets(rows, cols, vals, (40, 30))
        ref = sparse.csc_array((vals, (rows, cols)), shape=(40, 30))
        ref.sum_duplicates()
        assert np.array_equal(mine.indptr, ref.indptr)
        assert np.array_equal(mine.indices, ref.indices)
        assert np.array_equal(mine.data, ref.data)
        assert np.array_equal(mine.scipy().toarray(), ref.toarray())


def test_geometry_cache_is_exact_and_read_only():
    """A cached geometry equals a fresh one, cannot be written, and follows moved paths."""
    import infopath_ros.core.speed_lp as mod

    inst = two_instance()
    team = mod._team(inst['paths'], inst['pois'], inst['rho'])
    first = mod._geometry(team, with_derivatives=True)
    again = mod._geometry(mod._team([p.copy() for p in inst['paths']], inst['pois'],
                                    inst['rho']))
    assert again is first                       # a request without derivatives is served
    with pytest.raises(ValueError):
        first.length[0] = 1.0
    fresh = chord_pairs_of(team)
    for name in ('poi', 'seg', 'length', 'd_p0', 'd_p1'):
        assert np.array_equal(getattr(first, name), getattr(fresh, name))
    moved = [p.copy() for p in inst['paths']]
    moved[0][3] += 0.05
    other = mod._geometry(mod._team(moved, inst['pois'], inst['rho']))
    assert other is not first
    ref = chord_pairs_of(mod._team(moved, inst['pois'], inst['rho']))
    assert np.array_equal(other.length, ref.length)
    # An LP on the moved paths sees the moved geometry, not the cached one: it equals
    # the solve with an empty cache, and differs from the unmoved one.
    cached = _solve(dict(inst, paths=moved))
    mod._GEOMETRY_CACHE.clear()
    cold = _solve(dict(inst, paths=moved))
    assert np.array_equal(cached.periods, cold.periods)
    assert not np.array_equal(cached.periods, _solve(inst).periods)


def chord_pairs_of(team):
    from infopath_ros.core.coverage import chord_pairs

    return chord_pairs(team.p0, team.p1, team.pois, team.rho[team.robot],
                       with_derivatives=True)


def test_team_profiles_share_one_solve_per_distinct_estimate():
    """Equal estimates share one LP result; a row differing in one bit gets its own."""
    inst = two_instance()
    rows = np.vstack([inst['phi'], inst['phi'], inst['phi']])
    rows[2, 0] = np.nextafter(rows[2, 0], np.inf)
    paths = inst['paths'] + [inst['paths'][0] + 0.01]
    c = np.append(inst['c'], 10.0)
    team = team_profiles(paths, inst['pois'], rows, c, 0.1, 0.1, 1.0)
    assert team.profiles[0] is team.profiles[1]
    assert team.profiles[2] is not team.profiles[0]
    alone = solve_max_margin(paths, inst['pois'], rows[2], c, 0.1, 0.1, 1.0)
    assert team.profiles[2].margin == alone.margin


# ---------------------------------------------------------------------------------------
# Warm starts, the flown-profile rule and the guard's certificate (SPEEDLP §9)


def _random_team(rng, n_robots=3, n_seg=16, m=20):
    paths = [circle(rng.uniform(0.3, 0.7, 2), rng.uniform(0.15, 0.3), n_seg)
             for _ in range(n_robots)]
    pois = rng.uniform(0.1, 0.9, (m, 2))
    phi = rng.uniform(0.2, 1.5, m)
    c = rng.uniform(8.0, 14.0, n_robots)
    return paths, pois, phi, c


def _two_stage_by_linprog(paths, pois, phi, c, rho, v_min, v_max):
    """Solve the flown rule independently: scipy linprog on the y-form of SPEEDLP §5.1."""
    from infopath_ros.core.coverage import chord_pairs
    n = len(paths)
    p0 = np.concatenate(paths)
    p1 = np.concatenate([np.roll(p, -1, axis=0) for p in paths])
    robot = np.repeat(np.arange(n), [len(p) for p in paths])
    J, m = len(p0), len(pois)
    geom = chord_pairs(p0, p1, pois, np.full(J, rho))
    cm = np.zeros((m, J))
    np.add.at(cm, (geom.poi, geom.seg), c[robot[geom.seg]] * geom.length)
    seg_len = np.hypot(*(p1 - p0).T)
    a, b = 1.0 / v_max, 1.0 / v_min
    # x = [y (J), t (n), S]
    nv = J + n + 1
    e = np.eye(J)
    tcol = np.zeros((J, n))
    tcol[np.arange(J), robot] = 1.0
    a_ub = np.vstack([np.hstack([-cm, np.zeros((m, n)), np.ones((m, 1))]),
                      np.hstack([-e, a * tcol, np.zeros((J, 1))]),
                      np.hstack([e, -b * tcol, np.zeros((J, 1))])])
    b_ub = np.concatenate([-phi, np.zeros(2 * J)])
    a_eq = np.zeros((n, nv))
    a_eq[robot, np.arange(J)] = seg_len
    bounds = [(0, None)] * (J + n) + [(None, None)]
    cost = np.zeros(nv)
    cost[-1] = -1.0
    first = linprog(cost, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=np.ones(n), bounds=bounds,
                    method='highs')
    s_star = first.x[-1]
    # Shortest periods (t_r times the period at v_max), then 1e-3 x the consumption.
    la = np.bincount(robot, weights=seg_len * a)
    w = 1e-3 * cm.sum(axis=0) / c.max() * (1 + 1e-6 * np.arange(1, J + 1) / J)
    cost2 = -np.concatenate([w, la, [0.0]])
    bounds[-1] = (s_star, None)
    second = linprog(cost2, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=np.ones(n), bounds=bounds,
                     method='highs')
    return s_star, -second.fun, la, w


def test_the_flown_profile_keeps_the_optimum_with_the_shortest_periods():
    """Rule of _solve_lps: margin S* to 1e-9, its objective that of an independent LP."""
    rng = np.random.default_rng(11)
    for _ in range(6):
        paths, pois, phi, c = _random_team(rng)
        flown = solve_max_margin(paths, pois, phi, c, 0.1, 0.1, 1.0, flown=True)
        vertex = solve_max_margin(paths, pois, phi, c, 0.1, 0.1, 1.0)
        s_star, best, la, w = _two_stage_by_linprog(paths, pois, phi, c, 0.1, 0.1, 1.0)
        assert abs(flown.margin - s_star) <= 1e-9 * max(1.0, abs(s_star))
        assert flown.margin == vertex.margin
        flown_margin = margin_of_profile(paths, flown.speeds, pois, phi, c, 0.1).margin
        assert flown_margin >= s_star - 1e-8

        def objective(prof):
            return float(np.sum(la / prof.periods) + w @ np.concatenate(prof.y))

        assert objective(flown) == pytest.approx(best, rel=1e-7)
        # The vertex's profile is one of the optimal face's: never shorter periods.
        assert np.sum(la / vertex.periods) <= np.sum(la / flown.periods) + 2e-3


def test_warm_starts_return_the_cold_optimum_as_the_lp_changes():
    """
    SPEEDLP §9.1: a solve from the last basis returns the cold solve's optimum.

    Along a random walk of the estimate (learning: only the right-hand side moves) and of
    the waypoints (shaping: the matrix moves): the value to 1e-9, the active POIs (the
    dual) exactly, the flown profile to 1e-7 m/s (the rule leaves no freedom but the
    solver's tolerances), and fewer simplex iterations than the cold solves.  Some of
    the learning steps' solves are the kept basis's own (no HiGHS run).
    """
    rng = np.random.default_rng(5)
    paths, pois, phi, c = _random_team(rng)
    est = np.vstack([phi * rng.uniform(0.8, 1.2, phi.size) for _ in paths])
    warm, cold_count = WarmStart(), WarmStart()
    for step in range(40):
        est = np.abs(est + rng.normal(0, 2e-3, est.shape))
        if step >= 20:
            paths = [p + rng.normal(0, 5e-4, p.shape) for p in paths]
        w = team_profiles(paths, pois, est, c, 0.1, 0.1, 1.0, with_gradient=True, warm=warm,
                          flown=True)
        k = team_profiles(paths, pois, est, c, 0.1, 0.1, 1.0, with_gradient=True,
                          warm=cold_count if step == 0 else None, flown=True)
        ref = team_profiles(paths, pois, est, c, 0.1, 0.1, 1.0, warm=WarmStart(), flown=True)
        np.testing.assert_allclose(w.estimated_margins, k.estimated_margins, rtol=0, atol=1e-9)
        for r in range(len(paths)):
            np.testing.assert_array_equal(w.profiles[r].active_pois, k.profiles[r].active_pois)
            np.testing.assert_allclose(w.speeds[r], k.speeds[r], rtol=0, atol=1e-7)
            np.testing.assert_allclose(w.gradients[r], k.gradients[r], rtol=0, atol=1e-6)
        assert ref.estimated_margins.tolist() == k.estimated_margins.tolist()
    assert warm.warm == 39 * len(paths) and warm.cold == len(paths)
    # While only the estimate moved, the kept basis often answered without HiGHS
    # (_Kept.resolve); once the paths move it cannot.
    assert 5 <= warm.reused < 19 * len(paths)
    per_warm = (warm.iterations - cold_count.iterations) / (39 * len(paths))
    assert per_warm < 0.8 * cold_count.iterations / len(paths)


def test_the_kept_basis_answers_only_while_it_stays_optimal():
    """
    SPEEDLP §9.1: re-solving from the kept basis without HiGHS, and only where valid.

    A tiny change of the estimate keeps the basis optimal: the answer is the basis's
    own (``reused``) and equals a cold solve.  A large one makes it infeasible: HiGHS
    runs, and the answer is again a cold solve's.
    """
    rng = np.random.default_rng(11)
    paths, pois, phi, c = _random_team(rng)
    warm = WarmStart()
    first = solve_max_margin(paths, pois, phi, c, 0.1, 0.1, 1.0, flown=True, warm=warm)
    # The active POIs' production falls to a fifth: another POI binds, the basis changes.
    drop = np.ones(phi.size)
    drop[first.active_pois] = 0.2
    for scale, reused in ((1 + 1e-7 * rng.uniform(-1, 1, phi.size), 1), (drop, 0)):
        before = warm.reused
        moved = phi * scale
        got = solve_max_margin(paths, pois, moved, c, 0.1, 0.1, 1.0, flown=True, warm=warm,
                               with_gradient=True)
        ref = solve_max_margin(paths, pois, moved, c, 0.1, 0.1, 1.0, flown=True,
                               with_gradient=True)
        assert warm.reused - before == reused
        assert abs(got.margin - ref.margin) <= 1e-9
        np.testing.assert_array_equal(got.active_pois, ref.active_pois)
        np.testing.assert_allclose(got.lam, ref.lam, rtol=0, atol=1e-9)
        for g, r in zip(got.speeds, ref.speeds):
            np.testing.assert_allclose(g, r, rtol=0, atol=1e-7)
        for g, r in zip(got.gradient.waypoints, ref.gradient.waypoints):
            np.testing.assert_allclose(g, r, rtol=0, atol=1e-6)


def test_a_warm_store_starts_cold_when_the_lp_changes_shape():
    """Another kept-POI set or another number of segments: no basis of the wrong shape."""
    rng = np.random.default_rng(2)
    paths, pois, phi, c = _random_team(rng, n_robots=1)
    warm = WarmStart()
    solve_max_margin(paths, pois, phi, c, 0.1, 0.1, 1.0, warm=warm)
    phi2 = phi.copy()
    phi2[0] = 0.0                                  # one POI fewer is kept
    prof = solve_max_margin(paths, pois, phi2, c, 0.1, 0.1, 1.0, warm=warm)
    assert warm.cold == 2 and warm.warm == 0
    again = solve_max_margin(paths, pois, phi2, c, 0.1, 0.1, 1.0, warm=warm)
    assert warm.warm == 1 and abs(again.margin - prof.margin) <= 1e-12
    warm.clear()
    solve_max_margin(paths, pois, phi2, c, 0.1, 0.1, 1.0, warm=warm)
    assert warm.cold == 3


def test_the_guard_certificate_bounds_the_moved_optimum_from_below():
    """SPEEDLP §9.2: the last profile on moved paths never claims more than the moved LP."""
    rng = np.random.default_rng(9)
    held = 0
    for _ in range(5):
        paths, pois, phi, c = _random_team(rng)
        est = np.vstack([phi * rng.uniform(0.8, 1.2, phi.size) for _ in paths])
        tp = team_profiles(paths, pois, est, c, 0.1, 0.1, 1.0, flown=True)
        same = margin_lower_bounds(paths, tp.profiles, pois, est, c, 0.1)
        # On the paths it was solved on, the flown profile reaches its optimum.
        np.testing.assert_allclose(same, tp.estimated_margins, rtol=0, atol=1e-8)
        for scale in (1e-4, 1e-3, 1e-2):
            moved = [p + rng.normal(0, scale, p.shape) for p in paths]
            lb = margin_lower_bounds(moved, tp.profiles, pois, est, c, 0.1)
            opt = team_profiles(moved, pois, est, c, 0.1, 0.1, 1.0).estimated_margins
            assert np.all(lb <= opt + 1e-9)
            held += int(np.sum(lb >= tp.estimated_margins - 1e-9))
    assert held > 0          # the certificate does answer some moves
    with pytest.raises(ConfigError, match='last'):
        guard_margins(paths, pois, est, c, 0.1, 0.1, 1.0, floors=np.zeros(len(paths)),
                      last=tp.profiles[:1])
    with pytest.raises(ConfigError, match='floors'):
        guard_margins(paths, pois, est, c, 0.1, 0.1, 1.0, floors=[0.0])


@pytest.mark.parametrize('name, steps', [('ch7_hardware', 60), ('ch5_multi_pic', 12)])
def test_the_guard_decides_as_the_lps_would(name, steps, monkeypatch):
    """
    The certificate, the warm guard and its early end give the verdicts of cold solves.

    From shaping's first step every guard round is recomputed with a cold LP for every
    robot, and the set of moving waypoints after the guard must be the same.  Rounds that
    end with every waypoint stopped leave rows unsolved (``enough``); both scenarios
    have some.
    """
    # The per-step schedule: the reference below moves by one step of (2.17); the held
    # blocks of the scenarios' default schedules are checked in test_persistent_sim.
    sc = load_scenario(os.path.join(CONFIG, f'{name}.yaml'),
                       overrides={'phases.learning_laps': 0, 'phases.shaping_every': 1,
                                  'persistent.profile_every': 1})
    team = Team(sc)
    checked = asked = undecided = 0
    orig = team._guard
    verdicts = engine_module.guard_margins

    def counted(*args, **kw):
        nonlocal undecided
        verdict = verdicts(*args, **kw)
        undecided += int((~verdict.decided).sum())
        return verdict

    monkeypatch.setattr(engine_module, 'guard_margins', counted)

    def guard(u, moving, **kw):
        nonlocal checked, asked
        u_copy = u.copy()
        got = orig(u, moving, **kw)
        # The reference: the same rule with a cold LP in every round, no certificate.
        ref_u, ref_moving = u_copy, moving.copy()
        pc, dt = sc.persistent, sc.dt
        floor = guard_floors(team.S_hat)
        for _ in range(kw.get('rounds', 3)):
            if not ref_moving.any():
                break
            new = sc.region.project(team.waypoints + dt * ref_u)
            paths = [new[a:b] for a, b in zip(team.offsets[:-1], team.offsets[1:])]
            tp = team_profiles(paths, pc.pois, team._ph, pc.c, pc.rho, pc.v_min, pc.v_max)
            asked += len(paths)
            bad = ~(tp.estimated_margins >= floor)
            if not bad.any():
                break
            worse = np.zeros(len(pc.pois), dtype=bool)
            for r in np.flatnonzero(bad):
                worse[tp.profiles[r].active_pois] = True
            stop = segments_near(team.waypoints, new, pc.pois[worse], float(pc.rho.max()),
                                 team.nxt, team.prv) & ref_moving
            if not worse.any() or not stop.any():
                ref_moving[:] = False
                break
            ref_moving &= ~stop
            ref_u[stop] = 0.0
        else:
            ref_moving[:] = False
        np.testing.assert_array_equal(got, ref_moving)
        checked += 1
        return got

    team._guard = guard
    for _ in range(steps):
        team.step(shaping=True)
    # Some rows were certified or left undecided: fewer LPs than robots x rounds.
    assert checked >= 0.8 * steps and team.guard_rows_solved < asked
    assert undecided > 0


def test_threads_change_no_result():
    """
    ``set_lp_threads``: the rows' solves in threads give the answers of one thread.

    ch. 5 from shaping's first step (10 robots, each with its own estimate): the update
    LPs and the guard's trial LPs of 6 steps, in one thread and in three, bit for bit.
    """
    def run(threads):
        previous = set_lp_threads(threads)
        try:
            # The per-step schedule, so that each of the 6 steps runs the guard.
            sc = load_scenario(os.path.join(CONFIG, 'ch5_multi_pic.yaml'),
                               overrides={'phases.learning_laps': 0, 'phases.shaping_every': 1,
                                          'persistent.profile_every': 1})
            team = Team(sc)
            rows = [team.step(shaping=True) for _ in range(6)]
            return rows, team.waypoints.copy(), team.S_hat.copy(), team.guard_rows_solved
        finally:
            set_lp_threads(previous)

    one, three = run(1), run(3)
    for a, b in zip(one[0], three[0]):
        for f in dataclasses.fields(a):
            np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name), f.name)
    np.testing.assert_array_equal(one[1], three[1])
    np.testing.assert_array_equal(one[2], three[2])
    assert one[3] == three[3] > 0
    with pytest.raises(ConfigError, match='lp_threads'):
        set_lp_threads(0)


def test_guard_floors_keep_a_relative_slack_and_no_floor_for_infinite_margins():
    """The floor is S_hat - 1e-9 max(1, |S_hat|); +inf (nothing of interest) and NaN: none."""
    got = guard_floors([1.0, -2.0, 3e3, 0.0, np.inf, np.nan])
    want = [1.0 - 1e-9, -2.0 - 2e-9, 3e3 - 3e-6, -1e-9, -np.inf, -np.inf]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
    assert guard_floors(0.5).shape == ()
