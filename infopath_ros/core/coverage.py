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
Segment--disk geometry of the persistent-sensing speed LPs.

Implements SPEEDLP.md §2.2 (the chord-length table: covered length ``M_ij`` of segment
``j`` inside the footprint disk ``D(q_i, rho)``), the chord-length derivatives of §5.3
and the maximal covered arcs of §2.2/§3.3 that the single-robot min-peak LP needs.

Paths are closed polylines: waypoints ``(n, 2)`` [m, ENU]; segment ``j`` runs from
waypoint ``j`` to waypoint ``j + 1`` (index ``n`` wraps to ``0``).  The arc-length
coordinate ``s`` of the path starts at waypoint 0 and runs in ``[0, L)``.

Decisions (SPEEDLP is silent):

* **Zero-length segments** (two equal consecutive waypoints) have no covered length and
  no derivative: ``M = 0`` and ``dM/dP0 = dM/dP1 = 0``.  At ``l = 0`` the chord length
  is not differentiable (it grows at rate 1 in every direction when the point lies in
  the disk), so zero is the choice that keeps a waypoint-descent step well defined.
* **Tangency** (``h -> rho``): the chord length ``2 sqrt(rho^2 - h^2)`` is not
  Lipschitz there, its derivative carries ``kappa = h / delta -> inf``.  ``kappa`` is
  capped at ``kappa_max`` (default ``1e6``) so derivatives stay finite; a segment that
  only touches the circle (``h >= rho``) has ``M = 0`` and zero derivative.
* A segment lying on the POI's line (``h = 0``) uses ``kappa = 0``; the normal ``n`` is
  then irrelevant and set to zero.
"""

from dataclasses import dataclass
from typing import Optional

import numpy as np

__all__ = ['ChordPairs', 'CoveredArcs', 'chord_lengths', 'chord_pairs', 'covered_arcs',
           'segment_chords']


def _as_points(value, name, *, min_rows=1):
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < min_rows:
        raise ValueError(f'{name}: expected an (n, 2) array with n >= {min_rows}, '
                         f'got shape {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{name}: every coordinate must be finite (got NaN or inf)')
    return arr


def _as_rho(rho, n_seg):
    r = np.asarray(rho, dtype=float)
    if r.ndim > 1 or (r.ndim == 1 and r.shape[0] != n_seg):
        raise ValueError(f'rho: expected a scalar or ({n_seg},) array, got shape {r.shape}')
    if not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise ValueError(f'rho: the footprint radius must be finite and > 0 (got {rho!r})')
    return r


@dataclass(frozen=True)
class ChordPairs:
    """
    Covered lengths on the ``(poi, segment)`` pairs with a positive covered length.

    Attributes
    ----------
    poi, seg : (K,) ndarray of int
        POI index ``i`` and segment index ``j`` of each pair (row-major order).
    length : (K,) ndarray
        ``M[i, j] > 0`` [m].
    lo, hi : (K,) ndarray
        Covered part ``[lo, hi]`` in the segment's own arc length [m].
    d_p0, d_p1 : (K, 2) ndarray or None
        ``dM/dP0`` and ``dM/dP1`` (SPEEDLP §5.3) when derivatives were asked for.
    shape : tuple of int
        ``(m, k)``, POIs by segments.

    """

    poi: np.ndarray
    seg: np.ndarray
    length: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    d_p0: Optional[np.ndarray]
    d_p1: Optional[np.ndarray]
    shape: tuple

    def dense(self, values=None):
        """Return ``values`` (default ``length``) scattered into an ``(m, k)`` array."""
        out = np.zeros(self.shape + np.shape(values)[1:] if values is not None else self.shape)
        out[self.poi, self.seg] = self.length if values is None else values
        return out


def chord_pairs(p0, p1, pois, rho, *, with_derivatives=False, kappa_max=1e6):
    """
    Compute covered lengths of arbitrary segments inside POI disks, sparse (§2.2, §5.3).

    Vectorised over all ``(poi, segment)`` pairs: a bounding-box test selects the
    candidate pairs, and the exact table of SPEEDLP §2.2 (and the derivative table of
    §5.3) runs on those only.

    Parameters
    ----------
    p0, p1 : (k, 2) array_like
        Segment start and end points [m].
    pois : (m, 2) array_like
        Points of interest ``q_i`` [m].
    rho : float or (k,) array_like
        Footprint radius [m], ``> 0`` (per segment when an array: the robot's radius).
    with_derivatives : bool, keyword-only
        Also compute ``dM/dP0`` and ``dM/dP1``.
    kappa_max : float, keyword-only
        Cap of ``kappa = h / delta`` near tangency (module docstring).

    Returns
    -------
    ChordPairs
        The pairs with ``M > 0``.

    """
    p0 = _as_points(p0, 'p0')
    p1 = _as_points(p1, 'p1')
    if p0.shape != p1.shape:
        raise ValueError(f'p1: shape {p1.shape} differs from p0 shape {p0.shape}')
    q = _as_points(pois, 'pois')
    r = _as_rho(rho, p0.shape[0])
    m, k = q.shape[0], p0.shape[0]
    e = p1 - p0
    seg_len = np.hypot(e[:, 0], e[:, 1])
    ok = seg_len > 0
    u = np.zeros_like(e)
    u[ok] = e[ok] / seg_len[ok, None]
    rk = np.broadcast_to(r, (k,))
    # Candidate pairs: the POI lies in the segment's bounding box grown by rho.  Only
    # these (usually a few per cent) go through the exact table below.
    bmin = np.minimum(p0, p1) - rk[:, None]
    bmax = np.maximum(p0, p1) + rk[:, None]
    cand = ((q[:, None, 0] >= bmin[None, :, 0]) & (q[:, None, 0] <= bmax[None, :, 0])
            & (q[:, None, 1] >= bmin[None, :, 1]) & (q[:, None, 1] <= bmax[None, :, 1]))
    cand &= ok[None, :]
    ii, jj = np.nonzero(cand)
    d = q[ii] - p0[jj]                                       # (K, 2)
    uj = u[jj]
    a = d[:, 0] * uj[:, 0] + d[:, 1] * uj[:, 1]
    perp = d - a[:, None] * uj
    h = np.hypot(perp[:, 0], perp[:, 1])
    rj = rk[jj]
    lj = seg_len[jj]
    near = h < rj
    delta = np.sqrt(np.where(near, rj ** 2 - h ** 2, 0.0))
    s_in = a - delta
    s_out = a + delta
    lo = np.maximum(0.0, s_in)
    hi = np.minimum(lj, s_out)
    cov = near & (hi > lo)
    ii, jj, h, delta, s_in, s_out = ii[cov], jj[cov], h[cov], delta[cov], s_in[cov], s_out[cov]
    lo, hi, perp, uj, lj = lo[cov], hi[cov], perp[cov], uj[cov], lj[cov]
    if not with_derivatives:
        return ChordPairs(ii, jj, hi - lo, lo, hi, None, None, (m, k))
    with np.errstate(divide='ignore', invalid='ignore'):
        nn = np.where(h[:, None] > 0, perp / np.where(h > 0, h, 1.0)[:, None], 0.0)
        kappa = np.where(delta > 0, h / np.where(delta > 0, delta, 1.0), kappa_max)
    kappa = np.minimum(kappa, kappa_max)
    exit_cross = s_out < lj                                  # hi = sigma_out, else hi = l
    entry_cross = s_in > 0                                   # lo = sigma_in, else lo = 0
    k_out = kappa * (s_out / lj)
    k_in = kappa * (s_in / lj)
    dhi0 = np.where(exit_cross[:, None], -uj + (kappa - k_out)[:, None] * nn, -uj)
    dhi1 = np.where(exit_cross[:, None], k_out[:, None] * nn, uj)
    dlo0 = np.where(entry_cross[:, None], -uj - (kappa - k_in)[:, None] * nn, 0.0)
    dlo1 = np.where(entry_cross[:, None], -k_in[:, None] * nn, 0.0)
    return ChordPairs(ii, jj, hi - lo, lo, hi, dhi0 - dlo0, dhi1 - dlo1, (m, k))


def segment_chords(p0, p1, pois, rho, *, with_derivatives=False, kappa_max=1e6):
    """
    Compute covered lengths of arbitrary segments inside POI disks (SPEEDLP §2.2, §5.3).

    Dense form of ``chord_pairs``.

    Parameters
    ----------
    p0, p1 : (k, 2) array_like
        Segment start and end points [m].
    pois : (m, 2) array_like
        Points of interest ``q_i`` [m].
    rho : float or (k,) array_like
        Footprint radius [m], ``> 0``.
    with_derivatives : bool, keyword-only
        Also return ``dM/dP0`` and ``dM/dP1``.
    kappa_max : float, keyword-only
        Cap of ``kappa = h / delta`` near tangency (module docstring).

    Returns
    -------
    M : (m, k) ndarray
        ``M[i, j]`` = length [m] of segment ``j`` inside the closed disk ``D(q_i, rho)``.
    lo, hi : (m, k) ndarray
        The covered part ``[lo, hi]`` of segment ``j`` in its own arc length [m]
        (``lo = hi = 0`` where ``M = 0``).
    dM_dP0, dM_dP1 : (m, k, 2) ndarray
        Only with ``with_derivatives``: the table of SPEEDLP §5.3 (``dm = dhi - dlo``).

    """
    g = chord_pairs(p0, p1, pois, rho, with_derivatives=with_derivatives,
                    kappa_max=kappa_max)
    out = (g.dense(), g.dense(g.lo), g.dense(g.hi))
    if not with_derivatives:
        return out
    return out + (g.dense(g.d_p0), g.dense(g.d_p1))


def _closed_segments(waypoints):
    w = _as_points(waypoints, 'waypoints', min_rows=3)
    return w, np.roll(w, -1, axis=0)


def chord_lengths(waypoints, pois, rho, *, with_derivatives=False, kappa_max=1e6):
    """
    Compute the covered-length matrix of a closed polyline (SPEEDLP §2.2, §5.3).

    Parameters
    ----------
    waypoints : (n, 2) array_like
        Closed path [m], ``n >= 3``; segment ``j`` runs from waypoint ``j`` to ``j + 1``
        (wrapping).
    pois : (m, 2) array_like
        Points of interest [m].
    rho : float
        Footprint radius [m], ``> 0``.
    with_derivatives : bool, keyword-only
        Also return the derivatives of ``M`` with respect to the segment end points.
    kappa_max : float, keyword-only
        Cap of ``kappa = h / delta`` at near-tangency (module docstring).

    Returns
    -------
    M : (m, n) ndarray
        ``M[i, j]`` = length [m] of segment ``j`` inside ``D(q_i, rho)``; with the
        rectangular basis this is the coverage time per unit slowness (``M_r`` of §2.2).
    dM_dP0, dM_dP1 : (m, n, 2) ndarray
        Only with ``with_derivatives``: ``dM[i, j] / dP0_j`` and ``dM[i, j] / dP1_j``
        where ``P0_j`` is waypoint ``j`` and ``P1_j`` waypoint ``j + 1``.  The gradient
        of ``M[i, j]`` with respect to waypoint ``k`` is ``dM_dP0[i, k]`` plus
        ``dM_dP1[i, k - 1]``.

    """
    p0, p1 = _closed_segments(waypoints)
    out = segment_chords(p0, p1, pois, rho, with_derivatives=with_derivatives,
                         kappa_max=kappa_max)
    if with_derivatives:
        return out[0], out[3], out[4]
    return out[0]


@dataclass(frozen=True)
class CoveredArcs:
    """
    Maximal covered arcs of each POI along one closed path (SPEEDLP §2.2, §3.3).

    Arcs are stored flat, sorted by POI and then by path order of their start.  An arc
    that crosses waypoint 0 (``s = 0``) has ``s_out > length``: its end is stored
    unwrapped, so ``s_out - s_in`` is always the arc length.

    Attributes
    ----------
    poi : (K,) ndarray of int
        POI index of each arc.
    s_in, s_out : (K,) ndarray
        Start (entry) and end (exit) arc length [m]; ``0 <= s_in < length`` and
        ``s_in < s_out <= s_in + length``.
    full : (m,) ndarray of bool
        POIs whose disk contains the whole loop; they have no arc here (their field is
        identically zero, §3.3).
    length : float
        Path length ``L`` [m].
    seg_start : (n,) ndarray
        Arc length of each waypoint [m].
    seg_len : (n,) ndarray
        Segment lengths [m].

    """

    poi: np.ndarray
    s_in: np.ndarray
    s_out: np.ndarray
    full: np.ndarray
    length: float
    seg_start: np.ndarray
    seg_len: np.ndarray

    def count(self, m):
        """Return the number of arcs ``N_i`` of each of the ``m`` POIs."""
        return np.bincount(self.poi, minlength=m)


def covered_arcs(waypoints, pois, rho, *, tol=1e-12):
    """
    Join the covered pieces of each segment into maximal covered arcs per POI.

    Pieces of consecutive segments that touch at a waypoint inside the disk are joined
    (SPEEDLP §2.2); a piece that ends at ``L`` and one that starts at ``0`` are joined
    across waypoint 0.  Vectorised over POIs and segments.

    Parameters
    ----------
    waypoints : (n, 2) array_like
        Closed path [m], ``n >= 3``.
    pois : (m, 2) array_like
        Points of interest [m].
    rho : float
        Footprint radius [m].
    tol : float, keyword-only
        Gaps shorter than ``tol * L`` count as touching [relative].

    Returns
    -------
    CoveredArcs
        The arcs, see the class.

    """
    p0, p1 = _closed_segments(waypoints)
    M, lo, hi = segment_chords(p0, p1, pois, rho)
    m, n = M.shape
    seg_len = np.linalg.norm(p1 - p0, axis=1)
    seg_start = np.concatenate([[0.0], np.cumsum(seg_len)[:-1]])
    length = float(seg_len.sum())
    eps = tol * max(length, 1e-300)
    ii, jj = np.nonzero(M > 0)                       # row-major: POI, then path order
    start = seg_start[jj] + lo[ii, jj]
    end = seg_start[jj] + hi[ii, jj]
    if ii.size == 0:
        e = np.zeros(0)
        return CoveredArcs(np.zeros(0, dtype=int), e, e, np.zeros(m, dtype=bool), length,
                           seg_start, seg_len)
    # A new arc begins where the POI changes or the previous piece ends before this one.
    new = np.ones(ii.size, dtype=bool)
    new[1:] = (ii[1:] != ii[:-1]) | (start[1:] - end[:-1] > eps)
    first = np.flatnonzero(new)
    last = np.concatenate([first[1:] - 1, [ii.size - 1]])
    a_poi = ii[first]
    a_in = start[first]
    a_out = end[last]
    # Join the last arc of a POI (ending at L) with its first arc (starting at 0).
    counts = np.bincount(a_poi, minlength=m)
    first_of = np.concatenate([[0], np.cumsum(counts)[:-1]])
    last_of = first_of + counts - 1
    has = counts > 0
    fo = first_of[has]
    lo_ = last_of[has]
    wrap = (a_in[fo] <= eps) & (a_out[lo_] >= length - eps)
    full = np.zeros(m, dtype=bool)
    single = fo == lo_
    full_idx = np.flatnonzero(has)[wrap & single]
    full[full_idx] = True
    join = wrap & ~single
    drop = np.zeros(a_poi.size, dtype=bool)
    # The joined arc starts where the POI's last arc starts and ends past L.
    a_in = a_in.copy()
    a_out = a_out.copy()
    jf, jl = fo[join], lo_[join]
    a_out[jl] = a_out[jf] + length
    drop[jf] = True
    drop[fo[wrap & single]] = True
    keep = ~drop
    a_poi, a_in, a_out = a_poi[keep], a_in[keep], a_out[keep]
    # Arcs that were joined now start late in the loop; re-sort by (POI, start).
    order = np.lexsort((a_in, a_poi))
    return CoveredArcs(a_poi[order], a_in[order], a_out[order], full, length,
                       seg_start, seg_len)
