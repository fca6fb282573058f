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

"""Tests of the collision configurations and zones (SPEC.md §7, thesis §6.2)."""

from infopath_ros.core.collision.zones import (as_closed_path, check_starts, check_theorem7,
                                               compute_collision_zones, path_point, PathTiming,
                                               theorem7_kappa, worst_case_stop_times)
import numpy as np
import pytest


def circle(c, r, n=40, phase=0.0, cw=False):
    t = 2 * np.pi * (np.arange(n) / n + phase)
    if cw:
        t = -t
    return np.stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)], 1)


def team(rng):
    """Three crossing closed paths: two circles and a jittered polygon."""
    k = 17
    ang = np.sort(rng.uniform(0, 2 * np.pi, k))
    rad = 0.25 + 0.05 * rng.uniform(-1, 1, k)
    poly = np.stack([0.5 + rad * np.cos(ang), 0.45 + 0.6 * rad * np.sin(ang)], 1)
    return [circle((0.38, 0.5), 0.2, 31, phase=0.13), circle((0.62, 0.55), 0.18, 23, cw=True),
            poly]


def dense(path, h):
    """Arc lengths and points of a closed path sampled every <= h metres."""
    p = as_closed_path(path)
    L = np.sum(np.linalg.norm(np.roll(p, -1, 0) - p, axis=1))
    s = np.linspace(0, L, int(np.ceil(L / h)) + 1)[:-1]
    return s, path_point(p, s)


def zones_and_samples(seed, rad, h):
    """Return the zones of ``team`` (seeded) with radii ``rad`` and its paths, dense at h."""
    paths = team(np.random.default_rng(seed))
    return compute_collision_zones(paths, rad), [dense(p, h) for p in paths]


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_zones_contain_every_sampled_collision(seed):
    rad = np.array([0.02, 0.025, 0.03])
    z, samples = zones_and_samples(seed, rad, 2e-3)
    for r in range(3):
        for r2 in range(r + 1, 3):
            (s1, p1), (s2, p2) = samples[r], samples[r2]
            d = np.linalg.norm(p1[:, None] - p2[None], axis=2)
            i, j = np.nonzero(d <= rad[r] + rad[r2])
            assert i.size > 0                 # the paths do cross
            z1, z2 = z.zone_at(r, s1[i]), z.zone_at(r2, s2[j])
            # Theorem 5: both positions lie in the same zone's shares.
            assert np.all(z1 >= 0) and np.all(z1 == z2)


@pytest.mark.parametrize('seed', [0, 3])
def test_zone_intervals_are_tight(seed):
    """Every point of P_r collides with some point of another path (exact, not inflated)."""
    rad = np.array([0.02, 0.025, 0.03])
    h = 5e-4
    z, samples = zones_and_samples(seed, rad, h)
    for r in range(3):
        for a, b in zip(z.starts[r], z.ends[r]):
            s = np.linspace(a, b, 25)
            q = path_point(z.paths[r], s)
            best = np.full(s.size, np.inf)
            for r2 in range(3):
                if r2 != r:
                    d = np.linalg.norm(q[:, None] - samples[r2][1][None], axis=2).min(1)
                    best = np.minimum(best, d - (rad[r] + rad[r2]))
            # Sampling the other path at h can miss the exact closest point by h/2.
            assert np.all(best <= h / 2 + 1e-9)


def test_collision_graph_matches_brute_force():
    rad = 0.025
    z, samples = zones_and_samples(5, rad, 1e-3)
    brute = set()
    for r in range(3):
        for r2 in range(r + 1, 3):
            d = np.linalg.norm(samples[r][1][:, None] - samples[r2][1][None], axis=2)
            i, j = np.nonzero(d <= 2 * rad)
            k1 = z.interval_at(r, samples[r][0][i])
            k2 = z.interval_at(r2, samples[r2][0][j])
            brute |= {(r, int(a), r2, int(b)) for a, b in zip(k1, k2)}
    exact = set(map(tuple, z.graph_edges.tolist()))
    # Sampling finds a subset of the exact edges; edges it misses must be grazes only.
    assert brute <= exact
    assert len(exact - brute) <= 1
    # Zones are the connected components: nodes joined by an edge share a zone.
    for r, k, r2, k2 in exact:
        assert z.zone_of[r][k] == z.zone_of[r2][k2]


def test_theorem5_random_configurations():
    rng = np.random.default_rng(11)
    paths = team(rng)
    rad = np.array([0.03, 0.02, 0.025])
    z = compute_collision_zones(paths, rad)
    hits = 0
    for _ in range(20000):
        r, r2 = rng.choice(3, 2, replace=False)
        s1, s2 = rng.uniform(0, z.lengths[r]), rng.uniform(0, z.lengths[r2])
        if np.linalg.norm(z.point(r, s1) - z.point(r2, s2)) <= rad[r] + rad[r2]:
            hits += 1
            assert z.zone_at(r, s1) >= 0 and z.zone_at(r, s1) == z.zone_at(r2, s2)
    assert hits > 20


def test_interval_over_waypoint_zero_is_one_interval():
    # Waypoint 0 of robot 0 sits exactly on a crossing of the two circles (x = 0.5,
    # y = 0.5 + 0.16), so its interval there runs over s = 0 and must be one interval.
    ang = np.arctan2(0.16, 0.12)
    p0 = circle((0.38, 0.5), 0.2, 40, phase=ang / (2 * np.pi))
    z = compute_collision_zones([p0, circle((0.62, 0.5), 0.2, 40)], 0.02)
    assert len(z.starts[0]) == 2
    wrapping = z.ends[0] > z.lengths[0]
    assert wrapping.sum() == 1
    assert z.interval_at(0, 0.0) >= 0 and z.interval_at(0, z.lengths[0] - 1e-6) >= 0
    assert z.interval_at(0, 0.0) == z.interval_at(0, z.lengths[0] - 1e-6)


def test_refusals_name_the_robot():
    c = circle((0.5, 0.5), 0.2)
    with pytest.raises(ValueError, match=r'robot 1: its whole path lies inside'):
        # A small loop around a point of robot 0's path is always within 2 rho of it.
        compute_collision_zones([c, circle((0.7, 0.5), 0.01, 12)], 0.03)
    with pytest.raises(ValueError, match=r'robot 1: degenerate path'):
        compute_collision_zones([c, [[0, 0], [1, 0], [0, 0], [1, 0]]], 0.03)
    with pytest.raises(ValueError, match=r'robot 0: degenerate'):
        compute_collision_zones([[[0.2, 0.2]] * 5, c], 0.03)
    with pytest.raises(ValueError, match='not closed'):
        as_closed_path(c, explicit_closure=True, name='robot 3')
    closed = as_closed_path(np.vstack([c, c[:1]]), explicit_closure=True)
    np.testing.assert_allclose(closed, c)
    with pytest.raises(ValueError, match='finite'):
        as_closed_path(np.where(c > 0.6, np.nan, c))
    with pytest.raises(ValueError, match='safety_radii'):
        compute_collision_zones([c, c + 0.3], -1.0)


def test_starts_refused_when_overlapping_or_sharing_a_zone():
    a, b = circle((0.38, 0.5), 0.2), circle((0.62, 0.5), 0.2)
    z = compute_collision_zones([a, b], 0.02)
    L = z.lengths
    # Robot 0 at angle 0 is (0.58, 0.5); robot 1 at angle pi is (0.42, 0.5): far apart.
    check_starts(z, [0.0, L[1] / 2])
    s0 = z.starts[0][0] + 0.5 * (z.ends[0][0] - z.starts[0][0])
    s1_all, p1 = dense(b, 1e-3)
    s1 = s1_all[np.argmin(np.linalg.norm(p1 - z.point(0, s0), axis=1))]
    with pytest.raises(ValueError, match='robots 0 and 1 overlap'):
        check_starts(z, [s0, s1])
    # Both just inside the same zone, not touching each other.
    k0 = 0
    s0 = z.starts[0][k0] + 1e-4
    zone = z.zone_of[0][k0]
    k1 = int(np.nonzero(z.zone_of[1] == zone)[0][0])
    s1 = z.ends[1][k1] - 1e-4
    if np.linalg.norm(z.point(0, s0) - z.point(1, s1)) > 0.04:
        with pytest.raises(ValueError, match='both start inside collision zone'):
            check_starts(z, [s0, s1])


def test_inputs_not_mutated():
    a, b = circle((0.38, 0.5), 0.2), circle((0.62, 0.5), 0.2)
    a0, b0 = a.copy(), b.copy()
    rad = np.array([0.02, 0.02])
    compute_collision_zones([a, b], rad)
    np.testing.assert_array_equal(a, a0)
    np.testing.assert_array_equal(b, b0)
    np.testing.assert_array_equal(rad, [0.02, 0.02])


def test_path_timing_against_numerical_integration():
    rng = np.random.default_rng(2)
    p = team(rng)[2]
    v = rng.uniform(0.1, 1.0, len(p))
    pois = rng.uniform(0.2, 0.8, (6, 2))
    tm = PathTiming([p], [v], pois=pois, footprint_radius=0.12)
    seg = np.linalg.norm(np.roll(p, -1, 0) - p, axis=1)
    np.testing.assert_allclose(tm.periods[0], np.sum(seg / v), rtol=1e-12)
    L = seg.sum()
    s = (np.arange(400000) + 0.5) * (L / 400000)
    j = np.searchsorted(np.concatenate([[0], np.cumsum(seg)]), s, side='right') - 1
    xy = path_point(p, s)
    inside = np.linalg.norm(xy[:, None] - pois[None], axis=2) <= 0.12
    brute = np.sum(inside * (L / 400000) / v[j][:, None], axis=0)
    np.testing.assert_allclose(tm.coverage(0, L), brute, atol=2e-5)
    x0, d = 0.3 * L, 1.7 * L      # over the wrap, more than a lap
    np.testing.assert_allclose(tm.coverage_between(0, x0, d),
                               tm.coverage(0, x0 + d) - tm.coverage(0, x0), atol=1e-12)
    np.testing.assert_allclose(tm.travel_time(0, x0, L), tm.periods[0], rtol=1e-12)
    assert abs(tm.time_scalar(0, 2.3 * L) - float(tm.time(0, 2.3 * L))) < 1e-12


def test_theorem7_bound_by_hand():
    T = np.array([10.0, 20.0])
    Ts = np.array([2.0, 1.0])
    # h = max(12/10, 21/20) = 1.2 -> kappa = -0.2
    assert theorem7_kappa(T, Ts) == pytest.approx(-0.2)
    phi = np.array([1.0, 2.0])
    tau = np.array([[3.0, 1.0], [4.0, 8.0]])
    c = np.array([4.0, 5.0])
    # s = phi - (tau_0 c_0 / 10 + tau_1 c_1 / 20) = [1 - 1.2 - 1.0, 2 - 0.4 - 2.0]
    chk = check_theorem7(phi, tau, c, T, Ts)
    np.testing.assert_allclose(chk.slack, -0.2 * phi - np.array([-1.2, -0.4]))
    assert chk.satisfied == bool(np.all(-0.2 * phi > np.array([-1.2, -0.4])))
    with pytest.raises(ValueError, match='periods'):
        theorem7_kappa([0.0], [1.0])


def test_worst_case_stop_times_two_circles():
    a, b = circle((0.38, 0.5), 0.2, 60), circle((0.62, 0.5), 0.2, 60)
    z = compute_collision_zones([a, b], 0.02)
    v = [np.full(60, 0.5), np.full(60, 0.25)]
    tm = PathTiming([a, b], v)
    ts = worst_case_stop_times(z, tm)
    # Two zones, one interval of each robot in each: robot 0 waits for robot 1's
    # traversals and vice versa.
    len0 = (z.ends[0] - z.starts[0])
    len1 = (z.ends[1] - z.starts[1])
    assert z.n_zones == 2
    np.testing.assert_allclose(ts, [len1.sum() / 0.25, len0.sum() / 0.5], rtol=1e-9)
