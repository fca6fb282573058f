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
Bags of the whole graph: ``infopath launch --record``, the sample bag and ``infopath report``.

Cross-checks use an independent reader (rosbags' AnyReader, which decodes from the bag's
schemas) and an independent PointCloud2 decoding (a numpy structured dtype from the fields);
the report's numbers must equal them to 1e-12 (both decode the same float64 bytes, so they
agree exactly; the margin is for the mean's summation order).
"""

import argparse
import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

from infopath_ros.bag import mcap_io as bag, report
from infopath_ros.graph.record import launch_record_hook
import numpy as np
import pytest
import rosbags.highlevel as rosbags_highlevel

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / 'bags' / 'ch7_sample'
TOL = 1e-12
#: Per-step topics of every robot (one message per lock step; docs/graph.md, "Topics").
PER_STEP = ('mocap/pose', 'vehicle/pose', 'progress', 'measurement', 'estimate',
            'adaptation_b', 'waypoints', 'speed_profile', 'margin_gradient', 'grant')


def _independent(directory, topics=None):
    """Return {topic: [(msgtype, message)]} read by rosbags."""
    out = {}
    with rosbags_highlevel.AnyReader([Path(directory)]) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        for c, _t, raw in reader.messages(connections=conns):
            out.setdefault(c.topic, []).append(reader.deserialize(raw, c.msgtype))
    return out


def _cloud(msg):
    """Decode a PointCloud2 of float64 fields with a numpy structured dtype."""
    dt = np.dtype({'names': [f.name for f in msg.fields], 'formats': ['<f8'] * len(msg.fields),
                   'offsets': [f.offset for f in msg.fields], 'itemsize': msg.point_step})
    return np.frombuffer(bytes(msg.data), dtype=dt, count=msg.width * msg.height)


def _stamp_steps(msgs):
    return [int(round((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9) * 100)) for m in msgs]


def _check_per_step_complete(directory, *, min_steps):
    """Every per-step topic holds steps 0..K exactly once each, K + 1 >= min_steps."""
    ind = _independent(directory)
    meta = bag.BagReader(directory).topics
    for topic, info in meta.items():
        assert len(ind.get(topic, [])) == info.message_count, topic
    n_robots = 0
    for r in (1, 2, 3, 4):
        if f'/robot{r}/estimate' not in ind:
            continue
        n_robots += 1
        for leaf in PER_STEP:
            steps = _stamp_steps(ind[f'/robot{r}/{leaf}'])
            first = 1 if leaf == 'setpoint' else 0
            assert steps == list(range(first, first + len(steps))), f'robot{r}/{leaf}'
            assert len(steps) >= min_steps, (f'robot{r}/{leaf}', len(steps))
    assert n_robots == 2
    return ind


def test_sample_bag_is_small_and_complete():
    """The committed sample: < 1 MB, every per-step topic without a gap from step 0."""
    size = sum(p.stat().st_size for p in SAMPLE.iterdir())
    assert size < 1_000_000
    _check_per_step_complete(SAMPLE, min_steps=200)


def _run_report(bag_dir, out):
    p = argparse.ArgumentParser()
    report.add_arguments(p)
    return report.run(p.parse_args([str(bag_dir), '--out', str(out)]))


def test_report_on_the_sample_bag_matches_an_independent_reading(tmp_path):
    assert _run_report(SAMPLE, tmp_path) == 0
    summary = json.loads((tmp_path / 'summary.json').read_text())
    for name in ('paths.png', 'estimates.png', 'margins.png', 'accumulation.png', 'stops.png'):
        assert name in summary['figures'] and (tmp_path / name).stat().st_size > 5000
    # Learning only: the path controllers publish V from the first shaping step on.
    assert summary['skipped'] == {
        'lyapunov.png': "no step with every robot's robot<r>/lyapunov (published while shaping)"}
    assert 'estimate_error_note' not in summary        # the sample has field_truth
    ind = _independent(SAMPLE)
    meta = bag.BagReader(SAMPLE).topics
    assert {t: v['count'] for t, v in summary['topics'].items()} == {
        t: i.message_count for t, i in meta.items()}
    for r in (1, 2):
        wp = _cloud(ind[f'/robot{r}/waypoints'][-1])
        np.testing.assert_allclose(summary['final_paths'][str(r)],
                                   np.column_stack([wp['x'], wp['y']]), atol=TOL, rtol=0)
        est = _cloud(ind[f'/robot{r}/estimate'][-1])['a_hat']
        np.testing.assert_allclose(summary['final_estimates'][str(r)], est, atol=TOL, rtol=0)
        grants = np.array([_cloud(m)['flight_s'][0] for m in ind[f'/robot{r}/grant']])
        assert summary['held_steps'][str(r)] == int(np.sum(grants < 0.01 - 1e-12))
    z = _cloud(ind['/accumulation'][-1])['Z']
    assert summary['final_accumulation']['mean'] == pytest.approx(z.mean(), abs=TOL)
    assert summary['final_accumulation']['max'] == pytest.approx(z.max(), abs=TOL)
    m = np.array(ind['/margins'][-1].data, dtype=float)
    want = [None if x >= 1e299 else float(x) for x in m]
    assert summary['final_margins'] == want
    assert summary['final_margin_true'] == pytest.approx(ind['/margin_true'][-1].data, abs=TOL)
    # Consensus: the spread between the two robots' estimates, brute force over the steps.
    a1 = {s: _cloud(m)['a_hat'] for s, m in zip(_stamp_steps(ind['/robot1/estimate']),
                                                ind['/robot1/estimate'])}
    a2 = {s: _cloud(m)['a_hat'] for s, m in zip(_stamp_steps(ind['/robot2/estimate']),
                                                ind['/robot2/estimate'])}
    spread = max(np.max(np.abs(a1[s] - a2[s])) / 2 for s in set(a1) & set(a2))
    assert summary['max_estimate_spread'] == pytest.approx(spread, abs=TOL)
    assert summary['duration_s'] > 0


def _subset(src, dst, topics):
    reader = bag.BagReader(src)
    info = reader.topics
    with bag.BagWriter(dst) as w:
        for t in topics:
            w.add_topic(t, info[t].type, qos=info[t].offered_qos_profiles)
        for m in reader.messages(topics):
            w.write(m.topic, m.data, m.log_time_ns)


def test_report_skips_figures_of_missing_topics(tmp_path, capsys):
    _subset(SAMPLE, tmp_path / 'sub', ['/robot1/estimate', '/robot2/estimate', '/margins'])
    assert _run_report(tmp_path / 'sub', tmp_path / 'out') == 0
    summary = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    assert sorted(summary['figures']) == ['estimates.png', 'margins.png']
    assert set(summary['skipped']) == {'paths.png', 'accumulation.png', 'stops.png',
                                       'lyapunov.png'}
    assert 'field_truth' in summary['estimate_error_note']
    assert 'waypoints' in summary['skipped']['paths.png']
    assert 'skipped paths.png' in capsys.readouterr().err
    assert not (tmp_path / 'out' / 'paths.png').exists()


def test_report_on_a_truncated_bag_fails_clearly(tmp_path):
    d = tmp_path / 'cut'
    shutil.copytree(SAMPLE, d)
    f = next(d.glob('*.mcap'))
    data = f.read_bytes()
    f.write_bytes(data[:len(data) // 2])
    r = subprocess.run([sys.executable, '-c', 'import sys, argparse\n'
                        'from infopath_ros.bag import report\n'
                        'p = argparse.ArgumentParser(); report.add_arguments(p)\n'
                        'sys.exit(report.run(p.parse_args(sys.argv[1:])))',
                        str(d), '--out', str(tmp_path / 'o')],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 1
    assert 'infopath report:' in r.stderr and f.name in r.stderr and 'byte offset' in r.stderr


def test_record_hook_returns_the_recorder_process_and_refuses_a_used_directory(tmp_path):
    args = argparse.Namespace(record=str(tmp_path / 'new'))
    (proc,) = launch_record_hook(args, [], str(tmp_path))
    assert proc.name == 'recorder' and not proc.ends_run
    assert proc.argv[:3] == [sys.executable, '-m', 'infopath_ros.graph.record']
    assert proc.argv[3] == str(tmp_path / 'new')
    # The recorder waits for every node of the graph, and the clock for the recorder.
    from infopath_ros.core.scenario import load_scenario
    from infopath_ros.graph import build as gp

    sc = load_scenario(str(ROOT / 'config' / 'ch7_hardware.yaml'))
    specs = gp.build_graph(sc, gp.GraphOptions(sim_time_rate=1.0,
                                               also_wait_for=(gp.RECORDER,)))
    (proc,) = launch_record_hook(argparse.Namespace(record=str(tmp_path / 'g')), specs, '')
    argv = proc.argv
    assert argv[argv.index('--barrier') + 1].split(',') == [s.fqn for s in specs]
    assert argv[argv.index('--node-name') + 1] == gp.RECORDER.lstrip('/')
    assert '--step0' not in argv          # simulated time: the clock waits instead
    (clock,) = [s for s in specs if s.executable == 'clock']
    assert clock.parameters['expected_nodes'][-1] == gp.RECORDER
    (tmp_path / 'used').mkdir()
    (tmp_path / 'used' / 'x').write_text('x')
    with pytest.raises(RuntimeError, match='not an empty directory'):
        launch_record_hook(argparse.Namespace(record=str(tmp_path / 'used')), [], '')


@pytest.mark.parametrize('signum', [signal.SIGTERM, signal.SIGINT])
def test_a_signalled_recorder_process_exits_0_and_leaves_a_closed_bag(tmp_path, signum):
    """
    SIGTERM/SIGINT end the recorder process as every node process, and the bag is closed.

    The recorder of ``--record`` records a topic of this process; after the signal it
    must exit 0 within a few seconds and leave an MCAP whose summary (read by the ``mcap``
    package, not ours) counts what was recorded, and ``metadata.yaml``.
    """
    import rclpy
    from mcap.reader import make_reader
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import String

    topic = f'/recorder_signal_{os.getpid()}'
    out = tmp_path / 'bag'
    ctx = rclpy.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    proc = subprocess.Popen([sys.executable, '-m', 'infopath_ros.graph.record', str(out),
                             '--drain', '0.2'], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        node = rclpy.create_node('recorder_signal', context=ctx)
        pub = node.create_publisher(String, topic, 10)
        end = time.monotonic() + 60.0
        while pub.get_subscription_count() == 0 and time.monotonic() < end:
            time.sleep(0.05)
        assert pub.get_subscription_count() > 0, 'the recorder never subscribed'
        sent = 0
        for _ in range(20):      # 1 s, the recorder subscribed: reliable, every one arrives
            pub.publish(String(data=str(sent)))
            sent += 1
            time.sleep(0.05)
        t0 = time.monotonic()
        proc.send_signal(signum)
        log, _ = proc.communicate(timeout=10)
        took = time.monotonic() - t0
        node.destroy_node()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        rclpy.try_shutdown(context=ctx)
    assert proc.returncode == 0, log
    assert took < 4.0, took     # the drain (0.2 s of quiet) and the close
    assert (out / 'metadata.yaml').is_file(), log
    (path,) = out.glob('*.mcap')
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    assert summary is not None, 'the bag has no summary: not closed'
    counts = {summary.channels[c].topic: n
              for c, n in summary.statistics.channel_message_counts.items()}
    assert counts[topic] == sent
    assert bag.BagReader(out).topics[topic].message_count == sent


def test_the_recorder_says_it_is_matched_only_once_every_node_and_topic_is(tmp_path):
    """
    The recorder's part in the clock's start barrier (``bag.ros_io.StartBarrier``).

    Its ``/diagnostics`` status says ``inputs_matched: false``, naming what is missing,
    while a node of the graph is not discovered or one of its topics not matched; then
    ``true`` from then on, repeated (a latched reader of depth 1, as the clock's, may
    have a single one overwritten by another node's status); and a volatile message
    published after that is in the bag (a volatile topic's samples go only to the
    readers matched by then).
    """
    import threading

    from diagnostic_msgs.msg import DiagnosticArray
    from infopath_ros.bag.ros_io import Recorder, StartBarrier
    from infopath_ros.ros.qos import COMMAND, LATCHED
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    ns = f'/rb{os.getpid()}'
    context = rclpy.Context()
    rclpy.init(context=context)
    rec = rclpy.create_node('rec', namespace=ns, context=context)
    watch = rclpy.create_node('watch', namespace=ns, context=context)
    talker = rclpy.create_node('talker', namespace=ns, context=context)
    executor = SingleThreadedExecutor(context=context)
    for n in (rec, watch, talker):
        executor.add_node(n)
    statuses = []
    watch.create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda m: statuses.extend(st for st in m.status if st.name == f'infopath: {ns}/rec'),
        LATCHED)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
    spinner = threading.Thread(target=spin, daemon=True)
    late = recorder = None
    try:
        writer = bag.BagWriter(tmp_path / 'bag')
        topic = f'{ns}/talk'
        recorder = Recorder(rec, writer, topics=[topic], discovery_period_s=0.1)
        talker.create_publisher(String, topic, COMMAND)
        barrier = StartBarrier(rec, recorder, [f'{ns}/talker', f'{ns}/late'], period_s=0.05)
        spinner.start()
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not (
                statuses and recorder.unmatched([f'{ns}/talker']) == []):
            time.sleep(0.05)
        assert recorder.unmatched([f'{ns}/talker']) == []
        time.sleep(0.3)
        assert not barrier.ready and statuses
        last = statuses[-1]
        assert {kv.key: kv.value for kv in last.values}['inputs_matched'] == 'false'
        assert f'{ns}/late (not discovered)' in last.message, last.message
        late = rclpy.create_node('late', namespace=ns, context=context)
        pub = late.create_publisher(String, topic, COMMAND)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not barrier.ready:
            time.sleep(0.05)
        assert barrier.ready
        n = len(statuses)
        time.sleep(2.5)
        flags = [{kv.key: kv.value for kv in st.values}['inputs_matched'] for st in statuses]
        first = flags.index('true')
        assert set(flags[first:]) == {'true'} and len(flags) - n >= 2, flags
        pub.publish(String(data='first'))
        assert recorder.wait_until(lambda c: c.get(topic, 0) >= 1, 10.0)
    finally:
        stop.set()
        if spinner.is_alive():
            spinner.join()
        if recorder is not None:
            recorder.close()
        for n in (rec, watch, talker) + ((late,) if late else ()):
            n.destroy_node()
        rclpy.try_shutdown(context=context)


def test_launch_record_loses_no_message(tmp_path):
    """
    Every per-step message the graph published is in the bag.

    The lock step publishes exactly one message per step and topic, stamped t_k = k dt, so
    "nothing lost" means: every per-step topic holds steps 0..K without a gap or a duplicate,
    and K reaches the final step (the mission read its steps, so every robot had published
    them; the clock's start barrier waited for the recorder, so none lost its first ones).
    """
    bag_dir = tmp_path / 'bag'
    # 20 shaping steps from step 0: the mission ends at its final step, whatever the pace
    # (a --duration of mission time saw 2 steps on a loaded machine: the simulated clock
    # does not wait for a lagging lock step).
    # The per-step schedule, where every topic has a message each step; on ch. 7's own 5:10
    # the held messages do not (test_report's held-message bag test covers those).
    cmd = [sys.executable, '-m', 'infopath_ros.graph.launch', 'config/ch7_hardware.yaml',
           '--sim-time', '1.0', '--set', 'phases.learning_laps=0',
           '--set', 'phases.shaping_steps=20', '--set', 'phases.shaping_every=1',
           '--set', 'persistent.profile_every=1', '--record', str(bag_dir),
           '--out', str(tmp_path / 'run'), '--timeout', '60']
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-3000:] + res.stdout[-3000:]
    assert (bag_dir / 'metadata.yaml').is_file()  # closed cleanly
    assert 'starting without' not in res.stdout, 'the graph did not come up'
    summary = json.loads((tmp_path / 'run' / 'summary.json').read_text())
    assert summary['complete'] and summary['steps_seen'] == 21
    # The team holds at the final step 20: its own outputs (b of step 20, the setpoint
    # after it) are never computed, so every per-step topic has at least 20 steps.
    _check_per_step_complete(bag_dir, min_steps=20)
    # The QoS of each publisher is stored: STATE topics reliable, transient-local, markers
    # best-effort. (DDS discovery does not carry history depth: stored as 0, as rosbag2 does.)
    topics = bag.BagReader(bag_dir).topics
    (q,) = topics['/robot1/estimate'].offered_qos_profiles
    assert (q['reliability'], q['durability']) == ('reliable', 'transient_local')
    (q,) = topics['/clock'].offered_qos_profiles
    assert q['reliability'] == 'best_effort'


def _leaves(node):
    if isinstance(node, str):
        return [node]
    return _leaves(node['first']) + _leaves(node['second'])


def test_foxglove_layout_shows_topics_of_the_sample_bag():
    """Every panel of the layout is configured and reads a topic the graph records."""
    layout = json.loads((ROOT / 'config' / 'foxglove_layout.json').read_text())
    panels = layout['configById']
    assert sorted(_leaves(layout['layout'])) == sorted(panels)
    kinds = {pid.split('!')[0] for pid in panels}
    assert kinds == {'3D', 'Plot', 'RawMessages'}
    topics = bag.BagReader(SAMPLE).topics
    (three_d,) = [c for pid, c in panels.items() if pid.startswith('3D!')]
    assert three_d['followTf'] == 'map'
    for t in three_d['topics']:
        assert topics[t].type == 'visualization_msgs/msg/MarkerArray'
        assert topics[t].message_count > 0
    (plot,) = [c for pid, c in panels.items() if pid.startswith('Plot!')]
    plotted = {p['value'].split('.')[0] for p in plot['paths']}
    assert plotted == {'/margins', '/margin_true'}
    assert topics['/margins'].type == 'std_msgs/msg/Float64MultiArray'
    assert topics['/margin_true'].type == 'std_msgs/msg/Float64'
    (raw,) = [c for pid, c in panels.items() if pid.startswith('RawMessages!')]
    assert topics[raw['topicPath']].type == 'diagnostic_msgs/msg/DiagnosticArray'


def test_replay_into_fresh_adaptation_and_path_controllers_reproduces_the_bag(tmp_path):
    """
    The sample bag's inputs into fresh adaptation and path-controller nodes: same outputs.

    Fresh ``adaptation`` and ``path_controller`` processes of both robots (parameters
    rebuilt from the scenario, as the sample's launch built them) get, replayed from the
    bag at 2x, every topic they subscribe to that the bag holds and that they do not publish
    themselves: measurement, progress (as ``progress/planning``), speed_profile,
    margin_gradient, grant,
    ... (the followers', environment's, persistent nodes' and arbiter's recorded outputs).
    The lock step makes their outputs a function of those inputs only, so the estimates and
    waypoints they publish must equal the recorded ones at every common step, to 1e-9
    (absolute; bit-for-bit today, as in test_graph), on at least the 200 steps the mission
    saw. Decision: replaying only measurement and mocap is not enough in the lock step (the
    nodes wait for every input of a step), so the other recorded inputs are replayed too.
    The bag predates the followers' ``lap_status``: it is computed from the recorded
    ``progress`` with the followers' rule (``follower_node.lap_status``) and sent
    first; and the waypoints of the learning phase are held messages now, so both sides
    are filed under every step they hold for before they are compared.
    """
    import threading

    from infopath_ros.bag.ros_io import Player, Recorder
    from infopath_ros.core.scenario import load_scenario
    from infopath_ros.nodes.follower_node import lap_status
    from infopath_ros.ros import conversions as cv
    from infopath_ros.ros.qos import STATE
    from sensor_msgs.msg import PointCloud2
    from infopath_ros.graph import build as gp
    from infopath_ros.graph.launch import node_argv
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    # The per-step schedule the sample bag was recorded on (ch. 7's default before 5:5).
    sc = load_scenario(str(ROOT / 'config' / 'ch7_hardware.yaml'),
                       overrides={'phases.shaping_every': 1, 'persistent.profile_every': 1})
    specs = gp.build_graph(sc, gp.GraphOptions(sim_time_rate=0.2, epoch_s=0.0,
                                               duration_s=2.0))
    chosen = [s for s in specs if s.executable in ('adaptation', 'path_controller')]
    assert len(chosen) == 4
    files = gp.write_params_files(chosen, str(tmp_path / 'params'))
    env = dict(os.environ, PYTHONUNBUFFERED='1', PYTHONPATH=str(ROOT))
    logs = [open(tmp_path / f'{s.namespace}.{s.name}.log', 'w') for s in chosen]
    procs = [subprocess.Popen(node_argv(s, files[s.fqn]), cwd=ROOT, env=env, stdout=log,
                              stderr=subprocess.STDOUT) for s, log in zip(chosen, logs)]
    outputs = [f'/robot{r}/{leaf}' for r in (1, 2) for leaf in ('estimate', 'waypoints')]
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('replay_check', context=context)
    player_node = rclpy.create_node('replay_check_player', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
    spinner = threading.Thread(target=spin, daemon=True)
    try:
        writer = bag.BagWriter(tmp_path / 'out')
        recorder = Recorder(node, writer, topics=outputs, discovery_period_s=0.1)
        spinner.start()
        # The fresh nodes' inputs, from the graph: what they subscribe to, minus what they
        # publish; the bag must hold each. Discovery brings a node's endpoints a few at a
        # time (a loaded run once missed robot 1's speed_profile subscription), so the
        # sets must also have stayed the same for a second.
        subs, pubs = set(), set()
        seen, since = None, time.monotonic()
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            subs, pubs = set(), set()
            for s in chosen:
                ns = '/' + s.namespace
                try:
                    subs |= {t for t, _ in node.get_subscriber_names_and_types_by_node(s.name,
                                                                                       ns)}
                    pubs |= {t for t, _ in node.get_publisher_names_and_types_by_node(s.name,
                                                                                      ns)}
                except Exception:  # noqa: BLE001 - node not discovered yet
                    subs = set()
                    break
            if (subs, pubs) != seen:
                seen, since = (subs, pubs), time.monotonic()
            if subs and set(outputs) <= pubs and set(recorder.subscribed) == set(outputs) \
                    and time.monotonic() - since >= 1.0:
                break
            time.sleep(0.2)
        assert set(recorder.subscribed) == set(outputs), ('fresh nodes did not come up',
                                                          [p.poll() for p in procs], subs, pubs,
                                                          node.get_node_names_and_namespaces())
        in_bag = set(bag.BagReader(SAMPLE).topics)
        # The bag predates the planners' own topics too: a path controller's
        # progress/planning is its follower's progress of the steps it may use, so the
        # recorded progress of every step serves it (a superset costs deliveries only).
        planned = {f'/robot{r}/progress/planning': f'/robot{r}/progress' for r in (1, 2)}
        wanted = subs - pubs - {'/parameter_events', '/clock'}
        assert set(planned) <= wanted
        inputs = sorted({planned.get(t, t) for t in wanted} & in_bag)
        assert {f'/robot{r}/lap_status' for r in (1, 2)} <= subs - pubs - in_bag
        recorded = _independent(SAMPLE, topics={f'/robot{r}/progress' for r in (1, 2)})
        status_pubs = []        # kept alive: their transient-local histories serve the nodes
        for r in (1, 2):
            pub = player_node.create_publisher(PointCloud2, f'/robot{r}/lap_status', STATE)
            status_pubs.append(pub)
            held = -1
            for k, msg in zip(_stamp_steps(recorded[f'/robot{r}/progress']),
                              recorded[f'/robot{r}/progress']):
                if k <= held:
                    continue
                d = _cloud(msg)
                done, held = lap_status(
                    k, (d['x'][0], d['y'][0]), int(d['target'][0]), int(d['reached'][0]),
                    sc.paths[r - 1], float(sc.speeds[r - 1]), learning_laps=sc.learning_laps,
                    dt=sc.dt)
                pub.publish(cv.cloud_to_msg({'done': [float(done)], 'hold': [float(held - k)]},
                                            stamp=cv.stamp_of_step(k, epoch_s=0.0, dt=sc.dt)))
        assert {'/robot1/measurement', '/robot1/progress', '/robot1/speed_profile'} <= set(inputs)
        # ch. 7 has D_max = 0 ("very large"): the adaptations read no neighbour's pose.
        assert not any(t.endswith('mocap/pose') for t in inputs)
        assert not set(inputs) & set(outputs)
        player = Player(player_node, bag.BagReader(SAMPLE), rate=2.0, topics=inputs,
                        remaps={v: k for k, v in planned.items()},
                        wait_for_subscribers_s=30.0, wait_for_acked_s=10.0)
        player.play()
        # The estimates come one a step; the learning waypoints held (compared below).
        want = {t: bag.BagReader(SAMPLE).topics[t].message_count for t in outputs
                if t.endswith('estimate')}
        recorder.wait_until(lambda c: all(c.get(t, 0) >= want[t] - 2 for t in want), 30)
        time.sleep(1.0)
        recorder.close()
    finally:
        stop.set()
        if spinner.is_alive():
            spinner.join(timeout=5)
        for p in procs:
            p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
        for log in logs:
            log.close()
        executor.shutdown()
        node.destroy_node()
        player_node.destroy_node()
        rclpy.try_shutdown(context=context)
    got = _independent(tmp_path / 'out')
    rec = _independent(SAMPLE, topics=set(outputs))

    def every_step(msgs):
        out = {}
        for k, m in zip(_stamp_steps(msgs), msgs):
            c = _cloud(m)
            hold = int(c['hold'][0]) if 'hold' in c.dtype.names else 0
            for j in range(k, k + hold + 1):
                out.setdefault(j, c)
        return out

    for topic in outputs:
        field = 'a_hat' if topic.endswith('estimate') else 'x'
        g, w = every_step(got[topic]), every_step(rec[topic])
        common = sorted(set(g) & set(w))
        assert len(common) >= 200, (topic, len(common), len(g), len(w))
        for k in common:
            gc, wc = g[k], w[k]
            for f in ((field,) if field == 'a_hat' else ('x', 'y')):
                np.testing.assert_allclose(gc[f], wc[f], atol=1e-9, rtol=0,
                                           err_msg=f'{topic} step {k}')
