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
``infopath report``'s V and estimate-error figures against the in-process simulator.

A fresh ch. 7 graph is recorded (``infopath launch --record``) with no learning lap and 20
path-shaping steps (~10 s), so every robot's path controller publishes its share of V on
every step; the committed sample bag (``bags/ch7_sample``, learning only) has the
estimates of 200+ learning steps and the truth (``field_truth``). The lock step makes the
graph compute what the simulator computes, so the tolerance is 1e-9 relative (1e-12
absolute for values near 0); the runs agree to the last bits today.
"""

import json
from pathlib import Path
import re
import subprocess
import sys

from _fixtures import kept_figures, set_args
from infopath_ros.bag import report
from infopath_ros.core.collision.reshaping_zones import arc_positions, ReshapingArbiter, team_zones
from infopath_ros.core.engine import Team
from infopath_ros.core.rules import shaping_moves
from infopath_ros.core.scenario import load_scenario
from infopath_ros.ros import conversions as cv
from infopath_ros.sim.runner import run as run_sim
import numpy as np
import pytest
from test_bag_graph import _cloud, _independent, _stamp_steps

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / 'config' / 'ch7_hardware.yaml'
SAMPLE = ROOT / 'bags' / 'ch7_sample'
# The sample bag was recorded on the per-step schedule (ch. 7's default before 5:5).
SAMPLE_SCHEDULE = {'phases.shaping_every': 1, 'persistent.profile_every': 1}
SHAPING = 20
OVERRIDES = {'phases.learning_laps': 0, 'phases.shaping_steps': SHAPING}
RTOL, ATOL = 1e-9, 1e-12


def _record(d, sets):
    """Launch ch. 7 with ``sets`` at 1x, recording ``d/bag``; return the run's summary."""
    cmd = [sys.executable, '-m', 'infopath_ros.graph.launch', str(SCENARIO), '--sim-time', '1.0',
           '--record', str(d / 'bag'), '--out', str(d / 'run'), '--timeout', '90',
           *set_args(sets)]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=150)
    assert res.returncode == 0, res.stderr[-3000:] + res.stdout[-3000:]
    return json.loads((d / 'run' / 'summary.json').read_text())


@pytest.fixture(scope='module')
def shaping_bag(tmp_path_factory):
    """Record the ch. 7 graph over 20 shaping steps; return (bag, report summary)."""
    d = tmp_path_factory.mktemp('shaping')
    # At 1x the 20 steps last 0.2 s: the clock's start barrier waits for the recorder to
    # match every topic (graph.record), so none loses its first steps (before it, a
    # loaded CI run lost a topic and this test ran at 0.2x).
    assert _record(d, OVERRIDES)['complete']
    summary = report.report(d / 'bag', d / 'report')
    assert summary == json.loads((d / 'report' / 'summary.json').read_text())
    return d, summary


def _errors(a_hat, a_true):
    return np.linalg.norm(a_hat - a_true, axis=-1) / np.linalg.norm(a_true)


def test_v_of_the_recorded_graph_is_the_simulators_v(shaping_bag):
    d, summary = shaping_bag
    assert 'lyapunov.png' in summary['figures'] and summary['skipped'] == {}
    assert (d / 'report' / 'lyapunov.png').stat().st_size > 5000
    sc = load_scenario(SCENARIO, overrides=OVERRIDES)
    sim = run_sim(sc, quiet=True, figures=False)
    rows = sim['history']
    ind = _independent(d / 'bag', topics={'/robot1/lyapunov', '/robot2/lyapunov'})
    # One share per move step of shaping (the state of step k; step 20 is 'done'): the
    # path controllers compute V's shares where they move, every shaping_every-th step.
    moves = [k for k in range(SHAPING) if shaping_moves(k, sc.shaping_every)]
    assert sc.shaping_every == 1 or len(moves) < SHAPING
    shares = []
    for r in (1, 2):
        msgs = ind[f'/robot{r}/lyapunov']
        assert _stamp_steps(msgs) == moves, r
        shares.append(np.array([[_cloud(m)['V'][0], _cloud(m)['H'][0]] for m in msgs]))
    total = shares[0] + shares[1]
    want = np.array([[rows[k]['V'], rows[k]['H']] for k in moves])
    np.testing.assert_allclose(total, want, rtol=RTOL, atol=0)
    # The report's numbers: its V is that sum, its rise check that of the simulator's V.
    assert summary['V_steps'] == len(moves)
    assert summary['final_V'] == pytest.approx(total[-1, 0], rel=1e-15)
    assert summary['final_H'] == pytest.approx(total[-1, 1], rel=1e-15)
    for r in (1, 2):
        assert summary['final_V_per_robot'][str(r)] == shares[r - 1][-1, 0]
    rises = [max(0.0, (b - a) / abs(a)) for a, b in zip(want[:-1, 0], want[1:, 0])]
    assert summary['V_max_relative_rise'] == pytest.approx(max(rises), abs=ATOL)
    assert summary['V_non_increasing'] == (max(rises) <= report.V_RISE_TOL)


_UNIT = re.compile(r'\[[^\]]+\]|no unit')


@pytest.mark.parametrize('which', ['shaping', 'sample'])
def test_every_axis_of_the_report_names_its_unit(shaping_bag, tmp_path, which):
    """Issue #20's "every axis labelled with its unit"; V's is phi m^4, as infopath sim's."""
    bag = shaping_bag[0] / 'bag' if which == 'shaping' else SAMPLE
    with kept_figures() as drawn:
        summary = report.report(bag, tmp_path)
    assert set(drawn) == set(summary['figures']) and len(drawn) >= 5
    for name, fig in drawn.items():
        data = [ax for ax in fig.axes if ax.get_lines() or ax.images or ax.collections]
        assert data, name
        for ax in data:
            first_col = ax.get_subplotspec().colspan.start == 0
            # A panel right of another in its row shares that one's y label (paths.png).
            assert _UNIT.search(ax.get_ylabel()) or (not first_col and not ax.get_ylabel()), \
                (name, ax.get_ylabel())
            # Stacked panels share the bottom one's time axis.
            xs = [ax] + list(ax.get_shared_x_axes().get_siblings(ax))
            assert any(_UNIT.search(a.get_xlabel()) for a in xs), (name, ax.get_xlabel())
    if which == 'shaping':
        labels = [ax.get_ylabel() for ax in drawn['lyapunov.png'].axes]
        assert labels == ['V (team) [phi m^4]', 'V_r (share) [phi m^4]', 'H (team) [phi m^4]']


def test_estimate_errors_of_the_recorded_graph_are_the_simulators(shaping_bag):
    d, summary = shaping_bag
    assert 'estimates.png' in summary['figures']
    sc = load_scenario(SCENARIO, overrides=OVERRIDES)
    team = Team(sc)
    a_hat, consensus = [team.a_hat.copy()], [team.metrics().consensus_error]
    for _ in range(SHAPING):
        m = team.step(shaping=True)
        a_hat.append(team.a_hat.copy())
        consensus.append(m.consensus_error)
    data = report.load_bag(d / 'bag')
    (truth,) = [v['a'] for _, v in data['series']['/field_truth']]
    np.testing.assert_array_equal(truth, sc.a_true)
    t, _, got_consensus, error = report.estimate_series(
        report._robots(data['series'], 'estimate'), truth)
    steps = np.round(t / sc.dt).astype(int)
    assert list(steps[:SHAPING + 1]) == list(range(SHAPING + 1))
    np.testing.assert_allclose(error[:SHAPING + 1], _errors(np.array(a_hat), sc.a_true),
                               rtol=RTOL, atol=ATOL)
    # ch. 7: D_max infinite and l_const = 1, so the unit-weight consensus error is the
    # simulator's.
    assert np.isinf(sc.gains.D_max) and sc.gains.l_const == 1.0
    np.testing.assert_allclose(got_consensus[:SHAPING + 1], consensus, rtol=RTOL, atol=ATOL)
    # The summary's final errors: the estimates of the newest step that every robot's
    # estimate in the bag has, read independently. (The newest estimate of each robot is
    # not it: the recording can stop between the two robots' messages of a step, and one
    # step later the estimate differs by ~1e-12, which once failed a CI run.)
    ind = _independent(d / 'bag', topics={'/robot1/estimate', '/robot2/estimate'})
    by_step = {r: dict(zip(_stamp_steps(ind[f'/robot{r}/estimate']),
                           ind[f'/robot{r}/estimate'])) for r in (1, 2)}
    last_common = max(set(by_step[1]) & set(by_step[2]))
    for r in (1, 2):
        last = _cloud(by_step[r][last_common])['a_hat']
        assert summary['final_estimate_errors'][str(r)] == pytest.approx(
            _errors(last, sc.a_true), rel=1e-12)


def test_estimate_errors_of_the_sample_bag_are_the_simulators_over_learning(tmp_path):
    summary = report.report(SAMPLE, tmp_path)
    assert 'estimates.png' in summary['figures']
    sc = load_scenario(SCENARIO, overrides=SAMPLE_SCHEDULE)
    data = report.load_bag(SAMPLE)
    (truth,) = [v for _, v in data['series']['/field_truth']]
    np.testing.assert_array_equal(truth['a'], sc.a_true)
    np.testing.assert_array_equal(np.column_stack([truth['x'], truth['y']]), sc.basis.centres)
    t, _, consensus, error = report.estimate_series(
        report._robots(data['series'], 'estimate'), truth['a'])
    steps = np.round(t / sc.dt).astype(int)
    assert list(steps) == list(range(len(steps))) and len(steps) >= 200
    team = Team(sc)
    want_err, want_cons = [_errors(team.a_hat, sc.a_true)], [team.metrics().consensus_error]
    for _ in steps[1:]:
        m = team.step(shaping=False)
        want_err.append(_errors(team.a_hat, sc.a_true))
        want_cons.append(m.consensus_error)
    assert np.all(team.laps < sc.learning_laps)           # learning throughout
    np.testing.assert_allclose(error, want_err, rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(consensus, want_cons, rtol=RTOL, atol=ATOL)
    # Two seconds of learning (part of the first lap) already lower the error by > 10 %.
    assert error[-1].max() < 0.9 * error[0].min()
    assert summary['final_estimate_errors'] == {'1': error[-1, 0], '2': error[-1, 1]}


def test_series_helpers_against_loops():
    rng = np.random.default_rng(17)
    est = {r: [(0.01 * k, {'a_hat': rng.uniform(0, 5, 6)}) for k in range(7)] for r in (1, 2, 3)}
    del est[2][3]                                      # robot 2 misses step 3
    a = rng.uniform(0, 5, 6)
    t, spread, consensus, error = report.estimate_series(est, a)
    assert np.allclose(t, [0.01 * k for k in (0, 1, 2, 4, 5, 6)])
    for i, k in enumerate((0, 1, 2, 4, 5, 6)):
        rows = {r: {round(tt, 6): v['a_hat'] for tt, v in est[r]}[round(0.01 * k, 6)]
                for r in est}
        c = sum(np.sqrt(sum((x - y) ** 2 for x, y in zip(rows[r], rows[q])))
                for r in rows for q in rows if q != r)
        assert consensus[i] == pytest.approx(c, rel=1e-12)
        mean = sum(rows.values()) / 3
        assert spread[i] == pytest.approx(max(abs(rows[r] - mean).max() for r in rows))
        for j, r in enumerate(rows):
            assert error[i, j] == pytest.approx(
                np.sqrt(((rows[r] - a) ** 2).sum() / (a ** 2).sum()), rel=1e-12)
    with pytest.raises(ValueError, match='field_truth: expected 6'):
        report.estimate_series(est, a[:5])
    shares = {r: [(0.01 * k, {'V': [10.0 * r - k], 'H': [float(r)]}) for k in range(4)]
              for r in (1, 2)}
    t, V, H, v_r = report.lyapunov_series(shares)
    np.testing.assert_array_equal(V, [30.0 - 2 * k for k in range(4)])
    np.testing.assert_array_equal(H, [3.0] * 4)
    assert v_r.shape == (4, 2)
    assert report.max_relative_rise([4.0, 3.0, 3.0, 1.0]) == 0.0
    assert report.max_relative_rise([4.0, 5.0, 3.0, 3.3]) == pytest.approx(0.25)
    assert report.max_relative_rise([0.0, 1.0]) == np.inf
    assert report.max_relative_rise([2.0]) == 0.0


def _zone_cloud(zones):
    msg = cv.zones_to_msg(zones, sample_m=0.01, stamp=cv.stamp_of_step(0, epoch_s=0.0, dt=0.01))
    return cv.cloud_from_msg(msg)


def test_zone_occupancy_of_the_sample_bag_is_the_arbiters():
    """0 safety violations: at most one robot per zone, step by step what zone_at says."""
    sc = load_scenario(SCENARIO, overrides=SAMPLE_SCHEDULE)
    data = report.load_bag(SAMPLE)
    s = data['series']
    progress, wps = report._robots(s, 'progress'), report._robots(s, 'waypoints')
    t, occ, ids = report.zone_occupancy(report._team(s, 'zones'), progress, wps)
    assert len(t) >= 200 and list(ids) == [0]
    # Independent: the in-process simulator's arbiter of the scenario (its zones, not the
    # bag's points) and each robot's zone from its arc position (zone_at).
    zones = ReshapingArbiter.for_team(Team(sc)).zones
    assert zones.n_zones == 1
    want = []
    for tk in t:
        inside = 0
        for r in (1, 2):
            p = {round(x, 6): v for x, v in progress[r]}[round(tk, 6)]
            w = {round(x, 6): v for x, v in wps[r]}[round(tk, 6)]
            w = np.column_stack([w['x'], w['y']])
            pos, _, _ = arc_positions(w, [0, len(w)], [[p['x'][0], p['y'][0]]],
                                      [int(p['target'][0])])
            inside += int(zones.zone_at(r - 1, pos[0]) == 0)
        want.append(inside)
    np.testing.assert_array_equal(occ[:, 0], want)
    assert occ.max() == 1 and occ.sum() > 100       # somebody is in the zone most steps


def test_zone_occupancy_counts_a_robot_only_on_its_own_share():
    # Two crossing paths: robot 0 horizontal, robot 1 vertical, safety radius 0.1.
    a = np.array([[0.0, 0.5], [1.0, 0.5], [1.0, 0.6], [0.0, 0.6]])
    b = np.array([[0.5, 0.0], [0.6, 0.0], [0.6, 1.0], [0.5, 1.0]])
    zones = team_zones([a, b], 0.1)
    cloud = _zone_cloud(zones)
    iv = report.zone_intervals(cloud, a, 1)
    share = zones.share(0, 0)
    assert len(iv) == len(share)
    for (z, start, length), (lo, hi) in zip(iv, share):
        assert z == 0 and start == pytest.approx(lo % zones.lengths[0], abs=1e-9)
        assert length == pytest.approx(hi - lo, abs=1e-9)

    def occupancy(s0, s1):
        pos = [zones.point(0, s0), zones.point(1, s1)]
        prog = {r + 1: [(0.0, {'x': [p[0]], 'y': [p[1]],
                               'target': [int(np.searchsorted(np.cumsum(np.linalg.norm(
                                   np.roll(w, -1, 0) - w, axis=1)), s % zones.lengths[r],
                                   side='right') + 1) % len(w)]})]
                for r, (p, w, s) in enumerate(zip(pos, (a, b), (s0, s1)))}
        wps = {r + 1: [(0.0, {'x': w[:, 0], 'y': w[:, 1]})] for r, w in enumerate((a, b))}
        return report.zone_occupancy([(0.0, cloud)], prog, wps)[1][0, 0]

    lo0, hi0 = zones.share(0, 0)[0]
    lo1, hi1 = zones.share(1, 0)[0]
    assert occupancy(0.5 * (lo0 + hi0), 0.5 * (lo1 + hi1)) == 2      # a violation shows
    assert occupancy(0.5 * (lo0 + hi0), lo1 - 0.02) == 1             # 2 cm before its share
    assert occupancy(hi0 + 0.02, lo1 - 0.02) == 0
    with pytest.raises(ValueError, match='zones: a point of robot 1 is'):
        report.zone_intervals(cloud, a + 0.01, 1)


def test_margins_are_placed_at_the_step_of_their_speed_profiles():
    data = report.load_bag(SAMPLE)
    s = data['series']
    margins, profiles = report._team(s, 'margins'), report._robots(s, 'speed_profile')
    t, t_true = report.margin_times(margins, report._team(s, 'margin_true'), profiles,
                                    data['logged'])
    assert len(t) == len(margins) == 199 and np.all(np.diff(t) > 0)
    by = {r: {round(x, 6): v['S_hat'][0] for x, v in items} for r, items in profiles.items()}
    for tk, (_, v) in zip(t, margins):
        assert list(v) == [by[r][round(tk, 6)] for r in (1, 2)]
    assert len(t_true) == 20 and np.all(np.isin(np.round(t_true, 6), np.round(t, 6)))


def test_unhold_repeats_a_held_message_for_each_step_it_holds_for():
    a, b = {'x': np.zeros(3), 'hold': np.full(3, 2.0)}, {'x': np.ones(3)}
    out = report.unhold([(10.0, a), (10.03, b)], 0.01)
    assert [round(t, 9) for t, _ in out] == [10.0, 10.01, 10.02, 10.03]
    assert [v is a for _, v in out] == [True, True, True, False]
    assert 'hold' not in a


def test_a_bag_of_the_multi_rate_schedule_has_every_step_of_its_held_messages(tmp_path):
    """
    Held messages (ros.lockstep) in a bag: ``infopath report`` sees every step of them.

    On a 4:3 schedule shaping from step 0 the path controllers publish ``waypoints`` only
    after the moves and the persistent nodes their profiles only when they change; the
    report files each one under every step it holds for, so the paths and profiles have
    every step, the mission's per-step margins fall on their steps, and the final paths
    are the mission's.
    """
    steps = 21
    sets = {'phases.learning_laps': 0, 'phases.shaping_steps': steps,
            'phases.shaping_every': 4, 'persistent.profile_every': 3}
    run = _record(tmp_path, sets)
    assert run['complete'] and run['final_step'] == steps
    data = report.load_bag(tmp_path / 'bag')
    s = data['series']
    for r in (1, 2):
        # published at start-up and after the 6 moves (steps 0, 4, ..., 20)
        assert data['topics'][f'/robot{r}/waypoints']['count'] == 7
        for name, last in (('waypoints', steps), ('speed_profile', steps)):
            ts = np.array([t for t, _ in s[f'/robot{r}/{name}']])
            assert list(np.round((ts - ts[0]) / 0.01).astype(int)) == list(range(last + 1)), name
        assert data['topics'][f'/robot{r}/speed_profile']['count'] < steps
    margins, profiles = report._team(s, 'margins'), report._robots(s, 'speed_profile')
    t, _ = report.margin_times(margins, report._team(s, 'margin_true'), profiles,
                               data['logged'])
    assert len(t) == len(margins) == steps + 1 and np.all(np.diff(t) > 0)
    by = {r: {round(x, 6): v['S_hat'][0] for x, v in items} for r, items in profiles.items()}
    for tk, (_, v) in zip(t, margins):
        assert list(v) == [by[r][round(tk, 6)] for r in (1, 2)]
    summary = report.report(tmp_path / 'bag', tmp_path / 'report')
    for r in (1, 2):
        np.testing.assert_array_equal(summary['final_paths'][str(r)],
                                      run['robots'][r - 1]['final_path'])
