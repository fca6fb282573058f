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
The node executables: the one list that setup.py, the launcher and the tests read.

:data:`NODES` are the node executables: the
names ``ros2 run infopath_ros <exe>`` and the graph (``graph.build.build_graph``) use, each with
the ``module:function`` that runs it and the name of its node class in that module (what
``infopath launch --compose`` instantiates). setup.py installs a launcher for each node into
``lib/infopath_ros`` of a colcon install, beside ``infopath`` (docs/layout.md).

This file imports nothing: setup.py executes it alone (``runpy.run_path``), so building the
package needs none of its dependencies.
"""

#: Node executable -> (``module:function`` that runs it, name of its node class).
NODES = {
    'adaptation': ('infopath_ros.nodes.adaptation_node:main', 'AdaptationNode'),
    'path_controller': ('infopath_ros.nodes.path_controller_node:main', 'PathControllerNode'),
    'persistent': ('infopath_ros.nodes.persistent_node:main', 'PersistentNode'),
    'collision_arbiter': ('infopath_ros.nodes.collision_arbiter_node:main',
                          'CollisionArbiterNode'),
    'arbiter_agent': ('infopath_ros.nodes.arbiter_agent_node:main', 'ArbiterAgentNode'),
    'follower': ('infopath_ros.nodes.follower_node:main', 'FollowerNode'),
    'environment': ('infopath_ros.nodes.environment_node:main', 'EnvironmentNode'),
    'mocap': ('infopath_ros.nodes.mocap_node:main', 'MocapNode'),
    'clock': ('infopath_ros.nodes.clock_node:main', 'ClockNode'),
    'mission': ('infopath_ros.nodes.mission_node:main', 'MissionNode'),
    'markers': ('infopath_ros.nodes.markers_node:main', 'MarkersNode'),
    'mavlink_bridge': ('infopath_ros.nodes.mavlink_bridge_node:main', 'MavlinkBridgeNode'),
}


def node(executable):
    """
    Return ``(module, function, class name)`` of the node executable ``executable``.

    Raises LookupError naming the executable and the known ones if it is not in
    :data:`NODES`.
    """
    try:
        entry, cls = NODES[executable]
    except KeyError:
        raise LookupError(f'executable {executable!r} is not a node of infopath_ros '
                          f'(one of {", ".join(sorted(NODES))})') from None
    module, _, function = entry.partition(':')
    return module, function, cls
