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

"""``bench/graph_picture.py``: the README's picture of the graph, from a connection graph."""

from _fixtures import bench_module

GRAPH = {
    'published': {'/robot1/waypoints': ['/robot1/path_controller'],
                  '/robot1/speed_profile': ['/robot1/persistent'],
                  '/rosout': ['/mission', '/robot1/persistent'],
                  '/robot1/progress': ['/robot1/follower']},
    'subscribed': {'/robot1/waypoints': ['/robot1/persistent', '/mission',
                                         '/robot1/path_controller'],
                   '/robot1/speed_profile': ['/robot1/follower'],
                   '/rosout': ['/mission'],
                   '/robot1/progress': ['/mission']},
    'services': {},
}


def test_one_arrow_per_publisher_topic_and_reader():
    mod = bench_module('graph_picture')
    assert mod.edges_of(GRAPH) == [
        ('/robot1/follower', '/robot1/progress', '/mission'),
        ('/robot1/path_controller', '/robot1/waypoints', '/mission'),
        ('/robot1/path_controller', '/robot1/waypoints', '/robot1/persistent'),
        ('/robot1/persistent', '/robot1/speed_profile', '/robot1/follower')]


def test_robots_are_columns_ordered_by_the_data_flow_and_the_team_is_last(tmp_path):
    mod = bench_module('graph_picture')
    pos = mod.layout(['/mission', '/robot2/follower', '/robot1/persistent',
                      '/robot1/follower', '/environment'])
    assert pos['/robot1/follower'][0] == pos['/robot1/persistent'][0] < \
        pos['/robot2/follower'][0] < pos['/mission'][0] == pos['/environment'][0]
    assert pos['/robot1/follower'][1] > pos['/robot1/persistent'][1]   # follower on top
    assert pos['/environment'][1] > pos['/mission'][1]
    out = tmp_path / 'g.png'
    assert mod.draw(GRAPH, str(out), title='t') == 4
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
