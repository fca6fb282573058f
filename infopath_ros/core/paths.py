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
Closed paths: generators, arc length, and a robot's traversal of its path.

A path is a closed polyline of ``n >= 3`` waypoints ``(n, 2)`` [m, ENU]; segment ``j``
runs from waypoint ``j`` to ``j + 1`` (indices wrap, SPEC notation).
"""

import numpy as np

from .errors import ConfigError


def zigzag(n, box, *, rows, axis='x', key='path.zigzag'):
    """
    Return the thesis's snake-like ("zig-zag") closed initial path.

    The path sweeps ``rows`` parallel passes across ``box`` along ``axis``, alternating
    direction, then closes with a straight return leg along the box's edge back to the
    start (figs. 2-4, 4-5); with an odd ``rows`` the return leg retraces the first pass
    (use an even ``rows`` for a path without overlap). The ``n`` waypoints are spaced
    evenly in arc length along that polyline, starting at its first corner, so the path
    keeps its shape whatever ``n`` is (corners between two waypoints are cut).

    Parameters
    ----------
    n : int
        Number of waypoints (>= 3).
    box : (2, 2) array_like
        ``[[xmin, ymin], [xmax, ymax]]`` the part of the region this robot sweeps [m].
    rows : int
        Number of passes (>= 2).
    axis : {'x', 'y'}
        Direction of the passes.

    Returns
    -------
    (n, 2) ndarray

    """
    n = _int_at_least(n, 3, f'{key}.n')
    rows = _int_at_least(rows, 2, f'{key}.rows')
    b = np.asarray(box, dtype=float)
    if b.shape != (2, 2) or not np.all(np.isfinite(b)) or np.any(b[1] <= b[0]):
        raise ConfigError(f'{key}.box', box,
                          'must be [[xmin, ymin], [xmax, ymax]] with min < max')
    if axis not in ('x', 'y'):
        raise ConfigError(f'{key}.axis', axis, "must be 'x' or 'y'")
    (x0, y0), (x1, y1) = b
    if axis == 'y':
        x0, y0, x1, y1 = y0, x0, y1, x1
    levels = np.linspace(y0, y1, rows)
    corners = []
    for k, y in enumerate(levels):
        xs = (x0, x1) if k % 2 == 0 else (x1, x0)
        corners += [(xs[0], y), (xs[1], y)]
    # An even number of passes ends on the start side and the return leg runs straight
    # down that edge. An odd number ends on the far side: the return leg runs down the far
    # edge and back along the first pass, which it then retraces.
    if rows % 2 == 1:
        corners.append((x1, y0))
    corners = np.array(corners, dtype=float)
    if axis == 'y':
        corners = corners[:, ::-1]
    return resample_closed(corners, n)


def resample_closed(corners, n):
    """
    Place ``n`` points evenly in arc length along the closed polyline ``corners``.

    Parameters
    ----------
    corners : (k, 2) array_like
        Polyline corners; the last joins back to the first.
    n : int
        Number of points.

    Returns
    -------
    (n, 2) ndarray
        The first point is ``corners[0]``.

    """
    c = np.asarray(corners, dtype=float)
    seg = np.roll(c, -1, axis=0) - c
    length = np.linalg.norm(seg, axis=1)
    keep = length > 0
    c, seg, length = c[keep], seg[keep], length[keep]
    cum = np.concatenate([[0.0], np.cumsum(length)])
    s = np.arange(n) * cum[-1] / n
    j = np.clip(np.searchsorted(cum, s, side='right') - 1, 0, len(length) - 1)
    return c[j] + ((s - cum[j]) / length[j])[:, None] * seg[j]


def validate_path(points, *, key='path'):
    """
    Return ``points`` as a float ``(n, 2)`` array after checking it is a usable closed path.

    Raises
    ------
    ConfigError
        Fewer than 3 waypoints, non-finite values, or a path of (near) zero length.

    """
    try:
        p = np.array(points, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(key, points, 'must be a list of [x, y]') from exc
    if p.ndim != 2 or p.shape[1] != 2:
        raise ConfigError(key, points, 'must be a list of [x, y]')
    if len(p) < 3:
        raise ConfigError(key, len(p), 'a closed path needs at least 3 waypoints')
    if not np.all(np.isfinite(p)):
        raise ConfigError(key, points, 'waypoints must be finite')
    if path_length(p) <= 1e-9:
        raise ConfigError(key, points, 'the path has zero length')
    return p


def path_length(points):
    """Return the length of the closed polyline ``points`` [m]."""
    p = np.asarray(points, dtype=float)
    return float(np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1).sum())


def advance_along(robot_pos, target, travelled, waypoints, offsets, segment_speed, dt):
    """
    Fly every robot for ``dt`` along its closed path (Algorithm 1, layer 1).

    Robot ``r`` flies in a straight line towards its target waypoint ``t`` at the speed
    of the segment it is on (segment ``t - 1``, from waypoint ``t - 1`` to ``t``: the speed
    profile is piecewise constant per segment); on reaching the waypoint it heads for the
    next one with the time left over, at that segment's speed, so a step never stops
    short at a waypoint. Waypoints may move between calls: the robot always flies towards
    the target's current position, which is why the waypoints must not outrun it (SPEC
    §8; the engine caps waypoint speed below the robot's).

    Parameters
    ----------
    robot_pos : (N, 2) ndarray
        Robot positions [m]; not modified.
    target : (N,) int ndarray
        Index (within its own path) of the waypoint each robot heads for.
    travelled : (N,) ndarray
        Number of waypoints reached so far by each robot (counts laps).
    waypoints : (n_total, 2) ndarray
        All waypoints, robot after robot.
    offsets : (N + 1,) int ndarray
        Robot ``r`` owns ``waypoints[offsets[r]:offsets[r + 1]]``.
    segment_speed : (n_total,) ndarray
        Speed on each segment [m/s], ``> 0``; entry ``offsets[r] + j`` is segment ``j``
        of robot ``r``.
    dt : float or (N,) ndarray
        Flight time of this step [s] (0 for a robot that holds).

    Returns
    -------
    pos, target, travelled : ndarray
        New positions, targets and waypoint counts.

    """
    pos = np.array(robot_pos, dtype=float)
    tgt = np.array(target, dtype=np.int64)
    done = np.array(travelled, dtype=np.int64)
    left = np.broadcast_to(np.asarray(dt, dtype=float), (len(pos),)).copy()
    sizes = np.diff(offsets)
    start = offsets[:-1]
    # A robot reaches at most a whole lap of waypoints in one step, plus one.
    for _ in range(int(sizes.max()) + 1):
        goal = waypoints[start + tgt]
        gap = goal - pos
        dist = np.sqrt((gap ** 2).sum(axis=1))
        speed = segment_speed[start + (tgt - 1) % sizes]
        need = dist / speed
        active = left > 0
        reach = active & (need <= left)
        move = active & ~reach
        if move.any():
            pos[move] += gap[move] * (left[move] / need[move])[:, None]
            left[move] = 0.0
        if not reach.any():
            break
        pos[reach] = goal[reach]
        left[reach] -= need[reach]
        tgt[reach] = (tgt[reach] + 1) % sizes[reach]
        done[reach] += 1
    return pos, tgt, done


def steps_before_reaching(pos, target, path, count, top_speed, dt):
    """
    Return a number of steps before which a robot cannot have reached ``count`` waypoints.

    The robot at ``pos`` heads for waypoint ``target`` of its closed ``path`` and then
    along it (:func:`advance_along`), at most ``top_speed`` on every segment and for at
    most ``dt`` a step (an arbiter's grant is never more), so it flies at most
    ``top_speed dt`` a step. Its ``count``-th waypoint from now is
    ``d = |path[target] - pos| + sum_{i=1}^{count-1} |path[target+i] - path[target+i-1]|``
    away along the path, so it needs at least ``d / (top_speed dt)`` steps; one step and
    a relative 1e-9 less allow for the round-off of the flight's sums. 0 for
    ``count <= 0``.

    Parameters
    ----------
    pos : (2,) array_like
        The robot's position [m].
    target : int
        The waypoint it heads for.
    path : (n, 2) ndarray
        Its closed path [m] (fixed while it flies: the learning phase).
    count : int
        Waypoints to reach.
    top_speed : float
        The fastest it flies any segment [m/s], ``> 0``.
    dt : float
        The step [s].

    Returns
    -------
    int

    """
    if count <= 0:
        return 0
    path = np.asarray(path, dtype=float)
    n = len(path)
    # seg[i] = |path[i] - path[i - 1]|, the segment that ends at waypoint i.
    seg = np.sqrt(((path - np.roll(path, 1, axis=0)) ** 2).sum(axis=1))
    laps, rest = divmod(int(count) - 1, n)
    ahead = seg[(int(target) + np.arange(1, rest + 1)) % n].sum() + laps * seg.sum()
    d = float(np.hypot(*(path[int(target)] - np.asarray(pos, dtype=float)))) + ahead
    return max(int(np.floor(d / (top_speed * dt) * (1.0 - 1e-9))) - 1, 0)


def trailing_mean_offset_bound(v_max, dt, steps):
    """
    Return how far a trailing mean of a robot's positions can be from it: ``v_max dt N / 2``.

    The mean of the positions at the ``N + 1`` times ``t - j dt``, ``j = 0 .. N`` (the
    follower's ``smooth_steps`` N) is within ``mean_j |x(t - j dt) - x(t)| <= v_max dt
    mean_j j = v_max dt N / 2`` of ``x(t)``, whatever the path, holds and speeds, since
    the robot never flies faster than ``v_max``; a robot flying straight at ``v_max``
    reaches it.
    """
    return v_max * dt * steps / 2.0


def _int_at_least(v, lo, key):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        raise ConfigError(key, v, 'must be an integer')
    if v < lo:
        raise ConfigError(key, v, f'must be >= {lo}')
    return int(v)
