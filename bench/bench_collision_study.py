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
Benchmark of the full stopping-policy study (thesis §6.6.1).

Runs ``config/collision_sets.yaml``: 6 sets x 100 cases x 5 policies x 10,000 steps
(3,000 instances) with ``--jobs`` worker processes, and prints the instance count, the
steps, the wall time, the collision/deadlock totals and the policy ranking next to the
thesis's (All-Time first, Min-Time second), with what explains the difference: the
sole first places and the ties (ties share the best rank), the first places with ties
broken in the thesis's listing order, and each policy's mean standing time (see the
"Ranking vs the thesis" notes of :mod:`infopath_ros.core.collision.study`). ``--quick``
runs 6 sets x 10 cases x 2,000 steps. Target: <= 60 s for the full study on a 2-core
machine, aim <= 30 s. Measured with ``--jobs 2``: 28-31 s wall, 44-46 s CPU (at load
averages 1.2-3.5 from other work); before the sets were batched together and the cases
split across workers: 63 s wall, 61 s CPU. About half of the CPU is the arbiter's
per-event Python, so with one free core the study takes ~45 s.

Usage::

    python bench/bench_collision_study.py [--quick] [--jobs 2] [--cases N] [--steps N]
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from infopath_ros.core.collision.arbiter import POLICIES  # noqa: E402
from infopath_ros.core.collision.study import (  # noqa: E402
    load_collision_sets, rank_policies, run_study)
import numpy as np  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('--quick', action='store_true', help='10 cases x 2,000 steps')
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--cases', type=int, default=None)
    ap.add_argument('--steps', type=int, default=None)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--sets', default=os.path.join(os.path.dirname(__file__), '..', 'config',
                                                   'collision_sets.yaml'))
    a = ap.parse_args(argv)
    cases = a.cases or (10 if a.quick else 100)
    steps = a.steps or (2000 if a.quick else 10000)
    sets = load_collision_sets(a.sets)
    t0 = time.perf_counter()
    out = run_study(sets, n_cases=cases, steps=steps, jobs=a.jobs, seed=a.seed)
    wall = time.perf_counter() - t0
    margins, stood, coll, dead, inst = [], [], 0, 0, 0
    for ts in sets:
        res = out[ts.name]
        inst += len(res)
        coll += sum(r.collisions > 0 for r in res)
        dead += sum(r.deadlocks > 0 or r.graph_cycles > 0 for r in res)
        margins.append(np.array([[r.empirical_margin for r in res if r.case == c]
                                 for c in range(cases)]))
        stood.append(np.array([[r.stopped_s for r in res if r.case == c]
                               for c in range(cases)]))
    M = np.vstack(margins)
    _, counts, wins = rank_policies(M)
    top = M >= M.max(axis=1, keepdims=True) - 1e-12
    sole = top & (top.sum(axis=1, keepdims=True) == 1)
    listing = np.bincount(top.argmax(axis=1), minlength=len(POLICIES))
    stand = np.vstack(stood).mean(axis=0)
    print(f'instances {inst}  steps {steps}  jobs {a.jobs}  wall {wall:.1f} s  '
          f'({inst * steps / wall:.3g} instance-steps/s)')
    print(f'collision instances {coll}  deadlock instances {dead}  '
          f'speed profiles {out["_speed_sources"]}')
    order = sorted(range(len(POLICIES)), key=lambda i: (-counts[i, 0], -wins[i].sum()))
    print('ranking counts (1st..5th; ties share the best rank):')
    for i in order:
        print(f'  {POLICIES[i]:13s} {counts[i].tolist()}  head-to-head wins '
              f'{int(wins[i].sum()):4d}  sole first {int(sole[:, i].sum()):3d}  first with '
              f'ties to the earlier-listed {int(listing[i]):3d}  mean standing '
              f'{stand[i]:.2f} s')
    print(f'cases with a tie for first: {int((top.sum(axis=1) > 1).sum())} of {len(M)}')
    i_at, i_mt = POLICIES.index('all_time'), POLICIES.index('min_time')
    print(f'all_time vs min_time: {int(wins[i_at, i_mt])} : {int(wins[i_mt, i_at])}')
    print(f'ours by first places: {[POLICIES[i] for i in order]}')
    print("thesis:               ['all_time', 'min_time', ...]")
    return 0


if __name__ == '__main__':
    sys.exit(main())
