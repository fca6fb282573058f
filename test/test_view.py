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
``infopath view``: a real WebSocket client against the live-graph and the bag server.

The client speaks the ``foxglove.sdk.v1`` subprotocol itself (python ``websockets``): JSON
``serverInfo`` / ``advertise`` / ``subscribe`` ... text messages, binary message data (opcode
1: subscription id, log time, payload), time (2) and playback state (5), and the playback
control request (client opcode 3). Every server listens on 127.0.0.1, port 0; DDS stays on
loopback (conftest.py). Waits have deadlines, never fixed sleeps, except where a test asserts
that nothing arrives for a while.
"""

import json
import os
from pathlib import Path
import re
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time

from _fixtures import ros_graph  # noqa: F401  (the graph fixture)
from geometry_msgs.msg import PoseStamped
from infopath_ros.bag import mcap_io as bag
from infopath_ros.cli import main as cli
from infopath_ros.graph import launch, view
import pytest
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, Int32, String
from websockets.sync.client import connect

ROOT = Path(__file__).resolve().parents[1]
RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
STATUS = {0: 'playing', 1: 'paused', 2: 'buffering', 3: 'ended'}


class Client:
    """A minimal ``foxglove.sdk.v1`` client that keeps everything it receives."""

    def __init__(self, port):
        self._connection = connect(f'ws://127.0.0.1:{port}', subprotocols=[view.SUBPROTOCOL],
                                   open_timeout=10)
        self.ws = self._connection.__enter__()
        self.info = None
        self.channels = {}      # topic -> advertised channel
        self.data = []          # (subscription id, log time, payload)
        self.arrivals = []      # monotonic time of each entry of data
        self.times = []
        self.states = []        # dicts: status, time, speed, did_seek, request_id
        self.graph = []
        self.sub_topic = {}
        self._next_sub = 1

    def _take(self, timeout_s):
        try:
            m = self.ws.recv(timeout=timeout_s)
        except TimeoutError:
            return
        if isinstance(m, str):
            msg = json.loads(m)
            if msg['op'] == 'serverInfo':
                self.info = msg
            elif msg['op'] == 'advertise':
                for ch in msg['channels']:
                    self.channels[ch['topic']] = ch
            elif msg['op'] == 'connectionGraphUpdate':
                self.graph.append(msg)
            return
        op = m[0]
        if op == 1:
            sub, log_time = struct.unpack_from('<IQ', m, 1)
            self.data.append((sub, log_time, bytes(m[13:])))
            self.arrivals.append(time.monotonic())
        elif op == 2:
            self.times.append(struct.unpack_from('<Q', m, 1)[0])
        elif op == 5:
            status, t, speed, did_seek, n = struct.unpack_from('<BQfBI', m, 1)
            rid = m[19:19 + n].decode()
            self.states.append({'status': STATUS[status], 'time': t, 'speed': speed,
                                'did_seek': bool(did_seek), 'request_id': rid})

    def pump(self, predicate, timeout_s, what, context=None):
        """Receive until ``predicate()`` is true; fail after ``timeout_s``.

        ``context``, a callable, adds what it returns (say, a launch's output) to the failure.
        """
        deadline = time.monotonic() + timeout_s
        while not predicate():
            left = deadline - time.monotonic()
            if left <= 0:
                extra = '\n' + context() if context is not None else ''
                pytest.fail(f'timed out after {timeout_s} s waiting for {what}{extra}')
            self._take(min(left, 0.2))

    def drain(self, duration_s):
        """Receive for ``duration_s`` seconds."""
        deadline = time.monotonic() + duration_s
        while time.monotonic() < deadline:
            self._take(max(0.0, deadline - time.monotonic()))

    def subscribe(self, *topics):
        subs = []
        for t in topics:
            sid = self._next_sub
            self._next_sub += 1
            self.sub_topic[sid] = t
            subs.append({'id': sid, 'channelId': self.channels[t]['id']})
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))

    def messages(self, topic):
        """(log time, payload) received on ``topic``."""
        return [(t, d) for s, t, d in self.data if self.sub_topic[s] == topic]

    def control(self, command, *, speed=1.0, seek_ns=None, request_id='r'):
        rid = request_id.encode()
        self.ws.send(bytes([3, {'play': 0, 'pause': 1}[command]])
                     + struct.pack('<fBQI', speed, seek_ns is not None, seek_ns or 0, len(rid))
                     + rid)

    def close(self):
        self._connection.__exit__(None, None, None)


@pytest.fixture
def closing():
    """Close what a test registers (views, clients) at its end, last first."""
    things = []
    yield things.append
    for thing in reversed(things):
        thing.close()


def _talker(node, period_s=0.02):
    """Publish String on /chatter and PoseStamped on /pose; return the sent serialized bytes."""
    chatter = node.create_publisher(String, 'chatter', RELIABLE)
    pose = node.create_publisher(PoseStamped, 'pose', RELIABLE)
    sent = {'/chatter': {}, '/pose': {}}
    count = [0]

    def tick():
        i = count[0]
        count[0] += 1
        s = String(data=f'hello {i}')
        p = PoseStamped()
        p.header.frame_id = 'map'
        p.pose.position.x = float(i)
        p.pose.orientation.w = 1.0
        chatter.publish(s)
        pose.publish(p)
        sent['/chatter'][serialize_message(s)] = s
        sent['/pose'][serialize_message(p)] = p

    node.create_timer(period_s, tick)
    return sent


# ---------------------------------------------------------------------------------------------
# Live graph
# ---------------------------------------------------------------------------------------------

def test_live_graph_forwards_the_raw_cdr_with_ros2msg_schemas(graph, closing):
    talker = graph('talker')
    sent = _talker(talker)
    viewer = graph('infopath_view')
    assert not view.graph_uses_sim_time(viewer, 0.3)
    t_start = time.time_ns()
    v = view.GraphView(viewer, port=0, discovery_period_s=0.1)
    closing(v)
    c = Client(v.port)
    closing(c)
    c.pump(lambda: {'/chatter', '/pose'} <= set(c.channels), 15, 'the two channels')
    assert 'time' not in c.info['capabilities']          # system time: no Time capability
    assert 'connectionGraph' in c.info['capabilities']
    for topic, type_name in (('/chatter', 'std_msgs/msg/String'),
                             ('/pose', 'geometry_msgs/msg/PoseStamped')):
        ch = c.channels[topic]
        assert (ch['encoding'], ch['schemaEncoding'], ch['schemaName']) == \
            ('cdr', 'ros2msg', type_name)
        assert ch['schema'] == bag.message_definition(type_name)
    assert 'MSG: std_msgs/Header' in c.channels['/pose']['schema']
    c.subscribe('/chatter', '/pose')
    c.pump(lambda: len(c.messages('/chatter')) >= 10 and len(c.messages('/pose')) >= 10, 15,
           'ten messages per topic')
    for topic, cls in (('/chatter', String), ('/pose', PoseStamped)):
        for log_time, payload in c.messages(topic):
            # The very bytes published (no re-encoding), and they decode to what was sent.
            assert payload in sent[topic], f'{topic}: bytes that were never published'
            assert deserialize_message(payload, cls) == sent[topic][payload]
            assert t_start <= log_time <= time.time_ns()   # receive time, system clock
    xs = [deserialize_message(d, PoseStamped).pose.position.x for _t, d in c.messages('/pose')]
    assert xs == sorted(xs) and len(set(xs)) == len(xs)


def test_live_graph_gives_latched_messages_to_late_clients(graph, closing):
    pub_node = graph('config_talker')
    pub = pub_node.create_publisher(Int32, 'config', LATCHED)
    pub.publish(Int32(data=41))
    pub.publish(Int32(data=42))
    v = view.GraphView(graph('infopath_view'), port=0, discovery_period_s=0.1)
    closing(v)
    deadline = time.monotonic() + 15
    while '/config' not in v.topics:
        assert time.monotonic() < deadline, 'the view did not find /config'
        time.sleep(0.02)
    for _ in range(2):                   # a second client, later still, gets it too
        c = Client(v.port)
        closing(c)
        c.pump(lambda: '/config' in c.channels, 10, '/config advertised')
        c.subscribe('/config')
        c.pump(lambda: c.messages('/config'), 10, 'the latched message')
        (_t, payload), = c.messages('/config')
        assert deserialize_message(payload, Int32).data == 42


def test_live_graph_publishes_the_connection_graph(graph, closing):
    talker = graph('talker')
    _talker(talker, period_s=0.1)
    listener = graph('listener')
    listener.create_subscription(String, 'chatter', lambda _m: None, RELIABLE)
    v = view.GraphView(graph('infopath_view'), port=0, discovery_period_s=0.1)
    closing(v)
    c = Client(v.port)
    closing(c)
    c.pump(lambda: c.info is not None, 10, 'serverInfo')
    c.ws.send(json.dumps({'op': 'subscribeConnectionGraph'}))

    def edges():
        pubs, subs = {}, {}
        for u in c.graph:
            for t in u.get('publishedTopics', []):
                pubs[t['name']] = set(t['publisherIds'])
            for t in u.get('subscribedTopics', []):
                subs[t['name']] = set(t['subscriberIds'])
        return pubs, subs

    c.pump(lambda: '/talker' in edges()[0].get('/chatter', set())
           and '/listener' in edges()[1].get('/chatter', set()), 15,
           'the talker and the listener in the connection graph')
    pubs, subs = edges()
    assert '/talker' in pubs['/pose']
    assert not any('/infopath_view' in ids for ids in list(pubs.values()) + list(subs.values()))


def test_live_graph_on_simulated_time_stamps_and_broadcasts_clock_time(graph, closing):
    clock_node = graph('clock')
    clock_pub = clock_node.create_publisher(Clock, '/clock', 10)
    t0_ns = 1000 * 10**9
    ticks = [0]

    def tick():
        ticks[0] += 1
        ns = t0_ns + ticks[0] * 10_000_000            # 10 ms of simulated time per tick
        clock_pub.publish(Clock(clock=rclpy.time.Time(nanoseconds=ns).to_msg()))

    clock_node.create_timer(0.01, tick)
    _talker(graph('talker'))
    viewer = graph('infopath_view')
    assert view.graph_uses_sim_time(viewer, 10)
    v = view.GraphView(viewer, port=0, sim_time=True, discovery_period_s=0.1)
    closing(v)
    c = Client(v.port)
    closing(c)
    c.pump(lambda: '/chatter' in c.channels and '/clock' in c.channels, 15, 'the channels')
    assert 'time' in c.info['capabilities']
    c.subscribe('/chatter')
    c.pump(lambda: len(c.messages('/chatter')) >= 10 and len(c.times) >= 3, 15,
           'messages and time updates')
    t_max = t0_ns + (ticks[0] + 1) * 10_000_000
    assert all(t0_ns < t <= t_max for t in c.times)
    assert c.times == sorted(c.times)
    stamps = [t for t, _d in c.messages('/chatter')]
    # The newest /clock time when the message arrived (0 only before the first /clock).
    assert all(t0_ns < t <= t_max for t in stamps if t)
    assert sum(1 for t in stamps if t) >= 5


# ---------------------------------------------------------------------------------------------
# Bag
# ---------------------------------------------------------------------------------------------

T0 = 1_700_000_000 * 10**9
STEP = 20_000_000          # 20 ms between messages


@pytest.fixture
def small_bag(tmp_path):
    """Write a bag with this repo's writer: 30 String + 30 PoseStamped, a latched Int32."""
    written = {'/chatter': [], '/pose': [], '/config': []}
    latched = [{'history': 'keep_last', 'depth': 1, 'reliability': 'reliable',
                'durability': 'transient_local'}]
    with bag.BagWriter(tmp_path / 'small') as w:
        w.add_topic('/chatter', 'std_msgs/msg/String')
        w.add_topic('/pose', 'geometry_msgs/msg/PoseStamped')
        w.add_topic('/config', 'std_msgs/msg/Int32', qos=latched)
        data = serialize_message(Int32(data=7))
        w.write('/config', data, T0)
        written['/config'].append((T0, data))
        for i in range(30):
            t = T0 + (i + 1) * STEP
            s = serialize_message(String(data=f'bag {i}'))
            p = PoseStamped()
            p.pose.position.y = float(i)
            p = serialize_message(p)
            w.write('/chatter', s, t)
            w.write('/pose', p, t + STEP // 2)
            written['/chatter'].append((t, s))
            written['/pose'].append((t + STEP // 2, p))
    return tmp_path / 'small', written


def test_bag_view_serves_the_stored_bytes_at_their_log_times(small_bag, closing):
    path, written = small_bag
    v = view.BagView(path, port=0, rate=4.0)
    closing(v)
    assert (v.start_ns, v.end_ns) == (T0, T0 + 30 * STEP + STEP // 2)
    c = Client(v.port)
    closing(c)
    c.pump(lambda: len(c.channels) == 3, 10, 'three channels')
    assert {'time', 'playbackControl'} <= set(c.info['capabilities'])
    start = c.info['dataStartTime']
    assert start['sec'] * 10**9 + start['nsec'] == T0
    assert c.channels['/pose']['schema'] == bag.BagReader(path).definitions[
        'geometry_msgs/msg/PoseStamped']
    c.subscribe('/chatter', '/pose', '/config')
    # The server queues playback states apart from data: the end may overtake the last data.
    c.pump(lambda: any(s['status'] == 'ended' for s in c.states)
           and len(c.data) >= 61, 20, 'the end of the bag')
    c.drain(0.2)
    for topic in written:
        assert c.messages(topic) == written[topic], topic
    strings = [deserialize_message(d, String).data for _t, d in c.messages('/chatter')]
    assert strings == [f'bag {i}' for i in range(30)]
    times = [t for _s, t, _d in c.data]
    assert times == sorted(times)
    assert c.times and c.times == sorted(c.times) and T0 <= c.times[0] <= c.times[-1] <= v.end_ns
    assert c.states[-1]['time'] == v.end_ns
    # 0.61 s of bag at 4x: 0.15 s of wall time. Paced (not all at once), and faster than 1x;
    # the bounds are wide for two shared cores.
    span = c.arrivals[-1] - c.arrivals[0]
    assert 0.08 < span < 0.45, span


def test_bag_view_obeys_pause_seek_and_speed(small_bag, closing):
    path, written = small_bag
    v = view.BagView(path, port=0, paused=True)
    closing(v)
    c = Client(v.port)
    closing(c)
    c.pump(lambda: len(c.channels) == 3, 10, 'three channels')
    c.subscribe('/chatter', '/pose', '/config')
    c.drain(0.5)
    assert c.data == [], '--paused: nothing may play before the client says play'

    c.control('play', speed=2.0, request_id='go')
    c.pump(lambda: len(c.messages('/chatter')) >= 5, 10, 'playback after play')
    go = [s for s in c.states if s['request_id'] == 'go']
    assert go and go[0]['status'] == 'playing' and go[0]['speed'] == pytest.approx(2.0)

    c.control('pause', speed=2.0, request_id='stop')
    c.pump(lambda: any(s['request_id'] == 'stop' for s in c.states), 10, 'the pause reply')
    assert [s for s in c.states if s['request_id'] == 'stop'][0]['status'] == 'paused'
    c.drain(0.2)          # data sent before the pause may come after its (control) reply
    n = len(c.data)
    c.drain(0.4)
    assert len(c.data) == n, 'messages kept coming while paused'

    # Seek to the middle and play: the latched /config first (it is from before the target),
    # then every message from the target on, in order.
    target = written['/chatter'][20][0]
    del c.data[:]
    c.control('play', speed=8.0, seek_ns=target, request_id='seek')
    c.pump(lambda: any(s['status'] == 'ended' for s in c.states)
           and len(c.data) >= 1 + 10 + 10, 20, 'the end after the seek')
    c.drain(0.2)
    reply = [s for s in c.states if s['request_id'] == 'seek'][0]
    assert reply['did_seek'] and reply['time'] == target and reply['status'] == 'playing'
    assert c.messages('/config') == written['/config']
    assert c.messages('/chatter') == written['/chatter'][20:]
    assert c.messages('/pose') == [m for m in written['/pose'] if m[0] >= target]
    assert c.sub_topic[c.data[0][0]] == '/config'


def test_bag_view_loops(small_bag, closing):
    path, written = small_bag
    v = view.BagView(path, port=0, rate=10.0, loop=True)
    closing(v)
    c = Client(v.port)
    closing(c)
    c.pump(lambda: len(c.channels) == 3, 10, 'three channels')
    c.subscribe('/chatter')
    c.pump(lambda: len(c.messages('/chatter')) >= 65, 20, 'more than two passes')
    got = c.messages('/chatter')
    assert got[:60] == written['/chatter'] * 2
    assert any(s['did_seek'] and s['time'] == T0 for s in c.states)
    assert not any(s['status'] == 'ended' for s in c.states)


def test_view_refuses_a_port_in_use_and_a_missing_bag(small_bag, closing, tmp_path):
    path, _written = small_bag
    v = view.BagView(path, port=0)
    closing(v)
    with pytest.raises(view.ViewError, match='cannot serve on 127.0.0.1'):
        view.BagView(path, port=v.port)
    with pytest.raises(view.ViewError, match='no such bag'):
        view.BagView(tmp_path / 'nothing', port=0)
    assert cli.main(['view', str(tmp_path / 'nothing'), '--port', '0']) == 1


def test_command_line_and_launcher_options():
    args = cli.build_parser().parse_args(['view', 'b', '--port', '0', '--rate', '2'])
    assert (args.bag, args.port, args.host, args.rate) == ('b', 0, '127.0.0.1', 2.0)
    assert args.func is view.run
    parser = launch.build_parser()
    assert parser.parse_args(['s.yaml', '--view']).view == view.DEFAULT_PORT
    assert parser.parse_args(['s.yaml', '--view', '0']).view == 0
    assert parser.parse_args(['s.yaml']).view is None
    args = parser.parse_args(['s.yaml', '--view', '9000', '--sim-time', '0.5'])
    (proc,) = view.launch_view_hook(args, [], '/tmp')
    assert proc.argv[-6:] == ['--port', '9000', '--host', '127.0.0.1', '--time', 'sim']
    assert not proc.ends_run


# ---------------------------------------------------------------------------------------------
# The ch7 graph through infopath launch --view
# ---------------------------------------------------------------------------------------------

def _layout_topics():
    layout = json.loads((ROOT / 'config' / 'foxglove_layout.json').read_text())
    topics = set()
    for pid, cfg in layout['configById'].items():
        if pid.startswith('3D!'):
            topics |= set(cfg['topics'])
        elif pid.startswith('Plot!'):
            topics |= {p['value'].split('.')[0] for p in cfg['paths']}
        elif pid.startswith('RawMessages!'):
            topics.add(cfg['topicPath'])
    return topics


def test_launch_with_view_serves_the_ch7_graph_and_the_layouts_topics(tmp_path):
    cmd = [sys.executable, '-m', 'infopath_ros.graph.launch', 'config/ch7_hardware.yaml',
           '--sim-time', '0.2', '--duration', '30', '--view', '0',
           '--out', str(tmp_path / 'run'), '--timeout', '120']
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=dict(os.environ, PYTHONUNBUFFERED='1'))
    lines = []
    port = []

    def read():
        for line in proc.stdout:
            lines.append(line)
            m = re.search(r'\[view\] infopath view: .* on ws://127\.0\.0\.1:(\d+) ', line)
            if m:
                port.append(int(m.group(1)))

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 60
        while not port:
            assert proc.poll() is None, ''.join(lines[-60:])
            assert time.monotonic() < deadline, 'no view URL:\n' + ''.join(lines[-60:])
            time.sleep(0.05)
        c = Client(port[0])
        wanted = _layout_topics()
        assert {'/markers', '/margins', '/margin_true', '/diagnostics'} <= wanted
        said = lambda: ''.join(lines[-60:])  # noqa: E731
        c.pump(lambda: wanted <= set(c.channels), 60, f'the layout topics {sorted(wanted)}', said)
        assert 'time' in c.info['capabilities']        # the graph runs on --sim-time
        assert c.channels['/markers']['schemaName'] == 'visualization_msgs/msg/MarkerArray'
        c.subscribe('/margins')
        c.pump(lambda: c.messages('/margins'), 60, 'a /margins message', said)
        msg = deserialize_message(c.messages('/margins')[0][1], Float64MultiArray)
        assert len(msg.data) == 2                      # S_hat of the two robots
        c.close()
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=60)
        reader.join(timeout=5)
    assert rc == 0, ''.join(lines[-80:])


# ---------------------------------------------------------------------------------------------
# Foxglove's own client (@foxglove/ws-protocol under Node, decoding with its CDR reader)
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope='module')
def foxglove_client(tmp_path_factory):
    """Install the Node client of test/ (npm ci from its lock file) in a folder of its own."""
    node, npm = shutil.which('node'), shutil.which('npm')
    assert node and npm, 'Node.js and npm are needed for the Foxglove client test'
    folder = tmp_path_factory.mktemp('foxglove_client')
    for name in ('package.json', 'package-lock.json', 'subscribe.js'):
        shutil.copy(ROOT / 'test' / 'foxglove_client' / name, folder / name)
    done = subprocess.run([npm, 'ci', '--no-audit', '--no-fund'], cwd=folder,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    return node, folder


def _foxglove_subscribe(client, port, topics, count, timeout_s=60):
    """Start the Node client; return it (call _foxglove_lines on it)."""
    node, folder = client
    return subprocess.Popen([node, 'subscribe.js', f'ws://127.0.0.1:{port}', ','.join(topics),
                             str(count), str(timeout_s)], cwd=folder, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _foxglove_lines(proc, timeout_s=90):
    out, err = proc.communicate(timeout=timeout_s)
    assert proc.returncode == 0, f'node client exit {proc.returncode}: {err}\n{out[-2000:]}'
    lines = [json.loads(line) for line in out.splitlines() if line.strip()]
    advertised = {d['advertised']: d for d in lines if 'advertised' in d}
    messages = [d for d in lines if 'topic' in d]
    return advertised, messages


def test_foxglove_ws_protocol_client_decodes_the_live_graph(graph, closing, foxglove_client):
    """Foxglove's client subscribes to a live graph; its CDR reader decodes what was sent."""
    talker = graph('talker')
    sent = _talker(talker)
    v = view.GraphView(graph('infopath_view'), port=0, discovery_period_s=0.1)
    closing(v)
    advertised, messages = _foxglove_lines(
        _foxglove_subscribe(foxglove_client, v.port, ['/chatter', '/pose'], 10))
    for topic, type_name in (('/chatter', 'std_msgs/msg/String'),
                             ('/pose', 'geometry_msgs/msg/PoseStamped')):
        assert (advertised[topic]['encoding'], advertised[topic]['schemaEncoding'],
                advertised[topic]['schemaName']) == ('cdr', 'ros2msg', type_name)
    strings = {m.data for m in sent['/chatter'].values()}
    xs = {m.pose.position.x for m in sent['/pose'].values()}
    got = {'/chatter': [], '/pose': []}
    for m in messages:
        got[m['topic']].append(m['message'])
    assert len(got['/chatter']) >= 10 and len(got['/pose']) >= 10
    assert all(msg['data'] in strings for msg in got['/chatter'])
    for msg in got['/pose']:
        assert msg['header']['frame_id'] == 'map' and msg['pose']['position']['x'] in xs
        assert msg['pose']['orientation']['w'] == 1.0
    seen = [msg['pose']['position']['x'] for msg in got['/pose']]
    assert seen == sorted(seen) and len(set(seen)) == len(seen)


def test_foxglove_ws_protocol_client_decodes_a_bag(small_bag, closing, foxglove_client):
    """Foxglove's client plays a bag through infopath view: every message, in order, decoded."""
    path, written = small_bag
    v = view.BagView(path, port=0, rate=4.0)
    closing(v)
    advertised, messages = _foxglove_lines(
        _foxglove_subscribe(foxglove_client, v.port, ['/chatter', '/pose'], 30))
    assert set(advertised) == {'/chatter', '/pose'}
    chatter = [m for m in messages if m['topic'] == '/chatter']
    pose = [m for m in messages if m['topic'] == '/pose']
    assert [m['message']['data'] for m in chatter] == [f'bag {i}' for i in range(30)]
    assert [m['message']['pose']['position']['y'] for m in pose] == [float(i) for i in range(30)]
    # Each message keeps its log time from the bag.
    assert [int(m['timestamp']) for m in chatter] == [t for t, _ in written['/chatter']]
