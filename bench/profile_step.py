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
Where a simulator step's time goes: one scenario under cProfile, by part of the step.

Runs the scenario's learning and shaping phases in-process (``engine.Team``, one LP
thread, no figures) under cProfile and prints a Markdown table of the parts of the
step (cumulative time of the functions named below, and HiGHS's own ``run``), each in
ms per step and as a share of the step, per phase, then what the margin guard did in
shaping (calls, rounds, rows certified, solved, bad, undecided), with the date and
commit under it.
cProfile slows Python code more than HiGHS, so read the shares, not the milliseconds,
and the parts overlap (the HiGHS row is inside the LP rows)::

    python bench/profile_step.py config/ch5_multi_pic.yaml [--steps N] [--markdown FILE]
"""

import argparse
import cProfile
import os
import pstats
import sys

import numpy as np

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(_HERE))     # run from a checkout, package not installed

from infopath_ros.core.engine import Team  # noqa: E402,I100
from infopath_ros.core.scenario import load_scenario  # noqa: E402
from infopath_ros.resources import emit_table, provenance  # noqa: E402

#: (row label, file suffix, function name): cumulative time of that function.
PARTS = (
    ('speed profile (the flown LP of every robot)', 'core/engine.py', '_update_profile'),
    ('margin guard (trial LPs)', 'core/engine.py', '_guard'),
    ('  of which HiGHS runs (all LPs)', '', 'run'),
    ('reshaping zones (moves refused)', 'core/collision/reshaping_zones.py', 'filter_moves'),
    ('collision arbiter (flight times)', 'core/collision/reshaping_zones.py', 'flight_times'),
    ('partition update', 'core/partition.py', 'update'),
    ('metrics (H, V, errors)', 'core/engine.py', 'metrics'),
)


def _highs_run(stats):
    return sum(tt for (path, _, func), (_, _, tt, _, _) in stats.stats.items()
               if path == '~' and 'scipy.optimize._highspy._core.run' in func)


class GuardCount:
    """Count the margin guard's work: calls, rounds, LP rows, bad rows, all-stop endings."""

    def __init__(self, team):
        from infopath_ros.core import engine
        self.calls = self.all_stop = self.rounds = 0
        self.rows = self.solved = self.bad = self.undecided = 0
        verdicts, guard = engine.guard_margins, team._guard

        def counted_margins(*args, **kw):
            v = verdicts(*args, **kw)
            self.rounds += 1
            self.rows += len(v.bad)
            self.solved += int(v.solved.sum())
            self.bad += int(v.bad.sum())
            self.undecided += int((~v.decided).sum())
            return v

        def counted_guard(u, moving, **kw):
            out = guard(u, moving, **kw)
            self.calls += 1
            self.all_stop += int(moving.any() and not out.any())
            return out

        engine.guard_margins = counted_margins
        self._restore = lambda: setattr(engine, 'guard_margins', verdicts)
        team._guard = counted_guard

    def close(self):
        """Put the engine's guard_margins back."""
        self._restore()


def profile_phase(team, steps, shaping):
    """Profile ``steps`` steps of one phase; return ``{label: seconds}`` and the total."""
    prof = cProfile.Profile()
    prof.enable()
    done = 0
    while done < steps:
        if not shaping and not np.any(team.laps < team.scenario.learning_laps):
            break
        team.step(shaping=shaping)
        done += 1
    prof.disable()
    stats = pstats.Stats(prof)
    step = sum(cum for (path, _, func), (_, _, _, cum, _) in stats.stats.items()
               if func == 'step' and path.replace(os.sep, '/').endswith('core/engine.py'))
    parts = {}
    for label, suffix, name in PARTS:
        parts[label] = _highs_run(stats) if name == 'run' else sum(
            cum for (path, _, func), (_, _, _, cum, _) in stats.stats.items()
            if func == name and path.replace(os.sep, '/').endswith(suffix))
    return parts, step, done


def main(argv=None):
    """Profile one scenario and print (and with ``--markdown`` append) the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('scenario', help='scenario YAML file')
    parser.add_argument('--steps', type=int, default=None,
                        help="shaping steps profiled (default: the scenario's)")
    parser.add_argument('--markdown', metavar='FILE', help='append the table to FILE')
    args = parser.parse_args(argv)
    sc = load_scenario(args.scenario)
    team = Team(sc)
    learn, learn_step, n_learn = profile_phase(team, 10 ** 9, shaping=False)
    count = GuardCount(team)
    try:
        shape, shape_step, n_shape = profile_phase(
            team, sc.shaping_steps if args.steps is None else args.steps, shaping=True)
    finally:
        count.close()
    lines = [f'| part of the step ({sc.name}) | learning, ms per step | share '
             '| shaping, ms per step | share |', '|---|---|---|---|---|']
    for label, _, _ in PARTS:
        cells = []
        for parts, total, n in ((learn, learn_step, n_learn), (shape, shape_step, n_shape)):
            sec = parts[label]
            cells.append(f'{1e3 * sec / max(n, 1):.2f} | {100 * sec / max(total, 1e-12):.0f} %')
        lines.append(f'| {label} | {" | ".join(cells)} |')
    lines.append(f'| whole step ({n_learn} learning, {n_shape} shaping steps) | '
                 f'{1e3 * learn_step / max(n_learn, 1):.2f} | 100 % | '
                 f'{1e3 * shape_step / max(n_shape, 1):.2f} | 100 % |')
    if count.calls:
        c = count
        lines += ['', '| the guard in shaping | count |', '|---|---|',
                  f'| calls (one or two a step) | {c.calls} |',
                  f'| calls that stopped every moving waypoint | {c.all_stop} '
                  f'({100 * c.all_stop / c.calls:.0f} %) |',
                  f'| rounds | {c.rounds} |',
                  f'| rows (robots x rounds) | {c.rows} |',
                  f'| rows certified without an LP | {c.rows - c.solved - c.undecided} |',
                  f'| rows solved | {c.solved} |',
                  f'| rows solved and bad | {c.bad} ({100 * c.bad / max(c.solved, 1):.0f} %) |',
                  f'| rows left undecided (answer already known) | {c.undecided} |']
    p = provenance()
    text = '\n'.join(lines) + (f'\n\n(generated by bench/profile_step.py under cProfile, '
                               f'{p["date"]}, commit {p["commit"]})\n')
    emit_table(text, args.markdown)
    return 0


if __name__ == '__main__':
    sys.exit(main())
