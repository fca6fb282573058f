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
held steps would: ``core.rules.held_cell_velocity``) and ``persistent.profile_every = Q``
(the speed LP every Q-th step), all in one process one after the other, and prints one
Markdown row per run: learning steps, CPU and wall ms per step over the whole run, the
real-time factor (mission time / wall time), the final true margin, V and its largest
rise between two steps (Theorem: non-increasing), the mean accumulation, the largest
distance of the final waypoints from those of the first schedule given (rate 1 by
default), and the collisions (steps with two safety disks overlapping)::

    python bench/bench_rates.py [--scenarios ch7_hardware ch5_multi_pic]
                                [--schedules 1:1 1:5 5:5 10:10] [--markdown FILE]

A quiet machine matters for the wall column; the CPU column is this process's CPU time.
"""

import argparse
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
    """Return ``(P, Q)`` of ``'P:Q'`` (an argparse ``type``)."""
    try:
        p, q = (int(x) for x in text.split(':'))
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected P:Q (two integers), got {text!r}') \
            from None
    if p < 1 or q < 1:
        raise argparse.ArgumentTypeError(f'P and Q must be >= 1, got {text!r}')
    return p, q


def run_schedule(name, p, q, out, *, shaping_steps=None):
    """Run scenario ``name`` on schedule ``P:Q`` into ``out``; return its row's values."""
    over = {'phases.shaping_every': p}
    if shaping_steps is not None:
        over['phases.shaping_steps'] = shaping_steps
    sc = load_scenario(os.path.join(CONFIG, f'{name}.yaml'), overrides=over)
    if sc.persistent is not None:
        sc = load_scenario(os.path.join(CONFIG, f'{name}.yaml'),
                           overrides=dict(over, **{'persistent.profile_every': q}))
    elif q != 1:
        raise SystemExit(f'{name}: no persistent section, so no profile_every (Q = {q})')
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


def main(argv=None):
    """Run the schedules; print (and append) the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--scenarios', nargs='+', default=['ch7_hardware', 'ch5_multi_pic'],
                        help='scenario names in config/ (default: %(default)s)')
    parser.add_argument('--schedules', nargs='+', type=schedule,
                        default=[(1, 1), (1, 5), (5, 5), (10, 10)], metavar='P:Q',
                        help='shaping_every:profile_every; the first is the reference '
                             '(default: 1:1 1:5 5:5 10:10)')
    parser.add_argument('--shaping-steps', type=int, default=None,
                        help="override phases.shaping_steps (default: the scenario's)")
    parser.add_argument('--markdown', metavar='FILE', help='append the table to FILE')
    args = parser.parse_args(argv)
    lines = ['| scenario | P:Q | learning steps | CPU ms per step | wall ms per step '
             '| real-time factor | true margin | V | largest rise of V | mean Z '
             "| final waypoints from the first row's [m] | collisions |",
             '|---|---|---|---|---|---|---|---|---|---|---|---|']
    code = provenance()
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenarios:
            ref = None
            for p, q in args.schedules:
                out = os.path.join(tmp, f'{name}_{p}_{q}')
                r = run_schedule(name, p, q, out, shaping_steps=args.shaping_steps)
                gap = 0.0 if ref is None else compare_runs.compare(ref, out)[2]
                ref = ref or out
                coll = '–' if r['collisions'] is None else str(r['collisions'])
                lines.append(
                    f'| {name} | {p}:{q} | {r["learning_steps"]} | {r["cpu_ms"]:.2f} | '
                    f'{r["wall_ms"]:.2f} | {r["rt"]:.2f} | {r["margin"]:.4g} | '
                    f'{r["V"]:.4g} | {r["V_rise"]:.2g} | {r["Z_mean"]:.4g} | {gap:.3g} | '
                    f'{coll} |')
                print(lines[-1], file=sys.stderr)
    text = '\n'.join(lines) + (f'\n\n(generated by bench/bench_rates.py, {code["date"]}, '
                               f'commit {code["commit"]}; {os.cpu_count()} CPUs)\n')
    emit_table(text, args.markdown)
    return 0


if __name__ == '__main__':
    sys.exit(main())
