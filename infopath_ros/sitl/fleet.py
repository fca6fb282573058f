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
The vehicles of the ``sitl`` process (no ROS here).

:func:`make_vehicles` creates the vehicles the ``sitl_truth`` node's parameters describe
(:mod:`~infopath_ros.nodes.sitl_truth`, the ``sitl`` process of ``--backend mavlink``), in
whichever process runs them (:mod:`~infopath_ros.sitl.fleet_process`'s child).
"""

from .vehicle import SimVehicle
from ..core import frames

__all__ = ['make_vehicles']


def make_vehicles(ns):
    """
    Create the vehicles of ``ns``, on the ground under their start points.

    ``ns``: ``first_instance``, ``scale`` (metres per scenario unit), ``start`` (x, y of
    each vehicle, scenario units) and ``bridge_ports`` (the port each vehicle sends to).
    """
    out = []
    try:
        for r, port in enumerate(ns.bridge_ports):
            x, y = ns.start[2 * r] * ns.scale, ns.start[2 * r + 1] * ns.scale
            out.append(SimVehicle(ns.first_instance + r, gcs=False, api_remote_port=port,
                                  start_pos_ned=frames.enu_to_ned([x, y, 0.0])))
    except Exception:
        for v in out:
            v.close()
        raise
    return out
