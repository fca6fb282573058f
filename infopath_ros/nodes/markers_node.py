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
Markers for viewers (team): ``markers`` (visualization_msgs/MarkerArray, frame ``map``).

Namespaces: ``region`` (the boundary), ``paths`` (closed line strip per robot),
``waypoints`` (spheres), ``vehicles`` (a sphere per robot at its pose), ``footprints``
(a flat disk of radius ``rho_r`` under each robot, persistent sensing), ``pois`` (one
cylinder per point of interest, height and colour growing with the accumulation field
``Z``), ``zones`` (the collision zones' arcs, from ``zones``). Published every
``period_s`` of steady time from the newest inputs; an observer, never part of the lock
step (it reads everything best-effort, ``zones`` as the latched topic it is).

Its inputs are polled (``ros.polled``): they wait in depth-1 histories and the marker
timer takes the newest of each, so the 100 Hz poses and accumulation cost no executor
wake per message (at 100 Hz, N + 1 wakes a step that drew nothing: 300 a second on
ch. 7, 1100 on ch. 5). Decision: the markers show at most one period's newest state,
which is all a viewer at 5 Hz can show.

Bad input: the newest message of a topic that does not deserialise, does not convert
(wrong frame, layout, a non-finite value; an ``accumulation`` without POIs or with a
``Z < 0``, which (6.1) never gives) or cannot be drawn is dropped, counted and logged,
and nothing of that topic is drawn until a good one comes (a viewer must not show a
value the node knows is stale as if it were current). The other topics are drawn as
usual and the timer goes on.
"""

import colorsys

from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path
import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ..ros import conversions as cv
from ..ros.node import InfopathNode
from ..ros.parameters import floats, Param
from ..ros.qos import LATCHED, SENSOR, with_depth
from ..ros.spin import run_node


#: SENSOR with the newest sample only: what a polled marker input needs.
NEWEST = with_depth(SENSOR, 1)

PARAMS = (
    Param('n_robots', 1, 'Robots in the team', lo=1, hi=200),
    Param('region', [0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0], 'Region vertices [m]',
          check=floats(what='region', even=True)),
    Param('altitude_m', 1.0, 'Altitude of paths and vehicles [m]', lo=0.0, hi=1000.0),
    Param('period_s', 0.2, 'Publication period [steady s]', lo=0.01, hi=60.0),
    Param('persistent', False, 'Draw footprints and POIs'),
    Param('collision', False, 'Draw the collision zones'),
    Param('rho', [0.1], 'Footprint radius of each robot [m]', check=floats(what='rho', lo=0.0)),
    Param('z_scale_m', 0.01, 'Cylinder height per unit of Z [m]', lo=0.0, hi=1e3,
          read_only=False),
)


def robot_colour(j, n):
    """Return a distinct colour for robot ``j`` of ``n`` (1-based)."""
    r, g, b = colorsys.hsv_to_rgb((j - 1) / max(n, 1), 0.8, 0.9)
    return ColorRGBA(r=r, g=g, b=b, a=1.0)


class MarkersNode(InfopathNode):
    """Draw the team's state for viewers (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('markers', PARAMS, **kwargs)
        c = self.cfg
        # Raw, polled subscriptions: only the newest message of each topic is taken and
        # deserialised, at the marker rate (module docstring).
        self.raw = {}
        self.readers = {}
        for j in range(1, c.n_robots + 1):
            self._raw(Path, self.robot_topic(j, 'path'),
                      lambda m, j=j: cv.path_from_msg(m, field=f'robot{j}/path'))
            self._raw(PoseStamped, self.robot_topic(j, 'mocap/pose'),
                      lambda m: cv.pose_from_msg(m)[0])
        if c.persistent:
            self._raw(PointCloud2, 'accumulation', _accumulation)
        if c.collision:
            # Latched and published when the zones change (often once): a volatile
            # reader that started after it would never draw them.
            self._raw(PointCloud2, 'zones',
                      lambda m: cv.cloud_from_msg(m, fields=('x', 'y', 'robot', 'zone'),
                                                  field='zones'), qos=LATCHED)
        self.pub = self.create_publisher(MarkerArray, 'markers', SENSOR)
        self.timer = self.create_timer(c.period_s, self.publish_markers, clock=self._steady)

    def _raw(self, msg_type, topic, convert, qos=NEWEST):
        self.readers[topic] = (msg_type, convert)
        self._polled.create(msg_type, topic, lambda data: self.raw.__setitem__(topic, data),
                            qos, raw=True)

    def latest(self, topic):
        """Return the converted newest message of ``topic``, or None (bad ones dropped)."""
        data = self.raw.get(topic)
        if data is None:
            return None
        msg_type, convert = self.readers[topic]
        try:
            try:
                msg = deserialize_message(data, msg_type)
            except RuntimeError as exc:      # rclpy's RMWError: not a CDR msg_type
                raise ValueError(f'{topic}: cannot deserialise a {msg_type.__name__}: '
                                 f'{exc}') from exc
            return convert(msg)
        except ValueError as exc:
            self.raw.pop(topic, None)
            self.reject(topic, exc)
            return None

    def _draw(self, topic, draw):
        """
        Return the markers ``draw(value)`` makes of the newest value of ``topic``.

        No markers without a (good) value. A value that converted but cannot be drawn is
        dropped like a bad one: whatever the drawing raises, the timer (and the other
        topics' markers) go on.
        """
        value = self.latest(topic)
        if value is None:
            return []
        try:
            return draw(value)
        except Exception as exc:     # an observer must outlive any input it is given
            self.raw.pop(topic, None)
            self.reject(topic, ValueError(f'{topic}: cannot draw it: '
                                          f'{type(exc).__name__}: {exc}'))
            return []

    def _marker(self, ns, mid, mtype, stamp):
        m = Marker()
        m.header.frame_id = cv.FRAME
        m.header.stamp = stamp
        m.ns, m.id, m.type, m.action = ns, mid, mtype, Marker.ADD
        m.pose.orientation.w = 1.0
        return m

    def build(self):
        """Return the MarkerArray of the newest inputs."""
        c = self.cfg
        stamp = self.get_clock().now().to_msg()
        out = MarkerArray()
        reg = np.asarray(c.region, dtype=float).reshape(-1, 2)
        m = self._marker('region', 0, Marker.LINE_STRIP, stamp)
        m.scale.x = 0.005
        m.color = ColorRGBA(r=0.5, g=0.5, b=0.5, a=1.0)
        m.points = [Point(x=float(x), y=float(y), z=0.0) for x, y in np.vstack([reg, reg[:1]])]
        out.markers.append(m)
        for j in range(1, c.n_robots + 1):
            col = robot_colour(j, c.n_robots)
            out.markers += self._draw(self.robot_topic(j, 'path'),
                                      lambda path, j=j, col=col: self._path(j, path, col,
                                                                            stamp))
            out.markers += self._draw(self.robot_topic(j, 'mocap/pose'),
                                      lambda pos, j=j, col=col: self._vehicle(j, pos, col,
                                                                              stamp))
        if c.persistent:
            out.markers += self._draw('accumulation', lambda a: self._pois(a, stamp))
        if c.collision:
            out.markers += self._draw('zones', lambda zs: self._zones(zs, stamp))
        return out

    def _path(self, j, path, col, stamp):
        z = self.cfg.altitude_m
        m = self._marker('paths', j, Marker.LINE_STRIP, stamp)
        m.scale.x = 0.004
        m.color = col
        m.points = [Point(x=float(x), y=float(y), z=z) for x, y in np.vstack([path, path[:1]])]
        w = self._marker('waypoints', j, Marker.SPHERE_LIST, stamp)
        w.scale.x = w.scale.y = w.scale.z = 0.012
        w.color = col
        w.points = [Point(x=float(x), y=float(y), z=z) for x, y in path]
        return [m, w]

    def _vehicle(self, j, pos, col, stamp):
        c = self.cfg
        m = self._marker('vehicles', j, Marker.SPHERE, stamp)
        m.pose.position = Point(x=float(pos[0]), y=float(pos[1]), z=float(pos[2]))
        m.scale.x = m.scale.y = m.scale.z = 0.05
        m.color = col
        out = [m]
        if c.persistent:
            rho = c.rho[min(j, len(c.rho)) - 1]
            m = self._marker('footprints', j, Marker.CYLINDER, stamp)
            m.pose.position = Point(x=float(pos[0]), y=float(pos[1]), z=0.001)
            m.scale.x = m.scale.y = 2.0 * rho
            m.scale.z = 0.002
            m.color = ColorRGBA(r=col.r, g=col.g, b=col.b, a=0.3)
            out.append(m)
        return out

    def _pois(self, accum, stamp):
        """Draw a cylinder per POI; colour ``Z / max Z`` (``Z >= 0`` and >= 1 POI checked)."""
        zz = accum['Z']
        top = max(float(zz.max()), 1e-9)
        out = []
        for i, (x, y, v) in enumerate(zip(accum['x'], accum['y'], zz)):
            m = self._marker('pois', i, Marker.CYLINDER, stamp)
            h = max(float(v) * self.cfg.z_scale_m, 0.002)
            m.pose.position = Point(x=float(x), y=float(y), z=h / 2)
            m.scale.x = m.scale.y = 0.015
            m.scale.z = h
            f = float(v) / top
            m.color = ColorRGBA(r=f, g=1.0 - f, b=0.2, a=0.9)
            out.append(m)
        return out

    def _zones(self, zs, stamp):
        m = self._marker('zones', 0, Marker.POINTS, stamp)
        m.scale.x = m.scale.y = 0.01
        m.color = ColorRGBA(r=1.0, g=0.3, b=0.0, a=0.8)
        m.points = [Point(x=float(x), y=float(y), z=self.cfg.altitude_m)
                    for x, y in zip(zs['x'], zs['y'])]
        return [m]

    def publish_markers(self):
        """Take the newest inputs and publish the markers."""
        self.take_polled()
        self.pub.publish(self.build())


def _accumulation(msg):
    """
    Read ``accumulation`` (``x, y, Z`` at the POIs): at least one POI and ``Z >= 0``.

    (6.1) keeps ``Z >= 0`` and the environment publishes it at every POI, so an empty
    cloud or a negative ``Z`` is a bad message, not a state to draw.
    """
    d = cv.cloud_from_msg(msg, fields=('x', 'y', 'Z'), field='accumulation')
    if len(d['Z']) == 0:
        raise ValueError('accumulation: expected >= 1 point of interest, got 0')
    if np.any(d['Z'] < 0):
        raise ValueError(f'accumulation.Z: must be >= 0 (6.1), got {float(d["Z"].min())}')
    return d


def main(args=None):
    """Run the markers node."""
    return run_node(MarkersNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
