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
Smoke test of ``bench/bench_bridge.py``: one vehicle and one bridge, engaged and measured.

The bench runs as a subprocess in this run's ROS domain (the conftest's) with a PX4
instance derived from the pid, so concurrent runs do not share ports. It checks what the
bench reports against an independent source: the bridge's counters (its /diagnostics)
against the messages the vehicle itself received, and the bridge's 'armed in OFFBOARD'
against the vehicle's own state and altitude. No timing target is asserted (that is the
bench's job): the machine is shared.
"""

import json
import math
import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BENCH = os.path.join(ROOT, 'bench', 'bench_bridge.py')


def test_bench_bridge_quick_one_vehicle(tmp_path):
    out = tmp_path / 'rows.json'
    instance = 80 + os.getpid() % 100
    res = subprocess.run([sys.executable, BENCH, '--quick', '--cases', '1',
                          '--first-instance', str(instance), '--engage-timeout', '30',
                          '--json', str(out)], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr[-3000:]
    # The table has the N = 1 row with its one bridge engaged, and the verdict line.
    assert re.search(r'^\s+1\s+1/1\s', res.stdout, re.M), res.stdout + res.stderr[-3000:]
    assert re.search(r'^N=1: real time: (yes|no)', res.stdout, re.M), res.stdout
    (row,) = json.loads(out.read_text())
    assert row['n'] == 1 and row['engaged'] == 1 and row['first_instance'] == instance
    assert row['checks']['engaged'] and row['checks']['no_link_loss'], row['bridges']
    (b,) = row['bridges']
    assert b['stayed_engaged'] and b['link_losses'] == 0
    sp_hz, ev_hz = row['configured_hz']['setpoint'], row['configured_hz']['vision']
    # The bridge paces its streams: never above the configured rates (5 % for the 1 s
    # granularity of the diagnostics stamps), and they do run.
    assert 0.5 * sp_hz < b['setpoint_hz'] <= 1.05 * sp_hz, b
    assert 0.5 * ev_hz < b['vision_hz'] <= 1.05 * ev_hz, b
    v = row['vehicles']
    # The vehicle's side, counted by the vehicle: it received the bridge's setpoints,
    # vision and its 1 Hz heartbeat (the engage commands are done before the window).
    sent_hz = b['setpoint_hz'] + b['vision_hz'] + 1.0
    assert math.isclose(v['rx_hz'][0], sent_hz, rel_tol=0.15), (v, b)
    assert math.isclose(v['fused_hz'][0], b['vision_hz'], rel_tol=0.15), (v, b)
    assert v['armed'] == [True] and v['mode'] == ['OFFBOARD'], v
    # Flying the setpoints at the commanded 1 m, not sitting on the ground.
    assert abs(v['z_m'][0] - 1.0) < 0.3, v
    # CPU: per vehicle is the sitl process's share; every figure a real measurement.
    assert math.isclose(row['cpu_per_vehicle'], row['cpu_sitl'])
    for key in ('cpu_sitl', 'cpu_bridge_mean', 'cpu_feeder'):
        assert 0.0 < row[key] < os.cpu_count(), (key, row[key])
    # The sitl share is its two processes: sitl_truth and the vehicles' child, each busy.
    assert row['cpu_fleet'] > 0.0 and row['cpu_truth'] > 0.0, row
    assert math.isclose(row['cpu_sitl'], row['cpu_fleet'] + row['cpu_truth'])
    assert math.isclose(row['cpu_total'],
                        row['cpu_sitl'] + row['cpu_bridge_mean'] + row['cpu_feeder'])
    assert 4.0 < row['seconds'] < 8.0
