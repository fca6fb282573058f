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
Named QoS profiles: every publisher and subscription of the package takes one of these.

* :data:`SENSOR` - best-effort, volatile, keep last 10: high-rate streams where a newer
  sample replaces a lost one (``mocap/pose`` on hardware, markers). Depth 10 rather
  than 1 so a subscriber one or two control periods behind (2 cores, many processes)
  still sees every sample instead of only the newest.
* :data:`COMMAND` - reliable, volatile, keep last 10: commands whose newest value is
  what counts (``setpoint``).
* :data:`LATCHED` - reliable, transient-local, keep last 1: state a late joiner needs and
  of which only the newest matters (``zones``, ``phase``, ``margins``).
* :data:`STATE` - reliable, transient-local, keep last 100: per-step state of the lock step
  (``infopath_ros.ros.lockstep``): ``path``, ``estimate``, ``speed_profile``,
  ``margin_gradient``, ``adaptation_b``, ``measurement``, ``progress``, ``hold``, and in
  simulation ``vehicle/pose`` and ``mocap/pose``. A consumer must see the message of
  *every* step, also when it starts after the first one was sent: with depth 1 a
  publisher one step ahead would overwrite the step its consumer still waits for. The
  lock step lets no publisher lead its consumers by more than a few steps; observers
  outside the loop (``mission``) read it with :data:`TRACK` (a 1000-deep queue of
  their own; what a new reader gets back is the writer's 100). (Reliable
  keep-last does not make a writer wait for a slow reader: what falls out of the
  history before it is read is lost.)

* :data:`TRACK` - :data:`STATE` with depth 1000 (10 s at 100 Hz): the one-point
  per-step streams that observers outside the lock step follow step by step
  (``progress``, ``vehicle/pose``). Nothing throttles the team to an observer's pace, so
  a starved observer (a loaded machine, a paused process) falls behind; measured: the
  mission stopped for 4 s lost steps of a depth-100 history. The messages are ~100
  bytes, so the deeper history costs ~100 kB per publisher.

* :data:`PROTOCOL` - reliable, volatile, keep last 100: the arbiter agents' messages
  (``arbiter/messages``). Every batch counts while it is new (so reliable, and deep
  enough for a burst of every agent's batches of a step), none is of use to a late
  joiner (the protocol resends what is unanswered), so volatile.

A reliable publisher also serves best-effort subscriptions, never the reverse: a
subscription uses the same profile as the publisher, or :data:`SENSOR` to read any.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

SENSOR = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                    reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)

COMMAND = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

STATE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL)

TRACK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL)

PROTOCOL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

#: Profile names as used in the topic contract (docs/graph.md, "QoS profiles").
PROFILES = {'SENSOR': SENSOR, 'COMMAND': COMMAND, 'LATCHED': LATCHED, 'STATE': STATE,
            'TRACK': TRACK, 'PROTOCOL': PROTOCOL}


def with_depth(profile, depth):
    """
    Return ``profile`` with another history depth (its other policies unchanged).

    A polled reader (``ros.polled``) takes its messages one period late, so it keeps a
    deeper history of its own than a callback needs: the depth is the reader's, and a
    reader of any depth matches the same writers.
    """
    return QoSProfile(history=profile.history, depth=int(depth),
                      reliability=profile.reliability, durability=profile.durability)
