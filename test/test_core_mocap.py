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


"""The simulated mocap's model (``infopath_ros.core.mocap``): rate grid, noise, delay."""

from infopath_ros.core.errors import ConfigError
from infopath_ros.core.mocap import MocapModel
import numpy as np
import pytest


def test_rate_grid_samples_at_the_rate_from_the_first_capture():
    m = MocapModel(1, rate_hz=30.0)
    times = 5.0 + 0.01 * np.arange(301)           # 3 s of 100 Hz poses
    kept = [t for t in times if m.capture(0, t, (0.0, 0.0, 0.0), 0.0) is not None]
    assert kept[0] == 5.0
    # Brute force: the first pose at or after each grid time 5 + i / 30.
    grid = 5.0 + np.arange(0, 3.0 + 1e-9, 1 / 30)
    want = sorted({float(times[np.searchsorted(times, g - 1e-9)]) for g in grid})
    assert kept == pytest.approx(want)
    assert len(kept) == 91


def test_exact_model_returns_the_pose_itself():
    m = MocapModel(2)
    assert m.exact
    pos = (1.0, 2.0, 3.0)
    assert m.capture(1, 0.0, pos, 0.5) == (pos, 0.5)
    assert not MocapModel(2, latency_s=0.01).exact


def test_noise_has_its_spread_and_each_robot_its_own_stream():
    a = MocapModel(2, noise_std_m=0.01, noise_std_yaw_rad=0.02, seed=4)
    b = MocapModel(2, noise_std_m=0.01, noise_std_yaw_rad=0.02, seed=4)
    pa, pb = [], []
    for k in range(4000):        # a: robot 0 then 1; b: robot 1 then 0
        pa.append([a.capture(j, k * 0.01, (0.0, 0.0, 0.0), 0.0) for j in (0, 1)])
        pb.append([b.capture(j, k * 0.01, (0.0, 0.0, 0.0), 0.0) for j in (1, 0)][::-1])
    for j in (0, 1):
        xa = np.array([s[j][0] for s in pa])
        xb = np.array([s[j][0] for s in pb])
        np.testing.assert_array_equal(xa, xb)    # the order of robots does not matter
        assert np.std(xa, axis=0) == pytest.approx([0.01] * 3, rel=0.05)
        assert np.std([s[j][1] for s in pa]) == pytest.approx(0.02, rel=0.05)
    assert not np.allclose([s[0][0] for s in pa], [s[1][0] for s in pa])


def test_delay_releases_each_sample_latency_after_its_capture_in_order():
    m = MocapModel(1, latency_s=0.03)
    for k, t in enumerate((1.00, 1.01, 1.02)):
        m.hold(t, k)
    assert m.due(1.029) == [] and m.held == 3
    assert m.due(1.03) == [0]
    assert m.due(1.06) == [1, 2] and m.held == 0


@pytest.mark.parametrize('field, value', [('rate_hz', -1.0), ('noise_std_m', float('nan')),
                                          ('latency_s', float('inf')),
                                          ('noise_std_yaw_rad', -0.1)])
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        MocapModel(1, **{field: value})
    with pytest.raises(ConfigError, match='n_robots'):
        MocapModel(0)
