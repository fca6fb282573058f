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

"""Scenario -> graph -> ROS params files, and the nodes accept exactly those parameters."""

import argparse
import math

from infopath_ros.cli import params as params_cli
from infopath_ros.core.scenario import load_scenario
from infopath_ros.graph import build as gp
from infopath_ros.graph.launch import node_class
from infopath_ros.ros.parameters import COMMON_PARAMS, ROBOT_PARAMS
import numpy as np
import pytest
import yaml


CH4 = 'config/ch4_6_1_wn_case1.yaml'
CH7 = 'config/ch7_hardware.yaml'


def declared(executable):
    """Return {name: default} of every parameter a node declares."""
    mod = __import__(node_class(executable).__module__, fromlist=['PARAMS'])
    specs = list(COMMON_PARAMS) + list(mod.PARAMS)
    if executable in gp.ROBOT_EXECUTABLES:
        specs += list(ROBOT_PARAMS)
    return {p.name: p.default for p in specs}


def same_type(value, default):
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, int):
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(default, float):
        return isinstance(value, float)
    if isinstance(default, str):
        return isinstance(value, str)
    if isinstance(default, list):
        return isinstance(value, list) and value and all(
            same_type(v, default[0]) for v in value)
    return False


@pytest.mark.parametrize('scenario,sim', [(CH4, None), (CH7, None), (CH7, 2.0)])
def test_every_parameter_is_declared_with_its_type(scenario, sim):
    specs = gp.build_graph(load_scenario(scenario), gp.GraphOptions(sim_time_rate=sim))
    for s in specs:
        decl = declared(s.executable)
        for name, value in s.parameters.items():
            if name == 'use_sim_time':
                assert value is True and sim is not None
                continue
            assert name in decl, f'{s.fqn}: {name} is not declared'
            # rclpy refuses a params-file value of another type than the default's.
            assert same_type(value, decl[name]), f'{s.fqn}: {name}={value!r}'


def test_graph_of_ch7_matches_the_scenario():
    sc = load_scenario(CH7)
    specs = gp.build_graph(sc, gp.GraphOptions(sim_time_rate=1.0))
    by = {s.fqn: s for s in specs}
    robot = {'follower', 'path_controller', 'adaptation', 'persistent'}
    assert {f'/robot{r}/{e}' for r in (1, 2) for e in robot} <= set(by)
    assert {'/environment', '/mocap', '/mission', '/markers', '/clock'} <= set(by)
    assert [s for s in specs if s.ends_run] == [by['/mission']]
    for r in (1, 2):
        pc = by[f'/robot{r}/path_controller'].parameters
        np.testing.assert_array_equal(np.reshape(pc['initial_path'], (-1, 2)), sc.paths[r - 1])
        assert pc['robot'] == r and pc['n_robots'] == 2 and pc['guard'] is True
        assert pc['K'] == 90.0 and pc['W_n'] == 6.0 and pc['resolution'] == 128
        ad = by[f'/robot{r}/adaptation'].parameters
        assert ad['D_max'] == 0.0 and ad['l_const'] == 1.0     # "very large" D_max
        assert len(ad['Gamma']) == 25 and ad['gamma'] == 3000.0
        per = by[f'/robot{r}/persistent'].parameters
        np.testing.assert_array_equal(np.reshape(per['pois'], (-1, 2)), sc.persistent.pois)
        assert per['c'] == [120.0, 120.0] and per['v_max'] == [3.0, 3.0]
        assert by[f'/robot{r}/follower'].parameters['use_speed_profile'] is True
        assert by[f'/robot{r}/follower'].parameters['use_sim_time'] is True
    env = by['/environment'].parameters
    np.testing.assert_array_equal(env['a_true'], sc.a_true)
    # Only clock readers run on simulated time; the clock waits for every other node.
    assert 'use_sim_time' not in by['/robot1/adaptation'].parameters
    assert set(by['/clock'].parameters['expected_nodes']) == set(by) - {'/clock'}


def test_the_environment_consumes_with_rho_consume_the_controllers_keep_rho():
    """Thesis §7.2: the field consumed with 0.126, the controller modelling 0.12."""
    sc = load_scenario(CH7, overrides={'persistent.rho_consume': [0.126, 0.13]})
    by = {s.fqn: s.parameters for s in gp.build_graph(sc, gp.GraphOptions(sim_time_rate=1.0))}
    assert by['/environment']['rho'] == [0.126, 0.13]
    for fqn in ('/robot1/persistent', '/robot2/persistent', '/mission', '/collision_arbiter'):
        assert by[fqn]['rho'] == [0.12, 0.12], fqn
    default = {s.fqn: s.parameters for s in gp.build_graph(load_scenario(CH7),
                                                           gp.GraphOptions(sim_time_rate=1.0))}
    assert default['/environment']['rho'] == [0.12, 0.12]


def test_graph_without_persistent_sensing_has_no_persistent_nodes():
    sc = load_scenario(CH4)
    specs = gp.build_graph(sc, gp.GraphOptions(markers=False))
    assert {s.executable for s in specs} == {'follower', 'path_controller', 'adaptation',
                                             'environment', 'mocap', 'mission'}
    f = next(s for s in specs if s.fqn == '/robot2/follower').parameters
    assert f['speed'] == 4.0 and f['use_speed_profile'] is False
    with pytest.raises(ValueError, match='backend'):
        gp.build_graph(sc, gp.GraphOptions(backend='warp'))


def test_params_cli_writes_files_rclpy_reads(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    params_cli.add_arguments(parser)
    assert params_cli.run(parser.parse_args([CH7, '--out', str(tmp_path)])) == 0
    files = sorted(p.name for p in tmp_path.iterdir())
    assert 'robot2.persistent.yaml' in files and 'environment.yaml' in files
    assert len(files) == len(capsys.readouterr().out.strip().splitlines())
    doc = yaml.safe_load((tmp_path / 'robot1.adaptation.yaml').read_text())
    prm = doc['/robot1/adaptation']['ros__parameters']
    assert prm['zeta'] == 20.0 and prm['w'] == 3.0
    # rclpy reads the file: the node takes its values from it.
    import rclpy

    from infopath_ros.nodes.adaptation_node import AdaptationNode

    rclpy.init()
    try:
        node = AdaptationNode(namespace='/robot1', cli_args=[
            '--ros-args', '--params-file', str(tmp_path / 'robot1.adaptation.yaml')])
        assert node.cfg.gamma == 3000.0 and node.cfg.robot == 1 and node.cfg.n_robots == 2
        assert math.isclose(node.get_parameter('basis_sigma').value, 0.4)
        desc = node.describe_parameters(['gamma'])[0]
        assert desc.description and desc.floating_point_range[0].from_value == 0.0
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_a_basis_through_a_params_file_is_the_scenarios(tmp_path):
    """
    The nodes rebuild the scenario's basis from their params files, exactly.

    A basis that is not the nodes' defaults (a clockwise 3 x 1.5 m region, a 6 x 4 grid),
    through ``build_graph`` and the files ``infopath params`` writes, into the nodes:
    the same region, centres, widths, grid and values of ``K`` as ``Scenario.basis``.
    """
    import rclpy

    from infopath_ros.core.field import basis_from_params, TruncatedGaussianBasis

    region = [[-1.0, 0.0], [-1.0, 1.5], [2.0, 1.5], [2.0, 0.0]]         # clockwise
    sc = load_scenario(CH4, overrides={
        'environment.region': region, 'environment.basis.grid': [6, 4],
        'environment.basis.sigma': 0.3, 'environment.basis.rho_trunc': 0.25})
    assert sc.basis.shape == (6, 4) and sc.basis.size == 24
    files = gp.write_params_files(gp.build_graph(sc, gp.GraphOptions(markers=False)),
                                  tmp_path)
    pts = np.random.default_rng(3).uniform([-1.0, 0.0], [2.0, 1.5], (200, 2))
    pts = np.vstack([pts, sc.basis.centres, sc.basis.centres + [0.25, 0.0]])
    want = sc.basis.evaluate(pts)
    assert np.count_nonzero(want) > 200

    def same(reg, basis, who):
        np.testing.assert_array_equal(reg.vertices, sc.region.vertices, err_msg=who)
        assert isinstance(basis, TruncatedGaussianBasis), who
        np.testing.assert_array_equal(basis.centres, sc.basis.centres, err_msg=who)
        assert (basis.sigma, basis.rho_trunc, basis.shape) == (0.3, 0.25, (6, 4)), who
        np.testing.assert_array_equal(basis.evaluate(pts), want, err_msg=who)

    doc = yaml.safe_load(open(files['/robot1/adaptation'], encoding='utf-8').read())
    prm = doc['/robot1/adaptation']['ros__parameters']
    same(*basis_from_params(prm['region'], prm['basis_grid'], prm['basis_sigma'],
                            prm['basis_rho_trunc']), 'the file')
    rclpy.init()
    try:
        for fqn in ('/environment', '/robot1/adaptation', '/robot2/path_controller'):
            ns, executable = fqn.rsplit('/', 1)
            node = node_class(executable)(namespace=ns or '/', cli_args=[
                '--ros-args', '--params-file', files[fqn]])
            try:
                same(node.region, node.basis, fqn)
            finally:
                node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_bad_parameters_are_refused_with_reasons():
    import rclpy
    from rclpy.parameter import Parameter

    from infopath_ros.core.errors import ConfigError
    from infopath_ros.nodes.persistent_node import PersistentNode

    rclpy.init()
    try:
        with pytest.raises(ConfigError, match='v_min: must be < v_max'):
            PersistentNode(parameter_overrides=[Parameter('v_min', value=[2.0]),
                                                Parameter('v_max', value=[1.0])])
        with pytest.raises(Exception, match='profile_every'):
            PersistentNode(parameter_overrides=[Parameter('profile_every', value=0)])
        node = PersistentNode()
        res = node.set_parameters([Parameter('log_throttle_s', value=-2.0)])[0]
        assert not res.successful and 'log_throttle_s' in res.reason
        res = node.set_parameters([Parameter('c', value=[3.0])])[0]
        assert not res.successful and 'read-only' in res.reason
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_coverage_arbiter_gets_the_persistent_pois_and_basis():
    sc = load_scenario(CH7, overrides={'collision.policy': 'all_time'})
    by = {s.fqn: s.parameters for s in gp.build_graph(sc)}
    arb, per = by['/collision_arbiter'], by['/robot1/persistent']
    assert arb['policy'] == 'all_time' and arb['use_speed_profile'] is True
    for key in ('pois', 'rho', 'c', 'profile_every', 'region', 'basis_grid', 'basis_sigma',
                'basis_rho_trunc'):
        assert arb[key] == per[key], key
    np.testing.assert_array_equal(np.reshape(arb['pois'], (-1, 2)), sc.persistent.pois)


def test_coverage_arbiter_without_persistent_sensing_is_refused():
    from infopath_ros.core.errors import ConfigError
    from infopath_ros.core.scenario import parse_scenario

    with open('config/ch4_multi_ipc.yaml') as f:
        d = yaml.safe_load(f)
    d['robots']['count'] = 2
    d['robots']['speed'] = 1.0
    d['collision'] = {'robot_radius': 0.01, 'safety_radius': 0.02, 'policy': 'time_window1'}
    sc = parse_scenario(d)
    with pytest.raises(ConfigError,
                       match=r"collision\.policy: needs a persistent section.*'time_window1'"):
        gp.build_graph(sc)
    d['collision']['policy'] = 'min_time'
    arb = {s.fqn: s.parameters for s in gp.build_graph(parse_scenario(d))}['/collision_arbiter']
    assert 'pois' not in arb and arb['use_speed_profile'] is False
