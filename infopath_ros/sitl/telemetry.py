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
The telemetry of a simulated PX4 vehicle: its streams, their rates and their messages.

PX4_MAVLINK.md §3: the onboard-link set at PX4's default rates (:data:`ONBOARD_RATES_HZ`)
and the GCS set with SITL's 50 Hz overrides (:data:`GCS_RATES_HZ`); each link keeps its
own rates (``Link.streams``) for SET_MESSAGE_INTERVAL. A stream runs only while its
source exists (no GPS_RAW_INT without GPS; targets only while armed). :class:`Telemetry`
builds each message from the vehicle's state (once per tick, whichever links send it) and
sends the streams that are due.
"""

import math
import struct
import time

import numpy as np

from .estimator import EV_HEALTH_S
from ..core import dynamics as dyn
from ..core import frames
from ..mavlink.link import mavlink as M

#: Onboard (API) link default rates [Hz] (PX4 ``configure_streams_to_default``, onboard).
ONBOARD_RATES_HZ = {
    'HEARTBEAT': 1.0, 'HIGHRES_IMU': 50.0, 'LOCAL_POSITION_NED': 30.0, 'ATTITUDE': 100.0,
    'ALTITUDE': 10.0, 'ODOMETRY': 30.0, 'ATTITUDE_QUATERNION': 50.0, 'ATTITUDE_TARGET': 10.0,
    'BATTERY_STATUS': 0.5, 'ESTIMATOR_STATUS': 1.0, 'EXTENDED_SYS_STATE': 5.0,
    'GLOBAL_POSITION_INT': 50.0, 'GPS_RAW_INT': 10.0, 'GPS_GLOBAL_ORIGIN': 1.0,
    'HOME_POSITION': 0.5, 'POSITION_TARGET_LOCAL_NED': 10.0, 'SCALED_PRESSURE': 1.0,
    'SERVO_OUTPUT_RAW': 10.0, 'SYS_STATUS': 5.0, 'SYSTEM_TIME': 1.0, 'VFR_HUD': 10.0,
    'VIBRATION': 0.5,
}
#: GCS link rates [Hz] (PX4 ``normal`` mode plus SITL's overrides to 50 Hz).
GCS_RATES_HZ = {
    'HEARTBEAT': 1.0, 'ALTITUDE': 1.0, 'ATTITUDE': 50.0, 'ATTITUDE_QUATERNION': 50.0,
    'ATTITUDE_TARGET': 50.0, 'BATTERY_STATUS': 0.5, 'ESTIMATOR_STATUS': 0.5,
    'EXTENDED_SYS_STATE': 1.0, 'GLOBAL_POSITION_INT': 50.0, 'GPS_RAW_INT': 5.0,
    'HOME_POSITION': 0.5, 'LOCAL_POSITION_NED': 50.0, 'POSITION_TARGET_LOCAL_NED': 50.0,
    'SERVO_OUTPUT_RAW': 50.0, 'SYS_STATUS': 1.0, 'VFR_HUD': 4.0,
}

# SYS_STATUS sensor bits (MAV_SYS_STATUS_SENSOR).
_GYRO, _ACCEL, _MAG, _BARO = 0x1, 0x2, 0x4, 0x8
_GPS, _VISION = 0x20, 0x80
_RATE_CTL, _ATT_CTL, _YAW_CTL = 0x400, 0x800, 0x1000
_Z_CTL, _XY_CTL, _MOTORS = 0x2000, 0x4000, 0x8000
_AHRS, _BATTERY, _PREARM, _EXTENSION = 0x200000, 0x2000000, 0x10000000, 0x80000000


class Telemetry:
    """
    Build a vehicle's messages from its state and send its due streams.

    Parameters
    ----------
    vehicle : SimVehicle
        Its clock, ids, ``origin``, ``gps``, physics, estimator, commander and links.

    """

    def __init__(self, vehicle):
        self.vehicle = vehicle
        self._boot_wall = time.time()
        self._geo_cache = None
        self._cache = {}

    def known(self, msg_id):
        """Return whether ``msg_id`` is a message the vehicle can stream."""
        return msg_id in _BUILDERS_BY_ID

    def build(self, msg_id):
        """Return message ``msg_id`` now (None: unknown, or its source is missing)."""
        fn = _BUILDERS_BY_ID.get(msg_id)
        return None if fn is None else fn(self)

    def _build_cached(self, msg_id):
        msg = self._cache.get(msg_id, False)
        if msg is False:
            msg = _BUILDERS_BY_ID[msg_id](self)
            self._cache[msg_id] = msg
        return msg

    def send_due(self):
        """Send every stream of every link that is due at the vehicle's time."""
        v = self.vehicle
        t = v.t
        self._cache = {}
        for link in v.links:
            for msg_id, st in link.streams.items():
                if st[0] is None or t + 1e-9 < st[1]:
                    continue
                st[1] = st[1] + st[0] if st[1] + st[0] > t else t + st[0]
                msg = self._build_cached(msg_id)
                if msg is not None:
                    v.send(link, msg)

    def set_interval(self, link, msg_id, interval_us):
        """SET_MESSAGE_INTERVAL on ``link``: < 0 off, 0 the default rate; return MAV_RESULT."""
        if not self.known(msg_id):
            return M.MAV_RESULT_FAILED
        t = self.vehicle.t
        if interval_us < 0:
            link.streams[msg_id] = [None, 0.0]
        elif interval_us == 0:
            rate = link.defaults.get(msg_id)
            link.streams[msg_id] = [None if rate is None else 1.0 / rate, t]
        else:
            link.streams[msg_id] = [interval_us * 1e-6, t]
        return M.MAV_RESULT_ACCEPTED

    def interval_us(self, link, msg_id):
        """GET_MESSAGE_INTERVAL: the interval [us] on ``link``, -1 off, 0 unknown message."""
        st = link.streams.get(msg_id)
        us = -1 if st is None or st[0] is None else int(round(st[0] * 1e6))
        if not self.known(msg_id):
            us = 0
        return us

    def sensor_bits(self):
        """Return SYS_STATUS ``(present, enabled, health)`` without the extension bit."""
        v = self.vehicle
        est = v.estimator
        present = _GYRO | _ACCEL | _MAG | _BARO | _AHRS | _BATTERY | _PREARM | _MOTORS
        present |= _RATE_CTL | _ATT_CTL | _YAW_CTL | _Z_CTL | _XY_CTL
        gps_on = v.gps and int(v.param('EKF2_GPS_CTRL')) != 0
        ev_on = int(v.param('EKF2_EV_CTRL')) != 0 and (not v.gps or est.last_ev)
        if gps_on:
            present |= _GPS
        if ev_on:
            present |= _VISION
        enabled = present & ~(_RATE_CTL | _ATT_CTL | _YAW_CTL | _Z_CTL | _XY_CTL | _MOTORS)
        armed = v.commander.armed
        if armed:
            enabled |= _RATE_CTL | _ATT_CTL | _YAW_CTL | _Z_CTL | _XY_CTL | _MOTORS
        health = present & ~(_PREARM | _VISION)
        if ev_on and v.t - est.last_ev_pos < EV_HEALTH_S:
            health |= _VISION
        if armed or v.commander.arm_check() is None:
            health |= _PREARM
        return present, enabled, health

    # ------------------------------------------------------------------ the messages
    def _time_boot_ms(self):
        return int(self.vehicle.t * 1000.0) & 0xFFFFFFFF

    def _time_usec(self):
        return int(self.vehicle.t * 1e6)

    def _geo(self, pos):
        key = tuple(pos.tolist())
        hit = self._geo_cache
        if hit is not None and hit[0] == key:
            return hit[1]
        lat, lon, alt = frames.ned_to_geodetic(pos, *self.vehicle.origin)
        self._geo_cache = (key, (float(lat), float(lon), float(alt)))
        return self._geo_cache[1]

    def _msg_heartbeat(self):
        cmd = self.vehicle.commander
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                                           cmd.base_mode(), cmd.custom_mode(),
                                           cmd.system_status(), 3)

    def _msg_sys_status(self):
        v = self.vehicle
        present, enabled, health = self.sensor_bits()
        volts = v.physics.battery_voltage()
        battery = v.physics.battery
        return M.MAVLink_sys_status_message(
            present | _EXTENSION, enabled | _EXTENSION, health | _EXTENSION, 150,
            int(volts * 1000), int((10.0 if v.commander.armed else 0.5) * 100),
            int(round(battery * 100)), 0, 0, 0, 0, 0, 0, 0, 0, 0)

    def _msg_system_time(self):
        return M.MAVLink_system_time_message(int((self._boot_wall + self.vehicle.t) * 1e6),
                                             self._time_boot_ms())

    def _msg_gps_raw_int(self):
        v = self.vehicle
        if not v.gps:
            return None
        s = v.physics.state
        lat, lon, alt = self._geo(s.pos)
        gs = math.hypot(s.vel[0], s.vel[1])
        cog = int(math.degrees(math.atan2(s.vel[1], s.vel[0])) % 360 * 100) if gs > 0.1 \
            else 65535
        return M.MAVLink_gps_raw_int_message(self._time_usec(), 3, int(lat * 1e7),
                                             int(lon * 1e7), int(alt * 1000), 90, 120,
                                             int(gs * 100), cog, 10, int(alt * 1000), 500,
                                             800, 200, 0, 0)

    def _msg_scaled_pressure(self):
        v = self.vehicle
        alt = v.origin[2] - v.physics.state.pos[2]
        p = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588
        return M.MAVLink_scaled_pressure_message(self._time_boot_ms(), p, 0.0, 2500, 0)

    def _msg_attitude(self):
        v = self.vehicle
        s = v.physics.state
        r, p, y = frames.quat_to_euler_one(v.estimator.q())
        return M.MAVLink_attitude_message(self._time_boot_ms(), r, p, y,
                                          *s.rate.tolist())

    def _msg_attitude_quaternion(self):
        v = self.vehicle
        q = v.estimator.q().tolist()
        return M.MAVLink_attitude_quaternion_message(self._time_boot_ms(), *q,
                                                     *v.physics.state.rate.tolist(),
                                                     [0.0] * 4)

    def _msg_local_position_ned(self):
        v = self.vehicle
        s = v.physics.state
        p = (s.pos + v.estimator.err_p).tolist()
        vel = (s.vel + v.estimator.err_v).tolist()
        return M.MAVLink_local_position_ned_message(self._time_boot_ms(), *p, *vel)

    def _msg_global_position_int(self):
        v = self.vehicle
        s = v.physics.state
        p = s.pos + v.estimator.err_p
        vel = s.vel + v.estimator.err_v
        lat, lon, alt = self._geo(p)
        hdg = int(math.degrees(frames.quat_to_euler_one(v.estimator.q())[2]) % 360 * 100) \
            % 36000
        return M.MAVLink_global_position_int_message(
            self._time_boot_ms(), int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
            int((v.commander.home_ned[2] - p[2]) * 1000), int(vel[0] * 100),
            int(vel[1] * 100), int(vel[2] * 100), hdg)

    def _msg_servo_output_raw(self):
        v = self.vehicle
        pwm = int(1000 + 1000 * v.physics.state.thrust) if v.commander.armed else 900
        return M.MAVLink_servo_output_raw_message(self._time_usec() & 0xFFFFFFFF, 0,
                                                  pwm, pwm, pwm, pwm, 0, 0, 0, 0,
                                                  0, 0, 0, 0, 0, 0, 0, 0)

    def _msg_gps_global_origin(self):
        lat, lon, alt = self.vehicle.origin
        return M.MAVLink_gps_global_origin_message(int(lat * 1e7), int(lon * 1e7),
                                                   int(alt * 1000), self._time_usec())

    def _msg_vfr_hud(self):
        v = self.vehicle
        s = v.physics.state
        gs = math.hypot(s.vel[0], s.vel[1])
        hdg = int(math.degrees(s.yaw) % 360)
        return M.MAVLink_vfr_hud_message(gs, gs, hdg, int(round(s.thrust * 100)),
                                         v.origin[2] - s.pos[2] - v.estimator.err_p[2],
                                         -float(s.vel[2] + v.estimator.err_v[2]))

    def _msg_attitude_target(self):
        v = self.vehicle
        if not v.commander.armed:
            return None
        s = v.physics.state
        return M.MAVLink_attitude_target_message(self._time_boot_ms(), 0, s.q_sp.tolist(),
                                                 *s.rate.tolist(), s.thrust)

    def _msg_position_target_local_ned(self):
        v = self.vehicle
        if not v.commander.armed:
            return None
        sp, _ = v.commander.mode_setpoint()
        s = v.physics.state
        pos = sp.pos
        vel = np.where(np.isnan(s.vel_sp), np.nan, s.vel_sp)
        acc = s.acc_sp
        mask = 0
        for bit, x in zip((1, 2, 4, 8, 16, 32, 64, 128, 256),
                          np.concatenate([pos, vel, acc])):
            if not math.isfinite(x):
                mask |= bit
        if not math.isfinite(sp.yaw):
            mask |= 1024
        if not math.isfinite(sp.yaw_rate):
            mask |= 2048
        return M.MAVLink_position_target_local_ned_message(
            self._time_boot_ms(), M.MAV_FRAME_LOCAL_NED, mask, *pos.tolist(), *vel.tolist(),
            *acc.tolist(), sp.yaw, sp.yaw_rate)

    def _msg_highres_imu(self):
        v = self.vehicle
        s = v.physics.state
        # Specific force in the body frame: R^T (a - g e_z).
        f_ned = s.acc - np.array([0.0, 0.0, dyn.GRAVITY])
        q_inv = s.q * np.array([1.0, -1.0, -1.0, -1.0])
        f_body = frames.quat_rotate_one(q_inv, f_ned)
        mag = frames.quat_rotate_one(q_inv, (0.21, 0.0, 0.43))
        alt = v.origin[2] - s.pos[2]
        p = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588
        return M.MAVLink_highres_imu_message(self._time_usec(), *f_body.tolist(),
                                             *s.rate.tolist(), *mag.tolist(), p, 0.0, alt,
                                             25.0, 0x1FFF, 0)

    def msg_autopilot_version(self):
        """Return AUTOPILOT_VERSION (REQUEST_AUTOPILOT_CAPABILITIES, REQUEST_MESSAGE(148))."""
        sysid = self.vehicle.sysid
        caps = (M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION
                | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
        version = (1 << 24) | (15 << 16) | (0 << 8) | 255
        uid2 = list(struct.pack('<I', sysid)) + [0] * 14
        return M.MAVLink_autopilot_version_message(
            caps, version, version, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
            0x4958_5000_0000_0000 + sysid, uid2)

    def _msg_altitude(self):
        v = self.vehicle
        d = float(v.physics.state.pos[2] + v.estimator.err_p[2])
        amsl = v.origin[2] - d
        return M.MAVLink_altitude_message(self._time_usec(), amsl, amsl, -d,
                                          v.commander.home_ned[2] - d, float('nan'),
                                          float('nan'))

    def _msg_battery_status(self):
        v = self.vehicle
        battery = v.physics.battery
        cell = int(1000 * (3.5 + 0.7 * battery))
        cur = int((10.0 if v.commander.armed else 0.5) * 100)
        return M.MAVLink_battery_status_message(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767,
            [cell] * 4 + [65535] * 6, cur, int((1 - battery) * 5000), -1,
            int(round(battery * 100)), 0, M.MAV_BATTERY_CHARGE_STATE_OK, [0] * 4, 0, 0)

    def _msg_estimator_status(self):
        v = self.vehicle
        flags = 0
        if v.estimator.local_position_valid():
            flags = (M.ESTIMATOR_ATTITUDE | M.ESTIMATOR_VELOCITY_HORIZ
                     | M.ESTIMATOR_VELOCITY_VERT | M.ESTIMATOR_POS_HORIZ_REL
                     | M.ESTIMATOR_POS_VERT_ABS)
            if v.gps:
                flags |= M.ESTIMATOR_POS_HORIZ_ABS
        else:
            flags = M.ESTIMATOR_ATTITUDE | M.ESTIMATOR_POS_VERT_ABS
        return M.MAVLink_estimator_status_message(self._time_usec(), flags, 0.1, 0.1, 0.1,
                                                  0.1, 0.0, 0.0, 0.5, 0.8)

    def _msg_vibration(self):
        return M.MAVLink_vibration_message(self._time_usec(), 0.01, 0.01, 0.01, 0, 0, 0)

    def _msg_home_position(self):
        cmd = self.vehicle.commander
        lat, lon, alt = cmd.home_geo
        h = cmd.home_ned.tolist()
        return M.MAVLink_home_position_message(int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
                                               *h, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                               self._time_usec())

    def _msg_extended_sys_state(self):
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED,
                                                    self.vehicle.commander.landed_state())

    def _msg_odometry(self):
        v = self.vehicle
        s = v.physics.state
        p = (s.pos + v.estimator.err_p).tolist()
        vel = (s.vel + v.estimator.err_v).tolist()
        nan21 = [float('nan')] * 21
        return M.MAVLink_odometry_message(self._time_usec(), M.MAV_FRAME_LOCAL_NED,
                                          M.MAV_FRAME_LOCAL_NED, *p, v.estimator.q().tolist(),
                                          *vel, *s.rate.tolist(), nan21, nan21, 0,
                                          M.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100)


_BUILDERS = {
    'HEARTBEAT': (0, Telemetry._msg_heartbeat),
    'SYS_STATUS': (1, Telemetry._msg_sys_status),
    'SYSTEM_TIME': (2, Telemetry._msg_system_time),
    'GPS_RAW_INT': (24, Telemetry._msg_gps_raw_int),
    'SCALED_PRESSURE': (29, Telemetry._msg_scaled_pressure),
    'ATTITUDE': (30, Telemetry._msg_attitude),
    'ATTITUDE_QUATERNION': (31, Telemetry._msg_attitude_quaternion),
    'LOCAL_POSITION_NED': (32, Telemetry._msg_local_position_ned),
    'GLOBAL_POSITION_INT': (33, Telemetry._msg_global_position_int),
    'SERVO_OUTPUT_RAW': (36, Telemetry._msg_servo_output_raw),
    'GPS_GLOBAL_ORIGIN': (49, Telemetry._msg_gps_global_origin),
    'VFR_HUD': (74, Telemetry._msg_vfr_hud),
    'ATTITUDE_TARGET': (83, Telemetry._msg_attitude_target),
    'POSITION_TARGET_LOCAL_NED': (85, Telemetry._msg_position_target_local_ned),
    'HIGHRES_IMU': (105, Telemetry._msg_highres_imu),
    'AUTOPILOT_VERSION': (148, Telemetry.msg_autopilot_version),
    'ALTITUDE': (141, Telemetry._msg_altitude),
    'BATTERY_STATUS': (147, Telemetry._msg_battery_status),
    'ESTIMATOR_STATUS': (230, Telemetry._msg_estimator_status),
    'VIBRATION': (241, Telemetry._msg_vibration),
    'HOME_POSITION': (242, Telemetry._msg_home_position),
    'EXTENDED_SYS_STATE': (245, Telemetry._msg_extended_sys_state),
    'ODOMETRY': (331, Telemetry._msg_odometry),
}
_BUILDERS_BY_ID = dict(_BUILDERS.values())


def stream_rates(rates_hz):
    """Return a link's default stream table ``msg_id -> rate [Hz]`` of ``name -> rate``."""
    return {_BUILDERS[name][0]: rate for name, rate in rates_hz.items()}
