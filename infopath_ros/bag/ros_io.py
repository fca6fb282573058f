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
Record a live ROS 2 graph into a bag, and replay a bag into one (rosbag2 record / play).

rclpy is imported inside the functions and classes only, so importing this module is cheap
and ROS-free. Messages stay serialized end to end: the recorder subscribes with ``raw=True``
and writes the CDR bytes; the player publishes the bytes back with ``publish(bytes)``.

QoS follows rosbag2 (``Rosbag2QoS::adapt_request_to_offers`` and
``adapt_offer_to_recorded_offers``): the recorder requests reliable only if every publisher
offers reliable, transient-local only if every publisher offers it, and stores every
publisher's offered profile; the player offers the recorded profile when all recorded profiles
agree on the policies that decide compatibility, else rosbag2's default (reliable, volatile).
"""

import importlib
import logging
import threading
import time

from infopath_ros.bag.mcap_io import BagWriter, duration_ns, INFINITE_NS, normalize_qos

_LOG = logging.getLogger(__name__)

_NS = 1_000_000_000


def message_class(type_name):
    """
    Return the Python message class of ``pkg/msg/Type``, or None if it cannot be imported.

    Parameters
    ----------
    type_name : str
        A ROS 2 message type name, e.g. ``nav_msgs/msg/Odometry``.
    """
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts):
        return None
    try:
        module = importlib.import_module(f'{parts[0]}.{parts[1]}')
        return getattr(module, parts[2])
    except (ImportError, AttributeError, ValueError):
        return None


def qos_to_dict(profile):
    """Return the rosbag2 (version 9) mapping of an ``rclpy.qos.QoSProfile``."""
    def dur(d):
        return {'sec': d.nanoseconds // _NS, 'nsec': d.nanoseconds % _NS}

    return normalize_qos({
        'history': int(profile.history),
        'depth': int(profile.depth),
        'reliability': int(profile.reliability),
        'durability': int(profile.durability),
        'deadline': dur(profile.deadline),
        'lifespan': dur(profile.lifespan),
        'liveliness': int(profile.liveliness),
        'liveliness_lease_duration': dur(profile.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions),
    })


def _policy(enum, name):
    return getattr(enum, name.upper())


def qos_from_dict(qos, *, default_depth=10):
    """
    Return an ``rclpy.qos.QoSProfile`` for a rosbag2 QoS mapping, fit to offer on playback.

    History becomes keep_last (``depth``, or ``default_depth`` if the recorded history was
    unknown, as discovery reports it) like rosbag2's ``default_history()``; ``unknown``
    policies become ``system_default``; zero and infinite durations are left unset.
    """
    from rclpy.duration import Duration
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                           ReliabilityPolicy)

    q = normalize_qos(qos)

    def known(name):
        return 'system_default' if name == 'unknown' else name

    depth = q['depth'] if q['history'] == 'keep_last' and q['depth'] > 0 else default_depth
    kwargs = {
        'history': HistoryPolicy.KEEP_LAST,
        'depth': depth,
        'reliability': _policy(ReliabilityPolicy, known(q['reliability'])),
        'durability': _policy(DurabilityPolicy, known(q['durability'])),
        'liveliness': _policy(LivelinessPolicy, known(q['liveliness'])),
        'avoid_ros_namespace_conventions': q['avoid_ros_namespace_conventions'],
    }
    for key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
        ns = duration_ns(q[key])
        if 0 < ns < INFINITE_NS:
            kwargs[key] = Duration(nanoseconds=ns)
    return QoSProfile(**kwargs)


def _adapt_request(offers):
    """Return the QoS mapping to subscribe with, given the publishers' offered mappings."""
    reliable = offers and all(o['reliability'] == 'reliable' for o in offers)
    latched = offers and all(o['durability'] == 'transient_local' for o in offers)
    q = normalize_qos({})
    q['reliability'] = 'reliable' if reliable else 'best_effort'
    q['durability'] = 'transient_local' if latched else 'volatile'
    return q


def _compatible_same(profiles):
    keys = ('reliability', 'durability', 'deadline', 'liveliness', 'liveliness_lease_duration')
    return all(all(p[k] == profiles[0][k] for k in keys) for p in profiles[1:])


def playback_qos(profiles):
    """
    Return the QoS mapping rosbag2 offers when replaying a topic with these recorded offers.

    All recorded profiles equal in reliability, durability, deadline and liveliness: the first
    one. Otherwise (or none recorded): rosbag2's default profile.
    """
    profiles = [normalize_qos(p) for p in profiles]
    if profiles and _compatible_same(profiles):
        return profiles[0]
    if profiles:
        _LOG.warning('recorded publishers offered different QoS; replaying with the default')
    return normalize_qos({})


def _absolute(name):
    return name if name.startswith('/') else '/' + name


class Recorder:
    """
    Subscribe to topics of a live graph and write their serialized messages to a BagWriter.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that subscribes; the caller spins it (any executor) and owns it.
    writer : BagWriter
        Where messages go. :meth:`close` closes it.
    topics : iterable of str, optional
        Topics to record; default every topic discovered (``/rosout`` and
        ``/parameter_events`` included, like ``ros2 bag record --all``).
    discovery_period_s : float
        How often the graph is searched for new topics and publishers.
    queue_depth : int
        Subscription history depth. Deep, so that a slow disk or a busy executor does not
        drop reliable messages in the reader's cache.

    Notes
    -----
    A topic is subscribed once it has a publisher, with the QoS adapted to all its publishers
    (see the module docstring); the QoS stored in the bag is the list of the publishers'
    offered profiles at that moment. Topics whose type cannot be imported are skipped with a
    warning (once per topic). The log time of a message is the node clock's time when the
    callback runs (ROS time, so sim time when ``use_sim_time`` is set), as in rosbag2.
    """

    def __init__(self, node, writer, *, topics=None, discovery_period_s=0.2, queue_depth=1000):
        if not float(discovery_period_s) > 0.0:
            raise ValueError(f'discovery_period_s: expected > 0 (got {discovery_period_s!r})')
        if int(queue_depth) != queue_depth or queue_depth < 1:
            raise ValueError(f'queue_depth: expected an integer >= 1 (got {queue_depth!r})')
        self.node = node
        self.writer = writer
        self.topics = None if topics is None else {_absolute(t) for t in topics}
        self.queue_depth = int(queue_depth)
        self._subs = {}
        self._skipped = set()
        self._counts = {}
        self._cond = threading.Condition()
        self._closed = False
        # discover() runs here and from the timer: on a node another thread already spins
        # both at once subscribed a topic twice and recorded each message twice (seen in
        # test_recorder_records_every_topic_by_default: 4 messages of the 2 sent).
        self._discovering = threading.Lock()
        self._timer = node.create_timer(float(discovery_period_s), self.discover)
        self.discover()

    @property
    def message_counts(self):
        """Topic -> number of messages written so far."""
        with self._cond:
            return dict(self._counts)

    @property
    def subscribed(self):
        """Topic -> type of the topics being recorded."""
        return {name: type_name for name, (type_name, _sub) in self._subs.items()}

    def wait_until(self, predicate, timeout_s):
        """
        Block until ``predicate(message_counts)`` is true; return whether it became true.

        Wakes on every recorded message (the recorder's node must be spun by another thread).
        """
        deadline = time.monotonic() + float(timeout_s)
        with self._cond:
            while not predicate(dict(self._counts)):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
        return True

    def discover(self):
        """Subscribe to every selected topic that has a publisher and is not recorded yet."""
        with self._discovering:
            self._discover()

    def _discover(self):
        from rclpy.qos import QoSProfile

        if self._closed:
            return
        for name, types in self.node.get_topic_names_and_types():
            if name in self._subs or name in self._skipped:
                continue
            if self.topics is not None and name not in self.topics:
                continue
            type_name = types[0]
            infos = self.node.get_publishers_info_by_topic(name)
            if not infos:
                continue
            if len(types) > 1:
                _LOG.warning('topic %s has several types %s; recording %s', name, types,
                             type_name)
            cls = message_class(type_name)
            if cls is None:
                _LOG.warning('topic %s: type %s cannot be imported; not recorded', name,
                             type_name)
                self._skipped.add(name)
                continue
            offers = [qos_to_dict(i.qos_profile) for i in infos if i.topic_type == type_name]
            type_hash = next((i.topic_type_hash for i in infos
                              if i.topic_type == type_name and i.topic_type_hash), None)
            try:
                self.writer.add_topic(name, type_name, qos=offers, type_hash=str(type_hash)
                                      if type_hash else None)
            except Exception as exc:  # noqa: BLE001 - e.g. no .msg installed for the type
                _LOG.warning('topic %s: %s; not recorded', name, exc)
                self._skipped.add(name)
                continue
            request = _adapt_request(offers)
            profile = qos_from_dict(request)
            profile = QoSProfile(history=profile.history, depth=self.queue_depth,
                                 reliability=profile.reliability, durability=profile.durability)
            sub = self.node.create_subscription(
                cls, name, self._callback(name), profile, raw=True)
            self._subs[name] = (type_name, sub)
            with self._cond:
                self._counts.setdefault(name, 0)

    def unmatched(self, nodes):
        """
        Return what this recorder has not matched yet of what ``nodes`` publish.

        ``nodes``: fully qualified node names. A node not discovered yet is listed as
        ``'<node> (not discovered)'``; a topic one of them publishes (of those recorded)
        by its name while the recorder has no subscription to it, or one matched to fewer
        publishers than discovery shows (this recorder's own publishers left out). Empty:
        every message these nodes publish from now on is recorded. Decision: discovery
        alone is not enough: a volatile topic's samples go only to readers their writer
        has matched, so the subscription's matched count is what is compared.
        """
        from rclpy.node import NodeNameNonExistentError

        me = (self.node.get_namespace(), self.node.get_name())
        out = set()
        for fqn in nodes:
            ns, _, name = fqn.rpartition('/')
            try:
                topics = self.node.get_publisher_names_and_types_by_node(name, ns or '/')
            except NodeNameNonExistentError:
                out.add(f'{fqn} (not discovered)')
                continue
            for topic, _types in topics:
                if topic in self._skipped or (self.topics is not None
                                              and topic not in self.topics):
                    continue
                entry = self._subs.get(topic)
                want = sum(1 for i in self.node.get_publishers_info_by_topic(topic)
                           if (i.node_namespace, i.node_name) != me)
                if entry is None or entry[1].get_publisher_count() < want:
                    out.add(topic)
        return sorted(out)

    def _callback(self, name):
        clock = self.node.get_clock()

        def on_message(data):
            if self._closed:
                return
            self.writer.write(name, data, clock.now().nanoseconds)
            with self._cond:
                self._counts[name] += 1
                self._cond.notify_all()
        return on_message

    def close(self):
        """Stop recording: destroy the subscriptions and the timer, close the writer."""
        with self._discovering:     # no subscription made after these are destroyed
            if self._closed:
                return
            self._closed = True
            self.node.destroy_timer(self._timer)
            for _type, sub in self._subs.values():
                self.node.destroy_subscription(sub)
        self.writer.close()


class Player:
    """
    Publish a bag's messages with their recorded timing and QoS.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that owns the publishers. Publishing needs no spinning.
    reader : infopath_ros.bag.mcap_io.BagReader
        The bag.
    rate : float
        Playback speed factor (2 = twice as fast).
    loop : bool
        Start over at the end, until :meth:`stop`.
    clock : float or None
        If set, publish ``/clock`` (rosgraph_msgs/Clock) at this rate in Hz with the bag time
        being played, like ``ros2 bag play --clock``.
    topics : iterable of str, optional
        Only these (bag) topics.
    remaps : mapping or iterable of 'from:=to', optional
        Publish bag topic ``from`` on ``to``.
    start_offset_s : float
        Skip the first seconds of the bag (from its first message).
    wait_for_subscribers_s : float
        Before playing, wait up to this long for every publisher to have a subscriber, so the
        first messages are not published before discovery has matched anyone.
    wait_for_acked_s : float
        After playing, wait up to this long for reliable subscribers to acknowledge every
        message (rosbag2's ``--wait-for-all-acked``), so that a process that exits right after
        :meth:`play` does not drop the tail.

    Notes
    -----
    Message ``i`` is published at ``t_start + (t_i - t_first - offset) / rate`` on the
    monotonic clock (absolute schedule: no drift accumulates). Types that cannot be imported
    are skipped with one warning per topic.
    """

    def __init__(self, node, reader, *, rate=1.0, loop=False, clock=None, topics=None,
                 remaps=None, start_offset_s=0.0, wait_for_subscribers_s=0.0,
                 wait_for_acked_s=0.0):
        if not float(rate) > 0.0:
            raise ValueError(f'rate: expected > 0 (got {rate!r})')
        if clock is not None and not float(clock) > 0.0:
            raise ValueError(f'clock: expected a rate > 0 Hz (got {clock!r})')
        if not float(start_offset_s) >= 0.0:
            raise ValueError(f'start_offset_s: expected >= 0 (got {start_offset_s!r})')
        self.node = node
        self.reader = reader
        self.rate = float(rate)
        self.loop = bool(loop)
        self.clock = None if clock is None else float(clock)
        self.topics = None if topics is None else {_absolute(t) for t in topics}
        self.remaps = parse_remaps(remaps)
        self.start_offset_ns = int(round(float(start_offset_s) * _NS))
        self.wait_for_subscribers_s = float(wait_for_subscribers_s)
        self.wait_for_acked_s = float(wait_for_acked_s)
        self.published = 0
        self._stop = threading.Event()
        self._publishers = {}
        self._clock_pub = None
        self._setup()

    def _setup(self):
        infos = self.reader.topics
        for name, info in infos.items():
            if self.topics is not None and name not in self.topics:
                continue
            cls = message_class(info.type)
            if cls is None:
                _LOG.warning('topic %s: type %s cannot be imported; not replayed', name,
                             info.type)
                continue
            qos = qos_from_dict(playback_qos(info.offered_qos_profiles))
            target = self.remaps.get(name, name)
            self._publishers[name] = self.node.create_publisher(cls, target, qos)
        if self.clock is not None:
            from rosgraph_msgs.msg import Clock
            self._clock_pub = self.node.create_publisher(Clock, '/clock', 10)

    @property
    def output_topics(self):
        """Bag topic -> topic it is published on."""
        return {name: self.remaps.get(name, name) for name in self._publishers}

    def stop(self):
        """Ask :meth:`play` to return (from another thread or a callback)."""
        self._stop.set()

    def _wait_for_subscribers(self):
        deadline = time.monotonic() + self.wait_for_subscribers_s
        pubs = list(self._publishers.values())
        while time.monotonic() < deadline and not self._stop.is_set():
            if all(p.get_subscription_count() > 0 for p in pubs):
                return True
            self._stop.wait(0.01)
        return False

    def _publish_clock(self, bag_ns):
        from rosgraph_msgs.msg import Clock

        msg = Clock()
        msg.clock.sec = bag_ns // _NS
        msg.clock.nanosec = bag_ns % _NS
        self._clock_pub.publish(msg)

    def play(self):
        """
        Play the bag (blocking); return the number of messages published.

        Stops at the end of the bag (or, with ``loop``, when :meth:`stop` is called).
        """
        if self.wait_for_subscribers_s > 0:
            self._wait_for_subscribers()
        while not self._stop.is_set():
            origin = None
            start = None
            next_clock = None
            period = None if self.clock is None else 1.0 / self.clock
            played_any = False
            # All topics are iterated so that the offset counts from the bag's first message,
            # whichever topics are selected (rosbag2's --start-offset).
            for msg in self.reader.messages():
                if origin is None:
                    origin = msg.log_time_ns + self.start_offset_ns
                    start = time.monotonic()
                    next_clock = start
                pub = self._publishers.get(msg.topic)
                if pub is None or msg.log_time_ns < origin:
                    continue
                due = start + (msg.log_time_ns - origin) / _NS / self.rate
                while True:
                    now = time.monotonic()
                    if self._clock_pub is not None and next_clock <= now:
                        self._publish_clock(origin + int((now - start) * self.rate * _NS))
                        next_clock += period
                        if next_clock <= now:
                            # After a stall, resume the period instead of bursting.
                            next_clock = now + period
                        continue
                    if now >= due or self._stop.is_set():
                        break
                    wake = due if self._clock_pub is None else min(due, next_clock)
                    self._stop.wait(max(0.0, wake - now))
                if self._stop.is_set():
                    break
                pub.publish(msg.data)
                self.published += 1
                played_any = True
            if self._clock_pub is not None and played_any and not self._stop.is_set():
                self._publish_clock(origin + int((time.monotonic() - start) * self.rate * _NS))
            if not self.loop or not played_any:
                break
        if self.wait_for_acked_s > 0:
            self._wait_for_acked()
        return self.published

    def _wait_for_acked(self):
        from rclpy.duration import Duration

        deadline = time.monotonic() + self.wait_for_acked_s
        for pub in self._publishers.values():
            left = max(0.0, deadline - time.monotonic())
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * _NS))):
                _LOG.warning('topic %s: not every message was acknowledged', pub.topic_name)


def parse_remaps(remaps):
    """
    Return ``{from: to}`` of absolute topic names from a mapping or ``'from:=to'`` strings.

    Raises
    ------
    ValueError
        On an entry that is not ``from:=to`` with two non-empty names.
    """
    if remaps is None:
        return {}
    if isinstance(remaps, dict):
        items = remaps.items()
    else:
        items = []
        for entry in remaps:
            if not isinstance(entry, str) or ':=' not in entry:
                raise ValueError(f"remap: expected 'from:=to' (got {entry!r})")
            items.append(entry.split(':=', 1))
    out = {}
    for src, dst in items:
        if not src or not dst:
            raise ValueError(f"remap: expected 'from:=to' with two names (got {src!r}:={dst!r})")
        out[_absolute(src)] = _absolute(dst)
    return out


def record(directory, *, topics=None, duration_s=None, compression='zstd', max_bytes=None,
           max_duration_s=None, stop_event=None, context=None, node_name='infopath_recorder',
           drain_s=0.0, drain_max_s=3.0, barrier_nodes=(), step0_unix_s=None):
    """
    Record a bag from the live graph until ``duration_s`` passes or ``stop_event`` is set.

    rclpy is initialised in a private context (or ``context`` if given), so this also runs
    inside a process that uses rclpy itself. Returns ``{topic: message count}``.

    ``barrier_nodes`` (fully qualified names): the recorder takes part in the graph's start
    barrier (:class:`StartBarrier`): it says on ``/diagnostics``, as the package's nodes do,
    when it has matched every topic they publish, and the clock starts step 0 only then.
    ``step0_unix_s``: on the system clock nothing waits for it; it then warns, naming
    the topics, if step 0 comes before that.

    ``drain_s`` > 0: after the stop, keep recording until no message has arrived for
    ``drain_s`` seconds (at most ``drain_max_s``). Decision: the launcher stops the graph and
    the recorder at the same moment, so the messages the nodes published just before they
    stopped are still in flight or in the reader's cache; draining writes them too.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from infopath_ros.ros.spin import spin

    own = context is None
    if own:
        context = rclpy.Context()
        rclpy.init(context=context)
    writer = BagWriter(directory, compression=compression, max_bytes=max_bytes,
                       max_duration_s=max_duration_s)
    node = executor = recorder = None
    # Everything after the writer's creation is inside the try: a stop while the node
    # starts (ros.spin.SignalStop in a recorder process) still closes the bag.
    try:
        node = rclpy.create_node(node_name, context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        recorder = Recorder(node, writer, topics=topics)
        if barrier_nodes:
            StartBarrier(node, recorder, barrier_nodes, step0_unix_s=step0_unix_s)
        spin(executor, stop=stop_event, context=context, period_s=0.05,
             timeout_s=0.0 if duration_s is None else max(float(duration_s), 1e-9))
        if drain_s > 0.0:
            _drain(executor, recorder, context, float(drain_s), float(drain_max_s))
    except KeyboardInterrupt:
        pass
    finally:
        if recorder is not None:
            recorder.close()
        else:
            writer.close()
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        if own:
            rclpy.try_shutdown(context=context)
    return recorder.message_counts


def record_process(directory, **kwargs):
    """
    Record as this process's one job: :func:`record` until SIGINT/SIGTERM or its own end.

    The process's shutdown path is every node process's (``ros.spin``): the handler is
    installed first (:func:`~infopath_ros.ros.spin.stop_process_on_signals`), rclpy's own
    handlers stay off, a signal while the recorder starts ends the start-up (the bag is
    closed) and one while it records ends the recording, then the drain (``drain_s``)
    runs and the bag is closed, so its summary and ``metadata.yaml`` are written. Used by
    ``infopath record`` and the recorder process of ``infopath launch --record``
    (``graph.record``). ``kwargs`` are :func:`record`'s, except ``context`` and
    ``stop_event``; returns ``{topic: message count}``.
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from infopath_ros.ros.spin import stop_process_on_signals

    stop_process_on_signals()
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        return record(directory, context=context, **kwargs)
    finally:
        rclpy.try_shutdown(context=context)


class StartBarrier:
    """
    The recorder's part in the clock's start barrier (``nodes.clock_node``).

    Every ``period_s`` it asks ``recorder`` what it has not matched yet of what ``nodes``
    publish (:meth:`Recorder.unmatched`) and publishes a ``/diagnostics`` status (latched,
    named ``infopath: <this node>``) whose ``inputs_matched`` is ``true`` from the first
    time nothing is missing (then once a second: the clock's latched reader keeps one
    status of all the nodes', so a single one can be overwritten before it is taken, as
    a loaded run showed); the clock waits for it with the graph's nodes. Why: a
    volatile topic's first samples go only to the readers matched by then, and a loaded
    run once lost a topic's first steps (the clock started step 0 before the recorder had
    subscribed). Until then it logs what it waits for every ``log_every_s``; and with
    ``step0_unix_s`` (the system clock: nothing waits) it warns once if step 0 came first.
    """

    def __init__(self, node, recorder, nodes, *, step0_unix_s=None, period_s=0.2,
                 log_every_s=10.0):
        from diagnostic_msgs.msg import DiagnosticArray

        from infopath_ros.ros.qos import LATCHED

        self.node, self.recorder, self.nodes = node, recorder, tuple(nodes)
        self.step0 = step0_unix_s
        self.ready = False
        self.t0 = time.monotonic()
        self.logged = self.t0
        self.log_every_s = float(log_every_s)
        self.ticks = 0
        self.repeat = max(1, round(1.0 / float(period_s)))
        self.pub = node.create_publisher(DiagnosticArray, '/diagnostics', LATCHED)
        self.timer = node.create_timer(float(period_s), self.check)

    def check(self):
        """Ask what is missing, publish the status, log (see the class docstring)."""
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        self.ticks += 1
        if self.ready and self.ticks % self.repeat:
            return
        missing = [] if self.ready else self.recorder.unmatched(self.nodes)
        now = time.monotonic()
        if not self.ready and not missing:
            self.ready = True
            _LOG.info('recorder: every topic of the %d nodes matched after %.1f s',
                      len(self.nodes), now - self.t0)
        elif missing and now - self.logged >= self.log_every_s:
            self.logged = now
            _LOG.warning('recorder: after %.0f s still not matched: %s', now - self.t0,
                         _listed(missing))
        if missing and self.step0 is not None and time.time() >= self.step0:
            _LOG.warning('recorder: step 0 came before every topic was matched; the first '
                         'messages of %s may be missing (with simulated time the clock '
                         'waits for the recorder)', _listed(missing))
            self.step0 = None
        st = DiagnosticStatus(
            level=DiagnosticStatus.OK if self.ready else DiagnosticStatus.WARN,
            name=f'infopath: {self.node.get_fully_qualified_name()}',
            message='recording' if self.ready else f'not matched: {_listed(missing)}',
            values=[KeyValue(key='inputs_matched', value='true' if self.ready else 'false')])
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(arr)


def _listed(names, most=8):
    """Return ``names`` joined, at most ``most`` of them and how many more."""
    more = len(names) - most
    return ', '.join(names[:most]) + (f' and {more} more' if more > 0 else '')


def _drain(executor, recorder, context, quiet_s, max_s):
    """Spin until no message arrived for ``quiet_s`` seconds, or ``max_s`` passed."""
    from infopath_ros.ros.spin import spin

    last = [sum(recorder.message_counts.values()), time.monotonic()]

    def quiet():
        total = sum(recorder.message_counts.values())
        if total != last[0]:
            last[:] = [total, time.monotonic()]
        return time.monotonic() - last[1] >= quiet_s
    spin(executor, until=quiet, context=context, timeout_s=max_s, period_s=0.02)


def replay(bag_path, *, rate=1.0, loop=False, clock=None, topics=None, remaps=None,
           start_offset_s=0.0, wait_for_subscribers_s=0.0, wait_for_acked_s=2.0,
           context=None, node_name='infopath_player'):
    """
    Replay a bag into the live graph (blocking); return the number of messages published.

    rclpy is initialised in a private context (or ``context`` if given).
    """
    import rclpy

    from infopath_ros.bag.mcap_io import BagReader

    own = context is None
    if own:
        context = rclpy.Context()
        rclpy.init(context=context)
    node = rclpy.create_node(node_name, context=context)
    try:
        player = Player(node, BagReader(bag_path), rate=rate, loop=loop, clock=clock,
                        topics=topics, remaps=remaps, start_offset_s=start_offset_s,
                        wait_for_subscribers_s=wait_for_subscribers_s,
                        wait_for_acked_s=wait_for_acked_s)
        try:
            return player.play()
        except KeyboardInterrupt:
            return player.published
    finally:
        node.destroy_node()
        if own:
            rclpy.try_shutdown(context=context)
