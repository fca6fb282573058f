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
A process of a run as plain data, and the command line that starts one node.

The launcher (:mod:`infopath_ros.graph.launch`) and its hooks (``--record``,
``--backend mavlink``, ``--view``) describe what they start with :class:`Process`; the
supervisor starts, watches and stops them.
"""

from dataclasses import dataclass, field
import sys

from ..nodes import registry


@dataclass
class Process:
    """
    A child process of a run.

    Attributes
    ----------
    name : str
        Prefix of its log lines.
    argv : list of str
    env : dict, optional
        Extra environment variables.
    ends_run : bool
        Its clean exit (code 0) ends the run.

    """

    name: str
    argv: list
    env: dict = field(default_factory=dict)
    ends_run: bool = False


def ros_args(spec, params_file):
    """Return the ``--ros-args`` of node ``spec``: its params file, name and namespace."""
    argv = ['--ros-args', '--params-file', params_file, '-r', f'__node:={spec.name}']
    if spec.namespace:
        argv += ['-r', f'__ns:=/{spec.namespace}']
    return argv


def node_argv(spec, params_file, *, module=None):
    """
    Return the command line of one node process.

    ``module``: the module to run (default: the executable's, ``nodes/registry.py``).
    """
    module = module or registry.node(spec.executable)[0]
    return [sys.executable, '-m', module] + ros_args(spec, params_file)
