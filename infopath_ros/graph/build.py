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
Scenario -> ROS graph: the node specs and every node's parameters.

:func:`build_graph` turns a validated scenario (``core.scenario.Scenario``) into a list
of :class:`NodeSpec` (executable, node name, namespace, parameters). The launcher
(``infopath_ros.graph.launch``) starts exactly these, ``infopath params`` writes their
parameters as ROS params files (:func:`write_params_files`), and
``launch/infopath.launch.py`` maps the same list onto ``launch_ros`` actions on a full
ROS install. No rclpy here: the description is plain data.

The graph per robot ``r`` (namespace ``robot<r>``): ``follower``, ``adaptation``,
``path_controller`` (+ ``persistent`` with persistent sensing, + ``arbiter_agent`` with
distributed collision arbitration); team (root namespace): ``environment`` (the simulated
sensor: kinematic backend, or ``simulated_sensor``), ``mocap`` (kinematic backend),
``mission``, ``markers``, ``clock`` (with simulated time), ``collision_arbiter`` (with
central collision arbitration, the default).

The vehicle backend has one name everywhere (:data:`BACKENDS`): the graph's
(:class:`GraphOptions`), the follower's ``backend`` parameter and the ``--backend`` of
``infopath launch`` and ``infopath params``. It says where a follower's setpoint goes: to
its own ideal vehicle (``kinematic``) or to a vehicle behind a MAVLink bridge
(``mavlink``). Why ``mavlink`` and not ``sitl``: the graph, and the follower, are the
same whether that vehicle is a simulated PX4 (SITL) or a real one (``infopath params
--backend mavlink`` writes the graph of the hardware); that the vehicles are simulated is
the launcher's business (it has no others: ``graph.sitl`` starts them).
``--backend sitl``, the option's former name, is still accepted (:func:`backend_option`):
the command lines, scripts and ``ros2 launch ... backend:=sitl`` of users use it.
"""

from dataclasses import dataclass, field
import math
import os

import numpy as np

from ..core.errors import ConfigError
from ..core.field import basis_to_params

#: Executable names of the per-robot and team nodes, in start order.
ROBOT_EXECUTABLES = ('follower', 'path_controller', 'adaptation', 'persistent', 'arbiter_agent')
#: Executables that checkpoint their state for a restart (the mission keeps it).
CHECKPOINTED = ('follower', 'path_controller', 'adaptation', 'persistent', 'collision_arbiter',
                'environment')
#: The collision arbitration modes (:class:`GraphOptions`).
ARBITERS = ('central', 'distributed')
#: The node of ``infopath launch --record``'s recorder process (``graph.record``).
RECORDER = '/infopath_recorder'
TEAM_EXECUTABLES = ('environment', 'mocap', 'collision_arbiter', 'mission', 'markers',
                    'clock')
#: The vehicle backends (module docstring): the graph's, the follower's, ``--backend``'s.
BACKENDS = ('kinematic', 'mavlink')
#: Former names of :data:`BACKENDS` the command lines still accept.
BACKEND_ALIASES = {'sitl': 'mavlink'}


def backend_option(text):
    """Return the backend named ``text`` on a command line (an alias gives its backend)."""
    return BACKEND_ALIASES.get(text, text)


@dataclass
class NodeSpec:
    """
    One node of the graph.

    Attributes
    ----------
    executable : str
        Console script (``ros2 run infopath_ros <executable>``).
    name : str
        Node name.
    namespace : str
        ``'robot<r>'`` or ``''`` (team), relative: the launcher may push everything
        under a namespace.
    parameters : dict
        ROS parameters (bool, int, float, str or homogeneous lists).
    ends_run : bool
        This node's clean exit ends the run (the mission).

    """

    executable: str
    name: str
    namespace: str
    parameters: dict = field(default_factory=dict)
    ends_run: bool = False

    @property
    def fqn(self):
        """Fully qualified node name, e.g. ``/robot1/adaptation``."""
        return f'/{self.namespace}/{self.name}' if self.namespace else f'/{self.name}'


@dataclass
class GraphOptions:
    """
    How to run a scenario as a graph.

    Attributes
    ----------
    backend : str
        ``'kinematic'`` (ideal vehicles, simulated mocap and environment) or ``'mavlink'``
        (PX4 vehicles through MAVLink bridges, which the graph leaves out, as the mocap:
        ``graph.sitl`` adds simulated ones, hardware has its own); :data:`BACKENDS`.
    simulated_sensor : bool
        With the ``mavlink`` backend, the graph has the simulated sensor too (the
        ``environment``, reading ``vehicle/pose``): the launcher's simulated vehicles.
        The kinematic backend always has it.
    sim_time_rate : float or None
        Drive the graph on simulated time at this multiple of real time (a ``clock``
        node, ``use_sim_time`` everywhere); None: the system clock.
    epoch_s : float
        Time of step 0 on the node clock (0 with simulated time).
    duration_s : float
        End the mission after this much mission time; 0: at the end of path shaping.
    summary_path : str
        The mission's JSON summary ('' = none).
    resolution : int or None
        Override of the quadrature resolution of the path controllers.
    mocap_rate_hz, mocap_noise_std_m, mocap_latency_s : float
        Simulated mocap (0, 0, 0 reproduces the in-process simulator).
    altitude_m : float
        Flight altitude of setpoints and paths.
    stale_timeout_s : float
        Inputs missing this long are reported STALE.
    stall_timeout_s : float
        The mission's progress watchdog: a step held this long [wall s] ends the run with
        the stall report and exit code 4 (``mission_node``); 0: never.
    markers : bool
        Start the ``markers`` node (viewers).
    smooth_steps : list of int or None
        Per robot, the follower's setpoint smoothing (``follower_node``); None: none.
    tracking_margin : list of float or None
        Per robot, added to its safety radius in the collision arbiter (map units): how
        far its vehicle may be from its lock-step position; None: 0. The mission still
        checks the scenario's safety radii.
    state_dir, run_id : str
        Where the mission keeps its state for a restart, and this run's id
        (``mission_node``); '' = no state.
    arbiter : str
        With a collision section: ``'central'`` (the team's ``collision_arbiter``, thesis
        ch. 7) or ``'distributed'`` (an ``arbiter_agent`` per robot, thesis §6.6.2; fixed
        paths, Greedy or Min-Time: :func:`agent_params`).
    also_wait_for : tuple of str
        Fully qualified names of nodes outside the graph that the clock's start barrier
        waits for too (``infopath launch --record``: the recorder, which says on
        ``/diagnostics`` when it has matched every topic of the graph).

    """

    backend: str = 'kinematic'
    simulated_sensor: bool = False
    sim_time_rate: object = None
    epoch_s: float = 0.0
    duration_s: float = 0.0
    summary_path: str = ''
    resolution: object = None
    mocap_rate_hz: float = 0.0
    mocap_noise_std_m: float = 0.0
    mocap_latency_s: float = 0.0
    altitude_m: float = 1.0
    stale_timeout_s: float = 2.0
    stall_timeout_s: float = 60.0
    markers: bool = True
    smooth_steps: object = None
    tracking_margin: object = None
    state_dir: str = ''
    run_id: str = ''
    arbiter: str = 'central'
    also_wait_for: tuple = ()


def parse_sets(items):
    """
    Return the scenario overrides of ``--set KEY=VALUE`` items (values are YAML).

    Raises
    ------
    ValueError
        An item without ``=`` or without a key.

    """
    import yaml

    overrides = {}
    for item in items:
        key, sep, value = item.partition('=')
        if not sep or not key:
            raise ValueError(f'--set: expected KEY=VALUE, got {item!r}')
        overrides[key] = yaml.safe_load(value)
    return overrides


def _flat(points):
    return [float(x) for x in np.asarray(points, dtype=float).ravel()]


def _floats(values):
    return [float(x) for x in np.asarray(values, dtype=float).ravel()]


def basis_params(sc):
    """Return the basis/region parameters shared by several nodes (``core.field``'s schema)."""
    return basis_to_params(sc.region, sc.basis)


def _collision(sc):
    return getattr(sc, 'collision', None)


def _persistent(sc):
    return getattr(sc, 'persistent', None)


def build_graph(scenario, options=None):
    """
    Return the node specs of a scenario's graph.

    Parameters
    ----------
    scenario : Scenario
        A validated scenario.
    options : GraphOptions, optional

    Returns
    -------
    list of NodeSpec

    Raises
    ------
    ValueError
        An unknown backend.

    """
    sc = scenario
    o = options or GraphOptions()
    if o.backend not in BACKENDS:
        raise ValueError(f"backend: expected 'kinematic' or 'mavlink', got {o.backend!r}")
    if o.arbiter not in ARBITERS:
        raise ValueError(f"arbiter: expected 'central' or 'distributed', got {o.arbiter!r}")
    g = sc.gains
    N = sc.n_robots
    sim = o.sim_time_rate is not None
    common = {'dt': float(sc.dt), 'epoch_s': float(o.epoch_s),
              'stale_timeout_s': float(o.stale_timeout_s)}
    # Simulated time only where a node reads the clock: the followers pace the lock step
    # on it, the mocap delays samples on it, the mission ends on it and its watchdog
    # tells a due step from one the clock has not reached on it. The others only use
    # step stamps, and every /clock tick would cost each of them a callback (at 100 Hz and
    # a dozen nodes, a visible share of 2 cores).
    clocked = {'use_sim_time': True} if sim else {}
    pers = _persistent(sc)
    coll = _collision(sc)
    basis = basis_params(sc)
    pose_qos = 'state' if o.backend == 'kinematic' else 'sensor'
    specs = []
    for r in range(1, N + 1):
        ns = f'robot{r}'
        path = sc.paths[r - 1]
        speed = float(sc.speeds[r - 1])
        rob = dict(common, robot=r, n_robots=N)
        specs.append(NodeSpec('follower', 'follower', ns, dict(
            rob, **clocked, initial_path=_flat(path), start=int(sc.starts[r - 1]), speed=speed,
            learning_laps=int(sc.learning_laps), top_speed=speed,
            use_speed_profile=pers is not None, use_arbiter=coll is not None,
            backend=o.backend,
            altitude_m=float(o.altitude_m), pose_qos=pose_qos,
            smooth_steps=int(o.smooth_steps[r - 1]) if o.smooth_steps is not None else 0)))
        specs.append(NodeSpec('path_controller', 'path_controller', ns, dict(
            rob, **basis, initial_path=_flat(path),
            resolution=int(o.resolution or sc.resolution), K=float(g.K), W_s=float(g.W_s),
            W_n=float(g.W_n), waypoint_speed_ratio=float(g.waypoint_speed_ratio),
            speed=speed, learning_laps=int(sc.learning_laps),
            shaping_steps=int(sc.shaping_steps), shaping_every=int(sc.shaping_every),
            use_speed_profile=pers is not None,
            persistent=bool(pers is not None and pers.switching),
            guard=bool(pers is not None and pers.guard),
            # Moves are filtered by the central arbiter only (the distributed one needs
            # fixed paths: no move to filter).
            collision=coll is not None and o.arbiter == 'central',
            pois=_flat(pers.pois) if pers is not None else [0.5, 0.5],
            guard_radius=float(np.max(pers.rho)) if pers is not None else 0.1,
            tau_dwell=float(pers.tau_dwell) if pers is not None else 0.009,
            # Both backends simulate the sensor from the scenario's a: V is known (SPEC §5).
            lyapunov=True, a_true=_floats(sc.a_true), Gamma=_floats(g.Gamma),
            altitude_m=float(o.altitude_m))))
        specs.append(NodeSpec('adaptation', 'adaptation', ns, dict(
            rob, **basis, gamma=float(g.gamma), Gamma=_floats(g.Gamma), w=float(g.w),
            zeta=float(g.zeta), D_max=0.0 if math.isinf(g.D_max) else float(g.D_max),
            l_const=float(g.l_const), a_hat_init=_floats(sc.a_hat_init),
            learning_laps=int(sc.learning_laps), pose_qos=pose_qos,
            profile_every=int(getattr(pers, 'profile_every', 1)) if pers is not None else 0)))
        if pers is not None:
            specs.append(NodeSpec('persistent', 'persistent', ns, dict(
                rob, **persistent_params(sc), initial_path=_flat(path))))
        if coll is not None and o.arbiter == 'distributed':
            specs.append(NodeSpec('arbiter_agent', 'arbiter_agent', ns, dict(
                rob, **agent_params(sc, r, o.tracking_margin))))
    team = dict(common)
    if o.backend == 'kinematic' or o.simulated_sensor:
        env = dict(team, **basis, n_robots=N, a_true=_floats(sc.a_true), seed=int(sc.seed),
                   pose_qos=pose_qos, persistent=pers is not None)
        if pers is not None:
            # The field is consumed with rho_consume (thesis §7.2), the controller's rho
            # being the model.
            env.update(pois=_flat(pers.pois), rho=_floats(pers.rho_consume), c=_floats(pers.c))
        specs.append(NodeSpec('environment', 'environment', '', env))
    if o.backend == 'kinematic':
        specs.append(NodeSpec('mocap', 'mocap', '', dict(
            team, **(clocked if o.mocap_latency_s > 0 else {}), n_robots=N,
            rate_hz=float(o.mocap_rate_hz),
            noise_std_m=float(o.mocap_noise_std_m), latency_s=float(o.mocap_latency_s),
            seed=int(sc.seed), pose_qos=pose_qos)))
    if coll is not None and o.arbiter == 'central':
        arb = collision_params(sc)
        arb['safety_radius'] = _arbiter_radii(sc, o.tracking_margin)
        specs.append(NodeSpec('collision_arbiter', 'collision_arbiter', '',
                              dict(team, n_robots=N, **arb)))
    mission = NodeSpec('mission', 'mission', '', dict(
        team, **clocked, n_robots=N,
        learning_laps=int(sc.learning_laps),
        shaping_steps=int(sc.shaping_steps), duration_s=float(o.duration_s),
        summary_path=str(o.summary_path), state_dir=str(o.state_dir), run_id=str(o.run_id),
        safety_radii=_floats(coll.safety_radius) if coll is not None else [0.0],
        # The kinematic vehicle without smoothing is its progress position: no per-step
        # vehicle/pose to the mission (mission_node, pose_topic).
        pose_topic=('mocap/pose' if o.backend != 'kinematic' else 'vehicle/pose'
                    if o.smooth_steps is not None and any(o.smooth_steps) else 'progress'),
        persistent=pers is not None, track_setpoints=o.backend != 'kinematic',
        keep_checkpoints=[s.fqn.lstrip('/') for s in specs
                          if s.executable in CHECKPOINTED] or [''],
        stall_timeout_s=float(o.stall_timeout_s),
        **({'rho': _floats(pers.rho), 'c': _floats(pers.c)} if pers is not None else {})),
        ends_run=True)
    specs.append(mission)
    if o.markers:
        mk = dict(team, n_robots=N, region=basis['region'], altitude_m=float(o.altitude_m),
                  persistent=pers is not None, collision=coll is not None)
        if pers is not None:
            mk.update(rho=_floats(pers.rho))
        specs.append(NodeSpec('markers', 'markers', '', mk))
    if sim:
        expected = [s.fqn for s in specs] + list(o.also_wait_for)
        engaged = ([f'/robot{r}/engaged' for r in range(1, N + 1)] if o.backend == 'mavlink'
                   else [''])
        specs.append(NodeSpec('clock', 'clock', '', {
            'dt': float(sc.dt), 'rate': float(o.sim_time_rate), 'expected_nodes': expected,
            'engaged_topics': engaged}))
    if sim:
        # The nodes on the system clock learn the simulated clock's start from the clock
        # node (ros.node.InfopathNode.stale: the start barrier is no hold).
        for s in specs:
            if s.executable != 'clock' and not s.parameters.get('use_sim_time'):
                s.parameters['clock_start_gate'] = True
    # Who the stall report names as never heard from (relative: the launcher may push
    # the graph under a namespace).
    mission.parameters['expected_nodes'] = [s.fqn.lstrip('/') for s in specs
                                            if s is not mission]
    return specs


def persistent_params(sc):
    """Return the ``persistent`` node's scenario parameters (persistent sensing)."""
    p = _persistent(sc)
    out = dict(basis_params(sc), pois=_flat(p.pois), rho=_floats(p.rho), c=_floats(p.c),
               v_min=_floats(p.v_min), v_max=_floats(p.v_max),
               profile_every=int(getattr(p, 'profile_every', 1)),
               smooth=bool(p.smooth), switching=bool(p.switching), guard=bool(p.guard),
               shortest_period=bool(getattr(p, 'shortest_period', False)),
               learning_laps=int(sc.learning_laps), shaping_steps=int(sc.shaping_steps))
    if getattr(p, 'smooth_eps', None) is not None:
        out['smooth_eps'] = float(p.smooth_eps)
    return out


def collision_params(sc):
    """
    Return the ``collision_arbiter`` node's scenario parameters.

    With persistent sensing they include what the coverage policies (All-Time,
    Time-Window) need: the basis, the points of interest, footprints, consumption rates
    and ``profile_every`` (the steps whose estimates give phi).

    Raises
    ------
    ConfigError
        A coverage policy without a persistent section (``collision.policy``), as the
        simulator's ``ReshapingArbiter.for_team``.

    """
    c = _collision(sc)
    p = _persistent(sc)
    policy = str(c.policy)
    if p is None and policy in ('all_time', 'time_window1', 'time_window3'):
        raise ConfigError('collision.policy', policy,
                          'needs a persistent section (its points of interest)')
    vbar = p.v_max if p is not None else sc.speeds
    out = {'region': _flat(sc.region.vertices), 'safety_radius': _floats(c.safety_radius),
           'policy': policy, 'continue_cost': str(c.continue_cost),
           'speed_bound': _floats(vbar),
           'waypoint_speed_ratio': float(sc.gains.waypoint_speed_ratio),
           'use_speed_profile': p is not None, 'speeds': _floats(sc.speeds),
           'learning_laps': int(sc.learning_laps), 'shaping_steps': int(sc.shaping_steps),
           'shaping_every': int(sc.shaping_every)}
    if p is not None:
        out.update(basis_params(sc), pois=_flat(p.pois), rho=_floats(p.rho), c=_floats(p.c),
                   profile_every=int(getattr(p, 'profile_every', 1)))
    return out


def _arbiter_radii(sc, tracking_margin):
    """Return the arbiter's safety radii: the scenario's plus the tracking margins."""
    rho = np.broadcast_to(np.asarray(sc.collision.safety_radius, dtype=float), (sc.n_robots,))
    if tracking_margin is not None:
        rho = rho + np.asarray(tracking_margin, dtype=float)
    return _floats(rho)


def agent_params(sc, robot, tracking_margin=None):
    """
    Return robot ``robot``'s (1-based) ``arbiter_agent`` scenario parameters.

    Raises
    ------
    ConfigError
        What the distributed arbiter cannot do (``core.distributed_arbiter``): shaping
        steps (``phases.shaping_steps``: its zones are those of fixed paths) or a policy
        other than Greedy and Min-Time (``collision.policy``: the coverage policies need
        every robot's coverage history).

    """
    c = _collision(sc)
    p = _persistent(sc)
    if int(sc.shaping_steps) > 0:
        raise ConfigError('phases.shaping_steps', sc.shaping_steps,
                          'the distributed arbiter needs fixed paths (set it to 0)')
    if str(c.policy) not in ('greedy', 'min_time'):
        raise ConfigError('collision.policy', c.policy,
                          "the distributed arbiter supports 'greedy' and 'min_time'")
    vbar = p.v_max if p is not None else sc.speeds
    return {'paths': _flat(np.concatenate(sc.paths)),
            'path_sizes': [len(q) for q in sc.paths],
            'starts': [int(k) for k in sc.starts],
            'safety_radius': _arbiter_radii(sc, tracking_margin),
            'speed_bound': float(np.max(vbar)), 'policy': str(c.policy),
            'continue_cost': str(c.continue_cost), 'use_speed_profile': p is not None,
            'speeds': [float(sc.speeds[robot - 1])]}


def params_document(specs):
    """
    Return the ROS params-file mapping of node specs.

    ``{fqn: {'ros__parameters': {...}}}``, the format ``--params-file`` reads.
    """
    return {s.fqn: {'ros__parameters': dict(s.parameters)} for s in specs}


def params_file_name(spec):
    """Return the params file name of a node, e.g. ``robot1.adaptation.yaml``."""
    return (f'{spec.namespace}.{spec.name}' if spec.namespace else spec.name) + '.yaml'


def write_params_files(specs, out_dir):
    """
    Write one ROS params file per node into ``out_dir``.

    Returns
    -------
    dict
        ``fqn -> path`` of each file written.

    """
    import yaml

    os.makedirs(out_dir, exist_ok=True)
    written = {}
    for s in specs:
        path = os.path.join(out_dir, params_file_name(s))
        with open(path, 'w', encoding='utf-8') as f:
            yaml.safe_dump({s.fqn: {'ros__parameters': s.parameters}}, f,
                           default_flow_style=None, sort_keys=True, width=99)
        written[s.fqn] = path
    return written
