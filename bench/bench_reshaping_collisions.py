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
Benchmark: randomized runs of reshaping paths under collision avoidance (issue 4, part 4).

Each run (``core.reshaping_zones.reshaping_run``) draws 2-5 robots on crossing paths of
12-28 waypoints, safety radii of 2-5 cm, speeds of 0.5-1.5 m/s, and moves every waypoint
every step (bounded random drifts and oscillations, capped at 0.9 times the robot's
speed), filtered by the rule of ``ReshapingArbiter``. Separation is measured from the
robots' positions after every step. A run counts as a *collision* if two safety disks
overlapped at some step, as a *deadlock* if a robot stood held for more than twice the
arbiter's patience (one slow lap), or if a robot completed no lap although its path
allows several in the run.

Prints runs, steps, collisions, deadlocks, the minimum separation, the longest wait,
stops, refused waypoint moves and the wall time. ``--quick`` runs 50 runs x 150 steps.
The issue asks for >= 1,000 runs with zero collisions and deadlocks (the default).

Usage::

    python bench/bench_reshaping_collisions.py [--quick] [--runs N] [--steps N] [--jobs 2]
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from infopath_ros.core.reshaping_zones import reshaping_run  # noqa: E402
import numpy as np  # noqa: E402


def _one(args):
    seed, steps, policy = args
    r = reshaping_run(seed, steps=steps, policy=policy)
    # A lap needs at most L / v_min; a robot with no lap in a run at least 2.5 times that
    # long waited (or was starved) far beyond its patience.
    return {'seed': seed, 'robots': len(r.laps), 'collisions': r.collisions,
            'min_separation': r.min_separation, 'max_held': r.max_held_steps,
            'patience': r.patience_steps, 'min_laps': int(r.laps.min()),
            'lap_bound': r.patience_steps, 'stops': r.stops, 'refused': r.refused_total,
            'fallbacks': r.fallbacks, 'zone_updates': r.zone_updates}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('--quick', action='store_true', help='50 runs x 150 steps')
    ap.add_argument('--runs', type=int, default=None)
    ap.add_argument('--steps', type=int, default=None)
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--seed', type=int, default=0, help='first seed')
    ap.add_argument('--policy', default='min_time')
    a = ap.parse_args(argv)
    runs = a.runs or (50 if a.quick else 1000)
    steps = a.steps or (150 if a.quick else 300)
    jobs = [(a.seed + k, steps, a.policy) for k in range(runs)]
    t0 = time.perf_counter()
    if a.jobs > 1:
        with ProcessPoolExecutor(a.jobs) as ex:
            res = list(ex.map(_one, jobs, chunksize=4))
    else:
        res = [_one(j) for j in jobs]
    wall = time.perf_counter() - t0
    coll = sum(r['collisions'] > 0 for r in res)
    dead_wait = [r for r in res if r['max_held'] > 2 * r['patience']]
    dead_laps = [r for r in res if r['min_laps'] == 0 and steps >= 2.5 * r['lap_bound']]
    dead = {r['seed'] for r in dead_wait + dead_laps}
    held_ratio = np.array([r['max_held'] / r['patience'] for r in res])
    print(f'runs: {runs}  steps/run: {steps}  policy: {a.policy}  robots: '
          f'{min(r["robots"] for r in res)}-{max(r["robots"] for r in res)}')
    print(f'robot-steps: {sum(r["robots"] for r in res) * steps}')
    print(f'collisions (runs with overlapping safety disks): {coll}')
    print(f'deadlocks (held > 2 x patience, or no lap in >= 2.5 slow laps): {len(dead)}'
          + (f'  seeds {sorted(dead)[:10]}' if dead else ''))
    print(f'min separation (centre distance - sum of safety radii): '
          f'{min(r["min_separation"] for r in res):.4g} m')
    print(f'longest wait: {max(r["max_held"] for r in res)} steps; '
          f'wait / patience: median {np.median(held_ratio):.2f}, max {held_ratio.max():.2f}')
    print(f'stops: {sum(r["stops"] for r in res)}  refused waypoint moves: '
          f'{sum(r["refused"] for r in res)}  last-resort steps: '
          f'{sum(r["fallbacks"] for r in res)}  zone recomputations: '
          f'{sum(r["zone_updates"] for r in res)}')
    print(f'wall time: {wall:.1f} s ({a.jobs} jobs)')
    return 0 if coll == 0 and not dead else 1


if __name__ == '__main__':
    sys.exit(main())
