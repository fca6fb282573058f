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

"""Tests of the segment-disk geometry (SPEEDLP §2.2, §5.3)."""

from infopath_ros.core.coverage import chord_lengths, covered_arcs, segment_chords
import numpy as np
import pytest


def _brute_chords(waypoints, pois, rho, n_samples=100000):
    """Covered length by midpoint sampling of every segment (error <= 2 l / n_samples)."""
    p0 = waypoints
    p1 = np.roll(waypoints, -1, axis=0)
    t = (np.arange(n_samples) + 0.5) / n_samples
    out = np.zeros((len(pois), len(p0)))
    for j in range(len(p0)):
        pts = p0[j] + t[:, None] * (p1[j] - p0[j])
        inside = np.linalg.norm(pts[None] - pois[:, None], axis=2) <= rho
        out[:, j] = inside.mean(axis=1) * np.linalg.norm(p1[j] - p0[j])
    return out


def _kink_distance(waypoints, pois, rho):
    """Distance of every (poi, segment) pair to a kink of the chord length (independent)."""
    p0 = waypoints
    p1 = np.roll(waypoints, -1, axis=0)
    e = p1 - p0
    seg = np.linalg.norm(e, axis=1)
    u = e / seg[:, None]
    d = pois[:, None, :] - p0[None]
    a = np.einsum('mkj,kj->mk', d, u)
    h = np.linalg.norm(d - a[..., None] * u[None], axis=2)
    delta = np.sqrt(np.clip(rho ** 2 - h ** 2, 0, None))
    cands = [np.abs(h - rho)]
    for s in (a - delta, a + delta):
        cands += [np.abs(s), np.abs(s - seg[None])]
    return np.min(cands, axis=0)


def test_chord_lengths_match_brute_force_sampling():
    """M agrees with dense sampling of each segment to 2e-5 m (sampling error bound)."""
    rng = np.random.default_rng(0)
    w = rng.random((7, 2))
    q = rng.random((40, 2))
    M = chord_lengths(w, q, 0.25)
    ref = _brute_chords(w, q, 0.25)
    seg = np.linalg.norm(np.roll(w, -1, axis=0) - w, axis=1)
    np.testing.assert_allclose(M, ref, atol=2 * seg.max() / 100000 + 1e-12)
    assert (M > 0).sum() > 20          # the instance really exercises the table
    assert np.all(M <= seg[None, :] + 1e-12)


def test_chord_derivatives_match_central_differences():
    """dM/dP0, dM/dP1 vs central FD (h = 1e-6): relative error < 1e-6 away from kinks."""
    rng = np.random.default_rng(1)
    w = rng.random((8, 2))
    q = rng.random((50, 2))
    rho = 0.2
    M, d0, d1 = chord_lengths(w, q, rho, with_derivatives=True)
    smooth = _kink_distance(w, q, rho) > 1e-4
    step = 1e-6
    worst = 0.0
    scale = max(np.abs(d0).max(), np.abs(d1).max())
    for k in range(len(w)):
        for c in range(2):
            wp = w.copy()
            wm = w.copy()
            wp[k, c] += step
            wm[k, c] -= step
            fd = (chord_lengths(wp, q, rho) - chord_lengths(wm, q, rho)) / (2 * step)
            an = np.zeros_like(M)
            an[:, k] += d0[:, k, c]
            an[:, k - 1] += d1[:, k - 1, c]
            mask = smooth[:, [k, k - 1]].all(axis=1)
            worst = max(worst, np.abs(fd - an)[mask].max())
    assert worst / scale < 1e-6


def test_chord_derivative_sanity_checks_of_speedlp_5_3():
    """Two crossings: dm/dP0 = 2 kappa (1 - a/l) n; P0 inside: translation along u is -1."""
    p0 = np.array([[0.0, 0.0]])
    p1 = np.array([[1.0, 0.0]])
    q = np.array([[0.4, 0.05]])
    rho = 0.1
    M, _, _, d0, d1 = segment_chords(p0, p1, q, rho, with_derivatives=True)
    h, a = 0.05, 0.4
    delta = np.sqrt(rho ** 2 - h ** 2)
    np.testing.assert_allclose(M[0, 0], 2 * delta, rtol=1e-14)
    kappa = h / delta
    n = np.array([0.0, 1.0])
    np.testing.assert_allclose(d0[0, 0], 2 * kappa * (1 - a) * n, atol=1e-14)
    np.testing.assert_allclose(d0[0, 0] + d1[0, 0], 2 * kappa * n, atol=1e-14)
    # P0 inside the disk, P1 outside: moving both ends along u shortens the chord at rate 1.
    q2 = np.array([[0.02, 0.01]])
    _, _, _, e0, e1 = segment_chords(p0, p1, q2, rho, with_derivatives=True)
    u = np.array([1.0, 0.0])
    np.testing.assert_allclose((e0[0, 0] + e1[0, 0]) @ u, -1.0, atol=1e-14)


def test_zero_length_segments_and_tangency_are_handled():
    """A zero-length segment covers nothing; tangency gives 0; kappa stays capped."""
    w = np.array([[0.0, 0.0], [0.5, 0.0], [0.5, 0.0], [0.5, 0.5]])
    q = np.array([[0.5, 0.05], [0.25, 0.1]])
    M, d0, d1 = chord_lengths(w, q, 0.1, with_derivatives=True)
    assert M[0, 1] == 0.0 and np.all(d0[:, 1] == 0) and np.all(d1[:, 1] == 0)
    assert M[1, 0] == 0.0                       # tangent to segment 0 (h = rho)
    assert np.all(np.isfinite(d0)) and np.all(np.isfinite(d1))
    # Near tangency the derivative grows like kappa but never above the cap.
    qn = np.array([[0.25, 0.1 - 1e-13]])
    _, _, _, n0, _ = segment_chords(w[:1], w[1:2], qn, 0.1, with_derivatives=True,
                                    kappa_max=1e3)
    assert np.all(np.isfinite(n0)) and np.abs(n0).max() <= 2 * 1e3 + 2


def _brute_arcs(waypoints, q, rho, n=200000):
    """Maximal covered arcs of one POI by sampling the loop in arc length."""
    p1 = np.roll(waypoints, -1, axis=0)
    seg = np.linalg.norm(p1 - waypoints, axis=1)
    cum = np.concatenate([[0], np.cumsum(seg)])
    length = cum[-1]
    s = (np.arange(n) + 0.5) * length / n
    j = np.clip(np.searchsorted(cum, s, side='right') - 1, 0, len(seg) - 1)
    frac = (s - cum[j]) / np.where(seg[j] > 0, seg[j], 1)
    pts = waypoints[j] + frac[:, None] * (p1[j] - waypoints[j])
    inside = np.linalg.norm(pts - q, axis=1) <= rho
    if inside.all():
        return 'full', length
    start = np.flatnonzero(inside & ~np.roll(inside, 1))
    end = np.flatnonzero(inside & ~np.roll(inside, -1))
    if start.size == 0:
        return [], length
    if end[0] < start[0]:
        end = np.roll(end, -1)
    lens = np.mod(end - start, n) + 1
    return sorted(zip(s[start] - 0.5 * length / n, lens * length / n)), length


def test_covered_arcs_match_sampling_including_wrap_and_full_cover():
    """Arcs (start, length) vs sampling to 1e-4 m; wrap across waypoint 0; full loops."""
    rng = np.random.default_rng(3)
    th = np.linspace(0, 2 * np.pi, 13)[:-1]
    w = np.c_[0.5 + 0.3 * np.cos(th), 0.5 + 0.3 * np.sin(th)]
    w = np.insert(w, 5, w[5], axis=0)                    # a zero-length segment
    q = np.vstack([rng.random((25, 2)), [[0.8, 0.5]], [[0.5, 0.5]]])  # waypoint 0; centre
    rho = np.r_[np.full(25, 0.15), 0.15, 0.6]
    for i in range(len(q)):
        arcs = covered_arcs(w, q[i:i + 1], rho[i])
        ref, length = _brute_arcs(w, q[i], rho[i])
        if ref == 'full':
            assert arcs.full[0] and arcs.poi.size == 0
            continue
        assert not arcs.full[0]
        got = sorted(zip(arcs.s_in, arcs.s_out - arcs.s_in))
        assert len(got) == len(ref), (i, got, ref)
        for (s0, ln), (r0, rl) in zip(got, ref):
            assert abs(np.mod(s0 - r0 + length / 2, length) - length / 2) < 1e-4
            assert abs(ln - rl) < 1e-4
        assert np.all((arcs.s_in >= 0) & (arcs.s_in < length))
        assert np.all(arcs.s_out - arcs.s_in <= length)
    # The POI at waypoint 0 has exactly one arc, and it crosses s = 0.
    a0 = covered_arcs(w, q[25:26], 0.15)
    assert a0.poi.size == 1 and a0.s_out[0] > a0.length


def test_covered_arcs_counts_multiple_visits():
    """A zig-zag passing a POI twice gives two arcs whose lengths add up to sum_j M_ij."""
    w = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.1], [0.0, 0.1]])
    q = np.array([[0.5, 0.05], [0.5, 0.5]])
    arcs = covered_arcs(w, q, 0.08)
    M = chord_lengths(w, q, 0.08)
    assert list(arcs.count(2)) == [2, 0]
    np.testing.assert_allclose((arcs.s_out - arcs.s_in).sum(), M[0].sum(), rtol=1e-12)


def test_inputs_are_not_mutated_and_bad_inputs_name_the_field():
    """Inputs stay intact; wrong shapes, NaN, rho <= 0, < 3 waypoints raise naming the field."""
    rng = np.random.default_rng(4)
    w = rng.random((5, 2))
    q = rng.random((6, 2))
    w0, q0 = w.copy(), q.copy()
    chord_lengths(w, q, 0.2, with_derivatives=True)
    covered_arcs(w, q, 0.2)
    assert np.array_equal(w, w0) and np.array_equal(q, q0)
    with pytest.raises(ValueError, match='waypoints'):
        chord_lengths(w[:2], q, 0.2)
    with pytest.raises(ValueError, match='waypoints'):
        chord_lengths(np.c_[w, w[:, :1]], q, 0.2)
    with pytest.raises(ValueError, match='pois'):
        chord_lengths(w, q[:, :1], 0.2)
    bad = q.copy()
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match='pois'):
        chord_lengths(w, bad, 0.2)
    with pytest.raises(ValueError, match='rho'):
        chord_lengths(w, q, 0.0)
    with pytest.raises(ValueError, match='rho'):
        chord_lengths(w, q, np.inf)
