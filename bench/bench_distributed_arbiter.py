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
Benchmark: distributed arbitration over a delay x loss grid (issue 8, item 5).

For each network setting (delay in control periods, loss probability, with and without
look-ahead ``2 (d + 1) dt``) and policy, every trajectory set of
``config/collision_sets.yaml`` is run for ``--seeds`` random cases (speeds uniform in
``[v_max / 2, v_max]`` per segment, random collision-free starts outside the zones) for
``--steps`` periods with ``core.distributed_arbiter.simulate_distributed``. Measured from
the positions: a run has a *collision* if two safety disks ever overlap and a *deadlock*
if a robot stands still longer than ``3 sum_r T_r`` (the policy study's stall bound) or
completes no full lap; the fewest laps of any robot is printed. Also printed, per
robot-lap: stops, messages sent and lost;
the fraction of time robots stood; the longest stand [s]; and, for the zero-delay rows,
how many runs equal the central arbiter's step for step.

Usage::

    python bench/bench_distributed_arbiter.py [--quick] [--seeds N] [--steps N]
        [--jobs 2]
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from infopath_ros.core.collision.distributed_arbiter import (  # noqa: E402
    draw_speeds_and_starts, LossyNetwork, simulate_central, simulate_distributed)
from infopath_ros.core.collision.study import load_collision_sets  # noqa: E402
from infopath_ros.core.collision.zones import compute_collision_zones, PathTiming  # noqa: E402
import numpy as np  # noqa: E402

SETS = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config',
                    'collision_sets.yaml')


def _one(args):
    si, seed, delay, loss, ahead, policy, steps = args
    ts = load_collision_sets(SETS)[si]
    zones = compute_collision_zones(ts.paths, ts.safety_radius)
    sp, st = draw_speeds_and_starts(zones, np.random.default_rng([seed, si]),
                                    v_min=ts.v_max / 2, v_max=ts.v_max)
    la = 2 * (delay + 1) * ts.dt if ahead else 0.0
    net = LossyNetwork(delay, loss, np.random.default_rng([seed, si, 1]))
    kw = {'safety_radii': ts.safety_radius, 'dt': ts.dt, 'steps': steps, 'policy': policy,
          'zones': zones}
    res = simulate_distributed(ts.paths, sp, st, network=net, lookahead_s=la, **kw)
    pos = res.positions
    n = pos.shape[1]
    sep = min(np.linalg.norm(pos[:, i] - pos[:, j], axis=1).min()
              for i in range(n) for j in range(i + 1, n))
    moved = np.diff(res.progress, axis=0) > 1e-12
    still = 0
    for r in range(n):
        edges = np.concatenate([[-1], np.flatnonzero(moved[:, r]), [moved.shape[0]]])
        still = max(still, int(np.max(np.diff(edges)) - 1))
    periods = PathTiming(zones.paths, sp).periods
    stuck = still * ts.dt > 3 * periods.sum() or res.laps.min() < 1
    same = None
    if delay == 0 and loss == 0 and not ahead:
        c = simulate_central(ts.paths, sp, st, **kw)
        same = bool(np.allclose(c.progress, res.progress, rtol=0, atol=1e-12))
    laps = float(res.laps.sum())
    return {'collision': sep <= 2 * ts.safety_radius, 'deadlock': bool(stuck),
            'stops': int(res.stops.sum()), 'laps': laps, 'sent': res.messages_sent,
            'lost': res.messages_lost, 'stood': float(np.mean(~moved)),
            'longest': still * ts.dt, 'same': same, 'overruns': res.overruns,
            'min_laps': float(res.laps.min())}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seeds', type=int, default=5)
    ap.add_argument('--steps', type=int, default=6000)
    ap.add_argument('--jobs', type=int, default=1)
    ap.add_argument('--quick', action='store_true', help='2 seeds x 2000 steps')
    a = ap.parse_args(argv)
    if a.quick:
        a.seeds, a.steps = 2, 2000
    n_sets = len(load_collision_sets(SETS))
    grid = [(0, 0.0, False), (0, 0.0, True), (2, 0.0, False), (2, 0.0, True),
            (5, 0.0, False), (5, 0.0, True), (2, 0.1, True), (5, 0.1, True),
            (2, 0.3, True), (5, 0.3, True), (10, 0.3, True)]
    print(f'{n_sets} sets x {a.seeds} seeds x {a.steps} steps per row')
    print(f'{"policy":9s} {"delay":>5s} {"loss":>5s} {"ahead":>5s} {"coll":>4s} '
          f'{"dead":>4s} {"stops/lap":>9s} {"msgs/lap":>8s} {"lost/lap":>8s} '
          f'{"stood%":>6s} {"longest_s":>9s} {"min_laps":>8s} {"=central":>8s}')
    t0 = time.time()
    tot_runs = tot_coll = tot_dead = 0
    for policy in ('greedy', 'min_time'):
        for delay, loss, ahead in grid:
            jobs = [(si, seed, delay, loss, ahead, policy, a.steps)
                    for si in range(n_sets) for seed in range(a.seeds)]
            if a.jobs > 1:
                with ProcessPoolExecutor(a.jobs) as ex:
                    out = list(ex.map(_one, jobs, chunksize=2))
            else:
                out = [_one(j) for j in jobs]
            laps = sum(o['laps'] for o in out)
            coll = sum(o['collision'] or o['overruns'] > 0 for o in out)
            dead = sum(o['deadlock'] for o in out)
            same = [o['same'] for o in out if o['same'] is not None]
            tot_runs += len(out)
            tot_coll += coll
            tot_dead += dead
            print(f'{policy:9s} {delay:5d} {loss:5.2f} {str(ahead):>5s} {coll:4d} {dead:4d} '
                  f'{sum(o["stops"] for o in out) / laps:9.3f} '
                  f'{sum(o["sent"] for o in out) / laps:8.2f} '
                  f'{sum(o["lost"] for o in out) / laps:8.2f} '
                  f'{100 * np.mean([o["stood"] for o in out]):6.2f} '
                  f'{max(o["longest"] for o in out):9.2f} '
                  f'{min(o["min_laps"] for o in out):8.2f} '
                  f'{(f"{sum(same)}/{len(same)}" if same else "-"):>8s}', flush=True)
    print(f'runs {tot_runs}, collisions {tot_coll}, deadlocks {tot_dead}, '
          f'wall {time.time() - t0:.1f} s')


if __name__ == '__main__':
    main()
