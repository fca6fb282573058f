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
Compare two ``infopath sim`` output folders of the same scenario: steps, wall time, results.

Prints (and with ``--markdown FILE`` appends) one row per scenario: learning steps, wall
and CPU time per step, LP threads, the final true margin, V, H, mean Z, the largest
distance between the final waypoints of the two runs, and whether their ``metrics.csv``
files are byte-identical (or identical in the columns both have); under the table, the
commits the runs were made with (a run of code older than the ``code`` stamp of
summary.json: its folder as given).  Use it to show what a change of the step did to a
scenario's results (both runs made by ``infopath sim SCENARIO --out DIR --no-figures``)::

    python bench/compare_runs.py BEFORE_DIR AFTER_DIR [BEFORE_DIR AFTER_DIR ...]
"""

import argparse
import csv
import datetime
import json
import os
import sys

import numpy as np

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(_HERE))     # run from a checkout, package not installed

from infopath_ros.resources import emit_table  # noqa: E402,I100


def _final(run_dir):
    with open(os.path.join(run_dir, 'summary.json'), encoding='utf-8') as fh:
        summary = json.load(fh)
    with open(os.path.join(run_dir, 'metrics.csv'), encoding='utf-8') as fh:
        rows = list(csv.DictReader(fh))
    last = rows[-1]
    steps = summary['learning_steps'] + summary['shaping_steps']
    paths = [np.asarray(r['final_path']) for r in summary['robots']]
    code = summary.get('code', {})

    def value(key):
        return float(last[key]) if key in last and last[key] != '' else float('nan')
    return {'name': summary['scenario'].get('name', os.path.basename(run_dir)),
            'learning_steps': summary['learning_steps'], 'steps': steps,
            'ms_per_step': 1e3 * summary['wall_time_s'] / steps,
            'cpu_ms_per_step': 1e3 * summary.get('cpu_time_s', float('nan')) / steps,
            'lp_threads': summary.get('lp_threads', 1),
            'commit': code.get('commit', os.path.normpath(run_dir)),
            'date': code.get('date', ''),
            'margin_true': value('margin_true'), 'V': value('V'), 'H': value('H'),
            'Z_mean': value('Z_mean'), 'paths': paths}


def compare(before, after):
    """Return one row comparing two runs of one scenario."""
    a, b = _final(before), _final(after)
    if len(a['paths']) != len(b['paths']):
        raise SystemExit(f'{before} and {after} are runs of different teams')
    gap = max(float(np.max(np.linalg.norm(p - q, axis=1))) for p, q in zip(a['paths'], b['paths']))
    return a, b, gap


def same_metrics(before, after):
    """
    Say whether the two runs wrote the same ``metrics.csv``.

    ``'identical'`` (byte for byte), ``'identical in the N shared columns'`` (where one
    version of the code writes columns the other does not: every value of the columns
    both have is the same text), or ``'differs'``.
    """
    with open(os.path.join(before, 'metrics.csv'), 'rb') as fa, \
            open(os.path.join(after, 'metrics.csv'), 'rb') as fb:
        if fa.read() == fb.read():
            return 'identical'
    tables = []
    for run_dir in (before, after):
        with open(os.path.join(run_dir, 'metrics.csv'), encoding='utf-8') as fh:
            tables.append(list(csv.DictReader(fh)))
    a, b = tables
    shared = [c for c in (a[0] if a else {}) if b and c in b[0]]
    if len(a) != len(b) or not shared or len(shared) == len(a[0]) == len(b[0]):
        return 'differs'
    same = all(ra[c] == rb[c] for ra, rb in zip(a, b) for c in shared)
    return f'identical in the {len(shared)} shared columns' if same else 'differs'


def main(argv=None):
    """Compare the pairs of run folders given; print a Markdown table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('dirs', nargs='+', help='BEFORE AFTER pairs of run folders')
    parser.add_argument('--markdown', metavar='FILE', help='append the table to FILE')
    args = parser.parse_args(argv)
    if len(args.dirs) % 2:
        parser.error('give the run folders in BEFORE AFTER pairs')
    lines = ['| scenario | learning steps | ms per step (wall) | CPU ms per step | LP threads '
             '| true margin | V | H | mean Z | largest final waypoint gap [m] | metrics.csv |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    runs = []
    for before, after in zip(args.dirs[::2], args.dirs[1::2]):
        a, b, gap = compare(before, after)
        runs += [a, b]

        def pair(key, fmt):
            return ' → '.join('–' if isinstance(r[key], float) and np.isnan(r[key])
                              else f'{r[key]:{fmt}}' for r in (a, b))
        same = same_metrics(before, after)
        lines.append(f'| {a["name"]} | {pair("learning_steps", "d")} | '
                     f'{pair("ms_per_step", ".2f")} | {pair("cpu_ms_per_step", ".2f")} | '
                     f'{pair("lp_threads", "d")} | {pair("margin_true", ".4g")} | '
                     f'{pair("V", ".4g")} | {pair("H", ".4g")} | {pair("Z_mean", ".4g")} | '
                     f'{gap:.3g} | {same} |')
    stamp = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')
    dates = sorted({r['date'][:10] for r in runs if r['date']})
    date = f', run on {", ".join(dates)}' if dates else ''
    before_code = sorted({r['commit'] for r in runs[::2]})
    after_code = sorted({r['commit'] for r in runs[1::2]})
    text = '\n'.join(lines) + (f'\n\n(generated by bench/compare_runs.py, {stamp}; runs of '
                               f'{", ".join(before_code)} → {", ".join(after_code)}'
                               f'{date})\n')
    emit_table(text, args.markdown)
    return 0


if __name__ == '__main__':
    sys.exit(main())
