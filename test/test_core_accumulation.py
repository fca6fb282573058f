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

"""Tests of the accumulation field (6.1), path motion and the persistent switch (3.4)."""

from _fixtures import single_instance, two_instance
from infopath_ros.core.accumulation import (
    coverage_indicators, persistent_switch, positions_on_path, simulate_accumulation,
    simulate_profiles, SwitchState,
)
from infopath_ros.core.errors import ConfigError
from infopath_ros.core.speed_lp import margin_of_profile, solve_max_margin
import numpy as np
import pytest


def _lindley_loop(phi, c, covered, dt, z0):
    z = np.array(z0, dtype=float)
    out = [z.copy()]
    for k in range(covered.shape[0]):
        rate = phi - np.einsum('rm,rm->m', covered[k].astype(float), c)
        z = np.maximum(0.0, z + dt * rate)
        out.append(z.copy())
    return np.array(out)


def test_lindley_closed_form_matches_a_plain_loop():
    """Match a plain loop with cumsum + minimum.accumulate, chunked (carried over): 1e-12."""
    rng = np.random.default_rng(0)
    k, n, m = 3000, 3, 7
    cov = rng.random((k, n, m)) < 0.15
    phi = rng.uniform(0.2, 1.0, m)
    c = rng.uniform(2, 6, (n, m))
    z0 = rng.uniform(0, 3, m)
    ref = _lindley_loop(phi, c, cov, 0.01, z0)
    for chunk in (1, 17, 1000, 5000):
        got = simulate_accumulation(phi, c, cov, 0.01, z0=z0, chunk_size=chunk)
        np.testing.assert_allclose(got, ref, atol=1e-12, rtol=0)
    assert np.all(ref >= 0) and (ref == 0).any() and ref.max() > 1


def test_field_is_bounded_when_the_margin_is_positive():
    """LP-S profile (S* > 0): from Z0 = 20 the excess decays and per-period peaks settle."""
    inst = single_instance()
    path, pois, phi = inst['paths'][0], inst['pois'], inst['phi']
    prof = solve_max_margin([path], pois, phi, 12.0, 0.1, 0.1, 1.0)
    assert prof.margin > 0
    period = prof.periods[0]
    steps = 4000
    _, z = simulate_profiles([path], prof.speeds, pois, phi, 12.0, 0.1, t_end=12 * period,
                             dt=period / steps, z0=20.0)
    peaks = z[1:].reshape(12, steps, -1).max(axis=(1, 2))
    # Excess decays at >= S* per unit time (§1.2), so after Z0 / (S* T) periods it is gone.
    settle = int(np.ceil(20.0 / (prof.margin * period))) + 1
    assert settle < 10
    tail = peaks[settle:]
    assert tail.max() - tail.min() < 1e-3 * tail.max()        # periodic steady state
    assert tail.max() < 20.0


def test_field_grows_at_rate_max_s_when_the_margin_is_negative():
    """Uniform v_max (S < 0): per-period peaks grow at -S = max_i s_i, to 0.5 %."""
    inst = single_instance()
    path, pois, phi = inst['paths'][0], inst['pois'], inst['phi']
    rep = margin_of_profile([path], 1.0, pois, phi, 12.0, 0.1)
    assert rep.margin < 0
    period = rep.periods[0]
    steps = 4000
    _, z = simulate_profiles([path], [np.ones(40)], pois, phi, 12.0, 0.1,
                             t_end=20 * period, dt=period / steps)
    peaks = z[1:].reshape(20, steps, -1).max(axis=(1, 2))
    rate = (peaks[-1] - peaks[5]) / (14 * period)
    np.testing.assert_allclose(rate, -rep.margin, rtol=5e-3)


def test_two_robots_stay_below_the_phase_free_bound():
    """§1.3: any phases give Z_i <= B_i = sup_w [phi_i w - sum_r c tau floor(w/T_r)]."""
    rng = np.random.default_rng(7)
    inst = two_instance(rng)        # the phases below continue the same draws
    paths, pois, phi, c = inst['paths'], inst['pois'], inst['phi'], inst['c']
    prof = solve_max_margin(paths, pois, phi, c, 0.1, 0.1, 1.0)
    assert prof.margin > 0
    rep = margin_of_profile(paths, prof.speeds, pois, phi, c, 0.1)
    periods, tau = rep.periods, rep.tau
    # The sup is approached just before a jump w = k T_r; scan 400 periods of each robot.
    w = np.concatenate([np.arange(1, 400) * t for t in periods]) - 1e-12
    jumps = np.floor(w[:, None] / periods[None, :])
    bound = np.max(phi[None, :] * w[:, None] - jumps @ (c[:, None] * tau), axis=0)
    dt = min(periods) / 3000
    for off in rng.uniform(0, periods.max(), (2, 2)):
        _, z = simulate_profiles(paths, prof.speeds, pois, phi, c, 0.1,
                                 t_end=15 * periods.max(), dt=dt, time_offsets=off)
        assert np.all(z.max(axis=0) <= bound + 2 * dt * phi.max())


def test_positions_follow_the_speed_profile_and_are_periodic():
    """Segment j takes l_j / v_j; positions lie on the path; pos(t + T) = pos(t)."""
    rng = np.random.default_rng(2)
    w = rng.random((6, 2))
    w = np.insert(w, 3, w[3], axis=0)              # zero-length segment
    v = rng.uniform(0.2, 1.0, len(w))
    seg = np.linalg.norm(np.roll(w, -1, axis=0) - w, axis=1)
    period = np.sum(seg / v)
    t_wp = np.concatenate([[0], np.cumsum(seg / v)[:-1]])
    np.testing.assert_allclose(positions_on_path(w, v, t_wp), w, atol=1e-12)
    t = rng.uniform(-3, 3, 200)
    np.testing.assert_allclose(positions_on_path(w, v, t + period),
                               positions_on_path(w, v, t), atol=1e-9)
    # Speed: inside segment 0 the robot moves at v[0].
    t0 = np.array([0.2, 0.2 + 1e-6]) * seg[0] / v[0]
    p = positions_on_path(w, v, t0)
    np.testing.assert_allclose(np.linalg.norm(p[1] - p[0]) / (t0[1] - t0[0]), v[0],
                               rtol=1e-6)
    # Time offset shifts the motion.
    np.testing.assert_allclose(positions_on_path(w, v, t, time_offset=0.7),
                               positions_on_path(w, v, t + 0.7), atol=1e-12)


def test_coverage_indicators_match_a_direct_loop():
    """(K, N, m) disk test against an explicit double loop."""
    rng = np.random.default_rng(3)
    pos = rng.random((50, 3, 2))
    q = rng.random((9, 2))
    rho = np.array([0.1, 0.2, 0.3])
    cov = coverage_indicators(pos, q, rho)
    for k in range(50):
        for r in range(3):
            ref = np.linalg.norm(q - pos[k, r], axis=1) <= rho[r]
            assert np.array_equal(cov[k, r], ref)


def test_switch_respects_dwell_time_and_only_stops_on_negative_derivative():
    """I = 0 only when grad.u < 0; after a switch up, I stays 1 for tau_dwell."""
    st = SwitchState.initial(3)
    i, st = persistent_switch([-1.0, 0.0, 1.0], st, 0.0, 0.009)
    assert list(i) == [0.0, 1.0, 1.0]                    # never switched up: may stop now
    i, st = persistent_switch([1.0, 0.0, 1.0], st, 0.01, 0.009)
    assert list(i) == [1.0, 1.0, 1.0] and st.t_up[0] == 0.01 and st.t_up[1] == -np.inf
    i, st2 = persistent_switch([-1.0, -1.0, 1.0], st, 0.015, 0.009)
    assert list(i) == [1.0, 0.0, 1.0]                    # waypoint 0 still dwelling
    i, _ = persistent_switch([-1.0, -1.0, 1.0], st2, 0.0195, 0.009)
    assert list(i) == [0.0, 0.0, 1.0]                    # dwell over (t - t_up > tau)
    assert st.t_up[0] == 0.01                            # earlier state not mutated
    # Random sequences: the two properties hold at every step.
    rng = np.random.default_rng(4)
    st = SwitchState.initial(20)
    for step in range(300):
        t = step * 0.01
        g = rng.normal(size=20)
        prev = st
        i, st = persistent_switch(g, st, t, 0.025)
        assert np.all(g[i == 0] < 0)
        dwelling = prev.on & (t - prev.t_up <= 0.025)
        assert np.all(i[dwelling] == 1)
        assert np.all(st.t_up[(i == 1) & ~prev.on] == t)


def test_bad_inputs_name_the_field():
    """Shapes, dt, z0, speeds, tau_dwell and the state raise ValueErrors naming the field."""
    phi = np.ones(3)
    cov = np.zeros((10, 3), dtype=bool)
    with pytest.raises(ValueError, match='dt'):
        simulate_accumulation(phi, 2.0, cov, 0.0)
    with pytest.raises(ValueError, match='covered'):
        simulate_accumulation(phi, 2.0, cov[:, :2], 0.1)
    with pytest.raises(ValueError, match='z0'):
        simulate_accumulation(phi, 2.0, cov, 0.1, z0=-1.0)
    with pytest.raises(ValueError, match='c'):
        simulate_accumulation(phi, np.ones((2, 3)), cov, 0.1)
    with pytest.raises(ValueError, match='speeds'):
        positions_on_path(np.eye(3, 2), 0.0, [0.0])
    with pytest.raises(ValueError, match='waypoints'):
        positions_on_path(np.zeros((2, 2)), 1.0, [0.0])
    with pytest.raises(ConfigError, match='tau_dwell'):
        persistent_switch([1.0], SwitchState.initial(1), 0.0, -1.0)
    with pytest.raises(ConfigError, match='state'):
        persistent_switch([1.0, 2.0], SwitchState.initial(1), 0.0, 0.01)
    with pytest.raises(ConfigError, match='grad_dot_u'):
        persistent_switch([np.nan], SwitchState.initial(1), 0.0, 0.01)
