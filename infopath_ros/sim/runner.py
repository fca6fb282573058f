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
Run a scenario in-process: learning phase, then path shaping (SPEC §8).

The run is deterministic: the same scenario and seed give the same numbers. It writes
``metrics.csv`` (a row per step), ``params.csv`` (every robot's coefficient estimate
over learning, ``coefficients.py``), ``summary.json`` and the figures (``figures.py``).
"""

import csv
import json
import math
import os
import sys
import time

import numpy as np

from .coefficients import CoefficientRecorder
from ..core.engine import Team
from ..core.paths import path_length
from ..core.rules import learning_done
from ..core.speed_lp import set_lp_threads
from ..resources import provenance

METRIC_COLUMNS = ('step', 't', 'phase', 'V', 'H', 'mean_waypoint_error_true',
                  'mean_waypoint_error_est', 'param_error_integral', 'consensus_error')
PERSISTENT_COLUMNS = ('margin_true', 'margin_est', 'Z_mean', 'Z_max', 'moving_fraction',
                      'mean_waypoint_error_moving_true', 'mean_waypoint_error_moving_est')
COLLISION_COLUMNS = ('min_separation', 'holding', 'collision_stops', 'moves_refused')


def metric_columns(scenario):
    """
    Return the ``metrics.csv`` columns of a scenario.

    Persistent scenarios add the true margin of the flown profiles, the estimated margin
    (``margin_est``: the mean of the robots' ``S_hat_r``; with several robots also one
    ``margin_est_r<k>`` column per robot, 1-based), the mean and maximum of the
    accumulation field over the points of interest, the fraction of waypoints the
    switching rule lets move, and the thesis's plotted waypoint error, each waypoint's
    weighted by whether it moved (``StepMetrics``). Scenarios with a ``collision``
    section add the minimum separation (centre distance minus the sum of safety radii,
    from the positions), the robots held in the step, the stops so far and the waypoint
    moves refused in the step.
    """
    cols = list(METRIC_COLUMNS)
    if scenario.persistent is not None:
        cols += PERSISTENT_COLUMNS
        if scenario.n_robots > 1:
            cols += [f'margin_est_r{r + 1}' for r in range(scenario.n_robots)]
    if scenario.collision is not None:
        cols += COLLISION_COLUMNS
    return cols


class _Progress:
    """A tqdm bar on stderr, or nothing when quiet (tqdm is only imported when shown)."""

    def __init__(self, total, quiet, desc):
        self.bar = None
        if not quiet:
            from tqdm import tqdm
            self.bar = tqdm(total=total, desc=desc, unit='step', file=sys.stderr,
                            dynamic_ncols=True, leave=True)

    def update(self, phase):
        if self.bar is not None:
            self.bar.set_postfix_str(phase, refresh=False)
            self.bar.update(1)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def learning_step_bound(scenario):
    """
    Return an upper bound on the learning phase's steps.

    Every robot flies ``learning_laps`` laps of its fixed path, at worst at its slowest
    speed; the bound adds one step per waypoint for the corners it may land exactly on.
    """
    laps = scenario.learning_laps
    # With persistent sensing the speed profile may slow a robot down to v_min.
    slowest = scenario.speeds if scenario.persistent is None else scenario.persistent.v_min
    per = [path_length(p) / (v * scenario.dt) + len(p) for p, v in
           zip(scenario.paths, slowest)]
    return int(math.ceil(laps * max(per))) + 2


def run(scenario, out_dir=None, *, quiet=False, figures=True, lp_threads=1):
    """
    Run a scenario and write its outputs.

    Parameters
    ----------
    scenario : Scenario
        A validated scenario.
    out_dir : str, optional
        Where ``metrics.csv``, ``summary.json`` and the PNG figures go; nothing is
        written when None.
    quiet : bool
        No progress bar.
    figures : bool
        Draw the PNG figures.
    lp_threads : int
        Solve up to this many of a step's independent speed LPs at once
        (``speed_lp.set_lp_threads``; the results do not depend on it).

    Returns
    -------
    dict
        The summary (as written to ``summary.json``), plus the in-memory ``'history'``
        (metrics rows), ``'snapshots'`` and ``'coefficients'`` (the
        ``CoefficientRecorder`` of ``params.csv``) when called from Python.

    """
    previous = set_lp_threads(lp_threads)
    try:
        return _run(scenario, out_dir, quiet, figures, lp_threads)
    finally:
        set_lp_threads(previous)


def _run(scenario, out_dir, quiet, figures, lp_threads):
    t0, cpu0 = time.perf_counter(), time.process_time()
    team = Team(scenario)
    initial_paths = team.paths()
    rows = [_row(0, 'learning', team.metrics())]
    columns = metric_columns(scenario)
    snapshots = {('learning', 0): _snap(team)}
    coefficients = CoefficientRecorder(team)
    learn_snaps = set(scenario.learning_snapshots)
    shape_snaps = set(scenario.shaping_snapshots)
    bound = learning_step_bound(scenario) if scenario.learning_laps else 0
    progress = _Progress(bound + scenario.shaping_steps, quiet, scenario.name)
    step = 0
    k = 0
    while not learning_done(team.laps, scenario.learning_laps):
        if k >= bound:
            raise RuntimeError(f'learning did not end within {bound} steps: a robot is stuck')
        step += 1
        k += 1
        rows.append(_row(step, 'learning', team.step(shaping=False)))
        coefficients.record(step, team)
        if k in learn_snaps:
            snapshots[('learning', k)] = _snap(team)
        progress.update('learning')
    learning_steps = k
    snapshots[('learning', k)] = _snap(team)
    if progress.bar is not None:
        progress.bar.total = learning_steps + scenario.shaping_steps
    fields_after_learning = field_errors(team)
    for k in range(1, scenario.shaping_steps + 1):
        step += 1
        rows.append(_row(step, 'shaping', team.step(shaping=True)))
        if k in shape_snaps:
            snapshots[('shaping', k)] = _snap(team)
        progress.update('shaping')
    snapshots[('shaping', scenario.shaping_steps)] = _snap(team)
    progress.close()
    wall = time.perf_counter() - t0
    cpu = time.process_time() - cpu0

    summary = {
        'scenario': scenario.raw,
        'a_true': scenario.a_true.tolist(),
        'basis': {'centres': scenario.basis.centres.tolist(), 'sigma': scenario.basis.sigma,
                  'rho_trunc': scenario.basis.rho_trunc,
                  'index_convention': 'index 1 = bottom-left square, along x first, '
                                      'then row by row upwards'},
        'robots': [{'initial_path': ip.tolist(), 'final_path': fp.tolist(),
                    'a_hat': team.a_hat[r].tolist()}
                   for r, (ip, fp) in enumerate(zip(initial_paths, team.paths()))],
        'learning_steps': learning_steps,
        'shaping_steps': scenario.shaping_steps,
        'final_metrics': {c: rows[-1][c] for c in columns if c != 'phase'},
        'metrics_after_learning': {c: rows[learning_steps][c] for c in columns
                                   if c != 'phase'},
        'field_error_after_learning': fields_after_learning,
        'field_error_final': field_errors(team),
        'quadrature': {'resolution': team.grid.resolution, 'points': int(team.grid.size)},
        'wall_time_s': wall,
        'cpu_time_s': cpu,
        'lp_threads': int(lp_threads),
        'code': provenance(),
    }
    if scenario.persistent is not None:
        pc = scenario.persistent
        for r, rob in enumerate(summary['robots']):
            a, b = team.offsets[r], team.offsets[r + 1]
            rob['speed_profile'] = team.segment_speed[a:b].tolist()
            rob['period'] = float(team.periods[r])
            rob['margin_est'] = float(team.S_hat[r])
        summary['pois'] = pc.pois.tolist()
        summary['phi_pois'] = team.phi_poi.tolist()
        summary['Z_final'] = team.Z.tolist()
        summary['margin_true_final'] = team.margin_true
        summary['lp_failures'] = team.lp_failures
        summary['estimate_clipped_steps'] = team.estimate_clipped
    if team.collision is not None:
        ca = team.collision
        seps = [r['min_separation'] for r in rows]
        summary['collision'] = {
            'min_separation': float(min(seps)), 'collisions': int(sum(v <= 0 for v in seps)),
            'stops': ca.stops.tolist(), 'max_held_steps': int(ca.max_held_steps),
            'moves_refused_total': int(ca.refused_total), 'fallback_steps': int(ca.fallbacks),
            'zone_updates': int(ca.zone_updates)}
    if out_dir is not None:
        os.makedirs(out_dir, exist_ok=True)
        with open(os.path.join(out_dir, 'metrics.csv'), 'w', newline='') as f:
            writer = csv.DictWriter(f, fieldnames=columns)
            writer.writeheader()
            writer.writerows(rows)
        coefficients.write(out_dir)
        with open(os.path.join(out_dir, 'summary.json'), 'w') as f:
            json.dump(summary, f, indent=1)
        if figures:
            from .figures import draw_all
            summary['figures'] = draw_all(out_dir, scenario, team, rows, snapshots,
                                          coefficients)
            with open(os.path.join(out_dir, 'summary.json'), 'w') as f:
                json.dump(summary, f, indent=1)
    summary['history'] = rows
    summary['snapshots'] = snapshots
    summary['coefficients'] = coefficients
    return summary


def _row(step, phase, m):
    row = {'step': step, 't': m.t, 'phase': phase, 'V': m.V, 'H': m.H,
           'mean_waypoint_error_true': m.mean_waypoint_error_true,
           'mean_waypoint_error_est': m.mean_waypoint_error_est,
           'param_error_integral': m.param_error_integral,
           'consensus_error': m.consensus_error}
    if m.margin_true is not None:
        row.update(margin_true=m.margin_true, margin_est=float(np.mean(m.margin_est)),
                   Z_mean=m.Z_mean, Z_max=m.Z_max, moving_fraction=m.moving_fraction,
                   mean_waypoint_error_moving_true=m.mean_waypoint_error_moving_true,
                   mean_waypoint_error_moving_est=m.mean_waypoint_error_moving_est)
        if len(m.margin_est) > 1:
            row.update({f'margin_est_r{r + 1}': float(v) for r, v in enumerate(m.margin_est)})
    if m.min_separation is not None:
        row.update(min_separation=m.min_separation, holding=m.holding,
                   collision_stops=m.collision_stops, moves_refused=m.moves_refused)
    return row


def _snap(team):
    snap = {'paths': team.paths(), 'robots': team.robot_pos.copy(),
            'targets': team.target.copy(), 'a_hat': team.a_hat.copy()}
    if team.persistent is not None:
        snap['Z'] = team.Z.copy()
    return snap


def field_errors(team):
    """
    Return the relative L2 error of each robot's estimated field.

    Over the whole region and over the area swept while learning: the grid points
    within ``rho_trunc`` of some robot's initial path, where the data lie (points with
    no basis function seen by any robot cannot be learned; Theorem 1 (ii) promises
    convergence only along the trajectory).
    """
    pts = team.grid.points
    wts = team.grid.weights
    phi = team.true_field(pts)
    swept = _swept_mask(pts, team.scenario.paths, team.scenario.basis.rho_trunc)
    out = {'whole_region': [], 'swept_area': [], 'swept_fraction': float(swept.mean())}
    for r in range(team.n_robots):
        d = team.estimated_field(pts, r) - phi
        out['whole_region'].append(float(np.sqrt((wts * d ** 2).sum() / (wts * phi ** 2).sum())))
        out['swept_area'].append(float(np.sqrt((wts * d ** 2)[swept].sum()
                                               / max((wts * phi ** 2)[swept].sum(), 1e-300))))
    return out


def _swept_mask(points, paths, radius):
    """Return the points within ``radius`` of any segment of any of ``paths``."""
    mask = np.zeros(len(points), dtype=bool)
    for p in paths:
        a = p
        b = np.roll(p, -1, axis=0)
        ab = b - a
        for j in range(len(p)):
            ap = points - a[j]
            den = max(float(ab[j] @ ab[j]), 1e-300)
            s = np.clip(ap @ ab[j] / den, 0.0, 1.0)
            d2 = ((ap - s[:, None] * ab[j]) ** 2).sum(axis=1)
            mask |= d2 <= radius ** 2
    return mask
