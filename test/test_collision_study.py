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

"""Tests of the batched policy study and its CLI (thesis §6.6.1)."""

import argparse
import csv
import dataclasses
import json
import os

from infopath_ros.cli import collision_study as collision_study_cli
from infopath_ros.core.collision import study as cs_mod
from infopath_ros.core.collision.arbiter import find_cycle, POLICIES
from infopath_ros.core.collision.study import (check_step, load_collision_sets, make_cases,
                                               parse_collision_sets, random_trajectory_set,
                                               rank_policies, run_study, simulate_set,
                                               simulate_sets)
from infopath_ros.core.collision.zones import compute_collision_zones, PathTiming
import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
SETS = os.path.join(HERE, '..', 'config', 'collision_sets.yaml')


@pytest.fixture(scope='module')
def sets():
    return load_collision_sets(SETS)


@pytest.fixture(scope='module')
def reduced(sets):
    """2 sets x 5 cases x 5 policies x 2000 steps, every case traced."""
    pick = [sets[0], sets[4]]                  # 2 robots and 4 robots
    return pick, run_study(pick, n_cases=5, steps=2000, jobs=1, trace_cases=range(5))


def test_config_has_six_sets_of_two_to_four_robots(sets):
    assert len(sets) == 6
    assert {len(s.paths) for s in sets} == {2, 3, 4}
    for s in sets:
        assert s.safety_factor == 1.25 and s.n_pois == 10
        compute_collision_zones(s.paths, s.safety_radius)   # Remark 5 holds


def test_reduced_study_is_collision_and_deadlock_free(reduced):
    pick, out = reduced
    for ts in pick:
        res = out[ts.name]
        assert len(res) == 5 * len(POLICIES)
        lim = 2 * ts.safety_radius
        for r in res:
            assert r.collisions == 0 and r.deadlocks == 0 and r.graph_cycles == 0
            # Independent check from the positions themselves.
            tr = r.trace.astype(float)
            n = tr.shape[1]
            dmin = min(np.linalg.norm(tr[:, i] - tr[:, j], axis=1).min()
                       for i in range(n) for j in range(i + 1, n))
            assert dmin >= lim - 1e-6           # float32 traces
            assert abs(dmin - r.min_separation) < 1e-5
        assert sum(r.stops for r in res) > 0   # the arbiter did have to act


def test_empirical_margin_matches_trace_riemann_sum(reduced, sets):
    """Recompute coverage from the trace (independent of the simulator's bookkeeping)."""
    pick, out = reduced
    ts = pick[1]
    zones = compute_collision_zones(ts.paths, ts.safety_radius)
    cases = make_cases(ts, zones, 5, np.random.default_rng([0, 1]))
    for r in out[ts.name][:10]:
        case = cases[r.case]
        tr = r.trace.astype(float)                                      # (steps, N, 2)
        cov = np.linalg.norm(tr[:, :, None] - case.pois[None, None], axis=3) \
            <= ts.footprint_radius
        elapsed = tr.shape[0] * ts.dt
        tau = cov.sum(axis=0) * ts.dt                                   # (N, m)
        m = np.min(-case.phi + ts.consumption * tau.sum(0) / elapsed)
        # Left Riemann sums err by <= dt per footprint crossing (a handful here).
        assert abs(m - r.empirical_margin) < 0.05


def test_stopped_time_matches_trace(reduced):
    """Standing time from the profile clock vs. steps without motion in the trace."""
    pick, out = reduced
    dt = pick[0].dt
    for ts in pick:
        for r in out[ts.name]:
            tr = r.trace.astype(float)
            still = np.linalg.norm(np.diff(tr, axis=0), axis=2) < 1e-6      # (steps-1, N)
            from_trace = still.sum() * dt
            # A stop can begin and end inside a step (partial steps) and the last step
            # has no successor in the trace: <= 2 dt per stop and per robot.
            tol = 2 * dt * (r.stops + tr.shape[1]) + 1e-9
            assert abs(from_trace - r.stopped_s) <= tol
            assert (r.stopped_s > 0) == (r.stops > 0)


def test_batching_sets_together_changes_no_result(sets):
    """Sets of 2 and 4 robots in one padded batch give exactly their separate results."""
    pick = [sets[1], sets[5]]
    groups, alone = [], []
    for i, ts in zip((1, 5), pick):
        zones = compute_collision_zones(ts.paths, ts.safety_radius)
        cases = make_cases(ts, zones, 2, np.random.default_rng([3, i]))
        groups.append((ts, cases, zones, [1]))
        alone.append(simulate_set(ts, cases, POLICIES, steps=700, zones=zones, trace=[1]))
    together = simulate_sets(groups, POLICIES, steps=700)
    keys = ('case', 'policy', 'collisions', 'deadlocks', 'graph_cycles', 'min_separation',
            'empirical_margin', 'stops', 'max_stop_s', 'decisions', 'stopped_s')
    for ra, rt in zip(alone, together):
        assert len(ra) == len(rt) == 2 * len(POLICIES)
        for a, b in zip(ra, rt):
            assert [getattr(a, k) for k in keys] == [getattr(b, k) for k in keys]
            assert (a.trace is None) == (b.trace is None)
            if a.trace is not None:
                np.testing.assert_array_equal(a.trace, b.trace)
    assert sum(r.stops for r in together[1]) > 0


def test_profile_clock_lookup_inverts_path_timing(sets):
    """x_from_tau (incremental segment) against PathTiming.time, over laps and jumps."""
    rng = np.random.default_rng(7)
    ts = sets[2]
    zones = compute_collision_zones(ts.paths, ts.safety_radius)
    n = len(ts.paths)
    speeds = [[rng.uniform(ts.v_min, ts.v_max, len(p)) for p in zones.paths]
              for _ in range(3)]
    geo = cs_mod._Paths(zones.paths)
    bat = cs_mod._Batch([geo], [0, 0, 0], speeds, 4)
    tau = rng.uniform(0, 20, (3, 4))
    for k in range(300):
        # Mostly small steps (the study's case), sometimes jumps over several segments.
        tau = tau + (rng.uniform(0, 0.02, tau.shape) if k % 50 else rng.uniform(0, 9, tau.shape))
        x = bat.x_from_tau(tau)
        for b in range(3):
            tm = PathTiming(zones.paths, speeds[b])
            for r in range(n):
                assert abs(tm.time(r, x[b, r]) - tau[b, r]) < 1e-9
        back = bat.tau_from_x(np.repeat(np.arange(3), n), np.tile(np.arange(n), 3),
                              x[:, :n].ravel())
        np.testing.assert_allclose(back, tau[:, :n].ravel(), rtol=0, atol=1e-9)


def test_cycle_check_matches_graph_search():
    rng = np.random.default_rng(11)
    for _ in range(500):
        n = int(rng.integers(2, 7))
        wf = [int(k) if k != r else -1 for r, k in enumerate(rng.integers(-1, n, n))]
        edges = [(r, k) for r, k in enumerate(wf) if k >= 0]
        assert cs_mod._has_cycle(wf) == (find_cycle(edges) is not None)


def test_cases_depend_only_on_seed_and_set(sets):
    ts = sets[0]
    a = run_study([ts], n_cases=4, steps=300, policies=['greedy'], split=1)
    b = run_study([ts], n_cases=4, steps=300, policies=['greedy'], split=2)
    ma = [r.empirical_margin for r in a[ts.name]]
    mb = [r.empirical_margin for r in b[ts.name]]
    np.testing.assert_allclose(ma, mb, rtol=0, atol=0)


def test_rank_policies_by_hand():
    M = np.array([[3.0, 2.0, 1.0],
                  [1.0, 1.0, 0.0],
                  [0.0, 2.0, 2.0]])
    ranks, counts, wins = rank_policies(M)
    np.testing.assert_array_equal(ranks, [[1, 2, 3], [1, 1, 3], [3, 1, 1]])
    np.testing.assert_array_equal(counts, [[2, 0, 1], [2, 1, 0], [1, 0, 2]])
    np.testing.assert_array_equal(wins, [[0, 1, 2], [1, 0, 2], [1, 0, 0]])


def test_tunnelling_step_is_refused(sets):
    fast = dataclasses.replace(sets[0], dt=0.1)           # 0.5 m/s * 0.1 s > 0.025 m
    with pytest.raises(ValueError, match='tunnel'):
        check_step(fast)
    with pytest.raises(ValueError, match='tunnel'):
        simulate_set(fast, [], ['greedy'], steps=10)


def test_bad_set_files_are_refused():
    base = {'defaults': {'robot_radius': 0.02, 'v_min': 0.05, 'v_max': 0.5, 'dt': 0.01,
                         'footprint_radius': 0.08, 'consumption': 12.0,
                         'phi_range': [0.5, 1.5]}}
    with pytest.raises(ValueError, match='not closed'):
        parse_collision_sets(dict(base, sets=[{'robots': [
            {'waypoints': [[0, 0], [1, 0], [1, 1]]},
            {'shape': 'circle', 'center': [0.5, 0.5], 'radius': 0.2}]}]))
    with pytest.raises(ValueError, match='unknown shape'):
        parse_collision_sets(dict(base, sets=[{'robots': [
            {'shape': 'heart'}, {'shape': 'circle', 'center': [0.5, 0.5], 'radius': 0.2}]}]))
    with pytest.raises(ValueError, match='degenerate'):
        parse_collision_sets(dict(base, sets=[{'robots': [
            {'waypoints': [[0, 0], [1, 0], [0, 0]]},
            {'shape': 'circle', 'center': [0.5, 0.5], 'radius': 0.2}]}]))
    with pytest.raises(ValueError, match='tunnel'):
        parse_collision_sets({'defaults': dict(base['defaults'], dt=1.0), 'sets': [
            {'robots': [{'shape': 'circle', 'center': [0.4, 0.5], 'radius': 0.2},
                        {'shape': 'circle', 'center': [0.6, 0.5], 'radius': 0.2}]}]})


def test_cli_run_writes_outputs(tmp_path):
    parser = collision_study_cli.add_arguments(argparse.ArgumentParser())
    args = parser.parse_args(['--out', str(tmp_path / 'out'), '--sets', SETS, '--cases', '2',
                              '--steps', '400', '--quiet', '--trace', str(tmp_path / 'tr'),
                              '--trace-cases', '1', '--policies', 'all_time,min_time,greedy'])
    assert collision_study_cli.run(args) == 0
    with open(tmp_path / 'out' / 'results.csv', encoding='utf-8') as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6 * 2 * 3
    for k in ('set', 'case', 'policy', 'collisions', 'deadlocks', 'min_separation',
              'empirical_margin', 'stops'):
        assert k in rows[0]
    summ = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    assert summ['instances'] == 36 and summ['collision_instances'] == 0
    assert sum(summ['ranking_counts']['greedy']) == 12
    # Every case has one sole winner or a tie for first; a sole first is a first place.
    assert sum(summ['sole_first_places'].values()) + summ['cases_tied_for_first'] == 12
    for p in ('all_time', 'min_time', 'greedy'):
        assert summ['sole_first_places'][p] <= summ['ranking_counts'][p][0]
    h = summ['head_to_head']
    assert h['all_time']['min_time'] + h['min_time']['all_time'] <= 12
    for f in ('ranking.png', 'head_to_head.png'):
        assert (tmp_path / 'out' / f).stat().st_size > 1000
    tr = tmp_path / 'tr' / 'trace_set1_case1_greedy.csv'
    data = np.loadtxt(tr, delimiter=',', skiprows=1)
    assert data.shape == (400 * 2, 4)
    bad = parser.parse_args(['--out', str(tmp_path / 'x'), '--policies', 'nope', '--quiet'])
    assert collision_study_cli.run(bad) == 1


def test_all_time_sees_coverage_with_and_without_standing(sets, monkeypatch):
    """
    Check All-Time's tau with ``count_standing`` off and on.

    Off, it is the profile coverage of the distance moved; on, it adds the time stood with
    the POI in the footprint, which is >= 0, at most the elapsed time, and seen.
    """
    ts = sets[4]
    zones = compute_collision_zones(ts.paths, ts.safety_radius)
    cases = make_cases(ts, zones, 2, np.random.default_rng(5))
    seen = []

    class Recording(cs_mod.Arbiter):
        def _decide(self, r, s, entry_x, exit_x, coverage):
            if callable(coverage):
                seen.append((self.t, list(self.x), *coverage()))
            return super()._decide(r, s, entry_x, exit_x, coverage)

    monkeypatch.setattr(cs_mod, 'Arbiter', Recording)
    out = {}
    for stand in (False, True):
        seen.clear()
        res = simulate_set(ts, cases[:1], ['all_time'], steps=3000, zones=zones,
                           count_standing=stand)
        out[stand] = (list(seen), res[0])
    c = cases[0]
    tm = PathTiming(zones.paths, c.speeds, pois=c.pois, footprint_radius=ts.footprint_radius)
    for stand, (rec, res) in out.items():
        assert rec, 'All-Time decided no conflict'
        extra = []
        for t, x, tau, elapsed in rec:
            moved = np.array([tm.coverage(r, x[r]) - tm.coverage(r, c.starts[r])
                              for r in range(len(x))])
            assert elapsed == pytest.approx(t)
            extra.append(tau - moved)
            # Standing adds at most the elapsed time of standing per robot and POI.
            assert np.all(extra[-1] >= -1e-9) and np.all(extra[-1] <= t + 1e-9)
        if not stand:
            np.testing.assert_allclose(extra, 0.0, atol=1e-12)
        else:
            assert max(float(np.max(e)) for e in extra) > 0, 'no standing coverage seen'
            assert res.stopped_s > 0


def test_random_trajectory_sets_cross_and_repeat(sets):
    a = [random_trajectory_set(sets[0], k, np.random.default_rng([7, k])) for k in (2, 3, 4)]
    b = [random_trajectory_set(sets[0], k, np.random.default_rng([7, k])) for k in (2, 3, 4)]
    for k, ts, ts2 in zip((2, 3, 4), a, b):
        assert len(ts.paths) == k and ts.name == f'random{k}'
        assert all(np.array_equal(p, q) for p, q in zip(ts.paths, ts2.paths))
        assert all(p.min() >= 0.02 and p.max() <= 0.98 for p in ts.paths)
        z = compute_collision_zones(ts.paths, ts.safety_radius)
        assert all(len(z.starts[r]) > 0 for r in range(k))     # every robot meets another
        assert (ts.dt, ts.n_pois, ts.safety_radius) == (sets[0].dt, sets[0].n_pois,
                                                        sets[0].safety_radius)
    with pytest.raises(ValueError, match='n_robots'):
        random_trajectory_set(sets[0], 1, np.random.default_rng(0))


def test_run_study_refuses_unknown_options(sets):
    with pytest.raises(ValueError, match='unknown options'):
        run_study(sets[:1], n_cases=1, steps=10, continue_rule='max')
