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
Collision configurations and collision zones of robots on fixed closed paths (SPEC.md §7).

Positions along a path are arc lengths ``s`` in metres, ``s in [0, L_r)``, measured from
waypoint 0 along segment 0 (waypoint 0 -> 1). The SPEC's ``theta = 2 pi s / L_r``
(:meth:`CollisionZones.to_theta`). Safety disks have radii ``rho_safe_r`` [m]; robots
``r`` and ``r'`` collide at ``(s_r, s_r')`` when their centres are at most
``R = rho_safe_r + rho_safe_r'`` apart (6.3).

Exactness. For one segment of robot r (``A + a u``, ``a in [0, l]``) and one of r'
(``B + b w``, ``b in [0, l']``) the colliding set ``{(a, b) : |A + a u - B - b w| <= R}``
is convex (a sublevel set of a convex function, clipped to a rectangle). Its projection on
``a`` is the set of ``a`` whose point lies in the *capsule* of radius ``R`` around the other
segment, i.e. the intersection of a line with a convex set: one interval, computed here in
closed form (two end disks and one rectangle), and united with the exact closest-point
pair so that a grazing contact is never lost to rounding. ``P_r`` (6.4) is the union of
these intervals over all segment pairs and all ``r' != r``; nothing is approximated apart
from an inflation of ``R`` by ``tol`` (default 1e-9 m), which only makes the zones larger.

The collision graph is exact too: each non-empty segment-pair set is connected, so its two
projections lie in one node ``C_r^k`` and one node ``C_r'^k'``, and those two nodes get an
edge; every colliding configuration lies in some segment-pair set (Theorem 5 follows).

Cost of a recomputation (paths that reshape): ``O(sum_{r<r'} n_r n_r')`` vectorised
segment-pair tests plus an ``O(K log K)`` sort of the ``K`` non-empty pairs and a
union-find over the intervals; for four 60-waypoint paths this is about 2 ms.
"""

from bisect import bisect_right
from dataclasses import dataclass
import math

import numpy as np

__all__ = [
    'as_closed_path', 'CollisionZones', 'compute_collision_zones', 'check_starts',
    'PathTiming', 'Theorem7Check', 'theorem7_kappa', 'check_theorem7',
    'worst_case_stop_times',
]


def as_closed_path(waypoints, *, explicit_closure=False, name='path'):
    """
    Validate a closed polyline and return its distinct waypoints.

    Parameters
    ----------
    waypoints : (n, 2) array_like
        Waypoints [m, ENU]. The polyline is closed: segment ``n - 1`` runs from the last
        waypoint back to the first.
    explicit_closure : bool
        If true the input must repeat its first waypoint at the end (the form used in
        configuration files); a list that does not is refused as "not closed". If false a
        repeated last waypoint is accepted and dropped.
    name : str
        Name used in error messages (e.g. ``'robot 2'``).

    Returns
    -------
    (n', 2) ndarray
        The waypoints with consecutive duplicates (and the closing repeat) removed.

    Raises
    ------
    ValueError
        Wrong shape, non-finite values, not closed (with ``explicit_closure``), fewer than
        three distinct waypoints, or zero length.

    """
    p = np.asarray(waypoints, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f'{name}: waypoints must have shape (n, 2), got {p.shape}')
    if not np.all(np.isfinite(p)):
        raise ValueError(f'{name}: waypoints must be finite')
    if explicit_closure:
        if p.shape[0] < 2 or np.linalg.norm(p[-1] - p[0]) > 1e-12:
            raise ValueError(
                f'{name}: path is not closed (last waypoint {p[-1].tolist()} differs '
                f'from first {p[0].tolist()})')
    # Drop zero-length segments (also the closing repeat) so every segment has a direction.
    nxt = np.roll(p, -1, axis=0)
    keep = np.linalg.norm(nxt - p, axis=1) > 1e-12
    q = p[keep]
    if q.shape[0] < 3 or len(np.unique(np.round(q, 12), axis=0)) < 3:
        raise ValueError(
            f'{name}: degenerate path, needs at least 3 distinct waypoints '
            f'(got {len(np.unique(np.round(p, 12), axis=0))})')
    if np.sum(np.linalg.norm(np.roll(q, -1, axis=0) - q, axis=1)) <= 0.0:
        raise ValueError(f'{name}: path has zero length')
    return q


def _segments(p):
    """Return starts, unit directions, lengths and cumulative arc length of a closed path."""
    d = np.roll(p, -1, axis=0) - p
    lengths = np.linalg.norm(d, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    return p, d / lengths[:, None], lengths, cum


def _slab(alpha, beta, lo, hi):
    """Return the interval of ``a`` with ``lo <= alpha + a beta <= hi`` (may be empty)."""
    small = np.abs(beta) < 1e-15
    with np.errstate(divide='ignore', invalid='ignore'):
        x1 = (lo - alpha) / beta
        x2 = (hi - alpha) / beta
    a_lo = np.where(small, np.where((alpha >= lo) & (alpha <= hi), -np.inf, np.inf),
                    np.minimum(x1, x2))
    a_hi = np.where(small, np.where((alpha >= lo) & (alpha <= hi), np.inf, -np.inf),
                    np.maximum(x1, x2))
    return a_lo, a_hi


def _line_disk(d0, u, R):
    """Return the interval of ``a`` with ``|d0 + a u| <= R`` (``u`` unit; may be empty)."""
    bb = np.sum(d0 * u, axis=-1)
    disc = bb * bb - (np.sum(d0 * d0, axis=-1) - R * R)
    root = np.sqrt(np.maximum(disc, 0.0))
    ok = disc >= 0.0
    return np.where(ok, -bb - root, np.inf), np.where(ok, -bb + root, -np.inf)


def _line_capsule(A, u, B, w, lb, R):
    """
    Intersect the line ``A + a u`` with the capsule of radius ``R`` around ``B + b w``.

    Broadcasting arrays; ``u``, ``w`` unit vectors, ``lb`` the capsule segment's length.
    Returns ``(lo, hi)``, empty when ``lo > hi``. The capsule is convex, so the union of
    the three pieces' intervals is one interval: min of the starts, max of the ends.
    """
    d0 = A - B
    lo0, hi0 = _line_disk(d0, u, R)
    lo1, hi1 = _line_disk(d0 - lb[..., None] * w, u, R)
    n = np.stack([-w[..., 1], w[..., 0]], axis=-1)
    s_lo, s_hi = _slab(np.sum(d0 * w, -1), np.sum(u * w, -1), 0.0, lb)
    t_lo, t_hi = _slab(np.sum(d0 * n, -1), np.sum(u * n, -1), -R, R)
    lo2, hi2 = np.maximum(s_lo, t_lo), np.minimum(s_hi, t_hi)
    los = np.stack([lo0, lo1, lo2])
    his = np.stack([hi0, hi1, hi2])
    valid = los <= his
    lo = np.min(np.where(valid, los, np.inf), axis=0)
    hi = np.max(np.where(valid, his, -np.inf), axis=0)
    return lo, hi


def _point_segment(P, B, w, lb):
    """Return the distance from ``P`` to segment ``B + b w`` and the closest ``b``."""
    b = np.clip(np.sum((P - B) * w, -1), 0.0, lb)
    return np.linalg.norm(P - B - b[..., None] * w, axis=-1), b


def _segment_pair_closest(A, u, la, B, w, lb):
    """
    Return the minimum distance between two segment families and a closest pair.

    Returns ``(dist, a, b)``; broadcasting. Exact: if the segments cross the distance is
    0 at the crossing, otherwise the minimum is attained at an endpoint of one of them.
    """
    cands = []
    d, b = _point_segment(A, B, w, lb)
    cands.append((d, np.zeros_like(d), b))
    d, b = _point_segment(A + la[..., None] * u, B, w, lb)
    cands.append((d, la + 0.0 * d, b))
    d, a = _point_segment(B, A, u, la)
    cands.append((d, a, np.zeros_like(d)))
    d, a = _point_segment(B + lb[..., None] * w, A, u, la)
    cands.append((d, a, lb + 0.0 * d))
    ds = np.stack([c[0] for c in cands])
    as_ = np.stack([c[1] for c in cands])
    bs = np.stack([c[2] for c in cands])
    k = np.argmin(ds, axis=0)
    dist = np.take_along_axis(ds, k[None], 0)[0]
    a = np.take_along_axis(as_, k[None], 0)[0]
    b = np.take_along_axis(bs, k[None], 0)[0]
    # Proper crossing: solve A + a u = B + b w.
    cross = u[..., 0] * w[..., 1] - u[..., 1] * w[..., 0]
    dd = B - A
    with np.errstate(divide='ignore', invalid='ignore'):
        ac = (dd[..., 0] * w[..., 1] - dd[..., 1] * w[..., 0]) / cross
        bc = (dd[..., 0] * u[..., 1] - dd[..., 1] * u[..., 0]) / cross
    hit = (np.abs(cross) > 1e-15) & (ac >= 0) & (ac <= la) & (bc >= 0) & (bc <= lb)
    dist = np.where(hit, 0.0, dist)
    a = np.where(hit, ac, a)
    b = np.where(hit, bc, b)
    return dist, a, b


def _pair_projections(pa, pb, R):
    """
    Project the collision configurations of two closed paths on both arc-length axes.

    Returns ``(ja, jb, a_lo, a_hi, b_lo, b_hi)`` for the non-empty segment pairs: segment
    indices and the local (per-segment) intervals of each projection [m].
    """
    A, u, la, _ = _segments(pa)
    B, w, lb, _ = _segments(pb)
    A_, u_, la_ = A[:, None, :], u[:, None, :], la[:, None] + 0.0 * lb[None, :]
    B_, w_, lb_ = B[None, :, :], w[None, :, :], lb[None, :] + 0.0 * la[:, None]
    dist, ac, bc = _segment_pair_closest(A_, u_, la_, B_, w_, lb_)
    ja, jb = np.nonzero(dist <= R)
    if ja.size == 0:
        e = np.zeros(0)
        return ja, jb, e, e, e, e
    A1, u1, l1 = A[ja], u[ja], la[ja]
    B1, w1, l2 = B[jb], w[jb], lb[jb]
    a_lo, a_hi = _line_capsule(A1, u1, B1, w1, l2, R)
    b_lo, b_hi = _line_capsule(B1, w1, A1, u1, l1, R)
    ac1, bc1 = ac[ja, jb], bc[ja, jb]
    a_lo = np.clip(np.minimum(a_lo, ac1), 0.0, l1)
    a_hi = np.clip(np.maximum(a_hi, ac1), 0.0, l1)
    b_lo = np.clip(np.minimum(b_lo, bc1), 0.0, l2)
    b_hi = np.clip(np.maximum(b_hi, bc1), 0.0, l2)
    return ja, jb, a_lo, a_hi, b_lo, b_hi


def _merge_circular(lo, hi, L, min_gap):
    """
    Merge closed intervals ``[lo, hi]`` of ``[0, L]`` on a circle of length ``L``.

    Returns ``(starts, ends, labels)``: merged intervals (``start in [0, L)``,
    ``end > start``, ``end`` may exceed ``L`` for one wrapping interval) in order of start,
    and for each input interval the index of the merged one containing it. Gaps shorter
    than ``min_gap`` are closed (conservative). A merged interval covering the whole
    circle is returned as ``[0, L]`` with ``end - start == L``.
    """
    order = np.argsort(lo, kind='stable')
    los, his = lo[order], hi[order]
    # A new group starts where the start exceeds the running max of previous ends.
    run_end = np.maximum.accumulate(his)
    new = np.ones(los.size, dtype=bool)
    new[1:] = los[1:] > run_end[:-1] + min_gap
    grp = np.cumsum(new) - 1
    n_g = grp[-1] + 1
    starts = los[new]
    ends = np.maximum.reduceat(his, np.nonzero(new)[0])
    labels_sorted = grp.copy()
    if n_g > 1 and starts[0] + L - ends[-1] <= min_gap:
        # The last group runs over s = L into the first one: join them across the wrap.
        starts = np.concatenate([[starts[-1]], starts[1:-1]])
        ends = np.concatenate([[ends[0] + L], ends[1:-1]])
        labels_sorted = np.where(grp == n_g - 1, 0, grp)
        n_g -= 1
        # Keep the merged ones in order of start: the wrapping one now starts last.
        perm = np.concatenate([np.arange(1, n_g), [0]])
        starts, ends = starts[perm], ends[perm]
        inv = np.empty(n_g, dtype=int)
        inv[perm] = np.arange(n_g)
        labels_sorted = inv[labels_sorted]
    elif n_g == 1 and ends[0] - starts[0] >= L - min_gap:
        starts, ends = np.array([0.0]), np.array([L])
    labels = np.empty(lo.size, dtype=int)
    labels[order] = labels_sorted
    return starts, ends, labels


def _team_radii(n, safety_radii):
    """Return the ``(N,)`` safety radii of a team of ``n`` robots, validated (a copy)."""
    if n < 1:
        raise ValueError('paths: need at least one robot')
    rad = np.broadcast_to(np.asarray(safety_radii, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(rad)) or np.any(rad <= 0):
        raise ValueError(f'safety_radii: must be finite and > 0, got {rad.tolist()}')
    return rad


def _robot_intervals(r, lo, hi, length, min_gap):
    """
    Return robot r's intervals of ``P_r`` (6.4) merged from its segment-pair projections.

    ``(starts, ends, labels)`` as :func:`_merge_circular`; empty arrays if ``lo`` is empty.
    Refuses a path lying wholly inside ``P_r`` (Remark 5): such a robot could never leave
    a zone.
    """
    if lo.size == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0, dtype=int)
    st, en, lab = _merge_circular(lo, hi, length, min_gap)
    if st.size == 1 and en[0] - st[0] >= length - min_gap:
        raise ValueError(
            f'robot {r}: its whole path lies inside collision zones (Remark 5); '
            'it could never leave a zone')
    return st, en, lab


def _team_zones_result(paths, lengths, rad, starts, ends, offs, comp, edges):
    """
    Return the :class:`CollisionZones` of merged intervals and their graph components.

    ``comp[offs[r] + k]`` is the component (zone) of interval ``k`` of robot ``r``; ``edges``
    the collision-graph edges. ``lengths`` and ``rad`` are made read-only (they are owned).
    """
    n = len(paths)
    zone_of = tuple(comp[offs[r]:offs[r + 1]].astype(int) for r in range(n))
    for a in (lengths, rad):
        a.setflags(write=False)
    return CollisionZones(
        paths=tuple(paths), lengths=lengths, safety_radii=rad, starts=tuple(starts),
        ends=tuple(ends), zone_of=zone_of, n_zones=int(comp.max() + 1) if comp.size else 0,
        graph_edges=np.asarray(edges).astype(int).reshape(-1, 4))


@dataclass(frozen=True)
class CollisionZones:
    """
    Collision zones of a team on fixed closed paths (SPEC.md §7, Definition 3).

    Attributes
    ----------
    paths : tuple of (n_r, 2) ndarray
        The validated waypoints [m].
    lengths : (N,) ndarray
        Path lengths ``L_r`` [m].
    safety_radii : (N,) ndarray
        ``rho_safe_r`` [m].
    starts, ends : tuple of (k_r,) ndarray
        Robot r's intervals ``C_r^k = [start, end]`` of ``P_r`` (6.4), arc length [m], in
        order of start; ``start in [0, L_r)``, ``end > start``; an interval that runs over
        waypoint 0 has ``end > L_r``. The start is the entering edge, the end the exit edge.
    zone_of : tuple of (k_r,) int ndarray
        Zone index ``s`` of each interval (connected component of the collision graph).
    n_zones : int
        Number of zones.
    graph_edges : (E, 4) int ndarray
        Collision-graph edges ``(r, k, r', k')`` with ``r < r'``.

    Notes
    -----
    The methods taking ``(r, pos)`` take a robot index ``r`` and arc lengths ``pos`` [m]
    of any shape and any real value (taken modulo ``L_r``); their results have the shape
    of ``pos`` (with a trailing axis of 2 for points).

    """

    paths: tuple
    lengths: np.ndarray
    safety_radii: np.ndarray
    starts: tuple
    ends: tuple
    zone_of: tuple
    n_zones: int
    graph_edges: np.ndarray

    @property
    def n_robots(self):
        """Return the number of robots."""
        return len(self.paths)

    def share(self, r, s):
        """
        Return ``CZ_r^s`` as an ``(k, 2)`` array of ``[start, end]`` intervals [m].

        Parameters
        ----------
        r : int
            Robot index.
        s : int
            Zone index.

        Returns
        -------
        (k, 2) ndarray
            Possibly empty.

        """
        m = self.zone_of[r] == s
        return np.stack([self.starts[r][m], self.ends[r][m]], axis=1)

    def robots_in_zone(self, s):
        """Return the robots whose share of zone ``s`` is not empty."""
        return [r for r in range(self.n_robots) if np.any(self.zone_of[r] == s)]

    def interval_at(self, r, pos):
        """
        Return the index of robot r's interval containing each position (-1 if none).

        Parameters
        ----------
        r : int
            Robot index.
        pos : array_like
            Arc lengths [m] (any real; taken modulo ``L_r``).

        Returns
        -------
        int ndarray
            Same shape as ``pos``.

        """
        p = np.mod(np.asarray(pos, dtype=float), self.lengths[r])
        st, en = self.starts[r], self.ends[r]
        if st.size == 0:
            return np.full(p.shape, -1, dtype=int)
        # Offset of p past each start, in [0, L): inside iff offset <= length.
        off = np.mod(p[..., None] - st, self.lengths[r])
        inside = off <= (en - st) + 1e-12
        idx = np.argmax(inside, axis=-1)
        return np.where(np.any(inside, axis=-1), idx, -1)

    def zone_at(self, r, pos):
        """Return the zone containing each position of robot r (-1 if none)."""
        k = self.interval_at(r, pos)
        z = self.zone_of[r]
        return np.where(k >= 0, z[np.maximum(k, 0)] if z.size else -1, -1)

    def next_entry(self, r, pos):
        """
        Return the distance to the next entering edge ahead of each position of robot r.

        Parameters
        ----------
        r : int
            Robot index.
        pos : array_like
            Arc lengths [m].

        Returns
        -------
        dist : ndarray
            Forward distance [m] to the next interval start, in ``(0, L_r]`` (a position
            exactly on a start sees the next lap's); ``inf`` if the robot has no interval.
        k : int ndarray
            Index of that interval.

        """
        p = np.mod(np.asarray(pos, dtype=float), self.lengths[r])
        st = self.starts[r]
        if st.size == 0:
            return np.full(p.shape, np.inf), np.full(p.shape, -1, dtype=int)
        off = np.mod(st - p[..., None], self.lengths[r])
        off = np.where(off <= 0.0, self.lengths[r], off)
        k = np.argmin(off, axis=-1)
        return np.take_along_axis(off, k[..., None], -1)[..., 0], k

    def to_theta(self, r, pos):
        """Return SPEC's ``theta_r = 2 pi s / L_r`` for arc lengths ``pos`` [m]."""
        return 2.0 * np.pi * np.mod(np.asarray(pos, dtype=float), self.lengths[r]) \
            / self.lengths[r]

    def point(self, r, pos):
        """Return the positions ``psi_r(s)`` [m], shape ``(..., 2)``, of robot r at ``pos``."""
        return path_point(self.paths[r], pos)


def path_point(waypoints, pos):
    """
    Evaluate a closed polyline at arc lengths ``pos`` (taken modulo its length).

    Parameters
    ----------
    waypoints : (n, 2) ndarray
        Validated waypoints [m].
    pos : array_like
        Arc lengths [m].

    Returns
    -------
    (..., 2) ndarray
        Points [m].

    """
    A, u, la, cum = _segments(np.asarray(waypoints, dtype=float))
    p = np.mod(np.asarray(pos, dtype=float), cum[-1])
    j = np.clip(np.searchsorted(cum, p, side='right') - 1, 0, la.size - 1)
    return A[j] + (p - cum[j])[..., None] * u[j]


def compute_collision_zones(paths, safety_radii, *, min_gap=1e-6, tol=1e-9,
                            explicit_closure=False):
    """
    Compute the sets ``P_r`` (6.4), the collision graph and the collision zones.

    Parameters
    ----------
    paths : sequence of (n_r, 2) array_like
        Closed polylines [m], one per robot (see :func:`as_closed_path`).
    safety_radii : float or (N,) array_like
        ``rho_safe_r`` [m], > 0.
    min_gap : float
        Gaps between intervals of one robot shorter than this [m] are closed (the
        intervals merge). Conservative; it guarantees that a robot stopped just before an
        entering edge is outside every zone.
    tol : float
        Inflation of the collision distance [m] against rounding (conservative).
    explicit_closure : bool
        Passed to :func:`as_closed_path`.

    Returns
    -------
    CollisionZones
        The intervals of every ``P_r``, their zones and the collision graph.

    Raises
    ------
    ValueError
        Invalid path (naming the robot), non-positive radii, or a path lying wholly inside
        ``P_r`` (Remark 5; naming the robot).

    """
    ps = [as_closed_path(p, explicit_closure=explicit_closure, name=f'robot {r}')
          for r, p in enumerate(paths)]
    n = len(ps)
    rad = _team_radii(n, safety_radii)
    if min_gap < 0 or tol < 0:
        raise ValueError(f'min_gap and tol must be >= 0, got {min_gap}, {tol}')
    segs = [_segments(p) for p in ps]
    lengths = np.array([s[3][-1] for s in segs])
    raw = [[] for _ in range(n)]        # per robot: (lo, hi) global arc-length arrays
    pairs = []                          # (r, idx range in raw[r], r', idx range in raw[r'])
    for r in range(n):
        for r2 in range(r + 1, n):
            R = rad[r] + rad[r2] + tol
            ja, jb, alo, ahi, blo, bhi = _pair_projections(ps[r], ps[r2], R)
            if ja.size == 0:
                continue
            ca, cb = segs[r][3], segs[r2][3]
            ia = sum(x[0].size for x in raw[r])
            ib = sum(x[0].size for x in raw[r2])
            raw[r].append((ca[ja] + alo, ca[ja] + ahi))
            raw[r2].append((cb[jb] + blo, cb[jb] + bhi))
            pairs.append((r, ia, r2, ib, ja.size))
    starts, ends, labels = [], [], []
    for r in range(n):
        lo = np.concatenate([x[0] for x in raw[r]] or [np.zeros(0)])
        hi = np.concatenate([x[1] for x in raw[r]] or [np.zeros(0)])
        st, en, lab = _robot_intervals(r, lo, hi, lengths[r], min_gap)
        starts.append(st)
        ends.append(en)
        labels.append(lab)
    # Union-find over nodes (r, k).
    offs = np.concatenate([[0], np.cumsum([s.size for s in starts])])
    parent = np.arange(offs[-1])

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    edges = set()
    for r, ia, r2, ib, cnt in pairs:
        ka = labels[r][ia:ia + cnt]
        kb = labels[r2][ib:ib + cnt]
        for e in set(zip(ka.tolist(), kb.tolist())):
            edges.add((r, e[0], r2, e[1]))
            x, y = find(offs[r] + e[0]), find(offs[r2] + e[1])
            if x != y:
                parent[x] = y
    roots = np.array([find(x) for x in range(offs[-1])], dtype=int)
    _, comp = np.unique(roots, return_inverse=True)
    return _team_zones_result(ps, lengths, rad, starts, ends, offs, comp,
                              np.array(sorted(edges), dtype=int))


def draw_free_starts(zones, rng, *, max_tries=10000):
    """
    Draw start positions outside every zone that :func:`check_starts` accepts.

    Each try draws every robot's arc length uniformly on its path, in robot order (so a
    seeded ``rng`` gives the same starts wherever this is called).

    Returns
    -------
    (N,) ndarray or None
        Arc lengths [m], or None after ``max_tries`` refused draws.

    """
    n = zones.n_robots
    for _ in range(int(max_tries)):
        st = np.array([rng.uniform(0, zones.lengths[r]) for r in range(n)])
        if any(zones.interval_at(r, st[r]) >= 0 for r in range(n)):
            continue
        try:
            check_starts(zones, st)
        except ValueError:
            continue
        return st
    return None


def check_starts(zones, starts):
    """
    Refuse start positions that overlap or share a collision zone.

    Parameters
    ----------
    zones : CollisionZones
        The team's zones.
    starts : (N,) array_like
        Start arc lengths [m].

    Raises
    ------
    ValueError
        Two robots' safety disks overlap at the start (naming both), or two robots start
        inside the same zone (the one-robot-per-zone invariant would be broken at once).

    """
    s = np.asarray(starts, dtype=float)
    n = zones.n_robots
    if s.shape != (n,) or not np.all(np.isfinite(s)):
        raise ValueError(f'starts: need {n} finite arc lengths, got {s.tolist()}')
    xy = np.array([zones.point(r, s[r]) for r in range(n)])
    for r in range(n):
        for r2 in range(r + 1, n):
            d = float(np.linalg.norm(xy[r] - xy[r2]))
            lim = zones.safety_radii[r] + zones.safety_radii[r2]
            if d <= lim:
                raise ValueError(
                    f'starts: robots {r} and {r2} overlap at the start (distance {d:.4g} m '
                    f'<= {lim:.4g} m, the sum of their safety radii)')
    zs = [int(zones.zone_at(r, s[r])) for r in range(n)]
    for r in range(n):
        for r2 in range(r + 1, n):
            if zs[r] >= 0 and zs[r] == zs[r2]:
                raise ValueError(
                    f'starts: robots {r} and {r2} both start inside collision zone {zs[r]}')


class PathTiming:
    """
    Travel and coverage times along the paths under piecewise-constant speed profiles.

    Parameters
    ----------
    paths : sequence of (n_r, 2) array_like
        Closed polylines [m] (validated with :func:`as_closed_path`).
    speeds : sequence of (n_r,) array_like
        Speed on segment ``j`` (waypoint ``j -> j+1``) [m/s], > 0.
    pois : (m, 2) array_like, optional
        Points of interest [m]; needed for coverage times.
    footprint_radius : float or (N,) array_like, optional
        Footprint radius ``rho`` [m] per robot.

    Notes
    -----
    Time and coverage are cumulative functions of the *unrolled* arc length (a robot that
    has travelled ``x`` metres, laps included), so ``time(r, x1) - time(r, x0)`` is the
    travel time from ``x0`` to ``x1 >= x0``. A speed array whose length differs from the
    number of validated segments (duplicate waypoints removed) is refused.

    """

    def __init__(self, paths, speeds, *, pois=None, footprint_radius=None):
        self.paths = [as_closed_path(p, name=f'robot {r}') for r, p in enumerate(paths)]
        n = len(self.paths)
        if len(speeds) != n:
            raise ValueError(f'speeds: need {n} arrays, got {len(speeds)}')
        self._seg = [_segments(p) for p in self.paths]
        self.lengths = np.array([s[3][-1] for s in self._seg])
        self.set_speeds(speeds)
        self.pois = None
        if pois is not None:
            self.set_pois(pois, footprint_radius)

    def set_speeds(self, speeds):
        """Replace the speed profiles (same shapes as at construction)."""
        self.speeds, self._tcum = [], []
        for r, v in enumerate(speeds):
            v = np.asarray(v, dtype=float)
            ns = self._seg[r][2].size
            if v.shape != (ns,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
                raise ValueError(
                    f'speeds[{r}]: need {ns} finite speeds > 0, got shape {v.shape}')
            self.speeds.append(v)
            self._tcum.append(np.concatenate([[0.0], np.cumsum(self._seg[r][2] / v)]))
        self.periods = np.array([t[-1] for t in self._tcum])
        self.max_speeds = [float(v.max()) for v in self.speeds]
        # Plain-float copies: the arbiter evaluates single times at events, where
        # bisect on lists is ~50x faster than numpy on 0-d arrays.
        self._fast = [(float(self.lengths[r]), float(self.periods[r]),
                       self._seg[r][3].tolist(), self._tcum[r].tolist(),
                       self.speeds[r].tolist()) for r in range(len(self.speeds))]
        if getattr(self, 'pois', None) is not None:
            self.set_pois(self.pois, self.footprint_radius)

    def set_pois(self, pois, footprint_radius):
        """Set the points of interest and footprint radii used by coverage times."""
        q = np.asarray(pois, dtype=float).reshape(-1, 2)
        n = len(self.paths)
        rho = np.broadcast_to(np.asarray(footprint_radius, dtype=float), (n,)).copy()
        if np.any(rho <= 0) or not np.all(np.isfinite(rho)):
            raise ValueError(f'footprint_radius: must be > 0, got {rho.tolist()}')
        self.pois, self.footprint_radius = q, rho
        self._chord, self._ccum = [], []
        for r in range(n):
            A, u, la, _ = self._seg[r]
            d = q[None, :, :] - A[:, None, :]
            a = np.sum(d * u[:, None, :], -1)
            h2 = np.sum(d * d, -1) - a * a
            delta = np.sqrt(np.maximum(rho[r] ** 2 - h2, 0.0))
            lo = np.clip(a - delta, 0.0, la[:, None])
            hi = np.clip(a + delta, 0.0, la[:, None])
            hi = np.where(h2 < rho[r] ** 2, hi, lo)
            self._chord.append((lo, hi))
            ct = (hi - lo) / self.speeds[r][:, None]
            self._ccum.append(np.concatenate([np.zeros((1, q.shape[0])), np.cumsum(ct, 0)]))

    def _locate(self, r, x):
        L = self.lengths[r]
        laps = np.floor(x / L)
        p = x - laps * L
        cum = self._seg[r][3]
        j = np.clip(np.searchsorted(cum, p, side='right') - 1, 0, cum.size - 2)
        return laps, j, p - cum[j]

    def time(self, r, x):
        """Return the travel time [s] from arc length 0 to unrolled arc length ``x`` [m]."""
        laps, j, off = self._locate(r, np.asarray(x, dtype=float))
        return laps * self.periods[r] + self._tcum[r][j] + off / self.speeds[r][j]

    def travel_time(self, r, x0, dist):
        """Return the time [s] robot r needs to travel ``dist`` [m] forward from ``x0``."""
        return self.time(r, np.asarray(x0) + np.asarray(dist)) - self.time(r, x0)

    def time_scalar(self, r, x):
        """Return :meth:`time` for one float ``x`` (fast path, plain floats)."""
        L, T, scum, tcum, v = self._fast[r]
        laps = math.floor(x / L)
        p = x - laps * L
        j = min(max(bisect_right(scum, p) - 1, 0), len(v) - 1)
        return laps * T + tcum[j] + (p - scum[j]) / v[j]

    def travel_time_scalar(self, r, x0, dist):
        """Return :meth:`travel_time` for floats (fast path)."""
        return self.time_scalar(r, x0 + dist) - self.time_scalar(r, x0)

    def coverage(self, r, x):
        """Return the (m,) coverage times [s] of the POIs from arc length 0 to ``x`` [m]."""
        L, T, scum, tcum, v = self._fast[r]
        x = float(x)
        laps = math.floor(x / L)
        p = x - laps * L
        j = min(max(bisect_right(scum, p) - 1, 0), len(v) - 1)
        lo, hi = self._chord[r][0][j], self._chord[r][1][j]
        part = np.minimum(np.maximum(p - scum[j] - lo, 0.0), hi - lo) / v[j]
        return laps * self._ccum[r][-1] + self._ccum[r][j] + part

    def coverage_between(self, r, x0, dist):
        """Return the (m,) coverage times [s] while robot r travels ``dist`` from ``x0``."""
        return self.coverage(r, x0 + dist) - self.coverage(r, x0)

    def covers(self, r, pos):
        """Return whether robot r's footprint at arc length ``pos`` covers each POI."""
        A, u, _, cum = self._seg[r]
        L, _, scum, _, v = self._fast[r]
        p = float(pos) % L
        j = min(max(bisect_right(scum, p) - 1, 0), len(v) - 1)
        d = self.pois - (A[j] + (p - scum[j]) * u[j])
        return np.einsum('ij,ij->i', d, d) <= self.footprint_radius[r] ** 2


def worst_case_stop_times(zones, timing):
    """
    Return a worst-case stopped time per cycle ``T_r^s`` [s] for Theorem 7.

    Assumption (the thesis leaves the worst case unspecified): robot r stops at the
    entering edge of every one of its intervals on every cycle (SPEC §7), and each stop
    lasts until every other robot sharing that zone has passed through it once, taking
    the longest traversal time of its intervals in the zone. This bounds FIFO (Greedy)
    service; a policy that waits for a robot still approaching the zone can stop longer,
    in which case pass your own ``T_r^s`` to :func:`check_theorem7`.

    Parameters
    ----------
    zones : CollisionZones
        The zones.
    timing : PathTiming
        Speed profiles of the same paths.

    Returns
    -------
    (N,) ndarray
        ``T_r^s`` [s].

    """
    n = zones.n_robots
    trav = []
    for r in range(n):
        st, en = zones.starts[r], zones.ends[r]
        trav.append(np.array([float(timing.travel_time(r, a, b - a)) for a, b in zip(st, en)]))
    longest = np.zeros((n, zones.n_zones))
    for r in range(n):
        for k, s in enumerate(zones.zone_of[r]):
            longest[r, s] = max(longest[r, s], trav[r][k])
    out = np.zeros(n)
    for r in range(n):
        for s in zones.zone_of[r]:
            out[r] += longest[:, s].sum() - longest[r, s]
    return out


def theorem7_kappa(periods, stop_times):
    """
    Return ``kappa = 1 - h``, ``h = max_r (T_r + T_r^s) / T_r`` (Theorem 7).

    Parameters
    ----------
    periods : (N,) array_like
        ``T_r`` [s], > 0.
    stop_times : (N,) array_like
        Worst-case stopped time per cycle ``T_r^s`` [s], >= 0.

    Returns
    -------
    float
        ``kappa <= 0``.

    """
    T = np.asarray(periods, dtype=float)
    Ts = np.asarray(stop_times, dtype=float)
    if T.shape != Ts.shape or np.any(T <= 0) or np.any(Ts < 0):
        raise ValueError(
            f'periods must be > 0 and stop_times >= 0 with equal shapes, got '
            f'{T.tolist()}, {Ts.tolist()}')
    return float(1.0 - np.max((T + Ts) / T))


@dataclass(frozen=True)
class Theorem7Check:
    """
    Result of the check (6.10) ``s(q) < kappa phi(q)`` for all POIs.

    Attributes
    ----------
    kappa : float
        ``1 - h``.
    slack : (m,) ndarray
        ``kappa phi(q) - s(q)``; (6.10) holds where it is > 0.
    satisfied : bool
        Whether (6.10) holds at every POI.

    """

    kappa: float
    slack: np.ndarray
    satisfied: bool


def check_theorem7(phi, tau, c, periods, stop_times):
    """
    Check the performance bound (6.10) of Theorem 7.

    ``s(q) = phi(q) - sum_r tau_r(q) c_r(q) / T_r`` (6.8); stable under any number of stops
    (Algorithm 8) if ``s(q) < kappa phi(q)`` for every POI.

    Parameters
    ----------
    phi : (m,) array_like
        Production rates [units/s].
    tau : (N, m) array_like
        Coverage time per period ``tau_r(q)`` [s].
    c : (N,) or (N, m) array_like
        Consumption rates [units/s].
    periods : (N,) array_like
        ``T_r`` [s].
    stop_times : (N,) array_like
        ``T_r^s`` [s].

    Returns
    -------
    Theorem7Check

    """
    phi = np.asarray(phi, dtype=float)
    tau = np.asarray(tau, dtype=float)
    T = np.asarray(periods, dtype=float)
    cc = np.asarray(c, dtype=float)
    if cc.ndim == 1:
        cc = np.broadcast_to(cc[:, None], tau.shape)
    kappa = theorem7_kappa(T, stop_times)
    s = phi - np.sum(tau * cc / T[:, None], axis=0)
    slack = kappa * phi - s
    return Theorem7Check(kappa=kappa, slack=slack, satisfied=bool(np.all(slack > 0)))
