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

"""The stall report (``nodes.stall``) from plain data: names, causes, order, silence."""

from infopath_ros.nodes.stall import stall_report, topics_of


def test_a_wait_resolves_in_the_nodes_namespace_then_its_parent():
    assert topics_of('speed_profile', '/robot7/follower') == [
        '/robot7/speed_profile', '/speed_profile']
    assert topics_of('robot7/vehicle/pose', '/environment') == ['/robot7/vehicle/pose']
    # A robot's node reaches another robot through its parent namespace.
    assert topics_of('robot2/estimate', '/teamA/robot1/adaptation') == [
        '/teamA/robot1/robot2/estimate', '/teamA/robot2/estimate']
    assert topics_of('robot2/waypoints (step 5)', '/collision_arbiter') == [
        '/robot2/waypoints']
    assert topics_of('/robot3/follower', '/clock') == ['/robot3/follower']


# The graph of the ch. 5 failure in small: robot 2's follower never matched the profile
# its persistent node publishes, the environment waits for robot 2's pose, robot 3's
# persistent node never came up.
GRAPH = {
    '/robot2/speed_profile': ['/robot2/persistent'],
    '/robot2/vehicle/pose': ['/robot2/follower'],
    '/robot3/speed_profile': [],
    '/robot1/grant': ['/collision_arbiter'],
}
STATUSES = {
    '/robot1/follower': {'waiting_step': '1', 'waiting_for': 'grant', 'waiting_s': '40.2'},
    '/robot2/follower': {'waiting_step': '0', 'waiting_for': 'speed_profile',
                         'waiting_s': '41.0', 'unmatched_inputs': '/robot2/speed_profile'},
    '/robot3/follower': {'waiting_step': '0', 'waiting_for': 'speed_profile',
                         'waiting_s': '41.5'},
    '/environment': {'waiting_step': '1', 'waiting_for': 'robot2/vehicle/pose',
                     'waiting_s': '39.9'},
    '/robot2/adaptation': {'waiting_step': '1', 'waiting_for': 'adaptation_b, b'},
    '/robot1/path_controller': {'inputs_matched': 'true'},
}
EXPECTED = sorted(STATUSES) + ['/robot3/persistent', '/mission']


def _report(**kw):
    return stall_report(step=1, held_s=61.3, timeout_s=60.0, statuses=STATUSES,
                        expected=EXPECTED, publishers=GRAPH.get,
                        heard=set(STATUSES) | {'/mission'}, **kw)


def test_the_report_names_every_wait_furthest_behind_first_with_its_publishers():
    rep = _report()
    assert [w['node'] for w in rep['waiting']] == [
        '/robot2/follower', '/robot3/follower', '/environment', '/robot1/follower',
        '/robot2/adaptation']
    by = {w['node']: w for w in rep['waiting']}
    (i,) = by['/robot2/follower']['inputs']
    assert i == {'name': 'speed_profile', 'topic': '/robot2/speed_profile',
                 'publishers': ['/robot2/persistent'], 'matched': False}
    (i,) = by['/environment']['inputs']
    assert i['topic'] == '/robot2/vehicle/pose' and i['matched']
    assert by['/robot3/follower']['waited_s'] == 41.5 and by['/robot2/follower']['step'] == 0
    # A name the graph does not know as a topic is kept as it is, not guessed.
    assert [(i['name'], i['topic']) for i in by['/robot2/adaptation']['inputs']] == [
        ('adaptation_b', None), ('b', None)]
    assert '/robot1/path_controller' not in by


def test_the_report_names_the_causes_and_the_silent_nodes():
    rep = _report()
    assert rep['unpublished'] == {'/robot3/speed_profile': ['/robot3/follower']}
    assert rep['unmatched'] == {'/robot2/speed_profile': ['/robot2/follower']}
    assert rep['silent'] == ['/robot3/persistent']
    text = '\n'.join(rep['lines'])
    assert rep['lines'][0].startswith("the graph stopped making progress: the mission's step "
                                      '1 has been held for 61.3 s (stall timeout 60 s)')
    assert ('/robot2/follower at step 0 for 41.0 s: speed_profile (/robot2/speed_profile: '
            'published by /robot2/persistent; this node matched none of them)') in text
    assert ('never arrived, no publisher in the graph: /robot3/speed_profile (waited for by '
            '/robot3/follower)') in text
    assert ('never arrived, published but its reader matched no publisher (discovery): '
            '/robot2/speed_profile (waited for by /robot2/follower)') in text
    assert text.splitlines()[-1].endswith('not discovered): /robot3/persistent')


def test_the_report_at_the_end_of_the_duration_says_so():
    rep = _report(at_duration_end=True)
    assert rep['at_duration_end'] and 'reached its duration' in rep['lines'][0]


def test_a_report_without_waits_says_so():
    rep = stall_report(step=0, held_s=5.0, timeout_s=5.0, statuses={'/a': {}},
                       expected=['/a'], publishers=GRAPH.get)
    assert rep['waiting'] == [] and rep['silent'] == []
    assert rep['lines'][1] == 'no node reports waiting for an input'
