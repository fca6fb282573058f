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
Benchmark of the max-margin speed LP (LP-S) and its envelope gradient (SPEEDLP §5.3, §6).

Cases:

* ``team``: the thesis's ch. 5 team, 10 robots x 24 segments (closed zig-zags, one per
  cell of a 5 x 2 partition of the unit square), 8 x 8 POIs, rho = 0.08;
* ``single-400``: one robot, 400 segments (a closed 10-row lawnmower), 20 x 20 POIs.

For each case: median wall-clock ms of ``solve_max_margin`` without and with the
gradient (geometry + assembly + HiGHS + recovery [+ gradient]; the geometry cache is
emptied before every call, as when the paths move every step), the LP again on unmoved
paths (the cache serves the geometry, as in the learning phase), and the cost of the same
gradient by central finite differences of re-solved LPs (timed on a subset of the
coordinates in the same run and extrapolated to all of them), with the speed-up and
the agreement of the two gradients.  Target: <= 5 ms for ``team`` with the gradient.

Then the solves the simulator and the persistent nodes make (SPEEDLP §9), each from a
``WarmStart`` that holds the last basis: ``warm, estimate moved`` (learning: the paths
stand still, so their geometry stays cached, and ``phi`` moves by 0.1 % between calls;
the flown profile's two stages and the gradient), ``warm, paths moved`` (shaping: every
waypoint moves by up to 0.3 mm from the base paths, new paths every call),
``warm value`` (the margin guard's trial solve: paths moved, value and active POIs only)
and ``cold flown`` (the flown profile's two stages from no basis).  Target of the warm
solve where the last solution can be reused (estimate moved): <= 1 ms for ``team``; the
moved-paths solve is reported against the same 1 ms.

Single core (thread variables set before numpy is imported).  Usage::

    python bench/bench_speed_lp.py [--quick] [--json FILE]
"""

import os

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_var] = '1'

import argparse  # noqa: E402,I100
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(_HERE))     # run from a checkout, package not installed

from infopath_ros.core import speed_lp  # noqa: E402,I100
from infopath_ros.core.speed_lp import solve_max_margin, WarmStart  # noqa: E402
from infopath_ros.resources import emit_table, provenance  # noqa: E402

TARGET_TEAM_MS = 5.0
TARGET_WARM_MS = 1.0


def team_instance(rng):
    """Return the ch. 5 team: 10 closed 24-waypoint zig-zags on a 5 x 2 cell layout."""
    paths = []
    for r in range(10):
        x0, y0 = 0.2 * (r % 5), 0.5 * (r // 5)
        ys = y0 + np.linspace(0.04, 0.46, 12)
        up = np.c_[x0 + np.where(np.arange(12) % 2 == 0, 0.03, 0.09), ys]
        down = np.c_[x0 + np.where(np.arange(12) % 2 == 0, 0.17, 0.11), ys[::-1]]
        path = np.vstack([up, down]) + rng.normal(0, 0.004, (24, 2))
        paths.append(path)
    g = (np.arange(8) + 0.5) / 8
    pois = np.array([[x, y] for y in g for x in g])
    phi = rng.uniform(0.5, 1.5, len(pois))
    return {'paths': paths, 'pois': pois, 'phi': phi, 'c': 20.0,
            'rho': 0.08, 'v_min': 0.1, 'v_max': 1.0}


def single_instance(rng):
    """Return one robot on a 400-waypoint closed lawnmower with 20 x 20 POIs."""
    xs = np.linspace(0.04, 0.96, 38)
    rows = [np.c_[xs if k % 2 == 0 else xs[::-1], np.full(38, 0.05 + 0.1 * k)]
            for k in range(10)]
    back = np.c_[np.full(20, 0.01), np.linspace(0.95, 0.05, 20)]   # return leg
    path = np.vstack(rows + [back]) + rng.normal(0, 0.002, (400, 2))
    g = (np.arange(20) + 0.5) / 20
    pois = np.array([[x, y] for y in g for x in g])
    phi = rng.uniform(0.5, 1.5, len(pois))
    return {'paths': [path], 'pois': pois, 'phi': phi, 'c': 20.0,
            'rho': 0.08, 'v_min': 0.1, 'v_max': 1.0}


def _solve_moved(inst, **kw):
    """Solve as on paths that moved since the last solve: no cached geometry."""
    speed_lp._GEOMETRY_CACHE.clear()
    return _solve(inst, **kw)


def _solve(inst, **kw):
    return solve_max_margin(inst['paths'], inst['pois'], inst['phi'], inst['c'], inst['rho'],
                            inst['v_min'], inst['v_max'], **kw)


def _median_ms(fns, reps):
    """Median ms of each function; calls are interleaved so load noise hits all alike."""
    for fn in fns:
        fn()                                    # warm-up (imports, caches)
    times = [[] for _ in fns]
    for _ in range(reps):
        for k, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return [1e3 * float(np.median(t)) for t in times]


def run_case(name, inst, *, reps, fd_coords, rng, step=1e-6):
    """Time one case; return a result dict."""
    prof = _solve(inst, with_gradient=True)
    n_coords = 2 * sum(len(p) for p in inst['paths'])
    lp_ms, grad_ms, same_ms = _median_ms([lambda: _solve_moved(inst),
                                          lambda: _solve_moved(inst, with_gradient=True),
                                          lambda: _solve(inst)], reps)
    # Finite differences on a random subset of coordinates, timed in the same run.
    robots = np.repeat(np.arange(len(inst['paths'])), [2 * len(p) for p in inst['paths']])
    pick = rng.choice(n_coords, size=min(fd_coords, n_coords), replace=False)
    offsets = np.concatenate([[0], np.cumsum([2 * len(p) for p in inst['paths']])])
    fd, an = [], []
    t0 = time.perf_counter()
    for idx in pick:
        r = robots[idx]
        k, d = divmod(idx - offsets[r], 2)
        vals = []
        for sgn in (1, -1):
            paths = [p.copy() for p in inst['paths']]
            paths[r][k, d] += sgn * step
            vals.append(_solve(dict(inst, paths=paths)).margin)
        fd.append((vals[0] - vals[1]) / (2 * step))
        an.append(prof.gradient.waypoints[r][k, d])
    fd_ms = 1e3 * (time.perf_counter() - t0) * n_coords / len(pick)
    warm = _warm_cases(inst, reps)
    fd, an = np.array(fd), np.array(an)
    rel = float(np.linalg.norm(fd - an) / max(np.linalg.norm(fd), 1e-300))
    return {'case': name, 'robots': len(inst['paths']),
            'segments': int(sum(len(p) for p in inst['paths'])), 'pois': len(inst['pois']),
            'margin': prof.margin, 'uncovered': int(prof.uncovered_pois.size),
            'lp_ms': lp_ms, 'lp_grad_ms': grad_ms, 'lp_same_paths_ms': same_ms,
            'fd_grad_ms': fd_ms,
            'fd_coords_timed': int(len(pick)), 'speedup': fd_ms / grad_ms,
            'grad_rel_err': rel, 'reps': reps, **warm}


def _warm_cases(inst, reps):
    """Time the warm-started solves of SPEEDLP §9 (see the module docstring)."""
    phis = [inst['phi'], inst['phi'] * 1.001]
    # A shaping step: each waypoint moves by at most dt x its speed cap (~0.3 mm on ch. 5).
    # Each call of a moved case gets paths of its own, so their geometry is never cached
    # (as in shaping), while the learning case's stays cached between its calls (as in
    # learning, where the paths stand still); emptying the whole cache before the moved
    # calls made the learning case pay the geometry too.
    jitter = np.random.default_rng(1)

    def moved():
        return dict(inst, paths=[p + jitter.uniform(-3e-4, 3e-4, p.shape)
                                 for p in inst['paths']])
    stores = [WarmStart() for _ in range(3)]
    turn = [0]

    def learning():
        turn[0] ^= 1
        return _solve(dict(inst, phi=phis[turn[0]]), with_gradient=True, flown=True,
                      warm=stores[0])

    fns = [learning,
           lambda: _solve(moved(), with_gradient=True, flown=True, warm=stores[1]),
           lambda: _solve(moved(), warm=stores[2]),
           lambda: _solve(moved(), with_gradient=True, flown=True)]
    rhs, paths, value, cold = _median_ms(fns, reps)
    solves = max(1, stores[1].warm + stores[1].cold)
    return {'warm_estimate_moved_ms': rhs, 'warm_paths_moved_ms': paths,
            'warm_value_ms': value, 'cold_flown_ms': cold,
            'warm_iterations_per_solve': stores[1].iterations / solves}


def main(argv=None):
    """Run the benchmark, print the table, optionally write JSON; 0 if the target is met."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='fewer repetitions')
    parser.add_argument('--json', metavar='FILE', help='write the results as JSON')
    parser.add_argument('--markdown', metavar='FILE',
                        help='append the results as a Markdown table to FILE')
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    reps = 20 if args.quick else 200
    fd_coords = 10 if args.quick else 60
    rows = [run_case('team (10x24, 8x8)', team_instance(rng), reps=reps, fd_coords=fd_coords,
                     rng=rng),
            run_case('single-400 (1x400, 20x20)', single_instance(rng), reps=reps,
                     fd_coords=fd_coords, rng=rng)]
    head = (f'{"case":<27}{"S*":>9}{"LP ms":>9}{"LP+grad ms":>12}{"LP unmoved":>12}'
            f'{"FD grad ms":>12}{"speed-up":>10}{"grad rel err":>14}')
    print(head)
    print('-' * len(head))
    for r in rows:
        print(f'{r["case"]:<27}{r["margin"]:>9.4f}{r["lp_ms"]:>9.2f}{r["lp_grad_ms"]:>12.2f}'
              f'{r["lp_same_paths_ms"]:>12.2f}{r["fd_grad_ms"]:>12.0f}{r["speedup"]:>9.0f}x'
              f'{r["grad_rel_err"]:>14.1e}')
    head = (f'{"case":<27}{"warm, estimate moved":>22}{"warm, paths moved":>19}'
            f'{"warm value":>12}{"cold flown":>12}')
    print('\n' + head)
    print('-' * len(head))
    for r in rows:
        print(f'{r["case"]:<27}{r["warm_estimate_moved_ms"]:>19.2f} ms'
              f'{r["warm_paths_moved_ms"]:>16.2f} ms{r["warm_value_ms"]:>9.2f} ms'
              f'{r["cold_flown_ms"]:>9.2f} ms')
    ok = rows[0]['lp_grad_ms'] <= TARGET_TEAM_MS
    # The 1 ms is "where the last solution can be reused": the estimate-moved
    # solve.  On moved paths the geometry and the pivots are new; reported beside it.
    warm_ok = rows[0]['warm_estimate_moved_ms'] <= TARGET_WARM_MS
    moved_ok = rows[0]['warm_paths_moved_ms'] <= TARGET_WARM_MS
    print(f'\nmedian of {reps} runs; FD timed on {rows[0]["fd_coords_timed"]} coordinates '
          f'per case and extrapolated; target team LP+grad <= {TARGET_TEAM_MS} ms: '
          f'{"met" if ok else "NOT met"}; target team warm (estimate moved) <= '
          f'{TARGET_WARM_MS} ms: {"met" if warm_ok else "NOT met"}; team warm on moved '
          f'paths <= {TARGET_WARM_MS} ms: {"met" if moved_ok else "not met"}')
    if args.markdown:
        emit_table(markdown(rows, reps, ok, warm_ok, moved_ok), args.markdown)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as fh:
            json.dump({'results': rows, 'target_team_ms': TARGET_TEAM_MS, 'target_met': ok,
                       'target_warm_ms': TARGET_WARM_MS, 'target_warm_met': warm_ok,
                       'warm_moved_paths_within_target': moved_ok,
                       **provenance()}, fh, indent=2)
    return 0 if ok and warm_ok else 1


def markdown(rows, reps, ok, warm_ok, moved_ok):
    """Return the results as a Markdown table with its stamp (``--markdown``)."""
    p = provenance()
    lines = ['| case | cold vertex + gradient | warm, estimate moved | warm, paths moved '
             '| warm value (guard) | cold, flown rule | iterations per warm solve '
             '(paths moved) |', '|---|---|---|---|---|---|---|']
    for r in rows:
        lines.append(f'| {r["case"]} | {r["lp_grad_ms"]:.2f} ms | '
                     f'{r["warm_estimate_moved_ms"]:.2f} ms | {r["warm_paths_moved_ms"]:.2f} ms '
                     f'| {r["warm_value_ms"]:.2f} ms | {r["cold_flown_ms"]:.2f} ms | '
                     f'{r["warm_iterations_per_solve"]:.1f} |')
    verdict = (f'target LP+grad {TARGET_TEAM_MS} ms: {"met" if ok else "not met"}; warm '
               f'(estimate moved) {TARGET_WARM_MS} ms: {"met" if warm_ok else "not met"}; '
               f'warm on moved paths {TARGET_WARM_MS} ms: {"met" if moved_ok else "not met"}')
    return ('\n'.join(lines) + f'\n\n(generated by bench/bench_speed_lp.py, median of {reps} '
            f'interleaved calls, {p["date"]}, commit {p["commit"]}; {verdict})\n')


if __name__ == '__main__':
    sys.exit(main())
