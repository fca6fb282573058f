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
test costs little more than starting them.
"""

import os
import xml.etree.ElementTree as ET

from _fixtures import bench_module
from infopath_ros.ros.dds_peers import (discovery_env, HEADROOM, loopback_peers_profile,
                                        metatraffic_unicast_port, PROFILES_ENV,
                                        RMW_LOCALHOST_PEERS)
import pytest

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


def test_the_env_is_written_only_when_the_range_is_short(tmp_path):
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DOMAIN_ID': '52'}
    small = RMW_LOCALHOST_PEERS - HEADROOM
    assert discovery_env(small, str(tmp_path), environ=env) == ({}, None)
    assert discovery_env(44, str(tmp_path), environ=dict(
        env, ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')) == ({}, None)
    assert not os.listdir(tmp_path)
    out, note = discovery_env(44, str(tmp_path), environ=env)
    path = out[PROFILES_ENV]
    assert os.path.dirname(path) == str(tmp_path) and '0 to 59' in note
    with open(path) as f:
        assert f.read() == loopback_peers_profile(52, 44 + HEADROOM)
    # A profile of the user's own is left alone, and the note says what that risks.
    out, note = discovery_env(44, str(tmp_path), environ=dict(env, **{PROFILES_ENV: '/x'}))
    assert out == {} and '/x' in note and 'may not discover' in note
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID.*'x'"):
        discovery_env(44, str(tmp_path), environ=dict(env, ROS_DOMAIN_ID='x'))
    with pytest.raises(ValueError, match='121 processes'):
        discovery_env(121, str(tmp_path), environ=env)


def test_more_processes_than_the_rmw_range_all_discover_each_other(tmp_path):
    n = RMW_LOCALHOST_PEERS + 6
    res = bench_module('bench_discovery').discover(n, str(tmp_path), profile=True,
                                                   limit_s=LIMIT_S)
    short = {i: c for i, c in enumerate(res['counts']) if c != n}
    assert res['all_matched'] and not short, (
        f'{len(short)} of {n} participants did not match all {n} subscriptions within '
        f'{LIMIT_S:.0f} s (participant: matched): {short}; the end of the output of one: '
        f'{res["outputs"][next(iter(short))][-600:]!r}')
