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
``infopath collision-study``: the stopping-policy study of thesis §6.6.1.

Runs every trajectory set of a ``collision_sets.yaml`` for ``--cases`` random cases and
each policy, then writes ``results.csv`` (one row per set, case and policy),
``summary.json`` (totals, the ranking counts of fig. 6-6 and the head-to-head counts of
fig. 6-7), ``ranking.png`` and ``head_to_head.png`` to ``--out``. ``--trace DIR`` writes
``trace_<set>_case<k>_<policy>.csv`` (``step,robot,x,y``) for ``--trace-cases``.
"""

import csv
import json
import os
import sys
import time

import numpy as np

from ..core.collision.arbiter import POLICIES
from ..core.collision.study import load_collision_sets, rank_policies, run_study
from ..resources import config_path

DEFAULT_SETS = 'collision_sets.yaml'


def add_arguments(parser):
    """Add the subcommand's options to an ``argparse`` parser."""
    parser.add_argument('--out', required=True, help='output directory')
    parser.add_argument('--sets', default=DEFAULT_SETS,
                        help='trajectory sets YAML (default: the shipped '
                             'config/collision_sets.yaml)')
    parser.add_argument('--cases', type=int, default=100, help='random cases per set')
    parser.add_argument('--steps', type=int, default=10000, help='steps per instance')
    parser.add_argument('--policies', default=','.join(POLICIES),
                        help='comma-separated policies (default: all five)')
    parser.add_argument('--jobs', type=int, default=1, help='worker processes')
    parser.add_argument('--seed', type=int, default=0, help='random seed of the cases')
    parser.add_argument('--trace', default=None, help='directory for position traces')
    parser.add_argument('--trace-cases', default='0',
                        help='comma-separated case indices to trace (with --trace)')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    return parser


def _int_list(text, name):
    try:
        return [int(v) for v in text.split(',') if v.strip()]
    except ValueError as exc:
        raise ValueError(f'{name}: need comma-separated integers, got {text!r}') from exc


def summarise(results, policies):
    """
    Build the ``summary.json`` content from :func:`run_study` results.

    Parameters
    ----------
    results : dict
        ``{set name: [InstanceResult, ...]}``.
    policies : list of str
        Policy order.

    Returns
    -------
    dict

    """
    sets = [k for k in results if not k.startswith('_')]
    per_set, all_m = {}, []
    for name in sets:
        res = results[name]
        cases = sorted({r.case for r in res})
        M = np.array([[next(r.empirical_margin for r in res
                            if r.case == c and r.policy == p) for p in policies]
                      for c in cases])
        all_m.append(M)
        _, counts, wins = rank_policies(M)
        per_set[name] = {
            'instances': len(res),
            'collisions': int(sum(r.collisions > 0 for r in res)),
            'deadlocks': int(sum(r.deadlocks > 0 or r.graph_cycles > 0 for r in res)),
            'min_separation_over_limit': float(min(r.min_separation / r.separation_limit
                                                   for r in res)),
            'stops': int(sum(r.stops for r in res)),
            'mean_empirical_margin': dict(zip(policies, M.mean(0).round(6).tolist())),
            'first_places': dict(zip(policies, counts[:, 0].tolist())),
            'head_to_head': {f'{a}>{b}': int(wins[i, j]) for i, a in enumerate(policies)
                             for j, b in enumerate(policies) if i != j},
        }
    M = np.vstack(all_m)
    ranks, counts, wins = rank_policies(M)
    first = ranks == 1
    sole = first & (first.sum(axis=1, keepdims=True) == 1)
    order = sorted(range(len(policies)), key=lambda i: (-counts[i, 0], -wins[i].sum()))
    return {
        'instances': int(sum(v['instances'] for v in per_set.values())),
        'collision_instances': int(sum(v['collisions'] for v in per_set.values())),
        'deadlock_instances': int(sum(v['deadlocks'] for v in per_set.values())),
        'min_separation_over_limit': float(min(v['min_separation_over_limit']
                                               for v in per_set.values())),
        'speed_profile_sources': results.get('_speed_sources', []),
        'policies': list(policies),
        'ranking_counts': {p: counts[i].tolist() for i, p in enumerate(policies)},
        'ranking_note': 'ranking_counts[p][k]: cases in which p ranked k+1 by empirical '
                        'margin; ties share the best rank',
        'sole_first_places': {p: int(sole[:, i].sum()) for i, p in enumerate(policies)},
        'cases_tied_for_first': int((first.sum(axis=1) > 1).sum()),
        'head_to_head': {a: {b: int(wins[i, j]) for j, b in enumerate(policies) if j != i}
                         for i, a in enumerate(policies)},
        'head_to_head_note': 'head_to_head[a][b]: cases in which a beat b',
        'order_by_first_places': [policies[i] for i in order],
        'thesis_order': ['all_time', 'min_time'],
        'per_set': per_set,
    }


def _plots(summary, results, policies, out):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    P = len(policies)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    w = 0.8 / P
    for i, p in enumerate(policies):
        cnt = np.asarray(summary['ranking_counts'][p], dtype=float)
        sole = summary['sole_first_places'][p]
        bars = ax.bar(np.arange(P) + i * w, cnt, w, label=p)
        # Ties share the best rank: the part of the first-place bar that is shared is
        # hatched, so a reader sees how many first places are sole wins.
        ax.bar(i * w, cnt[0] - sole, w, bottom=sole, color=bars[0].get_facecolor(),
               hatch='///', edgecolor='white', linewidth=0)
    ax.bar(0, 0, 0, color='lightgrey', hatch='///', edgecolor='white',
           label='tied for first (shared)')
    ax.set_xticks(np.arange(P) + 0.4 - w / 2)
    ax.set_xticklabels(['first', 'second', 'third', 'fourth', 'fifth'][:P])
    ax.set_xlabel('ranking of policies (best to worst)')
    ax.set_ylabel('number of cases')
    ax.set_title('Stopping policy ranking (cf. thesis fig. 6-6)')
    n_cases = sum(summary['ranking_counts'][policies[0]])
    ax.text(0.99, 0.97, f"ties share the best rank: {summary['cases_tied_for_first']} of "
            f'{n_cases} cases tie for first\n(hatched: first places shared with another '
            'policy)', transform=ax.transAxes, ha='right', va='top', fontsize=8)
    ax.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(out, 'ranking.png'), dpi=100)
    plt.close(fig)
    a, b = ('all_time', 'min_time') if {'all_time', 'min_time'} <= set(policies) \
        else (policies[0], policies[-1])
    names = list(summary['per_set'])
    va = [summary['per_set'][s]['head_to_head'].get(f'{a}>{b}', 0) for s in names]
    vb = [summary['per_set'][s]['head_to_head'].get(f'{b}>{a}', 0) for s in names]
    # Cases with equal margins count for neither side; shown so the bars are read as
    # wins out of the set's cases, not as a split of them.
    tied = [summary['per_set'][s]['instances'] // len(policies) - i - j
            for s, i, j in zip(names, va, vb)]
    fig, ax = plt.subplots(figsize=(8, 4))
    x = np.arange(len(names))
    ax.bar(x - 0.27, va, 0.27, label=a)
    ax.bar(x, vb, 0.27, label=b)
    ax.bar(x + 0.27, tied, 0.27, color='lightgrey', label='tied (neither wins)')
    ax.set_xticks(x)
    ax.set_xticklabels(names)
    ax.set_xlabel('trajectory set')
    ax.set_ylabel('number of cases')
    ax.set_title(f'Head-to-head: {a} vs {b} (cf. thesis fig. 6-7)')
    ax.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(out, 'head_to_head.png'), dpi=100)
    plt.close(fig)


def run(args):
    """Run the subcommand; return the exit code (0 ok, 1 error)."""
    try:
        policies = [p.strip() for p in args.policies.split(',') if p.strip()]
        bad = [p for p in policies if p not in POLICIES]
        if bad or not policies:
            raise ValueError(f'--policies: unknown {bad}; choose from {list(POLICIES)}')
        trace_cases = _int_list(args.trace_cases, '--trace-cases') if args.trace else []
        sets = load_collision_sets(args.sets if os.path.exists(args.sets)
                                   or args.sets != DEFAULT_SETS else config_path(DEFAULT_SETS))
    except (OSError, ValueError) as exc:
        print(f'collision-study: {exc}', file=sys.stderr)
        return 1
    os.makedirs(args.out, exist_ok=True)
    total = len(sets) * args.cases * len(policies)
    bar = None
    if not args.quiet:
        from tqdm import tqdm
        bar = tqdm(total=total, unit='inst', desc='collision-study', file=sys.stderr)
    t0 = time.perf_counter()
    try:
        results = run_study(sets, n_cases=args.cases, steps=args.steps, policies=policies,
                            seed=args.seed, jobs=args.jobs, trace_cases=trace_cases,
                            progress=bar.update if bar is not None else None)
    except ValueError as exc:
        print(f'collision-study: {exc}', file=sys.stderr)
        return 1
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    fields = ['set', 'case', 'policy', 'collisions', 'deadlocks', 'graph_cycles',
              'min_separation', 'separation_limit', 'empirical_margin', 'lp_margin', 'stops',
              'max_stop_s', 'decisions', 'stopped_s']
    with open(os.path.join(args.out, 'results.csv'), 'w', newline='', encoding='utf-8') as f:
        w = csv.writer(f)
        w.writerow(fields)
        for ts in sets:
            for r in results[ts.name]:
                w.writerow([ts.name] + [getattr(r, k) for k in fields[1:]])
    summary = summarise(results, policies)
    summary.update({'steps': args.steps, 'cases': args.cases, 'seed': args.seed,
                    'wall_time_s': round(wall, 3), 'jobs': args.jobs})
    with open(os.path.join(args.out, 'summary.json'), 'w', encoding='utf-8') as f:
        json.dump(summary, f, indent=2)
    _plots(summary, results, policies, args.out)
    if args.trace:
        os.makedirs(args.trace, exist_ok=True)
        for ts in sets:
            for r in results[ts.name]:
                if r.trace is None:
                    continue
                fn = os.path.join(args.trace, f'trace_{ts.name}_case{r.case}_{r.policy}.csv')
                steps, n = r.trace.shape[:2]
                k, rob = np.meshgrid(np.arange(steps), np.arange(n), indexing='ij')
                rows = np.column_stack([k.ravel(), rob.ravel(), r.trace.reshape(-1, 2)])
                np.savetxt(fn, rows, delimiter=',', header='step,robot,x,y', comments='',
                           fmt=['%d', '%d', '%.6f', '%.6f'])
    print(f"collision-study: {summary['instances']} instances, "
          f"{summary['collision_instances']} with collisions, "
          f"{summary['deadlock_instances']} with deadlocks, "
          f"order by first places {summary['order_by_first_places']}, "
          f'{wall:.1f} s -> {args.out}')
    return 0
