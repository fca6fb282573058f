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
``infopath launch SCENARIO --backend sitl``: simulated PX4 vehicles, bridges, truth, mocap.

:func:`launch_sitl_hook` is the launcher's hook (``infopath_ros.graph.launch.HOOKS['sitl']``):
given the graph the launcher built for ``backend='sitl'`` (the followers fly the
``mavlink`` backend: they publish ``setpoint`` only and read ``mocap/pose``) it returns the
extra processes that make the vehicles real:

* ``sitl`` - one process running the N :class:`~infopath_ros.sitl.SimVehicle` in real
  time (a child process of its own) and the ``sitl_truth`` node
  (:mod:`infopath_ros.nodes.sitl_truth`) that samples each vehicle's true pose on the
  lock-step grid, as the kinematic follower does, and publishes it as the simulated
  mocap ``robot<r>/mocap/pose`` (the ``mocap`` node's parameters: rate, noise, latency,
  seed) and as ``robot<r>/vehicle/pose``;
* ``robot<r>/mavlink_bridge`` - one bridge per vehicle;
* ``environment`` - the simulated sensor, with the parameters the kinematic backend
  gives it (the graph leaves it out for hardware), reading ``vehicle/pose`` from
  ``sitl_truth``.

Scale and instances are the launcher's options (checked by :func:`sitl_settings`):

* ``--sitl-scale S`` - vehicle metres per scenario unit (default 1.0: the scenario's
  unit square is flown as a 1 m square; speeds in units/s become ``S`` m/s).
* ``--sitl-altitude M`` - flight altitude [m] (default 1.0).
* ``--sitl-first-instance I`` - PX4 instance of robot 1 (default 0: instances
  ``0 .. N-1``, sysids ``1 .. N``); concurrent runs must use disjoint ranges.

Slow motion: ``--sim-time RATE`` with ``RATE <= 1`` flies the scenario at ``RATE`` times
its speeds (the graph runs on simulated time, the vehicles in real time). The thesis's
speeds (up to 3 units/s, ch. 7) around zig-zag corners 0.13 units apart need far more
than a PX4 quadrotor's 3 m/s^2 of horizontal acceleration (MPC_ACC_HOR) in a 1 m arena;
at ``RATE = 0.1`` they need ~1/100 of it. The simulated mocap's stamps are then simulated
time: the bridge forwards only fresh poses (``mocap_max_age_s``), so the vehicles fly on
their own GPS-aided estimate.

Ports: instance ``i`` binds PX4's ``14580 + i`` and sends to the bridge, which listens on
:func:`bridge_port` ``(i)`` = ``14540 + i`` (PX4's) for ``i <= 9`` and ``30000 + i``
beyond (PX4 folds every ``i > 9`` onto 14549, which one listener per vehicle cannot
share). Each vehicle starts on the ground under its robot's start waypoint.
"""

import math
import os
import sys

import numpy as np

from . import build as gp
from .process import node_argv, Process
from ..core.collision.zones import check_starts, compute_collision_zones
from ..core.paths import trailing_mean_offset_bound
from ..core.scenario import load_scenario
from ..nodes import registry

__all__ = ['bridge_port', 'launch_sitl_hook', 'sitl_settings', 'tracking_settings']


def bridge_port(instance):
    """Return the UDP port the bridge of PX4 instance ``instance`` listens on."""
    i = int(instance)
    if not 0 <= i <= 35000:
        raise ValueError(f'instance must be 0..35000, got {instance}')
    return 14540 + i if i <= 9 else 30000 + i


def sitl_settings(args):
    """
    Check the SITL options of the launcher's ``args`` (see the module docstring).

    Returns
    -------
    dict
        ``scale``, ``altitude_m``, ``first_instance``, ``accel``, ``tracking_error``, and
        ``rate`` (``--sim-time``, 1.0 without: simulated seconds per real second).

    Raises
    ------
    ValueError
        A value out of its range (the message names the option and the value).

    """
    rate = getattr(args, 'sim_time', None)
    if rate is not None and not 0.0 < rate <= 1.0:
        raise ValueError(f'--backend sitl: --sim-time must be in (0, 1] (a slow-motion '
                         f'flight; the vehicles run in real time), got {rate}')
    out = {'rate': 1.0 if rate is None else float(rate)}
    for key, option, default, lo, hi in (
            ('scale', 'sitl_scale', 1.0, 1e-3, 1e4),
            ('altitude_m', 'sitl_altitude', 1.0, 0.1, 500.0),
            ('first_instance', 'sitl_first_instance', 0, 0, 250),
            ('accel', 'sitl_accel', 1.5, 0.05, 20.0),
            ('tracking_error', 'sitl_tracking_error', 0.03, 0.0, 100.0)):
        value = getattr(args, option, None)
        value = default if value is None else value
        if not (lo <= value <= hi):   # also refuses NaN
            raise ValueError(f'--{option.replace("_", "-")}: must be in [{lo}, {hi}], '
                             f'got {value!r}')
        out[key] = value
    return out


def tracking_settings(scenario, args):
    """
    Return per robot the follower's ``smooth_steps`` and the arbiter's tracking margin.

    A robot's fastest speed ``v`` (units/s: its persistent ``v_max``, else its constant
    speed) is flown at ``u = v S R`` m/s (``--sitl-scale`` S, ``--sim-time`` R, 1 without).
    Its smoothed setpoint (``follower_node``, Smoothing: the mean of the last ``N + 1``
    steps) asks at most ``2 u / T`` of the vehicle over a window of ``T`` real seconds (a
    reversal, the worst velocity change), so ``T = 2 u / A`` keeps it within
    ``--sitl-accel`` A: ``N = ceil(T R / dt)`` steps (T R simulated seconds). The setpoint
    is then within ``core.paths.trailing_mean_offset_bound(v, dt, N)`` of the robot's
    lock-step position (a bound), and ``--sitl-tracking-error`` E (metres, so ``E / S``
    units) is allowed for PX4's tracking of the setpoint (an allowance: docs/px4.md
    compares it with the measured ``plan_offset``, which exceeds it where the lock step
    stalls). Their sum is added to the robot's safety radius in the arbiter, so two
    vehicles keep the scenario's safety distance whenever their lock-step positions keep
    the arbiter's and each vehicle tracks its setpoint within E.

    Returns
    -------
    smooth_steps : list of int
    tracking_margin : list of float
        Map units.

    Raises
    ------
    ValueError
        A bad SITL option (:func:`sitl_settings`).

    """
    cfg = sitl_settings(args)
    rate = cfg['rate']
    pers = getattr(scenario, 'persistent', None)
    fastest = np.broadcast_to(pers.v_max if pers is not None else scenario.speeds,
                              (scenario.n_robots,))
    dt = float(scenario.dt)
    steps, margin = [], []
    for v in fastest:
        window_s = 2.0 * v * cfg['scale'] * rate / cfg['accel']
        n = math.ceil(window_s * rate / dt - 1e-9)
        steps.append(n)
        margin.append(trailing_mean_offset_bound(float(v), dt, n)
                      + cfg['tracking_error'] / cfg['scale'])
    coll = getattr(scenario, 'collision', None)
    if coll is not None:
        _check_widened_starts(scenario, np.broadcast_to(coll.safety_radius, (len(margin),))
                              + np.asarray(margin), rate, steps)
    return steps, margin


def _check_widened_starts(scenario, radii, rate, steps):
    """Refuse a flight whose widened safety disks overlap, or share a zone, at the starts."""
    starts = []
    for path, k in zip(scenario.paths, scenario.starts):
        seg = np.hypot(*np.diff(np.asarray(path, dtype=float), axis=0).T)
        starts.append(float(np.sum(seg[:int(k)])))
    try:         # either refuses: no zone can be left, or the starts overlap / share one
        check_starts(compute_collision_zones(list(scenario.paths), radii), starts)
    except ValueError as exc:
        raise ValueError(
            f'--backend sitl: at --sim-time {rate:g} the setpoints are smoothed over up to '
            f'{max(steps)} steps and the arbiter widens the safety radii to '
            f'{np.round(radii, 4).tolist()}; then {exc}. Fly slower (a smaller --sim-time), '
            f'or allow more (--sitl-accel) or a larger arena (--sitl-scale)') from None


def _team_specs(args, specs):
    """Return the kinematic graph's environment and mocap specs (same scenario, epoch)."""
    sc = load_scenario(args.scenario, overrides=gp.parse_sets(args.set))
    p0 = specs[0].parameters
    opts = gp.GraphOptions(backend='kinematic', epoch_s=float(p0['epoch_s']),
                           mocap_rate_hz=args.mocap_rate, mocap_noise_std_m=args.mocap_noise,
                           mocap_latency_s=args.mocap_latency, markers=False)
    out = []
    for s in gp.build_graph(sc, opts):
        if s.executable in ('environment', 'mocap'):
            s.parameters['pose_qos'] = 'sensor'
            out.append(s)
    return out


def launch_sitl_hook(args, specs, run_dir):
    """
    Return the processes that fly the graph ``specs`` on simulated PX4 vehicles.

    Parameters
    ----------
    args : argparse.Namespace
        The ``infopath launch`` arguments (``scenario``, ``set``, ``sim_time``, ``fast``,
        ``mocap_*``).
    specs : list of infopath_ros.graph.build.NodeSpec
        The graph built for ``backend='sitl'``.
    run_dir : str
        The run directory (params files go to ``run_dir/params_sitl``).

    Returns
    -------
    list of infopath_ros.graph.process.Process

    Raises
    ------
    RuntimeError
        ``--fast`` or ``--sim-time`` above 1 (real vehicles run in real time), a bad SITL
        setting,
        or a graph without followers on the ``mavlink`` backend.

    """
    if args.fast:
        raise RuntimeError('--backend sitl runs the vehicles in real time: drop --fast')
    try:
        cfg = sitl_settings(args)
    except ValueError as exc:
        raise RuntimeError(str(exc)) from None
    followers = sorted((s for s in specs if s.executable == 'follower'),
                       key=lambda s: s.parameters['robot'])
    if not followers or any(s.parameters.get('backend') != 'mavlink' for s in followers):
        raise RuntimeError('--backend sitl needs followers on the mavlink backend')
    n = len(followers)
    rate = cfg['rate']
    first = cfg['first_instance']
    p0 = followers[0].parameters
    starts = []
    for s in followers:
        path = s.parameters['initial_path']
        k = int(s.parameters['start'])
        starts += [float(path[2 * k]), float(path[2 * k + 1])]
    ports = [bridge_port(first + r) for r in range(n)]
    sitl_argv = [sys.executable, '-m', 'infopath_ros.nodes.sitl_truth',
                 '--first-instance', str(first), '--scale', repr(cfg['scale']),
                 '--start', ','.join(repr(x) for x in starts),
                 '--bridge-ports', ','.join(str(p) for p in ports),
                 '--epoch', repr(float(p0['epoch_s'])), '--dt', repr(float(p0['dt']))]
    # The sitl process is the mocap too (truth_node): the mocap node's parameters.
    team = {s.executable: s for s in _team_specs(args, specs)}
    m = team.pop('mocap').parameters
    sitl_argv += ['--mocap-rate', repr(float(m['rate_hz'])),
                  '--mocap-noise', repr(float(m['noise_std_m'])),
                  '--mocap-noise-yaw', repr(float(m.get('noise_std_yaw_rad', 0.0))),
                  '--mocap-latency', repr(float(m['latency_s'])),
                  '--mocap-seed', str(int(m['seed'])), '--ros-args', '-r', '__node:=sitl_truth']
    if m['latency_s'] > 0 and args.sim_time is not None:
        # The delay is simulated time, as the mocap node's (the stamps are).
        sitl_argv += ['-p', 'use_sim_time:=true']
    procs = [Process('sitl', sitl_argv)]
    for r, s in enumerate(followers, start=1):
        argv = [sys.executable, '-m', registry.node('mavlink_bridge')[0], '--ros-args',
                '-r', '__node:=mavlink_bridge', '-r', f'__ns:=/{s.namespace}']
        for k, v in (('url', f'udpin:127.0.0.1:{ports[r - 1]}'),
                     ('target_sysid', first + r), ('robot', r), ('n_robots', n),
                     ('altitude_m', cfg['altitude_m']), ('scale', cfg['scale']),
                     ('pose_qos', 'sensor'), ('stamp_rate', rate),
                     # A step's setpoint comes every dt / rate real seconds.
                     ('ff_timeout_s', max(0.2, 3.0 * float(p0['dt']) / rate))):
            argv += ['-p', f'{k}:={v!r}' if isinstance(v, float) else f'{k}:={v}']
        procs.append(Process(f'{s.namespace}/mavlink_bridge', argv))
    files = gp.write_params_files(list(team.values()), os.path.join(run_dir, 'params_sitl'))
    for s in team.values():
        procs.append(Process(s.fqn.lstrip('/'), node_argv(s, files[s.fqn])))
    return procs
