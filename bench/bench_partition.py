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
Benchmark of the per-step cost of the joint Voronoi partition and its cell moments.

Three implementations process the same sequences of site positions:

* ``incremental``: ``GridPartition.update`` (certified incremental relabelling);
* ``full kdtree``: full ``cKDTree`` relabelling of the grid + full ``bincount`` moments;
* ``reference``: the thesis's way, exact polygon cells then 7x7 quadrature per cell
  (``bench/reference_cells.py``).

Two kinds of motion:

* ``lloyd``: damped Lloyd iterations, ``p <- p + 0.3 (C - p)``, from a zig-zag or
  random sites (large steps at first, then geometrically shrinking);
* ``engine``: the waypoints of the real path-shaping phase, ``Team.step(shaping=True)``
  on the ch. 4 scenario with 10 x 24 waypoints (after the learning lap): the robots
  start on one zig-zag (clusters of ten waypoints 5 mm apart), the control law moves
  every waypoint ``K dt = 0.9`` of the way to its target, capped, and they keep
  creeping for long. This is the workload of the issue's <= 3 ms per step target.

The table gives ms per update (median / mean) over the whole run, then for the engine
case per window of steps. Measured with this script (one core of a shared 2-core
machine, load average ~2.5; the Lloyd cases 300 steps, the engine 1000)::

    case            incremental    full kdtree    reference 7x7
    10x28@128^2     0.25 / 0.63    7.9 / 6.6       85 / 99
    240 rand@100^2  0.17 / 0.22    2.4 / 2.4       66 / 71
    240 rand@256^2  0.61 / 0.90    15 / 15         64 / 64
    240 zig@256^2   0.68 / 0.95    15 / 15         66 / 80
    240 engine@256  1.36 / 2.63    16 / 17         63 / 66

    engine steps   incremental    requeried  scanned  changed   (before: median / mean)
    0-50           8.8 / 11.8     35114      16360    6987      16 / 20
    50-200         3.4 / 4.5      24212       4542    1587      10 / 10
    200-500        2.0 / 2.5      17983       2331     632      8.5 / 8.9
    500-1000       1.0 / 1.3       9993        969     242      4.7 / 5.9

("before": the previous certificate, tile-neighbourhood motion bounds and a k-nearest
candidate search, on the same trajectory.) ``requeried`` counts the points whose
certificate failed and were re-decided, ``scanned`` those of them compared with their
whole candidate list, ``changed`` those whose owner changed. The early engine steps
are expensive because the waypoints start in clusters and move far.

Single core (thread variables set before numpy is imported). Usage::

    python bench/bench_partition.py [--quick] [--steps N] [--json FILE]
"""
import os

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_var] = '1'

import argparse  # noqa: E402,I100
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(_HERE))     # run from a checkout, package not installed
sys.path.insert(0, _HERE)

from infopath_ros.core.field import Region, TruncatedGaussianBasis  # noqa: E402,I100
from infopath_ros.core.partition import (DEFAULT_RESOLUTION, GridPartition,  # noqa: E402
                                         QuadratureGrid)
from reference_cells import reference_moments  # noqa: E402

CONFIG = os.path.join(os.path.dirname(_HERE), 'config')
WINDOWS = ((0, 50), (50, 200), (200, 500), (500, 1000))


def zigzag_layout(robots, per_robot, rng):
    """Return ``robots`` zig-zag paths, one per horizontal strip of the unit square."""
    out = []
    t = np.linspace(0.0, 1.0, per_robot, endpoint=False)
    for r in range(robots):
        y0, y1 = r / robots, (r + 1) / robots
        x = 0.05 + 0.9 * (0.5 - 0.5 * np.cos(2 * np.pi * t))
        y = y0 + (y1 - y0) * (0.2 + 0.6 * (np.arange(per_robot) % 2))
        out.append(np.column_stack([x, y]))
    p = np.concatenate(out)
    return p + rng.normal(0.0, 1e-4, p.shape)


def lloyd_trajectory(grid, basis, a, p0, steps, damping=0.3):
    """Return the positions ``(steps + 1, n, 2)`` of damped Lloyd iterations."""
    part = GridPartition(grid, basis, p0)
    p = np.array(p0, dtype=float)
    traj = [p]
    for _ in range(steps):
        m = part.km @ a
        c = (part.kl @ a) / np.where(m > 0, m, np.inf)[:, None]
        c = np.where(m[:, None] > 0, c, p)
        p = p + damping * (c - p)
        part.update(p)
        traj.append(p)
    return np.array(traj)


def engine_trajectory(resolution, steps):
    """Return the region, basis and waypoints ``(steps + 1, n, 2)`` of the engine's shaping."""
    from infopath_ros.core.engine import Team
    from infopath_ros.core.scenario import load_scenario
    sc = load_scenario(os.path.join(CONFIG, 'ch4_multi_ipc.yaml'),
                       overrides={'robots.path.zigzag.n': 24,
                                  'quadrature.resolution': resolution})
    team = Team(sc)
    while np.any(team.laps < 1):
        team.step(shaping=False)
    traj = [team.waypoints.copy()]
    for _ in range(steps):
        team.step(shaping=True)
        traj.append(team.waypoints.copy())
    return sc.region, sc.basis, sc.a_true, np.array(traj)


class FullKDTree:
    """Plain full relabelling with a k-d tree and full moments at every step."""

    def __init__(self, grid, basis, n):
        rows, cols, vals = basis.evaluate_sparse(grid.points)
        q = grid.points[rows]
        wk = vals * grid.weights[rows]
        self.rows, self.cols, self.n, self.m = rows, cols, n, basis.size
        self.vals = [wk, wk * q[:, 0], wk * q[:, 1], wk * (q ** 2).sum(axis=1)]
        self.grid = grid

    def step(self, p):
        labels = cKDTree(p).query(self.grid.points)[1]
        key = labels[self.rows] * self.m + self.cols
        mom = [np.bincount(key, weights=v, minlength=self.n * self.m) for v in self.vals]
        area = np.bincount(labels, weights=self.grid.weights, minlength=self.n)
        return labels, mom, area


def _ms(ts):
    ts = np.asarray(ts) * 1e3
    return {'median_ms': float(np.median(ts)), 'mean_ms': float(ts.mean()),
            'max_ms': float(ts.max())}


def run_case(name, region, basis, a, p0, resolution, steps, ref_every, traj=None):
    grid = QuadratureGrid.from_region(region, resolution)
    if traj is None:
        traj = lloyd_trajectory(grid, basis, a, p0, steps)
    n = traj.shape[1]

    part = GridPartition(grid, basis, traj[0])
    t_inc, requeried, scanned, changed = [], [], [], []
    for p in traj[1:]:
        t0 = time.perf_counter()
        part.update(p)
        t_inc.append(time.perf_counter() - t0)
        requeried.append(part.stats['requeried'])
        scanned.append(part.stats['scanned'])
        changed.append(part.stats['changed'])

    full = FullKDTree(grid, basis, n)
    t_full = []
    for p in traj[1:]:
        t0 = time.perf_counter()
        labels, _, _ = full.step(p)
        t_full.append(time.perf_counter() - t0)
    exact = bool(np.array_equal(labels, part.labels))

    t_ref = []
    for p in traj[1::ref_every]:
        t0 = time.perf_counter()
        km_ref, kl_ref, _, _ = reference_moments(p, region, basis)
        t_ref.append(time.perf_counter() - t0)
    m_ref = km_ref @ a
    m_grid = part.km @ a
    mass_dev = float(np.abs(m_grid - m_ref).max() / m_ref.mean())

    windows = [{'window': [lo, hi], 'incremental': _ms(t_inc[lo:hi]),
                'requeried': float(np.mean(requeried[lo:hi])),
                'scanned': float(np.mean(scanned[lo:hi])),
                'changed': float(np.mean(changed[lo:hi]))}
               for lo, hi in WINDOWS if hi <= len(t_inc)]
    return {'case': name, 'n': n, 'resolution': resolution, 'grid_points': grid.size,
            'steps': len(t_inc), 'incremental': _ms(t_inc), 'full_kdtree': _ms(t_full),
            'windows': windows,
            'reference': dict(_ms(t_ref), steps_timed=len(t_ref)),
            'mean_requeried': float(np.mean(requeried)),
            'late_requeried': float(np.mean(requeried[-steps // 3:])),
            'mean_changed': float(np.mean(changed)), 'labels_match_full': exact,
            'final_mass_dev_vs_reference': mass_dev}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--quick', action='store_true', help='30 steps, reference every 5th')
    ap.add_argument('--steps', type=int, default=None, help='Lloyd steps (default 300)')
    ap.add_argument('--json', metavar='FILE', help='write the numbers to FILE')
    args = ap.parse_args(argv)
    steps = args.steps or (30 if args.quick else 300)
    ref_every = 5 if args.quick else 1

    region = Region.unit_square()
    basis = TruncatedGaussianBasis.grid(region, (5, 5), 0.4, 0.2)   # SPEC §9 ch4
    rng = np.random.default_rng(0)
    a = np.full(basis.size, 60.0)
    random240 = rng.random((240, 2))
    cases = [
        ('10x28 zig-zag', zigzag_layout(10, 28, rng), DEFAULT_RESOLUTION),
        ('240 random', random240, 100),
        ('240 random', random240, 256),
        ('240 zig-zag', zigzag_layout(10, 24, rng), 256),
    ]
    results = []
    for name, p0, res in cases:
        results.append(run_case(name, region, basis, a, p0, res, steps, ref_every))
    eng_steps = 200 if args.quick else max(steps, 1000)
    e_region, e_basis, e_a, traj = engine_trajectory(256, eng_steps)
    results.append(run_case('240 engine', e_region, e_basis, e_a, None, 256, eng_steps,
                            max(1, eng_steps // 20), traj=traj))

    hdr = (f'{"case":<15}{"n":>5}{"grid":>7}  {"incremental":>17}  {"full kdtree":>17}  '
           f'{"reference 7x7":>17}  {"requeried":>10}{"late":>7}{"changed":>8}')
    print(f'ms per step, median / mean, {steps} damped-Lloyd steps ({eng_steps} engine '
          'steps), single core')
    print(hdr)
    print('-' * len(hdr))
    for r in results:
        def mm(k):
            return f'{r[k]["median_ms"]:7.2f} / {r[k]["mean_ms"]:7.2f}'
        print(f'{r["case"]:<15}{r["n"]:>5}{r["resolution"]:>5}^2  {mm("incremental")}  '
              f'{mm("full_kdtree")}  {mm("reference")}  {r["mean_requeried"]:>10.0f}'
              f'{r["late_requeried"]:>7.0f}{r["mean_changed"]:>8.1f}')
    for r in results:
        for w in r['windows']:
            if r['case'] == '240 engine':
                lo, hi = w['window']
                print(f'  engine steps {lo:>4}-{hi:<4}: {w["incremental"]["median_ms"]:6.2f} / '
                      f'{w["incremental"]["mean_ms"]:6.2f} ms, requeried {w["requeried"]:7.0f}, '
                      f'scanned {w["scanned"]:6.0f}, changed {w["changed"]:6.0f}')
    print('labels equal to full relabelling at the last step:',
          all(r['labels_match_full'] for r in results))
    print('largest per-cell mass deviation grid vs reference (last step, / mean mass):',
          ', '.join(f'{r["final_mass_dev_vs_reference"]:.3f}' for r in results))
    if args.json:
        with open(args.json, 'w') as fh:
            json.dump({'steps': steps, 'results': results}, fh, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
