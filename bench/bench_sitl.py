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
Benchmark of the CPU a simulated PX4 SITL vehicle costs at PX4's default stream rates.

For 1 and 10 vehicles on one thread (:class:`infopath_ros.sitl.SimFleet`, real time),
it reports process CPU time over wall time, in total and per vehicle, in two states:
disarmed on the ground, and armed hovering in offboard-like Hold at 3 m (the targets and
attitude-target streams then run too), with and without the GCS link. Both links push to
a sink socket this process never reads (the kernel drops what overflows), so the numbers
are the vehicle's own cost; ports are bound with port 0, so any number of runs can share
the machine. Target: <= 3 % of a core per vehicle. Usage::

    python bench/bench_sitl.py [--quick] [--seconds S] [--json FILE]
"""

import os

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_var] = '1'

import argparse  # noqa: E402,I100
import json  # noqa: E402
import socket  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from infopath_ros.sitl import SimFleet  # noqa: E402


def measure(n, *, seconds, armed, gcs, sink_port):
    """Return CPU fraction of a core, messages sent per vehicle-second, and sim/wall."""
    fleet = SimFleet(n, first_instance=0, api_port=0, gcs_port=0, gcs=gcs,
                     api_remote_port=sink_port, gcs_remote_port=sink_port)
    try:
        if armed:
            for v in fleet:
                v.commander.arm()
                v.commander.takeoff(v.origin[2] + 3.0, float('nan'), float('nan'),
                                    float('nan'))
            fleet.step(8.0)  # lockstep climb to 3 m before timing
        sent0 = sum(v.stats['sent'] for v in fleet)
        t_sim0 = fleet[0].t
        w0, c0 = time.monotonic(), time.process_time()
        fleet.run(duration_s=seconds)
        wall, cpu = time.monotonic() - w0, time.process_time() - c0
        sent = sum(v.stats['sent'] for v in fleet) - sent0
        overruns = sum(v.stats['overruns'] for v in fleet)
        return {'vehicles': n, 'armed': armed, 'gcs': gcs, 'wall_s': wall,
                'cpu_fraction': cpu / wall, 'cpu_per_vehicle': cpu / wall / n,
                'msgs_per_vehicle_s': sent / wall / n,
                'sim_over_wall': (fleet[0].t - t_sim0) / wall, 'overruns': overruns}
    finally:
        fleet.close()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--quick', action='store_true', help='3 s per case instead of 15 s')
    ap.add_argument('--seconds', type=float, default=None, help='seconds per case')
    ap.add_argument('--json', default=None, help='also write the rows to this file')
    args = ap.parse_args(argv)
    seconds = args.seconds or (3.0 if args.quick else 15.0)
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(('127.0.0.1', 0))
    rows = []
    try:
        for n in (1, 10):
            for armed in (False, True):
                for gcs in (True, False):
                    rows.append(measure(n, seconds=seconds, armed=armed, gcs=gcs,
                                        sink_port=sink.getsockname()[1]))
    finally:
        sink.close()
    print(f'SITL vehicle CPU at PX4 default rates ({seconds:g} s real time per case, '
          f'{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f})')
    print(f'{"vehicles":>8} {"state":>9} {"GCS":>4} {"CPU % core":>10} '
          f'{"% / vehicle":>11} {"msg/s/veh":>10} {"sim/wall":>8} {"overruns":>8}')
    for r in rows:
        print(f'{r["vehicles"]:>8} {"hover" if r["armed"] else "disarmed":>9} '
              f'{"yes" if r["gcs"] else "no":>4} {100 * r["cpu_fraction"]:>10.1f} '
              f'{100 * r["cpu_per_vehicle"]:>11.2f} {r["msgs_per_vehicle_s"]:>10.0f} '
              f'{r["sim_over_wall"]:>8.3f} {r["overruns"]:>8}')
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
