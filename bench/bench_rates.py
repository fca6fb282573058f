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
The multi-rate schedule: what a step costs and what the results become, per schedule.

Runs each scenario (``infopath sim``, figures off) once per schedule ``P:Q``, with
``phases.shaping_every = P`` (the waypoints move on every P-th shaping step, as far as P
held steps would: ``core.engine.held_cell_block``) and ``persistent.profile_every = Q``
(the speed LP every Q-th step), all in one process one after the other, and prints one
Markdown row per run: learning steps, CPU and wall ms per step over the whole run, the
real-time factor (mission time / wall time), the final true margin, V and its largest
rise between two steps (Theorem: non-increasing), the mean accumulation, the largest
distance of the final waypoints from those of the first schedule given (rate 1 by
default), and the collisions (steps with two safety disks overlapping)::

    python bench/bench_rates.py [--scenarios ch7_hardware ch5_multi_pic]
                                [--schedules 1:1 1:5 5:5 10:10] [--markdown FILE]
                                [--perturb EPS [--seeds K]] [--json FILE]

``--perturb EPS`` also runs the first schedule K times with every initial waypoint moved
by EPS m (normal draws, seeds 1..K) and prints the band of those runs: the largest
difference of each result from the unperturbed run. A nanometre is nothing a robot could
fly, so the band says how far round-off alone carries a run; a schedule's difference that
lies inside it is not a difference the default can be told apart from.

A quiet machine matters for the wall column; the CPU column is this process's CPU time.
"""

import argparse
import dataclasses
import json
import os
import sys
import tempfile

import numpy as np

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(_HERE))     # run from a checkout, package not installed
sys.path.insert(0, _HERE)

import compare_runs  # noqa: E402,I100
from infopath_ros.core.scenario import load_scenario  # noqa: E402,I100
from infopath_ros.resources import emit_table, provenance  # noqa: E402
from infopath_ros.sim.runner import run  # noqa: E402

CONFIG = os.path.join(os.path.dirname(_HERE), 'config')


def schedule(text):
    """Return ``(P, Q)`` of ``'P:Q'``, or ``None`` for ``default`` (an argparse ``type``)."""
    if text == 'default':
        return None
    try:
        p, q = (int(x) for x in text.split(':'))
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected P:Q (two integers), got {text!r}') \
            from None
    if p < 1 or q < 1:
        raise argparse.ArgumentTypeError(f'P and Q must be >= 1, got {text!r}')
    return p, q


def run_schedule(name, p, q, out, *, shaping_steps=None, perturb=0.0, seed=0):
    """
    Run scenario ``name`` on schedule ``P:Q`` into ``out``; return its row's values.

    ``perturb > 0`` moves every initial waypoint by ``perturb`` times a standard normal
    draw per coordinate (generator ``seed``) [m]: a run of the same computation whose
    data differ far below anything physical, to measure how far round-off alone carries a
    run (the band the schedules' differences are read against).
    """
    over = {'phases.shaping_every': p}
    if shaping_steps is not None:
        over['phases.shaping_steps'] = shaping_steps
    sc = load_scenario(os.path.join(CONFIG, f'{name}.yaml'), overrides=over)
    # Q is set whatever the scenario's own value: a scenario may default to a schedule.
    if sc.persistent is not None:
        sc = dataclasses.replace(sc, persistent=dataclasses.replace(sc.persistent,
                                                                    profile_every=q))
    elif q != 1:
        raise SystemExit(f'{name}: no persistent section, so no profile_every (Q = {q})')
    if perturb > 0:
        rng = np.random.default_rng(seed)
        sc = dataclasses.replace(sc, paths=[w + perturb * rng.standard_normal(w.shape)
                                            for w in sc.paths])
    summary = run(sc, out, quiet=True, figures=False)
    hist = summary['history']
    steps = len(hist)
    V = np.array([r['V'] for r in hist])
    coll = summary.get('collision')
    return {'steps': steps, 'learning_steps': summary['learning_steps'],
            'cpu_ms': 1e3 * summary['cpu_time_s'] / steps,
            'wall_ms': 1e3 * summary['wall_time_s'] / steps,
            'rt': steps * sc.dt / summary['wall_time_s'],
            'margin': summary.get('margin_true_final', float('nan')),
            'V': float(V[-1]), 'V_rise': float(np.diff(V).max()) if steps > 1 else 0.0,
            'Z_mean': hist[-1].get('Z_mean', float('nan')),
            'collisions': coll['collisions'] if coll else None}


def _row(name, label, r):
    coll = '–' if r['collisions'] is None else str(r['collisions'])
    return (f'| {name} | {label} | {r["learning_steps"]} | {r["cpu_ms"]:.2f} | '
            f'{r["wall_ms"]:.2f} | {r["rt"]:.2f} | {r["margin"]:.4g} | {r["V"]:.4g} | '
            f'{r["V_rise"]:.2g} | {r["Z_mean"]:.4g} | {r["gap"]:.3g} | {coll} |')


def _band_row(name, ref, band):
    """Return the row of the perturbed runs' largest differences from the reference."""
    def far(key):
        d = max(abs(r[key] - ref[key]) for r in band)
        return '–' if np.isnan(d) else f'±{d:.3g}'
    return (f'| {name} | band of the {len(band)} perturbed runs (largest difference from '
            f'the first row) | {far("learning_steps")} '
            f'| | | | {far("margin")} | {far("V")} | | {far("Z_mean")} | '
            f'{max(r["gap"] for r in band):.3g} | |')


def main(argv=None):
    """Run the schedules; print (and append) the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--scenarios', nargs='+', default=['ch7_hardware', 'ch5_multi_pic'],
                        help='scenario names in config/ (default: %(default)s)')
    parser.add_argument('--schedules', nargs='+', type=schedule,
                        default=[(1, 1), (1, 5), (5, 5), (10, 10)], metavar='P:Q',
                        help="shaping_every:profile_every, or 'default' for the "
                             "scenario's own; the first is the reference "
                             '(default: 1:1 1:5 5:5 10:10)')
    parser.add_argument('--shaping-steps', type=int, default=None,
                        help="override phases.shaping_steps (default: the scenario's)")
    parser.add_argument('--perturb', type=float, default=0.0, metavar='EPS',
                        help='also run the first schedule --seeds times with the initial '
                             'waypoints moved by EPS m (normal draws), and print the band '
                             'of those runs: how far round-off alone carries a run')
    parser.add_argument('--seeds', type=int, default=3,
                        help='perturbed runs with --perturb (default: %(default)s)')
    parser.add_argument('--markdown', metavar='FILE', help='append the table to FILE')
    parser.add_argument('--json', metavar='FILE',
                        help='write the rows and the stamp to FILE (what '
                             'bench/readme_results.py builds the README speed table from)')
    args = parser.parse_args(argv)
    if args.perturb < 0 or args.seeds < 1:
        parser.error(f'--perturb must be >= 0 and --seeds >= 1, got {args.perturb}, '
                     f'{args.seeds}')
    lines = ['| scenario | P:Q | learning steps | CPU ms per step | wall ms per step '
             '| real-time factor | true margin | V | largest rise of V | mean Z '
             "| final waypoints from the first row's [m] | collisions |",
             '|---|---|---|---|---|---|---|---|---|---|---|---|']
    code = provenance()
    records = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenarios:
            ref = ref_row = None
            own = default_schedule(name)
            schedules = [own if x is None else x for x in args.schedules]
            for i, (p, q) in enumerate(schedules):
                runs = [(f'{p}:{q}', 0.0, 0)]
                if i == 0 and args.perturb > 0:
                    runs += [(f'{p}:{q}, waypoints + {args.perturb:g} m (seed {s})',
                              args.perturb, s) for s in range(1, args.seeds + 1)]
                band = []
                for label, eps, seed in runs:
                    out = os.path.join(tmp, f'{name}_{p}_{q}_{seed}')
                    r = run_schedule(name, p, q, out, shaping_steps=args.shaping_steps,
                                     perturb=eps, seed=seed)
                    r['gap'] = 0.0 if ref is None else compare_runs.compare(ref, out)[2]
                    ref, ref_row = ref or out, ref_row or r
                    if eps > 0:
                        band.append(r)
                    lines.append(_row(name, label, r))
                    print(lines[-1], file=sys.stderr)
                    records.append({'scenario': name, 'schedule': f'{p}:{q}', 'label': label,
                                    'default': (p, q) == own,
                                    'perturb': eps, 'seed': seed, **r})
                if band:
                    lines.append(_band_row(name, ref_row, band))
                    print(lines[-1], file=sys.stderr)
    text = '\n'.join(lines) + (f'\n\n(generated by bench/bench_rates.py, {code["date"]}, '
                               f'commit {code["commit"]}; {os.cpu_count()} CPUs)\n')
    emit_table(text, args.markdown)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as fh:
            json.dump({'generated_by': 'bench/bench_rates.py', 'date': code['date'],
                       'commit': code['commit'], 'cpus': os.cpu_count(),
                       'perturb': args.perturb, 'rows': records}, fh, indent=1, default=float)
            fh.write('\n')
    return 0


def default_schedule(name):
    """Return the ``(P, Q)`` scenario ``name`` runs when nothing is set."""
    sc = load_scenario(os.path.join(CONFIG, f'{name}.yaml'))
    return sc.shaping_every, (sc.persistent.profile_every if sc.persistent else 1)


if __name__ == '__main__':
    sys.exit(main())
