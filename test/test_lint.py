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
Lint with the ament_flake8 settings (setup.cfg), so `colcon test` on a full ROS install agrees.

flake8 and the plugins ament_flake8 uses (quotes, import order, builtins, comprehensions,
docstrings) are test dependencies; a missing one is an install bug, not a reason to skip.
"""

import os
import subprocess
import sys

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
PLUGINS = ('flake8_quotes', 'flake8_import_order', 'flake8_builtins', 'flake8_comprehensions',
           'flake8_docstrings')


def test_flake8_plugins_are_installed():
    import importlib
    for name in PLUGINS:
        importlib.import_module(name)


def test_flake8_with_ament_settings():
    targets = [t for t in ('infopath_ros', 'test', 'bench', 'launch', 'setup.py')
               if os.path.exists(os.path.join(ROOT, t))]
    res = subprocess.run([sys.executable, '-m', 'flake8', *targets], cwd=ROOT,
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-6000:] + res.stderr[-2000:]
