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

"""Messages <-> numpy: round trips, and every bad field refused with its name."""

import math
import struct
from types import SimpleNamespace

from builtin_interfaces.msg import Time
from infopath_ros.ros import conversions as cv
import numpy as np
import pytest
from sensor_msgs.msg import PointField


STAMP = Time(sec=12, nanosec=340_000_000)


def test_stamps_are_exact_steps_for_any_epoch():
    rng = np.random.default_rng(0)
    for epoch in (0.0, 1765660000.125, 1797199461.72):
        for k in rng.integers(0, 10 ** 7, size=50):
            st = cv.stamp_of_step(int(k), epoch_s=epoch, dt=0.01)
            assert cv.step_of_stamp(st, epoch_s=epoch, dt=0.01) == k
            # Independent: integer nanoseconds.
            ns = st.sec * 10 ** 9 + st.nanosec
            assert ns == round(epoch * 1e9) + int(k) * 10 ** 7
    with pytest.raises(ValueError, match='header.stamp.*not a step time'):
        cv.step_of_stamp(Time(sec=0, nanosec=5_000_000), epoch_s=0.0, dt=0.01)
    with pytest.raises(ValueError, match='stamp'):
        cv.to_stamp(-1.0)


def test_pose_round_trip_and_yaw():
    rng = np.random.default_rng(1)
    for _ in range(20):
        p = rng.normal(size=3)
        yaw = rng.uniform(-math.pi, math.pi)
        msg = cv.pose_to_msg(p, yaw, stamp=STAMP)
        q = msg.pose.orientation
        # Independent: a yaw-only quaternion is (cos(y/2), 0, 0, sin(y/2)).
        np.testing.assert_allclose([q.w, q.x, q.y, q.z],
                                   [math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)], atol=1e-15)
        pos, y2 = cv.pose_from_msg(msg)
        np.testing.assert_array_equal(pos, p)
        assert abs(math.remainder(y2 - yaw, 2 * math.pi)) < 1e-12
    planar = cv.pose_to_msg([1.0, 2.0], stamp=STAMP, z=1.5)
    assert planar.pose.position.z == 1.5 and planar.header.frame_id == 'map'


@pytest.mark.parametrize('field,value', [('x', math.nan), ('y', math.inf), ('z', -math.inf)])
def test_pose_refuses_non_finite(field, value):
    msg = cv.pose_to_msg([0.0, 0.0, 0.0], stamp=STAMP)
    setattr(msg.pose.position, field, value)
    with pytest.raises(ValueError, match=r'mocap/pose\.position'):
        cv.pose_from_msg(msg, field='mocap/pose')


def test_pose_refuses_bad_quaternion_and_frame():
    msg = cv.pose_to_msg([0.0, 0.0], stamp=STAMP)
    msg.pose.orientation.w = 0.5
    with pytest.raises(ValueError, match='not a unit quaternion'):
        cv.pose_from_msg(msg)
    msg = cv.pose_to_msg([0.0, 0.0], stamp=STAMP, frame_id='odom')
    with pytest.raises(ValueError, match=r"header.frame_id: expected 'map', got 'odom'"):
        cv.pose_from_msg(msg)


def test_path_round_trip_keeps_float64_and_headings():
    rng = np.random.default_rng(2)
    pts = rng.uniform(-3, 3, size=(17, 2))
    msg = cv.path_to_msg(pts, stamp=STAMP, z=2.0)
    back = cv.path_from_msg(msg, n=17)
    np.testing.assert_array_equal(back, pts)
    d = np.roll(pts, -1, axis=0) - pts
    for ps, heading in zip(msg.poses, np.arctan2(d[:, 1], d[:, 0])):
        q = ps.pose.orientation
        assert abs(math.remainder(2 * math.atan2(q.z, q.w) - heading, 2 * math.pi)) < 1e-12
        assert ps.pose.position.z == 2.0


def test_path_refuses_nan_wrong_size_and_short():
    pts = np.random.default_rng(3).uniform(size=(6, 2))
    msg = cv.path_to_msg(pts, stamp=STAMP)
    msg.poses[3].pose.position.y = math.nan
    with pytest.raises(ValueError, match=r'robot2/path\.poses\[3\]\.position: must be finite'):
        cv.path_from_msg(msg, field='robot2/path')
    with pytest.raises(ValueError, match=r'path\.poses: expected 7 waypoints, got 6'):
        cv.path_from_msg(cv.path_to_msg(pts, stamp=STAMP), n=7)
    with pytest.raises(ValueError, match='at least|>= 3'):
        cv.path_from_msg(cv.path_to_msg(pts[:2], stamp=STAMP))


def test_multiarray_round_trip_and_layout_checks():
    a = np.arange(24.0).reshape(2, 3, 4) * 0.5
    msg = cv.array_to_multiarray(a, ('robot', 'basis', 'k'))
    assert [d.stride for d in msg.layout.dim] == [24, 12, 4]     # ROS C-order convention
    np.testing.assert_array_equal(cv.multiarray_to_array(msg, labels=('robot', 'basis', 'k')), a)
    with pytest.raises(ValueError, match='expected labels'):
        cv.multiarray_to_array(msg, labels=('robot',))
    with pytest.raises(ValueError, match=r'expected shape \(2, 5, None\)'):
        cv.multiarray_to_array(msg, shape=(2, 5, None))
    bad = cv.array_to_multiarray(a, ('robot', 'basis', 'k'))
    bad.data = bad.data[:-1]
    with pytest.raises(ValueError, match='margins.data: expected 24 values, got 23'):
        cv.multiarray_to_array(bad, field='margins')
    bad = cv.array_to_multiarray(a, ('robot', 'basis', 'k'))
    bad.layout.dim[1].stride = 5
    with pytest.raises(ValueError, match='stride'):
        cv.multiarray_to_array(bad)
    bad = cv.array_to_multiarray(a, ('robot', 'basis', 'k'))
    bad.data[7] = math.inf
    with pytest.raises(ValueError, match=r'array.data\[7\]: must be finite'):
        cv.multiarray_to_array(bad)


def test_cloud_round_trip_against_struct_packing():
    rng = np.random.default_rng(4)
    cols = {'x': rng.normal(size=5), 'y': rng.normal(size=5), 'a_hat': rng.uniform(size=5)}
    msg = cv.cloud_to_msg(cols, stamp=STAMP)
    # Independent decoding of the documented layout: little-endian float64, field order.
    raw = bytes(msg.data)
    vals = struct.unpack('<15d', raw)
    np.testing.assert_array_equal(np.array(vals).reshape(5, 3),
                                  np.column_stack([cols['x'], cols['y'], cols['a_hat']]))
    out = cv.cloud_from_msg(msg, fields=('a_hat', 'x'), n=5)
    np.testing.assert_array_equal(out['a_hat'], cols['a_hat'])
    np.testing.assert_array_equal(out['x'], cols['x'])


def test_cloud_refuses_nan_sizes_and_layouts():
    msg = cv.cloud_to_msg({'x': [0.0, 1.0], 'phi': [2.0, 3.0]}, stamp=STAMP)
    data = bytearray(msg.data)
    data[8 * 3:8 * 4] = np.array([math.nan]).tobytes()          # phi of point 1
    msg.data = bytes(data)
    with pytest.raises(ValueError, match=r'robot1/measurement\.phi\[1\]: must be finite'):
        cv.cloud_from_msg(msg, fields=('phi',), field='robot1/measurement')
    ok = cv.cloud_to_msg({'x': [0.0, 1.0], 'phi': [2.0, 3.0]}, stamp=STAMP)
    with pytest.raises(ValueError, match='expected 3 points, got 2'):
        cv.cloud_from_msg(ok, fields=('phi',), n=3)
    with pytest.raises(ValueError, match="no field 'b'"):
        cv.cloud_from_msg(ok, fields=('b',))
    trunc = cv.cloud_to_msg({'x': [0.0, 1.0], 'phi': [2.0, 3.0]}, stamp=STAMP)
    trunc.data = bytes(trunc.data)[:-8]
    with pytest.raises(ValueError, match='bytes do not match'):
        cv.cloud_from_msg(trunc, fields=('phi',))
    f32 = cv.cloud_to_msg({'x': [0.0], 'phi': [2.0]}, stamp=STAMP)
    f32.fields[1].datatype = PointField.FLOAT32
    with pytest.raises(ValueError, match='expected one float64'):
        cv.cloud_from_msg(f32, fields=('phi',))
    with pytest.raises(ValueError, match=r'cloud\.phi\[0\]: must be finite'):
        cv.cloud_to_msg({'phi': [math.inf]}, stamp=STAMP)


def _odd_cloud(rng, width=4, height=3):
    """Return a cloud this package never writes: unaligned float64s, a uint8, padding, 2-D."""
    step = 29                                   # i u1 @0, a f8 @1, b f8 @13, c f8 @21
    fields = [SimpleNamespace(name='i', offset=0, datatype=PointField.UINT8, count=1),
              SimpleNamespace(name='a', offset=1, datatype=PointField.FLOAT64, count=1),
              SimpleNamespace(name='b', offset=13, datatype=PointField.FLOAT64, count=1),
              SimpleNamespace(name='c', offset=21, datatype=PointField.FLOAT64, count=1)]
    data = bytearray(rng.integers(0, 256, size=step * width * height, dtype=np.uint8))
    for p in range(width * height):
        for f in fields[1:]:
            value = rng.normal() * 10.0 ** int(rng.integers(-300, 300))
            struct.pack_into('<d', data, p * step + f.offset, value)
    return SimpleNamespace(header=SimpleNamespace(frame_id='map'), height=height,
                           width=width, fields=fields, is_bigendian=False, point_step=step,
                           row_step=step * width, data=bytes(data), is_dense=True)


def test_cloud_reader_is_the_per_point_unpacking():
    rng = np.random.default_rng(8)
    for width, height in ((4, 3), (1, 1), (0, 2), (17, 1)):
        msg = _odd_cloud(rng, width, height)
        got = cv.cloud_from_msg(msg, fields=('c', 'a', 'b'), n=width * height)
        assert list(got) == ['c', 'a', 'b']
        # Reference: struct.unpack of each point's bytes at each field's offset.
        for f in msg.fields[1:]:
            want = [struct.unpack_from('<d', msg.data, p * msg.point_step + f.offset)[0]
                    for p in range(width * height)]
            assert got[f.name].dtype == np.float64 and got[f.name].flags.writeable
            np.testing.assert_array_equal(got[f.name], want)
    # Any object with the attributes reads (no rclpy message needed); data as a list too.
    msg.data = list(msg.data)
    assert cv.cloud_from_msg(msg, fields=('b',), frame_id=None)['b'].shape == (17,)


def test_cloud_round_trips_every_column_in_order():
    rng = np.random.default_rng(9)
    cols = {'x': rng.normal(size=7), 'y': rng.normal(size=7), 'Z': rng.uniform(size=7) * 1e300,
            'tiny': np.full(7, 5e-324)}
    for msg in (cv.cloud_to_msg(cols, stamp=STAMP),
                cv.cloud_codec().decode(cv.cloud_to_bytes(cols, stamp=STAMP))):
        out = cv.cloud_from_msg(msg)                # fields=None: every field
        assert list(out) == list(cols)
        for k in cols:
            np.testing.assert_array_equal(out[k], cols[k])
    empty = cv.cloud_from_msg(cv.cloud_to_msg({'x': [], 'y': []}, stamp=STAMP), n=0)
    assert {k: v.shape for k, v in empty.items()} == {'x': (0,), 'y': (0,)}


def test_cloud_reader_names_the_bad_layout():
    rng = np.random.default_rng(10)
    msg = _odd_cloud(rng)
    msg.row_step = 28 * 4
    with pytest.raises(ValueError, match=r'zones\.data: 348 bytes do not match point_step 29 '
                                         r'x 4 x 3 \(row_step 112\)'):
        cv.cloud_from_msg(msg, fields=('a',), field='zones')
    msg = _odd_cloud(rng)
    msg.point_step, msg.row_step = 24, 96                 # c (offset 21) sticks out
    msg.data = msg.data[:96 * 3]
    with pytest.raises(ValueError, match=r'zones\.fields\[c\]: expected one float64 inside '
                                         r'the point .*point_step 24.*offset 21'):
        cv.cloud_from_msg(msg, fields=('a', 'c'), field='zones')
    assert cv.cloud_from_msg(msg, fields=('a', 'b'))['a'].shape == (12,)
    msg.point_step = msg.row_step = 0
    msg.data = b''
    with pytest.raises(ValueError, match=r'cloud\.point_step: must be >= 1 byte, got 0'):
        cv.cloud_from_msg(msg, fields=('a',))
    msg = _odd_cloud(rng)
    msg.data = msg.data[:-1]
    with pytest.raises(ValueError, match='347 bytes do not match point_step 29 x 4 x 3'):
        cv.cloud_from_msg(msg, fields=('a',))
    msg = _odd_cloud(rng)
    with pytest.raises(ValueError, match=r"cloud\.fields: no field 'phi' \(has \['a', 'b', "
                                         r"'c', 'i'\]\)"):
        cv.cloud_from_msg(msg, fields=('a', 'phi'))
    with pytest.raises(ValueError, match=r'fields\[i\]: expected one float64.*got datatype 2'):
        cv.cloud_from_msg(msg)                            # every field: i is a uint8
    msg.fields[2].count = 2
    with pytest.raises(ValueError, match=r'fields\[b\]: .*count 2'):
        cv.cloud_from_msg(msg, fields=('b',))
    msg = _odd_cloud(rng)
    msg.is_bigendian = True
    with pytest.raises(ValueError, match=r'cloud\.is_bigendian'):
        cv.cloud_from_msg(msg, fields=('a',))
    msg.is_bigendian, msg.header.frame_id = False, 'odom'
    with pytest.raises(ValueError, match=r"cloud\.header\.frame_id: expected 'map', got 'odom'"):
        cv.cloud_from_msg(msg, fields=('a',))


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_cloud_reader_refuses_non_finite_values_naming_the_point(bad):
    msg = _odd_cloud(np.random.default_rng(11))
    data = bytearray(msg.data)
    struct.pack_into('<d', data, 7 * msg.point_step + 13, bad)       # b of point 7
    msg.data = bytes(data)
    with pytest.raises(ValueError, match=rf'robot2/estimate\.b\[7\]: must be finite, got '
                                         rf'{bad!r}'):
        cv.cloud_from_msg(msg, fields=('a', 'b'), field='robot2/estimate')
    assert np.isfinite(cv.cloud_from_msg(msg, fields=('a', 'c'))['a']).all()


def test_waypoints_cloud_is_the_same_path():
    pts = np.random.default_rng(6).uniform(size=(9, 2))
    msg = cv.waypoints_to_msg(pts, stamp=STAMP)
    np.testing.assert_array_equal(cv.waypoints_from_msg(msg, n=9), pts)
    np.testing.assert_array_equal(cv.waypoints_from_msg(msg),
                                  cv.path_from_msg(cv.path_to_msg(pts, stamp=STAMP)))
    with pytest.raises(ValueError, match='robot1/waypoints: expected 8 points, got 9'):
        cv.waypoints_from_msg(msg, n=8, field='robot1/waypoints')
    with pytest.raises(ValueError, match='>= 3 waypoints'):
        cv.waypoints_from_msg(cv.waypoints_to_msg(pts[:2], stamp=STAMP))


def test_a_serialized_pose_reads_as_the_message_does():
    import rclpy
    from rclpy.serialization import serialize_message

    from infopath_ros.ros.conversions import pose_from_raw, PoseStampedCodec

    rclpy.init()
    try:
        codec = PoseStampedCodec()
        assert codec.ok
        rng = np.random.default_rng(5)
        for k in range(100):
            yaw = float(rng.uniform(-np.pi, np.pi))
            pos = rng.uniform(-100, 100, 3)
            msg = cv.pose_to_msg(pos, yaw, stamp=cv.to_stamp(1e9 + k * 0.37))
            data = serialize_message(msg)
            got_pos, got_yaw, q, stamp_ns = pose_from_raw(data, codec)
            ref_pos, ref_yaw = cv.pose_from_msg(msg)
            assert got_pos.tolist() == ref_pos.tolist() and got_yaw == ref_yaw
            o = msg.pose.orientation
            assert q == (o.w, o.x, o.y, o.z)
            assert stamp_ns == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        # Every refusal of the message reader, with the same words.
        bad = [('header.frame_id', {'frame': 'odom'}),
               (r'position\[1\]: must be finite', {'y': float('nan')}),
               (r'orientation\[0\]: must be finite', {'qw': float('inf')}),
               ('not a unit quaternion', {'qw': 0.5})]
        for match, change in bad:
            msg = cv.pose_to_msg([1.0, 2.0, 3.0], 0.0, stamp=cv.to_stamp(5.0))
            msg.header.frame_id = change.get('frame', 'map')
            msg.pose.position.y = change.get('y', 2.0)
            msg.pose.orientation.w = change.get('qw', 1.0)
            with pytest.raises(ValueError, match=match):
                cv.pose_from_msg(msg)
            with pytest.raises(ValueError, match=match):
                pose_from_raw(serialize_message(msg), codec)
        # Another frame name (another layout length) still reads; garbage is refused.
        other = PoseStampedCodec('a_long_frame_name')
        data = other.encode(7, 8, 1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0)
        assert pose_from_raw(data, codec, frame_id='a_long_frame_name')[0].tolist() == [
            1.0, 2.0, 3.0]
        # A big-endian sample (CDR_BE, encapsulation 0x0000), built by hand.
        import struct
        be = (b'\x00\x00\x00\x00' + struct.pack('>iI', 3, 4) + struct.pack('>I', 4) + b'map\0'
              + struct.pack('>7d', -1.0, 0.5, 2.0, 0.0, 0.0, 0.0, 1.0))
        assert codec.decode(be) == (3, 4, 'map', -1.0, 0.5, 2.0, 1.0, 0.0, 0.0, 0.0)
        for junk in (b'', b'\x00\x01\x00\x00', bytes(range(40)), data[:-3]):
            with pytest.raises(ValueError, match='pose'):
                pose_from_raw(junk, codec)
    finally:
        rclpy.try_shutdown()


def test_serialized_clouds_read_and_write_as_rclpy_does():
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import PointCloud2

    codec = cv.cloud_codec()
    assert codec.ok
    rng = np.random.default_rng(11)
    names = ['x', 'y', 'phi', 'a_hat', 'dS_dx', 'flight_s', 'Z']
    for trial in range(60):
        # Names and frames of every length mod 4 move the padding; n = 0 too.
        cols = {k: rng.normal(size=trial % 7) for k in rng.permutation(names)[:1 + trial % 5]}
        frame = 'map' if trial % 3 else 'f' * (trial % 9)
        stamp = Time(sec=int(rng.integers(0, 2**31 - 1)), nanosec=int(rng.integers(0, 10**9)))
        msg = cv.cloud_to_msg(cols, stamp=stamp, frame_id=frame)
        view = codec.decode(serialize_message(msg))
        assert isinstance(view, cv.CloudView)
        assert cv._cloud_attrs(view) == cv._cloud_attrs(msg)
        mine = cv.cloud_to_bytes(cols, stamp=stamp, frame_id=frame)
        assert cv._cloud_attrs(deserialize_message(mine, PointCloud2)) == cv._cloud_attrs(msg)
        want = list(cols)[::-1]
        got, ref = (cv.cloud_from_msg(c, fields=want, frame_id=frame) for c in (view, msg))
        for k in want:
            assert got[k].tolist() == ref[k].tolist() == cols[k].tolist()
    pts = rng.uniform(size=(44, 2))
    data = cv.waypoints_to_bytes(pts, stamp=STAMP)
    np.testing.assert_array_equal(cv.waypoints_from_msg(codec.decode(data), n=44), pts)
    # Clouds this package never writes (other types, offsets, rows, flags) read the same.
    odd = PointCloud2()
    odd.header.stamp, odd.header.frame_id = STAMP, 'map'
    odd.height, odd.width, odd.point_step, odd.row_step = 2, 3, 13, 39
    odd.fields = [PointField(name='i', offset=0, datatype=PointField.UINT8, count=1),
                  PointField(name='phi', offset=1, datatype=PointField.FLOAT64, count=1),
                  PointField(name='w', offset=9, datatype=PointField.FLOAT32, count=1)]
    odd.is_bigendian, odd.is_dense = True, False
    odd.data = bytes(rng.integers(0, 256, size=78, dtype=np.uint8))
    view = codec.decode(serialize_message(odd))
    assert cv._cloud_attrs(view) == cv._cloud_attrs(odd)
    odd.is_bigendian = False
    odd.data = bytes(13) * 6                      # finite values: 0.0 everywhere
    ok_view = codec.decode(serialize_message(odd))
    assert cv.cloud_from_msg(ok_view, fields=('phi',))['phi'].tolist() == [0.0] * 6
    # The readers refuse a view with the words they use for the message.
    for c in (odd, ok_view):
        with pytest.raises(ValueError, match=r'fields\[w\]: expected one float64'):
            cv.cloud_from_msg(c, fields=('w',))
    nan = bytearray(serialize_message(cv.cloud_to_msg({'x': [0.0, 1.0], 'phi': [2.0, 3.0]},
                                                      stamp=STAMP)))
    nan[-1 - 8:-1] = np.array([math.nan]).tobytes()        # phi of point 1, before is_dense
    with pytest.raises(ValueError, match=r'robot1/measurement\.phi\[1\]: must be finite'):
        cv.cloud_from_msg(codec.decode(bytes(nan)), fields=('phi',), field='robot1/measurement')
    # Bytes outside the layout go to rclpy; what it cannot read is a ValueError.
    good = serialize_message(msg)
    for junk in (b'', b'\x00\x01\x00\x00', bytes(range(40)), good[:-3]):
        with pytest.raises(ValueError, match='not a serialized sensor_msgs/PointCloud2'):
            codec.decode(junk)
    # Trailing bytes (a DDS sample's padding) are ignored, as rclpy ignores them.
    padded = good + b'\0' * 3
    assert cv._cloud_attrs(codec.decode(padded)) == cv._cloud_attrs(
        deserialize_message(padded, PointCloud2)) == cv._cloud_attrs(msg)
    # The writer refuses what cloud_to_msg refuses.
    with pytest.raises(ValueError, match=r'cloud\.phi\[0\]: must be finite'):
        cv.cloud_to_bytes({'phi': [math.inf]}, stamp=STAMP)
    with pytest.raises(ValueError, match="cloud.y: expected 2 values like 'x', got 1"):
        cv.cloud_to_bytes({'x': [0.0, 1.0], 'y': [1.0]}, stamp=STAMP)
    with pytest.raises(ValueError, match='needs at least one column'):
        cv.cloud_to_bytes({}, stamp=STAMP)
    with pytest.raises(ValueError, match=r'expected an \(n, 2\) array'):
        cv.waypoints_to_bytes(np.zeros((4, 3)), stamp=STAMP)


def test_a_held_message_holds_for_its_hold_and_a_bad_hold_is_refused_by_name():
    """ros.lockstep: ``hold`` steps after the stamp's; a bad one names the field and value."""
    from infopath_ros.ros import lockstep

    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    msg = cv.waypoints_to_msg(path, stamp=cv.stamp_of_step(7, epoch_s=0.0, dt=0.01))
    got, until = lockstep.held_waypoints(msg, 7)       # no column: its own step only
    np.testing.assert_array_equal(got, path)
    assert until == 7
    store = lockstep.StepStore()
    for hold in (0.0, 4.0):
        d = {'x': path[:, 0], 'y': path[:, 1], 'hold': np.full(3, hold)}
        msg = cv.cloud_to_msg(d, stamp=cv.stamp_of_step(7, epoch_s=0.0, dt=0.01))
        assert lockstep.held_waypoints(msg, 7)[1] == 7 + hold
    store.put_held('path', 7, path, 11)
    assert store.missing(11, ['path']) == [] and store.missing(12, ['path']) == ['path']
    assert [store.covers(k, 'path') for k in (6, 7, 11, 12)] == [False, True, True, False]
    assert not store.covers(7, 'other')
    assert store.get('path', 9) is path
    for hold in ([-1.0] * 3, [2.5] * 3, [1.0, 2.0, 1.0], [1e6] * 3):
        d = {'x': path[:, 0], 'y': path[:, 1], 'hold': np.asarray(hold)}
        msg = cv.cloud_to_msg(d, stamp=cv.stamp_of_step(7, epoch_s=0.0, dt=0.01))
        with pytest.raises(ValueError, match=r'robot2/waypoints\.hold: .*got'):
            lockstep.held_waypoints(msg, 7, field='robot2/waypoints')
