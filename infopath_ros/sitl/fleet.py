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
The arguments of the ``sitl`` process and the vehicles they describe (no ROS here).

:func:`parse_args` reads the command line of :mod:`~infopath_ros.nodes.sitl_truth` (the
``sitl`` process of ``--backend sitl``); :func:`make_vehicles` creates the vehicles it
describes, in whichever process runs them (:mod:`~infopath_ros.sitl.fleet_process`'s
child); :func:`mocap_model` is the simulated mocap of its ``--mocap-*`` settings.
"""

import argparse
import math

from .vehicle import SimVehicle
from ..core import frames
from ..core.errors import ConfigError
from ..core.mocap import MocapModel

__all__ = ['make_vehicles', 'mocap_model', 'parse_args']


def _floats(text):
    return [float(x) for x in text.split(',') if x.strip()]


def parse_args(argv):
    """Parse the process's own arguments; return ``(namespace, ros_args)``."""
    p = argparse.ArgumentParser(prog='python -m infopath_ros.nodes.sitl_truth')
    p.add_argument('--first-instance', type=int, default=0)
    p.add_argument('--scale', type=float, default=1.0)
    p.add_argument('--start', type=_floats, required=True)
    p.add_argument('--bridge-ports', type=lambda s: [int(x) for x in s.split(',')],
                   required=True)
    p.add_argument('--epoch', type=float, required=True)
    p.add_argument('--dt', type=float, default=0.01)
    p.add_argument('--mocap-rate', type=float, default=0.0)
    p.add_argument('--mocap-noise', type=float, default=0.0)
    p.add_argument('--mocap-noise-yaw', type=float, default=0.0)
    p.add_argument('--mocap-latency', type=float, default=0.0)
    p.add_argument('--mocap-seed', type=int, default=0)
    ns, rest = p.parse_known_args(argv)
    if len(ns.start) % 2 or len(ns.start) // 2 != len(ns.bridge_ports):
        raise ConfigError('start', ns.start, 'needs one x, y pair per bridge port')
    if not (ns.scale > 0 and math.isfinite(ns.scale)):
        raise ConfigError('scale', ns.scale, 'must be a finite number > 0')
    mocap_model(ns)   # refuses a bad mocap setting before anything starts
    return ns, rest


def mocap_model(ns):
    """Return the :class:`MocapModel` of the parsed ``--mocap-*`` arguments."""
    try:
        return MocapModel(len(ns.bridge_ports), rate_hz=ns.mocap_rate,
                          noise_std_m=ns.mocap_noise, noise_std_yaw_rad=ns.mocap_noise_yaw,
                          latency_s=ns.mocap_latency, seed=ns.mocap_seed)
    except ConfigError as exc:
        option = {'rate_hz': '--mocap-rate', 'noise_std_m': '--mocap-noise',
                  'noise_std_yaw_rad': '--mocap-noise-yaw', 'latency_s': '--mocap-latency',
                  'seed': '--mocap-seed'}.get(exc.key, exc.key)
        raise ConfigError(option, exc.value, exc.reason) from None


def make_vehicles(ns):
    """Create the vehicles of :func:`parse_args`'s ``ns``, on the ground under the start points."""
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
