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
The adaptation law at a lower rate (``adaptation.every = A``), and the results.

Runs ch. 7 and ch. 5 on their default schedules (``infopath sim``, figures off) once per
A, and writes per run the final true margin and V, V's largest rise between two steps
(Theorem 1: never), the learning steps, the final consensus error and CPU ms per step,
and whether margin and V lie inside the per-step schedule's round-off band of
``docs/rates.json`` (``test/test_schedule_defaults.py``'s criterion)::

    python bench/bench_adaptation_rate.py [--every 1 2 5 10] [--json FILE]
"""

import argparse
import json
import os
import sys

import numpy as np

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(_HERE))     # run from a checkout, package not installed

from infopath_ros.core.scenario import load_scenario  # noqa: E402,I100
from infopath_ros.resources import provenance  # noqa: E402
from infopath_ros.sim.runner import run  # noqa: E402

ROOT = os.path.dirname(_HERE)


def reference_band(name):
    """Return the per-step run of a scenario and its round-off band (docs/rates.json)."""
    with open(os.path.join(ROOT, 'docs', 'rates.json'), encoding='utf-8') as fh:
        rows = [r for r in json.load(fh)['rows'] if r['scenario'] == name]
    ref = next(r for r in rows if r['schedule'] == '1:1' and r['perturb'] == 0)
    pert = [r for r in rows if r['perturb'] > 0]
    return ref, {k: max(abs(r[k] - ref[k]) for r in pert) for k in ('margin', 'V')}


def main(argv=None):
    """Run the rates; print and write the rows."""
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--every', nargs='+', type=int, default=[1, 2, 5, 10])
    p.add_argument('--json', metavar='FILE')
    a = p.parse_args(argv)
    rows = []
    for name in ('ch7_hardware', 'ch5_multi_pic'):
        ref, b = reference_band(name)
        for A in a.every:
            sc = load_scenario(os.path.join(ROOT, 'config', f'{name}.yaml'),
                               overrides={'adaptation.every': A})
            s = run(sc, quiet=True, figures=False)
            V = np.array([r['V'] for r in s['history']])
            row = {'scenario': name, 'every': A,
                   'schedule': f'{sc.shaping_every}:{sc.persistent.profile_every}',
                   'margin': s['margin_true_final'], 'V': float(V[-1]),
                   'V_rise': float(np.diff(V).max()),
                   'learning_steps': s['learning_steps'],
                   'consensus_error': s['history'][-1]['consensus_error'],
                   'cpu_ms': 1e3 * s['cpu_time_s'] / len(V),
                   'ref_margin': ref['margin'], 'band_margin': b['margin'],
                   'ref_V': ref['V'], 'band_V': b['V']}
            row['in_band'] = bool(abs(row['margin'] - ref['margin']) <= b['margin']
                                  and abs(row['V'] - ref['V']) <= b['V'])
            rows.append(row)
            print(json.dumps(row))
    if a.json:
        code = provenance()
        with open(a.json, 'w', encoding='utf-8') as fh:
            json.dump({'generated_by': 'bench/bench_adaptation_rate.py', **code,
                       'rows': rows}, fh, indent=1)
            fh.write('\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
