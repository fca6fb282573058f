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
``bench/thesis_ch3.py``: why ch. 3's learning differs from the thesis (docs/thesis.md).

The conclusion rests on computed properties: the script's learning lap is the
simulator's (same steps, same field error); the lap's length is set by the speed limits
(scaled by 175/210, the same profile flies the thesis's 210 steps); and the lap excites
every basis direction, so the error left after it is a matter of data and gain: it falls
with every further lap and with a larger gamma, to below the thesis's "converged".
"""

import os

from _fixtures import bench_module
from infopath_ros.core.scenario import load_scenario
from infopath_ros.sim.runner import run
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_the_scripts_lap_is_the_simulators():
    mod = bench_module('thesis_ch3')
    r = mod.learn({})
    sc = load_scenario(mod.CONFIG, overrides={'phases.shaping_steps': 0})
    s = run(sc, quiet=True, figures=False)
    assert r['steps'] == s['learning_steps']
    assert r['whole'] == pytest.approx(s['field_error_after_learning']['whole_region'][0],
                                       rel=1e-12)


def test_the_lap_is_set_by_the_speed_limits_and_the_error_by_data_and_gain():
    mod = bench_module('thesis_ch3')
    sc = load_scenario(mod.CONFIG)
    today = mod.learn({})
    s = 175 / 210
    slow = mod.learn({'persistent.v_min': float(sc.persistent.v_min[0]) * s,
                      'persistent.v_max': float(sc.persistent.v_max[0]) * s})
    # LP-S is scale-free in the speeds (SPEEDLP §2.3): the same profile, 210/175 as long
    assert abs(slow['steps'] - today['steps'] / s) <= 2
    assert slow['speed'] == pytest.approx(today['speed'] * s, rel=0.02)
    # every direction excited: the error is not in directions no data can reach
    assert today['weak'] == 0 and today['swept_fraction'] > 0.95
    laps = [today['whole']] + [mod.learn({'phases.learning_laps': n})['whole'] for n in (2, 3)]
    assert laps[0] > laps[1] > laps[2]
    assert laps[0] > 0.05 > mod.learn({'adaptation.gamma': sc.gains.gamma * 10})['whole']


def test_ch3s_estimate_after_learning_is_within_the_tolerance_the_computation_reaches():
    """
    The thesis's ch. 3 estimate "converges ... for all of the space" after its lap (p. 53).

    Ours, on the stated gains, is within 15 % after one lap (0.149, docs/thesis.md "Why ch.
    3's learning differs", row (a)) and within 1e-3 after three (8.1e-4, row (c)): the
    tolerance each lap count reaches, from a run of the simulator, not of the script.
    """
    one, three = (run(load_scenario(os.path.join(ROOT, 'config', 'ch3_single_pic.yaml'),
                                    overrides={'phases.learning_laps': laps,
                                               'phases.shaping_steps': 0}),
                      quiet=True, figures=False)['field_error_after_learning']
                  for laps in (1, 3))
    assert one['swept_fraction'] > 0.99              # the lap covers all of the space
    assert 0.1 < one['whole_region'][0] <= 0.15
    assert three['whole_region'][0] <= 1e-3
