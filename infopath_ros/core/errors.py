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

"""Exceptions raised by the core, and the exit status of a process that cannot go on."""

#: Exit code of a node that found the run unrecoverable: the launcher never restarts it.
EXIT_UNRECOVERABLE = 3

#: Exit code of a run whose lock step stopped: the mission's step was held for its
#: ``stall_timeout_s`` (``nodes.mission_node``); the mission and ``infopath launch`` exit
#: with it, and the launcher never restarts a mission that does.
EXIT_STALLED = 4


class InfopathError(Exception):
    """Base class of every domain error the package raises on purpose."""


class ConfigError(InfopathError, ValueError):
    """
    A scenario or parameter value is invalid.

    The message always names the offending key (dotted path) and the value.
    """

    def __init__(self, key, value, reason):
        self.key = key
        self.value = value
        self.reason = reason
        super().__init__(f'{key}: {reason} (got {value!r})')


class InfeasibleError(InfopathError):
    """An optimisation problem has no solution for the given input."""
