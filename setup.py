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

from glob import glob
import os
import runpy
import sys

from setuptools import find_packages, setup
from setuptools.command.develop import develop
from setuptools.command.install_scripts import install_scripts

package_name = 'infopath_ros'
# The node executables, from the one file that lists them (NODES), read without importing
# the package: building it needs none of its dependencies. The command-line tool is the only
# console script (a pip install puts nothing else on the PATH).
CLI = {'infopath': 'infopath_ros.cli.main:main'}
REGISTRY = runpy.run_path(os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                       package_name, 'nodes', 'registry.py'))

LAUNCHER = """#!{python}
# The ros2 run launcher of the infopath_ros node {name}, written by setup.py
# from infopath_ros/nodes/registry.py.
import sys

from {module} import {function}

if __name__ == '__main__':
    sys.exit({function}())
"""


def node_launchers(python):
    """Return (name, text) of the launcher of every node executable, run by ``python``."""
    out = []
    for name, (entry, _) in sorted(REGISTRY['NODES'].items()):
        module, _, function = entry.partition(':')
        out.append((name, LAUNCHER.format(python=python, name=name, module=module,
                                          function=function)))
    return out


class InstallScripts(install_scripts):
    """
    Also write the node launchers where the console scripts go: not for a wheel.

    ``install`` (colcon build) writes the console scripts itself, into ``install_scripts``
    (setup.cfg: ``lib/infopath_ros``, where ``ros2 run`` looks); the node launchers go beside.
    A wheel's install_scripts has ``no_ep`` set (bdist_wheel, editable_wheel): pip writes the
    console scripts of its entry points into bin/, and that must be ``infopath`` alone.
    """

    def run(self):
        super().run()
        if not self.no_ep:
            python = self.get_finalized_command('build_scripts').executable or sys.executable
            for name, text in node_launchers(python):
                self.write_script(name, text)


class Develop(develop):
    """Also write the node launchers into ``script_dir`` (colcon build --symlink-install)."""

    def install_egg_scripts(self, dist):
        super().install_egg_scripts(dist)
        if dist is self.dist and not self.exclude_scripts:
            for name, text in node_launchers(os.path.normpath(sys.executable)):
                self.write_script(name, text)


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', sorted(glob('config/*.yaml'))
         + sorted(glob('config/*.json'))),
        ('share/' + package_name + '/launch', sorted(glob('launch/*.launch.py'))),
    ],
    python_requires='>=3.10',
    install_requires=[
        'setuptools',
        'numpy>=1.24',
        'scipy>=1.11',
        'osqp>=1.0',
        'pyyaml>=6',
        'matplotlib>=3.7',
        'tqdm>=4.60',
        'pymavlink>=2.4.40',
        'mcap>=1.1',
        'mcap-ros2-support>=0.5',
        'foxglove-sdk>=0.30,<0.31',
        'ros-jazzy-rclpy[fastrtps]',
        'ros-jazzy-common-interfaces',
    ],
    extras_require={
        'test': [
            'pytest>=7',
            'colcon-common-extensions',
            'rosbags>=0.10',
            'mavsdk>=4.1,<5',
            'flake8>=6',
            'flake8-quotes',
            'flake8-import-order',
            'flake8-builtins',
            'flake8-comprehensions',
            'flake8-docstrings',
            'websockets>=13',
            # bdist_wheel, for test_packaging's pip wheel --no-build-isolation
            'wheel',
        ],
    },
    zip_safe=True,
    maintainer='The infopath_ros authors',
    maintainer_email='infopath_ros@example.org',
    description='Informative paths for persistent sensing with teams of quadrotors (ROS 2).',
    license='Apache-2.0',
    # Only the CLI is a console script; the nodes are started by `infopath launch` (python -m)
    # and, after colcon build, by the launchers in lib/infopath_ros (docs/layout.md).
    entry_points={
        'console_scripts': [f'{name} = {entry}' for name, entry in CLI.items()],
    },
    cmdclass={'install_scripts': InstallScripts, 'develop': Develop},
)
