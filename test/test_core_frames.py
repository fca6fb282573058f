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
Tests of the frame conversions (``infopath_ros.core.frames``).

Every conversion is checked against an independent construction: explicit permutation
matrices, scipy's ``Rotation`` (which uses the scalar-last order, so a swapped layout would
show), and the haversine distance for the map projection.
"""

from infopath_ros.core import frames
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

P_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
F_FLU_FRD = np.diag([1.0, -1.0, -1.0])


def _random_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _scipy_matrix(q_wxyz):
    return Rotation.from_quat(np.asarray(q_wxyz)[..., [1, 2, 3, 0]]).as_matrix()


def _same_rotation(q1, q2, atol):
    # q and -q are one rotation: compare |<q1, q2>| with 1.
    dots = np.abs(np.sum(np.asarray(q1) * np.asarray(q2), axis=-1))
    np.testing.assert_allclose(dots, 1.0, atol=atol)


def test_vectors_enu_ned_match_the_permutation_and_round_trip():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(50, 3)) * 10
    ned = frames.enu_to_ned(v)
    np.testing.assert_allclose(ned, v @ P_ENU_NED.T, atol=0.0)
    np.testing.assert_allclose(frames.ned_to_enu(ned), v, atol=0.0)
    # A named example: 1 m east, 2 m north, 3 m up -> N 2, E 1, D -3.
    np.testing.assert_allclose(frames.enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])


def test_body_flu_frd_round_trip_and_sign():
    rng = np.random.default_rng(1)
    v = rng.normal(size=(4, 7, 3))
    frd = frames.flu_to_frd(v)
    np.testing.assert_allclose(frd, v @ F_FLU_FRD, atol=0.0)
    np.testing.assert_allclose(frames.frd_to_flu(frd), v, atol=0.0)


def test_yaw_conversion_round_trip_wraps_and_matches_heading():
    rng = np.random.default_rng(2)
    yaw = rng.uniform(-np.pi, np.pi, size=200)
    ned = frames.yaw_enu_to_ned(yaw)
    assert np.all(ned >= -np.pi) and np.all(ned < np.pi)
    back = frames.yaw_ned_to_enu(ned)
    np.testing.assert_allclose(np.cos(back - yaw), 1.0, atol=1e-12)
    # Independent check: heading of a unit vector pointing along yaw_enu, re-measured in NED.
    d_enu = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=1)
    d_ned = d_enu @ P_ENU_NED.T
    np.testing.assert_allclose(np.cos(np.arctan2(d_ned[:, 1], d_ned[:, 0]) - ned), 1.0,
                               atol=1e-12)
    # Facing east in ENU (0) is facing east in NED (pi/2).
    np.testing.assert_allclose(frames.yaw_enu_to_ned(0.0), np.pi / 2)


def test_quaternion_algebra_matches_scipy():
    rng = np.random.default_rng(3)
    p, q = _random_quats(rng, 30), _random_quats(rng, 30)
    v = rng.normal(size=(30, 3))
    np.testing.assert_allclose(frames.quat_to_matrix(q), _scipy_matrix(q), atol=1e-12)
    np.testing.assert_allclose(frames.quat_rotate(q, v),
                               np.einsum('nij,nj->ni', _scipy_matrix(q), v), atol=1e-12)
    np.testing.assert_allclose(frames.quat_to_matrix(frames.quat_multiply(p, q)),
                               _scipy_matrix(p) @ _scipy_matrix(q), atol=1e-12)
    np.testing.assert_allclose(frames.quat_multiply(q, frames.quat_conjugate(q)),
                               np.tile([1.0, 0, 0, 0], (30, 1)), atol=1e-12)


def test_euler_matches_scipy_zyx_and_round_trips():
    rng = np.random.default_rng(4)
    roll = rng.uniform(-np.pi, np.pi, 100)
    pitch = rng.uniform(-1.5, 1.5, 100)
    yaw = rng.uniform(-np.pi, np.pi, 100)
    q = frames.quat_from_euler(roll, pitch, yaw)
    ref = Rotation.from_euler('ZYX', np.stack([yaw, pitch, roll], 1)).as_matrix()
    np.testing.assert_allclose(frames.quat_to_matrix(q), ref, atol=1e-12)
    r2, p2, y2 = frames.quat_to_euler(q)
    np.testing.assert_allclose(np.cos(r2 - roll), 1.0, atol=1e-12)
    np.testing.assert_allclose(p2, pitch, atol=1e-9)
    np.testing.assert_allclose(np.cos(y2 - yaw), 1.0, atol=1e-12)
    np.testing.assert_allclose(frames.quat_yaw(q), y2, atol=1e-12)


def test_attitude_conversion_is_the_frame_change_of_the_rotation_matrix():
    rng = np.random.default_rng(5)
    q_enu_flu = _random_quats(rng, 100)
    q_ned_frd = frames.quat_enu_flu_to_ned_frd(q_enu_flu)
    assert np.all(q_ned_frd[:, 0] >= 0.0)
    np.testing.assert_allclose(np.linalg.norm(q_ned_frd, axis=1), 1.0, atol=1e-12)
    # R_ned_frd = P R_enu_flu F: a body vector in FRD, seen in NED, equals the same
    # physical vector taken through FLU and ENU.
    expect = P_ENU_NED @ _scipy_matrix(q_enu_flu) @ F_FLU_FRD
    np.testing.assert_allclose(_scipy_matrix(q_ned_frd), expect, atol=1e-12)
    back = frames.quat_ned_frd_to_enu_flu(q_ned_frd)
    _same_rotation(back, q_enu_flu, atol=1e-12)
    # A vector round trip through both conversions.
    v_flu = rng.normal(size=(100, 3))
    lhs = frames.enu_to_ned(frames.quat_rotate(q_enu_flu, v_flu))
    rhs = frames.quat_rotate(q_ned_frd, frames.flu_to_frd(v_flu))
    np.testing.assert_allclose(lhs, rhs, atol=1e-12)


def test_attitude_conversion_maps_yaw_as_the_yaw_formula():
    rng = np.random.default_rng(6)
    roll = rng.uniform(-0.6, 0.6, 100)
    pitch = rng.uniform(-0.6, 0.6, 100)
    yaw_enu = rng.uniform(-np.pi, np.pi, 100)
    q_ned = frames.quat_enu_flu_to_ned_frd(frames.quat_from_euler(roll, pitch, yaw_enu))
    r_ned, p_ned, y_ned = frames.quat_to_euler(q_ned)
    np.testing.assert_allclose(np.cos(y_ned - frames.yaw_enu_to_ned(yaw_enu)), 1.0,
                               atol=1e-12)
    # Roll/pitch keep their magnitude; FLU->FRD flips the sign of pitch (nose up is
    # positive about FRD's right axis and negative about FLU's left axis).
    np.testing.assert_allclose(r_ned, roll, atol=1e-12)
    np.testing.assert_allclose(p_ned, -pitch, atol=1e-12)
    # Level and facing north in ROS (yaw_enu = pi/2) is PX4's identity.
    _same_rotation(frames.quat_enu_flu_to_ned_frd(frames.quat_from_euler(0, 0, np.pi / 2)),
                   [1.0, 0, 0, 0], atol=1e-12)


def test_geodetic_round_trip_and_distance_is_great_circle():
    rng = np.random.default_rng(7)
    ned = np.column_stack([rng.uniform(-5000, 5000, 60), rng.uniform(-5000, 5000, 60),
                           rng.uniform(-100, 100, 60)])
    lat0, lon0, alt0 = 47.397742, 8.545594, 488.0
    lat, lon, alt = frames.ned_to_geodetic(ned, lat0, lon0, alt0)
    np.testing.assert_allclose(alt, alt0 - ned[:, 2], atol=1e-9)
    back = frames.geodetic_to_ned(lat, lon, alt, lat0, lon0, alt0)
    np.testing.assert_allclose(back, ned, atol=1e-6)
    # Azimuthal equidistant: the distance to the reference is the haversine distance.
    p1, p2 = np.radians(lat0), np.radians(lat)
    dl = np.radians(lon - lon0)
    h = np.sin((p2 - p1) / 2) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(dl / 2) ** 2
    dist = 2 * frames.EARTH_RADIUS_M * np.arcsin(np.sqrt(h))
    np.testing.assert_allclose(np.hypot(ned[:, 0], ned[:, 1]), dist, atol=1e-6)
    # The reference itself maps to zero.
    np.testing.assert_allclose(frames.geodetic_to_ned(lat0, lon0, alt0, lat0, lon0, alt0),
                               [0.0, 0.0, 0.0], atol=1e-9)


def test_inputs_are_not_mutated_and_bad_shapes_raise():
    v = np.array([[1.0, 2.0, 3.0]])
    q = np.array([0.5, 0.5, 0.5, 0.5])
    v0, q0 = v.copy(), q.copy()
    frames.enu_to_ned(v)
    frames.flu_to_frd(v)
    frames.quat_enu_flu_to_ned_frd(q)
    frames.quat_rotate(q, v)
    np.testing.assert_array_equal(v, v0)
    np.testing.assert_array_equal(q, q0)
    with pytest.raises(ValueError, match='shape'):
        frames.enu_to_ned([1.0, 2.0])
    with pytest.raises(ValueError, match='q_enu_flu'):
        frames.quat_enu_flu_to_ned_frd([1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='norm'):
        frames.quat_normalize([0.0, 0.0, 0.0, 0.0])


def test_scalar_one_versions_equal_the_array_versions():
    # The bridge converts every setpoint and pose with the *_one functions: they must be
    # the array functions, component for component (w >= 0 choice and yaw wrap included).
    rng = np.random.default_rng(7)
    qs = _random_quats(rng, 300)
    qs[:5] = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [-1, 0, 0, 0]]
    vs = rng.normal(scale=10.0, size=(300, 3))
    yaws = np.concatenate([rng.uniform(-10, 10, 295), [-np.pi, np.pi, 0.0, np.pi / 2,
                                                       -np.pi / 2]])
    for q, v, yaw in zip(qs, vs, yaws):
        np.testing.assert_allclose(frames.quat_enu_flu_to_ned_frd_one(q),
                                   frames.quat_enu_flu_to_ned_frd(q), atol=1e-15)
        np.testing.assert_allclose(frames.quat_ned_frd_to_enu_flu_one(q),
                                   frames.quat_ned_frd_to_enu_flu(q), atol=1e-15)
        assert frames.enu_to_ned_one(v) == tuple(frames.enu_to_ned(v))
        assert frames.ned_to_enu_one(v) == tuple(frames.ned_to_enu(v))
        assert frames.frd_to_flu_one(v) == tuple(frames.frd_to_flu(v))
        assert frames.yaw_enu_to_ned_one(yaw) == pytest.approx(
            float(frames.yaw_enu_to_ned(yaw)), abs=1e-15)
        np.testing.assert_allclose(frames.quat_rotate_one(q, v), frames.quat_rotate(q, v),
                                   atol=1e-12)
        np.testing.assert_allclose(frames.quat_to_euler_one(q), frames.quat_to_euler(q),
                                   atol=1e-12)
    # Round trips of the scalar versions.
    q = tuple(qs[7])
    _same_rotation(frames.quat_ned_frd_to_enu_flu_one(frames.quat_enu_flu_to_ned_frd_one(q)),
                   q, atol=1e-14)
