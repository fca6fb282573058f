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
A quadrotor rigid body under a PX4-like cascaded multicopter controller (pure numpy).

Frames: everything here is PX4's, **NED world / FRD body** (x north, y east, z down;
x forward, y right, z down), quaternions ``[w, x, y, z]`` rotating FRD into NED. Convert
at the boundary with :mod:`infopath_ros.core.frames`.

The controller follows PX4's ``PositionControl`` (``src/modules/mc_pos_control``) and
``AttitudeControl``:

1. position P: ``v_sp = v_ff + K_p (p_sp - p)`` per axis, NaN fields unused
   (``addIfNotNan``), then saturated to ``MPC_XY_VEL_MAX`` (feed-forward first,
   ``ControlMath::constrainXY``) and ``[-MPC_Z_VEL_MAX_UP, MPC_Z_VEL_MAX_DN]``;
2. velocity PID: ``a_sp = a_ff + K_vp (v_sp - v) + int - K_vd dv/dt`` with PX4's
   vertical and tracking (Rundqwist) anti-windup;
3. acceleration -> attitude and collective thrust (``_accelerationControl``): body z
   along ``(-a_x, -a_y, g)``, tilt limited to ``MPC_TILTMAX_AIR``, thrust
   ``a_z MPC_THR_HOVER / g - MPC_THR_HOVER`` over the tilt cosine, within
   ``[MPC_THR_MIN, MPC_THR_MAX]`` with vertical priority;
4. attitude P on the quaternion error (``MC_ROLL_P``/``MC_PITCH_P``/``MC_YAW_P``) plus
   the yaw-rate feed-forward, rates limited (``MC_ROLLRATE_MAX``, ``MC_YAWRATE_MAX``);
   the rate loop is taken as ideal (the body rate equals its setpoint).

Decisions where PX4's offboard path differs or the brief is silent (tested):

* PX4 shapes position steps in its Auto modes with a jerk-limited trajectory whose limits
  are ``MPC_ACC_HOR`` and ``MPC_ACC_UP_MAX``/``MPC_ACC_DOWN_MAX``; offboard setpoints skip
  that generator. Here the acceleration limits act in every mode, as (a) a braking curve
  on the position-loop velocity, ``|v| <= sqrt(2 f a_max |e|)`` with
  ``f = brake_fraction``, so a step stops without overshoot, and (b) a clamp on the
  acceleration setpoint (horizontal norm ``MPC_ACC_HOR``; vertical
  ``[-MPC_ACC_UP_MAX, MPC_ACC_DOWN_MAX]``).
* An axis with neither position, velocity nor acceleration setpoint gets a zero-velocity
  setpoint (PX4 flags such input invalid and flies its failsafe setpoint, which also
  brakes). A NaN yaw keeps the current heading; a NaN yaw rate is zero.
* Ground: the plane ``down = ground_down_m``. In contact the vehicle cannot sink, the
  ground stops it horizontally while it carries weight, its attitude is levelled (yaw
  kept) and the velocity integrator is reset, as PX4 does while landed.

Translational dynamics (explicit in ``dt``, semi-implicit Euler):
``m dv/dt = R(q) [0, 0, -T] + m g e_z - c v`` with ``T = thrust * m g / hover_thrust``
(``hover_thrust`` is the physical throttle that hovers) and linear drag ``c``.
"""

from dataclasses import dataclass, field, fields, replace
import math

import numpy as np

from . import frames
from .errors import ConfigError

#: PX4's ``CONSTANTS_ONE_G`` [m/s^2].
GRAVITY = 9.80665
_CONJ = np.array([1.0, -1.0, -1.0, -1.0])


def _positive(key, value):
    v = float(value)
    if not np.isfinite(v) or v <= 0.0:
        raise ConfigError(key, value, 'must be a finite number > 0')
    return v


def _non_negative(key, value):
    v = float(value)
    if not np.isfinite(v) or v < 0.0:
        raise ConfigError(key, value, 'must be a finite number >= 0')
    return v


@dataclass(frozen=True)
class QuadParams:
    """
    Physical parameters of the simulated quadrotor.

    Parameters
    ----------
    mass_kg : float
        Mass [kg].
    hover_thrust : float
        Normalised collective thrust in (0, 1) that balances gravity; sets the maximum
        thrust ``m g / hover_thrust`` [N].
    drag_n_s_per_m : float
        Linear drag coefficient ``c`` [N s / m] (force ``-c v``).

    """

    mass_kg: float = 1.5
    hover_thrust: float = 0.5
    drag_n_s_per_m: float = 0.3

    def __post_init__(self):
        object.__setattr__(self, 'mass_kg', _positive('quad.mass_kg', self.mass_kg))
        h = float(self.hover_thrust)
        if not (0.0 < h < 1.0):
            raise ConfigError('quad.hover_thrust', self.hover_thrust, 'must be in (0, 1)')
        object.__setattr__(self, 'hover_thrust', h)
        object.__setattr__(self, 'drag_n_s_per_m',
                           _non_negative('quad.drag_n_s_per_m', self.drag_n_s_per_m))

    @property
    def max_thrust_n(self):
        """Return the maximum collective thrust [N]."""
        return self.mass_kg * GRAVITY / self.hover_thrust


#: PX4 parameter name -> :class:`ControllerParams` field (angles and rates in degrees as PX4).
PX4_PARAM_FIELDS = {
    'MPC_XY_P': 'xy_p', 'MPC_Z_P': 'z_p',
    'MPC_XY_VEL_P_ACC': 'xy_vel_p', 'MPC_XY_VEL_I_ACC': 'xy_vel_i',
    'MPC_XY_VEL_D_ACC': 'xy_vel_d', 'MPC_Z_VEL_P_ACC': 'z_vel_p',
    'MPC_Z_VEL_I_ACC': 'z_vel_i', 'MPC_Z_VEL_D_ACC': 'z_vel_d',
    'MPC_XY_VEL_MAX': 'xy_vel_max', 'MPC_Z_VEL_MAX_UP': 'z_vel_max_up',
    'MPC_Z_VEL_MAX_DN': 'z_vel_max_dn', 'MPC_ACC_HOR': 'acc_hor',
    'MPC_ACC_UP_MAX': 'acc_up_max', 'MPC_ACC_DOWN_MAX': 'acc_down_max',
    'MPC_TILTMAX_AIR': 'tiltmax_air_deg', 'MPC_THR_HOVER': 'thr_hover',
    'MPC_THR_MIN': 'thr_min', 'MPC_THR_MAX': 'thr_max',
    'MC_ROLL_P': 'roll_p', 'MC_PITCH_P': 'pitch_p', 'MC_YAW_P': 'yaw_p',
    'MC_ROLLRATE_MAX': 'rollrate_max_deg', 'MC_PITCHRATE_MAX': 'pitchrate_max_deg',
    'MC_YAWRATE_MAX': 'yawrate_max_deg',
}


@dataclass(frozen=True)
class ControllerParams:
    """
    Gains and limits of the cascaded controller, PX4 defaults (names: :data:`PX4_PARAM_FIELDS`).

    Velocities in m/s, accelerations in m/s^2, angles and rates in degrees as PX4 stores
    them. ``brake_fraction`` is not a PX4 parameter (see the module docstring).

    """

    xy_p: float = 0.95
    z_p: float = 1.0
    xy_vel_p: float = 1.8
    xy_vel_i: float = 0.4
    xy_vel_d: float = 0.2
    z_vel_p: float = 4.0
    z_vel_i: float = 2.0
    z_vel_d: float = 0.0
    xy_vel_max: float = 12.0
    z_vel_max_up: float = 3.0
    z_vel_max_dn: float = 1.5
    acc_hor: float = 3.0
    acc_up_max: float = 4.0
    acc_down_max: float = 3.0
    tiltmax_air_deg: float = 45.0
    thr_hover: float = 0.5
    thr_min: float = 0.12
    thr_max: float = 1.0
    roll_p: float = 6.5
    pitch_p: float = 6.5
    yaw_p: float = 2.8
    rollrate_max_deg: float = 220.0
    pitchrate_max_deg: float = 220.0
    yawrate_max_deg: float = 200.0
    brake_fraction: float = 0.5

    def __post_init__(self):
        for f in fields(self):
            v = float(getattr(self, f.name))
            gain = f.name.endswith(('_i', '_d'))
            if not np.isfinite(v) or v < 0.0 or (v == 0.0 and not gain):
                raise ConfigError(f'controller.{f.name}', getattr(self, f.name),
                                  'must be a finite number > 0' + (' (>= 0 for I/D gains)'
                                                                   if gain else ''))
            object.__setattr__(self, f.name, v)
        if not (0.0 < self.tiltmax_air_deg < 90.0):
            raise ConfigError('controller.tiltmax_air_deg', self.tiltmax_air_deg,
                              'must be in (0, 90)')
        if not (0.0 < self.thr_hover < 1.0):
            raise ConfigError('controller.thr_hover', self.thr_hover, 'must be in (0, 1)')
        if not (self.thr_min < self.thr_hover < self.thr_max <= 1.0):
            raise ConfigError('controller.thr_max', self.thr_max,
                              'need thr_min < thr_hover < thr_max <= 1')
        if self.brake_fraction > 1.0:
            raise ConfigError('controller.brake_fraction', self.brake_fraction,
                              'must be in (0, 1]')

    @classmethod
    def from_px4(cls, params, **overrides):
        """
        Build the controller from a mapping of PX4 parameter names to values.

        Parameters
        ----------
        params : Mapping[str, float]
            PX4 parameters; names not in :data:`PX4_PARAM_FIELDS` are ignored.
        **overrides
            Field values that take precedence.

        Returns
        -------
        ControllerParams

        """
        kw = {f: params[name] for name, f in PX4_PARAM_FIELDS.items() if name in params}
        kw.update(overrides)
        return cls(**kw)


def _vec(x, shape, name):
    a = np.asarray(x, dtype=float)
    try:
        return np.broadcast_to(a, shape + (a.shape[-1] if a.ndim else 3,))
    except ValueError as exc:
        raise ValueError(f'{name} has shape {a.shape}, not compatible with {shape}') from exc


@dataclass(frozen=True)
class Setpoint:
    """
    A trajectory setpoint in local NED; NaN marks a field that is not controlled.

    Parameters
    ----------
    pos : (3,) array_like
        Position [m, NED].
    vel : (3,) array_like
        Velocity, feed-forward when a position is also given [m/s, NED].
    acc : (3,) array_like
        Acceleration feed-forward [m/s^2, NED].
    yaw : float
        Heading [rad, clockwise from north].
    yaw_rate : float
        Yaw-rate feed-forward [rad/s].

    """

    pos: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    vel: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    acc: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    yaw: float = float('nan')
    yaw_rate: float = float('nan')

    def __post_init__(self):
        for name in ('pos', 'vel', 'acc'):
            a = np.array(getattr(self, name), dtype=float)
            if a.shape != (3,):
                raise ValueError(f'setpoint.{name} must have shape (3,), got {a.shape}')
            a.flags.writeable = False
            object.__setattr__(self, name, a)
        for name in ('yaw', 'yaw_rate'):
            v = getattr(self, name)
            object.__setattr__(self, name, float('nan') if v is None else float(v))

    @classmethod
    def hold(cls, pos, yaw=float('nan')):
        """Return a position-hold setpoint at ``pos`` [m, NED] with heading ``yaw`` [rad]."""
        return cls(pos=pos, vel=np.full(3, np.nan), yaw=yaw)

    def is_valid(self):
        """Return True when every axis has a position, velocity or acceleration setpoint."""
        return bool(np.all(np.isfinite(self.pos) | np.isfinite(self.vel)
                           | np.isfinite(self.acc)))


@dataclass(frozen=True)
class QuadState:
    """
    The vehicle's rigid-body state plus the controller's memory and last outputs.

    Parameters
    ----------
    pos, vel : (3,) ndarray
        Position [m] and velocity [m/s], NED.
    q : (4,) ndarray
        Attitude ``q_ned_frd`` [w, x, y, z].
    rate : (3,) ndarray
        Body rates [rad/s, FRD].
    acc : (3,) ndarray
        Acceleration over the last step [m/s^2, NED] (what PX4 calls ``vel_dot``).
    vel_int : (3,) ndarray
        Velocity-controller integrator [m/s^2].
    thrust : float
        Normalised collective thrust of the last step, in [0, 1].
    landed : bool
        In ground contact.
    vel_sp, acc_sp : (3,) ndarray
        Velocity and acceleration setpoints of the last step (NaN when unused).
    q_sp : (4,) ndarray
        Attitude setpoint of the last step.

    """

    pos: np.ndarray
    vel: np.ndarray
    q: np.ndarray
    rate: np.ndarray
    acc: np.ndarray
    vel_int: np.ndarray
    thrust: float
    landed: bool
    vel_sp: np.ndarray
    acc_sp: np.ndarray
    q_sp: np.ndarray

    def __post_init__(self):
        for name, n in (('pos', 3), ('vel', 3), ('q', 4), ('rate', 3), ('acc', 3),
                        ('vel_int', 3), ('vel_sp', 3), ('acc_sp', 3), ('q_sp', 4)):
            a = np.array(getattr(self, name), dtype=float)
            if a.shape != (n,):
                raise ValueError(f'state.{name} must have shape ({n},), got {a.shape}')
            a.flags.writeable = False
            object.__setattr__(self, name, a)
        object.__setattr__(self, 'thrust', float(self.thrust))
        object.__setattr__(self, 'landed', bool(self.landed))

    @property
    def yaw(self):
        """Return the heading [rad, NED]."""
        return _qyaw(self.q)

    @property
    def tilt_rad(self):
        """Return the angle between body z and the vertical [rad]."""
        w, x, y, _ = self.q
        return float(np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0)))


def initial_state(pos=(0.0, 0.0, 0.0), yaw=0.0, *, quad=QuadParams(), ground_down_m=0.0):
    """
    Return a state at rest, level, at ``pos`` with heading ``yaw``.

    Above the ground the thrust is the hover trim (a fixed point of :func:`step` under a
    hold setpoint at ``pos``); on the ground it is zero and ``landed`` is set.

    Parameters
    ----------
    pos : (3,) array_like
        Position [m, NED].
    yaw : float
        Heading [rad, NED].
    quad : QuadParams
        Vehicle parameters.
    ground_down_m : float
        Ground level [m, NED down].

    Returns
    -------
    QuadState

    """
    p = np.asarray(pos, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f'pos must be 3 finite numbers, got {pos!r}')
    landed = bool(p[2] >= ground_down_m)
    q = frames.quat_from_euler(0.0, 0.0, float(yaw))
    z3 = np.zeros(3)
    return QuadState(pos=p, vel=z3, q=q, rate=z3, acc=z3, vel_int=z3,
                     thrust=0.0 if landed else quad.hover_thrust, landed=landed,
                     vel_sp=np.full(3, np.nan), acc_sp=np.full(3, np.nan), q_sp=q)


def _cross(a, b):
    # np.cross costs ~40 us on 3-vectors; the scalar form is ~20x faster.
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


_qmul = frames.quat_multiply_one
_qrot = frames.quat_rotate_one


def _qyaw(q):
    w, x, y, z = q.tolist()
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _yaw_quat(yaw):
    return np.array([math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)])


def _clip(x, lo, hi):
    return lo if x < lo else hi if x > hi else x


def _zero_nan(a):
    return np.where(np.isnan(a), 0.0, a)


def _add_if_not_nan(a, b):
    # PX4 ControlMath::addIfNotNan: a + b where both are set; whichever is set otherwise.
    return np.where(np.isnan(a), b, np.where(np.isnan(b), a, a + b))


def constrain_xy(v0, v1, v_max):
    """
    Limit ``v0 + v1`` to norm ``v_max``, giving ``v1`` priority (PX4 ``constrainXY``).

    Parameters
    ----------
    v0, v1 : (2,) array_like
        The lower-priority (position loop) and higher-priority (feed-forward) parts.
    v_max : float
        Norm limit.

    Returns
    -------
    (2,) ndarray
        ``v1 + s v0`` with the largest ``s`` in [0, 1] that meets the limit, or ``v1``
        scaled to ``v_max`` when ``v1`` alone exceeds it.

    """
    v0 = np.asarray(v0, dtype=float)
    v1 = np.asarray(v1, dtype=float)
    total = v0 + v1
    if math.hypot(total[0], total[1]) <= v_max:
        return total
    n1 = math.hypot(v1[0], v1[1])
    if n1 >= v_max:
        return v1 / n1 * v_max
    # Solve |v1 + s v0| = v_max for s >= 0.
    a = v0 @ v0
    if a <= 0.0:
        return v1
    b = 2.0 * (v0 @ v1)
    c = v1 @ v1 - v_max * v_max
    s = (-b + np.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)
    return v1 + s * v0


def _attitude_from_body_z(body_z, yaw):
    # PX4 ControlMath::bodyzToAttitude: R = [x_B y_B z_B] with x_B in the yaw plane.
    y_c = (-math.sin(yaw), math.cos(yaw), 0.0)
    body_x = _cross(y_c, body_z)
    if body_z[2] < 0.0:
        body_x = -body_x
    n = math.sqrt(body_x @ body_x)
    if n < 1e-9:
        body_x = np.array([0.0, 0.0, 1.0])
        n = 1.0
    body_x = body_x / n
    body_y = _cross(body_z, body_x)
    return _quat_from_matrix(np.column_stack([body_x, body_y, body_z]))


def _quat_from_matrix(r):
    # Shepperd's method: pick the largest diagonal combination for stability.
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0.0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s,
             (r[1, 0] - r[0, 1]) / s]
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s,
             (r[0, 2] + r[2, 0]) / s]
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s,
             (r[1, 2] + r[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s,
             0.25 * s]
    q = np.array(q)
    return q / np.linalg.norm(q) * (1.0 if q[0] >= 0.0 else -1.0)


def _limit_tilt(body_z, max_tilt):
    # PX4 ControlMath::limitTilt: rotate body_z towards e_z until the angle is max_tilt.
    cos_tilt = _clip(float(body_z[2]), -1.0, 1.0)
    angle = math.acos(cos_tilt)
    if angle <= max_tilt:
        return body_z
    rejection = body_z - cos_tilt * np.array([0.0, 0.0, 1.0])
    n = math.sqrt(rejection @ rejection)
    if n < 1e-9:
        rejection = np.array([1.0, 0.0, 0.0])
        n = 1.0
    return np.cos(max_tilt) * np.array([0.0, 0.0, 1.0]) + np.sin(max_tilt) * rejection / n


def controller(est, setpoint, dt, *, ctrl=ControllerParams()):
    """
    Run one step of the position, velocity and acceleration loops (steps 1-3 above).

    Parameters
    ----------
    est : QuadState
        The state the controller sees (the estimate).
    setpoint : Setpoint
        Trajectory setpoint, NED.
    dt : float
        Step [s].
    ctrl : ControllerParams
        Gains and limits.

    Returns
    -------
    thrust_vec : (3,) ndarray
        Normalised thrust vector [NED], norm in [thr_min, thr_max].
    vel_sp, acc_sp : (3,) ndarray
        Saturated velocity and acceleration setpoints (NaN where unused).
    vel_int : (3,) ndarray
        Updated integrator.

    """
    p, v = est.pos, est.vel
    kp = np.array([ctrl.xy_p, ctrl.xy_p, ctrl.z_p])
    err = setpoint.pos - p
    vel_pos = err * kp
    # Braking curve (module docstring, decision (a)).
    e_xy = math.hypot(err[0], err[1])
    n_xy = math.hypot(vel_pos[0], vel_pos[1])
    if np.isfinite(n_xy) and n_xy > 0.0:
        v_brake = math.sqrt(2.0 * ctrl.brake_fraction * ctrl.acc_hor * e_xy)
        if n_xy > v_brake:
            vel_pos[:2] *= v_brake / n_xy
    if np.isfinite(err[2]):
        a_brake = ctrl.acc_up_max if err[2] > 0.0 else ctrl.acc_down_max
        lim = math.sqrt(2.0 * ctrl.brake_fraction * a_brake * abs(err[2]))
        vel_pos[2] = _clip(vel_pos[2], -lim, lim)
    vel_sp = _add_if_not_nan(setpoint.vel, vel_pos)
    # Saturation, feed-forward first (PX4 _positionControl).
    vp0 = _zero_nan(vel_pos[:2])
    if np.all(np.isfinite(vel_sp[:2])):
        vel_sp[:2] = constrain_xy(vp0, vel_sp[:2] - vp0, ctrl.xy_vel_max)
    else:
        vel_sp[:2] = np.clip(vel_sp[:2], -ctrl.xy_vel_max, ctrl.xy_vel_max)
    vel_sp[2] = _clip(vel_sp[2], -ctrl.z_vel_max_up, ctrl.z_vel_max_dn)
    # Decision: an axis with no setpoint at all brakes to zero velocity.
    vel_sp = np.where(np.isnan(vel_sp) & np.isnan(setpoint.acc), 0.0, vel_sp)

    kv = np.array([ctrl.xy_vel_p, ctrl.xy_vel_p, ctrl.z_vel_p])
    ki = np.array([ctrl.xy_vel_i, ctrl.xy_vel_i, ctrl.z_vel_i])
    kd = np.array([ctrl.xy_vel_d, ctrl.xy_vel_d, ctrl.z_vel_d])
    vel_err = _zero_nan(vel_sp - v)
    acc_pid = np.where(np.isnan(vel_sp), np.nan, kv * vel_err + est.vel_int - kd * est.acc)
    acc_wanted = _zero_nan(_add_if_not_nan(setpoint.acc, acc_pid))
    # Acceleration clamp (decision (b)).
    acc_sp = acc_wanted.copy()
    n_acc = math.hypot(acc_sp[0], acc_sp[1])
    if n_acc > ctrl.acc_hor:
        acc_sp[:2] *= ctrl.acc_hor / n_acc
    acc_sp[2] = _clip(acc_sp[2], -ctrl.acc_up_max, ctrl.acc_down_max)

    # PX4 _accelerationControl.
    g = GRAVITY
    body_z = np.array([-acc_sp[0], -acc_sp[1], g])
    body_z = _limit_tilt(body_z / math.sqrt(body_z @ body_z), math.radians(ctrl.tiltmax_air_deg))
    collective = acc_sp[2] * (ctrl.thr_hover / g) - ctrl.thr_hover
    collective /= body_z[2]
    collective = min(collective, -ctrl.thr_min)
    thr = body_z * collective

    # Vertical anti-windup (PX4), extended to the vertical acceleration clamp.
    if ((thr[2] >= -ctrl.thr_min and vel_err[2] >= 0.0)
            or (thr[2] <= -ctrl.thr_max and vel_err[2] <= 0.0)
            or (acc_wanted[2] > acc_sp[2] and vel_err[2] >= 0.0)
            or (acc_wanted[2] < acc_sp[2] and vel_err[2] <= 0.0)):
        vel_err[2] = 0.0
    # Thrust saturation with vertical priority.
    thr[2] = max(thr[2], -ctrl.thr_max)
    xy_max_sq = ctrl.thr_max ** 2 - thr[2] ** 2
    xy_max = math.sqrt(xy_max_sq) if xy_max_sq > 0.0 else 0.0
    n_thr = math.hypot(thr[0], thr[1])
    if n_thr > xy_max:
        thr[:2] *= xy_max / n_thr
    # Tracking anti-windup horizontally (Rundqwist 1990, as PX4), against every limit.
    produced = thr[:2] * (g / ctrl.thr_hover)
    limited = produced if acc_wanted[:2] @ acc_wanted[:2] > produced @ produced \
        else acc_wanted[:2]
    vel_err[:2] -= (2.0 / ctrl.xy_vel_p) * (acc_wanted[:2] - limited)
    vel_int = est.vel_int + vel_err * ki * dt
    vel_int[2] = _clip(vel_int[2], -g, g)
    return thr, vel_sp, acc_sp, vel_int


def step(state, setpoint, dt, *, quad=QuadParams(), ctrl=ControllerParams(), armed=True,
         estimate=None, ground_down_m=0.0):
    """
    Advance the closed-loop vehicle by ``dt``.

    Parameters
    ----------
    state : QuadState
        True state.
    setpoint : Setpoint
        Trajectory setpoint [NED].
    dt : float
        Step [s], > 0 (0.01 s or less keeps the attitude loop accurate).
    quad : QuadParams
        Physical parameters.
    ctrl : ControllerParams
        Controller gains and limits.
    armed : bool
        Motors on. Disarmed, the thrust is zero and the controller is reset.
    estimate : QuadState, optional
        The state the controller acts on (its position, velocity, attitude, ``acc`` and
        integrator); defaults to ``state`` (perfect estimation). Its ``vel_int`` is
        ignored: the integrator lives in ``state``.
    ground_down_m : float
        Ground level [m, NED down].

    Returns
    -------
    QuadState
        The new state (the input is not modified).

    """
    dt = float(dt)
    if not np.isfinite(dt) or dt <= 0.0:
        raise ValueError(f'dt must be a finite number > 0, got {dt!r}')
    est = state if estimate is None else replace(estimate, vel_int=state.vel_int)
    q = state.q
    if armed:
        thr, vel_sp, acc_sp, vel_int = controller(est, setpoint, dt, ctrl=ctrl)
        thrust = math.sqrt(thr @ thr)
        yaw_est = _qyaw(est.q)
        yaw_sp = setpoint.yaw if np.isfinite(setpoint.yaw) else yaw_est
        q_sp_est = _attitude_from_body_z(-thr / thrust, yaw_sp)
        # The attitude error is measured in the estimated frame; map it onto the truth.
        q_err = _qmul(est.q * _CONJ, q_sp_est)
        if q_err[0] < 0.0:
            q_err = -q_err
        gains = np.array([ctrl.roll_p, ctrl.pitch_p, ctrl.yaw_p])
        rate_sp = 2.0 * q_err[1:] * gains
        yaw_rate_ff = setpoint.yaw_rate if np.isfinite(setpoint.yaw_rate) else 0.0
        # World-z yaw-rate feed-forward expressed in the body frame.
        if yaw_rate_ff != 0.0:
            rate_sp = rate_sp + yaw_rate_ff * _qrot(q * _CONJ, (0.0, 0.0, 1.0))
        lim = np.radians([ctrl.rollrate_max_deg, ctrl.pitchrate_max_deg,
                          ctrl.yawrate_max_deg])
        rate = np.clip(rate_sp, -lim, lim)
        q_sp = q_sp_est
    else:
        vel_sp = np.full(3, np.nan)
        acc_sp = np.full(3, np.nan)
        vel_int = np.zeros(3)
        thrust = 0.0
        rate = np.zeros(3)
        q_sp = q

    # Rigid body: thrust along body -z of the current attitude, gravity, linear drag.
    force_body = np.array([0.0, 0.0, -thrust * quad.max_thrust_n])
    acc = (_qrot(q, force_body) - quad.drag_n_s_per_m * state.vel) / quad.mass_kg
    acc[2] += GRAVITY
    vel = state.vel + acc * dt
    pos = state.pos + vel * dt
    # Attitude: exact exponential of the body rate over dt.
    rate_norm = math.sqrt(rate @ rate)
    angle = rate_norm * dt
    if angle > 0.0:
        s_half = math.sin(0.5 * angle) / rate_norm
        dq = np.array([math.cos(0.5 * angle), rate[0] * s_half, rate[1] * s_half,
                       rate[2] * s_half])
        q_new = _qmul(q, dq)
        q_new = q_new / math.sqrt(q_new @ q_new)
    else:
        q_new = q

    landed = False
    if pos[2] >= ground_down_m:
        landed = True
        pos[2] = ground_down_m
        vel[2] = min(vel[2], 0.0)
        if thrust * quad.max_thrust_n < quad.mass_kg * GRAVITY:
            vel[:2] = 0.0
        q_new = _yaw_quat(_qyaw(q_new))
        rate = np.zeros(3)
        vel_int = np.zeros(3)
        acc = (vel - state.vel) / dt
    return QuadState(pos=pos, vel=vel, q=q_new, rate=rate, acc=acc, vel_int=vel_int,
                     thrust=thrust, landed=landed, vel_sp=vel_sp, acc_sp=acc_sp, q_sp=q_sp)
