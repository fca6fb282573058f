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
Launch a scenario's graph on a full ROS 2 install (``ros2 launch infopath_ros ...``).

A thin mapping of the package's own graph description (``infopath_ros.graph.build.build_graph``)
onto ``launch_ros`` actions, so that ``infopath launch`` and ``ros2 launch`` start the same
nodes with the same parameters. Arguments: ``scenario`` (a YAML file), ``backend``
(``kinematic`` | ``sitl``), ``sim_time_rate`` (empty: system clock), ``duration``
(mission seconds, 0: until the end of path shaping), ``summary`` (JSON path),
``arbiter`` (``central`` | ``distributed``: an arbiter agent per robot, fixed paths).
The mission node's exit ends the launch.
"""

import time

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable
from launch.actions import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _graph(context):
    from infopath_ros.core.scenario import load_scenario
    from infopath_ros.graph import build as gp

    def arg(name):
        return LaunchConfiguration(name).perform(context)

    rate = arg('sim_time_rate')
    sc = load_scenario(arg('scenario'))
    specs = gp.build_graph(sc, gp.GraphOptions(
        backend=arg('backend'), sim_time_rate=float(rate) if rate else None,
        epoch_s=0.0 if rate else float(int((time.time() + 8.0) * 100)) / 100.0,
        duration_s=float(arg('duration')), summary_path=arg('summary'),
        arbiter=arg('arbiter')))
    return [Node(package='infopath_ros', executable=s.executable, name=s.name,
                 namespace=s.namespace or None, parameters=[s.parameters], output='screen',
                 on_exit=Shutdown() if s.ends_run else None)
            for s in specs]


def generate_launch_description():
    """Return the launch description."""
    return LaunchDescription([
        DeclareLaunchArgument('scenario', description='scenario YAML file'),
        DeclareLaunchArgument('backend', default_value='kinematic'),
        DeclareLaunchArgument('sim_time_rate', default_value=''),
        DeclareLaunchArgument('duration', default_value='0.0'),
        DeclareLaunchArgument('summary', default_value=''),
        DeclareLaunchArgument('arbiter', default_value='central'),
        SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST'),
        OpaqueFunction(function=_graph),
    ])
