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

"""Smoke test of ``bench/bench_rclpy_floor.py``: it counts the events it was fed."""

import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BENCH = os.path.join(ROOT, 'bench', 'bench_rclpy_floor.py')


def test_the_floor_bench_counts_timer_ticks_and_received_messages():
    res = subprocess.run([sys.executable, BENCH, '--rate', '100', '--seconds', '2',
                          '--cases', 'idle,timer,subscribe_raw,cloud_sub_codec'],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-3000:]
    rows = {m.group(1): (float(m.group(2)), float(m.group(3)), float(m.group(4)))
            for m in re.finditer(r'^(\w+)\s+\d+\s+([\d.]+)\s+([\d.]+)\s+(\S+)$', res.stdout,
                                 re.M)}
    assert set(rows) == {'idle', 'timer', 'subscribe_raw', 'cloud_sub_codec'}, res.stdout
    # A 100 Hz timer fires about 100 times a second; the publisher beside the raw
    # subscriber sends at 100 Hz and (loopback, depth 10) nearly all of it arrives.
    assert 80 <= rows['timer'][0] <= 105, rows
    assert 60 <= rows['subscribe_raw'][0] <= 105, rows
    # The cloud case reads every waypoint cloud it gets (a bad read would raise).
    assert 60 <= rows['cloud_sub_codec'][0] <= 105, rows
    assert rows['idle'][0] == 0.0
    # A process that handles events costs CPU, a measured share of one core.
    assert 0 < rows['timer'][1] < 100 and 0 < rows['subscribe_raw'][1] < 100
    assert float(rows['timer'][2]) > 0
