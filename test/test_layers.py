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
The package's layers: imports only go down, and no module imports itself round a circle.

The layer of a module is the first folder under ``infopath_ros/`` (docs/layout.md). A
module depends on another when it imports it -- at the top or inside a function, relative
or absolute -- or names it in a string (``'infopath_ros.graph.group'`` for ``python -m``,
``'module:function'`` for an entry point or a launch hook), because such a string is an
import that happens later. Dependencies must point to a lower layer or stay in the
module's own folder; a circle is an error even inside one folder (imports only, since a
process started by name is not an import of its starter).
"""

import ast
from pathlib import Path
import re
import sys

import pytest

PACKAGE = 'infopath_ros'
ROOT = Path(__file__).resolve().parent.parent / PACKAGE

#: Rank of each folder: a module may depend on folders of a lower rank only. Folders of
#: one rank are independent of each other (``ros`` never imports ``mavlink``).
LAYERS = {
    '': 0, 'resources': 0,          # the package itself and its resource lookup
    'core': 0,                      # numpy/scipy only (test_packaging checks that too)
    'ros': 1, 'mavlink': 1, 'sim': 1,
    'bag': 2, 'sitl': 2,
    'nodes': 3,
    'graph': 4,
    'cli': 5,
}

_NAME = re.compile(r'^(infopath_ros(?:\.\w+)+)(?::\w+)?$')


def modules():
    """Return {dotted module name: path} of every module of the package."""
    out = {}
    for path in sorted(ROOT.rglob('*.py')):
        parts = path.relative_to(ROOT.parent).with_suffix('').parts
        if parts[-1] == '__init__':
            parts = parts[:-1]
        out['.'.join(parts)] = path
    return out


def _resolve(name, known):
    """Return the longest prefix of ``name`` that is a module, or None."""
    while name:
        if name in known:
            return name
        name = name.rpartition('.')[0]
    return None


def dependencies(known):
    """
    Return ``(imports, named)``: {module: set of modules} it imports / names in strings.

    Imports are every ``import``/``from ... import`` statement at any depth.
    """
    imports, named = {}, {}
    for mod, path in known.items():
        tree = ast.parse(path.read_text(), str(path))
        package = mod if path.name == '__init__.py' else mod.rpartition('.')[0]
        imp, nam = set(), set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split('.')[:len(package.split('.')) - node.level + 1]
                    base = '.'.join(base)
                    target = base + ('.' + node.module if node.module else '')
                else:
                    target = node.module or ''
                targets = [target + '.' + a.name for a in node.names]
            elif isinstance(node, ast.Constant) and isinstance(node.value, str):
                m = _NAME.match(node.value)
                if m and _resolve(m.group(1), known):
                    nam.add(_resolve(m.group(1), known))
                continue
            else:
                continue
            for t in targets:
                r = _resolve(t, known)
                if r is not None and r != mod:
                    imp.add(r)
        imports[mod], named[mod] = imp, nam - {mod}
    return imports, named


def folder(mod):
    """Return the layer folder of a module: the first name under the package ('' for itself)."""
    parts = mod.split('.')
    return parts[1] if len(parts) > 1 else ''


def upward(edges):
    """Return the edges (a, b) that do not go down a layer nor stay in a's folder."""
    bad = []
    for a, targets in sorted(edges.items()):
        for b in sorted(targets):
            fa, fb = folder(a), folder(b)
            if fa != fb and LAYERS[fb] >= LAYERS[fa]:
                bad.append((a, b))
    return bad


def circles(edges):
    """Return the import circles: strongly connected sets of more than one module."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):  # Tarjan's algorithm; the package is small, recursion is fine
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


@pytest.fixture(scope='module')
def graph():
    known = modules()
    return known, dependencies(known)


def test_every_module_is_in_a_layer(graph):
    known, _ = graph
    loose = sorted(m for m in known if folder(m) not in LAYERS)
    assert not loose, f'modules outside the layers of docs/layout.md: {loose}'


def test_imports_only_go_down_the_layers(graph):
    known, (imports, named) = graph
    edges = {m: imports[m] | named[m] for m in known}
    bad = upward(edges)
    assert not bad, 'dependencies up a layer or across one:\n' + '\n'.join(
        f'  {a} -> {b}' for a, b in bad)


def test_no_import_circles(graph):
    _, (imports, _) = graph
    found = circles(imports)
    assert not found, f'import circles: {found}'


def test_the_checks_find_what_they_look_for():
    # A made-up package: a node importing the launcher, and a circle inside one folder.
    edges = {'infopath_ros.nodes.a': {'infopath_ros.graph.launch', 'infopath_ros.core.x'},
             'infopath_ros.graph.launch': {'infopath_ros.graph.hook'},
             'infopath_ros.graph.hook': {'infopath_ros.graph.launch'},
             'infopath_ros.ros.q': {'infopath_ros.mavlink.link'},
             'infopath_ros.core.x': set()}
    assert upward(edges) == [('infopath_ros.nodes.a', 'infopath_ros.graph.launch'),
                             ('infopath_ros.ros.q', 'infopath_ros.mavlink.link')]
    assert circles(edges) == [['infopath_ros.graph.hook', 'infopath_ros.graph.launch']]


def test_dependencies_see_local_relative_and_named_imports(tmp_path, monkeypatch):
    pkg = tmp_path / PACKAGE
    (pkg / 'nodes').mkdir(parents=True)
    (pkg / 'graph').mkdir()
    for init in (pkg, pkg / 'nodes', pkg / 'graph'):
        (init / '__init__.py').write_text('')
    (pkg / 'graph' / 'launch.py').write_text("HOOK = 'infopath_ros.nodes.a:main'\n")
    (pkg / 'nodes' / 'a.py').write_text('def f():\n    from ..graph import launch\n')
    monkeypatch.setattr(sys.modules[__name__], 'ROOT', pkg)
    known = modules()
    imports, named = dependencies(known)
    assert imports['infopath_ros.nodes.a'] == {'infopath_ros.graph.launch'}
    assert named['infopath_ros.graph.launch'] == {'infopath_ros.nodes.a'}
