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

"""Tests of the zone arbiter: deadlock graph, Algorithm 8 and the stopping policies."""

from infopath_ros.core.collision.arbiter import (Arbiter, choose_option, CONTINUE, creates_cycle,
                                                 find_cycle, rank_all_time, rank_greedy,
                                                 rank_min_time)
from infopath_ros.core.collision.zones import compute_collision_zones, PathTiming
import numpy as np
import pytest


def circle(c, r, n=48, cw=False):
    t = 2 * np.pi * np.arange(n) / n
    if cw:
        t = -t
    return np.stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)], 1)


def four_circles():
    return [circle((0.36, 0.36), 0.2), circle((0.64, 0.36), 0.2, cw=True),
            circle((0.36, 0.64), 0.2, cw=True), circle((0.64, 0.64), 0.2)]


# -- deadlock graph -----------------------------------------------------------------------
def test_find_cycle_on_hand_made_graphs():
    assert find_cycle([]) is None
    assert find_cycle([(0, 1), (1, 2), (0, 2), (2, 3)]) is None        # a DAG
    cyc = find_cycle([(0, 1), (1, 2), (2, 0), (3, 0)])
    assert cyc is not None and cyc[0] == cyc[-1] and set(cyc) == {0, 1, 2}
    assert find_cycle([(4, 4)]) == [4, 4]                               # self-loop
    cyc = find_cycle([('a', 'b'), ('b', 'c'), ('c', 'd'), ('d', 'b')])
    assert set(cyc) == {'b', 'c', 'd'}
    # Each consecutive pair of the returned cycle is an edge.
    edges = {(0, 1), (1, 2), (2, 3), (3, 1), (2, 4)}
    cyc = find_cycle(edges)
    assert all((u, v) in edges for u, v in zip(cyc[:-1], cyc[1:]))


def test_creates_cycle_agrees_with_find_cycle():
    rng = np.random.default_rng(0)
    for _ in range(500):
        n = int(rng.integers(2, 7))
        waits = [-1] * n
        for r in range(n):             # random acyclic out-degree-1 graph
            cand = int(rng.integers(-1, n))
            if cand not in (-1, r) and not creates_cycle(waits, r, cand):
                waits[r] = cand
        assert find_cycle([(r, k) for r, k in enumerate(waits) if k >= 0]) is None
        r, r2 = rng.choice(n, 2, replace=False)
        new = [(k, v) for k, v in enumerate(waits) if v >= 0 and k != r] + [(r, r2)]
        assert creates_cycle(waits, int(r), int(r2)) == (find_cycle(new) is not None)


def test_choose_option_never_creates_a_cycle():
    rng = np.random.default_rng(1)
    for _ in range(500):
        n = int(rng.integers(2, 6))
        waits = [-1] * n
        for r in rng.permutation(n):
            ranked = [CONTINUE if v == r else int(v) for v in rng.permutation(n)]
            opt = choose_option(ranked, int(r), waits)
            waits[r] = -1 if opt == CONTINUE else opt
            assert find_cycle([(k, v) for k, v in enumerate(waits) if v >= 0]) is None
    # Hand case: 0 -> 1 -> 2; robot 2's best option "stop for 0" closes a cycle.
    assert choose_option([0, 1, CONTINUE], 2, [1, 2, -1]) == CONTINUE
    assert choose_option([0, CONTINUE], 3, [1, 2, -1, -1]) == 0


# -- policies by hand ---------------------------------------------------------------------
def test_min_time_single_conflict():
    # r = 0 at its edge; robot 1 arrives at 1 s, before 0 leaves at 2 s; robot 2 at 5 s.
    ranked, val = rank_min_time(0, [0.0, 1.0, 5.0], [2.0, 3.0, 6.0])
    assert val[CONTINUE] == pytest.approx(1.0)      # robot 1 waits 2 - 1
    assert val[1] == pytest.approx(3.0)             # robot 0 waits until 1 leaves
    assert val[2] == np.inf                         # no conflict with robot 2
    assert ranked == [CONTINUE, 1, 2]


@pytest.mark.parametrize('rule, expected', [
    ('sum', [1, CONTINUE, 2]),   # continue makes 1 and 2 wait 1.5 + 1.0 = 2.5 > 2.2
    ('max', [CONTINUE, 1, 2]),   # 1.5 < 2.2
    ('min', [CONTINUE, 1, 2]),   # 1.0
])
def test_min_time_continue_cost_rules(rule, expected):
    ranked, val = rank_min_time(0, [0.0, 0.5, 1.0], [2.0, 2.2, 4.0], continue_cost=rule)
    assert val[CONTINUE] == pytest.approx({'sum': 2.5, 'max': 1.5, 'min': 1.0}[rule])
    assert val[1] == pytest.approx(2.2) and val[2] == pytest.approx(4.0)
    assert ranked == expected
    with pytest.raises(ValueError, match='continue_cost'):
        rank_min_time(0, [0.0, 1.0], [1.0, 2.0], continue_cost='mean')


def test_min_time_default_is_the_sum_not_the_ocr_min():
    # The decision in rank_min_time's docstring: "continue" costs the sum of the waits, not
    # the min that Algorithm 9's line 4 reads in the OCR. Robot 0 at its edge: continuing
    # stops robot 1 for 1.5 s and robot 2 for 1.0 s; stopping for robot 1 stops 0 for 2.2 s.
    # The sum (2.5 s) stops for robot 1; the min (1.0 s) would continue.
    te, tx = [0.0, 0.5, 1.0], [2.0, 2.2, 4.0]
    ranked, val = rank_min_time(0, te, tx)
    assert val[CONTINUE] == pytest.approx(2.5)
    assert ranked[0] == 1
    assert rank_min_time(0, te, tx, continue_cost='min')[0][0] == CONTINUE
    a, b = circle((0.38, 0.5), 0.2, 60), circle((0.62, 0.5), 0.2, 60, cw=True)
    z = compute_collision_zones([a, b], 0.02)
    tm = PathTiming([a, b], [np.full(60, 0.2), np.full(60, 0.2)])
    k1 = int(np.nonzero(z.zone_of[1] == int(z.zone_of[0][0]))[0][0])
    arb = Arbiter(z, tm, 'min_time', starts=[z.starts[0][0] - 0.05, z.starts[1][k1] - 0.03])
    assert arb.continue_cost == 'sum'


def _all_time(cov_edge, third=False):
    n = 3 if third else 2
    te = [0.0, 1.0] + ([9.0] if third else [])
    tx = [2.0, 3.0] + ([10.0] if third else [])
    phi = np.array([1.0])
    c = np.full((n, 1), 10.0)
    tau = np.ones((n, 1))
    tce = np.zeros((n, 1))
    tcx = np.zeros((n, 1))
    tcx[1] = 1.0                      # robot 1 covers q for 1 s on its way through
    edge = np.array(cov_edge + ([False] if third else []))[:, None]
    return rank_all_time(0, te, tx, phi=phi, c=c, tau=tau, elapsed=10.0, tc_enter=tce,
                         tc_exit=tcx, covers_edge=edge)


def test_all_time_by_hand():
    # (6.6) continue: r' waits T_exit_r - T_enter_r' = 1 s at an edge covering q.
    #   V = -1 + [(1 + 0) 10 + (1 + 0 + 1) 10] / (10 + 2) = 1.5
    # (6.7) r stops: r waits 3 s at an edge not covering q; r' covers 1 s more.
    #   V = -1 + [(1 + 0) 10 + (1 + 1) 10] / (10 + 3) = 30/13 - 1
    ranked, val = _all_time([False, True])
    assert val[CONTINUE] == pytest.approx(1.5)
    assert val[1] == pytest.approx(30 / 13 - 1)
    assert ranked == [CONTINUE, 1]
    # Now r's edge covers q (it consumes while waiting) and r''s does not.
    #   continue: -1 + (10 + 10) / 12;  stop: -1 + [(1 + 3) 10 + 2 * 10] / 13
    ranked, val = _all_time([True, False])
    assert val[CONTINUE] == pytest.approx(20 / 12 - 1)
    assert val[1] == pytest.approx(60 / 13 - 1)
    assert ranked == [1, CONTINUE]
    # A third robot, no conflict: its stop option is -inf and its past consumption
    # (6.5) adds tau c / elapsed = 1 to both values.
    ranked, val = _all_time([True, False], third=True)
    assert val[2] == -np.inf
    assert val[CONTINUE] == pytest.approx(20 / 12 - 1 + 1.0)
    assert val[1] == pytest.approx(60 / 13 - 1 + 1.0)
    assert ranked == [1, CONTINUE, 2]


def test_all_time_readings_by_hand():
    """(6.7) as printed and the worst-r' "continue" give hand-computed values."""
    # Robots 1 and 2 both conflict with r = 0 (enter at 1 s and 1.5 s, before r leaves at
    # 2 s). r is 0.5 s from its edge (T_enter_r = 0.5) and covers q for 0.25 s on the way
    # (TC_enter_r); its edge covers q. One POI, phi = 1, c = 10, tau = 1 each, t = 10.
    te, tx = [0.5, 1.0, 1.5], [2.0, 3.0, 4.0]
    kw = {'phi': [1.0], 'c': np.full((3, 1), 10.0), 'tau': np.ones((3, 1)), 'elapsed': 10.0,
          'tc_enter': [[0.25], [0.0], [0.0]], 'tc_exit': [[0.0], [1.0], [0.0]],
          'covers_edge': [[True], [False], [False]]}
    # Continue, pair (0, 1): -1 + [10 (others: robot 2)] / 10 + [(1) 10 + (1) 10] / 12
    #                 pair (0, 2): -1 + 1 + [(1) 10 + (1) 10] / 12; both 1 + 20/12 - 1.
    # Stop for 1 ('edge'): r covers 0.25 + (3 - 0.5) = 2.75 more; robot 1 covers 1 more.
    #   -1 + 1 + [(1 + 2.75) 10 + (1 + 1) 10] / 13 = 57.5 / 13
    # Stop for 1 ('ocr', (6.7) as printed): r covers I T_exit_1 = 3, nothing on its way.
    #   -1 + 1 + [(1 + 3) 10 + 2 * 10] / 13 = 60 / 13
    _, edge = rank_all_time(0, te, tx, **kw)
    _, ocr = rank_all_time(0, te, tx, form='ocr', **kw)
    assert edge[1] == pytest.approx(57.5 / 13) and ocr[1] == pytest.approx(60 / 13)
    # Stop for 2: 'edge' (1 + 0.25 + 3.5) 10 + 10 over 14; 'ocr' (1 + 4) 10 + 10 over 14.
    assert edge[2] == pytest.approx(57.5 / 14) and ocr[2] == pytest.approx(60 / 14)
    assert edge[CONTINUE] == ocr[CONTINUE] == pytest.approx(20 / 12)
    # Make the two pairs differ: robot 2 covers q for 3 s on its way to its edge, so the
    # pair (0, 2) is worth -1 + 1 + [10 + (1 + 3) 10] / 12 and (0, 1) stays 20 / 12.
    kw['tc_enter'] = [[0.25], [0.0], [3.0]]
    _, best = rank_all_time(0, te, tx, **kw)
    _, worst = rank_all_time(0, te, tx, combine='min', **kw)
    assert best[CONTINUE] == pytest.approx(50 / 12)      # Algorithm 10, line 14: max
    assert worst[CONTINUE] == pytest.approx(20 / 12)
    with pytest.raises(ValueError, match='form'):
        rank_all_time(0, te, tx, form='literal', **kw)
    with pytest.raises(ValueError, match='combine'):
        rank_all_time(0, te, tx, combine='mean', **kw)


def test_no_conflict_means_continue():
    ranked, val = rank_all_time(0, [0.0, 5.0], [1.0, 6.0], phi=[1.0], c=[[1.0], [1.0]],
                                tau=[[0.0], [0.0]], elapsed=1.0, tc_enter=[[0.0], [0.0]],
                                tc_exit=[[0.0], [0.0]], covers_edge=[[False], [False]])
    assert ranked[0] == CONTINUE and val[1] == -np.inf
    assert rank_greedy(1, 3) == [CONTINUE, 0, 2]


# -- the arbiter on real zones ------------------------------------------------------------
def _run(policy, steps, rng, dt=0.01):
    paths = four_circles()
    z = compute_collision_zones(paths, 0.025)
    v = [rng.uniform(0.1, 0.5, len(p)) for p in paths]
    pois = rng.uniform(0.2, 0.8, (6, 2))
    tm = PathTiming(paths, v, pois=pois, footprint_radius=0.08)
    while True:
        st = rng.uniform(0, z.lengths)
        if all(z.interval_at(r, st[r]) < 0 for r in range(4)):
            try:
                arb = Arbiter(z, tm, policy, starts=st, phi=rng.uniform(0.5, 1.5, 6),
                              c=np.full(4, 12.0))
                break
            except ValueError:
                continue
    x = st.copy()
    tclock = np.array([tm.time_scalar(r, x[r]) for r in range(4)])
    for k in range(steps):
        # Requested advance: exact profile motion over dt.
        target = tclock + dt
        adv = np.array([_x_at(tm, r, target[r], x[r]) - x[r] for r in range(4)])
        res = arb.step(k * dt, adv, positions=np.mod(x, z.lengths))
        yield z, arb, x.copy(), res
        x = x + res.advance
        tclock = np.where(res.go, target,
                          [tm.time_scalar(r, x[r]) for r in range(4)])


def _x_at(tm, r, t, x_lo):
    lo, hi = x_lo, x_lo + 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if tm.time_scalar(r, mid) < t:
            lo = mid
        else:
            hi = mid
    return lo


@pytest.mark.parametrize('policy', ['greedy', 'min_time', 'all_time', 'time_window1'])
def test_arbiter_invariants(policy):
    rng = np.random.default_rng(3)
    seen_wait = 0
    prev = None
    for z, arb, x, res in _run(policy, 3000, rng):
        assert find_cycle(arb.deadlock_edges()) is None
        # One robot per zone: every robot inside a zone holds that zone's flag.
        holders = arb.zone_holders()
        for r in range(4):
            s = int(z.zone_at(r, x[r]))
            if s >= 0:
                assert holders[s] == r
        # Holding robots stop outside every zone.
        if prev is not None:
            for r in range(4):
                if not res.go[r]:
                    assert z.zone_at(r, x[r] + res.advance[r]) < 0
        seen_wait += int(np.sum(~res.go))
        prev = res
        pts = np.array([z.point(r, x[r]) for r in range(4)])
        d = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(4)
        assert d.min() > 0.05
    assert seen_wait > 0          # the scenario does exercise stops


def test_greedy_is_first_come_first_served():
    # Two circles crossing at two points; robot 1 reaches the upper zone first.
    a, b = circle((0.38, 0.5), 0.2, 60), circle((0.62, 0.5), 0.2, 60, cw=True)
    z = compute_collision_zones([a, b], 0.02)
    tm = PathTiming([a, b], [np.full(60, 0.2), np.full(60, 0.2)])
    s = int(z.zone_of[0][0])
    k1 = int(np.nonzero(z.zone_of[1] == s)[0][0])
    st = [z.starts[0][0] - 0.05, z.starts[1][k1] - 0.03]
    arb = Arbiter(z, tm, 'greedy', starts=st)
    x = np.array(st, dtype=float)
    order = []
    for k in range(400):
        res = arb.step(0.01 * k, [0.002, 0.002], progress=x)
        x = x + res.advance
        h = arb.zone_holders()[s]
        if h >= 0 and (not order or order[-1] != h):
            order.append(h)
        if not res.go[0]:
            assert arb.waits_for[0] == 1
    assert order[:2] == [1, 0]
    assert arb.stops[0] >= 1 and arb.stops[1] == 0


def test_arbiter_refuses_bad_input():
    a, b = circle((0.38, 0.5), 0.2, 60), circle((0.62, 0.5), 0.2, 60)
    z = compute_collision_zones([a, b], 0.02)
    tm = PathTiming([a, b], [np.full(60, 0.2), np.full(60, 0.2)])
    with pytest.raises(ValueError, match='policy'):
        Arbiter(z, tm, 'fastest', starts=[0.0, 0.7])
    with pytest.raises(ValueError, match='needs timing.pois'):
        Arbiter(z, tm, 'all_time', starts=[0.0, 0.7])
    s0 = float(np.mean([z.starts[0][0], z.ends[0][0]]))
    with pytest.raises(ValueError, match='overlap'):
        Arbiter(z, tm, 'greedy', starts=[s0, _closest(z, 1, z.point(0, s0))])
    arb = Arbiter(z, tm, 'greedy', starts=[0.0, 0.7])
    with pytest.raises(ValueError, match='advances'):
        arb.step(0.0, [-1.0, 0.0], progress=[0.0, 0.7])


def _closest(z, r, pt):
    s = np.linspace(0, z.lengths[r], 20001)
    return float(s[np.argmin(np.linalg.norm(z.point(r, s) - pt, axis=1))])


def test_start_inside_a_zone_holds_its_flag():
    a, b = circle((0.38, 0.5), 0.2, 60), circle((0.62, 0.5), 0.2, 60)
    z = compute_collision_zones([a, b], 0.02)
    tm = PathTiming([a, b], [np.full(60, 0.2), np.full(60, 0.2)])
    s0 = float(z.starts[0][0] + 0.01)
    arb = Arbiter(z, tm, 'greedy', starts=[s0, 0.0 if z.zone_at(1, 0.0) < 0 else 0.3])
    assert arb.zone_holders()[int(z.zone_of[0][0])] == 0
    assert arb.next_release_x[0] == pytest.approx(z.ends[0][0])
