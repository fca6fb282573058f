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
A simulated PX4 SITL quadrotor that behaves on MAVLink as PX4 does (PX4_MAVLINK.md).

One :class:`SimVehicle` is one ``px4 -i <instance>``:

* **Ports** (§1, :func:`px4_ports`): the API link binds ``bind_host:14580+i`` and sends to
  ``127.0.0.1:14540+i`` (``14549`` for ``i > 9``) until a partner latches (the first
  sender on loopback at once, another host after 3 s), then to the partner. The GCS link
  binds ``18570+i`` and sends to ``14550``. Packets are accepted only once a partner is
  latched. ``bind_host`` defaults to 127.0.0.1 (PX4 binds every interface); every port
  can be overridden, and port 0 picks a free one (see :attr:`SimVehicle.ports`).
* **Ids**: sysid ``i + 1``, compid 1, MAVLink 2; HEARTBEAT at 1 Hz with
  ``MAV_TYPE_QUADROTOR``, ``MAV_AUTOPILOT_PX4``, PX4's base_mode flags and custom_mode.
* **Streams** (§3): the onboard-link set at PX4's default rates (:data:`ONBOARD_RATES_HZ`)
  and the GCS set with SITL's 50 Hz overrides (:data:`GCS_RATES_HZ`); each link keeps its
  own rates for ``SET_MESSAGE_INTERVAL``. A stream runs only while its source exists
  (no GPS_RAW_INT without GPS; targets only while armed).
* **Commands** (§4): COMMAND_LONG and COMMAND_INT to our sysid (or 0) and compid 1 (or
  0), each ACKed to the requester (every retry too): ARM_DISARM (pre-arm checks, 21196
  forces), DO_SET_MODE (and SET_MODE), NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH,
  DO_FLIGHTTERMINATION, SET/GET_MESSAGE_INTERVAL, REQUEST_MESSAGE,
  REQUEST_AUTOPILOT_CAPABILITIES; anything else is UNSUPPORTED. Commands for another
  system or component are ignored (counted).
* **Parameters** (§4): list/read/set with PX4's bytewise INT32 encoding and
  ``_HASH_CHECK``; controller parameters (``MPC_*``, ``MC_*``) take effect at once.
  MAVLink FTP serves ``@PARAM/param.pck`` (``?withdefaults=1``, ``start``, ``count``) as
  PX4 main's ``mavlink_ftp.cpp`` does (three server-numbered sessions per link); every
  other FTP request gets PX4's NAK at once (see
  :meth:`~infopath_ros.sitl.ftp.FtpService.on_file_transfer_protocol`).
* **Texts** (docs/sitl_ground_station.md): STATUSTEXT is chunked as PX4's stream does
  (:meth:`SimVehicle.statustext`), with PX4's wording, severity and trailing tab:
  "Armed by external command", "Takeoff detected", "Landing detected", "Disarmed by ...",
  "Landing at current position", "Returning to launch", the takeoff altitude texts, and
  mode rejections with PX4's display names (:data:`PX4_MODE_DISPLAY_NAMES`).
* **Takeoff** (:meth:`~infopath_ros.sitl.commander.Commander.takeoff_target`):
  ``takeoff_rule='minimum'`` (default) raises a low altitude to current +
  ``MIS_TAKEOFF_ALT`` as PX4 did before 2023; ``'default'`` is PX4 main. Latitude/longitude
  0, 0 (MAVProxy's "unset") take off here.
* **Offboard** (§5): a stream of setpoints at > 2 Hz (gaps < 0.5 s) running for > 1 s
  makes offboard available; loss for ``COM_OF_LOSS_T`` triggers ``COM_OBL_RC_ACT``.
  SET_POSITION_TARGET_LOCAL_NED (frames LOCAL_NED and BODY_NED) and _GLOBAL_INT honour
  the type_mask ignore bits; SET_ATTITUDE_TARGET is flown as an acceleration.
* **External vision** (§6): VISION_POSITION_ESTIMATE and ODOMETRY (VISION/VIO/UNKNOWN/
  NAIVE) are fused per ``EKF2_EV_CTRL``; ATT_POS_MOCAP and ODOMETRY(MOCAP) go to PX4's
  mocap topic, which EKF2 does not fuse, so they are counted and ignored unless
  ``fuse_mocap=True``.
* **Time**: real time (optionally ``speedup`` times faster) on a background thread, or
  ``lockstep=True``: time moves only in :meth:`SimVehicle.step`.
* **Faults**: ``radio_up = False`` drops every datagram in and out (a cut link); the
  vehicle flies on as PX4 would without its offboard stream (``COM_OF_LOSS_T``).

Decisions where the contract is silent (each is tested):

* The vehicle boots disarmed in AUTO.LOITER (Hold) at the home position, on the ground.
* There is no RC: manual modes (MANUAL, ALTCTL, POSCTL, ACRO, STABILIZED) are
  TEMPORARILY_REJECTED, and the offboard-loss actions 0-2 (Position, Altitude, Stabilized)
  fall back to Hold, as PX4's fallback chain does without manual control. Return (3) and
  Land (4) hold for ``COM_FAIL_ACT_T`` first; Terminate (6) and Disarm (7) act at once.
  A hold-type offboard failsafe clears when setpoints come back (the vehicle returns to
  OFFBOARD); so does a pending Return/Land still in its hold delay.
* Arming is allowed in Hold, Takeoff and (with a live stream) Offboard, on the ground,
  with a valid local position. After an auto-disarm on the ground the mode becomes Hold.
* Estimator (:mod:`~infopath_ros.sitl.estimator`, a complementary filter in error-state
  form, ideal IMU): the estimate is the truth plus a position/velocity/yaw error. GPS
  (10 Hz, ``EKF2_GPS_CTRL``) and external vision pull the estimate onto each measurement
  with gains ``2 zeta w`` and ``w^2`` (``w = 4 rad/s``, ``zeta = 1``) scaled by the time
  since that source's last sample; vision yaw with a 0.5 s time constant. The first
  vision sample when no position aiding was active resets the estimate onto it (as EKF2
  does). Local position is valid while GPS is fused or vision was fused in the last 5 s
  (``EKF2_NOAID_TOUT``); the VISION_POSITION health bit wants vision within 1 s.
* PROTOCOL_VERSION is not in pymavlink's ``common`` dialect, so REQUEST_MESSAGE(300) is
  DENIED. The FTP capability bit stays off although the FTP server runs (PX4 sets it):
  QGC reads the bit and would then try component metadata, which the simulator lacks;
  MAVProxy and pymavlink's ``mavftp`` try FTP without looking at it.
* Commander prints a DO_SET_MODE rejection only for requests from component 190 (as PX4
  does); takeoff and return rejections are always printed, at most once per second.

Code map: :class:`SimVehicle` owns the clock, the links and the dispatch of incoming
messages, and composes one part per concern: :class:`~.physics.Physics` (the true state,
stepped by ``core.dynamics``), :class:`~.estimator.Estimator` (the estimate and the
vision input), :class:`~.commander.Commander` (arming, modes, offboard rules, failsafe,
takeoff/land/return), :class:`~.commands.CommandHandler` (COMMAND_LONG/INT and their
ACKs), :class:`~.setpoints.SetpointInput` (offboard setpoint messages),
:class:`~.param_server.ParamServer` (parameters), :class:`~.ftp.FtpService` (MAVLink
FTP), :class:`~.telemetry.Telemetry` (streams and their rates) and
:class:`~.statustext.StatusTexts`; :mod:`~.links` has the ports and the links.
"""

import errno
import math
import selectors
import threading
import time

import numpy as np

from .commander import Commander, PX4_MODE_DISPLAY_NAMES, TAKEOFF_RULES
from .commands import CommandHandler
from .estimator import Estimator
from .ftp import FtpService
from .links import Link, px4_ports, PX4Ports
from .param_server import param_pck, PARAM_PCK_PATH, ParamServer
from .physics import Physics
from .setpoints import SetpointInput
from .statustext import StatusTexts
from .telemetry import GCS_RATES_HZ, ONBOARD_RATES_HZ, stream_rates, Telemetry
from ..core import dynamics as dyn
from ..core import frames
from ..core.errors import ConfigError
from ..mavlink.link import Codec, mavlink as M, setup_signing

__all__ = ['DEFAULT_HOME', 'GCS_RATES_HZ', 'ONBOARD_RATES_HZ', 'PX4Ports',
           'PX4_MODE_DISPLAY_NAMES', 'SimFleet', 'SimVehicle', 'TAKEOFF_RULES', 'param_pck',
           'px4_ports']

#: PX4 SITL's default home (Zurich, as ``PX4_HOME_LAT/LON/ALT``): lat, lon [deg], alt [m].
DEFAULT_HOME = (47.397742, 8.545594, 488.0)


class _BackgroundRunner:
    """
    Start, stop and ``with`` of the real-time thread of a vehicle or a fleet.

    A subclass sets ``self._thread = None`` and ``self._stop = threading.Event()`` and
    defines ``_loop()`` (the real-time loop, until ``self._stop`` is set), the thread's
    name ``_thread_name`` and ``close()`` (called on leaving a ``with`` block).
    """

    # A class default, so that a constructor failing before it sets ``_thread`` can still
    # close() what it had opened and let its own error (the OSError of a busy port, on
    # which callers retry) through, not an AttributeError.
    _thread = None

    def _refuse_while_running(self):
        """Refuse a manual step while the thread advances the simulation."""
        if self._thread is not None:
            raise RuntimeError('step() while the real-time thread runs; call stop() first')

    def start(self):
        """Run in real time (times ``speedup``) on a background thread (no-op if running)."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name=self._thread_name,
                                        daemon=True)
        self._thread.start()

    def stop(self):
        """Stop the background thread (if running)."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join(timeout=5.0)
            self._thread = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class SimVehicle(_BackgroundRunner):
    """
    One simulated PX4 SITL quadrotor on MAVLink (see the module docstring for the rules).

    Parameters
    ----------
    instance : int
        PX4 instance ``i``: sysid ``i + 1`` and the ports of :func:`px4_ports`.
    bind_host : str
        Address both links bind (loopback by default; never 0.0.0.0 in tests).
    api_port, api_remote_port, gcs_port, gcs_remote_port : int, optional
        Override the instance's ports (0 binds a free port); see :attr:`ports`.
    remote_host : str
        Where the links send before a partner latches (PX4: 127.0.0.1).
    gcs : bool
        Run the GCS link (18570+i -> 14550).
    home : (3,) sequence
        Home and EKF origin: lat, lon [deg], alt [m AMSL].
    lockstep : bool
        Time moves only in :meth:`step`; otherwise :meth:`start` runs it in real time.
    speedup : float
        Real-time factor for :meth:`start`.
    physics_rate_hz : float
        Physics, controller and stream-scheduler rate.
    gps : bool
        Simulate a GPS (outdoor). Without it the vehicle needs external vision for a
        local position (``EKF2_GPS_CTRL`` = 0, ``EKF2_HGT_REF`` = 3).
    fuse_mocap : bool
        Also fuse ATT_POS_MOCAP and ODOMETRY(MOCAP), which PX4's EKF2 ignores.
    params : Mapping[str, float], optional
        PX4 parameter overrides at boot (unknown names raise ConfigError).
    quad : core.dynamics.QuadParams
        Airframe.
    signing_key : bytes, optional
        32-byte MAVLink 2 key: sign everything, accept only signed frames (and HEARTBEAT).
    start_pos_ned : (3,) sequence
        Initial position relative to home [m, NED] (``down`` 0 is the ground).
    rng : numpy.random.Generator, optional
        Noise source; with ``gps_noise_m`` > 0 the GPS is noisy.
    gps_noise_m : float
        GPS position noise standard deviation [m].
    takeoff_rule : {'minimum', 'default'}
        How NAV_TAKEOFF treats its altitude
        (:meth:`~infopath_ros.sitl.commander.Commander.takeoff_target`): ``'minimum'``
        (PX4 up to the 2023 navigator rework: at least ``MIS_TAKEOFF_ALT`` above the
        current altitude, "Using minimum takeoff altitude"), or ``'default'`` (PX4 main: the
        altitude as given, ``MIS_TAKEOFF_ALT`` only when none is given).

    """

    def __init__(self, instance, *, bind_host='127.0.0.1', api_port=None,
                 api_remote_port=None, gcs_port=None, gcs_remote_port=None,
                 remote_host='127.0.0.1', gcs=True, home=DEFAULT_HOME, lockstep=False,
                 speedup=1.0, physics_rate_hz=100.0, gps=True, fuse_mocap=False, params=None,
                 quad=dyn.QuadParams(), signing_key=None, start_pos_ned=(0.0, 0.0, 0.0),
                 rng=None, gps_noise_m=0.0, takeoff_rule='minimum'):
        ports = px4_ports(instance)
        if takeoff_rule not in TAKEOFF_RULES:
            raise ConfigError('takeoff_rule', takeoff_rule, f'must be one of {TAKEOFF_RULES}')
        self.instance = int(instance)
        self.sysid = self.instance + 1
        self.compid = 1
        self.lockstep = bool(lockstep)
        self.speedup = float(speedup)
        if not (self.speedup > 0.0 and math.isfinite(self.speedup)):
            raise ConfigError('speedup', speedup, 'must be a finite number > 0')
        rate = float(physics_rate_hz)
        if not (20.0 <= rate <= 2000.0):
            raise ConfigError('physics_rate_hz', physics_rate_hz, 'must be in [20, 2000]')
        self.dt = 1.0 / rate
        h = np.asarray(home, dtype=float)
        if h.shape != (3,) or not np.all(np.isfinite(h)) or abs(h[0]) > 90 or abs(h[1]) > 180:
            raise ConfigError('home', home, 'must be lat [-90, 90], lon [-180, 180], alt')
        self.origin = tuple(float(x) for x in h)
        self.gps = bool(gps)
        self.fuse_mocap = bool(fuse_mocap)
        self.gps_noise_m = float(gps_noise_m)
        self.param_server = ParamServer(self, params)
        self._signing_key = signing_key

        self.stats = {'datagrams': 0, 'messages': 0, 'malformed': 0, 'ignored_target': 0,
                      'dropped_no_partner': 0, 'handler_errors': 0, 'sent': 0,
                      'mocap_ignored': 0, 'vision_fused': 0, 'rejected_setpoints': 0,
                      'send_errors': 0, 'overruns': 0, 'radio_dropped': 0,
                      'ftp_requests': 0, 'ftp_naks': 0}
        self.texts = StatusTexts(self.send)
        #: False cuts every link of the vehicle both ways (a radio out of range, a broken
        #: cable): a fault to inject, as a simulator's failure plugin would.
        self.radio_up = True

        self.links = []
        try:
            self.api = self._open_link('api', bind_host,
                                       ports.api_local if api_port is None else api_port,
                                       (remote_host, ports.api_remote if api_remote_port
                                        is None else api_remote_port), ONBOARD_RATES_HZ)
            self.gcs = None
            if gcs:
                self.gcs = self._open_link('gcs', bind_host,
                                           ports.gcs_local if gcs_port is None else gcs_port,
                                           (remote_host, ports.gcs_remote if gcs_remote_port
                                            is None else gcs_remote_port), GCS_RATES_HZ)
        except OSError:
            self.close()
            raise

        self.t = 0.0
        p0 = np.asarray(start_pos_ned, dtype=float)
        self.physics = Physics(p0, quad, self.dt)
        self.estimator = Estimator(self, rng if rng is not None
                                   else np.random.default_rng(self.instance))
        self.commander = Commander(self, p0, takeoff_rule)
        self.telemetry = Telemetry(self)
        self.commands = CommandHandler(self)
        self.setpoints = SetpointInput(self)
        self.ftp = FtpService(self)
        self._handlers = {
            M.MAVLINK_MSG_ID_COMMAND_LONG: self.commands.on_command,
            M.MAVLINK_MSG_ID_COMMAND_INT: self.commands.on_command,
            M.MAVLINK_MSG_ID_SET_MODE: self.commands.on_set_mode,
            M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED:
                self.setpoints.on_position_target_local,
            M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT:
                self.setpoints.on_position_target_global,
            M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET: self.setpoints.on_attitude_target,
            M.MAVLINK_MSG_ID_VISION_POSITION_ESTIMATE: self.estimator.on_vision_position,
            M.MAVLINK_MSG_ID_ATT_POS_MOCAP: self.estimator.on_mocap,
            M.MAVLINK_MSG_ID_ODOMETRY: self.estimator.on_odometry,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: self.param_server.on_request_list,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_READ: self.param_server.on_request_read,
            M.MAVLINK_MSG_ID_PARAM_SET: self.param_server.on_set,
            M.MAVLINK_MSG_ID_PING: self._on_ping,
            M.MAVLINK_MSG_ID_TIMESYNC: self._on_timesync,
            M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: self._on_mission_request_list,
            M.MAVLINK_MSG_ID_SETUP_SIGNING: self._on_setup_signing,
            M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: self.ftp.on_file_transfer_protocol,
        }
        self._lock = threading.RLock()
        self._thread = None
        self._stop = threading.Event()

    # ------------------------------------------------------------------ links and I/O
    def _open_link(self, name, host, port, remote, rates):
        codec = Codec(self.sysid, self.compid, signing_key=self._signing_key,
                      link_id=len(self.links))
        link = Link.bind(name, host, port, remote, codec, stream_rates(rates))
        self.links.append(link)
        return link

    @property
    def ports(self):
        """Return ``{'api': (host, port), 'api_remote': ..., 'gcs': ..., 'gcs_remote': ...}``."""
        out = {'api': self.api.address, 'api_remote': self.api.default_remote}
        if self.gcs is not None:
            out.update(gcs=self.gcs.address, gcs_remote=self.gcs.default_remote)
        return out

    def partner(self, link='api'):
        """Return the latched partner address of ``link`` ('api' or 'gcs'), or None."""
        return self.api.partner if link == 'api' else self.gcs.partner

    def _drain(self, link, max_datagrams=256):
        for _ in range(max_datagrams):
            try:
                data, addr = link.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                # ICMP port-unreachable for an earlier send, reported on this socket.
                continue
            if not self.radio_up:
                self.stats['radio_dropped'] += 1
                continue
            self._on_datagram(link, data, addr)

    def poll(self):
        """Process every datagram waiting on the vehicle's sockets (non-blocking)."""
        for link in self.links:
            self._drain(link)

    def _on_datagram(self, link, data, addr):
        self.stats['datagrams'] += 1
        if not link.latch(addr, self.t):
            self.stats['dropped_no_partner'] += 1
            return
        before = link.codec.bad_count
        msgs = link.codec.parse_buffer(data)
        self.stats['malformed'] += link.codec.bad_count - before
        for msg in msgs:
            self.stats['messages'] += 1
            handler = self._handlers.get(msg.get_msgId())
            if handler is None:
                continue
            try:
                handler(link, msg)
            except Exception:  # a hostile but well-formed message must not stop the sim.
                self.stats['handler_errors'] += 1

    def send(self, link, msg, dest=None):
        """Send ``msg`` on ``link`` (to its partner or default remote unless ``dest``)."""
        if not self.radio_up:
            self.stats['radio_dropped'] += 1
            return
        try:
            data = link.codec.pack(msg)
        except Exception:
            self.stats['send_errors'] += 1
            return
        try:
            link.sock.sendto(data, dest or link.destination())
            self.stats['sent'] += 1
        except OSError as exc:
            if exc.errno not in (errno.ECONNREFUSED, errno.EAGAIN, errno.ENOBUFS):
                self.stats['send_errors'] += 1

    def send_all(self, msg):
        """Send ``msg`` on every link."""
        for link in self.links:
            self.send(link, msg)

    def for_me(self, target_system, target_component):
        """Return whether a message targets this vehicle (or broadcast); count it if not."""
        ok = (target_system in (0, self.sysid)) and (target_component in (0, self.compid))
        if not ok:
            self.stats['ignored_target'] += 1
        return ok

    def statustext(self, severity, text):
        """
        Send a text on every link as PX4's STATUSTEXT stream does; keep it in :attr:`statustexts`.

        See :meth:`~infopath_ros.sitl.statustext.StatusTexts.send` (cut at 126 bytes, chunks
        of 50 sharing the link's next id, an empty chunk after a text of 50 or 100 bytes).

        Parameters
        ----------
        severity : int
            MAV_SEVERITY (0 emergency .. 7 debug).
        text : str
            The message; PX4 texts that also exist as events end in a tab, as PX4 sends them.

        """
        self.texts.send(self.links, self.t, severity, text)

    @property
    def statustexts(self):
        """Return the last 100 texts as ``(t [s], severity, text)``."""
        return self.texts.log

    # ------------------------------------------------------------------ time
    def step(self, duration_s):
        """
        Advance simulated time by ``duration_s`` (lockstep), handling I/O every tick.

        Parameters
        ----------
        duration_s : float
            Whole ticks of ``1 / physics_rate_hz`` are run (at least one).

        """
        self._refuse_while_running()
        n = max(1, int(round(float(duration_s) / self.dt)))
        for _ in range(n):
            self.poll()
            self._tick()
        self.poll()

    def advance_to(self, t_s):
        """Run every tick due up to simulated time ``t_s`` (used by the real-time loop)."""
        while self.t + self.dt <= t_s + 1e-9:
            self._tick()

    def _tick(self):
        with self._lock:
            cmd = self.commander
            cmd.update()
            sp, ctrl = cmd.mode_setpoint()
            est = None if self.estimator.exact() else self.estimator.estimate()
            self.physics.step(sp, ctrl, armed=cmd.armed,
                              powered=cmd.armed and not cmd.terminated, estimate=est)
            self.t += self.dt
            self.estimator.tick()
            self.telemetry.send_due()

    @property
    def _thread_name(self):
        return f'sitl-{self.instance}'

    def _loop(self):
        _run_loop([self], self.speedup, self._stop, None)

    def close(self):
        """Stop and close the sockets."""
        self.stop()
        for link in self.links:
            link.sock.close()

    # ------------------------------------------------------------------ state access
    def true_state(self):
        """Return the ground-truth :class:`~infopath_ros.core.dynamics.QuadState` (NED/FRD)."""
        return self.physics.state

    def true_pose_enu(self):
        """Return the true ``(position [m, ENU], q_enu_flu [w, x, y, z])`` relative to home."""
        s = self.physics.state
        return frames.ned_to_enu(s.pos), frames.quat_ned_frd_to_enu_flu(s.q)

    def estimate(self):
        """Return the estimated state the controller flies on (NED/FRD)."""
        return self.estimator.estimate()

    @property
    def armed(self):
        """Return whether the vehicle is armed."""
        return self.commander.armed

    @property
    def mode(self):
        """Return the current PX4 mode name (the nav_state the HEARTBEAT reports)."""
        return self.commander.nav

    @property
    def failsafe_active(self):
        """Return True while a failsafe overrides the user's mode."""
        return self.commander.failsafe is not None

    @property
    def params(self):
        """Return the parameter table ``name -> [MAV_PARAM_TYPE, value]``."""
        return self.param_server.table

    @property
    def ctrl(self):
        """Return the controller parameters the parameters give (``MPC_*``, ``MC_*``)."""
        return self.param_server.ctrl

    def param(self, name):
        """Return the value of a PX4 parameter."""
        return self.param_server[name]

    def param_pck(self, path=PARAM_PCK_PATH):
        """
        Return the bytes PX4 would serve for ``@PARAM/param.pck[?start=&count=&withdefaults=]``.

        Raises ValueError for another path or a query PX4 refuses (start past the end,
        count >= 65535, withdefaults not 0/1).
        """
        return self.param_server.pck(path)

    # ------------------------------------------------------------------ other messages
    def _on_ping(self, link, msg):
        if msg.target_system == 0 and msg.target_component == 0:
            self.send(link, M.MAVLink_ping_message(msg.time_usec, msg.seq,
                                                   msg.get_srcSystem(),
                                                   msg.get_srcComponent()))

    def _on_timesync(self, link, msg):
        if msg.tc1 == 0:
            self.send(link, M.MAVLink_timesync_message(int(self.t * 1e9), msg.ts1))

    def _on_mission_request_list(self, link, msg):
        if not self.for_me(msg.target_system, msg.target_component):
            return
        self.send(link, M.MAVLink_mission_count_message(msg.get_srcSystem(),
                                                        msg.get_srcComponent(), 0,
                                                        msg.mission_type))

    def _on_setup_signing(self, link, msg):
        if not self.for_me(msg.target_system, msg.target_component):
            return
        key = bytes(msg.secret_key)
        for i, lk in enumerate(self.links):
            setup_signing(lk.codec.mav, key, link_id=i,
                          timestamp=msg.initial_timestamp or None)


def _run_loop(vehicles, speedup, stop, duration_s, *, lockstep=False, on_advance=None):
    """
    Drive vehicles on one thread: a selector for the sockets, a deadline for the ticks.

    ``on_advance()``, if given, is called after every pass that advanced the simulated
    clock (the shared-state copy of :mod:`~infopath_ros.sitl.fleet_process`).
    """
    sel = selectors.DefaultSelector()
    for v in vehicles:
        for link in v.links:
            sel.register(link.sock, selectors.EVENT_READ, (v, link))
    try:
        t0_wall = time.monotonic()
        t0_sim = min(v.t for v in vehicles)
        dt = min(v.dt for v in vehicles)
        last_due = None
        while not stop.is_set():
            if lockstep:
                for v in vehicles:
                    v.poll()
                    v._tick()
                if on_advance is not None:
                    on_advance()
                now_sim = t0_sim + min(v.t - t0_sim for v in vehicles)
                if duration_s is not None and now_sim - t0_sim >= duration_s:
                    break
                continue
            now_sim = t0_sim + (time.monotonic() - t0_wall) * speedup
            if duration_s is not None and now_sim - t0_sim >= duration_s:
                for v in vehicles:
                    v.advance_to(t0_sim + duration_s)
                break
            for v in vehicles:
                if now_sim - v.t > 0.5:
                    # Far behind (CPU starved): skip ahead instead of a catch-up burst.
                    v.stats['overruns'] += 1
                    v.t = now_sim - dt
                v.advance_to(now_sim)
            next_due = min(v.t + v.dt for v in vehicles)
            if on_advance is not None and next_due != last_due:
                last_due = next_due
                on_advance()
            timeout = max(0.0, (next_due - now_sim) / speedup)
            for key, _ in sel.select(min(timeout, 0.1)):
                veh, link = key.data
                veh._drain(link)
    finally:
        sel.close()


class SimFleet(_BackgroundRunner):
    """
    Several :class:`SimVehicle` instances driven by one thread.

    Parameters
    ----------
    n : int
        Number of vehicles; instances ``first_instance .. first_instance + n - 1``.
    first_instance : int
        Instance number of the first vehicle.
    lockstep : bool
        Time moves only in :meth:`step` (or as fast as possible in :meth:`run`).
    speedup : float
        Real-time factor.
    **vehicle_kwargs
        Passed to every :class:`SimVehicle` (per-vehicle port overrides are refused when
        ``n > 1``).

    """

    def __init__(self, n, *, first_instance=0, lockstep=False, speedup=1.0,
                 **vehicle_kwargs):
        n = int(n)
        if n < 1:
            raise ConfigError('instances', n, 'must be >= 1')
        if n > 1:
            for k in ('api_port', 'gcs_port'):
                if vehicle_kwargs.get(k) not in (None, 0):
                    raise ConfigError(k, vehicle_kwargs[k], 'a fixed port needs n == 1')
        self.lockstep = bool(lockstep)
        self.speedup = float(speedup)
        self.vehicles = []
        try:
            for i in range(n):
                self.vehicles.append(SimVehicle(first_instance + i, lockstep=lockstep,
                                                speedup=speedup, **vehicle_kwargs))
        except Exception:
            self.close()
            raise
        self._thread = None
        self._stop = threading.Event()

    def __len__(self):
        return len(self.vehicles)

    def __getitem__(self, i):
        return self.vehicles[i]

    def step(self, duration_s):
        """Advance every vehicle by ``duration_s`` of simulated time, tick by tick."""
        self._refuse_while_running()
        dt = min(v.dt for v in self.vehicles)
        for _ in range(max(1, int(round(float(duration_s) / dt)))):
            for v in self.vehicles:
                v.poll()
                v._tick()
        for v in self.vehicles:
            v.poll()

    def run(self, duration_s=None, stop_event=None):
        """
        Run on the calling thread until ``duration_s`` of simulated time or ``stop_event``.

        In lockstep mode time runs as fast as the CPU allows.
        """
        _run_loop(self.vehicles, self.speedup, stop_event or self._stop, duration_s,
                  lockstep=self.lockstep)

    _thread_name = 'sitl-fleet'

    def _loop(self):
        self.run()

    def close(self):
        """Stop and close every vehicle."""
        self.stop()
        for v in self.vehicles:
            v.close()
