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
``launch/infopath.launch.py`` starts what ``infopath launch`` starts.

``launch`` and ``launch_ros`` are not on PyPI, so the launch file runs here against
stand-ins that record the actions it builds; what is checked is our mapping (the nodes,
their params files, and with ``backend:=sitl`` the vehicles and bridges), not launch_ros.
"""

import os
from pathlib import Path
import runpy
import sys
import types

from infopath_ros.core.scenario import load_scenario
from infopath_ros.graph import build as gp
from infopath_ros.ros import dds_peers
import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent


class _Action:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _Config:
    def __init__(self, name):
        self.name = name

    def perform(self, context):
        return context[self.name]


@pytest.fixture
def launch_file(monkeypatch):
    """Return the launch file's globals, run against recording stand-ins of launch_ros."""
    names = {'launch': ['LaunchDescription'],
             'launch.actions': ['DeclareLaunchArgument', 'ExecuteProcess', 'OpaqueFunction',
                                'LogInfo', 'SetEnvironmentVariable', 'Shutdown'],
             'launch.substitutions': [],
             'launch_ros': [],
             'launch_ros.actions': ['Node']}
    for mod, classes in names.items():
        m = types.ModuleType(mod)
        for c in classes:
            setattr(m, c, type(c, (_Action,), {}))
        monkeypatch.setitem(sys.modules, mod, m)
    sys.modules['launch.substitutions'].LaunchConfiguration = _Config
    return runpy.run_path(str(ROOT / 'launch' / 'infopath.launch.py'))


def _context(tmp_path, backend, scenario='ch7_hardware.yaml'):
    return {'scenario': str(ROOT / 'config' / scenario), 'backend': backend,
            'sim_time_rate': '0.1', 'duration': '0.0', 'out': str(tmp_path / 'run'),
            'arbiter': 'central'}


def test_the_launch_file_declares_its_arguments(launch_file):
    desc = launch_file['generate_launch_description']()
    declared = [a.args[0] for a in desc.args[0] if type(a).__name__ == 'DeclareLaunchArgument']
    assert declared == ['scenario', 'backend', 'sim_time_rate', 'duration', 'out', 'arbiter']
    env = [a.args for a in desc.args[0] if type(a).__name__ == 'SetEnvironmentVariable']
    assert env == [('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')]


@pytest.mark.parametrize('backend', ['kinematic', 'mavlink', 'sitl'])
def test_the_launch_file_starts_the_graph_and_with_sitl_its_vehicles(
        launch_file, tmp_path, backend, monkeypatch):
    # No participant of the domain running, as on a computer of its own: a CI run's test
    # process had some (earlier tests'), and those count (the next test).
    monkeypatch.setattr(dds_peers, 'participant_ids_in_use', lambda domain: set())
    actions = launch_file['_graph'](_context(tmp_path, backend))
    # 13 processes (15 with sitl): rmw_fastrtps's own discovery reaches them all.
    assert not [a for a in actions if type(a).__name__ in ('SetEnvironmentVariable', 'LogInfo')]
    nodes = [a.kwargs for a in actions if type(a).__name__ == 'Node']
    procs = [a.kwargs for a in actions if type(a).__name__ == 'ExecuteProcess']
    # The nodes of the scenario's graph, built here independently of the launcher.
    sc = load_scenario(str(ROOT / 'config' / 'ch7_hardware.yaml'))
    # backend:=sitl is the mavlink backend's former name (graph.build.BACKEND_ALIASES);
    # the launcher's simulated vehicles come with the simulated sensor.
    mavlink = backend != 'kinematic'
    expected = gp.build_graph(sc, gp.GraphOptions(
        backend='mavlink' if mavlink else backend, simulated_sensor=mavlink,
        sim_time_rate=0.1, epoch_s=0.0))
    assert sorted((n['namespace'] or '', n['name'], n['executable']) for n in nodes) == \
        sorted((s.namespace, s.name, s.executable) for s in expected)
    for n in nodes:
        (params,) = n['parameters']
        assert os.path.isfile(params) and params.startswith(str(tmp_path / 'run' / 'params'))
    assert [n['name'] for n in nodes if n['on_exit'] is not None] == ['mission']
    if backend == 'kinematic':
        assert procs == []
        return
    # With sitl: the vehicles' process (the mocap too) and one MAVLink bridge per robot,
    # each with a params file as every node; the environment (reading the vehicles' true
    # poses) is a node of the graph.
    assert sorted(p['name'] for p in procs) == ['robot1_mavlink_bridge',
                                                'robot2_mavlink_bridge', 'sitl']
    sitl = next(p for p in procs if p['name'] == 'sitl')['cmd']
    assert sitl[:3] == [sys.executable, '-m', 'infopath_ros.nodes.sitl_truth']
    ports = _params(sitl)['bridge_ports']
    assert len(ports) == 2
    for r, port in enumerate(ports, start=1):
        bridge = next(p for p in procs if p['name'] == f'robot{r}_mavlink_bridge')['cmd']
        assert _params(bridge)['url'] == f'udpin:127.0.0.1:{port}'
        assert f'__ns:=/robot{r}' in bridge
    executables = {n['executable'] for n in nodes}
    assert 'environment' in executables and 'mocap' not in executables


def _params(cmd):
    """Return the ROS parameters of a command line's params file."""
    with open(cmd[cmd.index('--params-file') + 1]) as f:
        return next(iter(yaml.safe_load(f).values()))['ros__parameters']


def test_a_bad_option_is_refused_before_anything_starts(launch_file, tmp_path):
    ctx = dict(_context(tmp_path, 'sitl'), sim_time_rate='2.0')
    with pytest.raises(ValueError, match='--sim-time must be in'):
        launch_file['_graph'](ctx)


def test_a_graph_of_many_processes_gets_the_loopback_peers_profile(launch_file, tmp_path,
                                                                   monkeypatch):
    # ch. 5 as ros2 launch starts it, one process per node: more than the 32 participant
    # ids rmw_fastrtps reaches on LOCALHOST (docs/graph.md, "Many processes").
    monkeypatch.setenv('ROS_DOMAIN_ID', '7')
    monkeypatch.delenv(dds_peers.PROFILES_ENV, raising=False)
    monkeypatch.setattr(dds_peers, 'participant_ids_in_use', lambda domain: set())
    actions = launch_file['_graph'](_context(tmp_path, 'kinematic', 'ch5_multi_pic.yaml'))
    nodes = [a for a in actions if type(a).__name__ == 'Node']
    assert len(nodes) > dds_peers.RMW_LOCALHOST_PEERS
    first = actions[0]
    assert type(first).__name__ == 'SetEnvironmentVariable'
    name, path = first.args
    assert name == dds_peers.PROFILES_ENV
    assert path == str(tmp_path / 'run' / 'fastdds_loopback_peers.xml')
    with open(path) as f:
        profile = f.read()
    # Every id the run's processes (and the headroom) may take, at domain 7's ports.
    last = len(nodes) + dds_peers.HEADROOM - 1
    assert f'<port>{dds_peers.metatraffic_unicast_port(7, last)}</port>' in profile
    assert f'<port>{dds_peers.metatraffic_unicast_port(7, last + 1)}</port>' not in profile
    assert type(actions[1]).__name__ == 'LogInfo' and path in actions[1].kwargs['msg']


def test_a_small_graph_behind_running_participants_gets_the_profile(
        launch_file, tmp_path, monkeypatch):
    """ch. 7's 13 processes behind 20 participants of the domain: ids 20 to 32, a profile."""
    monkeypatch.setenv('ROS_DOMAIN_ID', '7')
    monkeypatch.delenv(dds_peers.PROFILES_ENV, raising=False)
    asked = []
    monkeypatch.setattr(dds_peers, 'participant_ids_in_use',
                        lambda domain: asked.append(domain) or set(range(20)))
    actions = launch_file['_graph'](_context(tmp_path, 'kinematic'))
    assert asked == [7]
    nodes = [a for a in actions if type(a).__name__ == 'Node']
    name, path = actions[0].args
    assert type(actions[0]).__name__ == 'SetEnvironmentVariable'
    assert name == dds_peers.PROFILES_ENV
    with open(path) as f:
        profile = f.read()
    last = 20 + len(nodes) - 1 + dds_peers.HEADROOM
    assert f'<port>{dds_peers.metatraffic_unicast_port(7, last)}</port>' in profile
    assert f'<port>{dds_peers.metatraffic_unicast_port(7, last + 1)}</port>' not in profile
    assert '20 participants of domain 7 already running' in actions[1].kwargs['msg']
