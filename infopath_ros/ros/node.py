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
The base of the package's nodes: parameters, bad input, waits, checkpoints, diagnostics.

:class:`InfopathNode` holds them; one module because these are one object's duties.

All are on ``rclpy.node.Node``: each needs the node's parameters, clock, publishers or
subscriptions, and the diagnostics report on the others (drops, the step waited for, a
restore).

Parameters. A node lists its parameters as :class:`~infopath_ros.ros.parameters.Param`;
:class:`InfopathNode` declares them, reads them (a ``--params-file`` overrides the
defaults), validates them (a bad value at start is a
:class:`~infopath_ros.core.errors.ConfigError`, which
:func:`~infopath_ros.ros.spin.run_node` logs as fatal and turns into exit code 1), and
refuses runtime changes with a reason (range, read-only, the parameter's own check, the
node's cross-checks).

Bad input. Subscriptions go through :meth:`InfopathNode.subscribe`: the converter of
``infopath_ros.ros.conversions`` runs first; a ``ValueError`` drops the message, counts it
per topic, and logs it at most once per ``log_throttle_s`` per topic. The core never sees
it.

The lock step (``infopath_ros.ros.lockstep``). A node computes step ``k`` once it holds
every input of step ``k``; while it waits it says what for (:meth:`InfopathNode.waiting`),
and the diagnostics turn STALE after ``stale_timeout_s``.

Checkpoints. A node with state that its inputs cannot give back (an estimate, a path, a
position along it) calls :meth:`InfopathNode.enable_checkpoints`: every
``checkpoint_every`` steps it publishes its state (an ``.npz`` of arrays, no pickle) on
``~/checkpoint`` (std_msgs/UInt8MultiArray, latched); the mission keeps the newest of
every such node and serves it back on ``<node>/restore`` (latched). A restarted node
(``infopath launch --respawn``) takes it if it is ahead of where the node is, then
computes the steps since from its inputs' transient-local histories: checkpoints every
20 steps and histories of 100 messages make the recovered node compute what the lost
one would have (the team holds while a lock-step node is missing, so the gap does not
grow; the margin guard sends up to 3 rounds of messages a step, hence 20, not 50:
measured, a soak's robot restored 42 steps back waited for guard verdicts that had
fallen out of their histories). A node reads ``~/restore`` only until the first
checkpoint there that it is not behind, then unsubscribes: from then on every sample on it
is the mission's echo of this node's own checkpoints (a latched reader gets the writer's
newest at once, so a restarted node's first sample is the newest the mission kept, and a
node that was not restarted only ever gets its own). Decision: the node decides, not the
mission, since only the node knows that it was restarted; the mission still publishes
every checkpoint on ``<node>/restore`` (latched), so a later restart finds the newest
there. Before, every checkpointing node took each of its own checkpoints back and
loaded the ``.npz`` to read ``k``; a small cut, below what runs of the whole graph
resolve (docs/graph.md, "Messages nobody needs").

Diagnostics. Every node publishes ``diagnostic_msgs/DiagnosticArray`` on
``/diagnostics`` (the one absolute name, by ROS convention, with ``/clock`` and
``/rosout``) every ``diagnostics_period_s`` of steady time, and once at start-up, which
the ``clock`` node uses as its start barrier.
"""

import io
import json
import math
import time
from types import SimpleNamespace
import zipfile

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Bool, UInt8MultiArray

from . import conversions as cv
from .parameters import COMMON_PARAMS, ROBOT_PARAMS
from .polled import PolledSubscriptions
from .qos import LATCHED
from ..core.errors import ConfigError
from ..core.loops import LOOP_STATS, LoopTally, MESSAGE_COUNTS


OK, WARN, ERROR, STALE = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR,
                          DiagnosticStatus.STALE)

_LEVEL_ORDER = {OK: 0, WARN: 1, ERROR: 2, STALE: 3}


def declare_params(node, specs):
    """
    Declare the parameters ``specs`` (:class:`~infopath_ros.ros.parameters.Param`) on ``node``.

    Returns their values (a ``--params-file`` overrides the defaults), checked: each is
    of its parameter's type, in its range and passes its check, else a
    :class:`~infopath_ros.core.errors.ConfigError` names the parameter (by the node's
    full name) and the value. :class:`InfopathNode` declares its parameters with it, and
    so does the ``sitl_truth`` node, which has no lock step.

    Returns
    -------
    dict
        ``{name: value}``, lists as lists.

    """
    values = {}
    for p in specs:
        try:
            value = node.declare_parameter(p.name, p.default, p.descriptor()).value
        except (InvalidParameterTypeException, InvalidParameterValueException):
            # rclpy refuses a params-file value of the wrong type or outside the declared
            # range; read it back untyped so that the ConfigError names it.
            value = node.declare_parameter(p.name, p.default, ParameterDescriptor(
                dynamic_typing=True)).value
            raise ConfigError(f'{node.get_fully_qualified_name()}.{p.name}', value,
                              p.type_reason(value) or p.validate(value)
                              or 'refused by its descriptor') from None
        # A params file's empty list has no type: rclpy declares the parameter unset.
        reason = ('is unset (an empty list [] in a params file has no type, so it '
                  'leaves the parameter unset)' if value is None else p.validate(value))
        if reason is not None:
            raise ConfigError(f'{node.get_fully_qualified_name()}.{p.name}', value, reason)
        values[p.name] = list(value) if isinstance(value, (list, tuple)) else value
    return values


class InfopathNode(Node):
    """
    Base of the package's nodes (see the module docstring).

    Parameters
    ----------
    name : str
        Default node name.
    params : sequence of Param
        The node's own parameters (the common ones are added).
    robot_scoped : bool
        A per-robot node (adds ``robot`` and ``n_robots``).
    **kwargs
        Passed to ``rclpy.node.Node`` (``namespace``, ``cli_args``,
        ``parameter_overrides``, ...).

    """

    #: The loop this node runs (a key of ``core.loops.LOOPS``; None: none), reported by
    #: :meth:`loop_stats` when it stops.
    LOOP = None

    def __init__(self, name, params, *, robot_scoped=False, **kwargs):
        super().__init__(name, **kwargs)
        specs = list(COMMON_PARAMS) + (list(ROBOT_PARAMS) if robot_scoped else []) + list(params)
        self._specs = {p.name: p for p in specs}
        values = declare_params(self, specs)
        self.cfg = SimpleNamespace(**values)
        reason = self.check_params(values)
        if reason is not None:
            raise ConfigError(self.get_fully_qualified_name(), '', reason)
        self.add_on_set_parameters_callback(self._on_set)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._inputs = []
        self._polled = PolledSubscriptions(self)
        self._was_matched = False
        self._drops = {}
        self._last_log = {}
        self._wait = None
        self._last_stale_log = (None, -math.inf)
        self._notes = {}
        self.finished = rclpy.task.Future()
        self.exit_code = 0
        self.loop = LoopTally()
        self._counted_k = 0
        # On the system clock in a run on simulated time (see stale()): the clock's start.
        self._clock_start = None
        if self.cfg.clock_start_gate:
            self.create_subscription(Bool, self.team_topic('clock_started'),
                                     self._on_clock_started, LATCHED)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', LATCHED)
        self._diag_timer = self.create_timer(self.cfg.diagnostics_period_s,
                                             self.publish_diagnostics, clock=self._steady)
        # Until every input has a matched publisher the status goes out every 0.1 s (the
        # clock's start barrier waits for 'inputs_matched: true' from every node: a lock
        # step input that matches late would find its first steps gone from the
        # publisher's history); from a timer, so the subclass has finished its __init__.
        self._first_diag = self.create_timer(0.1, self._startup_diagnostics,
                                             clock=self._steady)

    def _startup_diagnostics(self):
        self.publish_diagnostics()
        if self._was_matched:
            self._first_diag.cancel()

    # -- parameters -----------------------------------------------------------------------
    def check_params(self, values):
        """Return a reason to refuse a full set of parameter values, or None (override)."""
        return None

    def _on_set(self, parameters):
        new = dict(vars(self.cfg))
        for prm in parameters:
            spec = self._specs.get(prm.name)
            if spec is None:
                continue
            if spec.read_only:
                return SetParametersResult(successful=False,
                                           reason=f'{prm.name} is read-only')
            value = prm.value
            if prm.type_ == ParameterType.PARAMETER_DOUBLE and isinstance(spec.default, float):
                value = float(value)
            reason = spec.validate(value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=f'{prm.name}: {reason}')
            new[prm.name] = list(value) if isinstance(value, (list, tuple)) else value
        reason = self.check_params(new)
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
        self.cfg = SimpleNamespace(**new)
        self.on_params_changed()
        return SetParametersResult(successful=True)

    def on_params_changed(self):
        """React to accepted runtime parameter changes (override)."""

    # -- names ----------------------------------------------------------------------------
    def team_topic(self, name):
        """
        Return the name of a team topic as seen from this node.

        A per-robot node lives in ``<team>/robot<r>``; team topics and the other robots'
        topics live in ``<team>``. ROS 2 has no "parent namespace" syntax, so the name is
        built from this node's own namespace: pushing the whole graph under a namespace
        (``__ns:=/teamA/robot1``) still works.
        """
        ns = self.get_namespace()
        if getattr(self.cfg, 'robot', None) is not None and 'robot' in self._specs:
            parent = ns.rsplit('/', 1)[0]
            return f'{parent}/{name}' if parent else f'/{name}'
        return name

    def step_of(self, msg):
        """Return the lock-step index ``k`` of a message's stamp ``t = epoch_s + k dt``."""
        return cv.step_of_stamp(msg.header.stamp, epoch_s=self.cfg.epoch_s, dt=self.cfg.dt)

    def robot_topic(self, j, name):
        """Return the topic ``name`` of robot ``j`` (1-based) as seen from this node."""
        if 'robot' in self._specs and j == self.cfg.robot:
            return name
        return self.team_topic(f'robot{j}/{name}')

    # -- input ----------------------------------------------------------------------------
    def subscribe(self, msg_type, topic, qos, convert, handler, *, raw=False, polled=False):
        """
        Subscribe with validation: ``handler(msg, value)`` gets ``convert(msg)``.

        A ``ValueError`` from ``convert`` (or from ``handler``) drops the message; it is
        counted in the diagnostics and logged, rate-limited per topic. With ``raw`` the
        message is its serialized bytes (``convert`` decodes them).

        With ``polled`` no callback runs per message: the messages wait in the
        subscription's history (its QoS depth) until the node's own loop calls
        :meth:`take_polled`, which handles them in arrival order
        (:class:`PolledSubscriptions`).

        A ``PointCloud2`` input (every lock-step input but the poses) is taken as bytes
        and read by :class:`~infopath_ros.ros.conversions.PointCloud2Codec`: ``convert`` and
        ``handler`` get a :class:`~infopath_ros.ros.conversions.CloudView` with the
        message's attributes instead of the rclpy message, at a fraction of rclpy's
        deserialisation (where the codec's layout check failed, the message itself).
        """
        decode = None
        if msg_type is PointCloud2 and not raw:
            codec = cv.cloud_codec()
            if codec.ok:
                decode, raw = codec.decode, True

        received = self._counts('received')

        def callback(msg):
            received[topic] = received.get(topic, 0) + 1
            try:
                if decode is not None:
                    msg = decode(msg)
                value = convert(msg)
                handler(msg, value)
            except ValueError as exc:
                self.reject(topic, exc)
        if polled:
            sub = self._polled.create(msg_type, topic, callback, qos, raw=raw)
        else:
            sub = self.create_subscription(msg_type, topic, callback, qos, raw=raw)
        self._inputs.append((topic, sub))
        return sub

    def take_polled(self):
        """Handle every message waiting on the ``polled`` subscriptions; return how many."""
        return self._polled.take()

    def unsubscribe(self, sub):
        """Destroy a subscription of :meth:`subscribe` (no longer an input)."""
        self._inputs = [(t, s) for t, s in self._inputs if s is not sub]
        if not self._polled.destroy(sub):
            self.destroy_subscription(sub)

    def destroy_node(self):
        """Destroy the node and the helper node of its ``polled`` subscriptions."""
        self._polled.close()
        super().destroy_node()

    def unmatched_inputs(self):
        """Return the input topics without any matched publisher yet (resolved names)."""
        return [sub.topic_name for _, sub in self._inputs if sub.get_publisher_count() == 0]

    def reject(self, topic, exc):
        """Count and log (rate-limited) a dropped message."""
        count, _ = self._drops.get(topic, (0, ''))
        self._drops[topic] = (count + 1, str(exc))
        now = time.monotonic()
        if now - self._last_log.get(topic, -math.inf) >= self.cfg.log_throttle_s:
            self._last_log[topic] = now
            self.get_logger().warning(f'dropped a message on {topic}: {exc} '
                                      f'({count + 1} dropped so far)')

    @property
    def drops(self):
        """Dropped messages per topic: ``{topic: (count, last reason)}``."""
        return dict(self._drops)

    # -- the lock step --------------------------------------------------------------------
    def step_time(self, k):
        """Return ``t_k`` [s] on the node clock."""
        return self.cfg.epoch_s + k * self.cfg.dt

    def waiting(self, k, missing):
        """Record that step ``k`` waits for ``missing`` (names); empty clears it."""
        if not missing:
            self._wait = None
            return
        if self._wait is None or self._wait[0] != k:
            self._wait = (k, tuple(missing), time.monotonic())
        else:
            self._wait = (k, tuple(missing), self._wait[2])

    def _on_clock_started(self, msg):
        if msg.data and self._clock_start is None:
            self._clock_start = time.monotonic()

    def stale(self):
        """
        Return ``(k, missing, seconds)`` when the wait exceeds the timeout, else None.

        A wait counts from when it began or, on the system clock, from when step ``k``
        became due (``t_k`` passed) if that is later: a node computes step 0 at start-up
        and then waits for step 1 until ``--startup-s`` has passed. For a node on the
        system clock in a run on simulated time (``clock_start_gate``) it counts from the
        clock's start if that is later:
        before it no step after the first is due, so a wait then is the start barrier
        (the vehicles arming and entering OFFBOARD), not a hold. Such a node does not
        read ``/clock`` (a callback per tick), so ``t_k`` cannot tell it; the clock node
        says once, on ``clock_started`` (latched), that it runs. Decision: this and not a
        warm-up: in the README's main job, step 1's "waits ... s for robot1/progress,
        robot2/progress; holding" of the path controllers, adaptations and the arbiter
        was the time from their step 0 (at start-up) to the clock's start after both
        vehicles engaged: no node was late, the clock had not started (docs/graph.md,
        "Loops and holds").
        """
        if self._wait is None:
            return None
        k, missing, since = self._wait
        mono = time.monotonic()
        if self.cfg.clock_start_gate:
            if self._clock_start is None:
                return None
            since = max(since, self._clock_start)
        elif not self.get_parameter('use_sim_time').value:
            late = self.get_clock().now().nanoseconds * 1e-9 - self.step_time(k)
            if late < 0:
                return None
            since = max(since, mono - late)
        waited = mono - since
        return (k, missing, waited) if waited >= self.cfg.stale_timeout_s else None

    def stale_message(self, k, missing, waited):
        """Return the status and log text of a stale wait (override)."""
        return f'step {k} waits {waited:.1f} s for {", ".join(missing)}; holding'

    # -- the loop's statistics ------------------------------------------------------------
    def count_step(self, k, late=None):
        """
        Count a step of the node's loop (``core.loops``) computed now, once per ``k``.

        ``k`` is the step at whose time ``t_k`` the computation is due: the newest step
        time its inputs depend on (a path controller's move step ``k`` waits for its
        robot's estimate of ``k``, a persistent node's step ``k`` for the paths computed
        in step ``k - 1``). Step 0 is not counted: the planning nodes compute it at start-up from
        the initial state, long before the clock runs. ``late``: whether it was later than
        one period (None: not measured).
        """
        if k >= 1 and k > self._counted_k:
            self._counted_k = k
            self.loop.add(time.monotonic(), late)

    def loop_stats(self):
        """Return the node's loop statistics (``core.loops.loop_report``), or None."""
        if self.LOOP is None:
            return None
        return dict(self.loop.as_dict(), node=self.get_fully_qualified_name(), loop=self.LOOP)

    def log_loop_stats(self):
        """
        Log :meth:`loop_stats` once as ``loop stats: {JSON}`` (``infopath launch`` reads it).

        Also the node's message counts, ``message counts: {JSON}`` (:meth:`message_counts`;
        ``bench/bench_graph.py`` reads them).
        """
        stats = self.loop_stats()
        if stats is not None:
            self.get_logger().info(f'{LOOP_STATS}{json.dumps(stats)}')
        self.get_logger().info(f'{MESSAGE_COUNTS}{json.dumps(self.message_counts())}')

    # -- message counts -------------------------------------------------------------------
    def _counts(self, kind):
        """Return the node's live ``{topic: count}`` of ``kind`` (``received``, ``sent``)."""
        # rclpy's Node.__init__ creates publishers before this class's __init__ runs.
        return self.__dict__.setdefault('_message_counts', {}).setdefault(kind, {})

    def message_counts(self):
        """
        Return the messages this node handled, per topic: ``received`` and ``sent``.

        ``received``: the messages delivered to the callbacks of :meth:`subscribe` (every
        lock-step input, also those dropped as bad); ``sent``: the messages published on
        the publishers of :meth:`create_publisher`. A delivery costs the reader a callback
        and a decode, whether the step needs the message or not (docs/graph.md, "Held
        messages").
        """
        return {'node': self.get_fully_qualified_name(),
                'received': dict(self._counts('received')), 'sent': dict(self._counts('sent'))}

    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        """Create a publisher whose ``publish`` is counted (:meth:`message_counts`)."""
        pub = super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        sent, publish, name = self._counts('sent'), pub.publish, pub.topic_name

        def counted(msg):
            sent[name] = sent.get(name, 0) + 1
            publish(msg)
        pub.publish = counted
        return pub

    def note(self, key, value):
        """Set a key/value shown in the diagnostics."""
        self._notes[key] = value

    # -- checkpoints ----------------------------------------------------------------------
    def enable_checkpoints(self):
        """Publish ``~/checkpoint`` and take ``~/restore`` (call from ``__init__``)."""
        self._ckpt_pub = self.create_publisher(UInt8MultiArray, '~/checkpoint', LATCHED)
        self._restore_sub = self.create_subscription(UInt8MultiArray, '~/restore',
                                                     self._on_restore, LATCHED)
        self.restored_from = None

    def checkpoint_state(self):
        """Return the state to keep: ``{name: array}`` (override; ``k`` is added)."""
        raise NotImplementedError

    def restore_state(self, state):
        """Take back a state of :meth:`checkpoint_state` at step ``state['k']`` (override)."""
        raise NotImplementedError

    def checkpoint(self, k):
        """Publish the state at step ``k`` when ``k`` is a multiple of ``checkpoint_every``."""
        every = self.cfg.checkpoint_every
        if every <= 0 or k % every:
            return
        buf = io.BytesIO()
        np.savez(buf, k=np.int64(k), **self.checkpoint_state())
        self._ckpt_pub.publish(UInt8MultiArray(data=buf.getvalue()))

    def _on_restore(self, msg):
        try:
            with np.load(io.BytesIO(bytes(msg.data)), allow_pickle=False) as z:
                # The mission echoes every checkpoint back: read k alone for those.
                k = int(z['k'])
                if k <= self.k:
                    # Our own newest checkpoint, or one we are past: nothing on this topic
                    # can be ahead of us any more (module docstring, Checkpoints).
                    self._drop_restore()
                    return
                state = {name: z[name] for name in z.files}
        except (ValueError, OSError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            self.reject('~/restore', ValueError(f'restore: not a checkpoint ({exc})'))
            return
        mine = self.checkpoint_state()
        odd = sorted(set(state) - {'k'} ^ set(mine)) + sorted(
            n for n in mine if n in state and np.shape(state[n]) != np.shape(mine[n]))
        if odd:
            # Another configuration's state (other sizes), or not this kind of node's.
            self.reject('~/restore', ValueError(f'restore: not the state of this node (fields '
                                                f'{odd} missing, extra or of other sizes)'))
            return
        self.restore_state(state)
        self.restored_from = k
        self.get_logger().warning(f'restored from the checkpoint of step {k}: computing '
                                  'on from there')
        self.note('restored_from_step', k)

    def _drop_restore(self):
        """Unsubscribe from ``~/restore``: it holds nothing ahead of this node any more."""
        if self._restore_sub is not None:
            self.destroy_subscription(self._restore_sub)
            self._restore_sub = None

    # -- diagnostics ----------------------------------------------------------------------
    def health(self):
        """Return ``(level, message)`` of the node itself (override; default OK)."""
        return OK, 'running'

    def publish_diagnostics(self):
        """Publish this node's status on ``/diagnostics``."""
        level, message = self.health()
        stale = self.stale()
        if stale is not None:
            k, missing, waited = stale
            level, message = STALE, self.stale_message(k, missing, waited)
            self._log_stale(k, message)
        elif self._drops and _LEVEL_ORDER[level] < 1:
            level = WARN
            message = f'{message}; dropped bad messages'
        st = DiagnosticStatus(level=level, name=f'infopath: {self.get_fully_qualified_name()}',
                              message=message,
                              hardware_id=f'robot{self.cfg.robot}' if 'robot' in self._specs
                              else 'team')
        unmatched = self.unmatched_inputs()
        self._was_matched = self._was_matched or not unmatched
        values = [KeyValue(key='inputs_matched', value='true' if self._was_matched else 'false')]
        if self.get_parameter('use_sim_time').value:
            # The stamp is then simulated time (the clock node resumes a run from it).
            values.append(KeyValue(key='sim_time', value='true'))
        if unmatched:
            values.append(KeyValue(key='unmatched_inputs', value=', '.join(unmatched)))
        values += [KeyValue(key=k, value=str(v)) for k, v in self._notes.items()]
        if self._wait is not None:
            values.append(KeyValue(key='waiting_for', value=', '.join(self._wait[1])))
            values.append(KeyValue(key='waiting_step', value=str(self._wait[0])))
            values.append(KeyValue(key='waiting_s',
                                   value=f'{time.monotonic() - self._wait[2]:.1f}'))
        for topic, (count, reason) in sorted(self._drops.items()):
            values.append(KeyValue(key=f'dropped[{topic}]', value=f'{count}: {reason}'))
        st.values = values
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self._diag_pub.publish(arr)

    def _log_stale(self, k, message):
        # Also in the log, not only on /diagnostics: a stalled lock step must be readable
        # from the launcher's output alone (CI keeps nothing else). Once when a step goes
        # stale, then every 30 s while it stays so; not while the clock has not yet
        # passed the step (the start barrier holds every node at step 0 by design).
        if self.get_clock().now().nanoseconds * 1e-9 <= self.step_time(k):
            return
        now = time.monotonic()
        last_k, last_t = self._last_stale_log
        if k != last_k or now - last_t >= 30.0:
            self._last_stale_log = (k, now)
            self.get_logger().warning(message)

    def on_shutdown(self):
        """Run once when the process stops the node, before it is destroyed (override)."""

    def finish(self, code=0):
        """End the node's ``main()`` with exit code ``code`` (the mission's end)."""
        self.exit_code = code
        if not self.finished.done():
            self.finished.set_result(code)
