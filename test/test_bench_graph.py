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
The /proc reading of ``bench/bench_graph.py --cpu-split``, against the kernel's own count.

A child that burns a known amount of CPU must be found under this process, with its
command line's node name, and with the CPU time ``os.wait4`` reports for it.
"""

import os
import subprocess
import sys
import time

from _fixtures import bench_module


def _bench():
    return bench_module('bench_graph')


def test_node_names_come_from_the_launch_command_lines():
    bench = _bench()
    assert bench._node_name([sys.executable, '-m', 'infopath_ros.nodes.follower_node',
                             '--ros-args', '-r', '__node:=follower']) == 'follower'
    assert bench._node_name([sys.executable, '-m', 'infopath_ros.graph.group']) == 'group'
    assert bench._node_name([]) == '?'


def test_proc_table_sees_a_child_and_its_cpu_time():
    bench = _bench()
    burn = ('import time\nt = time.process_time()\n'
            'while time.process_time() - t < 0.3: pass\ntime.sleep(5)')
    child = subprocess.Popen([sys.executable, '-c', burn, '-r', '__node:=burner'])
    try:
        deadline = time.monotonic() + 20
        while True:
            ppid, cpu, cmd = bench._proc_table()[child.pid]
            if cpu >= 0.3 or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        assert ppid == os.getpid()
        assert bench._node_name(cmd) == 'burner'
        assert 0.3 <= cpu < 2.0
    finally:
        child.kill()
        _, _, usage = os.wait4(child.pid, 0)
    assert abs((usage.ru_utime + usage.ru_stime) - cpu) < 0.1
