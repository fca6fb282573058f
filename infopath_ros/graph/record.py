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

"""The hook of ``infopath launch ... --record DIR``: the recorder process beside the graph."""

import argparse
import logging
import os
import sys

from .process import Process
from ..bag.mcap_io import BagError
from ..bag.ros_io import record_process

_LOG = logging.getLogger(__name__)


def launch_record_hook(args, specs, run_dir):
    """
    Return the recorder process of ``infopath launch ... --record DIR`` (launcher hook).

    The contract of ``infopath_ros.graph.launch`` (``HOOKS['record']``): called as
    ``hook(args, specs, run_dir)`` before the graph starts; returns the list of
    :class:`~infopath_ros.graph.process.Process` to start with the graph and stop with it.
    The recorder is one process, ``python -m infopath_ros.graph.record DIR``, that records
    every topic of the graph (``/clock``, ``/diagnostics`` and ``/rosout`` included) with
    each topic's offered QoS, on the system clock (log times in wall time, as ``ros2 bag
    record`` without ``--use-sim-time``).
    SIGINT/SIGTERM from the launcher end it cleanly: it drains the messages still arriving
    (0.5 s of quiet, at most 3 s, inside the launcher's 5 s grace) and closes the bag, so
    ``metadata.yaml`` is written.

    Raises
    ------
    RuntimeError
        If ``args.record`` exists and is not an empty directory (the launcher reports it and
        exits 1 before starting any node).
    """
    directory = os.path.abspath(args.record)
    if os.path.exists(directory) and (not os.path.isdir(directory) or os.listdir(directory)):
        raise RuntimeError(f'--record: {directory} exists and is not an empty directory')
    argv = [sys.executable, '-m', 'infopath_ros.graph.record', directory, '--drain', '0.5']
    return [Process('recorder', argv)]


def main(argv=None):
    """
    Run the recorder process of :func:`launch_record_hook`; return the exit code.

    Arguments: the bag directory and ``--drain S``; every topic is recorded, zstd-chunked.
    SIGINT and SIGTERM stop it as every node process (``bag.ros_io.record_process``: the
    handler of ``ros.spin``), and the bag is closed.
    """
    parser = argparse.ArgumentParser(prog='python -m infopath_ros.graph.record')
    parser.add_argument('directory', help='bag directory to create (must not exist or be empty)')
    parser.add_argument('--drain', type=float, default=0.5, metavar='S',
                        help='after the stop, record until S seconds pass without a message')
    args = parser.parse_args(argv)
    try:
        counts = record_process(args.directory, drain_s=args.drain)
    except (BagError, ValueError) as exc:
        _LOG.error('recorder: %s', exc)
        return 1
    _LOG.warning('recorder: %d messages on %d topics -> %s', sum(counts.values()), len(counts),
                 args.directory)
    return 0


if __name__ == '__main__':
    logging.basicConfig(level=logging.INFO, format='%(levelname)s %(message)s')
    raise SystemExit(main())
