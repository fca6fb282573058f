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
Draw the running ROS 2 graph of a scenario: the picture in the README (``docs/graph.png``).

Starts ``infopath launch SCENARIO --fast`` (kinematic vehicles, DDS on loopback in a
domain of its own), reads the graph's publishers and subscribers from DDS
(``graph.view.connection_graph``) once every node of the scenario's graph is up, stops
the launch, and draws one box per node - a column per robot, the team's nodes on the
right - and one arrow per (publisher, topic, subscriber), labelled with the topic's last
name. The picture is made from the live graph, so it cannot drift from the code::

    python bench/graph_picture.py [--scenario config/ch7_hardware.yaml] [--out docs/graph.png]
"""

import argparse
import collections
import os
import signal
import subprocess
import sys
import tempfile
import time

_HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(_HERE)
sys.path.insert(0, ROOT)     # run from a checkout, package not installed

from infopath_ros.resources import provenance  # noqa: E402,I100

#: Topics every ROS node has; they say nothing about this graph.
INFRASTRUCTURE = ('/rosout', '/parameter_events', '/clock')
#: Nodes that only observe (their inputs are drawn thin and grey, so the loop stands out).
OBSERVERS = ('mission', 'markers')
#: Topics of the restart and health machinery (drawn like an observer's).
RESTART = ('checkpoint', 'restore', 'diagnostics')
#: The order of the nodes in a robot's column: data flows downwards.
ORDER = ('follower', 'adaptation', 'path_controller', 'persistent', 'arbiter_agent',
         'mocap', 'environment', 'collision_arbiter', 'mission', 'markers', 'clock')


def edges_of(graph):
    """
    Return the sorted ``(publisher, topic, subscriber)`` triples of a connection graph.

    ``graph`` is ``graph.view.connection_graph``'s answer; a node reading its own topic
    and the infrastructure topics (``INFRASTRUCTURE``) are left out.
    """
    out = set()
    for topic, pubs in graph['published'].items():
        if topic in INFRASTRUCTURE or topic.endswith('/transition_event'):
            continue
        for sub in graph['subscribed'].get(topic, ()):
            for pub in pubs:
                if pub != sub:
                    out.add((pub, topic, sub))
    return sorted(out)


def layout(nodes):
    """
    Return ``{node: (x, y)}``: a column per namespace (robots first), rows by ``ORDER``.

    A node's namespace is everything before its last ``/``; the root namespace's nodes
    (the team's) make the last column.
    """
    columns = collections.defaultdict(list)
    for n in nodes:
        columns[n.rsplit('/', 1)[0] or '/'].append(n)
    names = sorted(c for c in columns if c != '/') + (['/'] if '/' in columns else [])

    def rank(n):
        base = n.rsplit('/', 1)[1]
        return (ORDER.index(base) if base in ORDER else len(ORDER), base)
    pos = {}
    for x, col in enumerate(names):
        for y, n in enumerate(sorted(columns[col], key=rank)):
            pos[n] = (3.0 * x, -1.4 * y)
    return pos


def draw(graph, out, *, title):
    """Draw the connection graph to ``out`` (PNG); return the number of arrows."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    edges = edges_of(graph)
    nodes = sorted({e[0] for e in edges} | {e[2] for e in edges})
    pos = layout(nodes)
    xs = [p[0] for p in pos.values()]
    ys = [p[1] for p in pos.values()]
    fig, ax = plt.subplots(figsize=(2.4 * (max(xs) - min(xs)) / 3 + 5,
                                    0.75 * (max(ys) - min(ys)) + 3))
    colours = plt.get_cmap('tab20')

    def faint(topic, sub):
        return sub.rsplit('/', 1)[1] in OBSERVERS or topic.rsplit('/', 1)[1] in RESTART
    topics = sorted({e[1].rsplit('/', 1)[1] for e in edges if not faint(e[1], e[2])})
    for pub, topic, sub in edges:
        (x0, y0), (x1, y1) = pos[pub], pos[sub]
        name = topic.rsplit('/', 1)[1]
        bend = 0.25 if x0 == x1 else 0.08
        style = {'color': '0.8', 'lw': 0.5, 'alpha': 0.6} if faint(topic, sub) else \
            {'color': colours(topics.index(name) % 20), 'lw': 1.1, 'alpha': 0.8}
        ax.annotate('', xy=(x1, y1), xytext=(x0, y0),
                    arrowprops={'arrowstyle': '-|>', 'connectionstyle': f'arc3,rad={bend}',
                                'shrinkA': 16, 'shrinkB': 16, **style})
    for n, (x, y) in pos.items():
        ax.text(x, y, n, ha='center', va='center', fontsize=8,
                bbox={'boxstyle': 'round,pad=0.4', 'fc': 'white', 'ec': '0.3'})
    handles = [plt.Line2D([], [], color=colours(i % 20), lw=2, label=t)
               for i, t in enumerate(topics)]
    handles.append(plt.Line2D([], [], color='0.8', lw=1,
                              label='to the observers (mission, markers); restart, health'))
    ax.legend(handles=handles, loc='upper left', bbox_to_anchor=(1.0, 1.0), fontsize=7,
              title='topic (last name)', title_fontsize=8, frameon=False)
    ax.set_xlim(min(xs) - 1.6, max(xs) + 1.6)
    ax.set_ylim(min(ys) - 0.8, max(ys) + 0.8)
    ax.set_axis_off()
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return len(edges)


def live_graph(scenario, expected, *, domain, timeout=60.0):
    """
    Launch ``scenario`` with ``--fast`` and return its connection graph once it is whole.

    ``expected``: the node names to wait for (fully qualified). The launch runs in DDS
    domain ``domain`` on loopback (no other graph may share it: its nodes would be drawn
    too) and is stopped before this returns.
    """
    import rclpy

    from infopath_ros.graph.view import connection_graph

    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(domain))
    os.environ.update(env)
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.Popen(
            [sys.executable, '-m', 'infopath_ros.graph.launch', scenario, '--fast',
             '--set', 'phases.shaping_steps=100000', '--out', tmp, '--timeout', str(timeout)],
            cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        rclpy.init()
        node = rclpy.create_node('graph_picture')
        try:
            deadline = time.monotonic() + timeout
            graph, stable = None, 0
            while time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.5)
                now = connection_graph(node)
                seen = {n for v in now['published'].values() for n in v}
                # whole: every node up, and the same answer twice (discovery settled)
                stable = stable + 1 if now == graph and set(expected) <= seen else 0
                graph = now
                if stable >= 8:
                    return graph
            raise SystemExit(f'the graph of {scenario} did not come up within {timeout} s')
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()


def main(argv=None):
    """Launch, read, draw."""
    from infopath_ros.core.scenario import load_scenario
    from infopath_ros.graph import build as gp

    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--scenario', default='config/ch7_hardware.yaml')
    parser.add_argument('--out', default=os.path.join(ROOT, 'docs', 'graph.png'))
    parser.add_argument('--domain', type=int, default=150 + os.getpid() % 60,
                        help='ROS domain of the launch, one no other graph uses (default: '
                             'one of 150-209 by the process id)')
    args = parser.parse_args(argv)
    sc = load_scenario(os.path.join(ROOT, args.scenario))
    expected = [s.fqn for s in gp.build_graph(sc, gp.GraphOptions())]
    graph = live_graph(args.scenario, expected, domain=args.domain)
    code = provenance()
    n = draw(graph, args.out, title=f'{sc.name}: the ROS 2 graph as DDS sees it\n'
                                    f'(bench/graph_picture.py, {code["date"][:10]}, '
                                    f'commit {code["commit"]})')
    print(f'{args.out}: {len(expected)} nodes, {n} arrows')
    return 0


if __name__ == '__main__':
    sys.exit(main())
