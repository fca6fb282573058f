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
Why ch. 7's shaping differs from the thesis (issue #20 item 4).

``infopath thesis ch7`` leaves three rows "differs" beside V's level: the learning lap
(688 steps against the 400 … 600 of the learning axes, figs. 7-4 … 7-7), where mean Z
peaks in shaping (fig. 7-11: "initially increases ... Later, it starts to decrease and
reaches an approximate steady-state", p. 115) and how far it falls from that peak. Robot
1 also ends as a thin loop. This script runs ``config/ch7_hardware.yaml`` (1,130 shaping
iterations, fig. 7-13f) with the engine and computes, for each reading:

* (a) mean Z over shaping, at 600 and at 1,130 iterations: the start value, where the
  peak lies (0 = start, 1 = end), final over peak, the same for Z averaged over one
  period of the slower robot, and the mean over the POIs with ``phi > 0`` only (the
  thesis's POIs, p. 113). Readings: today's model; the field consumed with the robots'
  footprint ``rho = 0.126`` (``persistent.rho_consume``; p. 113: "a value of rho = 0.126
  (5% increase) was used on the physical robot to consume the accumulation function")
  while the controller keeps 0.12; and ``Z = 0`` when shaping starts (the thesis's rise
  "due to the initialization of the system"), with each footprint;
* (b) the learning lap: each path's length and the closed forms ``L / (v dt)`` at the
  speed limits and at the speed of the profiles flown, against the simulated count, and
  the count with the speed limits scaled by ``k`` (one run);
* (a') the mean Z the field settles to when the configuration (paths and profiles) at
  the start of shaping, or the final one, is held fixed;
* (c) robot 1's loop when shaping starts and at 600 and 1,130 iterations, with the arbiter
  and without collision avoidance: its length and period, the points of interest with
  ``phi > 0`` each robot's footprint reaches (``tau_r > 0`` in (5.1)), those robot 1
  alone reaches, and its waypoints over ``phi = 0``; the share of phi over robot 1's
  half and the iteration at which the paths settle;
* V after learning split into ``H`` and ``(1/2) sum_r a_tilde_r^T Gamma^-1 a_tilde_r``
  (the row "V over path shaping" is explained in "Why V's level differs").

Usage::

    python bench/thesis_ch7.py [--markdown FILE]

The tables are pasted verbatim in ``docs/thesis.md`` ("Why ch. 7's shaping differs").
"""

import argparse
import os
import sys

import numpy as np

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(_HERE))     # run from a checkout, package not installed

from infopath_ros.core.accumulation import simulate_profiles  # noqa: E402,I100
from infopath_ros.core.engine import Team  # noqa: E402
from infopath_ros.core.rules import learning_done  # noqa: E402
from infopath_ros.core.scenario import load_scenario  # noqa: E402
from infopath_ros.core.speed_lp import margin_of_profile  # noqa: E402
from infopath_ros.resources import emit_table, provenance  # noqa: E402
from infopath_ros.sim.runner import run  # noqa: E402

CH7 = os.path.join(os.path.dirname(_HERE), 'config', 'ch7_hardware.yaml')

#: The shaping lengths compared: today's old default and the thesis's (fig. 7-13f).
LENGTHS = (600, 1130)

#: The footprint the thesis's robots consumed with (p. 113).
RHO_ROBOTS = 0.126

#: The thesis's statements on ch. 7 (OCR of Soltero 2012, §7.2).
THESIS_CH7 = [
    ('shaping iterations', '1130', 'fig. 7-13f, p. 117 ("(f) Iteration: 1130"); fig. 7-12c'),
    ('learning iterations', 'axes tick 200, 400, 600', 'figs. 7-4 … 7-7, p. 114'),
    ('footprint rho', '0.12 in the controller, 0.126 on the robots ("to consume the '
     'accumulation function")', 'p. 113'),
    ('mean Z', '"initially increases on average due to the initialization of the system. '
     'Later, it starts to decrease and reaches an approximate steady-state"', 'fig. 7-11, '
     'p. 115'),
    ('mean Z over', '"all points of interest"; POIs are the 10 x 10 grid points with '
     'phi > 0', 'pp. 113, 115'),
    ('final paths', '"practically identical to the simulated"', 'p. 118'),
    ('basis coefficient error', 'goes to 0 over learning (one robot)', 'fig. 7-4, p. 114'),
    ('V in shaping', 'axis 3985 … 3995', 'fig. 7-9, p. 115'),
]


# -- the runs ------------------------------------------------------------------------------
def fly(overrides=None, *, reset_z=False, keep=LENGTHS):
    """
    Run ch. 7 with the engine as ``infopath sim`` does; record what the tables need.

    ``reset_z`` sets ``Z = 0`` at every POI when shaping starts. ``keep``: the shaping
    iterations at which the paths, speeds and periods are kept.

    Returns
    -------
    dict
        ``Z_mean`` (rows 0 .. L + S, as ``metrics.csv``), ``Z_pos_mean`` (the mean over
        the POIs with ``phi > 0``), ``learning_steps`` L, ``lap_steps`` (N,) the step each
        robot completed its lap, ``held`` (N,) its learning steps held by the arbiter,
        ``learning_periods`` (L, N) its profile's period at each learning step,
        ``learning_flown`` (L, N) the distance it flew in each and ``learning_speed``
        (L, N) its profile's speed at the start of each,
        ``initial_paths``, ``after_learning`` (``V``, ``H``, ``a_tilde``), ``kept``
        {iteration: {paths, speeds, periods}} (0: when shaping starts), ``moving`` (S,)
        the waypoints moving at each shaping iteration, ``holding`` (S, N) whether the
        arbiter holds each robot there, ``phi_poi``, ``scenario``.

    """
    sc = load_scenario(CH7, overrides=overrides or {})
    team = Team(sc)
    pos = team.phi_poi > 0
    initial = team.paths()
    z, zp = [float(team.Z.mean())], [float(team.Z[pos].mean())]
    laps = np.full(sc.n_robots, -1)
    held = np.zeros(sc.n_robots, dtype=int)
    periods, flown, speed = [], [], []
    while not learning_done(team.laps, sc.learning_laps):
        periods.append(team.periods.copy())
        speed.append(team.current_speed())
        before = team.robot_pos.copy()
        m = team.step(shaping=False)
        flown.append(np.linalg.norm(team.robot_pos - before, axis=1))
        if team.collision is not None:
            held += team.collision.holding.astype(int)
        laps[(team.laps >= sc.learning_laps) & (laps < 0)] = team.steps
        z.append(m.Z_mean)
        zp.append(float(team.Z[pos].mean()))
    learning_steps = team.steps
    after = {'V': float(team.metrics().V), 'H': float(team.cost()),
             'a_tilde': team.a_hat - team.a_true}
    if reset_z:
        team.Z = np.zeros_like(team.Z)
        z[-1], zp[-1] = 0.0, 0.0
    kept = {0: _configuration(team)}
    moving, holding = [], []
    for k in range(1, sc.shaping_steps + 1):
        m = team.step(shaping=True)
        z.append(m.Z_mean)
        zp.append(float(team.Z[pos].mean()))
        moving.append(int(team.moving.sum()))
        holding.append(team.collision.holding.copy() if team.collision is not None
                       else np.zeros(sc.n_robots, dtype=bool))
        if k in keep:
            kept[k] = _configuration(team)
    return {'Z_mean': np.array(z), 'Z_pos_mean': np.array(zp),
            'learning_steps': learning_steps, 'lap_steps': laps, 'held': held,
            'learning_periods': np.array(periods),
            'learning_flown': np.array(flown), 'learning_speed': np.array(speed),
            'initial_paths': initial,
            'after_learning': after, 'kept': kept, 'moving': np.array(moving),
            'holding': np.array(holding),
            'phi_poi': team.phi_poi.copy(), 'scenario': sc}


def _configuration(team):
    """Return the team's paths, the speeds of its profiles and their periods."""
    a, b = team.offsets[:-1], team.offsets[1:]
    return {'paths': team.paths(),
            'speeds': [team.segment_speed[i:j].copy() for i, j in zip(a, b)],
            'periods': team.periods.copy()}


# -- (a) mean Z ---------------------------------------------------------------------------
def z_shape(z):
    """
    Return ``(start, peak position, final / peak)`` of a curve over shaping.

    ``z[0]`` is the last learning row (shaping starts there, as ``infopath thesis``
    reads it); the peak position is ``argmax / (len - 1)``, 0 = start, 1 = end.
    """
    z = np.asarray(z, dtype=float)
    k = int(np.argmax(z))
    peak = float(z[k])
    return float(z[0]), k / max(len(z) - 1, 1), (float(z[-1]) / peak if peak > 0 else 0.0)


def period_mean(z, window):
    """
    Return the running mean of ``z`` over ``window`` rows and where each window centres.

    A periodic team leaves a periodic Z: its "steady state" is the mean over a period.
    """
    z = np.asarray(z, dtype=float)
    w = int(min(max(window, 1), len(z)))
    avg = np.convolve(z, np.ones(w) / w, mode='valid')
    centres = np.arange(len(avg)) + (w - 1) / 2.0
    return avg, centres


def smoothed_shape(z, window):
    """Return ``(peak position, final / peak)`` of the period mean of a shaping curve."""
    avg, centres = period_mean(z, window)
    k = int(np.argmax(avg))
    return float(centres[k]) / max(len(z) - 1, 1), float(avg[-1] / avg[k])


def steady_state(conf, sc, phi, rho, *, periods=30, last=5):
    """
    Return the mean Z the field settles to under a fixed configuration, and its range.

    The robots fly ``conf``'s paths and profiles from ``Z = 0`` for ``periods`` periods
    of the slower robot (``core.accumulation.simulate_profiles``, positions at the step
    midpoints); returned are the mean over the POIs averaged over the ``last`` periods,
    and the lowest and highest mean over the POIs within them.
    """
    pc = sc.persistent
    t_slow = float(max(conf['periods']))
    _, Z = simulate_profiles(conf['paths'], conf['speeds'], pc.pois, phi, pc.c, rho,
                             t_end=periods * t_slow, dt=sc.dt)
    tail = Z.mean(axis=1)[-int(round(last * t_slow / sc.dt)):]
    return float(tail.mean()), float(tail.min()), float(tail.max())


def steady_rows(rec):
    """Return the steady-state rows: the configurations at shaping start and at the end."""
    sc = rec['scenario']
    out = []
    for k in (0, max(LENGTHS)):
        conf = rec['kept'][k]
        for rho in (sc.persistent.rho, np.full(sc.n_robots, RHO_ROBOTS)):
            mean, lo, hi = steady_state(conf, sc, rec['phi_poi'], rho)
            out.append(f'| {k} | {float(rho[0]):g} | {fmt(mean)} | {fmt(lo)} … {fmt(hi)} |')
    return out


def z_rows(label, rec, window):
    """Return the table rows of one reading at each length of :data:`LENGTHS`."""
    L = rec['learning_steps']
    out = []
    for s in LENGTHS:
        z = rec['Z_mean'][L:L + s + 1]
        zp = rec['Z_pos_mean'][L:L + s + 1]
        z0, pos, fin = z_shape(z)
        spos, sfin = smoothed_shape(z, window)
        out.append(f'| {label} | {s} | {z0:.4g} | {float(np.max(z)):.4g} | {pos:.3f} | '
                   f'{fin:.3f} | {spos:.3f} | {sfin:.3f} | {float(np.max(zp)):.4g} | '
                   f'{z_shape(zp)[1]:.3f} | {z_shape(zp)[2]:.3f} |')
    return out


# -- (b) the learning lap -----------------------------------------------------------------
def path_length(p):
    """Return the length of a closed path [m]."""
    p = np.asarray(p, dtype=float)
    return float(np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1).sum())


def lap_rows(rec):
    """Return the rows of the learning-lap table, one per robot."""
    sc = rec['scenario']
    pc, dt = sc.persistent, sc.dt
    out = []
    for r, p in enumerate(rec['initial_paths']):
        length = path_length(p)
        n = int(rec['lap_steps'][r])
        T = rec['learning_periods'][:n, r]
        need = rec['learning_flown'][:n, r] / (rec['learning_speed'][:n, r] * dt)
        out.append(f'| robot {r + 1} | {length:.3f} | {length / (pc.v_max[r] * dt):.0f} | '
                   f'{length / (pc.v_min[r] * dt):.0f} | {T[0] / dt:.0f} | {T[-1] / dt:.0f} | '
                   f'{float(need.sum()):.1f} | {float((1 - need).sum()):.1f} | '
                   f'{int(rec["held"][r])} | {n} |')
    return out


# -- (c) robot 1's loop -------------------------------------------------------------------
def coverage(paths, speeds, sc, phi, rho):
    """Return the margin report of the flown profile: ``tau`` (N, m) and ``s`` per POI."""
    pc = sc.persistent
    return margin_of_profile(paths, speeds, pc.pois, phi, pc.c, rho)


def loop_rows(rec):
    """Return the rows of the final-paths table (one per kept iteration and robot)."""
    sc = rec['scenario']
    phi = rec['phi_poi']
    pos = phi > 0
    out = []
    for k in sorted(rec['kept']):
        kk = rec['kept'][k]
        rep = coverage(kk['paths'], kk['speeds'], sc, phi, sc.persistent.rho)
        tau = np.asarray(rep.tau)
        covers = (tau > 0) & pos[None, :]
        for r, p in enumerate(kk['paths']):
            others = np.delete(covers, r, axis=0).any(axis=0)
            alone = covers[r] & ~others
            wp_zero = float(np.mean(sc.basis.evaluate(p) @ sc.a_true <= 0))
            share = float((tau[r] / rep.periods[r])[covers[r]].mean()) if covers[r].any() else 0
            out.append(f'| {k} | robot {r + 1} | {path_length(p):.3f} | {kk["periods"][r]:.3f} |'
                       f' {int(covers[r].sum())} of {int(pos.sum())} | {int(alone.sum())} | '
                       f'{share:.3f} | {wp_zero:.2f} |')
    return out


def margin_rows(rec):
    """Return the true margin of the final flown profile under each consuming footprint."""
    sc = rec['scenario']
    kk = rec['kept'][max(LENGTHS)]
    out = []
    for rho in (sc.persistent.rho, np.full(sc.n_robots, RHO_ROBOTS)):
        rep = coverage(kk['paths'], kk['speeds'], sc, rec['phi_poi'], rho)
        out.append(f'| {float(rho[0]):g} | {float(rep.margin):.4g} |')
    return out


def scaled_lap(k):
    """Return the learning steps with both speed limits scaled by ``k`` (learning only)."""
    sc = load_scenario(CH7)
    pc = sc.persistent
    over = {'phases.shaping_steps': 0, 'persistent.v_min': float(pc.v_min[0] * k),
            'persistent.v_max': float(pc.v_max[0] * k)}
    return int(run(load_scenario(CH7, overrides=over), quiet=True,
                   figures=False)['learning_steps'])


def hold_rows(rec, free, every=100):
    """Return, per ``every`` shaping iterations, each robot's held steps and mean Z."""
    L, Lf = rec['learning_steps'], free['learning_steps']
    held = rec['holding']
    out = []
    for a in range(0, len(held), every):
        b = min(a + every, len(held))
        counts = ' | '.join(str(int(x)) for x in held[a:b].sum(axis=0))
        out.append(f'| {a + 1} … {b} | {counts} | {fmt(rec["Z_mean"][L + a + 1:L + b + 1].mean())}'
                   f' | {fmt(free["Z_mean"][Lf + a + 1:Lf + b + 1].mean())} |')
    return out


def phi_share(sc, where, n=400):
    """Return the share of the integral of the true phi over the region where ``where``."""
    xmin, ymin, xmax, ymax = sc.region.bounds
    gx, gy = np.meshgrid(xmin + (np.arange(n) + 0.5) * (xmax - xmin) / n,
                         ymin + (np.arange(n) + 0.5) * (ymax - ymin) / n)
    q = np.column_stack([gx.ravel(), gy.ravel()])
    f = sc.basis.evaluate(q) @ sc.a_true
    return float(f[where(q)].sum() / f.sum())


def settled(moving):
    """Return the first shaping iteration after which at most one waypoint moves."""
    busy = np.flatnonzero(np.asarray(moving) > 1)
    return int(busy[-1]) + 2 if busy.size else 1


def fmt(x):
    """Return ``x`` with 4 significant digits."""
    return f'{x:.4g}'


def tables(*, scale=1.2):
    """Return the Markdown of every table (runs ch. 7 six times and one learning lap)."""
    today = fly()
    free = fly({'collision': None})
    robots = fly({'persistent.rho_consume': RHO_ROBOTS})
    reset = fly(reset_z=True)
    reset_robots = fly({'persistent.rho_consume': RHO_ROBOTS}, reset_z=True)
    # The runner's 600-iteration run: its Z is the first 600 iterations of the 1,130 one,
    # and it is the engine loop above.
    short = run(load_scenario(CH7, overrides={'phases.shaping_steps': min(LENGTHS)}),
                quiet=True, figures=False)
    z600 = np.array([h['Z_mean'] for h in short['history']])
    prefix = bool(np.array_equal(z600, today['Z_mean'][:len(z600)]))
    sc = today['scenario']
    window = int(round(max(today['kept'][max(LENGTHS)]['periods']) / sc.dt))
    n_pos = int((today['phi_poi'] > 0).sum())
    lines = ['| thesis, ch. 7 | value | source |', '|---|---|---|']
    lines += [f'| {a} | {b} | {c} |' for a, b, c in THESIS_CH7]
    lines += ['', '#### (a) Mean Z over shaping', '',
              f'Z over all {len(today["phi_poi"])} POIs (as `metrics.csv`), over its period '
              f"mean (a running mean over {window} rows, the slower robot's final period), "
              f"and over the {n_pos} POIs with phi > 0 (the thesis's POIs). The "
              f'{min(LENGTHS)}-iteration run of `infopath sim` has the first '
              f'{min(LENGTHS)} iterations of the {max(LENGTHS)}-iteration one: '
              f'{"yes" if prefix else "NO"} (Z equal to the last bit).', '',
              '| reading | iterations | Z at start | peak | peak position | final / peak | '
              'period mean: peak position | period mean: final / peak | phi > 0 POIs: peak '
              '| phi > 0: peak position | phi > 0: final / peak |',
              '|---|---|---|---|---|---|---|---|---|---|---|']
    lines += z_rows('today (rho_consume = rho = 0.12)', today, window)
    lines += z_rows(f"robots' footprint (rho_consume = {RHO_ROBOTS})", robots, window)
    lines += z_rows('Z = 0 when shaping starts', reset, window)
    lines += z_rows(f'Z = 0 at start, rho_consume = {RHO_ROBOTS}', reset_robots, window)
    lines += z_rows('without collision avoidance (`collision: null`)', free, window)
    lines += ['', 'Where mean Z goes, by 100 shaping iterations: the steps the arbiter holds '
              'each robot (Min-Time, SPEC §7) and the mean of Z over them, with the arbiter '
              'and without collision avoidance:', '',
              '| iterations | robot 1 held | robot 2 held | mean Z | mean Z without the '
              'arbiter |', '|---|---|---|---|---|']
    lines += hold_rows(today, free)
    lines += ['', f'True margin (5.1) of the final profile (iteration {max(LENGTHS)}; the '
              'paths and profiles do not depend on rho_consume) with the footprint the field '
              'is consumed with:', '', '| footprint consuming | true margin |', '|---|---|']
    lines += margin_rows(today)
    lines += ['', 'Mean Z the field settles to under a configuration held fixed (from Z = 0, '
              '30 periods of the slower robot; the mean over the last 5 and the range of the '
              'POI mean within them), for the configuration when shaping starts (the '
              'initial zig-zags and the profile after learning) and the final one:', '',
              '| shaping iteration | footprint consuming | steady mean Z | range |',
              '|---|---|---|---|']
    lines += steady_rows(today)
    k_lo = today['learning_steps'] / 600.0
    lines += ['', '#### (b) The learning lap', '',
              f'Simulated: {today["learning_steps"]} steps (the last robot\'s lap). Closed '
              'form of a lap flown at speed v: L / (v dt), dt = '
              f"{sc.dt}. T_r: the period of robot r's speed profile (re-solved every step "
              'as its estimate changes); a lap of a fixed profile takes T_r / dt steps. The '
              'lap flown splits into the steps its profile needs for the distance '
              'flown, sum_k d_k / (v_k dt) (d_k: the straight distance flown in step k, v_k: '
              'the '
              "profile's speed there), and the steps the arbiter took, sum_k (1 - d_k / (v_k "
              'dt)) (holds and shortened flights, Min-Time).', '',
              '| robot | path length L [m] | L / (v_max dt) | L / (v_min dt) | T_r / dt, first '
              'step | T_r / dt, lap end | steps the profile needs | steps the arbiter took | '
              'steps flagged holding | lap steps (simulated) |',
              '|---|---|---|---|---|---|---|---|---|---|']
    lines += lap_rows(today)
    lines += ['', f'Speed limits scaled by k: the lap is 600 steps at k = '
              f'{fmt(k_lo)} if it scales as 1/k, 400 at k = '
              f'{fmt(today["learning_steps"] / 400.0)}. Run with k = {scale} (v in '
              f'[{fmt(sc.persistent.v_min[0] * scale)}, {fmt(sc.persistent.v_max[0] * scale)}]'
              f' m/s): {scaled_lap(scale)} learning steps (1/k predicts '
              f'{today["learning_steps"] / scale:.0f}).']
    lines += ['', '#### (c) The final paths', '',
              'Footprints reach a POI when its tau_r > 0 in (5.1) on the flown profile; '
              '"alone": no other robot reaches it; tau / T: the mean share of the period '
              'robot r covers its POIs.', '',
              '| iteration | robot | path length [m] | period [s] | phi > 0 POIs reached | '
              'alone | mean tau / T | waypoints over phi = 0 |',
              '|---|---|---|---|---|---|---|---|']
    lines += loop_rows(today)
    lines += ['', 'Without collision avoidance (`collision: null`, the same 1130 iterations):',
              '', '| iteration | robot | path length [m] | period [s] | phi > 0 POIs reached | '
              'alone | mean tau / T | waypoints over phi = 0 |',
              '|---|---|---|---|---|---|---|---|']
    lines += [r for r in loop_rows(free) if r.startswith(f'| {max(LENGTHS)} |')]
    share = phi_share(sc, lambda q: q[:, 0] < 0.5)
    lines += ['', f'Robot 1 learns and shapes over the left half, x < 0.5, which holds '
              f'{share:.1%} of the integral of phi over the square. The paths settle (at '
              f'most one waypoint of {sum(len(p) for p in sc.paths)} moving from then on) at '
              f'iteration {settled(today["moving"])} with the arbiter and '
              f'{settled(free["moving"])} without.']
    a = today['after_learning']
    half = 0.5 * float((a['a_tilde'] ** 2).sum())
    lines += ['', '#### V after learning', '',
              '| V | H | (1/2) sum_r \\|a_tilde_r\\|^2 (Gamma = I) | thesis V (fig. 7-9) |',
              '|---|---|---|---|',
              f'| {fmt(a["V"])} | {fmt(a["H"])} | {half:.3g} | 3985 … 3995 |']
    return '\n'.join(lines)


def main(argv=None):
    """Print the tables (and append them to ``--markdown``)."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--markdown', help='append the tables to this file')
    args = ap.parse_args(argv)
    p = provenance()
    text = tables() + (f'\n\n(generated by bench/thesis_ch7.py, {p["date"]}, '
                       f'commit {p["commit"]})\n')
    emit_table(text, args.markdown)
    return 0


if __name__ == '__main__':
    sys.exit(main())
