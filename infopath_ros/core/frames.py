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
Frame conversions between ROS (REP-103) and PX4/MAVLink conventions: the one place.

World frames: ENU (x east, y north, z up; ROS ``map``/``odom``) and NED (x north, y east,
z down; PX4 local position, MAVLink ``MAV_FRAME_LOCAL_NED``). Body frames: FLU (x forward,
y left, z up; ROS ``base_link``) and FRD (x forward, y right, z down; PX4 body).

Conventions (PX4_MAVLINK.md §5, the same constants as px4_ros_com ``frame_transforms``):

* ENU <-> NED: ``(n, e, d) = (y_enu, x_enu, -z_enu)``; an involution, so one matrix both ways.
* FLU <-> FRD: ``(x, -y, -z)``; also an involution (body rates alike: ``(p, -q, -r)``).
* Yaw: ``psi_ned = pi/2 - psi_enu`` wrapped to ``[-pi, pi)``.
* Quaternions are Hamilton, scalar first ``[w, x, y, z]`` (the MAVLink order); ``q_a_b``
  rotates a vector from frame b into frame a: ``v_a = q_a_b * v_b * conj(q_a_b)``.
  ``q_ned_frd = q_NED_ENU * q_enu_flu * q_FLU_FRD`` with ``q_NED_ENU = (0, s, s, 0)``,
  ``s = sqrt(1/2)`` (180 deg about (1, 1, 0)/sqrt(2)) and ``q_FLU_FRD = (0, 1, 0, 0)``
  (180 deg roll). Converted quaternions are returned in the ``w >= 0`` hemisphere.
* Local NED <-> geodetic: PX4's azimuthal equidistant ``MapProjection`` about a reference
  point on a sphere of radius 6 371 000 m (``CONSTANTS_RADIUS_OF_EARTH``).

Every function takes array_like inputs with any leading batch shape, never mutates them and
returns new float arrays.
"""

import math

import numpy as np

#: PX4's ``CONSTANTS_RADIUS_OF_EARTH`` [m].
EARTH_RADIUS_M = 6371000.0

_S = np.sqrt(0.5)
#: Rotation ENU -> NED as a quaternion ``[w, x, y, z]`` (180 deg about (1, 1, 0)/sqrt(2)).
Q_NED_ENU = np.array([0.0, _S, _S, 0.0])
#: Rotation FRD -> FLU as a quaternion ``[w, x, y, z]`` (180 deg about x).
Q_FLU_FRD = np.array([0.0, 1.0, 0.0, 0.0])
_Q_NED_ENU = tuple(Q_NED_ENU.tolist())
_Q_FLU_FRD = tuple(Q_FLU_FRD.tolist())


def _vec3(v, name):
    a = np.asarray(v, dtype=float)
    if a.ndim == 0 or a.shape[-1] != 3:
        raise ValueError(f'{name} must have shape (..., 3), got shape {a.shape}')
    return a


def _quat(q, name='q'):
    a = np.asarray(q, dtype=float)
    if a.ndim == 0 or a.shape[-1] != 4:
        raise ValueError(f'{name} must have shape (..., 4) [w, x, y, z], got shape {a.shape}')
    return a


def enu_to_ned(v):
    """
    Convert world vectors (positions, velocities, accelerations) from ENU to NED.

    Parameters
    ----------
    v : (..., 3) array_like
        ``[east, north, up]``.

    Returns
    -------
    (..., 3) ndarray
        ``[north, east, down]``.

    """
    a = _vec3(v, 'v')
    return np.stack([a[..., 1], a[..., 0], -a[..., 2]], axis=-1)


def ned_to_enu(v):
    """
    Convert world vectors from NED to ENU (the inverse of :func:`enu_to_ned`; the same map).

    Parameters
    ----------
    v : (..., 3) array_like
        ``[north, east, down]``.

    Returns
    -------
    (..., 3) ndarray
        ``[east, north, up]``.

    """
    return enu_to_ned(v)


def flu_to_frd(v):
    """
    Convert body vectors (also angular rates) from FLU to FRD: ``(x, -y, -z)``.

    Parameters
    ----------
    v : (..., 3) array_like
        Body vector in FLU.

    Returns
    -------
    (..., 3) ndarray
        The same vector in FRD.

    """
    a = _vec3(v, 'v')
    return np.stack([a[..., 0], -a[..., 1], -a[..., 2]], axis=-1)


def frd_to_flu(v):
    """
    Convert body vectors from FRD to FLU (the same map as :func:`flu_to_frd`).

    Parameters
    ----------
    v : (..., 3) array_like
        Body vector in FRD.

    Returns
    -------
    (..., 3) ndarray
        The same vector in FLU.

    """
    return flu_to_frd(v)


def enu_to_ned_one(v):
    """
    Return :func:`enu_to_ned` of one vector as a tuple of floats.

    Scalar arithmetic, for per-message conversions (the bridge's setpoints and poses).

    Parameters
    ----------
    v : (3,) sequence of float

    Returns
    -------
    tuple of float

    """
    return float(v[1]), float(v[0]), -float(v[2])


def ned_to_enu_one(v):
    """
    Return :func:`ned_to_enu` of one vector as a tuple of floats (see :func:`enu_to_ned_one`).

    Parameters
    ----------
    v : (3,) sequence of float

    Returns
    -------
    tuple of float

    """
    return enu_to_ned_one(v)


def frd_to_flu_one(v):
    """
    Return :func:`frd_to_flu` (also :func:`flu_to_frd`) of one vector as a tuple of floats.

    Parameters
    ----------
    v : (3,) sequence of float

    Returns
    -------
    tuple of float

    """
    return float(v[0]), -float(v[1]), -float(v[2])


def wrap_pi(angle):
    """
    Wrap angles to ``[-pi, pi)``.

    Parameters
    ----------
    angle : array_like
        Angles [rad].

    Returns
    -------
    ndarray
        Wrapped angles [rad].

    """
    a = np.asarray(angle, dtype=float)
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def yaw_enu_to_ned(yaw_enu):
    """
    Convert a heading from ENU (counter-clockwise from east) to NED (clockwise from north).

    Implements ``psi_ned = pi/2 - psi_enu`` (PX4_MAVLINK.md §5), wrapped to ``[-pi, pi)``.

    Parameters
    ----------
    yaw_enu : array_like
        Yaw [rad, ENU/FLU].

    Returns
    -------
    ndarray
        Yaw [rad, NED/FRD].

    """
    return wrap_pi(0.5 * np.pi - np.asarray(yaw_enu, dtype=float))


def yaw_ned_to_enu(yaw_ned):
    """
    Convert a heading from NED to ENU (the same map as :func:`yaw_enu_to_ned`).

    Parameters
    ----------
    yaw_ned : array_like
        Yaw [rad, NED/FRD].

    Returns
    -------
    ndarray
        Yaw [rad, ENU/FLU].

    """
    return yaw_enu_to_ned(yaw_ned)


def _hamilton(w1, x1, y1, z1, w2, x2, y2, z2):
    """Return the components ``(w, x, y, z)`` of the Hamilton product of two quaternions."""
    return (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)


def _euler_args(w, x, y, z):
    """
    Return the arguments of the Z-Y-X Euler angles of a unit quaternion's components.

    ``(sin_roll_cp, cos_roll_cp, sin_pitch, sin_yaw_cp, cos_yaw_cp)``: roll and yaw are the
    ``atan2`` of their pairs and pitch the ``asin`` of its (clipped) sine; shared by the
    array (numpy) and the scalar (math) versions so that both evaluate one formula.
    """
    return (2 * (w * x + y * z), 1 - 2 * (x * x + y * y), 2 * (w * y - z * x),
            2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def quat_multiply(p, q):
    """
    Return the Hamilton product ``p * q`` of ``[w, x, y, z]`` quaternions.

    Parameters
    ----------
    p, q : (..., 4) array_like
        Quaternions (broadcast against each other).

    Returns
    -------
    (..., 4) ndarray

    """
    a = _quat(p, 'p')
    b = _quat(q, 'q')
    return np.stack(_hamilton(*np.moveaxis(a, -1, 0), *np.moveaxis(b, -1, 0)), axis=-1)


def quat_conjugate(q):
    """
    Return the conjugate ``[w, -x, -y, -z]`` (the inverse of a unit quaternion).

    Parameters
    ----------
    q : (..., 4) array_like
        Quaternions ``[w, x, y, z]``.

    Returns
    -------
    (..., 4) ndarray
        Their conjugates.

    """
    a = _quat(q)
    return a * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q):
    """
    Return ``q`` scaled to unit norm.

    Parameters
    ----------
    q : (..., 4) array_like
        Quaternions ``[w, x, y, z]`` of finite non-zero norm.

    Returns
    -------
    (..., 4) ndarray
        Unit quaternions.

    Raises
    ------
    ValueError
        If a quaternion has a zero or non-finite norm.

    """
    a = _quat(q)
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    if not np.all(np.isfinite(n)) or np.any(n < 1e-12):
        raise ValueError(f'q must have a finite non-zero norm, got {a.tolist()}')
    return a / n


def quat_canonical(q):
    """
    Return ``q`` flipped into the ``w >= 0`` hemisphere (``q`` and ``-q`` are one rotation).

    Parameters
    ----------
    q : (..., 4) array_like
        Quaternions ``[w, x, y, z]``.

    Returns
    -------
    (..., 4) ndarray
        The same rotations, negated where ``w < 0``.

    """
    a = _quat(q)
    return np.where(a[..., :1] < 0.0, -a, a)


def quat_to_matrix(q):
    """
    Return the rotation matrices of unit quaternions.

    Parameters
    ----------
    q : (..., 4) array_like
        ``q_a_b`` [w, x, y, z].

    Returns
    -------
    (..., 3, 3) ndarray
        ``R_a_b`` with ``v_a = R_a_b @ v_b``.

    """
    w, x, y, z = np.moveaxis(_quat(q), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=-2)


def quat_rotate(q, v):
    """
    Rotate vectors by unit quaternions: ``v_a = q_a_b * v_b * conj(q_a_b)``.

    Parameters
    ----------
    q : (..., 4) array_like
        ``q_a_b``.
    v : (..., 3) array_like
        Vectors in frame b.

    Returns
    -------
    (..., 3) ndarray
        Vectors in frame a.

    """
    a = _quat(q)
    b = _vec3(v, 'v')
    u = a[..., 1:]
    w = a[..., :1]
    # v' = v + 2 w (u x v) + 2 u x (u x v), the expanded sandwich product.
    t = 2.0 * np.cross(u, b)
    return b + w * t + np.cross(u, t)


def quat_from_euler(roll, pitch, yaw):
    """
    Return the quaternion of intrinsic Z-Y-X (yaw, pitch, roll) Euler angles.

    This is the aerospace convention PX4 (``matrix::Eulerf``) and MAVLink ``ATTITUDE`` use:
    ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.

    Parameters
    ----------
    roll, pitch, yaw : array_like
        Angles [rad] (broadcast against each other).

    Returns
    -------
    (..., 4) ndarray

    """
    r, p, y = np.broadcast_arrays(*(np.asarray(a, dtype=float) * 0.5
                                    for a in (roll, pitch, yaw)))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.stack([cr * cp * cy + sr * sp * sy,
                     sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy], axis=-1)


def quat_to_euler(q):
    """
    Return the Z-Y-X Euler angles ``(roll, pitch, yaw)`` of unit quaternions.

    The inverse of :func:`quat_from_euler`; pitch is clipped to ``[-pi/2, pi/2]``.

    Parameters
    ----------
    q : (..., 4) array_like
        Unit quaternions ``q_a_b`` ``[w, x, y, z]``.

    Returns
    -------
    tuple of ndarray
        ``(roll, pitch, yaw)`` [rad].

    """
    sr, cr, sp, sy, cy = _euler_args(*np.moveaxis(_quat(q), -1, 0))
    return np.arctan2(sr, cr), np.arcsin(np.clip(sp, -1.0, 1.0)), np.arctan2(sy, cy)


def quat_yaw(q):
    """
    Return the Z-Y-X yaw [rad] of unit quaternions.

    The yaw of :func:`quat_to_euler`, without the roll and pitch.

    Parameters
    ----------
    q : (..., 4) array_like
        Unit quaternions ``q_a_b`` ``[w, x, y, z]``.

    Returns
    -------
    ndarray
        Yaw [rad], in ``[-pi, pi]``.

    """
    return np.arctan2(*_euler_args(*np.moveaxis(_quat(q), -1, 0))[3:])


def quat_multiply_one(p, q):
    """
    Return ``p * q`` for two single quaternions (scalar arithmetic, for per-tick loops).

    Same result as :func:`quat_multiply` on shape (4,) inputs, ~10x faster.

    Parameters
    ----------
    p, q : (4,) array_like

    Returns
    -------
    (4,) ndarray

    """
    return np.array(_hamilton(*(float(c) for c in p), *(float(c) for c in q)))


def quat_rotate_one(q, v):
    """
    Rotate one vector by one unit quaternion (scalar arithmetic, for per-tick loops).

    Same result as :func:`quat_rotate` on shapes (4,) and (3,).

    Parameters
    ----------
    q : (4,) array_like
        ``q_a_b``.
    v : (3,) array_like
        Vector in frame b.

    Returns
    -------
    (3,) ndarray
        Vector in frame a.

    """
    w, x, y, z = (float(c) for c in q)
    v0, v1, v2 = (float(c) for c in v)
    # t = 2 u x v; v' = v + w t + u x t.
    t0, t1, t2 = 2.0 * (y * v2 - z * v1), 2.0 * (z * v0 - x * v2), 2.0 * (x * v1 - y * v0)
    return np.array([v0 + w * t0 + (y * t2 - z * t1), v1 + w * t1 + (z * t0 - x * t2),
                     v2 + w * t2 + (x * t1 - y * t0)])


def quat_to_euler_one(q):
    """
    Return ``(roll, pitch, yaw)`` [rad] of one unit quaternion as floats.

    Same result as :func:`quat_to_euler` on a shape (4,) input.

    Parameters
    ----------
    q : (4,) array_like

    Returns
    -------
    tuple of float

    """
    sr, cr, sp, sy, cy = _euler_args(*(float(c) for c in q))
    return math.atan2(sr, cr), math.asin(max(-1.0, min(1.0, sp))), math.atan2(sy, cy)


def _canonical_one(w, x, y, z):
    return (w, x, y, z) if w >= 0.0 else (-w, -x, -y, -z)


def yaw_enu_to_ned_one(yaw_enu):
    """
    Return :func:`yaw_enu_to_ned` of one heading as a float (scalar arithmetic).

    Parameters
    ----------
    yaw_enu : float
        Yaw [rad, ENU/FLU].

    Returns
    -------
    float
        Yaw [rad, NED/FRD] in ``[-pi, pi)``.

    """
    return (0.5 * math.pi - float(yaw_enu) + math.pi) % (2.0 * math.pi) - math.pi


def quat_enu_flu_to_ned_frd_one(q_enu_flu):
    """
    Return :func:`quat_enu_flu_to_ned_frd` of one quaternion as a tuple (scalar arithmetic).

    The same two Hamilton products (``_hamilton``) and the same ``w >= 0`` choice, for
    the bridge's per-message conversions (numpy's per-call cost on 4-vectors dominated).

    Parameters
    ----------
    q_enu_flu : (4,) array_like
        Unit quaternion ``[w, x, y, z]``.

    Returns
    -------
    tuple of float
        ``q_ned_frd``, ``w >= 0``.

    """
    q = _hamilton(*_Q_NED_ENU, *(float(c) for c in q_enu_flu))
    return _canonical_one(*_hamilton(*q, *_Q_FLU_FRD))


def quat_ned_frd_to_enu_flu_one(q_ned_frd):
    """
    Return :func:`quat_ned_frd_to_enu_flu` of one quaternion as a tuple (scalar arithmetic).

    Parameters
    ----------
    q_ned_frd : (4,) array_like
        Unit quaternion ``[w, x, y, z]``.

    Returns
    -------
    tuple of float
        ``q_enu_flu``, ``w >= 0``.

    """
    w, x, y, z = _Q_NED_ENU
    q = _hamilton(w, -x, -y, -z, *(float(c) for c in q_ned_frd))
    w, x, y, z = _Q_FLU_FRD
    return _canonical_one(*_hamilton(*q, w, -x, -y, -z))


def quat_enu_flu_to_ned_frd(q_enu_flu):
    """
    Convert a body attitude from ROS (``q_enu_flu``) to PX4 (``q_ned_frd``).

    Implements ``q_ned_frd = q_NED_ENU * q_enu_flu * q_FLU_FRD`` (PX4_MAVLINK.md §5).

    Parameters
    ----------
    q_enu_flu : (..., 4) array_like
        Unit quaternion [w, x, y, z] rotating FLU body vectors into ENU.

    Returns
    -------
    (..., 4) ndarray
        Unit quaternion rotating FRD body vectors into NED, ``w >= 0``.

    """
    q = _quat(q_enu_flu, 'q_enu_flu')
    return quat_canonical(quat_multiply(quat_multiply(Q_NED_ENU, q), Q_FLU_FRD))


def quat_ned_frd_to_enu_flu(q_ned_frd):
    """
    Convert a body attitude from PX4 (``q_ned_frd``) to ROS (``q_enu_flu``).

    Implements ``q_enu_flu = conj(q_NED_ENU) * q_ned_frd * conj(q_FLU_FRD)``.

    Parameters
    ----------
    q_ned_frd : (..., 4) array_like
        Unit quaternion rotating FRD body vectors into NED.

    Returns
    -------
    (..., 4) ndarray
        Unit quaternion rotating FLU body vectors into ENU, ``w >= 0``.

    """
    q = _quat(q_ned_frd, 'q_ned_frd')
    return quat_canonical(quat_multiply(quat_multiply(quat_conjugate(Q_NED_ENU), q),
                                        quat_conjugate(Q_FLU_FRD)))


def ned_to_geodetic(ned, ref_lat_deg, ref_lon_deg, ref_alt_m):
    """
    Convert local NED positions to latitude, longitude and altitude.

    PX4's ``MapProjection::reproject`` (azimuthal equidistant projection about the
    reference, sphere of radius :data:`EARTH_RADIUS_M`); altitude is ``ref_alt_m - down``.

    Parameters
    ----------
    ned : (..., 3) array_like
        Positions [m, NED] relative to the reference.
    ref_lat_deg, ref_lon_deg : float
        Reference (EKF origin) [deg].
    ref_alt_m : float
        Reference altitude [m, AMSL].

    Returns
    -------
    tuple of ndarray
        ``(lat_deg, lon_deg, alt_m)``.

    """
    p = _vec3(ned, 'ned')
    lat0, lon0 = np.radians(float(ref_lat_deg)), np.radians(float(ref_lon_deg))
    xr, yr = p[..., 0] / EARTH_RADIUS_M, p[..., 1] / EARTH_RADIUS_M
    c = np.hypot(xr, yr)
    safe = np.where(c > 0.0, c, 1.0)
    sc, cc = np.sin(c), np.cos(c)
    lat = np.arcsin(np.clip(cc * np.sin(lat0) + xr * sc * np.cos(lat0) / safe, -1.0, 1.0))
    lon = lon0 + np.arctan2(yr * sc, safe * np.cos(lat0) * cc - xr * np.sin(lat0) * sc)
    lat = np.where(c > 0.0, lat, lat0)
    lon = np.where(c > 0.0, lon, lon0)
    return np.degrees(lat), np.degrees(lon), float(ref_alt_m) - p[..., 2]


def geodetic_to_ned(lat_deg, lon_deg, alt_m, ref_lat_deg, ref_lon_deg, ref_alt_m):
    """
    Convert latitude, longitude and altitude to local NED positions.

    PX4's ``MapProjection::project`` (the inverse of :func:`ned_to_geodetic`).

    Parameters
    ----------
    lat_deg, lon_deg : array_like
        Position [deg].
    alt_m : array_like
        Altitude [m, AMSL].
    ref_lat_deg, ref_lon_deg : float
        Reference (EKF origin) [deg].
    ref_alt_m : float
        Reference altitude [m, AMSL].

    Returns
    -------
    (..., 3) ndarray
        Positions [m, NED].

    """
    lat, lon, alt = np.broadcast_arrays(np.radians(np.asarray(lat_deg, dtype=float)),
                                        np.radians(np.asarray(lon_deg, dtype=float)),
                                        np.asarray(alt_m, dtype=float))
    lat0, lon0 = np.radians(float(ref_lat_deg)), np.radians(float(ref_lon_deg))
    cdl = np.cos(lon - lon0)
    arg = np.clip(np.sin(lat0) * np.sin(lat) + np.cos(lat0) * np.cos(lat) * cdl, -1.0, 1.0)
    c = np.arccos(arg)
    k = np.where(np.abs(c) > 0.0, c / np.where(np.abs(c) > 0.0, np.sin(c), 1.0), 1.0)
    x = k * (np.cos(lat0) * np.sin(lat) - np.sin(lat0) * np.cos(lat) * cdl) * EARTH_RADIUS_M
    y = k * np.cos(lat) * np.sin(lon - lon0) * EARTH_RADIUS_M
    return np.stack([x, y, float(ref_alt_m) - alt], axis=-1)
