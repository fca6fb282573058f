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
Tests of persistent sensing in the simulator (SPEC §6, thesis ch. 3, 5 and 7).

The estimated margin under the persistent controller with the guard may only change
through the estimate itself (the paths never lower it): we allow 2e-3 per step, ten
times the largest drop measured on ch3 (4.7e-4, the adaptation still refining a_hat).
"""

import copy
import os

from infopath_ros.core.engine import Team
from infopath_ros.core.errors import ConfigError
from infopath_ros.core.rules import learning_done
from infopath_ros.core.scenario import load_scenario, parse_scenario
from infopath_ros.core.speed_lp import margin_of_profile, solve_max_margin
from infopath_ros.sim.runner import metric_columns, run
import numpy as np
import pytest
import yaml

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')


def _load(name, **over):
    return load_scenario(os.path.join(CONFIG, name), overrides=over)


@pytest.fixture(scope='module')
def ch3():
    return run(_load('ch3_single_pic.yaml'), quiet=True, figures=False)


def _series(s, key, phase=None):
    return np.array([r[key] for r in s['history'] if phase is None or r['phase'] == phase],
                    dtype=float)


def _assert_v_non_increasing_in_both_phases(s):
    """
    Theorems 2, 4 (and 1, 3 while learning): V never rises, in learning nor in shaping.

    Tolerance as test_core_engine's, 1e-10 of max |V|; and V really falls in each phase.
    """
    for phase in ('learning', 'shaping'):
        V = _series(s, 'V', phase)
        assert len(V) > 10, phase
        dv = np.diff(V)
        assert dv.max() <= 1e-10 * np.abs(V).max(), (phase, dv.max(), int(dv.argmax()))
        assert V[-1] < V[0], phase


def _assert_weighted_waypoint_error_tends_to_zero(s, ratio):
    """
    Theorems 2, 4 (i): I_i ||M_i e_i + alpha_i|| (as plotted) ends under ratio x its largest.

    Its largest in shaping, not its first value (as docs/thesis.md's row reads it): on a
    multi-rate schedule the guard may stop every waypoint of the first block, and then
    the series starts at 0.
    """
    weighted = _series(s, 'mean_waypoint_error_moving_true', 'shaping')
    est = _series(s, 'mean_waypoint_error_moving_est', 'shaping')
    everyone = _series(s, 'mean_waypoint_error_true', 'shaping')
    assert np.all(weighted <= everyone + 1e-15) and np.all(est >= 0)
    assert weighted.max() > 0
    for x in (weighted, est):
        assert x[-1] <= ratio * x.max(), (x.max(), x[-1])


def test_ch3_v_never_rises_in_either_phase(ch3):
    _assert_v_non_increasing_in_both_phases(ch3)


def test_ch3_true_margin_starts_negative_and_ends_positive(ch3):
    true = _series(ch3, 'margin_true')
    assert true[0] < 0 and true[-1] > 0, (true[0], true[-1])


def test_estimated_margin_never_lowered_by_the_paths(ch3):
    est = _series(ch3, 'margin_est', 'shaping')
    drops = np.diff(est)
    assert drops.min() > -2e-3, drops.min()
    assert est[-1] > est[0] + 1.0          # and it really rises


def test_first_order_switch_alone_chatters_and_the_guard_removes_it():
    """The thesis's rule (3.4) without the guard lets the margin fall through moves."""
    sc = _load('ch3_single_pic.yaml', **{'phases.shaping_steps': 120, 'persistent.guard': False})
    est = _series(run(sc, quiet=True, figures=False), 'margin_est', 'shaping')
    assert np.diff(est).min() < -0.5       # docs/persistent.md


def test_reported_margin_is_that_of_the_profile_flown(ch3):
    sc = _load('ch3_single_pic.yaml')
    path = np.array(ch3['robots'][0]['final_path'])
    speeds = np.array(ch3['robots'][0]['speed_profile'])
    assert speeds.shape == (len(path),)
    pc = sc.persistent
    assert np.all(speeds >= pc.v_min[0] - 1e-9) and np.all(speeds <= pc.v_max[0] + 1e-9)
    phi = sc.basis.evaluate(pc.pois) @ sc.a_true
    rep = margin_of_profile([path], [speeds], pc.pois, phi, pc.c, pc.rho)
    assert rep.margin == pytest.approx(ch3['margin_true_final'], rel=1e-9)
    assert ch3['robots'][0]['period'] == pytest.approx(float(np.sum(
        np.linalg.norm(np.roll(path, -1, 0) - path, axis=1) / speeds)), rel=1e-9)


def test_accumulation_is_integrated_and_bounded_once_stable(ch3):
    z_max = _series(ch3, 'Z_max')
    z_mean = _series(ch3, 'Z_mean')
    assert np.all(z_mean <= z_max + 1e-12) and np.all(z_mean >= 0)
    # Stable at the end: the peak does not grow. Z_max rises and falls with every lap
    # (0.94 s, 94 steps, at the end), so compare the peaks of two windows longer than a
    # lap, not two instants: Z_max[-1] against Z_max[-150] only compares two phases of
    # the lap (on 2026-12-22, another machine's rounding moved them: 25.5 against 24.4,
    # with window peaks 31.2 against 36.9).
    true = _series(ch3, 'margin_true')
    assert true[-150:].min() > 0
    period_steps = ch3['robots'][0]['period'] / ch3['scenario']['dt']
    assert 150 > period_steps
    assert z_max[-150:].max() <= z_max[-300:-150].max() + 1e-9
    assert len(ch3['Z_final']) == len(ch3['pois'])


def test_team_scenario_columns_and_summary():
    sc = _load('ch7_hardware.yaml', **{'phases.shaping_steps': 30, 'quadrature.resolution': 64})
    s = run(sc, quiet=True, figures=False)
    cols = metric_columns(sc)
    for c in ('margin_true', 'margin_est', 'Z_mean', 'Z_max', 'margin_est_r1', 'margin_est_r2'):
        assert c in cols
        assert c in s['history'][-1]
    assert len(s['pois']) == 100
    for r in s['robots']:
        assert len(r['speed_profile']) == len(r['final_path']) == 44
        assert r['period'] > 0
    # estimates agree after consensus, so do the robots' estimated margins
    last = s['history'][-1]
    assert last['margin_est_r1'] == pytest.approx(last['margin_est_r2'], rel=1e-3, abs=1e-3)


def test_ch7_runs_to_the_thesis_1130_shaping_iterations_by_default():
    """
    ch. 7 shapes for the thesis's 1,130 iterations by default, without a collision.

    ``config/ch7_hardware.yaml`` as loaded has the count of fig. 7-13f and the snapshots
    of fig. 7-13a-f, and a run of it really shapes that long.
    """
    from infopath_ros.cli import thesis

    sc = _load('ch7_hardware.yaml')
    assert sc.shaping_steps == 1130
    assert tuple(sc.shaping_snapshots) == (1, 10, 30, 120, 210, 1130)
    ch7 = next(r for r in thesis.RUNS if r.name == 'ch7_hardware')
    assert (sc.shaping_steps, tuple(sc.shaping_snapshots)) == (ch7.shaping_steps,
                                                               ch7.shaping_snapshots)
    # The field is consumed as the controller models it unless the scenario says otherwise.
    np.testing.assert_array_equal(sc.persistent.rho_consume, sc.persistent.rho)
    s = run(sc, quiet=True, figures=False)
    phases = [r['phase'] for r in s['history']]
    assert phases.count('shaping') == 1130 == s['shaping_steps']
    assert phases.count('learning') == s['learning_steps'] + 1
    assert {k for ph, k in s['snapshots'] if ph == 'shaping'} == {1, 10, 30, 120, 210, 1130}
    assert s['collision']['collisions'] == 0
    assert min(r['min_separation'] for r in s['history']) > 0
    # What the thesis proves holds over the whole of that run (figs. 7-7 .. 7-9): V never
    # rises, and the I_i-weighted waypoint error goes to 0 (0.044 to 0 today).
    _assert_v_non_increasing_in_both_phases(s)
    _assert_weighted_waypoint_error_tends_to_zero(s, 1e-6)


def test_ch5_consensus_settles_before_shaping_and_the_waypoint_error_goes_to_0():
    """
    ch. 5 as configured (10 robots, 400 shaping iterations on its schedule 10:10).

    The thesis's consensus error "converges to zero" during learning (fig. 5-3). Ours ends
    learning at 2.4 % of its peak (37 of 1534) under every stated reading: docs/thesis.md
    "Why ch. 5's consensus differs", row (a), computed by bench/thesis_consensus.py. So
    this pins the tolerance the computation reaches, 2.5 % of the peak, the peak inside
    learning, and the convergence going on in shaping to the comparison row's bound (1e-3
    of the peak). V never rises, and the I_i-weighted waypoint error (fig. 5-5) ends
    under 1.5 % of its largest value.
    """
    s = run(_load('ch5_multi_pic.yaml'), quiet=True, figures=False)
    c_learn, c_all = _series(s, 'consensus_error', 'learning'), _series(s, 'consensus_error')
    peak = c_all.max()
    assert c_learn.max() == peak > 0
    assert c_learn[-1] <= 0.025 * peak, c_learn[-1] / peak
    assert c_all[-1] <= 1e-3 * peak, c_all[-1] / peak
    _assert_v_non_increasing_in_both_phases(s)
    _assert_weighted_waypoint_error_tends_to_zero(s, 0.015)


def test_the_field_is_consumed_with_rho_consume_and_the_controller_keeps_rho():
    """
    ``rho_consume`` changes the simulated field only, the controller keeps ``rho``.

    Thesis §7.2: 0.126 on the robots, 0.12 in the controller. The paths, profiles,
    margins and V are those of ``rho``, and a wider consuming footprint leaves no POI with
    more Z (the Lindley step (6.1) is monotone in the consumption). Set equal to ``rho``
    it is the default run exactly.
    """
    over = {'phases.learning_laps': 0, 'phases.shaping_steps': 40, 'quadrature.resolution': 48}
    base = run(_load('ch7_hardware.yaml', **over), quiet=True, figures=False)
    same = run(_load('ch7_hardware.yaml', **over, **{'persistent.rho_consume': 0.12}),
               quiet=True, figures=False)
    wide = run(_load('ch7_hardware.yaml', **over, **{'persistent.rho_consume': 0.126}),
               quiet=True, figures=False)
    assert same['history'] == base['history'] and same['Z_final'] == base['Z_final']
    for key in ('V', 'margin_true', 'margin_est', 'moving_fraction', 'min_separation'):
        assert [r[key] for r in wide['history']] == [r[key] for r in base['history']], key
    for rb, rw in zip(base['robots'], wide['robots']):
        assert rw['final_path'] == rb['final_path'] and rw['period'] == rb['period']
    zb, zw = np.array(base['Z_final']), np.array(wide['Z_final'])
    assert (zw <= zb).all() and zw.sum() < zb.sum()
    assert all(w['Z_mean'] <= b['Z_mean'] for b, w in zip(base['history'], wide['history']))
    assert wide['scenario']['persistent']['rho_consume'] == [0.126, 0.126]


BASE = yaml.safe_load(open(os.path.join(CONFIG, 'ch3_single_pic.yaml')))


def _with(**changes):
    d = copy.deepcopy(BASE)
    for k, v in changes.items():
        cur = d
        parts = k.split('.')
        for p in parts[:-1]:
            cur = cur[p]
        cur[parts[-1]] = v
    return d


@pytest.mark.parametrize('changes,match', [
    ({'persistent.v_min': 0.0}, r'persistent\.v_min: must be > 0'),
    ({'persistent.v_min': 5.0}, r'persistent\.v_min: must be < v_max'),
    ({'persistent.c': 5.0}, r'persistent\.c: must exceed phi'),
    ({'persistent.rho': -1.0}, r'persistent\.rho: must be > 0'),
    ({'persistent.rho_consume': 0.0}, r'persistent\.rho_consume: must be > 0'),
    ({'persistent.rho_consume': 'wide'}, r'persistent\.rho_consume: must be a number'),
    ({'persistent.rho_consume': [0.05, 0.06]},
     r'persistent\.rho_consume: must be a number or a list of 1'),
    ({'persistent.pois': {'points': [[0.9, 0.9], [0.95, 0.1]]}},
     r'persistent\.pois: no point of interest has phi > 0'),
    ({'persistent.pois': {'points': [[1.5, 0.5]]}}, r'persistent\.pois\.points\[0\]'),
    ({'persistent.pois': {'points': []}}, r'persistent\.pois\.points: must be a non-empty'),
    ({'persistent.pois': {'grid': [12, 12], 'points': [[0.1, 0.1]]}}, r'exactly one'),
    ({'persistent.c': [200, 300]}, r'persistent\.c: must be a number or a list of 1'),
    ({'persistent.guard': 'yes'}, r'persistent\.guard: must be true or false'),
    ({'persistent.unknown': 1}, r'persistent\.unknown: unknown key'),
])
def test_bad_persistent_input_is_refused(changes, match):
    with pytest.raises(ConfigError, match=match):
        parse_scenario(_with(**changes))


def test_speed_is_refused_when_the_profile_sets_it():
    d = copy.deepcopy(BASE)
    d['robots'][0]['speed'] = 3.0
    with pytest.raises(ConfigError, match=r'robots\[0\]\.speed: with persistent sensing'):
        parse_scenario(d)


def test_unreachable_points_of_interest_are_reported_not_hidden():
    """A POI far from every path caps the margin at -phi_i; the run says so."""
    d = _with(**{'persistent.pois': {'points': [[0.1, 0.3], [0.05, 0.28]]},
                 'phases.shaping_steps': 5, 'quadrature.resolution': 48})
    d['robots'][0]['path'] = {'waypoints': [[0.6, 0.6], [0.9, 0.6], [0.9, 0.9], [0.6, 0.9]]}
    s = run(parse_scenario(d), quiet=True, figures=False)
    sc = parse_scenario(d)
    phi = sc.basis.evaluate(sc.persistent.pois) @ sc.a_true
    assert s['margin_true_final'] == pytest.approx(-phi.max(), rel=1e-9)


def _assert_v_and_the_estimated_margin_guaranteed(out):
    """V never rises in shaping; the paths never lower the estimated margin, which rises."""
    V = _series(out, 'V', 'shaping')
    assert np.diff(V).max() <= 1e-9 * max(1.0, abs(V).max())
    est = _series(out, 'margin_est', 'shaping')
    assert np.diff(est).min() > -2e-3
    assert est[-1] > est[0] + 1.0


def test_the_shortest_period_rule_keeps_the_guarantees(ch3):
    """
    ``persistent.shortest_period`` on ch. 3: the same properties as the default.

    V never rises in shaping, the estimated margin is never lowered by the paths, the
    reported margin is that of the profile flown, and where both runs solve the same
    LP they find the same optimum (the rule only chooses among optimal profiles).
    """
    sc = _load('ch3_single_pic.yaml', **{'persistent.shortest_period': True})
    out = run(sc, quiet=True, figures=False)
    _assert_v_and_the_estimated_margin_guaranteed(out)
    path = np.array(out['robots'][0]['final_path'])
    speeds = np.array(out['robots'][0]['speed_profile'])
    pc = sc.persistent
    phi = sc.basis.evaluate(pc.pois) @ sc.a_true
    rep = margin_of_profile([path], [speeds], pc.pois, phi, pc.c, pc.rho)
    assert abs(rep.margin - out['margin_true_final']) <= 1e-9
    # Until a point is of interest both runs fly v_max, so the first LP they solve is the
    # same (same estimate, same paths): the same optimal margin.
    a, b = _series(out, 'margin_est'), _series(ch3, 'margin_est')
    k = int(np.flatnonzero(np.isfinite(b))[0])
    assert np.isfinite(a[k]) and abs(a[k] - b[k]) <= 1e-9 * max(1.0, abs(b[k]))


def test_the_switched_waypoint_error_tends_to_zero(ch3):
    """
    Theorem 2 (i): the mean of I_i ||M_i e_i + alpha_i|| tends to 0 in shaping.

    The error of the waypoints that moved (the thesis's plotted quantity) never exceeds
    the error over all waypoints, and ends at a thousandth of where shaping began (ch. 5
    and ch. 7: in their own tests).
    """
    _assert_weighted_waypoint_error_tends_to_zero(ch3, 1e-3)


@pytest.mark.parametrize('Q', [5, 10])
def test_the_multi_rate_schedule_keeps_the_guarantees(Q):
    """
    ch. 3 on the schedules 5:5 and 5:10 (ch. 7's): V never rises, no block lowers the margin.

    ``shaping_every = 5``, ``profile_every = Q``. The guard checks each block's move (five
    held steps) against the LP, so every path flown keeps the margin of the estimate the
    guard used, ``S_hat`` of the last solve: checked here by an independent cold solve
    (``solve_max_margin``) on the paths after every block. On 5:5 every block starts on
    the paths of that solve (the margin before the block is ``S_hat`` itself), so no block
    lowers the margin; on 5:10 every other block starts on paths an earlier block moved,
    whose margin may lie above ``S_hat``, and the block may give some of that back but
    never goes below ``S_hat``, which is the guard's promise (``Team._guard``): no solve's
    ``S_hat`` is lowered by the paths. The estimate itself still moves in shaping (``b`` of
    (4.14) is taken with the block's velocity), so the margin of the next solve may dip
    without any path lowering it; and the margin rises over shaping.
    """
    sc = _load('ch3_single_pic.yaml',
               **{'phases.shaping_every': 5, 'persistent.profile_every': Q,
                  'phases.shaping_steps': 150})
    team = Team(sc)
    while not learning_done(team.laps, sc.learning_laps):
        team.step(shaping=False)
    pc, V, est, blocks, between = sc.persistent, [], [], 0, 0
    for _ in range(sc.shaping_steps):
        before, ph, floor = team.waypoints.copy(), team._ph[0].copy(), float(team.S_hat[0])
        m = team.step(shaping=True)
        V.append(m.V)
        est.append(float(m.margin_est[0]))
        if np.array_equal(team.waypoints, before):
            continue
        blocks += 1
        old, new = (solve_max_margin([w], pc.pois, ph, pc.c, pc.rho, pc.v_min, pc.v_max).margin
                    for w in (before, team.waypoints))
        assert new >= floor - 1e-9 * max(1.0, abs(floor))
        if Q == 5:
            assert old == pytest.approx(floor, rel=1e-9, abs=1e-12)
        else:
            between += old != pytest.approx(floor, rel=1e-9, abs=1e-12)
    assert blocks >= 5
    assert Q == 5 or between >= 2       # 5:10 did move between two solves
    assert np.diff(V).max() <= 1e-9 * max(1.0, np.abs(V).max())
    assert est[-1] > est[0] + 1.0
