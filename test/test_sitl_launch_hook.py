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

"""``--backend mavlink``: the launch hook's processes and the sitl_truth publisher."""

import argparse
import json
import os
import subprocess
import sys
import time

from geometry_msgs.msg import PoseStamped
from infopath_ros.cli import params as params_cli
from infopath_ros.core.errors import ConfigError
from infopath_ros.core.mocap import MocapModel
from infopath_ros.core.scenario import load_scenario
from infopath_ros.graph import build as gp
from infopath_ros.graph import launch
from infopath_ros.graph.sitl import (bridge_port, launch_sitl_hook, sitl_settings,
                                     tracking_settings)
from infopath_ros.nodes.sitl_truth import read_settings, TruthPublisher
from infopath_ros.ros import conversions as cv
from infopath_ros.ros.qos import COMMAND, SENSOR, STATE
from infopath_ros.sitl import SimVehicle
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CH7 = os.path.join(ROOT, 'config', 'ch7_hardware.yaml')


def _args(**kw):
    base = {'scenario': CH7, 'set': [], 'sim_time': None, 'fast': False, 'mocap_rate': 0.0,
            'mocap_noise': 0.0, 'mocap_latency': 0.0}
    base.update(kw)
    return argparse.Namespace(**base)


def test_settings_from_the_launcher_options():
    assert sitl_settings(_args()) == {'scale': 1.0, 'altitude_m': 1.0, 'first_instance': 0,
                                      'accel': 1.5, 'tracking_error': 0.03, 'rate': 1.0}
    assert sitl_settings(_args(sim_time=0.1))['rate'] == 0.1
    got = sitl_settings(_args(sitl_scale=3.0, sitl_first_instance=12))
    assert got['scale'] == 3.0 and got['first_instance'] == 12
    for name, bad in (('sitl_scale', float('nan')), ('sitl_altitude', -1.0),
                      ('sitl_first_instance', 999)):
        with pytest.raises(ValueError, match='--' + name.replace('_', '-')):
            sitl_settings(_args(**{name: bad}))
    assert [bridge_port(i) for i in (0, 9, 10, 42)] == [14540, 14549, 30010, 30042]
    with pytest.raises(ValueError, match='--sim-time'):
        sitl_settings(_args(sim_time=2.0))


@pytest.mark.parametrize('rate, scale', [(0.1, 1.0), (0.08, 1.0), (0.05, 1.0), (0.05, 3.0)])
def test_smoothed_setpoints_ask_at_most_the_acceleration_limit(rate, scale):
    """
    ``tracking_settings``: N steps of trailing mean keep a reversal at v_max within A.

    Independent of the derivation: a robot flying 1-D at v_max reverses dead at one step;
    its trailing mean, flown at the SITL scale and rate, is differentiated twice in real
    time. The arbiter's margin is the offset bound plus the allowance.
    """
    sc = load_scenario(CH7)
    args = _args(sim_time=rate, sitl_scale=scale, sitl_accel=1.5)
    steps, margin = tracking_settings(sc, args)
    v, dt = float(sc.persistent.v_max[0]), float(sc.dt)
    n = steps[0]
    x = np.concatenate([np.arange(0, 200), 200 - np.arange(1, 200)]) * v * dt     # units
    mean = np.convolve(x, np.ones(n + 1) / (n + 1), mode='valid')
    real_dt = dt / rate
    acc = np.abs(np.diff(mean * scale, 2)) / real_dt ** 2
    assert acc.max() <= 1.5 * (1 + 1e-9)
    assert acc.max() >= 0.45 * 1.5   # and not far more cautious than asked
    assert margin[0] == pytest.approx(v * dt * n / 2 + 0.03 / scale)


def test_a_flight_whose_widened_safety_disks_leave_no_flyable_zone_is_refused():
    """At 0.2 x the thesis's speeds the margin (0.27 units) leaves no flyable zones."""
    with pytest.raises(ValueError, match=r'--sim-time 0\.2 .*radii to \[0\.36, 0\.36\]; then '):
        tracking_settings(load_scenario(CH7), _args(sim_time=0.2))
    assert launch.main([CH7, '--backend', 'mavlink', '--sim-time', '0.2']) == 1


def test_the_backend_has_one_name_and_sitl_is_its_former_one():
    """``--backend sitl`` (the former name) is ``mavlink``, the follower's backend too."""
    import argparse as ap

    params = ap.ArgumentParser()
    params_cli.add_arguments(params)
    for parser, extra in ((launch.build_parser(), []), (params, ['--out', 'x'])):
        for given in ('mavlink', 'sitl'):
            assert parser.parse_args([CH7, '--backend', given] + extra).backend == 'mavlink'
        with pytest.raises(SystemExit):
            parser.parse_args([CH7, '--backend', 'px4'] + extra)
    sc = load_scenario(CH7)
    specs = gp.build_graph(sc, gp.GraphOptions(backend='mavlink'))
    assert {s.parameters['backend'] for s in specs if s.executable == 'follower'} == \
        {'mavlink'}
    # The hardware's graph (infopath params): no simulated sensor nor mocap.
    assert not {'environment', 'mocap'} & {s.executable for s in specs}
    with pytest.raises(ValueError, match='backend'):
        gp.build_graph(sc, gp.GraphOptions(backend='sitl'))


def test_the_sitl_graph_smooths_setpoints_and_widens_the_arbiters_radii(tmp_path):
    """The sitl graph: followers smooth, the arbiter adds the margin, the mission does not."""
    args = launch.build_parser().parse_args([CH7, '--backend', 'mavlink', '--sim-time', '0.1'])
    sc, specs = launch.scenario_and_specs(args, str(tmp_path))
    by = {s.fqn: s.parameters for s in specs}
    # The simulated sensor is a node of the graph, reading the vehicles' true poses
    # (best-effort, as sitl_truth offers them); the clock waits for it too.
    assert by['/environment']['pose_qos'] == 'sensor' and '/mocap' not in by
    assert '/environment' in by['/clock']['expected_nodes']
    assert [by[f'/robot{r}/follower']['smooth_steps'] for r in (1, 2)] == [4, 4]
    assert by['/collision_arbiter']['safety_radius'] == pytest.approx([0.18, 0.18])
    assert by['/mission']['safety_radii'] == pytest.approx([0.09, 0.09])
    assert by['/clock']['engaged_topics'] == ['/robot1/engaged', '/robot2/engaged']
    kin = launch.scenario_and_specs(launch.build_parser().parse_args([CH7]), str(tmp_path))[1]
    by = {s.fqn: s.parameters for s in kin}
    assert by['/robot1/follower']['smooth_steps'] == 0
    assert by['/collision_arbiter']['safety_radius'] == pytest.approx([0.09, 0.09])


def _params(proc):
    """Return the ROS parameters of a process started with a params file."""
    f = proc.argv[proc.argv.index('--params-file') + 1]
    return next(iter(yaml.safe_load(open(f)).values()))['ros__parameters']


def _truth_settings(proc):
    """Return what the sitl_truth node reads from ``proc``'s command line (its ROS args)."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        # Not spun: only its parameters (the params file's are the node /sitl_truth's).
        node = rclpy.create_node('sitl_truth', context=ctx,
                                 cli_args=proc.argv[proc.argv.index('--ros-args'):])
        try:
            return read_settings(node)
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_hook_starts_vehicles_and_bridges_from_the_graph_alone(tmp_path):
    sc = load_scenario(CH7)
    specs = gp.build_graph(sc, gp.GraphOptions(backend='mavlink', simulated_sensor=True,
                                               epoch_s=1234.5))
    # The hook reads the graph and the options only: no scenario (nor --set) to load.
    procs = launch_sitl_hook(_args(sitl_first_instance=42, sitl_scale=2.5,
                                   scenario='/no/such/scenario.yaml', set=['no=such']),
                             specs, str(tmp_path))
    names = [p.name for p in procs]
    # The sitl process is the mocap as well (no mocap node); the environment is the graph's.
    assert names == ['sitl', 'robot1/mavlink_bridge', 'robot2/mavlink_bridge']
    assert procs[0].argv[:3] == [sys.executable, '-m', 'infopath_ros.nodes.sitl_truth']
    sitl = _params(procs[0])
    assert [sitl[k] for k in ('rate_hz', 'noise_std_m', 'noise_std_yaw_rad', 'latency_s',
                              'seed')] == [0.0, 0.0, 0.0, 0.0, sc.seed]
    assert 'use_sim_time' not in sitl
    noisy = launch_sitl_hook(_args(mocap_rate=50.0, mocap_noise=0.002, mocap_latency=0.02,
                                   sim_time=0.1), specs, str(tmp_path / 'noisy'))[0]
    assert _params(noisy)['use_sim_time'] is True   # the delay runs on the clock
    # What the node reads from that command line: the vehicles and the mocap model.
    fleet, mocap, values = _truth_settings(noisy)
    assert (mocap.rate_hz, mocap.noise_std_m, mocap.latency_s) == (50.0, 0.002, 0.02)
    assert fleet.bridge_ports == [14540, 14541] and values['epoch_s'] == 1234.5
    assert sitl['bridge_ports'] == [30042, 30043] and sitl['epoch_s'] == 1234.5
    assert sitl['first_instance'] == 42 and sitl['scale'] == 2.5
    for r in (1, 2):
        path = sc.paths[r - 1][int(sc.starts[r - 1])]
        assert sitl['start_xy'][2 * r - 2:2 * r] == pytest.approx(list(path))
        argv = procs[r].argv
        assert f'__ns:=/robot{r}' in argv and '__node:=mavlink_bridge' in argv
        b = _params(procs[r])
        assert b['url'] == f'udpin:127.0.0.1:{30041 + r}'
        assert (b['target_sysid'], b['scale'], b['robot'], b['n_robots']) == (42 + r, 2.5, r, 2)
        assert b['pose_qos'] == 'sensor' and b['stamp_rate'] == 1.0
    with pytest.raises(RuntimeError, match='real time'):
        launch_sitl_hook(_args(sim_time=2.0), specs, str(tmp_path))
    with pytest.raises(RuntimeError, match='--fast'):
        launch_sitl_hook(_args(fast=True), specs, str(tmp_path))
    assert len(launch_sitl_hook(_args(sim_time=0.2), specs, str(tmp_path / 'slow'))) == 3
    kin = gp.build_graph(sc, gp.GraphOptions(backend='kinematic'))
    with pytest.raises(RuntimeError, match='mavlink'):
        launch_sitl_hook(_args(), kin, str(tmp_path))
    hardware = gp.build_graph(sc, gp.GraphOptions(backend='mavlink'))
    with pytest.raises(RuntimeError, match='simulated sensor'):
        launch_sitl_hook(_args(), hardware, str(tmp_path))


def test_the_truth_node_refuses_a_bad_parameter_by_name(tmp_path):
    """A start point without its port, a bad mocap setting: named, before any vehicle."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        for args, field in ((['-p', 'start_xy:=[0.0, 0.0, 1.0, 1.0]'], 'start_xy'),
                            (['-p', 'latency_s:=-1.0'], 'latency_s'),
                            (['-p', 'bridge_ports:=[0]'], 'bridge_ports')):
            node = rclpy.create_node('sitl_truth', context=ctx, namespace='/bad_truth',
                                     cli_args=['--ros-args'] + args)
            try:
                with pytest.raises(ConfigError, match=f'sitl_truth.{field}'):
                    read_settings(node)
            finally:
                node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_truth_publishes_the_true_pose_on_each_setpoint_step():
    rclpy.init()
    try:
        team = f'/truth{os.getpid()}'
        inst = 120 + os.getpid() % 30
        v = SimVehicle(inst, lockstep=True, gcs=False, api_port=0, api_remote_port=9,
                       start_pos_ned=(1.0, 2.0, 0.0))
        node = rclpy.create_node('sitl_truth', namespace=team)
        h = rclpy.create_node('h', namespace=team)
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        ex.add_node(h)
        # The delay runs on the node clock (here the system clock): an epoch of now.
        epoch = float(int(time.time()))
        tp = TruthPublisher(node, [v], scale=2.0, epoch_s=epoch, dt=0.01, republish_s=10.0,
                            mocap=MocapModel(1, latency_s=0.05))
        got, mocap = [], []
        h.create_subscription(PoseStamped, 'robot1/mocap/pose',
                              lambda m: mocap.append((time.time(), m)), SENSOR)
        pub = h.create_publisher(PoseStamped, 'robot1/setpoint', COMMAND)
        end = time.monotonic() + 5.0

        def spin_until(pred):
            while not pred() and time.monotonic() < end:
                ex.spin_once(timeout_sec=0.02)
            return pred()

        assert spin_until(lambda: pub.get_subscription_count() > 0)

        def step():
            k = int((time.time() - epoch) / 0.01)   # the step of now
            pub.publish(cv.pose_to_msg([0.0, 0.0], 0.0, z=1.0,
                                       stamp=cv.stamp_of_step(k, epoch_s=epoch, dt=0.01)))
            return k

        # Nobody reads vehicle/pose yet: only the mocap goes out, its latency after the
        # capture (the stamp) on the node clock.
        step()
        assert spin_until(lambda: mocap), 'no mocap/pose'
        arrived, m = mocap[-1]
        assert arrived - cv.from_stamp(m.header.stamp) >= 0.05 - 1e-3
        assert tp.truth_read == [False]
        h.create_subscription(PoseStamped, 'robot1/vehicle/pose', got.append, STATE)
        assert spin_until(lambda: node.count_subscribers(f'{team}/robot1/vehicle/pose') > 0)
        k = step()
        assert spin_until(lambda: got and len(mocap) >= 2), 'no vehicle/pose'
        for m in (got[-1], mocap[-1][1]):
            assert cv.step_of_stamp(m.header.stamp, epoch_s=epoch, dt=0.01) == k
            # NED (1, 2, 0) m -> ENU (2, 1, 0) m -> map (1, 0.5) at 2 m per unit.
            pos, _ = cv.pose_from_msg(m)
            assert pos == pytest.approx([1.0, 0.5, 0.0], abs=1e-9)
        assert tp.truth_read == [True]
        v.close()
        node.destroy_node()
        h.destroy_node()
    finally:
        rclpy.try_shutdown()


def sitl_launch(out, *, first_instance, rate, shaping_steps, learning_laps=1):
    """Return the command line of ch. 7 on SITL vehicles at ``rate`` x the thesis's speed."""
    return [sys.executable, '-m', 'infopath_ros.graph.launch', CH7, '--backend', 'mavlink',
            '--sim-time', str(rate), '--compose', 'robot',
            '--set', f'phases.shaping_steps={shaping_steps}',
            '--set', f'phases.learning_laps={learning_laps}',
            '--sitl-first-instance', str(first_instance), '--no-markers', '--out', str(out),
            '--timeout', '240']


def test_ch7_flown_by_two_simulated_quadrotors_through_their_bridges(tmp_path):
    """
    The ch. 7 mission end to end on SITL vehicles, bridges and mocap, in slow motion.

    ``--sim-time 0.1``: the graph runs at a tenth of the thesis's speeds, which the
    vehicles can track (see ``launch_hook``). The vehicles are real-time rigid bodies
    under PX4-like control, so the estimates and paths are not the kinematic simulator's
    (the measurements are taken where the vehicles really are); what must hold is that
    the mission completes, the vehicles track their setpoints, and no two vehicles ever
    touch (distance > the sum of the robot radii, from the mocap poses of every step).
    """
    out = tmp_path / 'run'
    cmd = sitl_launch(out, first_instance=20 + os.getpid() % 40, rate=0.1, shaping_steps=20)
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:] + res.stdout[-3000:]
    assert 'vehicle engaged: following the path' in res.stdout
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['complete'] and summary['learning_steps'] > 0
    sc = load_scenario(CH7)
    assert summary['min_distance_m'] > float(np.sum(sc.collision.robot_radius))
    for r, (te, po) in enumerate(zip(summary['tracking_error'], summary['plan_offset']),
                                 start=1):
        # Every step's pose is paired with its setpoint; p50 of a few cm in a 1 m arena.
        # Measured with smoothed, stamped setpoints: p99 ~0.1 m (0.23-0.29 m before).
        assert summary['final_step'] - 5 <= te['n'] <= summary['final_step'] + 1, (r, te)
        assert te['p50'] < 0.08 and te['p99'] < 0.25, (r, te)
        assert po['n'] == te['n'] and po['p99'] < 0.3, (r, po)
        print(f'robot {r}: tracking p50/p99/max {te["p50"]:.3f}/{te["p99"]:.3f}/'
              f'{te["max"]:.3f}, plan offset max {po["max"]:.3f}')
    for rob in summary['robots']:
        assert np.all(np.isfinite(rob['a_hat'])) and len(rob['final_path']) == 44


def test_a_cut_vehicle_link_is_noticed_held_and_healed(tmp_path):
    """
    Robot 2's vehicle link cut for 3 s mid-flight (``sitl/radio``), then restored.

    Its bridge reports ``link_ok: False`` within 1 s of the cut (PX4's link timeout)
    and ``engaged: False``; the follower holds, so the lock step holds the whole team
    and robot 2 stays where it is, an obstacle the others never reach; the vehicle
    (offboard lost: Hold, PX4's fallback without RC) resumes OFFBOARD once the stream
    is back, the bridge re-engages and the mission completes with no two vehicles
    touching.
    """
    from std_msgs.msg import Bool, Int32MultiArray

    from infopath_ros.ros.qos import LATCHED

    out = tmp_path / 'run'
    # Shaping from step 0 (no learning lap: 60 s less): 100 steps, 10 s of flight at 0.1.
    cmd = sitl_launch(out, first_instance=60 + os.getpid() % 40, rate=0.1, shaping_steps=100,
                      learning_laps=0)
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    lines = []
    try:
        node = rclpy.create_node('fault_radio', context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        events = []
        for topic in ('link_ok', 'engaged'):
            node.create_subscription(Bool, f'/robot2/{topic}', lambda m, t=topic: events.append(
                (time.monotonic(), t, m.data)), LATCHED)
        radio = node.create_publisher(Int32MultiArray, '/sitl/radio', LATCHED)

        def spin_until(pred, timeout):
            end = time.monotonic() + timeout
            while time.monotonic() < end and not pred():
                ex.spin_once(timeout_sec=0.02)
            return pred()

        assert spin_until(lambda: ('engaged', True) in [(t, v) for _, t, v in events], 120), \
            events
        spin_until(lambda: False, 3.0)                      # flying
        t_cut = time.monotonic()
        radio.publish(Int32MultiArray(data=[2, 0]))
        assert spin_until(lambda: any(t == 'link_ok' and not v and at > t_cut
                                      for at, t, v in events), 5.0), events
        lost = min(at for at, t, v in events if t == 'link_ok' and not v and at > t_cut)
        spin_until(lambda: False, 3.0 - (time.monotonic() - t_cut))
        t_heal = time.monotonic()
        radio.publish(Int32MultiArray(data=[2, 1]))
        assert spin_until(lambda: any(t == 'engaged' and v and at > t_heal
                                      for at, t, v in events), 30.0), events
        back = min(at for at, t, v in events if t == 'engaged' and v and at > t_heal)
        node.destroy_node()
        out_text, _ = proc.communicate(timeout=270)
        lines.append(out_text)
    finally:
        rclpy.try_shutdown(context=ctx)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = ''.join(lines)
    assert proc.returncode == 0, text[-3000:]
    assert 'robot2: vehicle link cut' in text and 'robot2: vehicle link restored' in text
    # Noticed within 1 s (plus the bridge's 20 ms loop and DDS delivery).
    assert lost - t_cut < 1.3, lost - t_cut
    assert any(t == 'engaged' and not v and t_cut < at < t_heal for at, t, v in events)
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['complete']
    sc = load_scenario(CH7)
    assert summary['min_distance_m'] > float(np.sum(sc.collision.robot_radius))
    print(f'link loss noticed after {lost - t_cut:.2f} s, re-engaged {back - t_heal:.2f} s '
          f'after the heal; closest approach {summary["min_distance_m"]:.3f}')
