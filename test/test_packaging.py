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


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    """Build the package with colcon into a temporary workspace; return the install prefix."""
    tmp_path = tmp_path_factory.mktemp('colcon')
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
    return tmp_path / 'install' / 'infopath_ros'


def _site_packages(prefix):
    return os.pathsep.join(str(p) for p in (prefix / 'lib').glob('python3*/site-packages'))


def test_colcon_build_installs_the_ament_layout(colcon_install):
    prefix = colcon_install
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
                         env=dict(os.environ, PYTHONPATH=_site_packages(prefix)))
    assert res.returncode == 0 and 'sim' in res.stdout, res.stderr


# The nodes of the ch7 graph that `infopath params` writes parameter files for (the arbiter
# agents: of its learning lap with --arbiter distributed).
CH7_NODES = ['follower', 'path_controller', 'adaptation', 'persistent', 'environment', 'mocap',
             'collision_arbiter', 'mission', 'markers', 'arbiter_agent']


@pytest.mark.parametrize('exe', CH7_NODES)
def test_ros2_run_finds_and_starts_every_node(colcon_install, tmp_path, exe):
    """
    Resolve the executable as ``ros2 run infopath_ros <exe>`` does, start it, stop it.

    ros2run asks ament_index_python for the package prefix and runs
    ``<prefix>/lib/infopath_ros/<exe>``. The node starts with the ch7 parameter file of
    ``infopath params``, must say ``started`` (parameters accepted; within 60 s, because a
    loaded machine can take many seconds to import rclpy), must still be running 1 s
    later (waiting for its inputs), must exit 0 on SIGINT and must not have raised. (How
    the graph's processes stop is the launcher's test, test/test_graph.py.)
    """
    import signal
    import threading

    from ament_index_python.packages import get_package_prefix

    env = dict(os.environ, AMENT_PREFIX_PATH=str(colcon_install),
               PYTHONPATH=_site_packages(colcon_install))
    code = ('import os, sys; os.environ["AMENT_PREFIX_PATH"] = sys.argv[1]\n'
            'from ament_index_python.packages import get_package_prefix\n'
            'print(get_package_prefix("infopath_ros"))')
    out = subprocess.run([sys.executable, '-c', code, str(colcon_install)], env=env,
                         capture_output=True, text=True, timeout=60, check=True)
    prefix = out.stdout.strip()
    assert os.path.samefile(prefix, colcon_install)
    path = os.path.join(prefix, 'lib', 'infopath_ros', exe)
    assert os.access(path, os.X_OK), path
    assert get_package_prefix  # imported from the installed ament_index_python
    params = tmp_path / 'params'
    res = subprocess.run([os.path.join(prefix, 'lib', 'infopath_ros', 'infopath'), 'params',
                          os.path.join(ROOT, 'config', 'ch7_hardware.yaml'), '--out',
                          str(params)] + (['--arbiter', 'distributed', '--set',
                                           'phases.shaping_steps=0']
                                          if exe == 'arbiter_agent' else []),
                         env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    name = f'robot1.{exe}.yaml' if (params / f'robot1.{exe}.yaml').exists() else f'{exe}.yaml'
    argv = [path, '--ros-args', '--params-file', str(params / name), '-r', f'__node:={exe}']
    if name.startswith('robot1.'):
        argv += ['-r', '__ns:=/robot1']
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    lines, up = [], threading.Event()

    def read():
        for line in proc.stdout:
            lines.append(line)
            if ']: started' in line:
                up.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert up.wait(timeout=60.0), 'no "started" within 60 s: ' + ''.join(lines)[-3000:]
        with pytest.raises(subprocess.TimeoutExpired):
            proc.wait(timeout=1.0)
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
        reader.join(timeout=10)
    log = ''.join(lines)
    assert proc.returncode == 0, log[-3000:]
    assert 'Traceback' not in log, log[-3000:]
