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
Discovery of many processes on loopback: a Fast DDS profile that lists every peer port.

Under ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` rmw_fastrtps (Jazzy) gives every
participant no multicast, a shared-memory transport and a UDPv4 transport whose
``maxInitialPeersRange`` is 32, and one initial peer, ``127.0.0.1`` without a port. Fast
DDS expands a peer without a port into the metatraffic unicast ports of participant ids
0 to 31 (DDSI-RTPS 2.2 §9.6.1.1, :func:`metatraffic_unicast_port`), so a participant
announces itself to those 32 ports only. The ids go by start order on the computer: the
33rd and later participants of a domain reach the first 32 (which answer them) but never
each other. With 44 processes (the ch. 5 graph, one per node) 26 saw all 43 others and 18
saw exactly 25, for as long as they ran: their nodes waited for ever for inputs that were
published (docs/graph.md, "Many processes on one computer").

rmw_fastrtps sets these transports after it reads the default XML profile, so a profile
cannot widen the range; but it keeps the profile's initial peers and only adds its own.
:func:`loopback_peers_profile` lists ``127.0.0.1`` at the port of every participant id
up to a count, which reaches every participant of the run. Nothing else changes: the
same transports, the same loopback address, no multicast. Fast DDS 2.x reads the file
named by ``FASTRTPS_DEFAULT_PROFILES_FILE`` (``FASTDDS_DEFAULT_PROFILES_FILE`` is the
3.x name, which 2.14 ignores). :func:`discovery_env` is what the launcher calls.

A participant takes the lowest id whose port is free, so the ids of a run depend on
the participants of its domain that already run on the computer (a viewer, a ``ros2``
tool, a test process, another run): :func:`participant_ids_in_use` reads them from the
kernel's socket tables. A 15-process ch. 7 launch in a domain where more than 16 other
participants ran got ids past 31 without a profile: three of its nodes never matched
their inputs and the start barrier timed out (a CI run's failure;
``test/test_dds_peers.py`` reproduces it).
"""

from itertools import islice
import os
from xml.sax.saxutils import escape

__all__ = ['RMW_LOCALHOST_PEERS', 'HEADROOM', 'PROFILES_ENV', 'metatraffic_unicast_port',
           'participant_ids_in_use', 'loopback_peers_profile', 'discovery_env']

#: Participant ids rmw_fastrtps's LOCALHOST UDP transport reaches (its
#: ``maxInitialPeersRange``).
RMW_LOCALHOST_PEERS = 32

#: Participant ids listed beyond a run's own processes: restarted nodes, a ``ros2`` tool or
#: a viewer in the same domain, a participant that took a later id.
HEADROOM = 16

#: The environment variable Fast DDS 2.x reads its default XML profiles from.
PROFILES_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'

# DDSI-RTPS 2.2 §9.6.1.1 default port mapping: PB, DG, PG, d1.
_PB, _DG, _PG, _D1 = 7400, 250, 2, 10
#: Participant ids whose ports stay below the next domain's (d1 + PG * id + 1 < DG).
MAX_PARTICIPANTS = 120
#: The largest domain id whose ports fit in 16 bits with ``MAX_PARTICIPANTS`` participants.
MAX_DOMAIN_ID = 232
#: The kernel's tables of bound UDP sockets (Linux; this network namespace's).
UDP_TABLES = ('/proc/net/udp', '/proc/net/udp6')


def metatraffic_unicast_port(domain_id, participant_id):
    """
    Return the metatraffic unicast port of a participant, PB + DG d + d1 + PG p (§9.6.1.1).

    Raises
    ------
    ValueError
        A domain id outside [0, 232] or a participant id outside [0, 119].

    """
    d, p = int(domain_id), int(participant_id)
    if not 0 <= d <= MAX_DOMAIN_ID:
        raise ValueError(f'ROS_DOMAIN_ID: expected an integer in [0, {MAX_DOMAIN_ID}], '
                         f'got {domain_id!r}')
    if not 0 <= p < MAX_PARTICIPANTS:
        raise ValueError(f'participant id: expected an integer in [0, '
                         f'{MAX_PARTICIPANTS - 1}], got {participant_id!r}')
    return _PB + _DG * d + _D1 + _PG * p


def participant_ids_in_use(domain_id, tables=UDP_TABLES):
    """
    Return the set of participant ids of a domain whose metatraffic unicast port is bound.

    Every Fast DDS participant with a UDP transport binds its id's port
    (:func:`metatraffic_unicast_port`), whatever address it listens on. ``tables`` are
    files in the format of Linux's ``/proc/net/udp`` (a header line, then one socket a
    line, the local ``address:port`` in hexadecimal in the second column); one that
    cannot be read counts as no socket (another operating system: nothing is known).

    Raises
    ------
    ValueError
        A bad domain id.

    """
    first = metatraffic_unicast_port(domain_id, 0)
    last = metatraffic_unicast_port(domain_id, MAX_PARTICIPANTS - 1)
    ids = set()
    for table in tables:
        try:
            with open(table) as f:
                lines = f.read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) < 2 or ':' not in fields[1]:
                continue
            port = int(fields[1].rsplit(':', 1)[1], 16)
            if first <= port <= last and (port - first) % _PG == 0:
                ids.add((port - first) // _PG)
    return ids


def loopback_peers_profile(domain_id, participants):
    """
    Return a Fast DDS XML profile whose initial peers are ids 0 .. participants-1 on loopback.

    The profile is the default participant profile: every ``127.0.0.1`` locator at
    :func:`metatraffic_unicast_port` of each id, and nothing else.

    Raises
    ------
    ValueError
        ``participants`` outside [1, 120], or a bad domain id.

    """
    n = int(participants)
    if not 1 <= n <= MAX_PARTICIPANTS:
        raise ValueError(f'participants: expected an integer in [1, {MAX_PARTICIPANTS}], '
                         f'got {participants!r}')
    locators = ''.join(
        '          <locator><udpv4><address>127.0.0.1</address>'
        f'<port>{metatraffic_unicast_port(domain_id, p)}</port></udpv4></locator>\n'
        for p in range(n))
    name = escape(f'infopath_loopback_{n}_peers')
    return ('<?xml version="1.0" encoding="UTF-8" ?>\n'
            '<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">\n'
            f'  <participant profile_name="{name}" is_default_profile="true">\n'
            '    <rtps>\n'
            '      <builtin>\n'
            '        <initialPeersList>\n'
            f'{locators}'
            '        </initialPeersList>\n'
            '      </builtin>\n'
            '    </rtps>\n'
            '  </participant>\n'
            '</profiles>\n')


def discovery_env(processes, out_dir, *, environ=None, in_use=None):
    """
    Return ``(env, note)``: what the processes of a run need to discover each other.

    With ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, the run's ``processes`` (ROS
    participants) take the lowest participant ids not in ``in_use`` (default
    :func:`participant_ids_in_use` of the ``ROS_DOMAIN_ID`` of ``environ``, default
    ``os.environ``). If the highest of those ids or of ``in_use``, plus ``HEADROOM``, is
    past rmw_fastrtps's range (ids 0 to ``RMW_LOCALHOST_PEERS - 1``), writes
    :func:`loopback_peers_profile` for every id up to it (at most 120) into
    ``out_dir/fastdds_loopback_peers.xml`` and returns ``{PROFILES_ENV: path}`` with a note
    saying so. Otherwise returns ``({}, None)``, or ``({}, note)`` when a profile is
    already set in ``environ`` (it is left alone: the note says the run may not discover
    every process). Decision: the participants already running count, not only the run's
    own (see the module docstring); with none, a run of up to 16 processes needs no
    profile, as before.

    Raises
    ------
    ValueError
        A ``ROS_DOMAIN_ID`` that is not an integer in [0, 232], or more processes than the
        free ids of the domain's 120 can hold.

    """
    env = os.environ if environ is None else environ
    if env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').upper() != 'LOCALHOST':
        return {}, None
    raw = env.get('ROS_DOMAIN_ID', '0') or '0'
    try:
        domain = int(raw)
        metatraffic_unicast_port(domain, 0)
    except ValueError:
        raise ValueError(f'ROS_DOMAIN_ID: expected an integer in [0, {MAX_DOMAIN_ID}], '
                         f'got {raw!r}') from None
    used = participant_ids_in_use(domain) if in_use is None else set(in_use)
    ids = list(islice((p for p in range(MAX_PARTICIPANTS) if p not in used), processes))
    if len(ids) < processes:
        raise ValueError(f'{processes} processes: more ROS participants than one domain '
                         f'holds on one computer ({MAX_PARTICIPANTS}, {len(used)} of them '
                         f'in use in domain {domain}); use --compose robot')
    n = min(MAX_PARTICIPANTS, max(ids + sorted(used)[-1:], default=-1) + 1 + HEADROOM)
    if n <= RMW_LOCALHOST_PEERS:
        return {}, None
    already = f', {len(used)} participants of domain {domain} already running' if used else ''
    if env.get(PROFILES_ENV):
        return {}, (f'{processes} processes on LOCALHOST{already}, but {PROFILES_ENV} is set '
                    f'({env[PROFILES_ENV]}): not writing the loopback peers profile, so '
                    f'participants beyond the first {RMW_LOCALHOST_PEERS} may not discover '
                    'each other unless that profile lists their ports')
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, 'fastdds_loopback_peers.xml')
    with open(path, 'w') as f:
        f.write(loopback_peers_profile(domain, n))
    return {PROFILES_ENV: path}, (
        f'{processes} processes on LOCALHOST{already}: rmw_fastrtps reaches participant ids '
        f'0 to {RMW_LOCALHOST_PEERS - 1} only, so {path} lists 127.0.0.1 at the discovery '
        f'ports of ids 0 to {n - 1} ({PROFILES_ENV})')
