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

from .build import RECORDER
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

    Step 0 waits for it: it is node ``graph.build.RECORDER``, which the launcher adds to
    the clock's start barrier (``GraphOptions.also_wait_for``), and it says on
    ``/diagnostics`` when it has matched every topic the graph's nodes publish
    (``bag.ros_io.StartBarrier``), so no volatile topic's first samples are missed. The
    barrier's timeout (the clock's ``barrier_timeout_s``, 60 s) then starts anyway, and
    the clock and the recorder name what was missing. On the system clock (no
    ``--sim-time``) step 0 comes at its epoch whatever the recorder has matched: it
    then warns, naming the topics, if it was late.

    Raises
    ------
    RuntimeError
        If ``args.record`` exists and is not an empty directory (the launcher reports it and
        exits 1 before starting any node).
    """
    directory = os.path.abspath(args.record)
    if os.path.exists(directory) and (not os.path.isdir(directory) or os.listdir(directory)):
        raise RuntimeError(f'--record: {directory} exists and is not an empty directory')
    argv = [sys.executable, '-m', 'infopath_ros.graph.record', directory, '--drain', '0.5',
            '--node-name', RECORDER.lstrip('/'),
            '--barrier', ','.join(s.fqn for s in specs)]
    if not any(s.executable == 'clock' for s in specs):
        epoch = next((s.parameters['epoch_s'] for s in specs if 'epoch_s' in s.parameters), 0.0)
        argv += ['--step0', repr(float(epoch))]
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
    parser.add_argument('--node-name', default=RECORDER.lstrip('/'),
                        help="the recorder's node name (the clock waits for it)")
    parser.add_argument('--barrier', default='', metavar='NODES',
                        help='comma-separated fully qualified nodes whose every topic to '
                             'match before saying so on /diagnostics (the start barrier)')
    parser.add_argument('--step0', type=float, default=None, metavar='T',
                        help='Unix time of step 0 on the system clock: warn if the topics '
                             'are not matched by then')
    args = parser.parse_args(argv)
    try:
        counts = record_process(args.directory, drain_s=args.drain, node_name=args.node_name,
                                barrier_nodes=[n for n in args.barrier.split(',') if n],
                                step0_unix_s=args.step0)
    except (BagError, ValueError) as exc:
        _LOG.error('recorder: %s', exc)
        return 1
    _LOG.warning('recorder: %d messages on %d topics -> %s', sum(counts.values()), len(counts),
                 args.directory)
    return 0


if __name__ == '__main__':
    logging.basicConfig(level=logging.INFO, format='%(levelname)s %(message)s')
    raise SystemExit(main())
