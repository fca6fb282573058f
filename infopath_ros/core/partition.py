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

# Tiles of the locality certificate: a site is "near" a tile within this many tiles.
_TILE_REACH = 2

# Candidate owners tried first when a point is re-queried (sites nearest its old owner).
_CANDIDATES = 10

# Brute-force tie resolution works on blocks of this many (point, site) pairs.
_BRUTE_BLOCK = 1 << 20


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
        whose owner was recomputed), ``changed`` (points that changed owner), ``ties``
        (points resolved by brute force because two sites were within round-off),
        ``refreshed`` (moments recomputed from scratch).

    Notes
    -----
    Incremental exactness. When a point ``q``'s owner ``o`` was last computed exactly,
    with nearest distance ``d1`` and second-nearest ``d2``, let ``D_j`` be the path
    length site ``j`` has travelled since (the sum of its per-update displacements).
    Then ``||q - p_o|| <= d1 + D_o``. For the other sites the bound is local: the region
    is cut into square tiles of about one site spacing ``h``; at each update a tile
    records the largest displacement among the sites that end the update within
    ``r`` tiles of it (so every site closer than ``rho = r h`` to the tile), and
    ``E_T`` sums these records. A site ``j != o`` either stayed within ``rho`` of the
    point's tile ``T`` throughout, so ``||q - p_j|| >= d2 - E_T``, or was at least
    ``rho`` away at its last update outside, so ``||q - p_j|| >= rho - E_T`` (only its
    steps since then, all recorded in ``E_T``, brought it closer). Hence the owner
    cannot have changed while ``d1 + D_o + tol < min(d2, rho) - E_T`` (``E_T`` and ``D_o``
    taken since the query; ``tol`` ~ 1e-9 of the coordinate scale covers round-off).
    ``update`` re-queries only the points where this fails, looks for their owner
    among the sites nearest to the old owner (exact by a distance bound, with a k-d
    tree fallback), and moves the moments of the points whose owner changed from the
    old cell to the new one (subtract, add: one ``bincount`` over their basis
    non-zeros). Points within ``tol`` of a tie are resolved by brute force with the
    canonical formula and re-resolved at every update. Cost: one gather and compare
    over the grid plus work proportional to the points near cell boundaries that the
    motion can reach; sites that sit still cost nothing.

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
        q = grid.points
        self._qx = np.ascontiguousarray(q[:, 0])
        self._qy = np.ascontiguousarray(q[:, 1])
        self._qscale = float(np.abs(q).max())
        # The basis non-zeros on the grid, sorted by point (CSR), premultiplied by the
        # weights and by q, |q|^2: everything that does not depend on the sites.
        rows, cols, vals = basis.evaluate_sparse(q)
        order = np.argsort(rows, kind='stable')
        rows, cols = rows[order], cols[order]
        wk = vals[order] * grid.weights[rows]
        self._rows = rows
        self._cols = cols
        self._indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=len(q)))])
        self._vals = np.stack([wk, wk * q[rows, 0], wk * q[rows, 1],
                               wk * (q[rows, 0] ** 2 + q[rows, 1] ** 2)])
        self._setup_tiles(len(p))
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
        return _read_only(self._labels)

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
        self._travel += step
        self._gmax += float(step.max())
        if moved:
            self._near += self._tile_steps(p, step)
        tol = self._tol(p)
        # Certified points: d1 + D_o + tol < min(d2, rho) - E_T (class notes). The stored
        # certificate holds min(d2, rho) - d1 - tol plus both counters at the last query.
        bad = np.flatnonzero(self._travel[self._labels] + self._near[self._ptile]
                             >= self._cert)
        changed = 0
        ties = 0
        if len(bad):
            new, cert, ties = self._requery(p, bad, tol)
            diff = new != self._labels[bad]
            self._cert[bad] = cert
            if diff.any():
                pts = bad[diff]
                old_l = self._labels[pts]
                new_l = new[diff]
                self._labels[pts] = new_l
                changed = len(pts)
                self._move_moments(pts, old_l, new_l)
        refreshed = self._count % self._refresh_every == 0
        if refreshed:
            self._moments()
            # Rebase the travel counters so they never grow without bound.
            self._cert -= self._travel[self._labels] + self._near[self._ptile]
            self._travel[:] = 0.0
            self._near[:] = 0.0
            self._nb_state = None
        self.stats = {'moved': moved, 'requeried': int(len(bad)), 'changed': changed,
                      'ties': ties, 'refreshed': refreshed}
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
        # Distances are O(scale); cKDTree and the brute-force formula differ by a few ulps
        # of it. 1e-9 relative is far above that and far below any grid spacing.
        return 1e-9 * (self._qscale + float(np.abs(p).max()) + 1.0)

    def _setup_tiles(self, n):
        # Coarse tiles of about one site spacing; a site "near" a tile is one in the
        # (2 r + 1)^2 block of tiles around it, so any site within rho = r * tile of the
        # tile is near.
        xmin, ymin = self._qx.min(), self._qy.min()
        xmax, ymax = self._qx.max(), self._qy.max()
        side = max(1, min(64, int(round(np.sqrt(n)))))
        ext = max(xmax - xmin, ymax - ymin, 1e-12)
        h = ext / side
        nx = max(1, int(np.ceil((xmax - xmin) / h - 1e-9)))
        ny = max(1, int(np.ceil((ymax - ymin) / h - 1e-9)))
        self._tiles = (ny, nx)
        self._tile_org = (xmin, ymin)
        self._tile_h = h
        self._tile_r = _TILE_REACH
        self._rho = _TILE_REACH * h
        self._ptile = self._tile_index(self._qx, self._qy)

    def _tile_index(self, x, y):
        ny, nx = self._tiles
        ix = np.clip(np.floor((x - self._tile_org[0]) / self._tile_h), 0, nx - 1).astype(np.intp)
        iy = np.clip(np.floor((y - self._tile_org[1]) / self._tile_h), 0, ny - 1).astype(np.intp)
        return iy * nx + ix

    def _tile_steps(self, p, step):
        """Return per tile the largest step of the sites near it (ending near it)."""
        ny, nx = self._tiles
        t = np.zeros(ny * nx)
        np.maximum.at(t, self._tile_index(p[:, 0], p[:, 1]), step)
        # Separable (2 r + 1)^2 maximum filter, zero outside (steps are >= 0); shifted
        # slices beat scipy.ndimage's call overhead on a grid this small.
        r = self._tile_r
        z = np.zeros((ny + 2 * r, nx + 2 * r))
        z[r:r + ny, r:r + nx] = t.reshape(ny, nx)
        rowmax = z[:, 2 * r:].copy()
        for k in range(2 * r):
            np.maximum(rowmax, z[:, k:k + nx], out=rowmax)
        out = rowmax[2 * r:].copy()
        for k in range(2 * r):
            np.maximum(out, rowmax[k:k + ny], out=out)
        return out.ravel()

    def _full(self, p):
        self._p = p
        self._count = 0
        self._travel = np.zeros(self._n)
        self._gmax = 0.0
        self._nb_state = None
        self._near = np.zeros(self._tiles[0] * self._tiles[1])
        allpts = np.arange(self._grid.size)
        self._labels, self._cert, ties = self._query(p, allpts, self._tol(p))
        self._moments()
        self.stats = {'moved': self._n, 'requeried': self._grid.size, 'changed': self._grid.size,
                      'ties': ties, 'refreshed': True}

    def _query(self, p, pts, tol):
        """Return exact owners and fresh certificates of grid points ``pts``."""
        q = np.column_stack([self._qx[pts], self._qy[pts]])
        if self._n == 1:
            lab = np.zeros(len(pts), dtype=np.intp)
            return lab, np.full(len(pts), np.inf), 0
        d, idx = cKDTree(p).query(q, k=2)
        lab = idx[:, 0].astype(np.intp)
        return self._finish(p, pts, lab, d[:, 0], d[:, 1], tol)

    def _requery(self, p, pts, tol):
        """
        Return exact owners and certificates of ``pts``, searching near the old owners.

        The candidates of a point whose old owner is ``o`` are the ``k`` sites nearest to
        ``p_o`` (``o`` itself included), ``r_o`` the distance from ``p_o`` to the
        farthest of them. A site ``j`` outside the candidates has
        ``||p_j - p_o|| >= r_o``, hence ``||q - p_j|| >= r_o - ||q - p_o||``; where the
        best candidate is nearer than that (by ``tol``), it is the owner, and
        ``min(second candidate, r_o - ||q - p_o||)`` bounds the second distance from
        below. The remaining points go through the k-d tree.
        """
        n = self._n
        if n == 1:
            return self._query(p, pts, tol)
        nb, reach = self._candidates(p)
        old = self._labels[pts]
        qx = self._qx[pts]
        qy = self._qy[pts]
        # Row gathers of per-site candidate coordinates are much cheaper than gathering
        # (U, k) scattered entries of p.
        dx = qx[:, None] - np.take(p[:, 0][nb], old, axis=0)
        dy = qy[:, None] - np.take(p[:, 1][nb], old, axis=0)
        dd = dx * dx + dy * dy
        rows = np.arange(len(pts))
        i1 = np.argmin(dd, axis=1)
        d1 = np.sqrt(dd[rows, i1])
        dd[rows, i1] = np.inf
        d2 = np.sqrt(dd.min(axis=1))
        outside = reach[old] - np.hypot(qx - p[old, 0], qy - p[old, 1])
        ok = d1 + tol < outside
        lab = nb[old, i1].astype(np.intp)
        d2 = np.minimum(d2, outside)
        if not ok.all():
            far = np.flatnonzero(~ok)
            df, idf = cKDTree(p).query(np.column_stack([qx[far], qy[far]]), k=2)
            lab[far] = idf[:, 0]
            d1[far] = df[:, 0]
            d2[far] = df[:, 1]
        return self._finish(p, pts, lab, d1, d2, tol)

    def _candidates(self, p):
        """
        Return the candidate lists ``(n, k)`` and a lower bound of each site's reach.

        ``reach[o]`` bounds from below the distance from ``p_o`` to every site outside
        its list. The lists are the k nearest sites at the last rebuild, when the reach
        was exact; since then ``||p_j - p_o||`` can have shrunk by at most the path
        length of ``o`` plus the summed per-step maximum of all steps, which is
        subtracted. The lists are rebuilt when that slack exceeds a quarter of the
        median reach.
        """
        n = self._n
        k = min(n, _CANDIDATES)
        nbs = self._nb_state
        if nbs is not None:
            nb, r0, s0, g0 = nbs
            reach = r0 - (self._travel - s0) - (self._gmax - g0)
            if self._gmax - g0 <= 0.25 * self._nb_scale:
                return nb, reach
        dn, nb = cKDTree(p).query(p, k=k)
        nb = nb.reshape(n, k)
        r0 = dn.reshape(n, k)[:, -1] - self._tol(p) if k < n else np.full(n, np.inf)
        self._nb_state = (nb, r0, self._travel.copy(), self._gmax)
        self._nb_scale = float(np.median(r0)) if k < n else np.inf
        return nb, r0

    def _finish(self, p, pts, lab, d1, d2, tol):
        """Resolve near-ties by brute force and build the certificates."""
        gap = np.minimum(d2, self._rho) - d1 - tol
        amb = np.flatnonzero(d2 - d1 <= tol)
        if len(amb):
            lab[amb] = self._brute(p, pts[amb])
            gap[amb] = -np.inf          # never certified: re-resolve at every update
        cert = gap + self._travel[lab] + self._near[self._ptile[pts]]
        return lab, cert, int(len(amb))

    def _brute(self, p, pts):
        """Nearest site by the canonical formula, lowest index on ties."""
        out = np.empty(len(pts), dtype=np.intp)
        block = max(1, _BRUTE_BLOCK // self._n)
        for s in range(0, len(pts), block):
            sl = pts[s:s + block]
            dx = self._qx[sl, None] - p[None, :, 0]
            dy = self._qy[sl, None] - p[None, :, 1]
            out[s:s + block] = np.argmin(dx * dx + dy * dy, axis=1)
        return out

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
        self._area[:] = np.bincount(self._labels, weights=self._grid.weights, minlength=n)

    def _move_moments(self, pts, old_l, new_l):
        n, m = self._n, self._m
        w = self._grid.weights[pts]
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
        keys = np.concatenate([k_new, k_old])
        for c in range(4):
            v = self._vals[c, ent]
            self._mom[c] += np.bincount(keys, weights=np.concatenate([v, -v]),
                                        minlength=n * m).reshape(n, m)
