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
``bench/bench_graph.py``: its /proc reading, against the kernel's count; the goals' rows.

A child that burns a known amount of CPU must be found under this process, with its
command line's node name, and with the CPU time ``os.wait4`` reports for it. The goals'
split of the CPU by robot and their table rows are checked on made-up command lines and
numbers (no launch).
"""

import os
import subprocess
import sys
import time

from _fixtures import bench_module
import numpy as np


def _bench():
    return bench_module('bench_graph')


def test_node_names_come_from_the_launch_command_lines():
    bench = _bench()
    assert bench._node_name([sys.executable, '-m', 'infopath_ros.nodes.follower_node',
                             '--ros-args', '-r', '__node:=follower']) == 'follower'
    assert bench._node_name([sys.executable, '-m', 'infopath_ros.graph.group']) == 'group'
    assert bench._node_name([]) == '?'


def test_proc_table_sees_a_child_and_its_cpu_time():
    bench = _bench()
    burn = ('import time\nt = time.process_time()\n'
            'while time.process_time() - t < 0.3: pass\ntime.sleep(5)')
    child = subprocess.Popen([sys.executable, '-c', burn, '-r', '__node:=burner'])
    try:
        deadline = time.monotonic() + 20
        while True:
            ppid, cpu, cmd = bench._proc_table()[child.pid]
            if cpu >= 0.3 or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        assert ppid == os.getpid()
        assert bench._node_name(cmd) == 'burner'
        assert 0.3 <= cpu < 2.0
    finally:
        child.kill()
        _, _, usage = os.wait4(child.pid, 0)
    assert abs((usage.ru_utime + usage.ru_stime) - cpu) < 0.1


def _node_cmd(ns, name):
    cmd = [sys.executable, '-m', f'infopath_ros.nodes.{name}_node', '--ros-args',
           '--params-file', f'/run/params/{ns or "team"}.{name}.yaml', '-r', f'__node:={name}']
    return cmd + (['-r', f'__ns:=/{ns}'] if ns else [])


def test_a_robots_own_cpu_is_its_own_nodes_processes_and_the_team_is_beside_it():
    bench = _bench()
    cmds = {1: _node_cmd('robot1', 'follower'), 2: _node_cmd('robot1', 'path_controller'),
            3: _node_cmd('robot2', 'follower'), 4: _node_cmd('robot1', 'arbiter_agent'),
            5: _node_cmd('', 'mission'), 6: _node_cmd('', 'mocap'),
            7: [sys.executable, '-m', 'infopath_ros.graph.group',
                'follower_node:follower:/robot10:/r/robot10.follower.yaml',
                'persistent_node:persistent:/robot10:/r/robot10.persistent.yaml'],
            8: [sys.executable, '-m', 'infopath_ros.graph.group',
                'mission_node:mission::/r/mission.yaml', 'mocap_node:mocap::/r/mocap.yaml'],
            9: [sys.executable, '-m', 'infopath_ros.graph.record', '/tmp/bag']}
    assert bench.proc_nodes(cmds[1]) == [('robot1', 'follower')]
    assert bench.proc_nodes(cmds[5]) == [('', 'mission')]
    assert bench.proc_nodes(cmds[7]) == [('robot10', 'follower'), ('robot10', 'persistent')]
    assert bench.proc_nodes(cmds[8]) == [('', 'mission'), ('', 'mocap')]
    assert bench.proc_nodes(cmds[9]) == []
    cpu = {1: 1.0, 2: 0.5, 3: 2.0, 4: 0.25, 5: 0.125, 6: 4.0, 7: 8.0, 8: 16.0, 9: 32.0}
    split = bench.own_cpu(cpu, cmds)
    # robot10 after robot2: in the order of their number, not of their names
    assert list(split['robots'].items()) == [
        ('robot1', 1.5), ('robot2', 2.0), ('robot10', 8.0)]
    assert split['team'] == {'mission': 0.125, 'mocap': 4.0, 'mission+mocap': 16.0}
    assert split['other'] == {'robot1/arbiter_agent': 0.25, 'record': 32.0}
    assert sum(sum(v.values()) for v in split.values()) == sum(cpu.values())


def _run(**kw):
    r = {'rtf': 1.0, 'complete': True, 'safety_violations': 0, 'late_share': 0.004,
         'hold_s': 0.02, 'latency_p99_s': 0.004, 'own_ms_max': 2.0, 'cores_used': 0.5}
    return dict(r, **kw)


def test_the_goal_rows_meet_or_miss_their_targets_and_a_failed_launch_gives_no_number():
    bench = _bench()
    runs = {'ch7': {'before': _run(late_share=0.2, hold_s=0.5),
                    'after': _run(rtf=0.995)},
            'team': {'before': {'error': 'launch exited with code 1'},
                     'after': _run(rtf=0.49, cores_used=0.97)},
            'own5': {'before': _run(own_ms_max=2.6), 'after': _run(own_ms_max=2.5)}}
    rows = {r['goal'].split(':')[1].strip(): r for r in bench.goal_rows(runs)}
    late = rows['late control cycles at 100 Hz (worst robot)']
    assert (late['before'], late['met_before'], late['after'], late['met_after']) == \
        ('20.0 %', False, '0.4 %', True)
    hold = rows['longest hold of a robot']
    assert (hold['before'], hold['met_before'], hold['met_after']) == ('500 ms', False, True)
    rtf = rows['real-time factor (complete, safety violations)']
    assert (rtf['after'], rtf['met_after']) == ('0.995 (yes, 0)', True)
    team = rows['real-time factor (cores used)']
    assert (team['before'], team['met_before']) == ('launch failed (team)', None)
    assert (team['after'], team['met_after']) == ('0.49 (97 %)', False)
    own = rows['ch. 7; ch. 5 `--fast`']
    assert (own['before'], own['met_before']) == ('2.00 ms; 2.60 ms', False)
    assert (own['after'], own['met_after']) == ('2.00 ms; 2.50 ms', True)
    # A summary without the loop report measured no hold: not met, and no number.
    assert bench._loops({}) == {'late_share': None, 'late_causes': None, 'hold_s': None,
                                'hold': None}
    runs['ch7']['after'].update(bench._loops({}))
    hold = {r['goal']: r for r in bench.goal_rows(runs)}['ch. 7 graph: longest hold of a robot']
    assert (hold['after'], hold['met_after']) == ('—', False)
    # One side only (no --before): no before columns.
    assert 'before' not in bench.goal_rows({k: {'after': v['after']}
                                            for k, v in runs.items()})[0]


def test_setpoint_timing_counts_each_step_once_at_its_first_arrival():
    bench = _bench()
    epoch, dt = 100.0, 0.01
    # Steps 0..4; step 2's setpoint arrives 15 ms late and is repeated 40 ms later.
    sp = [(epoch + k * dt, epoch + k * dt + 0.002) for k in range(5)]
    sp[2] = (epoch + 2 * dt, epoch + 2 * dt + 0.015)
    sp.append((epoch + 2 * dt, epoch + 2 * dt + 0.055))
    mc = [(epoch + k * dt, epoch + k * dt + 0.001) for k in range(5)]
    r = bench.setpoint_timing({(1, 'setpoint'): sp, (1, 'mocap/pose'): mc}, 1, epoch, dt)[1]
    assert r['cycles'] == 4 and r['late'] == 1           # steps 1..4; step 2 late once
    assert np.allclose(r['latency'], [0.011, 0.024, 0.011, 0.011])     # mocap k -> setpoint k+1


def test_the_observer_records_each_sample_with_its_stamp_and_dds_reception_time():
    """The polled raw observer: the stamps from the CDR bytes, the arrival in [sent, now]."""
    import threading

    from geometry_msgs.msg import PoseStamped
    import rclpy
    from rclpy.serialization import serialize_message

    from infopath_ros.ros import conversions as cv
    from infopath_ros.ros.qos import COMMAND, STATE

    bench = _bench()
    m = PoseStamped()
    m.header.stamp = cv.to_stamp(1798000000.125)
    assert bench.stamp_of_cdr(serialize_message(m)) == cv.from_stamp(m.header.stamp)

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bench_feeder', context=ctx)
    try:
        pubs = {t: node.create_publisher(PoseStamped, f'robot1/{t}', q)
                for t, q in (('setpoint', COMMAND), ('mocap/pose', STATE))}
        rec, stop = {}, threading.Event()
        th = threading.Thread(target=bench._observer, args=(1, stop, rec), daemon=True)
        th.start()
        # Until both sides have matched (a writer can see the reader first): warm-up
        # samples at stamp 1 s, left out below.
        deadline = time.time() + 20
        m.header.stamp = cv.to_stamp(1.0)
        while time.time() < deadline and not all(rec.get((1, t)) for t in pubs):
            for p in pubs.values():
                p.publish(m)
            time.sleep(0.05)
        sent = time.time()
        stamps = [1798000000.0 + 0.01 * k for k in range(30)]
        for s in stamps:
            m.header.stamp = cv.to_stamp(s)
            for p in pubs.values():
                p.publish(m)
            time.sleep(0.002)
        deadline = time.time() + 10
        while time.time() < deadline and not all(
                len([x for x in rec[(1, t)] if x[0] > 1.0]) == len(stamps) for t in pubs):
            time.sleep(0.05)
        stop.set()
        th.join(5)
        now = time.time()
        for t in pubs:
            got = [x for x in rec[(1, t)] if x[0] > 1.0]
            np.testing.assert_allclose([s for s, _ in got], stamps, rtol=0, atol=1e-6)
            arrival = np.array([a for _, a in got])
            assert np.all(np.diff(arrival) >= 0) and sent - 0.01 <= arrival[0], t
            assert arrival[-1] <= now, t
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
