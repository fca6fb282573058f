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
Which networks a run would be exposed on, and what the launcher refuses or warns about.

Nothing on DDS is authenticated (the Fast DDS of the PyPI wheels has no security plugins:
docs/security.md), so a node accepts a setpoint or a path from anyone who reaches it.
The launcher (:func:`launch_findings`) therefore decides, before anything starts:

* **refuse** (exit 1, unless ``--allow-public-network``): ``--discovery-range subnet`` or
  ``system_default`` (Fast DDS's default: discovery by multicast and the nodes' data on
  every interface) on a computer with a *public* IPv4 address on any interface, and a
  ``ROS_STATIC_PEERS`` peer with a public address (with ``localhost`` and ``subnet``, the
  ranges whose peers rmw_fastrtps contacts). Such a run would take commands from that
  network, which is not a mistake to be warned about and then made; the option exists
  for a network the user knows to be closed (a firewalled lab LAN with public addresses).
* **warn**: ``--view`` on a ``--view-host`` that is not loopback. The view has no
  authentication either, but it only reads: its server offers no client publishing,
  services or parameters (``view.py``: ConnectionGraph and Time capabilities), so what it
  exposes is what the graph says, not control of the vehicles.
* **warn** (:func:`mavlink_warning`, for the bridge's ``url``): a UDP MAVLink endpoint
  that is not loopback, without signing. Not checked by the launcher: the bridges it
  starts (``--backend mavlink``) always listen on 127.0.0.1.

Private (:data:`PRIVATE_NETWORKS`): RFC 1918 (10/8, 172.16/12, 192.168/16), RFC 6598
shared address space 100.64/10 (carrier-grade NAT, and the addresses of VPN meshes such as
Tailscale), RFC 3927 link-local 169.254/16, and for IPv6 RFC 4193 unique local fc00::/7
and link-local fe80::/10. Loopback (127/8, ::1) is neither private nor public. Everything
else is public, including the documentation ranges (192.0.2/24, ...). Only IPv4
interface addresses count for DDS: Fast DDS's built-in transports are UDPv4 and shared
memory, so an IPv6 address carries no DDS traffic.

The interfaces are read from the kernel over rtnetlink (``RTM_GETADDR``, the request
behind ``ip addr``) with the standard library only; every address counts, of an
interface up or down (one brought up later would carry the run's traffic).
"""

import ipaddress
import os
import socket
import struct

__all__ = ['PRIVATE_NETWORKS', 'address_class', 'interface_addresses', 'launch_findings',
           'mavlink_warning', 'parse_addr_dump', 'static_peers']

#: Networks counted as private (see the module docstring for the RFCs).
PRIVATE_NETWORKS = tuple(ipaddress.ip_network(n) for n in (
    '10.0.0.0/8', '172.16.0.0/12', '192.168.0.0/16', '100.64.0.0/10', '169.254.0.0/16',
    'fc00::/7', 'fe80::/10'))

# rtnetlink (linux/netlink.h, linux/rtnetlink.h, linux/if_addr.h).
_NLMSG_ERROR, _NLMSG_DONE, _RTM_NEWADDR, _RTM_GETADDR = 2, 3, 20, 22
_NLM_F_REQUEST, _NLM_F_DUMP = 0x1, 0x300
_IFA_ADDRESS, _IFA_LOCAL, _IFA_LABEL = 1, 2, 3
_NLMSGHDR = struct.Struct('=LHHLL')     # length, type, flags, seq, pid
_IFADDRMSG = struct.Struct('=BBBBL')    # family, prefixlen, flags, scope, index
_RTATTR = struct.Struct('=HH')          # length, type


def address_class(address):
    """
    Classify an address.

    Parameters
    ----------
    address : str or ipaddress.IPv4Address or ipaddress.IPv6Address
        An IP address (an IPv6 zone ``%eth0`` is dropped); ``'localhost'`` is loopback.

    Returns
    -------
    {'loopback', 'private', 'public', 'any'}
        ``'any'``: the unspecified address (0.0.0.0, ::), every interface.

    Raises
    ------
    ValueError
        ``address`` is not an IP address (the message quotes it).

    """
    if isinstance(address, str):
        if address.strip().lower() == 'localhost':
            return 'loopback'
        try:
            address = ipaddress.ip_address(address.strip().strip('[]').split('%')[0])
        except ValueError:
            raise ValueError(f'{address!r} is not an IP address') from None
    if address.version == 6 and address.ipv4_mapped is not None:
        address = address.ipv4_mapped
    if address.is_unspecified:
        return 'any'
    if address.is_loopback:
        return 'loopback'
    if any(address in n for n in PRIVATE_NETWORKS if n.version == address.version):
        return 'private'
    return 'public'


def parse_addr_dump(data):
    """
    Parse one ``recv`` of an rtnetlink ``RTM_GETADDR`` dump.

    Parameters
    ----------
    data : bytes
        Netlink messages, as the kernel sends them.

    Returns
    -------
    addresses : list of (str or int, ipaddress address)
        Per ``RTM_NEWADDR``: its interface (the ``IFA_LABEL``, else the interface index)
        and its address (``IFA_LOCAL``, else ``IFA_ADDRESS``: on a point-to-point link
        ``IFA_ADDRESS`` is the other end).
    done : bool
        The dump ended (``NLMSG_DONE``).

    Raises
    ------
    OSError
        The kernel answered with an error.

    """
    out, offset = [], 0
    while offset + _NLMSGHDR.size <= len(data):
        length, kind, _, _, _ = _NLMSGHDR.unpack_from(data, offset)
        if length < _NLMSGHDR.size or offset + length > len(data):
            break
        if kind == _NLMSG_DONE:
            return out, True
        if kind == _NLMSG_ERROR:
            errno = -struct.unpack_from('=l', data, offset + _NLMSGHDR.size)[0]
            raise OSError(errno, f'rtnetlink RTM_GETADDR: {os.strerror(errno)}')
        if kind == _RTM_NEWADDR:
            family, _, _, _, index = _IFADDRMSG.unpack_from(data, offset + _NLMSGHDR.size)
            attrs, pos = {}, offset + _NLMSGHDR.size + _IFADDRMSG.size
            while pos + _RTATTR.size <= offset + length:
                a_len, a_type = _RTATTR.unpack_from(data, pos)
                if a_len < _RTATTR.size:
                    break
                attrs[a_type] = data[pos + _RTATTR.size:pos + a_len]
                pos += (a_len + 3) & ~3
            raw = attrs.get(_IFA_LOCAL, attrs.get(_IFA_ADDRESS))
            if raw is not None and family in (socket.AF_INET, socket.AF_INET6):
                label = attrs.get(_IFA_LABEL, b'').split(b'\0')[0].decode('utf-8', 'replace')
                out.append((label or index, ipaddress.ip_address(bytes(raw))))
        offset += (length + 3) & ~3
    return out, False


def interface_addresses():
    """
    Return every address of this computer's interfaces, as ``(name, address)`` pairs.

    Read over rtnetlink (Linux; standard library only). Raises OSError where that is not
    available.
    """
    with socket.socket(socket.AF_NETLINK, socket.SOCK_RAW, socket.NETLINK_ROUTE) as s:
        s.settimeout(2.0)
        s.bind((0, 0))
        s.send(_NLMSGHDR.pack(_NLMSGHDR.size + _IFADDRMSG.size, _RTM_GETADDR,
                              _NLM_F_REQUEST | _NLM_F_DUMP, 1, 0)
               + _IFADDRMSG.pack(socket.AF_UNSPEC, 0, 0, 0, 0))
        out, done = [], False
        while not done:
            part, done = parse_addr_dump(s.recv(1 << 16))
            out += part
    names = dict(socket.if_nameindex())
    return [(names.get(n, str(n)) if isinstance(n, int) else n, a) for n, a in out]


def static_peers(value):
    """Return the peers of a ``ROS_STATIC_PEERS`` value (``'a;b;c'``; empty entries dropped)."""
    return [p.strip() for p in (value or '').split(';') if p.strip()]


def _resolve_ipv4(name):
    """Return the first IPv4 address of ``name`` (as rmw_fastrtps takes it), or None."""
    try:
        return socket.getaddrinfo(name, None, socket.AF_INET)[0][4][0]
    except (OSError, IndexError):
        return None


def launch_findings(*, discovery_range, peers=(), view_host=None, addresses=None,
                    resolve=_resolve_ipv4):
    """
    Return what the launcher refuses and what it warns about (see the module docstring).

    Parameters
    ----------
    discovery_range : str
        ``--discovery-range``: ``'localhost'``, ``'subnet'``, ``'off'`` or
        ``'system_default'``.
    peers : sequence of str
        ``ROS_STATIC_PEERS`` (:func:`static_peers`): addresses or host names.
    view_host : str, optional
        ``--view-host`` when ``--view`` is given.
    addresses : list of (str, address), optional
        The interfaces (default :func:`interface_addresses`, read only when needed).
    resolve : callable
        Host name -> IPv4 address string or None (default: the system resolver). A peer
        that does not resolve is left to rmw_fastrtps, which refuses it.

    Returns
    -------
    refusals, warnings : list of str
        Each names the option or variable and the address.

    """
    refusals, warnings = [], []
    advice = ('DDS is not authenticated here (docs/security.md): anyone on that network '
              'can publish setpoints and paths to the robots. Use a private network or a '
              'VPN between the computers')
    if discovery_range in ('subnet', 'system_default'):
        if addresses is None:
            try:
                addresses = interface_addresses()
            except OSError as exc:
                warnings.append(f'--discovery-range {discovery_range}: cannot list the '
                                f'network interfaces ({exc}), so their addresses are not '
                                'checked')
                addresses = []
        for name, addr in addresses:
            if addr.version == 4 and address_class(addr) == 'public':
                refusals.append(f'--discovery-range {discovery_range}: interface {name} has '
                                f'the public address {addr}, and DDS would discover and '
                                f'send on it. {advice}')
    if discovery_range in ('localhost', 'subnet'):
        for peer in peers:
            try:
                addr, kind = peer, address_class(peer)
            except ValueError:
                addr = resolve(peer)
                if addr is None:
                    continue
                kind = address_class(addr)
            if kind == 'public':
                shown = peer if addr == peer else f'{peer} ({addr})'
                refusals.append(f'ROS_STATIC_PEERS: peer {shown} is a public address. '
                                f'{advice}')
    if view_host is not None:
        try:
            kind = address_class(view_host)
        except ValueError:
            kind = 'name'
        if kind != 'loopback':
            where = {'any': 'every interface', 'name': 'a host name, not loopback'}.get(
                kind, f'a {kind} address')
            warnings.append(f'--view-host {view_host}: {where}, and the view has no '
                            'authentication: any computer that reaches it reads every topic '
                            'of the graph (it cannot publish). Keep 127.0.0.1 and forward '
                            'the port (ssh -L 8765:127.0.0.1:8765 HOST) instead')
    return refusals, warnings


def mavlink_warning(kind, host, signed):
    """
    Return a warning for a MAVLink endpoint reachable from a network without signing.

    Parameters
    ----------
    kind : str
        ``'udpin'``, ``'udpout'`` or ``'serial'`` (``mavlink.link.LinkSpec.kind``).
    host : str
        Its UDP address (``LinkSpec.host``).
    signed : bool
        A signing key is configured.

    Returns
    -------
    str or None
        None for a signed link, a loopback UDP address or a serial device (a wire: a
        telemetry radio on it is a network too, docs/security.md).

    """
    if signed or kind == 'serial':
        return None
    try:
        where = address_class(host)
    except ValueError:
        where = 'a host name'
    if where == 'loopback':
        return None
    shown = 'every interface' if where == 'any' else f'{host} ({where})'
    return (f'MAVLink {kind} on {shown} without signing: anyone who reaches it can command '
            'the vehicle (arm, mode, setpoints). Set signing_key_file, or keep the link on '
            'loopback or a point-to-point wire')
