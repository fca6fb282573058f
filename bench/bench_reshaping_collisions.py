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
overlapped at some step, as a *deadlock* if a robot stood held for more than ``N`` times
the arbiter's patience (one slow lap): the bound of the argument in
``core/collision/reshaping_zones.py`` (a patience of policy waits, then at most ``N - 1`` robots
ahead in the queue, each inside the zone for at most one lap). ``--long`` extra runs of
crowded teams (4-5 robots, ``--long-steps`` steps, several slow laps) also count as
deadlocked if some robot completes no lap.

Prints runs, steps, collisions, deadlocks, the minimum separation, the longest wait,
stops, refused waypoint moves and the wall time. ``--quick`` runs 50 runs x 150 steps
and 4 long runs.
The issue asks for >= 1,000 runs with zero collisions and deadlocks (the default).

Usage::

    python bench/bench_reshaping_collisions.py [--quick] [--runs N] [--steps N] [--jobs 2]
        [--long N] [--long-steps N]
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from infopath_ros.core.collision.reshaping_zones import reshaping_run  # noqa: E402
import numpy as np  # noqa: E402


def _one(args):
    seed, steps, policy, n_robots = args
    r = reshaping_run(seed, steps=steps, policy=policy, n_robots=n_robots)
    return {'seed': seed, 'robots': len(r.laps), 'collisions': r.collisions,
            'min_separation': r.min_separation, 'max_held': r.max_held_steps,
            'patience': r.patience_steps, 'min_laps': int(r.laps.min()), 'stops': r.stops,
            'refused': r.refused_total, 'fallbacks': r.fallbacks,
            'zone_updates': r.zone_updates}


def _map(jobs, n_jobs):
    if n_jobs > 1:
        with ProcessPoolExecutor(n_jobs) as ex:
            return list(ex.map(_one, jobs, chunksize=4))
    return [_one(j) for j in jobs]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('--quick', action='store_true', help='50 runs x 150 steps')
    ap.add_argument('--runs', type=int, default=None)
    ap.add_argument('--steps', type=int, default=None)
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--seed', type=int, default=0, help='first seed')
    ap.add_argument('--policy', default='min_time')
    ap.add_argument('--long', type=int, default=20, help='long runs (laps checked)')
    ap.add_argument('--long-steps', type=int, default=1500)
    a = ap.parse_args(argv)
    runs = a.runs if a.runs is not None else (50 if a.quick else 1000)
    steps = a.steps or (150 if a.quick else 300)
    n_long = 4 if a.quick else a.long
    t0 = time.perf_counter()
    res = _map([(a.seed + k, steps, a.policy, None) for k in range(runs)], a.jobs)
    wall = time.perf_counter() - t0
    t1 = time.perf_counter()
    # Long runs of crowded teams (4-5 robots): every robot must keep lapping.
    long = _map([(a.seed + 10 ** 6 + k, a.long_steps, a.policy, 4 + k % 2)
                 for k in range(n_long)], a.jobs)
    wall_long = time.perf_counter() - t1
    coll = sum(r['collisions'] > 0 for r in res + long)
    dead = sorted({r['seed'] for r in res + long
                   if r['max_held'] > r['robots'] * r['patience']}
                  | {r['seed'] for r in long if r['min_laps'] < 1})
    print(f'collisions (runs with overlapping safety disks, all runs): {coll}')
    print(f'deadlocks (a robot held > N x patience, or a long-run robot without a lap): '
          f'{len(dead)}' + (f'  seeds {dead[:10]}' if dead else ''))
    print(f'min separation (centre distance - sum of safety radii): '
          f'{min(r["min_separation"] for r in res + long):.4g} m')
    if long:
        print(f'long runs: {n_long} x {a.long_steps} steps (4-5 robots): fewest laps of a '
              f'robot {min(r["min_laps"] for r in long)}, longest wait '
              f'{max(r["max_held"] for r in long)} steps, wall {wall_long:.1f} s')
    if not res:
        return 0 if coll == 0 and not dead else 1
    held_ratio = np.array([r['max_held'] / r['patience'] for r in res])
    worst = max(res, key=lambda r: r['max_held'] / r['patience'])
    print(f'runs: {runs}  steps/run: {steps}  policy: {a.policy}  robots: '
          f'{min(r["robots"] for r in res)}-{max(r["robots"] for r in res)}  '
          f'robot-steps: {sum(r["robots"] for r in res) * steps}')
    print(f'longest wait: {max(r["max_held"] for r in res)} steps; wait / patience: '
          f'median {np.median(held_ratio):.2f}, max {held_ratio.max():.2f} '
          f'(seed {worst["seed"]}, {worst["robots"]} robots)')
    print(f'stops: {sum(r["stops"] for r in res)}  refused waypoint moves: '
          f'{sum(r["refused"] for r in res)}  last-resort steps: '
          f'{sum(r["fallbacks"] for r in res)}  zone recomputations: '
          f'{sum(r["zone_updates"] for r in res)}')
    print(f'wall time: {wall:.1f} s ({a.jobs} jobs)')
    return 0 if coll == 0 and not dead else 1


if __name__ == '__main__':
    sys.exit(main())
