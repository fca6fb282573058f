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
Exact Voronoi cells clipped to the convex environment.

Implements the cells ``V_i`` of SPEC.md §2 / (4.1) as polygons, by half-plane
clipping: ``V_i = Q ∩ {q : ||q - p_i|| <= ||q - p_j||, j != i}``. Only the Delaunay
neighbours of ``p_i`` can contribute a bisector, so each cell is clipped by those only
(all other sites when the Delaunay triangulation does not exist). Used for figures, for
the cross-check of the grid partition (``partition.py``) and by the reference
implementation in ``bench/``; the engine itself integrates on a quadrature grid.
"""

import numpy as np
from scipy.spatial import Delaunay, QhullError


def polygon_area(poly):
    """
    Return the (unsigned) area of a simple polygon [m^2] (shoelace formula).

    Parameters
    ----------
    poly : (k, 2) array_like
        Vertices in order (either orientation). Fewer than three vertices give 0.

    """
    p = np.asarray(poly, dtype=float).reshape(-1, 2)
    if len(p) < 3:
        return 0.0
    x, y = p[:, 0], p[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)))


def clip_halfplane(poly, normal, offset):
    """
    Clip a convex polygon to the half-plane ``normal . q <= offset``.

    Sutherland–Hodgman on one edge. Returns the clipped polygon, counter-clockwise
    if the input was, possibly empty ``(0, 2)``.
    """
    if len(poly) == 0:
        return poly
    s = poly @ normal - offset
    inside = s <= 0.0
    if inside.all():
        return poly
    if not inside.any():
        return poly[:0]
    nxt = np.roll(np.arange(len(poly)), -1)
    out = []
    for k in range(len(poly)):
        a, b = poly[k], poly[nxt[k]]
        sa, sb = s[k], s[nxt[k]]
        if sa <= 0.0:
            out.append(a)
        if (sa <= 0.0) != (sb <= 0.0):
            t = sa / (sa - sb)
            out.append(a + t * (b - a))
    return np.array(out).reshape(-1, 2)


def _neighbours(sites):
    """Return, for each (distinct) site, the candidate neighbours whose bisectors matter."""
    n = len(sites)
    if n <= 3:
        return [np.delete(np.arange(n), i) for i in range(n)]
    centred = sites - sites.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    if sv[1] <= 1e-12 * max(sv[0], 1e-300):
        # Collinear sites: the cells are slabs, bounded by the neighbours along the line.
        _, _, vt = np.linalg.svd(centred)
        order = np.argsort(centred @ vt[0], kind='stable')
        nb = [[] for _ in range(n)]
        for a, b in zip(order[:-1], order[1:]):
            nb[a].append(b)
            nb[b].append(a)
        return [np.array(x, dtype=int) for x in nb]
    try:
        tri = Delaunay(sites)
    except QhullError:
        return [np.delete(np.arange(n), i) for i in range(n)]
    indptr, indices = tri.vertex_neighbor_vertices
    nb = [indices[indptr[i]:indptr[i + 1]] for i in range(n)]
    if len(tri.coplanar):
        # Qhull left some sites out of the triangulation (nearly coincident with another
        # after its own tolerance): fall back to all pairs for safety.
        return [np.delete(np.arange(n), i) for i in range(n)]
    return nb


def voronoi_polygons(sites, region):
    """
    Return the exact Voronoi cells of ``sites`` clipped to a convex ``region``.

    SPEC.md §2, (4.1): ``V_i = {q in Q : ||q - p_i|| <= ||q - p_j|| for all j != i}``.

    Parameters
    ----------
    sites : (n, 2) array_like
        Site positions [m, ENU]; ``n >= 1``. Sites outside the region are allowed (their
        cell is whatever part of ``Q`` is nearest to them, possibly empty).
    region : Region
        The convex environment ``Q`` (``infopath_ros.core.field.Region``).

    Returns
    -------
    list of (k_i, 2) ndarray
        Cell ``i`` as a counter-clockwise polygon; an empty cell is a ``(0, 2)`` array.

    Notes
    -----
    Duplicate sites (exactly equal coordinates) share one cell; the decision, matching
    the grid partition's tie rule (lowest index wins), is that the lowest index gets the
    whole cell and every later duplicate an empty ``(0, 2)`` polygon. One site gets the
    whole region; collinear sites get slabs.
    """
    p = np.asarray(sites, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) == 0:
        raise ValueError(f'sites: expected a non-empty (n, 2) array, got shape {p.shape}')
    bad = np.flatnonzero(~np.isfinite(p).all(axis=1))
    if len(bad):
        raise ValueError(f'sites: non-finite position at index {int(bad[0])}')
    _, first = np.unique(p, axis=0, return_index=True)
    order = np.argsort(first)                 # distinct sites in order of first occurrence
    uniq_idx = first[order]
    u = p[uniq_idx]
    nb = _neighbours(u)
    base = np.asarray(region.vertices, dtype=float)
    cells_u = []
    for i in range(len(u)):
        poly = base
        for j in nb[i]:
            normal = u[j] - u[i]
            offset = 0.5 * (u[j] @ u[j] - u[i] @ u[i])
            poly = clip_halfplane(poly, normal, offset)
            if len(poly) == 0:
                break
        cells_u.append(np.array(poly, dtype=float).reshape(-1, 2))
    out = [np.zeros((0, 2)) for _ in range(len(p))]
    for k, idx in enumerate(uniq_idx):
        out[idx] = cells_u[k]
    return out
