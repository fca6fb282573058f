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
The process ends with the exit code of a node of the group that finishes (0 for the
mission's end), 0 on SIGINT/SIGTERM (``ros.spin``: within 1 s, also during the start-up),
1 when a node cannot start (a bad parameter).
"""

import faulthandler
import functools
import signal
import sys

from ..nodes.compose import node_class, node_kwargs
from ..ros.spin import run_process


def main(argv=None):
    """Run the nodes named on the command line; return the exit code."""
    # SIGUSR1 prints every thread's stack: a stuck group can be asked where it is.
    faulthandler.register(signal.SIGUSR1)
    items = [a.split(':', 3) for a in (sys.argv[1:] if argv is None else argv)]
    return run_process([_node(*item) for item in items], name='group')


def _node(exe, name, ns, params):
    # The class is looked up (its module imported) when run_process calls for it, under
    # its signal handler: the node modules (1 to 3 s a node here) are start-up that
    # SIGINT/SIGTERM end.
    return functools.partial(node_class, exe), node_kwargs(name, ns, params)


if __name__ == '__main__':
    raise SystemExit(main())
