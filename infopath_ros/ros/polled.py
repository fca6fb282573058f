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
Subscriptions that a node's own loop reads, with no callback per message.

:class:`PolledSubscriptions` has its own module because it is used below the nodes' base
class too: the SITL truth publisher (``infopath_ros.nodes.sitl_truth``) polls its setpoints
this way without being an :class:`~infopath_ros.ros.node.InfopathNode`.
"""

import rclpy


class PolledSubscriptions:
    """
    Subscriptions of ``node`` that its own loop reads (:meth:`take`), with no callback per message.

    Why: on this machine an executor wake costs 60-200 us of CPU before any work
    (``bench/bench_rclpy_floor.py``), so a node that uses 100 Hz inputs in a slower loop
    (the MAVLink bridge sends at 50 and 30 Hz; ``sitl_truth`` answers 1000 setpoints a
    second at 10 robots) pays a wake per message for little. The messages wait in each
    subscription's history (its QoS depth); :meth:`take` hands every waiting one to the
    subscription's callback, in arrival order per subscription. The subscriptions live on
    a helper node (created on first use, in ``node``'s context and namespace, without
    parameter services or rosout) that no executor spins, under the topic names ``node``
    resolves (its namespace and remappings, ``Node.resolve_topic_name``).
    """

    def __init__(self, node):
        self.node = node
        self.subs = []
        self.taking = False        # inside take(): its callbacks may ask for another
        self._helper = None

    def create(self, msg_type, topic, callback, qos, *, raw=False, **kwargs):
        """Create and return a polled subscription (arguments of ``create_subscription``)."""
        if self._helper is None:
            self._helper = rclpy.create_node(
                f'{self.node.get_name()}_polled', namespace=self.node.get_namespace(),
                context=self.node.context, use_global_arguments=False, enable_rosout=False,
                start_parameter_services=False)
        sub = self._helper.create_subscription(msg_type, self.node.resolve_topic_name(topic),
                                               callback, qos, raw=raw, **kwargs)
        self.subs.append(sub)
        return sub

    def take(self):
        """
        Hand every waiting message to its subscription's callback; return how many.

        Once at a time: a take asked for by a callback of the take under way returns 0
        (that take goes on to the end), so a callback may ask without recursing.
        """
        if self.taking:
            return 0
        self.taking = True
        try:
            return sum(take_waiting(sub) for sub in self.subs)
        finally:
            self.taking = False

    def destroy(self, sub):
        """Destroy ``sub`` if it is one of these; return whether it was."""
        if sub not in self.subs:
            return False
        self.subs.remove(sub)
        self._helper.destroy_subscription(sub)
        return True

    def close(self):
        """Destroy the helper node and its subscriptions."""
        if self._helper is not None:
            self._helper.destroy_node()
            self._helper = None
        self.subs = []


def take_waiting(sub):
    """
    Hand every message waiting in ``sub``'s history to its callback now; return how many.

    For a polled subscription, and for one an executor spins when a decision must see
    every message already received (an executor that has a timer and messages ready
    runs the timer first: ``arbiter_agent``'s settling).
    """
    n = 0
    while True:
        with sub.handle:
            got = sub.handle.take_message(sub.msg_type, sub.raw)
        if got is None:
            return n
        sub.callback(got[0])
        n += 1
