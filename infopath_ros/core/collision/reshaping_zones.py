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
Collision and deadlock avoidance while the paths reshape (SPEC.md §7; thesis §6.7, open).

The thesis proves one robot per collision zone safe and Algorithm 8 deadlock-free on
*fixed* paths. Under the informative controller the waypoints move every step, so zones
appear, grow, split and merge, possibly with robots inside. The rule implemented here
splits every control step into two instants and keeps one invariant across both.

Model (that of ``engine.Team.step``). Robot ``r`` heads in a straight line for its target
waypoint ``t_r`` (segment ``t_r - 1 -> t_r`` is its *current segment*); in a step the
waypoints first jump from ``W`` to ``W'`` (the shaping move), then every robot flies for
its flight time along the fixed ``W'`` (``paths.advance_along``). Its *arc position*
``s_r`` is the arc length of the closest point of its current segment (a clipped
projection) and its *off-path distance* ``e_r`` the distance to that point.

Zones. Zones are computed (exactly, :func:`~.collision_zones.compute_collision_zones`)
with *inflated* radii ``rho_r + E_r``, ``E_r`` the off-path allowance, and with every gap
between two intervals of one robot shorter than ``g = 2 a_max`` closed, where
``a_max = max_r vbar_r dt`` bounds the distance a robot flies in a step (``vbar_r`` its
speed bound).

Invariant (I), at every step boundary and at the intermediate instant:

* (I1) every robot is within ``E_r`` of its current segment, ``e_r <= E_r``;
* (I2) every zone contains the arc position of at most one robot, and the flag of a zone
  is held by the robot inside it (flags are derived from positions).

Guarantee. (I) implies ``|x_r - x_r'| > rho_r + rho_r'`` for every pair (the safety disks
never overlap): if ``|x_r - x_r'| <= rho_r + rho_r'`` then
``|psi_r(s_r) - psi_r'(s_r')| <= rho_r + E_r + rho_r' + E_r'``, a collision configuration
of the inflated zones, so both arc positions lie in one zone (Theorem 5), contradicting
(I2). Because the paths are fixed while the robots fly, (I) holds along the whole flight,
not only at the samples (below), so the guarantee is in continuous time.

(a) The shaping move ``W -> W'`` (:meth:`ReshapingArbiter.filter_moves`). The candidate
paths' zones are computed, the robots (which do not move at this instant) re-projected
onto their current segments of ``W'``, and the move is refused where it would break (I):

* (c1) a robot's off-path distance exceeds ``E_r`` (its current segment moved too far
  from it) -> stop the two waypoints of that segment;
* (c2) a zone holds two robots (two occupied zones merge, a zone grows onto a waiting
  robot, a zone appears under two robots) -> stop every waypoint of every segment in that
  zone's shares;
* (c3, liveness) a robot inside a zone that another robot is waiting for would be further
  from that zone's exit than before -> stop the waypoints of that zone's segments;
* a path that would lie wholly inside zones (Remark 5) or degenerate -> stop that robot's
  waypoints.

The check repeats on the reduced move (``rounds`` times); if it still fails every move of
the step is stopped: then ``W' = W`` and (I) holds because it held before. (A robot
already inside a zone that splits keeps the flag of the part it is in; a zone that grows
onto a lone robot gives it the flag: both are covered by (I2) with flags from positions.)

(b) The flight on the fixed ``W'`` (:meth:`ReshapingArbiter.flight_times`). The arbiter
(``arbiter.Arbiter``, Algorithms 7-10) is rebuilt on the new zones whenever the paths
changed, its flags taken from positions, and carried over: the deadlock graph (robot to
robot, zone-free) as it is; each robot waiting at an occupied zone keeps its place in the
queue of the zone its next entering edge now belongs to (queues are ordered by the step
at which the hold began, so the longest waiter is served first); a robot waiting at a
free zone decides again. Every robot requests ``a_r = vbar_r dt``; one granted flies
``dt``; one held flies ``advance_r / vbar_r`` (at most ``advance_r``, so it stops at
least ``stop_gap`` short of the edge). Flying straight at its target a robot's arc
position never decreases and grows by at most the distance flown, and its distance to
its segment never increases (it is convex along the flight and 0 at the target), so:
(I1) is kept; a robot enters a zone only inside the swept arc for which the arbiter gave
it the flag; two robots cannot both get one flag. So (I2) holds throughout the flight.

Deadlock freedom. A robot inside a zone is never held: its next entering edge is more than
``g >= a_r`` past its zone's exit. A held robot is outside every zone (its edge is within
``a_r`` and the previous exit more than ``g`` before it), so it holds no flag. Waits are
(i) for the robot inside the zone: it is never held and (c3) forbids a move that pushes
the exit away from it, so it leaves in finite time, and the queue is served in arrival
order; (ii) by the stopping policy for a robot still to come (zone free): the deadlock
graph stays acyclic (Algorithm 8), and after ``patience_s`` held seconds a robot no
longer takes that option (it continues whenever the zone is free). After its patience a
robot is served first come, first served, so it waits for at most the ``N - 1`` robots
ahead of it, each inside the zone for at most one traversal; with the default patience
(the slowest lap, which bounds a traversal) a wait is at most about ``N`` patiences.
This bound rests on the holders' progress, which (c3) protects but the engine's motion
does not make strictly monotone, so it is argued, not proved; it is checked by
``bench/bench_reshaping_collisions.py`` (waits measured against it, and long runs in which
every robot must keep lapping).

Assumptions, checked at run time (``RuntimeError`` if the motion breaks them): the
robots move as above (straight at the target, at most ``vbar_r dt`` per step); segment
speeds stay ``<= vbar_r``. Nothing is assumed about the size of a waypoint move: moves
are checked, not bounded. ``E_r`` trades zone size (stops) against refused moves near a
robot (c1). Its default is a third of the largest waypoint move per step: on ch7 the
off-path distance never exceeded 5.6 mm with moves of up to 27 mm per step, and
``E = 9 mm`` refuses few moves there while ``E = 27 mm`` merges the inner passes into one
large zone (docs/collision.md).

Cost: one zone computation per shaping step (plus one per refusal round) and an arbiter
rebuild; about 1-3 ms for 2-4 robots with 20-44 waypoints each (see the benchmark).
"""

from collections import deque
from dataclasses import dataclass
import math
import re

import numpy as np

from .arbiter import Arbiter, CONTINUE, creates_cycle, POLICIES
from .zones import (_line_capsule, _robot_intervals, _segment_pair_closest, _segments, _team_radii,
                    _team_zones_result, as_closed_path, PathTiming)
from ..errors import ConfigError

__all__ = ['team_zones', 'arc_positions', 'ReshapingArbiter', 'ReshapingRun', 'random_team',
           'reshaping_run', 'team_phi_estimate']

_COVERAGE_POLICIES = ('all_time', 'time_window1', 'time_window3')


def _closed(p, r):
    """Return ``as_closed_path(p)``, skipping its search for duplicates when there are none."""
    q = np.asarray(p, dtype=float)
    if q.ndim == 2 and q.shape[0] >= 3 and q.shape[1] == 2 and np.all(np.isfinite(q)):
        seg = q[np.r_[1:len(q), 0]] - q
        if np.all(np.einsum('ij,ij->i', seg, seg) > 1e-24):
            # No zero-length segment, so as_closed_path would keep every waypoint; it
            # only remains to see three distinct points (one off both p0 and p1).
            d0 = np.abs(q - q[0]).max(axis=1)
            d1 = np.abs(q - q[1]).max(axis=1)
            if np.any((d0 > 1e-9) & (d1 > 1e-9)):
                return q
    return as_closed_path(q, name=f'robot {r}')


class _Timing(PathTiming):
    """A :class:`PathTiming` of paths already validated (no second validation)."""

    def __init__(self, paths, speeds):
        self.paths = list(paths)
        self._seg = [_segments(p) for p in self.paths]
        self.lengths = np.array([sg[3][-1] for sg in self._seg])
        self.pois = None
        self.set_speeds(speeds)


def team_zones(paths, safety_radii, *, min_gap=1e-6, tol=1e-9):
    """
    Compute the collision zones of a team, all robot pairs in one vectorised pass.

    The same sets as :func:`~.collision_zones.compute_collision_zones` (same exact
    segment-pair projections, the same merge of one robot's intervals and the same
    collision graph; zone numbers may differ), but the segment pairs of every pair of
    robots are tested together, which is what makes a recomputation every shaping step
    affordable (about 5x faster for five robots).

    Parameters
    ----------
    paths : sequence of (n_r, 2) array_like
        Closed polylines [m].
    safety_radii : float or (N,) array_like
        Radii [m], > 0.
    min_gap, tol : float
        As in ``compute_collision_zones``.

    Returns
    -------
    CollisionZones
        The team's intervals, zones and collision graph.

    Raises
    ------
    ValueError
        Degenerate path or a path wholly inside zones (Remark 5), naming the robot.

    """
    ps = [_closed(p, r) for r, p in enumerate(paths)]
    n = len(ps)
    rad = _team_radii(n, safety_radii)
    segs = [_segments(p) for p in ps]
    lengths = np.array([s[3][-1] for s in segs])
    owner = np.concatenate([np.full(len(p), r) for r, p in enumerate(ps)])
    A = np.concatenate([s[0] for s in segs])
    U = np.concatenate([s[1] for s in segs])
    la = np.concatenate([s[2] for s in segs])
    cum = np.concatenate([s[3][:-1] for s in segs])
    ia, ib = np.triu_indices(len(A), 1)
    keep = owner[ia] != owner[ib]
    ia, ib = ia[keep], ib[keep]
    R = rad[owner[ia]] + rad[owner[ib]] + tol
    # Cheap box rejection before the exact closest-point test.
    lo = np.minimum(A, A + la[:, None] * U)
    hi = np.maximum(A, A + la[:, None] * U)
    gap = np.maximum(lo[ia] - hi[ib], lo[ib] - hi[ia]).max(axis=1)
    near = gap <= R
    ia, ib, R = ia[near], ib[near], R[near]
    dist, ac, bc = _segment_pair_closest(A[ia], U[ia], la[ia], A[ib], U[ib], la[ib])
    hit = dist <= R
    ia, ib, R, ac, bc = ia[hit], ib[hit], R[hit], ac[hit], bc[hit]
    a_lo, a_hi = _line_capsule(A[ia], U[ia], A[ib], U[ib], la[ib], R)
    b_lo, b_hi = _line_capsule(A[ib], U[ib], A[ia], U[ia], la[ia], R)
    a_lo = cum[ia] + np.clip(np.minimum(a_lo, ac), 0.0, la[ia])
    a_hi = cum[ia] + np.clip(np.maximum(a_hi, ac), 0.0, la[ia])
    b_lo = cum[ib] + np.clip(np.minimum(b_lo, bc), 0.0, la[ib])
    b_hi = cum[ib] + np.clip(np.maximum(b_hi, bc), 0.0, la[ib])
    # Each hit contributes one interval to each side; label them per robot.
    side_r = np.concatenate([owner[ia], owner[ib]])
    side_lo = np.concatenate([a_lo, b_lo])
    side_hi = np.concatenate([a_hi, b_hi])
    side_lab = np.empty(side_r.size, dtype=int)
    starts, ends = [], []
    for r in range(n):
        m = side_r == r
        st, en, lab = _robot_intervals(r, side_lo[m], side_hi[m], lengths[r], min_gap)
        starts.append(st)
        ends.append(en)
        side_lab[m] = lab
    offs = np.concatenate([[0], np.cumsum([s.size for s in starts])])
    na = ia.size
    node_a = offs[owner[ia]] + side_lab[:na]
    node_b = offs[owner[ib]] + side_lab[na:]
    parent = np.arange(offs[-1])
    # Union-find by repeated pointer jumping over the edge list (vectorised).
    if na:
        while True:
            pa, pb = parent[node_a], parent[node_b]
            lo_ = np.minimum(pa, pb)
            new = parent.copy()
            np.minimum.at(new, pa, lo_)
            np.minimum.at(new, pb, lo_)
            new = new[new]
            if np.array_equal(new, parent):
                break
            parent = new
    roots = parent
    _, comp = np.unique(roots, return_inverse=True)
    ra, rb = owner[ia], owner[ib]
    ka, kb = side_lab[:na], side_lab[na:]
    swap = ra > rb
    e = np.stack([np.where(swap, rb, ra), np.where(swap, kb, ka),
                  np.where(swap, ra, rb), np.where(swap, ka, kb)], 1) if na else \
        np.zeros((0, 4), dtype=int)
    edges = np.unique(e, axis=0) if na else e
    return _team_zones_result(ps, lengths, rad, starts, ends, offs, comp, edges)


def team_phi_estimate(team):
    """Return the robots' mean estimate of ``phi`` at the points of interest, ``(m,)``."""
    ph = getattr(team, '_ph', None)
    if ph is None:
        ph = team.a_hat @ team.poi_basis.T
    return np.asarray(ph, dtype=float).mean(axis=0)


def arc_positions(waypoints, offsets, robot_pos, target):
    """
    Return each robot's arc position on its current segment and its off-path distance.

    The current segment of robot ``r`` runs from waypoint ``target_r - 1`` to
    ``target_r`` (``advance_along``'s convention). The arc position is the arc length
    (from waypoint 0) of the closest point of that segment to the robot; the off-path
    distance is the distance to that point.

    Parameters
    ----------
    waypoints : (n, 2) array_like
        All waypoints, robot after robot [m].
    offsets : (N + 1,) array_like of int
        Robot ``r`` owns ``waypoints[offsets[r]:offsets[r + 1]]``.
    robot_pos : (N, 2) array_like
        Robot positions [m].
    target : (N,) array_like of int
        Target waypoint of each robot (index within its path).

    Returns
    -------
    s : (N,) ndarray
        Arc positions [m], in ``[0, L_r]``.
    e : (N,) ndarray
        Off-path distances [m].
    lengths : (N,) ndarray
        Path lengths ``L_r`` [m].

    """
    w = np.asarray(waypoints, dtype=float)
    off = np.asarray(offsets, dtype=np.int64)
    p = np.asarray(robot_pos, dtype=float)
    t = np.asarray(target, dtype=np.int64)
    sizes = np.diff(off)
    start = off[:-1]
    nxt = np.arange(1, len(w) + 1)
    nxt[off[1:] - 1] = start
    seg = np.linalg.norm(w[nxt] - w, axis=1)
    c = np.concatenate([[0.0], np.cumsum(seg)])
    a_i = start + (t - 1) % sizes
    b_i = start + t % sizes
    A, B = w[a_i], w[b_i]
    ab = B - A
    l2 = np.einsum('ij,ij->i', ab, ab)
    lam = np.clip(np.einsum('ij,ij->i', p - A, ab) / np.maximum(l2, 1e-300), 0.0, 1.0)
    foot = A + lam[:, None] * ab
    e = np.linalg.norm(p - foot, axis=1)
    s = c[a_i] - c[start] + lam * seg[a_i]
    lengths = c[off[1:]] - c[start]
    return s, e, lengths


class _PatientArbiter(Arbiter):
    """An :class:`Arbiter` whose impatient robots always continue into a free zone."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.impatient = [False] * self.n

    def _decide(self, r, s, entry_x, exit_x, coverage):
        # Called only when the flag of s is lowered: continuing is safe and never closes
        # a cycle (Theorem 6); an impatient robot no longer waits for one still to come.
        if self.impatient[r]:
            return CONTINUE
        return super()._decide(r, s, entry_x, exit_x, coverage)


class ReshapingArbiter:
    """
    Zones, flags and stopping policy of a team whose paths reshape (see the module notes).

    Parameters
    ----------
    waypoints : (n, 2) array_like
        All waypoints, robot after robot [m].
    offsets : (N + 1,) array_like of int
        Robot ``r`` owns ``waypoints[offsets[r]:offsets[r + 1]]``.
    robot_pos : (N, 2) array_like
        Robot positions [m] (each on its current segment or within ``off_path``).
    target : (N,) array_like of int
        Target waypoint of each robot.
    segment_speed : (n,) array_like
        Speed on each segment [m/s] (entry ``offsets[r] + j`` is segment ``j``).
    safety_radii : float or (N,) array_like
        ``rho_safe_r`` [m], > 0.
    dt : float
        Control period [s], > 0.
    speed_bound : float or (N,) array_like
        ``vbar_r``, an upper bound of every segment speed of robot r [m/s].
    policy : str
        Stopping policy (``arbiter.POLICIES``).
    continue_cost : str
        Min-Time's rule (``arbiter.rank_min_time``).
    waypoint_step : float or (N,) array_like, optional
        Largest waypoint move per step of each robot's path [m] (default
        ``speed_bound * dt``); only sets the default ``off_path``.
    off_path : float or (N,) array_like, optional
        Off-path allowance ``E_r`` [m], >= 0 (default ``waypoint_step / 3``).
    patience_s : float, optional
        Seconds a robot waits for a robot still to come before it stops taking that
        option (default: the slowest lap, ``max_r L_r / v_min_r`` with ``v_min_r`` the
        smallest initial segment speed).
    pois : (m, 2) array_like, optional
        Points of interest (All-Time / Time-Window).
    footprint_radius : float or (N,) array_like, optional
        Footprint radii (All-Time / Time-Window).
    phi : (m,) array_like, optional
        Estimated production rates at the POIs (updatable in :meth:`flight_times`).
    c : (N,) array_like, optional
        Consumption rates.
    rounds : int
        Refusal rounds before every move of a step is stopped.
    t0 : float
        Start time [s].

    Raises
    ------
    ValueError
        Invalid radii, speeds or dt; a degenerate path or one lying wholly inside zones
        (naming the robot: ``robot r``); starts whose safety disks overlap or that share a
        zone (naming both robots); a robot farther than ``off_path`` from its segment.

    Attributes
    ----------
    zones : CollisionZones
        Zones of the current paths (inflated radii).
    holding : (N,) bool ndarray
        Robots held in the last step.
    stops : (N,) int ndarray
        Number of times each robot was stopped (held after moving).
    held_steps : (N,) int ndarray
        Consecutive steps each robot has been held.
    max_held_steps : int
        Longest wait so far [steps].
    refused : int
        Waypoint moves stopped in the last step; ``refused_total`` summed over the run.
    fallbacks : int
        Steps in which every move was stopped (last resort).
    zone_updates : int
        Number of zone recomputations of accepted paths.

    """

    def __init__(self, waypoints, offsets, robot_pos, target, segment_speed, *,
                 safety_radii, dt, speed_bound, policy='min_time', continue_cost='sum',
                 waypoint_step=None, off_path=None, patience_s=None, pois=None,
                 footprint_radius=None, phi=None, c=None, rounds=3, t0=0.0):
        self.offsets = np.asarray(offsets, dtype=np.int64).copy()
        n = len(self.offsets) - 1
        if n < 1 or np.any(np.diff(self.offsets) < 3):
            raise ValueError(f'offsets: need >= 1 robot with >= 3 waypoints each, got '
                             f'{self.offsets.tolist()}')
        self.n = n
        self.dt = float(dt)
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f'dt: must be finite and > 0, got {dt}')
        self.rho = self._per_robot(safety_radii, 'safety_radii', positive=True)
        self.vbar = self._per_robot(speed_bound, 'speed_bound', positive=True)
        step = self.vbar * self.dt if waypoint_step is None else self._per_robot(
            waypoint_step, 'waypoint_step')
        self.off_path = step / 3.0 if off_path is None else self._per_robot(
            off_path, 'off_path')
        if policy not in POLICIES:
            raise ValueError(f'policy: must be one of {POLICIES}, got {policy!r}')
        self.policy, self.continue_cost = policy, continue_cost
        self.rounds = int(rounds)
        self.request = self.vbar * self.dt
        a_max = float(self.request.max())
        # Gaps < g closed: a robot inside a zone never meets another entering edge in one
        # step (g >= a_r), and one stopped stop_gap before an edge is outside every zone.
        self.min_gap = 2.0 * a_max
        self.stop_gap = 0.5 * a_max
        self.rho_zone = self.rho + self.off_path
        self._coverage = policy in _COVERAGE_POLICIES
        if self._coverage:
            if pois is None or footprint_radius is None or phi is None or c is None:
                raise ValueError(f'policy {policy!r} needs pois, footprint_radius, phi and c')
            self.pois = np.asarray(pois, dtype=float).reshape(-1, 2)
            self.footprint = self._per_robot(footprint_radius, 'footprint_radius',
                                             positive=True)
            self.phi = np.asarray(phi, dtype=float).reshape(len(self.pois))
            self.c = self._per_robot(c, 'c', positive=True)
            self.tau = np.zeros((n, len(self.pois)))
            self._hist = deque([(float(t0), self.tau.copy())])
        w = np.array(waypoints, dtype=float)
        p = np.array(robot_pos, dtype=float)
        tg = np.array(target, dtype=np.int64)
        spd = np.array(segment_speed, dtype=float)
        self._check_speeds(spd)
        for r in range(n):
            for r2 in range(r + 1, n):
                d = float(np.linalg.norm(p[r] - p[r2]))
                lim = float(self.rho[r] + self.rho[r2])
                if d <= lim:
                    raise ValueError(
                        f'starts: robots {r} and {r2} overlap (distance {d:.4g} m <= '
                        f'{lim:.4g} m, the sum of their safety radii)')
        zones = self._zones_or_raise(w)
        s, e, lengths = arc_positions(w, self.offsets, p, tg)
        short = np.flatnonzero(lengths <= 4.0 * self.request)
        if short.size:
            r = int(short[0])
            raise ValueError(f'robot {r}: path length {lengths[r]:.4g} m is not more than four '
                             f'steps of flight ({4 * self.request[r]:.4g} m)')
        far = np.flatnonzero(e > self.off_path * (1 + 1e-9) + 1e-12)
        if far.size:
            r = int(far[0])
            raise ValueError(f'robot {r}: {e[r]:.4g} m from its current segment, more than '
                             f'the off-path allowance {self.off_path[r]:.4g} m')
        z = np.array([int(zones.zone_at(r, s[r])) for r in range(n)])
        for r in range(n):
            for r2 in range(r + 1, n):
                if z[r] >= 0 and z[r] == z[r2]:
                    raise ValueError(f'starts: robots {r} and {r2} both start inside '
                                     f'collision zone {z[r]} (the invariant needs one)')
        if patience_s is None:
            vmin = np.array([spd[a:b].min() for a, b in zip(self.offsets[:-1],
                                                            self.offsets[1:])])
            patience_s = float(np.max(lengths / vmin))
        self.patience_s = float(patience_s)
        self.t = float(t0)
        self.W, self.P, self.T = w, p, tg
        self.zones, self.s, self.e, self.lengths = zones, s, e, lengths
        self.zone_of_robot = z
        self.speeds = spd
        self.x = s.copy()
        self.holding = np.zeros(n, dtype=bool)
        self.stops = np.zeros(n, dtype=int)
        self.held_steps = np.zeros(n, dtype=int)
        self.hold_since = np.zeros(n, dtype=int)
        self._k = 0
        self.max_held_steps = 0
        self.refused = 0
        self._in_step = False
        self.refused_total = 0
        self.fallbacks = 0
        self.zone_updates = 0
        self._protected = []
        self._pending = None
        self.arbiter = None
        self._rebuild(carry=None)

    @classmethod
    def for_team(cls, team):
        """
        Build the arbiter of an ``engine.Team`` whose scenario has a ``collision`` section.

        The speed bound is ``persistent.v_max`` (the speed profiles stay below it) or the
        robots' fixed speeds; the largest waypoint move per step, hence the default
        off-path allowance, is ``waypoint_speed_ratio * speed bound * dt`` (the engine's
        cap) times ``shaping_every`` (a waypoint moves on every ``shaping_every``-th step,
        by that many steps' worth). All-Time / Time-Window use the persistent points of
        interest, footprints and consumption rates, and the robots' mean estimate of
        ``phi`` there.

        Parameters
        ----------
        team : engine.Team
            A team just constructed.

        Returns
        -------
        ReshapingArbiter

        Raises
        ------
        ConfigError
            A robot's path is degenerate or lies wholly inside zones
            (``robots[r].path``), two robots' starts overlap or share a zone
            (``robots[r].start``), or the policy needs points of interest that the
            scenario does not define (``collision.policy``).

        """
        sc = team.scenario
        cc = sc.collision
        pc = sc.persistent
        vbar = pc.v_max if pc is not None else sc.speeds
        kw = {}
        if cc.policy in _COVERAGE_POLICIES:
            if pc is None:
                raise ConfigError('collision.policy', cc.policy,
                                  'needs a persistent section (its points of interest)')
            kw = {'pois': pc.pois, 'footprint_radius': pc.rho, 'c': pc.c,
                  'phi': team_phi_estimate(team)}
        try:
            return cls(team.waypoints, team.offsets, team.robot_pos, team.target,
                       team.segment_speed, safety_radii=cc.safety_radius, dt=sc.dt,
                       speed_bound=vbar, policy=cc.policy, continue_cost=cc.continue_cost,
                       waypoint_step=sc.gains.waypoint_speed_ratio * vbar * sc.dt
                       * sc.shaping_every, **kw)
        except ValueError as exc:
            msg = str(exc)
            m = re.match(r'robot (\d+):', msg)
            if m:
                r = int(m.group(1))
                raise ConfigError(f'robots[{r}].path', f'robot {r}', msg) from exc
            m = re.match(r'starts: robots (\d+) and (\d+)', msg)
            if m:
                r, r2 = int(m.group(1)), int(m.group(2))
                raise ConfigError(f'robots[{r2}].start', int(sc.starts[r2]), msg) from exc
            raise ConfigError('collision', cc.policy, msg) from exc

    # -- helpers --------------------------------------------------------------------------
    def _per_robot(self, v, name, positive=False):
        a = np.broadcast_to(np.asarray(v, dtype=float), (self.n,)).copy()
        if not np.all(np.isfinite(a)) or np.any(a <= 0 if positive else a < 0):
            rel = '> 0' if positive else '>= 0'
            raise ValueError(f'{name}: must be finite and {rel}, got {a.tolist()}')
        return a

    def _split(self, w):
        return [w[a:b] for a, b in zip(self.offsets[:-1], self.offsets[1:])]

    def _check_speeds(self, spd):
        if spd.shape != (self.offsets[-1],) or not np.all(np.isfinite(spd)) or np.any(spd <= 0):
            raise ValueError(f'segment_speed: need {self.offsets[-1]} finite speeds > 0')
        for r, (a, b) in enumerate(zip(self.offsets[:-1], self.offsets[1:])):
            if spd[a:b].max() > self.vbar[r] * (1 + 1e-9):
                raise ValueError(
                    f'robot {r}: segment speed {spd[a:b].max():.4g} m/s exceeds the speed '
                    f'bound {self.vbar[r]:.4g} m/s the zones were sized for')

    def _zones_or_raise(self, w):
        return team_zones(self._split(w), self.rho_zone, min_gap=self.min_gap)

    def _timing(self, zones):
        speeds = []
        for r, (a, b) in enumerate(zip(self.offsets[:-1], self.offsets[1:])):
            spd = self.speeds[a:b]
            if len(zones.paths[r]) != b - a:
                # as_closed_path dropped the waypoints that start a zero-length segment.
                p = self.W[a:b]
                spd = spd[np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1) > 1e-12]
            speeds.append(spd)
        tm = _Timing(zones.paths, speeds)
        if self._coverage:
            tm.set_pois(self.pois, self.footprint)
        return tm

    def _segment_mask(self, r, a, b, w):
        """Return the waypoints (global) of robot r's segments meeting arc ``[a, b]``."""
        lo, hi = self.offsets[r], self.offsets[r + 1]
        p = w[lo:hi]
        seg = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        L = cum[-1]
        c0, c1 = cum[:-1], cum[1:]
        hit = (c0 <= b) & (c1 >= a) | (c0 + L <= b) & (c1 + L >= a) \
            | (c0 - L <= b) & (c1 - L >= a)
        j = np.flatnonzero(hit)
        out = np.zeros(len(w), dtype=bool)
        out[lo + j] = True
        out[lo + (j + 1) % (hi - lo)] = True
        return out

    def _zone_mask(self, zones, z, w):
        out = np.zeros(len(w), dtype=bool)
        for q in zones.robots_in_zone(z):
            for a, b in zones.share(q, z):
                out |= self._segment_mask(q, a, b, w)
        return out

    @staticmethod
    def _remaining(zones, r, s):
        """Return the arc distance from ``s`` to the exit of r's interval there."""
        k = int(zones.interval_at(r, s))
        if k < 0:
            return 0.0
        a, b = zones.starts[r][k], zones.ends[r][k]
        return float((b - a) - np.mod(s - a, zones.lengths[r]))

    # -- (a) shaping moves ----------------------------------------------------------------
    def _evaluate(self, wc, protected=()):
        """Check candidate waypoints against (I); return (ok, bad mask, state)."""
        n = self.n
        bad = np.zeros(len(wc), dtype=bool)
        try:
            zones = self._zones_or_raise(wc)
        except ValueError as exc:
            m = re.match(r'robot (\d+):', str(exc))
            if m is None:
                bad[:] = True
            else:
                r = int(m.group(1))
                bad[self.offsets[r]:self.offsets[r + 1]] = True
            return False, bad, None
        s, e, lengths = arc_positions(wc, self.offsets, self.P, self.T)
        ok = True
        sizes = np.diff(self.offsets)
        for r in np.flatnonzero(lengths <= 4.0 * self.request):
            # A path this short would let a robot lap it within a step or two.
            ok = False
            bad[self.offsets[r]:self.offsets[r + 1]] = True
        over = np.flatnonzero(e > self.off_path * (1 + 1e-9) + 1e-12)       # (c1)
        for r in over:
            ok = False
            bad[self.offsets[r] + (self.T[r] - 1) % sizes[r]] = True
            bad[self.offsets[r] + self.T[r] % sizes[r]] = True
        z = np.array([int(zones.zone_at(r, s[r])) for r in range(n)])
        occ = z[z >= 0]
        for zz in np.unique(occ[np.bincount(occ)[occ] > 1]) if occ.size else ():   # (c2)
            ok = False
            bad |= self._zone_mask(zones, int(zz), wc)
        for h, rem_old in protected:                                             # (c3)
            if z[h] >= 0 and self._remaining(zones, h, s[h]) > rem_old + 1e-9:
                ok = False
                bad |= self._zone_mask(zones, int(z[h]), wc)
        return ok, bad, (wc, zones, s, e, lengths, z)

    def filter_moves(self, waypoints, u, robot_pos, target, *, dt, project):
        """
        Stop the waypoint moves that would break the invariant (rule (a), module notes).

        Parameters
        ----------
        waypoints : (n, 2) array_like
            Current waypoints [m].
        u : (n, 2) array_like
            Candidate waypoint velocities [m/s]; not modified.
        robot_pos : (N, 2) array_like
            Current robot positions [m].
        target : (N,) array_like of int
            Current targets.
        dt : float
            Step [s].
        project : callable
            The map the caller applies to ``waypoints + dt * u`` (e.g. the region's
            projection); the checked paths are exactly ``project(waypoints + dt * u)``.

        Returns
        -------
        u : (n, 2) ndarray
            The admissible velocities (stopped rows zeroed).
        stopped : (n,) bool ndarray
            Waypoints whose move was refused.

        """
        self._sync(waypoints, robot_pos, target)
        u = np.array(u, dtype=float)
        moving = np.any(u != 0.0, axis=1)
        stopped = np.zeros(len(u), dtype=bool)
        self._pending = None
        # (c3) measured from the positions now, after the last flight.
        protected = [(h, self._remaining(self.zones, h, self.s[h])) for h in self._protected
                     if self.zone_of_robot[h] >= 0]
        for k in range(self.rounds + 2):
            wc = project(self.W + dt * u)
            if np.array_equal(wc, self.W):
                break
            ok, bad, state = self._evaluate(wc, protected)
            if ok:
                self._pending = state
                break
            stop = bad & moving
            if k >= self.rounds or not stop.any():
                stop = moving.copy()
            if not stop.any():
                # Every move is already stopped and the map still changes the paths.
                raise RuntimeError('project() moves waypoints that do not move; the '
                                   'unchanged paths cannot be kept')
            u[stop] = 0.0
            moving &= ~stop
            stopped |= stop
        if stopped.any() and not moving.any():
            self.fallbacks += 1
        # Calls before the same flight (a caller alternating with another check) add up.
        self.refused = (self.refused if self._in_step else 0) + int(stopped.sum())
        self._in_step = True
        self.refused_total += int(stopped.sum())
        return u, stopped

    def _sync(self, waypoints, robot_pos, target):
        """Adopt the caller's state; re-verify (I) when it differs from the known one."""
        w = np.asarray(waypoints, dtype=float)
        p = np.asarray(robot_pos, dtype=float)
        tg = np.asarray(target, dtype=np.int64)
        same_w = np.array_equal(w, self.W)
        if same_w and np.array_equal(p, self.P) and np.array_equal(tg, self.T):
            return
        if not same_w:
            if self._pending is not None and np.array_equal(w, self._pending[0]) \
                    and np.array_equal(p, self.P) and np.array_equal(tg, self.T):
                wc, zones, s, e, lengths, z = self._pending
            else:
                self.P, self.T = p.copy(), tg.copy()
                ok, _, state = self._evaluate(w.copy())
                if not ok:
                    raise RuntimeError('the paths were changed without filter_moves and '
                                       'break the one-robot-per-zone invariant')
                wc, zones, s, e, lengths, z = state
            self.W, self.zones, self.lengths = wc.copy(), zones, lengths
            self.P, self.T = p.copy(), tg.copy()
            self.s, self.e, self.zone_of_robot = s, e, z
            self.zone_updates += 1
            self._pending = None
            self._rebuild(carry=self.arbiter)
            return
        self._observe(p, tg)

    # -- (b) flight -----------------------------------------------------------------------
    def _rebuild(self, carry):
        """Build the arbiter on the current zones, carrying flags, queues and the graph."""
        tm = self._timing(self.zones)
        kw = {}
        if self._coverage:
            kw = {'phi': self.phi, 'c': self.c}
        arb = _PatientArbiter(self.zones, tm, self.policy, starts=self.s,
                              continue_cost=self.continue_cost, t0=self.t,
                              stop_gap=self.stop_gap, **kw)
        self.x = self.s.copy()
        if carry is not None:
            arb.waits_for = list(carry.waits_for)
            arb.stops = carry.stops
            arb.decisions = carry.decisions
            arb._seq = carry._seq
            freed = {}
            for r in range(self.n):
                w = carry.waiting[r]
                if w is None:
                    continue
                e_x, k = arb._next_entry(r, arb.x[r])
                if k < 0 or e_x - arb.x[r] > self.request[r]:
                    continue                      # no longer at an edge: free to go
                zone = arb._zn[r][k]
                # Keep its place in the queue of the zone its edge now opens.
                arb.waiting[r] = (zone, e_x, int(self.hold_since[r]))
                h = arb.flag[zone]
                if h >= 0:
                    # Occupied: it waits for the robot inside (an edge that would close a
                    # cycle is left out, as Algorithm 8 does; the holder is never held).
                    arb.waits_for[r] = -1 if creates_cycle(arb.waits_for, r, h) else h
                else:
                    freed.setdefault(zone, r)
            for zone, r in freed.items():
                # The zone is free now: present that to Algorithm 8 as a flag just lowered
                # (situation 2), so its queue is served in order before any new arrival.
                # The robot named as the one leaving is a waiter, which holds nothing.
                arb.flag[zone] = r
                arb.held[r][zone] = -math.inf
        arb.impatient = (self.held_steps * self.dt > self.patience_s).tolist()
        self.arbiter = arb

    def flight_times(self, waypoints, robot_pos, target, segment_speed, *, t, phi=None):
        """
        Run the arbiter for the coming flight and return each robot's flight time.

        Call after the accepted shaping move has been applied and before the robots fly
        (``advance_along`` with the returned per-robot times).

        Parameters
        ----------
        waypoints : (n, 2) array_like
            The paths the robots fly in this step (after the move) [m].
        robot_pos : (N, 2) array_like
            Positions before the flight [m].
        target : (N,) array_like of int
            Targets before the flight.
        segment_speed : (n,) array_like
            Segment speeds of this flight [m/s], ``<= speed_bound``.
        t : float
            Time at the start of the flight [s].
        phi : (m,) array_like, optional
            New estimated production rates at the POIs (All-Time / Time-Window).

        Returns
        -------
        (N,) ndarray
            Flight time of each robot [s]: ``dt`` if it may go, less if it is held.

        """
        spd = np.asarray(segment_speed, dtype=float)
        self._check_speeds(spd)
        self._sync(waypoints, robot_pos, target)
        if not self._in_step:
            self.refused = 0                      # no shaping move in this step
        self._in_step = False
        arb = self.arbiter
        if not np.array_equal(spd, self.speeds):
            self.speeds = spd.copy()
            arb.timing.set_speeds(self._timing(self.zones).speeds)
        coverage = None
        if self._coverage:
            if phi is not None:
                self.phi = np.asarray(phi, dtype=float).reshape(len(self.pois))
                arb.phi = self.phi
            coverage = self._window_coverage(float(t))
        arb.impatient = (self.held_steps * self.dt > self.patience_s).tolist()
        res = arb.step(float(t), self.request, progress=self.x, coverage=coverage)
        held = ~res.go
        for r in np.flatnonzero(res.go):
            arb.waits_for[r] = -1                 # a robot that goes waits for nobody
        self.hold_since = np.where(held & ~self.holding, self._k, self.hold_since)
        for r in np.flatnonzero(held):
            w = arb.waiting[r]
            if w is not None:
                # Queue order = when the hold began, whatever the zone is called now, so
                # the longest waiter is served first when the flag is lowered.
                arb.waiting[r] = (w[0], w[1], int(self.hold_since[r]))
        self._k += 1
        self.stops += held & ~self.holding
        self.held_steps = np.where(held, self.held_steps + 1, 0)
        self.max_held_steps = max(self.max_held_steps, int(self.held_steps.max()))
        self.holding = held
        # (c3) robots inside a zone that a held robot waits for: their exit may not recede.
        self._protected = sorted({int(arb.flag[arb.waiting[r][0]])
                                  for r in np.flatnonzero(held) if arb.waiting[r] is not None
                                  and arb.flag[arb.waiting[r][0]] >= 0})
        if self._coverage:
            self._accumulate(robot_pos, float(t))
        self.t = float(t) + self.dt
        return np.where(res.go, self.dt, np.minimum(self.dt, res.advance / self.vbar))

    def observe(self, robot_pos, target):
        """
        Take the positions after the flight and verify the invariant.

        Raises
        ------
        RuntimeError
            The motion broke an assumption: a robot moved backwards or farther than its
            request along its path, left the off-path allowance, or two robots are in one
            zone.

        """
        self._observe(np.asarray(robot_pos, dtype=float), np.asarray(target, dtype=np.int64))

    def _observe(self, p, tg):
        s, e, _ = arc_positions(self.W, self.offsets, p, tg)
        L = self.lengths
        d = np.mod(s - self.s, L)
        d = np.where(d > 0.5 * L, d - L, d)
        if np.any(d < -1e-9) or np.any(d > self.request * (1 + 1e-9) + 1e-12):
            r = int(np.argmax((d < -1e-9) | (d > self.request * (1 + 1e-9) + 1e-12)))
            raise RuntimeError(f'robot {r}: moved {d[r]:.4g} m along its path in one step '
                               f'(allowed 0 .. {self.request[r]:.4g} m)')
        if np.any(e > self.off_path * (1 + 1e-9) + 1e-12):
            r = int(np.argmax(e - self.off_path))
            raise RuntimeError(f'robot {r}: {e[r]:.4g} m off its path, more than the '
                               f'allowance {self.off_path[r]:.4g} m')
        z = np.array([int(self.zones.zone_at(r, s[r])) for r in range(self.n)])
        occ = z[z >= 0]
        if occ.size and np.bincount(occ).max() > 1:
            raise RuntimeError('two robots inside one collision zone after the flight')
        self.x = self.x + d
        self.s, self.e, self.P, self.T = s, e, p.copy(), tg.copy()
        self.zone_of_robot = z

    # -- coverage for All-Time / Time-Window ----------------------------------------------
    def _window_coverage(self, t):
        elapsed = t - self._hist[0][0] if self.policy == 'all_time' else None
        if self.policy == 'all_time':
            return self.tau, elapsed
        w = (1.0 if self.policy == 'time_window1' else 3.0) * float(
            np.max(self.arbiter.timing.periods))
        while len(self._hist) > 2 and self._hist[1][0] <= t - w:
            self._hist.popleft()
        t_old, c_old = self._hist[0]
        return self.tau - c_old, min(t - t_old, w)

    def _accumulate(self, robot_pos, t):
        p = np.asarray(robot_pos, dtype=float)
        d2 = ((p[:, None, :] - self.pois[None, :, :]) ** 2).sum(axis=2)
        self.tau = self.tau + self.dt * (d2 <= (self.footprint ** 2)[:, None])
        self._hist.append((t + self.dt, self.tau.copy()))


@dataclass(frozen=True)
class ReshapingRun:
    """
    Result of one randomized run of reshaping paths under :class:`ReshapingArbiter`.

    Attributes
    ----------
    steps : int
        Steps simulated.
    collisions : int
        Steps after which some pair of safety disks overlapped (from the positions).
    min_separation : float
        ``min_t min_{r<r'} |x_r - x_r'| - rho_r - rho_r'`` over all samples [m].
    max_held_steps : int
        Longest wait of any robot [steps].
    patience_steps : int
        The arbiter's patience in steps (policy waits end after it).
    laps : (N,) ndarray
        Laps completed by each robot.
    stops, refused_total, fallbacks, zone_updates : int
        Counters of the arbiter (stops summed over robots).
    trace : (steps + 1, N, 2) ndarray or None
        Every robot's position at every step (``trace=True``).
    paths : tuple of (n_r, 2) ndarray
        Initial paths.
    safety_radii : (N,) ndarray
        ``rho_safe_r`` [m].

    """

    steps: int
    collisions: int
    min_separation: float
    max_held_steps: int
    patience_steps: int
    laps: np.ndarray
    stops: int
    refused_total: int
    fallbacks: int
    zone_updates: int
    trace: np.ndarray
    paths: tuple
    safety_radii: np.ndarray


def _separation(pos, rho):
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=2) - rho[:, None] - rho[None]
    iu = np.triu_indices(len(pos), 1)
    return float(d[iu].min())


def random_team(rng, n_robots, n_waypoints):
    """
    Return closed paths in the unit square that cross their neighbours.

    Jittered ellipses whose centres lie on a ring around the square's centre, so that
    neighbouring paths cross (fig. 6-5's kind of team) without a path lying inside the
    others.

    Parameters
    ----------
    rng : numpy.random.Generator
        Random source.
    n_robots : int
        Number of paths.
    n_waypoints : int
        Waypoints per path.

    Returns
    -------
    list of (n_waypoints, 2) ndarray

    """
    paths = []
    phase = rng.uniform(0, 2 * np.pi)
    ring = 0.2 + 0.05 * rng.uniform()
    for k in range(n_robots):
        ang = phase + 2 * np.pi * k / n_robots + rng.uniform(-0.2, 0.2)
        c = 0.5 + ring * np.array([np.cos(ang), np.sin(ang)])
        a, b = rng.uniform(0.12, 0.2, 2)
        rot = rng.uniform(0, np.pi)
        sign = rng.choice([-1.0, 1.0])
        th = sign * 2 * np.pi * (np.arange(n_waypoints) / n_waypoints + rng.uniform())
        q = np.stack([a * np.cos(th), b * np.sin(th)], 1)
        q *= 1 + 0.05 * rng.uniform(-1, 1, (n_waypoints, 1))
        R = np.array([[np.cos(rot), -np.sin(rot)], [np.sin(rot), np.cos(rot)]])
        paths.append(np.clip(c + q @ R.T, 0.02, 0.98))
    return paths


def reshaping_run(seed, *, n_robots=None, n_waypoints=None, steps=400, dt=0.01,
                  v_range=(0.5, 1.5), safety_radius=None, waypoint_speed_ratio=0.9,
                  policy='min_time', profile_every=25, trace=False):
    """
    Simulate robots on randomly reshaping crossing paths with collision avoidance.

    The motion is the engine's (``paths.advance_along`` with the per-robot flight times
    of :meth:`ReshapingArbiter.flight_times`). Every waypoint moves by a random smooth
    velocity (a drift of the whole path towards and away from the square's centre plus
    per-waypoint oscillations, both of bounded excursion), capped below
    ``waypoint_speed_ratio`` times its robot's current speed and clipped to the unit
    square, then filtered by
    :meth:`ReshapingArbiter.filter_moves`. Segment speeds are redrawn in ``v_range`` every
    ``profile_every`` steps (as a speed-profile update would). Separation is measured from
    the positions.

    Parameters
    ----------
    seed : int
        Seed of ``numpy.random.default_rng``; the run is a function of it.
    n_robots : int, optional
        Robots (default: drawn in 2..5).
    n_waypoints : int, optional
        Waypoints per path (default: drawn in 12..28).
    steps : int
        Steps to simulate.
    dt : float
        Step [s].
    v_range : (float, float)
        Segment speed range [m/s].
    safety_radius : float, optional
        ``rho_safe`` of every robot [m] (default: drawn in 0.02..0.05).
    waypoint_speed_ratio : float
        Waypoint speed cap relative to the robot's current speed.
    policy : str
        Stopping policy.
    profile_every : int
        Steps between speed redraws.
    trace : bool
        Keep every position.

    Returns
    -------
    ReshapingRun

    """
    from ..paths import advance_along

    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 6)) if n_robots is None else int(n_robots)
    nw = int(rng.integers(12, 29)) if n_waypoints is None else int(n_waypoints)
    rho = float(rng.uniform(0.02, 0.05)) if safety_radius is None else float(safety_radius)
    radii = np.full(n, rho)
    vlo, vhi = v_range
    for _ in range(200):
        paths = random_team(rng, n, nw)
        w = np.concatenate(paths)
        offsets = np.arange(n + 1) * nw
        speed = rng.uniform(vlo, vhi, len(w))
        starts = rng.integers(0, nw, n)
        pos = w[offsets[:-1] + starts].copy()
        target = (starts + 1) % nw
        try:
            arb = ReshapingArbiter(w, offsets, pos, target, speed, safety_radii=radii, dt=dt,
                                   speed_bound=vhi, waypoint_step=waypoint_speed_ratio * vhi * dt,
                                   policy=policy)
            break
        except ValueError:
            continue
    else:
        raise RuntimeError(f'seed {seed}: no admissible random team in 200 draws')
    initial = tuple(p.copy() for p in paths)
    reached = np.zeros(n, dtype=np.int64)
    robot_of = np.repeat(np.arange(n), nw)
    # Smooth random waypoint velocities: drift of each path and oscillating deformation.
    to_c = 0.5 - w.reshape(n, nw, 2).mean(axis=1)
    to_c /= np.maximum(np.linalg.norm(to_c, axis=1, keepdims=True), 1e-9)
    drift_w = rng.uniform(1.0, 3.0, n)
    drift_ph = rng.uniform(0, 2 * np.pi, n)
    drift_a = rng.uniform(0.05, 0.2, n)
    osc_w = rng.uniform(2.0, 6.0, (len(w), 2))
    osc_ph = rng.uniform(0, 2 * np.pi, (len(w), 2))
    osc_a = rng.uniform(0.0, 0.15, n)[robot_of]
    out = [pos.copy()] if trace else None
    min_sep = _separation(pos, radii)
    collisions = 0
    t = 0.0
    for k in range(steps):
        if k and k % profile_every == 0:
            speed = rng.uniform(vlo, vhi, len(w))
        cur = speed[offsets[:-1] + (target - 1) % nw]
        # Bounded excursions: the drift moves a path at most drift_a / drift_w towards the
        # centre and back, each waypoint oscillates by at most osc_a / osc_w.
        drift = ((drift_a * np.cos(drift_w * t + drift_ph))[:, None] * to_c)[robot_of]
        u = drift + osc_a[:, None] * np.sin(osc_w * t + osc_ph)
        cap = waypoint_speed_ratio * cur[robot_of]
        sp = np.linalg.norm(u, axis=1)
        u *= np.minimum(1.0, cap / np.maximum(sp, 1e-300))[:, None]
        u, _ = arb.filter_moves(w, u, pos, target, dt=dt,
                                project=lambda q: np.clip(q, 0.0, 1.0))
        w = np.clip(w + dt * u, 0.0, 1.0)
        fly = arb.flight_times(w, pos, target, speed, t=t)
        pos, target, reached = advance_along(pos, target, reached, w, offsets, speed, fly)
        arb.observe(pos, target)
        t += dt
        sep = _separation(pos, radii)
        min_sep = min(min_sep, sep)
        collisions += sep <= 0.0
        if trace:
            out.append(pos.copy())
    return ReshapingRun(
        steps=steps, collisions=int(collisions), min_separation=min_sep,
        max_held_steps=arb.max_held_steps,
        patience_steps=int(math.ceil(arb.patience_s / dt)), laps=reached // nw,
        stops=int(arb.stops.sum()),
        refused_total=arb.refused_total, fallbacks=arb.fallbacks,
        zone_updates=arb.zone_updates, trace=np.array(out) if trace else None,
        paths=initial, safety_radii=radii)
