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

from infopath_ros import collision_study_cli
from infopath_ros.core.arbiter import POLICIES
from infopath_ros.core.collision_study import (
    check_step, load_collision_sets, make_cases, parse_collision_sets, rank_policies,
    run_study, simulate_set)
from infopath_ros.core.collision_zones import compute_collision_zones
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
    h = summ['head_to_head']
    assert h['all_time']['min_time'] + h['min_time']['all_time'] <= 12
    for f in ('ranking.png', 'head_to_head.png'):
        assert (tmp_path / 'out' / f).stat().st_size > 1000
    tr = tmp_path / 'tr' / 'trace_set1_case1_greedy.csv'
    data = np.loadtxt(tr, delimiter=',', skiprows=1)
    assert data.shape == (400 * 2, 4)
    bad = parser.parse_args(['--out', str(tmp_path / 'x'), '--policies', 'nope', '--quiet'])
    assert collision_study_cli.run(bad) == 1
