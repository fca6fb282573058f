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
``infopath sitl``: run simulated PX4 SITL quadrotors on MAVLink.

The lead wires :func:`add_arguments` and :func:`run` into ``infopath_ros.cli.main``::

    infopath sitl --instances N [--first-instance I] [--lockstep] [--speedup X]
                  [--home LAT LON ALT] [--duration S] [--no-gcs] [--bind HOST] [--quiet]

Vehicle ``i`` binds 14580+i (API) and 18570+i (GCS) on ``--bind`` (127.0.0.1) and pushes
to 14540+i and 14550 until a client answers (PX4_MAVLINK.md §1). ``--lockstep`` runs
simulated time as fast as the CPU allows (no wall-clock pacing), so use it with
``--duration``. Exit codes: 0 ok, 1 error (e.g. a port in use), 2 usage.
"""

import signal
import sys
import threading
import time

from ..sitl.vehicle import DEFAULT_HOME, SimFleet


def add_arguments(parser):
    """Add the ``sitl`` options to an argparse parser."""
    parser.add_argument('--instances', type=int, default=1, metavar='N',
                        help='number of vehicles (default 1)')
    parser.add_argument('--first-instance', type=int, default=0, metavar='I',
                        help='PX4 instance number of the first vehicle (sysid I+1; default 0)')
    parser.add_argument('--lockstep', action='store_true',
                        help='advance simulated time as fast as possible instead of in '
                             'real time')
    parser.add_argument('--speedup', type=float, default=1.0, metavar='X',
                        help='real-time factor (default 1)')
    parser.add_argument('--home', type=float, nargs=3, default=list(DEFAULT_HOME),
                        metavar=('LAT', 'LON', 'ALT'),
                        help='home / EKF origin [deg, deg, m AMSL] (default PX4 SITL Zurich)')
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help='stop after S seconds of simulated time (default: until Ctrl-C)')
    parser.add_argument('--no-gcs', action='store_true', help='no GCS link (18570+i -> 14550)')
    parser.add_argument('--bind', default='127.0.0.1', metavar='HOST',
                        help='address to bind (default 127.0.0.1)')
    parser.add_argument('--no-gps', action='store_true',
                        help='indoor vehicles: no GPS, local position from vision input')
    parser.add_argument('--quiet', action='store_true', help='no status lines')
    return parser


def run(args):
    """Run the fleet described by parsed ``args``; return the exit code."""
    if args.instances < 1 or args.speedup <= 0 or (args.duration is not None
                                                   and args.duration <= 0):
        print('infopath sitl: --instances, --speedup and --duration must be positive',
              file=sys.stderr)
        return 2
    try:
        fleet = SimFleet(args.instances, first_instance=args.first_instance,
                         lockstep=args.lockstep, speedup=args.speedup, home=tuple(args.home),
                         gcs=not args.no_gcs, bind_host=args.bind, gps=not args.no_gps)
    except (OSError, ValueError) as exc:
        print(f'infopath sitl: {exc}', file=sys.stderr)
        return 1
    stop = threading.Event()
    old = signal.signal(signal.SIGINT, lambda *_: stop.set()) \
        if threading.current_thread() is threading.main_thread() else None
    try:
        if not args.quiet:
            for v in fleet:
                print(f'vehicle {v.instance}: sysid {v.sysid}, API {v.ports["api"][0]}:'
                      f'{v.ports["api"][1]} -> {v.ports["api_remote"][1]}'
                      + (f', GCS {v.ports["gcs"][1]} -> {v.ports["gcs_remote"][1]}'
                         if 'gcs' in v.ports else ''), flush=True)
        t0, c0 = time.monotonic(), time.process_time()
        fleet.run(duration_s=args.duration, stop_event=stop)
        wall, cpu = time.monotonic() - t0, time.process_time() - c0
        if not args.quiet:
            sim_t = fleet[0].t
            print(f'ran {len(fleet)} vehicle(s) for {sim_t:.1f} s simulated in {wall:.1f} s; '
                  f'CPU {100 * cpu / max(wall, 1e-9):.1f} % of a core', flush=True)
    finally:
        fleet.close()
        if old is not None:
            signal.signal(signal.SIGINT, old)
    return 0


def main(argv=None):
    """Run ``sitl`` standalone (``python -m infopath_ros.cli.sitl``)."""
    import argparse

    parser = add_arguments(argparse.ArgumentParser(prog='infopath sitl',
                                                   description=__doc__.split('\n\n')[0]))
    return run(parser.parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
