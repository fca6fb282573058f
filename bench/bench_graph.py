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

* per robot, from every ``setpoint`` (stamp ``t_k``, arrival at the observer): the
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
"""

import argparse
import functools
import json
import os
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


def _observer(n_robots, stop, out):
    """Record setpoint and mocap arrival times until ``stop`` is set."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import SingleThreadedExecutor

    from infopath_ros.ros import conversions as cv
    from infopath_ros.ros.qos import COMMAND, STATE

    rclpy.init()
    node = rclpy.create_node('bench_observer')
    for j in range(1, n_robots + 1):
        for topic, qos in (('setpoint', COMMAND), ('mocap/pose', STATE)):
            rec = out.setdefault((j, topic), [])
            node.create_subscription(
                PoseStamped, f'robot{j}/{topic}',
                lambda m, rec=rec: rec.append((cv.from_stamp(m.header.stamp), time.time())),
                qos)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    while not stop.is_set():
        ex.spin_once(timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()


def _launch_cmd(args, out_dir):
    return [sys.executable, '-m', 'infopath_ros.graph.launch', *args, '--out', out_dir,
            '--no-markers']


def _launch(args, out_dir):
    cmd = _launch_cmd(args, out_dir)
    t0 = time.time()
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    return res, time.time() - t0


def _pct(x, q):
    return float(np.percentile(x, q)) if len(x) else float('nan')


def part1(scenario, duration, startup, sets=()):
    from infopath_ros.core.scenario import load_scenario

    sc = load_scenario(os.path.join(ROOT, scenario))
    N, dt = sc.n_robots, sc.dt
    rec = {}
    stop = threading.Event()
    th = threading.Thread(target=_observer, args=(N, stop, rec), daemon=True)
    th.start()
    with tempfile.TemporaryDirectory() as d:
        res, wall = _launch([scenario, *sets, '--duration', str(duration), '--startup-s',
                             str(startup)], d)
        stop.set()
        th.join(5)
        if res.returncode != 0:
            print(res.stderr[-2000:])
            return
        import yaml

        with open(os.path.join(d, 'params', 'robot1.follower.yaml')) as f:
            epoch = yaml.safe_load(f)['/robot1/follower']['ros__parameters']['epoch_s']
        summary = json.load(open(os.path.join(d, 'summary.json')))
    print(f'== {scenario}: {N} robots at real time, dt = {dt} s, {duration} s of mission')
    print(f'   steps flown: {summary["steps_seen"]}, learning steps: '
          f'{summary["learning_steps"]}')
    late_all, lat_all = [], []
    for j in range(1, N + 1):
        sp = sorted(set(rec.get((j, 'setpoint'), [])))
        mc = sorted(set(rec.get((j, 'mocap/pose'), [])))
        if len(sp) < 3:
            print(f'   robot{j}: too few setpoints ({len(sp)})')
            continue
        st = np.array([s for s, _ in sp])
        arr = np.array([a for _, a in sp])
        late = arr - st
        # Step 0 is sent at start-up, before the epoch; count the cycles from step 1.
        cyc = st > epoch + 0.5 * dt
        n_late = int(np.count_nonzero(late[cyc] > dt))
        jit = np.abs(np.diff(arr[cyc]) - dt)
        print(f'   robot{j}: {cyc.sum()} cycles, late {n_late} '
              f'({100.0 * n_late / max(cyc.sum(), 1):.1f} %), lateness p50 '
              f'{1e3 * _pct(late[cyc], 50):.1f} ms p99 {1e3 * _pct(late[cyc], 99):.1f} ms; '
              f'jitter p50 {1e3 * _pct(jit, 50):.2f} ms p99 {1e3 * _pct(jit, 99):.2f} ms '
              f'max {1e3 * jit.max():.1f} ms')
        late_all.append((n_late, int(cyc.sum())))
        # mocap pose k -> setpoint k + 1
        sp_by = {round((s - epoch) / dt): a for s, a in sp}
        lat = [sp_by[round((s - epoch) / dt) + 1] - a for s, a in mc
               if round((s - epoch) / dt) + 1 in sp_by]
        lat = np.array([x for x in lat if x >= 0])
        lat_all.extend(lat.tolist())
        print(f'           latency mocap pose -> setpoint p50 {1e3 * _pct(lat, 50):.1f} ms '
              f'p99 {1e3 * _pct(lat, 99):.1f} ms')
    st_all = [s for j in range(1, N + 1) for s, _ in rec.get((j, 'setpoint'), [])]
    if st_all:
        last = max(st_all)
        arr_last = max(a for j in range(1, N + 1) for s, a in rec.get((j, 'setpoint'), [])
                       if s == last)
        rtf = (last - epoch) / max(arr_last - epoch, 1e-9)
        print(f'   real-time factor {rtf:.3f}; late cycles overall '
              f'{100.0 * sum(a for a, _ in late_all) / max(sum(b for _, b in late_all), 1):.1f} %'
              f'; launch wall {wall:.1f} s')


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


def cpu_split(scenario, steps, sets=()):
    """
    Part 3: where the graph's CPU goes, one process per node, ``--fast`` (no pacing).

    Polls /proc every 0.1 s for the launcher's descendants and keeps each one's last
    CPU time (user + system); a process's CPU after its last poll is not counted, so the
    shares are lower bounds, the total within one poll period per process.
    """
    from infopath_ros.core.scenario import load_scenario

    sc = load_scenario(os.path.join(ROOT, scenario))
    with tempfile.TemporaryDirectory() as d:
        cmd = _launch_cmd([scenario, *sets, '--fast', '--set', f'phases.shaping_steps={steps}'],
                          d)
        # The launcher's log goes to a file: a pipe nobody reads while polling would fill
        # and stop the launcher.
        log = open(os.path.join(d, 'launch.log'), 'w+', encoding='utf-8')
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=log)
        seen = {}
        t0 = time.time()
        while proc.poll() is None:
            table = _proc_table()
            kids = _descendants(table, proc.pid)
            for pid in kids:
                _, cpu, cmdl = table[pid]
                # An exited, not yet reaped process has no command line: keep its name.
                name = seen[pid][1] if pid in seen and not cmdl else _node_name(cmdl)
                seen[pid] = (cpu, name)
            time.sleep(0.1)
        wall = time.time() - t0
        log.seek(0)
        err = log.read()
        log.close()
        if proc.returncode != 0:
            print(err[-2000:])
            return
        s = json.load(open(os.path.join(d, 'summary.json')))
    k = s['final_step']
    per = {}
    for cpu, name in seen.values():
        per[name] = per.get(name, 0.0) + cpu
    total = sum(per.values())
    print(f'== CPU split, {scenario} --fast, one process per node: {k} steps '
          f'({s["learning_steps"]} learning + {steps} shaping) in {wall:.1f} s wall')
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


def deliveries(scenario, steps, sets=(), root=ROOT):
    """
    Part 4: deliveries and publications per step, the CPU per step, the real-time factor.

    ch. 7 with ``--fast`` (no pacing), one process per node, shaping from step 0
    (``phases.learning_laps=0``) for ``steps`` steps, so every step is a shaping step.
    Every node logs at its end how many messages it took per topic and how many it
    published (``message counts``). The CPU (user + system of every process of the
    launch, polled from /proc every 0.1 s) is taken between robot 1's follower's first
    and last counted step (its ``loop stats``, on the same monotonic clock), so start-up
    and shut-down are left out; the real-time factor is that span's mission time over
    its wall time. ``root``: the checkout whose code runs (the before of a
    before/after). Returns a dict of the numbers, or None if the launch failed.
    """
    sets = list(sets) + ['--set', 'phases.learning_laps=0']
    with tempfile.TemporaryDirectory() as d:
        cmd = _launch_cmd([scenario, *sets, '--fast', '--set', f'phases.shaping_steps={steps}'],
                          d)
        env = dict(os.environ, PYTHONPATH=root)
        log = open(os.path.join(d, 'launch.log'), 'w+', encoding='utf-8')
        proc = subprocess.Popen(cmd, cwd=root, env=env, stdout=subprocess.DEVNULL, stderr=log)
        last, trace = {}, []
        while proc.poll() is None:
            table = _proc_table()
            kids = _descendants(table, proc.pid)
            for pid in kids:
                last[pid] = table[pid][1]
            trace.append((time.monotonic(), sum(last.values())))
            time.sleep(0.1)
        log.seek(0)
        err = log.read()
        log.close()
        if proc.returncode != 0:
            print(err[-2000:])
            return None
        s = json.load(open(os.path.join(d, 'summary.json')))
        counts = _message_counts(os.path.join(d, 'logs'))
        loop = _loop_stats(os.path.join(d, 'logs'), '/robot1/follower')
    t, c = np.array(trace).T
    span = loop['last'] - loop['first']
    cpu = float(np.interp(loop['last'], t, c) - np.interp(loop['first'], t, c))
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


def _markdown(rows, steps, scenario, before, schedule, load):
    """Return the markdown of part 4 (before/after x 1:1/schedule), stamped."""
    stamp = time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())
    load = f'{load[0]:.0f} at the start, {os.getloadavg()[0]:.0f} at the end'
    what = f'before = `{_commit(before)}`, after = `{_commit(ROOT)}`' if before \
        else f'commit `{_commit(ROOT)}`'
    out = [f'<!-- generated by bench/bench_graph.py --deliveries {steps} --schedule {schedule}'
           f'{" --before DIR" if before else ""} --markdown on {stamp}, {what}; '
           'do not edit by hand -->',
           '',
           f'`{scenario}`, one process per node, `--fast`, shaping from step 0 for {steps} '
           f'steps; {what}; {stamp}, on the 2-core machine shared with other runs (load '
           f'average {load}), so the CPU and the real-time factor are loaded numbers; the '
           'counts are exact.',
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


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n')[1])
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
    p.add_argument('--schedule', default='5:5', metavar='P:Q',
                   help='part 4: phases.shaping_every and persistent.profile_every')
    p.add_argument('--before', metavar='DIR',
                   help='part 4: also run the code of this checkout (the before)')
    p.add_argument('--markdown', action='store_true',
                   help='part 4: also print its tables as markdown, stamped with the date '
                        'and the commits (docs/graph.md, "Held messages")')
    a = p.parse_args(argv)
    sets = sum((['--set', x] for x in a.set), [])
    if a.deliveries:
        P, Q = a.schedule.split(':')
        sched = ['--set', f'phases.shaping_every={P}', '--set', f'persistent.profile_every={Q}']
        rows, load = [], os.getloadavg()
        for label, root in ([('before', a.before)] if a.before else []) + [('after', ROOT)]:
            for rate, extra in (('1:1', []), (a.schedule, sched)):
                r = deliveries(a.scenario, a.deliveries, sets + extra, root=root)
                if r is None:
                    return 1
                _print_deliveries(f'{label} {rate}', r)
                rows.append(((label, rate), r))
        if a.markdown:
            print(_markdown(rows, a.deliveries, a.scenario, a.before, a.schedule, load))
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
