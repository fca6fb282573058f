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
Offboard setpoint messages to a simulated PX4 vehicle, decoded (PX4_MAVLINK.md §5).

SET_POSITION_TARGET_LOCAL_NED (frames LOCAL_NED and BODY_NED) and _GLOBAL_INT honour the
type_mask ignore bits (an ignored field is NaN); SET_ATTITUDE_TARGET is flown as an
acceleration. Each becomes a :class:`~infopath_ros.core.dynamics.Setpoint` for the
:meth:`Commander.accept_setpoint <.commander.Commander.accept_setpoint>` offboard rules.
"""

import numpy as np

from ..core import dynamics as dyn
from ..core import frames
from ..mavlink.link import mavlink as M

_FORCE_BIT = 512               # SET_POSITION_TARGET: afx..afz are a force
_ATTITUDE_IGNORED_BIT = 128    # SET_ATTITUDE_TARGET: the attitude is to be ignored
_THRUST_IGNORED_BIT = 64
_GLOBAL_FRAMES = (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                  M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, M.MAV_FRAME_GLOBAL,
                  M.MAV_FRAME_GLOBAL_RELATIVE_ALT)


class SetpointInput:
    """
    Turn a vehicle's offboard setpoint messages into setpoints for its commander.

    Parameters
    ----------
    vehicle : SimVehicle
        Its commander, estimator (the body frame), ``origin``, controller, target check,
        counters and STATUSTEXT.

    """

    def __init__(self, vehicle):
        self.vehicle = vehicle

    def _reject(self):
        self.vehicle.stats['rejected_setpoints'] += 1

    def on_position_target_local(self, link, msg):
        """SET_POSITION_TARGET_LOCAL_NED in LOCAL_NED or BODY_NED (velocity/acceleration)."""
        v = self.vehicle
        if not v.for_me(msg.target_system, msg.target_component):
            return
        mask = msg.type_mask
        frame = msg.coordinate_frame
        if mask & _FORCE_BIT or frame not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_NED):
            self._reject()
            v.statustext(M.MAV_SEVERITY_CRITICAL, 'SET_POSITION_TARGET_LOCAL_NED: '
                                                  f'unsupported frame {frame}'
                         if not mask & _FORCE_BIT else 'SET_POSITION_TARGET: force unsupported')
            return
        body = frame == M.MAV_FRAME_BODY_NED
        sp = _setpoint(msg, (msg.x, msg.y, msg.z), v.estimator.q() if body else None)
        if body and np.any(np.isfinite(sp.pos)):   # a position in the body frame
            self._reject()
            return
        v.commander.accept_setpoint(sp)

    def on_position_target_global(self, link, msg):
        """SET_POSITION_TARGET_GLOBAL_INT (AMSL or relative to home)."""
        v = self.vehicle
        if not v.for_me(msg.target_system, msg.target_component):
            return
        frame = msg.coordinate_frame
        if frame not in _GLOBAL_FRAMES or msg.type_mask & _FORCE_BIT:
            self._reject()
            return
        alt = msg.alt
        if frame != M.MAV_FRAME_GLOBAL_INT and frame != M.MAV_FRAME_GLOBAL:
            alt = v.commander.home_geo[2] + alt
        ned = frames.geodetic_to_ned(msg.lat_int * 1e-7, msg.lon_int * 1e-7, alt, *v.origin)
        v.commander.accept_setpoint(_setpoint(msg, ned))

    def on_attitude_target(self, link, msg):
        """SET_ATTITUDE_TARGET: attitude and thrust flown as the acceleration they give."""
        v = self.vehicle
        if not v.for_me(msg.target_system, msg.target_component):
            return
        if msg.type_mask & _ATTITUDE_IGNORED_BIT:
            self._reject()
            return
        q = np.asarray(msg.q, dtype=float)
        n = np.linalg.norm(q)
        if not np.isfinite(n) or n < 1e-6:
            self._reject()
            return
        q = q / n
        ctrl = v.ctrl
        thrust = ctrl.thr_hover if msg.type_mask & _THRUST_IGNORED_BIT else float(msg.thrust)
        f = frames.quat_rotate(q, np.array([0.0, 0.0, -thrust * dyn.GRAVITY / ctrl.thr_hover]))
        acc = f + np.array([0.0, 0.0, dyn.GRAVITY])
        v.commander.accept_setpoint(dyn.Setpoint(acc=acc, yaw=float(frames.quat_yaw(q))))


def _setpoint(msg, pos, q_body=None):
    """
    Return the setpoint of a SET_POSITION_TARGET message, at position ``pos`` [NED].

    The type_mask ignore bits apply: ignored fields become NaN. With ``q_body`` (the
    attitude, NED/FRD) velocity and acceleration are in the body frame, rotated to NED.
    """
    mask = msg.type_mask
    vals = np.array(list(pos) + [msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz],
                    dtype=float)
    bits = np.array([1, 2, 4, 8, 16, 32, 64, 128, 256])
    vals = np.where(mask & bits, np.nan, vals)
    yaw = float('nan') if mask & 1024 else float(msg.yaw)
    yaw_rate = float('nan') if mask & 2048 else float(msg.yaw_rate)
    pos, vel, acc = vals[:3], vals[3:6], vals[6:]
    if q_body is not None:
        vel = frames.quat_rotate(q_body, np.nan_to_num(vel)) * np.where(np.isnan(vel),
                                                                        np.nan, 1.0)
        acc = frames.quat_rotate(q_body, np.nan_to_num(acc)) * np.where(np.isnan(acc),
                                                                        np.nan, 1.0)
    return dyn.Setpoint(pos=pos, vel=vel, acc=acc, yaw=yaw, yaw_rate=yaw_rate)
