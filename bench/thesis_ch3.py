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
Why ch. 3's learning lap is shorter and its estimate not converged everywhere (issue #20).

The thesis's ch. 3 lap is 210 iterations (fig. 3-4c, p. 54) and its estimate "converges
to the real environment description for all of the space" (p. 53). Ours is 175 steps
with a relative L2 field error of 0.149 over the whole region after learning. This
script runs ch. 3's learning lap (``config/ch3_single_pic.yaml``, no shaping) with the
engine under each candidate cause, one at a time, and prints per run: the steps of the
lap, the path length and the mean speed flown, the field error over the whole region
and over the swept area (the grid points within ``rho_trunc`` of the path, where the
data lie: Theorem 1 (ii) promises convergence only along the trajectory), and what the
lap excites: the eigenvalues of the data matrix ``Lambda`` (4.11) and the share of the
parameter error ``||a_hat - a||^2`` in the directions it hardly excites (eigenvalues
below 1e-6 of the largest), where no gain can make the estimate converge.

* (a) today's;
* (b) the speed limits scaled by 175/210, so the same profile shape flies a lap of about
  210 steps (LP-S is scale-free in the speeds, SPEEDLP §2.3): the thesis's count;
* (c) two and three learning laps;
* (d) the adaptation gain gamma x 10 (is the error a matter of gain or of data?).

Usage::

    python bench/thesis_ch3.py [--markdown FILE]

The table is pasted verbatim in ``docs/thesis.md`` ("Why ch. 3's learning differs").
"""

import argparse
import os
import sys

import numpy as np

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(_HERE))     # run from a checkout, package not installed

from infopath_ros.core.engine import Team  # noqa: E402,I100
from infopath_ros.core.paths import path_length  # noqa: E402
from infopath_ros.core.rules import learning_done  # noqa: E402
from infopath_ros.core.scenario import load_scenario  # noqa: E402
from infopath_ros.resources import emit_table, provenance  # noqa: E402
from infopath_ros.sim.runner import field_errors  # noqa: E402

CONFIG = os.path.join(os.path.dirname(_HERE), 'config', 'ch3_single_pic.yaml')

#: Eigenvalues of Lambda below this share of its largest count as not excited.
WEAK = 1e-6


def learn(overrides):
    """Run ch. 3's learning phase with ``overrides``; return the row's values."""
    sc = load_scenario(CONFIG, overrides=dict(overrides, **{'phases.shaping_steps': 0}))
    team = Team(sc)
    steps = 0
    while not learning_done(team.laps, sc.learning_laps):
        team.step(shaping=False)
        steps += 1
    err = field_errors(team)
    lam, vec = np.linalg.eigh(team.Lam[0])
    a_err = team.a_hat[0] - team.a_true
    weak = lam < WEAK * lam.max()
    low = vec[:, weak].T @ a_err
    share = float(low @ low / max(a_err @ a_err, 1e-300))
    length = path_length(sc.paths[0]) * sc.learning_laps
    return {'steps': steps, 'length': length, 'speed': length / (steps * sc.dt),
            'whole': err['whole_region'][0], 'swept': err['swept_area'][0],
            'swept_fraction': err['swept_fraction'], 'weak': int(weak.sum()), 'm': lam.size,
            'share': share, 'a_err': float(np.linalg.norm(a_err)),
            'a_norm': float(np.linalg.norm(team.a_true))}


def main(argv=None):
    """Run the variants; print (and append) the table."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--markdown', metavar='FILE', help='append the table to FILE')
    args = ap.parse_args(argv)
    sc = load_scenario(CONFIG)
    scale = 175 / 210
    slow = {'persistent.v_min': float(sc.persistent.v_min[0]) * scale,
            'persistent.v_max': float(sc.persistent.v_max[0]) * scale}
    variants = [
        ('(a) today', {}),
        ('(b) speed limits x 175/210', slow),
        ('(c) 2 learning laps', {'phases.learning_laps': 2}),
        ('(c) 3 learning laps', {'phases.learning_laps': 3}),
        ('(d) gamma x 10', {'adaptation.gamma': sc.gains.gamma * 10}),
    ]
    lines = ['| variant | learning steps | path flown [m] | mean speed [m/s] '
             '| field error, whole region | field error, swept area '
             '| eigenvalues of Lambda below 1e-6 of the largest '
             '| share of the parameter error there | parameter error / parameter norm |',
             '|---|---|---|---|---|---|---|---|---|']
    code = provenance()
    swept = None
    for name, over in variants:
        r = learn(over)
        swept = r['swept_fraction']
        lines.append(f'| {name} | {r["steps"]} | {r["length"]:.3f} | {r["speed"]:.3f} | '
                     f'{r["whole"]:.4f} | {r["swept"]:.2e} | {r["weak"]} of {r["m"]} | '
                     f'{r["share"]:.4f} | {r["a_err"]:.3g} / {r["a_norm"]:.3g} |')
        print(lines[-1], file=sys.stderr)
    text = '\n'.join(lines) + (
        f'\n\nThe swept area is {100 * swept:.1f} % of the region. (generated by '
        f'bench/thesis_ch3.py, {code["date"]}, commit {code["commit"]})\n')
    emit_table(text, args.markdown)
    return 0


if __name__ == '__main__':
    sys.exit(main())
