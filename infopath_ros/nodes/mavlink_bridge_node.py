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
MAVLink bridge (per robot): fly one PX4 vehicle from the follower's setpoints.

The MAVLink side is :class:`infopath_ros.mavlink.bridge.BridgeLink` (the rules are in its
module docstring: engage offboard by PX4's rules, setpoints with velocity and
acceleration feed-forward, vision forwarding, link loss and re-engage); this node wires
it to ROS and drives it from a steady-clock timer at ``poll_rate_hz`` (50 Hz, the
setpoint rate), so the MAVLink timing does not depend on simulated time. Each run of the
loop first takes the setpoints and mocap poses that arrived since the last (they are
``polled`` subscriptions: no executor wake per 100 Hz message), then reads and sends
MAVLink.

Topics (relative; robot namespace): reads ``setpoint`` (geometry_msgs/PoseStamped,
COMMAND, map) and ``mocap/pose`` (PoseStamped, ``pose_qos``); publishes
``vehicle/odometry`` (nav_msgs/Odometry, SENSOR, frame ``map``, child ``robot<r>/base_link``:
ENU/FLU per REP-103/105, twist in the child frame; xy in map units = metres / ``scale``)
``link_ok`` (std_msgs/Bool, LATCHED: False while no heartbeat came for
``link_timeout_s``, so the team can keep the robot as an obstacle) and ``engaged``
(std_msgs/Bool, LATCHED: link up, armed and in OFFBOARD - the vehicle flies the setpoints;
the follower's ``mavlink`` backend holds until it is True). /diagnostics carries
armed, mode, link health, battery, and the stream counters; level ERROR on link loss,
WARN while not engaged.
"""

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from std_msgs.msg import Bool

from ..core.errors import ConfigError
from ..mavlink.bridge import BridgeLink
from ..mavlink.link import load_signing_key, parse_connection_string
from ..ros import conversions as cv
from ..ros.node import ERROR, InfopathNode, OK, WARN
from ..ros.parameters import Param
from ..ros.qos import COMMAND, LATCHED, SENSOR, STATE
from ..ros.spin import run_node


def _url_check(value):
    try:
        parse_connection_string(value)
    except ValueError as exc:
        return str(exc)
    return None


PARAMS = (
    Param('url', 'udpin:127.0.0.1:14540', 'MAVLink connection: udpin:HOST:PORT (listen; PX4 '
          'SITL instance i sends to 14540+i), udpout:HOST:PORT or serial:DEVICE[:BAUD]',
          check=_url_check),
    Param('target_sysid', 1, 'System id of the vehicle (PX4 SITL instance i: i + 1)', lo=1,
          hi=255),
    Param('setpoint_rate_hz', 50.0, 'SET_POSITION_TARGET_LOCAL_NED rate [Hz]', lo=20.0,
          hi=500.0),
    Param('mocap_rate_hz', 30.0, 'VISION_POSITION_ESTIMATE rate [Hz]', lo=30.0, hi=50.0),
    Param('poll_rate_hz', 50.0, 'Rate of the MAVLink poll/send loop [steady Hz]; at least '
          'the setpoint and mocap rates', lo=20.0, hi=1000.0),
    Param('signing_key_file', '', 'MAVLink 2 signing key file (32 bytes or 64 hex digits); '
          'empty: no signing'),
    Param('altitude_m', 1.5, 'Flight altitude above home [m, ENU z]; replaces the '
          "setpoint's z", lo=0.0, lo_open=True, hi=500.0),
    Param('scale', 1.0, 'Vehicle metres per map unit in x and y', lo=0.0, lo_open=True,
          hi=1e4),
    Param('link_timeout_s', 1.0, 'No HEARTBEAT for this long = link lost [s]', lo=0.1,
          hi=10.0),
    Param('engage', True, 'Arm and enter offboard automatically'),
    Param('mocap_max_age_s', 0.1, 'Forward a mocap pose to the vehicle only if its stamp is '
          'at most this old [node-clock s]: the estimator takes it as a measurement of now',
          lo=0.005, hi=5.0, read_only=False),
    Param('pose_qos', 'state', "QoS of mocap/pose: 'state' (simulation) or 'sensor' "
          '(a real mocap driver)', check=lambda v: None if v in ('state', 'sensor')
          else "must be 'state' or 'sensor'"),
    Param('stamp_rate', 1.0, "Stamp seconds per real second of the setpoints' stamps, for "
          'the feed-forward differences (R with --sim-time R; 0: arrival times)',
          check=lambda v: None if v == 0 or 1e-3 <= v <= 1e3 else 'must be 0 or in [1e-3, 1e3]'),
    Param('ff_timeout_s', 0.2, 'Setpoints further apart or older than this give no '
          'feed-forward [steady s]', lo=0.01, hi=10.0),
    Param('quiet_streams', True, "Switch off the vehicle's onboard streams the bridge does "
          'not read (SET_MESSAGE_INTERVAL -1 at each link-up)'),
)


class MavlinkBridgeNode(InfopathNode):
    """Bridge one robot's topics to its PX4 vehicle (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('mavlink_bridge', PARAMS, robot_scoped=True, **kwargs)
        c = self.cfg
        if c.poll_rate_hz < max(c.setpoint_rate_hz, c.mocap_rate_hz):
            raise ConfigError('poll_rate_hz', c.poll_rate_hz,
                              'must be >= setpoint_rate_hz and mocap_rate_hz')
        key = None
        if c.signing_key_file:
            try:
                key = load_signing_key(c.signing_key_file)
            except (OSError, ValueError) as exc:
                raise ConfigError('signing_key_file', c.signing_key_file, str(exc)) from None
        try:
            self.link = BridgeLink(c.url, target_sysid=c.target_sysid, signing_key=key,
                                   setpoint_rate_hz=c.setpoint_rate_hz,
                                   vision_rate_hz=c.mocap_rate_hz,
                                   link_timeout_s=c.link_timeout_s, altitude_m=c.altitude_m,
                                   scale=c.scale, engage=c.engage,
                                   ff_timeout_s=c.ff_timeout_s,
                                   stamp_rate=c.stamp_rate or None,
                                   quiet_streams=c.quiet_streams)
        except (OSError, ValueError) as exc:
            raise ConfigError('url', c.url, str(exc)) from None
        self.child_frame = f'robot{c.robot}/base_link'
        self.pub_odom = self.create_publisher(Odometry, 'vehicle/odometry', SENSOR)
        self.pub_link = self.create_publisher(Bool, 'link_ok', LATCHED)
        self.pub_engaged = self.create_publisher(Bool, 'engaged', LATCHED)
        self._engaged_state = None
        # Raw: the two 100 Hz inputs are read from their bytes (cv.PoseStampedCodec):
        # building their Python messages and checking them with numpy were about a sixth
        # of the bridge's Python time (cProfile, thread CPU time).
        self._codec = cv.PoseStampedCodec()
        # Polled: the loop takes what arrived (in order) instead of a wake per message;
        # both come at 100 Hz and go out at 50 and 30 Hz (InfopathNode.subscribe).
        raw = self._codec.ok
        self.subscribe(PoseStamped, 'setpoint', COMMAND, self._pose_of, self._on_setpoint,
                       raw=raw, polled=True)
        self.subscribe(PoseStamped, 'mocap/pose', STATE if c.pose_qos == 'state' else SENSOR,
                       self._pose_of, self._on_mocap, raw=raw, polled=True)
        self._last_odom_t = None
        self._odom = None
        self.stale_mocap = 0
        self._link_state = None
        self.timer = self.create_timer(1.0 / c.poll_rate_hz, self._loop, clock=self._steady)
        self._publish_link(False)

    def _now(self):
        return self._steady.now().nanoseconds * 1e-9

    def _pose_of(self, msg):
        """Return ``(position, yaw, q (w, x, y, z), stamp [ns])`` of a pose or its bytes."""
        if isinstance(msg, bytes):
            return cv.pose_from_raw(msg, self._codec)
        pos, yaw = cv.pose_from_msg(msg)
        o, st = msg.pose.orientation, msg.header.stamp
        return pos, yaw, (o.w, o.x, o.y, o.z), st.sec * 1_000_000_000 + st.nanosec

    def _on_setpoint(self, msg, value):
        pos, yaw, _, stamp_ns = value
        self.link.set_setpoint(pos[:2], yaw, self._now(), stamp=stamp_ns * 1e-9)

    def _on_mocap(self, msg, value):
        # The vehicle's estimator fuses a vision pose as a measurement of the present, so a
        # pose stamped long ago (a lagging lock step publishes the pose of step k, stamped
        # t_k, late) would drag its estimate back to where it was: not forwarded.
        pos, _, q, stamp_ns = value
        age = (self.get_clock().now().nanoseconds - stamp_ns) * 1e-9
        if age > self.cfg.mocap_max_age_s:
            self.stale_mocap += 1
            return
        self.link.set_mocap(pos, q, self._now())

    def _publish_link(self, ok):
        if ok != self._link_state:
            self._link_state = ok
            self.pub_link.publish(Bool(data=bool(ok)))

    def _loop(self):
        now = self._now()
        self.take_polled()
        self.link.poll(now)
        self.link.tick(now)
        self._publish_link(self.link.link_ok)
        engaged = self.link.offboard_engaged
        if engaged != self._engaged_state:
            self._engaged_state = engaged
            self.pub_engaged.publish(Bool(data=bool(engaged)))
            self.get_logger().info('vehicle engaged: flying the setpoints' if engaged
                                   else 'vehicle not engaged (disarmed, not in OFFBOARD or '
                                        'no link)')
        o = self.link.odometry
        if o is not None and o.t != self._last_odom_t:
            self._last_odom_t = o.t
            self.pub_odom.publish(self._odom_msg(o))

    def _odom_msg(self, o):
        # One message, refilled: building an Odometry (two 36-float covariances) for each
        # of the 30 a second was the largest part of the bridge's own publishing (cProfile).
        m = self._odom
        if m is None:
            m = self._odom = Odometry()
            m.header.frame_id = cv.FRAME
            m.child_frame_id = self.child_frame
        m.header.stamp = self.get_clock().now().to_msg()
        p, q = m.pose.pose.position, m.pose.pose.orientation
        p.x, p.y, p.z = (float(x) for x in o.position)
        q.w, q.x, q.y, q.z = (float(x) for x in o.q_enu_flu)
        v, w = m.twist.twist.linear, m.twist.twist.angular
        v.x, v.y, v.z = (float(x) for x in o.velocity_flu)
        w.x, w.y, w.z = (float(x) for x in o.rates_flu)
        return m

    def health(self):
        """Report link health, armed state, mode and battery."""
        b = self.link
        level, message = b.health()
        self.note('link_ok', b.link_ok)
        self.note('armed', b.armed)
        self.note('mode', b.mode)
        self.note('battery', 'unknown' if b.battery_remaining is None
                  else f'{b.battery_remaining:.0%}')
        if b.voltage_v is not None:
            self.note('voltage_v', f'{b.voltage_v:.2f}')
        self.note('mocap_too_old', self.stale_mocap)
        for k in ('setpoints_sent', 'vision_sent', 'commands_sent', 'refused',
                  'link_losses', 'malformed', 'foreign', 'stream_commands', 'unread'):
            self.note(k, b.stats[k])
        return {0: OK, 1: WARN, 2: ERROR}[level], message

    def destroy_node(self):
        """Close the MAVLink link with the node."""
        self.link.close()
        return super().destroy_node()


def main(args=None):
    """Run the MAVLink bridge node."""
    return run_node(MavlinkBridgeNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
