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
Fuzz the nodes' parameters (issue 8): a bad value is a ConfigError naming it, never a crash.

Every node kind is built in-process from the parameters ``infopath_ros.graph.build`` gives it
for the ch. 7 scenario (persistent sensing and collision avoidance: every parameter in
use), with one parameter replaced by a seeded random bad value: a wrong type, NaN, +-inf,
huge, tiny, negative, zero, a list of the wrong length, an odd number of coordinates.
Property: the node either starts - and then the value is one the parameter's documented
contract allows (finite, of the declared type, inside the declared range) - or it raises
a ``ConfigError`` whose message names the parameter. At runtime ``set_parameters`` with
a bad value is refused with a reason and the node keeps its value; a node executable
given a bad ``--params-file`` exits with code 1 and a fatal log line, no traceback.
"""

import math
import os
import re
import subprocess
import sys

from infopath_ros.core.errors import ConfigError
from infopath_ros.core.scenario import load_scenario
from infopath_ros.graph.build import build_graph, GraphOptions, write_params_files
from infopath_ros.nodes import (adaptation_node, arbiter_agent_node, clock_node,
                                collision_arbiter_node, environment_node, follower_node,
                                markers_node, mission_node, mocap_node, path_controller_node,
                                persistent_node)
from infopath_ros.ros.parameters import COMMON_PARAMS, ROBOT_PARAMS
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
import yaml

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')
SCENARIO = os.path.join(ROOT, 'config', 'ch7_hardware.yaml')
MUTATIONS_PER_NODE = 40

#: executable -> (node class, its own parameters, per-robot node).
NODES = {
    'follower': (follower_node.FollowerNode, follower_node.PARAMS, True),
    'path_controller': (path_controller_node.PathControllerNode, path_controller_node.PARAMS,
                        True),
    'adaptation': (adaptation_node.AdaptationNode, adaptation_node.PARAMS, True),
    'persistent': (persistent_node.PersistentNode, persistent_node.PARAMS, True),
    'environment': (environment_node.EnvironmentNode, environment_node.PARAMS, False),
    'mocap': (mocap_node.MocapNode, mocap_node.PARAMS, False),
    'collision_arbiter': (collision_arbiter_node.CollisionArbiterNode,
                          collision_arbiter_node.PARAMS, False),
    'arbiter_agent': (arbiter_agent_node.ArbiterAgentNode, arbiter_agent_node.PARAMS, True),
    'mission': (mission_node.MissionNode, mission_node.PARAMS, False),
    'markers': (markers_node.MarkersNode, markers_node.PARAMS, False),
    'clock': (clock_node.ClockNode, clock_node.PARAMS, False),
}

_ids = iter(range(10 ** 6))


@pytest.fixture(scope='module', autouse=True)
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


def _graph():
    specs = build_graph(load_scenario(SCENARIO), GraphOptions(sim_time_rate=1.0))
    # The arbiter agents: of the scenario's learning lap, with distributed arbitration.
    specs += [s for s in build_graph(load_scenario(SCENARIO, overrides={
        'phases.shaping_steps': 0}), GraphOptions(sim_time_rate=1.0, arbiter='distributed'))
        if s.executable == 'arbiter_agent']
    base = {}
    for s in specs:
        if s.executable not in base:
            base[s.executable] = s
    return base, specs


BASE, SPECS = _graph()


def param_specs(executable):
    """Return every declared ``Param`` of a node kind (common, per-robot, its own)."""
    _, own, robot = NODES[executable]
    return list(COMMON_PARAMS) + (list(ROBOT_PARAMS) if robot else []) + list(own)


def base_params(executable):
    """Return the scenario's parameters of a node kind (without rclpy's use_sim_time)."""
    return {k: v for k, v in BASE[executable].parameters.items() if k != 'use_sim_time'}


def build(executable, params):
    """Build a node of ``executable`` in a fresh namespace; return it (caller destroys)."""
    cls = NODES[executable][0]
    ns = f'/fz{next(_ids)}' + ('/robot1' if NODES[executable][2] else '')
    return cls(namespace=ns,
               parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def bad_values(p, current):
    """Return candidate bad (or borderline) values for parameter ``p``, of ROS types."""
    d = p.default
    common = ['x', '', None]
    if isinstance(d, bool):
        return [1, 0.0, 'true', [True], None]
    if isinstance(d, int):
        return common + [-1, 0, 2 ** 62, -2 ** 62, 10 ** 18, 1.5, float('nan'), True, [1],
                         (p.hi + 1) if p.hi is not None else 2 ** 63 - 1]
    if isinstance(d, float):
        return common + [math.nan, math.inf, -math.inf, -1.0, 0.0, 1e308, -1e308, 1e-300, 5,
                         True, [1.0], (float(p.hi) * 2 + 1) if p.hi is not None else 1e300]
    if isinstance(d, str):
        return ['', 'warp', 5, 1.0, ['a'], 'state ', None]
    if isinstance(d, list) and d and isinstance(d[0], str):
        return [[], [''], [1], 'x', ['/a', '/b'], [1.0], None]
    if isinstance(d, list) and d and isinstance(d[0], int):
        n = len(current)
        return [[], [0] * n, [-1] * n, [1], [5] * (n + 1), [10 ** 6] * n, [10 ** 18] * n,
                [1.5] * n, ['a'] * n, 5, None]
    n = len(current)
    one = float(current[0]) if n else 1.0
    return [[], [math.nan] * max(n, 1), [math.inf] * max(n, 1), [-1.0] * max(n, 1),
            [0.0] * max(n, 1), [1e308] * max(n, 1), [1e-300] * max(n, 1),
            [one] * max(n - 1, 0), [one] * (n + 1), [one] * (n + 2), [1] * max(n, 1),
            ['a'] * max(n, 1), one, [True] * max(n, 1), None]


def allowed_by_contract(p, value):
    """
    Return whether ``value`` is one parameter ``p``'s documented contract allows.

    Independent of the nodes' checks: the declared type (a float parameter takes floats
    only, ROS types are strict), finite numbers, the declared range (``lo`` excluded
    when ``lo_open``). Cross-parameter rules (sizes, v_min < v_max) are not repeated.
    """
    d = p.default
    if isinstance(d, bool) or isinstance(d, str):
        return type(value) is type(d)
    if isinstance(d, (int, float)):
        if type(value) is not type(d) or not math.isfinite(value):
            return False
        if p.lo is not None and (value < p.lo or (p.lo_open and value == p.lo)):
            return False
        return p.hi is None or value <= p.hi
    if not isinstance(value, list):
        return False
    kind = type(d[0]) if d else float
    if value and not all(type(v) is kind for v in value):
        return False
    return all(math.isfinite(v) for v in value if isinstance(v, float))


def names_parameter(exc, name):
    """Return whether a ConfigError names the parameter: its key, or a word of its message."""
    if str(exc.key).endswith(f'.{name}') or str(exc.key) == name:
        return True
    return re.search(rf'(?<![\w.]){re.escape(name)}(?![\w])', str(exc)) is not None


def _outcome(executable, params):
    """Return ``('ok', node_cfg)`` or ``('config', exc)``; other exceptions propagate."""
    try:
        node = build(executable, params)
    except ConfigError as exc:
        return 'config', exc
    cfg = dict(vars(node.cfg))
    node.destroy_node()
    return 'ok', cfg


def test_the_scenario_parameters_build_every_node():
    for executable in NODES:
        kind, out = _outcome(executable, base_params(executable))
        assert kind == 'ok', f'{executable}: {out}'
        for k, v in base_params(executable).items():
            assert out[k] == v, f'{executable}.{k}'


@pytest.mark.parametrize('executable', sorted(NODES))
def test_random_bad_parameters_are_refused_naming_them(executable):
    rng = np.random.default_rng([8, 2 + 1 * 0, sorted(NODES).index(executable)])
    specs = param_specs(executable)
    base = base_params(executable)
    failures = []
    for _ in range(MUTATIONS_PER_NODE):
        p = specs[rng.integers(len(specs))]
        current = base.get(p.name, p.default)
        candidates = bad_values(p, current)
        value = candidates[rng.integers(len(candidates))]
        params = dict(base, **{p.name: value})
        try:
            kind, out = _outcome(executable, params)
        except Exception as exc:           # the property: nothing but ConfigError
            failures.append(f'{p.name}={value!r}: {type(exc).__name__}: {exc}')
            continue
        if kind == 'config':
            if not names_parameter(out, p.name):
                failures.append(f'{p.name}={value!r}: the error does not name it: {out}')
        elif not allowed_by_contract(p, value):
            failures.append(f'{p.name}={value!r}: accepted against its contract')
        elif out[p.name] != value:
            failures.append(f'{p.name}={value!r}: accepted as {out[p.name]!r}')
    assert not failures, f'{executable}:\n' + '\n'.join(failures)


def test_the_checker_is_strict():
    p = next(q for q in param_specs('adaptation') if q.name == 'gamma')
    assert allowed_by_contract(p, 1.0) and not allowed_by_contract(p, 5)
    assert not allowed_by_contract(p, math.nan) and not allowed_by_contract(p, 0.0)
    g = next(q for q in param_specs('adaptation') if q.name == 'Gamma')
    assert allowed_by_contract(g, [1.0]) and not allowed_by_contract(g, [1])
    assert not allowed_by_contract(g, [1.0, math.inf])
    assert names_parameter(ConfigError('/a/b.gamma', 1, 'x'), 'gamma')
    assert names_parameter(ConfigError('/a/b', '', 'rho, v_min: must be > 0'), 'rho')
    assert not names_parameter(ConfigError('/a/b', '', 'Gamma: expected 4'), 'gamma')
    assert not names_parameter(ConfigError('/a/b', '', 'v_min: must be > 0'), 'min')


#: Basis values at and beyond the scenario reader's limits (MAX_BASIS_SIDE, MIN_LENGTH,
#: MAX_LENGTH), with the scenario key each one corresponds to.
BASIS_EDGES = (
    ('basis_grid', 'grid', [[32, 1], [1, 32], [33, 5], [5, 33], [10 ** 6, 10 ** 6],
                            [10 ** 18, 10 ** 18]]),
    ('basis_sigma', 'sigma', [1e-9, 1e6, 0.99e-9, 1e-300, 5e-324, 1.01e6]),
    ('basis_rho_trunc', 'rho_trunc', [1e-9, 1e6, 0.99e-9, 1e-300, 1.01e6]),
)


@pytest.mark.parametrize('name,key,values', BASIS_EDGES, ids=[b[0] for b in BASIS_EDGES])
def test_basis_parameters_have_the_scenario_limits(name, key, values):
    # Independent reference: the scenario reader, which refuses a basis that would
    # exhaust memory or underflow sigma^2. The nodes' BASIS_PARAMS (environment,
    # adaptation, path controller, persistent, collision arbiter) must refuse exactly the
    # same values.
    kinds = [e for e in NODES if any(p.name == name for p in NODES[e][1])]
    assert sorted(kinds) == ['adaptation', 'collision_arbiter', 'environment',
                             'path_controller', 'persistent']
    for value in values:
        try:
            load_scenario(SCENARIO, overrides={f'environment.basis.{key}': value})
            scenario_ok = True
        except ConfigError as exc:
            # Only a refusal of the basis value itself (a tiny sigma also leaves no POI
            # with phi > 0 in this scenario: a later, unrelated refusal).
            scenario_ok = not re.fullmatch(rf'environment\.basis\.{key}(\[\d+\])?', exc.key)
        for executable in kinds:
            p = next(q for q in param_specs(executable) if q.name == name)
            assert (p.validate(value) is None) == scenario_ok, (executable, name, value)
            if scenario_ok and name != 'basis_grid':
                # The limit itself starts the node (a grid changes the per-basis sizes).
                kind, out = _outcome(executable, dict(base_params(executable), **{name: value}))
                assert kind == 'ok' and out[name] == value, (executable, name, value, out)
            elif not scenario_ok:
                kind, out = _outcome(executable, dict(base_params(executable), **{name: value}))
                assert kind == 'config' and names_parameter(out, name), (executable, value, out)


def _tunable(executable):
    return [p for p in param_specs(executable) if not p.read_only]


@pytest.mark.parametrize('executable', sorted(NODES))
def test_runtime_changes_refuse_bad_values_and_keep_the_old_one(executable):
    node = build(executable, base_params(executable))
    try:
        for p in _tunable(executable):
            before = node.get_parameter(p.name).value
            for value in bad_values(p, before):
                if allowed_by_contract(p, value):
                    continue
                res = node.set_parameters([Parameter(p.name, value=value)])[0]
                assert not res.successful, f'{p.name}={value!r} accepted'
                # rclpy's own type layer answers per parameter without its name ('Wrong
                # parameter type', 'Static parameter cannot be undeclared' for None);
                # every other refusal (range, finiteness, checks) names it.
                assert res.reason and (p.name in res.reason or p.type_reason(value)), res.reason
                assert node.get_parameter(p.name).value == before
                assert getattr(node.cfg, p.name) == before
            # A good value is taken (the refusals above are not a node refusing all).
            good = p.hi if isinstance(p.hi, float) else before
            res = node.set_parameters([Parameter(p.name, value=good)])[0]
            assert res.successful, res.reason
            assert getattr(node.cfg, p.name) == good
        ro = next(p for p in param_specs(executable) if p.read_only)
        value = node.get_parameter(ro.name).value
        res = node.set_parameters([Parameter(ro.name, value=value)])[0]
        assert not res.successful and 'read-only' in res.reason
    finally:
        node.destroy_node()


def _params_file(tmp_path, executable, change):
    spec = next(s for s in SPECS if s.executable == executable)
    written = write_params_files([spec], str(tmp_path))
    path = written[spec.fqn]
    with open(path, encoding='utf-8') as f:
        doc = yaml.safe_load(f)
    doc[spec.fqn]['ros__parameters'].update(change)
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump(doc, f)
    return spec, path


@pytest.mark.parametrize('change,name', [
    ({'gamma': 'fast'}, 'gamma'),                 # a string for a double
    ({'gamma': 5}, 'gamma'),                      # an integer for a double
    ({'gamma': -5.0}, 'gamma'),                   # outside the declared range
    ({'w': float('nan')}, 'w'),
    ({'Gamma': [1.0, 1.0]}, 'Gamma'),             # the wrong length (a cross-check)
    ({'Gamma': []}, 'Gamma'),                     # no type: rclpy leaves it unset
    ({'Gamma': [1.0, 'a']}, 'params file'),       # rcl cannot parse a mixed list
    ('gamma: [1.0\n', 'params file'),             # not YAML
], ids=['string', 'integer', 'range', 'nan', 'length', 'empty', 'mixed', 'yaml'])
def test_a_bad_params_file_exits_1_with_a_fatal_line(tmp_path, change, name):
    if isinstance(change, str):
        spec = next(s for s in SPECS if s.executable == 'adaptation')
        path = str(tmp_path / 'broken.yaml')
        with open(path, 'w', encoding='utf-8') as f:
            f.write(f'{spec.fqn}:\n  ros__parameters:\n    {change}')
    else:
        spec, path = _params_file(tmp_path, 'adaptation', change)
    proc = subprocess.run(
        [sys.executable, '-m', 'infopath_ros.nodes.adaptation_node', '--ros-args',
         '-r', f'__ns:=/{spec.namespace}', '--params-file', path],
        capture_output=True, text=True, timeout=60, cwd=str(tmp_path),
        env=dict(os.environ, PYTHONPATH=ROOT))
    out = proc.stdout + proc.stderr
    assert proc.returncode == 1, out
    assert 'Traceback' not in out, out
    fatal = [line for line in out.splitlines() if 'FATAL' in line]
    assert len(fatal) == 1 and name in fatal[0], out
    assert ('bad parameter' if name != 'params file' else 'cannot start') in fatal[0], out
