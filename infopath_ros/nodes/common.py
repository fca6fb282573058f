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
Share parameters, bad-input handling, diagnostics, the lock step and main() among nodes.

Parameters. A node lists its parameters as :class:`Param` (default, description, range,
read-only or tunable, an optional check). :class:`InfopathNode` declares them with a
``ParameterDescriptor`` carrying the description and a ``FloatingPointRange`` /
``IntegerRange``, reads them (a ``--params-file`` overrides the defaults), validates them
(a bad value at start is a :class:`~infopath_ros.core.errors.ConfigError`, which
:func:`run_node` logs as fatal and turns into exit code 1), and refuses runtime changes
with a reason (range, read-only, the parameter's own check, the node's cross-checks).

Bad input. Subscriptions go through :meth:`InfopathNode.subscribe`: the converter of
``infopath_ros.ros.conversions`` runs first; a ``ValueError`` drops the message, counts it
per topic, and logs it at most once per ``log_throttle_s`` per topic. The core never sees
it.

The lock step. The nodes reproduce the in-process simulator's discrete-time engine
(``infopath_ros.core.engine.Team.step``) exactly, with every robot's computations in its
own nodes: every per-step message is stamped with the step time ``t_k = epoch + k dt``
(``conversions.stamp_of_step``), and a node computes step ``k`` once it holds every input
of step ``k`` (:class:`StepStore`). The order of one step is the engine's:

1. ``follower`` publishes the robot's state ``progress``/``setpoint``/``vehicle/pose`` of
   step ``k``; ``mocap`` relays the pose, ``environment`` measures ``phi`` there;
2. ``path_controller`` (all paths ``k``, own estimate ``k``, everyone's progress ``k``
   for the phase) publishes ``adaptation_b`` of step ``k`` and the path of ``k + 1``;
3. ``adaptation`` (measurement, poses, neighbours' estimates, ``b`` of step ``k``)
   publishes the estimate of ``k + 1``;
4. ``follower`` moves along the path of ``k + 1`` once the clock reaches ``t_{k+1}``.

The result therefore does not depend on timing, only on the inputs; the clock only
paces the followers. An input that does not arrive holds the step: the node reports
what it waits for in its diagnostics (level STALE after ``stale_timeout_s``) and keeps
its last output (the follower keeps the robot where it is).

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
fallen out of their histories).

Diagnostics. Every node publishes ``diagnostic_msgs/DiagnosticArray`` on
``/diagnostics`` (the one absolute name, by ROS convention, with ``/clock`` and
``/rosout``) every ``diagnostics_period_s`` of steady time, and once at start-up, which
the ``clock`` node uses as its start barrier.
"""

from dataclasses import dataclass
import io
import math
import time
from types import SimpleNamespace
import zipfile

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter as RosParameter
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import UInt8MultiArray

from ..core.errors import ConfigError
from ..ros import conversions as cv
from ..ros.qos import LATCHED


OK, WARN, ERROR, STALE = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR,
                          DiagnosticStatus.STALE)

_LEVEL_ORDER = {OK: 0, WARN: 1, ERROR: 2, STALE: 3}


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
        """Hand every waiting message to its subscription's callback; return how many."""
        n = 0
        for sub in self.subs:
            while True:
                with sub.handle:
                    got = sub.handle.take_message(sub.msg_type, sub.raw)
                if got is None:
                    break
                sub.callback(got[0])
                n += 1
        return n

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


@dataclass(frozen=True)
class Param:
    """
    One declared parameter.

    Attributes
    ----------
    name : str
    default : bool, int, float, str or list
        Its type is the parameter's type (floats must be given as floats).
    description : str
        Shown by ``ros2 param describe``; say the unit.
    lo, hi : float or int, optional
        Inclusive range (``FloatingPointRange`` / ``IntegerRange``).
    read_only : bool
        Structural parameters (sizes, the scenario) cannot change at runtime.
    check : callable, optional
        ``check(value) -> str or None``: a reason to refuse the value, or None.
    lo_open : bool
        Refuse ``value == lo`` too (a ROS range is inclusive; the check adds this).

    """

    name: str
    default: object
    description: str
    lo: object = None
    hi: object = None
    read_only: bool = True
    check: object = None
    lo_open: bool = False

    def descriptor(self):
        """Return the ``ParameterDescriptor`` (description, range, read-only)."""
        d = ParameterDescriptor(description=self.description, read_only=self.read_only)
        extra = []
        if self.lo is not None or self.hi is not None:
            excl = ' (lower end excluded)' if self.lo_open else ''
            extra.append(f'range [{self.lo}, {self.hi}]{excl}')
        if isinstance(self.default, bool):
            pass
        elif isinstance(self.default, int) and (self.lo is not None or self.hi is not None):
            d.integer_range = [IntegerRange(
                from_value=int(self.lo if self.lo is not None else -2 ** 62),
                to_value=int(self.hi if self.hi is not None else 2 ** 62), step=1)]
        elif isinstance(self.default, float) and (self.lo is not None or self.hi is not None):
            d.floating_point_range = [FloatingPointRange(
                from_value=float(self.lo if self.lo is not None else -math.inf),
                to_value=float(self.hi if self.hi is not None else math.inf), step=0.0)]
        if extra:
            d.additional_constraints = '; '.join(extra)
        return d

    def type_reason(self, value):
        """Return why ``value`` is not of the parameter's ROS type, or None."""
        want = RosParameter.Type.from_parameter_value(self.default)
        got = RosParameter.Type.from_parameter_value(value)
        if got == want:
            return None
        doubles = (RosParameter.Type.DOUBLE, RosParameter.Type.DOUBLE_ARRAY)
        hint = ' (write 5.0, not 5)' if want in doubles else ''
        return f'must be of type {want.name.lower()}, got {got.name.lower()}{hint}'

    def validate(self, value):
        """Return a reason to refuse ``value``, or None (the range is checked here too)."""
        if isinstance(value, (list, tuple)) and isinstance(self.default, (list, tuple)):
            vals = list(value)
            if any(isinstance(v, float) and not math.isfinite(v) for v in vals):
                return 'entries must be finite'
        elif isinstance(value, float) and not math.isfinite(value):
            return 'must be finite'
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if self.lo is not None and (value < self.lo or (self.lo_open and value == self.lo)):
                return f'must be {">" if self.lo_open else ">="} {self.lo}'
            if self.hi is not None and value > self.hi:
                return f'must be <= {self.hi}'
        if self.check is not None:
            return self.check(value)
        return None


#: Parameters every node has.
COMMON_PARAMS = (
    Param('dt', 0.01, 'Lock-step period [s] (the scenario dt)', lo=1e-4, hi=1.0),
    # builtin_interfaces/Time.sec is an int32: no stamp after 2^31 s (January 2038).
    Param('epoch_s', 0.0, 'Time of step 0 [s] on the node clock: 0 with simulated time, '
          'a wall-clock time otherwise', lo=0.0, hi=2.1e9),
    Param('stale_timeout_s', 2.0, 'Inputs missing for this long [steady s] are reported '
          'STALE in the diagnostics', lo=0.01, hi=3600.0, read_only=False),
    Param('log_throttle_s', 5.0, 'At most one log line per this many seconds per topic '
          'for dropped messages', lo=0.0, hi=3600.0, read_only=False),
    Param('diagnostics_period_s', 1.0, 'Period of /diagnostics [steady s]', lo=0.05,
          hi=60.0),
)

#: Parameters of the nodes that checkpoint their state (module docstring).
CHECKPOINT_PARAMS = (
    Param('checkpoint_every', 20, 'Publish the state on ~/checkpoint every this many '
          'steps (0: never); times the 3 margin-guard rounds a step, keep it below the '
          '100 messages of the input histories', lo=0, hi=99),
)

#: Parameters every per-robot node has.
ROBOT_PARAMS = (
    Param('robot', 1, 'This robot (1-based; the namespace is robot<r>)', lo=1, hi=200),
    Param('n_robots', 1, 'Robots in the team', lo=1, hi=200),
)


def floats(n=None, *, what='values', lo=None, even=False):
    """Return a check for a float-array parameter: length, finiteness, lower bound."""
    def check(value):
        v = list(value)
        if n is not None and len(v) != n:
            return f'{what}: expected {n} entries, got {len(v)}'
        if even and len(v) % 2:
            return f'{what}: expected x, y pairs (an even number of entries), got {len(v)}'
        if lo is not None and any(x < lo for x in v):
            return f'{what}: entries must be >= {lo}'
        return None
    return check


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

    def __init__(self, name, params, *, robot_scoped=False, **kwargs):
        super().__init__(name, **kwargs)
        specs = list(COMMON_PARAMS) + (list(ROBOT_PARAMS) if robot_scoped else []) + list(params)
        self._specs = {p.name: p for p in specs}
        values = {}
        for p in specs:
            try:
                value = self.declare_parameter(p.name, p.default, p.descriptor()).value
            except (InvalidParameterTypeException, InvalidParameterValueException):
                # rclpy refuses a params-file value of the wrong type or outside the declared
                # range; read it back untyped so that the ConfigError names it.
                value = self.declare_parameter(p.name, p.default, ParameterDescriptor(
                    dynamic_typing=True)).value
                raise ConfigError(f'{self.get_fully_qualified_name()}.{p.name}', value,
                                  p.type_reason(value) or p.validate(value)
                                  or 'refused by its descriptor') from None
            # A params file's empty list has no type: rclpy declares the parameter unset.
            reason = ('is unset (an empty list [] in a params file has no type, so it '
                      'leaves the parameter unset)' if value is None else p.validate(value))
            if reason is not None:
                raise ConfigError(f'{self.get_fully_qualified_name()}.{p.name}', value, reason)
            values[p.name] = list(value) if isinstance(value, (list, tuple)) else value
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

        def callback(msg):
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
        """Return the input topics without any matched publisher yet."""
        return [t for t, sub in self._inputs if sub.get_publisher_count() == 0]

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

    def stale(self):
        """Return ``(k, missing, seconds)`` when the wait exceeds the timeout, else None."""
        if self._wait is None:
            return None
        k, missing, since = self._wait
        waited = time.monotonic() - since
        return (k, missing, waited) if waited >= self.cfg.stale_timeout_s else None

    def note(self, key, value):
        """Set a key/value shown in the diagnostics."""
        self._notes[key] = value

    # -- checkpoints ----------------------------------------------------------------------
    def enable_checkpoints(self):
        """Publish ``~/checkpoint`` and take ``~/restore`` (call from ``__init__``)."""
        self._ckpt_pub = self.create_publisher(UInt8MultiArray, '~/checkpoint', LATCHED)
        self.create_subscription(UInt8MultiArray, '~/restore', self._on_restore, LATCHED)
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
                    return          # our own newest checkpoint, or one we are past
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
            level, message = STALE, (f'step {k} waits {waited:.1f} s for '
                                     f'{", ".join(missing)}; holding')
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


def positive_speeds(speeds, field='speed_profile.speed'):
    """Return ``speeds`` if every one is > 0 (a lock-step input), else raise ValueError."""
    if np.any(speeds <= 0):
        raise ValueError(f'{field}: speeds must be > 0, got {np.min(speeds)}')
    return speeds


def basis_values(msg, centres, name, field):
    """
    Read field ``name`` of a cloud at the basis centres (``estimate``, ``adaptation_b``).

    Refuses a cloud of another size or at other points (a different basis
    configuration), and a negative estimate (``a_hat``), naming ``field``.
    """
    d = cv.cloud_from_msg(msg, fields=('x', 'y', name), n=len(centres), field=field)
    if not (np.allclose(d['x'], centres[:, 0], atol=1e-9)
            and np.allclose(d['y'], centres[:, 1], atol=1e-9)):
        raise ValueError(f"{field}.x/y: the points are not this basis's centres "
                         '(a different basis configuration)')
    if name == 'a_hat' and np.any(d[name] < 0):
        raise ValueError(f'{field}.a_hat: estimates must be >= 0')
    return d[name]


class StepStore:
    """
    Inputs of the lock step, by name and step.

    ``put(name, k, value)`` keeps a value; ``missing(k, names)`` lists the names still
    missing for step ``k``; ``prune(k)`` forgets steps before ``k``, ``discard(name,
    k)`` one value found bad when it was used. A repeated
    ``(name, k)`` keeps the first value (publishers re-send, never revise, a step).
    """

    def __init__(self):
        self._d = {}

    def put(self, name, k, value):
        """Store ``value`` of ``name`` at step ``k`` (first one wins)."""
        self._d.setdefault(name, {}).setdefault(int(k), value)

    def get(self, name, k, default=None):
        """Return the value of ``name`` at step ``k``."""
        return self._d.get(name, {}).get(int(k), default)

    def missing(self, k, names):
        """Return the names without a value at step ``k``."""
        return [n for n in names if int(k) not in self._d.get(n, {})]

    def steps(self, name):
        """Return the steps held of ``name`` (a live view, not a copy)."""
        return self._d.get(name, {}).keys()

    def latest(self, name):
        """Return ``(k, value)`` of the newest step of ``name``, or None."""
        d = self._d.get(name)
        if not d:
            return None
        k = max(d)
        return k, d[k]

    def discard(self, name, k):
        """Forget the value of ``name`` at step ``k`` (one found bad on use)."""
        self._d.get(name, {}).pop(int(k), None)

    def prune(self, k):
        """Forget everything before step ``k``."""
        for d in self._d.values():
            for j in [j for j in d if j < k]:
                del d[j]


class PathSizes:
    """
    Every robot's number of waypoints, fixed by the first path of it a node accepts.

    No parameter gives another robot's path size, so a team node checks a robot's
    per-waypoint messages (move requests, proposals) against the size of that robot's
    first path. A message that comes before any path of its robot is held and checked
    when the path comes: at most ``limit`` per robot, the newest (a restarted node gets
    a whole 100-step history of them at once, and the newest is the one still wanted),
    so beyond the limit the oldest held one is refused.

    Parameters
    ----------
    node : InfopathNode
        Counts refusals (:meth:`InfopathNode.reject`).
    what : str
        The held messages' topic name under the robot (``'move_request'``).
    handle : callable
        ``handle(j, (k, value))``: take a message of the right size.
    count : callable
        ``count(value) -> int``: its number of waypoints.
    limit : int
        Messages held per robot before its first path.
    known : dict, optional
        Sizes known from the start (the node's own robot).

    """

    def __init__(self, node, what, handle, count, *, limit=128, known=None):
        self.node, self.what, self.handle, self.count = node, what, handle, count
        self.limit = int(limit)
        self.n = dict(known or {})
        self.early = {}

    def get(self, j):
        """Return robot ``j``'s size, or None before its first path."""
        return self.n.get(j)

    def path(self, j, size):
        """Note robot ``j``'s path of ``size`` waypoints; release what waited for it."""
        if j in self.n:
            return
        self.n[j] = int(size)
        topic = self.node.robot_topic(j, self.what)
        for k, value in self.early.pop(j, []):
            try:
                got = self.count(value)
                if got != self.n[j]:
                    raise ValueError(f'robot{j}/{self.what}: expected {self.n[j]} points, '
                                     f'got {got}')
                self.handle(j, (k, value))
            except ValueError as exc:     # counted on the message's topic, not the path's
                self.node.reject(topic, exc)

    def put(self, j, value):
        """Take robot ``j``'s message ``(k, value)`` now, or hold it until its path."""
        if j in self.n:
            self.handle(j, value)
            return
        held = self.early.setdefault(j, [])
        held.append(value)
        if len(held) > self.limit:
            k, _ = held.pop(0)
            raise ValueError(f'robot{j}/{self.what}: no path of robot {j} yet to check its '
                             f'size against; {self.limit} newer ones held, the one of step '
                             f'{k} dropped')


class PoseHistory:
    """
    Recent poses of one robot, for the lock step.

    :meth:`at` returns the pose whose stamp is closest to ``t`` once a pose stamped at or
    after ``t`` has arrived (so nothing closer can still come, with in-order delivery);
    without loss and with the mocap at the control rate this is the pose of that very
    step. A lost sample is replaced by its nearest neighbour in time.
    """

    def __init__(self, keep=256):
        self._t = []
        self._p = []
        self._keep = keep

    def add(self, t, position):
        """Add a pose ``position`` (array) stamped ``t`` [s]; out-of-order ones are dropped."""
        if self._t and t <= self._t[-1]:
            return False
        self._t.append(float(t))
        self._p.append(np.asarray(position, dtype=float))
        if len(self._t) > self._keep:
            del self._t[:-self._keep]
            del self._p[:-self._keep]
        return True

    def at(self, t, *, tol=1e-9):
        """Return the pose for time ``t`` or None if it cannot be decided yet."""
        if not self._t or self._t[-1] < t - tol:
            return None
        ts = np.asarray(self._t)
        i = int(np.argmin(np.abs(ts - t)))
        return self._p[i]

    def latest(self):
        """Return ``(t, position)`` of the newest pose, or None."""
        return (self._t[-1], self._p[-1]) if self._t else None


def make_executor():
    """
    Return the executor of a node process: rclpy's ``EventsExecutor`` when available.

    Measured on the ch. 7 graph: the single-threaded executor rebuilds its wait set on
    every spin, which with a dozen subscriptions per node was the largest share of the
    CPU per control step; the events executor dispatches each message directly. Both
    run the callbacks one at a time in this thread, so nothing else changes.
    ``INFOPATH_EXECUTOR=single`` selects the single-threaded one.
    """
    import os

    if os.environ.get('INFOPATH_EXECUTOR', 'events') != 'single':
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor()
        except ImportError:
            pass
    return SingleThreadedExecutor()


def run_node(cls, args=None):
    """
    Run one node of class ``cls`` until SIGINT/SIGTERM, an external shutdown or ``finish()``.

    The Jazzy idiom, with the signals handled here instead of by rclpy: SIGINT and SIGTERM
    end the spin loop (within 0.1 s), then the node is destroyed and the context shut
    down, so a stopped node exits 0 instead of dying inside a ``take``. A
    :class:`~infopath_ros.core.errors.ConfigError` while building the node (a bad
    parameter) is logged as fatal and gives exit code 1, and so does a ``--params-file``
    that rcl cannot parse.

    Returns
    -------
    int
        The process exit code.

    """
    import signal

    from rclpy.signals import SignalHandlerOptions

    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RuntimeError as exc:
        # rcl refuses an unparsable --params-file (or bad --ros-args) before any node.
        rclpy.logging.get_logger(cls.__name__).fatal(f'cannot start: {exc}')
        return 1
    stop = []

    def on_signal(signum, frame):
        stop.append(signum)

    old = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    code = 0
    try:
        node = cls()
        # One line when the parameters are accepted: whoever started the process (a test,
        # a supervisor) can tell a node that is up from one still importing.
        node.get_logger().info('started')
        executor = make_executor()
        executor.add_node(node)
        while not stop and not node.finished.done() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        code = node.exit_code
    except ConfigError as exc:
        rclpy.logging.get_logger(cls.__name__).fatal(f'bad parameter: {exc}')
        code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        if node is not None:
            node.on_shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
    return code
