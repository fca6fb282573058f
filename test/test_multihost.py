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
The team across machines: every host in a network namespace of its own.

The fixture builds a private test network on this machine: one "switch" namespace with a
Linux bridge and one namespace per host (``team``, ``robot1``, ``robot2``), each with a
veth pair whose other end is a port of the bridge, in a /24 of 10.200-249.x.0 that
no route of the root namespace covers. Both ends of every veth pair live in test
namespaces: the root namespace is never touched, and nothing leaves the bridge. Every
host runs its own launcher (``ip netns exec HOST ... python -m infopath_ros.graph.launch ...
--only GROUP --discovery-range subnet``), as on a companion computer.

DDS (Fast DDS 2.14 of ``rmw_fastrtps_cpp``, the PyPI build of Jazzy):
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` is Fast DDS's default simple discovery, multicast
239.255.0.1 on every interface; the host namespaces need no multicast route for it (seen
here). ``LOCALHOST`` alone does not reach the other hosts (seen with a talker and a
listener, and with the graph: the team's clock waited out its 60 s barrier for every robot
node); ``LOCALHOST`` with ``ROS_STATIC_PEERS="10.x.y.1;10.x.y.11;..."`` (unicast discovery,
for networks without multicast) does: the ``static_peers`` case of
:func:`test_consensus_and_lock_step_across_hosts` (``SUBNET`` with static peers works too,
seen with the talker and listener).
Shared memory is no shortcut between the namespaces: with the link of one host down no
sample reaches it (:func:`test_a_cut_link_holds_the_team_and_heals` checks this on the
graph, and the interface counters show the traffic on the veth links).
"""

import contextlib
import ipaddress
import itertools
import json
import os
import signal
import subprocess
import sys
import threading
import time

from _fixtures import set_args
from infopath_ros.core.scenario import load_scenario
from infopath_ros.nodes.collision_arbiter_node import PARAMS as ARBITER_PARAMS
from infopath_ros.sim.runner import run as run_sim
import pytest
from test_graph import _check_distributed, compare, DISTRIBUTED

#: The central arbiter's look-ahead in a launched graph.
LOOK_AHEAD = next(p.default for p in ARBITER_PARAMS if p.name == 'look_ahead')


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HOSTS = ('team', 'robot1', 'robot2')
HOST_NO = {'team': 1, 'robot1': 11, 'robot2': 12}
_RUNS = itertools.count(1)


def _ip(*args, check=True):
    return subprocess.run(['ip', *args], capture_output=True, text=True, check=check,
                          timeout=20)


def _free_subnet():
    """Return a /24 of 10.200.0.0-10.249.255.0 that no root-namespace route or address covers."""
    used = []
    for cmd in (('-4', 'route', 'show', 'table', 'all'), ('-4', 'addr', 'show')):
        for word in _ip(*cmd).stdout.split():
            try:
                used.append(ipaddress.ip_network(word, strict=False))
            except ValueError:
                pass
    used = [u for u in used if u.prefixlen > 0]
    start = os.getpid()
    for i in range(50 * 256):
        n = (start + i) % (50 * 256)
        net = ipaddress.ip_network(f'10.{200 + n // 256}.{n % 256}.0/24')
        if not any(net.overlaps(u) for u in used):
            return net
    raise RuntimeError('no free 10.200-249.x.0/24 for the test network')


class Network:
    """
    The test network: a bridge namespace and one namespace per host.

    Attributes
    ----------
    ns : dict
        Namespace name of every host.
    addr : dict
        IPv4 address of every host (on its ``eth0``).

    """

    def __init__(self, tag):
        self.switch = f'ipsw{tag}'
        self.ns = {h: f'ip{h}{tag}' for h in HOSTS}
        self.net = _free_subnet()
        self.addr = {h: str(self.net.network_address + HOST_NO[h]) for h in HOSTS}
        self.made = []

    def up(self):
        """Create the namespaces, the bridge and the links (see the module docstring)."""
        _ip('netns', 'add', self.switch)
        self.made.append(self.switch)
        sw = ('-n', self.switch)
        _ip(*sw, 'link', 'set', 'lo', 'up')
        _ip(*sw, 'link', 'add', 'br0', 'type', 'bridge')
        # No IGMP querier on this bridge: flood multicast rather than snoop it.
        _ip(*sw, 'link', 'set', 'br0', 'type', 'bridge', 'mcast_snooping', '0')
        _ip(*sw, 'link', 'set', 'br0', 'up')
        for h in HOSTS:
            ns = self.ns[h]
            _ip('netns', 'add', ns)
            self.made.append(ns)
            # Created inside the switch namespace, the host end moved straight into the
            # host's: neither end ever appears in the root namespace.
            _ip(*sw, 'link', 'add', f'p-{h}', 'type', 'veth', 'peer', 'name', 'eth0',
                'netns', ns)
            _ip(*sw, 'link', 'set', f'p-{h}', 'master', 'br0')
            _ip(*sw, 'link', 'set', f'p-{h}', 'up')
            _ip('-n', ns, 'link', 'set', 'lo', 'up')
            _ip('-n', ns, 'addr', 'add', f'{self.addr[h]}/{self.net.prefixlen}', 'dev', 'eth0')
            _ip('-n', ns, 'link', 'set', 'eth0', 'up')

    def down(self):
        """Stop what still runs in the namespaces (started by this test), delete them."""
        for ns in reversed(self.made):
            res = _ip('netns', 'pids', ns, check=False)
            for pid in res.stdout.split():
                try:
                    os.kill(int(pid), signal.SIGKILL)
                except (ProcessLookupError, ValueError):
                    pass
            _ip('netns', 'del', ns, check=False)
        self.made = []

    def counters(self, host):
        """Return ``(rx_bytes, tx_bytes)`` of a host's ``eth0`` (its side of the link)."""
        res = subprocess.run(
            ['ip', 'netns', 'exec', self.ns[host], 'cat',
             '/sys/class/net/eth0/statistics/rx_bytes',
             '/sys/class/net/eth0/statistics/tx_bytes'],
            capture_output=True, text=True, check=True, timeout=20)
        rx, tx = res.stdout.split()
        return int(rx), int(tx)

    def link(self, host, state):
        """Set a host's ``eth0`` ``up`` or ``down`` (pull or plug its cable)."""
        _ip('-n', self.ns[host], 'link', 'set', 'eth0', state)

    def popen(self, host, argv, *, env=(), log=None):
        """
        Start ``argv`` in a host's namespace, in this test's ROS domain (+ ``env``).

        Its output goes to the file ``log``, or without one to a pipe.
        """
        base = dict(os.environ, PYTHONPATH=ROOT, PYTHONUNBUFFERED='1')
        # Inside the test's namespaces DDS discovers over the private bridge (SUBNET); the
        # launchers set it for their nodes from --discovery-range.
        cmd = ['ip', 'netns', 'exec', self.ns[host], 'env',
               f'ROS_DOMAIN_ID={base["ROS_DOMAIN_ID"]}', 'ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET',
               *[f'{k}={v}' for k, v in dict(env).items()], *argv]
        if log is None:
            return subprocess.Popen(cmd, cwd=ROOT, env=base, stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, text=True)
        with open(log, 'w') as f:
            return subprocess.Popen(cmd, cwd=ROOT, env=base, stdout=f, stderr=subprocess.STDOUT)


def _root_links():
    return sorted(line.split(':')[1].strip() for line in _ip('-o', 'link').stdout.splitlines())


@contextlib.contextmanager
def private_network():
    """
    Build a :class:`Network` (names from the pid and a counter), yield it, delete it.

    Skips when ``ip netns add`` is not permitted here (the reason in the message). The
    network is deleted also when building it fails half-way, and it must leave the root
    namespace's interfaces as they were.
    """
    network = Network(f'{os.getpid()}x{next(_RUNS)}')
    probe = subprocess.run(['ip', 'netns', 'add', network.switch], capture_output=True,
                           text=True, timeout=20)
    if probe.returncode != 0:
        err = probe.stderr.strip()
        if 'not permitted' in err or 'Permission denied' in err:
            pytest.skip(f'ip netns add is not permitted here: {err}')
        pytest.fail(f'ip netns add {network.switch}: {err}')
    subprocess.run(['ip', 'netns', 'del', network.switch], capture_output=True, timeout=20)
    root = _root_links()
    try:
        network.up()
        assert _root_links() == root
        yield network
    finally:
        network.down()


@pytest.fixture
def net():
    """Yield a fresh :func:`private_network`."""
    with private_network() as network:
        yield network


def _namespaces():
    return {line.split()[0] for line in _ip('netns', 'list').stdout.splitlines() if line}


def test_the_network_is_private_and_removed_also_after_a_failure(monkeypatch):
    with private_network() as network:
        names = {network.switch, *network.ns.values()}
        assert names <= _namespaces()
        # Every host reaches the others over the bridge (a UDP datagram, host to host).
        code = ('import socket, sys; s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); '
                's.bind((sys.argv[1], 0)); s.settimeout(5); print(s.getsockname()[1], '
                'flush=True); print(s.recvfrom(100)[0].decode())')
        rx = network.popen('robot2', [sys.executable, '-c', code, network.addr['robot2']])
        port = int(rx.stdout.readline())
        send = ('import socket, sys; socket.socket(socket.AF_INET, socket.SOCK_DGRAM).sendto('
                'b"hello", (sys.argv[1], int(sys.argv[2])))')
        subprocess.run(['ip', 'netns', 'exec', network.ns['robot1'], sys.executable, '-c',
                        send, network.addr['robot2'], str(port)], check=True, timeout=20)
        assert rx.communicate(timeout=10)[0].strip() == 'hello'
    assert not names & _namespaces()
    # A failure half-way through building it (robot2's address) removes what was made.
    real, mine = _ip, f'{os.getpid()}x'
    made = []

    def failing(*args, **kwargs):
        if 'addr' in args and any(a.startswith('iprobot2') for a in args):
            made.extend(n for n in _namespaces() if mine in n)
            raise subprocess.CalledProcessError(2, ['ip', *args])
        return real(*args, **kwargs)

    monkeypatch.setattr(sys.modules[__name__], '_ip', failing)
    with pytest.raises(subprocess.CalledProcessError):
        with private_network():
            pass
    assert len(made) == 4
    assert not [n for n in _namespaces() if mine in n]


def launchers(net, scenario, opts, out, *, timeout, discovery='subnet', env=()):
    """Start one launcher per host (team last); return ``{host: (Popen, output file)}``."""
    base = [sys.executable, '-m', 'infopath_ros.graph.launch', scenario, *opts,
            '--discovery-range', discovery, '--timeout', str(timeout)]
    out.mkdir(parents=True, exist_ok=True)
    procs = {}
    for h in ('robot1', 'robot2', 'team'):
        log = out / f'{h}.out'
        procs[h] = (net.popen(h, base + ['--only', h, '--out', str(out / h)], env=env,
                              log=log), log)
    return procs


def stop(procs):
    """
    SIGINT to every launcher still running, then wait (SIGKILL after 30 s).

    A launcher that has not stopped after 30 s is first sent SIGUSR1, which makes it
    print every thread's stack into its log (``faulthandler``): where it hung shows in
    the failure's output (robot1's launcher once did not stop in a CI run; not seen since).
    """
    for p, _ in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p, _ in procs.values():
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGUSR1)
            time.sleep(1.0)
            p.kill()
            p.wait()


def finish(procs, *, timeout):
    """Wait for the team's launcher, stop the robots'; return their exit codes and outputs."""
    try:
        procs['team'][0].wait(timeout=timeout)
    finally:
        stop(procs)
    return ({h: p.returncode for h, (p, _) in procs.items()},
            {h: log.read_text() for h, (_, log) in procs.items()})


@pytest.mark.parametrize('discovery', ['subnet', 'static_peers'])
def test_consensus_and_lock_step_across_hosts(net, tmp_path, discovery):
    """
    ch. 4.6.1 (reduced) on 3 hosts: the numbers of the in-process simulator.

    ``subnet``: multicast discovery on the bridge. ``static_peers``: ``--discovery-range
    localhost`` (the default) and ``ROS_STATIC_PEERS`` naming every host, which is unicast
    discovery of the peers, for networks that drop multicast.
    """
    sets = {'phases.shaping_steps': 10, 'quadrature.resolution': 48}
    opts = ['--no-markers', '--sim-time', '2.0', *set_args(sets)]
    before = {h: net.counters(h) for h in HOSTS}
    if discovery == 'subnet':
        procs = launchers(net, 'config/ch4_6_1_wn_case1.yaml', opts, tmp_path, timeout=150)
    else:
        peers = ';'.join(net.addr[h] for h in HOSTS)
        procs = launchers(net, 'config/ch4_6_1_wn_case1.yaml', opts, tmp_path, timeout=150,
                          discovery='localhost', env={'ROS_STATIC_PEERS': peers})
    codes, outs = finish(procs, timeout=180)
    assert codes['team'] == 0, outs['team'][-3000:]
    for h in ('robot1', 'robot2'):
        assert codes[h] == 0, outs[h][-2000:]
        assert 'SIGINT: stopped the graph' in outs[h]
    summary = json.loads((tmp_path / 'team' / 'summary.json').read_text())
    sc = load_scenario(os.path.join(ROOT, 'config/ch4_6_1_wn_case1.yaml'), overrides=sets)
    compare(summary, run_sim(sc, None, quiet=True, figures=False), persistent=False)
    # The traffic crossed the links. Each robot sends its estimate (m doubles) to the other
    # at every step, so every robot's link carried at least that much each way; the
    # team's carried every robot's pose (7 doubles) in and its mocap pose out.
    steps, m = summary['final_step'], len(summary['robots'][0]['a_hat'])
    for h in HOSTS:
        least = steps * (2 * 7 * 8 if h == 'team' else m * 8)
        rx, tx = (a - b for a, b in zip(net.counters(h), before[h]))
        assert rx > least and tx > least, (h, rx, tx, least)


# Prints "<monotonic s> <robot> <step>" for every robot's progress message it receives
# (CLOCK_MONOTONIC is the same in every network namespace: the test's times compare).
MONITOR = """
import sys, time
import rclpy
from sensor_msgs.msg import PointCloud2
from infopath_ros.ros.qos import STATE
dt = float(sys.argv[1])
rclpy.init()
node = rclpy.create_node('multihost_monitor')
def on(robot):
    def cb(m):
        k = round((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9) / dt)
        print(f'{time.monotonic():.4f} {robot} {k}', flush=True)
    return cb
for r in sys.argv[2:]:
    node.create_subscription(PointCloud2, f'/{r}/progress', on(r), STATE)
print('monitor up', flush=True)
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
"""


class Progress:
    """Read the monitor's lines in a thread: the times at which each robot's steps arrived."""

    def __init__(self, proc):
        self.proc = proc
        self.seen = []
        self.lines = []
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line)
            parts = line.split()
            if len(parts) == 3 and parts[1].startswith('robot'):
                self.seen.append((float(parts[0]), parts[1], int(parts[2])))

    def last(self, robot, before=float('inf')):
        """Return ``(time, step)`` of the newest step of ``robot`` received before ``before``."""
        got = [(t, k) for t, r, k in list(self.seen) if r == robot and t < before]
        return max(got, key=lambda x: x[1]) if got else (None, -1)

    def first_after(self, robot, t0, step):
        """Return the time at which a step past ``step`` of ``robot`` arrived after ``t0``."""
        got = [t for t, r, k in list(self.seen) if r == robot and t >= t0 and k > step]
        return min(got) if got else None


@pytest.mark.parametrize('arbiter', ['central', 'distributed'])
def test_a_cut_link_holds_the_team_and_heals(net, tmp_path, arbiter):
    """
    ch. 7 (arbiter, 2 robots) on 3 hosts; robot2's link down for 4 s mid-learning.

    With ``arbiter='distributed'`` there is no team arbiter: each robot's agent runs on
    its robot's host and they decide by message across the link (the learning lap only:
    fixed paths). The run must then be safe and near the simulator's
    (``test_graph._check_distributed``), not equal to it: who stops first at a zone
    depends on when the answers arrive.

    While the link is down no step of robot2 reaches the team, and the lock step holds
    robot1 too (it needs robot2's estimate, and centrally the arbiter robot2's progress);
    after the link is back the run completes with the simulator's numbers and no safety
    violation.

    Measured here (2 cores; ``pytest -s`` prints the line; 7 runs, before the central
    arbiter granted more than one step ahead): the run takes 18-28 s; robot1 stops within
    one step (two with distributed arbitration) of robot2's last step before the cut (with
    the look-ahead of 10, one CI run: 8 steps); robot2's steps reach the team again
    0.2-2.9 s after the link is back. That delay is Fast DDS's: a sample lost while the
    link was down is sent again only after the writer's next heartbeat (every 3 s by
    default), and nothing new is sent meanwhile because every node waits for one such
    sample. With a
    ``FASTRTPS_DEFAULT_PROFILES_FILE`` setting the data writers' ``heartbeatPeriod`` to
    100 ms it was 0.04-0.09 s. An outage of 25 s (past the 20 s participant lease: the
    hosts forget each other and discover each other anew) was back in 0.3 s, with the
    same numbers at the end.
    """
    outage_s, cut_step = 4.0, 300
    steps = 20 if arbiter == 'central' else 0
    opts = ['--no-markers', '--sim-time', '2.0', '--arbiter', arbiter,
            *set_args(DISTRIBUTED if arbiter == 'distributed'
                      else {'phases.shaping_steps': steps})]
    sc = load_scenario(os.path.join(ROOT, 'config/ch7_hardware.yaml'),
                       overrides={'phases.shaping_steps': steps})
    mon = net.popen('team', [sys.executable, '-c', MONITOR, str(sc.dt), 'robot1', 'robot2'])
    progress = Progress(mon)
    t_start = time.monotonic()
    procs = {}
    try:
        procs = launchers(net, 'config/ch7_hardware.yaml', opts, tmp_path, timeout=150)
        deadline = time.monotonic() + 90
        while progress.last('robot2')[1] < cut_step:
            assert time.monotonic() < deadline and procs['team'][0].poll() is None, \
                'robot2 never reached the step of the cut: ' + ''.join(progress.lines[-20:])
            time.sleep(0.02)
        t_cut = time.monotonic()
        net.link('robot2', 'down')
        time.sleep(outage_s)
        t_heal = time.monotonic()
        net.link('robot2', 'up')
        codes, outs = finish(procs, timeout=150)
    finally:
        stop(procs)
        mon.send_signal(signal.SIGINT)
        try:
            mon.wait(timeout=10)
        except subprocess.TimeoutExpired:
            mon.kill()
    t_end = time.monotonic()
    assert codes['team'] == 0, outs['team'][-3000:]
    for h in ('robot1', 'robot2'):
        assert codes[h] == 0, outs[h][-2000:]
    # Samples in flight at the cut (sent, not yet read) may land a few ms after it.
    _, k2_cut = progress.last('robot2', before=t_cut + 0.2)
    _, k2_heal = progress.last('robot2', before=t_heal)
    _, k1_heal = progress.last('robot1', before=t_heal)
    t_back = progress.first_after('robot2', t_heal, k2_heal)
    report = (f'run {t_end - t_start:.1f} s; cut at robot2 step {k2_cut}, outage '
              f'{t_heal - t_cut:.1f} s, robot1 held at step {k1_heal}, robot2 back '
              f'{None if t_back is None else round(t_back - t_heal, 2)} s after the heal')
    print(report)
    # Nothing of robot2 crossed the cut link: no shared-memory shortcut between the hosts.
    assert k2_heal == k2_cut, report
    # robot1 does not run ahead of robot2 by more than the pipeline between them (+ 1 for a
    # sample of robot2 that reached robot1 but not the monitor before the cut). Centrally,
    # the arbiter grants up to look_ahead steps past the newest progress of robot2 it has
    # (its predictions of both robots), and robot1 flies one step on its last grant; its
    # next speed profile, which needs robot2's estimate, may hold it first. Distributed,
    # robot1 waits for robot2 only through the consensus (the path controllers read the
    # held lap_status, not robot2's progress): robot2's estimate of k + 1 (from its
    # measurement of k) lets robot1's adaptation, persistent node and follower fly to
    # k + 2.
    assert k1_heal <= k2_cut + (LOOK_AHEAD + 2 if arbiter == 'central' else 3), report
    assert t_back is not None, report
    if arbiter == 'distributed':
        # A robot launcher runs its robot's nodes in one process, with one log.
        logs = _check_distributed(tmp_path / 'team', {
            r: tmp_path / f'robot{r}' / 'logs' / f'robot{r}.log' for r in (1, 2)})
        assert all('received 0,' not in text for text in logs.values()), logs
        return
    summary = json.loads((tmp_path / 'team' / 'summary.json').read_text())
    compare(summary, run_sim(sc, None, quiet=True, figures=False), persistent=True)
    rho = sc.collision.safety_radius
    assert summary['safety_violations'] == 0
    assert summary['min_distance_m'] > rho[0] + rho[1]
