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
``infopath launch SCENARIO --backend mavlink``: simulated PX4 vehicles, bridges, truth, mocap.

:func:`launch_sitl_hook` is the launcher's hook (``infopath_ros.graph.launch.HOOKS['sitl']``):
given the graph the launcher built for ``backend='mavlink'`` with its simulated sensor
(the followers publish ``setpoint`` only and read ``mocap/pose``; the ``environment``
reads ``vehicle/pose``) it returns the extra processes that make the vehicles real, from
that graph alone (the followers' parameters, the environment's seed) and the launcher's
``--sitl-*`` and ``--mocap-*`` options:

* ``sitl`` - one process running the N :class:`~infopath_ros.sitl.SimVehicle` in real
  time (a child process of its own) and the ``sitl_truth`` node
  (:mod:`infopath_ros.nodes.sitl_truth`) that samples each vehicle's true pose on the
  lock-step grid, as the kinematic follower does, and publishes it as the simulated
  mocap ``robot<r>/mocap/pose`` (the ``mocap`` node's parameters: rate, noise, latency,
  seed) and as ``robot<r>/vehicle/pose`` (for the environment);
* ``robot<r>/mavlink_bridge`` - one bridge per vehicle.

Every one of them is configured as each node of the graph is, by a ROS params file
(``RUN_DIR/params_sitl``): :func:`truth_spec` and :func:`bridge_spec` are their
parameters, which ``bench/bench_bridge.py`` starts the same way.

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

import numpy as np

from . import build as gp
from .process import node_argv, Process
from ..core.collision.zones import check_starts, compute_collision_zones
from ..core.paths import trailing_mean_offset_bound

__all__ = ['bridge_port', 'bridge_spec', 'launch_sitl_hook', 'sitl_settings', 'TRUTH_MODULE',
           'truth_spec', 'tracking_settings']

#: The module of the ``sitl`` process (not a registry executable: no class to compose).
TRUTH_MODULE = 'infopath_ros.nodes.sitl_truth'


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
        raise ValueError(f'--backend mavlink: --sim-time must be in (0, 1] (a slow-motion '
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
            f'--backend mavlink: at --sim-time {rate:g} the setpoints are smoothed over up to '
            f'{max(steps)} steps and the arbiter widens the safety radii to '
            f'{np.round(radii, 4).tolist()}; then {exc}. Fly slower (a smaller --sim-time), '
            f'or allow more (--sitl-accel) or a larger arena (--sitl-scale)') from None


def truth_spec(start_xy, bridge_ports, *, first_instance, scale, epoch_s, dt, mocap=None,
               use_sim_time=False):
    """
    Return the ``sitl_truth`` node of the ``sitl`` process, with its parameters.

    ``start_xy``: x, y of each vehicle's start [scenario units], ``bridge_ports``: the
    port each vehicle sends to; ``mocap``: the ``mocap`` node's ``rate_hz``,
    ``noise_std_m``, ``noise_std_yaw_rad``, ``latency_s``, ``seed`` (default: its
    defaults); ``use_sim_time``: the mocap's delay on simulated time.
    """
    params = {'first_instance': int(first_instance), 'scale': float(scale),
              'start_xy': [float(x) for x in start_xy],
              'bridge_ports': [int(p) for p in bridge_ports], 'epoch_s': float(epoch_s),
              'dt': float(dt), **(mocap or {})}
    if use_sim_time:
        params['use_sim_time'] = True
    return gp.NodeSpec('sitl_truth', 'sitl_truth', '', params)


def bridge_spec(robot, n_robots, *, port, target_sysid, altitude_m, scale, **params):
    """
    Return robot ``robot``'s ``mavlink_bridge`` node, listening on 127.0.0.1:``port``.

    ``params``: more of the bridge's parameters (``nodes/mavlink_bridge_node.py``).
    """
    return gp.NodeSpec('mavlink_bridge', 'mavlink_bridge', f'robot{robot}', dict(
        url=f'udpin:127.0.0.1:{int(port)}', target_sysid=int(target_sysid),
        robot=int(robot), n_robots=int(n_robots), altitude_m=float(altitude_m),
        scale=float(scale), pose_qos='sensor', **params))


def launch_sitl_hook(args, specs, run_dir):
    """
    Return the processes that fly the graph ``specs`` on simulated PX4 vehicles.

    Parameters
    ----------
    args : argparse.Namespace
        The ``infopath launch`` arguments (``sim_time``, ``fast``, ``mocap_*``,
        ``sitl_*``).
    specs : list of infopath_ros.graph.build.NodeSpec
        The graph built for ``backend='mavlink'`` with ``simulated_sensor``.
    run_dir : str
        The run directory (params files go to ``run_dir/params_sitl``).

    Returns
    -------
    list of infopath_ros.graph.process.Process

    Raises
    ------
    RuntimeError
        ``--fast`` or ``--sim-time`` above 1 (real vehicles run in real time), a bad SITL
        setting, or a graph without followers on the ``mavlink`` backend or without its
        simulated sensor (the ``environment``).

    """
    if args.fast:
        raise RuntimeError('--backend mavlink runs the vehicles in real time: drop --fast')
    try:
        cfg = sitl_settings(args)
    except ValueError as exc:
        raise RuntimeError(str(exc)) from None
    followers = sorted((s for s in specs if s.executable == 'follower'),
                       key=lambda s: s.parameters['robot'])
    if not followers or any(s.parameters.get('backend') != 'mavlink' for s in followers):
        raise RuntimeError('--backend mavlink needs followers on the mavlink backend')
    env = next((s for s in specs if s.executable == 'environment'), None)
    if env is None:
        raise RuntimeError('--backend mavlink: the graph has no simulated sensor (an '
                           'environment node) for the simulated vehicles')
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
    # The sitl process is the mocap too (sitl_truth): the mocap node's parameters, its
    # seed the scenario's, as the environment's.
    mocap = {'rate_hz': float(args.mocap_rate), 'noise_std_m': float(args.mocap_noise),
             'noise_std_yaw_rad': 0.0, 'latency_s': float(args.mocap_latency),
             'seed': int(env.parameters['seed'])}
    nodes = [truth_spec(starts, ports, first_instance=first, scale=cfg['scale'],
                        epoch_s=p0['epoch_s'], dt=p0['dt'], mocap=mocap,
                        # The delay is simulated time, as the mocap node's (the stamps are).
                        use_sim_time=mocap['latency_s'] > 0 and args.sim_time is not None)]
    for r in range(1, n + 1):
        nodes.append(bridge_spec(
            r, n, port=ports[r - 1], target_sysid=first + r, altitude_m=cfg['altitude_m'],
            scale=cfg['scale'], stamp_rate=float(rate),
            # A step's setpoint comes every dt / rate real seconds.
            ff_timeout_s=max(0.2, 3.0 * float(p0['dt']) / rate)))
    files = gp.write_params_files(nodes, os.path.join(run_dir, 'params_sitl'))
    truth = nodes[0]
    return [Process('sitl', node_argv(truth, files[truth.fqn], module=TRUTH_MODULE))] + [
        Process(b.fqn.lstrip('/'), node_argv(b, files[b.fqn])) for b in nodes[1:]]
