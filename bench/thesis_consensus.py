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
Why ch. 5's consensus has not converged when shaping starts (issue #20 item 3).

The thesis's ch. 5 learning phase has 100 iterations (fig. 5-4c) and "all robots end up
with the same estimate" (fig. 5-3, p. 85); ours has 199 steps and a consensus error
``sum_r sum_r' l_rr' ||a_hat_r - a_hat_r'||`` (SPEC §5) of 37 against a peak of 1534.
This script runs the learning phase of ch. 5 (``config/ch5_multi_pic.yaml``, and ch. 4
for contrast) once with the engine, records what the adaptation law saw (the basis at
every robot's position and its data weight ``w_r``), and integrates the team's law
(4.11)-(4.17) again from ``a_hat = 0`` under each candidate reading:

* (a) today's (the engine's semi-implicit step, ``zeta = 10``, ``l_rr' = 1``), replayed by
  an implementation of its own, which must give the engine's numbers;
* (b) the consensus gain: ``zeta l = 10`` read as ``zeta = 1, l = 10`` (the same law, the
  error weighted by 10), as ``zeta = l = 10`` (``zeta l = 100``), and the step taken on
  the consensus pull: explicit (the thesis's "fixed-time step numerical solver", p. 70)
  or exact, against the engine's semi-implicit one, and forward Euler of the whole law;
* (c) the learning length: shaping started after 100 steps (the thesis's count) and the
  lap flown at a constant speed that makes it 100 steps (every robot's data recorded
  again on that trajectory);
* (d) the data weight ``w`` (x 0.1, x 10) and what each robot's ``Lambda_r`` excites;
* (e) the thesis's fig. 5-3 axis (200 learning iterations): the law run on with
  ``w = 0`` and the paths fixed until the error is 1e-3 of its peak.

Usage::

    python bench/thesis_consensus.py [--markdown FILE]

The table is pasted verbatim in ``docs/thesis.md`` ("Why ch. 5's consensus differs").
"""

import argparse
import os
import sys

import numpy as np

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(_HERE))     # run from a checkout, package not installed

from infopath_ros.core.engine import Team  # noqa: E402,I100
from infopath_ros.core.partition import QuadratureGrid  # noqa: E402
from infopath_ros.core.paths import advance_along  # noqa: E402
from infopath_ros.core.rules import completed_laps, learning_done, learning_weight  # noqa: E402
from infopath_ros.core.scenario import load_scenario  # noqa: E402
from infopath_ros.resources import emit_table, provenance  # noqa: E402

CONFIG = os.path.join(os.path.dirname(_HERE), 'config')

#: A consensus error "converged": at most this fraction of its peak in learning (the
#: bound of ``infopath thesis``'s row for fig. 5-3).
CONVERGED = 1e-3

#: The thesis's statements on ch. 5's learning (OCR of Soltero 2012, §5.3.2).
THESIS_CH5 = [
    ('learning iterations', '100', 'fig. 5-4c, p. 86 ("Learning iteration: 100"); figs. 5-1, '
     '5-2 ticks 20 … 80, p. 85'),
    ('learning axis of the consensus error', '0 … 200', 'fig. 5-3, p. 85 (ticks 50, 100, '
     '150, 200)'),
    ('consensus error', '→ 0, "all robots end up with the same estimate"', 'fig. 5-3, p. 85'),
    ('consensus error axis', 'x 10^4 (ticks 0.5 … 2)', 'fig. 5-3, p. 85 (OCR `x 1064`)'),
    ('estimates', 'converge to the real environment', 'fig. 5-4c, p. 85'),
    ('consensus weights', "D_max very large, l_rr' zeta = 10", "p. 84 (OCR `rr'(t)( = 10`; "
     'ch. 4, p. 70: `lr,-(t)= 10`, no zeta)'),
]

#: The thesis's ch. 4 learning, for contrast.
THESIS_CH4 = ('135 learning iterations (fig. 4-5c, p. 72); the consensus error "converges to '
              'zero ... all robots have the same estimate" (fig. 4-4, p. 71); every robot flies '
              'about the same zig-zag over the whole square')


# -- the recorded learning phase ----------------------------------------------------------
def record(scenario):
    """
    Run the learning phase with the engine; record the data the law saw and the metric.

    Returns
    -------
    dict
        ``basis`` (S, N, m) ``K(p_r)`` at each step, ``weight`` (S, N) ``w_r``,
        ``consensus`` (S,) the engine's consensus error after each step, ``a_hat``
        (N, m) at the end, ``lap_steps`` (N,) the step at which each robot completed
        its lap.

    """
    team = Team(scenario)
    basis, weight, ce = [], [], []
    lap_steps = np.full(scenario.n_robots, -1)
    while not learning_done(team.laps, scenario.learning_laps):
        basis.append(scenario.basis.evaluate(team.robot_pos))
        weight.append(learning_weight(team.laps, w=scenario.gains.w,
                                      learning_laps=scenario.learning_laps))
        ce.append(team.step(shaping=False).consensus_error)
        lap_steps[(team.laps >= scenario.learning_laps) & (lap_steps < 0)] = team.steps
    return {'basis': np.array(basis), 'weight': np.array(weight), 'consensus': np.array(ce),
            'a_hat': team.a_hat.copy(), 'lap_steps': lap_steps}


def record_constant_speed(scenario, steps):
    """
    Record the data of a lap flown at the constant speed that makes it ``steps`` steps.

    Each robot flies its closed path (length ``L_r``) at ``L_r / (steps dt)``, so every
    lap ends at step ``steps`` (the persistent speed profile is not used); the data
    weight is ``w`` until the lap is done (``core.rules.learning_weight``).
    """
    team = Team(scenario)
    sizes = np.diff(team.offsets)
    length = np.array([np.linalg.norm(np.diff(np.vstack([p, p[:1]]), axis=0), axis=1).sum()
                       for p in scenario.paths])
    speed = np.repeat(length / (steps * scenario.dt), sizes) * (1.0 + 1e-9)
    pos, target, reached = team.robot_pos.copy(), team.target.copy(), team.reached.copy()
    basis, weight = [], []
    for _ in range(10 * steps):
        laps = completed_laps(reached, sizes)
        if learning_done(laps, scenario.learning_laps):
            break
        basis.append(scenario.basis.evaluate(pos))
        weight.append(learning_weight(laps, w=scenario.gains.w,
                                      learning_laps=scenario.learning_laps))
        pos, target, reached = advance_along(pos, target, reached, team.waypoints,
                                             team.offsets, speed, scenario.dt)
    return {'basis': np.array(basis), 'weight': np.array(weight), 'speed': length / (
        steps * scenario.dt)}


# -- the team's law, integrated again -----------------------------------------------------
def consensus_error(a_hat, l_weight):
    """Return ``sum_r sum_r' l ||a_hat_r - a_hat_r'||`` (SPEC §5) for a constant ``l``."""
    d = np.linalg.norm(a_hat[:, None, :] - a_hat[None, :, :], axis=2)
    return float(l_weight * d.sum())


def replay(basis, weight, a, *, dt, gamma, zeta, l_weight, scheme='semi', extra=0, a0=None):
    """
    Integrate the team's learning-phase law (4.11)-(4.17) from ``a_hat = 0`` (or ``a0``).

    In learning ``u = 0``, so ``b = 0`` and, with ``Gamma = I`` and every ``l_rr' = l``,
    ``d a_r/dt = -gamma (Lambda_r a_r - lambda_r) - zeta l sum_r' (a_r - a_r')``,
    projected onto ``a >= 0``. The data term is always taken implicitly (SPEC §4's note);
    the consensus pull by ``scheme``:

    * ``'semi'``: the engine's, own estimate at the new time, the neighbours' at the old:
      ``(I/dt + gamma Lambda_r + zeta l (N-1) I) a_r' = a_r/dt + gamma lambda_r +
      zeta l sum_{r' != r} a_r'``, solved here robot by robot (not by the engine);
    * ``'explicit'``: all estimates at the old time (forward Euler of the pull):
      ``(I/dt + gamma Lambda_r) a_r' = a_r/dt + gamma lambda_r - zeta l sum_r' (a_r -
      a_r')``;
    * ``'exact'``: the pull's exact flow over ``dt`` first (the disagreement from the mean
      times ``exp(-zeta l N dt)``, the mean kept), then the implicit data step;
    * ``'euler'``: forward Euler of the whole law, the data term explicit too (unstable
      once ``dt gamma lambda_max(Lambda_r) > 2``, SPEC §4's note).

    ``extra`` steps follow the recorded ones with ``w = 0`` and the same positions held
    (the law running on, paths fixed).

    Returns
    -------
    trace : (S + extra,) ndarray
        Consensus error (weighted by ``l_weight``) after each step.
    a_hat : (N, m) ndarray
        At the end of the recorded steps.
    a_end : (N, m) ndarray
        After the extra steps.

    """
    steps, n, m = basis.shape
    a_hat = np.zeros((n, m)) if a0 is None else np.array(a0, dtype=float)
    Lam, lam = np.zeros((n, m, m)), np.zeros((n, m))
    eye = np.eye(m)
    zl = zeta * l_weight
    trace, at_end = [], None
    for s in range(steps + extra):
        if s < steps:
            k, w = basis[s], weight[s]
            Lam = Lam + dt * w[:, None, None] * k[:, :, None] * k[:, None, :]
            lam = lam + dt * w[:, None] * k * (k @ a)[:, None]
        total = a_hat.sum(axis=0)
        new = np.empty_like(a_hat)
        for r in range(n):
            lhs = eye / dt + gamma * Lam[r]
            rhs = a_hat[r] / dt + gamma * lam[r]
            if scheme == 'semi':
                lhs = lhs + zl * (n - 1) * eye
                rhs = rhs + zl * (total - a_hat[r])
            elif scheme == 'explicit':
                rhs = rhs - zl * (n * a_hat[r] - total)
            elif scheme == 'euler':
                lhs = eye / dt
                rhs = a_hat[r] / dt - gamma * (Lam[r] @ a_hat[r] - lam[r]) - zl * (
                    n * a_hat[r] - total)
            elif scheme == 'exact':
                mean = total / n
                rhs = (mean + np.exp(-zl * n * dt) * (a_hat[r] - mean)) / dt + gamma * lam[r]
            else:
                raise ValueError(f'scheme: expected semi, explicit, exact or euler, '
                                 f'got {scheme!r}')
            new[r] = np.linalg.solve(lhs, rhs)
        a_hat = np.maximum(new, 0.0)
        trace.append(consensus_error(a_hat, l_weight))
        if s == steps - 1:
            at_end = a_hat.copy()
    return np.array(trace), at_end, a_hat


def disagreement_factor(scheme, *, zl, n, dt):
    """
    Return the factor one step of the pull alone multiplies a disagreement by (closed form).

    A complete graph with weights ``l``: the pull ``-zeta l sum_r' (a_r - a_r')`` moves
    ``d_r = a_r - mean`` by ``-zeta l N d_r``. Semi-implicit: ``(1 - zeta l dt) / (1 +
    zeta l (N - 1) dt)``; explicit: ``1 - zeta l N dt``; exact: ``exp(-zeta l N dt)``.
    """
    if scheme == 'semi':
        return (1.0 - zl * dt) / (1.0 + zl * (n - 1) * dt)
    if scheme == 'explicit':
        return 1.0 - zl * n * dt
    return float(np.exp(-zl * n * dt))


def gram(scenario):
    """Return ``G = INT_Q K K^T dq`` on the scenario's quadrature grid."""
    grid = QuadratureGrid.from_region(scenario.region, scenario.resolution)
    k = scenario.basis.evaluate(grid.points)
    return (k * grid.weights[:, None]).T @ k


def field_error(G, a_hat, a):
    """Return the largest relative L2 field error over the robots, over Q."""
    t = a_hat - a
    return float(np.sqrt(np.einsum('rm,mk,rk->r', t, G, t).max() / (a @ G @ a)))


def pairwise(a_hat):
    """Return the largest ``||a_hat_r - a_hat_r'||``."""
    return float(np.linalg.norm(a_hat[:, None, :] - a_hat[None, :, :], axis=2).max())


def excitation(basis, weight, dt, tol=1e-6):
    """
    Return each robot's rank of ``Lambda_r`` (4.11) and the rank of the team's sum.

    A direction counts as excited when its eigenvalue exceeds ``tol`` times the largest
    eigenvalue of the team's ``sum_r Lambda_r``.
    """
    Lam = dt * np.einsum('sr,srm,srk->rmk', weight, basis, basis)
    team = Lam.sum(axis=0)
    top = np.linalg.eigvalsh(team).max()
    ranks = [int((np.linalg.eigvalsh(L) > tol * top).sum()) for L in Lam]
    return ranks, int((np.linalg.eigvalsh(team) > tol * top).sum()), Lam


# -- the readings -------------------------------------------------------------------------
def fmt(x, digits=4):
    """Format a number for the table."""
    return f'{x:.{digits}g}'


def row(name, trace, a_end, steps, G, a, verdict=None):
    """
    Return one Markdown row of a reading and its error at the end over its peak.

    Without ``verdict``, the row says whether the error after ``steps`` is at most
    ``CONVERGED`` of its peak until then.
    """
    end, peak = float(trace[steps - 1]), float(trace[:steps].max())
    ratio = end / peak
    if verdict is None:
        verdict = ('**converged**' if ratio <= CONVERGED
                   else f'differs: {fmt(ratio / CONVERGED, 3)} x the bound {CONVERGED:g}')
    return (f'| {name} | {steps} | {fmt(end)} | {fmt(peak)} | {fmt(ratio, 3)} '
            f'| {reach(trace[:steps], 0.05)} / {reach(trace[:steps], 0.01)} '
            f'| {fmt(pairwise(a_end), 3)} | {fmt(100 * field_error(G, a_end, a), 3)} % '
            f'| {verdict} |'), ratio


def reach(trace, fraction):
    """Return the first step after the peak with the error at most ``fraction`` of it ('—')."""
    top = int(np.argmax(trace))
    below = np.nonzero(trace[top:] <= fraction * trace[top])[0]
    return str(top + 1 + int(below[0])) if below.size else '—'


def settle_steps(trace, steps, peak):
    """Return the steps after ``steps`` until the error is ``CONVERGED`` of ``peak`` (or None)."""
    below = np.nonzero(trace[steps - 1:] <= CONVERGED * peak)[0]
    return int(below[0]) if below.size else None


def chapter(name, *, full=True):
    """Compute the rows of one chapter; return the Markdown lines and the numbers."""
    sc = load_scenario(os.path.join(CONFIG, f'{name}.yaml'))
    g, dt, n = sc.gains, sc.dt, sc.n_robots
    a, G = sc.a_true, gram(sc)
    rec = record(sc)
    basis, weight = rec['basis'], rec['weight']
    S = len(basis)
    kw = {'dt': dt, 'gamma': g.gamma}
    zeta, lw = g.zeta, g.l_const
    out = {'steps': S, 'lap_steps': rec['lap_steps'], 'engine': rec['consensus']}
    lines = [f"#### {name}: {n} robots, the engine's learning phase of {S} steps "
             f'(laps completed at steps {", ".join(str(int(x)) for x in rec["lap_steps"])})',
             '',
             '| reading | learning steps | consensus error at the end | peak | end / peak '
             "| step at 5 % / 1 % of the peak | largest \\|a_r - a_r'\\| "
             '| field error (worst robot) | verdict |',
             '|---|---|---|---|---|---|---|---|---|']
    eng = rec['consensus']
    text, ratio = row('(a) today, the engine (zeta = 10, l = 1, semi-implicit)', eng,
                      rec['a_hat'], S, G, a)
    lines.append(text)
    out['a'] = ratio
    tr, a_end, a_more = replay(basis, weight, a, zeta=zeta, l_weight=lw, extra=600, **kw)
    out['replay_gap'] = float(np.abs(tr[:S] - eng).max() / eng.max())
    settle = settle_steps(tr, S, tr[:S].max())
    out['settle'] = settle
    lines.append(row("(a) replayed (this script's step)", tr, a_end, S, G, a,
                     f'= engine to {out["replay_gap"]:.1e} of the peak')[0])
    tr10, a10, _ = replay(basis, weight, a, zeta=zeta / 10, l_weight=lw * 10, **kw)
    lines.append(row('(b) zeta = 1, l = 10 (same zeta l)', tr10, a10, S, G, a,
                     'the same law; the error x 10')[0])
    out['peak_l10'] = float(tr10.max())
    for scheme in ('explicit', 'exact'):
        trs, a_s, _ = replay(basis, weight, a, zeta=zeta, l_weight=lw, scheme=scheme, **kw)
        fac = disagreement_factor(scheme, zl=zeta * lw, n=n, dt=dt)
        semi = disagreement_factor('semi', zl=zeta * lw, n=n, dt=dt)
        text, r = row(f'(b) zeta l = 10, pull {scheme} (factor {fmt(fac, 3)} per step; '
                      f'semi-implicit {fmt(semi, 3)})',
                      trs, a_s, S, G, a)
        lines.append(text)
        out[scheme] = r
    tre, a_e, _ = replay(basis, weight, a, zeta=zeta, l_weight=lw, scheme='euler', **kw)
    lines.append(euler_row('(b) forward Euler of the whole law (data term explicit too)', tre,
                           a_e, S, G, a, lam_top(basis, weight, dt) * dt * g.gamma))
    tr100, a100, _ = replay(basis, weight, a, zeta=10 * zeta, l_weight=lw, **kw)
    text, r = row('(b) zeta l = 100 (zeta = l = 10), semi-implicit', tr100, a100, S, G, a)
    lines.append(text)
    out['zl100'] = r
    if not full:
        return lines, out
    # (c) learning length.
    if S > 100:
        text, r = row('(c) shaping starts after 100 steps (our trajectory)', tr, _at(basis,
                      weight, a, zeta, lw, kw, 100), 100, G, a)
        lines.append(text)
        out['at100'] = r_of(tr, 100)
    const = record_constant_speed(sc, 100)
    trc, a_c, _ = replay(const['basis'], const['weight'], a, zeta=zeta, l_weight=lw, **kw)
    Sc = len(const['basis'])
    text, r = row(f'(c) every lap 100 steps (constant {fmt(const["speed"].mean(), 3)} m/s)',
                  trc, a_c, Sc, G, a)
    lines.append(text)
    out['const100'] = r
    trce, a_ce, _ = replay(const['basis'], const['weight'], a, zeta=zeta, l_weight=lw,
                           scheme='explicit', **kw)
    text, r = row('(c) every lap 100 steps, pull explicit', trce, a_ce, Sc, G, a)
    lines.append(text)
    out['const100_explicit'] = r
    trcu, a_cu, _ = replay(const['basis'], const['weight'], a, zeta=zeta, l_weight=lw,
                           scheme='euler', **kw)
    lines.append(euler_row('(c) every lap 100 steps, forward Euler of the whole law', trcu,
                           a_cu, Sc, G, a,
                           lam_top(const['basis'], const['weight'], dt) * dt * g.gamma))
    out['const100_euler'] = r_of(trcu, Sc)
    # (d) data weight.
    for f in (0.1, 10.0):
        trw, a_w, _ = replay(basis, weight * f, a, zeta=zeta, l_weight=lw, **kw)
        text, r = row(f'(d) w = {fmt(g.w * f)} (our trajectory)', trw, a_w, S, G, a)
        lines.append(text)
        out[f'w{f}'] = r
    out['w_needed'] = w_needed(basis, weight, a, zeta, lw, kw)
    out['w_needed_100'] = w_needed(const['basis'], const['weight'], a, zeta, lw, kw)
    lines.append(f'| (d) the factor on gamma w that reaches {CONVERGED:g} of the peak by the end '
                 f'of learning | {S} / {Sc} | — | — | — | — | — | — | x {fmt(out["w_needed"], 3)} '
                 f'(our trajectory) / {_factor(out["w_needed_100"])} (100-step lap), against '
                 f'the stated w = {fmt(g.w)} |')
    # (e) the law run on, paths fixed, w = 0.
    lines.append(f'| (e) today, run on with w = 0 and the paths fixed | {S} + '
                 f'{settle if settle is not None else "> 600"} to reach {CONVERGED:g} of the '
                 f'peak | {fmt(tr[S - 1 + (settle or 600)])} | {fmt(tr[:S].max())} | — | — '
                 f'| {fmt(pairwise(a_more), 3)} (after 600 more) | — | — |')
    ranks, team_rank, Lam = excitation(basis, weight, dt)
    out['ranks'], out['team_rank'] = ranks, team_rank
    lam_max = max(np.linalg.eigvalsh(L).max() for L in Lam)
    lines += ['', f"Excitation after the lap ({name}): rank of each robot's Lambda_r "
              f'{", ".join(map(str, ranks))} of {len(a)}; of the team\'s sum {team_rank}; '
              f'dt gamma lambda_max(Lambda_r) = {fmt(dt * g.gamma * lam_max, 3)} (the data '
              f'pull, against the consensus pull dt zeta l N = {fmt(dt * zeta * lw * n, 3)}); '
              f'peak of the error weighted by l = 10: {fmt(out["peak_l10"])}.']
    return lines, out


def w_needed(basis, weight, a, zeta, lw, kw, factors=np.geomspace(1.0, 100.0, 21)):
    """Return the smallest factor on ``w`` (of ``factors``) that converges the error (or inf)."""
    for f in factors:
        tr = replay(basis, weight * f, a, zeta=zeta, l_weight=lw, **kw)[0]
        if r_of(tr, len(basis)) <= CONVERGED:
            return float(f)
    return float('inf')


def _factor(f):
    """Format a factor of :func:`w_needed` (``inf``: none up to 100)."""
    return 'none up to x 100' if np.isinf(f) else f'x {fmt(f, 3)}'


def euler_row(name, trace, a_end, steps, G, a, stiffness):
    """Return the row of a forward-Euler replay, marked unstable when ``stiffness > 2``."""
    verdict = (f'unstable: dt gamma lambda_max(Lambda_r) reaches {fmt(stiffness, 3)} > 2'
               if stiffness > 2 else None)
    text, _ = row(name, trace, a_end, steps, G, a, verdict)
    note = f' (dt gamma lambda_max {fmt(stiffness, 3)}) |'
    return text if verdict else text.replace(' |', note, 1)


def lam_top(basis, weight, dt):
    """Return the largest eigenvalue of any robot's ``Lambda_r`` at the end (4.11)."""
    return max(np.linalg.eigvalsh(L).max() for L in excitation(basis, weight, dt)[2])


def r_of(trace, steps):
    """Return the error after ``steps`` over its peak until then."""
    return float(trace[steps - 1] / trace[:steps].max())


def _at(basis, weight, a, zeta, lw, kw, steps):
    """Return the estimates after the first ``steps`` recorded steps (today's step)."""
    return replay(basis[:steps], weight[:steps], a, zeta=zeta, l_weight=lw, **kw)[1]


def main(argv=None):
    """Print the tables (and append them to ``--markdown``)."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--markdown', help='append the tables to this file')
    args = ap.parse_args(argv)
    lines = ['| thesis, ch. 5 | value | source |', '|---|---|---|']
    lines += [f'| {a} | {b} | {c} |' for a, b, c in THESIS_CH5]
    lines.append('')
    lines += chapter('ch5_multi_pic')[0] + [''] + chapter('ch4_multi_ipc', full=False)[0]
    lines += ['', f'Thesis, ch. 4: {THESIS_CH4}.']
    p = provenance()
    text = '\n'.join(lines) + (f'\n\n(generated by bench/thesis_consensus.py, {p["date"]}, '
                               f'commit {p["commit"]})\n')
    emit_table(text, args.markdown)
    return 0


if __name__ == '__main__':
    sys.exit(main())
