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
Tests of the grid partition (core/partition.py) and the exact cells (core/voronoi.py).

Independent references: brute-force nearest-site labelling, a fresh ``GridPartition``
per configuration (for the incremental update), and the exact Voronoi polygons
integrated by a high-order triangle rule (for the cell integrals).
"""

import os

from infopath_ros.core.engine import Team
from infopath_ros.core.errors import ConfigError
from infopath_ros.core.field import Region, TruncatedGaussianBasis
from infopath_ros.core.partition import GridPartition, QuadratureGrid
from infopath_ros.core.scenario import load_scenario
from infopath_ros.core.voronoi import polygon_area, voronoi_polygons
import numpy as np
import pytest
CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')

SQUARE = Region.unit_square()
TRIANGLE = Region(np.array([[0.0, 0.0], [1.2, 0.1], [0.3, 0.9]]))
# SPEC §9 ch4: sigma 0.4, rho_trunc 0.2 on the 5x5 grid; a second, narrower basis makes
# the truncation circles cross many cells.
BASIS = TruncatedGaussianBasis.grid(SQUARE, (5, 5), 0.4, 0.2)
NARROW = TruncatedGaussianBasis.grid(SQUARE, (5, 5), 0.18, 0.15)

# Moments of the incremental update agree with a fresh build to this, relative to the
# largest entry of each array (round-off of the incremental sums).
MOMENT_RTOL = 1e-12


def brute_labels(points, sites):
    """Nearest site by the canonical formula, lowest index on ties."""
    q = np.asarray(points)
    d = (q[:, None, 0] - sites[None, :, 0]) ** 2 + (q[:, None, 1] - sites[None, :, 1]) ** 2
    return np.argmin(d, axis=1)


def brute_moments(grid, basis, labels, n):
    """Moments by dense evaluation of the basis (no sparsity, no incremental sums)."""
    k = basis.evaluate(grid.points) * grid.weights[:, None]
    q = grid.points
    one_hot = np.zeros((len(q), n))
    one_hot[np.arange(len(q)), labels] = 1.0
    km = one_hot.T @ k
    kl = np.stack([one_hot.T @ (k * q[:, :1]), one_hot.T @ (k * q[:, 1:])], axis=1)
    kq = one_hot.T @ (k * (q ** 2).sum(axis=1)[:, None])
    return km, kl, kq, one_hot.T @ grid.weights


def rel_err(a, b):
    return float(np.abs(np.asarray(a) - b).max() / max(np.abs(b).max(), 1e-300))


def assert_same(part, fresh):
    assert np.array_equal(part.labels, fresh.labels)
    for name in ('km', 'kl', 'kq', 'area'):
        e = rel_err(getattr(part, name), getattr(fresh, name))
        assert e < MOMENT_RTOL, (name, e)


# -- QuadratureGrid ----------------------------------------------------------------------

def test_grid_square_midpoint_rule():
    g = QuadratureGrid.from_region(SQUARE, 16)
    assert g.size == 256 and g.resolution == 16
    assert np.isclose(g.weights.sum(), 1.0, rtol=1e-14)
    # Midpoint rule is exact for linear functions on the square.
    assert np.isclose(g.weights @ g.points[:, 0], 0.5, rtol=1e-14)
    assert not g.points.flags.writeable and not g.weights.flags.writeable


def test_grid_triangle_keeps_inside_points_and_converges():
    errs = []
    for res in (32, 64, 128):
        g = QuadratureGrid.from_region(TRIANGLE, res)
        assert TRIANGLE.contains(g.points).all()
        errs.append(abs(g.weights.sum() - TRIANGLE.area) / TRIANGLE.area)
    # Boundary rectangles kept or dropped whole: O(1/res) area error.
    assert errs[-1] < 0.02
    assert errs[-1] < errs[0]


@pytest.mark.parametrize('bad', [3, 0, -5, 4.0, True, '16', 10 ** 6])
def test_grid_resolution_validated(bad):
    with pytest.raises(ConfigError) as exc:
        QuadratureGrid.from_region(SQUARE, bad)
    assert exc.value.key == 'quadrature.resolution'


# -- GridPartition: labels and moments of one configuration ------------------------------

def test_labels_and_moments_match_brute_force():
    rng = np.random.default_rng(0)
    g = QuadratureGrid.from_region(SQUARE, 48)
    sites = rng.random((37, 2))
    sites[5] = sites[2]                           # a duplicate: index 2 must own the cell
    sites[7] = [1.4, -0.3]                        # outside the region
    part = GridPartition(g, NARROW, sites)
    lab = brute_labels(g.points, sites)
    assert np.array_equal(part.labels, lab)
    assert part.area[5] == 0.0 and part.area[2] > 0.0
    km, kl, kq, area = brute_moments(g, NARROW, lab, len(sites))
    for got, ref in ((part.km, km), (part.kl, kl), (part.kq, kq), (part.area, area)):
        assert got.shape == ref.shape
        assert rel_err(got, ref) < 1e-12


def test_ties_go_to_lowest_index():
    # Grid points at x = (k + 0.5) / 8 are exactly equidistant from sites mirrored
    # about x = 0.5 on the line x = 0.5 only if a point sits on it; use sites placed so
    # that a whole column of grid points lies on the bisector.
    g = QuadratureGrid.from_region(SQUARE, 8)
    x0 = (3 + 0.5) / 8
    sites = np.array([[x0 + 0.25, 0.5], [x0 - 0.25, 0.5]])
    part = GridPartition(g, BASIS, sites)
    on_bisector = np.isclose(g.points[:, 0], x0)
    assert on_bisector.sum() == 8
    assert np.all(part.labels[on_bisector] == 0)
    assert np.array_equal(part.labels, brute_labels(g.points, sites))


def test_single_site_owns_everything():
    g = QuadratureGrid.from_region(TRIANGLE, 20)
    part = GridPartition(g, BASIS, [[0.3, 0.3]])
    assert np.all(part.labels == 0)
    assert np.isclose(part.area[0], g.weights.sum())
    part.update([[5.0, 5.0]])
    assert np.all(part.labels == 0) and part.stats['changed'] == 0


def test_moment_identities():
    rng = np.random.default_rng(1)
    g = QuadratureGrid.from_region(SQUARE, 40)
    part = GridPartition(g, BASIS, rng.random((25, 2)))
    k = BASIS.evaluate(g.points) * g.weights[:, None]
    # The cells tile the grid: the moments summed over cells are the integrals over Q.
    assert np.allclose(part.km.sum(axis=0), k.sum(axis=0), rtol=1e-12)
    assert np.allclose(part.kl.sum(axis=0), g.points.T @ k, rtol=1e-12)
    assert np.isclose(part.area.sum(), 1.0, rtol=1e-12)


# -- GridPartition.update: incremental == full ------------------------------------------

def _random_motions(rng, p, steps):
    n = len(p)
    for k in range(steps):
        kind = k % 6
        p = p.copy()
        if kind == 0:
            p += rng.normal(0.0, 0.002, p.shape)             # small moves
        elif kind == 1:
            p += rng.normal(0.0, 0.08, p.shape)              # large moves
        elif kind == 2:
            i, j = rng.choice(n, 2, replace=False)
            p[i] = p[j]                                      # coincident sites
        elif kind == 3:
            p[rng.integers(n)] = rng.normal(0.5, 1.0, 2)     # outside the region
        elif kind == 4:
            i, j = rng.choice(n, 2, replace=False)
            p[[i, j]] = p[[j, i]] + rng.normal(0.0, 1e-3, (2, 2))   # crossing sites
        else:
            idx = rng.choice(n, 3, replace=False)
            p[idx] += rng.normal(0.0, 0.01, (3, 2))          # a few sites only
        yield p


@pytest.mark.parametrize('refresh_every', [1000, 7])
def test_update_equals_full_recomputation_random_motions(refresh_every):
    rng = np.random.default_rng(2)
    g = QuadratureGrid.from_region(SQUARE, 40)
    p = rng.random((30, 2))
    part = GridPartition(g, NARROW, p, refresh_every=refresh_every)
    for p in _random_motions(rng, p, 150):
        part.update(p)
        assert np.array_equal(part.labels, brute_labels(g.points, p))
        assert_same(part, GridPartition(g, NARROW, p))


def test_update_equals_full_recomputation_lloyd_motion():
    """Damped Lloyd from a zig-zag: the path-shaping motion the engine produces."""
    rng = np.random.default_rng(3)
    g = QuadratureGrid.from_region(SQUARE, 64)
    t = np.linspace(0.0, 1.0, 60)
    zig = np.column_stack([0.05 + 0.9 * t, 0.5 + 0.4 * np.sign(np.sin(12 * np.pi * t))
                           * np.abs(np.sin(12 * np.pi * t))])
    zig += rng.normal(0.0, 1e-3, zig.shape)
    a = rng.uniform(0.0, 80.0, BASIS.size)
    part = GridPartition(g, BASIS, zig, refresh_every=1000)
    p = zig
    requeried = []
    for _ in range(60):
        m = part.km @ a
        c = (part.kl @ a) / np.where(m > 0, m, np.inf)[:, None]
        c = np.where(m[:, None] > 0, c, p)
        p = p + 0.3 * (c - p)
        part.update(p)
        requeried.append(part.stats['requeried'])
        assert np.array_equal(part.labels, brute_labels(g.points, p))
        assert_same(part, GridPartition(g, BASIS, p))
    # The certificate must pay off: late steps re-query a small fraction of the grid.
    assert max(requeried[-10:]) < 0.2 * g.size


def test_update_equals_brute_force_under_engine_motion():
    """
    The real path-shaping motion: the ch. 4 team (10 x 24 waypoints) at resolution 64.

    Its waypoints start in clusters (ten robots on one zig-zag, 5 mm jitter) and move
    up to 0.9 of the way to the target per step, then creep for long; some steps freeze
    a random half of them (the persistent controller's move mask). Labels are checked
    against brute force after every step, the moments against a fresh build every 10.
    """
    sc = load_scenario(os.path.join(CONFIG, 'ch4_multi_ipc.yaml'),
                       overrides={'robots.path.zigzag.n': 24, 'quadrature.resolution': 64})
    team = Team(sc)
    while np.any(team.laps < 1):
        team.step(shaping=False)
    part = team.partition
    g = team.grid
    rng = np.random.default_rng(9)
    stats = []
    for k in range(160):
        mask = rng.random(len(team.waypoints)) < 0.5 if k % 4 == 3 else None
        before = team.waypoints.copy()
        team.step(shaping=True, move_mask=mask)
        if mask is not None:
            assert np.array_equal(team.waypoints[~mask], before[~mask])
        assert np.array_equal(part.labels, brute_labels(g.points, team.waypoints)), k
        if k % 10 == 9:
            assert_same(part, GridPartition(g, sc.basis, team.waypoints))
        stats.append(dict(part.stats))
    assert any(s['rebuilt'] for s in stats) and any(not s['rebuilt'] for s in stats)
    assert sum(s['changed'] for s in stats) > 0
    # The certificate pays off once the motion slows down.
    assert np.mean([s['requeried'] for s in stats[-20:]]) < 0.5 * g.size


def test_update_with_clusters_frozen_sites_and_a_scattered_grid():
    """
    Coincident and clustered sites, sites that never move, and a grid that is no lattice.

    Half the sites stay frozen, the others wander (some far outside); ties between
    coincident sites must keep going to the lowest index.
    """
    rng = np.random.default_rng(10)
    pts = rng.random((900, 2))
    g = QuadratureGrid(pts, np.full(900, 1.0 / 900), 30)
    centres = rng.random((6, 2))
    p = np.repeat(centres, 5, axis=0) + rng.normal(0.0, 1e-3, (30, 2))
    p[[1, 7]] = p[[0, 6]]                              # exact duplicates
    frozen = np.arange(30) % 2 == 0
    part = GridPartition(g, NARROW, p, refresh_every=1000)
    assert part.area[1] == 0.0 and part.area[7] == 0.0        # duplicates own nothing
    for k in range(80):
        p = p.copy()
        scale = 0.05 if k < 20 else 0.004
        p[~frozen] += rng.normal(0.0, scale, (int((~frozen).sum()), 2))
        if k % 17 == 5:
            p[3] = [2.5, -1.0]
        part.update(p)
        assert np.array_equal(part.labels, brute_labels(g.points, p)), k
        if k % 8 == 7:
            assert_same(part, GridPartition(g, NARROW, p))


def test_update_only_rechecks_near_moving_sites():
    """A site that moves a little only re-decides points near its own cell."""
    rng = np.random.default_rng(11)
    g = QuadratureGrid.from_region(SQUARE, 128)
    p = rng.random((60, 2))
    part = GridPartition(g, BASIS, p)
    q = p.copy()
    q[10] += [2e-3, -1e-3]
    part.update(q)
    lab = brute_labels(g.points, q)
    assert np.array_equal(part.labels, lab)
    # 60 cells of ~270 points each: only points near the moved site's cell boundary
    # are re-decided (measured: 74), not the grid.
    assert 0 < part.stats['requeried'] < 0.05 * g.size
    assert part.stats['changed'] == np.count_nonzero(lab != brute_labels(g.points, p))
    assert part.stats['moved'] == 1


def test_update_without_motion_and_stats():
    rng = np.random.default_rng(4)
    g = QuadratureGrid.from_region(SQUARE, 32)
    p = rng.random((20, 2))
    part = GridPartition(g, BASIS, p)
    part.update(p)
    assert part.stats['moved'] == 0 and part.stats['changed'] == 0
    assert part.stats['requeried'] == part.stats['ties'] == 0
    q = p.copy()
    q[3] += [0.05, 0.0]
    part.update(q)
    assert part.stats['moved'] == 1
    assert part.stats['changed'] == np.count_nonzero(brute_labels(g.points, q)
                                                     != brute_labels(g.points, p))
    assert set(part.stats) >= {'moved', 'requeried', 'changed', 'ties', 'refreshed'}


def test_update_validates_and_does_not_mutate():
    rng = np.random.default_rng(5)
    g = QuadratureGrid.from_region(SQUARE, 16)
    p = rng.random((6, 2))
    part = GridPartition(g, BASIS, p)
    q = p + 0.01
    q_before = q.copy()
    part.update(q)
    assert np.array_equal(q, q_before)
    assert np.array_equal(part.positions, q) and not part.positions.flags.writeable
    q[0] = 9.0                                   # the partition holds its own copy
    assert not np.array_equal(part.positions, q)
    with pytest.raises(ValueError, match='positions'):
        part.update(rng.random((7, 2)))
    with pytest.raises(ValueError, match='positions'):
        part.update(rng.random((6, 3)))
    bad = rng.random((6, 2))
    bad[4, 1] = np.nan
    with pytest.raises(ValueError, match='index 4'):
        part.update(bad)
    with pytest.raises(ValueError, match='index 0'):
        GridPartition(g, BASIS, [[np.inf, 0.0]])
    for name in ('labels', 'km', 'kl', 'kq', 'area'):
        with pytest.raises(ValueError):
            getattr(part, name)[...] = 0


# -- cell integrals against the exact polygons --------------------------------------------

def _gauss_triangle(a, b, c, order=6, sub=6):
    """Points and weights on triangle abc: subdivided, collapsed-square Gauss rule."""
    x, w = np.polynomial.legendre.leggauss(order)
    x = 0.5 * (x + 1.0)
    w = 0.5 * w
    u, v = np.meshgrid(x, x, indexing='ij')
    wu = np.outer(w, w) * u                    # Duffy Jacobian (up to the triangle area)
    u, v, wu = u.ravel(), v.ravel(), wu.ravel()
    pts, wts = [], []
    # Split into sub^2 congruent triangles via barycentric lattice.
    for i in range(sub):
        for j in range(sub - i):
            corners = [((i, j), (i + 1, j), (i, j + 1))]
            if i + j < sub - 1:
                corners.append(((i + 1, j), (i + 1, j + 1), (i, j + 1)))
            for tri in corners:
                pp = [a + (ii / sub) * (b - a) + (jj / sub) * (c - a) for ii, jj in tri]
                e1, e2 = pp[1] - pp[0], pp[2] - pp[1]
                q = pp[0] + u[:, None] * e1 + (u * v)[:, None] * e2
                area2 = abs(e1[0] * (pp[2] - pp[0])[1] - e1[1] * (pp[2] - pp[0])[0])
                pts.append(q)
                wts.append(wu * area2)
    return np.concatenate(pts), np.concatenate(wts)


def exact_cell_integrals(sites, region, basis, a):
    """Mass, first moment and area of each exact cell (phi = K^T a), fine quadrature."""
    cells = voronoi_polygons(sites, region)
    mass, first, area = [], [], []
    for poly in cells:
        if len(poly) < 3:
            mass.append(0.0)
            first.append(np.zeros(2))
            area.append(0.0)
            continue
        pts, wts = [], []
        for k in range(1, len(poly) - 1):
            q, w = _gauss_triangle(poly[0], poly[k], poly[k + 1])
            pts.append(q)
            wts.append(w)
        q, w = np.concatenate(pts), np.concatenate(wts)
        phi = basis.evaluate(q) @ a
        mass.append(w @ phi)
        first.append((w * phi) @ q)
        area.append(w.sum())
    return np.array(mass), np.array(first), np.array(area)


def test_cell_integrals_converge_to_exact_cells():
    """
    Grid cell integrals vs exact polygons integrated by a subdivided Gauss rule.

    The error measure is the largest per-cell error of M, L (each component) and area,
    relative to the mean cell value. Indicator functions integrated by the midpoint
    rule converge like 1/resolution; asserted: the fitted order over resolutions 32..256
    is >= 0.7 for each quantity, and at 256 the errors are < 3 %. (Measured: order
    ~1.3–1.4, errors at 256 about 1 %.) The triangle rule's own error is far smaller
    (area exact to 1e-12, checked).
    """
    rng = np.random.default_rng(6)
    sites = 0.05 + 0.9 * rng.random((40, 2))
    a = rng.uniform(0.0, 80.0, BASIS.size)
    m_ex, l_ex, area_ex = exact_cell_integrals(sites, SQUARE, BASIS, a)
    assert np.allclose(area_ex, [polygon_area(c) for c in voronoi_polygons(sites, SQUARE)],
                       rtol=1e-10)
    res_list = (32, 64, 128, 256)
    errs = []
    for res in res_list:
        part = GridPartition(QuadratureGrid.from_region(SQUARE, res), BASIS, sites)
        m = part.km @ a
        lv = part.kl @ a
        errs.append([np.abs(m - m_ex).max() / m_ex.mean(),
                     np.abs(lv[:, 0] - l_ex[:, 0]).max() / np.abs(l_ex[:, 0]).mean(),
                     np.abs(lv[:, 1] - l_ex[:, 1]).max() / np.abs(l_ex[:, 1]).mean(),
                     np.abs(part.area - area_ex).max() / area_ex.mean()])
    errs = np.array(errs)
    order = -np.polyfit(np.log(res_list), np.log(errs), 1)[0]
    assert np.all(order >= 0.7), (order, errs)
    assert np.all(errs[-1] < 0.03), errs[-1]


def test_grid_labels_agree_with_polygons():
    rng = np.random.default_rng(7)
    sites = rng.random((30, 2))
    g = QuadratureGrid.from_region(SQUARE, 64)
    part = GridPartition(g, BASIS, sites)
    cells = voronoi_polygons(sites, SQUARE)
    for i, poly in enumerate(cells):
        q = g.points[part.labels == i]
        e = np.roll(poly, -1, axis=0) - poly
        cross = e[None, :, 0] * (q[:, None, 1] - poly[None, :, 1]) \
            - e[None, :, 1] * (q[:, None, 0] - poly[None, :, 0])
        assert np.all(cross >= -1e-12), i


# -- voronoi_polygons ---------------------------------------------------------------------

def _check_tiling(sites, region, cells):
    assert len(cells) == len(sites)
    assert np.isclose(sum(polygon_area(c) for c in cells), region.area, rtol=1e-10)
    a, b = region.halfplanes()
    for i, poly in enumerate(cells):
        if len(poly) == 0:
            continue
        d = np.linalg.norm(poly[:, None, :] - sites[None], axis=2)
        mine = d[:, i]
        # Every vertex: nearest to its own site, and on the boundary or equidistant
        # to its site and at least one other site.
        assert np.all(mine <= d.min(axis=1) + 1e-9)
        on_boundary = np.any(np.abs(poly @ a.T - b) < 1e-9, axis=1)
        others = np.delete(d, i, axis=1)
        equi = np.any(np.abs(others - mine[:, None]) < 1e-9, axis=1)
        assert np.all(on_boundary | equi)


@pytest.mark.parametrize('region', [SQUARE, TRIANGLE], ids=['square', 'triangle'])
def test_voronoi_random_sites_tile_region(region):
    rng = np.random.default_rng(8)
    g = QuadratureGrid.from_region(region, 8)
    sites = g.points[rng.choice(g.size, min(25, g.size), replace=False)]
    sites = sites + rng.normal(0.0, 0.01, sites.shape)
    sites = region.project(sites)
    cells = voronoi_polygons(sites, region)
    _check_tiling(sites, region, cells)
    for i, poly in enumerate(cells):
        e = np.roll(poly, -1, axis=0) - poly
        rel = sites[i] - poly
        assert np.all(e[:, 0] * rel[:, 1] - e[:, 1] * rel[:, 0] >= -1e-12)   # site inside


def test_voronoi_degenerate_inputs():
    one = voronoi_polygons([[0.2, 0.7]], SQUARE)
    assert np.isclose(polygon_area(one[0]), 1.0)
    two = np.array([[0.25, 0.5], [0.75, 0.5]])
    cells = voronoi_polygons(two, SQUARE)
    assert np.allclose([polygon_area(c) for c in cells], [0.5, 0.5])
    _check_tiling(two, SQUARE, cells)
    line = np.column_stack([np.linspace(0.1, 0.9, 9), np.linspace(0.1, 0.9, 9)])
    cells = voronoi_polygons(line, SQUARE)
    _check_tiling(line, SQUARE, cells)
    grid = QuadratureGrid.from_region(SQUARE, 4).points     # cocircular quadruples
    _check_tiling(grid, SQUARE, voronoi_polygons(grid, SQUARE))
    dup = np.array([[0.3, 0.3], [0.7, 0.6], [0.3, 0.3], [0.2, 0.8]])
    cells = voronoi_polygons(dup, SQUARE)
    assert cells[2].shape == (0, 2) and polygon_area(cells[0]) > 0
    _check_tiling(dup, SQUARE, cells)
    with pytest.raises(ValueError, match='index 1'):
        voronoi_polygons([[0.1, 0.1], [np.nan, 0.0]], SQUARE)
