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

"""Tests of the environment model: the basis (2.28) and the region."""

from infopath_ros.core.errors import ConfigError
from infopath_ros.core.field import Region, TruncatedGaussianBasis, weights_from_mapping
import numpy as np
import pytest


def test_basis_matches_formula_2_28_pointwise():
    """K_j = G_j - G_trunc inside rho_trunc, 0 outside, with the 1/(2 pi sigma^2) norm."""
    basis = TruncatedGaussianBasis.grid(Region.unit_square(), (5, 5), 0.4, 0.2)
    rng = np.random.default_rng(0)
    q = rng.random((500, 2))
    k = basis.evaluate(q)
    for j in (0, 6, 24):
        mu = basis.centres[j]
        d2 = ((q - mu) ** 2).sum(axis=1)
        g = np.exp(-d2 / (2 * 0.4 ** 2)) / (2 * np.pi * 0.4 ** 2)
        gt = np.exp(-0.2 ** 2 / (2 * 0.4 ** 2)) / (2 * np.pi * 0.4 ** 2)
        ref = np.where(np.sqrt(d2) < 0.2, g - gt, 0.0)
        np.testing.assert_allclose(k[:, j], ref, atol=1e-15)
    assert np.all(k >= 0)


def test_basis_index_convention_bottom_left_first_then_along_x():
    basis = TruncatedGaussianBasis.grid(Region.unit_square(), (5, 5), 0.4, 0.2)
    np.testing.assert_allclose(basis.centres[0], [0.1, 0.1])
    np.testing.assert_allclose(basis.centres[1], [0.3, 0.1])
    np.testing.assert_allclose(basis.centres[5], [0.1, 0.3])
    np.testing.assert_allclose(basis.centres[24], [0.9, 0.9])


def test_sparse_evaluation_equals_dense():
    basis = TruncatedGaussianBasis.grid(Region.unit_square(), (5, 5), 0.18, 0.15)
    q = np.random.default_rng(1).random((2000, 2))
    rows, cols, vals = basis.evaluate_sparse(q)
    dense = np.zeros((len(q), basis.size))
    dense[rows, cols] = vals
    np.testing.assert_allclose(dense, basis.evaluate(q), atol=1e-15)


def test_weights_mapping_is_one_based_and_validated():
    a = weights_from_mapping({7: 80, 8: 60, 12: 70}, 25)
    assert a[6] == 80 and a[7] == 60 and a[11] == 70 and a.sum() == 210
    with pytest.raises(ConfigError, match=r'environment\.weights\.26'):
        weights_from_mapping({26: 1.0}, 25)
    with pytest.raises(ConfigError, match=r'>= 0'):
        weights_from_mapping({3: -1.0}, 25)
    with pytest.raises(ConfigError, match='finite'):
        weights_from_mapping({3: float('nan')}, 25)


def test_region_rejects_degenerate_and_non_convex_polygons():
    with pytest.raises(ConfigError, match='no area'):
        Region(np.array([[0, 0], [1, 1], [2, 2]]))
    with pytest.raises(ConfigError, match='convex'):
        Region(np.array([[0, 0], [2, 0], [1, 0.5], [2, 2], [0, 2]]))
    with pytest.raises(ConfigError, match='at least 3'):
        Region(np.array([[0, 0], [1, 1]]))


def test_region_orientation_containment_and_projection():
    cw = Region(np.array([[0, 0], [0, 1], [1, 1], [1, 0]]))  # clockwise input
    assert cw.area == pytest.approx(1.0)
    q = np.array([[0.5, 0.5], [1.5, 0.5], [-1.0, -1.0], [0.2, 1.3]])
    np.testing.assert_array_equal(cw.contains(q), [True, False, False, False])
    proj = cw.project(q)
    np.testing.assert_allclose(proj, [[0.5, 0.5], [1.0, 0.5], [0.0, 0.0], [0.2, 1.0]])
    tri = Region(np.array([[0, 0], [2, 0], [0, 2]]))
    p = tri.project(np.random.default_rng(2).normal(scale=3, size=(200, 2)))
    assert tri.contains(p, tol=1e-9).all()
    # The projection is the closest point: no region point on a fine grid is closer.
    g = np.stack(np.meshgrid(np.linspace(0, 2, 81), np.linspace(0, 2, 81)), -1).reshape(-1, 2)
    g = g[tri.contains(g)]
    q = np.array([[3.0, 3.0], [-1.0, 0.5], [1.0, -2.0]])
    best = np.min(np.linalg.norm(q[:, None] - g[None], axis=2), axis=1)
    np.testing.assert_array_less(np.linalg.norm(tri.project(q) - q, axis=1), best + 1e-9)
