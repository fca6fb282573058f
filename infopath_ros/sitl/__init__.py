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
A MAVLink-only stand-in for PX4 SITL quadrotors (PX4_MAVLINK.md is the contract).

:class:`SimVehicle` is one PX4 SITL instance (ports, ids, modes, streams, commands,
parameters, offboard rules, failsafe, vision input); :class:`SimFleet` runs several on one
thread. ``infopath sitl`` (:mod:`infopath_ros.cli.sitl`) runs a fleet from the shell.
"""

from .vehicle import px4_ports, PX4Ports, SimFleet, SimVehicle

__all__ = ['PX4Ports', 'SimFleet', 'SimVehicle', 'px4_ports']
