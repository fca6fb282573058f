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
The thesis's way of computing the cell integrals, as a straightforward reference.

Soltero 2012, section 2.5: "The spatial integrals are approximated by discretizing each
Voronoi region into a 7 x 7 grid and summing contributions of the integrand over the
grid." Here: exact clipped cells (``voronoi_polygons``), then per cell a 7x7 midpoint
lattice over the cell's bounding box, the points inside the polygon kept, each weighted
by ``polygon area / number kept`` (so the area is exact). Returns the same moments as
``GridPartition`` (SPEC.md §2), for the benchmark.
"""

import numpy as np

from infopath_ros.core.voronoi import polygon_area, voronoi_polygons  # noqa: I100


def cell_points(poly, per_side=7):
    """Return the quadrature points and weights of one convex cell (7x7 by default)."""
    lo = poly.min(axis=0)
    hi = poly.max(axis=0)
    t = (np.arange(per_side) + 0.5) / per_side
    gx, gy = np.meshgrid(lo[0] + t * (hi[0] - lo[0]), lo[1] + t * (hi[1] - lo[1]))
    q = np.column_stack([gx.ravel(), gy.ravel()])
    e = np.roll(poly, -1, axis=0) - poly
    cross = e[None, :, 0] * (q[:, None, 1] - poly[None, :, 1]) \
        - e[None, :, 1] * (q[:, None, 0] - poly[None, :, 0])
    q = q[np.all(cross >= 0.0, axis=1)]
    if len(q) == 0:
        # A sliver narrower than the lattice: use its vertex mean as a 1-point rule.
        q = poly.mean(axis=0, keepdims=True)
    return q, np.full(len(q), polygon_area(poly) / len(q))


def reference_moments(sites, region, basis, *, per_side=7):
    """
    Return ``km, kl, kq, area`` of the exact Voronoi cells by per-cell quadrature.

    Shapes ``(n, m)``, ``(n, 2, m)``, ``(n, m)``, ``(n,)`` as ``GridPartition``.
    """
    p = np.asarray(sites, dtype=float)
    cells = voronoi_polygons(p, region)
    pts, wts, owner = [], [], []
    for i, poly in enumerate(cells):
        if len(poly) < 3:
            continue
        q, w = cell_points(poly, per_side)
        pts.append(q)
        wts.append(w)
        owner.append(np.full(len(q), i))
    q = np.concatenate(pts)
    w = np.concatenate(wts)
    owner = np.concatenate(owner)
    k = basis.evaluate(q) * w[:, None]
    n, m = len(p), basis.size
    km = np.zeros((n, m))
    kl = np.zeros((n, 2, m))
    kq = np.zeros((n, m))
    np.add.at(km, owner, k)
    np.add.at(kl[:, 0], owner, k * q[:, :1])
    np.add.at(kl[:, 1], owner, k * q[:, 1:])
    np.add.at(kq, owner, k * (q ** 2).sum(axis=1)[:, None])
    area = np.bincount(owner, weights=w, minlength=n)
    return km, kl, kq, area
