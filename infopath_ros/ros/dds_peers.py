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
"""

import os
from xml.sax.saxutils import escape

__all__ = ['RMW_LOCALHOST_PEERS', 'HEADROOM', 'PROFILES_ENV', 'metatraffic_unicast_port',
           'loopback_peers_profile', 'discovery_env']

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


def discovery_env(processes, out_dir, *, environ=None):
    """
    Return ``(env, note)``: what the processes of a run need to discover each other.

    With ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and more ``processes`` (ROS
    participants) than ``RMW_LOCALHOST_PEERS - HEADROOM``, writes
    :func:`loopback_peers_profile` for ``processes + HEADROOM`` ids (at most 120) of the
    ``ROS_DOMAIN_ID`` of ``environ`` (default ``os.environ``) into
    ``out_dir/fastdds_loopback_peers.xml`` and returns ``{PROFILES_ENV: path}`` with a note
    saying so. Otherwise returns ``({}, None)``, or ``({}, note)`` when a profile is
    already set in ``environ`` (it is left alone: the note says the run may not discover
    every process).

    Raises
    ------
    ValueError
        A ``ROS_DOMAIN_ID`` that is not an integer in [0, 232], or more processes than 120
        ids can hold.

    """
    env = os.environ if environ is None else environ
    if env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').upper() != 'LOCALHOST':
        return {}, None
    if processes <= RMW_LOCALHOST_PEERS - HEADROOM:
        return {}, None
    if env.get(PROFILES_ENV):
        return {}, (f'{processes} processes on LOCALHOST, but {PROFILES_ENV} is set '
                    f'({env[PROFILES_ENV]}): not writing the loopback peers profile, so '
                    f'participants beyond the first {RMW_LOCALHOST_PEERS} may not discover '
                    'each other unless that profile lists their ports')
    raw = env.get('ROS_DOMAIN_ID', '0') or '0'
    try:
        domain = int(raw)
    except ValueError:
        raise ValueError(f'ROS_DOMAIN_ID: expected an integer in [0, {MAX_DOMAIN_ID}], '
                         f'got {raw!r}') from None
    if processes > MAX_PARTICIPANTS:
        raise ValueError(f'{processes} processes: more ROS participants than one domain '
                         f'holds on one computer ({MAX_PARTICIPANTS}); use --compose robot')
    n = min(MAX_PARTICIPANTS, processes + HEADROOM)
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, 'fastdds_loopback_peers.xml')
    with open(path, 'w') as f:
        f.write(loopback_peers_profile(domain, n))
    return {PROFILES_ENV: path}, (
        f'{processes} processes on LOCALHOST: rmw_fastrtps reaches participant ids 0 to '
        f'{RMW_LOCALHOST_PEERS - 1} only, so {path} lists 127.0.0.1 at the discovery '
        f'ports of ids 0 to {n - 1} ({PROFILES_ENV})')
