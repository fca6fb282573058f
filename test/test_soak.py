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

"""The soak script's bookkeeping: stalls apart from pauses, node groups from command lines."""

import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, 'bench'))

import soak  # noqa: E402


def test_a_stall_counts_only_when_no_pause_explains_it():
    # (wall time, mission step): steps 10 and 30 sit still for 70 s each.
    steps = [(0, 10), (10, 10), (70, 10), (80, 20), (90, 30), (160, 30), (170, 40)]
    assert soak.stalls(steps, pauses=[], stall_s=60) == [(0, 70), (90, 70)]
    # A pause inside the second stretch explains it; with 75 s neither is a stall.
    assert soak.stalls(steps, pauses=[(100, 103)], stall_s=60) == [(0, 70)]
    assert soak.stalls(steps, pauses=[], stall_s=75) == []


def test_groups_are_read_from_the_launchers_command_lines():
    params = '/run/params'
    robot = ('python -m infopath_ros.graph.group follower:follower:/robot3:/run/params/'
             'robot3.follower.yaml adaptation:adaptation:/robot3:/run/params/x.yaml')
    team = 'python -m infopath_ros.graph.group mission:mission::/run/params/mission.yaml'
    assert soak._group_of(robot, params) == 'robot3'
    assert soak._group_of(team, params) == 'team'
    assert soak._group_of('python -m something else', params) is None
    # One process per node (--arbiter distributed): the node's params file names it.
    node = ('python -m infopath_ros.nodes.arbiter_agent_node --ros-args --params-file '
            '/run/params/robot2.arbiter_agent.yaml -r __node:=arbiter_agent')
    assert soak._group_of(node, params) == 'robot2.arbiter_agent'
    assert soak._group_of(node.replace('robot2.arbiter_agent', 'mission'), params) == 'mission'
