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
Packaging tests: the dependency rule of the core, and the ament layout colcon builds.

``colcon build`` must put every executable in ``lib/infopath_ros`` (where ``ros2 run``
looks) and the ament index marker in ``share/ament_index/resource_index/packages``.
"""

import os
import shutil
import subprocess
import sys

import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))


def test_core_imports_neither_ros_nor_mavlink_nor_mcap():
    code = ('import sys, infopath_ros.core, infopath_ros.core.engine, infopath_ros.core.scenario\n'
            'import pkgutil, importlib\n'
            'for m in pkgutil.iter_modules(infopath_ros.core.__path__):\n'
            '    importlib.import_module("infopath_ros.core." + m.name)\n'
            'bad = [m for m in ("rclpy", "pymavlink", "mcap", "mcap_ros2", "matplotlib") '
            'if m in sys.modules]\n'
            'print(",".join(bad))\n')
    out = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == '', f'core pulled in {out.stdout.strip()}'


def _console_scripts():
    import ast
    tree = ast.parse(open(os.path.join(ROOT, 'setup.py')).read())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for k, v in zip(node.keys, node.values):
                if isinstance(k, ast.Constant) and k.value == 'console_scripts':
                    return [e.value.split('=')[0].strip() for e in v.elts]
    raise AssertionError('no console_scripts in setup.py')


def test_colcon_build_installs_the_ament_layout(tmp_path):
    colcon = shutil.which('colcon') or os.path.join(os.path.dirname(sys.executable), 'colcon')
    if not os.path.exists(colcon):
        pytest.fail('colcon is missing: it is a test dependency (pip install .[test])')
    src = tmp_path / 'src' / 'infopath_ros'
    # Build from a copy, so the build leaves nothing in the work tree.
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        '.git', 'build', 'install', 'log', '__pycache__', '*.egg-info', 'out'))
    env = dict(os.environ, COLCON_HOME=str(tmp_path / 'colcon_home'))
    res = subprocess.run([colcon, '--log-base', str(tmp_path / 'log'), 'build',
                          '--base-paths', str(tmp_path / 'src'),
                          '--build-base', str(tmp_path / 'build'),
                          '--install-base', str(tmp_path / 'install')],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    prefix = tmp_path / 'install' / 'infopath_ros'
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'infopath_ros'
    assert marker.is_file()
    assert (prefix / 'share' / 'infopath_ros' / 'package.xml').is_file()
    assert (prefix / 'share' / 'infopath_ros' / 'config' / 'ch2_single_ipc.yaml').is_file()
    for exe in _console_scripts():
        path = prefix / 'lib' / 'infopath_ros' / exe
        assert path.is_file() and os.access(path, os.X_OK), f'{exe} not in lib/infopath_ros'
    # The installed CLI runs from the install space.
    res = subprocess.run([str(prefix / 'lib' / 'infopath_ros' / 'infopath'), '--help'],
                         capture_output=True, text=True, timeout=60,
                         env=dict(os.environ, PYTHONPATH=os.pathsep.join(
                             str(p) for p in (prefix / 'lib').glob('python3*/site-packages'))))
    assert res.returncode == 0 and 'sim' in res.stdout, res.stderr
