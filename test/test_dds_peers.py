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
More processes than rmw_fastrtps's LOCALHOST range all discover each other with the profile.

The profile is the launcher's (``ros.dds_peers.discovery_env``); the processes are plain
rclpy participants, each with one publisher and one subscription on one topic
(``bench/bench_discovery.py``, which also measures the run without the profile), so the
test costs little more than starting them. The participants already running in the domain
count: a small run behind many of them gets ids past rmw_fastrtps's range too.
"""

import os
import xml.etree.ElementTree as ET

from _fixtures import bench_module
from infopath_ros.ros.dds_peers import (discovery_env, HEADROOM, loopback_peers_profile,
                                        metatraffic_unicast_port, participant_ids_in_use,
                                        PROFILES_ENV, RMW_LOCALHOST_PEERS)
import pytest
import rclpy

_NS = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}

#: How long the participants may take to discover each other [s]. Generous: starting
#: dozens of rclpy processes on a loaded 2-core machine is most of it (23 s measured here
#: on a shared host).
LIMIT_S = 420.0


def test_the_ports_are_the_rtps_default_mapping():
    # DDSI-RTPS 2.2 §9.6.1.1: 7400 + 250 d + 10 + 2 p.
    assert metatraffic_unicast_port(0, 0) == 7410
    assert metatraffic_unicast_port(52, 0) == 20410
    assert metatraffic_unicast_port(52, 33) == 20476
    with pytest.raises(ValueError, match='ROS_DOMAIN_ID.*233'):
        metatraffic_unicast_port(233, 0)
    with pytest.raises(ValueError, match='participant id.*120'):
        metatraffic_unicast_port(0, 120)


def test_the_profile_lists_loopback_at_every_participant_port():
    root = ET.fromstring(loopback_peers_profile(7, 40))
    part = root.find('p:participant', _NS)
    assert part.get('is_default_profile') == 'true'
    locs = part.findall('p:rtps/p:builtin/p:initialPeersList/p:locator/p:udpv4', _NS)
    assert [x.findtext('p:address', namespaces=_NS) for x in locs] == ['127.0.0.1'] * 40
    assert [int(x.findtext('p:port', namespaces=_NS)) for x in locs] == \
        [7400 + 250 * 7 + 10 + 2 * p for p in range(40)]
    # Only the peers: no transport, no multicast, nothing that leaves loopback.
    assert [e.tag.split('}')[1] for e in part.iter()] == \
        ['participant', 'rtps', 'builtin', 'initialPeersList'] + ['locator', 'udpv4',
                                                                  'address', 'port'] * 40
    with pytest.raises(ValueError, match='participants.*121'):
        loopback_peers_profile(0, 121)


def _udp_table(path, ports):
    """Write a /proc/net/udp-format table with sockets bound at ``ports``."""
    rows = [f'{i:4d}: 00000000:{p:04X} 00000000:0000 07 00000000:00000000 00:00000000 '
            f'00000000     0        0 {1000 + i} 2 0000000000000000 0'
            for i, p in enumerate(ports)]
    path.write_text('   sl  local_address rem_address   st tx_queue rx_queue tr tm->when '
                    'retrnsmt   uid  timeout inode ref pointer drops\n' + '\n'.join(rows) + '\n')
    return str(path)


def test_the_ids_in_use_are_read_from_the_socket_tables(tmp_path):
    d = 52
    meta = [metatraffic_unicast_port(d, p) for p in (0, 3, 119)]
    # Participant 3's user-unicast port (odd), another domain's and an unrelated port are
    # not participant ids of domain 52; a table that cannot be read counts as empty.
    other = [metatraffic_unicast_port(d, 3) + 1, metatraffic_unicast_port(d + 1, 5), 53]
    v4 = _udp_table(tmp_path / 'udp', meta[:2] + other)
    v6 = _udp_table(tmp_path / 'udp6', meta[2:])
    assert participant_ids_in_use(d, (v4, v6, str(tmp_path / 'missing'))) == {0, 3, 119}
    assert participant_ids_in_use(d + 1, (v4,)) == {5}
    with pytest.raises(ValueError, match='ROS_DOMAIN_ID'):
        participant_ids_in_use(233, (v4,))


def test_the_env_is_written_only_when_the_range_is_short(tmp_path):
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DOMAIN_ID': '52'}
    small = RMW_LOCALHOST_PEERS - HEADROOM
    assert discovery_env(small, str(tmp_path), environ=env, in_use=()) == ({}, None)
    assert discovery_env(44, str(tmp_path), environ=dict(
        env, ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')) == ({}, None)
    assert not os.listdir(tmp_path)
    out, note = discovery_env(44, str(tmp_path), environ=env, in_use=())
    path = out[PROFILES_ENV]
    assert os.path.dirname(path) == str(tmp_path) and '0 to 59' in note
    assert 'already running' not in note
    with open(path) as f:
        assert f.read() == loopback_peers_profile(52, 44 + HEADROOM)
    # A profile of the user's own is left alone, and the note says what that risks.
    out, note = discovery_env(44, str(tmp_path), environ=dict(env, **{PROFILES_ENV: '/x'}),
                              in_use=())
    assert out == {} and '/x' in note and 'may not discover' in note
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID.*'x'"):
        discovery_env(44, str(tmp_path), environ=dict(env, ROS_DOMAIN_ID='x'))
    with pytest.raises(ValueError, match='121 processes'):
        discovery_env(121, str(tmp_path), environ=env, in_use=())


def test_the_participants_already_running_count(tmp_path):
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DOMAIN_ID': '52'}
    # 20 participants running: a 15-process run takes ids 20 to 34, past the rmw's 31.
    out, note = discovery_env(15, str(tmp_path), environ=env, in_use=range(20))
    assert '20 participants of domain 52 already running' in note and '0 to 50' in note
    with open(out[PROFILES_ENV]) as f:
        assert f.read() == loopback_peers_profile(52, 34 + 1 + HEADROOM)
    # The run fills the free ids first: 0 to 4 in use, 10 processes take 5 to 14.
    assert discovery_env(10, str(tmp_path), environ=env, in_use=range(5)) == ({}, None)
    free = [1, 2, 4]
    out, note = discovery_env(3, str(tmp_path), environ=env,
                              in_use=set(range(40)) - set(free))
    assert '0 to 55' in note            # the highest id in use (39), not the run's (4)
    # One participant at a high id: the run must reach it too.
    out, note = discovery_env(2, str(tmp_path), environ=env, in_use={90})
    assert '0 to 106' in note
    with pytest.raises(ValueError, match='30 processes.*100 of them in use in domain 52'):
        discovery_env(30, str(tmp_path), environ=env, in_use=range(100))


@pytest.fixture
def running_participants():
    """Start ``n`` idle participants in this process (rclpy contexts); return their ids."""
    running = []

    def start(n):
        for i in range(n):
            c = rclpy.Context()
            rclpy.init(context=c)
            # Kept: the participant lives as long as a node of its context does.
            running.append((c, rclpy.create_node(f'already_running_{i}', context=c)))
        return participant_ids_in_use(int(os.environ['ROS_DOMAIN_ID']))
    yield start
    for c, node in running:
        node.destroy_node()
        rclpy.try_shutdown(context=c)


def test_more_processes_than_the_rmw_range_all_discover_each_other(tmp_path):
    n = RMW_LOCALHOST_PEERS + 6
    res = bench_module('bench_discovery').discover(n, str(tmp_path), profile=True,
                                                   limit_s=LIMIT_S)
    short = {i: c for i, c in enumerate(res['counts']) if c != n}
    assert res['all_matched'] and not short, (
        f'{len(short)} of {n} participants did not match all {n} subscriptions within '
        f'{LIMIT_S:.0f} s (participant: matched): {short}; the end of the output of one: '
        f'{res["outputs"][next(iter(short))][-600:]!r}')


def test_a_small_run_behind_many_running_participants_discovers_itself(
        tmp_path, running_participants):
    # 28 participants already running: 8 more take ids 28 to 35, and without the profile
    # the four past 31 never discover each other (a CI run's ch. 7 launch stalled so).
    ids = running_participants(28)
    assert len(ids) >= 28, ids
    n = 8
    res = bench_module('bench_discovery').discover(n, str(tmp_path), profile=True,
                                                   limit_s=120.0)
    short = {i: c for i, c in enumerate(res['counts']) if c != n}
    assert res['all_matched'] and not short, (
        f'{len(short)} of {n} participants behind {len(ids)} running ones did not match '
        f'all {n} within 120 s: {short}')
