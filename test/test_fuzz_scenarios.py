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
Fuzz the scenario reader with seeded random mutations of every shipped scenario (issue 8).

Property: ``load_scenario`` either returns a scenario that satisfies every documented
invariant (checked here independently: convex region, finite values, paths inside the
region, ``c > phi`` at the POIs by the basis formula (2.28), no tunnelling through a
safety disk, ...), or it raises a ``ConfigError`` that names the mutated field - never
any other exception. "Names" means: the error's dotted key is the mutated key, one of
its ancestors or descendants (trailing list indices of the error key ignored), or the
mutation reaches the error's key through one of the cross-field rules of
``CROSS_FIELD`` (for example ``persistent.v_max`` is blamed as ``persistent.v_min: must be
< v_max``). Mutations: delete a key, a wrong type, NaN, +-inf, huge, tiny, negative, zero,
an empty list, a nested mapping, a string, a ragged list, an unknown key, duplicated or
removed robots, per-robot lists of the wrong length, non-convex and degenerate regions,
broken YAML text. A subsample of the accepted scenarios is built into the engine.
"""

import copy
import fnmatch
import glob
import math
import os
import re
import subprocess
import sys

from infopath_ros.core.engine import Team
from infopath_ros.core.errors import ConfigError
from infopath_ros.core.scenario import load_scenario
import numpy as np
import pytest
import yaml

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')
FILES = sorted(f for f in glob.glob(os.path.join(ROOT, 'config', '*.yaml'))
               if os.path.basename(f) != 'collision_sets.yaml')
MUTATIONS_PER_FILE = 80

#: Cross-field rules: an error on a key matching the left side may blame a mutation of a
#: key matching one of the right side's patterns (``fnmatch``; ``[`` is escaped as ``[[]``).
CROSS_FIELD = {
    # v_min < v_max (SPEEDLP §2.3) is reported on v_min.
    'persistent.v_min': ['persistent.v_max*'],
    # No tunnelling: speed x dt < safety radius; safety >= robot radius.
    'collision.safety_radius': ['dt', 'robots*speed', 'persistent.v_max*',
                                'collision.robot_radius*'],
    # phi at the points of interest depends on the whole environment (c > phi, phi > 0).
    'persistent.c': ['environment.*'],
    'persistent.pois': ['environment.*'],
    # Waypoints and POIs must lie inside the region, starts index the path.
    'robots*.path*': ['environment.region*', 'robots.jitter'],
    'persistent.pois.points*': ['environment.region*'],
    'robots*.start': ['robots*.path*'],
    # A team needs consensus gains; per-robot lists follow the team size.
    'adaptation': ['robots*'],
    'adaptation.zeta': ['robots*'],
    'persistent.*': ['robots*'],
    'collision.*': ['robots*'],
    # Per-basis lists follow the basis grid.
    'adaptation.Gamma': ['environment.basis.grid*'],
    'environment.weights*': ['environment.basis.grid*'],
    # Persistent sensing decides the speeds: a robot speed is refused with it, required
    # without it.
    'robots*.speed': ['persistent'],
}


def _dotted(parts):
    """Return the scenario's dotted key of a path of dict keys / list indices."""
    out = ''
    for kind, p in parts:
        out += f'[{p}]' if kind == 'i' else (f'.{p}' if out else str(p))
    return out


def _nodes(d, parts=()):
    """Yield ``(parts, value)`` for every entry below ``d`` (dicts and lists)."""
    if isinstance(d, dict):
        for k, v in d.items():
            yield parts + (('k', k),), v
            yield from _nodes(v, parts + (('k', k),))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield parts + (('i', i),), v
            yield from _nodes(v, parts + (('i', i),))


def _container(d, parts):
    cur = d
    for _, p in parts[:-1]:
        cur = cur[p]
    return cur, parts[-1][1]


def _components(key):
    return re.findall(r'[^.\[\]]+', str(key))


def names_field(exc, mutated):
    """
    Return whether a ``ConfigError`` names the mutated key (see the module docstring).

    The error's trailing list indices are dropped (``robots[0].path[3]`` names the
    path); the top-level ``scenario`` key names only whole-file mutations.
    """
    ek, mk = str(exc.key), str(mutated)
    e, m = _components(ek), _components(mk)
    while e and e[-1].isdigit():
        e = e[:-1]
    if e and (m[:len(e)] == e or e[:len(m)] == m):
        return True
    for left, rights in CROSS_FIELD.items():
        if fnmatch.fnmatchcase(ek, left.replace('[', '[[]')) or ek == left:
            if any(fnmatch.fnmatchcase(mk, r.replace('[', '[[]')) for r in rights):
                return True
    return False


# -- the invariants of an accepted scenario, checked independently -------------------------

def _basis_formula(points, centres, sigma, rho):
    """(2.28) written out: truncated Gaussians with the 2-D normal constant."""
    d2 = ((np.asarray(points)[:, None, :] - centres[None]) ** 2).sum(axis=2)
    g = np.exp(-d2 / (2 * sigma ** 2)) / (2 * math.pi * sigma ** 2)
    gt = math.exp(-rho ** 2 / (2 * sigma ** 2)) / (2 * math.pi * sigma ** 2)
    return np.where(d2 < rho ** 2, np.maximum(g - gt, 0.0), 0.0)


def _inside(vertices, points, tol=1e-9):
    """Return points inside the CCW convex polygon, by the sign of every edge cross product."""
    v = np.asarray(vertices)
    e = np.roll(v, -1, axis=0) - v
    rel = np.asarray(points)[:, None, :] - v[None]
    cross = e[None, :, 0] * rel[..., 1] - e[None, :, 1] * rel[..., 0]
    scale = np.linalg.norm(e, axis=1)[None]
    return np.all(cross >= -tol * scale, axis=1)


def invariant_violations(sc):
    """Return the documented invariants an accepted scenario breaks (empty: none)."""
    bad = []

    def need(cond, what):
        if not cond:
            bad.append(what)

    v = sc.region.vertices
    need(np.all(np.isfinite(v)) and len(v) >= 3, 'region: finite, >= 3 corners')
    e = np.roll(v, -1, axis=0) - v
    turn = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    need(np.all(turn >= -1e-9 * np.max(np.abs(e)) ** 2), 'region: convex, counter-clockwise')
    need(np.isfinite(sc.region.area) and sc.region.area > 0, 'region: finite area > 0')
    need(0 < sc.dt <= 1.0, 'dt in (0, 1]')
    need(4 <= sc.resolution <= 4096, 'resolution in [4, 4096]')
    b = sc.basis
    need(np.all(np.isfinite(b.centres)) and b.size >= 1, 'basis: finite centres')
    need(math.isfinite(b.sigma) and b.sigma > 0 and math.isfinite(b.rho_trunc)
         and b.rho_trunc > 0, 'basis: finite sigma, rho_trunc > 0')
    nx, ny = sc.raw['environment']['basis']['grid']
    need(b.size == nx * ny, 'basis: nx * ny centres')
    need(sc.a_true.shape == (b.size,) and np.all(np.isfinite(sc.a_true))
         and np.all(sc.a_true >= 0) and np.any(sc.a_true > 0), 'a_true: finite, >= 0, some > 0')
    g = sc.gains
    for name in ('K', 'W_s', 'W_n', 'gamma', 'w'):
        need(math.isfinite(getattr(g, name)) and getattr(g, name) > 0, f'gains.{name} > 0')
    need(math.isfinite(g.zeta) and g.zeta >= 0, 'gains.zeta >= 0')
    need(0 < g.waypoint_speed_ratio < 1, 'waypoint_speed_ratio in (0, 1)')
    need((math.isinf(g.D_max) and math.isfinite(g.l_const) and g.l_const >= 0)
         or (math.isfinite(g.D_max) and g.D_max > 0), 'consensus: D_max > 0 or l_const >= 0')
    need(g.Gamma.shape == (b.size,) and np.all(np.isfinite(g.Gamma)) and np.all(g.Gamma > 0),
         'Gamma: (m,), finite, > 0')
    need(np.all(np.isfinite(sc.a_hat_init)) and np.all(sc.a_hat_init >= 0), 'a_hat_init >= 0')
    N = sc.n_robots
    need(N >= 1 and len(sc.starts) == N and len(sc.speeds) == N, 'one start, speed per robot')
    for r, p in enumerate(sc.paths):
        need(p.ndim == 2 and p.shape[1] == 2 and len(p) >= 3 and np.all(np.isfinite(p)),
             f'robot {r + 1}: a finite path of >= 3 waypoints')
        if not bad:
            need(np.all(_inside(v, p)), f'robot {r + 1}: path inside the region')
            need(np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1).sum() > 0,
                 f'robot {r + 1}: path length > 0')
            need(0 <= sc.starts[r] < len(p), f'robot {r + 1}: start indexes the path')
    need(0 <= sc.learning_laps <= 100 and sc.shaping_steps >= 0, 'phases in range')
    pc = sc.persistent
    if pc is None:
        need(np.all(np.isfinite(sc.speeds)) and np.all(sc.speeds > 0), 'speeds finite > 0')
    else:
        for name in ('rho', 'c', 'v_min', 'v_max'):
            a = getattr(pc, name)
            need(a.shape == (N,) and np.all(np.isfinite(a)) and np.all(a > 0),
                 f'persistent.{name}: (N,), finite, > 0')
        need(np.all(pc.v_min < pc.v_max), 'v_min < v_max')
        need(np.array_equal(sc.speeds, pc.v_max), 'speeds = v_max')
        need(pc.pois.ndim == 2 and len(pc.pois) >= 1 and np.all(np.isfinite(pc.pois)),
             'pois: finite')
        if not bad:
            need(np.all(_inside(v, pc.pois)), 'pois inside the region')
            phi = _basis_formula(pc.pois, b.centres, b.sigma, b.rho_trunc) @ sc.a_true
            need(np.any(phi > 0), 'some POI has phi > 0')
            need(np.all(pc.c > phi.max()), 'c > phi at every POI (SPEC §6)')
        need(math.isfinite(pc.tau_dwell) and pc.tau_dwell >= 0, 'tau_dwell >= 0')
        need(0 <= pc.smooth_eps < 1 and pc.profile_every >= 1, 'smooth_eps, profile_every')
    co = sc.collision
    if co is not None:
        need(co.robot_radius.shape == (N,) and np.all(co.robot_radius > 0)
             and np.all(np.isfinite(co.safety_radius)), 'collision radii: (N,), finite, > 0')
        need(np.all(co.safety_radius >= co.robot_radius), 'safety radius >= robot radius')
        need(np.all(sc.speeds * sc.dt < co.safety_radius), 'no tunnelling: speed dt < safety')
    return bad


# -- mutations ------------------------------------------------------------------------------

_NAN, _INF = float('nan'), float('inf')
BAD_VALUES = (None, 'x', '', True, False, [], {}, {'surprise': 1}, [1.0, 2.0, 3.0], _NAN,
              _INF, -_INF, 1e308, -1e308, 1e-300, 0, 0.0, -1, -0.5, 0.5, 10 ** 9, 10 ** 30,
              10 ** 400, [[0.0, 0.0], [1.0]], [[0.0, 0.0], 1.0], [[[0.0]]], {1: 2})
#: Non-convex, degenerate and otherwise bad regions (a clockwise square must be accepted).
REGIONS = (
    [[0, 0], [1, 0], [1, 1], [0.5, 0.2], [0, 1]],            # a notch: not convex
    [[0, 0], [1, 1], [1, 0], [0, 1]],                        # a bow tie
    [[0, 0], [0.5, 0.5], [1, 1]],                            # collinear: no area
    [[0, 0], [1, 0]],                                        # two corners
    [[0, 0], [1, 0], [1, 0], [1, 1], [0, 1]],                # a repeated corner
    [[0, 0], [0, 1], [1, 1], [1, 0]],                        # clockwise: accepted
    [[0, 0], [0.5, 0], [0.5, 0.5], [0, 0.5]],                # smaller: paths fall outside
    [[0, 0], [1e308, 0], [1e308, 1e308], [0, 1e308]],        # huge
    [[-1e6, -1e6], [1e6, -1e6], [1e6, 1e6], [-1e6, 1e6]],    # large but sane
)


def _mutate(base, rng):
    """
    Return ``(description, mutated key, scenario dict)`` of one random mutation.

    The key is the dotted scenario key the mutation touched.
    """
    d = copy.deepcopy(base)
    nodes = list(_nodes(d))
    op = rng.choice(['value', 'value', 'value', 'delete', 'unknown', 'robots', 'per_robot',
                     'region', 'section'])
    if op == 'region':
        region = copy.deepcopy(REGIONS[rng.integers(len(REGIONS))])
        d.setdefault('environment', {})['region'] = region
        return f'region {region}', 'environment.region', d
    if op == 'robots':
        robots = d['robots']
        kind = rng.choice(['duplicate', 'drop_all', 'drop_one', 'count'])
        if isinstance(robots, list):
            if kind == 'duplicate':
                robots.append(copy.deepcopy(robots[rng.integers(len(robots))]))
            elif kind == 'drop_all':
                robots.clear()
            else:
                del robots[rng.integers(len(robots))]
            return f'robots {kind}', 'robots', d
        robots['count'] = int(rng.choice([0, 1, 2, 3, 201, 10 ** 6]))
        return f'robots.count {robots["count"]}', 'robots.count', d
    if op == 'per_robot':
        # A per-robot list of the wrong (or right) length for a per-robot setting.
        sections = [s for s in ('persistent', 'collision') if isinstance(d.get(s), dict)]
        if not sections:
            op = 'value'
        else:
            sec = sections[rng.integers(len(sections))]
            keys = [k for k, val in d[sec].items() if isinstance(val, (int, float, list))
                    and not isinstance(val, bool) and k not in ('tau_dwell', 'profile_every',
                                                                'smooth_eps')]
            key = keys[rng.integers(len(keys))]
            n_robots = len(d['robots']) if isinstance(d['robots'], list) else d['robots']['count']
            length = int(rng.choice([0, 1, n_robots - 1, n_robots, n_robots + 1]))
            val = d[sec][key]
            one = val[0] if isinstance(val, list) else val
            d[sec][key] = [one] * length
            return f'{sec}.{key} x {length}', f'{sec}.{key}', d
    if op == 'section':
        top = [k for k in d if isinstance(d[k], (dict, list))]
        key = top[rng.integers(len(top))]
        d[key] = copy.deepcopy(BAD_VALUES[rng.integers(len(BAD_VALUES))])
        return f'{key} = {d[key]!r}', key, d
    if op == 'unknown':
        dicts = [([], d)] + [(p, val) for p, val in nodes if isinstance(val, dict)]
        parts, target = dicts[rng.integers(len(dicts))]
        target['surprise'] = 1
        return 'unknown key', _dotted(tuple(parts) + (('k', 'surprise'),)), d
    parts, _ = nodes[rng.integers(len(nodes))]
    cont, last = _container(d, parts)
    if op == 'delete':
        del cont[last]
        return 'delete', _dotted(parts), d
    cont[last] = copy.deepcopy(BAD_VALUES[rng.integers(len(BAD_VALUES))])
    return f'= {cont[last]!r}', _dotted(parts), d


def _outcome(path):
    """Return ``('ok', scenario)`` or ``('config', exc)``; any other exception propagates."""
    try:
        return 'ok', load_scenario(path)
    except ConfigError as exc:
        return 'config', exc


def _dump(d, path):
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump(d, f, sort_keys=False)


@pytest.mark.filterwarnings('error')
@pytest.mark.parametrize('index', range(len(FILES)),
                         ids=[os.path.basename(f) for f in FILES])
def test_random_mutations_give_a_scenario_or_a_named_config_error(index, tmp_path):
    source = FILES[index]
    with open(source, encoding='utf-8') as f:
        base = yaml.safe_load(f)
    rng = np.random.default_rng([8, index])
    failures = []
    accepted = []
    for case in range(MUTATIONS_PER_FILE):
        what, key, d = _mutate(base, rng)
        path = tmp_path / f'm{case}.yaml'
        _dump(d, path)
        try:
            kind, out = _outcome(path)
        except Exception as exc:     # the property under test: nothing but ConfigError
            failures.append(f'{key} {what}: {type(exc).__name__}: {exc}')
            continue
        if kind == 'config':
            if not names_field(out, key):
                failures.append(f'{key} {what}: the error does not name it: {out}')
            if '\n' in str(out):
                failures.append(f'{key} {what}: a multi-line message: {out!r}')
        else:
            broken = invariant_violations(out)
            if broken:
                failures.append(f'{key} {what}: accepted, but {broken}')
            accepted.append((key, what, out))
    assert not failures, '\n'.join(failures)
    # The unmutated file and most harmless mutations load: the fuzzer is not only
    # producing garbage (and the accepted branch above is exercised).
    assert _outcome(source)[0] == 'ok'
    # A subsample of the accepted scenarios goes into the engine: it builds and steps.
    for key, what, sc in accepted[::4][:3]:
        try:
            team = Team(sc, resolution=16)
            m = team.step(shaping=False)
        except ConfigError as exc:
            assert names_field(exc, key), f'{key} {what}: engine blames {exc}'
            continue
        assert np.all(np.isfinite(team.robot_pos)), f'{key} {what}: non-finite positions'
        assert math.isfinite(m.V) and math.isfinite(m.H), f'{key} {what}: metrics {m}'


def test_the_checker_is_strict():
    # names_field must refuse an unrelated key, and the invariants must catch a bad value.
    assert names_field(ConfigError('dt', 0, 'x'), 'dt')
    assert names_field(ConfigError('robots[1].path[3]', 0, 'x'), 'robots[1].path.zigzag.box')
    assert names_field(ConfigError('persistent.v_min', 0, 'x'), 'persistent.v_max')
    assert not names_field(ConfigError('controller.K', 0, 'x'), 'controller.W_s')
    assert not names_field(ConfigError('dt', 0, 'x'), 'controller.K')
    assert not names_field(ConfigError('robots[1].path[3]', 0, 'x'), 'robots[0].path.zigzag')
    sc = load_scenario(FILES[0])
    assert invariant_violations(sc) == []
    sc.paths[0][2] = [5.0, 5.0]                 # outside the region
    assert any('inside' in b for b in invariant_violations(sc))


@pytest.mark.parametrize('text', [
    '', 'just a string\n', '- 1\n- 2\n', 'dt: [0.01\n', 'dt: 0.01\n\tseed: 1\n',
    'environment: {basis: {grid: [5, 5]}\n', '{{{', 'dt: !!python/object:os.system x\n',
    '\x00\x01\x02', 'a: b: c\n', 'dt: 0.01\ndt: 0.02\n',
], ids=lambda t: repr(t)[:24])
def test_broken_yaml_text_is_a_one_line_config_error(tmp_path, text):
    path = tmp_path / 'broken.yaml'
    path.write_bytes(text.encode('utf-8', 'surrogateescape'))
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert '\n' not in str(info.value)
    assert info.value.key in ('scenario', 'environment', 'environment.basis.sigma')


@pytest.mark.filterwarnings('error')
def test_truncated_files_are_config_errors_or_scenarios(tmp_path):
    rng = np.random.default_rng(81)
    failures = []
    for source in FILES:
        with open(source, 'rb') as f:
            data = f.read()
        for cut in rng.integers(1, len(data), size=8):
            path = tmp_path / 'cut.yaml'
            path.write_bytes(data[:cut])
            try:
                _outcome(path)
            except Exception as exc:
                failures.append(f'{os.path.basename(source)}[:{cut}]: {type(exc).__name__} {exc}')
    assert not failures, '\n'.join(failures)


@pytest.mark.filterwarnings('error')
def test_overrides_are_validated_like_the_file():
    source = FILES[0]
    rng = np.random.default_rng(82)
    keys = ('dt', 'seed', 'phases.shaping_steps', 'quadrature.resolution', 'controller.K',
            'environment.basis.sigma', 'adaptation.gamma', 'figures.shaping_snapshots',
            'new.section.key', 'dt.sub')
    for _ in range(60):
        key = keys[rng.integers(len(keys))]
        value = copy.deepcopy(BAD_VALUES[rng.integers(len(BAD_VALUES))])
        try:
            sc = load_scenario(source, overrides={key: value})
        except ConfigError as exc:
            assert names_field(exc, key), f'{key}={value!r}: {exc}'
            continue
        assert invariant_violations(sc) == [], f'{key}={value!r} accepted'


def _cli(*args, cwd):
    return subprocess.run([sys.executable, '-m', 'infopath_ros.cli.main', *map(str, args)],
                          capture_output=True, text=True, timeout=60, cwd=cwd,
                          env=dict(os.environ, PYTHONPATH=ROOT))


@pytest.mark.parametrize('change,extra,key', [
    (('dt', 'fast'), (), 'dt'),
    (('controller.K', float('nan')), (), 'controller.K'),
    (('environment.region', [[0, 0], [1, 1], [1, 0], [0, 1]]), (), 'environment.region'),
    (('robots', []), (), 'robots'),
    (None, ('--steps', '-3'), 'phases.shaping_steps'),
    ('yaml', (), 'scenario'),
], ids=['string-dt', 'nan-gain', 'bow-tie', 'no-robots', 'negative-steps', 'bad-yaml'])
def test_cli_sim_refuses_a_bad_scenario_in_one_line(tmp_path, change, extra, key):
    with open(FILES[0], encoding='utf-8') as f:
        d = yaml.safe_load(f)
    bad = tmp_path / 'BAD.yaml'
    if change == 'yaml':
        bad.write_text('dt: [0.01\nseed: 1\n')
    else:
        if change is not None:
            cur = d
            parts = change[0].split('.')
            for p in parts[:-1]:
                cur = cur[p]
            cur[parts[-1]] = change[1]
        _dump(d, bad)
    out = tmp_path / 'out'
    proc = _cli('sim', bad, '--out', out, '--quiet', '--no-figures', *extra, cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith('infopath sim: error: ') and key in lines[0]
    assert 'Traceback' not in proc.stderr + proc.stdout
    assert not (out / 'summary.json').exists()


@pytest.mark.filterwarnings('error')
@pytest.mark.parametrize('dotted,value,key', [
    ('robots.0.path.zigzag.box', [[0.05, 0.05], 0.9], r'robots\[0\]\.path\.zigzag\.box\[1\]'),
    ('adaptation.Gamma', [[1.0, 2.0], [3.0]], r'adaptation\.Gamma\[1\]'),
    ('environment.weights.7', 10 ** 400, r'environment\.weights\.7: must be finite'),
    ('controller.K', 10 ** 400, r'controller\.K: must be finite'),
    ('environment.basis.sigma', 1e-300, r'environment\.basis\.sigma: must be >='),
    ('environment.basis.sigma', 1e308, r'environment\.basis\.sigma: must be <='),
    ('environment.basis.rho_trunc', 1e308, r'environment\.basis\.rho_trunc: must be <='),
    ('environment.basis.grid', [10 ** 9, 5], r'environment\.basis\.grid\[0\]: must be <='),
    ('robots.0.path.zigzag.n', 10 ** 9, r'robots\[0\]\.path\.zigzag\.n: must be <='),
    ('robots.0.path.zigzag.rows', 10 ** 9, r'robots\[0\]\.path\.zigzag\.rows: must be <='),
    ('environment.region', [[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]],
     r'environment\.region\[4\]: repeats a neighbouring corner'),
    ('environment.region', [[0, 0], [1e308, 0], [1e308, 1e308]],
     r'environment\.region\[1\]\[0\]: must be <='),
    ('environment.region', [[0, 0], [1, 1], [1, 0], [0, 1]],
     r'environment\.region: the region has no area \(got \[\[0\.0, 0\.0\]'),
], ids=lambda v: str(v)[:30])
def test_the_bugs_the_fuzzer_found_stay_fixed(tmp_path, dotted, value, key):
    # Before the fix: numpy ValueError/TypeError, ZeroDivisionError, OverflowError,
    # MemoryError or minutes of work, NaN half-planes, multi-line array reprs.
    with open(FILES[0], encoding='utf-8') as f:
        d = yaml.safe_load(f)
    cur = d
    parts = dotted.split('.')
    for p in parts[:-1]:
        cur = cur[int(p)] if isinstance(cur, list) else cur[p]
    last = parts[-1]
    cur[int(last) if isinstance(cur, list) or last.isdigit() else last] = value
    path = tmp_path / 'bug.yaml'
    _dump(d, path)
    with pytest.raises(ConfigError, match=key) as info:
        load_scenario(path)
    assert '\n' not in str(info.value)


def test_a_large_integer_weight_within_the_float_range_is_a_weight(tmp_path):
    # 10**30 used to raise numpy's TypeError (an int beyond int64); it is a finite weight.
    with open(FILES[0], encoding='utf-8') as f:
        d = yaml.safe_load(f)
    d['environment']['weights'][7] = 10 ** 30
    _dump(d, tmp_path / 'w.yaml')
    sc = load_scenario(tmp_path / 'w.yaml')
    assert sc.a_true[6] == 1e30 and invariant_violations(sc) == []
