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
The ROS 2 nodes of the package: thin adapters over ``infopath_ros.core``.

Each module ``<thing>_node.py`` holds one node class and a ``main()``; the executables are
listed in :mod:`infopath_ros.nodes.registry` (what setup.py installs, what the launcher
starts). Beside them: ``compose`` (a registry node's class and constructor arguments, for
the processes that build nodes themselves), ``basis`` (the basis parameters the estimator
nodes declare), ``checkpoints`` (the mission's state files), ``tracking`` (its
tracking-error tally) and ``sitl_truth`` (the sitl process of ``--backend mavlink``: the
simulated vehicles' child process and the node that publishes their true poses; started
by the sitl hook, it has no node class to compose and is not a registry executable).
Importing this package does not import rclpy; the node modules do.
"""

if __import__('sys').argv[:1] == ['-m']:
    # Imported as the package of a ``python -m infopath_ros.nodes.<x>`` target (argv[0] is
    # '-m' until the target runs): SIGINT/SIGTERM stop the process from here on, also while
    # the node module still imports (infopath_ros.ros.signals; light, no rclpy).
    from ..ros.signals import stop_process_on_signals

    stop_process_on_signals()
