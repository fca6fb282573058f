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
The executor, the one spin loop, SIGINT/SIGTERM, and the life of a node process.

Every place of the package that spins rclpy does it with :func:`spin`: one node
(:func:`run_node`), a node group (``nodes.group``, through :func:`run_process`),
``sitl_truth``, the recorder (``bag.ros_io``), ``infopath view`` and ``infopath launch
--compose``. One module because these are one concern, how a process runs its nodes and
how it stops; none of it is a node's business.

Signals. rclpy's own handlers are off (``SignalHandlerOptions.NO``); SIGINT and SIGTERM
are handled here, the same way for both. While :func:`spin` runs, a signal only ends the
loop: the Python handler runs in the main thread as soon as ``spin_once`` returns (it
waits at most ``period_s``, 0.1 s) or a callback runs, so the loop ends within
``period_s`` of the signal, also while the node waits for a lock-step input. Then the
nodes are destroyed, rclpy is shut down and the exit code is 0. While a process is still
starting (:func:`stop_process_on_signals`: importing its modules, ``rclpy.init``) the
handler raises :class:`SignalStop` instead, which unwinds the start-up through its
``finally`` clauses and, being a ``SystemExit(0)``, ends the process with code 0 and no
traceback; only a node's ``__init__`` runs whole, and the process stops right after it
(:func:`run_process`).

Why a stopped node took more than 10 s before (measured, issue #21). The handler only
appended to a list that the loop read, and it was installed after the start-up: a signal
while a group process imported and built its nodes (1 to 3 s a node here at a load of 4,
far more on a loaded machine) was read only once every node was built; and a SIGINT that
arrived before the handler was installed was lost for good in a process started from a
non-interactive shell's background job (``cmd &`` starts it with SIGINT ignored, which the
process inherits), so that node never stopped; a SIGTERM then killed it (exit -15). The
start-up now runs under the handler: :func:`run_process` installs it before
``rclpy.init``, and ``infopath_ros.nodes`` already while Python imports the package of a
``python -m infopath_ros.nodes.<x>`` target, before the node module's own imports
(``ros.signals``). Left outside: the interpreter's own start (0.1 to 0.5 s here) and, for
a console script (``ros2 run``), the import of its node module; a signal there gets the
disposition the process inherited.

The exit. After a clean stop the process still took 0.3 to 1.3 s to end, measured under
load (2 cores, load 4 to 22): the interpreter's teardown of the ~60 000 objects of numpy,
scipy, rclpy and the core, not ROS (``rclpy.try_shutdown`` deletes the DDS participant and
its shared-memory files in a few ms). :func:`run_process` therefore freezes the objects
left (``gc.freeze``) once rclpy is shut down: the exit, ``atexit`` handlers and stream
flushes unchanged, skips collecting them, and the process ends 0.05 to 0.15 s after its
last line.

Before the nodes are destroyed, their reliable publishers wait (at most
:data:`ACK_WAIT_S` in all, :func:`wait_until_acked`) until every reader has acknowledged
what they published: a reader's DDS layer that has not received a sample yet loses it
with its writer. Why: the team holds at the mission's final step and the launcher then
stops every process at once, so the final steps were published just before the stop;
a recorder starved on a loaded machine would lose them from the bag.
"""

import contextlib
import gc
import os
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from .signals import _SIGNALS, SignalStop, stop_process_on_signals
from ..core.errors import ConfigError

__all__ = ['ACK_WAIT_S', 'DONE', 'make_executor', 'run_node', 'run_process', 'SHUTDOWN',
           'SIGNAL', 'SignalStop', 'spin', 'stop_process_on_signals', 'STOPPED', 'TIMEOUT',
           'wait_until_acked']

#: The longest a stopping process waits for its readers' acknowledgements [s].
ACK_WAIT_S = 0.5


#: Why :func:`spin` returned.
SIGNAL, STOPPED, DONE, SHUTDOWN, TIMEOUT = 'signal', 'stopped', 'done', 'shutdown', 'timeout'


@contextlib.contextmanager
def _signals_while_spinning():
    installed = _SIGNALS.install()
    _SIGNALS.starting = False       # from here on a signal only ends the loop
    try:
        yield _SIGNALS
    finally:
        if installed:
            _SIGNALS.restore()


def make_executor():
    """
    Return the executor of a node process: rclpy's ``EventsExecutor`` when available.

    Measured on the ch. 7 graph: the single-threaded executor rebuilds its wait set on
    every spin, which with a dozen subscriptions per node was the largest share of the
    CPU per control step; the events executor dispatches each message directly. Both
    run the callbacks one at a time in this thread, so nothing else changes.
    ``INFOPATH_EXECUTOR=single`` selects the single-threaded one.
    """
    if os.environ.get('INFOPATH_EXECUTOR', 'events') != 'single':
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor()
        except ImportError:
            pass
    return SingleThreadedExecutor()


def spin(executor, *, until=None, stop=None, timeout_s=0.0, context=None, period_s=0.1):
    """
    Spin ``executor`` until a stop; return why (the one spin loop of the package).

    The loop ends on SIGINT or SIGTERM (:data:`SIGNAL`; the handler is installed for the
    loop's duration unless :func:`stop_process_on_signals` installed it, and only from the
    main thread), ``stop`` set (a ``threading.Event``, :data:`STOPPED`), ``until()`` true
    (:data:`DONE`), the context shut down (:data:`SHUTDOWN`) or ``timeout_s`` > 0 passed
    (:data:`TIMEOUT`); each is checked at least every ``period_s``. Only signals received
    during this call count: a process that drains after a signal-requested stop spins again.

    Parameters
    ----------
    executor : rclpy executor
        With its nodes added.
    until : callable, optional
        ``until() -> bool``, checked after every ``spin_once``.
    stop : threading.Event, optional
    timeout_s : float
    context : rclpy.Context, optional
        The executor's context (default: rclpy's default context).
    period_s : float
        The longest ``spin_once`` wait [s].

    Returns
    -------
    str
        One of :data:`SIGNAL`, :data:`STOPPED`, :data:`DONE`, :data:`SHUTDOWN`,
        :data:`TIMEOUT`.

    """
    context = context or rclpy.get_default_context()
    t_end = time.monotonic() + timeout_s if timeout_s > 0 else None
    with _signals_while_spinning() as signals:
        seen = signals.count
        try:
            while True:
                if signals.count != seen:
                    return SIGNAL
                if stop is not None and stop.is_set():
                    return STOPPED
                if until is not None and until():
                    return DONE
                if not context.ok():
                    return SHUTDOWN
                wait = period_s
                if t_end is not None:
                    wait = t_end - time.monotonic()
                    if wait <= 0.0:
                        return TIMEOUT
                    wait = min(wait, period_s)
                executor.spin_once(timeout_sec=wait)
        except ExternalShutdownException:
            return SHUTDOWN


def wait_until_acked(nodes, timeout_s=ACK_WAIT_S):
    """
    Wait until every reader has acknowledged what ``nodes`` published, at most ``timeout_s``.

    Only reliable publishers wait (best-effort ones return at once); a reader that
    stopped without unmatching (SIGKILL) costs the rest of the budget. Returns whether
    everything was acknowledged.
    """
    from rclpy.duration import Duration

    end = time.monotonic() + float(timeout_s)
    for node in nodes:
        for pub in list(node.publishers):
            left = end - time.monotonic()
            try:
                if left <= 0 or not pub.wait_for_all_acked(Duration(seconds=left)):
                    return False
            except Exception:  # noqa: BLE001 - a context already shut down: nothing to wait for
                return False
    return True


def run_process(nodes_to_build, *, args=None, name='infopath'):
    """
    Run the nodes of this process until a signal, a node's ``finish()`` or a shutdown.

    SIGINT/SIGTERM are handled from before ``rclpy.init`` (:func:`stop_process_on_signals`),
    so a signal during the start-up ends it too. The nodes are built one by one, each from
    ``(get_class, kwargs)``: ``get_class()`` may import the node's module (a signal there
    ends the start-up at once), then ``cls(**kwargs)`` runs whole (a node cut off inside its
    ``__init__`` could not run its ``on_shutdown``: the mission's summary), and a signal
    that came meanwhile stops the process before the next one. Each node logs ``started``
    once all are built (whoever started the process, a test, a supervisor, can tell a node
    that spins from one still importing), and all spin on one executor
    (:func:`make_executor`). Then each node's ``on_shutdown`` runs and it logs its loop's
    statistics (``InfopathNode.log_loop_stats``), the nodes are destroyed
    and rclpy is shut down, whatever ended the run.

    Parameters
    ----------
    nodes_to_build : sequence of (callable, dict)
        ``get_class() -> type`` (an :class:`~infopath_ros.ros.node.InfopathNode`) and its
        keyword arguments.
    args : list of str, optional
        ``rclpy.init`` arguments (default: the process's command line).
    name : str
        Logger name of the start-up errors.

    Returns
    -------
    int
        The process exit code: 0 after a signal; the ``exit_code`` of the node that
        finished; 1 for a bad parameter (a :class:`~infopath_ros.core.errors.ConfigError`,
        logged as fatal) or a ``--params-file`` that rcl cannot parse.

    """
    stop_process_on_signals()
    nodes = []
    executor = None
    try:
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except RuntimeError as exc:
            # rcl refuses an unparsable --params-file (or bad --ros-args) before any node.
            rclpy.logging.get_logger(name).fatal(f'cannot start: {exc}')
            return 1
        seen = _SIGNALS.count
        for get_class, kwargs in nodes_to_build:
            cls = get_class()
            _SIGNALS.starting = False
            nodes.append(cls(**kwargs))
            if _SIGNALS.count != seen:
                return 0
            _SIGNALS.starting = True
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        for node in nodes:
            node.get_logger().info('started')
        spin(executor, until=lambda: any(n.finished.done() for n in nodes))
        return next((n.exit_code for n in nodes if n.finished.done()), 0)
    except ConfigError as exc:
        rclpy.logging.get_logger(name).fatal(f'bad parameter: {exc}')
        return 1
    except SignalStop:
        return 0
    finally:
        _SIGNALS.starting = False       # a signal now must not break the clean-up
        for node in nodes:
            node.on_shutdown()
            node.log_loop_stats()
        if executor is not None:
            executor.shutdown(timeout_sec=0.5)
        wait_until_acked(nodes)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        # The process ends next: spare the interpreter collecting what is left (module
        # docstring, "The exit").
        gc.freeze()


def run_node(cls, args=None):
    """
    Run one node of class ``cls`` in this process (:func:`run_process`); return the exit code.

    ``args``: the ``rclpy.init`` arguments (default: the process's command line).
    """
    return run_process([(lambda: cls, {})], args=args, name=cls.__name__)
