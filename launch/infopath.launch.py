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

A thin mapping of ``infopath launch``'s own plan (``infopath_ros.graph.launch.plan``: the
graph of ``infopath_ros.graph.build.build_graph`` and, with ``backend:=mavlink``, the
simulated PX4 vehicles and their MAVLink bridges) onto ``launch_ros`` actions, so that
``infopath launch`` and ``ros2 launch`` start the same nodes with the same parameters and
the same vehicles. Arguments: ``scenario`` (a YAML file), ``backend`` (``kinematic`` |
``mavlink``; ``sitl``, its former name, is accepted), ``sim_time_rate`` (empty: system
clock), ``duration`` (mission seconds, 0: until the end of path shaping), ``out`` (the run
directory: params files, ``summary.json``; empty: a new temporary one), ``arbiter``
(``central`` | ``distributed``: an arbiter agent per robot, fixed paths). The mission
node's exit ends the launch. A graph whose processes could take participant ids past 31
(more than 16 processes, as ch. 5 with one per node, or fewer behind participants already
running in the domain) gets the loopback discovery peers profile that ``infopath launch`` writes
(:func:`infopath_ros.ros.dds_peers.discovery_env`), set for every process it starts.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction
from launch.actions import LogInfo, SetEnvironmentVariable, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def launcher_argv(arg):
    """Return the ``infopath launch`` arguments of the launch arguments (``arg(name)``)."""
    argv = [arg('scenario'), '--backend', arg('backend'), '--arbiter', arg('arbiter'),
            '--duration', arg('duration')]
    if arg('sim_time_rate'):
        argv += ['--sim-time', arg('sim_time_rate')]
    if arg('out'):
        argv += ['--out', arg('out')]
    return argv


def _graph(context):
    import os
    import tempfile

    from infopath_ros.graph import launch as ln
    from infopath_ros.ros.dds_peers import discovery_env

    args = ln.build_parser().parse_args(
        launcher_argv(lambda name: LaunchConfiguration(name).perform(context)))
    run_dir = args.out or tempfile.mkdtemp(prefix='infopath_launch_')
    _, specs, files, extra = ln.plan(args, run_dir)
    # One process per node here, on LOCALHOST (set below for every process): rmw_fastrtps
    # alone lets only 32 participants of a computer discover each other.
    env, note = discovery_env(len(specs) + len(extra), run_dir,
                              environ=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST'))
    setup = [SetEnvironmentVariable(k, v) for k, v in env.items()]
    if note:
        setup.append(LogInfo(msg=note))
    nodes = [Node(package='infopath_ros', executable=s.executable, name=s.name,
                  namespace=s.namespace or None, parameters=[files[s.fqn]], output='screen',
                  on_exit=Shutdown() if s.ends_run else None)
             for s in specs]
    hooks = [ExecuteProcess(cmd=p.argv, name=p.name.replace('/', '_'),
                            additional_env=p.env or None, output='screen')
             for p in extra]
    return setup + nodes + hooks


def generate_launch_description():
    """Return the launch description."""
    return LaunchDescription([
        DeclareLaunchArgument('scenario', description='scenario YAML file'),
        DeclareLaunchArgument('backend', default_value='kinematic'),
        DeclareLaunchArgument('sim_time_rate', default_value=''),
        DeclareLaunchArgument('duration', default_value='0.0'),
        DeclareLaunchArgument('out', default_value=''),
        DeclareLaunchArgument('arbiter', default_value='central'),
        SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST'),
        OpaqueFunction(function=_graph),
    ])
