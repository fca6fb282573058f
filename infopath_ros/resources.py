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
Where the package's shipped files are, from a checkout or from an install.

Scenario and trajectory-set files live in ``config/`` of the repository; ``pip install``
and ``colcon build`` both install them to ``<prefix>/share/infopath_ros/config`` (the
``data_files`` of setup.py). A name is looked up in the checkout first, then in the
install prefixes: this interpreter's, then the ament prefixes of a sourced workspace.
"""

import os
import sys

_PACKAGE = 'infopath_ros'


def config_dirs():
    """Return the candidate ``config`` directories, most specific first."""
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    dirs = [os.path.join(here, 'config')]
    prefixes = [sys.prefix] + [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(
        os.pathsep) if p]
    dirs += [os.path.join(p, 'share', _PACKAGE, 'config') for p in prefixes]
    return dirs


def config_path(name):
    """
    Return the path of a shipped config file (e.g. ``'collision_sets.yaml'``).

    Raises
    ------
    FileNotFoundError
        Naming every directory looked in.

    """
    for d in config_dirs():
        path = os.path.join(d, name)
        if os.path.isfile(path):
            return path
    raise FileNotFoundError(f'{name} not found in any of: {", ".join(config_dirs())}')


def provenance():
    """
    Return the date and the code of a measurement, for the documents built from it.

    ``{'date': ISO 8601 UTC, 'commit': short hash}`` of the checkout this package runs
    from, ``+changes`` appended when tracked files differ from it; ``'unknown'`` for an
    installed copy (no git work tree around it).
    """
    import datetime
    import subprocess
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        commit = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=here,
                                capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no'],
                               cwd=here, capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit, dirty = 'unknown', ''
    return {'date': datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'),
            'commit': commit + ('+changes' if dirty else '')}


def emit_table(text, markdown=None):
    """Print a generated Markdown table and, given a file name, append it there too."""
    print(text)
    if markdown:
        with open(markdown, 'a', encoding='utf-8') as fh:
            fh.write(text)
