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
The commander of a simulated PX4 vehicle: arming, modes, offboard rules, failsafe, auto modes.

What PX4's Commander and Navigator decide (PX4_MAVLINK.md §4-5, docs/sitl_ground_station.md),
with the decisions where the contract is silent (the module docstring of :mod:`.vehicle`):

* **Arming** in Hold, Takeoff and (with a live stream) Offboard, on the ground, with a
  valid local position; the auto-disarms ``COM_DISARM_PRFLT`` and ``COM_DISARM_LAND``.
* **Modes**: manual modes are TEMPORARILY_REJECTED (no RC); Mission, Follow Target,
  Precision Landing and Orbit too; rejections print PX4's text at most once per second.
* **Offboard**: a stream of setpoints at > 2 Hz (gaps < 0.5 s) running for > 1 s makes
  offboard available; loss for ``COM_OF_LOSS_T`` triggers ``COM_OBL_RC_ACT``.
* **Takeoff, Land, Return**: the state machines of the auto modes and their setpoints
  (:meth:`Commander.mode_setpoint`); the takeoff altitude rules (:meth:`Commander.takeoff_target`).
"""

from dataclasses import replace
import math

import numpy as np

from ..core import dynamics as dyn
from ..core import frames
from ..mavlink.link import mavlink as M, px4_custom_mode, PX4_MODES

MANUAL_MODES = frozenset({'MANUAL', 'ALTCTL', 'POSCTL', 'ACRO', 'STABILIZED'})
_AUTO_ALWAYS_REJECTED = frozenset({'AUTO.MISSION', 'AUTO.FOLLOW_TARGET', 'AUTO.PRECLAND',
                                   'POSCTL.ORBIT'})
# AUTO sub modes Commander's DO_SET_MODE switch does not know ("Unsupported auto mode").
_UNSUPPORTED_AUTO = frozenset({'AUTO.READY', 'AUTO.VTOL_TAKEOFF'})

#: The names PX4 shows for its modes in texts (commander ``ModeUtil/conversions.hpp``,
#: ``mode_util::nav_state_names``), e.g. "Switching to Position is currently not available".
PX4_MODE_DISPLAY_NAMES = {
    'MANUAL': 'Manual', 'ALTCTL': 'Altitude', 'POSCTL': 'Position', 'POSCTL.ORBIT': 'Orbit',
    'AUTO.TAKEOFF': 'Takeoff', 'AUTO.LOITER': 'Hold',
    'AUTO.MISSION': 'Mission', 'AUTO.RTL': 'Return', 'AUTO.LAND': 'Land',
    'AUTO.FOLLOW_TARGET': 'Follow Target', 'AUTO.PRECLAND': 'Precision Landing',
    'AUTO.VTOL_TAKEOFF': 'VTOL Takeoff', 'ACRO': 'Acro', 'OFFBOARD': 'Offboard',
    'STABILIZED': 'Stabilized',
}
TAKEOFF_RULES = ('minimum', 'default')
_ARMABLE_MODES = frozenset({'AUTO.LOITER', 'AUTO.TAKEOFF', 'OFFBOARD'})

_SP_GAP_S = 0.5         # > 2 Hz: consecutive setpoints less than 0.5 s apart
_SP_WARMUP_S = 1.0      # the stream must have run for > 1 s
_NAN3 = (float('nan'),) * 3


class Commander:
    """
    The flight state of one vehicle: armed, mode, failsafe, offboard stream, home.

    Parameters
    ----------
    vehicle : SimVehicle
        Its clock, truth (``physics.state``), estimator, parameters, ``origin`` and
        STATUSTEXT.
    start_pos_ned : (3,) array
        Where the vehicle boots [m, NED]: the first home and Hold setpoint.
    takeoff_rule : {'minimum', 'default'}
        How NAV_TAKEOFF treats its altitude (:meth:`takeoff_target`).

    """

    def __init__(self, vehicle, start_pos_ned, takeoff_rule):
        self.vehicle = vehicle
        self.takeoff_rule = takeoff_rule
        self.armed = False
        self.terminated = False
        #: The PX4 mode the vehicle flies (the nav_state of the HEARTBEAT).
        self.nav = 'AUTO.LOITER'
        #: The mode the user asked for (a failsafe overrides ``nav`` but not this).
        self.user_mode = 'AUTO.LOITER'
        self.failsafe = None
        self.hold_sp = dyn.Setpoint.hold(start_pos_ned, 0.0)
        self.mode_data = {}
        self._armed_at = 0.0
        self._took_off = False
        self._landed_since = 0.0
        self._was_landed = bool(vehicle.physics.state.landed)
        self._last_reject_print = -math.inf
        self._sp_last = -math.inf
        self._sp_stream_start = -math.inf
        self._sp_received = None
        self._offboard_sp = None
        self.home_ned = start_pos_ned.copy()
        self.home_geo = vehicle.origin

    # ------------------------------------------------------------------ checks
    def offboard_available(self):
        """Return whether the setpoint stream is live (> 2 Hz for > 1 s) with a position."""
        t = self.vehicle.t
        return (t - self._sp_last < _SP_GAP_S
                and t - self._sp_stream_start > _SP_WARMUP_S
                and self.vehicle.estimator.local_position_valid())

    def arm_check(self):
        """Return ``None`` when arming is allowed, else the PX4-style reason."""
        if not self.vehicle.physics.state.landed:
            return 'vehicle not landed'
        if not self.vehicle.estimator.local_position_valid():
            return 'no local position'
        if self.nav not in _ARMABLE_MODES:
            return f'not allowed in {PX4_MODE_DISPLAY_NAMES[self.nav]}'
        if self.nav == 'OFFBOARD' and not self.offboard_available():
            return 'no offboard signal'
        return None

    # ------------------------------------------------------------------ modes
    def enter_mode(self, name, *, user=True, takeoff=_NAN3):
        """Switch to mode ``name`` (``user``: the user's choice, which ends a failsafe)."""
        est = self.vehicle.estimator.estimate()
        if user:
            self.user_mode = name
            self.failsafe = None
        self.nav = name
        self.hold_sp = dyn.Setpoint.hold(est.pos, est.yaw)
        self.mode_data = {'entered': self.vehicle.t, 'stage': 0}
        if name == 'OFFBOARD':
            # Setpoints before the switch only refreshed proof of life (PX4_MAVLINK §5).
            self._offboard_sp = None
        if name == 'AUTO.TAKEOFF':
            self.mode_data['target'] = self.takeoff_target(est, *takeoff)

    def takeoff_target(self, est, alt_amsl, lat, lon):
        """
        Return the takeoff target [m, NED] for a requested AMSL altitude and lat/lon (NaN: none).

        Altitude, by :attr:`takeoff_rule` (both copy ``src/modules/navigator/takeoff.cpp``,
        ``Takeoff::set_takeoff_position``):

        * ``'minimum'`` (PX4 before PR #20908, 2023): the floor is the current altitude +
          ``MIS_TAKEOFF_ALT``. No altitude: climb to the floor, INFO "Using minimum takeoff
          altitude: 2.50 m". An altitude more than 0.1 m below the floor is raised to it
          with the same text as CRITICAL.
        * ``'default'`` (PX4 main): no altitude: current + ``MIS_TAKEOFF_ALT``, INFO "Using
          default takeoff altitude: 2.5 m"; an altitude is used as given.

        Both: a target below the current altitude becomes the current altitude, CRITICAL
        "Already higher than takeoff altitude".

        Position (``src/modules/navigator/navigator_main.cpp``, ``VEHICLE_CMD_NAV_TAKEOFF``):
        lat/lon both finite -> that point; otherwise the current position. A pair of exact
        zeros is the current position as well: MAVProxy and other MAVLink tools send 0 for
        "unset", and PX4 main treats a zero-initialised pair that way since PR #28792 (2026;
        older PX4 flew to 0 N 0 E, which this simulator does not copy).
        """
        v = self.vehicle
        origin = v.origin
        cur_alt = origin[2] - float(est.pos[2])
        mis = v.param('MIS_TAKEOFF_ALT')
        if self.takeoff_rule == 'minimum':
            floor = cur_alt + mis
            if math.isfinite(alt_amsl):
                target = alt_amsl
                if target < floor:
                    if target < floor - 0.1:
                        v.statustext(M.MAV_SEVERITY_CRITICAL,
                                     f'Using minimum takeoff altitude: {mis:.2f} m\t')
                    target = floor
            else:
                target = floor
                v.statustext(M.MAV_SEVERITY_INFO,
                             f'Using minimum takeoff altitude: {mis:.2f} m\t')
        elif math.isfinite(alt_amsl):
            target = alt_amsl
        else:
            target = cur_alt + mis
            v.statustext(M.MAV_SEVERITY_INFO, f'Using default takeoff altitude: {mis:.1f} m\t')
        if target < cur_alt:
            target = cur_alt
            v.statustext(M.MAV_SEVERITY_CRITICAL, 'Already higher than takeoff altitude\t')
        north, east = float(est.pos[0]), float(est.pos[1])
        if math.isfinite(lat) and math.isfinite(lon) and not (lat == 0.0 and lon == 0.0):
            ned = frames.geodetic_to_ned(lat, lon, origin[2], *origin)
            north, east = float(ned[0]), float(ned[1])
        return np.array([north, east, origin[2] - target])

    def reject_mode(self, name):
        """PX4 ``Commander::printRejectMode``: CRITICAL text, at most once per second."""
        v = self.vehicle
        if v.t - self._last_reject_print > 1.0:
            self._last_reject_print = v.t
            v.statustext(M.MAV_SEVERITY_CRITICAL, f'Switching to {PX4_MODE_DISPLAY_NAMES[name]}'
                                                  ' is currently not available\t')

    def set_mode_request(self, name, *, announce=True):
        """
        Return the MAV_RESULT of a mode change request (and apply it if accepted).

        ``announce``: print PX4's rejection text (Commander prints it for DO_SET_MODE only
        when the request came from component 190, MAV_COMP_ID_MISSIONPLANNER).
        """
        if name in _UNSUPPORTED_AUTO:
            # Commander DO_SET_MODE: an AUTO sub mode outside its switch.
            self.vehicle.statustext(M.MAV_SEVERITY_CRITICAL, 'Unsupported auto mode\t')
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        if (name in MANUAL_MODES or name in _AUTO_ALWAYS_REJECTED
                or (name == 'OFFBOARD' and not self.offboard_available())
                or (name in ('AUTO.LOITER', 'AUTO.TAKEOFF', 'AUTO.RTL')
                    and not self.vehicle.estimator.local_position_valid())):
            if announce:
                self.reject_mode(name)
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        if name == self.nav and self.failsafe is None:
            self.user_mode = name
            return M.MAV_RESULT_ACCEPTED
        self.enter_mode(name)
        return M.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ commands
    def request_arm(self, force):
        """Return the MAV_RESULT of an arm request (``force``: skip the pre-arm checks)."""
        v = self.vehicle
        if self.armed:
            return M.MAV_RESULT_ACCEPTED
        reason = None if force else self.arm_check()
        if reason is not None:
            v.statustext(M.MAV_SEVERITY_CRITICAL, f'Arming denied: {reason}')
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        self.arm()
        # Commander::arm (reason command_external: the command came over MAVLink).
        v.statustext(M.MAV_SEVERITY_INFO, 'Armed by external command\t')
        return M.MAV_RESULT_ACCEPTED

    def request_disarm(self, force):
        """Return the MAV_RESULT of a disarm request (``force``: also in the air)."""
        if not self.armed:
            return M.MAV_RESULT_ACCEPTED
        if not self.vehicle.physics.state.landed and not force:
            self.vehicle.statustext(M.MAV_SEVERITY_CRITICAL, 'Disarming denied: not landed')
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        self.disarm('external command')
        return M.MAV_RESULT_ACCEPTED

    def arm(self):
        """Arm (no checks); on the ground the home moves to the current position."""
        v = self.vehicle
        self.armed = True
        self.terminated = False
        self._armed_at = v.t
        self._took_off = False
        if v.physics.state.landed:
            est = v.estimator.estimate()
            self.home_ned = est.pos.copy()
            lat, lon, alt = frames.ned_to_geodetic(est.pos, *v.origin)
            self.home_geo = (float(lat), float(lon), float(alt))
            if self.nav == 'AUTO.LOITER':
                self.hold_sp = dyn.Setpoint.hold(est.pos, est.yaw)

    def disarm(self, reason):
        """Disarm, announced as PX4 does ("Disarmed by <reason>")."""
        self.armed = False
        self.failsafe = None
        self.vehicle.statustext(M.MAV_SEVERITY_INFO, f'Disarmed by {reason}\t')
        if self.nav in ('AUTO.LAND', 'AUTO.RTL', 'AUTO.TAKEOFF') \
                and self.vehicle.physics.state.landed:
            self.enter_mode('AUTO.LOITER')

    def takeoff(self, alt_amsl, lat, lon, yaw_deg):
        """Return the MAV_RESULT of NAV_TAKEOFF (Commander switches, Navigator sets the target)."""
        if not self.vehicle.estimator.local_position_valid():
            self.reject_mode('AUTO.TAKEOFF')
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        if abs(lat) > 90.0 or abs(lon) > 180.0:
            return M.MAV_RESULT_DENIED  # not a position on Earth
        self.enter_mode('AUTO.TAKEOFF', takeoff=(alt_amsl, lat, lon))
        self._set_hold_yaw(yaw_deg)
        return M.MAV_RESULT_ACCEPTED

    def land(self, yaw_deg):
        """Return the MAV_RESULT of NAV_LAND (land at the current position)."""
        self.enter_mode('AUTO.LAND')
        self.vehicle.statustext(M.MAV_SEVERITY_INFO, 'Landing at current position\t')
        self._set_hold_yaw(yaw_deg)
        return M.MAV_RESULT_ACCEPTED

    def _set_hold_yaw(self, yaw_deg):
        if math.isfinite(yaw_deg):
            self.hold_sp = dyn.Setpoint.hold(self.hold_sp.pos, math.radians(yaw_deg))

    def return_to_launch(self):
        """Return the MAV_RESULT of NAV_RETURN_TO_LAUNCH."""
        if not self.vehicle.estimator.local_position_valid():
            self.reject_mode('AUTO.RTL')
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        self.enter_mode('AUTO.RTL')
        self.vehicle.statustext(M.MAV_SEVERITY_INFO, 'Returning to launch\t')
        return M.MAV_RESULT_ACCEPTED

    def terminate(self):
        """Flight termination: motors off for good (until the next arm)."""
        self.terminated = True
        self.armed = False
        self.vehicle.statustext(M.MAV_SEVERITY_EMERGENCY, 'Flight termination active')

    def accept_setpoint(self, sp):
        """Take an offboard setpoint: proof of life of the stream, flown in OFFBOARD."""
        v = self.vehicle
        vals = np.concatenate([sp.pos, sp.vel, sp.acc, [sp.yaw, sp.yaw_rate]])
        if np.any(np.isinf(vals)) or not np.any(np.isfinite(vals[:9])):
            # Nothing to control, or an infinite field PX4 would also drop.
            v.stats['rejected_setpoints'] += 1
            return
        if v.t - self._sp_last >= _SP_GAP_S:
            self._sp_stream_start = v.t
        self._sp_last = v.t
        self._sp_received = sp
        if self.nav == 'OFFBOARD':
            self._offboard_sp = sp

    # ------------------------------------------------------------------ the tick
    def update(self):
        """Run one tick of Commander: land detector, auto-disarm, offboard loss, auto modes."""
        v = self.vehicle
        t = v.t
        s = v.physics.state
        # Commander::landDetectorUpdate: the land detector's edges, announced while armed.
        if s.landed != self._was_landed:
            self._was_landed = bool(s.landed)
            if self.armed:
                v.statustext(M.MAV_SEVERITY_INFO, 'Landing detected\t' if s.landed
                             else 'Takeoff detected\t')
        if self.armed and not s.landed:
            self._took_off = True
        if self.armed:
            if s.landed:
                if self._landed_since is None:
                    self._landed_since = t
            else:
                self._landed_since = None
            prflt = v.param('COM_DISARM_PRFLT')
            land = v.param('COM_DISARM_LAND')
            if not self._took_off and prflt > 0 and t - self._armed_at > prflt:
                self.disarm('auto preflight disarming')
            elif (self._took_off and land > 0 and self._landed_since is not None
                  and t - self._landed_since > land):
                self.disarm('landing')
        # Offboard loss.
        lost = t - self._sp_last > v.param('COM_OF_LOSS_T')
        if self.nav == 'OFFBOARD' and lost:
            if not self.armed:
                self.enter_mode('AUTO.LOITER')
            else:
                self._start_failsafe()
        fs = self.failsafe
        if fs is not None:
            if not lost and fs['resumable'] and self.user_mode == 'OFFBOARD' and self.armed:
                v.statustext(M.MAV_SEVERITY_INFO, 'Offboard signal regained')
                self.failsafe = None
                self.nav = 'OFFBOARD'
                self._offboard_sp = self._sp_received
            elif fs['pending'] is not None and t - fs['t0'] >= v.param('COM_FAIL_ACT_T'):
                self.enter_mode(fs['pending'], user=False)
                fs['pending'] = None
                fs['resumable'] = False
        # Auto modes' own transitions.
        if self.nav == 'AUTO.TAKEOFF' and self.armed:
            target = self.mode_data['target']
            if abs(s.pos[2] + v.estimator.err_p[2] - target[2]) < 0.1:
                yaw = self.hold_sp.yaw
                self.enter_mode('AUTO.LOITER', user=self.failsafe is None)
                self.hold_sp = dyn.Setpoint.hold(target, yaw)
        if self.nav == 'AUTO.RTL' and self.armed:
            self._rtl_progress()

    def _start_failsafe(self):
        v = self.vehicle
        action = int(v.param('COM_OBL_RC_ACT'))
        v.statustext(M.MAV_SEVERITY_CRITICAL, 'Failsafe activated: no offboard signal')
        if action in (6, 7):
            self.armed = False
            if action == 6:
                self.terminated = True
            self.failsafe = None
            self.nav = 'AUTO.LOITER'
            return
        pending = {3: 'AUTO.RTL', 4: 'AUTO.LAND'}.get(action)
        self.enter_mode('AUTO.LOITER', user=False)
        self.failsafe = {'action': action, 'pending': pending, 't0': v.t, 'resumable': True}
        if pending is not None and v.param('COM_FAIL_ACT_T') <= 0.0:
            self.enter_mode(pending, user=False)
            self.failsafe['pending'] = None
            self.failsafe['resumable'] = False

    def _rtl_progress(self):
        md = self.mode_data
        est = self.vehicle.estimator.estimate()
        home = self.home_ned
        rtl_d = min(est.pos[2], home[2] - self.vehicle.param('RTL_RETURN_ALT'))
        if md['stage'] == 0:
            md['alt_d'] = rtl_d
            md['stage'] = 1
        if md['stage'] == 1 and abs(est.pos[2] - md['alt_d']) < 0.3:
            md['stage'] = 2
        if md['stage'] == 2 and math.hypot(est.pos[0] - home[0], est.pos[1] - home[1]) < 0.3 \
                and np.linalg.norm(est.vel) < 0.3:
            md['stage'] = 3

    def mode_setpoint(self):
        """Return ``(setpoint, controller params)`` of the current mode."""
        v = self.vehicle
        ctrl = v.ctrl
        nav = self.nav
        if nav == 'OFFBOARD':
            sp = self._offboard_sp
            return (sp if sp is not None else self.hold_sp), ctrl
        if nav == 'AUTO.TAKEOFF':
            target = self.mode_data['target']
            tko = min(v.param('MPC_TKO_SPEED'), ctrl.z_vel_max_up)
            return (dyn.Setpoint.hold(target, self.hold_sp.yaw),
                    replace(ctrl, z_vel_max_up=tko))
        if nav == 'AUTO.LAND':
            hp = self.hold_sp.pos
            return (dyn.Setpoint(pos=[hp[0], hp[1], np.nan],
                                 vel=[np.nan, np.nan, v.param('MPC_LAND_SPEED')],
                                 yaw=self.hold_sp.yaw), ctrl)
        if nav == 'AUTO.RTL':
            md = self.mode_data
            home = self.home_ned
            yaw = self.hold_sp.yaw
            cruise = replace(ctrl, xy_vel_max=min(ctrl.xy_vel_max, v.param('MPC_XY_CRUISE')))
            if md.get('stage', 0) <= 1:
                hp = self.hold_sp.pos
                return dyn.Setpoint.hold([hp[0], hp[1], md.get('alt_d', hp[2])], yaw), ctrl
            if md['stage'] == 2:
                return dyn.Setpoint.hold([home[0], home[1], md['alt_d']], yaw), cruise
            return (dyn.Setpoint(pos=[home[0], home[1], np.nan],
                                 vel=[np.nan, np.nan, v.param('MPC_LAND_SPEED')],
                                 yaw=yaw), ctrl)
        return self.hold_sp, ctrl

    # ------------------------------------------------------------------ reported state
    def base_mode(self):
        """Return the HEARTBEAT base_mode flags PX4 sets for the current state."""
        bm = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            bm |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if self.nav in MANUAL_MODES or self.nav == 'POSCTL.ORBIT':
            bm |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
        elif self.nav == 'OFFBOARD':
            bm |= M.MAV_MODE_FLAG_STABILIZE_ENABLED
        elif self.nav.startswith('AUTO.'):
            bm |= (M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
                   | M.MAV_MODE_FLAG_GUIDED_ENABLED)
        return bm

    def custom_mode(self):
        """Return the HEARTBEAT custom_mode of the current mode."""
        return px4_custom_mode(*PX4_MODES[self.nav])

    def system_status(self):
        """Return the HEARTBEAT MAV_STATE."""
        if self.terminated:
            return M.MAV_STATE_FLIGHT_TERMINATION
        if self.armed:
            return M.MAV_STATE_CRITICAL if self.failsafe is not None else M.MAV_STATE_ACTIVE
        return M.MAV_STATE_STANDBY

    def landed_state(self):
        """Return the MAV_LANDED_STATE EXTENDED_SYS_STATE reports."""
        if self.vehicle.physics.state.landed:
            return M.MAV_LANDED_STATE_ON_GROUND
        if self.nav == 'AUTO.TAKEOFF':
            return M.MAV_LANDED_STATE_TAKEOFF
        if self.nav == 'AUTO.LAND' or (self.nav == 'AUTO.RTL'
                                       and self.mode_data.get('stage') == 3):
            return M.MAV_LANDED_STATE_LANDING
        return M.MAV_LANDED_STATE_IN_AIR
