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

Shaping curves start at the last learning value (figs. 3-5, 3-6), V's axis has its unit,
the path snapshots show the points of interest and the footprints (figs. 3-4, 3-7), the
robots' colours stand out of the grey field under them, the margins legend names every
robot beside the axes (fig. 5-7), and the path-shaping label stays inside the axes.
"""

import os

from _fixtures import kept_figures, run_keeping_figures
from infopath_ros.core.scenario import load_scenario
from infopath_ros.sim import figures
from matplotlib.collections import PathCollection
from matplotlib.patches import Circle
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
    s, drawn = run_keeping_figures(sc, out)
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


def test_persistent_path_snapshots_draw_the_pois_and_each_footprint(ch3_run):
    sc, s = ch3_run['scenario'], ch3_run['summary']
    pc = sc.persistent
    phi = sc.basis.evaluate(pc.pois) @ sc.a_true
    want = pc.pois[phi > 0]
    assert 0 < len(want) < len(pc.pois)       # the grid has points with phi = 0: left out
    for phase in ('learning', 'shaping'):
        fig = ch3_run['figs'][f'paths_{phase}.png']
        panels = [ax for ax in fig.axes if ax.images]
        keys = sorted(k for p, k in s['snapshots'] if p == phase)
        assert len(panels) == len(keys) >= 2
        for ax, k in zip(panels, keys):
            (dots,) = [c for c in ax.collections if isinstance(c, PathCollection)]
            np.testing.assert_array_equal(dots.get_offsets(), want)
            assert dots.get_facecolor()[0][1] > 0.7 > dots.get_facecolor()[0][0]   # green
            circles = [p for p in ax.patches if isinstance(p, Circle)]
            robots = s['snapshots'][(phase, k)]['robots']
            assert len(circles) == len(robots) == sc.n_robots
            for circle, pos, rho in zip(circles, robots, pc.rho):
                np.testing.assert_array_equal(circle.center, pos)
                assert circle.radius == rho
    assert 'points of interest' in ch3_run['figs']['paths_shaping.png'].get_suptitle()


def test_paths_draw_the_robot_colour_above_the_waypoint_dots(ch3_run):
    ax = [a for a in ch3_run['figs']['paths_shaping.png'].axes if a.images][0]
    path = next(ln for ln in ax.get_lines() if ln.get_label() == 'robot 1')
    dots = next(ln for ln in ax.get_lines() if ln.get_marker() == 'o')
    assert path.get_zorder() > dots.get_zorder()
    assert len(dots.get_xdata()) == len(path.get_xdata()) - 1     # the loop closes once


def _chroma(rgb):
    rgb = np.asarray(rgb, dtype=float)[..., :3]
    return rgb.max(axis=-1) - rgb.min(axis=-1)


def test_robot_colours_stand_out_of_the_field_under_the_paths(ch3_run):
    """Issue #20 item 8: on YlOrRd, the orange and red robots vanished into the field."""
    fig = ch3_run['figs']['paths_shaping.png']
    panels = [ax for ax in fig.axes if ax.images]
    field = panels[0].images[0].get_cmap()(np.linspace(0.0, 1.0, 256))
    # The field under the paths is grey (no hue); every robot colour has one, and no two
    # robots of the ten of ch. 5 share a colour.
    assert _chroma(field).max() < 0.02
    robots = np.array([figures._COLOURS[r % len(figures._COLOURS)] for r in range(10)])
    assert _chroma(robots).min() > 0.2
    gaps = np.linalg.norm(robots[:, None] - robots[None], axis=-1)
    assert gaps[~np.eye(10, dtype=bool)].min() > 0.2
    for ax in panels:
        path = next(ln for ln in ax.get_lines() if ln.get_label() == 'robot 1')
        assert np.allclose(path.get_color(), robots[0])
        assert path.get_path_effects(), 'the path has no white edge'
    # The robots' legend is the figure's, below every panel: it covers none of them.
    (legend,) = fig.legends
    fig.canvas.draw()
    box = legend.get_window_extent()
    assert [t.get_text() for t in legend.get_texts()] == ['robot 1']
    assert all(box.y1 <= ax.get_window_extent().y0 for ax in panels)


def test_paths_without_pois_or_footprints_add_neither(tmp_path):
    """A bag's paths (``infopath report``) have no field, POIs or footprints."""
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    with kept_figures() as drawn:
        figures.paths_figure(str(tmp_path), 'p.png', [('t', {'paths': [square]})],
                             suptitle='bag')
    ax = drawn['p.png'].axes[0]
    assert not ax.collections and not ax.patches
    assert drawn['p.png'].get_suptitle() == 'bag'


@pytest.mark.parametrize('n_robots', [1, 10])
def test_margins_legend_names_every_robot_and_hides_no_curve(tmp_path, n_robots):
    """Fig. 5-7 labels Estimated 1 .. 10 and True; with several robots, beside the axes."""
    t = np.arange(50.0)
    est = np.sin(t[:, None] / 10 + np.arange(n_robots)) * 3
    with kept_figures() as drawn:
        figures.margin_figure(str(tmp_path), t, est, true=t / 10 - 2, xlabel='steps',
                              phase_start=20)
    fig = drawn['margins.png']
    ax = fig.axes[0]
    legend = ax.get_legend()
    labels = [tx.get_text() for tx in legend.get_texts()]
    if n_robots == 1:
        assert labels == ['True S', 'Estimated S_hat']
        return
    assert labels == ['True S'] + [f'Estimated S_hat_{k}' for k in range(1, n_robots + 1)]
    # Each robot its own colour, and the legend outside the axes, inside the figure.
    colours = {tuple(ln.get_color()) for ln in ax.get_lines()
               if ln.get_label().startswith('Estimated')}
    assert len(colours) == n_robots
    fig.canvas.draw()
    box, frame = legend.get_window_extent(), ax.get_window_extent()
    assert box.x0 >= frame.x1
    assert box.x1 <= fig.bbox.x1 and box.y0 >= fig.bbox.y0


@pytest.mark.parametrize('start', [5, 48])
def test_the_path_shaping_label_stays_inside_the_axes(tmp_path, start):
    """A short shaping run puts the phase line near the right edge: its label goes left."""
    t = np.arange(50.0)
    with kept_figures() as drawn:
        figures.accumulation_figure(str(tmp_path), t, t / 5, t / 2, xlabel='steps',
                                    phase_start=start)
    fig = drawn['accumulation.png']
    ax = fig.axes[0]
    (label,) = [tx for tx in ax.texts if tx.get_text().strip() == 'path shaping']
    fig.canvas.draw()
    box, frame = label.get_window_extent(), ax.get_window_extent()
    assert frame.x0 <= box.x0 and box.x1 <= frame.x1
