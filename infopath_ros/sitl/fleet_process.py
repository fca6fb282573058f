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
Simulated vehicles in a process of their own, their ground truth in shared memory.

Why: the ``sitl`` process of ``--backend mavlink`` runs the vehicles' real-time loop and
the ``sitl_truth`` node, which takes every follower's setpoint and publishes a true pose
for each (1000 a second at 10 robots). As two threads of one process they share one
GIL, and the vehicles' ticks waited 30-45 ms for it while rclpy held it (measured with
``bench/bench_bridge.py``: a tick lag spread of 210 ms at 10 vehicles). In a child
process the vehicles have an interpreter of their own; the truth node reads their state
from a shared block.

:class:`FleetProcess` starts the child (``spawn``: nothing of the parent's rclpy or DDS
state is inherited), which creates the vehicles exactly as an in-process
:func:`~infopath_ros.sitl.fleet.make_vehicles` does, reports success or its error
(a busy port) through a pipe, and runs :func:`~infopath_ros.sitl.vehicle._run_loop`
in real time. After each advance of the simulated clock it copies every vehicle's
state into the shared rows (:data:`FIELDS`) under one cross-process lock, so a reader
never sees half of one tick and half of the next (if a reader holds the lock, the copy
waits for the next pass rather than the ticks for the reader); and it applies the radio flags
(faults: ``sitl/radio``) the parent sets in a shared byte per vehicle.

Lifetime: the parent's :meth:`FleetProcess.close` sets the shared stop byte and joins
(then terminates); the child also stops by itself when its parent is gone (its parent
pid changes: a SIGKILLed ``sitl`` process leaves no vehicles behind holding their
ports), and it ignores SIGINT (a Ctrl-C to the process group is the parent's to
handle). A child that dies is seen by :meth:`FleetProcess.alive`, and the truth node
then exits non-zero, so the launcher reports it.
"""

import argparse
import builtins
import multiprocessing
import os
import signal
import threading
import time

import numpy as np

from .fleet import make_vehicles
from .vehicle import _run_loop
from ..mavlink.link import PX4_MODES

__all__ = ['FIELDS', 'FleetProcess']

#: The columns of a vehicle's shared row: simulated time [s], true NED position [m],
#: true attitude quaternion NED/FRD ``[w, x, y, z]``, armed (0/1), the PX4 mode (its
#: index in :data:`~infopath_ros.mavlink.link.PX4_MODES`, -1 unknown), three of the
#: vehicle's counters, and the child's ``time.monotonic()`` when it made the copy (so a
#: reader can tell how late the ticks ran without its own scheduling in the figure).
FIELDS = ('t', 'n', 'e', 'd', 'qw', 'qx', 'qy', 'qz', 'armed', 'mode', 'overruns',
          'messages', 'vision_fused', 'wall')
_COL = {name: i for i, name in enumerate(FIELDS)}
_MODES = tuple(PX4_MODES)
_MODE_INDEX = {name: float(i) for i, name in enumerate(_MODES)}
_LOCK_TIMEOUT_S = 1.0


class _Truth:
    """A vehicle's true state as :meth:`SimVehicle.true_state` gives it (pos, q)."""

    __slots__ = ('pos', 'q')

    def __init__(self, pos, q):
        self.pos = pos
        self.q = q


class _VehicleView:
    """Robot ``r``'s vehicle as seen from the parent: its truth and its radio switch."""

    def __init__(self, fleet, r):
        self._fleet = fleet
        self._r = r

    def true_state(self):
        """Return the newest tick's true state (``pos`` NED [m], ``q`` NED/FRD)."""
        row = self._fleet.row(self._r)
        return _Truth(row[1:4], row[4:8])

    @property
    def radio_up(self):
        """Whether the vehicle's MAVLink link passes datagrams (False: a cut link)."""
        return bool(self._fleet._radio[self._r])

    @radio_up.setter
    def radio_up(self, up):
        self._fleet._radio[self._r] = 1 if up else 0


#: The vehicles' process's nice value (lower is sooner; see :func:`_raise_priority`).
VEHICLE_NICE = -10


def _raise_priority():
    """
    Run the vehicles ahead of the software they are flown by, where the OS allows it.

    Why: the simulated vehicles stand in for hardware with computers of their own, so the
    graph and the bridges under test should not be able to make their physics late on a
    full machine (10 vehicles and 10 bridges use 65-80 % of this machine's 2 cores). A
    margin, not the fix of the late ticks that were measured (70-270 ms at 10 vehicles:
    the copy below waited for a descheduled reader's lock); since that fix 10 vehicles
    kept time at nice 0 too (``bench/bench_bridge.py``, two runs). A lower nice value
    needs CAP_SYS_NICE (root here); without it the vehicles run at the normal priority
    and the bench says whether they kept time.
    """
    try:
        os.setpriority(os.PRIO_PROCESS, 0, VEHICLE_NICE)
    except OSError:
        pass


def _child_main(conn, ns_dict, rows_raw, control_raw, lock, parent_pid):
    """Run the vehicles in the child (the target of :class:`FleetProcess`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _raise_priority()
    ns = argparse.Namespace(**ns_dict)
    try:
        vehicles = make_vehicles(ns)
    except Exception as exc:   # reported to the parent, which raises it
        conn.send(('error', type(exc).__name__, str(exc)))
        conn.close()
        return
    n = len(vehicles)
    rows = np.frombuffer(rows_raw, dtype=np.float64).reshape(n, len(FIELDS))
    control = np.frombuffer(control_raw, dtype=np.uint8)   # [stop, radio of each vehicle]
    stop = threading.Event()

    def publish():
        if control[0] or os.getppid() != parent_pid:
            stop.set()
        for v, up in zip(vehicles, control[1:].tolist()):
            v.radio_up = bool(up)
        wall = time.monotonic()   # when this copy was made: how late the ticks ran
        snapshot = [[v.t, *v.true_state().pos.tolist(), *v.true_state().q.tolist(),
                     float(v.armed), _MODE_INDEX.get(v.mode, -1.0), v.stats['overruns'],
                     v.stats['messages'], v.stats['vision_fused'], wall] for v in vehicles]
        # Never wait for a reader: the parent (nice 0, an rclpy thread beside it) can be
        # descheduled or wait for its GIL while it holds the lock, and a blocked copy
        # would make the vehicles' ticks late (priority inversion). A copy skipped now
        # is made at the next pass, a tick later.
        if lock.acquire(block=False):
            try:
                rows[:] = snapshot
            finally:
                lock.release()

    try:
        publish()
        conn.send(('ok', os.getpid()))
        conn.close()
        _run_loop(vehicles, 1.0, stop, None, on_advance=publish)
    finally:
        for v in vehicles:
            v.close()


class FleetProcess:
    """
    The vehicles of ``sitl_truth``'s parameters ``ns`` in a child process (module docstring).

    Parameters
    ----------
    ns : namespace
        ``first_instance``, ``scale``, ``start`` and ``bridge_ports`` of
        :func:`~infopath_ros.sitl.fleet.make_vehicles` (``sitl_truth``'s parameters).
    start_timeout_s : float
        How long the child may take to create its vehicles.

    Raises
    ------
    OSError
        A vehicle could not bind its ports (the child's error, by name and message).
    RuntimeError
        The child failed otherwise or did not answer within ``start_timeout_s``.

    """

    def __init__(self, ns, *, start_timeout_s=60.0):
        ctx = multiprocessing.get_context('spawn')
        self.n = len(ns.bridge_ports)
        self._rows_raw = ctx.RawArray('d', self.n * len(FIELDS))
        self._control_raw = ctx.RawArray('B', 1 + self.n)
        self._rows = np.frombuffer(self._rows_raw, dtype=np.float64).reshape(
            self.n, len(FIELDS))
        self._control = np.frombuffer(self._control_raw, dtype=np.uint8)
        self._control[1:] = 1
        self._radio = self._control[1:]
        self._lock = ctx.Lock()
        recv, send = ctx.Pipe(duplex=False)
        self.process = ctx.Process(
            target=_child_main, name='sitl-fleet', daemon=True,
            args=(send, dict(vars(ns)), self._rows_raw, self._control_raw, self._lock,
                  os.getpid()))
        self.process.start()
        send.close()
        try:
            reply = recv.recv() if recv.poll(start_timeout_s) else None
        except EOFError:
            reply = None
        finally:
            recv.close()
        if reply is None or reply[0] != 'ok':
            self.close()
            if reply is None:
                code = self.process.exitcode
                raise RuntimeError('the vehicles process did not start ('
                                   + (f'no answer in {start_timeout_s:g} s' if code is None
                                      else f'exit code {code}') + ')')
            kind, text = reply[1], reply[2]
            builtin = getattr(builtins, kind, None)
            if isinstance(builtin, type) and issubclass(builtin, OSError):
                raise OSError(text)   # a busy port: the caller's error to handle
            raise RuntimeError(f'the vehicles process failed: {kind}: {text}')
        self.pid = reply[1]
        self.vehicles = [_VehicleView(self, r) for r in range(self.n)]

    def __len__(self):
        return self.n

    def alive(self):
        """Return whether the vehicles' process still runs."""
        return self.process.is_alive()

    def _copy(self, index):
        """
        Return a copy of ``self._rows[index]``, taken under the child's lock.

        Raises
        ------
        RuntimeError
            The child holds the lock for more than a second (it is stuck or died inside).

        """
        if not self._lock.acquire(timeout=_LOCK_TIMEOUT_S):
            raise RuntimeError('the vehicles process holds its state lock for > '
                               f'{_LOCK_TIMEOUT_S:g} s')
        try:
            return self._rows[index].copy()
        finally:
            self._lock.release()

    def row(self, r):
        """Return a copy of the shared state of vehicle ``r`` (0-based), as :data:`FIELDS`."""
        return self._copy(r)

    def status(self):
        """Return every vehicle's row as a dict of lists (modes by name, ``z`` ENU up)."""
        rows = self._copy(slice(None))
        out = {name: rows[:, i].tolist() for name, i in _COL.items()}
        out['mode'] = [_MODES[int(m)] if 0 <= m < len(_MODES) else None
                       for m in out['mode']]
        out['armed'] = [bool(a) for a in out['armed']]
        out['z'] = [-d for d in out['d']]
        return out

    def close(self, timeout_s=5.0):
        """Stop the child (the stop byte, then SIGTERM, then SIGKILL) and wait for it."""
        self._control[0] = 1
        if self.process.pid is None:
            return
        self.process.join(timeout_s)
        for kill in (self.process.terminate, self.process.kill):
            if not self.process.is_alive():
                break
            kill()
            self.process.join(timeout_s)
