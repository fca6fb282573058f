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
The lock step: the inputs a node holds by step, and the checks of lock-step inputs.

The nodes reproduce the in-process simulator's discrete-time engine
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
what it waits for in its diagnostics (``InfopathNode.waiting``, level STALE after
``stale_timeout_s``) and keeps its last output (the follower keeps the robot where it is).

Held messages (the multi-rate schedule, ``phases.shaping_every``,
``persistent.profile_every``): a message whose content changes only on its rate's steps
(``waypoints``, ``speed_profile``, ``margin_gradient``, ``adaptation_b``) is published only
when it changes, with a column ``hold``: the number of steps after its own that it holds
for, as far as its publisher knows the schedule (0 otherwise). A reader files it under
every step from its stamp to ``k + hold`` (:meth:`StepStore.put_held`) and so never
waits for a message that is not coming: by the schedule the last one is the current
one. At rate 1 every message holds for its own step only, as before (docs/graph.md,
"Held messages").

This module holds what the nodes share of that bookkeeping, none of which needs a node:
the store of inputs by step, the reading of a held message's ``hold``, the path sizes a
team node checks per-waypoint messages against, the pose history, and two checks of
lock-step inputs that ``conversions`` cannot make alone (positive speeds, a cloud at
this basis's centres).
"""

import numpy as np

from . import conversions as cv


#: The most steps past its own one a held message may hold for (its ``hold``): a bound on
#: what a reader files from one message (1000, the largest rate, times 100).
MAX_HOLD = 100000


def held_fields(msg, fields):
    """Return ``fields`` and, if the cloud has it, ``'hold'`` (a held message's column)."""
    names = {f.name for f in msg.fields}
    return tuple(fields) + (('hold',) if 'hold' in names else ())


def held_until(d, k, field):
    """
    Return the last step a held cloud ``d`` (columns read) of step ``k`` holds for.

    ``k + hold``: the ``hold`` column is the number of steps after its own that the
    message holds for, one whole number from 0 to :data:`MAX_HOLD` in every row (a
    ValueError names ``field`` and the value otherwise); a cloud without it holds for its
    own step only. The column is removed from ``d``.
    """
    h = d.pop('hold', None)
    if h is None:
        return int(k)
    if len(h) == 0:
        raise ValueError(f'{field}.hold: an empty cloud holds for no step')
    if np.any(h != h[0]) or h[0] != np.floor(h[0]) or not 0 <= h[0] <= MAX_HOLD:
        raise ValueError(f'{field}.hold: expected one whole number of steps from 0 to '
                         f'{MAX_HOLD} in every row, got {h[0]!r}'
                         + (' and others' if np.any(h != h[0]) else ''))
    return int(k) + int(h[0])


def read_held(msg, k, fields, *, n=None, field):
    """Read columns ``fields`` of a held cloud of step ``k``; return ``(columns, until)``."""
    d = cv.cloud_from_msg(msg, fields=held_fields(msg, fields), n=n, field=field)
    return d, held_until(d, k, field)


def held_waypoints(msg, k, *, n=None, field='waypoints'):
    """Read a held ``waypoints`` cloud of step ``k``: ``(path (n, 2), until)``."""
    d, until = read_held(msg, k, ('x', 'y'), n=n, field=field)
    if len(d['x']) < 3:
        raise ValueError(f'{field}: a closed path needs >= 3 waypoints, got {len(d["x"])}')
    return np.column_stack([d['x'], d['y']]), until


def positive_speeds(speeds, field='speed_profile.speed'):
    """Return ``speeds`` if every one is > 0 (a lock-step input), else raise ValueError."""
    if np.any(speeds <= 0):
        raise ValueError(f'{field}: speeds must be > 0, got {np.min(speeds)}')
    return speeds


def basis_values(msg, centres, name, field, *, k=None):
    """
    Read field ``name`` of a cloud at the basis centres (``estimate``, ``adaptation_b``).

    Refuses a cloud of another size or at other points (a different basis
    configuration), and a negative estimate (``a_hat``), naming ``field``. With ``k`` (the
    message's step) it is a held message: returns ``(values, until)`` (:func:`held_until`).
    """
    fields = ('x', 'y', name)
    d = cv.cloud_from_msg(msg, fields=fields if k is None else held_fields(msg, fields),
                          n=len(centres), field=field)
    until = None if k is None else held_until(d, k, field)
    if not (np.allclose(d['x'], centres[:, 0], atol=1e-9)
            and np.allclose(d['y'], centres[:, 1], atol=1e-9)):
        raise ValueError(f"{field}.x/y: the points are not this basis's centres "
                         '(a different basis configuration)')
    if name == 'a_hat' and np.any(d[name] < 0):
        raise ValueError(f'{field}.a_hat: estimates must be >= 0')
    return d[name] if k is None else (d[name], until)


class StepStore:
    """
    Inputs of the lock step, by name and step.

    ``put(name, k, value)`` keeps a value, ``put_held(name, k, value, until)`` one that
    holds for the steps ``k..until`` (a held message, module docstring); ``missing(k,
    names)`` lists the names still missing for step ``k``; ``prune(k)`` forgets steps
    before ``k``, ``discard(name, k)`` one value found bad when it was used. A repeated
    ``(name, k)`` keeps the first value (publishers re-send, never revise, a step).
    """

    def __init__(self):
        self._d = {}
        self._low = None        # every step before it is forgotten (prune)

    def put(self, name, k, value):
        """Store ``value`` of ``name`` at step ``k`` (first one wins; none before a prune)."""
        if self._low is None or k >= self._low:
            self._d.setdefault(name, {}).setdefault(int(k), value)

    def put_held(self, name, k, value, until):
        """Store ``value`` of ``name`` at every step from ``k`` to ``until`` (a held message)."""
        d = self._d.setdefault(name, {})
        first = int(k) if self._low is None else max(int(k), self._low)
        for j in range(first, int(until) + 1):
            d.setdefault(j, value)

    def get(self, name, k, default=None):
        """Return the value of ``name`` at step ``k``."""
        return self._d.get(name, {}).get(int(k), default)

    def covers(self, k, name):
        """
        Tell whether a value of ``name`` is held for step ``k``.

        The rule of the planning copies (``estimate/planning``, ``progress/planning``): a
        writer sends one on a step that no held message it has from that planner
        (``adaptation_b``, ``waypoints``) covers yet, since only then may the planner
        read it on that step.
        """
        return int(k) in self._d.get(name, {})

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
        """
        Forget everything before step ``k`` (and take nothing for those steps again).

        After the first prune it walks only the steps since the last one: held messages
        fill a store ahead (hundreds of steps while learning), and a scan of every key
        at every step would cost each node that much a step.
        """
        k = int(k)
        if self._low is None:
            for d in self._d.values():
                for j in [j for j in d if j < k]:
                    del d[j]
        elif k > self._low:
            for d in self._d.values():
                for j in range(self._low, k):
                    d.pop(j, None)
        self._low = k if self._low is None else max(self._low, k)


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
