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
Record and replay on a real rclpy graph (loopback only; see conftest.py).

Everything waits on conditions with deadlines, never on fixed sleeps. Timing tolerances are
stated where they are asserted: the machine has two shared cores, so they bound scheduling
jitter rather than the player's own precision.
"""

import argparse
import logging
import os
from pathlib import Path
import subprocess
import sys
import threading
import time

from _fixtures import ros_graph  # noqa: F401  (the graph fixture)
from geometry_msgs.msg import PoseStamped
from infopath_ros.bag import mcap_io as bag
from infopath_ros.bag.ros_io import Player, Recorder
from infopath_ros.cli import bag as bag_cli
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Int32, String

ROOT = Path(__file__).resolve().parents[1]
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def wait_for(predicate, timeout_s, what):
    """Poll ``predicate`` until true or fail after ``timeout_s`` (a deadline, not a sleep)."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f'timed out after {timeout_s} s waiting for {what}')
        time.sleep(0.005)


class Collector:
    """Subscriber callback that keeps (arrival monotonic time, message)."""

    def __init__(self):
        self.items = []
        self.lock = threading.Lock()

    def __call__(self, msg):
        t = time.monotonic()
        with self.lock:
            self.items.append((t, msg))

    def __len__(self):
        with self.lock:
            return len(self.items)


def test_recorder_loses_nothing_and_stores_qos(graph, tmp_path):
    pub_node = graph('talker')
    rec_node = graph('recorder')
    n, period = 60, 0.01
    pubs = {
        '/chatter': pub_node.create_publisher(String, 'chatter', RELIABLE),
        '/pose': pub_node.create_publisher(PoseStamped, 'pose', RELIABLE),
        '/odom': pub_node.create_publisher(Odometry, 'odom', RELIABLE),
    }
    latched_qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
    latched = pub_node.create_publisher(Int32, 'config', latched_qos)
    for i in range(5):
        # Published before the recorder exists: only transient-local durability gets them.
        latched.publish(Int32(data=100 + i))

    writer = bag.BagWriter(tmp_path / 'rec', chunk_size=4096)
    recorder = Recorder(rec_node, writer, topics=['/chatter', '/pose', '/odom', '/config'],
                        discovery_period_s=0.05)
    wait_for(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 10,
             'the recorder to subscribe')
    sent = {name: [] for name in pubs}
    count = [0]

    def tick():
        i = count[0]
        if i >= n:
            return
        count[0] += 1
        msgs = {'/chatter': String(data=f'msg {i}'), '/pose': PoseStamped(),
                '/odom': Odometry()}
        msgs['/pose'].pose.position.x = float(i)
        msgs['/odom'].child_frame_id = f'base_{i}'
        for name, msg in msgs.items():
            pubs[name].publish(msg)
            sent[name].append(msg)

    pub_node.create_timer(period, tick)
    assert recorder.wait_until(lambda c: all(c.get(t, 0) >= n for t in pubs)
                               and c.get('/config', 0) >= 5, timeout_s=20)
    recorder.close()

    reader = bag.BagReader(tmp_path / 'rec')
    topics = reader.topics
    for name in pubs:
        assert topics[name].message_count == n  # published == recorded
    assert topics['/config'].message_count == 5
    got = {name: [] for name in list(pubs) + ['/config']}
    for m in reader:
        got[m.topic].append(deserialize_message(m.data, {'/chatter': String, '/pose': PoseStamped,
                                                         '/odom': Odometry,
                                                         '/config': Int32}[m.topic]))
    assert [m.data for m in got['/chatter']] == [f'msg {i}' for i in range(n)]
    assert [m.pose.position.x for m in got['/pose']] == [float(i) for i in range(n)]
    assert [m.child_frame_id for m in got['/odom']] == [f'base_{i}' for i in range(n)]
    assert [m.data for m in got['/config']] == [100 + i for i in range(5)]
    # QoS: the publishers' offers, as discovery reports them.
    (offer,) = topics['/config'].offered_qos_profiles
    assert (offer['reliability'], offer['durability']) == ('reliable', 'transient_local')
    (offer,) = topics['/chatter'].offered_qos_profiles
    assert (offer['reliability'], offer['durability']) == ('reliable', 'volatile')
    assert topics['/odom'].type_description_hash == bag.type_description_hash(
        'nav_msgs/msg/Odometry')
    # Receive times follow the 100 Hz timer: median spacing within 5 ms of the period.
    times = np.array([m.log_time_ns for m in reader.messages(['/chatter'])]) / 1e9
    assert abs(np.median(np.diff(times)) - period) < 0.005


def _timing_bag(path, rng, n=30):
    gaps = rng.uniform(0.01, 0.04, size=n - 1)
    times = 1_700_000_000 * 10**9 + np.concatenate([[0], np.cumsum(gaps)]) * 1e9
    with bag.BagWriter(path) as w:
        w.add_topic('/a', 'std_msgs/msg/Int32', qos=bag.default_qos())
        w.add_topic('/b', 'std_msgs/msg/Int32', qos=bag.default_qos())
        for i, t in enumerate(times.astype(np.int64)):
            w.write('/a' if i % 3 else '/b', serialize_message(Int32(data=i)), int(t))
    return times.astype(np.int64)


@pytest.mark.parametrize('rate', [1.0, 2.0])
def test_player_keeps_order_and_timing(graph, tmp_path, rate):
    times = _timing_bag(tmp_path / 'play', np.random.default_rng(5))
    sub_node = graph('listener')
    got = Collector()
    sub_node.create_subscription(Int32, 'a', got, RELIABLE)
    sub_node.create_subscription(Int32, 'b', got, RELIABLE)
    play_node = graph('player')
    player = Player(play_node, bag.BagReader(tmp_path / 'play'), rate=rate,
                    wait_for_subscribers_s=10)
    assert player.play() == len(times)
    wait_for(lambda: len(got) == len(times), 10, 'every message')
    arrivals = np.array([t for t, _ in got.items])
    data = [m.data for _, m in got.items]
    assert sorted(data) == list(range(len(times)))
    for on_b in (False, True):          # DDS keeps the order per topic, not across topics
        mine = [d for d in data if (d % 3 == 0) == on_b]
        assert mine == sorted(mine)
    arrivals = arrivals[np.argsort(data)]       # arrival of message i, in recorded order
    expected = (times - times[0]) / 1e9 / rate
    # Offsets follow the recorded ones scaled by 1/rate, measured from the median offset
    # (not from the first arrival, whose own latency would shift every error: a loaded CI
    # run measured a 3.05 ms median that way): median within 3 ms, 90 % within 15 ms,
    # every one within 100 ms. The tails bound scheduling jitter on a shared 2-core machine
    # (other test runs), not the player, whose schedule is absolute: a late message does
    # not delay the next ones.
    lag = arrivals - arrivals[0] - expected
    err = lag - np.median(lag)
    assert np.median(np.abs(err)) < 0.003
    assert np.quantile(np.abs(err), 0.9) < 0.015
    assert np.max(np.abs(err)) < 0.1
    # The whole bag takes its recorded span / rate (within 5 % + 20 ms).
    span = (times[-1] - times[0]) / 1e9 / rate
    assert abs((arrivals[-1] - arrivals[0]) - span) < 0.05 * span + 0.02


def test_player_topics_remap_offset_and_unknown_types(graph, tmp_path, caplog):
    times = _timing_bag(tmp_path / 'sel', np.random.default_rng(6))
    # Add a topic whose type is not installed: it must be skipped with a single warning.
    src = bag.BagReader(tmp_path / 'sel')
    with bag.BagWriter(tmp_path / 'mixed') as w:
        for name, info in src.topics.items():
            w.add_topic(name, info.type, qos=info.offered_qos_profiles)
        w.add_topic('/alien', 'alien_msgs/msg/Thing', msgdef='int32 x\n', type_hash='')
        for m in src:
            w.write(m.topic, m.data, m.log_time_ns)
            w.write('/alien', m.data, m.log_time_ns)
    sub_node = graph('listener')
    on_remapped, on_a, on_b = Collector(), Collector(), Collector()
    sub_node.create_subscription(Int32, 'remapped', on_remapped, RELIABLE)
    sub_node.create_subscription(Int32, 'a', on_a, RELIABLE)
    sub_node.create_subscription(Int32, 'b', on_b, RELIABLE)
    play_node = graph('player')
    offset = 0.3
    with caplog.at_level(logging.WARNING, logger='infopath_ros.bag.ros_io'):
        player = Player(play_node, bag.BagReader(tmp_path / 'mixed'), rate=4.0,
                        topics=['/a', 'alien'], remaps=['a:=/remapped'],
                        start_offset_s=offset, wait_for_subscribers_s=10)
        assert player.output_topics == {'/a': '/remapped'}
        n = player.play()
    alien_warnings = [r for r in caplog.records if '/alien' in r.getMessage()]
    assert len(alien_warnings) == 1
    want = [i for i, t in enumerate(times) if i % 3 and t >= times[0] + offset * 1e9]
    assert n == len(want)
    wait_for(lambda: len(on_remapped) == len(want), 10, 'the remapped messages')
    assert [m.data for _, m in on_remapped.items] == want
    # /b was filtered out and /a was remapped away: neither saw a message, although /b's
    # messages were due between /a's that have all arrived.
    assert len(on_a) == 0 and len(on_b) == 0


def test_player_publishes_clock(graph, tmp_path):
    times = _timing_bag(tmp_path / 'clk', np.random.default_rng(7))
    sub_node = graph('clock_listener')
    clocks = Collector()
    sub_node.create_subscription(Clock, '/clock', clocks, 10)
    data = Collector()
    sub_node.create_subscription(Int32, 'a', data, RELIABLE)
    sub_node.create_subscription(Int32, 'b', data, RELIABLE)
    rate, hz = 2.0, 100.0
    player = Player(graph('player'), bag.BagReader(tmp_path / 'clk'), rate=rate, clock=hz,
                    wait_for_subscribers_s=10)
    wait_for(lambda: player._clock_pub.get_subscription_count() > 0, 10, '/clock matching')
    player.play()
    wait_for(lambda: len(data) == len(times), 10, 'every message')
    span_s = (times[-1] - times[0]) / 1e9 / rate
    # ~hz * span clock messages (allow 40 % loss of wake-ups on a loaded machine).
    wait_for(lambda: len(clocks) >= 0.6 * hz * span_s, 10, 'clock messages')
    stamps = np.array([m.clock.sec * 10**9 + m.clock.nanosec for _, m in clocks.items])
    arrivals = np.array([t for t, _ in clocks.items])
    assert np.all(np.diff(stamps) >= 0)
    assert stamps[0] >= times[0] and stamps[-1] <= times[-1] + 0.05e9
    # Bag time advances at `rate` times the wall clock: fit slope within 10 %.
    slope = np.polyfit(arrivals - arrivals[0], (stamps - stamps[0]) / 1e9, 1)[0]
    assert abs(slope - rate) < 0.1 * rate


def _parse(add, argv):
    parser = argparse.ArgumentParser()
    add(parser)
    return parser.parse_args(argv)


def test_cli_arguments():
    a = _parse(bag_cli.add_record_arguments, ['out', '--topics', '/x', 'y', '--duration', '2',
                                              '--compression', 'none', '--max-bytes', '4096',
                                              '--max-duration', '1.5'])
    assert (a.directory, a.topics, a.duration, a.compression, a.max_bytes, a.max_duration) == (
        'out', ['/x', 'y'], 2.0, 'none', 4096, 1.5)
    r = _parse(bag_cli.add_replay_arguments, ['b', '--rate', '2', '--loop', '--clock',
                                              '--topics', '/a', '--remap', 'a:=b', 'c:=d',
                                              '--start-offset', '0.5'])
    assert (r.bag, r.rate, r.loop, r.clock, r.topics, r.remap, r.start_offset) == (
        'b', 2.0, True, 40.0, ['/a'], ['a:=b', 'c:=d'], 0.5)
    assert _parse(bag_cli.add_replay_arguments, ['b', '--clock', '10']).clock == 10.0
    with pytest.raises(SystemExit):
        _parse(bag_cli.add_replay_arguments, ['b', '--rate', '0'])


def test_cli_record_then_replay_in_subprocesses(graph, tmp_path):
    # record: a latched topic (so the recording's start time does not matter) in a subprocess.
    node = graph('cli_talker')
    latched = node.create_publisher(String, 'latched', QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    for i in range(10):
        latched.publish(String(data=f'L{i}'))
    out = tmp_path / 'cli_bag'
    code = ('import sys, argparse\n'
            'from infopath_ros.cli import bag as bag_cli\n'
            'p = argparse.ArgumentParser(); bag_cli.add_record_arguments(p)\n'
            'sys.exit(bag_cli.run_record(p.parse_args(sys.argv[1:])))\n')
    # 8 s, not 2: the duration runs from the recorder's start, and a CI run on the loaded
    # 2-core machine once took longer than 2 s to discover this process (the bag was empty).
    proc = subprocess.run(
        [sys.executable, '-c', code, str(out), '--topics', '/latched', '--duration', '8'],
        cwd=ROOT, env=dict(os.environ), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    reader = bag.BagReader(out)
    assert reader.topics['/latched'].message_count == 10
    assert [deserialize_message(m.data, String).data for m in reader] == [
        f'L{i}' for i in range(10)]
    assert reader.topics['/latched'].offered_qos_profiles[0]['durability'] == 'transient_local'

    # replay with a remap, into this process's subscriber.
    got = Collector()
    node.create_subscription(String, 'echo', got, QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    code = ('import sys, argparse\n'
            'from infopath_ros.cli import bag as bag_cli\n'
            'p = argparse.ArgumentParser(); bag_cli.add_replay_arguments(p)\n'
            'sys.exit(bag_cli.run_replay(p.parse_args(sys.argv[1:])))\n')
    proc = subprocess.run(
        [sys.executable, '-c', code, str(out), '--remap', '/latched:=/echo', '--rate', '5',
         '--wait-for-subscribers', '10'],
        cwd=ROOT, env=dict(os.environ), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    wait_for(lambda: len(got) == 10, 10, 'the replayed messages')
    assert [m.data for _, m in got.items] == [f'L{i}' for i in range(10)]


def test_player_loops_until_stopped(graph, tmp_path):
    times = _timing_bag(tmp_path / 'loop', np.random.default_rng(8), n=10)
    n = len(times)
    player = None

    class StopAfter(Collector):
        def __call__(self, msg):
            super().__call__(msg)
            if len(self) == 2 * n + 3:
                player.stop()

    got = StopAfter()
    sub_node = graph('loop_listener')
    sub_node.create_subscription(Int32, 'a', got, RELIABLE)
    sub_node.create_subscription(Int32, 'b', got, RELIABLE)
    player = Player(graph('player'), bag.BagReader(tmp_path / 'loop'), rate=5.0, loop=True,
                    wait_for_subscribers_s=10)
    done = threading.Event()
    thread = threading.Thread(target=lambda: (player.play(), done.set()), daemon=True)
    thread.start()
    assert done.wait(20), 'loop playback did not stop'
    wait_for(lambda: len(got) >= player.published, 10, 'the published messages')
    data = [m.data for _, m in got.items]
    # Two full passes in order, then the start of a third. DDS orders messages per topic,
    # not across topics (a and b interleave within milliseconds at rate 5), so each
    # topic's own sequence is checked.
    assert len(data) >= 2 * n + 3
    for on_b in (False, True):
        seq = [i for i in range(n) if (i % 3 == 0) == on_b]
        mine = [d for d in data if (d % 3 == 0) == on_b]
        assert mine[:2 * len(seq)] == seq * 2
        assert mine[2 * len(seq):] == seq[:len(mine) - 2 * len(seq)]
    assert player.published < 3 * n


def test_recorder_records_every_topic_by_default(graph, tmp_path):
    node = graph('many')
    pubs = [node.create_publisher(Int32, f'topic_{k}', RELIABLE) for k in range(3)]
    recorder = Recorder(graph('rec_all'), bag.BagWriter(tmp_path / 'all'),
                        discovery_period_s=0.05)
    wait_for(lambda: all(p.get_subscription_count() > 0 for p in pubs), 10, 'subscriptions')
    for k, p in enumerate(pubs):
        for i in range(k + 1):
            p.publish(Int32(data=i))
    assert recorder.wait_until(
        lambda c: all(c.get(f'/topic_{k}', 0) == k + 1 for k in range(3)), timeout_s=10), \
        (recorder.message_counts, recorder.subscribed)
    recorder.close()
    topics = bag.BagReader(tmp_path / 'all').topics
    assert {f'/topic_{k}' for k in range(3)} <= set(topics)
    assert [topics[f'/topic_{k}'].message_count for k in range(3)] == [1, 2, 3]


def test_qos_adaptation_follows_rosbag2():
    from infopath_ros.bag.ros_io import _adapt_request, parse_remaps, playback_qos, qos_from_dict

    rel_tl = bag.normalize_qos({'reliability': 'reliable', 'durability': 'transient_local'})
    be_vol = bag.normalize_qos({'reliability': 'best_effort', 'durability': 'volatile'})
    q = _adapt_request([rel_tl, rel_tl])
    assert (q['reliability'], q['durability']) == ('reliable', 'transient_local')
    q = _adapt_request([rel_tl, be_vol])
    assert (q['reliability'], q['durability']) == ('best_effort', 'volatile')
    assert playback_qos([rel_tl, dict(rel_tl, depth=3)]) == rel_tl
    assert playback_qos([rel_tl, be_vol]) == bag.default_qos()
    p = qos_from_dict(dict(rel_tl, history='unknown', depth=0,
                           deadline=bag.duration_dict(bag.INFINITE_NS),
                           lifespan=bag.duration_dict(250_000_000)))
    assert (p.depth, p.reliability, p.durability) == (
        10, ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)
    assert p.lifespan.nanoseconds == 250_000_000
    assert parse_remaps(['a:=/b', '/c:=d']) == {'/a': '/b', '/c': '/d'}
    with pytest.raises(ValueError, match='from:=to'):
        parse_remaps(['a=b'])


def test_truncated_bag_replays_its_readable_prefix(graph, tmp_path):
    """A truncated bag: a clear error from the strict reader, and its prefix still replays."""
    import shutil

    from sensor_msgs.msg import PointCloud2

    src = os.path.join(os.path.dirname(__file__), '..', 'bags', 'ch7_sample')
    dst = tmp_path / 'cut'
    shutil.copytree(src, dst)
    mcap_file = next(dst.glob('*.mcap'))
    data = mcap_file.read_bytes()
    mcap_file.write_bytes(data[:len(data) // 2])
    with pytest.raises(bag.BagError, match=mcap_file.name):
        list(bag.BagReader(dst).messages())
    prefix = list(bag.BagReader(dst, on_error='stop').messages())
    assert 0 < len(prefix)
    topic = '/robot1/estimate'
    want = [m for m in prefix if m.topic == topic]
    assert want, 'the prefix should hold some estimates'
    got = Collector()
    listener = graph('cut_listener')
    listener.create_subscription(PointCloud2, topic.lstrip('/'), got, RELIABLE)
    player = Player(graph('cut_player'), bag.BagReader(dst, on_error='stop'), rate=20.0,
                    topics=[topic], wait_for_subscribers_s=10)
    assert player.play() == len(want)
    wait_for(lambda: len(got) == len(want), 10, 'the prefix estimates')

    def key(msg):
        return msg.header.stamp.sec, msg.header.stamp.nanosec, bytes(msg.data)

    assert [key(m) for _, m in got.items] == [
        key(deserialize_message(m.data, PointCloud2)) for m in want]
