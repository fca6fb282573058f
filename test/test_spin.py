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
Node and group processes started on their own stop within 1 s of SIGINT or SIGTERM.

Issue #21: a node started from a background shell job did not exit within 10 s. The
processes here are started as such a job starts them (SIGINT ignored, in a session of
their own), with the command lines and params files of ``infopath launch``
(``launch.node_argv``, ``launch.group_processes``, ``params.write_params_files``); the
graph is incomplete, so every node waits in the lock step when the signal comes. Each must
exit with code 0 and no traceback within 1 s, the bound of the issue (measured here: 0.2
to 0.5 s at a load of 10 on 2 cores; before ``ros.spin``, 0.3 to 1.3 s once spinning, and
for ever for a SIGINT during the start-up).
"""

import os
import signal
import subprocess
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BOUND_S = 1.0


def _graph(tmp_path):
    """Return ``{name: argv}`` of the processes of a two-robot graph (the launcher's own)."""
    from infopath_ros.graph import build as gp
    from infopath_ros.graph import launch

    # Step 0 a minute ahead on the system clock: every node holds at step 0, waiting.
    args = launch.build_parser().parse_args([
        os.path.join(ROOT, 'config/ch4_6_1_wn_case1.yaml'), '--no-markers',
        '--set', 'phases.shaping_steps=100000', '--startup-s', '60'])
    _, specs = launch.scenario_and_specs(args, str(tmp_path))
    files = gp.write_params_files(specs, str(tmp_path / 'params'))
    by_fqn = {s.fqn: s for s in specs}
    argv = {name: launch.node_argv(by_fqn[fqn], files[fqn]) for name, fqn in (
        ('environment', '/environment'), ('follower', '/robot1/follower'),
        ('mission', '/mission'))}
    group = {p.name: p for p in launch.group_processes(specs, files)}['robot2']
    argv['group'] = group.argv
    return argv, len(group.argv) - 3


def _start(argv, log):
    env = dict(os.environ, PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0',
               PYTHONPATH=os.pathsep.join([ROOT] + [x for x in os.environ.get(
                   'PYTHONPATH', '').split(os.pathsep) if x]))
    with open(log, 'wb') as f:
        # As `cmd &` from a script starts it: SIGINT ignored, which the child inherits.
        return subprocess.Popen(argv, cwd=ROOT, env=env, stdin=subprocess.DEVNULL,
                                stdout=f, stderr=subprocess.STDOUT, start_new_session=True,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))


def _text(log):
    with open(log, 'rb') as f:
        return f.read().decode('utf-8', 'replace')


def _catches_sigterm(pid):
    """Return whether the process has a handler for SIGTERM (``SigCgt`` of /proc)."""
    with open(f'/proc/{pid}/status') as f:
        for line in f:
            if line.startswith('SigCgt:'):
                return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    return False


def _stop(proc, sig):
    """Send ``sig``; return the seconds until the process exited (None: not within 5 s)."""
    t0 = time.monotonic()
    proc.send_signal(sig)
    while time.monotonic() - t0 < 5.0:
        if proc.poll() is not None:
            return time.monotonic() - t0
        time.sleep(0.005)
    return None


def _kill(procs):
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait()


def test_nodes_and_a_group_stop_within_a_second_while_waiting(tmp_path):
    argv, n_group = _graph(tmp_path)
    sigs = {'environment': signal.SIGINT, 'follower': signal.SIGTERM,
            'mission': signal.SIGTERM, 'group': signal.SIGINT}
    logs = {name: tmp_path / f'{name}.log' for name in argv}
    procs = {name: _start(argv[name], logs[name]) for name in argv}
    try:
        want = {name: n_group if name == 'group' else 1 for name in argv}
        end = time.monotonic() + 180.0
        while time.monotonic() < end:
            if all(_text(logs[n]).count('started') >= want[n] for n in argv):
                break
            dead = [n for n, p in procs.items() if p.poll() is not None]
            assert not dead, {n: _text(logs[n])[-2000:] for n in dead}
            time.sleep(0.1)
        else:
            pytest.fail('not started: ' + repr({n: _text(logs[n])[-500:] for n in argv}))
        # Spinning, and held at step 0 (the clock is a minute before it).
        time.sleep(1.0)
        took = {name: _stop(procs[name], sigs[name]) for name in argv}
    finally:
        _kill(procs.values())
    for name, proc in procs.items():
        text = _text(logs[name])
        assert took[name] is not None and took[name] < BOUND_S, (name, took[name], text[-2000:])
        assert proc.returncode == 0, (name, proc.returncode, text[-2000:])
        assert 'Traceback' not in text, (name, text[-3000:])
    print('exit after the signal [s]:', {n: round(t, 3) for n, t in took.items()})


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_a_group_stops_within_a_second_while_it_starts(tmp_path, sig):
    """A signal while the group still imports and builds its nodes ends the start-up."""
    argv, _ = _graph(tmp_path)
    log = tmp_path / 'group.log'
    proc = _start(argv['group'], log)
    try:
        end = time.monotonic() + 60.0
        while not _catches_sigterm(proc.pid):
            assert proc.poll() is None and time.monotonic() < end, _text(log)[-2000:]
            time.sleep(0.002)
        took = _stop(proc, sig)
    finally:
        _kill([proc])
    text = _text(log)
    # The signal came during the start-up (importing three node modules takes seconds).
    assert 'started' not in text, text[-2000:]
    assert took is not None and took < BOUND_S, (took, text[-2000:])
    assert proc.returncode == 0, (proc.returncode, text[-2000:])
    assert 'Traceback' not in text, text[-3000:]


def test_a_stopping_process_waits_until_its_readers_have_what_it_published(tmp_path):
    """
    ``wait_until_acked``: what a writer published reaches a starved reader before it goes.

    The recorder (a process of its own, as with ``--record``) is stopped (SIGSTOP) while a
    reliable writer publishes 5 messages: nothing is acknowledged; it goes on (SIGCONT):
    all is acknowledged within the wait, and after the writer is destroyed the bag holds
    all 5. A writer destroyed unacknowledged takes its samples with it.
    """
    import sys

    from infopath_ros.bag import mcap_io
    from infopath_ros.ros.qos import COMMAND
    from infopath_ros.ros.spin import wait_until_acked
    import rclpy
    from std_msgs.msg import String

    topic = f'/acked{os.getpid()}/x'
    bag_dir = tmp_path / 'bag'
    rec = subprocess.Popen([sys.executable, '-m', 'infopath_ros.graph.record', str(bag_dir),
                            '--drain', '0.5'], cwd=ROOT, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('acked_writer', context=context)
    try:
        pub = node.create_publisher(String, topic, COMMAND)
        end = time.monotonic() + 30
        while pub.get_subscription_count() < 1 and time.monotonic() < end:
            time.sleep(0.05)
        assert pub.get_subscription_count() == 1, 'the recorder never subscribed'
        os.kill(rec.pid, signal.SIGSTOP)
        try:
            for i in range(5):
                pub.publish(String(data=str(i)))
            assert not wait_until_acked([node], 0.3)
        finally:
            os.kill(rec.pid, signal.SIGCONT)
        assert wait_until_acked([node], 10.0)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout=30)
    assert rec.returncode == 0
    assert mcap_io.BagReader(bag_dir).topics[topic].message_count == 5
