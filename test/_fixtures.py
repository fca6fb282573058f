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
Set-ups shared by several test files.

SPEEDLP §6's instances, the benches as modules, a private rclpy graph, simulated vehicles
on free ports and a MAVLink ground station.

Not a test module (pytest collects ``test_*.py`` only); the tests import it by name, as
pytest puts this directory on ``sys.path``.
"""

import contextlib
import os
import socket

import numpy as np
from pymavlink.dialects.v20 import common
import pytest


def circle(centre, radius, n):
    """
    Return ``n`` waypoints evenly spaced on a circle, counter-clockwise from angle 0.

    Parameters
    ----------
    centre : (2,) array_like
        Centre [m].
    radius : float
        Radius [m].
    n : int
        Number of waypoints.

    Returns
    -------
    (n, 2) ndarray
        The waypoints [m] (the closing repeat is not included).

    """
    th = np.linspace(0, 2 * np.pi, n + 1)[:-1]
    return np.c_[centre[0] + radius * np.cos(th), centre[1] + radius * np.sin(th)]


def single_instance(seed=7):
    """
    Return SPEEDLP §6's single-robot set-up (the POIs are random, so only its spirit).

    One robot on a 40-waypoint circle of radius 0.35 about (0.5, 0.5), ten POIs within
    0.07 of it and production rates in [0.5, 1.5].

    Parameters
    ----------
    seed : int or numpy.random.Generator
        Seed, or a generator to draw from (it is advanced; the draws are the POI angles,
        the POI radii, then ``phi``).

    Returns
    -------
    dict
        Keys ``paths`` (a list of one path), ``pois``, ``phi``, ``c``, ``rho``, ``v_min``
        and ``v_max``: the arguments of ``solve_max_margin``.

    """
    rng = np.random.default_rng(seed)
    path = circle((0.5, 0.5), 0.35, 40)
    ang = rng.uniform(0, 2 * np.pi, 10)
    rad = 0.35 + rng.uniform(-0.07, 0.07, 10)
    pois = np.c_[0.5 + rad * np.cos(ang), 0.5 + rad * np.sin(ang)]
    phi = rng.uniform(0.5, 1.5, 10)
    return {'paths': [path], 'pois': pois, 'phi': phi, 'c': 12.0,
            'rho': 0.1, 'v_min': 0.1, 'v_max': 1.0}


def two_instance(seed=7):
    """
    Return SPEEDLP §6's two-robot set-up: two overlapping circles, ``c_A = 12``, ``c_B = 9``.

    Circles of radius 0.25 about (0.38, 0.5) and (0.62, 0.5), 40 waypoints each; each of
    ten POIs lies within 0.05 of one of them, with production rates in [0.5, 1.5].

    Parameters
    ----------
    seed : int or numpy.random.Generator
        Seed, or a generator to draw from (it is advanced; the draws are the POIs'
        circles, angles and radii, then ``phi``).

    Returns
    -------
    dict
        The keys of :func:`single_instance`, ``paths`` holding two paths and ``c`` one rate
        per robot.

    """
    rng = np.random.default_rng(seed)
    centres = np.array([[0.38, 0.5], [0.62, 0.5]])
    paths = [circle(centres[0], 0.25, 40), circle(centres[1], 0.25, 40)]
    which = rng.integers(0, 2, 10)
    ang = rng.uniform(0, 2 * np.pi, 10)
    rad = 0.25 + rng.uniform(-0.05, 0.05, 10)
    pois = centres[which] + rad[:, None] * np.c_[np.cos(ang), np.sin(ang)]
    phi = rng.uniform(0.5, 1.5, 10)
    return {'paths': paths, 'pois': pois, 'phi': phi, 'c': np.array([12.0, 9.0]), 'rho': 0.1,
            'v_min': 0.1, 'v_max': 1.0}


def bench_module(name):
    """Import ``bench/<name>.py`` (the benchmarks are scripts, not a package)."""
    import importlib.util
    import os
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    path = os.path.join(root, 'bench', f'{name}.py')
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


class Instances:
    """
    PX4 instance numbers for one test file: 60 from a base that differs per run and file.

    Two test files (or two runs) then rarely try the same ports.
    """

    def __init__(self, lo, span, mul):
        self.base = lo + (os.getpid() * mul) % span
        self.count = 0

    def take(self, n=1):
        """Return the first of ``n`` consecutive instances and move past them."""
        first = self.base + self.count % 60
        self.count += n
        return first


def sim_vehicle(instances, client=None, **kw):
    """
    Return a ``SimVehicle`` (lock-stepped, no GCS link) on the next instance that is free.

    ``instances`` (an :class:`Instances`) gives the candidates; up to 60 are tried.  With
    ``client`` (a socket test client with a ``port``) the vehicle's API link sends to it.
    """
    from infopath_ros.sitl import SimVehicle
    kw.setdefault('gcs', False)
    kw.setdefault('lockstep', True)
    if client is not None:
        kw.setdefault('api_remote_port', client.port)
    for _ in range(60):
        try:
            return SimVehicle(instances.take(), **kw)
        except OSError:
            continue
    raise RuntimeError('no free instance port')


@pytest.fixture(name='graph')
def ros_graph():
    """
    Yield a node factory; the nodes spin in a background thread of a private context.

    A test file that imports this function has the fixture ``graph``.
    """
    import threading

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context)
    # One executor thread: fewer threads contending for the GIL with the code under test.
    executor = SingleThreadedExecutor(context=context)
    thread = threading.Thread(target=executor.spin, daemon=True)
    nodes = []

    def make_node(name):
        node = rclpy.create_node(name, context=context)
        executor.add_node(node)
        nodes.append(node)
        return node

    thread.start()
    yield make_node
    executor.shutdown()
    thread.join(timeout=5)          # before the context goes: the spin thread still uses it
    for node in nodes:
        node.destroy_node()
    rclpy.try_shutdown(context=context)


class MavClient:
    """A pymavlink ground station (255/190 unless told) on a loopback UDP port (0: any)."""

    def __init__(self, port=0, sysid=255, compid=190):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind(('127.0.0.1', port))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.mav = common.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.rx = common.MAVLink(None)
        self.rx.robust_parsing = True
        self.msgs = []
        self.raw = []
        self.sources = set()

    def send(self, msg, addr):
        """Pack ``msg`` as this ground station and send it to ``addr``."""
        self.sock.sendto(msg.pack(self.mav), addr)

    def send_raw(self, data, addr):
        """Send bytes as they are."""
        self.sock.sendto(data, addr)

    def drain(self):
        """Read every datagram waiting; return the messages parsed from them."""
        new = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except BlockingIOError:
                break
            self.raw.append(data)
            self.sources.add(addr)
            for m in self.rx.parse_buffer(data) or []:
                if m.get_type() != 'BAD_DATA':
                    new.append(m)
        self.msgs.extend(new)
        return new

    def of(self, mtype):
        """Return the messages of one type received so far."""
        return [m for m in self.msgs if m.get_type() == mtype]

    def texts(self):
        """Return ``(severity, text)`` of every STATUSTEXT received so far."""
        return [(m.severity, m.text) for m in self.of('STATUSTEXT')]

    def close(self):
        """Close the socket."""
        self.sock.close()


class SitlRig:
    """
    A lock-stepped ``SimVehicle`` and a :class:`MavClient` latched as its API partner.

    A test file subclasses it with its own :class:`Instances` as ``instances`` (and its own
    ``command``). ``compid``: the client's component id (190, QGC's and MAVSDK's, unless
    told); the other keywords go to the vehicle (:func:`sim_vehicle`).
    """

    instances = None

    def __init__(self, *, compid=190, **kw):
        self.c = MavClient(compid=compid)
        self.v = sim_vehicle(self.instances, self.c, **kw)
        self.addr = self.v.ports['api']
        self.c.send(common.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), self.addr)
        self.v.step(0.02)
        self.c.drain()

    def close(self):
        """Close the vehicle and the client."""
        self.v.close()
        self.c.close()

    def run(self, seconds, *, each=None, every_s=0.05):
        """Advance ``seconds``; call ``each()`` every ``every_s`` (e.g. to stream setpoints)."""
        out = []
        for _ in range(int(round(seconds / every_s))):
            if each is not None:
                each()
            self.v.step(every_s)
            out += self.c.drain()
        return out

    def wait(self, pred, timeout_s, *, each=None):
        """Advance until ``pred(new_msg)`` holds for a received message; return it (or None)."""
        t_end = self.v.t + timeout_s
        while self.v.t < t_end:
            if each is not None:
                each()
            self.v.step(0.02)
            for m in self.c.drain():
                if pred(m):
                    return m
        return None


@contextlib.contextmanager
def kept_figures():
    """
    Keep every figure ``sim.figures`` saves: yields ``{file name: Figure}``.

    The figures stay readable after ``_save`` closes them, so a test can check what each
    one draws.
    """
    from infopath_ros.sim import figures

    drawn = {}
    save = figures._save

    def keep(fig, out_dir, name, **kw):
        drawn[name] = fig
        return save(fig, out_dir, name, **kw)

    mp = pytest.MonkeyPatch()
    mp.setattr(figures, '_save', keep)
    try:
        yield drawn
    finally:
        mp.undo()


def run_keeping_figures(scenario, out):
    """Run ``scenario`` into ``out``; return ``(summary, {name: Figure})`` (kept_figures)."""
    from infopath_ros.sim.runner import run

    with kept_figures() as drawn:
        return run(scenario, str(out), quiet=True), drawn


def set_args(overrides):
    """Return ``infopath launch``'s ``--set KEY=VALUE`` arguments for the dict ``overrides``."""
    return [a for k, v in overrides.items() for a in ('--set', f'{k}={v}')]
