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
``infopath record`` and ``infopath replay``: the argparse halves and their runners.

The lead's ``cli.py`` adds the subcommands::

    p = sub.add_parser('record'); add_record_arguments(p); p.set_defaults(func=run_record)
    p = sub.add_parser('replay'); add_replay_arguments(p); p.set_defaults(func=run_replay)

rclpy is imported only when a runner runs.
"""

import logging
import sys

_LOG = logging.getLogger(__name__)


def _positive_float(text):
    value = float(text)
    if not value > 0.0:
        raise ValueError(text)
    return value


def _nonnegative_float(text):
    value = float(text)
    if not value >= 0.0:
        raise ValueError(text)
    return value


def add_record_arguments(parser):
    """Add the arguments of ``infopath record DIR ...`` to an argparse parser."""
    parser.add_argument('directory', help='bag directory to create (must not exist or be empty)')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC', default=None,
                        help='topics to record (default: every topic)')
    parser.add_argument('--duration', type=_positive_float, default=None, metavar='S',
                        help='stop after S seconds (default: until Ctrl-C / SIGTERM)')
    parser.add_argument('--compression', choices=('zstd', 'lz4', 'none'), default='zstd',
                        help='MCAP chunk compression (default: zstd)')
    parser.add_argument('--max-bytes', type=int, default=None, metavar='N',
                        help='split files at N bytes of message data')
    parser.add_argument('--max-duration', type=_positive_float, default=None, metavar='S',
                        help='split files at S seconds')
    return parser


def add_replay_arguments(parser):
    """Add the arguments of ``infopath replay BAG ...`` to an argparse parser."""
    parser.add_argument('bag', help='bag directory (or one .mcap file)')
    parser.add_argument('--rate', type=_positive_float, default=1.0, metavar='R',
                        help='playback speed factor (default: 1)')
    parser.add_argument('--loop', action='store_true', help='play again and again')
    parser.add_argument('--clock', type=_positive_float, nargs='?', const=40.0, default=None,
                        metavar='HZ', help='publish /clock at HZ (default 40 Hz if given)')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC', default=None,
                        help='replay only these topics')
    parser.add_argument('--remap', nargs='+', metavar='FROM:=TO', default=None,
                        help='publish topic FROM on TO')
    parser.add_argument('--start-offset', type=_nonnegative_float, default=0.0, metavar='S',
                        help='skip the first S seconds of the bag')
    parser.add_argument('--wait-for-subscribers', type=_nonnegative_float, default=0.0,
                        metavar='S', help='wait up to S seconds for subscribers before playing')
    return parser


def run_record(args):
    """Run ``infopath record``; return the exit code (0 on success)."""
    from infopath_ros.bag.mcap_io import BagError
    from infopath_ros.bag.ros_io import record_process

    # SIGINT/SIGTERM end the recording and the bag is closed (record_process: ros.spin's
    # shutdown path, as every node process).
    try:
        counts = record_process(
            args.directory, topics=args.topics, duration_s=args.duration,
            compression=None if args.compression == 'none' else args.compression,
            max_bytes=args.max_bytes, max_duration_s=args.max_duration)
    except (BagError, ValueError) as exc:
        sys.stderr.write(f'infopath record: {exc}\n')
        return 1
    total = sum(counts.values())
    sys.stderr.write(f'infopath record: {total} messages on {len(counts)} topics '
                     f'-> {args.directory}\n')
    return 0


def run_replay(args):
    """Run ``infopath replay``; return the exit code (0 on success)."""
    from infopath_ros.bag.mcap_io import BagError
    from infopath_ros.bag.ros_io import replay

    try:
        n = replay(args.bag, rate=args.rate, loop=args.loop, clock=args.clock,
                   topics=args.topics, remaps=args.remap, start_offset_s=args.start_offset,
                   wait_for_subscribers_s=args.wait_for_subscribers)
    except (BagError, ValueError) as exc:
        sys.stderr.write(f'infopath replay: {exc}\n')
        return 1
    sys.stderr.write(f'infopath replay: {n} messages published from {args.bag}\n')
    return 0
