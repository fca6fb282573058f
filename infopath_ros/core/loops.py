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
The graph's loops: achieved rates, late shares and the longest hold, from tallies.

Every loop node of the graph (the followers' control loop, the mocap, the planning nodes:
path controller, persistent, adaptation, arbiter) keeps a :class:`LoopTally` of the steps
it computes, and a follower also a :class:`HoldTally` of the steps its robot was held;
each writes them out once, when it stops (``ros.node.InfopathNode.loop_stats``), and
``infopath launch`` turns them into one line per loop with :func:`loop_report`. Nothing
here reads a clock: the times are given (steady seconds), so a hand-made timeline tests
it.

Definitions (the issue's "achieved rate", "late share" and "hold"):

* achieved rate of a loop of ``n`` steps (per stream: the mocap counts every robot's
  poses) between its first step at ``t_first`` and its last at ``t_last``:
  ``(n - 1) / (t_last - t_first)`` [Hz, steady time], the rate of the intervals; step 0,
  which the planning nodes compute at start-up from the initial state, is not counted;
* nominal rate: ``clock_rate / dt`` [Hz, steady time], ``clock_rate`` the run clock's
  rate (``--sim-time RATE``; 1 on the system clock; none with ``--fast``, which is
  unpaced);
* late share: of the control cycles whose lateness the follower measured, those that
  advanced more than one period ``dt`` after their step time ``t_{k+1}`` on the run clock
  (the follower's ``late_cycles``, and ``bench/bench_graph.py``'s "late" at the
  observer);
* hold: a step that is due on the robot's clock (``t_{k+1}`` passed) while an input of it
  is missing, from the moment the follower sees it due and missing until it advances
  [steady s]; what it waited for is the inputs still missing just before it advanced
  (the last to come). A hold that never ends (the followers hold at the mission's final
  step by design) is not counted;
* the cause of a late cycle (:meth:`HoldTally.late_cycle`): ``waiting for <inputs>``
  when its step was held (the inputs it waited for last), else ``behind`` when the
  cycle before was late too (the loop still catching up on a backlog), else ``woken
  late`` (every input was in when the step came due, and the follower itself advanced
  more than ``dt`` after it: its process got the CPU too late). Decision, and why: the
  late share alone could not tell a slow planner from a starved control loop, and the
  next step of the real-time graph depends on which it is. The report gives each
  cause's share of the late cycles.

A node writes its tallies only when it stops cleanly, so a node whose process was killed
(SIGKILL) or died has none: :func:`loop_report`, told which loop nodes the run started
and how each one's process ended (its exit codes, :func:`ended_note`), gives such a node a
row that says so ("no stats: killed by SIGKILL") instead of leaving it out, and marks the
row of a node whose process was restarted as counting its last run only.
"""

import json
import math
import signal

#: What starts the log line of a node's loop statistics (``InfopathNode.log_loop_stats``).
LOOP_STATS = 'loop stats: '
#: What starts the log line of a node's message counts (``InfopathNode.message_counts``):
#: read from the logs by ``bench/bench_graph.py``; like the loop statistics, kept off the
#: launcher's console.
MESSAGE_COUNTS = 'message counts: '

#: The loops in the order of the report, with their labels.
LOOPS = {'control': 'control loop', 'mocap': 'mocap', 'planning': 'planning'}

#: Who publishes each input a follower waits for: ``(namespace, node)`` candidates, the
#: robot's own (``'robot'``) or the team's (``'team'``); the first one that ran is named.
SOURCES = {'waypoints': (('robot', 'path_controller'),),
           'speed_profile': (('robot', 'persistent'),),
           'grant': (('robot', 'arbiter_agent'), ('team', 'collision_arbiter')),
           'mocap/pose': (('team', 'mocap'), ('team', 'sitl_truth')),
           'engaged': (('robot', 'mavlink_bridge'),)}


class LoopTally:
    """
    The steps of one loop: how many, when the first and the last, how many late.

    Parameters
    ----------
    streams : int
        Parallel streams counted together (the mocap: one per robot); the rate is per
        stream.

    """

    def __init__(self, streams=1):
        if int(streams) < 1:
            raise ValueError(f'streams: expected >= 1, got {streams}')
        self.streams = int(streams)
        self.n = 0
        self.late = 0
        self.timed = 0
        self.first = None
        self.last = None

    def add(self, t, late=None):
        """Count a step at steady time ``t`` [s]; ``late``: whether it was late (None: unknown)."""
        if not math.isfinite(t):
            raise ValueError(f't: expected a finite steady time, got {t}')
        if self.first is None:
            self.first = t
        self.last = t
        self.n += 1
        if late is not None:
            self.timed += 1
            self.late += int(bool(late))

    def as_dict(self):
        """Return the tally as plain numbers (JSON)."""
        return {'n': self.n, 'late': self.late, 'timed': self.timed, 'first': self.first,
                'last': self.last, 'streams': self.streams}


class HoldTally:
    """
    The longest hold of a robot (see the module docstring).

    Feed it every look at a due step: :meth:`held` while an input of step ``k`` is
    missing, :meth:`moved` when step ``k`` is flown.
    """

    def __init__(self):
        self._now = None            # (k, since, missing) of the hold under way
        self.longest = None         # (seconds, k, missing)
        self.late_causes = {}       # cause -> late cycles (module docstring)
        self._late_before = False   # the cycle before was late

    def held(self, k, t, missing):
        """Step ``k`` is due and waits at steady time ``t`` for ``missing`` (names)."""
        if self._now is None or self._now[0] != k:
            self._now = (k, t, tuple(missing))
        else:
            self._now = (k, self._now[1], tuple(missing))

    def moved(self, k, t):
        """
        Step ``k`` is flown at steady time ``t``: end its hold; return what it waited for.

        The names it waited for last (a tuple), or None when it was not held.
        """
        if self._now is None or self._now[0] != k:
            self._now = None
            return None
        _, since, missing = self._now
        self._now = None
        if self.longest is None or t - since > self.longest[0]:
            self.longest = (t - since, k, missing)
        return missing

    def cycle(self, late, held_for=None):
        """
        Count a control cycle's cause if it was ``late`` (module docstring).

        ``held_for``: what :meth:`moved` returned for its step.
        """
        if late:
            cause = (f'waiting for {", ".join(held_for)}' if held_for else
                     'behind' if self._late_before else 'woken late')
            self.late_causes[cause] = self.late_causes.get(cause, 0) + 1
        self._late_before = bool(late)

    def as_dict(self):
        """Return the longest hold as ``{'s', 'step', 'for'}`` (JSON), or None."""
        if self.longest is None:
            return None
        s, k, missing = self.longest
        return {'s': s, 'step': k, 'for': list(missing)}


def stats_from_log(lines):
    """
    Return the loop statistics logged in ``lines`` (``LOOP_STATS`` + JSON), the last per node.

    A line that does not parse is skipped (a log cut off mid-line by a killed process).
    """
    out = {}
    for line in lines:
        _, sep, rest = line.partition(LOOP_STATS)
        if not sep:
            continue
        try:
            stats = json.loads(rest)
        except ValueError:
            continue
        if isinstance(stats, dict) and 'node' in stats and 'loop' in stats:
            out[stats['node']] = stats
    return list(out.values())


def _per_stream(stats):
    """Return the steps of a tally dict per stream."""
    return stats.get('n', 0) / max(int(stats.get('streams', 1)), 1)


def _rate(stats):
    """Return the achieved rate per stream [Hz] of a tally dict, or None (< 2 steps)."""
    n = _per_stream(stats)
    first, last = stats.get('first'), stats.get('last')
    if n < 2 or first is None or last is None or last <= first:
        return None
    return (n - 1) / (last - first)


def _held_by(node, names, ran):
    """Return who publishes what a follower ``node`` (``/robot1/follower``) waited for."""
    ns = {'robot': node.rsplit('/', 1)[0]}
    ns['team'] = ns['robot'].rsplit('/', 1)[0]
    who = []
    for n in names:
        cands = [f'{ns[where]}/{exe}' for where, exe in SOURCES.get(n, ())]
        pick = next((c for c in cands if c in ran), cands[0] if cands else '?')
        if pick not in who:
            who.append(pick)
    return ', '.join(who)


def ended_note(codes):
    """
    Return how a process ended, from the exit codes of its runs in order (``Popen``'s).

    ``'killed by SIGKILL'`` for a negative code (the signal), ``'exited with code N'`` for
    a positive one, ``'ended cleanly'`` for 0, ``'still running'`` with no code (None or
    no runs).
    """
    rc = codes[-1] if codes else None
    if rc is None:
        return 'still running'
    if rc < 0:
        try:
            return f'killed by {signal.Signals(-rc).name}'
        except ValueError:
            return f'killed by signal {-rc}'
    return 'ended cleanly' if rc == 0 else f'exited with code {rc}'


def loop_report(stats, *, dt, clock_rate, expected=None, ends=None):
    """
    Return the loops of a run: one row per loop node, the longest hold, printable lines.

    Parameters
    ----------
    stats : list of dict
        One per node: ``node`` (full name), ``loop`` (a key of :data:`LOOPS`), the
        :meth:`LoopTally.as_dict` fields and, for a follower, ``hold``
        (:meth:`HoldTally.as_dict`).
    dt : float
        The lock-step period [s of the run clock].
    clock_rate : float or None
        Run-clock seconds per steady second (``--sim-time``; 1: the system clock); None:
        unpaced (``--fast``), no nominal rate.
    expected : dict, optional
        ``{node: loop}`` of the loop nodes the run started: one without ``stats`` gets a
        row with ``no_stats`` (how its process ended, :func:`ended_note`) and no numbers.
    ends : dict, optional
        ``{node: [exit code of each run of its process, in order]}`` (None: still
        running); a node with more than one run gets ``restarts`` (its stats count its
        last run only).

    Returns
    -------
    dict
        ``rows`` (``node``, ``loop``, ``steps`` per stream, ``nominal_hz``, ``achieved_hz``,
        ``late_share``: None where not measured; ``no_stats``, ``restarts`` and, for a
        follower with late cycles, ``late_causes`` (cause: late cycles) where they
        apply), ``longest_hold`` (``node``, ``s``, ``step``, ``for``, ``held_by``; None: no
        robot was held) and ``lines``.

    """
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f'dt: expected a period > 0, got {dt}')
    if clock_rate is not None and not (math.isfinite(clock_rate) and clock_rate > 0):
        raise ValueError(f'clock_rate: expected > 0 or None (unpaced), got {clock_rate}')
    nominal = None if clock_rate is None else clock_rate / dt
    order = list(LOOPS)
    ends = ends or {}
    rows, hold = [], None
    ran = {s['node'] for s in stats}
    silent = [{'node': node, 'loop': loop} for node, loop in (expected or {}).items()
              if node not in ran]
    for s in sorted(list(stats) + silent,
                    key=lambda s: (order.index(s['loop']) if s['loop'] in order
                                   else len(order), s['node'])):
        runs = ends.get(s['node'], [])
        if s['node'] not in ran:
            rows.append({'node': s['node'], 'loop': s['loop'], 'steps': None,
                         'nominal_hz': nominal, 'achieved_hz': None, 'late_share': None,
                         'no_stats': ended_note(runs)})
            continue
        timed = s.get('timed', 0)
        rows.append({'node': s['node'], 'loop': s['loop'],
                     'steps': int(_per_stream(s)),
                     'nominal_hz': nominal, 'achieved_hz': _rate(s),
                     'late_share': s.get('late', 0) / timed if timed else None})
        if len(runs) > 1:
            rows[-1]['restarts'] = len(runs) - 1
        if s.get('late_causes'):
            rows[-1]['late_causes'] = dict(s['late_causes'])
        h = s.get('hold')
        if h is not None and (hold is None or h['s'] > hold['s']):
            hold = dict(h, node=s['node'], held_by=_held_by(s['node'], h['for'], ran))
    lines = []
    for r in rows:
        label = f'{LOOPS.get(r["loop"], r["loop"])} {r["node"]}'
        if 'no_stats' in r:
            lines.append(f'{label}: no stats ({r["no_stats"]}: a node logs its loop only '
                         'when it stops cleanly)')
            continue
        rate = '-' if r['achieved_hz'] is None else f'{r["achieved_hz"]:.1f} Hz'
        nom = 'unpaced' if nominal is None else f'nominal {nominal:.1f} Hz'
        late = '' if r['late_share'] is None else \
            f', late {100.0 * r["late_share"]:.1f} % of the cycles'
        if r.get('late_causes'):
            n = sum(r['late_causes'].values())
            late += ' (' + ', '.join(
                f'{cause} {100.0 * c / n:.0f} %' for cause, c in
                sorted(r['late_causes'].items(), key=lambda x: (-x[1], x[0]))) + ')'
        again = '' if 'restarts' not in r else \
            f'; its last run only, restarted {r["restarts"]}x'
        lines.append(f'{label}: {rate} ({nom}, {r["steps"]} steps){late}{again}')
    if hold is None:
        lines.append('longest hold: none (no robot waited for an input of a due step)')
    else:
        lines.append(f'longest hold: {1e3 * hold["s"]:.0f} ms, {hold["node"]} at step '
                     f'{hold["step"]} for {", ".join(hold["for"])} (from {hold["held_by"]})')
    return {'rows': rows, 'longest_hold': hold, 'lines': lines}
