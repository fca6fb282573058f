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
Tests of the distributed arbiter (thesis §6.6.2): safety, deadlock freedom, the central match.

Every safety claim is measured independently of the agents' bookkeeping: separations from
the positions on the plane, zone occupancy from the swept arcs and the zone intervals
(:func:`swept_zones`, itself checked against dense sampling), laps and stalls from the
motion.
"""

import heapq
import os

from infopath_ros.core.collision.arbiter import find_cycle
from infopath_ros.core.collision.distributed_arbiter import (ArbiterAgent, draw_speeds_and_starts,
                                                             LockStepAgent, LossyNetwork, Message,
                                                             MESSAGE_COLUMNS, MESSAGE_KINDS,
                                                             messages_from_array,
                                                             messages_to_array, request_key,
                                                             simulate_central,
                                                             simulate_distributed, swept_zones)
from infopath_ros.core.collision.study import load_collision_sets, simulate_set, StudyCase
from infopath_ros.core.collision.zones import compute_collision_zones, PathTiming
from infopath_ros.core.paths import advance_along
import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
SETS = os.path.join(HERE, '..', 'config', 'collision_sets.yaml')
STEPS = 3000          # 30 s at dt = 0.01: 3-12 laps per robot at 0.25-0.5 m/s


@pytest.fixture(scope='module')
def sets():
    out = []
    for ts in load_collision_sets(SETS):
        out.append((ts, compute_collision_zones(ts.paths, ts.safety_radius)))
    return out


def draw(ts, zones, seed):
    return draw_speeds_and_starts(zones, np.random.default_rng(seed), v_min=0.25,
                                  v_max=ts.v_max)


def run(ts, zones, seed, *, policy, network=None, steps=STEPS, **kw):
    sp, st = draw(ts, zones, seed)
    return simulate_distributed(ts.paths, sp, st, safety_radii=ts.safety_radius, dt=ts.dt,
                                steps=steps, network=network, policy=policy, zones=zones,
                                **kw), sp


def min_separation(pos):
    n = pos.shape[1]
    return min(np.linalg.norm(pos[:, i] - pos[:, j], axis=1).min()
               for i in range(n) for j in range(i + 1, n))


def longest_still_s(progress, dt):
    """Longest run of periods without motion [s], from the positions alone."""
    moved = np.diff(progress, axis=0) > 1e-12
    best = 0
    for r in range(moved.shape[1]):
        idx = np.flatnonzero(moved[:, r])
        edges = np.concatenate([[-1], idx, [moved.shape[0]]])
        best = max(best, int(np.max(np.diff(edges)) - 1))
    return best * dt


def assert_safe_and_live(ts, zones, res, speeds, *, min_laps=2.0):
    # No collision, from positions: every pair at more than the sum of the safety radii.
    assert min_separation(res.positions) > 2 * ts.safety_radius
    # Occupancy from positions and zone intervals: a robot whose arc meets a zone holds
    # it in its own agent's state, and no two agents hold one zone in the same period.
    sw = swept_zones(zones, res.progress)
    assert not np.any(sw & ~res.held)
    assert res.held.sum(axis=1).max() <= 1
    assert sw.sum(axis=1).max() <= 1
    assert res.overruns == 0
    # The deadlock graph of accepted yields is acyclic in every period (Algorithm 8).
    for k in np.flatnonzero((res.waits_for >= 0).any(axis=1)):
        edges = [(r, int(w)) for r, w in enumerate(res.waits_for[k]) if w >= 0]
        assert find_cycle(edges) is None, (k, edges)
    # No deadlock: every robot keeps lapping and never stands longer than the study's
    # stall bound (3 sum_r T_r, collision_study.simulate_set).
    periods = PathTiming(zones.paths, speeds).periods
    assert res.laps.min() >= min_laps
    assert longest_still_s(res.progress, ts.dt) < 3.0 * periods.sum()


# -- the independent checkers -----------------------------------------------------------
def test_swept_zones_matches_dense_sampling(sets):
    rng = np.random.default_rng(5)
    for ts, zones in sets:
        n = zones.n_robots
        steps = 400
        x0 = rng.uniform(0, 3, n)
        prog = x0 + np.cumsum(rng.uniform(0, 0.004, (steps + 1, n)), axis=0)
        got = swept_zones(zones, prog)
        want = np.zeros_like(got)
        fr = np.linspace(0, 1, 41)
        for r in range(n):
            pts = prog[:-1, r, None] + fr * (prog[1:, r] - prog[:-1, r])[:, None]
            z = zones.zone_at(r, pts)                         # (steps, 41)
            for s in range(zones.n_zones):
                want[:, r, s] = np.any(z == s, axis=1)
        # Sampling can only miss a sliver (an arc grazing an interval between samples).
        assert not np.any(want & ~got)
        assert np.sum(got & ~want) <= 0.01 * max(got.sum(), 1)


def test_step_model_matches_the_policy_study(sets):
    """simulate_central reproduces collision_study.simulate_set's traces (float32)."""
    for ts, zones in sets[::2]:
        sp, st = draw(ts, zones, 3)
        rng = np.random.default_rng(3)
        case = StudyCase(pois=rng.uniform(0, 1, (ts.n_pois, 2)), phi=np.ones(ts.n_pois),
                         speeds=tuple(sp), periods=PathTiming(zones.paths, sp).periods,
                         lp_margin=1.0, starts=st, speed_source='test')
        study = simulate_set(ts, [case], ['greedy', 'min_time'], steps=1500, zones=zones,
                             trace=[0])
        for res, pol in zip(study, ('greedy', 'min_time')):
            c = simulate_central(ts.paths, sp, st, safety_radii=ts.safety_radius,
                                 dt=ts.dt, steps=1500, policy=pol, zones=zones)
            assert np.abs(c.positions[:-1] - res.trace).max() < 1e-6
            assert c.stops.sum() == res.stops


# -- zero delay: the central arbiter's decisions ----------------------------------------
def test_zero_delay_takes_the_central_arbiters_decisions(sets):
    """
    With instantaneous delivery and no loss, the runs equal the central arbiter's.

    Why: requests go out when the period's advance reaches the edge, rounds deliver
    within the period, keys order simultaneous requests as ``Arbiter.step`` does (woken
    first, then by the fraction of the advance), releases are delivered first, and a
    Min-Time decision uses the sharers' times taken at the decision instant (the
    refresh). Divergence is possible only where the acceptor rule refuses a yield the
    central cycle check would allow (a chain of yields); these runs include Min-Time
    yields and do not hit one.
    """
    yields = 0
    for ts, zones in sets:
        for seed in range(3):
            sp, st = draw(ts, zones, seed)
            for pol in ('greedy', 'min_time'):
                kw = {'safety_radii': ts.safety_radius, 'dt': ts.dt, 'steps': STEPS,
                      'policy': pol, 'zones': zones}
                c = simulate_central(ts.paths, sp, st, **kw)
                d = simulate_distributed(ts.paths, sp, st, **kw)
                np.testing.assert_allclose(d.progress, c.progress, rtol=0, atol=1e-12)
                np.testing.assert_array_equal(d.stops, c.stops)
                # The agents' locks are the central flags.
                np.testing.assert_array_equal(d.held, c.held)
                assert d.messages_lost == 0 and d.messages_sent > 0
                yields += d.sent_by_kind['yield']
                if pol == 'greedy':
                    assert d.sent_by_kind['yield'] == 0
    assert yields > 0                 # Min-Time did yield: the match covers Algorithm 8


# -- delay and loss ---------------------------------------------------------------------
NETWORKS = [
    pytest.param(0, 0.0, 0.0, id='ideal'),
    pytest.param(4, 0.0, 0.0, id='delay4'),
    pytest.param(3, 0.0, 0.1, id='delay3-lookahead'),
    pytest.param((0, 6), 0.2, 0.0, id='jitter0-6-loss20'),
    pytest.param(5, 0.3, 0.15, id='delay5-loss30-lookahead'),
]


@pytest.mark.parametrize('delay,loss,lookahead', NETWORKS)
@pytest.mark.parametrize('policy', ['greedy', 'min_time'])
def test_no_collision_no_deadlock_under_delay_and_loss(sets, delay, loss, lookahead,
                                                       policy):
    for si, (ts, zones) in enumerate(sets):
        for seed in (0, 1):
            net = LossyNetwork(delay, loss, np.random.default_rng([seed, si]))
            res, sp = run(ts, zones, seed, policy=policy, network=net,
                          lookahead_s=lookahead)
            assert_safe_and_live(ts, zones, res, sp)
            if loss > 0:
                # Losses happened, close to the configured rate (binomial, 5 sigma).
                n = res.messages_sent
                assert abs(res.messages_lost - loss * n) < 5 * np.sqrt(n * loss * (1 - loss))


class DuplicatingNetwork(LossyNetwork):
    """Deliver every message twice, the copy later (duplicates and reordering)."""

    def send(self, msgs, step):
        super().send(msgs, step)
        for m in msgs:
            self._n += 1
            late = step + int(self.rng.integers(1, 12))
            heapq.heappush(self._heap, (late, True, self._n, m))


def test_duplicated_and_reordered_messages_are_harmless(sets):
    for si, (ts, zones) in enumerate(sets):
        for policy in ('greedy', 'min_time'):
            net = DuplicatingNetwork((0, 4), 0.1, np.random.default_rng([9, si]))
            res, sp = run(ts, zones, 2, policy=policy, network=net)
            assert_safe_and_live(ts, zones, res, sp)
            assert net.delivered > res.messages_sent - res.messages_lost  # copies arrived


def test_delay_costs_time_and_lookahead_buys_it_back(sets):
    """Latency adds stops (never collisions); requesting ahead hides most of them."""
    ts, zones = sets[4]
    stops = {}
    for name, delay, la in (('ideal', 0, 0.0), ('slow', 6, 0.0), ('ahead', 6, 0.2)):
        res, sp = run(ts, zones, 0, policy='greedy', network=LossyNetwork(delay),
                      lookahead_s=la)
        assert_safe_and_live(ts, zones, res, sp)
        stops[name] = res.stops.sum() / res.laps.sum()
    # With 6 periods of delay and no look-ahead every entry waits a round trip.
    assert stops['slow'] > 2 * stops['ideal']
    assert stops['ahead'] < 0.5 * stops['slow']


def test_total_loss_stops_every_robot_before_its_next_zone(sets):
    for ts, zones in sets:
        net = LossyNetwork(0, 1.0)
        res, sp = run(ts, zones, 4, policy='min_time', network=net, steps=1500)
        x0 = res.progress[0]
        first = np.array([x0[r] + zones.next_entry(r, x0[r])[0] for r in range(len(x0))])
        # Each robot stands stop_gap (2.5e-7 m) before the first entering edge ahead...
        np.testing.assert_allclose(res.progress[-1], first - 2.5e-7, rtol=0, atol=1e-9)
        # ... having never been in a zone, so nothing could collide.
        assert not swept_zones(zones, res.progress).any()
        assert min_separation(res.positions) > 2 * ts.safety_radius
        assert res.messages_sent > 0 and res.messages_lost == res.messages_sent
        assert res.messages_delivered == 0
        assert np.all(res.stops == 1)


# -- the protocol by hand -------------------------------------------------------------------
def two_agents(zones, *, clock_a, clock_b, va=0.3, vb=0.3, **kw):
    """Agents 0 and 1 of set 1, each 1 mm before its entering edge of one shared zone."""
    s = int(zones.zone_of[0][0])
    ea = float(zones.starts[0][0])
    kb = int(np.flatnonzero(zones.zone_of[1] == s)[0])
    eb = float(zones.starts[1][kb])
    sp = [np.full(len(p), v) for p, v in zip(zones.paths, (va, vb))]
    a = ArbiterAgent(0, zones, sp[0], start=ea - 1e-3, t0=clock_a, **kw)
    b = ArbiterAgent(1, zones, sp[1], start=eb - 1e-3, t0=clock_b, **kw)
    return a, b, s, ea, eb, float(zones.ends[0][0]), float(zones.ends[1][kb])


def test_mutual_exclusion_by_hand_with_skewed_clocks(sets):
    """B's clock runs 1 s behind; its later request must still lose to A's (Lamport)."""
    ts, zones = sets[0]
    a, b, s, ea, eb, exit_a, _ = two_agents(zones, clock_a=5.0, clock_b=4.0)
    out = a.update(5.0, ea - 1e-3, 2e-3)                  # the advance reaches the edge
    assert [(m.kind, m.dst, m.zone) for m in out] == [('request', 1, s)]
    req_a = out[0]
    assert a.allowance() < 1e-3                           # no grant yet: stop short
    grant = b.receive(req_a)                              # B has not asked for anything
    assert [m.kind for m in grant] == ['grant'] and grant[0].key == req_a.key
    assert np.isfinite(grant[0].te) and grant[0].tx > grant[0].te
    # B reaches its own edge, with its slow clock.
    out_b = b.update(4.0, eb - 1e-3, 2e-3)
    req_b = [m for m in out_b if m.kind == 'request'][0]
    assert req_b.key > req_a.key and req_b.key[0] > 5.0   # bumped past the granted key
    assert a.receive(req_b) == []                         # A has priority: deferred
    # A duplicate of B's grant, and a grant for a stale key, change nothing.
    a.receive(Message('grant', 1, 0, 99, 4.0, zone=s, key=(0.0, 1, 0.0, 0.0, 0)))
    assert a.held == {}
    a.receive(grant[0])
    a.receive(grant[0])
    assert s in a.held and a.allowance() == pytest.approx(2e-3)
    assert b.allowance() < 1e-3                           # B still waits
    # A passes the exit edge: the deferred grant and a release go to B.
    out = a.update(5.5, exit_a + 1e-4, 2e-3)
    kinds = sorted(m.kind for m in out)
    assert kinds == ['grant', 'release'] and s not in a.held
    for m in out:
        b.receive(m)
    assert s in b.held and b.allowance() == pytest.approx(2e-3)


def test_yield_acceptance_is_final_and_refused_while_yielding(sets):
    ts, zones = sets[0]
    # A fast, B slow: Min-Time at B ranks "stop for A" before "continue".
    a, b, s, ea, eb, _, exit_b = two_agents(zones, clock_a=0.0, clock_b=0.0, va=0.5,
                                            vb=0.1, policy='min_time')
    ask = Message('yield', 0, 1, 1, 0.0, zone=s, yid=7)
    ack = b.receive(ask)[0]
    assert ack.kind == 'yield_ack' and ack.accepted and not ack.done
    # While B has a proposal of its own out (set by hand), a repeat of yid 7 keeps its
    # first answer, and a new yield is refused: the acceptor rule.
    b._yield = {'yid': 1, 'target': 0, 'zone': s, 'active': False, 'sent': 0.0,
                'since': 0.0, 'arrival': (0.0, 0.0)}
    assert b.receive(ask)[0].accepted
    assert not b.receive(Message('yield', 0, 1, 2, 0.0, zone=s, yid=8))[0].accepted
    assert b.waits_for == -1 and b.proposes == 0
    b._yield = None
    # B goes through the zone. Its Min-Time ranking prefers stopping for A, but A waits
    # for B (yid 7), so that option would close a cycle (Algorithm 8): B continues.
    req = [m for m in b.update(0.0, eb - 1e-3, 2e-3) if m.kind == 'request']
    assert len(req) == 1
    grants = a.receive(req[0])
    assert [m.kind for m in grants] == ['grant']
    g = grants[0]
    te_b = b.timing.travel_time_scalar(0, eb - 1e-3, 1e-3)
    tx_b = b.timing.travel_time_scalar(0, eb - 1e-3, 1e-3 + exit_b - eb)
    assert tx_b > g.te and g.tx - te_b < tx_b - g.te      # conflict; stopping is cheaper
    assert b.receive(g) == []                             # no yield sent to A
    assert s in b.held and b.proposes == -1 and b.waits_for == -1
    b.update(0.5, exit_b + 1e-4, 2e-3)
    assert s not in b.held
    # The poll of yid 7 now reports that B has passed; A's yield_end clears the record.
    assert b.receive(ask)[0].done
    b.receive(Message('yield_end', 0, 1, 3, 0.0, zone=s, yid=7))
    assert (0, 7) not in b._yin


# -- components -------------------------------------------------------------------------
def test_request_key_beats_every_granted_key():
    rng = np.random.default_rng(1)
    for _ in range(200):
        g = (float(rng.uniform(0, 10)), int(rng.integers(0, 2)), 0.0,
             float(rng.uniform(0, 2)), int(rng.integers(0, 4)))
        k = request_key(float(rng.uniform(0, 10)), int(rng.integers(0, 2)), 1.0, 0.5,
                        int(rng.integers(0, 4)), g)
        assert k > g
    assert request_key(2.0, 1, 2.0, 0.5, 3, (1.0, 1, 1.0, 0.9, 0)) == (2.0, 1, 2.0, 0.5, 3)
    # Woken robots (cls 0) come before arrivals of the same instant.
    assert request_key(2.0, 0, 1.0, 0.9, 3) < request_key(2.0, 1, 2.0, 0.1, 0)


def test_lossy_network_delay_loss_and_order():
    net = LossyNetwork(3)
    ms = [Message('request', 0, 1, i, 0.0) for i in range(3)]
    net.send(ms, 10)
    net.send([Message('release', 2, 1, 1, 0.0)], 10)
    assert net.deliver(12) == []
    got = net.deliver(13)
    assert [m.kind for m in got] == ['release', 'request', 'request', 'request']
    assert [m.seq for m in got[1:]] == [0, 1, 2]          # send order otherwise
    net = LossyNetwork((2, 5), 0.25, np.random.default_rng(0))
    n = 4000
    net.send([Message('grant', 0, 1, i, 0.0) for i in range(n)], 0)
    arrived = {s: len(net.deliver(s)) for s in range(7)}
    assert arrived[0] == arrived[1] == 0 and sum(arrived.values()) == n - net.lost
    assert all(arrived[s] > 0 for s in range(2, 6))
    assert abs(net.lost - 0.25 * n) < 5 * np.sqrt(n * 0.25 * 0.75)
    with pytest.raises(ValueError, match='loss_prob'):
        LossyNetwork(0, 1.5)
    with pytest.raises(ValueError, match='delay_steps'):
        LossyNetwork((3, 1))
    with pytest.raises(ValueError, match='rng'):
        LossyNetwork(0, 0.5)


def test_bad_inputs_are_refused(sets):
    ts, zones = sets[0]
    sp = [np.full(len(p), 0.3) for p in zones.paths]
    with pytest.raises(ValueError, match='policy'):
        ArbiterAgent(0, zones, sp[0], start=0.0, policy='all_time')
    with pytest.raises(ValueError, match='robot'):
        ArbiterAgent(5, zones, sp[0], start=0.0)
    with pytest.raises(ValueError, match='retry_s'):
        ArbiterAgent(0, zones, sp[0], start=0.0, retry_s=0.0)
    a = ArbiterAgent(0, zones, sp[0], start=0.0)
    with pytest.raises(ValueError, match='dst'):
        a.receive(Message('grant', 1, 1, 1, 0.0))
    with pytest.raises(ValueError, match='tunnel'):
        simulate_distributed(ts.paths, sp, [0.0, 1.0], safety_radii=ts.safety_radius,
                             dt=1.0, steps=10, zones=zones)


# -- the lock-step agent (what nodes/arbiter_agent_node.py runs) and its messages -------

CROSS = (np.array([[0.3, 0.5], [0.9, 0.5], [0.9, 0.8], [0.3, 0.8]]),
         np.array([[0.5, 0.3], [0.5, 0.9], [0.2, 0.9], [0.2, 0.3]]))


def test_message_rows_round_trip_bit_for_bit():
    rng = np.random.default_rng(3)
    msgs = []
    for i in range(200):
        kind = MESSAGE_KINDS[i % len(MESSAGE_KINDS)]
        src, dst = (0, 1) if i % 2 else (1, 0)
        key = ()
        if kind in ('request', 'grant'):
            owner = src if kind == 'request' else dst
            key = request_key(rng.uniform(0, 100), int(rng.integers(2)), rng.uniform(0, 100),
                              rng.uniform(0, 5), owner)
            key = (np.nextafter(key[0], np.inf),) + key[1:]     # a Lamport-bumped time
        msgs.append(Message(kind=kind, src=src, dst=dst, seq=i + 1, t=rng.uniform(0, 100),
                            zone=int(rng.integers(3)), key=key,
                            te=np.inf if i % 3 == 0 else rng.uniform(0, 9),
                            tx=np.inf if i % 5 == 0 else rng.uniform(0, 9),
                            yid=int(rng.integers(-1, 50)), accepted=bool(i % 2),
                            done=bool(i % 3)))
    rows = messages_to_array(msgs)
    assert rows.shape == (200, len(MESSAGE_COLUMNS)) and np.all(np.isfinite(rows))
    assert messages_from_array(rows.ravel(), n_robots=2, n_zones=3) == msgs


@pytest.mark.parametrize('column,value,match', [
    ('kind', 6, 'kind: must be an integer'), ('kind', 0.5, 'kind: must be an integer'),
    ('src', 2, 'src: must be an integer'), ('dst', 1, 'dst: 1 is its sender'),
    ('zone', 3, 'zone: must be an integer'), ('seq', 0, 'seq: must be an integer'),
    ('t', np.nan, 't: must be finite'), ('te', np.inf, 'te: must be finite'),
    ('te', -0.5, 'te: must be >= 0 or -1'), ('accepted', 2, 'accepted: must be an integer'),
    ('key_robot', 0, 'key_robot: 0 is not the requester 1'),
])
def test_message_rows_that_no_agent_sends_are_refused(column, value, match):
    m = Message(kind='request', src=1, dst=0, seq=4, t=1.0, zone=2,
                key=request_key(1.0, 1, 1.0, 0.5, 1))
    rows = messages_to_array([m])
    rows[0, MESSAGE_COLUMNS.index(column)] = value
    with pytest.raises(ValueError, match=r'messages\[0\]\.' + match):
        messages_from_array(rows, n_robots=2, n_zones=3)
    with pytest.raises(ValueError, match='not rows of 16'):
        messages_from_array(np.zeros(17), n_robots=2, n_zones=3)


def _fly_lock_step(agents, paths, speeds, steps, dt):
    """advance_along under the agents' flights; zero delay (rounds until quiet)."""
    W, off = np.concatenate(paths), np.array([0, len(paths[0]), len(paths[0]) + len(paths[1])])
    pos = np.array([p[0] for p in paths])
    tgt, reached = np.ones(2, dtype=np.int64), np.zeros(2, dtype=np.int64)
    xs, dist = [], []
    for k in range(steps):
        queue = []
        for r, a in enumerate(agents):
            queue += a.step(k * dt, reached[r], tgt[r], pos[r])[1]
        xs.append([a.x for a in agents])
        queue.sort(key=lambda m: m.kind != 'release')     # as LossyNetwork delivers
        while queue:
            m = queue.pop(0)
            queue += agents[m.dst].receive(m)
        flight = np.array([a.flight() for a in agents])
        pos, tgt, reached = advance_along(pos, tgt, reached, W, off, np.concatenate(speeds),
                                          flight)
        dist.append(np.linalg.norm(pos[0] - pos[1]))
    return np.array(xs), np.array(dist)


@pytest.mark.parametrize('policy', ['greedy', 'min_time'])
@pytest.mark.parametrize('lookahead', [0.0, 0.05])
def test_lock_step_agents_fly_as_the_simulated_agents(policy, lookahead):
    """
    The lock-step agents under the follower's model fly as the simulated agents do.

    The follower's model: advance_along, progress as waypoints reached and a position;
    simulate_distributed's: a profile clock per robot.
    """
    dt, steps = 0.01, 600
    speeds = [np.ones(4), np.array([1.0, 0.8, 1.2, 1.0])]
    ref = simulate_distributed(CROSS, speeds, [0.0, 0.0], safety_radii=[0.03, 0.03], dt=dt,
                               steps=steps, policy=policy, lookahead_s=lookahead)
    agents = [LockStepAgent(r, CROSS, [0, 0], safety_radii=[0.03, 0.03], speeds=speeds[r],
                            dt=dt, speed_bound=1.2, policy=policy, lookahead_s=lookahead)
              for r in range(2)]
    xs, dist = _fly_lock_step(agents, CROSS, speeds, steps, dt)
    np.testing.assert_allclose(xs, ref.progress[:steps], atol=1e-9, rtol=0)
    assert ref.limited.any()                   # the robots did meet at a crossing
    assert dist.min() > 0.06 and sum(a.agent.overruns for a in agents) == 0


def test_lock_step_agent_takes_a_new_profile_and_refuses_a_moved_path():
    a = LockStepAgent(0, CROSS, [0, 0], safety_radii=[0.03, 0.03], speeds=np.ones(4),
                      dt=0.01, speed_bound=2.0)
    f, _ = a.step(0.0, 0, 1, (0.3, 0.5))
    assert f == 0.01
    a.set_speeds([2.0, 1.0, 1.0, 1.0])
    assert a.agent.timing.travel_time_scalar(0, 0.0, 0.1) == pytest.approx(0.05)
    # Two laps and a bit: 2 * 1.8 m + 0.6 m + 0.1 m along segment 1.
    assert a.position(9, 2, (0.9, 0.6)) == pytest.approx(2 * 1.8 + 0.7)
    with pytest.raises(ValueError, match=r'progress.x, y: .* off segment 1'):
        a.position(9, 2, (0.95, 0.6))
    with pytest.raises(ValueError, match='progress.target: 3 is not the waypoint after'):
        a.position(9, 3, (0.9, 0.6))
    a.step(0.01, 9, 2, (0.9, 0.6))
    with pytest.raises(ValueError, match='behind the last one'):
        a.position(9, 2, (0.9, 0.55))
    with pytest.raises(ValueError, match='speeds: need 4 finite speeds > 0'):
        a.set_speeds([1.0, 0.0, 1.0, 1.0])
    with pytest.raises(ValueError, match=r'speed_bound: a period .* \(robots could tunnel'):
        LockStepAgent(0, CROSS, [0, 0], safety_radii=[0.03, 0.03], speeds=np.ones(4),
                      dt=0.01, speed_bound=4.0)
    with pytest.raises(ValueError, match='starts\\[1\\]: must be a waypoint index'):
        LockStepAgent(0, CROSS, [0, 4], safety_radii=[0.03, 0.03], speeds=np.ones(4),
                      dt=0.01, speed_bound=1.0)
