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
``infopath launch SCENARIO``: run a scenario as a ROS 2 graph of separate node processes.

The graph is ``infopath_ros.graph.build.build_graph`` of the scenario: every node gets a ROS
params file (written to ``RUN_DIR/params``) and runs as its own process, ``python -m
<module of the executable in nodes/registry.py> --ros-args --params-file F -r __ns:=/NS -r
__node:=NAME`` (the module ``ros2 run infopath_ros <exe>`` starts after ``colcon build``),
or, with ``--compose``, all of them in this process on one executor. :func:`plan` is what
a run starts; the ROS 2 launch file (``launch/infopath.launch.py``) starts the same.

* Every child's output lines are prefixed with its node name (``[robot1/adaptation]``)
  and copied to ``RUN_DIR/logs/<node>.log``.
* ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is set to ``LOCALHOST`` unless
  ``--discovery-range`` says otherwise; ``ROS_DOMAIN_ID`` is inherited. On LOCALHOST
  rmw_fastrtps reaches 32 participant ids only, so a run whose processes could take ids past
  31 (more than 16 processes, fewer if participants of the domain already run here) gets a
  Fast DDS profile listing 127.0.0.1 at the discovery port of every id it may use
  (``RUN_DIR/fastdds_loopback_peers.xml`` via ``FASTRTPS_DEFAULT_PROFILES_FILE``,
  :func:`infopath_ros.ros.dds_peers.discovery_env`). DDS is not
  authenticated (docs/security.md), so before anything starts the launcher refuses
  (exit 1) ``--discovery-range subnet`` / ``system_default`` on a computer with a public
  IPv4 address and a public ``ROS_STATIC_PEERS`` peer, unless ``--allow-public-network``,
  and warns about a ``--view-host`` that is not loopback (:mod:`infopath_ros.ros.netcheck`
  says why each is a refusal or a warning).
* ``--sim-time RATE``: a ``clock`` node publishes ``/clock`` at RATE times real time
  after a start barrier, and the nodes that read the clock run with ``use_sim_time``.
  Without it the nodes use the system clock and step 0 is ``--startup-s`` seconds after
  the launch; ``--fast`` drops the pacing (step 0 at the system epoch, so no follower
  ever waits for its time: the lock step runs as fast as the nodes compute).
* The run ends when the ``mission`` node ends (end of path shaping, or ``--duration``
  seconds of mission time): the launcher then stops every child - SIGINT, wait, SIGTERM,
  wait, SIGKILL - and exits 0. Ctrl-C (SIGINT) or SIGTERM to the launcher stops the
  graph the same way (exit 0). If any node exits on its own before the end, the launcher
  stops the others and exits 1 naming it - or, with ``--respawn N``, starts it again
  after ``--respawn-delay`` seconds, up to N times per node (what a restarted node
  recovers is in docs/faults.md).
* A graph that stops making progress: when the mission's step has been held for
  ``--stall-timeout`` seconds of wall time (default 60; 0: never), counted while the step
  is due on the run's clock, the mission logs which nodes wait at which step for which
  inputs and who publishes them (``nodes.stall``), writes it into the summary
  (``stalled``) and exits with ``core.errors.EXIT_STALLED`` (4); the launcher stops the
  graph, prints the report again and exits 4. A run that reaches ``--duration`` with its
  step held (for the nodes' 2 s ``stale_timeout_s`` or more) ends when the step moves
  (exit 0) or with that report. The mission owns the watchdog: it is the one node that
  follows the team's step on the run's clock, it runs in every way of launching (one
  process per node, ``--compose``, ``--only team``, ``ros2 launch``), and it already
  ends the run and writes its summary; the launcher has no ROS participant of its own.
* ``--only team,robot2`` starts only those groups of ``--compose robot`` (one robot per
  companion computer: each runs ``--only robot<r>``, one computer ``--only team``); all
  launchers of a run must be given the same scenario and options, and without simulated
  time the same ``--epoch`` (the Unix time of step 0). A launcher without the team group
  ends on Ctrl-C, ``--timeout`` or when a node of its groups ends.
* At the end of every run the launcher prints one line per loop - every follower's
  control loop (nominal rate, achieved rate, share of cycles later than one period), the
  mocap, every planning node's step rate - and the robots' longest hold, with who held
  and what it waited for (:func:`infopath_ros.core.loops.loop_report`), and writes them
  into the summary (``loops``). Every loop node logs its tallies once, when it stops
  (``loop stats: {JSON}``, ``ros.node.InfopathNode.log_loop_stats``); the launcher reads
  them from the run's logs (with ``--compose all`` from the nodes) and keeps these lines
  off the console. Decision: a line per node at its end and no per-step topic or
  /diagnostics reader: it costs the lock step nothing, and it counts up to the node's last
  step. A loop node that logged none (SIGKILLed, died) still has a row, which says how its
  process ended (the supervisor's exit codes, :func:`loop_nodes`).
* ``--record DIR``, ``--backend mavlink`` and ``--view [PORT]`` are provided by other modules
  through hooks (:data:`HOOKS`: a :class:`Hook`, the target ``module:function`` and the
  option, per feature): the target is called as ``hook(args, specs, run_dir)`` and returns
  a list of :class:`~infopath_ros.graph.process.Process` to start with the graph, before
  its nodes (and stop with it). Until such a module exists the option fails with "not yet
  available" (exit 1).
"""

import importlib
import json
import math
import os
import signal
import sys
import tempfile
import time
from typing import NamedTuple
import uuid

from . import build as gp
from .process import node_argv, Process
from .sitl import tracking_settings
from .supervisor import Child, stop_all, supervise
from ..core.errors import ConfigError, EXIT_STALLED
from ..core.loops import loop_report, stats_from_log
from ..core.scenario import load_scenario
from ..nodes.compose import node_class, node_kwargs
from ..ros import netcheck
from ..ros.dds_peers import discovery_env
from ..ros.dds_shm import clean_stale_segments


class Hook(NamedTuple):
    """An optional feature's hook: ``target`` ``'module:function'``, the ``option`` it serves."""

    target: str
    option: str


#: Hook of each optional feature (see the module docstring).
HOOKS = {
    'record': Hook('infopath_ros.graph.record:launch_record_hook', '--record'),
    'sitl': Hook('infopath_ros.graph.sitl:launch_sitl_hook', '--backend mavlink'),
    'view': Hook('infopath_ros.graph.view:launch_view_hook', '--view'),
}

DISCOVERY = {'localhost': 'LOCALHOST', 'subnet': 'SUBNET', 'off': 'OFF',
             'system_default': 'SYSTEM_DEFAULT'}


def add_arguments(parser):
    """Add the ``infopath launch`` arguments to an argparse parser."""
    parser.add_argument('scenario', help='scenario YAML file (see config/)')
    parser.add_argument('--backend', type=gp.backend_option, choices=gp.BACKENDS,
                        default='kinematic',
                        help='vehicles: ideal kinematic (simulated mocap and environment) '
                             'or PX4 through MAVLink bridges, which the launcher simulates '
                             "(SITL vehicles, mocap and environment); 'sitl' is accepted "
                             "for 'mavlink'")
    parser.add_argument('--duration', type=float, default=0.0, metavar='S',
                        help='end after S seconds of mission time (default: at the end of '
                             'path shaping)')
    parser.add_argument('--record', default=None, metavar='DIR',
                        help='record the run into a bag in DIR')
    parser.add_argument('--view', type=int, nargs='?', const=8765, default=None,
                        metavar='PORT',
                        help='serve the graph to Foxglove / Lichtblick on ws://HOST:PORT '
                             '(infopath view; default port 8765, 0: any free port)')
    parser.add_argument('--view-host', default='127.0.0.1', metavar='HOST',
                        help='interface of --view (default 127.0.0.1, this machine only)')
    parser.add_argument('--compose', nargs='?', const='all', choices=('all', 'robot'),
                        default=None,
                        help="'all' (the default of a bare --compose): every node in this "
                             "process on one executor; 'robot': one process per robot "
                             '(its nodes on one executor, as on its own computer) and one '
                             'for the team nodes')
    parser.add_argument('--sim-time', type=float, default=None, metavar='RATE',
                        help='drive the graph on simulated time at RATE x real time')
    parser.add_argument('--discovery-range', choices=sorted(DISCOVERY), default='localhost',
                        help='ROS_AUTOMATIC_DISCOVERY_RANGE of the nodes (default localhost)')
    parser.add_argument('--allow-public-network', action='store_true',
                        help='run even though DDS would reach a public address (subnet or '
                             'system_default discovery on a computer with one, or such a '
                             'ROS_STATIC_PEERS peer): DDS is not authenticated, see '
                             'docs/security.md')
    parser.add_argument('--out', default=None, metavar='DIR',
                        help='run directory: params, logs, summary.json (default: a '
                             'temporary directory)')
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                        help='override a scenario entry, e.g. phases.shaping_steps=50 '
                             '(YAML value; repeatable)')
    parser.add_argument('--arbiter', choices=gp.ARBITERS, default='central',
                        help="collision arbitration: 'central' (one collision_arbiter for "
                             "the team) or 'distributed' (an arbiter_agent per robot; "
                             'fixed paths: shaping_steps 0, greedy or min_time)')
    parser.add_argument('--resolution', type=int, default=None,
                        help="path controllers' quadrature resolution (default: scenario)")
    parser.add_argument('--mocap-rate', type=float, default=0.0, metavar='HZ',
                        help='simulated mocap rate (0: every control step)')
    parser.add_argument('--mocap-noise', type=float, default=0.0, metavar='M',
                        help='simulated mocap position noise std [m]')
    parser.add_argument('--mocap-latency', type=float, default=0.0, metavar='S',
                        help='simulated mocap latency [s]')
    parser.add_argument('--startup-s', type=float, default=None,
                        help='without --sim-time: seconds from launch to step 0 (default 8, '
                             '20 with --backend mavlink: the vehicles take off meanwhile)')
    parser.add_argument('--fast', action='store_true',
                        help='no pacing: the lock step runs as fast as the nodes compute '
                             '(step 0 at the system epoch; for tests and benchmarks)')
    parser.add_argument('--no-markers', action='store_true', help='do not start the markers '
                        'node')
    parser.add_argument('--respawn', type=int, default=0, metavar='N',
                        help='restart a node process that dies, up to N times each (default '
                             '0: a dying node stops the graph)')
    parser.add_argument('--respawn-delay', type=float, default=1.0, metavar='S',
                        help='seconds between a death and its restart (default 1)')
    parser.add_argument('--timeout', type=float, default=0.0, metavar='S',
                        help='wall-clock limit of the whole run: stop and exit 1 after S s')
    parser.add_argument('--stall-timeout', type=float, default=60.0, metavar='S',
                        help='end the run with a report of who waits for what and exit code '
                             f"{EXIT_STALLED} when the mission's step has been held S s of "
                             'wall time while due on the run clock (default 60; 0: never)')
    sitl = parser.add_argument_group('--backend mavlink (the simulated vehicles)')
    sitl.add_argument('--sitl-scale', type=float, default=None, metavar='S',
                      help='vehicle metres per scenario unit (default 1)')
    sitl.add_argument('--sitl-altitude', type=float, default=None, metavar='M',
                      help='flight altitude [m] (default 1)')
    sitl.add_argument('--sitl-first-instance', type=int, default=None, metavar='I',
                      help='PX4 instance of robot 1 (default 0; concurrent runs: disjoint)')
    sitl.add_argument('--sitl-accel', type=float, default=None, metavar='A',
                      help='horizontal acceleration [m/s^2] the smoothed setpoints may ask '
                           "of a vehicle (default 1.5, half of PX4's MPC_ACC_HOR)")
    sitl.add_argument('--sitl-tracking-error', type=float, default=None, metavar='E',
                      help="PX4's tracking error on smoothed setpoints [m] that the "
                           "arbiter's safety radii allow for (default 0.03)")
    parser.add_argument('--only', default=None, metavar='GROUP[,GROUP]',
                        help="start only these node groups of --compose robot: 'team' "
                             "and/or 'robot<r>' (one robot per computer; see --epoch)")
    parser.add_argument('--epoch', type=float, default=None, metavar='T',
                        help='Unix time of step 0 (default: --startup-s from now); '
                             'launchers of one team on several computers must agree')


def scenario_and_specs(args, run_dir):
    """Load the scenario and build its node specs for ``args``."""
    sc = load_scenario(args.scenario, overrides=gp.parse_sets(args.set))
    if args.arbiter == 'distributed' and args.respawn and (args.compose or args.only):
        raise ValueError('--respawn: with --arbiter distributed only for one process per '
                         "node (no --compose, no --only): a robot's arbiter agent and its "
                         'follower must not restart together, the grants of the steps the '
                         'follower flies again from its checkpoint died with the agent')
    if args.fast and (args.sim_time is not None or args.duration):
        raise ValueError('--fast: cannot be combined with --sim-time or --duration')
    if not (math.isfinite(args.stall_timeout) and 0.0 <= args.stall_timeout <= 86400.0):
        raise ValueError(f'--stall-timeout: expected seconds in [0, 86400] (0: never), got '
                         f'{args.stall_timeout:g}')
    # Step 0 at t = 0 with simulated time or --fast (the system clock is then always past
    # every step time: nothing waits); else --startup-s after now, on the step grid.
    if args.epoch is not None and (args.sim_time is not None or args.fast):
        raise ValueError('--epoch: cannot be combined with --sim-time or --fast (step 0 '
                         'is then at t = 0)')
    if args.epoch is not None:
        epoch = round(args.epoch, 2)
    else:
        startup = args.startup_s if args.startup_s is not None else \
            (20.0 if args.backend == 'mavlink' else 8.0)
        epoch = 0.0 if args.sim_time is not None or args.fast else \
            float(int((time.time() + startup) * 100)) / 100.0
    # The launcher's mavlink vehicles are simulated (graph.sitl), and so is their sensor.
    opts = gp.GraphOptions(
        backend=args.backend, simulated_sensor=args.backend == 'mavlink',
        sim_time_rate=args.sim_time, epoch_s=epoch,
        duration_s=args.duration, summary_path=os.path.join(run_dir, 'summary.json'),
        state_dir=os.path.join(run_dir, 'mission_state'), run_id=uuid.uuid4().hex,
        resolution=args.resolution,
        mocap_rate_hz=args.mocap_rate, mocap_noise_std_m=args.mocap_noise,
        mocap_latency_s=args.mocap_latency, markers=not args.no_markers,
        arbiter=args.arbiter, stall_timeout_s=args.stall_timeout,
        also_wait_for=(gp.RECORDER,) if args.record else ())
    if args.backend == 'mavlink':
        opts.smooth_steps, opts.tracking_margin = tracking_settings(sc, args)
    return sc, gp.build_graph(sc, opts)


def group_processes(specs, files):
    """
    Return one :class:`Process` per robot namespace and one for the team nodes.

    Fewer processes are also fewer DDS participants: the 11 of the 10-robot team grouped
    against its 44 (one per node), which need the launcher's loopback peers profile
    (:mod:`infopath_ros.ros.dds_peers`) to discover each other.
    """
    groups = {}
    for s in specs:
        groups.setdefault(s.namespace, []).append(s)
    out = []
    for ns, members in groups.items():
        argv = [sys.executable, '-m', 'infopath_ros.graph.group'] + [
            f'{s.executable}:{s.name}:{"/" + s.namespace if s.namespace else ""}:'
            f'{files[s.fqn]}' for s in members]
        out.append(Process(ns or 'team', argv, ends_run=any(s.ends_run for s in members)))
    return out


def select_groups(procs, only):
    """
    Return the processes of ``procs`` (from :func:`group_processes`) named in ``only``.

    ``only`` is a comma-separated list of group names, ``team`` or ``robot<r>``. A run
    without the team group has no mission node to end it: it ends on Ctrl-C, ``--timeout``
    or a dying node; a robot group's clean exit then ends it too.
    """
    names = [x.strip() for x in only.split(',') if x.strip()]
    by_name = {p.name: p for p in procs}
    unknown = [x for x in names if x not in by_name]
    if not names or unknown:
        raise ValueError(f'--only: unknown group {", ".join(unknown) or repr(only)} '
                         f'(groups: {", ".join(sorted(by_name))})')
    chosen = [by_name[x] for x in dict.fromkeys(names)]
    if not any(p.ends_run for p in chosen):
        chosen = [Process(p.name, p.argv, p.env, ends_run=True) for p in chosen]
    return chosen


def network_findings(args, *, environ=None):
    """
    Return ``(refusals, warnings)`` of :func:`infopath_ros.ros.netcheck.launch_findings`.

    For ``args`` (``--discovery-range``, ``--view``, ``--view-host``) and the
    ``ROS_STATIC_PEERS`` of ``environ`` (default ``os.environ``), which the nodes inherit.
    """
    env = os.environ if environ is None else environ
    return netcheck.launch_findings(
        discovery_range=args.discovery_range,
        peers=netcheck.static_peers(env.get('ROS_STATIC_PEERS')),
        view_host=args.view_host if args.view is not None else None)


def _hook(name, args, specs, run_dir):
    target, option = HOOKS[name]
    mod_name, _, fn_name = target.partition(':')
    try:
        fn = getattr(importlib.import_module(mod_name), fn_name)
    except (ImportError, AttributeError):
        raise RuntimeError(f'{option} is not yet available (no {target})') from None
    return list(fn(args, specs, run_dir))


def plan(args, run_dir):
    """
    Return what a run of ``args`` starts: ``(scenario, specs, params files, hook processes)``.

    ``infopath launch`` supervises the result; ``launch/infopath.launch.py`` maps the same
    plan onto ``launch_ros`` actions, so both start the same nodes and, with
    ``--backend mavlink``, the same vehicles and bridges. The params files are written to
    ``run_dir/params``.

    Raises
    ------
    ValueError
        A bad scenario or option.
    RuntimeError
        A hook that cannot start (``--record`` into a used directory, a bad SITL option).

    """
    os.makedirs(run_dir, exist_ok=True)
    sc, specs = scenario_and_specs(args, run_dir)
    files = gp.write_params_files(specs, os.path.join(run_dir, 'params'))
    extra = []
    if args.backend == 'mavlink':
        extra += _hook('sitl', args, specs, run_dir)
    if args.record:
        extra += _hook('record', args, specs, run_dir)
    if args.view is not None:
        extra += _hook('view', args, specs, run_dir)
    return sc, specs, files, extra


def run(args):
    """Run ``infopath launch``; return the exit code."""
    import faulthandler

    # SIGUSR1 prints every thread's stack: a launcher that does not stop can be asked
    # where it is (the multi-host test does so before it kills one).
    faulthandler.register(signal.SIGUSR1)
    refusals, warnings = network_findings(args)
    if refusals and not args.allow_public_network:
        for text in refusals:
            print(f'infopath launch: {text}; or --allow-public-network', file=sys.stderr)
        return 1
    for text in refusals + warnings:
        print(f'infopath launch: warning: {text}', file=sys.stderr)
    run_dir = args.out or tempfile.mkdtemp(prefix='infopath_launch_')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = DISCOVERY[args.discovery_range]
    stale = clean_stale_segments()
    if stale:
        print(f'infopath launch: removed {len(stale)} stale Fast DDS shared-memory files '
              f'from /dev/shm (they hang new participants; see infopath_ros/ros/dds_shm.py)',
              file=sys.stderr)
    try:
        sc, specs, files, extra = plan(args, run_dir)
    except (ValueError, RuntimeError) as exc:
        print(f'infopath launch: {exc}', file=sys.stderr)
        return 1
    how = {'all': 'one process', 'robot': 'one process per robot'}.get(
        args.compose, 'one process each')
    print(f'infopath launch: {sc.name}: {len(specs)} nodes ({how}), run directory '
          f'{run_dir}', file=sys.stderr)
    stats, ends = [], {}
    if args.compose == 'all':
        procs = []
    elif args.compose == 'robot' or args.only is not None:
        try:
            procs = group_processes(specs, files)
            if args.only is not None:
                procs = select_groups(procs, args.only)
        except ValueError as exc:
            print(f'infopath launch: {exc}', file=sys.stderr)
            return 1
    else:
        procs = [Process(s.fqn.lstrip('/'), node_argv(s, files[s.fqn]),
                         ends_run=s.ends_run) for s in specs]
    try:
        env, note = discovery_env(len(extra) + max(len(procs), 1), run_dir)
    except ValueError as exc:
        print(f'infopath launch: {exc}', file=sys.stderr)
        return 1
    os.environ.update(env)
    if note:
        print(f'infopath launch: {note}', file=sys.stderr)
    if args.compose == 'all':
        code = compose(specs, files, timeout_s=args.timeout, extra=extra, stats=stats)
    else:
        # The hooks' processes first: the recorder (and the view) must be subscribed before
        # step 0, since a volatile topic's first steps go only to readers matched by then.
        code = supervise(extra + procs, log_dir=os.path.join(run_dir, 'logs'),
                         timeout_s=args.timeout, respawn=args.respawn,
                         respawn_delay_s=args.respawn_delay, ends=ends)
    summary = os.path.join(run_dir, 'summary.json')
    if code == EXIT_STALLED:
        print_stall_report(summary)
    if args.compose != 'all':
        stats = stats_of_logs(os.path.join(run_dir, 'logs'))
    # The run clock's rate: --sim-time's, the system clock's (1), or none (--fast).
    rate = args.sim_time if args.sim_time is not None else None if args.fast else 1.0
    expected, node_ends = loop_nodes(specs, procs, ends)
    report_loops(stats, dt=sc.dt, clock_rate=rate, summary_path=summary,
                 expected=expected, ends=node_ends)
    if code in (0, EXIT_STALLED) and os.path.exists(summary):
        print(f'infopath launch: summary in {summary}', file=sys.stderr)
    return code


def loop_nodes(specs, procs, ends):
    """
    Return ``(expected, node_ends)`` for :func:`~infopath_ros.core.loops.loop_report`.

    ``expected``: ``{node: loop}`` of the loop nodes (``LOOP`` of their class) that
    ``procs`` ran; ``node_ends``: ``{node: exit codes}`` of their process's runs, from the
    supervisor's ``ends`` (by process name). A process is one node (its name is the node's
    without the leading slash) or a ``--compose robot`` group (named after its namespace,
    ``team`` for the root). With ``--compose all`` (no ``procs``) every node ran in the
    launcher, which reads their tallies itself: nothing is expected.
    """
    names = {p.name for p in procs}
    expected, node_ends = {}, {}
    for s in specs:
        own, group = s.fqn.lstrip('/'), s.namespace or 'team'
        proc = own if own in names else group if group in names else None
        loop = node_class(s.executable).LOOP if proc is not None else None
        if loop is None:
            continue
        expected[s.fqn] = loop
        if proc in ends:
            node_ends[s.fqn] = ends[proc]
    return expected, node_ends


def stats_of_logs(log_dir):
    """Return the loop statistics the nodes logged in ``log_dir`` (``core.loops``)."""
    lines = []
    for name in sorted(os.listdir(log_dir)) if os.path.isdir(log_dir) else []:
        try:
            with open(os.path.join(log_dir, name), encoding='utf-8', errors='replace') as f:
                lines += f.readlines()
        except OSError:
            continue
    return stats_from_log(lines)


def report_loops(stats, *, dt, clock_rate, summary_path, expected=None, ends=None):
    """
    Print the run's loops (:func:`~infopath_ros.core.loops.loop_report`) to stderr.

    And write them into the summary at ``summary_path`` (``loops``), if the mission
    wrote one. ``expected`` and ``ends`` (:func:`loop_nodes`) give a row to a loop node
    that logged no stats, saying how its process ended. Nothing is printed when no node
    logged its loop (a run that never started).
    """
    if not stats:
        return None
    report = loop_report(stats, dt=dt, clock_rate=clock_rate, expected=expected, ends=ends)
    for line in report['lines']:
        print(f'infopath launch: {line}', file=sys.stderr)
    try:
        with open(summary_path) as f:
            summary = json.load(f)
    except (OSError, ValueError):
        return report
    summary['loops'] = report
    tmp = f'{summary_path}.tmp'
    with open(tmp, 'w') as f:
        json.dump(summary, f, indent=1)
    os.replace(tmp, summary_path)
    return report


def print_stall_report(summary_path):
    """Print the mission's stall report (``stalled`` of its summary) to stderr."""
    try:
        with open(summary_path) as f:
            lines = (json.load(f).get('stalled') or {}).get('lines') or []
    except (OSError, ValueError):
        lines = []
    if not lines:
        print(f'infopath launch: the mission reported a stall but {summary_path} holds no '
              'report: see its log (logs/mission.log)', file=sys.stderr)
    for line in lines:
        print(f'infopath launch: {line}', file=sys.stderr)


def compose(specs, files, *, timeout_s=0.0, extra=(), stats=None):
    """
    Run every node in this process on one executor (``ros.spin.make_executor``).

    The callbacks never block, so one thread serves all (STYLE §4.2). Returns the exit
    code: the mission's when it ends (0, or ``EXIT_STALLED``), 0 on Ctrl-C/SIGTERM
    (``ros.spin.spin``), 1 on a node that fails to start or on ``timeout_s``. The nodes'
    and the extra processes' loop statistics are appended to ``stats`` (a list).
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from ..ros.spin import make_executor, spin, TIMEOUT, wait_until_acked

    if extra:
        print('infopath launch: --compose runs the extra processes of hooks separately',
              file=sys.stderr)
    children = []
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    nodes = []
    code = 0
    try:
        with tempfile.TemporaryDirectory() as logs:
            children = [Child(p, logs, sys.stdout) for p in extra]
            for s in specs:
                cls = node_class(s.executable)
                nodes.append(cls(**node_kwargs(s.name, s.namespace, files[s.fqn])))
            ex = make_executor()
            for n in nodes:
                ex.add_node(n)
            ender = [n for n, s in zip(nodes, specs) if s.ends_run]
            why = spin(ex, until=lambda: bool(ender) and ender[0].finished.done(),
                       timeout_s=timeout_s, period_s=0.05)
            if why == TIMEOUT:
                print(f'infopath launch: timeout after {timeout_s} s', file=sys.stderr)
                code = 1
            elif ender and ender[0].finished.done():
                code = ender[0].exit_code
                if code == EXIT_STALLED:
                    print(f'infopath launch: mission found that the graph stopped making '
                          f'progress; stopped the graph (exit code {code})', file=sys.stderr)
            stop_all(children, 5.0)
            if stats is not None:
                stats += stats_of_logs(logs)
    except ConfigError as exc:
        print(f'infopath launch: bad parameter: {exc}', file=sys.stderr)
        code = 1
    except KeyboardInterrupt:
        code = 0
    finally:
        for n in nodes:
            n.on_shutdown()
            if stats is not None and n.loop_stats() is not None:
                stats.append(n.loop_stats())
        wait_until_acked(nodes)
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
    return code


def build_parser():
    """Return the ``infopath launch`` argument parser."""
    import argparse

    parser = argparse.ArgumentParser(prog='infopath launch', description=__doc__.split('\n')[1])
    add_arguments(parser)
    return parser


def main(argv=None):
    """Run ``infopath launch`` standalone (``python -m infopath_ros.graph.launch``)."""
    return run(build_parser().parse_args(argv))


if __name__ == '__main__':
    raise SystemExit(main())
