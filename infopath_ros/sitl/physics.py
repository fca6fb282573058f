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
The airframe of a simulated PX4 vehicle: its true state, stepped by ``core.dynamics``.

:class:`Physics` holds the ground truth (:class:`~infopath_ros.core.dynamics.QuadState`,
NED/FRD) and the battery, and advances them one physics tick at a time: the rigid body
under the PX4-like cascaded controller of :func:`~infopath_ros.core.dynamics.step`.
"""

from ..core import dynamics as dyn

_BATTERY_DRAIN_S = 1200.0   # a full battery lasts 20 min armed
_BATTERY_FLOOR = 0.5


class Physics:
    """
    The true state and battery of one quadrotor.

    Parameters
    ----------
    start_pos_ned : (3,) array
        Initial position relative to home [m, NED] (``down`` 0 is the ground).
    quad : core.dynamics.QuadParams
        Airframe.
    dt : float
        The physics tick [s].

    """

    def __init__(self, start_pos_ned, quad, dt):
        self.quad = quad
        self.dt = dt
        self.state = dyn.initial_state(start_pos_ned, 0.0, quad=quad)
        #: State of charge, 1 (full) down to 0.5 while armed.
        self.battery = 1.0

    def step(self, sp, ctrl, *, armed, powered, estimate):
        """
        Advance one tick towards setpoint ``sp`` (the controller flies on ``estimate``).

        ``powered``: the motors run (armed and not terminated); ``armed`` drains the battery.
        """
        self.state = dyn.step(self.state, sp, self.dt, quad=self.quad, ctrl=ctrl,
                              armed=powered, estimate=estimate)
        if armed:
            self.battery = max(_BATTERY_FLOOR, self.battery - self.dt / _BATTERY_DRAIN_S)

    def battery_voltage(self):
        """Return the pack voltage [V]: four cells from 3.5 V (empty) to 4.2 V (full)."""
        return 4 * (3.5 + 0.7 * self.battery)
