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
``infopath report BAG --out DIR``: thesis-style figures and a summary.json from a bag.

Reads a bag of ``infopath launch ... --record`` (topic contract: docs/graph.md,
"Topics") with :class:`infopath_ros.bag.mcap_io.BagReader` (mcap_ros2 decodes the messages from
the bag's own schemas), reads its clouds with :func:`infopath_ros.ros.conversions.cloud_from_msg`
(the nodes' reader: a NaN/inf value or a bad layout is an error naming the topic) and
draws with :mod:`infopath_ros.sim.figures`, each figure only if its topics are in the bag
(else the summary's ``skipped`` names the figure and why):

* ``paths.png``: every robot's closed path (``robot<r>/waypoints``) at up to six snapshot
  times spread evenly over the bag, with its mocap track (``robot<r>/mocap/pose``);
* ``estimates.png``: the estimate error of every robot, ``||a_hat_r - a|| / ||a||``
  (relative L2 over the basis; absolute if ``a = 0``), against the true parameters of
  ``field_truth`` (published once by the environment in simulation), and the consensus
  error ``sum_r sum_{r' != r} ||a_hat_r - a_hat_r'||`` (SPEC §5 with unit weights
  ``l_rr' = 1``: the simulator's ``consensus_error`` when ``D_max`` is infinite and
  ``l_const = 1``, as in ch. 7), per step (stamps of ``robot<r>/estimate``). Without
  ``field_truth`` (hardware) only the consensus error is drawn and the summary says so;
* ``lyapunov.png``: V of the team (SPEC §5, (4.19)), the sum of the robots' shares
  ``robot<r>/lyapunov`` at the steps every robot published one (the path controllers
  publish them on the shaping steps that move the waypoints), each robot's share, and
  H (4.2) below. The summary reports whether V never rose over those steps: its largest
  relative rise ``max_k (V_{k+1} - V_k) / |V_k|`` (0 if it never rose) and
  ``V_non_increasing`` (that rise at most ``V_RISE_TOL``, floating-point round-off);
* ``margins.png``: estimated margins ``margins`` (S_hat_r, 5.2) and the true margin
  ``margin_true`` (5.1); the sentinel 1e300 (no profile yet) is drawn as a gap;
* ``accumulation.png``: mean and max of Z over the points of interest (6.1);
* ``stops.png``: robots held per step (``robot<r>/grant`` with ``flight_s`` < dt: stopped or
  held by the collision arbiter), the most robots inside one collision zone per step
  (:func:`zone_occupancy`: the arbiter's zones and its positions; the arbiter keeps it
  at most 1) and, with mocap poses, the closest approach between two robots (what the
  mission node compares with the safety distance).

Every time axis is mission time: the lock-step time ``t_k`` of the header stamps.
``margins`` and ``margin_true`` have no header: they are placed at the step of the speed
profiles they were computed from (:func:`margin_times`).
matplotlib is imported only when drawing (Agg backend).
"""

import json
import os

import numpy as np

from ..core.collision.reshaping_zones import arc_positions
from ..ros import conversions as cv

#: Margin values at or above this are the "no margin yet" sentinel (1e300), not numbers.
_SENTINEL = 1e299
#: Snapshots drawn in paths.png.
_SNAPSHOTS = 6
#: Relative rises of V up to this count as non-increasing (round-off of sums of ~1e5 terms).
V_RISE_TOL = 1e-9
#: Label of every time axis of the report.
MISSION_TIME = 'mission time t_k [s] (header stamps)'
#: A zone point further than this from a robot's path is not on it [m].
_ON_PATH_M = 1e-6
#: Slack of an interval's ends [m] (the arc lengths are rebuilt from the zone points).
_EDGE_M = 1e-9


def _stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def load_bag(path):
    """
    Return the series a report needs from a bag, keyed by topic.

    Returns
    -------
    dict
        ``topics`` ({name: {type, count}}), ``duration_s``, ``series``: {topic: list of
        (t_s, value)} where value is a dict of arrays (clouds, read by
        :func:`~infopath_ros.ros.conversions.cloud_from_msg`), an (3,) position (poses), a
        float (Float64) or an array (Float64MultiArray); ``t_s`` is the header stamp of a
        stamped message and the log time since the bag's first message of the others
        (``std_msgs``); a held message (``ros.lockstep``: a cloud with a ``hold`` column,
        published only when it changes on a multi-rate schedule) is in it once for each
        step it holds for (:func:`unhold`), so every stream has every step; and
        ``logged``: {topic: list of (stamp_s, log_s)} of the stamped topics (the log time
        since the bag's first message).

    Raises
    ------
    ValueError
        A cloud that :func:`~infopath_ros.ros.conversions.cloud_from_msg` refuses, naming the
        topic.

    """
    from infopath_ros.bag.mcap_io import BagReader

    reader = BagReader(path)
    topics = {n: {'type': t.type, 'count': t.message_count} for n, t in reader.topics.items()}
    series, logged = {}, {}
    t0 = t1 = None
    wanted = [n for n in topics if n.rsplit('/', 1)[-1] in
              ('waypoints', 'estimate', 'accumulation', 'grant', 'zones', 'margins',
               'margin_true', 'lyapunov', 'field_truth', 'progress', 'speed_profile')
              or n.endswith('/mocap/pose')]
    for topic, typ, msg, lt in reader.decoded(wanted or None):
        t0 = lt if t0 is None else min(t0, lt)
        t1 = lt if t1 is None else max(t1, lt)
        if typ == 'sensor_msgs/msg/PointCloud2':
            value, t = cv.cloud_from_msg(msg, frame_id=None, field=topic), _stamp(msg)
        elif typ == 'geometry_msgs/msg/PoseStamped':
            p = msg.pose.position
            value, t = np.array([p.x, p.y, p.z]), _stamp(msg)
        elif typ == 'std_msgs/msg/Float64':
            value, t = float(msg.data), lt
        elif typ == 'std_msgs/msg/Float64MultiArray':
            value, t = np.asarray(msg.data, dtype=float), lt
        else:
            continue
        series.setdefault(topic, []).append((t, value))
        if not typ.startswith('std_msgs'):
            logged.setdefault(topic, []).append((t, lt))
    dt = None
    for topic, items in series.items():
        if any(isinstance(v, dict) and 'hold' in v for _, v in items):
            dt = _dt(series) if dt is None else dt
            series[topic] = unhold(items, dt)
    if t0 is not None:
        for topic in series:
            if topics[topic]['type'].startswith('std_msgs'):
                series[topic] = [((t - t0) * 1e-9, v) for t, v in series[topic]]
        logged = {k: [(t, (lt - t0) * 1e-9) for t, lt in v] for k, v in logged.items()}
    meta = reader.metadata or {}
    dur = meta.get('duration', {}).get('nanoseconds') if isinstance(meta, dict) else None
    duration = dur * 1e-9 if dur is not None else (0.0 if t0 is None else (t1 - t0) * 1e-9)
    return {'topics': topics, 'duration_s': float(duration), 'series': series,
            'logged': logged}


def _newest_before(log_s, when, stamps):
    """Return for each of ``log_s`` the newest of ``stamps`` logged (``when``) by then."""
    log_s = np.asarray(log_s, dtype=float)
    when, stamps = np.asarray(when, dtype=float), np.asarray(stamps, dtype=float)
    if not stamps.size:
        return np.full(log_s.shape, np.nan)
    order = np.argsort(when, kind='stable')
    newest = np.maximum.accumulate(stamps[order])
    i = np.searchsorted(when[order], log_s, side='right') - 1
    return np.where(i >= 0, newest[np.maximum(i, 0)], np.nan)


def margin_times(margins, margin_true, profiles, logged):
    """
    Return the mission times of the ``margins`` and ``margin_true`` messages (no header).

    The mission publishes ``margins`` of step k, the robots' S_hat_r of their
    ``robot<r>/speed_profile`` of step k verbatim, when the last of those profiles
    arrives, steps in increasing order; it may lag the profiles by seconds of log time,
    so a log time does not tell the step. Each ``margins`` message is the step, after the
    previous message's, whose profiles' ``S_hat`` it equals exactly. ``margin_true`` (5.1)
    is published in the same callback as the ``margins`` of its step: it gets the step of
    the ``margins`` message nearest to it in log time (in ``bags/ch7_sample`` they are
    logged 40 us apart, while the recorder's order of the two topics is not the
    publisher's). A ``margins`` message that matches no step (a bag without speed
    profiles) gets the newest stamp of any stamped topic logged by then.

    Parameters
    ----------
    margins, margin_true : list of (log_s, value)
        The topics as :func:`load_bag` returns them (log time since the bag's start).
    profiles : dict
        ``{r: [(t_s, cloud with 'S_hat')]}``.
    logged : dict
        ``load_bag(...)['logged']``.

    Returns
    -------
    t_margins, t_true : ndarray
        Mission times [s] (NaN: before any stamped message).

    """
    by = [{round(t, 6): float(v['S_hat'][0]) for t, v in items} for items in profiles.values()]
    steps = sorted(set.intersection(*(set(d) for d in by))) if by else []
    table = np.array([[d[k] for d in by] for k in steps]).reshape(len(steps), len(by))
    pairs = [p for v in logged.values() for p in v]
    fallback = _newest_before([t for t, _ in margins], [p[1] for p in pairs],
                              [p[0] for p in pairs])
    out, j = [], 0
    for (_, v), guess in zip(margins, fallback):
        v = np.asarray(v, dtype=float)
        hit = np.flatnonzero((table[j:] == v).all(axis=1)) if v.shape == table.shape[1:] \
            else []
        if len(hit):
            j += int(hit[0])
            out.append(steps[j])
            j += 1
        else:
            out.append(guess)
    t_m = np.array(out, dtype=float)
    lm = np.array([t for t, _ in margins], dtype=float)
    lt = np.array([t for t, _ in margin_true], dtype=float)
    if not lm.size:
        return t_m, np.full(lt.shape, np.nan)
    i = np.clip(np.searchsorted(lm, lt), 1, max(len(lm) - 1, 1))
    nearest = np.where(np.abs(lm[i - 1] - lt) <= np.abs(lm[np.minimum(i, len(lm) - 1)] - lt),
                       i - 1, np.minimum(i, len(lm) - 1))
    return t_m, t_m[nearest]


def _robots(series, leaf):
    """Return ``{r: sorted list of (t, value)}`` of the topics ``[ns/]robot<r>/<leaf>``."""
    out = {}
    for topic, items in series.items():
        parts = topic.strip('/').split('/')
        for i, p in enumerate(parts):
            if p.startswith('robot') and p[5:].isdigit() and '/'.join(parts[i + 1:]) == leaf:
                out[int(p[5:])] = sorted(items, key=lambda x: x[0])
    return dict(sorted(out.items()))


def _team(series, leaf):
    for topic, items in series.items():
        if topic.rsplit('/', 1)[-1] == leaf and 'robot' not in topic:
            return sorted(items, key=lambda x: x[0])
    return None


def _by_step(items, column):
    """Return ``{rounded stamp: value of column}`` of one robot's cloud series."""
    return {round(t, 6): v[column] for t, v in items}


def _common(series):
    """Return the stamps every robot's series has, sorted, and the per-robot dicts."""
    dicts = list(series)
    common = sorted(set.intersection(*(set(d) for d in dicts))) if dicts else []
    return common, dicts


def estimate_series(estimates, truth=None):
    """
    Return ``(t, spread, consensus, error)`` over the steps every robot published.

    Parameters
    ----------
    estimates : dict
        ``{r: [(t_s, cloud with 'a_hat')]}`` (``robot<r>/estimate``).
    truth : (m,) array_like, optional
        The true parameters ``a`` (``field_truth``), in the estimates' basis order.

    Returns
    -------
    t : (steps,) ndarray
        Stamps [s].
    spread : (steps,) ndarray
        ``max_r max_i |a_hat_r,i - mean_r a_hat_r,i|``.
    consensus : (steps,) ndarray
        ``sum_r sum_{r' != r} ||a_hat_r - a_hat_r'||`` (SPEC §5 with ``l_rr' = 1``).
    error : (steps, robots) ndarray or None
        ``||a_hat_r - a|| / ||a||`` (``||a_hat_r - a||`` if ``a = 0``); None without truth.

    Raises
    ------
    ValueError
        ``truth`` does not have one entry per basis function of the estimates.

    """
    common, dicts = _common(_by_step(items, 'a_hat') for items in estimates.values())
    if not common:
        return np.array([]), np.array([]), np.array([]), None
    a = np.array([[d[t] for d in dicts] for t in common])  # (steps, robots, m)
    spread = np.abs(a - a.mean(axis=1, keepdims=True)).max(axis=(1, 2))
    consensus = np.linalg.norm(a[:, :, None, :] - a[:, None, :, :], axis=3).sum(axis=(1, 2))
    error = None
    if truth is not None:
        a_true = np.asarray(truth, dtype=float)
        if a_true.shape != a.shape[2:]:
            raise ValueError(f'field_truth: expected {a.shape[2]} parameters like the '
                             f'estimates, got {a_true.size}')
        norm = float(np.linalg.norm(a_true))
        error = np.linalg.norm(a - a_true, axis=2) / (norm if norm > 0 else 1.0)
    return np.array(common), spread, consensus, error


def lyapunov_series(shares):
    """
    Return ``(t, V, H, V_r)``: the team's V and H and every robot's share of V.

    Parameters
    ----------
    shares : dict
        ``{r: [(t_s, cloud with 'V' and 'H')]}`` (``robot<r>/lyapunov``).

    Returns
    -------
    t : (steps,) ndarray
        The stamps every robot published a share at [s].
    V, H : (steps,) ndarray
        Sums over the robots (SPEC §5: V of the whole team, (4.19); H, (4.2)).
    V_r : (steps, robots) ndarray

    """
    common, vs = _common(_by_step(items, 'V') for items in shares.values())
    _, hs = _common(_by_step(items, 'H') for items in shares.values())
    if not common:
        return np.array([]), np.array([]), np.array([]), np.zeros((0, len(shares)))
    v_r = np.array([[float(d[t][0]) for d in vs] for t in common])
    h_r = np.array([[float(d[t][0]) for d in hs] for t in common])
    return np.array(common), v_r.sum(axis=1), h_r.sum(axis=1), v_r


def max_relative_rise(values):
    """
    Return ``max_k (v_{k+1} - v_k) / |v_k|``, or 0 if the series never rises.

    A rise from ``v_k = 0`` counts as infinite. Fewer than two values never rise.
    """
    v = np.asarray(values, dtype=float)
    if v.size < 2:
        return 0.0
    rise = np.diff(v)
    with np.errstate(divide='ignore', invalid='ignore'):
        rel = np.where(rise > 0, rise / np.abs(v[:-1]), 0.0)
    return float(max(rel.max(), 0.0))


def _arc_on_path(path, pts):
    """Return the arc length [m] of each point's closest point on a closed path, the distance."""
    w = np.asarray(path, dtype=float)
    seg = np.roll(w, -1, axis=0) - w
    ln = np.linalg.norm(seg, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(ln)[:-1]])
    rel = pts[:, None, :] - w[None]
    lam = np.clip(np.einsum('mnk,nk->mn', rel, seg) / np.maximum(ln * ln, 1e-300), 0.0, 1.0)
    dist = np.linalg.norm(rel - lam[..., None] * seg, axis=2)
    j = np.argmin(dist, axis=1)
    m = np.arange(len(pts))
    return cum[j] + lam[m, j] * ln[j], dist[m, j]


def zone_intervals(zones, path, robot):
    """
    Return robot ``robot``'s intervals ``[(zone, start, length)]`` [m] of a ``zones`` cloud.

    The cloud (``conversions.zones_to_msg``) samples every interval ``[a, b]`` of a
    robot's share of a zone at ``n >= 2`` equally spaced arc lengths, both ends included,
    interval after interval. Here the samples' arc lengths on ``path`` (the robot's path
    the zones were computed for) are split where the spacing changes, which gives back
    every ``[a, b]``: its ``start`` (``a`` modulo the path length) and ``length``.

    Raises
    ------
    ValueError
        A sample of the robot is further than 1e-6 m from ``path``.

    """
    out = []
    mine = zones['robot'] == robot
    pts = np.column_stack([zones['x'], zones['y']])
    w = np.asarray(path, dtype=float)
    length = float(np.linalg.norm(np.roll(w, -1, axis=0) - w, axis=1).sum())
    for z in np.unique(zones['zone'][mine]):
        sel = mine & (zones['zone'] == z)
        arc, dist = _arc_on_path(w, pts[sel])
        if dist.max() > _ON_PATH_M:
            raise ValueError(f'zones: a point of robot {int(robot)} is {dist.max():.3g} m '
                             'from its path')
        gap = np.mod(np.diff(arc), length)
        i = 0
        while i < len(arc) - 1:
            j = i + 1                       # [i, j] one interval: equal gaps gap[i] ...
            while j < len(arc) - 1 and abs(gap[j] - gap[i]) <= _EDGE_M:
                j += 1
            out.append((int(z), float(arc[i]), float(gap[i:j].sum())))
            i = j + 1                       # gap[j] is the jump to the next interval
    return out


def zone_occupancy(zones, progress, waypoints):
    """
    Return ``(t, occ, ids)``: ``occ[k, i]`` robots inside collision zone ``ids[i]`` at ``t[k]``.

    Robot r is inside zone z at step k exactly when the collision arbiter holds it there
    (``core.collision_zones.CollisionZones.zone_at``): its lock-step arc position ``s_r``
    (``robot<r>/progress`` ``x, y, target`` on its path ``robot<r>/waypoints`` of step
    k, :func:`~infopath_ros.core.collision.reshaping_zones.arc_positions`, what the arbiter reads)
    lies in one of its intervals ``C_r`` of zone z, ``(s_r - start) mod L_r <= length``.
    The zones are those in force at step k: the newest ``zones`` message stamped before
    ``t_k`` (the first one for the first steps), its intervals rebuilt by
    :func:`zone_intervals` on the path its points lie on (the waypoints of its stamp or
    of the next step). The arbiter lets one robot at a time into a zone
    (core/collision/arbiter.py),
    so ``occ <= 1`` on a safe run; a robot near a zone but outside its own share of it
    (another robot's share may pass close by) is not counted.

    Parameters
    ----------
    zones : list of (t_s, cloud)
        The ``zones`` topic (``x, y, robot, zone``), in log order.
    progress, waypoints : dict
        ``{r: [(t_s, cloud)]}`` of ``robot<r>/progress`` and ``robot<r>/waypoints``.

    Raises
    ------
    ValueError
        The points of a zones message lie on none of the paths around its stamp.

    """
    robots = sorted(set(progress) & set(waypoints))
    prog = {r: {round(t, 6): v for t, v in progress[r]} for r in robots}
    paths = {r: {round(t, 6): np.column_stack([v['x'], v['y']]) for t, v in waypoints[r]}
             for r in robots}
    steps = sorted(set.intersection(*(set(prog[r]) & set(paths[r]) for r in robots))) \
        if robots and zones else []
    ids = sorted({int(z) for _, c in zones for z in np.unique(c['zone'])})
    occ = np.zeros((len(steps), len(ids)), dtype=int)
    if not steps or not ids:
        return np.array(steps), occ, np.array(ids)
    col = {z: i for i, z in enumerate(ids)}
    built = {}

    def intervals(m):
        if m not in built:
            tz, cloud = zones[m]
            later = sorted(t for t in paths[robots[0]] if t >= round(tz, 6))[:2]
            built[m] = None
            for cand in later or sorted(paths[robots[0]])[-1:]:
                try:
                    built[m] = {r: zone_intervals(cloud, paths[r][cand], r) for r in robots
                                if cand in paths[r]}
                    break
                except ValueError:
                    continue
            if built[m] is None:
                raise ValueError(f'zones at t = {tz:.3f} s: its points lie on no robot '
                                 'path of that step or the next')
        return built[m]

    stamps = np.array([round(t, 6) for t, _ in zones])
    for k, tk in enumerate(steps):
        before = np.flatnonzero(stamps < tk)
        iv = intervals(int(before[-1]) if before.size else 0)
        for r in robots:
            w = paths[r][tk]
            p = prog[r][tk]
            pos = np.array([[p['x'][0], p['y'][0]]])
            s_r, _, lengths = arc_positions(w, [0, len(w)], pos, [int(p['target'][0])])
            for z, start, ln in iv.get(r, ()):
                if np.mod(s_r[0] - start, lengths[0]) <= ln + _EDGE_M:
                    occ[k, col[z]] += 1
                    break
    return np.array(steps), occ, np.array(ids)


def closest_approach(poses):
    """Return ``(t, d)``: the smallest distance [m] between two robots' poses per stamp."""
    by_t = [{round(t, 6): p for t, p in items} for items in poses.values()]
    common = sorted(set.intersection(*(set(d) for d in by_t))) if len(by_t) > 1 else []
    if not common:
        return np.array([]), np.array([])
    pos = np.array([[d[t] for d in by_t] for t in common])          # (steps, robots, 3)
    d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=3)
    iu = np.triu_indices(pos.shape[1], 1)
    return np.array(common), d[:, iu[0], iu[1]].min(axis=1)


def _dt(series):
    """Return the lock-step dt: the most common stamp difference of the per-step topics."""
    for name in ('grant', 'progress'):
        for items in _robots(series, name).values():
            t = np.array([x[0] for x in items])
            if len(t) > 1:
                return float(np.median(np.diff(t)))
    return 0.01


def unhold(items, dt):
    """
    Return a stream's ``(t_s, cloud)`` with each held message once per step it holds for.

    A cloud with a ``hold`` column (``ros.lockstep``: the number of steps after its own
    that it holds for) comes back at its stamp and at the ``hold`` stamps after it, ``dt``
    apart, without the column; the others as they are.
    """
    out = []
    for t, v in items:
        h = v.pop('hold', None) if isinstance(v, dict) else None
        out.append((t, v))
        if h is not None and len(h):
            out.extend((t + i * dt, v) for i in range(1, int(h[0]) + 1))
    return out


def report(bag, out_dir):
    """
    Draw the report of ``bag`` into ``out_dir``; return the summary dict (also summary.json).

    Summary keys: ``bag``, ``duration_s``, ``topics`` ({name: {type, count}}), ``figures``
    (written), ``skipped`` ({figure: reason}), ``final_paths`` ({robot: [[x, y], ...]}),
    ``final_estimates``, ``final_estimate_errors`` ({robot: relative error}, with
    ``field_truth``), ``final_consensus_error``, ``max_estimate_spread``, ``final_V``,
    ``final_H``, ``final_V_per_robot``, ``V_steps``, ``V_max_relative_rise``,
    ``V_non_increasing`` (with ``robot<r>/lyapunov``), ``final_margins`` (S_hat_r, None
    for the sentinel), ``final_margin_true``, ``final_accumulation`` ({mean, max}),
    ``held_steps`` ({robot: steps with flight_s < dt}), ``max_zone_occupancy`` (the most
    robots inside one collision zone at one step, :func:`zone_occupancy`).
    """
    from infopath_ros.sim import figures

    data = load_bag(bag)
    s = data['series']
    os.makedirs(out_dir, exist_ok=True)
    summary = {'bag': os.path.abspath(str(bag)), 'duration_s': data['duration_s'],
               'topics': data['topics'], 'figures': [], 'skipped': {}}

    def add(name):
        summary['figures'].append(name)

    wps, poses = _robots(s, 'waypoints'), _robots(s, 'mocap/pose')
    if wps:
        summary['final_paths'] = {str(r): np.column_stack([v[-1][1]['x'], v[-1][1]['y']])
                                  .tolist() for r, v in wps.items()}
        times = sorted({t for v in wps.values() for t, _ in v})
        count = min(_SNAPSHOTS, len(times))
        snaps = []
        for ts in (times[int(i)] for i in np.linspace(0, len(times) - 1, count)):
            paths, tracks = [], []
            for r, v in wps.items():
                w = [val for t, val in v if t <= ts] or [v[0][1]]
                paths.append(np.column_stack([w[-1]['x'], w[-1]['y']]))
                p = np.array([val[:2] for t, val in poses.get(r, ()) if t <= ts])
                tracks.append(p if len(p) else None)
            snaps.append((f'mission time {ts:.2f} s', {'paths': paths, 'tracks': tracks}))
        add(figures.paths_figure(out_dir, 'paths.png', snaps,
                                 suptitle='paths (robot<r>/waypoints); dotted: mocap track'))
    else:
        summary['skipped']['paths.png'] = 'no robot<r>/waypoints topic'

    est, acc = _robots(s, 'estimate'), _team(s, 'accumulation')
    truth = _team(s, 'field_truth')
    if est:
        summary['final_estimates'] = {str(r): v[-1][1]['a_hat'].tolist() for r, v in est.items()}
        a_true = None
        if truth:
            first, tr = next(iter(est.values()))[0][1], truth[-1][1]
            if len(tr['a']) == len(first['a_hat']) and np.allclose(
                    [tr['x'], tr['y']], [first['x'], first['y']], rtol=0, atol=1e-9):
                a_true = tr['a']
            else:
                summary['estimate_error_note'] = ('field_truth is not at the centres of '
                                                  'the estimates: no estimate error')
        t, spread, consensus, error = estimate_series(est, a_true)
        if t.size:
            panels = []
            if error is not None:
                panels.append(('||a_hat_r - a|| / ||a||\n(relative, no unit)',
                               [(t, error[:, ri], f'robot {r}', {}) for ri, r in enumerate(est)]))
                summary['final_estimate_errors'] = {str(r): float(error[-1, ri])
                                                    for ri, r in enumerate(est)}
            elif not truth:
                summary['estimate_error_note'] = ('no field_truth topic (the true parameters, '
                                                  'simulation only): only the consensus '
                                                  'error is drawn')
            panels.append((f"sum_r sum_r' ||a_hat_r - a_hat_r'||\n[{figures.A_UNIT}]",
                           [(t, consensus, 'consensus error', {'color': 'C4'})]))
            add(figures.stacked_figure(out_dir, 'estimates.png', panels, xlabel=MISSION_TIME,
                                       title='Parameter estimates (robot<r>/estimate)'))
            summary['max_estimate_spread'] = float(spread.max())
            summary['final_consensus_error'] = float(consensus[-1])
        else:
            summary['skipped']['estimates.png'] = "no step with every robot's estimate"
    else:
        summary['skipped']['estimates.png'] = 'no robot<r>/estimate topic'

    shares = _robots(s, 'lyapunov')
    t, V, H, v_r = lyapunov_series(shares) if shares else (np.array([]),) * 4
    if t.size:
        # Three panels: a share is about V / N, and on V's axis its changes would vanish.
        # V, its shares and H in one unit, as infopath sim's lyapunov.png (figures.V_LABEL).
        unit = f' [{figures.V_UNIT}]'
        add(figures.stacked_figure(out_dir, 'lyapunov.png', [
            ('V (team)' + unit, [(t, V, 'V (team)', {'color': 'k'})]),
            ('V_r (share)' + unit,
             [(t, v_r[:, ri], f'robot {r}', {}) for ri, r in enumerate(shares)]),
            ('H (team)' + unit, [(t, H, 'H (team)', {'color': 'k', 'ls': '--'})])],
            xlabel=MISSION_TIME,
            title='Lyapunov-like function V = H + 1/2 sum_r a~_r^T Gamma^-1 a~_r (4.19)\n'
                  f'and cost H (4.2), both in {figures.V_UNIT}'))
        rise = max_relative_rise(V)
        summary.update(final_V=float(V[-1]), final_H=float(H[-1]),
                       final_V_per_robot={str(r): float(v_r[-1, ri])
                                          for ri, r in enumerate(shares)},
                       V_steps=int(t.size), V_max_relative_rise=rise,
                       V_non_increasing=bool(rise <= V_RISE_TOL))
    elif shares or any(n.endswith('/lyapunov') for n in data['topics']):
        summary['skipped']['lyapunov.png'] = ("no step with every robot's robot<r>/lyapunov "
                                              '(published while shaping)')
    else:
        summary['skipped']['lyapunov.png'] = 'no robot<r>/lyapunov topic'

    margins, mtrue = _team(s, 'margins'), _team(s, 'margin_true')
    if margins or mtrue:
        m = np.array([v for _, v in margins], dtype=float) if margins else np.zeros((0, 1))
        m[m >= _SENTINEL] = np.nan
        if margins:
            summary['final_margins'] = [None if np.isnan(x) else float(x) for x in m[-1]]
        if mtrue:
            summary['final_margin_true'] = float(mtrue[-1][1])
        t_m, t_true = margin_times(margins or [], mtrue or [], _robots(s, 'speed_profile'),
                                   data['logged'])
        add(figures.margin_figure(out_dir, t_m, m, true=[v for _, v in mtrue] if mtrue else None,
                                  t_true=t_true, xlabel=MISSION_TIME + ' of the speed profiles'))
    else:
        summary['skipped']['margins.png'] = 'no margins / margin_true topic'

    if acc:
        z = [x[1]['Z'] for x in acc]
        add(figures.accumulation_figure(out_dir, [x[0] for x in acc], [zz.mean() for zz in z],
                                        [zz.max() for zz in z], xlabel=MISSION_TIME))
        summary['final_accumulation'] = {'mean': float(z[-1].mean()), 'max': float(z[-1].max())}
    else:
        summary['skipped']['accumulation.png'] = 'no accumulation topic'

    grants, zones = _robots(s, 'grant'), _team(s, 'zones')
    if grants:
        dt = _dt(s)
        held, by_t = {}, {}
        for r, v in grants.items():
            h = [(t, bool(val['flight_s'][0] < dt - 1e-12)) for t, val in v]
            held[str(r)] = int(sum(x for _, x in h))
            for t, x in h:
                by_t[round(t, 6)] = by_t.get(round(t, 6), 0) + int(x)
        tt = sorted(by_t)
        steps = {'drawstyle': 'steps-post'}
        panels = [('robots held\n(flight_s < dt) [robots]',
                   [(tt, [by_t[t] for t in tt], None, steps)])]
        summary['held_steps'] = held
        progress = _robots(s, 'progress')
        if zones and progress:
            # _team sorts by stamp, stably: messages of one stamp stay in log order.
            t, occ, ids = zone_occupancy(zones, progress, wps)
            most = occ.max(axis=1) if occ.size else np.zeros(len(t), dtype=int)
            panels.append(('robots inside one\ncollision zone (max) [robots]',
                           [(t, most, 'most robots in one zone (safe: <= 1)', steps)]))
            summary['max_zone_occupancy'] = int(most.max()) if most.size else 0
        else:
            summary['skipped']['zone occupancy'] = 'no zones or robot<r>/progress topic'
        t, d = closest_approach(poses)
        if t.size:
            panels.append(('closest approach [m]\n(mocap poses)',
                           [(t, d, 'min over robot pairs', {'color': 'C3'})]))
        add(figures.stacked_figure(
            out_dir, 'stops.png', panels, xlabel=MISSION_TIME,
            title='Collision arbiter: robot r is in zone z when its lock-step arc position\n'
                  "lies in its own share of z (the arbiter's zones, zones topic)"))
    else:
        summary['skipped']['stops.png'] = 'no robot<r>/grant topic'

    with open(os.path.join(out_dir, 'summary.json'), 'w') as f:
        json.dump(summary, f, indent=1)
    return summary


def add_arguments(parser):
    """Add the ``infopath report BAG --out DIR`` arguments to an argparse parser."""
    parser.add_argument('bag', help='bag directory (or one .mcap file)')
    parser.add_argument('--out', required=True, metavar='DIR',
                        help='where the figures and summary.json go')
    return parser


def run(args):
    """Run ``infopath report``; return the exit code (0 on success, 1 on a bad bag)."""
    import sys

    from infopath_ros.bag.mcap_io import BagError

    try:
        summary = report(args.bag, args.out)
    except (BagError, ValueError) as exc:
        sys.stderr.write(f'infopath report: {exc}\n')
        return 1
    sys.stderr.write(f'infopath report: {len(summary["figures"])} figures, '
                     f'{len(summary["skipped"])} skipped -> {args.out}\n')
    for name, why in summary['skipped'].items():
        sys.stderr.write(f'infopath report: skipped {name}: {why}\n')
    return 0
