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
``infopath view [BAG]``: serve a live graph, or a bag, to Foxglove / Lichtblick (foxglove-sdk).

A WebSocket server of the Foxglove SDK (subprotocol ``foxglove.sdk.v1``) on
``ws://127.0.0.1:8765`` by default; another interface only with ``--host``.

* **Live graph** (no BAG): :class:`GraphView` finds the graph's topics (the recorder's
  discovery, :class:`infopath_ros.bag.ros_io.Recorder`, on its own node) and advertises one
  channel per topic: message encoding ``cdr``, schema encoding ``ros2msg``, the schema text
  built by :func:`infopath_ros.bag.mcap_io.message_definition` (the one the bag writer stores). It
  subscribes with ``raw=True`` and forwards the CDR bytes as received, stamped with the
  receive time; on simulated time (``/clock`` published, or ``--time sim``) with the newest
  ``/clock`` time instead, and the server then advertises the Time capability and broadcasts
  that time. The last message of every transient-local topic is sent again to each client
  that subscribes later, as a late ROS subscriber would get it. The connection graph (which
  node publishes, subscribes to or serves what) is published while a client asks for it.
* **Bag**: :class:`BagView` serves a bag directory or ``.mcap`` file with playback control
  (the SDK's PlaybackControl capability: play, pause, seek, speed, a time range), starting
  at ``--rate`` when the first client subscribes (``--paused``: when the client says play);
  ``--loop`` starts over at the end. Messages go out as stored, with their log times.

rclpy and foxglove are imported inside the functions and classes only, so importing this
module (as ``infopath --help`` does) is cheap.
"""

import argparse
import logging
import math
import signal
import sys
import threading
import time

from infopath_ros.bag.mcap_io import BagReader, message_definition
# _adapt_request: the recorder's QoS rule, used here too rather than written twice.
from infopath_ros.bag.ros_io import _adapt_request, Recorder
from infopath_ros.core.errors import InfopathError
from infopath_ros.graph.process import Process

_LOG = logging.getLogger(__name__)

#: The WebSocket subprotocol the SDK's server speaks (it refuses ``foxglove.websocket.v1``).
SUBPROTOCOL = 'foxglove.sdk.v1'
DEFAULT_PORT = 8765
DEFAULT_HOST = '127.0.0.1'
_LOOPBACK = ('127.0.0.1', 'localhost', '::1')
_NS = 1_000_000_000
#: Time updates to clients at most this often [Hz] (the SDK's own player example uses 60).
_TIME_RATE_HZ = 30.0
_MIN_SPEED = 0.01


class ViewError(InfopathError):
    """The view cannot start (no bag, a port in use, an address that cannot be bound)."""


def _start_server(*, name, host, port, context, listener, capabilities,
                  playback_time_range=None):
    import foxglove

    try:
        return foxglove.start_server(name=name, host=host, port=int(port), context=context,
                                     capabilities=capabilities, server_listener=listener,
                                     playback_time_range=playback_time_range)
    except RuntimeError as exc:
        raise ViewError(f'cannot serve on {host}:{port}: {exc}') from exc


def _all_latched(offers):
    """Whether the recorder would subscribe transient-local to these offers (its rule)."""
    return bool(offers) and _adapt_request(offers)['durability'] == 'transient_local'


# ---------------------------------------------------------------------------------------------
# Channels
# ---------------------------------------------------------------------------------------------

class ChannelSet:
    """
    Foxglove channels of ROS topics: raw CDR in, the same bytes out.

    It has the writer interface :class:`infopath_ros.bag.ros_io.Recorder` writes to
    (``add_topic``, ``write``, ``close``), so the recorder's discovery and subscriptions feed
    it unchanged.

    Parameters
    ----------
    context : foxglove.Context
        The SDK context the channels and the server share (one per view, so that several
        views in one process stay apart).

    Notes
    -----
    The newest message of each latched (transient-local) topic is kept and sent again, to
    that client only, when a client subscribes to the topic's channel
    (:meth:`replay_latched`).
    """

    def __init__(self, context):
        self.context = context
        self._lock = threading.Lock()
        self._by_topic = {}
        self._topic_of = {}
        self._latched = set()
        self._last = {}

    @property
    def topics(self):
        """Topic -> (type, channel id) of every channel."""
        with self._lock:
            return {t: (ty, ch.id()) for t, (ty, ch) in self._by_topic.items()}

    @property
    def latched(self):
        """Topics kept for late subscribers (transient-local ones)."""
        with self._lock:
            return set(self._latched)

    def add_topic(self, name, type_name, *, qos=None, msgdef=None, type_hash=None,
                  latched=None):
        """
        Advertise a channel for a topic (the ``BagWriter.add_topic`` signature).

        Parameters
        ----------
        name : str
            Topic name.
        type_name : str
            ``pkg/msg/Type``; the schema name.
        qos : list of dict, optional
            The publishers' offered QoS mappings (rosbag2 form); all transient-local makes
            the topic latched.
        msgdef : str, optional
            The ros2msg schema text; default :func:`infopath_ros.bag.mcap_io.message_definition`.
        type_hash : str, optional
            ``RIHS01_...``, kept in the channel metadata.
        latched : bool, optional
            Overrides what ``qos`` says.

        Raises
        ------
        infopath_ros.bag.mcap_io.BagError
            If ``msgdef`` is not given and the type's ``.msg`` files are not installed.
        """
        from foxglove import Channel, Schema

        text = msgdef if msgdef is not None else message_definition(type_name)
        metadata = {'topic_type_hash': type_hash} if type_hash else None
        with self._lock:
            if name in self._by_topic:
                return
        # Outside the lock: advertising takes the SDK's locks, and the SDK's threads take
        # this lock (replay_latched). One thread adds topics (the recorder's discovery).
        channel = Channel(name, message_encoding='cdr', context=self.context,
                          schema=Schema(name=type_name, encoding='ros2msg',
                                        data=text.encode('utf-8')),
                          metadata=metadata)
        with self._lock:
            self._by_topic[name] = (type_name, channel)
            self._topic_of[channel.id()] = name
            if latched if latched is not None else _all_latched(qos or []):
                self._latched.add(name)

    def write(self, topic, data, log_time_ns):
        """Send one message's CDR bytes to every subscribed client."""
        data = bytes(data)
        with self._lock:
            entry = self._by_topic.get(topic)
            if entry is None:
                return
            if topic in self._latched:
                self._last[topic] = (data, int(log_time_ns))
        # Outside the lock: the SDK calls replay_latched from its own threads.
        entry[1].log(data, log_time=int(log_time_ns))

    def replay_latched(self, channel_id, sink_id):
        """Send the kept message of a latched channel to one client (its sink)."""
        with self._lock:
            topic = self._topic_of.get(channel_id)
            last = self._last.get(topic)
            channel = self._by_topic[topic][1] if last is not None else None
        if channel is not None:
            channel.log(last[0], log_time=last[1], sink_id=sink_id)

    def forget_latched(self):
        """Drop the kept latched messages (after a seek they belong to another time)."""
        with self._lock:
            self._last.clear()

    def close(self):
        """Unadvertise every channel."""
        with self._lock:
            channels = [ch for _type, ch in self._by_topic.values()]
            self._by_topic.clear()
            self._topic_of.clear()
            self._last.clear()
        for ch in channels:
            ch.close()


def _listener_class():
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        """Forward the server's callbacks to the view that owns it."""

        def __init__(self, view):
            self.view = view

        def on_subscribe(self, client, channel):
            self.view.channels.replay_latched(channel.id, client.id)
            self.view.on_client_subscribed()

        def on_connection_graph_subscribe(self):
            self.view.graph_wanted.set()

        def on_connection_graph_unsubscribe(self):
            self.view.graph_wanted.clear()

        def on_playback_control_request(self, request):
            return self.view.on_playback_control(request)

    return Listener


# ---------------------------------------------------------------------------------------------
# Live graph
# ---------------------------------------------------------------------------------------------

class _LiveChannels(ChannelSet):
    """A :class:`ChannelSet` that stamps messages with ``/clock`` time on simulated time."""

    def __init__(self, context, *, sim_time, on_clock):
        from rclpy.serialization import deserialize_message
        from rosgraph_msgs.msg import Clock

        super().__init__(context)
        self.sim_time = bool(sim_time)
        self.on_clock = on_clock
        self.sim_now_ns = 0
        self._decode_clock = lambda data: deserialize_message(data, Clock).clock

    def write(self, topic, data, log_time_ns):
        if self.sim_time:
            if topic == '/clock':
                stamp = self._decode_clock(bytes(data))
                self.sim_now_ns = stamp.sec * _NS + stamp.nanosec
                self.on_clock(self.sim_now_ns)
            log_time_ns = self.sim_now_ns
        super().write(topic, data, log_time_ns)


def connection_graph(node):
    """
    Return ``{'published', 'subscribed', 'services'}``: name -> sorted node names.

    Every node of the graph ``node`` sees but ``node`` itself, by its fully qualified name
    (what Foxglove's connection graph and ``bench/graph_picture.py`` show).
    """
    me = node.get_fully_qualified_name()
    out = {'published': {}, 'subscribed': {}, 'services': {}}
    for name, ns in node.get_node_names_and_namespaces():
        fqn = (ns.rstrip('/') + '/' + name) if ns else '/' + name
        if fqn == me:
            continue
        for key, query in (('published', node.get_publisher_names_and_types_by_node),
                           ('subscribed', node.get_subscriber_names_and_types_by_node),
                           ('services', node.get_service_names_and_types_by_node)):
            try:
                entries = query(name, ns)
            except Exception:  # noqa: BLE001 - the node left between the two queries
                continue
            for topic, _types in entries:
                out[key].setdefault(topic, set()).add(fqn)
    return {k: {t: sorted(ids) for t, ids in v.items()} for k, v in out.items()}


def graph_uses_sim_time(node, wait_s=2.0):
    """
    Return whether ``/clock`` has a publisher within ``wait_s`` seconds.

    Reads the node's graph cache, which DDS discovery fills without spinning.
    """
    deadline = time.monotonic() + float(wait_s)
    while True:
        if node.count_publishers('/clock') > 0:
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.05)


class _Served:
    """What both views share: the server and its channels (``server``, ``channels``)."""

    @property
    def port(self):
        """The TCP port the server listens on."""
        return self.server.port

    @property
    def topics(self):
        """Topic -> type of every served topic."""
        return {t: ty for t, (ty, _id) in self.channels.topics.items()}


class GraphView(_Served):
    """
    Serve the live graph that ``node`` sees to Foxglove clients.

    Parameters
    ----------
    node : rclpy.node.Node
        The view's node; the caller spins it (any executor) and owns it.
    host : str
        Interface to listen on; loopback unless asked.
    port : int
        TCP port; 0 picks a free one (see :attr:`port`).
    sim_time : bool
        Stamp messages with the newest ``/clock`` time and broadcast it (Time capability).
    topics : iterable of str, optional
        Only these topics (``/clock`` is added on simulated time); default every topic.
    discovery_period_s : float
        How often the graph is searched for new topics, and the connection graph refreshed.
    queue_depth : int
        History depth of the subscriptions (a viewer keeps up or drops, never queues long).
    name : str
        Server name the clients show.

    Notes
    -----
    Topics are subscribed as they get a publisher, with the QoS the recorder would request,
    and stay advertised after their publishers are gone.
    """

    def __init__(self, node, *, host=DEFAULT_HOST, port=DEFAULT_PORT, sim_time=False,
                 topics=None, discovery_period_s=0.5, queue_depth=10, name='infopath view'):
        import foxglove
        from foxglove.websocket import Capability

        self.node = node
        self.sim_time = bool(sim_time)
        self.graph_wanted = threading.Event()
        self._last_time_ns = None
        self._last_time_sent = 0.0
        self._graph = None
        self.channels = _LiveChannels(foxglove.Context(), sim_time=self.sim_time,
                                      on_clock=self._on_clock)
        capabilities = [Capability.ConnectionGraph]
        if self.sim_time:
            capabilities.append(Capability.Time)
        self.server = _start_server(name=name, host=host, port=port,
                                    context=self.channels.context,
                                    listener=_listener_class()(self),
                                    capabilities=capabilities)
        if topics is not None and self.sim_time:
            topics = list(topics) + ['/clock']
        try:
            self.recorder = Recorder(node, self.channels, topics=topics,
                                     discovery_period_s=discovery_period_s,
                                     queue_depth=queue_depth)
        except Exception:
            self.server.stop()
            raise
        self._graph_timer = node.create_timer(float(discovery_period_s), self._graph_tick)

    def on_client_subscribed(self):
        """Nothing to start: live data flows all the time."""

    def on_playback_control(self, request):
        """Not a player: no playback state."""
        return None

    def _on_clock(self, now_ns):
        # Throttled: /clock may tick at 1 kHz; a viewer's timeline needs far less.
        t = time.monotonic()
        if self._last_time_ns is not None and now_ns >= self._last_time_ns \
                and t - self._last_time_sent < 1.0 / _TIME_RATE_HZ:
            return
        self._last_time_ns, self._last_time_sent = now_ns, t
        self.server.broadcast_time(now_ns)

    def connection_graph(self):
        """Return the graph's :func:`connection_graph`, the view's own node left out."""
        return connection_graph(self.node)

    def _graph_tick(self):
        if not self.graph_wanted.is_set():
            self._graph = None
            return
        from foxglove import ConnectionGraph

        graph = self.connection_graph()
        if graph == self._graph:
            return
        cg = ConnectionGraph()
        for topic, ids in graph['published'].items():
            cg.set_published_topic(topic, ids)
        for topic, ids in graph['subscribed'].items():
            cg.set_subscribed_topic(topic, ids)
        for service, ids in graph['services'].items():
            cg.set_advertised_service(service, ids)
        self.server.publish_connection_graph(cg)
        self._graph = graph

    def close(self):
        """Stop: destroy the subscriptions and timers, unadvertise, stop the server."""
        self.node.destroy_timer(self._graph_timer)
        self.recorder.close()
        self.server.stop()


# ---------------------------------------------------------------------------------------------
# Bag
# ---------------------------------------------------------------------------------------------

def bag_time_range(reader):
    """
    Return ``(first, last)`` log time [ns] of a bag's messages.

    From ``metadata.yaml`` (``starting_time`` and ``duration``) when there is one, else from a
    pass over the messages.

    Raises
    ------
    ViewError
        If the bag holds no message.
    """
    meta = reader.metadata
    if meta is not None and meta.get('message_count'):
        start = int(meta['starting_time']['nanoseconds_since_epoch'])
        return start, start + int(meta['duration']['nanoseconds'])
    first = last = None
    for m in reader.messages():
        first = m.log_time_ns if first is None else first
        last = m.log_time_ns
    if first is None:
        raise ViewError(f'{reader.path}: the bag holds no message')
    return first, last


class BagView(_Served):
    """
    Serve a bag to Foxglove clients with playback control (play, pause, seek, speed).

    Parameters
    ----------
    bag : str or Path
        Bag directory or ``.mcap`` file.
    host, port, name
        As for :class:`GraphView`.
    rate : float
        Initial playback speed (clients change it).
    loop : bool
        At the end, start over from the beginning instead of ending.
    paused : bool
        Wait for a client's play; default: play as soon as a client subscribes to a channel.
    topics : iterable of str, optional
        Only these topics.

    Notes
    -----
    Message ``i`` goes out when the playback clock reaches its log time; the playback clock
    runs at ``speed`` x the monotonic clock from the last play, seek or speed change. A seek
    reads the bag from its start up to the target (the reader has no time index) and then
    sends, before the first message at the target, the newest earlier message of every
    transient-local topic, so that state published once (paths, zones) is there after a seek.
    """

    def __init__(self, bag, *, host=DEFAULT_HOST, port=DEFAULT_PORT, rate=1.0, loop=False,
                 paused=False, topics=None, name=None):
        import foxglove
        from foxglove.websocket import Capability, PlaybackStatus

        if not (float(rate) > 0.0 and math.isfinite(float(rate))):
            raise ValueError(f'rate: expected a finite number > 0 (got {rate!r})')
        self._status_enum = PlaybackStatus
        try:
            self.reader = BagReader(bag)
            infos = self.reader.topics
            definitions = self.reader.definitions
        except InfopathError as exc:
            raise ViewError(str(exc)) from exc
        self.topic_filter = None if topics is None else {
            t if t.startswith('/') else '/' + t for t in topics}
        self.start_ns, self.end_ns = bag_time_range(self.reader)
        self.loop = bool(loop)
        self.autoplay = not paused
        self.graph_wanted = threading.Event()
        self.channels = ChannelSet(foxglove.Context())
        for topic, info in sorted(infos.items()):
            if self.topic_filter is not None and topic not in self.topic_filter:
                continue
            msgdef = definitions.get(info.type)
            try:
                self.channels.add_topic(topic, info.type, msgdef=msgdef,
                                        qos=info.offered_qos_profiles,
                                        type_hash=info.type_description_hash or None)
            except InfopathError as exc:
                _LOG.warning('topic %s: %s; not served', topic, exc)
        self._cond = threading.Condition()
        self._status = PlaybackStatus.Paused
        self._speed = float(rate)
        self._position = self.start_ns
        self._anchor = (time.monotonic(), self.start_ns)
        self._iter = None
        self._pending = None
        self._controlled = False
        self._subscribed = threading.Event()
        self._stop = False
        self.sent = 0
        try:
            self.server = _start_server(
                name=name or f'infopath view {self.reader.path.name}', host=host, port=port,
                context=self.channels.context, listener=_listener_class()(self),
                capabilities=[Capability.Time, Capability.PlaybackControl],
                playback_time_range=(self.start_ns, self.end_ns))
        except ViewError:
            self.channels.close()
            raise
        self._thread = threading.Thread(target=self._run, name='infopath-view-player',
                                        daemon=True)
        self._thread.start()

    @property
    def status(self):
        """Playback state now: a ``foxglove.websocket.PlaybackStatus``."""
        with self._cond:
            return self._status

    # -- control (the SDK's threads) ------------------------------------------------------

    def _bag_now(self):
        wall, bag_ns = self._anchor
        return bag_ns + int((time.monotonic() - wall) * self._speed * _NS)

    def _reanchor(self):
        self._anchor = (time.monotonic(), self._position)

    def _state(self, *, did_seek=False, request_id=None):
        from foxglove.websocket import PlaybackState

        return PlaybackState(status=self._status, current_time=int(self._position),
                             playback_speed=float(self._speed), did_seek=did_seek,
                             request_id=request_id)

    def _seek(self, target_ns):
        self._position = min(max(int(target_ns), self.start_ns), self.end_ns)
        self._iter = None
        self._pending = None
        if self._status == self._status_enum.Ended:
            self._status = self._status_enum.Paused
        self._reanchor()

    def _play(self):
        if self._status == self._status_enum.Ended:
            self._seek(self.start_ns)
        self._status = self._status_enum.Playing
        self._reanchor()

    def on_client_subscribed(self):
        """
        Note a subscription: the player starts at the first, unless paused or controlled.

        Only an event is set here: this runs on the server's thread, which must not wait for
        the player's lock while the player logs.
        """
        self._subscribed.set()

    def on_playback_control(self, request):
        """Apply a client's play / pause / seek / speed request; return the new state."""
        from foxglove.websocket import PlaybackCommand

        with self._cond:
            self._controlled = True
            if self._status == self._status_enum.Playing:
                self._position = min(max(self._position, self._bag_now_capped()), self.end_ns)
            did_seek = request.seek_time is not None
            if did_seek:
                self._seek(request.seek_time)
            speed = float(request.playback_speed)
            self._speed = speed if math.isfinite(speed) and speed >= _MIN_SPEED else _MIN_SPEED
            self._reanchor()
            if request.playback_command == PlaybackCommand.Play:
                self._play()
            elif request.playback_command == PlaybackCommand.Pause:
                self._status = self._status_enum.Paused
            self._cond.notify_all()
            return self._state(did_seek=did_seek, request_id=request.request_id)

    def _bag_now_capped(self):
        """Playback-clock time, not past the next message still to be sent."""
        now = self._bag_now()
        if self._pending is not None:
            now = min(now, self._pending.log_time_ns)
        return now

    # -- the player thread ----------------------------------------------------------------

    def _open_at(self, target_ns):
        """Start reading at ``target_ns``; send the latched state from before it."""
        self.channels.forget_latched()
        self._iter = self.reader.messages(self.topic_filter)
        before = {}
        latched = self.channels.latched
        for m in self._iter:
            if m.log_time_ns >= target_ns:
                self._pending = m
                break
            if m.topic in latched:
                before[m.topic] = m
        else:
            self._pending = None
        for m in sorted(before.values(), key=lambda m: m.log_time_ns):
            self.channels.write(m.topic, m.data, m.log_time_ns)

    def _next(self):
        if self._pending is not None:
            m, self._pending = self._pending, None
            return m
        return next(self._iter, None)

    def _run(self):
        playing = self._status_enum.Playing
        last_time_sent = 0.0
        with self._cond:
            while not self._stop:
                if self._status != playing:
                    if self.autoplay and not self._controlled and self._subscribed.is_set() \
                            and self._status == self._status_enum.Paused:
                        self._play()
                        self.server.broadcast_playback_state(self._state())
                        continue
                    self._cond.wait(0.05)
                    continue
                if self._iter is None:
                    self._open_at(self._position)
                m = self._next()
                if m is None:
                    self._at_end()
                    continue
                wait = (m.log_time_ns - self._bag_now()) / self._speed / _NS
                if wait > 0:
                    self._pending = m
                    t = time.monotonic()
                    if t - last_time_sent >= 1.0 / _TIME_RATE_HZ:
                        self._position = max(self._position, self._bag_now_capped())
                        self.server.broadcast_time(int(self._position))
                        last_time_sent = t
                    self._cond.wait(min(wait, 1.0 / _TIME_RATE_HZ))
                    continue
                self._position = max(self._position, m.log_time_ns)
                self.channels.write(m.topic, m.data, m.log_time_ns)
                self.sent += 1
                t = time.monotonic()
                if t - last_time_sent >= 1.0 / _TIME_RATE_HZ:
                    self.server.broadcast_time(int(self._position))
                    last_time_sent = t

    def _at_end(self):
        self._position = self.end_ns
        self.server.broadcast_time(int(self._position))
        if self.loop:
            self._seek(self.start_ns)
            self.server.broadcast_playback_state(self._state(did_seek=True))
        else:
            self._status = self._status_enum.Ended
            self._iter = None
            self.server.broadcast_playback_state(self._state())

    def close(self):
        """Stop playing, unadvertise, stop the server."""
        with self._cond:
            self._stop = True
            self._cond.notify_all()
        self._thread.join(timeout=5.0)
        self.channels.close()
        self.server.stop()


# ---------------------------------------------------------------------------------------------
# Command line and launcher hook
# ---------------------------------------------------------------------------------------------

def _port(text):
    value = int(text)
    if not 0 <= value <= 65535:
        raise ValueError(text)
    return value


def _positive_float(text):
    value = float(text)
    if not (value > 0.0 and math.isfinite(value)):
        raise ValueError(text)
    return value


def _nonnegative_float(text):
    value = float(text)
    if not (value >= 0.0 and math.isfinite(value)):
        raise ValueError(text)
    return value


def add_arguments(parser):
    """Add the arguments of ``infopath view [BAG] ...`` to an argparse parser."""
    parser.add_argument('bag', nargs='?', default=None,
                        help='bag directory or .mcap file to serve with playback controls '
                             '(default: the live graph)')
    parser.add_argument('--port', type=_port, default=DEFAULT_PORT,
                        help=f'WebSocket port (default {DEFAULT_PORT}; 0: any free port)')
    parser.add_argument('--host', default=DEFAULT_HOST,
                        help=f'interface to listen on (default {DEFAULT_HOST}, this machine '
                             'only; 0.0.0.0 serves every interface, without authentication)')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC', default=None,
                        help='serve only these topics')
    live = parser.add_argument_group('live graph')
    live.add_argument('--time', choices=('auto', 'sim', 'system'), default='auto',
                      help="message times: 'sim' the newest /clock (and the server "
                           "broadcasts it), 'system' the receive time, 'auto' (default) "
                           'sim if /clock has a publisher within --wait seconds')
    live.add_argument('--wait', type=_nonnegative_float, default=2.0, metavar='S',
                      help='--time auto: seconds to wait for a /clock publisher (default 2)')
    bag = parser.add_argument_group('bag')
    bag.add_argument('--rate', type=_positive_float, default=1.0, metavar='R',
                     help='initial playback speed (default 1; the client can change it)')
    bag.add_argument('--loop', action='store_true', help='start over at the end')
    bag.add_argument('--paused', action='store_true',
                     help="wait for the client's play (default: play once a client "
                          'subscribes)')
    return parser


def _announce(host, port, what):
    shown = f'[{host}]' if ':' in host else host
    print(f'infopath view: {what} on ws://{shown}:{port} (subprotocol {SUBPROTOCOL}); '
          'Ctrl-C stops', flush=True)
    if host not in _LOOPBACK:
        print(f'infopath view: listening on {host}: reachable from other machines, without '
              'authentication', file=sys.stderr, flush=True)


def _stop_on_signals(stop):
    """Make SIGINT and SIGTERM set ``stop`` (from the main thread only); return the old."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}


def run(args, *, stop=None):
    """Run ``infopath view``; return the exit code (0 after Ctrl-C or SIGTERM)."""
    stop = stop or threading.Event()
    old = _stop_on_signals(stop)
    try:
        if args.bag is not None:
            return _run_bag(args, stop)
        return _run_graph(args, stop)
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _run_bag(args, stop):
    view = BagView(args.bag, host=args.host, port=args.port, rate=args.rate, loop=args.loop,
                   paused=args.paused, topics=args.topics)
    try:
        _announce(args.host, view.port, f'{args.bag} ({len(view.topics)} topics, '
                  f'{(view.end_ns - view.start_ns) / _NS:.1f} s)')
        while not stop.wait(0.2):
            pass
    finally:
        view.close()
    return 0


def _run_graph(args, stop):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from ..ros.spin import spin

    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('infopath_view', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    view = None
    try:
        sim = args.time == 'sim' or (args.time == 'auto'
                                     and graph_uses_sim_time(node, args.wait))
        view = GraphView(node, host=args.host, port=args.port, sim_time=sim,
                         topics=args.topics)
        _announce(args.host, view.port, 'the live graph'
                  + (' (simulated time from /clock)' if sim else ''))
        spin(executor, stop=stop, context=context)
    finally:
        if view is not None:
            view.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return 0


def launch_view_hook(args, specs, run_dir):
    """
    Return the view process of ``infopath launch ... --view [PORT]`` (launcher hook).

    The contract of ``infopath_ros.graph.launch.HOOKS``: called as ``hook(args, specs, run_dir)``
    before the graph starts; the processes returned start with the graph and stop with it.
    The view is ``python -m infopath_ros.graph.view --port PORT --host HOST --time sim|system``:
    simulated time exactly when the launch has ``--sim-time``.
    """
    argv = [sys.executable, '-m', 'infopath_ros.graph.view', '--port', str(args.view),
            '--host', args.view_host,
            '--time', 'sim' if args.sim_time is not None else 'system']
    return [Process('view', argv)]


def main(argv=None):
    """Run ``infopath view`` standalone (``python -m infopath_ros.graph.view``)."""
    parser = argparse.ArgumentParser(prog='infopath view', description=__doc__.split('\n')[1])
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except (InfopathError, ValueError) as exc:
        print(f'infopath view: error: {exc}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    logging.basicConfig(level=logging.INFO, format='%(levelname)s %(message)s')
    raise SystemExit(main())
