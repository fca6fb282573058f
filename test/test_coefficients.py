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
Tests of ``params.csv`` and of the figures drawn from the learning phase.

Fig. 7-4 (``coefficients.png``), the estimate at the learning snapshots
(``field_learning.png``), and the axis labels of ``errors.png``.
"""

import csv
import json
import math
import os

from _fixtures import run_keeping_figures
from infopath_ros.cli import thesis
from infopath_ros.core.scenario import load_scenario
from infopath_ros.sim.coefficients import params_columns
import numpy as np
import pytest

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')
SNAPS = [1, 60]


@pytest.fixture(scope='module')
def team_run(tmp_path_factory):
    """Two robots, a full learning lap and 3 shaping steps; every figure kept (Agg)."""
    out = tmp_path_factory.mktemp('coef')
    sc = load_scenario(os.path.join(CONFIG, 'ch4_6_1_wn_case1.yaml'),
                       overrides={'phases.shaping_steps': 3, 'quadrature.resolution': 64,
                                  'figures.learning_snapshots': SNAPS})
    s, drawn = run_keeping_figures(sc, out)
    with open(out / 'params.csv', newline='') as f:
        reader = csv.DictReader(f)
        params = (reader.fieldnames, list(reader))
    with open(out / 'metrics.csv', newline='') as f:
        metrics = list(csv.DictReader(f))
    return {'out': out, 'scenario': sc, 'summary': s, 'figs': drawn, 'params': params,
            'metrics': metrics}


def _estimates(rows, n_robots, m):
    """Return the ``a_hat`` and ``a_tilde`` columns as ``(steps, N, m)`` arrays."""
    a_hat = np.array([[float(r[f'a_hat_{j}']) for j in range(1, m + 1)] for r in rows])
    a_tilde = np.array([[float(r[f'a_tilde_{j}']) for j in range(1, m + 1)] for r in rows])
    return (a_hat.reshape(-1, n_robots, m), a_tilde.reshape(-1, n_robots, m))


def test_params_csv_has_a_row_per_learning_step_and_robot(team_run):
    names, rows = team_run['params']
    s = team_run['summary']
    m, n_robots, steps = len(s['a_true']), len(s['robots']), s['learning_steps']
    assert names == params_columns(m) and m == 25 and n_robots == 2
    assert len(rows) == (steps + 1) * n_robots
    assert [int(r['step']) for r in rows] == [k for k in range(steps + 1)
                                              for _ in range(n_robots)]
    assert [int(r['robot']) for r in rows] == [1, 2] * (steps + 1)
    # The same step has the same time in both files (rows 0 .. L of metrics.csv).
    t_metrics = [float(r['t']) for r in team_run['metrics'][:steps + 1]]
    assert [float(r['t']) for r in rows[::n_robots]] == t_metrics
    assert all(r['phase'] == 'learning' for r in team_run['metrics'][:steps + 1])


def test_coefficient_errors_are_the_recorded_estimates_minus_the_true_weights(team_run):
    names, rows = team_run['params']
    s = team_run['summary']
    a_true = np.asarray(s['a_true'])
    a_hat, a_tilde = _estimates(rows, len(s['robots']), len(a_true))
    np.testing.assert_array_equal(a_tilde, a_hat - a_true)
    # The estimates are those the runner's snapshots hold (a separate copy, taken by
    # _snap), at every learning snapshot and at the end of learning.
    keys = sorted(k for p, k in s['snapshots'] if p == 'learning')
    assert keys == [0, *SNAPS, s['learning_steps']]
    for k in keys:
        np.testing.assert_array_equal(a_hat[k], s['snapshots'][('learning', k)]['a_hat'])
    np.testing.assert_array_equal(a_hat[0], np.tile(team_run['scenario'].a_hat_init, (2, 1)))
    # Learning moved the estimates towards the true weights (the data term acts).
    err = np.abs(a_tilde).max(axis=2)
    assert np.all(err[-1] < 0.05 * err[0])


def test_coefficients_figure_draws_robot_1s_error_of_each_coefficient(team_run):
    fig = team_run['figs']['coefficients.png']
    assert os.path.getsize(team_run['out'] / 'coefficients.png') > 10_000
    ax = fig.axes[0]
    names, rows = team_run['params']
    s = team_run['summary']
    _, a_tilde = _estimates(rows, len(s['robots']), len(s['a_true']))
    lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2]
    assert len(lines) == a_tilde.shape[2]
    for j, ln in enumerate(lines):
        np.testing.assert_array_equal(ln.get_xdata(), np.arange(s['learning_steps'] + 1))
        np.testing.assert_array_equal(ln.get_ydata(), a_tilde[:, 0, j])
    assert 'Learning iterations' in ax.get_xlabel()
    assert '[phi m^2]' in ax.get_ylabel()       # the coefficients' unit (SPEC §1's basis)


def test_field_learning_figure_shows_each_snapshot_estimate_beside_the_true_field(team_run):
    fig = team_run['figs']['field_learning.png']
    assert os.path.getsize(team_run['out'] / 'field_learning.png') > 10_000
    s = team_run['summary']
    sc = team_run['scenario']
    keys = [*SNAPS, s['learning_steps']]
    panels = [ax for ax in fig.axes if ax.images]       # the colour bar has no image
    assert len(panels) == 2 * (1 + len(keys))           # robots 1 and 2, true + snapshots
    xmin, ymin, xmax, ymax = sc.region.bounds
    for r in range(2):
        row = panels[r * (1 + len(keys)):(r + 1) * (1 + len(keys))]
        assert row[0].get_title() == 'True field phi'
        for ax, k in zip(row[1:], keys):
            assert ax.get_title() == f'Learning iteration: {k}'
            img = np.asarray(ax.images[0].get_array())
            gx, gy = np.meshgrid(np.linspace(xmin, xmax, img.shape[1]),
                                 np.linspace(ymin, ymax, img.shape[0]))
            pts = np.column_stack([gx.ravel(), gy.ravel()])
            want = sc.basis.evaluate(pts) @ s['snapshots'][('learning', k)]['a_hat'][r]
            np.testing.assert_allclose(img.ravel(), want, rtol=1e-12, atol=1e-12)
    # One colour scale: the true field's.
    clims = {ax.images[0].get_clim() for ax in panels}
    assert len(clims) == 1


def test_errors_figure_labels_every_axis_and_starts_the_waypoint_error_at_0(team_run):
    fig = team_run['figs']['errors.png']
    axes = fig.axes
    assert len(axes) == 3
    for ax in axes:
        assert ax.get_xlabel() and ax.get_ylabel(), ax.get_title()
        assert '[' in ax.get_ylabel()                  # with its unit
    waypoint = next(ax for ax in axes if ax.get_title() == 'Mean waypoint position error')
    assert waypoint.get_ylim()[0] == 0


def test_summary_lists_the_new_figures(team_run):
    listed = json.loads((team_run['out'] / 'summary.json').read_text())['figures']
    assert {'coefficients.png', 'field_learning.png'} <= set(listed)


def test_thesis_reads_params_csv_and_measures_robot_1s_coefficient_error(team_run):
    res = thesis.RunResult.load(str(team_run['out']))
    names, rows = team_run['params']
    s = team_run['summary']
    _, a_tilde = _estimates(rows, len(s['robots']), len(s['a_true']))
    np.testing.assert_array_equal(res.coefficient_errors, a_tilde)
    worst = np.abs(a_tilde[:, 0, :]).max(axis=1)
    assert thesis.MEASURES['coefficient_error_to_zero']([res]) == worst[-1] / worst.max()
    # A run without params.csv (made before it existed) is not measured, not a crash.
    os.rename(team_run['out'] / 'params.csv', team_run['out'] / 'params.bak')
    try:
        old = thesis.RunResult.load(str(team_run['out']))
        assert old.coefficient_errors is None
        assert math.isnan(thesis.MEASURES['coefficient_error_to_zero']([old]))
    finally:
        os.rename(team_run['out'] / 'params.bak', team_run['out'] / 'params.csv')
