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
The declared parameters of a node: :class:`Param`, the ones every node has, array checks.

Its own module because it is the one concern a node's author writes against first (the
table of a node's parameters) and because it needs no node: ``infopath params`` and the
fuzz tests read the specs without rclpy's node machinery. :class:`Param` carries the
default, description, range, read-only flag and an optional check;
:class:`~infopath_ros.ros.node.InfopathNode` declares them with a ``ParameterDescriptor``
carrying the description and a ``FloatingPointRange`` / ``IntegerRange``, validates them
at start (a bad value is a :class:`~infopath_ros.core.errors.ConfigError`) and refuses
runtime changes with the reason :meth:`Param.validate` gives. (Not ``params``:
``infopath_ros.graph.build`` is the graph's params-file writer, one layer up.)
"""

from dataclasses import dataclass
import math

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.parameter import Parameter as RosParameter


@dataclass(frozen=True)
class Param:
    """
    One declared parameter.

    Attributes
    ----------
    name : str
    default : bool, int, float, str or list
        Its type is the parameter's type (floats must be given as floats).
    description : str
        Shown by ``ros2 param describe``; say the unit.
    lo, hi : float or int, optional
        Inclusive range (``FloatingPointRange`` / ``IntegerRange``).
    read_only : bool
        Structural parameters (sizes, the scenario) cannot change at runtime.
    check : callable, optional
        ``check(value) -> str or None``: a reason to refuse the value, or None.
    lo_open : bool
        Refuse ``value == lo`` too (a ROS range is inclusive; the check adds this).

    """

    name: str
    default: object
    description: str
    lo: object = None
    hi: object = None
    read_only: bool = True
    check: object = None
    lo_open: bool = False

    def descriptor(self):
        """Return the ``ParameterDescriptor`` (description, range, read-only)."""
        d = ParameterDescriptor(description=self.description, read_only=self.read_only)
        extra = []
        if self.lo is not None or self.hi is not None:
            excl = ' (lower end excluded)' if self.lo_open else ''
            extra.append(f'range [{self.lo}, {self.hi}]{excl}')
        if isinstance(self.default, bool):
            pass
        elif isinstance(self.default, int) and (self.lo is not None or self.hi is not None):
            d.integer_range = [IntegerRange(
                from_value=int(self.lo if self.lo is not None else -2 ** 62),
                to_value=int(self.hi if self.hi is not None else 2 ** 62), step=1)]
        elif isinstance(self.default, float) and (self.lo is not None or self.hi is not None):
            d.floating_point_range = [FloatingPointRange(
                from_value=float(self.lo if self.lo is not None else -math.inf),
                to_value=float(self.hi if self.hi is not None else math.inf), step=0.0)]
        if extra:
            d.additional_constraints = '; '.join(extra)
        return d

    def type_reason(self, value):
        """Return why ``value`` is not of the parameter's ROS type, or None."""
        want = RosParameter.Type.from_parameter_value(self.default)
        got = RosParameter.Type.from_parameter_value(value)
        if got == want:
            return None
        doubles = (RosParameter.Type.DOUBLE, RosParameter.Type.DOUBLE_ARRAY)
        hint = ' (write 5.0, not 5)' if want in doubles else ''
        return f'must be of type {want.name.lower()}, got {got.name.lower()}{hint}'

    def validate(self, value):
        """Return a reason to refuse ``value``, or None (the range is checked here too)."""
        if isinstance(value, (list, tuple)) and isinstance(self.default, (list, tuple)):
            vals = list(value)
            if any(isinstance(v, float) and not math.isfinite(v) for v in vals):
                return 'entries must be finite'
        elif isinstance(value, float) and not math.isfinite(value):
            return 'must be finite'
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if self.lo is not None and (value < self.lo or (self.lo_open and value == self.lo)):
                return f'must be {">" if self.lo_open else ">="} {self.lo}'
            if self.hi is not None and value > self.hi:
                return f'must be <= {self.hi}'
        if self.check is not None:
            return self.check(value)
        return None


#: Parameters every node has.
COMMON_PARAMS = (
    Param('dt', 0.01, 'Lock-step period [s] (the scenario dt)', lo=1e-4, hi=1.0),
    # builtin_interfaces/Time.sec is an int32: no stamp after 2^31 s (January 2038).
    Param('epoch_s', 0.0, 'Time of step 0 [s] on the node clock: 0 with simulated time, '
          'a wall-clock time otherwise', lo=0.0, hi=2.1e9),
    Param('stale_timeout_s', 2.0, 'Inputs missing for this long [steady s] are reported '
          'STALE in the diagnostics', lo=0.01, hi=3600.0, read_only=False),
    Param('log_throttle_s', 5.0, 'At most one log line per this many seconds per topic '
          'for dropped messages', lo=0.0, hi=3600.0, read_only=False),
    Param('diagnostics_period_s', 1.0, 'Period of /diagnostics [steady s]', lo=0.05,
          hi=60.0),
    Param('clock_start_gate', False, 'A node on the system clock in a run on simulated '
          "time: a wait is stale only after the clock node's clock_started (the start "
          'barrier is no hold)'),
)

#: Parameters of the nodes that checkpoint their state (module docstring).
CHECKPOINT_PARAMS = (
    Param('checkpoint_every', 20, 'Publish the state on ~/checkpoint every this many '
          'steps (0: never); times the 3 margin-guard rounds a step, keep it below the '
          '100 messages of the input histories', lo=0, hi=99),
)

#: Parameters every per-robot node has.
ROBOT_PARAMS = (
    Param('robot', 1, 'This robot (1-based; the namespace is robot<r>)', lo=1, hi=200),
    Param('n_robots', 1, 'Robots in the team', lo=1, hi=200),
)


def floats(n=None, *, what='values', lo=None, even=False):
    """Return a check for a float-array parameter: length, finiteness, lower bound."""
    def check(value):
        v = list(value)
        if n is not None and len(v) != n:
            return f'{what}: expected {n} entries, got {len(v)}'
        if even and len(v) % 2:
            return f'{what}: expected x, y pairs (an even number of entries), got {len(v)}'
        if lo is not None and any(x < lo for x in v):
            return f'{what}: entries must be >= {lo}'
        return None
    return check
