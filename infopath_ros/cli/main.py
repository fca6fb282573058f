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
The ``infopath`` command line.

``infopath sim SCENARIO --out DIR`` runs a scenario in the in-process simulator. Every
subcommand has ``--help``; exit codes are 0 ok, 1 error, 2 usage. Output goes to stdout,
diagnostics to stderr. rclpy is imported lazily, only by subcommands that start ROS.
"""

import argparse
import os
import sys


def _at_least_one(text):
    """Return ``text`` as an int >= 1 (an argparse ``type``: anything else is a usage error)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'must be an integer >= 1, got {text!r}') from None
    if n < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {n}')
    return n


def _add_sim(sub):
    p = sub.add_parser('sim', help='run a scenario in the deterministic in-process simulator',
                       description='Run a scenario (learning, then path shaping) in-process '
                                   'and write metrics.csv, summary.json and figures to --out.')
    p.add_argument('scenario', help='scenario YAML file (see config/)')
    p.add_argument('--out', required=True, help='output directory (created if missing)')
    p.add_argument('--steps', type=int, default=None,
                   help='path-shaping steps (overrides phases.shaping_steps)')
    p.add_argument('--seed', type=int, default=None, help="seed (overrides the scenario's)")
    p.add_argument('--resolution', type=int, default=None,
                   help='quadrature points per side (overrides quadrature.resolution)')
    p.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                   help='override a scenario entry, e.g. phases.shaping_every=5 (values '
                        'are YAML; as infopath launch --set)')
    p.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    p.add_argument('--lp-threads', type=_at_least_one, default=min(2, os.cpu_count() or 1),
                   help="solve up to N of a step's independent speed LPs at once (the "
                        'results do not depend on it; default: %(default)s)')
    p.set_defaults(func=_run_sim)


def _run_sim(args):
    from ..core.scenario import load_scenario
    from ..graph.build import parse_sets
    from ..sim.runner import run

    overrides = parse_sets(args.set)
    if args.steps is not None:
        overrides['phases.shaping_steps'] = args.steps
    if args.seed is not None:
        overrides['seed'] = args.seed
    if args.resolution is not None:
        overrides['quadrature.resolution'] = args.resolution
    scenario = load_scenario(args.scenario, overrides=overrides)
    summary = run(scenario, args.out, quiet=args.quiet, figures=not args.no_figures,
                  lp_threads=args.lp_threads)
    fm = summary['final_metrics']
    print(f'{scenario.name}: {summary["learning_steps"]} learning + '
          f'{summary["shaping_steps"]} shaping steps in {summary["wall_time_s"]:.1f} s; '
          f'V = {fm["V"]:.4g}, H = {fm["H"]:.4g}, '
          f'mean waypoint error = {fm["mean_waypoint_error_true"]:.3g}, '
          f'consensus error = {fm["consensus_error"]:.3g}; outputs in {args.out}')
    return 0


def _add_module_command(sub, name, module, add, run, help_text):
    """Register a subcommand whose arguments and body live in another module."""
    import importlib

    mod = importlib.import_module(module)
    p = sub.add_parser(name, help=help_text, description=help_text)
    getattr(mod, add)(p)
    p.set_defaults(func=getattr(mod, run))


def build_parser():
    """Return the argument parser of every subcommand."""
    parser = argparse.ArgumentParser(
        prog='infopath', description='Informative paths for persistent sensing with '
                                     'quadrotor teams (infopath_ros).')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True
    _add_sim(sub)
    _add_module_command(sub, 'launch', 'infopath_ros.graph.launch', 'add_arguments', 'run',
                        'run a scenario as a ROS 2 graph, one process per node')
    _add_module_command(sub, 'params', 'infopath_ros.cli.params', 'add_arguments', 'run',
                        "write a scenario's per-node ROS parameter files")
    _add_module_command(sub, 'report', 'infopath_ros.bag.report', 'add_arguments', 'run',
                        'draw thesis-style figures and a summary from a bag')
    _add_module_command(sub, 'record', 'infopath_ros.cli.bag', 'add_record_arguments',
                        'run_record',
                        'record topics of a running graph into a rosbag2-compatible MCAP bag')
    _add_module_command(sub, 'replay', 'infopath_ros.cli.bag', 'add_replay_arguments',
                        'run_replay', 'publish a bag with its recorded timing and QoS')
    _add_module_command(sub, 'view', 'infopath_ros.graph.view', 'add_arguments', 'run',
                        'serve the live graph, or a bag with playback controls, to Foxglove '
                        '/ Lichtblick over a WebSocket (foxglove-sdk)')
    _add_module_command(sub, 'collision-study', 'infopath_ros.cli.collision_study',
                        'add_arguments', 'run',
                        "reproduce the thesis's collision-avoidance policy study (section 6.6)")
    _add_module_command(sub, 'sitl', 'infopath_ros.cli.sitl', 'add_arguments', 'run',
                        'run simulated quadrotors that behave on MAVLink as PX4 SITL does')
    _add_module_command(sub, 'thesis', 'infopath_ros.cli.thesis', 'add_arguments', 'main',
                        "run the thesis's chapters and compare them with its figures "
                        '(comparison.md)')
    return parser


def main(argv=None):
    """Run the command line; return the exit code."""
    from ..core.errors import InfopathError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except InfopathError as exc:
        print(f'infopath {args.command}: error: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f'infopath {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
