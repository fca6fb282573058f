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
The MAVLink half of the bridge node: one PX4 vehicle flown from ROS-free calls (no rclpy).

:class:`BridgeLink` owns the link to one vehicle (PX4_MAVLINK.md is the contract) and is
driven by two calls, :meth:`BridgeLink.poll` (read every waiting datagram) and
:meth:`BridgeLink.tick` (send what is due), both given the time ``now`` [s, any monotonic
clock], so the node drives it from a steady timer and the tests from a lockstep vehicle.

Rules it follows (PX4's, §5 of the contract):

* **Engage.** Setpoints stream first; once the stream has run for ``warmup_s`` (> 1 s at
  > 2 Hz, the vehicle's rule) since the link came up, DO_SET_MODE(OFFBOARD) is sent,
  then, in OFFBOARD, ARM. Each command waits for its COMMAND_ACK for ``ack_timeout_s``;
  a timeout or a refusal retries after a backoff that doubles from ``ack_timeout_s`` up
  to ``max_backoff_s`` (bounded; the bridge never gives up while engaged). An accepted
  command is confirmed by the next HEARTBEAT (PX4 reports mode and armed state only
  there, at 1 Hz): the bridge waits for it, at most ``confirm_s``, before it sends the
  next command or the same one again (it used to re-send DO_SET_MODE on every poll until
  the heartbeat came: ~170 commands per engage, measured).
* **Link health.** The link comes up with a HEARTBEAT of the target (sysid, compid 1)
  and stays up while *any* message of the target arrived within ``link_timeout_s``
  (1 s). PX4 sends HEARTBEAT at 1 Hz only, so a heartbeat-only timeout of 1 s fires on
  every late heartbeat (measured: ~100 false losses in a 2-minute flight); its onboard
  streams (50-100 Hz) prove the link alive as well and let a real loss be noticed within
  1 s. On loss the engage sequence restarts from the stream warm-up when heartbeats come
  back (a rebooted vehicle is disarmed in Hold).
* **Setpoints.** SET_POSITION_TARGET_LOCAL_NED, frame LOCAL_NED, type_mask 2048
  (position + velocity + acceleration + yaw; yaw rate ignored). The follower publishes
  positions only, so the feed-forwards are finite differences of the last three distinct
  setpoints: velocity ``(p2 - p1) / (t2 - t1)`` (backward), acceleration the second
  divided difference ``2 (v21 - v10) / (t2 - t0)``; both zero when the setpoints are more
  than ``ff_timeout_s`` apart or old, and clipped to ``max_ff_speed`` / ``max_ff_accel``
  (a jump of the setpoint is not a velocity). The times ``t`` are the setpoints' own
  stamps when ``stamp_rate`` is given (stamp seconds per real second: 1 on the system
  clock, ``R`` for a graph on simulated time at ``R`` x real time), else their arrival
  times. Stamps are exact; arrival times carry the graph's and DDS's jitter, and at 10
  setpoints a second a 30 ms jitter is a 30 % error of the velocity and a much larger one
  of its second difference (measured: a vehicle fed arrival-time differences ran 0.18 m
  ahead of its setpoint at twice its speed). Without the acceleration term a 0.5 m/s,
  1 m circle is flown 0.16 m too wide (the velocity loop's lag turns the velocity late).
* **Streams.** PX4 sends about 390 messages a second on its onboard link (section 3 of
  the contract); the bridge reads four of them (HEARTBEAT, LOCAL_POSITION_NED,
  ATTITUDE_QUATERNION, SYS_STATUS, besides the COMMAND_ACKs). With ``quiet_streams`` it
  switches the others in :data:`~infopath_ros.mavlink.link.PX4_ONBOARD_STREAMS` off
  with ``MAV_CMD_SET_MESSAGE_INTERVAL(id, -1)`` each time the link comes up, as MAVROS
  and MAVSDK set the rates of what they read; decoding what nobody reads was a fifth of
  a bridge's Python time (cProfile on thread CPU time, ``bench/bench_bridge.py``'s one
  vehicle). The commands are not waited for (a
  vehicle that refuses one keeps that stream, which costs CPU, not safety); if a
  switched-off stream still arrives more than a second later (a lost command, a vehicle
  rebooted inside the link timeout), they are sent again, the wait doubling up to
  ``max_backoff_s``.
* **Vision.** The mocap pose goes out as VISION_POSITION_ESTIMATE (PX4's EKF2 fuses
  external vision, not ATT_POS_MOCAP), stamped with the pose's own time, only while the
  pose is fresher than ``vision_timeout_s`` (a stale pose is worse than none).
* **Frames.** ROS side ENU/FLU (REP-103), MAVLink side NED/FRD, converted only through
  :mod:`infopath_ros.core.frames`. ``scale`` maps map coordinates to vehicle metres
  (``p_vehicle_enu = scale * p_map``) so a unit-square scenario flies as a
  ``scale``-metre square; the flight altitude replaces the setpoint's ``z``.
* **Bad input.** Garbage, truncated and foreign datagrams are counted (``stats``) and
  ignored; messages from another system are ignored; nothing raises out of :meth:`poll`.
"""

from dataclasses import dataclass
import math
import socket

import numpy as np

from .link import (Codec, mavlink as M, open_link, parse_connection_string, px4_mode_name,
                   PX4_MODES, PX4_ONBOARD_STREAMS)
from ..core import frames

__all__ = ['BridgeLink', 'Odometry', 'TYPE_MASK_POS_VEL_ACC_YAW']

#: Ignore yaw rate (2048) only: fly position, velocity and acceleration feed-forward, yaw.
TYPE_MASK_POS_VEL_ACC_YAW = 2048

_CMD_ARM = M.MAV_CMD_COMPONENT_ARM_DISARM
_CMD_MODE = M.MAV_CMD_DO_SET_MODE

#: What :class:`BridgeLink` reads of the vehicle's streams (HEARTBEAT is not a stream).
READ_STREAMS = ('LOCAL_POSITION_NED', 'ATTITUDE_QUATERNION', 'SYS_STATUS')
#: The message ids ``quiet_streams`` switches off: the onboard streams nobody reads here.
QUIET_STREAM_IDS = frozenset(getattr(M, f'MAVLINK_MSG_ID_{name}')
                             for name in PX4_ONBOARD_STREAMS if name not in READ_STREAMS)


_ZERO3 = (0.0, 0.0, 0.0)
_NAN21 = [math.nan] * 21


def _clip_norm(v, limit):
    """Return the 3-tuple ``v`` scaled down to Euclidean norm ``limit`` if it is longer."""
    norm = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return tuple(c * (limit / norm) for c in v) if norm > limit else v


def _finite_floats(values, sizes):
    """Return ``values`` as a tuple of finite floats if its length is in ``sizes``, else None."""
    try:
        out = tuple(float(c) for c in values)
    except (TypeError, ValueError):
        return None
    return out if len(out) in sizes and all(map(math.isfinite, out)) else None


def _unit_quat(q):
    """Return the 4-tuple ``q`` scaled to unit norm, as :func:`frames.quat_normalize` does."""
    c = _finite_floats(q, (4,))
    n = math.sqrt(math.fsum(x * x for x in c)) if c is not None else math.nan
    if not (math.isfinite(n) and n >= 1e-12):
        raise ValueError(f'q must have a finite non-zero norm, got {list(q)}')
    return tuple(x / n for x in c)


@dataclass
class Odometry:
    """
    The vehicle's state in ROS frames.

    Attributes
    ----------
    t : float
        Receive time [s, the caller's clock].
    position : ndarray (3,)
        Map ENU [map units in xy (divided by ``scale``), m in z].
    q_enu_flu : ndarray (4,)
        Orientation ``[w, x, y, z]`` of base_link (FLU) in ENU.
    velocity_flu : ndarray (3,)
        Linear velocity in base_link (FLU) [m/s] (REP-105: the twist is in the child frame).
    rates_flu : ndarray (3,)
        Angular velocity in base_link (FLU) [rad/s].
    velocity_enu : ndarray (3,)
        Linear velocity in ENU [m/s].

    """

    t: float
    position: np.ndarray
    q_enu_flu: np.ndarray
    velocity_flu: np.ndarray
    rates_flu: np.ndarray
    velocity_enu: np.ndarray


class _UdpTransport:
    def __init__(self, spec):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if spec.kind == 'udpin':
                self.sock.bind((spec.host, spec.port))
                self.peer = None
            else:
                self.sock.bind(('0.0.0.0' if spec.host not in ('127.0.0.1', 'localhost')
                                else '127.0.0.1', 0))
                self.peer = (spec.host, spec.port)
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self.udpin = spec.kind == 'udpin'

    @property
    def address(self):
        return self.sock.getsockname()

    def recv(self):
        """Return ``(bytes, addr)`` or None."""
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return None
            except OSError:
                continue  # ICMP unreachable of an earlier send
            return data, addr

    def send(self, data):
        if self.peer is None:
            return False
        try:
            self.sock.sendto(data, self.peer)
            return True
        except OSError:
            return False

    def close(self):
        self.sock.close()


class _SerialTransport:
    def __init__(self, url):
        self.conn = open_link(url)
        self.peer = 'serial'
        self.udpin = False
        self.address = (url, 0)

    def recv(self):
        data = self.conn.recv(4096)
        return (bytes(data), 'serial') if data else None

    def send(self, data):
        try:
            self.conn.write(data)
            return True
        except OSError:
            return False

    def close(self):
        self.conn.close()


class BridgeLink:
    """
    Fly one PX4 vehicle over MAVLink (see the module docstring for the rules).

    Parameters
    ----------
    url : str
        ``udpin:HOST:PORT`` (listen; replies go to the vehicle's address),
        ``udpout:HOST:PORT`` or ``serial:DEVICE[:BAUD]`` (see
        :func:`infopath_ros.mavlink.link.parse_connection_string`).
    target_sysid : int
        The vehicle's system id (PX4 SITL instance ``i``: ``i + 1``).
    signing_key : bytes, optional
        32-byte MAVLink 2 key: sign everything, refuse unsigned frames except HEARTBEAT
        (as the vehicle does).
    setpoint_rate_hz : float
        Setpoint stream rate, >= 20 Hz.
    vision_rate_hz : float
        VISION_POSITION_ESTIMATE rate, 30..50 Hz.
    link_timeout_s : float
        No HEARTBEAT for this long = link lost.
    altitude_m : float
        Flight altitude [m above home, ENU z].
    scale : float
        Vehicle metres per map unit (xy).
    warmup_s : float
        Setpoint stream time before DO_SET_MODE(OFFBOARD) (> 1 s, PX4's rule).
    ack_timeout_s, max_backoff_s : float
        Command retry: first wait and the bound of the doubling backoff.
    confirm_s : float
        Longest wait after an accepted command for the HEARTBEAT that shows its effect.
    ff_timeout_s : float
        Setpoints further apart than this give no velocity feed-forward.
    stamp_rate : float or None
        Stamp seconds per real second of the setpoints' stamps (see the module docstring);
        None: difference arrival times.
    vision_timeout_s : float
        Do not forward a mocap pose older than this.
    max_ff_speed, max_ff_accel : float
        Clips of the feed-forwards [m/s, m/s^2] (a jump of the setpoint is not a velocity).
    engage : bool
        Arm and enter offboard automatically.
    quiet_streams : bool
        Switch off the vehicle's onboard streams the bridge does not read (see the module
        docstring).
    source_system, source_component : int
        Our ids (default: the target's system, MAV_COMP_ID_ONBOARD_COMPUTER 191).

    """

    def __init__(self, url, *, target_sysid=1, signing_key=None, setpoint_rate_hz=50.0,
                 vision_rate_hz=30.0, link_timeout_s=1.0, altitude_m=1.5, scale=1.0,
                 warmup_s=1.3, ack_timeout_s=0.3, max_backoff_s=2.0, confirm_s=1.5,
                 ff_timeout_s=0.2,
                 vision_timeout_s=0.2, max_ff_speed=5.0, max_ff_accel=3.0, engage=True,
                 source_system=None, source_component=191, stamp_rate=None,
                 quiet_streams=True):
        checks = (('target_sysid', target_sysid, 1 <= int(target_sysid) <= 255, '1..255'),
                  ('setpoint_rate_hz', setpoint_rate_hz, 20.0 <= setpoint_rate_hz <= 500.0,
                   'in [20, 500] Hz (PX4 wants > 2 Hz; the bridge promises >= 20)'),
                  ('vision_rate_hz', vision_rate_hz, 30.0 <= vision_rate_hz <= 50.0,
                   'in [30, 50] Hz'),
                  ('link_timeout_s', link_timeout_s, 0.1 <= link_timeout_s <= 10.0,
                   'in [0.1, 10] s'),
                  ('altitude_m', altitude_m, 0.0 < altitude_m <= 500.0, 'in (0, 500] m'),
                  ('scale', scale, 0.0 < scale <= 1e4, 'in (0, 1e4] m per map unit'),
                  ('warmup_s', warmup_s, 1.0 < warmup_s <= 10.0,
                   'in (1, 10] s (PX4 wants > 1 s of stream)'),
                  ('ack_timeout_s', ack_timeout_s, 0.01 <= ack_timeout_s <= 10.0,
                   'in [0.01, 10] s'),
                  ('max_backoff_s', max_backoff_s, ack_timeout_s <= max_backoff_s <= 60.0,
                   'in [ack_timeout_s, 60] s'),
                  ('confirm_s', confirm_s, 0.0 <= confirm_s <= 10.0, 'in [0, 10] s'),
                  ('ff_timeout_s', ff_timeout_s, 0.01 <= ff_timeout_s <= 10.0,
                   'in [0.01, 10] s'),
                  ('stamp_rate', 1.0 if stamp_rate is None else stamp_rate,
                   1e-3 <= (1.0 if stamp_rate is None else stamp_rate) <= 1e3,
                   'None or in [1e-3, 1e3] stamp seconds per second'))
        for name, value, ok, why in checks:
            if not (isinstance(value, (int, float)) and math.isfinite(value) and ok):
                raise ValueError(f'{name}: must be {why}, got {value!r}')
        self.url = url
        spec = parse_connection_string(url)
        self.target = int(target_sysid)
        self.signing_key = signing_key
        self.sp_period = 1.0 / float(setpoint_rate_hz)
        self.ev_period = 1.0 / float(vision_rate_hz)
        self.link_timeout_s = float(link_timeout_s)
        self.altitude_m = float(altitude_m)
        self.scale = float(scale)
        self.warmup_s = float(warmup_s)
        self.ack_timeout_s = float(ack_timeout_s)
        self.max_backoff_s = float(max_backoff_s)
        self.confirm_s = float(confirm_s)
        self.ff_timeout_s = float(ff_timeout_s)
        self.stamp_rate = None if stamp_rate is None else float(stamp_rate)
        self.vision_timeout_s = float(vision_timeout_s)
        self.max_ff_speed = float(max_ff_speed)
        self.max_ff_accel = float(max_ff_accel)
        self.engage = bool(engage)
        self.quiet_streams = bool(quiet_streams)
        src = self.target if source_system is None else int(source_system)
        self.codec = Codec(src, int(source_component), signing_key=signing_key)
        self.transport = (_SerialTransport(url) if spec.kind == 'serial'
                          else _UdpTransport(spec))
        self.stats = {'datagrams': 0, 'messages': 0, 'malformed': 0, 'foreign': 0,
                      'setpoints_sent': 0, 'vision_sent': 0, 'commands_sent': 0,
                      'acks': 0, 'refused': 0, 'link_losses': 0, 'engaged': 0,
                      'vision_stale': 0, 'stream_commands': 0, 'unread': 0}
        self.last_heartbeat = None
        self.link_ok = False
        self.armed = False
        self.custom_mode = None
        self.battery_remaining = None
        self.voltage_v = None
        self.odometry = None
        self._lpn = None
        self._att = None
        self._sp = None          # (arrival, pos_enu_m (3,), yaw_enu, t of the differences)
        self._sp_prev = None
        self._sp_prev2 = None
        self._mocap = None       # (t, pos_enu_m, q_enu_flu)
        self._stream_since = None
        self._next_sp = -math.inf
        self._next_ev = -math.inf
        self._next_hb = -math.inf
        self._pending = None     # (command, deadline)
        self._next_try = -math.inf
        self._backoff = self.ack_timeout_s
        self._confirming = False   # an accepted command waits for the next HEARTBEAT
        self._quiet_due = None   # when to (re)send the stream switch-offs; None: not due
        self._quiet_check = math.inf   # an unread stream after this means: send again
        self._quiet_wait = 1.0
        self.events = []

    # ------------------------------------------------------------------ properties
    @property
    def address(self):
        """Return our local ``(host, port)`` (the port of ``udpin:...:0`` once bound)."""
        return self.transport.address

    @property
    def mode(self):
        """Return the vehicle's PX4 mode name from its last HEARTBEAT, or None."""
        return None if self.custom_mode is None else px4_mode_name(self.custom_mode)

    @property
    def offboard_engaged(self):
        """Return True when the vehicle is armed in OFFBOARD and the link is up."""
        return self.link_ok and self.armed and self.mode == 'OFFBOARD'

    def close(self):
        """Close the link."""
        self.transport.close()

    # ------------------------------------------------------------------ inputs (ROS side)
    def set_setpoint(self, position_map, yaw_enu, now, stamp=None):
        """
        Take a follower setpoint (map ENU; ``z`` is replaced by ``altitude_m``).

        Parameters
        ----------
        position_map : (2,) or (3,) array_like
            Map coordinates (xy scaled by ``scale``).
        yaw_enu : float
            Heading [rad, ENU, from x towards y].
        now : float
            Time of arrival [s, the caller's clock].
        stamp : float, optional
            The setpoint's stamp [s]; used with ``stamp_rate`` (module docstring).

        """
        p = _finite_floats(position_map, (2, 3))
        if p is None or not math.isfinite(yaw_enu):
            raise ValueError(f'setpoint: expected a finite (2,) or (3,) position and yaw, '
                             f'got {position_map!r}, {yaw_enu!r}')
        pos = (p[0] * self.scale, p[1] * self.scale, self.altitude_m)
        if self._sp is not None and self._sp[1] == pos:
            # A repeat (a holding follower keeps the stream alive) keeps the time of its
            # first arrival: re-timing it would make the next move look instantaneous and
            # its finite-difference velocity huge.
            self._sp = (self._sp[0], pos, float(yaw_enu), self._sp[3])
            return
        t = float(now)
        if self.stamp_rate is not None and stamp is not None:
            t = float(stamp) / self.stamp_rate
        self._sp_prev2 = self._sp_prev
        self._sp_prev = self._sp
        self._sp = (float(now), pos, float(yaw_enu), t)

    def set_mocap(self, position_map, q_enu_flu, now, *, z=None):
        """Take a mocap pose (map ENU; ``z`` in metres, defaulting to ``position_map[2]``)."""
        p = _finite_floats(position_map, (3,))
        q = _unit_quat(q_enu_flu)
        if p is None:
            raise ValueError(f'mocap pose: expected a finite (3,) position, got {position_map!r}')
        pos = (p[0] * self.scale, p[1] * self.scale, p[2] if z is None else float(z))
        self._mocap = (float(now), pos, q)

    def velocity_feedforward(self, now):
        """Return the feed-forward velocity [m/s, ENU] of the current setpoint."""
        return np.array(self._velocity_ff(now))

    def acceleration_feedforward(self, now):
        """Return the feed-forward acceleration [m/s^2, ENU] (second divided difference)."""
        return np.array(self._acceleration_ff(now))

    # Scalar arithmetic on 3-tuples: these run for every setpoint sent (50 Hz per vehicle),
    # where numpy's per-call cost on 3-vectors was most of the bridge's own Python time.
    def _velocity_ff(self, now):
        if self._sp is None or self._sp_prev is None:
            return _ZERO3
        (a1, p1, _, t1), (_, p0, _, t0) = self._sp, self._sp_prev
        h = t1 - t0
        if h <= 1e-6 or h > self.ff_timeout_s or now - a1 > self.ff_timeout_s:
            return _ZERO3
        return _clip_norm(tuple((b - a) / h for a, b in zip(p0, p1)), self.max_ff_speed)

    def _acceleration_ff(self, now):
        if self._sp is None or self._sp_prev is None or self._sp_prev2 is None:
            return _ZERO3
        (a2, p2, _, t2), (_, p1, _, t1), (_, p0, _, t0) = \
            self._sp, self._sp_prev, self._sp_prev2
        h21, h10, h20 = t2 - t1, t1 - t0, t2 - t0
        if min(h21, h10) <= 1e-6 or h20 > 2 * self.ff_timeout_s \
                or now - a2 > self.ff_timeout_s:
            return _ZERO3
        a = tuple(2.0 * ((c - b) / h21 - (b - a) / h10) / h20 for a, b, c in zip(p0, p1, p2))
        return _clip_norm(a, self.max_ff_accel)

    # ------------------------------------------------------------------ MAVLink in
    def poll(self, now):
        """Handle every waiting datagram; return the number of messages decoded."""
        n = 0
        for _ in range(512):
            got = self.transport.recv()
            if got is None:
                break
            data, addr = got
            self.stats['datagrams'] += 1
            before = self.codec.bad_count
            msgs = self.codec.parse_buffer(data)
            self.stats['malformed'] += self.codec.bad_count - before
            for msg in msgs:
                if msg.get_srcSystem() != self.target:
                    self.stats['foreign'] += 1
                    continue
                if self.transport.udpin and msg.get_srcComponent() == 1:
                    self.transport.peer = addr  # reply to where the autopilot speaks from
                self.stats['messages'] += 1
                n += 1
                try:
                    self._handle(msg, now)
                except (ValueError, TypeError, ArithmeticError):
                    self.stats['malformed'] += 1
        self._check_link(now)
        return n

    def _handle(self, msg, now):
        kind = msg.get_type()
        if msg.get_srcComponent() == 1 and self.link_ok:
            self.last_heartbeat = now   # any message of the autopilot: the link is alive
        if msg.get_msgId() in QUIET_STREAM_IDS:
            self.stats['unread'] += 1
            if self.quiet_streams and now > self._quiet_check:
                # Still streaming a second after the switch-off: send it again, later.
                self._quiet_check = math.inf
                self._quiet_due = now + self._quiet_wait
                self._quiet_wait = min(2.0 * self._quiet_wait, self.max_backoff_s)
            return
        if kind == 'HEARTBEAT':
            if msg.get_srcComponent() != 1 or msg.autopilot == M.MAV_AUTOPILOT_INVALID:
                return
            if not self.link_ok:
                self.events.append((now, 'link up'))
                self._quiet_due = now
                self._quiet_wait = 1.0
            self.last_heartbeat = now
            self.link_ok = True
            self.armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            self.custom_mode = int(msg.custom_mode)
            if self._confirming:
                self._confirming = False
                self._next_try = now   # the state is known again: go on at once
        elif kind == 'LOCAL_POSITION_NED':
            self._lpn = (now, (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz))
            self._update_odometry(now)
        elif kind == 'ATTITUDE_QUATERNION':
            self._att = (now, (msg.q1, msg.q2, msg.q3, msg.q4),
                         (msg.rollspeed, msg.pitchspeed, msg.yawspeed))
        elif kind == 'SYS_STATUS':
            self.battery_remaining = None if msg.battery_remaining < 0 else \
                msg.battery_remaining / 100.0
            self.voltage_v = msg.voltage_battery / 1000.0 if msg.voltage_battery != 65535 \
                else None
        elif kind == 'COMMAND_ACK':
            self.stats['acks'] += 1
            if self._pending is not None and msg.command == self._pending[0]:
                if msg.result == M.MAV_RESULT_IN_PROGRESS:
                    return
                self._pending = None
                if msg.result == M.MAV_RESULT_ACCEPTED:
                    self._backoff = self.ack_timeout_s
                    self._confirming = True
                    self._next_try = now + self.confirm_s
                else:
                    self.stats['refused'] += 1
                    self.events.append((now, f'command {msg.command} refused: {msg.result}'))
                    self._next_try = now + self._backoff
                    self._backoff = min(2.0 * self._backoff, self.max_backoff_s)

    def _update_odometry(self, now):
        # Scalar arithmetic, as for the setpoints (30 Hz per vehicle); frames' *_one
        # functions are tested against the array versions.
        t, pos_ned, vel_ned = self._lpn
        q_ned, rates = (self._att[1:] if self._att is not None
                        else ((1.0, 0.0, 0.0, 0.0), _ZERO3))
        values = tuple(pos_ned) + tuple(vel_ned) + tuple(q_ned) + tuple(rates)
        if not (all(map(math.isfinite, values)) and math.fsum(c * c for c in q_ned) > 0.25):
            raise ValueError('non-finite vehicle state')
        e, n, u = frames.ned_to_enu_one(pos_ned)
        q = frames.quat_ned_frd_to_enu_flu_one(_unit_quat(q_ned))
        v_enu = frames.ned_to_enu_one(vel_ned)
        w, x, y, z = q
        v_flu = frames.quat_rotate_one((w, -x, -y, -z), v_enu)
        self.odometry = Odometry(t=now, position=np.array([e / self.scale, n / self.scale, u]),
                                 q_enu_flu=np.array(q), velocity_flu=v_flu,
                                 rates_flu=np.array(frames.frd_to_flu_one(rates)),
                                 velocity_enu=np.array(v_enu))

    def _check_link(self, now):
        if self.link_ok and (self.last_heartbeat is None
                             or now - self.last_heartbeat > self.link_timeout_s):
            self.link_ok = False
            self.stats['link_losses'] += 1
            self.events.append((now, 'link lost'))
            self._stream_since = None
            self._pending = None
            self._backoff = self.ack_timeout_s
            self._confirming = False
            self._next_try = -math.inf

    # ------------------------------------------------------------------ MAVLink out
    def _send(self, msg):
        return self.transport.send(self.codec.pack(msg))

    def tick(self, now):
        """Send what is due at ``now``: heartbeat, setpoint, vision, engage commands."""
        self._check_link(now)
        if now >= self._next_hb:
            self._next_hb = now + 1.0
            self._send(M.MAVLink_heartbeat_message(M.MAV_TYPE_ONBOARD_CONTROLLER,
                                                   M.MAV_AUTOPILOT_INVALID, 0, 0,
                                                   M.MAV_STATE_ACTIVE, 3))
        if self._sp is not None and now >= self._next_sp:
            self._next_sp = max(self._next_sp + self.sp_period, now - self.sp_period)
            self._send_setpoint(now)
        elif self._sp is None:
            self._stream_since = None
        if self._mocap is not None and now >= self._next_ev:
            self._next_ev = max(self._next_ev + self.ev_period, now - self.ev_period)
            if now - self._mocap[0] <= self.vision_timeout_s:
                self._send_vision()
            else:
                self.stats['vision_stale'] += 1
        if self.quiet_streams and self.link_ok and self._quiet_due is not None \
                and now >= self._quiet_due:
            self._quiet_due = None
            self._quiet_check = now + 1.0
            for msg_id in sorted(QUIET_STREAM_IDS):
                if self._send(M.MAVLink_command_long_message(
                        self.target, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, -1.0,
                        0.0, 0.0, 0.0, 0.0, 0.0)):
                    self.stats['stream_commands'] += 1
        if self.engage:
            self._engage(now)

    def _send_setpoint(self, now):
        _, pos, yaw, _ = self._sp
        ned = frames.enu_to_ned_one
        msg = M.MAVLink_set_position_target_local_ned_message(
            int(now * 1000) & 0xFFFFFFFF, self.target, 1, M.MAV_FRAME_LOCAL_NED,
            TYPE_MASK_POS_VEL_ACC_YAW, *ned(pos), *ned(self._velocity_ff(now)),
            *ned(self._acceleration_ff(now)), frames.yaw_enu_to_ned_one(yaw), 0.0)
        if self._send(msg):
            self.stats['setpoints_sent'] += 1
            if self.link_ok and self._stream_since is None:
                self._stream_since = now

    def _send_vision(self):
        t, pos, q = self._mocap
        roll, pitch, yaw = frames.quat_to_euler_one(frames.quat_enu_flu_to_ned_frd_one(q))
        msg = M.MAVLink_vision_position_estimate_message(
            int(t * 1e6) & 0xFFFFFFFFFFFFFFFF, *frames.enu_to_ned_one(pos), roll, pitch, yaw,
            _NAN21, 0)
        if self._send(msg):
            self.stats['vision_sent'] += 1

    def _engage(self, now):
        if not self.link_ok or self._stream_since is None \
                or now - self._stream_since < self.warmup_s:
            return
        if self._pending is not None:
            cmd, deadline = self._pending
            if now < deadline:
                return
            self._pending = None  # no ACK: retry after the backoff
            self._next_try = now + self._backoff
            self._backoff = min(2.0 * self._backoff, self.max_backoff_s)
        if now < self._next_try:
            return
        if self.mode != 'OFFBOARD':
            main, sub = PX4_MODES['OFFBOARD']
            self._command(now, _CMD_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)
        elif not self.armed:
            self._command(now, _CMD_ARM, 1.0)

    def _command(self, now, cmd, *params):
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        if self._send(M.MAVLink_command_long_message(self.target, 1, cmd, 0, *p)):
            self.stats['commands_sent'] += 1
        self._pending = (cmd, now + self.ack_timeout_s)

    def health(self):
        """Return ``(level, message)`` with level 0 OK, 1 WARN, 2 ERROR (diagnostic levels)."""
        if not self.link_ok:
            return 2, ('no heartbeat from the vehicle' if self.last_heartbeat is None
                       else f'link lost (nothing heard for > {self.link_timeout_s:g} s)')
        if not self.offboard_engaged:
            return 1, f'link up, {"armed" if self.armed else "disarmed"} in {self.mode}'
        return 0, 'armed in OFFBOARD'
