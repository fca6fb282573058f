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
Benchmark of the CPU per simulated PX4 vehicle and per MAVLink bridge, as the launcher runs them.

For N vehicles (default cases N = 1 and N = 10) it starts the processes of
``infopath launch --backend mavlink`` (:mod:`infopath_ros.graph.sitl`): one ``sitl``
process (:mod:`infopath_ros.nodes.sitl_truth`: the ``sitl_truth`` node, which is also the
simulated mocap, rate 0, no noise or latency as the launcher's default; and N SimVehicles
in real time on one thread of its child process, :mod:`infopath_ros.sitl.fleet_process`)
and one ``mavlink_bridge`` node process per vehicle, at the bridge's default rates (50 Hz
setpoints, 30 Hz vision, 50 Hz loop; ``--all-streams``: without switching off the
vehicle's streams it does not read), with the launcher's parameters (``graph.sitl``'s
``truth_spec`` and ``bridge_spec``, in params files), instances
``--first-instance ..`` (default 60, bridge ports ``30000 + i``). This
process stands in for the followers: an rclpy node publishes every robot's
``setpoint`` (COMMAND, stamped now) at 100 Hz, the point of a slow hover circle (0.2 m
radius, 10 s period, at 1 m) about the robot's start point; ``sitl_truth`` answers each
with the vehicle's ``mocap/pose`` (the true pose: a vision pose at the commanded point,
1 m up, fed to a vehicle still on the ground would be fused by its estimator, which then
believes it is flying and never climbs; measured: 0.01 m after 6 s of OFFBOARD). Nobody
reads ``vehicle/pose`` here (the launcher's environment does), so it is not published.
It reads ``/diagnostics`` for each bridge's ``armed``, ``mode`` and counters.

Before each case it measures the machine's speed (:func:`wake_cost_us`: the CPU of one
wake of a bare Python sleep loop, which on this VM varied 2.5x within a day). When every
bridge reports armed in OFFBOARD (or after ``--engage-timeout``; who did not is printed)
it measures for ``--seconds``:

* CPU of each process from ``/proc/<pid>/stat`` (utime + stime) over wall time: the
  sitl process with its vehicles' child per vehicle (and the child alone), each bridge
  (mean, max), this feeder, the total, and what the rest of the machine used meanwhile
  (``/proc/stat`` busy time minus ours);
* the setpoint and vision rates each bridge achieved (differences of its diagnostics
  counters over the diagnostics stamps) against the configured rates;
* from the vehicles' side (the sitl process is run through this script, which wraps
  ``truth_node.main`` unchanged and adds a thread printing the vehicles' clock and
  counters from their shared state 10 times a second): simulated over wall time, the
  spread of ``wall - sim`` (how late the vehicles' ticks ran; ``wall`` the vehicles'
  process's own clock reading at each copy of its state), the real-time loop's
  overruns (> 0.5 s behind), the MAVLink messages each vehicle received per second,
  armed, mode and true altitude.

Verdict ``real time: yes`` when every bridge stayed engaged with no link loss, achieved
>= 95 % of both configured rates, no vehicle overran, the tick lag spread stayed
<= 50 ms, and sitl + bridges + feeder used < 90 % of the machine's cores (headroom).
DDS stays on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) in ROS_DOMAIN_ID from
the environment or derived from the pid. It asserts nothing. Usage::

    python bench/bench_bridge.py [--quick] [--cases 1,10] [--seconds S]
                                 [--first-instance I] [--all-streams] [--json FILE]
"""

import os

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_var] = '1'
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))

import argparse  # noqa: E402,I100
import json  # noqa: E402
import math  # noqa: E402
import re  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

FEED_HZ = 100.0          # the follower's control rate (dt = 0.01 s), so the mocap's
CIRCLE_RADIUS_M = 0.2
CIRCLE_PERIOD_S = 10.0
ALTITUDE_M = 1.0         # the launcher's default --sitl-altitude
SPACING_M = 1.0          # start points 1 m apart on a line
RATE_OK = 0.95           # achieved / configured rate for "real time"
LAG_OK_S = 0.05          # spread of (wall - sim) of the vehicles' ticks for "real time"
CPU_OK = 0.9             # fraction of all cores for "real time" (the rest is headroom)
REPORT_PERIOD_S = 0.1    # the sitl child's status lines
_DIAG_NAME = re.compile(r'^infopath: /robot(\d+)/mavlink_bridge$')


# ---------------------------------------------------------------------- the sitl child
def _sitl_child(argv):
    """Run ``truth_node.main(argv)`` unchanged, printing the vehicles' state as JSON lines."""
    from infopath_ros.nodes import sitl_truth as truth_node

    made = []
    fleet_cls = truth_node.FleetProcess

    def make_and_keep(*args, **kwargs):
        fleet = fleet_cls(*args, **kwargs)
        made.append(fleet)
        return fleet

    truth_node.FleetProcess = make_and_keep
    stop = threading.Event()

    def report():
        while not stop.wait(REPORT_PERIOD_S):
            if not made:
                continue
            fleet = made[0]
            try:
                st = fleet.status()
            except RuntimeError:
                continue   # the vehicles' process is gone: the run says so
            line = {'w': time.monotonic(), 's': min(st['t']), 'tw': st['wall'][0],
                    'fleet_pid': fleet.pid,
                    'overruns': st['overruns'], 'rx': st['messages'],
                    'fused': st['vision_fused'], 'armed': st['armed'], 'mode': st['mode'],
                    'z': [round(z, 3) for z in st['z']]}
            sys.stdout.write(json.dumps(line) + '\n')
            sys.stdout.flush()

    threading.Thread(target=report, name='bench-report', daemon=True).start()
    try:
        return truth_node.main(argv)
    finally:
        stop.set()


# ---------------------------------------------------------------------- measurement
_CLK_TCK = os.sysconf('SC_CLK_TCK')


def cpu_seconds(pid):
    """Return utime + stime [s] of process ``pid`` (all its threads), or None when gone."""
    try:
        with open(f'/proc/{pid}/stat') as f:
            text = f.read()
    except OSError:
        return None
    # The command name may hold spaces and parentheses: fields follow the last ')'.
    fields = text[text.rindex(')') + 2:].split()
    return (int(fields[11]) + int(fields[12])) / _CLK_TCK


def machine_busy_seconds():
    """
    Return ``(busy, steal)``: CPU seconds all cores spent busy (all but idle and iowait).

    ``steal`` (part of ``busy``) is the time the hypervisor gave this VM's cores to
    others: a run with much of it measured a contended host, not this code.
    """
    with open('/proc/stat') as f:
        v = [int(x) for x in f.readline().split()[1:]]
    # user nice system idle iowait irq softirq steal (guest time is inside user already)
    return (sum(v[:8]) - v[3] - v[4]) / _CLK_TCK, v[7] / _CLK_TCK


class Child:
    """One benchmarked process, its log file and (for the sitl child) its status lines."""

    def __init__(self, name, argv, log_dir, *, status=False):
        self.name = name
        env = dict(os.environ, PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0')
        env['PYTHONPATH'] = os.pathsep.join(
            [ROOT] + [x for x in env.get('PYTHONPATH', '').split(os.pathsep) if x])
        self.log_path = os.path.join(log_dir, name.replace('/', '.') + '.log')
        self.log = open(self.log_path, 'w')
        self.lines = []
        self.popen = subprocess.Popen(argv, cwd=ROOT, env=env, stdin=subprocess.DEVNULL,
                                      stdout=subprocess.PIPE if status else self.log,
                                      stderr=self.log, start_new_session=True)
        self.reader = None
        if status:
            self.reader = threading.Thread(target=self._read, daemon=True)
            self.reader.start()

    def _read(self):
        for raw in iter(self.popen.stdout.readline, b''):
            try:
                self.lines.append(json.loads(raw))
            except ValueError:
                self.log.write(raw.decode('utf-8', 'replace'))

    @property
    def pid(self):
        return self.popen.pid

    def alive(self):
        return self.popen.poll() is None

    def tail(self, n=5):
        self.log.flush()
        with open(self.log_path, errors='replace') as f:
            return ''.join(f.readlines()[-n:])


def stop_children(children, *, grace_s=5.0):
    """SIGINT each child (its nodes exit cleanly), SIGKILL what is left after ``grace_s``."""
    for c in children:
        if c.alive():
            try:
                os.killpg(c.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + grace_s
    for c in children:
        try:
            c.popen.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            try:
                os.killpg(c.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            c.popen.wait()
        if c.reader is not None:
            c.reader.join(timeout=2.0)
        if c.popen.stdout is not None:
            c.popen.stdout.close()
        c.log.close()


class Feeder:
    """The followers' setpoints and a /diagnostics listener for N robots."""

    def __init__(self, n, starts):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped
        import rclpy

        from infopath_ros.ros.qos import COMMAND, LATCHED
        from infopath_ros.ros.spin import make_executor

        self.n = n
        self.starts = starts
        self.node = rclpy.create_node(f'bench_bridge_feeder_{os.getpid()}_{n}')
        self.sp_pubs = [self.node.create_publisher(PoseStamped, f'robot{r}/setpoint', COMMAND)
                        for r in range(1, n + 1)]
        self.diag = {r: [] for r in range(1, n + 1)}   # (stamp [s], level, message, values)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, LATCHED)
        self.t0 = time.monotonic()
        self.published = 0
        self.node.create_timer(1.0 / FEED_HZ, self._feed)
        self.executor = make_executor()
        self.executor.add_node(self.node)

    def _feed(self):
        from infopath_ros.ros import conversions as cv

        stamp = self.node.get_clock().now().to_msg()
        phase = 2.0 * math.pi * (time.monotonic() - self.t0) / CIRCLE_PERIOD_S
        for r in range(self.n):
            # Phases spread over the team, so the vehicles do not move in step.
            a = phase + 2.0 * math.pi * r / self.n
            x0, y0 = self.starts[r]
            self.sp_pubs[r].publish(cv.pose_to_msg(
                [x0 + CIRCLE_RADIUS_M * math.cos(a), y0 + CIRCLE_RADIUS_M * math.sin(a)], 0.0,
                stamp=stamp, z=ALTITUDE_M))
        self.published += 1

    def _on_diag(self, msg):
        t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        for st in msg.status:
            m = _DIAG_NAME.match(st.name)
            if m and int(m.group(1)) in self.diag:
                self.diag[int(m.group(1))].append(
                    (t, int.from_bytes(st.level, 'little') if isinstance(st.level, bytes)
                     else int(st.level), st.message, {kv.key: kv.value for kv in st.values}))

    def engaged(self, r):
        """Return True when robot ``r``'s bridge last reported armed in OFFBOARD."""
        if not self.diag[r]:
            return False
        v = self.diag[r][-1][3]
        return v.get('armed') == 'True' and v.get('mode') == 'OFFBOARD'

    def ros_now(self):
        return self.node.get_clock().now().nanoseconds * 1e-9

    def spin_for(self, seconds, until=None):
        """Spin for ``seconds`` or until ``until()`` is true; return whether it became true."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            if until is not None and until():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return until is not None and until()

    def close(self):
        self.executor.remove_node(self.node)
        self.node.destroy_node()


def _window(samples, t0, t1, key):
    """Return the first and last of ``samples`` with ``key(s)`` in ``[t0, t1]``."""
    inside = [s for s in samples if t0 <= key(s) <= t1]
    return (inside[0], inside[-1]) if len(inside) >= 2 else (None, None)


def _delta(first, last, name):
    """Return the change of diagnostics counter ``name`` between two samples, or None."""
    try:
        return int(last[3][name]) - int(first[3][name])
    except (KeyError, TypeError, ValueError):
        return None


def _rate(first, last, name):
    """Return the rate [1/s] of diagnostics counter ``name`` between two samples, or NaN."""
    d = _delta(first, last, name)
    return float('nan') if d is None or last[0] <= first[0] else d / (last[0] - first[0])


def bridge_defaults():
    """Return the bridge node's default setpoint, vision and poll rates [Hz]."""
    from infopath_ros.nodes.mavlink_bridge_node import PARAMS

    d = {p.name: p.default for p in PARAMS}
    return d['setpoint_rate_hz'], d['mocap_rate_hz'], d['poll_rate_hz']


def wake_cost_us(rate_hz=300.0, seconds=1.0):
    """
    Return the CPU [us] of one wake of a bare Python sleep loop at ``rate_hz``: the speed probe.

    Why: on this VM the price of a wake (and with it of every rclpy event) changed by
    2.5x within one day (61 to 151 us, the hypervisor's load; the steal time showed
    little of it), and with it whether 10 vehicles and 10 bridges fit in real time; each
    row carries the price it was measured at.
    """
    n = int(rate_hz * seconds)
    c0, nxt = time.process_time(), time.monotonic()
    for _ in range(n):
        nxt += 1.0 / rate_hz
        d = nxt - time.monotonic()
        if d > 0:
            time.sleep(d)
    return 1e6 * (time.process_time() - c0) / n


def run_case(n, *, seconds, first_instance, engage_timeout_s, log_dir, quiet_streams=True):
    """Start N vehicles and N bridges, feed them, measure; return the row (a dict)."""
    from infopath_ros.graph import build as gp
    from infopath_ros.graph.process import node_argv, ros_args
    from infopath_ros.graph.sitl import bridge_port, bridge_spec, truth_spec

    sp_hz, ev_hz, poll_hz = bridge_defaults()
    wake_us = wake_cost_us()
    starts = [(SPACING_M * r, 0.0) for r in range(n)]
    ports = [bridge_port(first_instance + r) for r in range(n)]
    load0 = os.getloadavg()[0]
    # The launcher's nodes and parameters (graph.sitl), with its params files.
    truth = truth_spec([c for xy in starts for c in xy], ports, first_instance=first_instance,
                       scale=1.0, epoch_s=time.time(), dt=0.01)
    bridges = [bridge_spec(r, n, port=ports[r - 1], target_sysid=first_instance + r,
                           altitude_m=ALTITUDE_M, scale=1.0, quiet_streams=quiet_streams)
               for r in range(1, n + 1)]
    files = gp.write_params_files([truth] + bridges, os.path.join(log_dir, f'params_{n}'))
    sitl_argv = [sys.executable, os.path.abspath(__file__), '--sitl-child'] + ros_args(
        truth, files[truth.fqn])
    feeder = Feeder(n, starts)
    children = []
    try:
        children.append(Child('sitl', sitl_argv, log_dir, status=True))
        for b in bridges:
            children.append(Child(b.fqn.lstrip('/'), node_argv(b, files[b.fqn]), log_dir))
        t_start = time.monotonic()
        feeder.spin_for(
            engage_timeout_s, lambda: all(feeder.engaged(r) for r in range(1, n + 1))
            or not all(c.alive() for c in children))
        engage_s = time.monotonic() - t_start
        not_engaged = [r for r in range(1, n + 1) if not feeder.engaged(r)]
        for r in not_engaged:
            last = feeder.diag[r][-1] if feeder.diag[r] else None
            print(f'N={n}: robot{r}/mavlink_bridge not engaged after {engage_s:.1f} s: '
                  + (f'{last[2]!r}' if last else 'no diagnostics'), file=sys.stderr)
        for c in children:
            if not c.alive():
                print(f'N={n}: {c.name} exited with {c.popen.returncode}:\n{c.tail()}',
                      file=sys.stderr)
        feeder.spin_for(1.0)   # settle: the engage commands and the climb start
        pids = {c.name: c.pid for c in children}
        fleet_pid = children[0].lines[-1].get('fleet_pid') if children[0].lines else None
        if fleet_pid is not None:
            pids['fleet'] = fleet_pid
        cpu0 = {k: cpu_seconds(p) for k, p in pids.items()}
        cpu0['feeder'] = cpu_seconds(os.getpid())
        busy0, steal0 = machine_busy_seconds()
        w0, r0, pub0 = time.monotonic(), feeder.ros_now(), feeder.published
        feeder.spin_for(seconds)
        cpu1 = {k: cpu_seconds(p) for k, p in pids.items()}
        cpu1['feeder'] = cpu_seconds(os.getpid())
        busy1, steal1 = machine_busy_seconds()
        w1, r1, pub1 = time.monotonic(), feeder.ros_now(), feeder.published
        wall = w1 - w0
        cpu = {k: (cpu1[k] - cpu0[k]) / wall if cpu0[k] is not None and cpu1[k] is not None
               else float('nan') for k in cpu0}
        bridges = []
        for r in range(1, n + 1):
            first, last = _window(feeder.diag[r], r0, r1, key=lambda s: s[0])
            stayed = first is not None and all(
                s[3].get('armed') == 'True' and s[3].get('mode') == 'OFFBOARD'
                for s in feeder.diag[r] if r0 <= s[0] <= r1)
            losses = _delta(first, last, 'link_losses')
            bridges.append({'robot': r, 'cpu': cpu[f'robot{r}/mavlink_bridge'],
                            'setpoint_hz': _rate(first, last, 'setpoints_sent'),
                            'vision_hz': _rate(first, last, 'vision_sent'),
                            'stayed_engaged': stayed, 'link_losses': losses,
                            'mocap_too_old': _delta(first, last, 'mocap_too_old')})
        lines = [s for s in children[0].lines if w0 <= s['w'] <= w1]
        veh = {}
        if len(lines) >= 2:
            a, b = lines[0], lines[-1]
            dw = b['w'] - a['w']
            # Lag from the vehicles' own clock reading at each copy ('tw'), not this
            # reader's: a reader delayed by its process's rclpy thread (the GIL) or the
            # scheduler would add its own lateness.
            lag = [s['tw'] - s['s'] for s in lines]
            veh = {'sim_over_wall': (b['s'] - a['s']) / (b['tw'] - a['tw']),
                   'lag_spread_s': max(lag) - min(lag),
                   'overruns': max(y - x for x, y in zip(a['overruns'], b['overruns'])),
                   'rx_hz': [(y - x) / dw for x, y in zip(a['rx'], b['rx'])],
                   'fused_hz': [(y - x) / dw for x, y in zip(a['fused'], b['fused'])],
                   'armed': b['armed'], 'mode': b['mode'], 'z_m': b['z']}
        load1 = os.getloadavg()[0]
    finally:
        stop_children(children)
        feeder.close()
    sp = [b['setpoint_hz'] for b in bridges]
    ev = [b['vision_hz'] for b in bridges]
    bcpu = [b['cpu'] for b in bridges]
    # The sitl process's own CPU does not count its child's: the vehicles' process.
    sitl = cpu['sitl'] + cpu.get('fleet', float('nan'))
    total = sitl + sum(bcpu) + cpu['feeder']
    checks = {
        'engaged': not not_engaged and all(b['stayed_engaged'] for b in bridges),
        'no_link_loss': all(b['link_losses'] == 0 for b in bridges),
        'setpoint_rate': all(x >= RATE_OK * sp_hz for x in sp),   # NaN fails
        'vision_rate': all(x >= RATE_OK * ev_hz for x in ev),
        'vehicles_on_time': bool(veh) and veh['overruns'] == 0
        and veh['lag_spread_s'] <= LAG_OK_S,
        'cpu_headroom': total < CPU_OK * os.cpu_count()}
    return {'n': n, 'seconds': wall, 'first_instance': first_instance,
            'engaged': n - len(not_engaged), 'engage_s': engage_s,
            'configured_hz': {'setpoint': sp_hz, 'vision': ev_hz, 'poll': poll_hz},
            'cpu_sitl': sitl, 'cpu_per_vehicle': sitl / n,
            'cpu_fleet': cpu.get('fleet', float('nan')), 'cpu_truth': cpu['sitl'],
            'cpu_bridge_mean': sum(bcpu) / n, 'cpu_bridge_max': max(bcpu),
            'cpu_feeder': cpu['feeder'], 'cpu_total': total,
            'cpu_machine': (busy1 - busy0) / wall, 'cpu_others': (busy1 - busy0) / wall - total,
            'cpu_steal': (steal1 - steal0) / wall,
            'feed_hz': (pub1 - pub0) / wall,
            'setpoint_hz_min': min(sp),
            'setpoint_hz_mean': sum(sp) / n, 'vision_hz_min': min(ev),
            'vision_hz_mean': sum(ev) / n, 'bridges': bridges, 'vehicles': veh,
            'load': [load0, load1], 'wake_us': wake_us, 'checks': checks,
            'real_time': all(checks.values())}


def print_rows(rows, *, domain):
    """Print the table and the verdicts."""
    c = rows[0]['configured_hz']
    print(f'SITL vehicles + MAVLink bridges as the launcher runs them ({os.cpu_count()} CPUs, '
          f'ROS_DOMAIN_ID {domain}, DDS on loopback, feeder at {FEED_HZ:g} Hz)')
    print("CPU in % of one core: %/veh the sitl processes / N, fleet the vehicles' process / N "
          '(the rest is sitl_truth and DDS), others the rest of the machine in the window '
          '(steal: of which the hypervisor gave to other VMs); '
          f'bridge rates in Hz (configured: setpoint {c["setpoint"]:g}, vision '
          f'{c["vision"]:g}); rx, sim/wall, lag, overruns and altitude from the vehicles; '
          'wake: us of CPU per wake of a bare Python sleep loop just before (the speed probe)')
    print(f'{"N":>3} {"engaged":>7} {"%/veh":>6} {"fleet":>6} {"%/bridge":>8} {"max":>5} '
          f'{"feeder":>6} {"total":>6} {"others":>6} {"steal":>5} {"sp min":>6} {"sp avg":>6} '
          f'{"ev min":>6} '
          f'{"ev avg":>6} {"rx/veh":>6} {"sim/wall":>8} {"lag ms":>6} {"ovr":>3} '
          f'{"alt min":>7} {"load":>9} {"wake":>5} {"RT":>3}')
    nan = float('nan')
    for r in rows:
        v = r['vehicles']
        rx = sum(v['rx_hz']) / len(v['rx_hz']) if v else nan
        print(f'{r["n"]:>3} {r["engaged"]:>3}/{r["n"]:<3} {100 * r["cpu_per_vehicle"]:>6.1f} '
              f'{100 * r["cpu_fleet"] / r["n"]:>6.1f} '
              f'{100 * r["cpu_bridge_mean"]:>8.1f} {100 * r["cpu_bridge_max"]:>5.1f} '
              f'{100 * r["cpu_feeder"]:>6.1f} {100 * r["cpu_total"]:>6.1f} '
              f'{100 * r["cpu_others"]:>6.1f} {100 * r["cpu_steal"]:>5.1f} '
              f'{r["setpoint_hz_min"]:>6.1f} {r["setpoint_hz_mean"]:>6.1f} '
              f'{r["vision_hz_min"]:>6.1f} {r["vision_hz_mean"]:>6.1f} {rx:>6.1f} '
              f'{v.get("sim_over_wall", nan):>8.3f} {1000 * v.get("lag_spread_s", nan):>6.1f} '
              f'{v.get("overruns", -1):>3} {min(v.get("z_m", [nan])):>7.2f} '
              f'{r["load"][0]:>4.1f}/{r["load"][1]:<4.1f} {r["wake_us"]:>5.0f} '
              f'{"yes" if r["real_time"] else "no":>3}')
    for r in rows:
        failed = [k for k, ok in r['checks'].items() if not ok]
        print(f'N={r["n"]}: real time: {"yes" if r["real_time"] else "no"}'
              + (f' (failed: {", ".join(failed)})' if failed else '')
              + f'; {r["seconds"]:.1f} s measured after {r["engage_s"]:.1f} s to engage, '
              f'feeder {r["feed_hz"]:.0f} Hz, vision fused '
              + (f'{min(r["vehicles"]["fused_hz"]):.0f} Hz at the slowest vehicle'
                 if r['vehicles'] else 'unknown'))
    print(f'real time = every bridge engaged throughout with no link loss, setpoint and '
          f'vision rates >= {100 * RATE_OK:g} % of configured, no vehicle overrun, tick lag '
          f'spread <= {1000 * LAG_OK_S:g} ms, total < {100 * CPU_OK * os.cpu_count():g} %')


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ['--sitl-child']:
        return _sitl_child(argv[1:])
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--quick', action='store_true', help='5 s per case instead of 15 s')
    ap.add_argument('--seconds', type=float, default=None, help='measured seconds per case')
    ap.add_argument('--cases', default='1,10', help='comma-separated N (default 1,10)')
    ap.add_argument('--first-instance', type=int, default=60,
                    help='PX4 instance of robot 1 (default 60: bridge ports 30060..)')
    ap.add_argument('--engage-timeout', type=float, default=60.0,
                    help='seconds to wait for every bridge to engage (default 60)')
    ap.add_argument('--json', default=None, help='also write the rows to this file')
    ap.add_argument('--all-streams', action='store_true',
                    help="bridges with quiet_streams off: the vehicles' whole onboard set")
    args = ap.parse_args(argv)
    try:
        cases = [int(x) for x in args.cases.split(',') if x.strip()]
    except ValueError:
        ap.error(f'--cases: expected integers like 1,10, got {args.cases!r}')
    if not cases or min(cases) < 1 or args.first_instance < 0 \
            or args.first_instance + max(cases) - 1 > 254:
        ap.error('--cases must be >= 1 and --first-instance + N - 1 <= 254 (PX4 instances)')
    seconds = args.seconds or (5.0 if args.quick else 15.0)

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from infopath_ros.ros.dds_shm import clean_stale_segments

    clean_stale_segments()
    # Ctrl-C and SIGTERM end the case through its finally, which stops every child.
    signal.signal(signal.SIGTERM, _interrupt)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    rows = []
    try:
        with tempfile.TemporaryDirectory(prefix='bench_bridge_') as log_dir:
            for n in cases:
                rows.append(run_case(n, seconds=seconds, first_instance=args.first_instance,
                                     engage_timeout_s=args.engage_timeout, log_dir=log_dir,
                                     quiet_streams=not args.all_streams))
    except KeyboardInterrupt:
        print('interrupted: every process stopped', file=sys.stderr)
        return 130
    finally:
        rclpy.try_shutdown()
    print_rows(rows, domain=os.environ['ROS_DOMAIN_ID'])
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
