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
``infopath params SCENARIO --out DIR``: write the ROS params files of a scenario's graph.

One file per node, ``DIR/<namespace>.<node>.yaml`` (team nodes: ``DIR/<node>.yaml``), in
the format ``--ros-args --params-file`` reads; ``ros2 run infopath_ros <exe> --ros-args
--params-file DIR/robot1.adaptation.yaml -r __ns:=/robot1`` starts that node by hand.
No ROS is needed to write them.
"""

import sys

from ..graph import build as gp


def add_arguments(parser):
    """Add the ``infopath params`` arguments to an argparse parser."""
    parser.add_argument('scenario', help='scenario YAML file (see config/)')
    parser.add_argument('--out', required=True, help='output directory (created if missing)')
    parser.add_argument('--backend', type=gp.backend_option, choices=gp.BACKENDS,
                        default='kinematic',
                        help="vehicle backend the graph is for ('mavlink': PX4 through "
                             "MAVLink bridges, e.g. hardware; 'sitl' is accepted for it)")
    parser.add_argument('--sim-time', type=float, default=None, metavar='RATE',
                        help='parameters for simulated time at RATE x real time')
    parser.add_argument('--resolution', type=int, default=None,
                        help="path controllers' quadrature resolution (default: scenario)")
    parser.add_argument('--arbiter', choices=gp.ARBITERS, default='central',
                        help='collision arbitration (as infopath launch --arbiter)')
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                        help='override a scenario entry (as infopath launch --set)')


def run(args):
    """Write the params files; print one line per file; return the exit code."""
    from ..core.scenario import load_scenario

    sc = load_scenario(args.scenario, overrides=gp.parse_sets(args.set))
    specs = gp.build_graph(sc, gp.GraphOptions(
        backend=args.backend, sim_time_rate=args.sim_time,
        resolution=args.resolution, arbiter=args.arbiter))
    written = gp.write_params_files(specs, args.out)
    for spec in specs:
        print(f'{spec.executable:18s} {spec.fqn:28s} {written[spec.fqn]}')
    print(f'{len(written)} params files for {sc.name} in {args.out}', file=sys.stderr)
    return 0
