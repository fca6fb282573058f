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
Run several of the package's nodes in one process on one executor (a node group).

``python -m infopath_ros.graph.group EXE:NAME:NAMESPACE:PARAMS_FILE ...`` - the launcher's
``--compose robot`` starts one such process per robot (its follower, adaptation, path
controller, persistent node: what one robot's computer runs) and one for the team nodes.
The process ends 0 when a node of the group finishes (the mission), or on SIGINT/SIGTERM;
1 when a node cannot start (a bad parameter).
"""

import signal
import sys

import rclpy
from rclpy.signals import SignalHandlerOptions

from ..core.errors import ConfigError
from ..nodes.common import make_executor


def main(argv=None):
    """Run the nodes named on the command line; return the exit code."""
    from .launch import node_class

    import faulthandler

    # SIGUSR1 prints every thread's stack: a stuck group can be asked where it is.
    faulthandler.register(signal.SIGUSR1)
    items = [a.split(':', 3) for a in (sys.argv[1:] if argv is None else argv)]
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    old = {s: signal.signal(s, lambda n, f: stop.append(n)) for s in (signal.SIGINT,
                                                                      signal.SIGTERM)}
    nodes = []
    code = 0
    try:
        for exe, name, ns, params in items:
            nodes.append(node_class(exe)(namespace=ns or None, cli_args=[
                '--ros-args', '--params-file', params, '-r', f'__node:={name}']))
        ex = make_executor()
        for n in nodes:
            ex.add_node(n)
        while not stop and rclpy.ok() and not any(n.finished.done() for n in nodes):
            ex.spin_once(timeout_sec=0.1)
    except ConfigError as exc:
        rclpy.logging.get_logger('group').fatal(f'bad parameter: {exc}')
        code = 1
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        for n in nodes:
            n.on_shutdown()
            n.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    raise SystemExit(main())
