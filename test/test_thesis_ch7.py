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
``bench/thesis_ch7.py``: why ch. 7's shaping differs from the thesis (docs/thesis.md).

The conclusions rest on computed properties checked here: the script's engine loop is
``infopath sim``'s (its Z is the runner's, bit for bit), the learning lap it splits into
the steps the speed profile needs and those the arbiter took is one path length flown,
the POIs it counts as reached are those within a footprint of the path, and its curve
measures (peak position, final over peak, the period mean) read what they claim.
"""

from _fixtures import bench_module
from infopath_ros.core.coverage import chord_lengths
from infopath_ros.core.scenario import load_scenario
from infopath_ros.sim.runner import run
import numpy as np

CHEAP = {'quadrature.resolution': 48}


def test_curve_measures_find_the_peak_and_the_period_mean_removes_the_period():
    mod = bench_module('thesis_ch7')
    z = np.concatenate([np.linspace(1.0, 3.0, 21), np.linspace(3.0, 2.4, 81)[1:]])
    start, pos, fin = mod.z_shape(z)
    assert start == 1.0 and pos == 20 / 100 and fin == 2.4 / 3.0
    # A rising trend under a period-50 ripple: the raw peak sits on a ripple crest, the
    # period mean is the trend itself (peak at the end, final / peak = 1).
    k = np.arange(301)
    trend = 1.0 + k / 300.0
    ripple = trend + 0.8 * np.sin(2 * np.pi * k / 50)
    avg, centres = mod.period_mean(ripple, 50)
    np.testing.assert_allclose(avg, np.interp(centres, k, trend), atol=1e-12)
    assert len(avg) == len(ripple) - 49 and centres[0] == 24.5
    spos, sfin = mod.smoothed_shape(ripple, 50)
    assert sfin == 1.0 and spos == centres[-1] / 300
    assert mod.z_shape(ripple)[2] < 0.9


def test_the_engine_loop_is_infopath_sims():
    mod = bench_module('thesis_ch7')
    over = dict(CHEAP, **{'phases.learning_laps': 0, 'phases.shaping_steps': 25})
    rec = mod.fly(over, keep=(25,))
    ref = run(load_scenario(mod.CH7, overrides=over), quiet=True, figures=False)
    assert np.array_equal(rec['Z_mean'], [h['Z_mean'] for h in ref['history']])
    for r, rob in enumerate(ref['robots']):
        np.testing.assert_array_equal(rec['kept'][25]['paths'][r], rob['final_path'])
        assert rec['kept'][25]['periods'][r] == rob['period']
    pos = rec['phi_poi'] > 0
    np.testing.assert_allclose(rec['Z_pos_mean'] * pos.sum(), rec['Z_mean'] * len(pos),
                               rtol=1e-12, atol=1e-12)


def test_the_learning_lap_is_one_path_length_split_into_profile_and_arbiter_steps():
    mod = bench_module('thesis_ch7')
    rec = mod.fly(dict(CHEAP, **{'phases.shaping_steps': 1}), keep=(1,))
    sc, dt = rec['scenario'], rec['scenario'].dt
    assert rec['learning_steps'] == rec['lap_steps'].max()
    for r, p in enumerate(rec['initial_paths']):
        n = int(rec['lap_steps'][r])
        length = mod.path_length(p)
        flown = rec['learning_flown'][:n, r].sum()
        # One lap of the closed path (straight steps cut the corners a little).
        assert 0.97 * length < flown <= length + sc.persistent.v_max[r] * dt
        need = (rec['learning_flown'][:n, r] / (rec['learning_speed'][:n, r] * dt)).sum()
        assert length / (sc.persistent.v_max[r] * dt) * 0.97 < need <= n
        assert need < length / (sc.persistent.v_min[r] * dt)
    rows = mod.lap_rows(rec)
    assert len(rows) == 2 and rows[1].endswith(f'| {rec["learning_steps"]} |')


def test_reached_points_of_interest_are_those_within_a_footprint_of_the_path():
    mod = bench_module('thesis_ch7')
    sc = load_scenario(mod.CH7, overrides=CHEAP)
    pc = sc.persistent
    phi = sc.basis.evaluate(pc.pois) @ sc.a_true
    rep = mod.coverage(sc.paths, [np.full(len(p), 1.0) for p in sc.paths], sc, phi, pc.rho)
    tau = np.asarray(rep.tau)
    for r, p in enumerate(sc.paths):
        near = chord_lengths(p, pc.pois, float(pc.rho[r])).sum(axis=1) > 0
        np.testing.assert_array_equal(tau[r] > 0, near)
    # The field is an arc over the right half: robot 1's zig-zag (left half) reaches only
    # a few of the POIs with phi > 0, robot 2's most of them.
    pos = phi > 0
    assert ((tau[0] > 0) & pos).sum() < ((tau[1] > 0) & pos).sum()
