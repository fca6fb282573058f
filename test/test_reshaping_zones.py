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
Tests of collision avoidance while the paths reshape (core/collision/reshaping_zones.py).

Separation is always verified from positions (pairwise distances of the robot centres),
and zones of moved paths are recomputed independently with
``collision_zones.compute_collision_zones``, never read from the arbiter.
"""

import copy
import os

from infopath_ros.core.collision.reshaping_zones import (arc_positions, random_team, reshaping_run,
                                                         ReshapingArbiter, team_zones)
from infopath_ros.core.collision.zones import compute_collision_zones, path_point
from infopath_ros.core.engine import Team
from infopath_ros.core.errors import ConfigError
from infopath_ros.core.scenario import load_scenario, parse_scenario
import numpy as np
import pytest
import yaml

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')
RHO, E, DT, V = 0.01, 0.07, 0.015, 1.0       # min_gap = 2 V DT = 0.03 m


def loop(x0, y0, x1, y1, k=8):
    """Return a closed rectangle, x0 -> x1 along y0 and back along y1 (k points a side)."""
    c = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)
    return np.concatenate([c[i] + (c[(i + 1) % 4] - c[i]) * np.arange(k)[:, None] / k
                           for i in range(4)])


def place(path, s):
    """Return the position and target of a robot at arc length s of its path."""
    p = np.asarray(path, dtype=float)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.roll(p, -1, 0) - p, axis=1))])
    j = int(np.searchsorted(cum, s % cum[-1], side='right') - 1)
    return path_point(p, s), (j + 1) % len(p)


def team(paths, arcs, **kw):
    offsets = np.concatenate([[0], np.cumsum([len(p) for p in paths])])
    w = np.concatenate(paths)
    pos, tgt = zip(*(place(p, s) for p, s in zip(paths, arcs)))
    arb = ReshapingArbiter(w, offsets, np.array(pos), np.array(tgt), np.full(len(w), V),
                           safety_radii=RHO, dt=DT, speed_bound=V, off_path=E, **kw)
    return arb, w, offsets, np.array(pos), np.array(tgt)


def zone_of(paths, pos, tgt, offsets):
    """Return independent zones of the paths and the zone of each robot."""
    z = compute_collision_zones(paths, RHO + E, min_gap=2 * V * DT)
    s, _, _ = arc_positions(np.concatenate(paths), offsets, pos, tgt)
    return z, [int(z.zone_at(r, s[r])) for r in range(len(paths))]


def identity(q):
    return np.array(q, dtype=float)


# -- the zone computation and the projection ------------------------------------------------
@pytest.mark.parametrize('seed', range(6))
def test_team_zones_equal_the_pairwise_computation(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 6))
    paths = random_team(rng, n, int(rng.integers(8, 30)))
    rad = rng.uniform(0.01, 0.05, n)
    g = float(rng.uniform(0.0, 0.04))
    a = compute_collision_zones(paths, rad, min_gap=g)
    b = team_zones(paths, rad, min_gap=g)
    assert a.n_zones == b.n_zones
    for r in range(n):
        np.testing.assert_allclose(a.starts[r], b.starts[r], atol=1e-12)
        np.testing.assert_allclose(a.ends[r], b.ends[r], atol=1e-12)

    def parts(z):
        g = {}
        for r in range(n):
            for k, s in enumerate(z.zone_of[r]):
                g.setdefault(int(s), []).append((r, k))
        return sorted(map(tuple, g.values()))
    assert parts(a) == parts(b)
    assert sorted(map(tuple, a.graph_edges.tolist())) == sorted(map(tuple, b.graph_edges.tolist()))


def test_arc_positions_match_a_dense_search_on_the_current_segment():
    rng = np.random.default_rng(3)
    paths = random_team(rng, 3, 11)
    w = np.concatenate(paths)
    off = np.array([0, 11, 22, 33])
    tgt = rng.integers(0, 11, 3)
    a = w[off[:-1] + (tgt - 1) % 11]
    b = w[off[:-1] + tgt]
    pos = a + rng.uniform(-0.2, 1.2, (3, 1)) * (b - a) + rng.normal(0, 0.01, (3, 2))
    s, e, L = arc_positions(w, off, pos, tgt)
    lam = np.linspace(0, 1, 200001)
    for r in range(3):
        pts = a[r] + lam[:, None] * (b[r] - a[r])
        d = np.linalg.norm(pts - pos[r], axis=1)
        k = np.argmin(d)
        p = paths[r]
        cum = np.concatenate([[0], np.cumsum(np.linalg.norm(np.roll(p, -1, 0) - p, axis=1))])
        assert e[r] == pytest.approx(d[k], abs=1e-6)
        seg = (tgt[r] - 1) % 11
        assert s[r] == pytest.approx(cum[seg] + lam[k] * np.linalg.norm(b[r] - a[r]), abs=1e-5)
        assert L[r] == pytest.approx(cum[-1])


# -- hand-made reshaping cases --------------------------------------------------------------
P0 = loop(-0.5, 0.48, 1.5, 0.52, 20)          # a long loop, bottom side flown towards +x
P1 = loop(0.20, 0.30, 0.21, 0.70, 4)          # thin vertical loops crossing it
P2 = loop(0.60, 0.30, 0.61, 0.70, 4)
UP = 0.01 + 0.4 + 0.005                       # top side of a thin loop, x = 0.205


def bottom(x):
    return x + 0.5


def cross(path):
    """Return the arc of a thin loop where its right side meets y = 0.5."""
    return 0.01 + 0.2


def test_two_occupied_zones_merging_is_refused_and_free_ones_merge():
    # Robot 1 inside its crossing with robot 0, robot 2 inside its own: two zones.
    arcs = [bottom(1.2), cross(P1), cross(P2)]
    arb, w, off, pos, tgt = team([P0, P1, P2], arcs)
    z, inside = zone_of([P0, P1, P2], pos, tgt, off)
    assert inside[1] >= 0 and inside[2] >= 0 and inside[1] != inside[2]
    # The move: robot 2's loop slides 6 cm towards robot 1 (its off-path 6 cm < E).
    u = np.zeros_like(w)
    u[off[2]:off[3], 0] = -0.06 / DT
    moved = [P0, P1, P2 + [-0.06, 0.0]]
    z_m, inside_m = zone_of(moved, pos, tgt, off)
    assert inside_m[1] == inside_m[2] >= 0            # the zones would merge
    u_ok, stopped = arb.filter_moves(w, u, pos, tgt, dt=DT, project=identity)
    assert stopped[off[2]:off[3]].any() and not stopped[:off[2]].any()
    new = w + DT * u_ok
    _, inside_new = zone_of([new[a:b] for a, b in zip(off[:-1], off[1:])], pos, tgt, off)
    assert inside_new[1] != inside_new[2] or inside_new[1] < 0
    # Control: robot 2 at the top of its loop, outside every zone: the same move passes.
    arcs[2] = UP
    arb, w, off, pos, tgt = team([P0, P1, P2], arcs)
    u_ok, stopped = arb.filter_moves(w, u, pos, tgt, dt=DT, project=identity)
    assert not stopped.any()
    np.testing.assert_array_equal(u_ok, u)


def test_zone_growing_onto_a_waiting_robot_is_refused():
    # Robot 0 waits just before its entering edge of the zone robot 1 is in.
    z = compute_collision_zones([P0, P1], RHO + E, min_gap=2 * V * DT)
    edge = z.starts[0][int(np.argmin(np.abs(z.starts[0] - bottom(0.04))))]
    arcs = [edge - 0.01, cross(P1)]
    arb, w, off, pos, tgt = team([P0, P1], arcs)
    zz, inside = zone_of([P0, P1], pos, tgt, off)
    assert inside[0] < 0 <= inside[1]
    u = np.zeros_like(w)
    u[off[1]:off[2], 0] = -0.05 / DT                   # robot 1's loop slides onto robot 0
    _, inside_m = zone_of([P0, P1 + [-0.05, 0.0]], pos, tgt, off)
    assert inside_m[0] == inside_m[1] >= 0
    u_ok, stopped = arb.filter_moves(w, u, pos, tgt, dt=DT, project=identity)
    assert stopped.any()
    new = w + DT * u_ok
    _, inside_new = zone_of([new[:80], new[80:]], pos, tgt, off)
    assert inside_new[0] < 0 or inside_new[0] != inside_new[1]
    # Control: robot 1 away from the zone: the zone may grow onto robot 0, which then
    # holds its flag (flags follow positions).
    arb, w, off, pos, tgt = team([P0, P1], [edge - 0.01, UP])
    u_ok, stopped = arb.filter_moves(w, u, pos, tgt, dt=DT, project=identity)
    assert not stopped.any()
    new = w + DT * u_ok
    arb.flight_times(new, pos, tgt, np.full(len(w), V), t=0.0)
    _, inside_new = zone_of([new[:80], new[80:]], pos, tgt, off)
    assert inside_new[0] >= 0
    assert arb.arbiter.zone_holders()[arb.zone_of_robot[0]] == 0
    assert not arb.holding[0]                         # a robot inside a zone always goes


def test_robot_inside_a_splitting_zone_keeps_a_valid_flag():
    # The two sides of the thin loop cross robot 0's path 1 cm apart: one zone.
    arcs = [bottom(0.2), UP]
    arb, w, off, pos, tgt = team([P0, P1], arcs)
    z, inside = zone_of([P0, P1], pos, tgt, off)
    assert inside[0] >= 0 and z.n_zones == 1
    assert arb.arbiter.zone_holders() == [0]
    # Widen the loop: its right side moves to x = 0.61; robot 1, on the top side at
    # x = 0.205, is on a segment that does not move.
    u = np.zeros_like(w)
    right = off[1] + np.flatnonzero(np.isclose(P1[:, 0], 0.21))
    u[right, 0] = 0.4 / DT
    new = w + DT * u
    z_m, inside_m = zone_of([new[:80], new[80:]], pos, tgt, off)
    assert z_m.n_zones == 2 and inside_m[0] >= 0
    u_ok, stopped = arb.filter_moves(w, u, pos, tgt, dt=DT, project=identity)
    assert not stopped.any()
    arb.flight_times(new, pos, tgt, np.full(len(w), V), t=0.0)
    holders = arb.arbiter.zone_holders()
    assert holders[arb.zone_of_robot[0]] == 0        # robot 0 holds the part it is in
    assert sorted(holders) == [-1, 0]                # the other part is free


def test_off_path_bound_is_enforced():
    arcs = [bottom(1.2), UP]
    arb, w, off, pos, tgt = team([P0, P1], arcs)
    # Move robot 0's current segment 8 cm sideways: more than E = 7 cm from the robot.
    u = np.zeros_like(w)
    seg = [off[0] + (tgt[0] - 1) % 80, off[0] + tgt[0]]
    u[seg, 1] = 0.08 / DT
    u[off[0] + 5, 1] = 0.01 / DT                     # a harmless move elsewhere
    u_ok, stopped = arb.filter_moves(w, u, pos, tgt, dt=DT, project=identity)
    assert stopped[seg].all() and not stopped[off[0] + 5]
    _, e, _ = arc_positions(w + DT * u_ok, off, pos, tgt)
    assert np.all(e <= E)


# -- randomized runs, verified from the positions --------------------------------------------
def _longest_still(tr):
    """Return the longest run of steps in which a robot moved < 1 um (from the trace)."""
    still = np.linalg.norm(np.diff(tr, axis=0), axis=2) < 1e-6
    run = np.zeros(tr.shape[1], dtype=int)
    longest = 0
    for row in still:
        run = np.where(row, run + 1, 0)
        longest = max(longest, int(run.max()))
    return longest


def _separation(tr, rho):
    d = np.linalg.norm(tr[:, :, None, :] - tr[:, None, :, :], axis=3) \
        - rho[:, None] - rho[None, :]
    iu = np.triu_indices(tr.shape[1], 1)
    return d[:, iu[0], iu[1]].min()


def test_randomized_reshaping_runs_are_collision_free():
    """40 random teams; the full 1,000 are in bench/bench_reshaping_collisions.py."""
    stops = 0
    for seed in range(40):
        res = reshaping_run(seed, n_robots=2 + seed % 3, n_waypoints=12, steps=80,
                            trace=True)
        tr = res.trace
        assert tr.shape == (81, len(res.laps), 2)
        sep = _separation(tr, res.safety_radii)
        assert sep > 0.0, (seed, sep)
        assert sep == pytest.approx(res.min_separation, abs=1e-12)
        # A robot standing still in the trace is one the arbiter holds.
        assert _longest_still(tr) <= res.max_held_steps
        stops += res.stops
    assert stops > 0                                  # the sample really has conflicts


def test_long_randomized_runs_are_deadlock_free():
    """No robot waits longer than N patiences (the module's bound); all keep lapping."""
    for seed in (100, 101, 102):
        res = reshaping_run(seed, n_robots=3, n_waypoints=12, steps=700, trace=True)
        assert _separation(res.trace, res.safety_radii) > 0.0
        assert _longest_still(res.trace) <= 3 * res.patience_steps
        assert res.laps.min() >= 1, res.laps


# -- the engine ---------------------------------------------------------------------------
def _ch7(**over):
    d = yaml.safe_load(open(os.path.join(CONFIG, 'ch7_hardware.yaml')))
    d['quadrature'] = {'resolution': 32}
    d['phases'] = {**d['phases'], 'learning_laps': 1, 'shaping_steps': 60}   # its schedule
    for k, v in over.items():
        if v is None:
            d.pop(k, None)
        else:
            d[k] = v
    return d


def test_engine_keeps_the_safety_disks_apart_and_reports_it():
    team_ = Team(parse_scenario(_ch7()))
    rho = team_.scenario.collision.safety_radius
    seps, held = [], 0
    for k in range(250):
        m = team_.step(shaping=k >= 150)
        p = team_.robot_pos
        sep = np.linalg.norm(p[0] - p[1]) - rho[0] - rho[1]
        assert m.min_separation == pytest.approx(sep, abs=1e-12)
        seps.append(sep)
        held += m.holding
        assert m.collision_stops == int(team_.collision.stops.sum())
    assert min(seps) > 0.0
    assert held > 0                                   # the robots did have to wait


def test_engine_without_collision_section_reports_nothing():
    m = Team(parse_scenario(_ch7(collision=None))).step(shaping=False)
    assert m.min_separation is None and m.holding is None


def test_engine_refuses_overlapping_starts():
    d = _ch7()
    d['robots'][1]['path'] = copy.deepcopy(d['robots'][0]['path'])
    d['robots'][1]['start'] = 1              # one waypoint (~5 cm) ahead of robot 0
    with pytest.raises(ConfigError, match=r'robots\[1\]\.start.*overlap'):
        Team(parse_scenario(d))


def test_engine_refuses_robots_starting_in_one_zone():
    d = _ch7()
    # Robot 0 in the middle of its inner pass (0.45, 0.5), robot 1 at the start of its
    # own (0.55, 0.05): far apart, but both inside the one zone the inner passes form.
    path0 = parse_scenario(d).paths[0]
    d['robots'][0]['start'] = int(np.argmin(np.linalg.norm(path0 - [0.45, 0.5], axis=1)))
    with pytest.raises(ConfigError, match=r'robots\[1\]\.start.*inside collision zone'):
        Team(parse_scenario(d))


def test_engine_refuses_a_path_wholly_in_zones():
    d = _ch7()
    # Robot 1 flies a small loop inside robot 0's half, every point near robot 0's path.
    d['robots'][1]['path'] = {'waypoints': [[0.10, 0.40], [0.13, 0.40], [0.13, 0.43]]}
    with pytest.raises(ConfigError, match=r'robots\[1\]\.path.*whole path'):
        Team(parse_scenario(d))


def test_engine_refuses_a_degenerate_path():
    d = _ch7()
    d['robots'][1]['path'] = {'waypoints': [[0.8, 0.8], [0.9, 0.8], [0.9, 0.8]]}
    with pytest.raises(ConfigError, match=r'robots\[1\]\.path.*degenerate'):
        Team(parse_scenario(d))


def test_scenario_refuses_a_step_longer_than_the_safety_disk():
    d = _ch7()
    d['collision'] = dict(d['collision'], safety_radius=0.03, robot_radius=0.03)
    with pytest.raises(ConfigError, match='tunnel'):
        parse_scenario(d)


def test_engine_refuses_all_time_without_points_of_interest():
    d = yaml.safe_load(open(os.path.join(CONFIG, 'ch4_multi_ipc.yaml')))
    d['robots']['count'] = 2
    d['robots']['speed'] = 1.0
    d['quadrature'] = {'resolution': 32}
    d['collision'] = {'robot_radius': 0.01, 'safety_radius': 0.02, 'policy': 'all_time'}
    with pytest.raises(ConfigError, match=r'collision\.policy.*persistent'):
        Team(parse_scenario(d))


def test_ch7_config_has_min_time_and_three_robot_radii():
    cc = load_scenario(os.path.join(CONFIG, 'ch7_hardware.yaml')).collision
    assert cc.policy == 'min_time'
    np.testing.assert_allclose(cc.safety_radius, 3 * cc.robot_radius)


def test_bad_arbiter_input_is_refused():
    w = np.concatenate([P0, P1])
    off = np.array([0, 80, 96])
    pos, tgt = zip(place(P0, 1.0), place(P1, UP))
    args = (w, off, np.array(pos), np.array(tgt), np.full(96, V))
    with pytest.raises(ValueError, match='safety_radii'):
        ReshapingArbiter(*args, safety_radii=0.0, dt=DT, speed_bound=V)
    with pytest.raises(ValueError, match='dt'):
        ReshapingArbiter(*args, safety_radii=RHO, dt=-1.0, speed_bound=V)
    with pytest.raises(ValueError, match='policy'):
        ReshapingArbiter(*args, safety_radii=RHO, dt=DT, speed_bound=V, policy='fifo')
    with pytest.raises(ValueError, match='speed bound'):
        ReshapingArbiter(*args, safety_radii=RHO, dt=DT, speed_bound=0.5 * V)
    far = np.array(pos) + [0.0, 0.2]
    with pytest.raises(ValueError, match='off-path|current segment'):
        ReshapingArbiter(w, off, far, np.array(tgt), np.full(96, V), safety_radii=RHO,
                         dt=DT, speed_bound=V, off_path=0.01)
