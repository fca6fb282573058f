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

from setuptools import find_packages, setup

package_name = 'infopath_ros'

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
        ],
    },
    zip_safe=True,
    maintainer='The infopath_ros authors',
    maintainer_email='infopath_ros@example.org',
    description='Informative paths for persistent sensing with teams of quadrotors (ROS 2).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'infopath = infopath_ros.cli.main:main',
            'adaptation = infopath_ros.nodes.adaptation_node:main',
            'path_controller = infopath_ros.nodes.path_controller_node:main',
            'persistent = infopath_ros.nodes.persistent_node:main',
            'collision_arbiter = infopath_ros.nodes.collision_arbiter_node:main',
            'arbiter_agent = infopath_ros.nodes.arbiter_agent_node:main',
            'follower = infopath_ros.nodes.follower_node:main',
            'environment = infopath_ros.nodes.environment_node:main',
            'mocap = infopath_ros.nodes.mocap_node:main',
            'clock = infopath_ros.nodes.clock_node:main',
            'mission = infopath_ros.nodes.mission_node:main',
            'markers = infopath_ros.nodes.markers_node:main',
            'mavlink_bridge = infopath_ros.nodes.mavlink_bridge_node:main',
        ],
    },
)
