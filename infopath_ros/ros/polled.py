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
from rclpy.signals import SignalHandlerOptions


class PolledSubscription:
    """
    One subscription of :class:`PolledSubscriptions`, the same object across renewals.

    It stands for the rclpy subscription it holds now (``sub``: every attribute is read
    from it), so a node's references to its inputs stay valid when
    :meth:`PolledSubscriptions.renew` replaces that subscription.
    """

    __slots__ = ('spec', 'sub')

    def __init__(self, spec, sub):
        self.spec = spec        # create_subscription's arguments: (type, topic, cb, qos, kw)
        self.sub = sub

    def __getattr__(self, name):
        return getattr(self.sub, name)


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

    :meth:`renew` moves them all to a helper node of a new participant (see there).
    """

    def __init__(self, node):
        self.node = node
        self.subs = []
        self.taking = False        # inside take(): its callbacks may ask for another
        self.renewals = 0
        self._helper = None
        self._context = None       # the helper's own context, once renewed

    def _new_helper(self, context):
        return rclpy.create_node(
            f'{self.node.get_name()}_polled', namespace=self.node.get_namespace(),
            context=context, use_global_arguments=False, enable_rosout=False,
            start_parameter_services=False)

    def create(self, msg_type, topic, callback, qos, *, raw=False, **kwargs):
        """Create and return a polled subscription (arguments of ``create_subscription``)."""
        if self._helper is None:
            self._helper = self._new_helper(self.node.context)
        spec = (msg_type, self.node.resolve_topic_name(topic), callback, qos,
                dict(kwargs, raw=raw))
        sub = PolledSubscription(spec, self._subscribe(spec))
        self.subs.append(sub)
        return sub

    def _subscribe(self, spec):
        msg_type, topic, callback, qos, kwargs = spec
        return self._helper.create_subscription(msg_type, topic, callback, qos, **kwargs)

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
            return sum(take_waiting(sub.sub) for sub in self.subs)
        finally:
            self.taking = False

    def renew(self):
        """
        Re-create every subscription on a helper node of a new DDS participant.

        Why: a Fast DDS participant's shared-memory port can stop receiving from one
        publishing process for good while every other process still reaches it. The
        watchdog of every process that writes to a port declares the port dead when a
        listener waiting on it has not moved for ``healthy_check_timeout_ms`` (1 s, the
        default that rmw_fastrtps gives the transport it adds under
        ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, which no profile changes): a process
        stopped for longer (SIGSTOP, a host that starves it) is such a listener, and
        the port is then rebuilt by whichever side comes first. Once a CI run's mission,
        paused 4 s, heard nothing more from two of its writers' processes, not even on
        a ``/diagnostics`` reader it created afterwards, while the others' messages
        came (docs/faults.md). A new participant has a port of its own, which the
        writers open afresh; its subscriptions match the writers again and, with a
        transient-local QoS, get their histories back.

        What waits in the old subscriptions is taken first. The helper's own context is
        created here (``node``'s domain, no signal handlers) and shut down at the next
        renewal or :meth:`close`. Returns the number of renewals so far.
        """
        if self._helper is None:
            return self.renewals
        if not self.taking:
            self.take()
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=self.node.context.get_domain_id(),
                   signal_handler_options=SignalHandlerOptions.NO)
        old = self._helper, self._context
        self._helper, self._context = self._new_helper(context), context
        for sub in self.subs:
            sub.sub = self._subscribe(sub.spec)
        self._close(*old)
        self.renewals += 1
        return self.renewals

    def destroy(self, sub):
        """Destroy ``sub`` if it is one of these; return whether it was."""
        if sub not in self.subs:
            return False
        self.subs.remove(sub)
        self._helper.destroy_subscription(sub.sub)
        return True

    def close(self):
        """Destroy the helper node and its subscriptions (and its own context, if any)."""
        self._close(self._helper, self._context)
        self._helper = self._context = None
        self.subs = []

    @staticmethod
    def _close(helper, context):
        if helper is not None:
            helper.destroy_node()
        if context is not None:
            context.try_shutdown()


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
