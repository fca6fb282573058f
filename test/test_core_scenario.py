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

"""Tests of scenario validation: every bad entry is refused naming its key and value."""

import copy
import glob
import os

from infopath_ros.core.errors import ConfigError
from infopath_ros.core.scenario import load_scenario, parse_scenario
import numpy as np
import pytest
import yaml

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')
BASE = {
    'name': 'tiny',
    'environment': {'basis': {'grid': [5, 5], 'sigma': 0.4, 'rho_trunc': 0.2},
                    'weights': {7: 80}},
    'controller': {'K': 50, 'W_s': 150, 'W_n': 5},
    'adaptation': {'gamma': 2000, 'w': 30},
    'robots': [{'speed': 2.0,
                'path': {'zigzag': {'n': 12, 'box': [[0.1, 0.1], [0.9, 0.9]], 'rows': 4}}}],
}


def with_change(dotted, value):
    d = copy.deepcopy(BASE)
    cur = d
    parts = dotted.split('.')
    for p in parts[:-1]:
        cur = cur[int(p)] if isinstance(cur, list) else cur[p]
    if value is _DELETE:
        del cur[parts[-1]]
    else:
        cur[parts[-1]] = value
    return d


_DELETE = object()


def scenario_files():
    return sorted(glob.glob(os.path.join(CONFIG, 'ch*.yaml')))


@pytest.mark.parametrize('path', scenario_files(), ids=os.path.basename)
def test_every_shipped_scenario_validates(path):
    sc = load_scenario(path)
    assert sc.n_robots >= 1
    assert all(len(p) >= 3 for p in sc.paths)
    assert sc.basis.size == 25


def test_base_scenario_defaults():
    sc = parse_scenario(copy.deepcopy(BASE))
    assert sc.dt == 0.01 and sc.learning_laps == 1 and sc.resolution == 128
    assert sc.raw['controller']['waypoint_speed_ratio'] == 0.9
    np.testing.assert_array_equal(sc.a_hat_init, np.zeros(25))


@pytest.mark.parametrize('dotted,value,match', [
    ('surprise', 1, r'surprise: unknown key'),
    ('controller.Kp', 1, r'controller\.Kp: unknown key'),
    ('controller.K', 'fast', r'controller\.K: must be a number'),
    ('controller.K', -1, r'controller\.K: must be > 0'),
    ('controller.W_n', 0, r'controller\.W_n: must be > 0'),
    ('controller.K', True, r'controller\.K: must be a number'),
    ('adaptation.gamma', float('inf'), r'adaptation\.gamma: must be finite'),
    ('adaptation.w', _DELETE, r'adaptation\.w: is required'),
    ('dt', 0, r'dt: must be > 0'),
    ('seed', 1.5, r'seed: must be an integer'),
    ('environment.basis.sigma', 0, r'environment\.basis\.sigma: must be > 0'),
    ('environment.basis.grid', [5], r'environment\.basis\.grid: must have 2 entries'),
    ('environment.weights', {30: 1}, r'environment\.weights\.30'),
    ('environment.weights', {7: 0}, r'environment\.weights: at least one'),
    ('environment.region', [[0, 0], [1, 0]], r'environment\.region: a region needs at least 3'),
    ('environment.region', [[0, 0], [2, 0], [1, 0.2], [2, 2], [0, 2]],
     r'environment\.region: the region must be convex'),
    ('environment.region', [[0, 0], [1, 1], [2, 2]], r'environment\.region: the region has no'),
    ('quadrature', {'resolution': 2}, r'quadrature\.resolution: must be >= 4'),
    ('robots', [], r'robots: must be a non-empty list'),
    ('robots.0.path', {'waypoints': [[0.1, 0.1], [0.2, 0.2]]},
     r'robots\[0\]\.path\.waypoints: a closed path needs at least 3'),
    ('robots.0.path', {'waypoints': [[0.1, 0.1], [0.2, 0.2], [1.5, 0.2]]},
     r'robots\[0\]\.path\[2\]: waypoints must lie inside'),
    ('robots.0.path', {'waypoints': [[0.1, 0.1]] * 4}, r'zero length'),
    ('robots.0.path', {'zigzag': {'n': 2, 'box': [[0, 0], [1, 1]]}},
     r'robots\[0\]\.path\.zigzag\.n: must be >= 3'),
    ('robots.0.path', {'zigzag': {'n': 10, 'box': [[1, 0], [0, 1]]}},
     r'robots\[0\]\.path\.zigzag\.box'),
    ('robots.0.path', {'zigzag': {'n': 10, 'box': [[0, 0], [1, 1]], 'axis': 'z'}},
     r"robots\[0\]\.path\.zigzag\.axis: must be 'x' or 'y'"),
    ('robots.0.speed', 0, r'robots\[0\]\.speed: must be > 0'),
    ('robots.0.start', 40, r'robots\[0\]\.start: must index one'),
    ('controller.waypoint_speed_ratio', 1.0, r'waypoint_speed_ratio: must be < 1'),
])
def test_bad_entries_are_refused_with_key_and_value(dotted, value, match):
    with pytest.raises(ConfigError, match=match) as info:
        parse_scenario(with_change(dotted, value))
    assert 'got' in str(info.value)


def test_team_needs_consensus_weights_and_not_both():
    d = copy.deepcopy(BASE)
    d['robots'] = {'count': 3, 'speed': 2.0, 'path': BASE['robots'][0]['path']}
    with pytest.raises(ConfigError, match=r'adaptation\.zeta: is required'):
        parse_scenario(copy.deepcopy(d))
    d['adaptation']['zeta'] = 1.0
    with pytest.raises(ConfigError, match='D_max or l_const'):
        parse_scenario(d)
    d['adaptation'].update(zeta=1.0, D_max=0.5, l_const=1.0)
    with pytest.raises(ConfigError, match='not both'):
        parse_scenario(d)
    del d['adaptation']['l_const']
    sc = parse_scenario(d)
    assert sc.n_robots == 3 and sc.gains.D_max == 0.5
    assert list(sc.starts) == [0, 4, 8]   # spread evenly along the shared path


def test_team_jitter_is_seeded_and_paths_stay_in_region():
    d = copy.deepcopy(BASE)
    d['robots'] = {'count': 4, 'speed': 2.0, 'jitter': 0.05, 'path': BASE['robots'][0]['path']}
    d['adaptation'].update(zeta=1.0, l_const=1.0)
    a = parse_scenario(copy.deepcopy(d))
    b = parse_scenario(copy.deepcopy(d))
    d['seed'] = 1
    c = parse_scenario(d)
    np.testing.assert_array_equal(a.paths[2], b.paths[2])
    assert not np.allclose(a.paths[2], c.paths[2])
    assert all(a.region.contains(p, tol=1e-9).all() for p in a.paths)


def test_load_scenario_reports_file_problems(tmp_path):
    with pytest.raises(ConfigError, match='cannot read'):
        load_scenario(tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('controller: [1, 2\n')
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_scenario(bad)
    lst = tmp_path / 'list.yaml'
    lst.write_text('- 1\n- 2\n')
    with pytest.raises(ConfigError, match='must hold a mapping'):
        load_scenario(lst)
    ok = tmp_path / 'ok.yaml'
    ok.write_text(yaml.safe_dump(BASE))
    sc = load_scenario(ok, overrides={'phases.shaping_steps': 7, 'seed': 3})
    assert sc.shaping_steps == 7 and sc.seed == 3
