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
Thesis-style figures of a simulator run (the thesis's chs. 2-5 and 7) and of a bag.

Figs. 2-2 .. 2-7, 3-2 .. 3-8, 4-2 .. 4-8, 5-1 .. 5-8, 7-3 .. 7-11 and 7-13; each function
names the figures it draws.

:func:`draw_all` draws a simulator run from its rows; ``infopath report`` (``report.py``)
draws a bag's run with the same functions (:func:`paths_figure`, :func:`margin_figure`,
:func:`accumulation_figure`) and :func:`stacked_figure` for its time series. Only this
module imports matplotlib (Agg backend: files, no screen).
"""

import os

import matplotlib

matplotlib.use('Agg')
from matplotlib import patheffects  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

# Robot colours over a field: tab10's saturated colours (its grey, C7, left out) and navy
# for a tenth robot (ch. 5). Under the robots the field is drawn in greys (white to mid
# grey, _PATH_FIELD_CMAP): on YlOrRd, orange and red robots vanished into the field.
_COLOURS = tuple(c for k, c in enumerate(plt.get_cmap('tab10').colors) if k != 7) + (
    matplotlib.colors.to_rgb('navy'),)
_PATH_FIELD_CMAP = matplotlib.colors.LinearSegmentedColormap.from_list(
    'field_under_paths', plt.get_cmap('Greys')(np.linspace(0.0, 0.5, 256)))
#: A white edge round every robot line: it stays readable where it crosses another line.
_EDGE = [patheffects.withStroke(linewidth=2.8, foreground='white')]


def draw_all(out_dir, scenario, team, rows, snapshots, coefficients):
    """
    Draw every figure of a run into ``out_dir``.

    Parameters
    ----------
    snapshots : dict
        ``(phase, iteration) -> snapshot`` (``runner._snap``); ``('learning', 0)`` holds
        the initial paths.
    coefficients : CoefficientRecorder
        Every robot's estimate over learning (``coefficients.py``, ``params.csv``).

    Returns
    -------
    list of str
        The file names written.

    """
    files = []
    field = _FieldImage(scenario, team)
    pc = scenario.persistent
    # Figs. 3-4, 3-7, 5-4, 5-8, 7-3, 7-13 draw the points of interest (those with
    # phi > 0, section 3.4.2) as green dots; 3-4, 3-7, 5-4, 5-8 also each robot's
    # footprint F_r (a circle of radius rho_r around it, SPEC section 6).
    pois = None if pc is None else pc.pois[team.phi_poi > 0]
    footprints = None if pc is None else pc.rho
    for phase, title in (('learning', 'Learning iteration'),
                         ('shaping', 'Path-shaping iteration')):
        keys = sorted(k for p, k in snapshots if p == phase)
        if keys:
            name = f'paths_{phase}.png'
            paths_figure(out_dir, name, [(f'{title}: {k}', snapshots[(phase, k)]) for k in keys],
                         suptitle=f'{scenario.name}: paths over the true field', field=field,
                         pois=pois, footprints=footprints)
            files.append(name)
    if pc is not None:
        files.append(_margin_rows_figure(out_dir, rows, scenario.n_robots))
        files.append(_accumulation_rows_figure(out_dir, rows))
        files.append(_footprint_figure(out_dir, field, scenario, team))
    files.append(_lyapunov_figure(out_dir, rows))
    files.append(_errors_figure(out_dir, rows, scenario.n_robots))
    files.append(_estimate_figure(out_dir, field, team))
    files.append(_field_learning_figure(out_dir, field, team, snapshots, scenario.name))
    files.append(_coefficient_figure(out_dir, coefficients, scenario.name))
    return files


class _FieldImage:
    """The true field on a fine raster over the region's bounding box."""

    def __init__(self, scenario, team, res=160):
        xmin, ymin, xmax, ymax = scenario.region.bounds
        xs = np.linspace(xmin, xmax, res)
        ys = np.linspace(ymin, ymax, res)
        gx, gy = np.meshgrid(xs, ys)
        self.points = np.column_stack([gx.ravel(), gy.ravel()])
        self.shape = gx.shape
        self.extent = (xmin, xmax, ymin, ymax)
        self.kmat = team.basis.evaluate(self.points)
        self.true = (self.kmat @ team.a_true).reshape(self.shape)
        self.region = scenario.region

    def estimate(self, a_hat):
        return (self.kmat @ a_hat).reshape(self.shape)

    def draw(self, ax, values=None, vmax=None, cmap='YlOrRd'):
        img = self.true if values is None else values
        top = vmax if vmax is not None else max(float(self.true.max()), 1e-9)
        im = ax.imshow(img, origin='lower', extent=self.extent, cmap=cmap, vmin=0, vmax=top)
        v = np.vstack([self.region.vertices, self.region.vertices[:1]])
        ax.plot(v[:, 0], v[:, 1], color='0.3', lw=0.8)
        ax.set_aspect('equal')
        ax.set_xlim(self.extent[0], self.extent[1])
        ax.set_ylim(self.extent[2], self.extent[3])
        return im


def _save(fig, out_dir, name, *, tight_layout=False, bbox_tight=False):
    """Write ``fig`` as ``out_dir/name`` (90 dpi), close it and return ``name``."""
    if tight_layout:
        fig.tight_layout()
    fig.savefig(os.path.join(out_dir, name), dpi=90,
                bbox_inches='tight' if bbox_tight else None)
    plt.close(fig)
    return name


def paths_figure(out_dir, name, snaps, *, suptitle, field=None, pois=None, footprints=None):
    """
    Draw closed paths at several times, one panel per snapshot; return ``name``.

    Parameters
    ----------
    snaps : list of (str, dict)
        Panel title and snapshot: ``paths`` (list of (n_r, 2) arrays [m]), optionally
        ``robots`` ((N, 2) positions, drawn as arrowheads towards ``targets``, the target
        waypoint indices) and ``tracks`` (list of (k, 2) arrays or None: where each robot
        has been, dotted).
    suptitle : str
    field : _FieldImage, optional
        The true field drawn underneath (simulator runs; a bag has no field).
    pois : (k, 2) array_like, optional
        Points of interest [m], green dots in every panel (figs. 3-4, 5-4, 7-13).
    footprints : (N,) array_like, optional
        Footprint radius rho_r of each robot [m]: a circle in the robot's colour around
        each robot drawn (figs. 3-4, 3-7, 5-4, 5-8).

    """
    n = len(snaps)
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.2 * rows), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.axis('off')
    im = None
    for i, (ax, (label, snap)) in enumerate(zip(axes.ravel(), snaps)):
        if field is not None:
            im = field.draw(ax, cmap=_PATH_FIELD_CMAP)
        if pois is not None:
            ax.scatter(*np.asarray(pois, dtype=float).T, s=9, color='limegreen',
                       edgecolors='darkgreen', linewidths=0.4, zorder=2,
                       label='points of interest')
        tracks = snap.get('tracks') or [None] * len(snap['paths'])
        for r, (p, track) in enumerate(zip(snap['paths'], tracks)):
            c = _COLOURS[r % len(_COLOURS)]
            loop = np.vstack([p, p[:1]])
            # The waypoints under the path: on top, their dots hid the robots' colours. They
            # are wider than the path's white edge, so each shows as a black rim.
            ax.plot(p[:, 0], p[:, 1], 'o', ms=3.6, color='k', zorder=3)
            ax.plot(loop[:, 0], loop[:, 1], '-', color=c, lw=1.5, zorder=4,
                    label=f'robot {r + 1}', path_effects=_EDGE)
            if track is not None and len(track):
                ax.plot(track[:, 0], track[:, 1], ':', color=c, lw=0.9, zorder=4)
            if snap.get('robots') is not None:
                pos = snap['robots'][r]
                goal = p[snap['targets'][r]]
                d = goal - pos
                ang = np.degrees(np.arctan2(d[1], d[0])) if np.hypot(*d) > 0 else 0.0
                ax.plot(pos[0], pos[1], marker=(3, 0, ang - 90), ms=9, color='k', zorder=5)
                if footprints is not None:
                    ax.add_patch(matplotlib.patches.Circle(
                        pos, float(footprints[r]), fill=False, edgecolor=c, lw=1.2,
                        zorder=5, label=f'footprint, robot {r + 1}', path_effects=_EDGE))
        ax.set_title(label)
        ax.set_xlabel('x [m]')
        if i % cols == 0:                    # one y label a row: it would overlap the next
            ax.set_ylabel('y [m]')
        ax.set_aspect('equal')
    if field is not None:
        fig.colorbar(im, ax=axes.ravel().tolist(), shrink=0.7, label='phi(q) [units of phi]')
    # One legend of the robots below the panels: inside a panel it hid a path.
    handles = [ln for ln in axes[0][0].get_lines() if ln.get_label().startswith('robot ')]
    if handles:
        # Just below the lowest panel's x label (the panels' equal aspect leaves a margin).
        renderer = fig.canvas.get_renderer()
        bottom = min(ax.get_tightbbox(renderer).transformed(fig.transFigure.inverted()).y0
                     for ax in axes.ravel()[:n])
        fig.legend(handles=handles, loc='upper center', bbox_to_anchor=(0.5, bottom),
                   ncol=min(len(handles), 5), fontsize=8, frameon=False)
    if pois is not None or footprints is not None:
        what = [w for w, x in (('green dots: points of interest (phi > 0)', pois),
                               ('circles: footprints', footprints)) if x is not None]
        suptitle = f'{suptitle}\n' + '; '.join(what)
    fig.suptitle(suptitle)
    return _save(fig, out_dir, name, bbox_tight=True)


def stacked_figure(out_dir, name, panels, *, xlabel, title=None, sharex=True):
    """
    Draw time series in panels stacked on one time axis; return ``name``.

    Parameters
    ----------
    panels : list of (str, list of (x, y, label, dict))
        Per panel its y label and its lines: x and y values, a legend label (None: no
        entry) and keyword arguments of ``Axes.plot`` (``drawstyle='steps-post'`` for
        counts).
    xlabel : str
        Label (with unit) of the shared time axis.
    title : str, optional
        Title of the top panel.

    """
    fig, axes = plt.subplots(len(panels), 1, figsize=(6.5, 2.2 + 1.9 * len(panels)),
                             squeeze=False, sharex=sharex)
    for ax, (ylabel, lines) in zip(axes[:, 0], panels):
        for x, y, label, kw in lines:
            ax.plot(x, y, label=label, **kw)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        if lines and all(kw.get('drawstyle') == 'steps-post' for _, _, _, kw in lines):
            # A count: whole ticks from 0 (a constant 1 was drawn on ticks 0.96 .. 1.04).
            top = max([1.0] + [float(np.max(y)) for _, y, _, _ in lines if len(y)])
            ax.set_ylim(-0.25, top + 0.25)
            ax.yaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
        if any(label for _, _, label, _ in lines):
            ax.legend(fontsize=7)
    if title:
        axes[0, 0].set_title(title, fontsize=10)
    axes[-1, 0].set_xlabel(xlabel)
    return _save(fig, out_dir, name, tight_layout=True)


def _series(rows, phase, key):
    sel = [r for r in rows if r['phase'] == phase]
    return np.array([r['step'] for r in sel]), np.array([r[key] for r in sel])


def _shaping_series(rows, key):
    """
    Return path-shaping iterations 0 .. K and ``key`` at each.

    Iteration 0 is the last learning row, the state path shaping starts from: "the
    initial value of this function in the path morphing phase is the final value of the
    function in the learning phase" (ch. 3 on fig. 3-6, ch. 5 on fig. 5-6); the thesis's
    shaping curves (figs. 2-5, 2-6, 3-5, 3-6, 4-7, 5-5, 5-6, 7-8, 7-9) start there.
    Empty arrays when the run has no shaping step.
    """
    first = next((i for i, r in enumerate(rows) if r['phase'] == 'shaping'), None)
    if first is None:
        return np.array([], dtype=int), np.array([])
    sel = rows[first - 1:]                 # row 0 is always a learning row
    s0 = sel[0]['step']
    return np.array([r['step'] - s0 for r in sel]), np.array([r[key] for r in sel])


# V = H + (1/2) sum_r a_tilde_r^T Gamma^-1 a_tilde_r (2.25), (4.19): H (4.2) integrates
# (W_s/2) ||q - p||^2 phi(q) dq [m^2 x phi x m^2], W_s without unit (M_i e_i + alpha_i in
# phi m^3, as errors.png); W_n [phi m^2] and Gamma [phi / m^4] give the other terms the same.
V_UNIT = 'phi m^4'
# The basis (SPEC §1) is normalised by 1/(2 pi sigma^2), in 1/m^2, so its coefficients
# are in phi m^2.
A_UNIT = 'phi m^2'
V_LABEL = f'V [{V_UNIT}]'


def _lyapunov_figure(out_dir, rows):
    """Figs. 2-3, 2-6, 3-3, 3-6, 4-3, 4-7, 5-2, 5-6, 7-7, 7-9: V (2.25), (4.19) per phase."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    panels = ((axes[0], 'learning', 'Learning iterations', _series(rows, 'learning', 'V')),
              (axes[1], 'shaping', 'Path shaping iterations', _shaping_series(rows, 'V')))
    for ax, phase, label, (s, v) in panels:
        if len(s):
            ax.plot(s - s[0], v, color='C0')
        ax.set_xlabel(label)
        ax.set_ylabel(V_LABEL)
        ax.set_title(f'Lyapunov-like function, {phase}')
        ax.grid(alpha=0.3)
    return _save(fig, out_dir, 'lyapunov.png', tight_layout=True)


def _errors_figure(out_dir, rows, n_robots):
    """
    Figs. 2-2, 2-5, 3-2, 3-5, 4-2, 4-4, 4-6, 5-1, 5-3, 5-5, 7-5, 7-6, 7-8 (SPEC section 5).

    The integral parameter error over learning, the mean waypoint error
    ||M_i e_i + alpha_i|| (2.17) over shaping and, with several robots, the consensus
    error (4.16) over the whole run.
    """
    ncol = 3 if n_robots > 1 else 2
    fig, axes = plt.subplots(1, ncol, figsize=(4.6 * ncol, 3.8))
    s, v = _series(rows, 'learning', 'param_error_integral')
    axes[0].plot(s, v, color='C2')
    axes[0].set_xlabel('Learning iterations')
    axes[0].set_ylabel('int w (phi_hat - phi)^2 dt [phi^2 s]')
    axes[0].set_title('Integral parameter error' + (' (mean)' if n_robots > 1 else ''))
    # From the last learning row (iteration 0, _shaping_series), as figs. 2-5, 3-5, 5-5.
    s, vt = _shaping_series(rows, 'mean_waypoint_error_true')
    _, ve = _shaping_series(rows, 'mean_waypoint_error_est')
    # Persistent scenarios: the thesis plots I_i ||M_i e_i + alpha_i|| (the waypoints
    # that move; every I_i = 1 at iteration 0, before any switch); the unweighted error
    # is drawn thin beside it.
    switched = bool(len(s)) and rows[-1].get('mean_waypoint_error_moving_true') is not None
    if len(s):
        faint = {'alpha': 0.35, 'lw': 0.8} if switched else {}
        tag = ' (all waypoints)' if switched else ''
        axes[1].plot(s, ve, label='Estimated' + tag, color='C0', **faint)
        axes[1].plot(s, vt, '--', label='True' + tag, color='C3', **faint)
        if switched:
            _, me = _shaping_series(rows, 'mean_waypoint_error_moving_est')
            _, mt = _shaping_series(rows, 'mean_waypoint_error_moving_true')
            axes[1].plot(s, me, label='Estimated, I_i-weighted', color='C0')
            axes[1].plot(s, mt, '--', label='True, I_i-weighted', color='C3')
        axes[1].legend(fontsize=7 if switched else None)
    axes[1].set_xlabel('Path shaping iterations')
    axes[1].set_ylabel('mean ||M_i e_i + alpha_i|| [phi m^3]')
    axes[1].set_ylim(bottom=0)
    axes[1].set_title('Mean waypoint position error')
    if n_robots > 1:
        s = np.array([r['step'] for r in rows])
        v = np.array([r['consensus_error'] for r in rows])
        axes[2].plot(s, v, color='C4')
        axes[2].set_xlabel('Iterations (learning, then shaping)')
        axes[2].set_ylabel(f"sum l_rr' ||a_hat_r - a_hat_r'||\n[{A_UNIT}]")
        axes[2].set_title('Consensus error')
    for ax in axes:
        ax.grid(alpha=0.3)
    return _save(fig, out_dir, 'errors.png', tight_layout=True)


def _estimate_figure(out_dir, field, team):
    """Draw the true field, the final estimates K a_hat_r of robots 1 and 2 and their errors."""
    shown = list(range(min(team.n_robots, 2)))
    # Constrained layout: every colour bar gets its own room beside its panel (a bar
    # drawn with tight_layout covered the next panel).
    fig, axes = plt.subplots(1, 1 + 2 * len(shown), figsize=(4.4 * (1 + 2 * len(shown)), 4),
                             layout='constrained')
    vmax = float(field.true.max())
    im = field.draw(axes[0], vmax=vmax)
    axes[0].set_title('True field phi')
    axes[0].set_ylabel('y [m]')
    fig.colorbar(im, ax=axes[0], shrink=0.8, label='phi(q) [units of phi]')
    for j, r in enumerate(shown):
        est = field.estimate(team.a_hat[r])
        im = field.draw(axes[1 + 2 * j], est, vmax=vmax)
        axes[1 + 2 * j].set_title(f'Estimate of robot {r + 1}')
        fig.colorbar(im, ax=axes[1 + 2 * j], shrink=0.8, label='phi_hat(q) [units of phi]')
        err = np.abs(est - field.true)
        ax = axes[2 + 2 * j]
        e = ax.imshow(err, origin='lower', extent=field.extent, cmap='Blues')
        ax.set_title(f'|error|, robot {r + 1} (max {err.max():.2g})')
        ax.set_aspect('equal')
        fig.colorbar(e, ax=ax, shrink=0.8, label='|phi_hat - phi| [units of phi]')
    for ax in axes:
        ax.set_xlabel('x [m]')
    return _save(fig, out_dir, 'field_estimate.png')


def _field_learning_figure(out_dir, field, team, snapshots, name):
    """
    Figs. 2-4, 3-4, 4-5, 5-4 (right halves): the estimate at the learning snapshots.

    One row per robot shown (robots 1 and 2, as figs. 4-5 and 5-4 show two of the ten),
    the true field first, then the estimate phi_hat_r = K a_hat_r at every learning
    snapshot after step 0 (the scenario's ``figures.learning_snapshots`` and the end of
    learning), all on the true field's colour scale; the thin lines are the true field's
    contours (the thesis draws the true field translucent over the estimate).
    """
    keys = sorted(k for p, k in snapshots if p == 'learning' and k > 0)
    shown = list(range(min(team.n_robots, 2)))
    ncol = 1 + len(keys)
    fig, axes = plt.subplots(len(shown), ncol, figsize=(3.3 * ncol, 3.3 * len(shown) + 0.5),
                             squeeze=False, layout='constrained')
    vmax = float(field.true.max())
    gx = np.linspace(field.extent[0], field.extent[1], field.shape[1])
    gy = np.linspace(field.extent[2], field.extent[3], field.shape[0])
    levels = np.linspace(0, vmax, 6)[1:-1] if vmax > 0 else None
    im = None
    for row, r in zip(axes, shown):
        im = field.draw(row[0], vmax=vmax)
        row[0].set_title('True field phi')
        row[0].set_ylabel(f'robot {r + 1}\ny [m]')
        for ax, k in zip(row[1:], keys):
            field.draw(ax, field.estimate(snapshots[('learning', k)]['a_hat'][r]), vmax=vmax)
            if levels is not None:
                ax.contour(gx, gy, field.true, levels=levels, colors='k', linewidths=0.4,
                           alpha=0.45)
            ax.set_title(f'Learning iteration: {k}')
    for ax in axes[-1]:
        ax.set_xlabel('x [m]')
    fig.colorbar(im, ax=axes.ravel().tolist(), shrink=0.8,
                 label='phi(q), phi_hat_r(q) [units of phi]')
    fig.suptitle(f'{name}: estimated field during learning (lines: contours of the true '
                 'field)')
    return _save(fig, out_dir, 'field_learning.png')


def _coefficient_figure(out_dir, coefficients, name, robot=0):
    """
    Fig. 7-4: each basis coefficient's error a_hat_j - a_j over learning, of robot 1.

    The thesis draws it "for one of the robots" (ch. 7); the other robots' errors are in
    ``params.csv``. One line per coefficient, coloured by its index j.
    """
    err = coefficients.errors[:, robot, :]
    steps = np.asarray(coefficients.steps)
    m = err.shape[1]
    cmap = plt.get_cmap('viridis')
    fig, ax = plt.subplots(figsize=(7.5, 4.2), layout='constrained')
    for j in range(m):
        ax.plot(steps, err[:, j], color=cmap(j / max(m - 1, 1)), lw=0.9)
    ax.axhline(0, color='0.4', lw=0.6)
    ax.set_xlabel('Learning iterations')
    ax.set_ylabel(f'a_hat_j - a_j [{A_UNIT}]')
    ax.set_title(f'{name}: basis coefficient error, robot {robot + 1}')
    ax.grid(alpha=0.3)
    sm = matplotlib.cm.ScalarMappable(cmap=cmap, norm=matplotlib.colors.Normalize(1, m))
    fig.colorbar(sm, ax=ax, label='coefficient index j')
    return _save(fig, out_dir, 'coefficients.png')


def _phase_line(ax, start):
    """Mark where path shaping starts (``start``: its time on the x axis, or None)."""
    if start is not None:
        ax.axvline(start, color='0.5', ls=':', lw=1)
        lo, hi = ax.get_xlim()
        # Near the right edge (a short shaping run) the label goes left of the line: to
        # its right it would leave the axes.
        left = hi > lo and (start - lo) / (hi - lo) > 0.8
        ax.text(start, ax.get_ylim()[1], 'path shaping ' if left else ' path shaping',
                ha='right' if left else 'left', va='top', fontsize=8, color='0.4')


def margin_figure(out_dir, t, est, *, xlabel, true=None, t_true=None, phase_start=None):
    """
    Figs. 3-8, 5-7, 7-10: the true and estimated stability margins over time.

    Parameters
    ----------
    t : (steps,) array_like
        Times of the estimates, in the unit ``xlabel`` names.
    est : (steps,) or (steps, N) array_like
        The estimated margins S_hat_r (5.2), one column per robot; non-finite values
        (no profile yet) are gaps.
    true : (k,) array_like, optional
        The true margin S (5.1) at ``t_true`` (default ``t``).
    phase_start : float, optional
        Where path shaping starts (a dotted line).

    """
    est = np.asarray(est, dtype=float)
    est = est[:, None] if est.ndim == 1 else est
    est = np.where(np.isfinite(est), est, np.nan)
    many = est.shape[1] > 1
    # Fig. 5-7's legend names every robot (Estimated 1 .. 10, True): with several robots
    # it goes beside the axes, where it hides no curve; the figure widens to keep them.
    fig, ax = plt.subplots(figsize=(9.3 if many else 7.5, 4))
    if true is not None:
        ax.plot(t if t_true is None else t_true, true, color='k', lw=1.6, label='True S')
    if not many:
        ax.plot(t, est[:, 0], '--', color='C0', label='Estimated S_hat')
    else:
        colours = plt.get_cmap('tab10' if est.shape[1] <= 10 else 'tab20').colors
        for k in range(est.shape[1]):
            ax.plot(t, est[:, k], color=colours[k % len(colours)], lw=0.8,
                    label=f'Estimated S_hat_{k + 1}')
    ax.axhline(0, color='0.4', lw=0.6)
    ax.set_xlabel(xlabel)
    ax.set_ylabel('Stability margin S [units of phi]')
    ax.set_title('Persistent sensing task stability margin')
    ax.grid(alpha=0.3)
    if many:
        ax.legend(fontsize=7, loc='upper left', bbox_to_anchor=(1.01, 1.0), borderaxespad=0,
                  ncol=1 if est.shape[1] <= 14 else 2)
    else:
        ax.legend()
    _phase_line(ax, phase_start)
    return _save(fig, out_dir, 'margins.png', tight_layout=True)


def accumulation_figure(out_dir, t, z_mean, z_max, *, xlabel, phase_start=None):
    """Fig. 7-11: mean (and max) accumulation over the points of interest (6.1)."""
    fig, ax = plt.subplots(figsize=(7.5, 4))
    ax.plot(t, z_mean, color='C2', label='mean Z over POIs')
    ax.plot(t, z_max, color='C1', lw=0.8, label='max Z')
    ax.set_xlabel(xlabel)
    ax.set_ylabel('Accumulation Z [units of phi x s]')
    ax.set_title('Accumulation function at the points of interest')
    ax.grid(alpha=0.3)
    ax.legend()
    _phase_line(ax, phase_start)
    return _save(fig, out_dir, 'accumulation.png', tight_layout=True)


def _shaping_start(rows):
    return next((r['step'] for r in rows if r['phase'] == 'shaping'), None)


def _margin_rows_figure(out_dir, rows, n_robots):
    step = np.array([r['step'] for r in rows])
    keys = [f'margin_est_r{k + 1}' for k in range(n_robots)] if n_robots > 1 else ['margin_est']
    est = np.array([[r[k] for k in keys] for r in rows], dtype=float)
    true = np.array([r['margin_true'] for r in rows], dtype=float)
    return margin_figure(out_dir, step, est, true=true, phase_start=_shaping_start(rows),
                         xlabel='Iterations (learning, then path shaping) [steps]')


def _accumulation_rows_figure(out_dir, rows):
    step = np.array([r['step'] for r in rows])
    return accumulation_figure(out_dir, step, [r['Z_mean'] for r in rows],
                               [r['Z_max'] for r in rows], phase_start=_shaping_start(rows),
                               xlabel='Iterations (learning, then path shaping) [steps]')


def _footprint_figure(out_dir, field, scenario, team):
    """Draw the final paths with the footprints swept along them, POIs sized by Z."""
    pc = scenario.persistent
    fig, ax = plt.subplots(figsize=(6.2, 6))
    im = field.draw(ax, cmap=_PATH_FIELD_CMAP)
    for r, p in enumerate(team.paths()):
        c = _COLOURS[r % len(_COLOURS)]
        loop = np.vstack([p, p[:1]])
        # the swept footprint: a line as wide as the footprint, in data units
        width_pt = 2 * pc.rho[r] * 72 * fig.get_size_inches()[0] * 0.77 / (
            field.extent[1] - field.extent[0])
        ax.plot(loop[:, 0], loop[:, 1], '-', color=c, lw=width_pt, alpha=0.18,
                solid_capstyle='round')
        ax.plot(p[:, 0], p[:, 1], 'o', ms=3.4, color='k')
        ax.plot(loop[:, 0], loop[:, 1], '-', color=c, lw=1.2, path_effects=_EDGE,
                label=f'robot {r + 1}')
    kept = team.phi_poi > 0
    z = team.Z
    size = 8 + 120 * z / max(float(z.max()), 1e-12)
    ax.scatter(pc.pois[kept, 0], pc.pois[kept, 1], s=size[kept], facecolors='none',
               edgecolors='navy', linewidths=1.0, label='POI (phi > 0), size ~ Z')
    ax.scatter(pc.pois[~kept, 0], pc.pois[~kept, 1], s=4, color='0.6', label='phi = 0')
    ax.set_title(f'{scenario.name}: final paths, footprints, POIs sized by Z')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    fig.colorbar(im, ax=ax, shrink=0.7, label='phi(q) [units of phi]')
    # Beside the axes: inside, the legend hid paths and POIs.
    ax.legend(loc='upper left', bbox_to_anchor=(0.0, -0.1), ncol=3, fontsize=7, frameon=False)
    return _save(fig, out_dir, 'paths_footprints.png', bbox_tight=True)
