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

"""The loops' rates, late shares and longest hold (core.loops) on hand-made timelines."""

import json

from infopath_ros.core.loops import ended_note, HoldTally, loop_report, LOOP_STATS, \
    LoopTally, stats_from_log
import pytest


def _tally(times, late=(), streams=1):
    t = LoopTally(streams=streams)
    for i, x in enumerate(times):
        t.add(x, None if late is None else i in late)
    return t.as_dict()


def test_rates_and_late_shares_of_a_hand_made_timeline():
    dt = 0.01
    # A follower: 11 cycles 10 ms apart, the 3rd and the 8th late: 100 Hz, 2 of 11 late.
    ctrl = dict(_tally([i * dt for i in range(11)], late={2, 7}), node='/robot1/follower',
                loop='control', hold=None)
    # A planning node at half the rate (20 ms apart), lateness not measured.
    plan = dict(_tally([2 * i * dt for i in range(6)], late=None),
                node='/robot1/path_controller', loop='planning')
    # The mocap: 2 robots' poses per 10 ms step, 5 steps: 100 Hz per robot.
    mocap = dict(_tally([i // 2 * dt for i in range(10)], late=None, streams=2),
                 node='/mocap', loop='mocap')
    rep = loop_report([plan, mocap, ctrl], dt=dt, clock_rate=1.0)
    rows = {r['node']: r for r in rep['rows']}
    assert [r['loop'] for r in rep['rows']] == ['control', 'mocap', 'planning']
    assert rows['/robot1/follower']['achieved_hz'] == pytest.approx(100.0)
    assert rows['/robot1/follower']['late_share'] == pytest.approx(2 / 11)
    assert rows['/robot1/follower']['steps'] == 11
    assert rows['/robot1/path_controller']['achieved_hz'] == pytest.approx(50.0)
    assert rows['/robot1/path_controller']['late_share'] is None
    assert rows['/mocap']['achieved_hz'] == pytest.approx(100.0)
    assert rows['/mocap']['steps'] == 5
    assert all(r['nominal_hz'] == pytest.approx(100.0) for r in rep['rows'])
    assert 'control loop /robot1/follower: 100.0 Hz (nominal 100.0 Hz, 11 steps), late ' \
        '18.2 % of the cycles' in rep['lines']
    assert rep['longest_hold'] is None and rep['lines'][-1].startswith('longest hold: none')
    # Simulated time at 0.1x: the nominal rate is 10 Hz of steady time; --fast: none.
    slow = loop_report([ctrl], dt=dt, clock_rate=0.1)
    assert slow['rows'][0]['nominal_hz'] == pytest.approx(10.0)
    fast = loop_report([ctrl], dt=dt, clock_rate=None)
    assert fast['rows'][0]['nominal_hz'] is None and 'unpaced' in fast['lines'][0]
    # One step or none: no rate.
    one = dict(_tally([0.5]), node='/robot2/follower', loop='control')
    assert loop_report([one], dt=dt, clock_rate=1.0)['rows'][0]['achieved_hz'] is None


def test_the_longest_hold_is_a_due_step_from_seen_held_to_flown():
    h = HoldTally()
    h.moved(3, 0.95)                        # flown without a hold: nothing
    assert h.as_dict() is None
    h.held(4, 1.00, ['waypoints', 'grant'])
    h.held(4, 1.05, ['grant'])              # the path came; the grant is the last to come
    h.moved(4, 1.12)
    assert h.as_dict() == {'s': pytest.approx(0.12), 'step': 4, 'for': ['grant']}
    h.held(6, 2.00, ['waypoints'])
    h.held(7, 2.01, ['speed_profile'])      # another step: its hold starts anew
    h.moved(7, 2.05)
    h.moved(6, 2.50)                        # not the step held: no hold
    assert h.as_dict()['step'] == 4
    h.held(9, 3.0, ['waypoints'])           # never flown (the final step): not counted
    assert h.as_dict()['s'] == pytest.approx(0.12)
    # The longest of the robots' holds is named, with who publishes what it waited for.
    r1 = {'node': '/robot1/follower', 'loop': 'control', 'n': 0, 'hold': h.as_dict()}
    r2 = {'node': '/robot2/follower', 'loop': 'control', 'n': 0,
          'hold': {'s': 0.05, 'step': 2, 'for': ['waypoints']}}
    arb = {'node': '/collision_arbiter', 'loop': 'planning', 'n': 0}
    rep = loop_report([r1, r2, arb], dt=0.01, clock_rate=1.0)
    assert rep['longest_hold']['node'] == '/robot1/follower'
    assert rep['longest_hold']['held_by'] == '/collision_arbiter'
    assert rep['lines'][-1] == ('longest hold: 120 ms, /robot1/follower at step 4 for grant '
                                '(from /collision_arbiter)')
    agent = {'node': '/robot1/arbiter_agent', 'loop': 'planning', 'n': 0}
    rep = loop_report([r1, agent], dt=0.01, clock_rate=1.0)
    assert rep['longest_hold']['held_by'] == '/robot1/arbiter_agent'
    r2['hold'] = {'s': 0.3, 'step': 2, 'for': ['waypoints', 'speed_profile']}
    rep = loop_report([r1, r2], dt=0.01, clock_rate=1.0)
    assert rep['longest_hold']['held_by'] == '/robot2/path_controller, /robot2/persistent'


def test_each_late_cycle_has_one_cause_and_the_report_gives_their_shares():
    """
    Held: the inputs waited for last; not held: behind after a late cycle, else woken late.

    A hand-made run of 8 cycles, 5 of them late: its causes are counted as the rule
    says, they add up to the late cycles, and the report's line gives their shares.
    """
    h = HoldTally()
    timeline = [                     # (step, held for, late)
        (0, None, False),
        (1, None, True),             # on time before, every input in: woken late
        (2, None, True),             # the cycle before late: behind
        (3, ('grant',), True),       # held: waiting for the grant
        (4, None, False),
        (5, ('waypoints', 'grant'), True),
        (6, ('grant',), False),      # held but not late: no cause
        (7, None, True),             # on time before: woken late
    ]
    for k, held_for, late in timeline:
        if held_for:
            h.held(k, float(k), list(held_for))
        assert h.moved(k, k + 0.5) == held_for
        h.cycle(late, held_for)
    assert h.late_causes == {'woken late': 2, 'behind': 1, 'waiting for grant': 1,
                             'waiting for waypoints, grant': 1}
    assert sum(h.late_causes.values()) == sum(late for *_, late in timeline)
    row = {'node': '/robot1/follower', 'loop': 'control', 'n': 8, 'late': 5, 'timed': 8,
           'first': 0.0, 'last': 0.07, 'hold': h.as_dict(), 'late_causes': h.late_causes}
    rep = loop_report([row], dt=0.01, clock_rate=1.0)
    assert rep['rows'][0]['late_causes'] == h.late_causes
    assert rep['lines'][0] == (
        'control loop /robot1/follower: 100.0 Hz (nominal 100.0 Hz, 8 steps), late 62.5 % '
        'of the cycles (woken late 40 %, behind 20 %, waiting for grant 20 %, waiting for '
        'waypoints, grant 20 %)')


def test_the_stats_lines_of_a_log():
    a = {'node': '/robot1/follower', 'loop': 'control', 'n': 3}
    b = {'node': '/mocap', 'loop': 'mocap', 'n': 8, 'streams': 2}
    lines = ['[robot1] [INFO] [1.0] [robot1.follower]: started',
             f'[robot1] [INFO] [2.0] [robot1.follower]: {LOOP_STATS}{json.dumps(dict(a, n=1))}',
             f'[team] [INFO] [2.1] [mocap]: {LOOP_STATS}{json.dumps(b)}',
             f'[robot1] [INFO] [9.0] [robot1.follower]: {LOOP_STATS}{json.dumps(a)}',
             f'[team] [INFO] [9.1] [x]: {LOOP_STATS}{{"node": "/x", "lo',   # cut off
             f'[team] [INFO] [9.2] [y]: {LOOP_STATS}{json.dumps({"n": 1})}']    # no node
    got = {s['node']: s for s in stats_from_log(lines)}
    assert got == {'/robot1/follower': a, '/mocap': b}     # the last one of a node


def test_a_loop_node_without_stats_has_a_row_saying_how_it_ended():
    ctrl = {'node': '/robot1/follower', 'loop': 'control', 'n': 11, 'late': 0, 'timed': 10,
            'first': 0.0, 'last': 1.0}
    mocap = {'node': '/mocap', 'loop': 'mocap', 'n': 6, 'first': 0.0, 'last': 1.0}
    expected = {'/robot1/follower': 'control', '/robot2/follower': 'control',
                '/robot2/path_controller': 'planning', '/mocap': 'mocap'}
    ends = {'/robot2/follower': [-9], '/robot2/path_controller': [1], '/mocap': [-9, 0],
            '/robot1/follower': [0]}
    rep = loop_report([ctrl, mocap], dt=0.01, clock_rate=1.0, expected=expected, ends=ends)
    rows = {r['node']: r for r in rep['rows']}
    assert list(rows) == ['/robot1/follower', '/robot2/follower', '/mocap',
                          '/robot2/path_controller']          # in the report's order
    assert rows['/robot2/follower']['no_stats'] == 'killed by SIGKILL'
    assert rows['/robot2/follower']['steps'] is None
    assert rows['/robot2/follower']['achieved_hz'] is None
    assert rows['/robot2/path_controller']['no_stats'] == 'exited with code 1'
    assert rows['/mocap']['restarts'] == 1 and 'no_stats' not in rows['/mocap']
    assert 'restarts' not in rows['/robot1/follower']
    assert rep['lines'][1] == ('control loop /robot2/follower: no stats (killed by SIGKILL: '
                               'a node logs its loop only when it stops cleanly)')
    assert rep['lines'][2] == ('mocap /mocap: 5.0 Hz (nominal 100.0 Hz, 6 steps); its last '
                               'run only, restarted 1x')
    # Without what the run started, only the nodes that logged are reported, as before.
    assert [r['node'] for r in loop_report([ctrl], dt=0.01, clock_rate=1.0)['rows']] == \
        ['/robot1/follower']


def test_how_a_process_ended():
    assert ended_note([-9]) == 'killed by SIGKILL'
    assert ended_note([0, -15]) == 'killed by SIGTERM'
    assert ended_note([2]) == 'exited with code 2'
    assert ended_note([0]) == 'ended cleanly'
    assert ended_note([]) == ended_note([None]) == 'still running'
    assert ended_note([-200]) == 'killed by signal 200'


def test_bad_input_is_refused_naming_it():
    with pytest.raises(ValueError, match='dt'):
        loop_report([], dt=0.0, clock_rate=1.0)
    with pytest.raises(ValueError, match='clock_rate'):
        loop_report([], dt=0.01, clock_rate=-1.0)
    with pytest.raises(ValueError, match='streams'):
        LoopTally(streams=0)
    with pytest.raises(ValueError, match='finite'):
        LoopTally().add(float('nan'))
