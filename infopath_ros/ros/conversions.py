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
Messages <-> numpy: the only place where ROS messages meet the core's arrays.

Every reader validates before it returns: wrong frame, wrong size or a NaN/inf value
raise a ``ValueError`` whose message starts with the offending field (``'path.poses[3]'``,
``'estimate.a_hat'``) and the value. Nodes catch it, log it rate-limited and drop the
message (``infopath_ros.ros.node``), so bad data never reach the core.

Conventions: positions are ENU metres in the frame ``map``; the core is planar, so the
readers return ``(n, 2)`` arrays and the writers put the configured flight altitude in
``z``. Yaw is about ENU ``z`` (0 = east, counter-clockwise). Stamps carry the lock-step
time ``t_k = epoch + k dt`` (:func:`stamp_of_step`, :func:`step_of_stamp`).

Tabular per-step data (estimates, speed profiles, gradients, the accumulation field,
point measurements) travel as ``sensor_msgs/PointCloud2`` with named ``float64`` fields:
it is the standard message that has both a header (the lock step needs the stamp) and
self-describing columns. ``std_msgs/Float64MultiArray`` (no header) carries team
summaries whose step does not matter (``margins``), with labelled layout dimensions.
"""

import math
import struct

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import numpy as np
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ..core.frames import quat_from_euler


#: Frame of every position of the package (ENU).
FRAME = 'map'

# Quaternions further than this from unit norm are refused (rather than renormalised):
# a publisher that sends them has a bug worth seeing.
_QUAT_NORM_TOL = 1e-3


# -- time ---------------------------------------------------------------------------------

def to_stamp(t_s):
    """
    Return a ``builtin_interfaces/Time`` for ``t_s`` seconds (rounded to the nanosecond).

    Raises
    ------
    ValueError
        ``t_s`` negative or not finite.

    """
    t = float(t_s)
    if not math.isfinite(t) or t < 0:
        raise ValueError(f'stamp: must be finite and >= 0 s, got {t_s!r}')
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def from_stamp(stamp):
    """Return the seconds of a ``builtin_interfaces/Time``."""
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_of_step(k, *, epoch_s, dt):
    """
    Return the stamp of lock-step ``k``: ``t_k = epoch_s + k dt`` [s].

    The sum is formed in integer nanoseconds, so it is exact for any epoch (a wall-clock
    epoch of 1.7e9 s has only ~2e-7 s of float resolution).
    """
    ns = int(round(epoch_s * 1e9)) + int(k) * int(round(dt * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def step_of_stamp(stamp, *, epoch_s, dt, field='header.stamp'):
    """
    Return the lock-step index ``k`` of a stamp, ``round((t - epoch_s) / dt)``.

    Raises
    ------
    ValueError
        The stamp is more than 1 us off the step grid, or before the epoch.

    """
    ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec) - int(round(epoch_s * 1e9))
    dt_ns = int(round(dt * 1e9))
    k = int(round(ns / dt_ns))
    if k < 0 or abs(ns - k * dt_ns) > 1000:
        raise ValueError(f'{field}: {from_stamp(stamp):.9f} s is not a step time '
                         f'epoch + k dt (epoch {epoch_s} s, dt {dt} s)')
    return k


# -- checks -------------------------------------------------------------------------------

def _finite(a, field):
    a = np.asarray(a, dtype=float)
    bad = ~np.isfinite(a)
    if bad.any():
        idx = np.argwhere(bad)[0]
        where = ''.join(f'[{int(i)}]' for i in idx) if a.ndim else ''
        raise ValueError(f'{field}{where}: must be finite, got {float(a[tuple(idx)])!r}')
    return a


def _frame(header, frame_id, field):
    if frame_id is not None and header.frame_id != frame_id:
        raise ValueError(f'{field}.header.frame_id: expected {frame_id!r}, '
                         f'got {header.frame_id!r}')


def _checked_pose(frame, x, y, z, qw, qx, qy, qz, frame_id, field):
    """
    Return ``(position (3,) ndarray, yaw)`` of a pose's fields, checked.

    Scalar maths (a pose is read per message at 100 Hz in several nodes: numpy's
    per-call cost on 3- and 4-vectors was most of it). The errors name the field as
    :func:`_finite` does: ``pose.position[1]: must be finite, got nan``.
    """
    if frame_id is not None and frame != frame_id:
        raise ValueError(f'{field}.header.frame_id: expected {frame_id!r}, got {frame!r}')
    for i, v in enumerate((x, y, z)):
        if not math.isfinite(v):
            raise ValueError(f'{field}.position[{i}]: must be finite, got {v!r}')
    for i, v in enumerate((qw, qx, qy, qz)):
        if not math.isfinite(v):
            raise ValueError(f'{field}.orientation[{i}]: must be finite, got {v!r}')
    norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if abs(norm - 1.0) > _QUAT_NORM_TOL:
        raise ValueError(f'{field}.orientation: not a unit quaternion (norm {norm:.6g})')
    w, x_, y_, z_ = qw / norm, qx / norm, qy / norm, qz / norm
    yaw = math.atan2(2 * (w * z_ + x_ * y_), 1 - 2 * (y_ * y_ + z_ * z_))
    return np.array([x, y, z], dtype=float), yaw


def _set_yaw(pose, yaw):
    w, x, y, z = quat_from_euler(0.0, 0.0, float(yaw))
    pose.orientation.w, pose.orientation.x = float(w), float(x)
    pose.orientation.y, pose.orientation.z = float(y), float(z)


# -- poses --------------------------------------------------------------------------------

def pose_to_msg(position, yaw=0.0, *, stamp, frame_id=FRAME, z=None):
    """
    Build a ``geometry_msgs/PoseStamped``.

    Parameters
    ----------
    position : (2,) or (3,) array_like
        ENU position [m]; a planar position gets ``z`` (default 0).
    yaw : float
        Heading about ENU ``z`` [rad].
    stamp : builtin_interfaces/Time
    frame_id : str
    z : float, optional
        Altitude [m] for a planar position.

    """
    p = _finite(np.asarray(position, dtype=float).ravel(), 'pose.position')
    if p.shape not in ((2,), (3,)):
        raise ValueError(f'pose.position: expected 2 or 3 entries, got {p.shape}')
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y = float(p[0]), float(p[1])
    msg.pose.position.z = float(p[2]) if len(p) == 3 else float(z or 0.0)
    _set_yaw(msg.pose, _finite(yaw, 'pose.yaw'))
    return msg


def pose_from_msg(msg, *, frame_id=FRAME, field='pose'):
    """
    Read a ``geometry_msgs/PoseStamped``.

    Returns
    -------
    position : (3,) ndarray
        ENU position [m].
    yaw : float
        [rad], from a unit quaternion.

    Raises
    ------
    ValueError
        Wrong frame, non-finite position or orientation, or a non-unit quaternion.

    """
    p, q = msg.pose.position, msg.pose.orientation
    return _checked_pose(msg.header.frame_id, p.x, p.y, p.z, q.w, q.x, q.y, q.z, frame_id,
                         field)


class PoseStampedCodec:
    """
    Read and write serialized ``geometry_msgs/PoseStamped`` (CDR) without rclpy messages.

    Why: a node that takes 100 poses a second builds six Python message objects for
    each (PoseStamped, Header, Time, Pose, Point, Quaternion) before it reads seven
    floats; with a raw subscription (``create_subscription(..., raw=True)``) it gets the
    bytes and this reads them (``bench/bench_bridge.py``: the bridge's and the SITL
    truth's hot paths). The serialized form is a fixed layout: a 4-byte encapsulation
    header (byte 1: 1 little endian, 0 big endian), ``header.stamp`` (int32 sec, uint32
    nanosec), ``frame_id`` (uint32 length with the NUL, the bytes, padding to 8 from the
    end of the encapsulation header), then 7 float64 (position, orientation x y z w).
    Decision: the layout is checked once against ``rclpy.serialization`` on a message
    with distinct values; where it differs (another RMW's encoding) :attr:`ok` is False
    and the caller keeps to Python messages. A sample that does not fit the layout is
    handed to rclpy's deserializer (which raises on garbage).

    Parameters
    ----------
    frame_id : str
        The frame :meth:`encode` writes.

    """

    def __init__(self, frame_id=FRAME):
        from rclpy.serialization import deserialize_message, serialize_message

        self._deserialize = deserialize_message
        frame = frame_id.encode() + b'\0'
        pad = (-(12 + len(frame))) % 8
        self._head = struct.Struct('<4siI')
        self._frame = struct.pack('<I', len(frame)) + frame + b'\0' * pad
        self._stamp_le, self._stamp_be = struct.Struct('<iI'), struct.Struct('>iI')
        self._len_le, self._len_be = struct.Struct('<I'), struct.Struct('>I')
        self._body_le, self._body_be = struct.Struct('<7d'), struct.Struct('>7d')
        probe = PoseStamped()
        probe.header.stamp.sec, probe.header.stamp.nanosec = 1_700_000_123, 456_789_012
        probe.header.frame_id = frame_id
        o, q = probe.pose.position, probe.pose.orientation
        o.x, o.y, o.z, q.w, q.x, q.y, q.z = 1.5, -2.25, 3.125, 0.5, -0.5, 0.25, -0.75
        ref = serialize_message(probe)
        self._encap = ref[:4]
        mine = self.encode(1_700_000_123, 456_789_012, 1.5, -2.25, 3.125, 0.5, -0.5, 0.25,
                           -0.75)
        # The padding bytes of rclpy's output are not defined (seen non-zero): skip them.
        cut, rest = 4 + 12 + len(frame), 4 + 12 + len(frame) + pad
        self.ok = (len(mine) == len(ref) and mine[:cut] == ref[:cut]
                   and mine[rest:] == ref[rest:]
                   and self.stamp(ref) == (1_700_000_123, 456_789_012)
                   and self.decode(ref) == (1_700_000_123, 456_789_012, frame_id, 1.5,
                                            -2.25, 3.125, 0.5, -0.5, 0.25, -0.75))

    def encode(self, sec, nanosec, x, y, z, qw, qx, qy, qz):
        """Return the serialized PoseStamped (``frame_id`` of the constructor)."""
        return (self._head.pack(self._encap, sec, nanosec) + self._frame
                + self._body_le.pack(x, y, z, qx, qy, qz, qw))

    def stamp(self, data):
        """Return ``(sec, nanosec)`` of a serialized PoseStamped."""
        if len(data) < 12:
            st = self._deserialize(data, PoseStamped).header.stamp
            return int(st.sec), int(st.nanosec)
        return (self._stamp_le if data[1] & 1 else self._stamp_be).unpack_from(data, 4)

    def decode(self, data):
        """Return ``(sec, nanosec, frame_id, x, y, z, qw, qx, qy, qz)`` of a sample."""
        little = len(data) > 1 and data[1] & 1
        if len(data) >= 16:
            n = (self._len_le if little else self._len_be).unpack_from(data, 12)[0]
            body = 4 + 12 + n + (-(12 + n)) % 8
            if n >= 1 and len(data) == body + 56 and data[16 + n - 1] == 0:
                sec, nanosec = (self._stamp_le if little else self._stamp_be).unpack_from(
                    data, 4)
                x, y, z, qx, qy, qz, qw = (self._body_le if little
                                           else self._body_be).unpack_from(data, body)
                frame = bytes(data[16:16 + n - 1]).decode('utf-8', 'replace')
                return sec, nanosec, frame, x, y, z, qw, qx, qy, qz
        m = self._deserialize(bytes(data), PoseStamped)
        p, q = m.pose.position, m.pose.orientation
        return (int(m.header.stamp.sec), int(m.header.stamp.nanosec), m.header.frame_id,
                p.x, p.y, p.z, q.w, q.x, q.y, q.z)


def pose_from_raw(data, codec, *, frame_id=FRAME, field='pose'):
    """
    Read a serialized ``PoseStamped`` as :func:`pose_from_msg` reads the message.

    Returns
    -------
    position : (3,) ndarray
    yaw : float
    q : tuple
        ``(w, x, y, z)`` as sent.
    stamp_ns : int
        ``header.stamp`` [ns].

    Raises
    ------
    ValueError
        As :func:`pose_from_msg`, and for bytes that are no PoseStamped.

    """
    try:
        sec, nanosec, frame, x, y, z, qw, qx, qy, qz = codec.decode(data)
    except Exception as exc:   # rclpy's deserializer raises RuntimeError / others
        raise ValueError(f'{field}: not a serialized PoseStamped ({exc})') from None
    pos, yaw = _checked_pose(frame, x, y, z, qw, qx, qy, qz, frame_id, field)
    return pos, yaw, (qw, qx, qy, qz), sec * 1_000_000_000 + nanosec


# -- paths --------------------------------------------------------------------------------

def path_to_msg(points, *, stamp, frame_id=FRAME, z=0.0):
    """
    Build a ``nav_msgs/Path`` from a closed path ``(n, 2)`` [m].

    The closing segment is implicit (the last pose is not repeated). Each pose faces
    the next waypoint (yaw along its segment), so viewers show the direction of travel.
    """
    p = _finite(points, 'path.points')
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 1:
        raise ValueError(f'path.points: expected an (n, 2) array, got shape {p.shape}')
    d = np.roll(p, -1, axis=0) - p
    half = 0.5 * np.arctan2(d[:, 1], d[:, 0])
    # A yaw-only quaternion, vectorised (a numpy call per pose costs more than the pose).
    qw, qz = np.cos(half).tolist(), np.sin(half).tolist()
    msg = Path()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    zf = float(z)
    poses = []
    for (x, y), w, qzi in zip(p.tolist(), qw, qz):
        ps = PoseStamped()
        ps.header = msg.header
        pos, ori = ps.pose.position, ps.pose.orientation
        pos.x, pos.y, pos.z = x, y, zf
        ori.w, ori.z = w, qzi
        poses.append(ps)
    msg.poses = poses
    return msg


def path_from_msg(msg, *, n=None, frame_id=FRAME, field='path', min_points=3):
    """
    Read a ``nav_msgs/Path`` as a closed path ``(n, 2)`` [m].

    Parameters
    ----------
    msg : nav_msgs/Path
    n : int, optional
        Required number of waypoints (a robot's path keeps its size).
    frame_id : str
    field : str
        Name used in error messages.
    min_points : int
        Fewest waypoints of a closed path.

    Raises
    ------
    ValueError
        Wrong frame or size, or a non-finite coordinate.

    """
    _frame(msg.header, frame_id, field)
    k = len(msg.poses)
    if n is not None and k != n:
        raise ValueError(f'{field}.poses: expected {n} waypoints, got {k}')
    if k < min_points:
        raise ValueError(f'{field}.poses: a closed path needs >= {min_points} waypoints, got {k}')
    pts = np.array([(ps.pose.position.x, ps.pose.position.y) for ps in msg.poses], dtype=float)
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f'{field}.poses[{i}].position: must be finite, got {pts[i].tolist()}')
    return pts


def waypoints_to_msg(points, *, stamp, frame_id=FRAME):
    """
    Build the lock step's compact path: a PointCloud2 of the waypoints (fields ``x, y``).

    The same closed path as :func:`path_to_msg`, at a fraction of the cost: rclpy takes
    ~1.5 ms to deserialise a 44-pose ``nav_msgs/Path`` (a Python object per pose) and
    ~0.05 ms for this cloud, and every robot's path has half a dozen readers per step.
    """
    return cloud_to_msg(_waypoint_columns(points), stamp=stamp, frame_id=frame_id)


def _waypoint_columns(points):
    p = _finite(points, 'waypoints.points')
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f'waypoints.points: expected an (n, 2) array, got shape {p.shape}')
    return {'x': p[:, 0], 'y': p[:, 1]}


def waypoints_from_msg(msg, *, n=None, frame_id=FRAME, field='waypoints', min_points=3):
    """
    Read a :func:`waypoints_to_msg` cloud as a closed path ``(n, 2)`` [m].

    Raises
    ------
    ValueError
        Wrong frame, size or layout, too few waypoints, or a non-finite coordinate.

    """
    d = cloud_from_msg(msg, fields=('x', 'y'), n=n, frame_id=frame_id, field=field)
    if len(d['x']) < min_points:
        raise ValueError(f'{field}: a closed path needs >= {min_points} waypoints, '
                         f'got {len(d["x"])}')
    return np.column_stack([d['x'], d['y']])


# -- Float64MultiArray --------------------------------------------------------------------

def array_to_multiarray(values, labels):
    """
    Build a ``std_msgs/Float64MultiArray`` of a C-ordered array with labelled dimensions.

    Parameters
    ----------
    values : array_like
        Any shape; ``len(labels) == values.ndim``.
    labels : sequence of str
        One name per dimension, e.g. ``('robot',)`` or ``('robot', 'basis')``.

    """
    a = _finite(values, 'array')
    labels = tuple(labels)
    if len(labels) != a.ndim:
        raise ValueError(f'labels: expected {a.ndim} labels, got {len(labels)}')
    msg = Float64MultiArray()
    stride = a.size
    for lab, size in zip(labels, a.shape):
        msg.layout.dim.append(MultiArrayDimension(label=str(lab), size=int(size),
                                                  stride=int(stride)))
        stride //= max(size, 1)
    msg.layout.data_offset = 0
    msg.data = a.ravel().tolist()
    return msg


def multiarray_to_array(msg, *, labels=None, shape=None, field='array'):
    """
    Read a ``std_msgs/Float64MultiArray`` written by :func:`array_to_multiarray`.

    Parameters
    ----------
    labels : sequence of str, optional
        Required dimension labels.
    shape : tuple, optional
        Required shape; ``None`` entries accept any size.

    Raises
    ------
    ValueError
        Labels, sizes, strides or the data length disagree, or a value is not finite.

    """
    dims = list(msg.layout.dim)
    got = tuple(d.label for d in dims)
    if labels is not None and got != tuple(labels):
        raise ValueError(f'{field}.layout.dim: expected labels {tuple(labels)}, got {got}')
    if msg.layout.data_offset != 0:
        raise ValueError(f'{field}.layout.data_offset: expected 0, got {msg.layout.data_offset}')
    sizes = tuple(int(d.size) for d in dims)
    if shape is not None:
        if len(shape) != len(sizes) or any(s is not None and s != g
                                           for s, g in zip(shape, sizes)):
            raise ValueError(f'{field}.layout.dim: expected shape {tuple(shape)}, got {sizes}')
    stride = int(np.prod(sizes)) if sizes else 0
    for d, size in zip(dims, sizes):
        if d.stride != stride:
            raise ValueError(f'{field}.layout.dim[{d.label}].stride: expected {stride}, '
                             f'got {d.stride} (C order, no padding)')
        stride //= max(size, 1)
    total = int(np.prod(sizes)) if sizes else len(msg.data)
    if len(msg.data) != total:
        raise ValueError(f'{field}.data: expected {total} values, got {len(msg.data)}')
    a = _finite(np.asarray(msg.data, dtype=float), f'{field}.data')
    return a.reshape(sizes) if sizes else a


# -- PointCloud2 --------------------------------------------------------------------------

def _cloud_table(columns):
    """Check the columns of a cloud; return their names and the ``(n, k)`` float table."""
    names = list(columns)
    if not names:
        raise ValueError('cloud: needs at least one column')
    cols = [_finite(np.asarray(columns[k], dtype=float).ravel(), f'cloud.{k}') for k in names]
    n = len(cols[0])
    for k, c in zip(names, cols):
        if len(c) != n:
            raise ValueError(f'cloud.{k}: expected {n} values like {names[0]!r}, got {len(c)}')
    return names, (np.column_stack(cols) if n else np.zeros((0, len(names))))


#: ``sensor_msgs/PointField.FLOAT64``: the one datatype the readers accept.
_FLOAT64 = 8


def _cloud_layout(names):
    """
    Return the fields ``[(name, offset, datatype, count)]`` and ``point_step`` of a cloud.

    The layout both writers (:func:`cloud_to_msg`, :meth:`PointCloud2Codec.encode`)
    give a cloud of float64 columns: field ``j`` at byte ``8 j``, little endian, no
    padding, so a point is one row of the ``(n, k)`` table.
    """
    return [(k, 8 * j, _FLOAT64, 1) for j, k in enumerate(names)], 8 * len(names)


def _cloud_data(table):
    """Return the ``data`` bytes of an ``(n, k)`` float table in :func:`_cloud_layout`."""
    return np.ascontiguousarray(table, dtype='<f8').tobytes()


def cloud_to_msg(columns, *, stamp, frame_id=FRAME):
    """
    Build a ``sensor_msgs/PointCloud2`` with one ``float64`` field per column.

    Parameters
    ----------
    columns : dict of str -> (n,) array_like
        Column name -> values, all of the same length, in field order. Positions use
        the conventional names ``x``, ``y``, ``z``.
    stamp : builtin_interfaces/Time
    frame_id : str

    """
    names, table = _cloud_table(columns)
    layout, step = _cloud_layout(names)
    n = len(table)
    msg = PointCloud2()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = 1, n
    msg.fields = [PointField(name=k, offset=o, datatype=d, count=c) for k, o, d, c in layout]
    msg.is_bigendian = False
    msg.point_step = step
    msg.row_step = step * n
    msg.is_dense = True
    msg.data = _cloud_data(table)
    return msg


# Structured dtypes of the clouds read, by (names, offsets, point_step): a reader of the
# lock step reads the same few layouts a hundred times a step.
_CLOUD_DTYPES = {}


def _cloud_dtype(names, offsets, step):
    key = (names, offsets, step)
    dt = _CLOUD_DTYPES.get(key)
    if dt is None:
        if len(_CLOUD_DTYPES) > 1024:            # foreign layouts: do not grow for ever
            _CLOUD_DTYPES.clear()
        dt = _CLOUD_DTYPES[key] = np.dtype({'names': list(names), 'offsets': list(offsets),
                                            'formats': ['<f8'] * len(names),
                                            'itemsize': step})
    return dt


def cloud_from_msg(msg, *, fields=None, n=None, frame_id=FRAME, field='cloud'):
    """
    Read named ``float64`` columns of a ``sensor_msgs/PointCloud2``: the package's reader.

    Every cloud is read here: the nodes' inputs (rclpy messages, or the
    :class:`CloudView` of :meth:`PointCloud2Codec.decode`) and the bag's messages of
    ``infopath report`` (mcap_ros2's decoded objects). It reads only attributes, so it
    needs no rclpy: ``header.frame_id`` (only if ``frame_id`` is given), ``height``,
    ``width``, ``fields`` (``name``, ``offset``, ``datatype``, ``count``),
    ``is_bigendian``, ``point_step``, ``row_step`` and ``data`` (bytes-like). The columns
    are read in one ``np.frombuffer`` with a structured dtype of the fields' offsets and
    ``point_step`` as item size, so any offset (aligned or not) and any padding between
    fields read alike.

    Parameters
    ----------
    fields : sequence of str, optional
        Columns to return (others are ignored); every field of the cloud if None.
    n : int, optional
        Required number of points.
    frame_id : str or None
        Required ``header.frame_id``; None: not checked.
    field : str
        Topic name used in error messages.

    Returns
    -------
    dict of str -> (n,) ndarray
        float64 copies, in the order of ``fields``.

    Raises
    ------
    ValueError
        A column is missing or not one little-endian ``float64`` inside the point, the
        cloud is big-endian, ``point_step``, ``row_step`` or the data length do not fit
        ``width`` and ``height``, the size is wrong, or a value is not finite (NaN/inf:
        the message names the column and the point).

    """
    if frame_id is not None:
        _frame(msg.header, frame_id, field)
    if msg.is_bigendian:
        raise ValueError(f'{field}.is_bigendian: big-endian clouds are not supported')
    width, height = int(msg.width), int(msg.height)
    step, row_step = int(msg.point_step), int(msg.row_step)
    count = width * height
    if n is not None and count != n:
        raise ValueError(f'{field}: expected {n} points, got {count}')
    if step < 1:
        raise ValueError(f'{field}.point_step: must be >= 1 byte, got {step}')
    data = msg.data if isinstance(msg.data, (bytes, bytearray)) else bytes(msg.data)
    if row_step != step * width or len(data) != row_step * height:
        raise ValueError(f'{field}.data: {len(data)} bytes do not match point_step '
                         f'{step} x {width} x {height} (row_step {row_step})')
    by_name = {f.name: f for f in msg.fields}
    names = tuple(by_name) if fields is None else tuple(dict.fromkeys(fields))
    offsets = []
    for name in names:
        f = by_name.get(name)
        if f is None:
            raise ValueError(f'{field}.fields: no field {name!r} (has {sorted(by_name)})')
        off = int(f.offset)
        if int(f.datatype) != _FLOAT64 or int(f.count) != 1 or off < 0 or off + 8 > step:
            raise ValueError(f'{field}.fields[{name}]: expected one float64 inside the point '
                             f'(datatype {_FLOAT64}, count 1, offset + 8 <= point_step '
                             f'{step}), got datatype {f.datatype}, count {f.count}, '
                             f'offset {f.offset}')
        offsets.append(off)
    table = np.frombuffer(data, dtype=_cloud_dtype(names, tuple(offsets), step), count=count)
    out = {}
    for name in names:
        col = np.array(table[name], dtype=np.float64)
        if not np.isfinite(col).all():
            _finite(col, f'{field}.{name}')
        out[name] = col
    return out


class _Stamp:
    __slots__ = ('sec', 'nanosec')

    def __init__(self, sec, nanosec):
        self.sec, self.nanosec = sec, nanosec


class _Header:
    __slots__ = ('stamp', 'frame_id')

    def __init__(self, stamp, frame_id):
        self.stamp, self.frame_id = stamp, frame_id


class _Field:
    __slots__ = ('name', 'offset', 'datatype', 'count')

    def __init__(self, name, offset, datatype, count):
        self.name, self.offset, self.datatype, self.count = name, offset, datatype, count


class CloudView:
    """
    A decoded ``sensor_msgs/PointCloud2``: its attributes, read from the serialized bytes.

    What :func:`cloud_from_msg` and the nodes read of a cloud (``header.stamp.sec``,
    ``header.stamp.nanosec``, ``header.frame_id``, ``height``, ``width``, ``fields``
    (``name``, ``offset``, ``datatype``, ``count``), ``is_bigendian``, ``point_step``,
    ``row_step``, ``data`` as ``bytes``, ``is_dense``) without building the rclpy
    message. Read-only by convention; not a message (it cannot be published).
    """

    __slots__ = ('header', 'height', 'width', 'fields', 'is_bigendian', 'point_step',
                 'row_step', 'data', 'is_dense')


class _NotLayout(Exception):
    """The bytes do not follow the little-endian CDR layout the codec reads."""


class PointCloud2Codec:
    """
    Read and write serialized ``sensor_msgs/PointCloud2`` (CDR) without rclpy messages.

    Why: every lock-step input but the poses is a cloud, and the graph moves about a
    hundred of them per 10 ms step. Measured on a 44-waypoint ``x, y`` cloud (this
    machine, 2026-12-22): rclpy's deserialisation into a message took 45 us and
    :func:`waypoints_from_msg` 37 us; building the message (:func:`waypoints_to_msg`)
    71 us and serialising it 20 us. :meth:`decode` reads the bytes into a
    :class:`CloudView` that every reader of this module accepts as it accepts the
    message; :meth:`encode` writes float64 columns straight to bytes, which
    ``Publisher.publish`` sends as they are.

    The layout (plain CDR, XCDR1, as Fast DDS writes it): a 4-byte encapsulation header
    (byte 1 is 1 for little endian), then ``header`` (int32 sec, uint32 nanosec, a string:
    uint32 length with the NUL, the bytes), ``height``, ``width``, ``fields`` (uint32
    count; per field a string ``name``, uint32 ``offset``, uint8 ``datatype``, uint32
    ``count``), bool ``is_bigendian``, uint32 ``point_step`` and ``row_step``, ``data``
    (uint32 length, the bytes) and bool ``is_dense``; every uint32 aligned to 4 from the
    end of the encapsulation header. Decision, as :class:`PoseStampedCodec`: the layout
    is checked once against ``rclpy.serialization`` on a cloud with distinct values;
    where it differs (another RMW's encoding) :attr:`ok` is False and the callers keep to
    rclpy's messages. Bytes that do not fit the layout (big-endian encapsulation, a
    truncated sample) go to rclpy's deserialiser, and what it cannot read raises
    ``ValueError``. Bytes after ``is_dense`` (the padding a DDS sample may carry) are
    ignored, as rclpy ignores them.
    """

    def __init__(self):
        from rclpy.serialization import deserialize_message, serialize_message

        self._deserialize = deserialize_message
        self._u32 = struct.Struct('<I')
        self._head = struct.Struct('<iII')
        self._u32x3 = struct.Struct('<III')
        self._stamp = struct.Struct('<iI')
        self._u32x2 = struct.Struct('<II')
        self._field_tail = struct.Struct('<IB')
        self._prefix = {}
        probe = cloud_to_msg({'x': [1.5, -2.25, 3.0], 'phi': [0.125, 7.0, -1e-300]},
                             stamp=Time(sec=1_700_000_123, nanosec=456_789_012),
                             frame_id='a_frame')
        probe.height, probe.width = 1, 3
        ref = serialize_message(probe)
        mine = self.encode(['x', 'phi'], np.column_stack([[1.5, -2.25, 3.0],
                                                          [0.125, 7.0, -1e-300]]),
                           1_700_000_123, 456_789_012, 'a_frame')
        # The padding bytes of rclpy's output are not defined (seen non-zero): compare
        # the decoded views and the bytes rclpy reads back from ours.
        try:
            view = self._read(ref)
            back = deserialize_message(mine, PointCloud2)
        except Exception:                           # noqa: BLE001 (any failure: not ok)
            self.ok = False
            return
        self.ok = (len(mine) == len(ref) and _cloud_attrs(view) == _cloud_attrs(probe)
                   and _cloud_attrs(back) == _cloud_attrs(probe))

    def _align(self, pos):
        return pos + (-(pos - 4)) % 4

    def _read(self, b):
        if len(b) < 28 or b[1] != 1:
            raise _NotLayout
        sec, nanosec, n = self._head.unpack_from(b, 4)
        pos = 16 + n
        if n < 1 or pos > len(b) or b[pos - 1] != 0:
            raise _NotLayout
        frame = b[16:pos - 1].decode('utf-8')
        pos = self._align(pos)
        height, width, nf = self._u32x3.unpack_from(b, pos)
        pos += 12
        if 16 * nf > len(b) - pos:
            raise _NotLayout
        fields = []
        for _ in range(nf):
            (ln,) = self._u32.unpack_from(b, pos)
            end = pos + 4 + ln
            if ln < 1 or end > len(b) or b[end - 1] != 0:
                raise _NotLayout
            name = b[pos + 4:end - 1].decode('utf-8')
            pos = self._align(end)
            offset, datatype = self._field_tail.unpack_from(b, pos)
            pos = self._align(pos + 5)
            (count,) = self._u32.unpack_from(b, pos)
            pos += 4
            fields.append(_Field(name, offset, datatype, count))
        big = b[pos]
        pos = self._align(pos + 1)
        point_step, row_step, nd = self._u32x3.unpack_from(b, pos)
        pos += 12
        if pos + nd + 1 > len(b) or big > 1 or b[pos + nd] > 1:
            raise _NotLayout
        v = CloudView()
        v.header = _Header(_Stamp(sec, nanosec), frame)
        v.height, v.width, v.fields = height, width, fields
        v.is_bigendian, v.point_step, v.row_step = bool(big), point_step, row_step
        v.data, v.is_dense = b[pos:pos + nd], bool(b[pos + nd])
        return v

    def decode(self, data):
        """
        Return a :class:`CloudView` of serialized bytes (or the rclpy message they hold).

        Raises
        ------
        ValueError
            The bytes are not a serialized PointCloud2.

        """
        data = bytes(data)
        try:
            return self._read(data)
        except (_NotLayout, UnicodeDecodeError, IndexError, struct.error):
            pass
        try:
            return self._deserialize(data, PointCloud2)
        except Exception as exc:                    # noqa: BLE001 (rclpy raises several)
            raise ValueError(f'not a serialized sensor_msgs/PointCloud2 ({len(data)} '
                             f'bytes): {exc}') from None

    def encode(self, names, table, sec, nanosec, frame_id):
        """
        Serialize an ``(n, len(names))`` float64 table as :func:`cloud_to_msg` builds it.

        No checks: :func:`cloud_to_bytes` validates.
        """
        key = (tuple(names), frame_id)
        prefix = self._prefix.get(key)
        if prefix is None:
            frame = frame_id.encode('utf-8') + b'\0'
            head = self._u32.pack(len(frame)) + frame
            head += b'\0' * ((-(12 + len(head))) % 4)
            layout, step = _cloud_layout(names)
            block = self._u32.pack(len(layout))
            for name, offset, datatype, count in layout:
                s = name.encode('utf-8') + b'\0'
                block += self._u32.pack(len(s)) + s + b'\0' * ((-len(s)) % 4)
                block += self._field_tail.pack(offset, datatype) + b'\0' * 3
                block += self._u32.pack(count)
            prefix = (head, block + b'\0' * 4, step)
            self._prefix[key] = prefix
        head, block, step = prefix
        n = len(table)
        data = _cloud_data(table)
        return b''.join((b'\x00\x01\x00\x00', self._stamp.pack(sec, nanosec), head,
                         self._u32x2.pack(1, n), block,
                         self._u32x3.pack(step, step * n, len(data)), data, b'\x01'))


def _cloud_attrs(c):
    """Every attribute of a cloud (rclpy message or :class:`CloudView`), as plain values."""
    return (int(c.header.stamp.sec), int(c.header.stamp.nanosec), c.header.frame_id,
            int(c.height), int(c.width),
            [(f.name, int(f.offset), int(f.datatype), int(f.count)) for f in c.fields],
            bool(c.is_bigendian), int(c.point_step), int(c.row_step), bytes(c.data),
            bool(c.is_dense))


_CODEC = []


def cloud_codec():
    """Return the process's :class:`PointCloud2Codec` (built, and checked, on first use)."""
    if not _CODEC:
        _CODEC.append(PointCloud2Codec())
    return _CODEC[0]


def cloud_to_bytes(columns, *, stamp, frame_id=FRAME):
    """
    Serialize what :func:`cloud_to_msg` builds, checked the same way; return ``bytes``.

    Through :class:`PointCloud2Codec` where its layout check passed, else through rclpy.
    """
    codec = cloud_codec()
    if not codec.ok:
        from rclpy.serialization import serialize_message
        return serialize_message(cloud_to_msg(columns, stamp=stamp, frame_id=frame_id))
    names, table = _cloud_table(columns)
    return codec.encode(names, table, int(stamp.sec), int(stamp.nanosec), frame_id)


def waypoints_to_bytes(points, *, stamp, frame_id=FRAME, hold=None):
    """
    Serialize what :func:`waypoints_to_msg` builds; return ``bytes``.

    ``hold``: the steps after the stamp's that the path holds for, as a column ``hold``
    (a held message, ``ros.lockstep``); None: no such column.
    """
    columns = _waypoint_columns(points)
    if hold is not None:
        columns['hold'] = np.full(len(columns['x']), float(hold))
    return cloud_to_bytes(columns, stamp=stamp, frame_id=frame_id)


# -- collision zones ----------------------------------------------------------------------

def zones_to_msg(zones, *, sample_m, stamp, frame_id=FRAME):
    """
    Build the ``zones`` cloud of collision zones: points along every robot's share.

    Columns ``x, y`` [m], ``robot`` (1-based) and ``zone``, every share sampled at most
    ``sample_m`` apart, both ends included (``core.collision_zones.CollisionZones``).
    """
    xs, ys, rs, zs = [], [], [], []
    for r in range(zones.n_robots):
        for s in range(zones.n_zones):
            for a, b in zones.share(r, s):
                n = max(2, int(np.ceil((b - a) / sample_m)) + 1)
                pts = zones.point(r, np.linspace(a, b, n))
                xs.append(pts[:, 0])
                ys.append(pts[:, 1])
                rs.append(np.full(n, r + 1.0))
                zs.append(np.full(n, float(s)))
    cat = (lambda v: np.concatenate(v) if v else np.zeros(0))
    return cloud_to_msg({'x': cat(xs), 'y': cat(ys), 'robot': cat(rs), 'zone': cat(zs)},
                        stamp=stamp, frame_id=frame_id)
