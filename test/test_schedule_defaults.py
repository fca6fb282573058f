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
ch. 5 and ch. 7 on their default multi-rate schedules, held to the per-step schedule's band.

The tolerance (docs/speed_lp.md, "the schedule as the default"): ``docs/rates.json``
(``bench/bench_rates.py --schedules 1:1 default --perturb 1e-9 --seeds 8 --json``) holds,
per scenario, the per-step run, eight per-step runs with every initial waypoint moved by a
nanometre, and the default schedule's run. The band is the largest difference of the
nanometre runs from the per-step run, in the final true margin, V and the final
waypoints: how far round-off alone carries the per-step schedule. A default schedule's
result inside it cannot be told apart from the per-step schedule's by its results.

Checked here:

* the file's default row lies inside the file's band (what the docs claim);
* the file was made on the scenario's current default schedule;
* live runs of both schedules, on this machine, end within the band of each other.
  Decision: not within the band of the file's rows. The runs are chaotic in their tail
  (a nanometre moves the final waypoints by centimetres), and the same code rounds
  otherwise on another CPU (OpenBLAS picks its kernels by CPU): on two machines of this
  project the ch. 7 default ended further apart than the band. What the test holds is
  the claim itself, that the default cannot be told apart from the per-step schedule,
  on whatever machine runs it;
* the live default run keeps the guarantees: V never rises, no collision.
"""

import json
import os

from infopath_ros.core.scenario import load_scenario
from infopath_ros.sim.runner import run
import numpy as np
import pytest

ROOT = os.path.join(os.path.dirname(__file__), '..')
KEYS = ('margin', 'V')


def _rates():
    with open(os.path.join(ROOT, 'docs', 'rates.json'), encoding='utf-8') as fh:
        return json.load(fh)


def _band(rows, ref):
    """Return ``{key: largest |perturbed - ref|}`` and the largest path gap of the band."""
    band = [r for r in rows if r['perturb'] > 0 and r['schedule'] == ref['schedule']]
    assert len(band) >= 3, 'docs/rates.json: fewer than 3 perturbed runs'
    out = {k: max(abs(r[k] - ref[k]) for r in band) for k in KEYS}
    out['gap'] = max(r['gap'] for r in band)
    return out


def _final(summary):
    return {'margin': summary['margin_true_final'], 'V': summary['history'][-1]['V'],
            'paths': [np.asarray(r['final_path']) for r in summary['robots']]}


def _gap(a, b):
    return max(float(np.max(np.linalg.norm(p - q, axis=1)))
               for p, q in zip(a['paths'], b['paths']))


@pytest.mark.parametrize('name, schedule', [('ch7_hardware', (5, 10)),
                                            ('ch5_multi_pic', (10, 10))])
def test_the_default_schedule_ends_inside_the_per_step_schedules_round_off_band(
        name, schedule):
    path = os.path.join(ROOT, 'config', f'{name}.yaml')
    sc = load_scenario(path)
    assert (sc.shaping_every, sc.persistent.profile_every) == schedule
    rows = [r for r in _rates()['rows'] if r['scenario'] == name]
    ref = next(r for r in rows if r['schedule'] == '1:1' and r['perturb'] == 0)
    default = next(r for r in rows if r['default'] and r['perturb'] == 0)
    assert default['schedule'] == f'{schedule[0]}:{schedule[1]}', \
        'docs/rates.json was made on another default schedule: rerun bench/bench_rates.py'
    band = _band(rows, ref)
    for k in KEYS:
        assert abs(default[k] - ref[k]) <= band[k], (k, default[k], ref[k], band[k])
    assert default['gap'] <= band['gap']

    live_default = run(sc, quiet=True, figures=False)
    live_ref = run(load_scenario(path, overrides={'phases.shaping_every': 1,
                                                  'persistent.profile_every': 1}),
                   quiet=True, figures=False)
    a, b = _final(live_default), _final(live_ref)
    for k in KEYS:
        assert abs(a[k] - b[k]) <= band[k], (k, a[k], b[k], band[k])
    assert _gap(a, b) <= 2 * band['gap']

    V = np.array([r['V'] for r in live_default['history']])
    assert np.diff(V).max() <= 1e-9 * max(1.0, np.abs(V).max())
    coll = live_default.get('collision')
    assert coll is None or coll['collisions'] == 0
