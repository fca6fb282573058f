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
Packaging tests: the dependency rule of the core, the executables, the ament layout.

The executables are those of ``infopath_ros/nodes/registry.py``. ``colcon build`` (also with
``--symlink-install``) must put every one in ``lib/infopath_ros`` (where ``ros2 run`` looks)
and the ament index marker in ``share/ament_index/resource_index/packages``; a pip install
must put ``infopath`` alone on the PATH.
"""

import importlib
import inspect
import os
import pkgutil
import shutil
import signal
import socket
import subprocess
import sys
import threading
import zipfile

from infopath_ros import nodes
from infopath_ros.graph.build import write_params_files
from infopath_ros.graph.process import ros_args
from infopath_ros.graph.sitl import bridge_spec
from infopath_ros.nodes.registry import node, NODES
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


def test_the_registry_and_the_node_modules_agree():
    """Every node module is registered, with its main and its one node class."""
    import rclpy.node

    for name in sorted(NODES):
        module, function, cls = node(name)
        mod = importlib.import_module(module)
        assert callable(getattr(mod, function, None)), f'{module} has no {function}()'
        classes = [v for v in vars(mod).values() if inspect.isclass(v)
                   and issubclass(v, rclpy.node.Node) and v.__module__ == module]
        assert classes == [getattr(mod, cls)], (name, classes)
    modules = {node(n)[0] for n in NODES}
    on_disk = {f'infopath_ros.nodes.{m.name}' for m in pkgutil.iter_modules(nodes.__path__)
               if m.name.endswith('_node')}
    assert on_disk == modules, on_disk ^ modules
    with pytest.raises(LookupError, match="'folower' is not a node.*follower"):
        node('folower')


def test_setup_can_read_the_registry_alone():
    """setup.py runs registry.py by itself: it must import nothing (no rclpy, numpy, package)."""
    code = ('import os, runpy, sys\n'
            'runpy.run_path(os.devnull)  # what run_path itself imports\n'
            'before = set(sys.modules)\n'
            'reg = runpy.run_path("infopath_ros/nodes/registry.py")\n'
            'print(sorted(set(sys.modules) - before), sorted(reg["NODES"]) == sys.argv[1:])')
    out = subprocess.run([sys.executable, '-c', code, *sorted(NODES)], cwd=ROOT,
                         capture_output=True, text=True, check=True)
    assert out.stdout.split() == ['[]', 'True'], out.stdout + out.stderr


def _copy_tree(dst):
    """Copy the work tree to ``dst`` (a build there leaves nothing in the work tree)."""
    shutil.copytree(ROOT, dst, ignore=shutil.ignore_patterns(
        '.git', '.venv', 'build', 'install', 'log', '__pycache__', '*.egg-info', 'out'))


def _colcon_build(tmp_path, *options):
    colcon = shutil.which('colcon') or os.path.join(os.path.dirname(sys.executable), 'colcon')
    if not os.path.exists(colcon):
        pytest.fail('colcon is missing: it is a test dependency (pip install .[test])')
    _copy_tree(tmp_path / 'src' / 'infopath_ros')
    env = dict(os.environ, COLCON_HOME=str(tmp_path / 'colcon_home'))
    res = subprocess.run([colcon, '--log-base', str(tmp_path / 'log'), 'build',
                          '--base-paths', str(tmp_path / 'src'),
                          '--build-base', str(tmp_path / 'build'),
                          '--install-base', str(tmp_path / 'install'), *options],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    return tmp_path / 'install' / 'infopath_ros'


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    """Build the package with colcon into a temporary workspace; return the install prefix."""
    return _colcon_build(tmp_path_factory.mktemp('colcon'))


def _site_packages(prefix):
    return os.pathsep.join(str(p) for p in (prefix / 'lib').glob('python3*/site-packages'))


def test_colcon_build_installs_the_ament_layout(colcon_install):
    prefix = colcon_install
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'infopath_ros'
    assert marker.is_file()
    assert (prefix / 'share' / 'infopath_ros' / 'package.xml').is_file()
    assert (prefix / 'share' / 'infopath_ros' / 'config' / 'ch2_single_ipc.yaml').is_file()
    _check_executables(prefix, _site_packages(prefix))
    assert not (prefix / 'bin').exists()


def _check_executables(prefix, pythonpath):
    """lib/infopath_ros holds exactly the registry's executables; the CLI runs."""
    lib = prefix / 'lib' / 'infopath_ros'
    assert sorted(os.listdir(lib)) == sorted(['infopath'] + list(NODES))
    for exe in ['infopath'] + list(NODES):
        assert os.access(lib / exe, os.X_OK), f'{exe} in lib/infopath_ros is not executable'
    for exe in NODES:
        module, function, _ = node(exe)
        assert f'from {module} import {function}\n' in (lib / exe).read_text(), exe
    res = subprocess.run([str(lib / 'infopath'), '--help'], capture_output=True, text=True,
                         timeout=60, env=dict(os.environ, PYTHONPATH=pythonpath))
    assert res.returncode == 0 and 'sim' in res.stdout, res.stderr


def test_colcon_symlink_install_installs_every_executable(tmp_path):
    """``colcon build --symlink-install`` (setup.py develop) writes the same executables."""
    prefix = _colcon_build(tmp_path, '--symlink-install')
    # The package itself is the build directory's symlinks (colcon's PYTHONPATH hook).
    pythonpath = str(tmp_path / 'build' / 'infopath_ros')
    _check_executables(prefix, pythonpath)
    log = _start_node(prefix / 'lib' / 'infopath_ros' / 'mocap',
                      ['--ros-args', '-r', '__node:=mocap'],
                      dict(os.environ, PYTHONPATH=pythonpath))
    assert '[mocap]: started' in log, log[-3000:]


def test_a_pip_install_puts_only_infopath_on_the_path(tmp_path):
    """The wheel has one console script, ``infopath``, and no scripts; a venv gets that."""
    try:
        import wheel  # noqa: F401  (setuptools < 70.1 takes bdist_wheel from it)
    except ImportError:
        pytest.fail('wheel is missing: it is a test dependency (pip install .[test])')
    _copy_tree(tmp_path / 'src')
    res = subprocess.run([sys.executable, '-m', 'pip', 'wheel', '--no-deps',
                          '--no-build-isolation', '--no-index', '-w', str(tmp_path / 'dist'),
                          str(tmp_path / 'src')],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    [whl] = (tmp_path / 'dist').glob('infopath_ros-*.whl')
    with zipfile.ZipFile(whl) as z:
        names = z.namelist()
        [ep] = [n for n in names if n.endswith('.dist-info/entry_points.txt')]
        entry_points = z.read(ep).decode()
    assert entry_points.split() == ['[console_scripts]', 'infopath', '=',
                                    'infopath_ros.cli.main:main']
    assert not [n for n in names if '.data/scripts/' in n]
    assert not [n for n in names if os.path.basename(n) in NODES]
    # Installed into a fresh venv as a user's `pip install .` would (without the deps).
    venv = tmp_path / 'venv'
    subprocess.run([sys.executable, '-m', 'venv', '--without-pip', str(venv)], check=True,
                   timeout=120)
    before = set(os.listdir(venv / 'bin'))
    env = {k: v for k, v in os.environ.items() if k != 'PYTHONPATH'}
    res = subprocess.run([sys.executable, '-m', 'pip', '--python', str(venv / 'bin' / 'python'),
                          'install', '--no-deps', '--no-index', str(whl)],
                         env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    assert set(os.listdir(venv / 'bin')) - before == {'infopath'}
    assert 'from infopath_ros.cli.main import main\n' in (venv / 'bin' / 'infopath').read_text()


# How `infopath params` writes each node's parameter file: the ch7 graph has every node but
# the clock (simulated time: --sim-time), the arbiter agents (its learning lap with --arbiter
# distributed) and the MAVLink bridge (not in the graph: None, its params file the sitl
# hook's, graph.sitl.bridge_spec, on a free port).
PARAMS_OPTIONS = {'clock': ['--sim-time', '1.0'],
                  'arbiter_agent': ['--arbiter', 'distributed', '--set', 'phases.shaping_steps=0'],
                  'mavlink_bridge': None}


def _free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _start_node(path, args, env):
    """
    Start the node executable ``path`` with ``args``, stop it; return its output.

    It must say ``started`` (parameters accepted; within 60 s, because a loaded machine can
    take many seconds to import rclpy), must still be running 1 s later (waiting for its
    inputs), must exit 0 on SIGINT and must not have raised.
    """
    proc = subprocess.Popen([str(path)] + args, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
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
    return log


@pytest.mark.parametrize('exe', sorted(NODES))
def test_ros2_run_finds_and_starts_every_node(colcon_install, tmp_path, exe):
    """
    Resolve the executable as ``ros2 run infopath_ros <exe>`` does, start it, stop it.

    ros2run asks ament_index_python for the package prefix and runs
    ``<prefix>/lib/infopath_ros/<exe>``. The node starts with its parameter file of
    ``infopath params`` for the ch7 scenario (:data:`PARAMS_OPTIONS`) and must pass
    :func:`_start_node`. (How the graph's processes stop is the launcher's test,
    test/test_graph.py.)
    """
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
    options = PARAMS_OPTIONS.get(exe, [])
    if options is None:
        bridge = bridge_spec(1, 2, port=_free_udp_port(), target_sysid=1, altitude_m=1.0,
                             scale=1.0)
        files = write_params_files([bridge], str(tmp_path / 'params_sitl'))
        args = ros_args(bridge, files[bridge.fqn])
    else:
        params = tmp_path / 'params'
        res = subprocess.run([os.path.join(prefix, 'lib', 'infopath_ros', 'infopath'),
                              'params', os.path.join(ROOT, 'config', 'ch7_hardware.yaml'),
                              '--out', str(params)] + options,
                             env=env, capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr
        robot = (params / f'robot1.{exe}.yaml').exists()
        args = ['--ros-args', '--params-file',
                str(params / (f'robot1.{exe}.yaml' if robot else f'{exe}.yaml')),
                '-r', f'__node:={exe}'] + (['-r', '__ns:=/robot1'] if robot else [])
    _start_node(path, args, env)
