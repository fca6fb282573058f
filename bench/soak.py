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
Soak: a team flies for a long time under random faults; what was lost, hit, stuck, used.

Run from the repository root (not in CI; DDS stays on loopback):

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=43 python bench/soak.py \
[--scenario config/ch5_multi_pic.yaml] [--minutes 30] [--fault-every 45] [--seed 0] \
[--arbiter central|distributed]

It starts ``infopath launch SCENARIO --compose robot --respawn 1000 --sim-time 1`` (one
process per robot, as on its own computer, plus the team's), with path shaping that
outlasts the soak, and after the clock has started injects, at exponentially distributed
intervals of mean ``--fault-every`` seconds, one fault drawn at random:

* ``pause``: SIGSTOP a process (a robot's or the team's) for 1-5 s, then SIGCONT (a robot
  that stops moving, a starved or frozen computer);
* ``kill``: SIGKILL a robot's process; the launcher restarts it after 1 s and its nodes
  take their state back from the mission's checkpoints.

With ``--arbiter distributed`` (an arbiter agent per robot; its zones need fixed paths,
so learning laps outlast the soak instead of shaping) every node has its own process (a
robot's agent and its follower must not restart together: ``arbiter_agent_node``), and
the faults hit single nodes: a pause of any node, a kill of a robot's node.

At the end it stops the run (SIGINT: the mission writes its summary) and reports:

* collisions: the mission's ``safety_violations`` (pairs of robots closer than their
  safety distance at a step, from the true poses; ``None`` when the scenario has no
  ``collision`` section, hence no safety distance) and the closest approach;
* messages lost: the mission's ``steps_lost`` (steps an observer could not get);
* deadlocks: stretches of >= ``--stall-s`` (60) seconds in which the mission's step did
  not advance while no pause was in effect (the mission logs its step every 10 s);
* restarts and recoveries: the launcher's ``restarting`` and the nodes' ``restored from
  the checkpoint`` lines (and the arbiter agents' ``rejoined at step``);
* peak memory (sum of the run's processes' RSS, and the largest single one) and CPU (the
  run's processes' CPU time over the wall time, in cores), sampled every 5 s;
* the mission's pace (steps per wall second).

Everything goes to ``--out`` (``soak.json``, the launcher's output, the run directory).
"""

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import threading
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _run_pids(params_dir):
    """Return ``{pid: cmdline}`` of the processes whose command line names ``params_dir``."""
    out = {}
    needle = params_dir.encode()
    for pid in os.listdir('/proc'):
        if not pid.isdigit():
            continue
        try:
            with open(f'/proc/{pid}/cmdline', 'rb') as f:
                cmd = f.read()
        except OSError:
            continue
        if needle in cmd:
            out[int(pid)] = cmd.replace(b'\0', b' ').decode('utf-8', 'replace')
    return out


def _group_of(cmd, params_dir):
    """
    Return the fault target of a process's command line, or None.

    A group process of ``--compose robot`` is ``team`` or ``robot<r>``; a process of one
    node (``--arbiter distributed``) is its params file's name, ``robot<r>.<node>`` or
    ``<node>`` for a team node.
    """
    if ' -m infopath_ros.graph.group ' in f' {cmd} ':
        if os.path.join(params_dir, 'mission.yaml') in cmd:
            return 'team'
        for part in cmd.split():
            if part.startswith('follower:'):
                return part.split(':')[2].strip('/')
        return None
    for part in cmd.split():
        if part.startswith(params_dir + os.sep) and part.endswith('.yaml'):
            return os.path.basename(part)[:-len('.yaml')]
    return None


def _has_collision_section(path):
    """Tell whether the scenario has safety distances (a ``collision`` section)."""
    sys.path.insert(0, ROOT)
    from infopath_ros.core.scenario import load_scenario

    return load_scenario(os.path.join(ROOT, path)).collision is not None


def _usage(pids):
    """Return (RSS bytes, CPU seconds) per pid, from /proc."""
    tick = os.sysconf('SC_CLK_TCK')
    page = os.sysconf('SC_PAGE_SIZE')
    out = {}
    for pid in pids:
        try:
            with open(f'/proc/{pid}/stat') as f:
                fields = f.read().rsplit(')', 1)[1].split()
            with open(f'/proc/{pid}/statm') as f:
                rss = int(f.read().split()[1]) * page
        except OSError:
            continue
        out[pid] = (rss, (int(fields[11]) + int(fields[12])) / tick)
    return out


class Watch(threading.Thread):
    """Read the launcher's output: the mission's step, restarts, recoveries."""

    def __init__(self, proc, log_path):
        super().__init__(daemon=True)
        self.proc, self.log = proc, open(log_path, 'w')
        self.started = threading.Event()
        self.steps = []          # (wall time, mission step)
        self.restarts = 0
        self.restored = 0
        self.rejoined = 0

    def run(self):
        for line in self.proc.stdout:
            self.log.write(line)
            if 'clock started' in line:
                self.started.set()
            elif '[mission]' in line and ']: step ' in line:
                k = int(line.split(']: step ', 1)[1].split()[0])
                self.steps.append((time.monotonic(), k))
            elif 'restarting it in' in line:
                self.restarts += 1
            elif 'restored from the checkpoint' in line:
                self.restored += 1
            elif 'rejoined at step' in line:
                self.rejoined += 1
        self.log.close()


def stalls(steps, pauses, stall_s):
    """Return the stretches (start, seconds) >= ``stall_s`` without progress, pauses aside."""
    out = []
    i = 0
    while i < len(steps):
        j = i
        while j + 1 < len(steps) and steps[j + 1][1] == steps[i][1]:
            j += 1
        t0, t1 = steps[i][0], steps[j][0]
        if t1 - t0 >= stall_s and not any(a < t1 and b > t0 for a, b in pauses):
            out.append((t0, t1 - t0))
        i = j + 1
    return out


def main(argv=None):
    """Run the soak; return 0 when it saw no collision and no deadlock."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--scenario', default='config/ch5_multi_pic.yaml')
    ap.add_argument('--minutes', type=float, default=30.0)
    ap.add_argument('--fault-every', type=float, default=45.0, metavar='S',
                    help='mean seconds between faults (exponential)')
    ap.add_argument('--stall-s', type=float, default=60.0)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--out', default='out/soak')
    ap.add_argument('--arbiter', choices=('central', 'distributed'), default='central')
    args = ap.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rng = random.Random(args.seed)
    run_dir = os.path.abspath(os.path.join(args.out, 'run'))
    params_dir = os.path.join(run_dir, 'params')
    os.makedirs(args.out, exist_ok=True)
    wall = args.minutes * 60.0
    cmd = [sys.executable, '-m', 'infopath_ros.graph.launch', args.scenario,
           *(['--compose', 'robot'] if args.arbiter == 'central' else []),
           '--respawn', '1000', '--sim-time', '1.0', '--no-markers', '--out', run_dir,
           '--timeout', str(wall + 600), '--arbiter', args.arbiter]
    if args.arbiter == 'central':
        cmd += ['--set', 'phases.shaping_steps=100000000']
    else:
        cmd += ['--set', 'phases.shaping_steps=0', '--set', 'phases.learning_laps=100']
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    watch = Watch(proc, os.path.join(args.out, 'launch.log'))
    watch.start()
    if not watch.started.wait(timeout=600):
        proc.send_signal(signal.SIGINT)
        print('soak: the clock never started (see launch.log)', file=sys.stderr)
        return 1
    t0 = time.monotonic()
    faults, pauses = [], []
    peak_rss = peak_one = 0
    cpu_first, cpu_last = {}, {}
    next_fault = t0 + rng.expovariate(1.0 / args.fault_every)
    next_sample = t0
    try:
        while time.monotonic() - t0 < wall and proc.poll() is None:
            now = time.monotonic()
            if now >= next_sample:
                use = _usage(_run_pids(params_dir))
                peak_rss = max(peak_rss, sum(r for r, _ in use.values()))
                peak_one = max([peak_one] + [r for r, _ in use.values()])
                for pid, (_, cpu) in use.items():
                    cpu_first.setdefault(pid, cpu)
                    cpu_last[pid] = cpu
                next_sample = now + 5.0
            if now >= next_fault:
                groups = {}
                for pid, c in _run_pids(params_dir).items():
                    g = _group_of(c, params_dir)
                    if g is not None:
                        groups[g] = pid
                kind = rng.choice(['pause', 'kill'])
                robots = sorted(g for g in groups if g.startswith('robot'))
                target = rng.choice(robots if kind == 'kill' else sorted(groups))
                pid = groups[target]
                elapsed = round(now - t0, 1)
                if kind == 'pause':
                    secs = rng.uniform(1.0, 5.0)
                    os.kill(pid, signal.SIGSTOP)
                    time.sleep(secs)
                    os.kill(pid, signal.SIGCONT)
                    pauses.append((now, now + secs))
                    faults.append({'t_s': elapsed, 'fault': 'pause', 'target': target,
                                   'seconds': round(secs, 2)})
                else:
                    os.kill(pid, signal.SIGKILL)
                    faults.append({'t_s': elapsed, 'fault': 'kill', 'target': target})
                print(f'soak: {elapsed:7.1f} s  {faults[-1]}', flush=True)
                next_fault = time.monotonic() + rng.expovariate(1.0 / args.fault_every)
            time.sleep(0.2)
    finally:
        t_end = time.monotonic()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=120)
        except subprocess.TimeoutExpired:
            proc.kill()
        watch.join(timeout=10)
    has_safety = _has_collision_section(args.scenario)
    summary_path = os.path.join(run_dir, 'summary.json')
    summary = json.load(open(summary_path)) if os.path.exists(summary_path) else {}
    stuck = stalls(watch.steps, pauses, args.stall_s)
    span = t_end - t0
    cpu = sum(cpu_last[p] - cpu_first[p] for p in cpu_last) / max(span, 1e-9)
    k_end = watch.steps[-1][1] if watch.steps else 0
    report = {
        'scenario': args.scenario, 'minutes': round(span / 60.0, 2), 'seed': args.seed,
        'launcher_exit_code': proc.returncode,
        'arbiter': args.arbiter,
        'faults': faults, 'restarts': watch.restarts, 'restored': watch.restored,
        'agents_rejoined': watch.rejoined,
        # Safety distances come from the scenario's collision section; without one the
        # mission counts nothing, and only the closest approach says how close they came.
        'collisions': summary.get('safety_violations') if has_safety else None,
        'min_distance_m': summary.get('min_distance_m'),
        'steps_lost': summary.get('steps_lost'),
        'deadlocks': [{'at_s': round(a - t0, 1), 'seconds': round(s, 1)} for a, s in stuck],
        'mission_steps': k_end, 'steps_per_wall_s': round(k_end / max(span, 1e-9), 2),
        'peak_rss_mb': round(peak_rss / 2 ** 20, 1),
        'peak_rss_one_process_mb': round(peak_one / 2 ** 20, 1),
        'cpu_cores': round(cpu, 2),
    }
    with open(os.path.join(args.out, 'soak.json'), 'w') as f:
        json.dump(report, f, indent=1)
    for key, value in report.items():
        if key != 'faults':
            print(f'{key:>24}: {value}')
    print(f'{"faults":>24}: {len(faults)} ({sum(f["fault"] == "kill" for f in faults)} '
          f'kills, {sum(f["fault"] == "pause" for f in faults)} pauses)')
    ok = report['collisions'] in (0, None) and not stuck and summary.get('steps_seen') is not None
    return 0 if ok else 1


if __name__ == '__main__':
    raise SystemExit(main())
