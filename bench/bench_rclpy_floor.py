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
What one rclpy event costs on this machine, before any work: the floor under every node.

Each case runs in a process of its own (an rclpy node on the executor the package's nodes
use, ``ros.spin.make_executor``) for ``--seconds`` and reports the process's CPU
(``time.process_time``, all its threads: the executor's and Fast DDS's) over wall time,
the events it handled and the CPU per event:

* ``idle``: a node with nothing to do (the DDS participant's own cost);
* ``timer``: an empty timer callback at ``--rate`` Hz;
* ``publish``: a timer at ``--rate`` Hz publishing an empty ``PoseStamped`` (no
  subscriber in the process; the ``subscribe`` cases' publisher);
* ``subscribe``: an empty callback for ``PoseStamped`` at ``--rate`` Hz, the message
  deserialized into Python objects;
* ``subscribe_raw``: the same with ``raw=True`` (the serialized bytes, as the bridge
  and ``sitl_truth`` now take their poses);
* ``cloud_pub_msg`` / ``cloud_pub_bytes``: a timer publishing a 44-waypoint ``x, y``
  cloud (the lock step's ``waypoints``) built as an rclpy message
  (``conversions.waypoints_to_msg``) / written straight to bytes
  (``conversions.waypoints_to_bytes``, what the nodes publish);
* ``cloud_sub_msg`` / ``cloud_sub_codec``: a subscriber reading that cloud into its
  ``(44, 2)`` array from the rclpy message / from the bytes through
  ``conversions.PointCloud2Codec`` (what ``ros.node`` does for every cloud input).

The subscriber cases start a publisher process beside them (``publish``, or
``cloud_pub_bytes`` for the cloud cases; not measured). Why: the
``bench_bridge.py`` rows explain where 10 vehicles + 10 bridges spend the machine by
the number of ROS messages they move; this is the price per message. DDS stays on
loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) in a ROS_DOMAIN_ID derived from the
pid. It asserts nothing. Usage::

    python bench/bench_rclpy_floor.py [--rate HZ] [--seconds S] [--cases LIST]
"""

import os

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))

import argparse  # noqa: E402,I100
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

CASES = ('idle', 'timer', 'publish', 'subscribe', 'subscribe_raw', 'cloud_pub_msg',
         'cloud_pub_bytes', 'cloud_sub_msg', 'cloud_sub_codec')
TOPIC = 'bench_rclpy_floor'


def run_case(case, rate_hz, seconds):
    """Run one case in this process; return its row (a dict)."""
    from geometry_msgs.msg import PoseStamped
    import rclpy
    from rclpy.qos import QoSProfile

    from infopath_ros.ros.spin import make_executor

    rclpy.init()
    node = rclpy.create_node(f'floor_{case}_{os.getpid()}')
    executor = make_executor()
    executor.add_node(node)
    count = [0]

    def tick(*_):
        count[0] += 1

    if case == 'timer':
        node.create_timer(1.0 / rate_hz, tick)
    elif case == 'publish':
        pub = node.create_publisher(PoseStamped, TOPIC, QoSProfile(depth=10))
        msg = PoseStamped()

        def send():
            pub.publish(msg)
            tick()
        node.create_timer(1.0 / rate_hz, send)
    elif case in ('subscribe', 'subscribe_raw'):
        node.create_subscription(PoseStamped, TOPIC, tick, QoSProfile(depth=10),
                                 raw=case == 'subscribe_raw')
    elif case.startswith('cloud_'):
        import numpy as np
        from sensor_msgs.msg import PointCloud2

        from infopath_ros.ros import conversions as cv

        pts = np.random.default_rng(0).uniform(size=(44, 2))
        if case.startswith('cloud_pub'):
            pub = node.create_publisher(PointCloud2, TOPIC + '_cloud', QoSProfile(depth=10))
            write = cv.waypoints_to_msg if case == 'cloud_pub_msg' else cv.waypoints_to_bytes

            def send_cloud():
                pub.publish(write(pts, stamp=cv.to_stamp(1.0)))
                tick()
            node.create_timer(1.0 / rate_hz, send_cloud)
        else:
            codec = cv.cloud_codec() if case == 'cloud_sub_codec' else None

            def read(msg):
                cv.waypoints_from_msg(codec.decode(msg) if codec else msg, n=44)
                tick()
            node.create_subscription(PointCloud2, TOPIC + '_cloud', read,
                                     QoSProfile(depth=10), raw=codec is not None)
    # Let discovery settle before the window opens.
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    n0, c0, w0 = count[0], time.process_time(), time.monotonic()
    while time.monotonic() - w0 < seconds:
        executor.spin_once(timeout_sec=0.1)
    n1, c1, w1 = count[0], time.process_time(), time.monotonic()
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    events = n1 - n0
    cpu = (c1 - c0) / (w1 - w0)
    return {'case': case, 'rate_hz': rate_hz if case != 'idle' else 0.0,
            'cpu': cpu, 'events_per_s': events / (w1 - w0),
            'us_per_event': 1e6 * (c1 - c0) / events if events else float('nan')}


def _child(case, rate_hz, seconds):
    """Run ``case`` in a fresh interpreter; return its row."""
    out = subprocess.run([sys.executable, os.path.abspath(__file__), '--child', case,
                          '--rate', repr(rate_hz), '--seconds', repr(seconds)],
                         capture_output=True, text=True, check=True, cwd=ROOT)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--rate', type=float, default=300.0, help='event rate [Hz] (300)')
    ap.add_argument('--seconds', type=float, default=10.0, help='window per case (10 s)')
    ap.add_argument('--cases', default=','.join(CASES),
                    help=f'comma-separated, of {", ".join(CASES)}')
    ap.add_argument('--child', default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if not (0 < args.rate <= 10000 and 0 < args.seconds <= 3600):
        ap.error('--rate must be in (0, 10000] Hz and --seconds in (0, 3600]')
    if args.child:
        print(json.dumps(run_case(args.child, args.rate, args.seconds)))
        return 0
    cases = [c.strip() for c in args.cases.split(',') if c.strip()]
    bad = [c for c in cases if c not in CASES]
    if bad or not cases:
        ap.error(f'--cases: unknown {bad}; choose from {", ".join(CASES)}')
    rows = []
    for case in cases:
        feeder = None
        if case.startswith(('subscribe', 'cloud_sub')):
            source = 'publish' if case.startswith('subscribe') else 'cloud_pub_bytes'
            feeder = subprocess.Popen([sys.executable, os.path.abspath(__file__), '--child',
                                       source, '--rate', repr(args.rate), '--seconds',
                                       repr(args.seconds + 4.0)], cwd=ROOT,
                                      stdout=subprocess.DEVNULL)
        try:
            rows.append(_child(case, args.rate, args.seconds))
        finally:
            if feeder is not None:
                feeder.kill()
                feeder.wait()
    print(f'rclpy floor ({os.cpu_count()} CPUs, ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]}, '
          f'{args.seconds:g} s per case; CPU in % of one core, all threads of the process)')
    print(f'{"case":<16} {"rate Hz":>8} {"events/s":>9} {"CPU %":>6} {"us/event":>9}')
    for r in rows:
        print(f'{r["case"]:<16} {r["rate_hz"]:>8.0f} {r["events_per_s"]:>9.1f} '
              f'{100 * r["cpu"]:>6.1f} {r["us_per_event"]:>9.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
