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
Whether N rclpy processes on LOCALHOST all discover each other, without and with the profile.

Each of N processes is one participant with one publisher and one subscription on one
topic; it counts the subscriptions its publisher matched (all N, its own included, when
discovery is complete). A participant that has them all says so with a file and stays
until every participant has said so, or until ``--limit`` seconds (leaving earlier would
take it from the others' counts). The run without the profile is rmw_fastrtps's LOCALHOST
setting alone (32 participant ids reachable); the run with it adds the launcher's
``ros.dds_peers.discovery_env`` profile. ``test/test_dds_peers.py`` runs the same with the
profile.

Usage::

    python bench/bench_discovery.py [--n 38] [--limit 120] [--markdown FILE]

The table is pasted in ``docs/graph.md`` ("Many processes on one computer").
"""

import argparse
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
import uuid

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(_HERE))     # run from a checkout, package not installed

from infopath_ros.resources import emit_table, provenance  # noqa: E402,I100
from infopath_ros.ros.dds_peers import (discovery_env, PROFILES_ENV,  # noqa: E402
                                        RMW_LOCALHOST_PEERS)

#: Seconds the participants get to end once every one has matched all [s].
GRACE_S = 20.0

#: One participant (argv: index, N, topic, done directory, seconds it may take).
CHILD = r"""
import os, sys, time
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int32
i, n, topic, done_dir, deadline = (int(sys.argv[1]), int(sys.argv[2]), sys.argv[3],
                                   sys.argv[4], time.time() + float(sys.argv[5]))
rclpy.init()
node = rclpy.create_node(f'peer{i}')
qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)
pub = node.create_publisher(Int32, topic, qos)
sub = node.create_subscription(Int32, topic, lambda m: None, qos)
seen = 0
while time.time() < deadline:
    rclpy.spin_once(node, timeout_sec=0.2)
    seen = max(seen, pub.get_subscription_count())
    if seen >= n and not os.path.exists(os.path.join(done_dir, str(i))):
        open(os.path.join(done_dir, str(i)), 'w').close()
    if len(os.listdir(done_dir)) >= n:
        break
print(f'matched {seen}', flush=True)
node.destroy_node()
rclpy.shutdown()
"""


def discover(n, work_dir, *, profile=True, limit_s=120.0):
    """
    Start ``n`` participants on LOCALHOST and return what each matched.

    ``profile``: with the launcher's loopback peers profile (``discovery_env``, written
    into ``work_dir``), or rmw_fastrtps's setting alone. Returns ``{'n', 'profile',
    'counts'`` (per participant; None: it printed nothing)``, 'all_matched', 'wall_s',
    'cpu_s'`` (the participants' user + system CPU)``, 'outputs'}``.
    """
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.pop(PROFILES_ENV, None)
    if profile:
        extra, _ = discovery_env(n, work_dir, environ=env)
        env.update(extra)
    done = os.path.join(work_dir, f'done_{uuid.uuid4().hex[:8]}')
    os.makedirs(done)
    topic = f'/peers_{uuid.uuid4().hex[:8]}'
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.monotonic()
    procs = [subprocess.Popen([sys.executable, '-c', CHILD, str(i), str(n), topic, done,
                               str(limit_s)], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                              start_new_session=True)
             for i in range(n)]
    outs = []
    try:
        # Until every participant has matched all (each then says so and ends) or the
        # children's own limit has passed.
        end = time.monotonic() + limit_s + 60.0
        while time.monotonic() < end and any(p.poll() is None for p in procs) \
                and len(os.listdir(done)) < n:
            time.sleep(0.2)
        wall = time.monotonic() - t0
        # Then a grace to end, and a kill: a child prints what it matched before it
        # shuts rclpy down, and one hung in that shutdown for minutes, spinning a core
        # (a CI run: destroy_node of the 32nd of 38), while the test waited for it.
        grace = time.monotonic() + GRACE_S
        for p in procs:
            try:
                out, _ = p.communicate(timeout=max(0.1, grace - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                out, _ = p.communicate()
            outs.append(out.decode('utf-8', 'replace'))
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    counts = []
    for out in outs:
        line = [x for x in out.splitlines() if x.startswith('matched ')]
        counts.append(int(line[-1].split()[1]) if line else None)
    return {'n': n, 'profile': profile, 'counts': counts,
            'all_matched': all(c == n for c in counts), 'wall_s': wall,
            'cpu_s': (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
            'outputs': outs}


def row(res):
    """Return the Markdown row of a :func:`discover` result."""
    counts = [c for c in res['counts'] if c is not None]
    full = sum(1 for c in counts if c == res['n'])
    fewest = min(counts) if counts else '-'
    how = 'launcher profile' if res['profile'] else "rmw_fastrtps's LOCALHOST alone"
    return (f'| {how} | {res["n"]} | {full} of {res["n"]} | {fewest} | '
            f'{res["wall_s"]:.1f} | {res["cpu_s"]:.1f} |')


def main(argv=None):
    """Run N participants without and with the profile; print (and append) the table."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--n', type=int, default=RMW_LOCALHOST_PEERS + 6,
                    help='participants (default: 6 more than the rmw reaches)')
    ap.add_argument('--limit', type=float, default=120.0,
                    help='seconds the participants may take (default 120)')
    ap.add_argument('--markdown', help='append the table to this file')
    args = ap.parse_args(argv)
    # SIGTERM runs discover()'s clean-up too (its participants have sessions of their own).
    signal.signal(signal.SIGTERM, lambda *a: sys.exit(143))
    p = provenance()                # the code measured: the checkout as the run starts
    lines = ['| discovery | participants | matched all | fewest matched (of N, own '
             'included) | wall s | CPU s |', '|---|---|---|---|---|---|']
    with tempfile.TemporaryDirectory() as d:
        for profile in (False, True):
            lines.append(row(discover(args.n, d, profile=profile, limit_s=args.limit)))
    text = '\n'.join(lines) + (
        f'\n\n(generated by bench/bench_discovery.py --n {args.n} --limit {args.limit:g}, '
        f'{p["date"]}, commit {p["commit"]}; ROS_DOMAIN_ID '
        f'{os.environ.get("ROS_DOMAIN_ID", "0")}; wall time until every participant matched '
        'all, or the limit; the host was shared)\n')
    emit_table(text, args.markdown)
    return 0


if __name__ == '__main__':
    sys.exit(main())
