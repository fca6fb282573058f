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

"""The vehicles' own process (``sitl.fleet_process``): shared truth, radio, lifetime."""

import argparse
import os
import signal
import socket
import subprocess
import sys
import time

from infopath_ros.mavlink.link import Codec, mavlink as mav
from infopath_ros.sitl.fleet_process import FleetProcess, VEHICLE_NICE
from infopath_ros.sitl.vehicle import px4_ports
import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# PX4 instances 160..199 (+ a per-process offset): apart from the bridge tests' 200.. and
# the launch tests' bridge ports (30000 + i), which these vehicles never bind.
_BASE = 160 + (os.getpid() * 7) % 30


def _ns(first_instance, ports, start, scale=2.0):
    return argparse.Namespace(first_instance=first_instance, scale=scale,
                              start=[c for xy in start for c in xy], bridge_ports=ports)


def _udp():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(('127.0.0.1', 0))
    s.settimeout(0.05)
    return s


def _heartbeats(sock, seconds):
    """Return the sysids of the HEARTBEATs arriving on ``sock`` within ``seconds``."""
    codec = Codec(255, 190)
    got = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            data, _ = sock.recvfrom(4096)
        except socket.timeout:
            continue
        got += [m.get_srcSystem() for m in codec.parse_buffer(data)
                if m.get_msgId() == mav.MAVLINK_MSG_ID_HEARTBEAT]
    return got


def _drain(sock):
    try:
        while True:
            sock.recvfrom(4096)
    except socket.timeout:
        pass


@pytest.fixture
def fleet_and_socks():
    socks = [_udp(), _udp()]
    ports = [s.getsockname()[1] for s in socks]
    start = [(0.5, 1.0), (-1.5, 0.25)]
    for k in range(10):
        first = _BASE + 2 * k
        try:
            fleet = FleetProcess(_ns(first, ports, start))
            break
        except OSError:
            continue
    else:
        raise RuntimeError('no free PX4 instances')
    yield fleet, socks, first, start
    fleet.close()
    for s in socks:
        s.close()


def test_the_vehicles_run_in_their_own_process_and_share_their_truth(fleet_and_socks):
    fleet, socks, first, start = fleet_and_socks
    assert fleet.alive() and fleet.pid not in (None, os.getpid())
    assert len(fleet) == len(fleet.vehicles) == 2
    for r, (x, y) in enumerate(start):
        s = fleet.vehicles[r].true_state()
        # On the ground under the start point: ENU (x, y) * scale is NED (y, x) * scale.
        assert s.pos.tolist() == pytest.approx([2.0 * y, 2.0 * x, 0.0], abs=1e-6)
        assert np.linalg.norm(s.q) == pytest.approx(1.0)
    st = fleet.status()
    assert st['mode'] == ['AUTO.LOITER'] * 2 and st['armed'] == [False, False]
    # Ahead of the software under test where the OS allows it (root here), else as we are.
    mine = os.getpriority(os.PRIO_PROCESS, 0)
    want = VEHICLE_NICE if os.geteuid() == 0 else mine
    assert os.getpriority(os.PRIO_PROCESS, fleet.pid) == want
    # The child's clock runs in real time (read twice through the shared rows).
    t0, w0 = min(fleet.status()['t']), time.monotonic()
    time.sleep(0.5)
    t1, w1 = min(fleet.status()['t']), time.monotonic()
    assert t1 - t0 == pytest.approx(w1 - w0, abs=0.1)
    # Each vehicle speaks MAVLink to its bridge port from the child: PX4 sysid i + 1.
    for r, sock in enumerate(socks):
        assert set(_heartbeats(sock, 1.5)) == {first + r + 1}


def test_the_radio_switch_cuts_and_restores_one_vehicles_link(fleet_and_socks):
    fleet, socks, first, _ = fleet_and_socks
    assert _heartbeats(socks[1], 1.5)
    fleet.vehicles[1].radio_up = False
    assert not fleet.vehicles[1].radio_up
    time.sleep(0.1)   # what the vehicle sent before the cut
    _drain(socks[1])
    assert _heartbeats(socks[1], 2.2) == []
    assert _heartbeats(socks[0], 1.5), 'the other vehicle must not be cut'
    fleet.vehicles[1].radio_up = True
    assert set(_heartbeats(socks[1], 1.5)) == {first + 2}


def test_close_stops_the_child_and_frees_its_ports(fleet_and_socks):
    fleet, _, first, _ = fleet_and_socks
    fleet.close()
    assert not fleet.alive() and fleet.process.exitcode == 0
    # The vehicles' API ports are free again.
    for r in range(2):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(('127.0.0.1', px4_ports(first + r).api_local))
        s.close()


def test_a_busy_port_is_an_oserror_of_the_parent():
    sink = _udp()
    for k in range(10):
        inst = _BASE + 25 + k
        busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            busy.bind(('127.0.0.1', px4_ports(inst).api_local))
            break
        except OSError:
            busy.close()
    else:
        raise RuntimeError('no free port to occupy')
    try:
        with pytest.raises(OSError, match='in use'):
            FleetProcess(_ns(inst, [sink.getsockname()[1]], [(0.0, 0.0)]))
    finally:
        busy.close()
        sink.close()


def _gone(pid, timeout_s):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            with open(f'/proc/{pid}/stat') as f:
                if f.read().rsplit(')', 1)[1].split()[0] == 'Z':
                    return True   # exited, not yet reaped by its new parent
        except FileNotFoundError:
            return True
        time.sleep(0.05)
    return False


def test_the_child_stops_when_its_parent_is_killed(tmp_path):
    script = tmp_path / 'parent.py'
    # A main guard: the spawned child imports the parent's main module.
    script.write_text(
        'import argparse, socket, time\n'
        'from infopath_ros.sitl.fleet_process import FleetProcess\n'
        "if __name__ == '__main__':\n"
        '    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n'
        "    s.bind(('127.0.0.1', 0))\n"
        '    for i in range(10):\n'
        '        try:\n'
        f'            f = FleetProcess(argparse.Namespace(first_instance={_BASE} + 2 * i, '
        'scale=1.0, start=[0.0, 0.0], bridge_ports=[s.getsockname()[1]]))\n'
        '            break\n'
        '        except OSError:\n'
        '            pass\n'
        '    print(f.pid, flush=True)\n'
        '    time.sleep(60)\n')
    parent = subprocess.Popen([sys.executable, str(script)], cwd=ROOT, text=True,
                              stdout=subprocess.PIPE)
    try:
        child = int(parent.stdout.readline())
        assert not _gone(child, 0.5), 'the child must run while its parent does'
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(timeout=5)
        assert _gone(child, 5.0), 'the vehicles outlived their parent'
    finally:
        parent.kill()
        parent.wait()
        parent.stdout.close()


def test_the_truth_node_exits_1_when_the_vehicles_process_dies(tmp_path):
    sink = _udp()
    argv = [sys.executable, '-m', 'infopath_ros.nodes.sitl_truth', '--ros-args',
            '-p', f'first_instance:={_BASE + 12}', '-p', 'start_xy:=[0.0, 0.0]',
            '-p', f'bridge_ports:=[{sink.getsockname()[1]}]',
            '-p', f'epoch_s:={time.time()!r}', '-r', f'__node:=sitl_truth_{os.getpid()}']
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        children = []
        end = time.monotonic() + 30.0
        while not children and time.monotonic() < end and proc.poll() is None:
            time.sleep(0.1)
            # The heartbeats come once the child's vehicles run.
            if _heartbeats(sink, 0.2):
                with open(f'/proc/{proc.pid}/task/{proc.pid}/children') as f:
                    children = [int(p) for p in f.read().split()]
        assert children, 'no vehicles process'
        # The spawn context may add its resource tracker: the vehicles' child is the
        # one whose command line names multiprocessing's spawn entry.
        fleet = [p for p in children
                 if b'spawn_main' in open(f'/proc/{p}/cmdline', 'rb').read()]
        assert len(fleet) == 1, children
        os.kill(fleet[0], signal.SIGKILL)
        out, _ = proc.communicate(timeout=10)
        assert proc.returncode == 1, out
        assert 'the vehicles process exited' in out, out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        sink.close()
