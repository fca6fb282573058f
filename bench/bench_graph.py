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

r"""
Benchmark of the ROS 2 graph: control-loop timing of the lock step on this machine.

Run from the repository root (it starts ``infopath launch`` and watches the graph from
an rclpy observer in this process; DDS stays on loopback):

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=42 python \
bench/bench_graph.py [--duration 6] [--team-steps 20]

Part 1, ch. 7 (2 robots) at real time on the system clock (step ``k`` is due at
``epoch + k dt``, dt = 0.01 s, 100 Hz), for ``--duration`` mission seconds:

* per robot, from every ``setpoint`` (stamp ``t_k``, arrival at the observer: its DDS
  layer's reception time): the
  *lateness* ``arrival - t_k``; a control cycle is late when ``lateness > dt`` (its
  setpoint arrives after the next one was due); the *jitter* is the spread of the
  intervals between consecutive setpoints (p50/p99/max of ``|interval - dt|``);
* latency mocap pose -> setpoint: from the arrival of the mocap pose of step ``k`` to
  the arrival of the first setpoint after it (step ``k + 1``, which the lock step
  computes from it), p50/p99;
* the real-time factor: mission time flown per wall second after step 0.

Part 2, the ch. 5 team (10 robots, ``config/ch5_multi_pic.yaml``; ch. 4's if absent) with
``--fast`` (no pacing: as fast as the nodes compute) and ``--compose robot`` (one process
per robot: 45 separate processes did not reliably discover each other under LOCALHOST
discovery here): the real-time factor ``steps * dt / wall`` over learning and
``--team-steps`` shaping steps (the wall time includes the start-up, so it is a lower
bound).

Part 3 (``--cpu-split STEPS``): ch. 7 with ``--fast``, one process per node, over
learning and ``STEPS`` shaping steps: each node's CPU time from /proc, per step.

Part 4 (``--deliveries STEPS [--schedule P:Q] [--before DIR] [--markdown]``, alone):
ch. 7 with ``--fast``, one process per node, shaping from step 0 for ``STEPS`` steps, at
1:1 and at the schedule ``P:Q`` (``phases.shaping_every``, ``persistent.profile_every``),
with the code of ``DIR`` too (the before; it must log ``message counts``, as
``ros.node`` does since they were added): the deliveries and publications per step from
every node's ``message counts``, the CPU per step of all the launch's processes between
robot 1's first and last step, and the real-time factor over that span. ``--markdown``
prints the tables for docs/graph.md ("Held messages"), stamped with the date and the
commits.

The targets (issue 5): ch. 7 at real time with <= 1 % late control cycles at 100 Hz; the
ch. 5 team at real time. The script prints what it measures; it asserts nothing.

``--goals [--goal-steps 300] [--before DIR] [--json FILE]`` (alone): the real-time graph's
three goals, each launch once per side (the before's code first, run with
``PYTHONPATH=DIR`` from ``DIR``, then this checkout's: interleaved, so that both see the
same host), the markers on:

1. ch. 7 (``config/ch7_hardware.yaml`` as configured: learning, then its shaping steps on
   its default schedule), one process per node, system clock, kinematic backend, with the
   part 1 observer: the real-time factor over the mission (robot 1's follower's steps
   after step 0 over the steady time from its first to its last, times dt), complete,
   safety violations, the worst follower's share of late control cycles (its own count,
   ``summary.json`` ``loops``), the longest hold of a robot, the mocap pose -> setpoint
   latency p50/p99 at the observer;
2. the ch. 5 team (``config/ch5_multi_pic.yaml``), ``--compose robot``, system clock,
   shaping from step 0 for ``--goal-steps`` steps: the real-time factor over them (as in
   1), the CPU per step of each group process and the share of the host's cores used;
3. a robot's own CPU per step: robot ``r``'s follower, path_controller, adaptation and
   persistent processes in run 1 (ch. 7, system clock), robot ``r``'s group process in
   the ch. 5 run of 2 repeated with ``--fast``; the team's processes beside them.

The CPU is every process's user + system time from /proc, polled every 0.25 s and
interpolated at robot 1's follower's first and last counted step (its ``loop stats``):
steady state, start-up and shut-down left out. ``--json`` writes the runs' numbers, the
table rows (value and met per side, a failed launch says so instead of a number), the
targets, the date, each side's commit and whether its tree was dirty, the load average
at the start and the end, and what each number is (``what``): docs/graph_goals.json, from
which ``bench/readme_results.py`` writes the README's graph table.
"""

import argparse
import functools
import json
import os
import struct
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

print = functools.partial(print, flush=True)   # noqa: A001 (progress through a pipe)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from infopath_ros.core.loops import MESSAGE_COUNTS  # noqa: E402,I100 (no rclpy)


#: How often the observer takes what waits in its subscriptions' histories [s].
OBSERVE_PERIOD_S = 0.02


def _observer(n_robots, stop, out):
    """
    Record setpoint and mocap arrival times until ``stop`` is set.

    The arrival is the DDS layer's reception time of the sample (rmw's
    ``received_timestamp``, system clock), read with the serialized message. So the
    observer needs no executor wake and no message object per sample: it takes what
    waits in its raw subscriptions every :data:`OBSERVE_PERIOD_S` (depth 1000, far more
    than arrives in a period) and reads the header stamp from the CDR bytes. Why: with
    an executor callback per message the observer cost the 2-core machine it measures
    about 2.5 ms of CPU per 10 ms step (a goal run's ``bench_cpu_s``), an eighth of the
    graph's budget, and its arrival times included its own wake-up delay.
    """
    import rclpy
    from geometry_msgs.msg import PoseStamped

    from infopath_ros.ros.qos import COMMAND, STATE, with_depth

    rclpy.init()
    node = rclpy.create_node('bench_observer')
    subs = []
    for j in range(1, n_robots + 1):
        for topic, qos in (('setpoint', COMMAND), ('mocap/pose', STATE)):
            subs.append((node.create_subscription(PoseStamped, f'robot{j}/{topic}',
                                                  lambda m: None, with_depth(qos, 1000),
                                                  raw=True),
                         out.setdefault((j, topic), [])))
    while True:
        stopped = stop.wait(OBSERVE_PERIOD_S)
        for sub, rec in subs:
            while True:
                with sub.handle:
                    got = sub.handle.take_message(sub.msg_type, True)
                if got is None:
                    break
                rec.append((stamp_of_cdr(got[0]), got[1]['received_timestamp'] * 1e-9))
        if stopped:
            break
    node.destroy_node()
    rclpy.try_shutdown()


def stamp_of_cdr(data):
    """Return the header stamp [s] of a serialized message that begins with a Header."""
    # CDR: a 4-byte encapsulation header, then builtin_interfaces/Time (int32 sec,
    # uint32 nanosec) in the byte order the encapsulation names (0x0001: little endian).
    sec, nsec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
    return sec + nsec * 1e-9


def _launch_cmd(args, out_dir, markers=False):
    """Return the ``infopath launch`` command of ``args`` into ``out_dir``."""
    return [sys.executable, '-m', 'infopath_ros.graph.launch', *args, '--out', out_dir,
            *([] if markers else ['--no-markers'])]


def _launch(args, out_dir):
    cmd = _launch_cmd(args, out_dir)
    t0 = time.time()
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    return res, time.time() - t0


def _pct(x, q):
    return float(np.percentile(x, q)) if len(x) else float('nan')


def _observed(n_robots, run):
    """Return ``(run(), rec)``: ``rec`` the setpoints and mocap poses seen meanwhile."""
    rec = {}
    stop = threading.Event()
    th = threading.Thread(target=_observer, args=(n_robots, stop, rec), daemon=True)
    th.start()
    try:
        out = run()
    finally:
        stop.set()
        th.join(5)
    return out, rec


def _epoch(run_dir):
    """Return step 0's Unix time of a system-clock run (robot 1's follower's ``epoch_s``)."""
    import yaml

    with open(os.path.join(run_dir, 'params', 'robot1.follower.yaml')) as f:
        return yaml.safe_load(f)['/robot1/follower']['ros__parameters']['epoch_s']


def setpoint_timing(rec, n_robots, epoch, dt):
    """
    Return the observer's timing of each robot (part 1), from ``rec`` of :func:`_observer`.

    Per robot ``j`` with at least 3 setpoints: ``cycles`` (from step 1: step 0 is sent at
    start-up, before the epoch), ``late`` (cycles whose setpoint of stamp ``t_k`` arrived
    more than ``dt`` after ``t_k``), ``lateness`` and ``jitter`` (``|interval - dt|``)
    arrays [s], and ``latency`` [s]: from the arrival of the mocap pose of step ``k`` to
    that of the setpoint of step ``k + 1``; ``None`` for a robot with too few setpoints.
    A message seen again with the same stamp (a mavlink follower repeats its setpoint while
    it waits) counts at its first arrival.
    """
    def first(msgs):
        by = {}
        for s, a in msgs:
            by[s] = min(a, by.get(s, a))
        return sorted(by.items())

    out = {}
    for j in range(1, n_robots + 1):
        sp = first(rec.get((j, 'setpoint'), []))
        mc = first(rec.get((j, 'mocap/pose'), []))
        if len(sp) < 3:
            out[j] = None
            continue
        st = np.array([s for s, _ in sp])
        arr = np.array([a for _, a in sp])
        late = arr - st
        cyc = st > epoch + 0.5 * dt
        sp_by = {round((s - epoch) / dt): a for s, a in sp}
        lat = [sp_by[round((s - epoch) / dt) + 1] - a for s, a in mc
               if round((s - epoch) / dt) + 1 in sp_by]
        out[j] = {'cycles': int(cyc.sum()), 'late': int(np.count_nonzero(late[cyc] > dt)),
                  'lateness': late[cyc], 'jitter': np.abs(np.diff(arr[cyc]) - dt),
                  'latency': np.array([x for x in lat if x >= 0]),
                  'last': (float(st[-1]), float(arr[-1]))}
    return out


def part1(scenario, duration, startup, sets=()):
    from infopath_ros.core.scenario import load_scenario

    sc = load_scenario(os.path.join(ROOT, scenario))
    N, dt = sc.n_robots, sc.dt
    with tempfile.TemporaryDirectory() as d:
        (res, wall), rec = _observed(N, lambda: _launch(
            [scenario, *sets, '--duration', str(duration), '--startup-s', str(startup)], d))
        if res.returncode != 0:
            print(res.stderr[-2000:])
            return
        epoch = _epoch(d)
        summary = json.load(open(os.path.join(d, 'summary.json')))
    print(f'== {scenario}: {N} robots at real time, dt = {dt} s, {duration} s of mission')
    print(f'   steps flown: {summary["steps_seen"]}, learning steps: '
          f'{summary["learning_steps"]}')
    timing = setpoint_timing(rec, N, epoch, dt)
    for j, r in timing.items():
        if r is None:
            print(f'   robot{j}: too few setpoints')
            continue
        late, jit, lat = r['lateness'], r['jitter'], r['latency']
        print(f'   robot{j}: {r["cycles"]} cycles, late {r["late"]} '
              f'({100.0 * r["late"] / max(r["cycles"], 1):.1f} %), lateness p50 '
              f'{1e3 * _pct(late, 50):.1f} ms p99 {1e3 * _pct(late, 99):.1f} ms; '
              f'jitter p50 {1e3 * _pct(jit, 50):.2f} ms p99 {1e3 * _pct(jit, 99):.2f} ms '
              f'max {1e3 * jit.max():.1f} ms')
        print(f'           latency mocap pose -> setpoint p50 {1e3 * _pct(lat, 50):.1f} ms '
              f'p99 {1e3 * _pct(lat, 99):.1f} ms')
    ok = [r for r in timing.values() if r is not None]
    if ok:
        last, arr_last = max(r['last'] for r in ok)
        rtf = (last - epoch) / max(arr_last - epoch, 1e-9)
        print(f'   real-time factor {rtf:.3f}; late cycles overall '
              f'{100.0 * sum(r["late"] for r in ok) / max(sum(r["cycles"] for r in ok), 1):.1f}'
              f' %; launch wall {wall:.1f} s')


def part2(scenario, steps, extra, sets=()):
    from infopath_ros.core.scenario import load_scenario

    sc = load_scenario(os.path.join(ROOT, scenario))
    with tempfile.TemporaryDirectory() as d:
        res, wall = _launch([scenario, *sets, '--fast', '--set', f'phases.shaping_steps={steps}',
                             *extra], d)
        if res.returncode != 0:
            print(res.stderr[-2000:])
            return
        s = json.load(open(os.path.join(d, 'summary.json')))
        # Wall time of the lock step itself: from the mission's first to its last step
        # is not logged; take the mission's own wall time minus the start-up measured
        # from the logs' first step line.
    k = s['final_step']
    print(f'== {scenario}: {sc.n_robots} robots, --fast {" ".join(extra)}')
    print(f'   {k} steps ({s["learning_steps"]} learning + {steps} shaping) = '
          f'{k * sc.dt:.2f} s of mission in {s["wall_time_s"]:.1f} s wall (incl. start-up)'
          f' -> real-time factor >= {k * sc.dt / s["wall_time_s"]:.3f}')


def _descendants(table, root):
    """Return the pids of ``root``'s descendants in a :func:`_proc_table` table."""
    kids, frontier = set(), {root}
    while frontier:
        frontier = {p for p, (pp, _, _) in table.items() if pp in frontier} - kids
        kids |= frontier
    return kids


def _proc_table():
    """Return ``{pid: (ppid, cpu_s, cmdline)}`` of every process, read from /proc."""
    tick = os.sysconf('SC_CLK_TCK')
    out = {}
    for name in os.listdir('/proc'):
        if not name.isdigit():
            continue
        try:
            with open(f'/proc/{name}/stat', encoding='ascii', errors='replace') as fh:
                stat = fh.read()
            with open(f'/proc/{name}/cmdline', 'rb') as fh:
                cmd = fh.read().split(b'\0')
        except OSError:
            continue
        fields = stat[stat.rindex(')') + 2:].split()
        # fields[1] is the ppid; utime and stime are fields 14 and 15 of stat (1-based).
        out[int(name)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / tick,
                          [c.decode(errors='replace') for c in cmd if c])
    return out


def _node_name(cmd):
    for arg in cmd:
        if arg.startswith('__node:='):
            return arg.split('=', 1)[1]
    for arg in cmd:
        if arg.startswith('infopath_ros.'):
            return arg.rsplit('.', 1)[-1]
    return os.path.basename(cmd[0]) if cmd else '?'


def _polled_launch(args, out_dir, root=ROOT, markers=False, period=0.1, timeout=900.0):
    """
    Run ``infopath launch`` with the code of ``root`` and poll its processes' CPU.

    Polls /proc every ``period`` s for the launcher's descendants (user + system time); a
    process's CPU after its last poll is not counted. The launcher's log goes to a file: a
    pipe nobody reads while polling would fill and stop the launcher. After ``timeout`` s
    of wall time the launcher is stopped (SIGTERM). Returns ``code`` (the launcher's exit
    code), ``log`` (its stderr), ``wall`` [s] and ``procs``: ``{pid: {'cmd': command
    line, 't': [steady s], 'cpu': [s]}}``.
    """
    cmd = _launch_cmd(args, out_dir, markers=markers)
    env = dict(os.environ, PYTHONPATH=root)
    procs = {}
    with open(os.path.join(out_dir, 'launch.log'), 'w+', encoding='utf-8') as log:
        t0 = time.monotonic()
        proc = subprocess.Popen(cmd, cwd=root, env=env, stdout=subprocess.DEVNULL, stderr=log)
        while proc.poll() is None:
            if time.monotonic() - t0 > timeout:
                proc.terminate()
                proc.wait(60)
                break
            table = _proc_table()
            now = time.monotonic()
            for pid in _descendants(table, proc.pid):
                _, cpu, cmdl = table[pid]
                p = procs.setdefault(pid, {'cmd': cmdl, 't': [], 'cpu': []})
                # An exited, not yet reaped process has no command line: keep the first.
                p['cmd'] = p['cmd'] or cmdl
                p['t'].append(now)
                p['cpu'].append(cpu)
            time.sleep(period)
        wall = time.monotonic() - t0
        log.seek(0)
        err = log.read()
    return {'code': proc.returncode, 'log': err, 'wall': wall, 'procs': procs}


def _cpu_between(procs, t0, t1):
    """Return ``{pid: CPU s}`` of :func:`_polled_launch`'s ``procs`` between steady ``t0, t1``."""
    return {pid: float(np.interp(t1, p['t'], p['cpu']) - np.interp(t0, p['t'], p['cpu']))
            for pid, p in procs.items()}


def cpu_split(scenario, steps, sets=()):
    """
    Part 3: where the graph's CPU goes, one process per node, ``--fast`` (no pacing).

    Each process's last CPU time polled (:func:`_polled_launch`): the shares are lower
    bounds, the total within one poll period per process.
    """
    from infopath_ros.core.scenario import load_scenario

    sc = load_scenario(os.path.join(ROOT, scenario))
    with tempfile.TemporaryDirectory() as d:
        run = _polled_launch([scenario, *sets, '--fast', '--set',
                              f'phases.shaping_steps={steps}'], d)
        if run['code'] != 0:
            print(run['log'][-2000:])
            return
        s = json.load(open(os.path.join(d, 'summary.json')))
    k = s['final_step']
    per = {}
    for p in run['procs'].values():
        name = _node_name(p['cmd'])
        per[name] = per.get(name, 0.0) + p['cpu'][-1]
    total = sum(per.values())
    print(f'== CPU split, {scenario} --fast, one process per node: {k} steps '
          f'({s["learning_steps"]} learning + {steps} shaping) in {run["wall"]:.1f} s wall')
    print(f'   {total:.1f} s of CPU = {1e3 * total / max(k, 1):.1f} ms per {1e3 * sc.dt:.0f} ms '
          f'step (2 cores give {2e3 * sc.dt:.0f} ms)')
    for name, cpu in sorted(per.items(), key=lambda kv: -kv[1]):
        print(f'   {name:<24}{cpu:>7.1f} s  {100 * cpu / total:>5.1f} %  '
              f'{1e3 * cpu / max(k, 1):>6.2f} ms/step')


def _message_counts(log_dir):
    """Return every node's ``message counts`` line in the run's logs (``ros.node``)."""
    out = []
    for name in sorted(os.listdir(log_dir)):
        with open(os.path.join(log_dir, name), encoding='utf-8', errors='replace') as fh:
            for line in fh:
                _, sep, rest = line.partition(MESSAGE_COUNTS)
                if sep:
                    try:
                        out.append(json.loads(rest))
                    except ValueError:
                        pass        # a line cut off by a killed process
    return out


def _topic_key(topic):
    """Return the topic without its robot namespace: ``robot2/waypoints`` -> ``waypoints``."""
    parts = topic.strip('/').split('/')
    return '/'.join(parts[1:]) if parts[0].startswith('robot') and parts[0][5:].isdigit() \
        else '/'.join(parts)


#: Topics that are no part of the lock step (left out of the per-step sums).
_NOT_LOCKSTEP = ('parameter_events', 'diagnostics', 'rosout')

#: The held messages (``ros.lockstep``), shown topic by topic in the markdown.
_HELD = ('waypoints', 'speed_profile', 'margin_gradient', 'adaptation_b')


def _loop_stats(log_dir, node):
    """Return the ``loop stats`` JSON node ``node`` logged at its end (``core.loops``)."""
    from infopath_ros.core.loops import stats_from_log

    for name in sorted(os.listdir(log_dir)):
        with open(os.path.join(log_dir, name), encoding='utf-8', errors='replace') as fh:
            for stats in stats_from_log(fh):
                if stats['node'] == node:
                    return stats
    return None


def deliveries(scenario, steps, sets=(), root=ROOT, learning=False):
    """
    Part 4: deliveries and publications per step, the CPU per step, the real-time factor.

    ch. 7 with ``--fast`` (no pacing), one process per node, shaping from step 0
    (``phases.learning_laps=0``) for ``steps`` steps, so every step is a shaping step;
    or with ``learning`` its learning phase alone (``phases.shaping_steps=0``: the run
    ends where shaping would start), ``steps`` unused.
    Every node logs at its end how many messages it took per topic and how many it
    published (``message counts``). The CPU (user + system of every process of the
    launch, polled from /proc every 0.1 s) is taken between robot 1's follower's first
    and last counted step (its ``loop stats``, on the same monotonic clock), so start-up
    and shut-down are left out; the real-time factor is that span's mission time over
    its wall time. ``root``: the checkout whose code runs (the before of a
    before/after). Returns a dict of the numbers, or None if the launch failed.
    """
    sets = list(sets) + (['--set', 'phases.shaping_steps=0'] if learning else
                         ['--set', 'phases.learning_laps=0', '--set',
                          f'phases.shaping_steps={steps}'])
    with tempfile.TemporaryDirectory() as d:
        run = _polled_launch([scenario, *sets, '--fast'], d, root=root)
        if run['code'] != 0:
            print(run['log'][-2000:])
            return None
        s = json.load(open(os.path.join(d, 'summary.json')))
        counts = _message_counts(os.path.join(d, 'logs'))
        loop = _loop_stats(os.path.join(d, 'logs'), '/robot1/follower')
    span = loop['last'] - loop['first']
    cpu = sum(_cpu_between(run['procs'], loop['first'], loop['last']).values())
    n = max(loop['n'] - 1, 1)
    recv, sent = {}, {}
    for row in counts:
        for table, got in ((recv, row['received']), (sent, row['sent'])):
            for topic, m in got.items():
                key = _topic_key(topic)
                table[key] = table.get(key, 0) + m
    k = max(s['final_step'], 1)
    lock = {t: v for t, v in recv.items() if t not in _NOT_LOCKSTEP}
    pubs = {t: v for t, v in sent.items() if t not in _NOT_LOCKSTEP}
    return {'steps': s['final_step'], 'complete': s['complete'],
            'deliveries': sum(lock.values()) / k, 'publications': sum(pubs.values()) / k,
            'received': {t: v / k for t, v in recv.items()},
            'sent': {t: v / k for t, v in sent.items()},
            'cpu_ms': 1e3 * cpu / n, 'rtf': n * 0.01 / max(span, 1e-9), 'nodes': len(counts)}


def _print_deliveries(label, r):
    print(f'== {label}: {r["steps"]} steps (complete: {r["complete"]}), {r["nodes"]} nodes: '
          f'{r["deliveries"]:.1f} deliveries and {r["publications"]:.1f} publications per '
          f'step; CPU {r["cpu_ms"]:.1f} ms per step; real-time factor {r["rtf"]:.3f} (--fast)')
    for t in sorted(set(r['received']) | set(r['sent']), key=lambda t: -r['received'].get(t, 0)):
        if t not in _NOT_LOCKSTEP:
            print(f'   {t:<28} delivered {r["received"].get(t, 0):>6.2f}  '
                  f'published {r["sent"].get(t, 0):>6.2f} per step')


def _commit(root):
    res = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=root, capture_output=True,
                         text=True)
    return res.stdout.strip() or '?'


def _markdown(rows, steps, scenario, before, schedule, load, learning=False):
    """Return the markdown of part 4 (before/after x 1:1/schedule), stamped."""
    stamp = time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())
    load = f'{load[0]:.0f} at the start, {os.getloadavg()[0]:.0f} at the end'
    what = f'before = `{_commit(before)}`, after = `{_commit(ROOT)}`' if before \
        else f'commit `{_commit(ROOT)}`'
    lengths = ', '.join(f'{rate}: {r["steps"]} steps' for (label, rate), r in rows
                        if label == 'after')
    phase = (f'its learning phase ({lengths})' if learning
             else f'shaping from step 0 for {steps} steps')
    out = [f'<!-- generated by bench/bench_graph.py --deliveries {steps} --schedule {schedule}'
           f'{" --learning" if learning else ""}{" --before DIR" if before else ""} '
           f'--markdown on {stamp}, {what}; do not edit by hand -->',
           '',
           f'`{scenario}`, one process per node, `--fast`, {phase}; {what}; {stamp}, on the '
           f'2-core machine (load average {load}: the CPU and the real-time factor depend on '
           'what else runs; the counts are exact).',
           '',
           '| code | schedule P:Q | deliveries / step | publications / step | CPU / step '
           '(all graph processes) | real-time factor |',
           '|---|---|---|---|---|---|']
    for (label, rate), r in rows:
        out.append(f'| {label} | {rate} | {r["deliveries"]:.1f} | {r["publications"]:.1f} | '
                   f'{r["cpu_ms"]:.1f} ms | {r["rtf"]:.3f} |')
    out += ['', 'The held messages, deliveries (publications) per step:', '',
            '| code | schedule P:Q | ' + ' | '.join(f'`{t}`' for t in _HELD) + ' |',
            '|---|---|' + '---|' * len(_HELD)]
    for (label, rate), r in rows:
        out.append(f'| {label} | {rate} | ' + ' | '.join(
            f'{r["received"].get(t, 0):.2f} ({r["sent"].get(t, 0):.2f})' for t in _HELD) + ' |')
    return '\n'.join(out) + '\n'


#: A robot's own nodes (goal 3): what its companion computer runs.
ROBOT_NODES = ('follower', 'path_controller', 'adaptation', 'persistent')

#: The goals' targets (the issue on the real-time graph), checked on each side's run.
TARGETS = {'rtf_ch7': 0.99, 'late_share': 0.01, 'hold_s': 0.100, 'latency_p99_s': 0.010,
           'rtf_team_floor': 0.5, 'rtf_team_aim': 1.0, 'own_ms': 2.5}


def proc_nodes(cmd):
    """
    Return the ``(namespace, node)`` pairs a process of a launch runs, from its command line.

    A node's own process names them in ``-r __ns:=/robot1 -r __node:=follower`` (no
    ``__ns``: the root namespace, ``''``); a ``--compose`` group
    (``infopath_ros.graph.group EXE:NAME:/NS:PARAMS ...``) in its arguments; any other
    process (the launcher's helpers) runs none.
    """
    if 'infopath_ros.graph.group' in cmd:
        items = cmd[cmd.index('infopath_ros.graph.group') + 1:]
        return [(ns.strip('/'), name) for _, name, ns, _ in
                (i.split(':', 3) for i in items if i.count(':') >= 3)]
    got = {k: a.split('=', 1)[1].strip('/') for a in cmd for k in ('__ns', '__node')
           if a.startswith(f'{k}:=')}
    return [(got.get('__ns', ''), got['__node'])] if '__node' in got else []


def own_cpu(cpu, cmds, own=ROBOT_NODES):
    """
    Split a launch's CPU by owner: each robot's own nodes, the team's nodes, the rest.

    ``cpu``: ``{pid: CPU s}``; ``cmds``: ``{pid: command line}``. A process counts for
    robot ``robot<r>`` when it runs only nodes of that namespace and is either a group (a
    ``--compose robot`` process: the robot's computer) or one node named in ``own``; for
    the team when all its nodes are in the root namespace (keyed by node name, a group by
    its names joined with ``+``); anything else (a robot's other nodes, helpers) under
    ``other``. Returns ``{'robots': {ns: s}, 'team': {name: s}, 'other': {name: s}}``,
    robots in the order of their number.
    """
    out = {'robots': {}, 'team': {}, 'other': {}}
    for pid, s in cpu.items():
        nodes = proc_nodes(cmds[pid])
        spaces = {ns for ns, _ in nodes}
        group = len(nodes) > 1 or 'infopath_ros.graph.group' in cmds[pid]
        if len(spaces) == 1 and next(iter(spaces)).startswith('robot') \
                and (group or nodes[0][1] in own):
            where, key = 'robots', next(iter(spaces))
        elif spaces == {''}:
            where, key = 'team', '+'.join(n for _, n in nodes)
        else:
            where, key = 'other', '+'.join(f'{ns}/{n}' for ns, n in nodes) or \
                _node_name(cmds[pid])
        out[where][key] = out[where].get(key, 0.0) + s
    out['robots'] = dict(sorted(out['robots'].items(), key=lambda kv: int(kv[0][5:] or 0)))
    return out


def _failed(run, what):
    """Return the row of a launch that failed: what, its exit code and its last log line."""
    lines = [x for x in run['log'].splitlines() if x.strip()]
    return {'error': f'{what}: launch exited with code {run["code"]}'
                     f'{": " + lines[-1][-300:] if lines else ""}'}


def _steady(run, run_dir, dt):
    """
    Return the steady-state numbers of a launch: span, steps, real-time factor, CPU split.

    The span runs from robot 1's follower's first to its last counted step (its ``loop
    stats``, steady clock); ``steps`` is the number of intervals in it (``n - 1``), the
    real-time factor ``steps * dt / span``; the CPU of every process in the span is split
    by :func:`own_cpu` and given in ms per step (``own_ms``: per robot; ``team_ms``,
    ``other_ms``: per process) and as the share of the machine's cores used
    (``cores_used``: CPU over span over ``os.cpu_count()``). None if robot 1's follower
    logged no loop stats.
    """
    loop = _loop_stats(os.path.join(run_dir, 'logs'), '/robot1/follower')
    if loop is None or loop.get('first') is None or loop['n'] < 2:
        return None
    span, n = loop['last'] - loop['first'], loop['n'] - 1
    cpu = _cpu_between(run['procs'], loop['first'], loop['last'])
    split = own_cpu(cpu, {pid: p['cmd'] for pid, p in run['procs'].items()})
    ms = {k: {name: 1e3 * s / n for name, s in v.items()} for k, v in split.items()}
    own = list(ms['robots'].values())
    return {'span_s': span, 'steps': n, 'rtf': n * dt / max(span, 1e-9),
            'own_ms': ms['robots'], 'own_ms_max': max(own) if own else None,
            'own_ms_mean': sum(own) / len(own) if own else None,
            'team_ms': ms['team'], 'other_ms': ms['other'],
            'cores_used': sum(cpu.values()) / max(span, 1e-9) / (os.cpu_count() or 1)}


def _loops(summary):
    """Return the worst follower's late share and the longest hold (None: not measured)."""
    loops = summary.get('loops') or {}
    rows = [r for r in loops.get('rows', [])
            if r['loop'] == 'control' and r.get('late_share') is not None]
    worst = max(rows, key=lambda r: r['late_share']) if rows else None
    hold = loops.get('longest_hold')
    # No loops at all (a checkout older than the loop report): the hold was not measured.
    return {'late_share': worst['late_share'] if worst else None,
            'late_causes': worst.get('late_causes') if worst else None,
            'hold_s': (hold['s'] if hold else 0.0) if loops else None,
            'hold': (f'{hold["node"]} at step {hold["step"]} for {", ".join(hold["for"])}'
                     if hold else None)}


def _goal_launch(root, scenario, args, observe=False):
    """
    Run one goal's launch of ``scenario`` with the code of ``root``, markers on.

    Returns the numbers every goal's run has (``complete``, ``safety_violations``,
    ``final_step``, :func:`_loops`, :func:`_steady`, ``wall_s``) and, with ``observe``
    (an rclpy observer in this process: a system-clock run), ``timing``
    (:func:`setpoint_timing`); or ``{'error': ...}``.
    """
    from infopath_ros.core.scenario import load_scenario

    sc = load_scenario(os.path.join(root, scenario))

    def launch():
        return _polled_launch([scenario, *args, '--timeout', '600'], d, root=root,
                              markers=True, period=0.25)

    with tempfile.TemporaryDirectory() as d:
        run, rec = _observed(sc.n_robots, launch) if observe else (launch(), None)
        if run['code'] != 0 or not os.path.exists(os.path.join(d, 'summary.json')):
            return _failed(run, scenario)
        summary = json.load(open(os.path.join(d, 'summary.json')))
        steady = _steady(run, d, sc.dt)
        timing = setpoint_timing(rec, sc.n_robots, _epoch(d), sc.dt) if observe else None
    if steady is None:
        return {'error': f"{scenario}: robot 1's follower logged no loop stats"}
    out = {'complete': summary['complete'], 'safety_violations': summary['safety_violations'],
           'final_step': summary['final_step'], **_loops(summary), **steady,
           'wall_s': run['wall']}
    if observe:
        out['timing'] = timing
    return out


def goal_ch7(root, scenario, startup):
    """
    Goals 1 and 3 (ch. 7): the default mission on the system clock, one process per node.

    The whole mission (learning, then the configured shaping steps, on its default
    schedule), the kinematic backend, step 0 ``startup`` s after the launch; an rclpy
    observer in this process records every setpoint and mocap pose. Returns the run's
    numbers (:data:`GOALS_WHAT`) or ``error``.
    """
    r = _goal_launch(root, scenario, ['--startup-s', str(startup)], observe=True)
    if 'error' in r:
        return r
    ok = [t for t in r.pop('timing').values() if t is not None]
    lat = np.concatenate([t['latency'] for t in ok]) if ok else np.array([])
    cycles = sum(t['cycles'] for t in ok)
    return {**r, 'latency_p50_s': _pct(lat, 50), 'latency_p99_s': _pct(lat, 99),
            'latency_n': int(len(lat)),
            'observer_late_share': sum(t['late'] for t in ok) / cycles if cycles else None}


def goal_team(root, scenario, steps, startup, fast):
    """
    Goal 2 (``fast`` False) or goal 3's ch. 5 run (``fast`` True): the team, ``--compose robot``.

    Shaping from step 0 (``phases.learning_laps=0``) for ``steps`` steps on the default
    schedule, one process per robot and one for the team; on the system clock (step 0
    ``startup`` s after the launch) or ``--fast``. Returns the run's numbers or ``error``.
    """
    return _goal_launch(root, scenario, [
        '--compose', 'robot', '--set', 'phases.learning_laps=0', '--set',
        f'phases.shaping_steps={steps}', *(['--fast'] if fast else ['--startup-s', str(startup)])])


def _fmt(x, f, unit=''):
    return '—' if x is None or (isinstance(x, float) and not np.isfinite(x)) \
        else f'{x:{f}}{unit}'


#: The table rows of the goals: (runs, what, target, value text, met), the last two of a
#: side's ``{run: numbers}``.
GOAL_ROWS = (
    (('ch7',), 'ch. 7 graph: real-time factor (complete, safety violations)',
     '≥ 0.99 (yes, 0)',
     lambda R: f'{_fmt(R["ch7"]["rtf"], ".3f")} ({"yes" if R["ch7"]["complete"] else "no"}, '
               f'{R["ch7"]["safety_violations"]})',
     lambda R: R['ch7']['rtf'] >= TARGETS['rtf_ch7'] and R['ch7']['complete']
     and R['ch7']['safety_violations'] == 0),
    (('ch7',), 'ch. 7 graph: late control cycles at 100 Hz (worst robot)', '≤ 1 %',
     lambda R: _fmt(None if R['ch7']['late_share'] is None else 100 * R['ch7']['late_share'],
                    '.1f', ' %'),
     lambda R: R['ch7']['late_share'] is not None
     and R['ch7']['late_share'] <= TARGETS['late_share']),
    (('ch7',), 'ch. 7 graph: longest hold of a robot', '≤ 100 ms',
     lambda R: _fmt(None if R['ch7']['hold_s'] is None else 1e3 * R['ch7']['hold_s'], '.0f',
                    ' ms'),
     lambda R: R['ch7']['hold_s'] is not None and R['ch7']['hold_s'] <= TARGETS['hold_s']),
    (('ch7',), 'ch. 7 graph: mocap pose → setpoint latency p99', '≤ 10 ms',
     lambda R: _fmt(1e3 * R['ch7']['latency_p99_s'], '.1f', ' ms'),
     lambda R: bool(R['ch7']['latency_p99_s'] <= TARGETS['latency_p99_s'])),
    (('team',), 'ch. 5 team (10 robots, `--compose robot`): real-time factor (cores used)',
     '≥ 0.5, aim 1',
     lambda R: f'{_fmt(R["team"]["rtf"], ".2f")} '
               f'({_fmt(100 * R["team"]["cores_used"], ".0f", " %")})',
     lambda R: R['team']['rtf'] >= TARGETS['rtf_team_floor']),
    (('ch7', 'own5'), "a robot's own CPU per 10 ms step, worst robot: ch. 7; ch. 5 `--fast`",
     '≤ 2.5 ms',
     lambda R: f'{_fmt(R["ch7"]["own_ms_max"], ".2f", " ms")}; '
               f'{_fmt(R["own5"]["own_ms_max"], ".2f", " ms")}',
     lambda R: all(R[k]['own_ms_max'] is not None and R[k]['own_ms_max'] <= TARGETS['own_ms']
                   for k in ('ch7', 'own5'))),
)


def goal_rows(runs):
    """
    Return the goals' table rows from ``runs`` (``{run: {side: numbers}}``, see :func:`goals`).

    Each row: ``goal``, ``target``, and per side (``before``, ``after``) the value as text
    and whether it meets the target (``met_<side>``; None where a launch the row needs
    failed: its text says which).
    """
    sides = list(dict.fromkeys(side for by in runs.values() for side in by))
    rows = []
    for need, what, target, text, met in GOAL_ROWS:
        row = {'goal': what, 'target': target}
        for side in sides:
            got = {k: runs.get(k, {}).get(side, {'error': 'not run'}) for k in need}
            failed = [k for k, r in got.items() if 'error' in r]
            row[side] = f'launch failed ({", ".join(failed)})' if failed else text(got)
            row[f'met_{side}'] = None if failed else bool(met(got))
        rows.append(row)
    return rows


def _tree(root):
    """Return ``{'root', 'commit', 'dirty'}`` of the checkout ``root``."""
    res = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no'], cwd=root,
                         capture_output=True, text=True)
    return {'root': root, 'commit': _commit(root), 'dirty': bool(res.stdout.strip())}


def goals(before=None, team_steps=300, startup=10.0, say=print):
    """
    Run the three goals' launches, the before's and the after's interleaved; return the JSON.

    Each launch runs once per side, the before's first; a launch that fails gives its
    run ``error`` (and its rows "launch failed"), never a number.
    """
    sides = ([('before', before)] if before else []) + [('after', ROOT)]
    doc = {'generated_by': 'bench/bench_graph.py --goals', 'date':
           time.strftime('%Y-%m-%dT%H:%M:%S+00:00', time.gmtime()),
           'sides': {side: _tree(root) for side, root in sides},
           'host': {'cpus': os.cpu_count(), 'load_start': os.getloadavg()[0]},
           'team_steps': team_steps, 'startup_s': startup, 'targets': TARGETS,
           'what': GOALS_WHAT, 'runs': {}}
    plan = (('ch7', lambda root: goal_ch7(root, 'config/ch7_hardware.yaml', startup)),
            ('team', lambda root: goal_team(root, 'config/ch5_multi_pic.yaml', team_steps,
                                            startup, fast=False)),
            ('own5', lambda root: goal_team(root, 'config/ch5_multi_pic.yaml', team_steps,
                                            startup, fast=True)))
    for run, fn in plan:
        for side, root in sides:
            t0, load = time.process_time(), os.getloadavg()[0]
            r = fn(root)
            r['load_start'] = load
            r['bench_cpu_s'] = time.process_time() - t0
            doc['runs'].setdefault(run, {})[side] = r
            say(f'== goals {run} {side}: ' + json.dumps(r, default=float))
    doc['host']['load_end'] = os.getloadavg()[0]
    doc['rows'] = goal_rows(doc['runs'])
    return doc


#: What each number of ``--goals`` is (written into its JSON).
GOALS_WHAT = {
    'ch7': 'goals 1 and 3: config/ch7_hardware.yaml as configured (learning, then its '
           'shaping steps on its default schedule), one process per node, system clock, '
           'kinematic backend, markers on, step 0 startup_s after the launch',
    'team': 'goal 2: config/ch5_multi_pic.yaml, --compose robot (one process per robot, '
            'one for the team), system clock, shaping from step 0 for team_steps steps on '
            'its default schedule',
    'own5': "goal 3, ch. 5: as 'team' but --fast (unpaced)",
    'span_s, steps': "from robot 1's follower's first to its last counted step (its loop "
                     'stats, steady clock), and the step intervals in it',
    'rtf': 'real-time factor: steps * dt / span_s',
    'late_share': "the worst follower's late control cycles (advanced more than dt after "
                  "their step time: the follower's own count, summary.json loops)",
    'observer_late_share': "the same counted at the bench's rclpy observer (setpoint "
                           'arrival more than dt after its stamp), all robots',
    'late_causes': "that follower's late cycles by cause (core.loops: waiting for an "
                   'input, behind after a late cycle, or woken late; None: a checkout '
                   'older than the tally)',
    'hold_s, hold': 'the longest time a follower saw a step due with an input missing, '
                    'and what it waited for (summary.json loops.longest_hold; 0: none)',
    'latency_p50_s, latency_p99_s': "from the mocap pose of step k to robot's setpoint "
                                    'of step k + 1, both as they arrive at the observer, '
                                    'all robots',
    'own_ms': "CPU (user + system, /proc, every 0.25 s, interpolated to the span's ends) "
              "per step of each robot's own processes: with one process per node its "
              'follower, path_controller, adaptation and persistent; with --compose robot '
              'its group process',
    'team_ms, other_ms': 'the same per team process (a group: its nodes joined by +) and '
                         "for the rest (a robot's other nodes, helpers)",
    'cores_used': "every launch process's CPU over span_s, over the host's CPUs: on a "
                  'shared host the share it got, not only the share it needed',
    'load_start': "the host's 1-minute load average as the run started",
    'bench_cpu_s': "the bench process's own CPU during the run (the observer, the polling)",
    'rows': 'the table of bench/readme_results.py: value text and met per side',
}


def main(argv=None):
    # The whole docstring: it says what each part's and each goal's numbers are.
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--scenario', default='config/ch7_hardware.yaml')
    p.add_argument('--duration', type=float, default=6.0)
    p.add_argument('--startup', type=float, default=10.0)
    p.add_argument('--team-steps', type=int, default=20)
    p.add_argument('--skip-team', action='store_true')
    p.add_argument('--cpu-split', type=int, metavar='SHAPING_STEPS', default=0,
                   help='also run part 3: the CPU per node over learning and this many '
                        'shaping steps, --fast')
    p.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                   help='a scenario override for every launch, e.g. the multi-rate schedule '
                        'phases.shaping_every=5 (as infopath launch --set)')
    p.add_argument('--deliveries', type=int, metavar='STEPS', default=0,
                   help='run only part 4: deliveries, publications and CPU per step over '
                        'this many shaping steps, --fast, at 1:1 and at --schedule')
    p.add_argument('--learning', action='store_true',
                   help='part 4 over the learning phase alone (STEPS unused)')
    p.add_argument('--schedule', default='5:5', metavar='P:Q',
                   help='part 4: phases.shaping_every and persistent.profile_every')
    p.add_argument('--before', metavar='DIR',
                   help='part 4 and --goals: also run the code of this checkout (the before), '
                        'interleaved with the after')
    p.add_argument('--goals', action='store_true',
                   help="run only the real-time graph's three goals' launches (above; each "
                        'number is described again in the JSON\'s "what")')
    p.add_argument('--goal-steps', type=int, default=300, metavar='STEPS',
                   help="--goals: the ch. 5 team's shaping steps (goals 2 and 3)")
    p.add_argument('--json', metavar='FILE',
                   help='--goals: write the rows, runs, targets, commits and load here '
                        '(docs/graph_goals.json, which bench/readme_results.py reads)')
    p.add_argument('--markdown', action='store_true',
                   help='part 4: also print its tables as markdown, stamped with the date '
                        'and the commits (docs/graph.md, "Held messages")')
    a = p.parse_args(argv)
    sets = sum((['--set', x] for x in a.set), [])
    if a.goals:
        doc = goals(a.before, a.goal_steps, a.startup)
        for row in doc['rows']:
            print(f'   {row["goal"]:<72} {row["target"]:<16} ' + '  '.join(
                f'{side} {row[side]} (met: {row[f"met_{side}"]})' for side in doc['sides']))
        if a.json:
            with open(a.json, 'w', encoding='utf-8') as fh:
                json.dump(doc, fh, indent=1, default=float)
                fh.write('\n')
        return 0
    if a.deliveries:
        def sched(P, Q):
            return ['--set', f'phases.shaping_every={P}', '--set', f'persistent.profile_every={Q}']

        # 1:1 is set, not left to the scenario: ch. 7's own default is 5:5.
        rows, load = [], os.getloadavg()
        for label, root in ([('before', a.before)] if a.before else []) + [('after', ROOT)]:
            for rate, extra in (('1:1', sched(1, 1)), (a.schedule, sched(*a.schedule.split(':')))):
                r = deliveries(a.scenario, a.deliveries, sets + extra, root=root,
                               learning=a.learning)
                if r is None:
                    return 1
                _print_deliveries(f'{label} {rate}', r)
                rows.append(((label, rate), r))
        if a.markdown:
            print(_markdown(rows, a.deliveries, a.scenario, a.before, a.schedule, load,
                            learning=a.learning))
        return 0
    part1(a.scenario, a.duration, a.startup, sets)
    if a.cpu_split:
        cpu_split(a.scenario, a.cpu_split, sets)
    if not a.skip_team:
        team = 'config/ch5_multi_pic.yaml'
        if not os.path.exists(os.path.join(ROOT, team)):
            team = 'config/ch4_multi_ipc.yaml'
        part2(team, a.team_steps, ['--compose', 'robot'], sets)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
