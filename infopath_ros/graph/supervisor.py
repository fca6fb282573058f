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
The supervisor of a run: start the processes, prefix and copy their output, restart the dead.

:func:`supervise` is what ``infopath launch`` runs once the graph's processes are known
(:class:`~infopath_ros.graph.process.Process`); it returns the run's exit code.
"""

import os
import signal
import subprocess
import sys
import threading
import time

from ..core.errors import EXIT_STALLED, EXIT_UNRECOVERABLE
from ..core.loops import LOOP_STATS, MESSAGE_COUNTS


class Child:
    """One running process of a run: its Popen, its log file and the thread copying its output."""

    def __init__(self, proc, log_dir, out, *, restarts=0):
        self.restarts = restarts
        self.p = proc
        self.ended = False          # its end is recorded (supervise's ``ends``)
        env = dict(os.environ, PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0',
                   **proc.env)
        # The directory that holds the package, first on the children's path, so they run
        # this copy of it (a checkout or a worktree) and not another one installed.
        root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        env['PYTHONPATH'] = os.pathsep.join([root] + [x for x in
                                                      env.get('PYTHONPATH', '').split(os.pathsep)
                                                      if x])
        self.log = open(os.path.join(log_dir, proc.name.replace('/', '.') + '.log'),
                        'a' if restarts else 'w')
        self.popen = subprocess.Popen(proc.argv, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                      env=env, start_new_session=True)
        self.thread = threading.Thread(target=self._pump, args=(out,), daemon=True)
        self.thread.start()

    def _pump(self, out):
        prefix = f'[{self.p.name}] '
        for raw in iter(self.popen.stdout.readline, b''):
            line = raw.decode('utf-8', 'replace').rstrip('\n')
            self.log.write(line + '\n')
            self.log.flush()
            if LOOP_STATS in line or MESSAGE_COUNTS in line:
                # For the launcher's loop report and bench_graph (read from the log), not
                # for the console.
                continue
            with _OUT_LOCK:
                out.write(prefix + line + '\n')
                out.flush()

    def close(self):
        self.thread.join(timeout=2.0)
        self.log.close()


_OUT_LOCK = threading.Lock()


def supervise(procs, *, log_dir, timeout_s=0.0, out=None, grace_s=5.0, respawn=0,
              respawn_delay_s=1.0, ends=None):
    """
    Start ``procs``, wait for the end of the run, stop everything; return the exit code.

    The run ends when a process with ``ends_run`` exits 0 (exit 0) or with
    ``core.errors.EXIT_STALLED`` (the mission found the lock step stopped and reported it:
    exit ``EXIT_STALLED``, 4), when a process exits on its own otherwise (exit 1: "a node
    died"), on SIGINT/SIGTERM (exit 0) or after ``timeout_s`` of wall time (exit 1).
    With ``respawn = N > 0`` a process that dies is started again after
    ``respawn_delay_s`` (its log goes on in the same file), up to N times; its N + 1-th
    death ends the run as above, and so does an exit with
    ``core.errors.EXIT_UNRECOVERABLE`` (a node that found the run cannot go on). Stopping:
    SIGINT to every child, ``grace_s`` to exit, SIGTERM, 2 s more, SIGKILL.

    ``ends``, a dict, receives for every process name the exit code of each of its runs
    in order (``Popen.returncode``: ``-9`` for SIGKILL; None if one would not stop), so
    the loop report can say which nodes ended without logging their loop.
    """
    out = out or sys.stdout
    ends = {} if ends is None else ends
    os.makedirs(log_dir, exist_ok=True)
    stop = threading.Event()
    reason = {}

    def on_signal(signum, frame):
        reason.setdefault('signal', signal.Signals(signum).name)
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)} \
        if threading.current_thread() is threading.main_thread() else {}
    children = []
    code = 0
    try:
        for p in procs:
            children.append(Child(p, log_dir, out))
        t0 = time.monotonic()
        pending = []            # (time to restart, index, restarts so far)
        while not stop.is_set():
            for i, ch in enumerate(children):
                rc = ch.popen.poll()
                if rc is None or any(p[1] == i for p in pending):
                    continue
                ch.ended = True
                ends.setdefault(ch.p.name, []).append(rc)
                if ch.p.ends_run and rc == 0:
                    reason['end'] = ch.p.name
                elif ch.p.ends_run and rc == EXIT_STALLED:
                    reason['stalled'] = ch.p.name
                    code = EXIT_STALLED
                elif ch.restarts < respawn and rc != EXIT_UNRECOVERABLE:
                    print(f'infopath launch: node {ch.p.name} died (exit code {rc}); '
                          f'restarting it in {respawn_delay_s:g} s ({ch.restarts + 1} of '
                          f'{respawn})', file=sys.stderr)
                    pending.append((time.monotonic() + respawn_delay_s, i, ch.restarts + 1))
                    continue
                else:
                    reason['died'] = (ch.p.name, rc)
                    code = 1
                stop.set()
                break
            for due, i, n in [p for p in pending if p[0] <= time.monotonic()]:
                pending.remove((due, i, n))
                children[i].close()
                children[i] = Child(children[i].p, log_dir, out, restarts=n)
            if timeout_s and time.monotonic() - t0 > timeout_s:
                reason['timeout'] = timeout_s
                code = 1
                stop.set()
            stop.wait(0.05)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        stop_all(children, grace_s)
        for ch in children:
            if not ch.ended:
                ends.setdefault(ch.p.name, []).append(ch.popen.returncode)
    if 'died' in reason:
        name, rc = reason['died']
        print(f'infopath launch: node {name} died (exit code {rc}); stopped the graph',
              file=sys.stderr)
    elif 'stalled' in reason:
        print(f'infopath launch: {reason["stalled"]} found that the graph stopped making '
              f'progress; stopped the graph (exit code {EXIT_STALLED})', file=sys.stderr)
    elif 'timeout' in reason:
        print(f'infopath launch: timeout after {timeout_s} s; stopped the graph',
              file=sys.stderr)
    elif 'signal' in reason:
        print(f'infopath launch: {reason["signal"]}: stopped the graph', file=sys.stderr)
    for ch in children:
        rc = ch.popen.returncode
        if rc not in (0, None) and 'died' not in reason and 'signal' not in reason \
                and ch.p.name != reason.get('stalled') \
                and rc not in (-signal.SIGINT, -signal.SIGTERM, -signal.SIGKILL):
            print(f'infopath launch: node {ch.p.name} ended with exit code {rc}',
                  file=sys.stderr)
            code = 1
    return code


def stop_all(children, grace_s):
    alive = [c for c in children if c.popen.poll() is None]
    for c in alive:
        c.popen.send_signal(signal.SIGINT)
    deadline = time.monotonic() + grace_s
    for sig, wait_s in ((signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
        for c in alive:
            try:
                c.popen.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        alive = [c for c in alive if c.popen.poll() is None]
        if not alive:
            break
        for c in alive:
            c.popen.send_signal(sig)
        deadline = time.monotonic() + wait_s
    for c in children:
        try:
            c.popen.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            pass
        c.close()
