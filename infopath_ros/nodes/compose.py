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
Composing a registry node in a process: its class and its constructor's arguments.

The node groups (``graph.group``: one process per robot) and ``infopath launch --compose``
build nodes in their own process instead of starting their executables; both find a node's
class here from its executable's entry in :mod:`~infopath_ros.nodes.registry` (which stays
import-free for setup.py) and give it the arguments its own process would have on its
command line (:func:`node_kwargs`, as ``graph.process.node_argv``).
"""

import importlib

from . import registry

__all__ = ['node_class', 'node_kwargs']


def node_class(executable):
    """
    Return the node class of ``executable`` (importing its module).

    Raises LookupError naming the executable if the registry does not know it.
    """
    module, _, cls = registry.node(executable)
    return getattr(importlib.import_module(module), cls)


def node_kwargs(name, namespace, params_file):
    """Return the constructor arguments of node ``name`` in ``namespace`` from ``params_file``."""
    return {'namespace': namespace or None, 'cli_args': [
        '--ros-args', '--params-file', params_file, '-r', f'__node:={name}']}
