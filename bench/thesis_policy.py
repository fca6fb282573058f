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
Why our policy study ranks Min-Time first where the thesis ranks All-Time first (issue #20).

The thesis (§6.6.1, figs. 6-6 and 6-7) ranks All-Time first and Min-Time second, All-Time
beating Min-Time head to head on 5 of its 6 trajectory sets. This script reruns the study
of ``config/collision_sets.yaml`` (6 sets x ``--cases`` cases x 5 policies x ``--steps``
steps; the thesis's 100 x 10,000 by default) under variants, one factor at a time, each a
real option of :func:`infopath_ros.core.collision.study.run_study`:

* (a) today's rules;
* (b) Min-Time's cost of continuing (Algorithm 9): ``max`` and ``min`` of the waits of the
  conflicting robots instead of today's ``sum`` (only the Min-Time instances are rerun);
* (c) All-Time's readings of Algorithm 10: (6.7) as printed (``all_time_form='ocr'``),
  the coverage so far without the time stood (``count_standing=False``, for All-Time and
  both Time-Windows, which share the code), and the worst instead of the best conflicting
  robot for "continue" (``all_time_combine='min'``; not the OCR's line 14, shown for
  scale) -- only the affected policies are rerun;
* (d) ties: first places shared (the competition ranking the study reports), split
  ``1/k`` among the ``k`` tied policies, and broken by a stated rule: the thesis's
  legend order (All-Time first), Min-Time first, or less standing time first;
* (e) other trajectory sets: ``--seeds`` random draws of six sets of 2, 2, 3, 3, 4, 4
  robots (:func:`~infopath_ros.core.collision.study.random_trajectory_set`), each with
  ``--random-cases`` cases (a stated subsample: 50 of the thesis's 100 by default).

Each instance is independent of the others in its batch (test/test_collision_study.py), so
a variant's rerun policies replace today's columns and the rest are today's.

Usage::

    python bench/thesis_policy.py [--jobs 2] [--cases 100] [--steps 10000]
        [--seeds 1,2,3,4] [--random-cases 50] [--markdown FILE] [--cache DIR]

The tables are pasted verbatim in ``docs/thesis.md`` ("Why ch. 6's ranking differs").
"""

import argparse
import os
import sys
import time

import numpy as np

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(_HERE))     # run from a checkout, package not installed

from infopath_ros.core.collision.arbiter import POLICIES  # noqa: E402,I100
from infopath_ros.core.collision.study import (  # noqa: E402
    load_collision_sets, random_trajectory_set, run_study)
from infopath_ros.resources import emit_table, provenance  # noqa: E402

SETS = os.path.join(os.path.dirname(_HERE), 'config', 'collision_sets.yaml')
AT, MT = POLICIES.index('all_time'), POLICIES.index('min_time')
SHORT = {'all_time': 'AT', 'min_time': 'MT', 'time_window1': 'TW1', 'time_window3': 'TW3',
         'greedy': 'G'}
#: Robots per random set (the thesis's sets range "from two robots to four robots").
RANDOM_ROBOTS = (2, 2, 3, 3, 4, 4)
TOL = 1e-12      # the study's tie tolerance (rank_policies)


def run(sets, *, cases, steps, jobs, seed=0, policies=POLICIES, desc='', cache=None,
        **options):
    """
    Return ``(margins (C, P), stood (C, P), set index (C,), cpu_s)`` of one study run.

    With ``cache`` (a directory), the run is kept there under a name of its variant, size
    and code version (:func:`provenance`'s commit), and read back by a later call with the
    same ones, so an interrupted script resumes without rerunning what it finished.
    """
    from tqdm import tqdm
    path = None
    if cache:
        slug = ''.join(ch if ch.isalnum() else '_' for ch in desc)
        path = os.path.join(cache, f'{slug}_{cases}x{steps}_{seed}_'
                                   f'{provenance()["commit"]}.npz')
        if os.path.exists(path):
            d = np.load(path)
            print(f'{desc}: read {path}', file=sys.stderr)
            return d['M'], d['S'], d['idx'], float(d['cpu'])
    total = len(sets) * cases * len(policies)
    t0, c0 = time.perf_counter(), _cpu()
    with tqdm(total=total, unit='inst', desc=desc, file=sys.stderr) as bar:
        out = run_study(sets, n_cases=cases, steps=steps, policies=policies, seed=seed,
                        jobs=jobs, progress=bar.update, **options)
    cpu = _cpu() - c0
    print(f'{desc}: {total} instances, {time.perf_counter() - t0:.1f} s wall, '
          f'{cpu:.1f} s CPU', file=sys.stderr)
    M, S, idx = [], [], []
    for i, ts in enumerate(sets):
        res = out[ts.name]
        M.append([[r.empirical_margin for r in res if r.case == c] for c in range(cases)])
        S.append([[r.stopped_s for r in res if r.case == c] for c in range(cases)])
        idx += [i] * cases
    M, S, idx = np.vstack(M), np.vstack(S), np.array(idx)
    if path:
        os.makedirs(cache, exist_ok=True)
        np.savez(path, M=M, S=S, idx=idx, cpu=cpu)
    return M, S, idx, cpu


def _cpu():
    """CPU seconds of this process and its finished children."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def first_places(M, rule='shared', stood=None):
    """
    Return the first places per policy (P,) under a tie rule.

    ``'shared'``: every policy within ``TOL`` of the best gets one; ``'split'``: ``1/k``
    each of the ``k`` tied; ``'sole'``: only untied winners; ``'listing'``: the first tied
    policy in :data:`POLICIES` order (All-Time first, the thesis's legend); ``'mt_first'``:
    Min-Time first, then the listing; ``'standing'``: the tied policy that stood least.
    """
    top = M >= M.max(axis=1, keepdims=True) - TOL
    k = top.sum(axis=1, keepdims=True)
    if rule == 'shared':
        return top.sum(axis=0).astype(float)
    if rule == 'split':
        return (top / k).sum(axis=0)
    if rule == 'sole':
        return (top & (k == 1)).sum(axis=0).astype(float)
    P = M.shape[1]
    if rule == 'listing':
        pick = top.argmax(axis=1)
    elif rule == 'mt_first':
        order = [MT] + [p for p in range(P) if p != MT]
        pick = np.array(order)[top[:, order].argmax(axis=1)]
    elif rule == 'standing':
        pick = np.where(top, stood, np.inf).argmin(axis=1)
    else:
        raise ValueError(f'rule: unknown {rule!r}')
    return np.bincount(pick, minlength=P).astype(float)


def head_to_head(M, idx, n_sets):
    """Return per set ``(All-Time wins, Min-Time wins, exact ties)`` (ties: within TOL)."""
    out = []
    for s in range(n_sets):
        a, b = M[idx == s, AT], M[idx == s, MT]
        out.append((int(np.sum(a > b + TOL)), int(np.sum(b > a + TOL)),
                    int(np.sum(np.abs(a - b) <= TOL))))
    return out


def fmt(v):
    """Format a count (a split count keeps one decimal)."""
    return f'{v:.0f}' if float(v).is_integer() else f'{v:.1f}'


def order_of(fp):
    """Policies by first places, best first, as short names (ties joined by '=')."""
    groups = {}
    for p, v in enumerate(fp):
        groups.setdefault(round(float(v), 6), []).append(SHORT[POLICIES[p]])
    return ' > '.join('='.join(g) for _, g in sorted(groups.items(), reverse=True))


def variant_row(name, M, idx, n_sets):
    """Return a Markdown row of the variant table."""
    sh, sp, so, li = (first_places(M, r) for r in ('shared', 'split', 'sole', 'listing'))
    h = head_to_head(M, idx, n_sets)
    wa, wb, ties = (sum(x[i] for x in h) for i in range(3))
    sets_at = sum(x[0] > x[1] for x in h)
    sets_mt = sum(x[1] > x[0] for x in h)
    top = M >= M.max(axis=1, keepdims=True) - TOL
    return (f'| {name} | {fmt(sh[AT])} / {fmt(sh[MT])} | {fmt(sp[AT])} / {fmt(sp[MT])} | '
            f'{fmt(so[AT])} / {fmt(so[MT])} | {fmt(li[AT])} / {fmt(li[MT])} | {wa} : {wb} | '
            f'{sets_at} / {sets_mt} | {ties} | '
            f'{int((top.sum(axis=1) > 1).sum())} / {int(top.all(axis=1).sum())} | '
            f'{order_of(sh)} |')


VARIANT_HEAD = [
    '| variant | first places AT / MT, shared | split 1/k | sole | ties to AT first '
    '| head to head AT : MT '
    '| sets won AT / MT (of 6) | exact ties AT = MT | cases tied for first / all five tied '
    '| order by shared first places |',
    '|---|---|---|---|---|---|---|---|---|---|']


def main(argv=None):
    """Run the variants and print the tables (and append them to ``--markdown``)."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--cases', type=int, default=100)
    ap.add_argument('--steps', type=int, default=10000)
    ap.add_argument('--seeds', default='1,2,3,4', help='random-set seeds (comma-separated)')
    ap.add_argument('--random-cases', type=int, default=50, help='cases per random set')
    ap.add_argument('--markdown', help='append the tables to this file')
    ap.add_argument('--cache', help='keep each run here and reuse it (same code and size)')
    a = ap.parse_args(argv)
    sets = load_collision_sets(SETS)
    n = len(sets)
    kw = {'cases': a.cases, 'steps': a.steps, 'jobs': a.jobs, 'cache': a.cache}
    cpu = 0.0
    M0, S0, idx, c = run(sets, desc='(a) today', **kw)
    cpu += c

    def rerun(policies, desc, **opt):
        nonlocal cpu
        M, _, _, c = run(sets, policies=policies, desc=desc, **kw, **opt)
        cpu += c
        out = M0.copy()
        for j, p in enumerate(policies):
            out[:, POLICIES.index(p)] = M[:, j]
        return out

    tw = ['all_time', 'time_window1', 'time_window3']
    variants = [
        ('(a) today', '(a) today: Min-Time sum of the waits; All-Time (6.7) from the edge, '
         'tau with the time stood, line 14 max', M0),
        ('(b) max', '(b) Min-Time: max of the waits',
         rerun(['min_time'], '(b) max', continue_cost='max')),
        ('(b) min', "(b) Min-Time: min of the waits (Algorithm 9's `min(., option_r)`)",
         rerun(['min_time'], '(b) min', continue_cost='min')),
        ('(c) ocr', "(c) All-Time: (6.7) as printed (r waits T_exit_r', no TC_enter_r)",
         rerun(['all_time'], '(c) ocr', all_time_form='ocr')),
        ('(c) no standing', '(c) All-Time and Time-Windows: tau without the time stood',
         rerun(tw, '(c) no standing', count_standing=False)),
        ('(c) worst', '(c) All-Time: the worst conflicting r\' for "continue" (not line 14)',
         rerun(['all_time'], '(c) worst', all_time_combine='min')),
    ]
    lines = [f"#### The study's sets (config/collision_sets.yaml): {n} sets x {a.cases} cases "
             f'x {len(POLICIES)} policies x {a.steps} steps, seed 0', '',
             'AT = All-Time, MT = Min-Time, TW1/TW3 = Time-Window1/3, G = Greedy. Ties: '
             f'margins within {TOL:g}.', ''] + VARIANT_HEAD
    lines += [variant_row(name, M, idx, n) for _, name, M in variants]
    lines += ['', '#### Head to head per set, AT : MT (exact ties)', '',
              '| variant | ' + ' | '.join(ts.name for ts in sets) + ' |',
              '|---|' + '---|' * n]
    for key, _, M in variants:
        h2h = head_to_head(M, idx, n)
        lines.append(f'| {key} | ' + ' | '.join(f'{w} : {b} ({t})' for w, b, t in h2h) + ' |')
    lines += ['', '#### (d) Ties on (a): first places per policy under each tie rule', '',
              '| tie rule | ' + ' | '.join(SHORT[p] for p in POLICIES) + ' | order |',
              '|---|' + '---|' * (len(POLICIES) + 1)]
    for rule, label in (('shared', 'shared (today: every tied policy gets a first place)'),
                        ('split', 'split 1/k among the k tied'),
                        ('sole', 'sole winners only'),
                        ('listing', 'broken in the legend order (All-Time first)'),
                        ('mt_first', 'broken Min-Time first'),
                        ('standing', 'broken by less standing time (then the legend)')):
        fp = first_places(M0, rule, S0)
        lines.append(f'| {label} | ' + ' | '.join(fmt(v) for v in fp)
                     + f' | {order_of(fp)} |')
    stand = S0.mean(axis=0)
    lines += ['', 'Mean standing time per instance (sum over robots) on (a): '
              + ', '.join(f'{SHORT[p]} {stand[i]:.2f} s' for i, p in enumerate(POLICIES))
              + '.']
    seeds = [int(s) for s in a.seeds.split(',') if s.strip()]
    if seeds:
        lines += ['', f'#### (e) Random trajectory sets: {len(RANDOM_ROBOTS)} sets of '
                  f'{", ".join(map(str, RANDOM_ROBOTS))} robots per seed, {a.random_cases} '
                  f"cases each (a subsample of the thesis's 100), {a.steps} steps, today's "
                  'rules', '', VARIANT_HEAD[0].replace('| variant |', '| sets |'),
                  VARIANT_HEAD[1]]
        template = sets[0]
        for sd in seeds:
            rng = np.random.default_rng([20, sd])
            rs = [random_trajectory_set(template, k, rng, name=f'seed{sd}_{i + 1}')
                  for i, k in enumerate(RANDOM_ROBOTS)]
            M, S, ridx, c = run(rs, cases=a.random_cases, steps=a.steps, jobs=a.jobs,
                                desc=f'(e) seed {sd}', cache=a.cache)
            cpu += c
            lines.append(variant_row(f'random, seed {sd}', M, ridx, len(rs)))
    p = provenance()
    lines += ['', f'CPU time of all runs: {cpu:.0f} s (on a shared 2-core host).']
    text = '\n'.join(lines) + (f'\n\n(generated by bench/thesis_policy.py, {p["date"]}, '
                               f'commit {p["commit"]})\n')
    emit_table(text, a.markdown)
    return 0


if __name__ == '__main__':
    sys.exit(main())
