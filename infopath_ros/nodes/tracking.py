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
The tracking error of one robot, step by step (``nodes.mission_node``, ``track_setpoints``).

:class:`TrackingError` pairs the pose of step ``k`` with a reference of step ``k`` (the
setpoint, or the lock-step position of ``progress``) and keeps their horizontal
distances; the mission reports their p50, p99 and max (``tracking_error``,
``plan_offset``) and keeps them across a restart (``nodes.checkpoints``).
"""

import numpy as np

#: Steps a pose or reference waits for its partner before it is forgotten.
PAIR_WINDOW = 200


class TrackingError:
    """
    The distances ``||pose_k - ref_k||`` of one robot and one reference.

    One sample per step: the first pose and the first reference of it (a holding follower
    repeats its setpoint, and the SITL truth republishes its newest pose).

    Attributes
    ----------
    errors : list of float
        One distance per paired step, in the order they were paired [map units].
    done : set of int
        Recently paired steps (their repeats are not new samples).

    """

    def __init__(self, errors=()):
        self.errors = [float(e) for e in errors]
        self.done = set()
        self._waiting = ({}, {})    # step -> position, of the poses and the references

    def add(self, which, k, pos):
        """Take the pose (``which`` 0) or the reference (1) of step ``k`` at ``pos``."""
        if k in self.done:
            return
        mine, other = self._waiting[which], self._waiting[1 - which]
        if k in other:
            self.errors.append(float(np.hypot(*(other.pop(k) - pos))))
            self.done.add(k)
            if len(self.done) > 2 * PAIR_WINDOW:
                self.done.difference_update([i for i in self.done if i < k - PAIR_WINDOW])
        elif k not in mine:
            mine[k] = pos
            for old in [i for i in mine if i < k - PAIR_WINDOW]:
                del mine[old]

    def summary(self):
        """Return ``p50``, ``p99``, ``max`` (None without a sample) and ``n``."""
        e = np.asarray(self.errors)
        row = {'n': int(e.size), 'p50': None, 'p99': None, 'max': None}
        if e.size:
            row.update(p50=float(np.percentile(e, 50)), p99=float(np.percentile(e, 99)),
                       max=float(e.max()))
        return row

    def __repr__(self):
        return f'TrackingError(n={len(self.errors)}, waiting={tuple(map(len, self._waiting))})'
