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

"""The mission's state files and tracking errors, without ROS (nodes.checkpoints, .tracking)."""

import os

from infopath_ros.nodes.checkpoints import MissionFiles
from infopath_ros.nodes.tracking import TrackingError
import numpy as np
import pytest


def test_mission_files_give_back_this_runs_state_and_checkpoints_only(tmp_path):
    files = MissionFiles(str(tmp_path), 'run-a', ('kp',))
    assert files.read() is None and files.checkpoint('robot1/follower') is None
    files.keep('robot1/follower', b'first')
    files.keep('robot1/follower', b'newest')
    files.write({'kp': np.int64(7)})
    assert (tmp_path / 'checkpoints' / 'robot1__follower.npz').read_bytes() == b'newest'
    state = files.read()
    assert int(state['kp']) == 7 and str(state['run_id']) == 'run-a'
    assert MissionFiles(str(tmp_path), 'run-a', ('kp',)).checkpoint(
        'robot1/follower') == b'newest'
    # Another run, or no run id, takes nothing; clear() removes what is there.
    assert MissionFiles(str(tmp_path), 'run-b', ('kp',)).read() is None
    assert MissionFiles(str(tmp_path), '', ('kp',)).read() is None
    with pytest.raises(ValueError, match=r"no \['laps'\]"):
        MissionFiles(str(tmp_path), 'run-a', ('kp', 'laps')).read()
    files.clear()
    assert not os.listdir(tmp_path / 'checkpoints') and files.read() is None
    (tmp_path / 'mission.npz').write_bytes(b'PK\x03\x04 truncated')
    with pytest.raises(ValueError):
        files.read()


def test_a_checkpoint_not_written_stays_pending(tmp_path):
    blocker = tmp_path / 'state'
    blocker.write_bytes(b'')                     # a file where the directory should be
    files = MissionFiles(str(blocker), 'run-a', ())
    files.keep('mocap', b'cp')
    with pytest.raises(OSError):
        files.write({})
    blocker.unlink()
    files.write({})
    assert (blocker / 'checkpoints' / 'mocap.npz').read_bytes() == b'cp'


def test_tracking_error_pairs_the_first_pose_and_reference_of_each_step():
    t = TrackingError()
    t.add(1, 0, np.array([0.0, 0.0]))
    t.add(1, 0, np.array([9.0, 9.0]))            # a repeated setpoint: not a new sample
    t.add(0, 0, np.array([3.0, 4.0]))
    t.add(0, 0, np.array([0.0, 0.0]))            # a repeat after the pairing
    t.add(0, 1, np.array([1.0, 0.0]))
    t.add(1, 1, np.array([1.0, 1.0]))
    assert t.errors == [5.0, 1.0] and t.done == {0, 1}
    s = t.summary()
    assert s['n'] == 2 and s['max'] == 5.0 and s['p50'] == 3.0
    assert TrackingError().summary() == {'n': 0, 'p50': None, 'p99': None, 'max': None}
