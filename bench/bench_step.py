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
Benchmark of a whole path-shaping step of the engine (issue: <= 3 ms, 240 waypoints, 256^2).

A step is what ``Team.step(shaping=True)`` does: measurement, the control law (4.10),
``b`` (4.14), the adaptation step, moving the waypoints, the robots' traversal and the
incremental partition update with its cell moments, plus the SPEC §5 metrics. Cases:

* ``ch4``: the ch. 4 team (10 robots x 28 = 280 waypoints) on its own 256^2 grid;
* ``240@100``, ``240@256``: 10 robots x 24 waypoints on 100^2 and 256^2 grids, all
  starting on (almost) the same zig-zag as in ch. 4 - the hardest start for the
  partition, since ten waypoints sit within millimetres of each other;
* ``240@256s``: 10 x 24 waypoints on 256^2, each robot starting on its own part of the
  square (the ch. 5 layout), under the plain informative controller.

Each case first flies its learning lap (not timed), then times 1000 path-shaping steps
and reports the median and mean over all of them and over windows of the run (early
steps move the waypoints far and cost most).
Side by side in the same run, the same step with the cell moments computed the
thesis's way (exact polygon cells, then a 7x7 quadrature per cell,
``bench/reference_cells.py``), timed over fewer steps because it is slow. Finally the
wall time of ``infopath sim`` on the ch. 2 scenario (target < 30 s).

Single core: the thread variables are set before numpy is imported. Usage::

    python bench/bench_step.py [--quick] [--json FILE]
"""

import os

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_var] = '1'

import argparse  # noqa: E402,I100
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import yaml  # noqa: E402

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(_HERE))     # run from a checkout, package not installed
sys.path.insert(0, _HERE)

from infopath_ros.core.engine import Team  # noqa: E402,I100
from infopath_ros.core.scenario import load_scenario, parse_scenario  # noqa: E402
from infopath_ros.sim.runner import run  # noqa: E402
from reference_cells import reference_moments  # noqa: E402

CONFIG = os.path.join(os.path.dirname(_HERE), 'config')


class ReferencePartition:
    """The thesis's cell integrals behind the ``GridPartition`` interface the engine uses."""

    def __init__(self, region, basis, positions):
        self.region, self.basis = region, basis
        self.update(positions)

    def update(self, positions):
        self.km, self.kl, self.kq, self.area = reference_moments(positions, self.region,
                                                                 self.basis)


def _learned_team(path, overrides):
    sc = _scenario(path, overrides)
    team = Team(sc)
    while np.any(team.laps < sc.learning_laps):
        team.step(shaping=False)
    return sc, team


def _scenario(path, overrides):
    """Load a scenario; ``overrides['-persistent']`` turns persistent sensing off."""
    overrides = dict(overrides)
    speed = overrides.pop('-persistent', None)
    if speed is None:
        return load_scenario(path, overrides=overrides)
    with open(path) as f:
        data = yaml.safe_load(f)
    data.pop('persistent')
    for robot in data['robots']:
        robot['speed'] = speed
    data.setdefault('quadrature', {})['resolution'] = overrides.pop('quadrature.resolution')
    return parse_scenario(data)


def _time_steps(team, steps):
    ts = []
    for _ in range(steps):
        t0 = time.perf_counter()
        team.step(shaping=True)
        ts.append(time.perf_counter() - t0)
    return np.array(ts) * 1e3


def run_case(name, path, overrides, steps, ref_steps):
    sc, team = _learned_team(path, overrides)
    n = len(team.waypoints)
    inc = _time_steps(team, steps)
    sc, ref_team = _learned_team(path, overrides)
    ref_team.partition = ReferencePartition(sc.region, sc.basis, ref_team.waypoints)
    ref_team._refresh_cells()
    ref = _time_steps(ref_team, ref_steps)
    windows = [(a, b) for a, b in ((0, 50), (50, 200), (200, 500), (500, 1000)) if a < steps]
    return {'case': name, 'waypoints': n, 'grid': f'{team.grid.resolution}^2',
            'steps': steps, 'incremental_median_ms': float(np.median(inc)),
            'incremental_mean_ms': float(inc.mean()),
            'incremental_first50_mean_ms': float(inc[:50].mean()),
            'windows': [{'steps': f'{a}-{min(b, steps)}',
                         'median_ms': float(np.median(inc[a:b])),
                         'mean_ms': float(inc[a:b].mean())} for a, b in windows],
            'reference_steps': ref_steps, 'reference_median_ms': float(np.median(ref)),
            'speedup_median': float(np.median(ref) / np.median(inc))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--quick', action='store_true',
                    help='60 steps per case (the early, fast-moving ones), 5 reference steps')
    ap.add_argument('--json', metavar='FILE', help='write the numbers to FILE')
    args = ap.parse_args(argv)
    steps, ref_steps = (60, 5) if args.quick else (1000, 20)
    ch4 = os.path.join(CONFIG, 'ch4_multi_ipc.yaml')
    n24 = {'robots.path.zigzag.n': 24}
    cases = [
        ('ch4', ch4, {'quadrature.resolution': 256}),
        ('240@100', ch4, dict(n24, **{'quadrature.resolution': 100})),
        ('240@256', ch4, dict(n24, **{'quadrature.resolution': 256})),
        # the ch. 5 team's layout (each robot zig-zags its own part of the square),
        # flown by the plain informative controller at 4 m/s
        ('240@256s', os.path.join(CONFIG, 'ch5_multi_pic.yaml'),
         {'-persistent': 4.0, 'quadrature.resolution': 256}),
    ]
    rows = []
    for name, path, ov in cases:
        rows.append(run_case(name, path, ov, steps, ref_steps))
        r = rows[-1]
        print(f'{r["case"]:>8} {r["waypoints"]:4d} wp {r["grid"]:>6}: '
              f'median {r["incremental_median_ms"]:6.2f} ms, mean {r["incremental_mean_ms"]:6.2f}'
              f' ms (first 50: {r["incremental_first50_mean_ms"]:6.2f}) | reference 7x7 per '
              f'cell: median {r["reference_median_ms"]:7.1f} ms | x{r["speedup_median"]:.0f}',
              flush=True)
        print('         by shaping steps: ' + ', '.join(
            f'{w["steps"]}: {w["median_ms"]:.2f}/{w["mean_ms"]:.2f}' for w in r['windows'])
            + ' (median/mean ms)', flush=True)
    t0 = time.perf_counter()
    run(load_scenario(os.path.join(CONFIG, 'ch2_single_ipc.yaml')), None, quiet=True,
        figures=False)
    ch2_s = time.perf_counter() - t0
    print(f'infopath sim ch2 (1165 steps, no figures): {ch2_s:.1f} s (target < 30 s)')
    if args.json:
        with open(args.json, 'w') as f:
            json.dump({'cases': rows, 'ch2_sim_s': ch2_s}, f, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
