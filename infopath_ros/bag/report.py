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
"Topics") with :class:`infopath_ros.bag.mcap_io.BagReader` (no ROS installation needed)
and draws, each only if its topics are in the bag (else the summary's ``skipped`` names
the figure and why):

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
  held by the collision arbiter) and zone occupancy: robots whose mocap position lies in the
  convex hull of a zone's points (``zones``, newest message), per zone and step.

Time axes are seconds of header stamp (the lock-step time ``t_k``) for stamped messages and
seconds of log time since the bag's first message for the others (``margins``,
``margin_true``). matplotlib is imported only when drawing (Agg backend).
"""

import json
import os

import numpy as np

#: Margin values at or above this are the "no margin yet" sentinel (1e300), not numbers.
_SENTINEL = 1e299
#: Snapshots drawn in paths.png.
_SNAPSHOTS = 6
#: Relative rises of V up to this count as non-increasing (round-off of sums of ~1e5 terms).
V_RISE_TOL = 1e-9

_DTYPES = {1: 'i1', 2: 'u1', 3: 'i2', 4: 'u2', 5: 'i4', 6: 'u4', 7: 'f4', 8: 'f8'}


def cloud_array(msg):
    """
    Return a decoded sensor_msgs/PointCloud2 as ``{field: (n,) float array}``.

    Raises
    ------
    ValueError
        On a field datatype outside sensor_msgs/PointField's 1..8 or data shorter than
        ``width * height * point_step``.
    """
    n = int(msg.width) * int(msg.height)
    step = int(msg.point_step)
    data = bytes(msg.data)
    if len(data) < n * step:
        raise ValueError(f'PointCloud2 data: expected {n * step} bytes (got {len(data)})')
    order = '>' if msg.is_bigendian else '<'
    out = {}
    for f in msg.fields:
        if int(f.datatype) not in _DTYPES:
            raise ValueError(f'PointField {f.name}: datatype {f.datatype} unknown')
        dt = np.dtype(order + _DTYPES[int(f.datatype)])
        raw = np.frombuffer(data, dtype=np.uint8)[:n * step].reshape(n, step)
        col = raw[:, int(f.offset):int(f.offset) + dt.itemsize].copy()
        out[f.name] = col.view(dt).reshape(n).astype(float)
    return out


def _stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def load_bag(path):
    """
    Return the series a report needs from a bag, keyed by topic.

    Returns
    -------
    dict
        ``topics`` ({name: {type, count}}), ``duration_s``, ``t0_ns`` and ``series``:
        {topic: list of (t_s, value)} where value is a dict of arrays (clouds), an (3,)
        position (poses), a float (Float64) or an array (Float64MultiArray).
    """
    from infopath_ros.bag.mcap_io import BagReader

    reader = BagReader(path)
    topics = {n: {'type': t.type, 'count': t.message_count} for n, t in reader.topics.items()}
    series = {}
    t0 = t1 = None
    wanted = [n for n in topics if n.rsplit('/', 1)[-1] in
              ('waypoints', 'estimate', 'accumulation', 'grant', 'zones', 'margins',
               'margin_true', 'lyapunov', 'field_truth') or n.endswith('/mocap/pose')]
    for topic, typ, msg, lt in reader.decoded(wanted or None):
        t0 = lt if t0 is None else min(t0, lt)
        t1 = lt if t1 is None else max(t1, lt)
        if typ == 'sensor_msgs/msg/PointCloud2':
            value, t = cloud_array(msg), _stamp(msg)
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
    if t0 is not None:
        for topic in series:
            if topics[topic]['type'].startswith('std_msgs'):
                series[topic] = [((t - t0) * 1e-9, v) for t, v in series[topic]]
    meta = reader.metadata or {}
    dur = meta.get('duration', {}).get('nanoseconds') if isinstance(meta, dict) else None
    duration = dur * 1e-9 if dur is not None else (0.0 if t0 is None else (t1 - t0) * 1e-9)
    return {'topics': topics, 'duration_s': float(duration), 'series': series}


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


def zone_occupancy(zones, poses):
    """
    Return ``(t, occ)``: ``occ[k, z]`` robots inside zone ``z``'s convex hull at time ``t[k]``.

    ``zones``: a decoded ``zones`` cloud (x, y, robot, zone); ``poses``: {r: [(t, (3,))]}.
    A zone with fewer than 3 affinely independent points counts nobody.
    """
    from scipy.spatial import Delaunay, QhullError

    ids = np.unique(zones['zone'])
    hulls = []
    for z in ids:
        pts = np.column_stack([zones['x'], zones['y']])[zones['zone'] == z]
        try:
            hulls.append(Delaunay(pts))
        except (QhullError, ValueError):
            hulls.append(None)
    by_t = [{round(t, 6): p[:2] for t, p in items} for items in poses.values()]
    common = sorted(set.intersection(*(set(d) for d in by_t))) if by_t else []
    occ = np.zeros((len(common), len(ids)), dtype=int)
    if common:
        pos = np.array([[d[t] for d in by_t] for t in common])  # (steps, robots, 2)
        flat = pos.reshape(-1, 2)
        for zi, h in enumerate(hulls):
            if h is not None:
                occ[:, zi] = (h.find_simplex(flat) >= 0).reshape(pos.shape[:2]).sum(axis=1)
    return np.array(common), occ, ids


def _dt(series):
    """Return the lock-step dt: the most common stamp difference of the per-step topics."""
    for items in _robots(series, 'grant').values():
        t = np.array([x[0] for x in items])
        if len(t) > 1:
            return float(np.median(np.diff(t)))
    return 0.01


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
    ``held_steps`` ({robot: steps with flight_s < dt}).
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    data = load_bag(bag)
    s = data['series']
    os.makedirs(out_dir, exist_ok=True)
    summary = {'bag': os.path.abspath(str(bag)), 'duration_s': data['duration_s'],
               'topics': data['topics'], 'figures': [], 'skipped': {}}

    def save(fig, name):
        fig.tight_layout()
        fig.savefig(os.path.join(out_dir, name), dpi=90)
        plt.close(fig)
        summary['figures'].append(name)

    wps, poses = _robots(s, 'waypoints'), _robots(s, 'mocap/pose')
    if wps:
        summary['final_paths'] = {str(r): np.column_stack([v[-1][1]['x'], v[-1][1]['y']])
                                  .tolist() for r, v in wps.items()}
        times = sorted({t for v in wps.values() for t, _ in v})
        count = min(_SNAPSHOTS, len(times))
        snaps = [times[int(i)] for i in np.linspace(0, len(times) - 1, count)]
        fig, axes = plt.subplots(1, len(snaps), figsize=(3 * len(snaps), 3.2), squeeze=False)
        for ax, ts in zip(axes[0], snaps):
            for r, v in wps.items():
                w = [val for t, val in v if t <= ts]
                if w:
                    # Closed path: back to the first waypoint.
                    x = np.append(w[-1]['x'], w[-1]['x'][0])
                    y = np.append(w[-1]['y'], w[-1]['y'][0])
                    line, = ax.plot(x, y, '-o', ms=2, label=f'robot {r}')
                    if r in poses:
                        p = np.array([val for t, val in poses[r] if t <= ts])
                        if len(p):
                            ax.plot(p[:, 0], p[:, 1], ':', color=line.get_color(), lw=0.8)
            ax.set_title(f't = {ts:.2f} s', fontsize=9)
            ax.set_aspect('equal')
        axes[0][0].legend(fontsize=7)
        save(fig, 'paths.png')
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
            fig, axes = plt.subplots(2 if error is not None else 1, 1, figsize=(6, 5),
                                     squeeze=False, sharex=True)
            if error is not None:
                for ri, r in enumerate(est):
                    axes[0][0].plot(t, error[:, ri], label=f'robot {r}')
                axes[0][0].set_ylabel('||a_hat_r - a|| / ||a||')
                axes[0][0].legend(fontsize=7)
                summary['final_estimate_errors'] = {str(r): float(error[-1, ri])
                                                    for ri, r in enumerate(est)}
            elif not truth:
                summary['estimate_error_note'] = ('no field_truth topic (the true parameters, '
                                                  'simulation only): only the consensus '
                                                  'error is drawn')
            axes[-1][0].plot(t, consensus, label='consensus error')
            axes[-1][0].set_ylabel("sum_r sum_r' ||a_hat_r - a_hat_r'||")
            axes[-1][0].set_xlabel('t [s]')
            save(fig, 'estimates.png')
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
        fig, axes = plt.subplots(3, 1, figsize=(6, 6.5), sharex=True)
        axes[0].plot(t, V, 'k', label='V (team)')
        for ri, r in enumerate(shares):
            axes[1].plot(t, v_r[:, ri], label=f'robot {r}')
        axes[2].plot(t, H, 'k--', label='H (team)')
        for ax, label in zip(axes, ('V (team)', 'V_r (share)', 'H (team)')):
            ax.set_ylabel(label)
            ax.legend(fontsize=7)
        axes[2].set_xlabel('t [s]')
        save(fig, 'lyapunov.png')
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
        fig, ax = plt.subplots(figsize=(6, 3.5))
        if margins:
            m = np.array([v for _, v in margins], dtype=float)
            m[m >= _SENTINEL] = np.nan
            for r in range(m.shape[1]):
                ax.plot([t for t, _ in margins], m[:, r], label=f'S_hat robot {r + 1}')
            summary['final_margins'] = [None if np.isnan(x) else float(x) for x in m[-1]]
        if mtrue:
            ax.plot([t for t, _ in mtrue], [v for _, v in mtrue], 'k--', label='true margin')
            summary['final_margin_true'] = float(mtrue[-1][1])
        ax.set_xlabel('t [s] (log time)')
        ax.set_ylabel('margin')
        ax.legend(fontsize=7)
        save(fig, 'margins.png')
    else:
        summary['skipped']['margins.png'] = 'no margins / margin_true topic'

    if acc:
        t = np.array([x[0] for x in acc])
        z = [x[1]['Z'] for x in acc]
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.plot(t, [zz.mean() for zz in z], label='mean Z')
        ax.plot(t, [zz.max() for zz in z], label='max Z')
        ax.set_xlabel('t [s]')
        ax.set_ylabel('accumulation')
        ax.legend(fontsize=7)
        save(fig, 'accumulation.png')
        summary['final_accumulation'] = {'mean': float(z[-1].mean()), 'max': float(z[-1].max())}
    else:
        summary['skipped']['accumulation.png'] = 'no accumulation topic'

    grants, zones = _robots(s, 'grant'), _team(s, 'zones')
    if grants:
        dt = _dt(s)
        fig, axes = plt.subplots(2 if zones and poses else 1, 1, figsize=(6, 5), squeeze=False)
        held = {}
        by_t = {}
        for r, v in grants.items():
            h = [(t, bool(val['flight_s'][0] < dt - 1e-12)) for t, val in v]
            held[str(r)] = int(sum(x for _, x in h))
            for t, x in h:
                by_t[round(t, 6)] = by_t.get(round(t, 6), 0) + int(x)
        tt = sorted(by_t)
        axes[0][0].step(tt, [by_t[t] for t in tt], where='post')
        axes[0][0].set_ylabel('robots held')
        summary['held_steps'] = held
        if zones and poses:
            t, occ, ids = zone_occupancy(zones[-1][1], poses)
            for zi, z in enumerate(ids):
                axes[1][0].step(t, occ[:, zi], where='post', label=f'zone {int(z)}')
            axes[1][0].set_ylabel('robots in zone')
            axes[1][0].legend(fontsize=6, ncol=4)
            summary['max_zone_occupancy'] = int(occ.max()) if occ.size else 0
        else:
            summary['skipped']['zone occupancy'] = 'no zones or mocap/pose topic'
        axes[-1][0].set_xlabel('t [s]')
        save(fig, 'stops.png')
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
