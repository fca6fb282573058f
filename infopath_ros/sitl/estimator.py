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
The estimator of a simulated PX4 vehicle and its external vision input (PX4_MAVLINK.md §6).

A complementary filter in error-state form with an ideal IMU: the estimate is the truth
plus a position/velocity/yaw error. GPS (10 Hz, ``EKF2_GPS_CTRL``) and external vision
pull the estimate onto each measurement with gains ``2 zeta w`` and ``w^2`` (``w = 4
rad/s``, ``zeta = 1``) scaled by the time since that source's last sample; vision yaw
with a 0.5 s time constant. The first vision sample when no position aiding was active
resets the estimate onto it (as EKF2 does). Local position is valid while GPS is fused
or vision was fused in the last 5 s (``EKF2_NOAID_TOUT``).

VISION_POSITION_ESTIMATE and ODOMETRY (VISION/VIO/UNKNOWN/NAIVE) are fused per
``EKF2_EV_CTRL``; ATT_POS_MOCAP and ODOMETRY(MOCAP) go to PX4's mocap topic, which EKF2
does not fuse, so they are counted and ignored unless the vehicle has ``fuse_mocap``.
"""

from dataclasses import replace
import math

import numpy as np

from ..core import frames
from ..mavlink.link import mavlink as M

#: VISION_POSITION is healthy while fused this recently [s].
EV_HEALTH_S = 1.0
_NOAID_TIMEOUT_S = 5.0  # EKF2_NOAID_TOUT: dead-reckoning keeps position valid this long
_CF_W = 4.0             # complementary-filter natural frequency [rad/s], damping 1
_YAW_TAU_S = 0.5
_GPS_PERIOD_S = 0.1


class Estimator:
    """
    The estimate a vehicle's controller flies on: its truth plus the filter's errors.

    Parameters
    ----------
    vehicle : SimVehicle
        Its truth (``physics.state``), clock, parameters, ``gps``, ``gps_noise_m``,
        ``fuse_mocap`` and counters.
    rng : numpy.random.Generator
        The GPS noise source.

    """

    def __init__(self, vehicle, rng):
        self.vehicle = vehicle
        self.rng = rng
        self.err_p = np.zeros(3)
        self.err_v = np.zeros(3)
        self.err_yaw = 0.0
        self._last_gps = -1.0
        #: Simulated time of the last fused vision position [s].
        self.last_ev_pos = -math.inf
        #: Source (``'vision'``, ``'mocap'``, ``'gps'``) -> time of its last sample [s].
        self.last_ev = {}

    def _truth(self):
        return self.vehicle.physics.state

    def local_position_valid(self):
        """Return whether GPS is fused or vision was within ``EKF2_NOAID_TOUT``."""
        v = self.vehicle
        gps_ok = v.gps and (int(v.param('EKF2_GPS_CTRL')) & 1)
        return bool(gps_ok or (v.t - self.last_ev_pos) < _NOAID_TIMEOUT_S)

    def exact(self):
        """Return True while the estimate equals the truth."""
        return (self.err_yaw == 0.0 and not self.err_p.any() and not self.err_v.any())

    def estimate(self):
        """Return the estimated state (NED/FRD)."""
        s = self._truth()
        if self.exact():
            return s
        return replace(s, pos=s.pos + self.err_p, vel=s.vel + self.err_v, q=self.q())

    def q(self):
        """Return the estimated attitude quaternion (NED/FRD ``[w, x, y, z]``)."""
        if self.err_yaw == 0.0:
            return self._truth().q
        return frames.quat_multiply_one(_yaw_q(self.err_yaw), self._truth().q)

    def _fuse_position(self, z, src, axes=(True, True, True)):
        """Complementary-filter correction towards a position measurement ``z`` [NED]."""
        t = self.vehicle.t
        est = self._truth().pos + self.err_p
        innov = np.where(axes, np.asarray(z, dtype=float) - est, 0.0)
        if not np.all(np.isfinite(innov)):
            return
        last = self.last_ev.get(src, -math.inf)
        d = min(t - last, 0.8 / (2 * _CF_W))
        self.last_ev[src] = t
        self.err_p = self.err_p + 2.0 * _CF_W * d * innov
        self.err_v = self.err_v + _CF_W * _CF_W * d * innov

    def fuse_vision(self, src, pos, vel=None, yaw=None):
        """Fuse an external-vision sample (NED position, velocity, yaw) per ``EKF2_EV_CTRL``."""
        v = self.vehicle
        s = self._truth()
        ctrl = int(v.param('EKF2_EV_CTRL'))
        axes = (bool(ctrl & 1), bool(ctrl & 1), bool(ctrl & 2))
        if any(axes) and pos is not None and np.all(np.isfinite(pos)):
            if not self.local_position_valid():
                # EKF2 resets onto the first sample of a new aiding source.
                self.err_p = np.where(axes, np.asarray(pos) - s.pos, self.err_p)
                self.err_v = np.zeros(3)
                self.last_ev[src] = v.t
            else:
                self._fuse_position(pos, src, axes)
            self.last_ev_pos = v.t
        if (ctrl & 4) and vel is not None and np.all(np.isfinite(vel)):
            innov = np.asarray(vel) - (s.vel + self.err_v)
            self.err_v = self.err_v + 0.2 * innov
        if (ctrl & 8) and yaw is not None and math.isfinite(yaw):
            innov = float(frames.wrap_pi(yaw - (s.yaw + self.err_yaw)))
            self.err_yaw += min(1.0, v.dt * 3.0 / _YAW_TAU_S) * innov
        v.stats['vision_fused'] += 1

    def tick(self):
        """Dead-reckon the errors over one physics step (a perfect IMU); fuse a due GPS sample."""
        v = self.vehicle
        self.err_p = self.err_p + self.err_v * v.dt
        if v.gps and v.t - self._last_gps >= _GPS_PERIOD_S - 1e-9:
            self._last_gps = v.t
            gctrl = int(v.param('EKF2_GPS_CTRL'))
            if gctrl & 1:
                z = self._truth().pos.copy()
                if v.gps_noise_m > 0.0:
                    z = z + self.rng.normal(0.0, v.gps_noise_m, 3)
                self._fuse_position(z, 'gps', (True, True, bool(gctrl & 2)))
            if gctrl & 4:
                self.err_v = self.err_v * 0.5

    # ------------------------------------------------------------------ MAVLink input
    def on_vision_position(self, link, msg):
        """VISION_POSITION_ESTIMATE (NED)."""
        self.fuse_vision('vision', np.array([msg.x, msg.y, msg.z]), None, msg.yaw)

    def on_mocap(self, link, msg):
        """ATT_POS_MOCAP: counted and ignored, as EKF2 does, unless ``fuse_mocap``."""
        v = self.vehicle
        if not v.fuse_mocap:
            v.stats['mocap_ignored'] += 1
            return
        q = np.asarray(msg.q, dtype=float)
        yaw = float(frames.quat_yaw(q)) if np.linalg.norm(q) > 0.5 else None
        self.fuse_vision('mocap', np.array([msg.x, msg.y, msg.z]), None, yaw)

    def on_odometry(self, link, msg):
        """ODOMETRY in NED/FRD or ENU/FLU, velocity in a local or body frame."""
        v = self.vehicle
        et = msg.estimator_type
        if et == M.MAV_ESTIMATOR_TYPE_MOCAP:
            if not v.fuse_mocap:
                v.stats['mocap_ignored'] += 1
                return
        elif et not in (M.MAV_ESTIMATOR_TYPE_VISION, M.MAV_ESTIMATOR_TYPE_VIO,
                        M.MAV_ESTIMATOR_TYPE_UNKNOWN, M.MAV_ESTIMATOR_TYPE_NAIVE):
            return
        pos = np.array([msg.x, msg.y, msg.z], dtype=float)
        q = np.asarray(msg.q, dtype=float)
        qok = np.all(np.isfinite(q)) and np.linalg.norm(q) > 0.5
        if msg.frame_id in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_FRD):
            q_ned = q if qok else None
        elif msg.frame_id in (M.MAV_FRAME_LOCAL_ENU, M.MAV_FRAME_LOCAL_FLU):
            pos = frames.enu_to_ned(pos)
            q_ned = frames.quat_enu_flu_to_ned_frd(q / np.linalg.norm(q)) if qok else None
        else:
            return
        vel = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
        cf = msg.child_frame_id
        if cf in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_FRD):
            pass
        elif cf in (M.MAV_FRAME_LOCAL_ENU, M.MAV_FRAME_LOCAL_FLU):
            vel = frames.enu_to_ned(vel)
        elif cf in (M.MAV_FRAME_BODY_FRD, M.MAV_FRAME_BODY_NED) and q_ned is not None:
            vel = frames.quat_rotate(q_ned, vel)
        else:
            vel = None
        yaw = float(frames.quat_yaw(q_ned)) if q_ned is not None else None
        self.fuse_vision('mocap' if et == M.MAV_ESTIMATOR_TYPE_MOCAP else 'vision', pos,
                         vel, yaw)


def _yaw_q(yaw):
    return np.array([math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)])
