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
The joint Voronoi partition on a quadrature grid and its cell moments of the basis.

SPEC.md §2 needs, for every waypoint ``p_i`` of every robot (one joint partition,
(4.1)), integrals over its cell ``V_i`` of ``phi = K^T a`` times ``1``, ``q`` and
``||q - p_i||^2`` ((2.2)–(2.4), (4.2)), and ``b`` of (2.21)/(4.14). All of them are
linear in the per-cell moments of the basis, which this module keeps:

* ``km[i, j]    = INT_{V_i} K_j(q) dq``
* ``kl[i, :, j] = INT_{V_i} q K_j(q) dq``
* ``kq[i, j]    = INT_{V_i} ||q||^2 K_j(q) dq``
* ``area[i]     = INT_{V_i} dq``

so that ``M_i = W_s km_i . a``, ``L_i = W_s kl_i @ a``,
``INT_{V_i} ||q - p_i||^2 phi = (kq_i - 2 p_i . kl_i + |p_i|^2 km_i) . a`` and
``b = sum_i W_s (kl_i^T u_i - km_i (p_i . u_i))``.

The integrals use a fixed quadrature grid (``QuadratureGrid``): each grid point belongs
to the cell of its nearest site, and the partition is updated incrementally as the
sites move (``GridPartition.update``), with a certificate that proves which points
cannot have changed owner; the result is exactly the labelling a full recomputation
gives.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .errors import ConfigError

#: Default lattice size (points per side of the region's bounding box). 128^2 points
#: cost about as many basis evaluations as the thesis's 7x7 per cell for 280 cells.
DEFAULT_RESOLUTION = 128

# Largest lattice accepted (memory: ~60 bytes per point plus the basis non-zeros).
_MAX_RESOLUTION = 4096

# Lattice points per side of a certificate tile (GridPartition notes): small tiles keep
# the candidate lists short and the certificate local; ~4096 of them at 256^2.
_TILE_POINTS = 4

# At most this many tiles per side (so tile ids fit the uint16 radix sort up to 256^2
# tiles and per-tile work stays small next to the per-point work).
_MAX_TILES_SIDE = 256

# Margin of the candidate lists as a fraction of the mean site spacing: lists stay
# valid while the two largest path lengths since the last rebuild sum to less.
_MARGIN = 0.3

# Tiles per side of the blocks whose largest reach bounds a list rebuild's search.
_BLOCK = 8

# A dense re-query works on blocks of this many (point, candidate) pairs.
_QUERY_BLOCK = 1 << 20


@dataclass(frozen=True)
class QuadratureGrid:
    """
    A point set with weights for integrals over the region ``Q``.

    ``INT_Q f(q) dq ~= sum_g weights[g] f(points[g])``.

    Attributes
    ----------
    points : (G, 2) ndarray
        Quadrature points [m, ENU], read-only.
    weights : (G,) ndarray
        Weights [m^2], read-only.
    resolution : int
        Lattice points per side of the bounding box it was built from.

    """

    points: np.ndarray
    weights: np.ndarray
    resolution: int

    def __post_init__(self):
        p = np.array(self.points, dtype=float)
        w = np.array(self.weights, dtype=float)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) == 0:
            raise ValueError(f'points: expected a non-empty (G, 2) array, got shape {p.shape}')
        if w.shape != (len(p),):
            raise ValueError(f'weights: expected shape ({len(p)},), got {w.shape}')
        if not (np.isfinite(p).all() and np.isfinite(w).all()):
            raise ValueError('points, weights: must be finite')
        p.setflags(write=False)
        w.setflags(write=False)
        object.__setattr__(self, 'points', p)
        object.__setattr__(self, 'weights', w)
        object.__setattr__(self, 'resolution', int(self.resolution))

    @classmethod
    def from_region(cls, region, resolution=DEFAULT_RESOLUTION):
        """
        Build the cell-centre (midpoint) rule on a lattice over the region's bounding box.

        The bounding box is cut into ``resolution x resolution`` equal rectangles; each
        contributes its centre with weight equal to its area, and is kept iff its centre
        lies in the (convex) region, points on the boundary included. For the unit square
        (the thesis's environment) the rule covers ``Q`` exactly and its error is
        ``O(h^2)`` for smooth integrands, but the cell integrals of a Voronoi partition
        are of discontinuous functions (cell indicators), so they converge like
        ``O(h)``, ``h = extent / resolution``. For a non-rectangular region the rule also
        has an ``O(h)`` boundary error (partial rectangles are kept or dropped whole).

        Parameters
        ----------
        region : Region
            The convex environment ``Q``.
        resolution : int
            Lattice points per side, ``>= 4`` (the ``quadrature.resolution`` setting).

        Raises
        ------
        ConfigError
            ``quadrature.resolution`` not an integer in ``[4, 4096]``.

        """
        if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)):
            raise ConfigError('quadrature.resolution', resolution, 'must be an integer')
        if not 4 <= resolution <= _MAX_RESOLUTION:
            raise ConfigError('quadrature.resolution', resolution,
                              f'must be in [4, {_MAX_RESOLUTION}]')
        res = int(resolution)
        xmin, ymin, xmax, ymax = region.bounds
        hx = (xmax - xmin) / res
        hy = (ymax - ymin) / res
        xs = xmin + (np.arange(res) + 0.5) * hx
        ys = ymin + (np.arange(res) + 0.5) * hy
        gx, gy = np.meshgrid(xs, ys)
        pts = np.column_stack([gx.ravel(), gy.ravel()])
        pts = pts[region.contains(pts)]
        return cls(pts, np.full(len(pts), hx * hy), res)

    @property
    def size(self):
        """Number of quadrature points ``G``."""
        return len(self.points)


def _read_only(a):
    v = a.view()
    v.flags.writeable = False
    return v


def _ranges(starts, stops):
    """Return the concatenation of ``arange(starts[i], stops[i])`` without a Python loop."""
    lens = stops - starts
    tot = int(lens.sum())
    if tot == 0:
        return np.zeros(0, dtype=np.intp)
    shift = starts - np.concatenate([[0], np.cumsum(lens)[:-1]])
    return np.repeat(shift, lens) + np.arange(tot)


def _two_largest(x):
    """Return the sum of the two largest entries of ``x`` (twice the entry if one)."""
    if len(x) < 2:
        return 2.0 * float(x.max())
    top = np.partition(x, len(x) - 2)[-2:]
    return float(top[0] + top[1])


def _box_near(px, py, box):
    """Return the distance from points to boxes ``(xlo, xhi, ylo, yhi)`` (broadcast)."""
    xlo, xhi, ylo, yhi = box
    dx = np.maximum(np.maximum(xlo - px, px - xhi), 0.0)
    dy = np.maximum(np.maximum(ylo - py, py - yhi), 0.0)
    return np.hypot(dx, dy)


def _box_far(px, py, box):
    """Return the largest distance from points to the points of boxes (broadcast)."""
    xlo, xhi, ylo, yhi = box
    return np.hypot(np.maximum(np.abs(px - xlo), np.abs(px - xhi)),
                    np.maximum(np.abs(py - ylo), np.abs(py - yhi)))


class GridPartition:
    """
    The joint Voronoi partition (4.1) of the grid points, with the basis moments per cell.

    Every grid point belongs to its nearest site (Euclidean distance). Ties - a point
    exactly equidistant, in floating point, from several sites, e.g. coincident sites -
    go to the lowest site index (the result of ``argmin`` over
    ``(qx - px)^2 + (qy - py)^2``); a duplicate site therefore owns nothing while an
    earlier one sits at the same place. Sites may lie outside the region.

    Parameters
    ----------
    grid : QuadratureGrid
        The quadrature points and weights.
    basis : TruncatedGaussianBasis
        The basis ``K``; its non-zeros on the grid are computed once here.
    positions : (n, 2) array_like
        The sites ``p_i`` [m, ENU], ``n >= 1``; copied.
    refresh_every : int, optional
        Recompute the moments from scratch every this many updates (keyword-only), so the
        round-off of the incremental sums stays at ~1e-14 of the largest entry.

    Attributes
    ----------
    labels : (G,) int ndarray
        Owner index of each grid point (read-only view).
    km, kl, kq, area : ndarray
        The moments of the module docstring, shapes ``(n, m)``, ``(n, 2, m)``,
        ``(n, m)``, ``(n,)`` [m^2 times the units of q^0, q, q^2] (read-only views).
    positions : (n, 2) ndarray
        The current sites (read-only copy).
    stats : dict
        About the last update: ``moved`` (sites that moved), ``requeried`` (points
        whose owner was re-decided because their certificate failed), ``changed``
        (points that changed owner), ``ties`` (re-decided points whose two nearest
        sites are within round-off, ``tol``, of each other), ``refreshed`` (moments
        recomputed from scratch), and two additions: ``scanned`` (of the re-decided
        points, those compared with their whole candidate list) and ``rebuilt``
        (candidate lists rebuilt).

    Notes
    -----
    Tiles and candidate lists. The grid points are stored tile by tile (squares of
    ``4 x 4`` lattice points, ~4096 tiles at 256^2), so a tile's points are
    contiguous. Every tile ``T`` keeps a candidate list ``C_T`` sorted by site index.
    Let ``F_T >= min_j max_{q in T} ||q - p_j||`` (the smaller of the farthest-corner
    distances of the owners of the tile's first and last points), ``mu`` a margin
    (0.3 of the mean site spacing) and ``R_T = F_T + mu``; at a rebuild ``C_T`` holds every site
    within ``R_T`` of the tile's box (each site is paired with the tiles of the square
    of half-side ``R_b`` around it, ``R_b`` the largest ``R_T`` of the block of 8 x 8
    tiles, then tested exactly). While the two largest path lengths travelled since
    sum to less than ``mu`` (the site defining ``F_T`` is in the list, an intruder is
    not), every site outside ``C_T`` is still farther from every point of ``T`` than
    the site defining ``F_T``, so it owns nothing there: the owner of a point is the
    argmin of the canonical formula over ``C_T`` alone, lowest index first on exact
    ties - exactly the brute force result over all sites, with no separate tie pass.
    Otherwise the lists are rebuilt.

    Incremental exactness. Each tile accumulates ``E_T``, the sum over updates of the
    largest step among the sites of its list. A point ``q`` stores its owner ``o``, its
    runner-up ``r`` and two thresholds. When the whole list was last scanned, with the
    three smallest distances ``d1 <= d2 <= d3``, every list site other than ``o`` and
    ``r`` stays at distance ``>= d3 - dE`` (``dE`` the growth of ``E_T`` since; ``c3 =
    E_T + d3`` is stored), and ``o`` stays the owner while ``2 dE < d2 - d1 - tol``
    (``tol`` ~ 1e-9 of the coordinate scale, far above the round-off of distances and
    sums; ``o`` owns ``q`` until then, so it is in the list at every update and its
    steps are in ``E_T``): the point stores ``c = E_T + (d2 - d1 - tol) / 2``. An
    update re-decides only the points with ``E_T >= c``, first cheaply: the exact
    canonical distances to ``o`` and ``r`` decide between the two (a swap is the usual
    change of owner) whenever the nearer is nearer by ``tol`` than the bound
    ``c3 - E_T`` of all the others, and give the new
    ``c = E_T + (min(d_other, c3 - E_T) - d_own - tol) / 2``; only the rest (near
    triple points) scan the whole list, in dense ``(K, U)`` blocks grouped by list
    length. A site entering a list at a rebuild is not covered by ``d3``: at that
    update it is at least its distance ``lambda`` from every point of the
    tile's box, so every point of the tile gets ``c3 <= E_T + lambda`` and
    ``c <= E_T + (lambda - ||q - p_o|| - tol) / 2``. The moments of the points whose
    owner changed move from the old cell to the new one (subtract, add: one
    ``bincount`` over their basis non-zeros). Sites that sit still add nothing to
    ``E_T``; an update where no site moved does nothing.

    The moment arrays are updated in place: the read-only views stay current (copy
    them to keep a snapshot).
    """

    def __init__(self, grid, basis, positions, *, refresh_every=64):
        if not isinstance(grid, QuadratureGrid):
            raise ValueError(f'grid: expected a QuadratureGrid, got {type(grid).__name__}')
        if isinstance(refresh_every, bool) or not isinstance(refresh_every, (int, np.integer)) \
                or refresh_every < 1:
            raise ValueError(f'refresh_every: must be a positive integer, got {refresh_every!r}')
        self._grid = grid
        self._basis = basis
        self._refresh_every = int(refresh_every)
        p = self._check(positions, first=True)
        self._n = len(p)
        self._m = basis.size
        self._qscale = float(np.abs(grid.points).max())
        self._setup_tiles(len(p))
        q = grid.points[self._perm]
        self._qx = np.ascontiguousarray(q[:, 0])
        self._qy = np.ascontiguousarray(q[:, 1])
        self._w = grid.weights[self._perm]
        # The basis non-zeros on the grid (tile order), sorted by point (CSR),
        # premultiplied by the weights and by q, |q|^2: everything that does not depend
        # on the sites.
        rows, cols, vals = basis.evaluate_sparse(q)
        order = np.argsort(rows, kind='stable')
        rows, cols = rows[order], cols[order]
        wk = vals[order] * self._w[rows]
        self._rows = rows
        self._cols = cols
        self._indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=len(q)))])
        self._vals = np.stack([wk, wk * q[rows, 0], wk * q[rows, 1],
                               wk * (q[rows, 0] ** 2 + q[rows, 1] ** 2)])
        self._full(p)

    # -- public -------------------------------------------------------------------------

    @property
    def grid(self):
        """The quadrature grid."""
        return self._grid

    @property
    def basis(self):
        """The basis ``K``."""
        return self._basis

    @property
    def n(self):
        """Number of sites."""
        return self._n

    @property
    def positions(self):
        """The current sites ``(n, 2)`` [m] (read-only)."""
        return _read_only(self._p)

    @property
    def labels(self):
        """Owner of each grid point ``(G,)`` (read-only)."""
        return _read_only(self._labels_out)

    @property
    def km(self):
        """``INT_{V_i} K_j dq``, ``(n, m)`` (read-only)."""
        return _read_only(self._mom[0])

    @property
    def kl(self):
        """``INT_{V_i} q K_j dq``, ``(n, 2, m)`` (read-only)."""
        return _read_only(self._mom[1:3].transpose(1, 0, 2))

    @property
    def kq(self):
        """``INT_{V_i} ||q||^2 K_j dq``, ``(n, m)`` (read-only)."""
        return _read_only(self._mom[3])

    @property
    def area(self):
        """``INT_{V_i} dq``, ``(n,)`` [m^2] (read-only)."""
        return _read_only(self._area)

    def update(self, positions):
        """
        Move the sites to ``positions`` and update the labels and moments.

        The result equals (labels exactly, moments to round-off) a fresh
        ``GridPartition`` built at ``positions``.

        Parameters
        ----------
        positions : (n, 2) array_like
            New positions of the same ``n`` sites [m, ENU]; not modified.

        Returns
        -------
        GridPartition
            ``self``, for chaining.

        """
        p = self._check(positions)
        step = np.hypot(p[:, 0] - self._p[:, 0], p[:, 1] - self._p[:, 1])
        self._p = p
        self._count += 1
        moved = int(np.count_nonzero(step))
        requeried = scanned = changed = ties = 0
        rebuilt = False
        if moved:
            tol = self._tol(p)
            self._px[:-1] = p[:, 0]
            self._py[:-1] = p[:, 1]
            # E_T grows by the largest step in the list the certificates were made with.
            self._stepx[:-1] = step
            self._E += np.maximum.reduceat(self._stepx[self._csite], self._cptr[:-1])
            self._since += step
            # The site defining F_T is in the list, the intruder is not: two distinct
            # sites, so the two largest path lengths bound their sum.
            if _two_largest(self._since) >= self._margin - 2.0 * tol:
                self._build_lists(p, tol)
                rebuilt = True
            requeried, scanned, changed, ties = self._recheck(tol)
        refreshed = self._count % self._refresh_every == 0
        if refreshed:
            self._moments()
            # Rebase the certificate counters so they never grow without bound.
            e = np.repeat(self._E, self._tcount)
            self._c -= e
            self._c3 -= e
            self._E[:] = 0.0
        self.stats = {'moved': moved, 'requeried': requeried, 'scanned': scanned,
                      'changed': changed, 'ties': ties, 'refreshed': refreshed,
                      'rebuilt': rebuilt}
        return self

    # -- internals -------------------------------------------------------------------------

    def _check(self, positions, first=False):
        p = np.array(positions, dtype=float)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) == 0:
            raise ValueError(f'positions: expected a non-empty (n, 2) array, got shape {p.shape}')
        if not first and len(p) != self._n:
            raise ValueError(f'positions: expected {self._n} sites (fixed at construction), '
                             f'got {len(p)}')
        fin = np.isfinite(p).all(axis=1)
        if not fin.all():
            i = int(np.flatnonzero(~fin)[0])
            raise ValueError(f'positions: non-finite position at index {i}: {p[i].tolist()}')
        p.setflags(write=False)
        return p

    def _tol(self, p):
        # Distances are O(scale) and accurate to a few ulps of it. 1e-9 relative is far
        # above that and far below any grid spacing.
        return 1e-9 * (self._qscale + float(np.abs(p).max()) + 1.0)

    def _setup_tiles(self, n):
        """Cut the grid into tiles; store the tile-by-tile point order and the boxes."""
        q = self._grid.points
        lo = q.min(axis=0)
        hi = q.max(axis=0)
        ext = float(max(hi[0] - lo[0], hi[1] - lo[1]))
        if ext <= 0.0:
            ext = 1.0
        # Lattice pitch of a from_region grid; the origin sits half a pitch before the
        # first point so that no lattice point lies on a tile edge.
        pitch = ext / max(self._grid.resolution - 1, 1)
        side = max(_TILE_POINTS * pitch, ext / (_MAX_TILES_SIDE - 1))
        org = lo - 0.5 * pitch
        nx = int((hi[0] - org[0]) // side) + 1
        ny = int((hi[1] - org[1]) // side) + 1
        ix = np.clip(((q[:, 0] - org[0]) // side).astype(np.intp), 0, nx - 1)
        iy = np.clip(((q[:, 1] - org[1]) // side).astype(np.intp), 0, ny - 1)
        cell = iy * nx + ix
        self._perm = np.argsort(cell, kind='stable')
        cells, count = np.unique(cell, return_counts=True)
        T = len(cells)
        self._ntiles = T
        self._tcell = cells
        self._cell2tile = np.full(nx * ny, -1, dtype=np.intp)
        self._cell2tile[cells] = np.arange(T)
        self._tcount = count
        self._tstart = np.concatenate([[0], np.cumsum(count)]).astype(np.intp)
        self._ptile = np.repeat(np.arange(T), count)
        qs = q[self._perm]
        st = self._tstart[:-1]
        self._box = np.stack([np.minimum.reduceat(qs[:, 0], st),
                              np.maximum.reduceat(qs[:, 0], st),
                              np.minimum.reduceat(qs[:, 1], st),
                              np.maximum.reduceat(qs[:, 1], st)])
        self._tiling = (nx, ny, float(org[0]), float(org[1]), float(side))
        spacing = np.sqrt(max((hi[0] - lo[0]) * (hi[1] - lo[1]), ext * pitch) / n)
        self._margin = _MARGIN * float(spacing)
        # Tile ids fit the uint16 radix sort when there are few enough tiles.
        self._tile_dtype = np.uint16 if T <= 1 << 16 else np.intp

    def _full(self, p):
        n, T, G = self._n, self._ntiles, self._grid.size
        self._p = p
        self._count = 0
        self._px = np.append(p[:, 0], np.inf)       # a dummy site at infinity pads lists
        self._py = np.append(p[:, 1], np.inf)
        self._stepx = np.zeros(n + 1)
        self._E = np.zeros(T)
        self._c = np.full(G, np.inf)
        self._c3 = np.full(G, np.inf)
        self._run = np.full(G, n, dtype=np.intp)
        self._cptr = None
        # Any site bounds F_T; the one nearest the tile centre keeps the first lists short.
        if n > 1:
            centres = np.column_stack([0.5 * (self._box[0] + self._box[1]),
                                       0.5 * (self._box[2] + self._box[3])])
            guess = cKDTree(p).query(centres)[1].astype(np.intp)
        else:
            guess = np.zeros(T, dtype=np.intp)
        self._labels = np.repeat(guess, self._tcount)
        tol = self._tol(p)
        self._build_lists(p, tol)
        allpts = np.arange(G)
        ties = self._scan(allpts, tol)
        lab = self._labels
        self._labels_out = np.empty_like(lab)
        self._labels_out[self._perm] = lab
        self._moments()
        self.stats = {'moved': n, 'requeried': G, 'scanned': G, 'changed': G, 'ties': ties,
                      'refreshed': True, 'rebuilt': True}

    def _build_lists(self, p, tol):
        """
        Rebuild the candidate lists of all tiles at the sites ``p`` (class notes).

        ``R_T = F_T + mu``. Every site is paired with the tiles of the square of
        half-side ``R_b`` around it, ``R_b`` the largest ``R_T`` of each block of 8 x 8
        tiles (so one far-reaching tile does not make every site scan the whole grid);
        the pairs with box distance ``<= R_T`` form the lists. Sites new to a list cap
        the certificates of the tile's points.
        """
        n, T = self._n, self._ntiles
        nx, ny, ox, oy, side = self._tiling
        box = self._box
        lab = self._labels
        st = self._tstart
        o1 = lab[st[:-1]]
        o2 = lab[st[1:] - 1]
        reach = np.minimum(_box_far(p[o1, 0], p[o1, 1], box),
                           _box_far(p[o2, 0], p[o2, 1], box)) + self._margin
        reach = reach * (1.0 + 1e-12) + tol
        B = _BLOCK
        nbx, nby = -(-nx // B), -(-ny // B)
        grid_r = np.zeros(nby * B * nbx * B)
        cell = self._tcell
        grid_r[(cell // nx) * (nbx * B) + cell % nx] = reach
        rb = grid_r.reshape(nby, B, nbx, B).max(axis=(1, 3)).ravel()
        # Tile-index rectangle of every (site, block) pair: the block's tiles within R_b.
        bx = np.tile(np.arange(nbx), nby)
        by = np.repeat(np.arange(nby), nbx)
        px = p[:, 0, None]
        py = p[:, 1, None]
        x0 = np.maximum((px - rb - ox) // side, bx * B).astype(np.intp)
        x1 = np.minimum((px + rb - ox) // side, np.minimum(bx * B + B, nx) - 1).astype(np.intp)
        y0 = np.maximum((py - rb - oy) // side, by * B).astype(np.intp)
        y1 = np.minimum((py + rb - oy) // side, np.minimum(by * B + B, ny) - 1).astype(np.intp)
        cx = np.maximum(x1 - x0 + 1, 0)
        cnt = (cx * np.maximum(y1 - y0 + 1, 0)).ravel()
        pair = np.flatnonzero(cnt)
        cnt = cnt[pair]
        rep = np.repeat(np.arange(len(pair)), cnt)
        k = np.arange(len(rep)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        pr = pair[rep]
        cxs = cx.ravel()[pr]
        cells = (y0.ravel()[pr] + k // cxs) * nx + x0.ravel()[pr] + k % cxs
        tile = self._cell2tile[cells]
        site = pr // (nbx * nby)
        keep = tile >= 0
        site, tile = site[keep], tile[keep]
        # Squared distance to the tile's box against its own reach.
        sx = p[site, 0]
        sy = p[site, 1]
        dx = np.maximum(np.maximum(box[0, tile] - sx, sx - box[1, tile]), 0.0)
        dy = np.maximum(np.maximum(box[2, tile] - sy, sy - box[3, tile]), 0.0)
        r = reach[tile]
        keep = dx * dx + dy * dy <= r * r
        site, tile = site[keep], tile[keep]
        # Pairs come ordered by site; a stable sort by tile orders them by (tile, site).
        order = np.argsort(tile.astype(self._tile_dtype), kind='stable')
        site, tile = site[order], tile[order]
        per = np.bincount(tile, minlength=T)
        old = None if self._cptr is None else (self._cptr, self._csite)
        self._cptr = np.concatenate([[0], np.cumsum(per)]).astype(np.intp)
        self._csite = site
        self._clen = per
        # The same lists padded with the dummy site, one row per rank (>= 3 rows).
        rank = np.arange(len(site)) - (self._cptr[:-1])[tile]
        self._cpad = np.full((max(int(per.max()), 3), T), n, dtype=np.intp)
        self._cpad[rank, tile] = site
        self._since = np.zeros(n)
        if old is None:
            return
        # Entrants: sites in the new list of a tile and not in its old one.
        optr, osite = old
        okeys = np.repeat(np.arange(T), np.diff(optr)) * (n + 1) + osite
        nkeys = tile * (n + 1) + site
        pos = np.minimum(np.searchsorted(okeys, nkeys), len(okeys) - 1)
        new = np.flatnonzero(okeys[pos] != nkeys)
        if len(new) == 0:
            return
        te, se = tile[new], site[new]
        lam = np.full(T, np.inf)
        np.minimum.at(lam, te, _box_near(p[se, 0], p[se, 1], box[:, te]))
        et = np.flatnonzero(lam < np.inf)
        pts = _ranges(st[et], st[et + 1])
        o = self._labels[pts]
        d1 = np.hypot(self._qx[pts] - p[o, 0], self._qy[pts] - p[o, 1])
        t = self._ptile[pts]
        e = self._E[t] + lam[t]
        self._c[pts] = np.minimum(self._c[pts], 0.5 * (e + self._E[t] - d1 - tol))
        self._c3[pts] = np.minimum(self._c3[pts], e)

    def _recheck(self, tol):
        """
        Re-decide the points whose certificate failed; move their moments.

        First between the owner and the runner-up, exactly, while the other candidates
        are provably farther (``c3``); the rest against their whole candidate list.
        """
        pts = np.flatnonzero(self._c <= np.repeat(self._E, self._tcount))
        if len(pts) == 0:
            return 0, 0, 0, 0
        Et = self._E[self._ptile[pts]]
        old = self._labels[pts]
        run = self._run[pts]
        qx = self._qx[pts]
        qy = self._qy[pts]
        dx = qx - self._px[old]
        dy = qy - self._py[old]
        ddo = dx * dx + dy * dy
        dx = qx - self._px[run]
        dy = qy - self._py[run]
        ddr = dx * dx + dy * dy
        # Canonical comparison of the two, lowest index on an exact tie.
        swap = (ddr < ddo) | ((ddr == ddo) & (run < old))
        so = np.sqrt(ddo)
        sr = np.sqrt(ddr)
        d_own = np.minimum(so, sr)
        lim = self._c3[pts] - Et
        gap = np.minimum(np.maximum(so, sr), lim) - d_own - tol
        self._labels[pts] = np.where(swap, run, old)
        self._run[pts] = np.where(swap, old, run)
        self._c[pts] = Et + 0.5 * gap
        # Where another candidate may be nearer than the two, scan the whole list.
        far = d_own + tol >= lim
        bad = pts[far]
        ties = int(np.count_nonzero(gap[~far] <= 0.0))
        if len(bad):
            ties += self._scan(bad, tol)
        new = self._labels[pts]
        diff = new != old
        changed = int(np.count_nonzero(diff))
        if changed:
            ch = pts[diff]
            self._labels_out[self._perm[ch]] = new[diff]
            self._move_moments(ch, old[diff], new[diff])
        return len(pts), len(bad), changed, ties

    def _scan(self, pts, tol):
        """
        Set the owner, runner-up and certificates of ``pts`` from their whole lists.

        Dense ``(K, U)`` blocks of the canonical squared distances to the candidates of
        each point's tile, padded with the dummy site at infinity; points are grouped
        by list length (up to a factor 2) so that one long list pads few points.
        Returns the number of near-ties.
        """
        ties = 0
        lens = self._clen[self._ptile[pts]]
        # ceil(log2(len)): the group's lists fit K = 2^g rows of the padded array.
        group = np.frexp(np.maximum(lens, 3) - 1)[1]
        kmax = self._cpad.shape[0]
        for g in np.unique(group):
            chunk = pts[group == g]
            K = min(1 << int(g), kmax)
            block = max(1, _QUERY_BLOCK // K)
            for s in range(0, len(chunk), block):
                ties += self._scan_block(chunk[s:s + block], K, tol)
        return ties

    def _scan_block(self, sl, K, tol):
        t = self._ptile[sl]
        cols = np.arange(len(sl))
        cand = self._cpad[:K, t]
        dx = self._qx[sl] - self._px[cand]
        dy = self._qy[sl] - self._py[cand]
        dd = dx * dx + dy * dy
        i1 = dd.argmin(axis=0)
        d1 = np.sqrt(dd[i1, cols])
        lab = cand[i1, cols]
        dd[i1, cols] = np.inf
        i2 = dd.argmin(axis=0)
        d2 = np.sqrt(dd[i2, cols])
        dd[i2, cols] = np.inf
        d3 = np.sqrt(dd.min(axis=0))
        gap = d2 - d1 - tol
        Et = self._E[t]
        self._labels[sl] = lab
        self._run[sl] = cand[i2, cols]
        self._c[sl] = Et + 0.5 * gap
        self._c3[sl] = Et + d3
        return int(np.count_nonzero(gap <= 0.0))

    def _moments(self):
        n, m = self._n, self._m
        key = self._labels[self._rows] * m + self._cols
        if not hasattr(self, '_mom'):
            self._mom = np.empty((4, n, m))
            self._area = np.empty(n)
        # In place, so views handed out earlier stay live.
        for c in range(4):
            self._mom[c] = np.bincount(key, weights=self._vals[c],
                                       minlength=n * m).reshape(n, m)
        self._area[:] = np.bincount(self._labels, weights=self._w, minlength=n)

    def _move_moments(self, pts, old_l, new_l):
        n, m = self._n, self._m
        w = self._w[pts]
        self._area += (np.bincount(new_l, weights=w, minlength=n)
                       - np.bincount(old_l, weights=w, minlength=n))
        start = self._indptr[pts]
        cnt = self._indptr[pts + 1] - start
        tot = int(cnt.sum())
        if tot == 0:
            return
        # Gather the CSR rows of the changed points without a Python loop.
        offs = np.repeat(start - np.concatenate([[0], np.cumsum(cnt)[:-1]]), cnt)
        ent = offs + np.arange(tot)
        cols = self._cols[ent]
        k_new = np.repeat(new_l, cnt) * m + cols
        k_old = np.repeat(old_l, cnt) * m + cols
        # One bincount over the 4 moment arrays: channel c's keys are offset by c n m.
        nm = n * m
        keys = (np.concatenate([k_new, k_old])[None, :]
                + (np.arange(4) * nm)[:, None]).ravel()
        v = np.take(self._vals, ent, axis=1)
        w4 = np.concatenate([v, -v], axis=1).ravel()
        self._mom += np.bincount(keys, weights=w4, minlength=4 * nm).reshape(4, n, m)
