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
What the thesis-style figures of a persistent run draw (``sim/figures.py``).

Shaping curves start at the last learning value (figs. 3-5, 3-6) and V's axis has its unit.
"""

import os

from infopath_ros.core.scenario import load_scenario
from infopath_ros.sim import figures
from infopath_ros.sim.runner import run
import numpy as np
import pytest

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')
SHAPING = 4


@pytest.fixture(scope='module')
def ch3_run(tmp_path_factory):
    """Ch. 3's robot: a full learning lap and 4 shaping steps; every figure kept (Agg)."""
    out = tmp_path_factory.mktemp('fig_ch3')
    sc = load_scenario(os.path.join(CONFIG, 'ch3_single_pic.yaml'),
                       overrides={'phases.shaping_steps': SHAPING, 'quadrature.resolution': 64,
                                  'figures.learning_snapshots': [1],
                                  'figures.shaping_snapshots': [2]})
    drawn = {}
    save = figures._save

    def keep(fig, out_dir, name, **kw):
        drawn[name] = fig          # still readable after _save closes it
        return save(fig, out_dir, name, **kw)

    mp = pytest.MonkeyPatch()
    mp.setattr(figures, '_save', keep)
    try:
        s = run(sc, str(out), quiet=True)
    finally:
        mp.undo()
    return {'out': out, 'scenario': sc, 'summary': s, 'figs': drawn}


def _curves(ax):
    return [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2]


def test_shaping_curves_start_at_the_last_learning_value(ch3_run):
    s = ch3_run['summary']
    rows, last = s['history'], s['learning_steps']
    assert rows[last]['phase'] == 'learning' and rows[last + 1]['phase'] == 'shaping'
    shaping_rows = rows[last:]                          # iteration 0 .. SHAPING
    learning_ax, shaping_ax = ch3_run['figs']['lyapunov.png'].axes
    (v_learning,) = _curves(learning_ax)
    (v_shaping,) = _curves(shaping_ax)
    np.testing.assert_array_equal(v_shaping.get_xdata(), np.arange(SHAPING + 1))
    np.testing.assert_array_equal(v_shaping.get_ydata(), [r['V'] for r in shaping_rows])
    # The shaping curve's first point is the learning curve's last one.
    assert v_shaping.get_ydata()[0] == v_learning.get_ydata()[-1]
    assert v_learning.get_xdata()[-1] == last
    waypoint = next(ax for ax in ch3_run['figs']['errors.png'].axes
                    if ax.get_title() == 'Mean waypoint position error')
    lines = {ln.get_label(): ln for ln in _curves(waypoint)}
    keys = {'Estimated (all waypoints)': 'mean_waypoint_error_est',
            'True (all waypoints)': 'mean_waypoint_error_true',
            'Estimated, I_i-weighted': 'mean_waypoint_error_moving_est',
            'True, I_i-weighted': 'mean_waypoint_error_moving_true'}
    assert set(lines) == set(keys)
    for label, key in keys.items():
        np.testing.assert_array_equal(lines[label].get_xdata(), np.arange(SHAPING + 1))
        np.testing.assert_array_equal(lines[label].get_ydata(), [r[key] for r in shaping_rows])
    # Before the first switch every waypoint is free (I_i = 1): the weighted error starts
    # where the unweighted one does, above 0.
    first = {label: ln.get_ydata()[0] for label, ln in lines.items()}
    assert first['True, I_i-weighted'] == first['True (all waypoints)'] > 0
    assert first['Estimated, I_i-weighted'] == first['Estimated (all waypoints)'] > 0


def test_lyapunov_axes_name_the_unit_of_v(ch3_run):
    for ax in ch3_run['figs']['lyapunov.png'].axes:
        assert ax.get_ylabel() == 'V [phi m^4]'
        assert ax.get_xlabel().endswith('iterations')
