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
Distributed collision and deadlock avoidance on fixed closed paths (SPEC.md §7, thesis §6.6.2).

Each robot runs its own :class:`ArbiterAgent`. It knows the collision zones (computed from
all paths, which are shared state: :func:`~.collision_zones.compute_collision_zones`), its
own speed profile and position, and nothing else but what it hears in messages. There is no
central arbiter: robots that share a zone decide pairwise, by message, when one of them
approaches it (as the two iRobot Creates of thesis §6.6.2 did).

Protocol
--------
Zone locks (safety). For every zone ``s`` the robots sharing it run a Ricart–Agrawala
mutual exclusion. A robot r whose next entering edge (visit ``v`` of zone ``s``) comes
within its look-ahead window (this period's advance, or ``lookahead_s`` of travel) sends
``request(s, key)`` to every other robot sharing ``s`` and waits for ``grant(s, key)``
from each. Keys are totally ordered tuples ``(t_issue, cls, t_arrival, frac, robot)``
(:func:`request_key`); a smaller key has priority. A robot receiving ``request(s, K)``

* defers it (answers later) while it *holds* ``s`` or has its own pending request for
  ``s`` with a key smaller than ``K``;
* grants it otherwise, at once.

A deferred request is granted when the robot releases ``s`` (its unrolled position
passes the exit edge) or withdraws its own request. Holding ``s`` ("committed") starts
when r has a grant for its current key from every sharer and its stopping policy says
continue, and ends at the first control period at whose start r is past the exit edge
(Algorithm 7's flag, kept per robot). A robot never lets its position reach an entering
edge it has not committed to: it stops ``stop_gap`` short of it, outside every zone
(the safe default, so *no answer means stop*).

Why it is safe. Invariant: at most one robot holds a zone, and a robot inside a zone
holds it, so by Theorem 5 no two robots collide. Suppose r and k both hold ``s`` with
keys ``K_r < K_k``. k holds r's grant for ``K_k``. When r sent it, r was neither holding
``s`` nor requesting it with ``K_r`` (it would have deferred), so r issued ``K_r`` only
after granting ``K_k`` -- but a robot's new key always exceeds every key it has granted
for that zone (:func:`request_key` bumps ``t_issue`` past it, a Lamport-clock rule), so
``K_r > K_k``: a contradiction. The argument uses no bound on delays and no clock
synchrony: delayed, reordered, duplicated or lost messages can only leave a robot
without a grant, i.e. stopped. Grants answer one key, so a stale grant of an earlier
visit is ignored; retransmissions repeat the key (idempotent: the answer to a repeated
request depends only on the receiver's state).

Stopping policies and the deadlock graph (Algorithm 8). With all grants in, robot r
runs its policy (``'greedy'``: always continue; ``'min_time'``: Algorithm 9 on the
``T_enter``/``T_exit`` that each sharer sent in its grant; grants sent more than
``info_spread_s`` apart -- r waited for one of them -- are asked for once more, with the
same key, so that the times compare at one instant; what remains apart is aged by its
send time). If the best option is "stop for k", r asks k: ``yield(s, yid)``. k *accepts*
only if it has no outgoing yield of its own (pending or active) at the moment it first
answers that ``yid``; its first answer is final (idempotent). On acceptance r withdraws
its request (granting what it deferred) and waits at the edge for k: the edge
``r -> k`` of the deadlock graph. On refusal r takes its next-ranked option, as
Algorithm 8 line 5 does; "continue" is always admissible (Theorem 6).

Why no cycle. Let edge ``e = a -> b`` exist from ``c_e`` (a sends the yield) until it
ends, and let b accept at ``acc_e > c_e``. In a cycle at time ``T``, take the edge
``x -> y`` created last; y's own edge ``y -> z`` was created no later, so it existed at
``acc_{xy}`` and y refused: contradiction. Acceptance depends only on the acceptor's own
state, so this holds under any delay or loss. The graph's edges are the *accepted*
yields (:attr:`ArbiterAgent.waits_for`); a proposal awaiting its answer
(:attr:`ArbiterAgent.proposes`) is no commitment: it ends within ``ack_timeout_s`` (two
robots proposing to each other are both refused). The rule is stricter than the central
arbiter's (which forbids only edges closing a cycle): a robot yields only to a robot
that is not itself yielding. Lock waits (a robot waiting for grants) are not edges:
the holder it waits for is inside the zone or committed to it with no other edge
before it, so it keeps moving, and the earliest pending key of a zone is granted by
every sharer once the holder releases.

Waking (Algorithm 8, situation 2). A yielding robot wakes when any robot leaves the zone
(``release(s)`` from it), when k reports it has passed the zone since accepting
(``yield_ack(done=True)``, k's answer to r's periodic polls), or when its per-visit yield
budget ``yield_timeout_s`` has run out; it then ends the yield (``yield_end``) and
requests the zone again with a fresh key (``cls = 0``, so that among requests issued in
one instant, woken robots come first as in the central arbiter). After the budget, the
visit proceeds first come, first served (no more yields).

Liveness. Assumption: every message that is retransmitted forever is eventually
delivered (fair-lossy links). Then every request is eventually granted (the earliest
pending key of a zone is never deferred by anyone but the holder, who keeps moving),
every yield ends within its visit's budget, and every robot keeps completing laps.
Without the assumption (e.g. ``loss_prob = 1``), robots stop before their next entering
edge and stay there, outside every zone: safety never depends on delivery.

Messages (:class:`Message`; all carry ``src``, ``dst``, a per-sender ``seq`` and the
send time ``t``): ``request`` and ``grant`` (``zone``, ``key``; a grant adds the
granter's ``te``/``tx`` [s]), ``release`` (``zone``), ``yield``, ``yield_ack``
(``accepted``, ``done``) and ``yield_end`` (``zone``, ``yid``). Requests are resent to
sharers whose grant is missing every ``retry_s``; a pending yield is resent every
``retry_s`` and counts as refused after ``ack_timeout_s``; an active yield polls its
target every ``retry_s``; acceptors forget a yield not polled for ``lease_s``.

Zero delay. :class:`LossyNetwork` with ``delay_steps=0`` delivers in the same control
period (in rounds until quiet, releases first), and agents request when the period's
advance reaches the edge. Then keys order simultaneous requests as the central
arbiter's ``step`` orders its robots (woken first, then by the fraction of the advance),
and a Min-Time decision sees times of one instant (the refresh), so the protocol takes
the central arbiter's decisions: Greedy and Min-Time runs equal the central ones step
for step on the six study sets (tested). Known exceptions: a yield the acceptor rule
refuses but the central cycle check allows (a chain of yields), and two entering edges
of one robot within one period's advance, contested in that period (requests go out one
edge at a time). :func:`simulate_central` runs the central :class:`~.arbiter.Arbiter`
with the same kinematics for comparison.

Not covered: All-Time / Time-Window (they need every robot's coverage history in the
grant; the message has no field for it yet) and paths that reshape (zones are fixed).
"""

from bisect import bisect_right
from dataclasses import dataclass, field
import heapq
import math

import numpy as np

from .arbiter import Arbiter, CONTINUE, rank_min_time
from .zones import (_segments, check_starts, compute_collision_zones, draw_free_starts, path_point,
                    PathTiming)

__all__ = [
    'MESSAGE_KINDS', 'MESSAGE_COLUMNS', 'DISTRIBUTED_POLICIES', 'Message', 'request_key',
    'messages_to_array', 'messages_from_array', 'ArbiterAgent', 'LockStepAgent',
    'LossyNetwork', 'DistributedRun', 'simulate_distributed', 'simulate_central',
    'draw_speeds_and_starts', 'swept_zones',
]

MESSAGE_KINDS = ('request', 'grant', 'release', 'yield', 'yield_ack', 'yield_end')
DISTRIBUTED_POLICIES = ('greedy', 'min_time')
_INF = math.inf


@dataclass(frozen=True)
class Message:
    """
    One protocol message between two arbiter agents.

    Attributes
    ----------
    kind : str
        One of :data:`MESSAGE_KINDS`.
    src, dst : int
        Sending and receiving robot.
    seq : int
        Per-sender sequence number (1, 2, ...; a retransmission gets a new one). Receivers
        do not need it (handling is idempotent by ``key`` / ``yid``); it lets a transport
        count losses and duplicates.
    t : float
        Send time [s] (sender's clock).
    zone : int
        Zone index (all kinds).
    key : tuple
        ``request``/``grant``: the request key ``(t_issue [s], cls, t_arrival [s], frac,
        robot)`` (:func:`request_key`); empty otherwise.
    te, tx : float
        ``grant``: time the granter needs to reach / leave the zone from its position at
        ``t`` at its own speed profile, ignoring stops [s] (``inf`` if never).
    yid : int
        ``yield``/``yield_ack``/``yield_end``: yield identifier (unique per sender).
    accepted : bool
        ``yield_ack``: whether the target accepts the yield (final for a ``yid``).
    done : bool
        ``yield_ack``: whether the target has left the zone since it accepted.

    """

    kind: str
    src: int
    dst: int
    seq: int
    t: float
    zone: int = -1
    key: tuple = ()
    te: float = _INF
    tx: float = _INF
    yid: int = -1
    accepted: bool = False
    done: bool = False


def request_key(t, cls, t_arrival, frac, robot, granted_max=None):
    """
    Return a request key that beats no key its issuer has granted (Lamport rule).

    Keys order requests of one zone: smaller first. ``(t, cls, t_arrival, frac, robot)``
    puts earlier requests first; within one instant woken robots (``cls = 0``) before new
    arrivals (``cls = 1``), then by the original arrival and the fraction of the period's
    advance at which the edge is reached, then by robot index, which is the order of the
    central arbiter's ``step`` (SPEC §7, Algorithm 8). Safety needs one property only: a
    robot's key exceeds every key it has granted for that zone; so when the candidate does
    not, ``t`` is bumped to the next float above the largest granted one (with
    synchronised clocks this never happens, as a granted request was issued earlier).

    Parameters
    ----------
    t : float
        Issue time [s].
    cls : int
        0 for a re-request after a yield, 1 for a first request.
    t_arrival : float
        Issue time of the visit's first request [s].
    frac : float
        Distance to the edge over the period's advance (as the central arbiter sorts).
    robot : int
        Issuer.
    granted_max : tuple, optional
        Largest key the issuer has granted for the zone.

    Returns
    -------
    tuple

    """
    key = (float(t), int(cls), float(t_arrival), float(frac), int(robot))
    if granted_max is not None and key <= granted_max:
        key = (math.nextafter(granted_max[0], _INF),) + key[1:]
    return key


#: Columns of one message row (:func:`messages_to_array`).
MESSAGE_COLUMNS = ('kind', 'src', 'dst', 'seq', 't', 'zone', 'key_t', 'key_cls',
                   'key_arrival', 'key_frac', 'key_robot', 'te', 'tx', 'yid', 'accepted',
                   'done')
_KEYED = ('request', 'grant')


def messages_to_array(msgs):
    """
    Return messages as rows of floats, one per message (:data:`MESSAGE_COLUMNS`).

    ``kind`` is its index in :data:`MESSAGE_KINDS`; booleans are 0/1; a message without a
    key (not ``request``/``grant``) has zeros in the key columns; a ``te``/``tx`` of
    ``inf`` (never) is -1, so that every value is finite (the package's topics refuse
    inf). Each value is a float64 read back exactly by :func:`messages_from_array` (the
    keys compare bit for bit).

    Parameters
    ----------
    msgs : sequence of Message

    Returns
    -------
    (len(msgs), len(MESSAGE_COLUMNS)) ndarray

    """
    out = np.zeros((len(msgs), len(MESSAGE_COLUMNS)))
    for i, m in enumerate(msgs):
        key = m.key if m.kind in _KEYED else (0.0,) * 5
        te, tx = (-1.0 if math.isinf(v) else v for v in (m.te, m.tx))
        out[i] = (MESSAGE_KINDS.index(m.kind), m.src, m.dst, m.seq, m.t, m.zone, *key,
                  te, tx, m.yid, m.accepted, m.done)
    return out


def messages_from_array(rows, *, n_robots, n_zones):
    """
    Return the messages of :func:`messages_to_array` rows, refusing what no agent sends.

    Parameters
    ----------
    rows : array_like
        ``(n, len(MESSAGE_COLUMNS))`` values, or the same flattened.
    n_robots, n_zones : int
        The team's size and number of zones (indices must lie below them).

    Returns
    -------
    list of Message

    Raises
    ------
    ValueError
        Naming the row and column: a length that is not a whole number of rows, a value
        that is not finite, an index that is not an integer in range (``kind``, ``src``,
        ``dst``, ``zone``, ``key_cls``, ``key_robot``, ``yid``), ``src == dst``,
        ``seq < 1``, a non-0/1 flag, a negative ``te``/``tx`` other than -1, or a key
        whose robot is not the requester.

    """
    a = np.asarray(rows, dtype=float)
    w = len(MESSAGE_COLUMNS)
    if a.ndim == 1:
        if a.size % w:
            raise ValueError(f'messages: {a.size} values are not rows of {w}')
        a = a.reshape(-1, w)
    if a.ndim != 2 or a.shape[1] != w:
        raise ValueError(f'messages: expected rows of {w} values, got shape {a.shape}')
    col = {c: i for i, c in enumerate(MESSAGE_COLUMNS)}
    bad = ~np.isfinite(a)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise ValueError(f'messages[{i}].{MESSAGE_COLUMNS[j]}: must be finite, got {a[i, j]}')
    ranges = {'kind': (0, len(MESSAGE_KINDS) - 1), 'src': (0, n_robots - 1),
              'dst': (0, n_robots - 1), 'zone': (0, n_zones - 1), 'key_cls': (0, 1),
              'key_robot': (0, n_robots - 1), 'yid': (-1, math.inf), 'seq': (1, math.inf),
              'accepted': (0, 1), 'done': (0, 1)}
    for name, (lo, hi) in ranges.items():
        v = a[:, col[name]]
        wrong = (v != np.round(v)) | (v < lo) | (v > hi)
        if wrong.any():
            i = int(np.flatnonzero(wrong)[0])
            raise ValueError(f'messages[{i}].{name}: must be an integer in [{lo}, {hi}], '
                             f'got {v[i]}')
    out = []
    for i, row in enumerate(a.tolist()):
        kind = MESSAGE_KINDS[int(row[0])]
        src, dst = int(row[1]), int(row[2])
        if src == dst:
            raise ValueError(f'messages[{i}].dst: {dst} is its sender')
        te, tx = row[11], row[12]
        for name, v in (('te', te), ('tx', tx)):
            if v < 0 and v != -1.0:
                raise ValueError(f'messages[{i}].{name}: must be >= 0 or -1 (never), got {v}')
        key = ()
        if kind in _KEYED:
            key = (row[6], int(row[7]), row[8], row[9], int(row[10]))
            owner = src if kind == 'request' else dst
            if key[4] != owner:
                raise ValueError(f'messages[{i}].key_robot: {key[4]} is not the requester '
                                 f'{owner} of this {kind}')
        out.append(Message(kind=kind, src=src, dst=dst, seq=int(row[3]), t=row[4],
                           zone=int(row[5]), key=key, te=_INF if te == -1.0 else te,
                           tx=_INF if tx == -1.0 else tx,
                           yid=int(row[13]), accepted=bool(row[14]), done=bool(row[15])))
    return out


class _Profile:
    """Unrolled arc length <-> profile clock of one robot (piecewise-constant speeds)."""

    def __init__(self, path, speeds):
        p = np.asarray(path, dtype=float)
        d = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
        v = np.asarray(speeds, dtype=float)
        self.scum = np.concatenate([[0.0], np.cumsum(d)]).tolist()
        self.tcum = np.concatenate([[0.0], np.cumsum(d / v)]).tolist()
        self.v = v.tolist()
        self.L, self.T = self.scum[-1], self.tcum[-1]
        self.jmax = len(self.v) - 1

    def x_from_tau(self, tau):
        laps = math.floor(tau / self.T)
        ph = tau - laps * self.T
        j = min(max(bisect_right(self.tcum, ph) - 1, 0), self.jmax)
        return laps * self.L + self.scum[j] + (ph - self.tcum[j]) * self.v[j]

    def tau_from_x(self, x):
        laps = math.floor(x / self.L)
        p = x - laps * self.L
        j = min(max(bisect_right(self.scum, p) - 1, 0), self.jmax)
        return laps * self.T + self.tcum[j] + (p - self.scum[j]) / self.v[j]


class ArbiterAgent:
    """
    The arbiter agent of one robot: zone locks, stopping policy and yields (see module).

    Call order per control period: :meth:`update` (own position; sends releases,
    retransmissions and new requests), :meth:`receive` for every message that arrived,
    then :meth:`allowance` (how far the robot may travel in the period). Time ``t`` is
    the caller's clock [s]; nothing here reads a clock.

    Parameters
    ----------
    robot : int
        This robot's index.
    zones : CollisionZones
        The team's zones (shared state, computed from all paths).
    speeds : (n_r,) array_like
        This robot's speed per segment [m/s] (its profile; only it knows it).
    start : float
        Start arc length [m]; a robot starting inside a zone holds it.
    policy : str
        One of :data:`DISTRIBUTED_POLICIES`.
    continue_cost : str
        Min-Time's rule (:func:`~.arbiter.rank_min_time`).
    lookahead_s : float
        Request a zone when the robot would reach its entering edge within this travel
        time [s] (besides when this period's advance reaches it). Hides message latency;
        0 requests exactly when the central arbiter decides.
    retry_s : float
        Retransmission period of requests and yields [s], > 0.
    ack_timeout_s : float
        A yield not answered within this time counts as refused [s], > 0.
    lease_s : float
        An accepted yield not polled for this long is forgotten [s], > 0.
    yield_timeout_s : float, optional
        Per-visit budget for waiting on yields [s]; afterwards the visit is first come,
        first served. Default: the robot's period ``T_r``.
    info_spread_s : float
        Min-Time compares the sharers' ``T_enter``/``T_exit`` from their grants. If the
        grants were sent more than this apart [s], the older ones are asked for again
        once before deciding (one extra round trip, only after a wait); what is still
        apart is then aged by its send time.
    stop_gap : float
        How far before an uncommitted entering edge the robot stops [m] (must be below
        the zones' ``min_gap``, as for :class:`~.arbiter.Arbiter`).
    t0 : float
        Start time [s].

    Attributes
    ----------
    stops : int
        Zone visits in which the robot had to stop short of the edge.
    decisions : int
        Policy evaluations.
    overruns : int
        Times the caller moved the robot past an uncommitted entering edge (0 unless
        the motion disobeyed :meth:`allowance`).

    """

    def __init__(self, robot, zones, speeds, *, start, policy='greedy', continue_cost='sum',
                 lookahead_s=0.0, retry_s=0.1, ack_timeout_s=0.5, lease_s=2.0,
                 yield_timeout_s=None, info_spread_s=0.0, stop_gap=2.5e-7, t0=0.0):
        n = zones.n_robots
        r = int(robot)
        if not 0 <= r < n:
            raise ValueError(f'robot: must be in [0, {n}), got {robot}')
        if policy not in DISTRIBUTED_POLICIES:
            raise ValueError(f'policy: must be one of {DISTRIBUTED_POLICIES}, got {policy!r}')
        if continue_cost not in ('sum', 'max', 'min'):
            raise ValueError(
                f"continue_cost: must be 'sum', 'max' or 'min', got {continue_cost!r}")
        for name, v in (('retry_s', retry_s), ('ack_timeout_s', ack_timeout_s),
                        ('lease_s', lease_s)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f'{name}: must be finite and > 0, got {v}')
        if not (math.isfinite(lookahead_s) and lookahead_s >= 0):
            raise ValueError(f'lookahead_s: must be finite and >= 0, got {lookahead_s}')
        if not (info_spread_s >= 0 and math.isfinite(info_spread_s)):
            raise ValueError(f'info_spread_s: must be finite and >= 0, got {info_spread_s}')
        self.info_spread_s = float(info_spread_s)
        if not (stop_gap > 0 and math.isfinite(stop_gap)):
            raise ValueError(f'stop_gap: must be finite and > 0, got {stop_gap}')
        self.robot, self.n, self.zones = r, n, zones
        self.policy, self.continue_cost = policy, continue_cost
        self.timing = PathTiming([zones.paths[r]], [np.asarray(speeds, dtype=float)])
        period = float(self.timing.periods[0])
        if yield_timeout_s is None:
            yield_timeout_s = period
        if not (yield_timeout_s >= 0 and math.isfinite(yield_timeout_s)):
            raise ValueError(f'yield_timeout_s: must be finite and >= 0, got {yield_timeout_s}')
        self.lookahead_s, self.retry_s = float(lookahead_s), float(retry_s)
        self.ack_timeout_s, self.lease_s = float(ack_timeout_s), float(lease_s)
        self.yield_timeout_s, self.stop_gap = float(yield_timeout_s), float(stop_gap)
        self.L = float(zones.lengths[r])
        self._st = zones.starts[r].tolist()
        self._ln = (zones.ends[r] - zones.starts[r]).tolist()
        self._zn = [int(s) for s in zones.zone_of[r]]
        self._nk = len(self._st)
        self._zone_iv = {}
        for a, ln, s in zip(self._st, self._ln, self._zn):
            self._zone_iv.setdefault(s, []).append((a, ln))
        self.sharers = {s: [k for k in zones.robots_in_zone(s) if k != r]
                        for s in self._zone_iv}
        x0 = float(start)
        if not math.isfinite(x0):
            raise ValueError(f'start: must be finite, got {start}')
        self.t, self.x, self._adv = float(t0), x0, 0.0
        self.held = {}                # zone -> unrolled exit position of the committed visit
        self._deferred = {}           # zone -> {requester: key}
        self._granted_max = {}        # zone -> largest key granted
        self._passes = {}             # zone -> exits so far
        self._req = None              # current request (dict) or None
        self._yield = None            # outgoing yield (dict) or None
        self._yin = {}                # (src, yid) -> accepted-yield record
        self._seq = 0
        self._yid = 0
        self._visit_stop = None       # visit already counted as a stop
        self._budget_end = None       # yield budget of the current visit [s]
        self._no_yield = False        # yields disabled for the current visit
        self.stops = 0
        self.decisions = 0
        self.overruns = 0
        # Visits are numbered v = lap * k_r + k (entering edges in path order); every visit
        # below self._vc is committed or passed.
        self._vc = self._first_visit_after(x0)
        if self._nk:
            k = int(zones.interval_at(r, x0))
            if k >= 0:
                off = (x0 - self._st[k]) % self.L
                self.held[self._zn[k]] = x0 + self._ln[k] - off

    # -- geometry ---------------------------------------------------------------------
    def _first_visit_after(self, x):
        """Return the index of the first visit whose entering edge is > x."""
        if not self._nk:
            return 0
        laps = math.floor(x / self.L)
        i = bisect_right(self._st, x - laps * self.L)
        return laps * self._nk + i

    def _visit(self, v):
        """Return (entry_x, exit_x, zone) of visit v (unrolled arc lengths [m])."""
        lap, k = divmod(v, self._nk)
        e = lap * self.L + self._st[k]
        return e, e + self._ln[k], self._zn[k]

    def _timing_of(self, s):
        """Return (T_enter, T_exit) of this robot's next entry into zone s [s]."""
        iv = self._zone_iv.get(s)
        if not iv:
            return _INF, _INF
        p = self.x % self.L
        d, ln = min(((a - p) % self.L, ln) for a, ln in iv)
        tm = self.timing
        return (tm.travel_time_scalar(0, self.x, d), tm.travel_time_scalar(0, self.x, d + ln))

    def _in_window(self, entry):
        gap = entry - self.x
        if gap <= self._adv:
            return True
        return self.lookahead_s > 0 and \
            self.timing.travel_time_scalar(0, self.x, gap) <= self.lookahead_s

    # -- messages ---------------------------------------------------------------------
    def _msg(self, kind, dst, **kw):
        self._seq += 1
        return Message(kind=kind, src=self.robot, dst=dst, seq=self._seq, t=self.t, **kw)

    def _grant(self, s, k, key, out):
        te, tx = self._timing_of(s)
        out.append(self._msg('grant', k, zone=s, key=key, te=te, tx=tx))
        g = self._granted_max.get(s)
        if g is None or key > g:
            self._granted_max[s] = key

    def _flush_deferred(self, s, out):
        for k, key in self._deferred.pop(s, {}).items():
            self._grant(s, k, key, out)

    # -- requests ---------------------------------------------------------------------
    def _issue(self, cls, arrival, out):
        """Request the zone of visit ``self._vc``."""
        entry, exit_, s = self._visit(self._vc)
        frac = (entry - self.x) / max(self._adv, 1e-300)
        ta, fa = arrival if arrival is not None else (self.t, frac)
        key = request_key(self.t, cls, ta, fa, self.robot, self._granted_max.get(s))
        self._req = {'visit': self._vc, 'zone': s, 'key': key, 'entry': entry,
                     'exit': exit_, 'grants': {}, 'sent': self.t, 'arrival': (ta, fa),
                     'ranked': None, 'refused': set(), 'refreshed': False}
        for k in self.sharers[s]:
            out.append(self._msg('request', k, zone=s, key=key))
        if not self.sharers[s]:
            self._decide(out)

    def _maybe_request(self, out):
        """Commit or request the next visits that lie in the look-ahead window."""
        while self._req is None and self._yield is None and self._nk:
            entry, exit_, s = self._visit(self._vc)
            if not self._in_window(entry):
                return
            if s in self.held:
                # Already holding the zone (a second interval of it close ahead): the lock
                # extends, as the central arbiter extends its flag.
                self.held[s] = max(self.held[s], exit_)
                self._next_visit()
                continue
            self._issue(1, None, out)

    def _next_visit(self):
        self._vc += 1
        self._budget_end = None
        self._no_yield = False

    def _commit(self, out):
        q = self._req
        self.held[q['zone']] = q['exit']
        self._req = None
        self._next_visit()
        self._maybe_request(out)

    # -- Algorithm 8 ------------------------------------------------------------------
    def _decide(self, out):
        """All grants are in: run the policy and act on its best admissible option."""
        q = self._req
        if self.policy == 'greedy' or not self._yields_allowed():
            self._commit(out)
            return
        if q['ranked'] is None:
            ts = [g[0] for g in q['grants'].values()]
            if not q['refreshed'] and ts and max(ts) - min(ts) > self.info_spread_s:
                # The grants were computed at different times (r waited for one of them):
                # ask the older granters again, once, so that the policy compares times
                # taken at one instant as the central arbiter does. They grant at once:
                # our key still has priority and none of them can hold the zone.
                q['refreshed'] = True
                newest = max(ts)
                for k in [k for k, g in q['grants'].items()
                          if g[0] < newest - self.info_spread_s]:
                    del q['grants'][k]
                    out.append(self._msg('request', k, zone=q['zone'], key=q['key']))
                q['sent'] = self.t
                return
            self.decisions += 1
            r, n = self.robot, self.n
            te, tx = [_INF] * n, [_INF] * n
            tm = self.timing
            te[r] = tm.travel_time_scalar(0, self.x, q['entry'] - self.x)
            tx[r] = tm.travel_time_scalar(0, self.x, q['exit'] - self.x)
            conflict = False
            for k, (tk, tek, txk) in q['grants'].items():
                age = max(self.t - tk, 0.0)          # the grant's times, aged
                te[k] = max(tek - age, 0.0)
                tx[k] = max(txk - age, te[k])
                conflict = conflict or tx[r] > te[k]
            if not conflict:
                self._commit(out)
                return
            q['ranked'], _ = rank_min_time(r, te, tx, continue_cost=self.continue_cost)
        self._select(out)

    def _yields_allowed(self):
        if self._budget_end is not None and self.t >= self._budget_end:
            self._no_yield = True
        return not self._no_yield

    def _select(self, out):
        q = self._req
        if not self._yields_allowed():
            self._commit(out)
            return
        for opt in q['ranked']:
            if opt == CONTINUE:
                self._commit(out)
                return
            if opt in q['refused']:
                continue
            if any(src == opt and rec['acc'] for (src, _), rec in self._yin.items()):
                q['refused'].add(opt)         # opt waits for us: the edge would close a cycle
                continue
            self._yid += 1
            if self._budget_end is None:
                self._budget_end = self.t + self.yield_timeout_s
            self._yield = {'yid': self._yid, 'target': opt, 'zone': q['zone'],
                           'active': False, 'sent': self.t, 'since': self.t,
                           'arrival': q['arrival']}
            out.append(self._msg('yield', opt, zone=q['zone'], yid=self._yid))
            return
        self._commit(out)

    def _activate_yield(self, out):
        """Withdraw the request and wait at the edge (the target accepted)."""
        y = self._yield
        y['active'] = True
        self._req = None
        self._flush_deferred(y['zone'], out)

    def _end_yield(self, out):
        """Stop waiting on the target and request the zone again (woken robot)."""
        y = self._yield
        self._yield = None
        out.append(self._msg('yield_end', y['target'], zone=y['zone'], yid=y['yid']))
        self._issue(0, y['arrival'], out)

    def _refused(self, out):
        """Try the next option (the pending yield was refused or timed out)."""
        y = self._yield
        self._yield = None
        self._req['refused'].add(y['target'])
        self._select(out)

    # -- public API -------------------------------------------------------------------
    def update(self, t, x, advance):
        """
        Take this control period's position and planned advance; return messages to send.

        Releases the zones whose exit edge ``x`` has passed (granting deferred requests
        and telling the sharers), expires stale yield records, retransmits, ends yields
        whose budget ran out, and requests the next zone if it lies in the window.

        Parameters
        ----------
        t : float
            Current time [s] (non-decreasing).
        x : float
            This robot's unrolled arc length [m] (laps included, non-decreasing).
        advance : float
            Distance the robot would travel in this period at its profile [m], >= 0.

        Returns
        -------
        list of Message

        """
        out = []
        self.t, self.x, self._adv = float(t), float(x), max(float(advance), 0.0)
        # A visit passed without a commit is a caller's overrun: hold it so that the
        # robot at least defers everyone while it is inside.
        while self._nk:
            entry, exit_, s = self._visit(self._vc)
            if entry > self.x:
                break
            self.overruns += 1
            if self._req is not None and self._req['visit'] == self._vc:
                self._req = None
            self.held[s] = max(self.held.get(s, -_INF), exit_)
            self._next_visit()
        for s, ex in list(self.held.items()):
            if self.x >= ex:
                del self.held[s]
                self._passes[s] = self._passes.get(s, 0) + 1
                self._flush_deferred(s, out)
                for k in self.sharers[s]:
                    out.append(self._msg('release', k, zone=s))
        for key, rec in list(self._yin.items()):
            if self.t - rec['t'] > self.lease_s:
                del self._yin[key]
        y = self._yield
        if y is not None:
            if not self._yields_allowed():
                if y['active']:
                    self._end_yield(out)
                else:
                    self._refused(out)
            elif not y['active'] and self.t - y['since'] >= self.ack_timeout_s:
                self._refused(out)
            elif self.t - y['sent'] >= self.retry_s:
                y['sent'] = self.t
                out.append(self._msg('yield', y['target'], zone=y['zone'], yid=y['yid']))
        q = self._req
        if q is not None and self._yield is None and self.t - q['sent'] >= self.retry_s:
            q['sent'] = self.t
            for k in self.sharers[q['zone']]:
                if k not in q['grants']:
                    out.append(self._msg('request', k, zone=q['zone'], key=q['key']))
        self._maybe_request(out)
        return out

    def receive(self, msg):
        """
        Handle one message addressed to this robot; return the messages to send.

        Parameters
        ----------
        msg : Message
            A message with ``dst`` equal to this robot (others are refused).

        Returns
        -------
        list of Message

        """
        if msg.dst != self.robot:
            raise ValueError(f'msg.dst: {msg.dst} is not robot {self.robot}')
        out = []
        kind, s, src = msg.kind, msg.zone, msg.src
        if kind == 'request':
            q = self._req
            if s in self.held or (q is not None and q['zone'] == s and q['key'] < msg.key):
                self._deferred.setdefault(s, {})[src] = msg.key
            else:
                self._grant(s, src, msg.key, out)
        elif kind == 'grant':
            q = self._req
            if q is not None and q['key'] == msg.key and src not in q['grants']:
                q['grants'][src] = (msg.t, msg.te, msg.tx)
                if len(q['grants']) == len(self.sharers[s]) and self._yield is None:
                    self._decide(out)
        elif kind == 'release':
            y = self._yield
            if y is not None and y['active'] and y['zone'] == s:
                self._end_yield(out)
        elif kind == 'yield':
            rec = self._yin.get((src, msg.yid))
            if rec is None:
                # Accept only while not yielding ourselves: this is what keeps the
                # deadlock graph acyclic (module docstring).
                rec = {'acc': self._yield is None, 'zone': s,
                       'pass0': self._passes.get(s, 0), 't': self.t}
                self._yin[(src, msg.yid)] = rec
            rec['t'] = self.t
            done = rec['acc'] and self._passes.get(s, 0) > rec['pass0']
            out.append(self._msg('yield_ack', src, zone=s, yid=msg.yid,
                                 accepted=rec['acc'], done=done))
        elif kind == 'yield_ack':
            y = self._yield
            if y is not None and y['yid'] == msg.yid:
                if not y['active']:
                    if not msg.accepted:
                        self._refused(out)
                    elif msg.done:
                        self._yield = None            # already passed: decide afresh
                        self._req['ranked'] = None
                        self._decide(out)
                    else:
                        self._activate_yield(out)
                elif msg.done or not msg.accepted:
                    self._end_yield(out)
        elif kind == 'yield_end':
            self._yin.pop((src, msg.yid), None)
        else:
            raise ValueError(f'msg.kind: unknown kind {kind!r}')
        self._maybe_request(out)
        return out

    def allowance(self, *, count=True):
        """
        Return how far the robot may travel in this period [m].

        The planned advance, cut ``stop_gap`` short of the first entering edge the robot
        has not committed to. Counts a stop the first time a visit cuts it (with
        ``count``; a caller that looks before the answers are in passes False).

        Returns
        -------
        float

        """
        if not self._nk:
            return self._adv
        entry = self._visit(self._vc)[0]
        allow = max(0.0, min(self._adv, entry - self.stop_gap - self.x))
        if count and allow < self._adv and self._visit_stop != self._vc:
            self._visit_stop = self._vc
            self.stops += 1
        return allow

    def set_speeds(self, speeds):
        """
        Replace this robot's speed profile (the persistent node re-solves it).

        Only the times change: ``T_enter``/``T_exit`` in later grants, the look-ahead
        window and Min-Time's decisions. Locks, requests and yields are kept; their
        safety never depends on the speeds. The yield budget stays the one set at
        construction.

        Parameters
        ----------
        speeds : (n_r,) array_like
            Speed per segment [m/s], finite and > 0.

        Raises
        ------
        ValueError
            Another number of segments, or a speed that is not finite and > 0.

        """
        self.timing.set_speeds([np.asarray(speeds, dtype=float)])

    @property
    def waits_for(self):
        """Return the robot this one waits for by an accepted yield (its edge), or -1."""
        y = self._yield
        return y['target'] if y is not None and y['active'] else -1

    @property
    def proposes(self):
        """Return the robot this one has asked to yield to and awaits an answer from, or -1."""
        y = self._yield
        return y['target'] if y is not None and not y['active'] else -1

    @property
    def requesting(self):
        """Return the zone of the pending request, or -1."""
        return -1 if self._req is None else self._req['zone']


class LockStepAgent:
    """
    The :class:`ArbiterAgent` of a robot that flies lock-step periods along a fixed path.

    What ``nodes.arbiter_agent_node`` runs for its robot: the follower (``nodes.follower``)
    reports its place as the waypoints it has reached and its position on the segment it
    flies; this turns that into the agent's unrolled arc length, runs the agent for the
    period, and returns the seconds the follower may fly (the central arbiter's ``grant``:
    ``dt`` to go on, less to stop ``stop_gap`` short of an entering edge it has no lock
    for, 0 to hold). The follower flies those seconds at its segment speeds, which is
    where the allowance ends, as :func:`~.paths.advance_along` flies.

    Decision (SPEC is silent; the thesis's distributed implementation ran on fixed paths):
    paths do not move. :meth:`position` refuses a position that is off its segment of the
    path by more than ``off_path_m``, or behind the last one, so a path that reshapes
    under the agent is an error, not a silent overrun. The zones are those of every
    robot's path with the safety radii, as the central arbiter computes them.

    Parameters
    ----------
    robot : int
        This robot (0-based).
    paths : sequence of (n_j, 2) array_like
        Every robot's closed path [m] (shared state: the zones need them all).
    starts : sequence of int
        Every robot's start waypoint index (``check_starts`` refuses two robots in one
        zone or overlapping at the start).
    safety_radii : float or (N,) array_like
        ``rho_safe`` [m].
    speeds : (n_r,) array_like
        This robot's initial speed per segment [m/s].
    dt : float
        Lock-step period [s].
    speed_bound : float
        Largest speed any robot flies [m/s]; ``speed_bound dt`` must not exceed the
        smallest safety radius (a robot could jump over a zone in one period).
    off_path_m : float
        Tolerance of :meth:`position` [m].
    **agent_kw
        Passed to :class:`ArbiterAgent` (``policy``, ``lookahead_s``, ``retry_s``, ...).

    """

    def __init__(self, robot, paths, starts, *, safety_radii, speeds, dt, speed_bound,
                 off_path_m=1e-6, **agent_kw):
        zones = compute_collision_zones(paths, safety_radii)
        n = zones.n_robots
        r = int(robot)
        if not 0 <= r < n:
            raise ValueError(f'robot: must be in [0, {n}), got {robot}')
        for j, (given, kept) in enumerate(zip(paths, zones.paths)):
            if len(given) != len(kept):
                raise ValueError(f'paths[{j}]: has repeated consecutive waypoints (the '
                                 "follower's waypoint count would not match)")
        if len(starts) != n:
            raise ValueError(f'starts: need {n} waypoint indices, got {len(starts)}')
        self.dt = float(dt)
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f'dt: must be finite and > 0, got {dt}')
        if not (speed_bound > 0 and speed_bound * self.dt <= float(np.min(zones.safety_radii))):
            raise ValueError(
                f'speed_bound: a period speed_bound*dt = {speed_bound * self.dt:.4g} m must be '
                f'> 0 and at most the smallest safety radius '
                f'{float(np.min(zones.safety_radii)):.4g} m (robots could tunnel)')
        self.off_path_m = float(off_path_m)
        self.zones, self.robot = zones, r
        self.path = zones.paths[r]
        cums = [_segments(p)[3] for p in zones.paths]      # arc length at each waypoint
        self.scum = cums[r]
        self.L = float(self.scum[-1])
        arcs = []
        for j, k in enumerate(starts):
            if not (int(k) == k and 0 <= k < len(zones.paths[j])):
                raise ValueError(f'starts[{j}]: must be a waypoint index of robot {j}, got {k}')
            arcs.append(float(cums[j][int(k)]))
        check_starts(zones, arcs)
        self.start = int(starts[r])
        self.speeds = None
        self.set_speeds(speeds)
        self._agent_kw = agent_kw
        self.agent = ArbiterAgent(r, zones, self.speeds, start=arcs[r], **agent_kw)
        self.x = arcs[r]

    def rejoin(self, t, reached, target, xy):
        """
        Start the agent afresh at a follower's place (a restarted node; the robot holds).

        Safe without any of the lost agent's state: the new agent holds the zone its robot
        is inside (no other robot can be in it: the lost agent held it), and a zone it
        had a lock for but had not entered yet it simply asks for again. What is lost is
        liveness bookkeeping only (deferred requests it owed, yields): the peers resend.
        """
        x = self.position(reached, target, xy)
        self.agent = ArbiterAgent(self.robot, self.zones, self.speeds, start=x, t0=t,
                                  **self._agent_kw)
        self.x = x

    def set_speeds(self, speeds):
        """Take a new speed profile (:meth:`ArbiterAgent.set_speeds`) if it changed."""
        v = np.asarray(speeds, dtype=float)
        if self.speeds is not None and v.shape == self.speeds.shape and np.array_equal(
                v, self.speeds):
            return
        if v.shape != (len(self.path),) or not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise ValueError(f'speeds: need {len(self.path)} finite speeds > 0, got '
                             f'{v.shape[0] if v.ndim == 1 else v.shape} values')
        self.speeds = v
        self._prof = _Profile(self.path, v)
        if hasattr(self, 'agent'):
            self.agent.set_speeds(v)

    def position(self, reached, target, xy):
        """
        Return the unrolled arc length of a follower's ``progress`` [m].

        ``reached`` waypoints after the start one, the last reached is
        ``m = start + reached`` (mod ``n``), and the robot flies towards ``m + 1``:
        ``x = (m // n) L + s_m + |xy - w_m|``. Rounding can put a held robot a hair
        behind where it was; that is taken as where it was.

        Raises
        ------
        ValueError
            ``target`` is not the waypoint after the last reached, ``xy`` is off that
            segment by more than ``off_path_m``, or behind the last position by more.

        """
        n = len(self.path)
        m = self.start + int(reached)
        if reached < 0 or target != (m + 1) % n:
            raise ValueError(f'progress.target: {target} is not the waypoint after the '
                             f'{reached} reached from waypoint {self.start} (expected '
                             f'{(m + 1) % n})')
        a, b = self.path[m % n], self.path[(m + 1) % n]
        p = np.asarray(xy, dtype=float)
        u = b - a
        s = min(max(float(np.dot(p - a, u) / np.dot(u, u)), 0.0), 1.0)
        off = float(np.linalg.norm(p - (a + s * u)))
        if off > self.off_path_m:
            raise ValueError(f'progress.x, y: {p.tolist()} is {off:.3g} m off segment '
                             f'{m % n} of the path (the distributed arbiter needs fixed '
                             'paths)')
        x = (m // n) * self.L + float(self.scum[m % n]) + float(np.linalg.norm(p - a))
        if x < self.x - self.off_path_m:
            raise ValueError(f'progress: arc length {x:.6g} m is behind the last one '
                             f'{self.x:.6g} m (a robot never flies backwards)')
        return max(x, self.x)

    def step(self, t, reached, target, xy):
        """
        Run the agent for the period starting at ``t``; return ``(flight_s, messages)``.

        ``flight_s`` is ``dt`` when the agent allows the whole period's advance at the
        profile, else the profile time from the position to the allowance's end
        (``tau(x + allow) - tau(x)``, clipped to ``[0, dt]``); it is the flight as things
        stand before any answer (:meth:`flight` gives the final one).
        """
        x = self.position(reached, target, xy)
        self.x = x
        self._tau = self._prof.tau_from_x(x)
        self._adv = max(self._prof.x_from_tau(self._tau + self.dt) - x, 0.0)
        msgs = self.agent.update(t, x, self._adv)
        return self.flight(final=False), msgs

    def flight(self, *, final=True):
        """
        Return the seconds the robot may fly in the current period, from the agent's state.

        Answers that came in since :meth:`step` can only lengthen it (a grant commits a
        zone), so a node may wait a little for them before it sends the follower its
        grant; the call for the flight it sends is the ``final`` one, which counts a stop
        (:meth:`ArbiterAgent.allowance`).
        """
        allow = self.agent.allowance(count=final)
        if allow >= self._adv:
            return self.dt
        return min(max(self._prof.tau_from_x(self.x + allow) - self._tau, 0.0), self.dt)

    @property
    def waiting(self):
        """Whether the agent awaits an answer (a grant or a yield's acknowledgement)."""
        return self.agent.requesting >= 0 or self.agent.proposes >= 0

    def receive(self, msg):
        """Handle a message for this robot (:meth:`ArbiterAgent.receive`)."""
        return self.agent.receive(msg)


class LossyNetwork:
    """
    Deterministic message transport with per-message delay and independent loss.

    Parameters
    ----------
    delay_steps : int or (int, int)
        Delivery delay in control periods: a fixed ``d >= 0`` or a uniform integer in
        ``[lo, hi]`` drawn per message (messages then overtake each other). ``0``
        delivers within the sending period (the simulator runs rounds until quiet).
    loss_prob : float
        Probability that a message is lost, in ``[0, 1]``, drawn per message.
    rng : numpy.random.Generator, optional
        Random source; needed when ``loss_prob`` is in ``(0, 1)`` or the delay is random.

    Notes
    -----
    Messages due in the same period are delivered in send order, ``release`` messages
    first (so that, at zero delay, robots woken by a release request before arrivals of
    the same period, as in the central arbiter). Safety of the protocol does not depend
    on this order nor on any delay bound.

    """

    def __init__(self, delay_steps=0, loss_prob=0.0, rng=None):
        if isinstance(delay_steps, (tuple, list)):
            lo, hi = (int(v) for v in delay_steps)
        else:
            lo = hi = int(delay_steps)
        if lo < 0 or hi < lo:
            raise ValueError(f'delay_steps: need 0 <= lo <= hi, got {delay_steps}')
        p = float(loss_prob)
        if not 0.0 <= p <= 1.0:
            raise ValueError(f'loss_prob: must be in [0, 1], got {loss_prob}')
        if rng is None and (0.0 < p < 1.0 or hi > lo):
            raise ValueError('rng: a numpy Generator is needed for random loss or delay')
        self.lo, self.hi, self.loss_prob, self.rng = lo, hi, p, rng
        self._heap = []
        self._n = 0
        self.sent = 0
        self.lost = 0
        self.delivered = 0
        self.sent_by_kind = dict.fromkeys(MESSAGE_KINDS, 0)

    def send(self, msgs, step):
        """Queue messages sent in period ``step`` (losing each with ``loss_prob``)."""
        for m in msgs:
            self.sent += 1
            self.sent_by_kind[m.kind] += 1
            p = self.loss_prob
            if p >= 1.0 or (p > 0.0 and self.rng.random() < p):
                self.lost += 1
                continue
            d = self.lo if self.hi == self.lo else int(self.rng.integers(self.lo, self.hi + 1))
            self._n += 1
            heapq.heappush(self._heap, (step + d, m.kind != 'release', self._n, m))

    def deliver(self, step):
        """Return (and remove) every queued message due at or before period ``step``."""
        h = self._heap
        out = []
        while h and h[0][0] <= step:
            out.append(heapq.heappop(h)[3])
        self.delivered += len(out)
        return out

    @property
    def in_flight(self):
        """Return the number of queued messages."""
        return len(self._heap)


@dataclass
class DistributedRun:
    """
    Record of one simulated run (distributed or central).

    Attributes
    ----------
    progress : (steps + 1, N) ndarray
        Unrolled arc lengths at the start of each period (last row: the end) [m].
    positions : (steps + 1, N, 2) ndarray
        The same on the plane [m].
    held : (steps, N, Z) ndarray of bool
        Zones each robot's arbiter state holds during each period's motion.
    waits_for : (steps, N) int ndarray
        Yield edges of the deadlock graph (-1: none) after each period's decisions.
    limited : (steps, N) ndarray of bool
        Whether the allowance was below the planned advance.
    stops : (N,) int ndarray
        Zone visits in which each robot stopped short of the edge.
    laps : (N,) ndarray
        Laps travelled.
    decisions : int
        Policy evaluations.
    messages_sent, messages_lost, messages_delivered : int
        Transport counts (0 for the central arbiter).
    sent_by_kind : dict
        Messages sent per kind.
    overruns : int
        Uncommitted edges passed (must be 0).

    """

    progress: np.ndarray
    positions: np.ndarray
    held: np.ndarray
    waits_for: np.ndarray
    limited: np.ndarray
    stops: np.ndarray
    laps: np.ndarray
    decisions: int
    messages_sent: int = 0
    messages_lost: int = 0
    messages_delivered: int = 0
    sent_by_kind: dict = field(default_factory=dict)
    overruns: int = 0


class _Flight:
    """
    The step model both runners share: robots on fixed closed paths, on profile clocks.

    Each step every robot requests the arc it would fly in ``dt`` at its profile speed
    (:meth:`requests`), is allowed some of it (:meth:`fly`), and its profile clock
    ``tau`` advances by ``dt`` if it flew all of it, else to where it stopped.
    """

    def __init__(self, zones, speeds, s0, dt, steps):
        n, nz = zones.n_robots, zones.n_zones
        self.dt = dt
        self.prof = [_Profile(zones.paths[r], speeds[r]) for r in range(n)]
        self.x = s0.tolist()
        self.tau = [self.prof[r].tau_from_x(self.x[r]) for r in range(n)]
        self.tau_req = None
        self.prog = np.empty((steps + 1, n))
        self.held = np.zeros((steps, n, nz), dtype=bool)
        self.waits = np.full((steps, n), -1, dtype=int)
        self.limited = np.zeros((steps, n), dtype=bool)

    def requests(self, k):
        """Record step ``k``'s positions; return each robot's requested advance [m]."""
        self.prog[k] = self.x
        self.tau_req = [v + self.dt for v in self.tau]
        return [max(p.x_from_tau(t) - x, 0.0)
                for p, t, x in zip(self.prof, self.tau_req, self.x)]

    def fly(self, k, r, out, adv):
        """Move robot ``r`` by ``out`` of its requested ``adv`` in step ``k``."""
        if out >= adv:
            self.tau[r] = self.tau_req[r]
        else:
            self.limited[k, r] = True
            if out > 0.0:
                self.tau[r] = self.prof[r].tau_from_x(self.x[r] + out)
        self.x[r] += out


def _check_inputs(zones, speeds, starts, dt, steps):
    n = zones.n_robots
    if len(speeds) != n:
        raise ValueError(f'speeds: need {n} arrays, got {len(speeds)}')
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f'dt: must be finite and > 0, got {dt}')
    if int(steps) < 1:
        raise ValueError(f'steps: must be >= 1, got {steps}')
    vmax = max(float(np.max(v)) for v in speeds)
    if vmax * dt > float(np.min(zones.safety_radii)):
        raise ValueError(
            f'dt: a step v_max*dt = {vmax * dt:.4g} m is longer than the smallest safety '
            f'radius {float(np.min(zones.safety_radii)):.4g} m (robots could tunnel)')
    s0 = np.asarray(starts, dtype=float)
    check_starts(zones, s0)
    return s0


def _finish(zones, prog, held, waits, limited, stops, decisions, **kw):
    n = zones.n_robots
    pos = np.stack([path_point(zones.paths[r], prog[:, r]) for r in range(n)], axis=1)
    laps = (prog[-1] - prog[0]) / zones.lengths
    return DistributedRun(progress=prog, positions=pos, held=held, waits_for=waits,
                          limited=limited, stops=np.asarray(stops, dtype=int), laps=laps,
                          decisions=int(decisions), **kw)


def simulate_distributed(paths, speeds, starts, *, safety_radii, dt, steps, network=None,
                         policy='greedy', zones=None, max_rounds=10000, **agent_kw):
    """
    Simulate robots on fixed closed paths, each with its own :class:`ArbiterAgent`.

    Step model (as :mod:`~.collision_study`): each robot follows its piecewise-constant
    speed profile exactly; a profile clock advances by ``dt`` while it moves at full
    request and only by the part travelled when cut short. Per period ``k`` (time
    ``k dt``): every agent's :meth:`~ArbiterAgent.update`, then message delivery in
    rounds until nothing more is due in this period, then every
    :meth:`~ArbiterAgent.allowance`, then the motion.

    Parameters
    ----------
    paths : sequence of (n_r, 2) array_like
        Closed paths [m].
    speeds : sequence of (n_r,) array_like
        Speed per segment [m/s].
    starts : (N,) array_like
        Start arc lengths [m] (:func:`~.collision_zones.check_starts`).
    safety_radii : float or (N,) array_like
        ``rho_safe`` [m].
    dt : float
        Period [s]; ``v_max dt`` must not exceed the smallest safety radius.
    steps : int
        Number of periods.
    network : LossyNetwork, optional
        Transport (default: zero delay, no loss). Its counters are reported.
    policy : str
        One of :data:`DISTRIBUTED_POLICIES`.
    zones : CollisionZones, optional
        Precomputed zones of ``paths``.
    max_rounds : int
        Bound on delivery rounds in one period (a protocol that never quiets is a bug).
    **agent_kw
        Passed to every :class:`ArbiterAgent` (``lookahead_s``, ``retry_s``, ...).

    Returns
    -------
    DistributedRun

    """
    if zones is None:
        zones = compute_collision_zones(paths, safety_radii)
    dt, steps = float(dt), int(steps)
    s0 = _check_inputs(zones, speeds, starts, dt, steps)
    n = zones.n_robots
    net = network if network is not None else LossyNetwork()
    agents = [ArbiterAgent(r, zones, speeds[r], start=s0[r], policy=policy, **agent_kw)
              for r in range(n)]
    fl = _Flight(zones, speeds, s0, dt, steps)
    for k in range(steps):
        t = k * dt
        adv = fl.requests(k)
        for r in range(n):
            net.send(agents[r].update(t, fl.x[r], adv[r]), k)
        rounds = 0
        while True:
            msgs = net.deliver(k)
            if not msgs:
                break
            rounds += 1
            if rounds > max_rounds:
                raise RuntimeError(f'period {k}: messages did not quiet in {max_rounds} rounds')
            for m in msgs:
                net.send(agents[m.dst].receive(m), k)
        for r in range(n):
            a = agents[r]
            out = a.allowance()
            for s in a.held:
                fl.held[k, r, s] = True
            fl.waits[k, r] = a.waits_for
            fl.fly(k, r, out, adv[r])
    fl.prog[steps] = fl.x
    return _finish(zones, fl.prog, fl.held, fl.waits, fl.limited, [a.stops for a in agents],
                   sum(a.decisions for a in agents), messages_sent=net.sent,
                   messages_lost=net.lost, messages_delivered=net.delivered,
                   sent_by_kind=dict(net.sent_by_kind),
                   overruns=sum(a.overruns for a in agents))


def simulate_central(paths, speeds, starts, *, safety_radii, dt, steps, policy='greedy',
                     zones=None, continue_cost='sum'):
    """
    Simulate the same step model under the central :class:`~.arbiter.Arbiter`.

    The arbiter is called every period with the step-start positions and the planned
    advances (Algorithms 7-10). ``held`` records its flags, ``waits_for`` its deadlock
    graph. Parameters and return as :func:`simulate_distributed` (policies ``'greedy'``
    and ``'min_time'``).

    Returns
    -------
    DistributedRun

    """
    if policy not in DISTRIBUTED_POLICIES:
        raise ValueError(f'policy: must be one of {DISTRIBUTED_POLICIES}, got {policy!r}')
    if zones is None:
        zones = compute_collision_zones(paths, safety_radii)
    dt, steps = float(dt), int(steps)
    s0 = _check_inputs(zones, speeds, starts, dt, steps)
    n = zones.n_robots
    timing = PathTiming(zones.paths, [np.asarray(v, dtype=float) for v in speeds])
    arb = Arbiter(zones, timing, policy, starts=s0, continue_cost=continue_cost)
    fl = _Flight(zones, speeds, s0, dt, steps)
    for k in range(steps):
        adv = fl.requests(k)
        out = arb.step_lists(k * dt, adv, list(fl.x))
        for s, h in enumerate(arb.flag):
            if h >= 0:
                fl.held[k, h, s] = True
        fl.waits[k] = arb.waits_for
        for r in range(n):
            fl.fly(k, r, out[r], adv[r])
    fl.prog[steps] = fl.x
    return _finish(zones, fl.prog, fl.held, fl.waits, fl.limited, arb.stops, arb.decisions)


def swept_zones(zones, progress):
    """
    Return which zones each robot's swept arc meets in each period (from positions only).

    Independent of any arbiter state: robot r's arc ``[x_k, x_{k+1}]`` meets zone s if it
    intersects an unrolled copy ``m L_r + [start, end]`` of one of r's intervals in s.

    Parameters
    ----------
    zones : CollisionZones
        The zones.
    progress : (steps + 1, N) array_like
        Unrolled arc lengths at the period boundaries [m] (non-decreasing).

    Returns
    -------
    (steps, N, Z) ndarray of bool

    """
    x = np.asarray(progress, dtype=float)
    steps, n = x.shape[0] - 1, x.shape[1]
    out = np.zeros((steps, n, zones.n_zones), dtype=bool)
    for r in range(n):
        L = zones.lengths[r]
        a, b = x[:-1, r], x[1:, r]
        for lo, hi, s in zip(zones.starts[r], zones.ends[r], zones.zone_of[r]):
            m = np.ceil((a - hi) / L)                 # first copy that ends at or after a
            out[:, r, s] |= m * L + lo <= b
    return out


def draw_speeds_and_starts(zones, rng, *, v_min, v_max, max_tries=10000):
    """
    Draw a random speed profile and collision-free start positions outside every zone.

    Parameters
    ----------
    zones : CollisionZones
        The zones.
    rng : numpy.random.Generator
        Random source.
    v_min, v_max : float
        Speeds per segment are uniform in ``[v_min, v_max]`` [m/s], ``0 < v_min <= v_max``.
    max_tries : int
        Start draws allowed.

    Returns
    -------
    speeds : list of (n_r,) ndarray
        [m/s].
    starts : (N,) ndarray
        Arc lengths [m].

    """
    if not (0 < v_min <= v_max and math.isfinite(v_max)):
        raise ValueError(f'v_min, v_max: need 0 < v_min <= v_max, got {v_min}, {v_max}')
    speeds = [rng.uniform(v_min, v_max, len(p)) for p in zones.paths]
    st = draw_free_starts(zones, rng, max_tries=max_tries)
    if st is None:
        raise ValueError(f'no collision-free start outside the zones in {max_tries} draws')
    return speeds, st
