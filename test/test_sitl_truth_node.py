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


"""The ``sitl_truth`` publisher's fast paths: scalar truth maths and serialized poses."""

import math
import struct
import types

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from infopath_ros.core import frames
from infopath_ros.nodes.sitl_truth import TruthPublisher
from infopath_ros.ros import conversions as cv
import numpy as np
import pytest
import rclpy
from rclpy.serialization import deserialize_message, serialize_message


class _FakeVehicle:
    """Stands in for a SimVehicle: only ``true_state`` is read by the publisher."""

    def __init__(self, pos, q):
        self.state = types.SimpleNamespace(pos=np.asarray(pos, float), q=np.asarray(q, float))

    def true_state(self):
        return self.state


def _random_states(rng, n):
    pos = rng.uniform(-50.0, 50.0, (n, 3))
    q = frames.quat_normalize(rng.normal(size=(n, 4)))
    return pos, q


@pytest.fixture
def node():
    rclpy.init()
    try:
        n = rclpy.create_node('truth_fast_test')
        yield n
        n.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_scalar_true_pose_matches_the_frames_module(node):
    rng = np.random.default_rng(3)
    pos, q = _random_states(rng, 200)
    # Also attitudes near yaw = +-pi (the atan2 branch cut) and level ones.
    yaw = np.array([math.pi - 1e-9, -math.pi + 1e-9, 0.0, 0.5 * math.pi])
    q_level = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=-1)
    pos = np.vstack([pos, rng.uniform(-5, 5, (4, 3))])
    q = np.vstack([q, q_level])
    scale = 2.5
    vs = [_FakeVehicle(p, qq) for p, qq in zip(pos, q)]
    tp = TruthPublisher(node, vs, scale=scale, epoch_s=10.0, dt=0.01, republish_s=100.0)
    for r, (p, qq) in enumerate(zip(pos, q)):
        x, y, z, yaw_r = tp.true_pose(r)
        enu = frames.ned_to_enu(p)
        ref_yaw = float(frames.quat_yaw(frames.quat_ned_frd_to_enu_flu(qq)))
        assert [x, y, z] == pytest.approx([enu[0] / scale, enu[1] / scale, enu[2]],
                                          abs=1e-12)
        # Compare angles on the circle (the branch cut may flip +-pi).
        assert abs(math.remainder(yaw_r - ref_yaw, 2 * math.pi)) < 1e-9


def test_non_finite_truth_is_refused(node):
    tp = TruthPublisher(node, [_FakeVehicle([0.0, float('nan'), 0.0], [1, 0, 0, 0])],
                        scale=1.0, epoch_s=0.0, dt=0.01, republish_s=100.0)
    with pytest.raises(ValueError, match='robot1 true pose'):
        tp.true_pose(0)


def test_codec_matches_rclpy_serialization(node):
    codec = cv.PoseStampedCodec(cv.FRAME)
    assert codec.ok, 'the fixed CDR layout differs from this RMW: the fast path is off'
    rng = np.random.default_rng(11)
    for _ in range(50):
        sec = int(rng.integers(0, 2**31 - 1))
        nsec = int(rng.integers(0, 10**9))
        x, y, z = rng.uniform(-1e3, 1e3, 3)
        yaw = float(rng.uniform(-math.pi, math.pi))
        data = codec.encode(sec, nsec, x, y, z, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        # Independent: the message the slow path builds, serialized by rclpy.
        ref = cv.pose_to_msg([x, y], yaw, stamp=Time(sec=sec, nanosec=nsec), z=z)
        m = deserialize_message(data, PoseStamped)
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (sec, nsec)
        assert m.header.frame_id == ref.header.frame_id == 'map'
        got = [m.pose.position.x, m.pose.position.y, m.pose.position.z, m.pose.orientation.w,
               m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z]
        want = [ref.pose.position.x, ref.pose.position.y, ref.pose.position.z,
                ref.pose.orientation.w, ref.pose.orientation.x, ref.pose.orientation.y,
                ref.pose.orientation.z]
        assert got == pytest.approx(want, abs=1e-12)
        assert codec.stamp(serialize_message(ref)) == (sec, nsec)


def test_codec_reads_big_endian_and_odd_frames(node):
    codec = cv.PoseStampedCodec('a_longer_frame')
    assert codec.ok
    m = PoseStamped()
    m.header.frame_id = 'a_longer_frame'
    m.header.stamp.sec, m.header.stamp.nanosec = 42, 7
    assert deserialize_message(codec.encode(42, 7, 1, 2, 3, 1, 0, 0, 0),
                               PoseStamped).header.frame_id == 'a_longer_frame'
    # A big-endian (CDR_BE, encapsulation 0x0000) sample of the same stamp.
    be = b'\x00\x00\x00\x00' + struct.pack('>iI', -3, 999_999_999) + b'\x00' * 8
    assert codec.stamp(be) == (-3, 999_999_999)
    # Too short for a stamp: handed to rclpy, which refuses it.
    with pytest.raises(RuntimeError):
        codec.stamp(b'\x00\x01')
