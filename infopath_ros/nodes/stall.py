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
The report of a run whose lock step stopped (``nodes.mission_node``, ``stall_timeout_s``).

The mission's progress watchdog gathers what every node of the run last said on
``/diagnostics`` (``InfopathNode.publish_diagnostics``: ``waiting_step``,
``waiting_for``, ``waiting_s``, ``unmatched_inputs``) and asks the ROS graph who
publishes each input waited for; :func:`stall_report` turns that into the report the
mission logs, writes into its summary (``stalled``) and the launcher prints. Plain data
in, plain data out: no node is needed to build or test it.
"""


def topics_of(name, node_fqn):
    """
    Return the ROS names an entry of a node's ``waiting_for`` may stand for, in order.

    A relative name is the node's own topic (``speed_profile`` of ``/robot7/follower``:
    ``/robot7/speed_profile``; ``robot7/vehicle/pose`` of ``/environment``:
    ``/robot7/vehicle/pose``) or, for a robot's node, a team topic or another robot's,
    which it reaches through its parent namespace (``robot2/estimate`` of
    ``/robot1/adaptation``: ``/robot2/estimate``, ``InfopathNode.team_topic``). A
    trailing remark in parentheses (``robot2/waypoints (step 5)``) is not part of it.
    """
    base = name.split(' (', 1)[0].strip()
    if base.startswith('/'):
        return [base]
    ns = node_fqn.rsplit('/', 1)[0]
    out = [f'{ns}/{base}']
    if ns:
        out.append(f'{ns.rsplit("/", 1)[0]}/{base}')
    return out


def _names(value):
    return [x for x in (v.strip() for v in (value or '').split(',')) if x]


def stall_report(*, step, held_s, timeout_s, statuses, expected, publishers, heard=None,
                 at_duration_end=False):
    """
    Return the report of a stalled run: which nodes wait at which step for what, and why.

    Parameters
    ----------
    step : int
        The mission's step, held.
    held_s : float
        How long it has been held [wall s].
    timeout_s : float
        The watchdog's ``stall_timeout_s`` [wall s].
    statuses : dict
        ``{node fqn: {key: value}}``: the newest ``/diagnostics`` key/values of each node
        of the run (strings, as published) since the step is held.
    expected : sequence of str
        The run's nodes (fully qualified).
    publishers : callable
        ``publishers(topic) -> list of node names``, or None for a name the ROS graph does
        not know as a topic.
    heard : set of str, optional
        The nodes ever heard from (default: those of ``statuses``); the expected ones
        not in it are ``silent``.
    at_duration_end : bool
        The run reached ``duration_s`` with the step held.

    Returns
    -------
    dict
        ``step``, ``held_s``, ``stall_timeout_s``, ``at_duration_end``, ``waiting`` (one
        entry per waiting node, furthest behind first: ``node``, ``step``, ``waited_s``,
        ``inputs``: ``name``, ``topic`` (None: not a topic of the graph),
        ``publishers``, ``matched`` (the waiting node's reader has a matched publisher of
        it)), ``silent`` (expected nodes never heard from), ``unpublished`` and
        ``unmatched`` (``{topic: waiting nodes}``: inputs no publisher of the graph sends,
        and those the waiting reader matched no publisher of) and ``lines`` (the report as
        text).

    """
    waiting = []
    for node, kv in statuses.items():
        names = _names(kv.get('waiting_for'))
        if not names:
            continue
        unmatched = set(_names(kv.get('unmatched_inputs')))
        inputs = []
        for name in names:
            topic, pubs = None, None
            for t in topics_of(name, node):
                pubs = publishers(t)
                if pubs is not None:
                    topic = t
                    break
            inputs.append({'name': name, 'topic': topic, 'publishers': sorted(pubs or []),
                           'matched': topic not in unmatched})
        waiting.append({'node': node, 'step': int(kv.get('waiting_step', -1)),
                        'waited_s': float(kv.get('waiting_s', 'nan')), 'inputs': inputs})
    waiting.sort(key=lambda w: (w['step'], w['node']))
    silent = sorted(set(expected) - set(statuses if heard is None else heard))
    # The causes: inputs no publisher of the graph sends, or that the waiting reader did
    # not match (discovery); the other waits follow from these through the lock step.
    unpublished, unmatched_by = {}, {}
    for w in waiting:
        for i in w['inputs']:
            if i['topic'] is not None and not i['publishers']:
                unpublished.setdefault(i['topic'], []).append(w['node'])
            elif i['topic'] is not None and not i['matched']:
                unmatched_by.setdefault(i['topic'], []).append(w['node'])
    if at_duration_end:
        head = (f'the graph stopped making progress: the run reached its duration with the '
                f"mission's step {step} held for {held_s:.1f} s, and it did not move in "
                f'the stall timeout ({timeout_s:g} s)')
    else:
        head = (f"the graph stopped making progress: the mission's step {step} has been "
                f'held for {held_s:.1f} s (stall timeout {timeout_s:g} s)')
    lines = [head]
    if waiting:
        lines.append('waiting (furthest behind first):')
    for w in waiting:
        parts = []
        for i in w['inputs']:
            if i['topic'] is None:
                parts.append(i['name'])
            elif not i['publishers']:
                parts.append(f'{i["name"]} ({i["topic"]}: no publisher in the graph)')
            else:
                why = '' if i['matched'] else '; this node matched none of them'
                parts.append(f'{i["name"]} ({i["topic"]}: published by '
                             f'{", ".join(i["publishers"])}{why})')
        lines.append(f'  {w["node"]} at step {w["step"]} for {w["waited_s"]:.1f} s: '
                     f'{"; ".join(parts)}')
    if not waiting:
        lines.append('no node reports waiting for an input')
    for topic, nodes in sorted(unpublished.items()):
        lines.append(f'never arrived, no publisher in the graph: {topic} (waited for by '
                     f'{", ".join(nodes)})')
    for topic, nodes in sorted(unmatched_by.items()):
        lines.append(f'never arrived, published but its reader matched no publisher '
                     f'(discovery): {topic} (waited for by {", ".join(nodes)})')
    if silent:
        lines.append(f'never heard from on /diagnostics (not started, dead, or not '
                     f'discovered): {", ".join(silent)}')
    return {'step': int(step), 'held_s': float(held_s), 'stall_timeout_s': float(timeout_s),
            'at_duration_end': bool(at_duration_end), 'waiting': waiting, 'silent': silent,
            'unpublished': dict(sorted(unpublished.items())),
            'unmatched': dict(sorted(unmatched_by.items())), 'lines': lines}
