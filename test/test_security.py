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
What the launcher refuses or warns about on the network (``infopath_ros.ros.netcheck``).

The interface addresses are injected: no test opens DDS on any interface but loopback
(the launcher tests stop at a refused option before any node starts).
"""

import ipaddress
import os
import socket
import struct

from infopath_ros.graph import launch as ln
from infopath_ros.graph.sitl import launch_sitl_hook
from infopath_ros.mavlink.link import parse_connection_string
from infopath_ros.ros import netcheck as nc
import pytest
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIO = os.path.join(ROOT, 'config', 'ch4_6_1_wn_case1.yaml')


def _ifs(*pairs):
    return [(name, ipaddress.ip_address(a)) for name, a in pairs]


PRIVATE_HOST = _ifs(('lo', '127.0.0.1'), ('eth0', '192.168.1.5'), ('wg0', '10.8.0.2'),
                    ('tailscale0', '100.101.2.3'), ('usb0', '169.254.7.1'),
                    ('docker0', '172.17.0.1'), ('eth0', 'fd00::2'), ('eth0', '2001:db8::7'),
                    ('eth0', 'fe80::1'))


@pytest.mark.parametrize('address, kind', [
    ('10.1.2.3', 'private'), ('172.16.0.1', 'private'), ('172.31.255.254', 'private'),
    ('172.32.0.1', 'public'), ('192.168.200.1', 'private'), ('100.64.0.1', 'private'),
    ('100.127.255.254', 'private'), ('100.128.0.1', 'public'), ('169.254.3.4', 'private'),
    ('127.0.0.2', 'loopback'), ('localhost', 'loopback'), ('::1', 'loopback'),
    ('fd12:3456::1', 'private'), ('fe80::1%eth0', 'private'), ('[fd00::2]', 'private'),
    ('::ffff:10.0.0.1', 'private'), ('::ffff:8.8.8.8', 'public'), ('2001:db8::1', 'public'),
    ('8.8.8.8', 'public'), ('192.0.2.2', 'public'), ('0.0.0.0', 'any'), ('::', 'any')])
def test_address_classes(address, kind):
    """RFC 1918, RFC 6598 (CGNAT), link-local and RFC 4193 are private; loopback is not."""
    assert nc.address_class(address) == kind


def test_a_host_name_is_not_an_address():
    with pytest.raises(ValueError, match="'robot1' is not an IP address"):
        nc.address_class('robot1')


def _nlmsg(kind, body):
    return struct.pack('=LHHLL', 16 + len(body), kind, 2, 1, 0) + body


def _attr(kind, data):
    raw = struct.pack('=HH', 4 + len(data), kind) + data
    return raw + b'\0' * (-len(raw) % 4)


def test_the_netlink_dump_is_parsed_with_labels_local_addresses_and_the_end():
    """IFA_LOCAL wins over IFA_ADDRESS (the peer of a point-to-point link); no label: index."""
    v4 = _nlmsg(20, struct.pack('=BBBBL', socket.AF_INET, 24, 0, 0, 4)
                + _attr(1, bytes([10, 0, 0, 1])) + _attr(2, bytes([203, 0, 113, 7]))
                + _attr(3, b'ppp0\0'))
    v6 = _nlmsg(20, struct.pack('=BBBBL', socket.AF_INET6, 64, 0, 0, 9)
                + _attr(1, ipaddress.ip_address('fd00::2').packed))
    other = _nlmsg(16, b'\0' * 16)         # not an address message: skipped
    got, done = nc.parse_addr_dump(v4 + v6 + other)
    assert got == [('ppp0', ipaddress.ip_address('203.0.113.7')),
                   (9, ipaddress.ip_address('fd00::2'))] and not done
    got, done = nc.parse_addr_dump(v4 + _nlmsg(3, b'\0' * 4))
    assert len(got) == 1 and done
    with pytest.raises(OSError, match='RTM_GETADDR'):
        nc.parse_addr_dump(_nlmsg(2, struct.pack('=l', -1) + b'\0' * 16))


def test_this_computers_interfaces_include_loopback():
    got = nc.interface_addresses()
    assert ('lo', ipaddress.ip_address('127.0.0.1')) in got
    assert all(isinstance(name, str) for name, _ in got)


def test_private_interfaces_and_ipv6_pass_subnet_discovery():
    """Every private kind passes; a global IPv6 address carries no DDS (UDPv4 only)."""
    for rng in ('subnet', 'system_default'):
        assert nc.launch_findings(discovery_range=rng, addresses=PRIVATE_HOST) == ([], [])


@pytest.mark.parametrize('rng', ['subnet', 'system_default'])
def test_a_public_interface_refuses_subnet_discovery_naming_it(rng):
    refusals, warnings = nc.launch_findings(
        discovery_range=rng, addresses=PRIVATE_HOST + _ifs(('eth1', '203.0.113.7')))
    assert len(refusals) == 1 and not warnings
    assert refusals[0].startswith(f'--discovery-range {rng}: interface eth1 has the public '
                                  'address 203.0.113.7')
    assert 'docs/security.md' in refusals[0]


def test_localhost_and_off_do_not_look_at_the_interfaces(monkeypatch):
    def boom():
        raise AssertionError('interfaces read')

    monkeypatch.setattr(nc, 'interface_addresses', boom)
    for rng in ('localhost', 'off'):
        assert nc.launch_findings(discovery_range=rng) == ([], [])


def test_unreadable_interfaces_are_a_warning(monkeypatch):
    def fail():
        raise OSError(97, 'Address family not supported by protocol')

    monkeypatch.setattr(nc, 'interface_addresses', fail)
    refusals, warnings = nc.launch_findings(discovery_range='subnet')
    assert not refusals and len(warnings) == 1
    assert 'cannot list the network interfaces' in warnings[0]


def test_static_peers_public_ones_are_refused_names_resolved():
    names = {'robot2': '192.168.0.12', 'ground': '203.0.113.9'}
    peers = nc.static_peers(' 10.0.0.1;robot2;;198.51.100.4;ground;nowhere; ')
    assert peers == ['10.0.0.1', 'robot2', '198.51.100.4', 'ground', 'nowhere']
    for rng in ('localhost', 'subnet'):
        refusals, warnings = nc.launch_findings(discovery_range=rng, peers=peers,
                                                addresses=PRIVATE_HOST, resolve=names.get)
        assert not warnings and len(refusals) == 2, refusals
        assert refusals[0].startswith('ROS_STATIC_PEERS: peer 198.51.100.4 is a public')
        assert refusals[1].startswith('ROS_STATIC_PEERS: peer ground (203.0.113.9) is a public')
    # rmw_fastrtps contacts the peers only with LOCALHOST and SUBNET.
    for rng in ('off', 'system_default'):
        assert nc.launch_findings(discovery_range=rng, peers=peers, addresses=PRIVATE_HOST,
                                  resolve=names.get) == ([], [])


@pytest.mark.parametrize('host, said', [('0.0.0.0', 'every interface'),
                                        ('192.168.1.5', 'a private address'),
                                        ('198.51.100.1', 'a public address'),
                                        ('viewer.lan', 'a host name, not loopback')])
def test_a_view_host_off_loopback_is_a_warning(host, said):
    refusals, warnings = nc.launch_findings(discovery_range='localhost', view_host=host)
    assert not refusals and len(warnings) == 1
    assert warnings[0].startswith(f'--view-host {host}: {said}, and the view has no '
                                  'authentication')


@pytest.mark.parametrize('host', ['127.0.0.1', '::1', 'localhost'])
def test_a_loopback_view_host_passes(host):
    assert nc.launch_findings(discovery_range='localhost', view_host=host) == ([], [])


@pytest.mark.parametrize('url, signed, said', [
    ('udpin:127.0.0.1:14540', False, None), ('udpout:127.0.0.1:14580', False, None),
    ('serial:/dev/ttyAMA0:921600', False, None), ('udpin:0.0.0.0:14540', True, None),
    ('udp://:14540', False, 'MAVLink udpin on every interface without signing'),
    ('udpout:192.168.1.20:14550', False, 'MAVLink udpout on 192.168.1.20 (private) without '
                                         'signing')])
def test_mavlink_endpoints_off_loopback_without_signing_are_a_warning(url, signed, said):
    spec = parse_connection_string(url)
    got = nc.mavlink_warning(spec.kind, spec.host, signed)
    assert (got is None) if said is None else got.startswith(said)


def test_the_launchers_sitl_bridges_listen_on_loopback(tmp_path):
    """Why the launcher need not check MAVLink: every bridge it starts is on 127.0.0.1."""
    args = ln.build_parser().parse_args([SCENARIO, '--backend', 'mavlink', '--sim-time',
                                         '0.1'])
    _, specs = ln.scenario_and_specs(args, str(tmp_path))
    urls = []
    for p in launch_sitl_hook(args, specs, str(tmp_path)):
        with open(p.argv[p.argv.index('--params-file') + 1]) as f:
            params = next(iter(yaml.safe_load(f).values()))['ros__parameters']
        urls += [params['url']] if 'url' in params else []
    assert len(urls) == 2
    for url in urls:
        spec = parse_connection_string(url)
        assert spec.host == '127.0.0.1'
        assert nc.mavlink_warning(spec.kind, spec.host, False) is None


@pytest.fixture
def public_eth0(monkeypatch):
    """Make this computer one with a public address (the nodes' discovery stays local)."""
    monkeypatch.setattr(nc, 'interface_addresses',
                        lambda: _ifs(('lo', '127.0.0.1'), ('eth0', '203.0.113.7')))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.delenv('ROS_STATIC_PEERS', raising=False)


def test_the_launcher_refuses_before_anything_starts(public_eth0, monkeypatch, tmp_path,
                                                     capfd):
    out = tmp_path / 'run'
    # --fast --duration: were the check to let the run through, it would stop when the
    # scenario is loaded, before a node starts (and after the run directory is made).
    guard = ['--fast', '--duration', '5', '--out', str(out)]
    assert ln.main([SCENARIO, '--discovery-range', 'subnet', *guard]) == 1
    err = capfd.readouterr().err
    assert ('infopath launch: --discovery-range subnet: interface eth0 has the public '
            'address 203.0.113.7') in err and err.rstrip().endswith('; or --allow-public-network')
    assert not out.exists()            # refused before the run directory, the params, DDS
    monkeypatch.setenv('ROS_STATIC_PEERS', '10.0.0.11;203.0.113.8')
    assert ln.main([SCENARIO, *guard]) == 1
    err = capfd.readouterr().err
    assert 'infopath launch: ROS_STATIC_PEERS: peer 203.0.113.8 is a public address' in err
    assert '10.0.0.11' not in err and not out.exists()


def test_the_launcher_warns_with_allow_public_network_and_about_the_view(public_eth0, tmp_path,
                                                                         capfd):
    # --fast with --duration is refused when the scenario is loaded: the run stops there,
    # after the network check and before a node starts.
    code = ln.main([SCENARIO, '--discovery-range', 'subnet', '--allow-public-network',
                    '--view', '--view-host', '0.0.0.0', '--fast', '--duration', '5',
                    '--out', str(tmp_path / 'run')])
    err = capfd.readouterr().err
    assert code == 1 and '--fast: cannot be combined' in err
    assert ('infopath launch: warning: --discovery-range subnet: interface eth0 has the '
            'public address 203.0.113.7') in err
    assert 'infopath launch: warning: --view-host 0.0.0.0: every interface' in err
