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

"""Tests of the shared step rules (``core.rules``) against independent computations."""

import math
import os

from infopath_ros.core.accumulation import simulate_accumulation, SwitchState
from infopath_ros.core.engine import Team
from infopath_ros.core.paths import advance_along, steps_before_reaching
from infopath_ros.core.rules import (cap_waypoint_speed, completed_laps, current_speed,
                                     laps_not_done_until, learning_done, learning_weight,
                                     locational_cost, lyapunov, measurement_update,
                                     path_held_until, phase_of_step, PHASES, profile_held_until,
                                     profile_solved, segments_near, shaping_moves,
                                     shaping_no_earlier, switch_moves, zero_b_held_until)
from infopath_ros.core.scenario import load_scenario
import numpy as np
import pytest


def _laps_history(rng, n_robots, n_steps):
    """Non-decreasing lap counts of each robot over the steps, ``(K, N)``."""
    return np.cumsum(rng.random((n_steps, n_robots)) < 0.08, axis=0)


@pytest.mark.parametrize('learning_laps,shaping_steps', [(1, 10), (2, 0), (0, 5), (3, 40)])
def test_phase_of_step_follows_the_definition_step_by_step(learning_laps, shaping_steps):
    """
    Carried from step to step, the phase is SPEC §8's: learning before K_L, then shaping.

    K_L is found here by a search of the whole history for the first step at which every
    robot has its laps; the rule sees one step at a time and, once shaping has started,
    no laps at all.
    """
    rng = np.random.default_rng(learning_laps * 100 + shaping_steps)
    laps = _laps_history(rng, 3, 200)
    k_l = next(k for k in range(len(laps)) if all(x >= learning_laps for x in laps[k]))
    start, seen = None, []
    for k in range(len(laps)):
        phase, start = phase_of_step(k, laps[k] if start is None else None, start,
                                     learning_laps=learning_laps, shaping_steps=shaping_steps)
        assert phase in PHASES
        seen.append(phase)
        want = 'learning' if k < k_l else 'shaping' if k < k_l + shaping_steps else 'done'
        assert phase == want, k
        assert start == (None if k < k_l else k_l)
    # The phases come in their order, each once.
    assert [p for i, p in enumerate(seen) if i == 0 or seen[i - 1] != p] == \
        [p for p in PHASES if p in seen]


def test_learning_ends_only_when_the_slowest_robot_has_its_laps():
    """``learning_done`` is "min over robots >= L"; a known start is kept whatever the laps."""
    assert learning_done([1, 1, 1], 1) and not learning_done([1, 0, 5], 1)
    assert learning_done([0, 0], 0)
    assert phase_of_step(7, [0, 0], 3, learning_laps=1, shaping_steps=10) == ('shaping', 3)
    assert phase_of_step(13, None, 3, learning_laps=1, shaping_steps=10) == ('done', 3)


def test_learning_weight_is_w_until_each_robots_own_laps():
    """``w_r = w`` while robot r has fewer than L laps, 0 after (per robot, SPEC §4)."""
    laps = np.array([0, 1, 2, 5])
    got = learning_weight(laps, w=3.5, learning_laps=2)
    assert got.tolist() == [3.5 if x < 2 else 0.0 for x in laps]


def test_measurement_update_integrates_outer_products_like_a_loop():
    """(4.11)-(4.12) and the parameter-error integral against per-entry Python sums."""
    rng = np.random.default_rng(5)
    n, m, dt = 3, 4, 0.01
    Lam, lam, err = rng.random((n, m, m)), rng.random((n, m)), rng.random(n)
    k, phi, a = rng.random((n, m)), rng.random(n), rng.random((n, m))
    w = np.array([2.0, 0.0, 0.5])
    L2, l2, e2 = measurement_update(Lam, lam, err, k, phi, a, w, dt)
    for r in range(n):
        pred = sum(k[r, i] * a[r, i] for i in range(m))
        assert e2[r] == pytest.approx(err[r] + dt * w[r] * (pred - phi[r]) ** 2, rel=1e-13)
        for i in range(m):
            assert l2[r, i] == pytest.approx(lam[r, i] + dt * w[r] * k[r, i] * phi[r],
                                             rel=1e-13)
            for j in range(m):
                assert L2[r, i, j] == pytest.approx(
                    Lam[r, i, j] + dt * w[r] * k[r, i] * k[r, j], rel=1e-13)
    # A robot with w_r = 0 keeps its integrals exactly; the inputs are not modified.
    assert np.array_equal(L2[1], Lam[1]) and np.array_equal(l2[1], lam[1]) and e2[1] == err[1]
    assert not np.array_equal(L2[0], Lam[0])


def test_current_speed_is_the_segment_ending_at_the_target():
    """Robot r heading for waypoint t flies its segment t - 1 (cyclically)."""
    sizes = [3, 5, 4]
    speeds = np.arange(12, dtype=float) + 0.5
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    target = np.array([0, 4, 2])
    got = current_speed(speeds, target, offsets)
    want = []
    for r, (t, n) in enumerate(zip(target, sizes)):
        own = speeds[offsets[r]:offsets[r] + n]
        want.append(own[t - 1 if t > 0 else n - 1])
    assert got.tolist() == want


def test_speed_cap_keeps_directions_and_bounds_the_norm():
    """Velocities above the cap are scaled onto it, the others are returned unchanged."""
    rng = np.random.default_rng(2)
    u = rng.normal(size=(50, 2)) * rng.choice([0.01, 10.0], size=(50, 1))
    u[3] = 0.0
    vmax = rng.uniform(0.5, 2.0, size=50)
    out = cap_waypoint_speed(u, vmax)
    for ui, oi, v in zip(u, out, vmax):
        norm = math.hypot(*ui)
        if norm <= v:
            assert np.array_equal(oi, ui)
        else:
            assert math.hypot(*oi) == pytest.approx(v, rel=1e-12)
            assert ui[0] * oi[1] - ui[1] * oi[0] == pytest.approx(0.0, abs=1e-12)
            assert ui @ oi > 0
    assert not np.shares_memory(out, u)
    # A scalar cap is the same as that cap for every waypoint.
    assert np.array_equal(cap_waypoint_speed(u, 0.7), cap_waypoint_speed(u, np.full(50, 0.7)))


def test_switch_stops_exactly_the_moves_that_lower_the_margin_after_the_dwell():
    """The sign rule (3.4)/(5.4) of grad . u, against a loop, with the dwell time."""
    rng = np.random.default_rng(9)
    n, tau, dt = 40, 0.025, 0.01
    state = SwitchState.initial(n)
    t_up = np.full(n, -np.inf)
    was_on = np.ones(n, dtype=bool)
    for step in range(30):
        t = step * dt
        grad, u = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
        moving, state = switch_moves(grad, u, state, t, tau)
        for i in range(n):
            gdu = grad[i, 0] * u[i, 0] + grad[i, 1] * u[i, 1]
            want = not (gdu < 0 and t - t_up[i] > tau)
            assert moving[i] == want, (step, i)
            if want and not was_on[i]:
                t_up[i] = t
            was_on[i] = want
        assert moving.dtype == bool
        np.testing.assert_array_equal(state.t_up, t_up)


def _point_segment_distance(q, a, b):
    """Distance from q to segment ab (scalar closed form, written out)."""
    ax, ay = b[0] - a[0], b[1] - a[1]
    qx, qy = q[0] - a[0], q[1] - a[1]
    den = ax * ax + ay * ay
    s = 0.0 if den == 0 else min(1.0, max(0.0, (qx * ax + qy * ay) / den))
    return math.hypot(qx - s * ax, qy - s * ay)


def test_segments_near_matches_a_per_segment_distance_loop():
    """A waypoint is near when one of its two segments, before or after, reaches a point."""
    rng = np.random.default_rng(4)
    n = 9
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    old = 0.5 + 0.3 * np.column_stack([np.cos(ang), np.sin(ang)])
    new = old + rng.normal(scale=0.05, size=old.shape)
    new[2] = new[1]                                    # a zero-length segment
    pts = rng.uniform(0, 1, size=(6, 2))
    idx = np.arange(n)
    nxt, prv = (idx + 1) % n, (idx - 1) % n
    for radius in (0.03, 0.1, 0.25):
        got = segments_near(old, new, pts, radius, nxt, prv)
        hit = [[any(_point_segment_distance(q, p[i], p[nxt[i]]) <= radius for q in pts)
                for i in range(n)] for p in (old, new)]
        want = [hit[0][i] or hit[0][prv[i]] or hit[1][i] or hit[1][prv[i]] for i in range(n)]
        assert got.tolist() == want
    assert segments_near(old, new, pts, 0.25, nxt, prv).any()
    assert not segments_near(old, old, np.array([[5.0, 5.0]]), 0.25, nxt, prv).any()


def test_locational_cost_equals_the_sum_over_points_of_its_definition():
    """
    H (4.2) from cell moments equals a direct sum over weighted points.

    The points, their weights and basis values are random; each point belongs to its
    nearest waypoint. The moments are summed here, and H directly as
    ``sum_q w_q (W_s / 2) |q - p_cell(q)|^2 K(q) . a + (W_n / 2) sum |p_{i+1} - p_i|^2``.
    """
    rng = np.random.default_rng(8)
    n, m, nq = 6, 3, 400
    p = rng.uniform(0, 1, size=(n, 2))
    q = rng.uniform(0, 1, size=(nq, 2))
    wq = rng.uniform(0.5, 1.5, size=nq) / nq
    K = rng.uniform(0, 1, size=(nq, m))
    a = rng.uniform(0, 2, size=m)
    W_s, W_n = 3.0, 0.7
    cell = np.argmin(((q[:, None] - p[None]) ** 2).sum(axis=2), axis=1)
    km, kl, kq = np.zeros((n, m)), np.zeros((n, 2, m)), np.zeros((n, m))
    direct = 0.0
    for j in range(nq):
        i = cell[j]
        km[i] += wq[j] * K[j]
        kl[i] += wq[j] * q[j][:, None] * K[j][None, :]
        kq[i] += wq[j] * (q[j] @ q[j]) * K[j]
        direct += wq[j] * 0.5 * W_s * float(((q[j] - p[i]) ** 2).sum()) * float(K[j] @ a)
    nxt = (np.arange(n) + 1) % n
    direct += 0.5 * W_n * sum(float(((p[nxt[i]] - p[i]) ** 2).sum()) for i in range(n))
    got = locational_cost(kq, kl, km, p, p[nxt], a, W_s=W_s, W_n=W_n)
    assert got == pytest.approx(direct, rel=1e-12)
    # Two robots' shares (each its own waypoints and successors) sum to the whole.
    s = slice(0, 3), slice(3, 6)
    shares = sum(locational_cost(kq[x], kl[x], km[x], p[x], p[nxt][x], a, W_s=W_s, W_n=W_n)
                 for x in s)
    assert shares == pytest.approx(got, rel=1e-12)


def test_lyapunov_adds_the_weighted_estimate_errors_of_every_robot():
    """V = H + 1/2 sum_r sum_j (a_hat_rj - a_j)^2 / Gamma_j, against a loop."""
    rng = np.random.default_rng(1)
    a_hat, a, gam = rng.random((3, 4)), rng.random(4), rng.uniform(0.1, 2, 4)
    want = 2.5 + 0.5 * sum((a_hat[r, j] - a[j]) ** 2 / gam[j]
                           for r in range(3) for j in range(4))
    assert lyapunov(2.5, a_hat, a, gam) == pytest.approx(want, rel=1e-13)
    assert lyapunov(2.5, a_hat, a, gam) == pytest.approx(
        sum(lyapunov(2.5 / 3, a_hat[r], a, gam) for r in range(3)), rel=1e-13)
    assert lyapunov(1.0, a, a, gam) == 1.0


def test_the_fields_one_step_update_is_the_lindley_recursion():
    """
    One step of ``simulate_accumulation`` at a time is ``max(0, Z + x)`` bit for bit.

    ``Team`` and the environment node take the field one step at a time; the chain equals
    the explicit ``Z_k = max(Z_0 + A_k, max_{j<=k} (A_k - A_j))`` (SPEEDLP §5.2).
    """
    rng = np.random.default_rng(6)
    phi, c, dt = rng.uniform(0.5, 1.0, 5), np.array([2.0, 3.0]), 0.01
    cov = rng.random((300, 2, 5)) < 0.4
    z0 = rng.uniform(0, 0.02, 5)
    z, chain = z0.copy(), [z0.copy()]
    for k in range(len(cov)):
        nxt = simulate_accumulation(phi, c, cov[k][None], dt, z0=z)[1]
        x = dt * (phi - (c[:, None] * cov[k]).sum(axis=0))
        np.testing.assert_array_equal(nxt, np.maximum(0.0, z + x))
        z = nxt
        chain.append(z.copy())
    x = dt * (phi[None] - (c[None, :, None] * cov).sum(axis=1))
    for k in (1, 17, 150, 300):
        for i in range(5):
            A = [0.0]
            for j in range(k):
                A.append(A[-1] + x[j, i])
            want = max(z0[i] + A[k], max(A[k] - A[j] for j in range(k + 1)))
            assert chain[k][i] == pytest.approx(want, abs=1e-12)
    assert np.all(np.array(chain) >= 0) and np.any(np.array(chain)[1:] == 0)


def test_completed_laps_counts_whole_passes_of_each_path():
    """A lap is a path's size in waypoints reached, counted here by repeated subtraction."""
    sizes = np.array([3, 5, 4])
    for reached in ([0, 4, 3], [2, 5, 13], [9, 10, 12]):
        want = []
        for n, left in zip(sizes, reached):
            laps = 0
            while left >= n:
                left, laps = left - n, laps + 1
            want.append(laps)
        assert completed_laps(np.array(reached), sizes).tolist() == want
    assert completed_laps(7, 3) == 2


def test_one_robots_rows_are_the_teams_rows_bit_for_bit():
    """
    A node gives the rules one robot's rows; the simulator the team's. The rows agree exactly.

    This is what makes the graph equal the simulator: no rule mixes robots' rows.
    """
    rng = np.random.default_rng(12)
    n, m, dt = 4, 7, 0.01
    Lam, lam, err = rng.random((n, m, m)), rng.random((n, m)), rng.random(n)
    k, phi, a = rng.random((n, m)), rng.random(n), rng.random((n, m))
    w = learning_weight(np.array([0, 1, 0, 2]), w=0.3, learning_laps=1)
    team = measurement_update(Lam, lam, err, k, phi, a, w, dt)
    for r in range(n):
        one = measurement_update(Lam[r:r + 1], lam[r:r + 1], err[r:r + 1], k[r:r + 1],
                                 phi[r:r + 1], a[r:r + 1], w[r:r + 1], dt)
        for x, y in zip(team, one):
            np.testing.assert_array_equal(x[r:r + 1], y)
    u, grad = rng.normal(size=(12, 2)), rng.normal(size=(12, 2))
    offsets = np.array([0, 5, 12])
    vmax = np.repeat([0.4, 0.9], np.diff(offsets))
    capped = cap_waypoint_speed(u, vmax)
    moving, _ = switch_moves(grad, capped, SwitchState.initial(12), 0.0, 0.009)
    for r, (a0, b0) in enumerate(zip(offsets[:-1], offsets[1:])):
        mine = cap_waypoint_speed(u[a0:b0], float(vmax[a0]))
        np.testing.assert_array_equal(mine, capped[a0:b0])
        own, _ = switch_moves(grad[a0:b0], mine, SwitchState.initial(b0 - a0), 0.0, 0.009)
        np.testing.assert_array_equal(own, moving[a0:b0])


@pytest.mark.parametrize('every', [1, 3, 7])
def test_the_schedule_moves_on_every_pth_shaping_step_and_solves_on_every_qth(every):
    # Stepped by hand: a run of 4 learning steps, 20 shaping steps, then 'done'.
    phases = ['learning'] * 4 + ['shaping'] * 20 + ['done']
    start = phases.index('shaping')
    moved = [k for k, ph in enumerate(phases)
             if shaping_moves(k - start if ph == 'shaping' else None, every)]
    assert moved == list(range(start, start + 20, every))
    assert not shaping_moves(None, 1)       # learning and 'done' never move
    solved = [k for k in range(25) if profile_solved(k, every)]
    assert solved == list(range(0, 25, every))


@pytest.mark.parametrize('start, every, steps', [(0, 1, 10), (7, 1, 12), (0, 4, 41), (13, 5, 23),
                                                 (3, 3, 3), (5, 6, 4), (9, 2, 0)])
def test_the_holds_of_the_held_messages_end_where_their_content_changes(start, every, steps):
    """
    Held messages: each hold reaches exactly to the last step before its content changes.

    From the move rule itself (shaping_moves): the path of step j is the initial one moved
    once per move step before j; b is 0 on every step that moves nothing; the profile is
    the one of the last solve. No hold runs past the final step K_L + S (path) or the one
    before it (b: nothing is computed on the final step).
    """
    final = start + steps
    moved = [sum(shaping_moves(i - start if start <= i < final else None, every)
                 for i in range(j)) for j in range(final + 2)]
    for k in range(start, final + 1):
        until = path_held_until(k, start, shaping_every=every, shaping_steps=steps)
        want = max(j for j in range(k, final + 1) if moved[j] == moved[k])
        assert until == want, (k, until, want)
        if k < final and not shaping_moves(k - start, every):
            until = zero_b_held_until(k, start, shaping_every=every, shaping_steps=steps)
            want = max(j for j in range(k, final) if moved[j + 1] == moved[k])
            assert until == want, (k, until, want)
    # while learning (K_L unknown) nothing holds beyond its own step, or beyond the bound
    # on K_L (shaping_no_earlier): the path up to it, the zero b up to the step before
    assert path_held_until(5, None, shaping_every=every, shaping_steps=steps) == 5
    assert zero_b_held_until(5, None, shaping_every=every, shaping_steps=steps) == 5
    assert path_held_until(5, None, shaping_every=every, shaping_steps=steps,
                           no_earlier=30) == 30
    assert zero_b_held_until(5, None, shaping_every=every, shaping_steps=steps,
                             no_earlier=30) == 29
    assert path_held_until(5, None, shaping_every=every, shaping_steps=steps,
                           no_earlier=5) == 5
    assert zero_b_held_until(5, None, shaping_every=every, shaping_steps=steps,
                             no_earlier=5) == 5


@pytest.mark.parametrize('seed', range(6))
def test_steps_before_reaching_bounds_a_flight_at_top_speed_to_within_two_steps(seed):
    """
    The bound against the flight itself: ``advance_along`` at the top speed, step by step.

    Never above the steps the flight takes to reach ``count`` waypoints (else a held
    message would hold past a change), and at most two below (one step of allowance
    and the rounding of the step count).
    """
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 12))
    path = rng.random((n, 2)) * 3.0
    speeds = rng.uniform(0.2, 1.0, n)
    top, dt = float(speeds.max()), 0.01
    start = int(rng.integers(n))
    pos = path[start - 1] + rng.random() * (path[start] - path[start - 1])
    count = int(rng.integers(1, 3 * n))
    bound = steps_before_reaching(pos, start, path, count, top, dt)
    for fly in (np.full(n, top), speeds):     # at the top speed, then slower
        p, t, done, k = pos[None], np.array([start]), np.array([0]), 0
        while done[0] < count:
            p, t, done = advance_along(p, t, done, path, np.array([0, n]), fly, dt)
            k += 1
        assert bound <= k, (bound, k)
        if fly is not speeds:
            assert bound >= k - 2, (bound, k)
    assert steps_before_reaching(pos, start, path, 0, top, dt) == 0


def test_shaping_never_starts_before_the_learning_bound_and_few_holds_cover_learning():
    """
    ch. 7 in the simulator: every robot's lap status and the team's bound are never wrong.

    The run's robots fly the speed LP's profiles and the arbiter holds them, both of
    which the bound ignores (it assumes the top speed and no hold). At every learning
    step a robot said not to have flown its laps up to a step has not, checked against
    the run itself, and the team's bound never passes the step shaping started at. Held
    from step to step as the followers and path controllers hold their messages
    (renewed when the last hold ends), it covers the 700-odd learning steps with a few
    dozen messages, against one a step without it.
    """
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    sc = load_scenario(os.path.join(root, 'config', 'ch7_hardware.yaml'),
                       overrides={'phases.shaping_steps': 0})
    team = Team(sc)
    laps, status, k = [], [], 0
    while True:
        laps.append(team.laps.copy())
        status.append([laps_not_done_until(k, team.robot_pos[r], team.target[r],
                                           team.reached[r], p, sc.speeds[r],
                                           learning_laps=sc.learning_laps, dt=sc.dt)
                       for r, p in enumerate(team.paths())])
        if learning_done(team.laps, sc.learning_laps):
            break
        team.step(shaping=False)
        k += 1
    K_L, laps = k, np.array(laps)
    for i, row in enumerate(status):
        for r, until in enumerate(row):
            done = laps[i, r] >= sc.learning_laps
            assert (until is None) == done, (i, r)
            if until is not None:
                assert until >= i and not (laps[i:until + 1, r] >= sc.learning_laps).any()
    bounds = [shaping_no_earlier(i, [u for u in row if u is not None])
              for i, row in enumerate(status[:K_L])]
    assert all(i <= b <= K_L for i, b in enumerate(bounds)), (max(bounds), K_L)
    held, renewals = -1, 0
    for i, b in enumerate(bounds):
        if i + 1 > held:
            renewals += 1
            held = path_held_until(i + 1, None, shaping_every=sc.shaping_every,
                                   shaping_steps=sc.shaping_steps, no_earlier=b)
    assert renewals <= K_L // 10, (renewals, K_L)
    # tight where nothing slows the robots: at step 0 each has a lap to fly from its start
    # waypoint (K_L is far later: the profiles' speeds and the arbiter's holds)
    lap = min(np.linalg.norm(p - np.roll(p, 1, axis=0), axis=1).sum() / (v * sc.dt)
              for p, v in zip(sc.paths, sc.speeds))
    assert lap - 3 <= bounds[0] <= lap, (bounds[0], lap)
    # no top speed known: each status holds its own step only
    assert laps_not_done_until(5, sc.paths[0][0], 1, 0, sc.paths[0], 0.0,
                               learning_laps=1, dt=sc.dt) == 5


@pytest.mark.parametrize('every', [1, 3, 5])
def test_a_profile_holds_up_to_the_step_before_the_next_solve(every):
    for k in range(40):
        until = profile_held_until(k, every)
        assert until >= k and profile_solved(until + 1, every)
        assert not any(profile_solved(j, every) for j in range(k + 1, until + 1))
