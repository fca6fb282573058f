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
Collision and deadlock avoidance on fixed closed paths (SPEC.md §7, Algorithms 7–10).

The :class:`Arbiter` keeps the zone flags (Algorithm 7), the deadlock graph and the
waiting robots; :meth:`Arbiter.step` takes the robots' positions and the advance each
wants to make in the coming control period and returns how far each may go. It does no
I/O; time is passed in as float seconds. The stopping policies are plain functions that
rank the options of one conflict, so they can be checked by hand.

Conventions. Robot positions are *unrolled* arc lengths ``x_r`` [m] (laps included,
non-decreasing; ``x_r mod L_r`` is the position on the path). An option is an ``int``:
:data:`CONTINUE` (``-1``) or the index ``r'`` of the robot to stop for. Ties in a ranking
go to "continue" first, then to lower robot indices. A conflict with no robot that
"makes stopping necessary" (Algorithm 9, line 3) is resolved by continuing without running
the policy. Deadlock-graph edges are stored as ``waits_for[r] = r'`` (a robot waits for at
most one other robot, so the graph has out-degree <= 1).

Discrete time. A robot holds the flag of a zone from the step in which it decides to enter
(its swept arc ``[x, x + advance]`` reaches the entering edge) until the first step at
whose start it is past the exit edge, so two robots are never inside one zone even between
samples. A refused robot advances up to ``stop_gap`` short of the entering edge and waits
there, outside every zone (:func:`compute_collision_zones` merges gaps shorter than its
``min_gap``, which must exceed ``stop_gap``). Several zones in one swept arc are handled in
path order.
"""

from bisect import bisect_right
from collections import deque
from dataclasses import dataclass
import math

import numpy as np

from .zones import check_starts, PathTiming

__all__ = [
    'ALL_TIME_FORMS', 'CONTINUE', 'POLICIES', 'find_cycle', 'creates_cycle', 'choose_option',
    'rank_greedy', 'rank_min_time', 'rank_all_time', 'StepResult', 'Arbiter',
]

CONTINUE = -1
POLICIES = ('all_time', 'min_time', 'time_window1', 'time_window3', 'greedy')
#: Readings of All-Time's (6.7) (:func:`rank_all_time`'s ``form``).
ALL_TIME_FORMS = ('edge', 'ocr')


def find_cycle(edges):
    """
    Return one directed cycle of a graph, or ``None``.

    Parameters
    ----------
    edges : iterable of (u, v)
        Directed edges ``u -> v`` (hashable node labels).

    Returns
    -------
    list or None
        Nodes of a cycle ``[u0, u1, ..., u0]`` in edge order, or ``None`` if acyclic.

    """
    adj = {}
    for u, v in edges:
        adj.setdefault(u, []).append(v)
        adj.setdefault(v, [])
    colour = dict.fromkeys(adj, 0)           # 0 new, 1 on the stack, 2 done
    for root in adj:
        if colour[root]:
            continue
        stack = [(root, iter(adj[root]))]
        path = [root]
        colour[root] = 1
        while stack:
            u, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                colour[u] = 2
                stack.pop()
                path.pop()
            elif colour[nxt] == 1:
                return path[path.index(nxt):] + [nxt]
            elif colour[nxt] == 0:
                colour[nxt] = 1
                stack.append((nxt, iter(adj[nxt])))
                path.append(nxt)
    return None


def creates_cycle(waits_for, r, r2):
    """
    Return whether drawing ``r -> r2`` (replacing r's outgoing edge) closes a cycle.

    Parameters
    ----------
    waits_for : sequence of int
        Out-degree-1 deadlock graph: ``waits_for[k]`` is the robot k waits for, or -1.
    r, r2 : int
        The new edge.

    Returns
    -------
    bool

    """
    seen = 0
    k = r2
    while k != -1 and seen <= len(waits_for):
        if k == r:
            return True
        k = waits_for[k]
        seen += 1
    return False


def choose_option(ranked, r, waits_for):
    """
    Return the best-ranked option that creates no deadlock cycle (Algorithm 8, line 5).

    Parameters
    ----------
    ranked : sequence of int
        Options best first (:data:`CONTINUE` or a robot index).
    r : int
        The deciding robot.
    waits_for : sequence of int
        Current deadlock graph (see :func:`creates_cycle`).

    Returns
    -------
    int
        The chosen option; :data:`CONTINUE` is always admissible (Theorem 6), so if the
        ranking omits it and every other option closes a cycle, it is returned.

    """
    for opt in ranked:
        if opt == CONTINUE or not creates_cycle(waits_for, r, opt):
            return opt
    return CONTINUE


def _rank(values, r, *, descending):
    """Sort options (dict option -> value) best first; ties: continue, then index."""
    sign = -1.0 if descending else 1.0
    return sorted(values, key=lambda o: (sign * values[o], o != CONTINUE, o))


def rank_greedy(r, n):
    """
    Rank the options of the Greedy (first come, first served) policy.

    Continuing is always best: the first robot to reach a free zone enters it; the others
    queue behind its flag and are served in arrival order when it is lowered.

    Parameters
    ----------
    r : int
        The deciding robot.
    n : int
        Number of robots.

    Returns
    -------
    list of int

    """
    return [CONTINUE] + [k for k in range(n) if k != r]


def _conflicts(r, t_enter, t_exit):
    """Return robots r' != r whose entry precedes r's exit (Algorithms 9–10, line 3)."""
    return [k for k in range(len(t_enter)) if k != r and t_exit[r] > t_enter[k]]


def rank_min_time(r, t_enter, t_exit, *, continue_cost='sum'):
    """
    Rank the options of the Min-Time policy (Algorithm 9).

    For each robot r' whose entry into the zone precedes r's exit ("stopping is
    necessary"): stopping for r' costs r's wait ``T_exit_r' - T_enter_r``; continuing
    makes r' wait ``T_exit_r - T_enter_r'``. Other robots' stop options cost ``inf``.

    How "continue" combines several r' is decided here as ``continue_cost='sum'``, the
    total time the other robots would be stopped, against the OCR's Algorithm 9 line 4
    (thesis p. 102: ``OPtiOnr min(Tr,, option,)``, i.e. ``option_r = min(T_exit_r -
    T_enter_r', option_r)`` from ``option_r = inf``). The reasons:

    * SPEC §7 (Min-Time) leaves it open ("min, max or sum: choose, document, test"), so
      the thesis is the only guide, and it says two things. Its prose (§6.4.1, p. 101)
      ranks by "the amount of time the other robots would have to stop while robot r
      exits the collision zone", "the least amount of time a robot is stopped": a total.
      The min counts one robot's wait: continuing when it stops three robots 1 s each
      would cost 1 s, the same as stopping one.
    * The min does not bring the study nearer the thesis. bench/thesis_policy.py reruns
      it under each rule (docs/thesis.md, "Why ch. 6's ranking differs", rows (a) and
      (b)): with the min, All-Time against Min-Time is 145 : 188 head to head and wins
      0 of 6 sets, against 146 : 190 and 1 of 6 with the sum; the thesis has All-Time
      ahead on 5 of 6.
    * With two robots (one r') the three rules are equal, so the choice changes no
      thesis scenario but the policy study's 3- and 4-robot sets: ch. 7's two robots
      give the same decisions under each.

    ``'max'`` and ``'min'`` stay as options for that comparison.
    test/test_core_arbiter.py::test_min_time_default_is_the_sum_not_the_ocr_min pins the
    default on a case where the sum and the min choose differently.

    Parameters
    ----------
    r : int
        The deciding robot, at the entering edge.
    t_enter, t_exit : (N,) array_like
        Time until each robot enters / exits the zone [s] at its current speed profile,
        ignoring stops (``inf`` for robots that never enter it).
    continue_cost : {'sum', 'max', 'min'}
        How the "continue" cost combines the conflicting robots.

    Returns
    -------
    ranked : list of int
        Options, best (smallest stopped time) first.
    values : dict
        Option -> stopped time [s].

    """
    te = np.asarray(t_enter, dtype=float)
    tx = np.asarray(t_exit, dtype=float)
    n = te.size
    if continue_cost not in ('sum', 'max', 'min'):
        raise ValueError(f"continue_cost: must be 'sum', 'max' or 'min', got {continue_cost!r}")
    values = {k: np.inf for k in range(n) if k != r}
    waits = []
    for k in _conflicts(r, te, tx):
        values[k] = float(tx[k] - te[r])
        waits.append(float(tx[r] - te[k]))
    if not waits:
        values[CONTINUE] = 0.0
    else:
        values[CONTINUE] = {'sum': sum, 'max': max, 'min': min}[continue_cost](waits)
    return _rank(values, r, descending=False), values


def rank_all_time(r, t_enter, t_exit, *, phi, c, tau, elapsed, tc_enter, tc_exit,
                  covers_edge, form='edge', combine='max'):
    """
    Rank the options of the All-Time policy (Algorithm 10, (6.5)–(6.7)).

    For each conflicting r' (as in :func:`rank_min_time`), with ``V(q)`` the empirical
    estimated margin at the moment the conflict is resolved:

    * r continues (6.6): r covers ``tc_exit_r``; r' covers ``tc_enter_r'`` and, waiting
      ``T_exit_r - T_enter_r'`` at its entering edge, the points its footprint covers
      there; resolution at ``elapsed + T_exit_r``.
    * r stops for r' (6.7): r covers ``tc_enter_r`` and, waiting
      ``T_exit_r' - T_enter_r`` at its edge (the thesis writes ``T_exit_r'``; ``T_enter_r``
      is the, usually zero, time r still needs to reach the edge), the points covered
      there; r' covers ``tc_exit_r'``; resolution at ``elapsed + T_exit_r'``.
    * The other robots contribute their average consumption so far (6.5),
      ``sum_k tau_k c_k / elapsed`` (0 when ``elapsed <= 0``).

    Option value ``min_q V(q)``; "continue" takes the best (max) over the conflicting r'
    (Algorithm 10, line 14: ``option_r = max(min_q V_r(q), option_r)``); a stop option
    without conflict gets ``-inf``. Ranked descending. Time-Window is this function with
    ``tau`` the coverage within the window and ``elapsed = min(t, T_w)``.

    Two readings the OCR leaves room for are options (the policy study compares them):
    ``form='ocr'`` takes (6.7) as printed, ``(tau_r + I_r T_exit_r') c_r`` for r (r
    waits the whole ``T_exit_r'`` and covers nothing on its way to the edge), against
    ``'edge'`` (the default) above; ``combine='min'`` takes the worst conflicting r'
    for "continue" instead of Algorithm 10's best (a pessimistic variant; not the OCR's).

    Parameters
    ----------
    r : int
        The deciding robot.
    t_enter, t_exit : (N,) array_like
        As in :func:`rank_min_time` [s].
    phi : (m,) array_like
        Estimated production rates ``phi_hat(q)`` [units/s].
    c : (N, m) array_like
        Consumption rates [units/s].
    tau : (N, m) array_like
        Coverage time of each POI by each robot so far (or within the window) [s].
    elapsed : float
        Time so far (or the window length) [s].
    tc_enter, tc_exit : (N, m) array_like
        Coverage time from now until each robot enters / exits the zone [s]; rows of
        non-conflicting robots are not read.
    covers_edge : (N, m) array_like of bool
        Whether each robot's footprint covers each POI at its entering edge.
    form : {'edge', 'ocr'}
        r's term of (6.7): ``'edge'`` ``(tau_r + TC_enter_r + I_r (T_exit_r' -
        T_enter_r)) c_r``; ``'ocr'`` ``(tau_r + I_r T_exit_r') c_r`` as printed.
    combine : {'max', 'min'}
        How "continue" combines the conflicting r' (``'max'``: Algorithm 10, line 14).

    Returns
    -------
    ranked : list of int
    values : dict
        Option -> ``min_q V(q)``.

    """
    if form not in ALL_TIME_FORMS:
        raise ValueError(f'form: must be one of {ALL_TIME_FORMS}, got {form!r}')
    if combine not in ('max', 'min'):
        raise ValueError(f"combine: must be 'max' or 'min', got {combine!r}")
    te = np.asarray(t_enter, dtype=float)
    tx = np.asarray(t_exit, dtype=float)
    n = te.size
    phi = np.asarray(phi, dtype=float)
    c = np.asarray(c, dtype=float)
    tau = np.asarray(tau, dtype=float)
    tce = np.asarray(tc_enter, dtype=float)
    tcx = np.asarray(tc_exit, dtype=float)
    cov = np.asarray(covers_edge, dtype=float)
    values = {k: -np.inf for k in range(n) if k != r}
    conf = _conflicts(r, te, tx)
    if not conf:
        values[CONTINUE] = np.inf
        return _rank(values, r, descending=True), values
    cons = tau * c
    total = cons.sum(axis=0)
    vals = []
    ocr = form == 'ocr'
    for k in conf:
        others = (total - cons[r] - cons[k]) / elapsed if elapsed > 0 else 0.0 * total
        wait_k = max(tx[r] - te[k], 0.0)
        v_cont = -phi + others + (
            (tau[r] + tcx[r]) * c[r]
            + (tau[k] + tce[k] + cov[k] * wait_k) * c[k]) / (elapsed + tx[r])
        vals.append(float(np.min(v_cont)))
        if ocr:
            mine = tau[r] + cov[r] * tx[k]
        else:
            mine = tau[r] + tce[r] + cov[r] * max(tx[k] - te[r], 0.0)
        v_stop = -phi + others + (
            mine * c[r] + (tau[k] + tcx[k]) * c[k]) / (elapsed + tx[k])
        values[k] = float(np.min(v_stop))
    values[CONTINUE] = max(vals) if combine == 'max' else min(vals)
    return _rank(values, r, descending=True), values


@dataclass(frozen=True)
class StepResult:
    """
    Decision of one arbiter step.

    Attributes
    ----------
    advance : (N,) ndarray
        Distance each robot may travel in this control period [m] (<= the request).
    go : (N,) ndarray of bool
        True where the full request is granted; False means hold (stop at ``stop_at``).
    stop_at : (N,) ndarray
        Unrolled arc length a holding robot must not pass [m] (``inf`` where ``go``).

    """

    advance: np.ndarray
    go: np.ndarray
    stop_at: np.ndarray


class Arbiter:
    """
    Zone flags, deadlock graph and stopping policy of a team (Algorithms 7–10).

    Parameters
    ----------
    zones : CollisionZones
        The team's zones.
    timing : PathTiming
        The robots' speed profiles (used for ``T_enter``/``T_exit`` and, with POIs set,
        for coverage look-ahead). After ``timing.set_speeds`` the arbiter uses the new
        profiles at its next decision.
    policy : str
        One of :data:`POLICIES`, or ``'time_window'`` with ``window_s``.
    starts : (N,) array_like
        Start arc lengths [m]; become the initial unrolled positions. Refused if two
        safety disks overlap or two robots start in one zone (:func:`check_starts`).
        A robot starting inside a zone holds its flag.
    phi : (m,) array_like, optional
        Estimated production rates at ``timing.pois`` (All-Time / Time-Window).
    c : (N,) or (N, m) array_like, optional
        Consumption rates (All-Time / Time-Window).
    window_s : float, optional
        Window ``T_w`` [s] for ``'time_window'``; ``'time_window1'`` / ``'time_window3'``
        use ``1`` / ``3 max_r T_r`` (thesis §6.6.1).
    continue_cost : str
        Min-Time's combination rule (:func:`rank_min_time`).
    all_time_form, all_time_combine : str
        All-Time's and Time-Window's reading of (6.7) and of Algorithm 10's line 14
        (:func:`rank_all_time`'s ``form`` and ``combine``).
    t0 : float
        Start time [s].
    stop_gap : float
        How far before an entering edge a refused robot stops [m].

    Notes
    -----
    Coverage history for All-Time / Time-Window: pass ``coverage`` to :meth:`step` (an
    ``(N, m)`` array with the elapsed time, or a callable returning ``(tau, elapsed)``,
    called only when a policy needs it); otherwise the arbiter integrates it itself from
    the positions of successive calls (left Riemann sum), which needs a call every
    control period.

    Cost: a step without an edge to handle is a few microseconds per robot (plain-float
    bisection); a decision with conflicts adds one policy evaluation, ``O(N m)``.

    """

    def __init__(self, zones, timing, policy, *, starts, phi=None, c=None, window_s=None,
                 continue_cost='sum', all_time_form='edge', all_time_combine='max', t0=0.0,
                 stop_gap=2.5e-7):
        if not isinstance(timing, PathTiming):
            raise TypeError('timing: must be a PathTiming')
        n = zones.n_robots
        if len(timing.paths) != n:
            raise ValueError(f'timing: has {len(timing.paths)} robots, zones {n}')
        if policy not in POLICIES + ('time_window',):
            raise ValueError(f'policy: must be one of {POLICIES + ("time_window",)}, '
                             f'got {policy!r}')
        if continue_cost not in ('sum', 'max', 'min'):
            raise ValueError(
                f"continue_cost: must be 'sum', 'max' or 'min', got {continue_cost!r}")
        if all_time_form not in ALL_TIME_FORMS:
            raise ValueError(f'all_time_form: must be one of {ALL_TIME_FORMS}, '
                             f'got {all_time_form!r}')
        if all_time_combine not in ('max', 'min'):
            raise ValueError(f"all_time_combine: must be 'max' or 'min', "
                             f'got {all_time_combine!r}')
        self.zones, self.timing, self.policy = zones, timing, policy
        self.continue_cost = continue_cost
        self.all_time_form, self.all_time_combine = all_time_form, all_time_combine
        self.n = n
        self.stop_gap = float(stop_gap)
        if policy == 'time_window':
            if window_s is None or not window_s > 0:
                raise ValueError(f'window_s: must be > 0 for time_window, got {window_s}')
            self.window_s = float(window_s)
        elif policy in ('time_window1', 'time_window3'):
            self.window_s = (1.0 if policy == 'time_window1' else 3.0) * float(
                np.max(timing.periods))
        else:
            self.window_s = None
        self._needs_cov = policy != 'greedy' and policy != 'min_time'
        if self._needs_cov:
            if timing.pois is None or phi is None or c is None:
                raise ValueError(f'policy {policy!r} needs timing.pois, phi and c')
            m = timing.pois.shape[0]
            self.phi = np.asarray(phi, dtype=float).reshape(m)
            cc = np.asarray(c, dtype=float)
            self.c = np.broadcast_to(cc[:, None] if cc.ndim == 1 else cc, (n, m)).copy()
        s0 = np.asarray(starts, dtype=float)
        check_starts(zones, s0)
        # Plain-float copies of the zone geometry for the per-event fast path.
        self._L = [float(v) for v in zones.lengths]
        self._st = [zones.starts[r].tolist() for r in range(n)]
        self._ln = [(zones.ends[r] - zones.starts[r]).tolist() for r in range(n)]
        self._zn = [zones.zone_of[r].tolist() for r in range(n)]
        self._zone_iv = [{} for _ in range(n)]     # zone -> [(start, length)]
        for r in range(n):
            for a, ln, s in zip(self._st[r], self._ln[r], self._zn[r]):
                self._zone_iv[r].setdefault(s, []).append((a, ln))
        self.x = s0.tolist()
        self.t = float(t0)
        self.t0 = float(t0)
        self.flag = [-1] * zones.n_zones
        self.held = [{} for _ in range(n)]         # zone -> unrolled exit position
        self.waits_for = [-1] * n
        self.waiting = [None] * n                      # (zone, entry_x, seq)
        self._seq = 0
        self.stops = np.zeros(n, dtype=int)            # decisions to stop, per robot
        self.decisions = 0
        for r in range(n):
            k = int(zones.interval_at(r, s0[r]))
            if k >= 0:
                s = self._zn[r][k]
                off = (self.x[r] - self._st[r][k]) % self._L[r]
                self.flag[s] = r
                self.held[r][s] = self.x[r] + self._ln[r][k] - off
        self.next_entry_x = [self._next_entry(r, self.x[r])[0] for r in range(n)]
        self._ne_from = list(self.x)             # position each cached edge was found from
        if self._needs_cov:
            self._cov = np.zeros((n, m))
            self._hist = deque([(self.t, self._cov.copy())])

    # -- geometry helpers -------------------------------------------------------------
    def _next_entry(self, r, x, skip=0.0):
        """Return (unrolled x of the next entering edge after ``x + skip``, interval)."""
        st = self._st[r]
        if not st:
            return math.inf, -1
        L = self._L[r]
        y = x + skip
        laps = math.floor(y / L)
        p = y - laps * L
        i = bisect_right(st, p)
        if i == len(st):
            return y - p + L + st[0], 0
        return y - p + st[i], i

    def _zone_entry(self, r, s):
        """Return the distance from robot r to its next entry into zone s and its length."""
        iv = self._zone_iv[r].get(s)
        if not iv:
            return math.inf, math.inf
        L = self._L[r]
        p = self.x[r] % L
        if len(iv) == 1:
            return (iv[0][0] - p) % L, iv[0][1]
        return min(((a - p) % L, ln) for a, ln in iv)

    @property
    def next_release_x(self):
        """Unrolled position at which each robot lowers its next flag (``inf`` if none)."""
        return [min(h.values()) if h else math.inf for h in self.held]

    @property
    def waiting_mask(self):
        """Whether each robot is waiting at an entering edge."""
        return [w is not None for w in self.waiting]

    def deadlock_edges(self):
        """Return the deadlock graph's edges ``[(r, r'), ...]``."""
        return [(r, k) for r, k in enumerate(self.waits_for) if k >= 0]

    def zone_holders(self):
        """Return the robot holding each zone's flag (-1 when lowered)."""
        return list(self.flag)

    # -- coverage ---------------------------------------------------------------------
    def _accumulate(self, t, x_prev):
        dt = t - self.t
        if dt <= 0:
            return
        for r in range(self.n):
            self._cov[r] += dt * self.timing.covers(r, x_prev[r])
        self._hist.append((t, self._cov.copy()))
        if self.window_s is not None:
            while len(self._hist) > 2 and self._hist[1][0] <= t - self.window_s:
                self._hist.popleft()

    def _internal_coverage(self):
        if self.window_s is None:
            return self._cov, self.t - self.t0
        t_old, c_old = self._hist[0]
        return self._cov - c_old, min(self.t - t_old, self.window_s)

    # -- Algorithm 8 ------------------------------------------------------------------
    def _decide(self, r, s, entry_x, exit_x, coverage):
        """Run the stopping policy for robot r at zone s; return the chosen option."""
        n = self.n
        tm = self.timing
        x = self.x
        te = [math.inf] * n
        tx = [math.inf] * n
        te[r] = tm.travel_time_scalar(r, x[r], entry_x - x[r])
        tx[r] = tm.travel_time_scalar(r, x[r], exit_x - x[r])
        dist = {}
        conf = False
        vmax = tm.max_speeds
        for k in range(n):
            if k == r:
                continue
            d, ln = self._zone_entry(k, s)
            if d < math.inf:
                dist[k] = (d, ln)
                if d >= vmax[k] * tx[r]:
                    # k cannot reach the zone before r has left it (it needs at least
                    # d / v_max): no conflict, and its exact T_enter is not needed.
                    te[k] = d / vmax[k]
                    continue
                te[k] = tm.travel_time_scalar(k, x[k], d)
                if tx[r] > te[k]:
                    conf = True
                    tx[k] = tm.travel_time_scalar(k, x[k], d + ln)
        if not conf:
            return CONTINUE
        if self.policy == 'greedy':
            ranked = rank_greedy(r, n)
        elif self.policy == 'min_time':
            ranked, _ = rank_min_time(r, te, tx, continue_cost=self.continue_cost)
        else:
            if coverage is None:
                tau, elapsed = self._internal_coverage()
            elif callable(coverage):
                tau, elapsed = coverage()
            else:
                tau, elapsed = coverage
            m = self.phi.size
            tce = np.zeros((n, m))
            tcx = np.zeros((n, m))
            cov = np.zeros((n, m), dtype=bool)
            tce[r] = tm.coverage_between(r, x[r], entry_x - x[r])
            tcx[r] = tm.coverage_between(r, x[r], exit_x - x[r])
            cov[r] = tm.covers(r, entry_x - self.stop_gap)
            for k in _conflicts(r, te, tx):
                d, ln = dist[k]
                tce[k] = tm.coverage_between(k, x[k], d)
                tcx[k] = tm.coverage_between(k, x[k], d + ln)
                cov[k] = tm.covers(k, x[k] + d - self.stop_gap)
            ranked, _ = rank_all_time(
                r, te, tx, phi=self.phi, c=self.c, tau=tau, elapsed=float(elapsed),
                tc_enter=tce, tc_exit=tcx, covers_edge=cov, form=self.all_time_form,
                combine=self.all_time_combine)
        return choose_option(ranked, r, self.waits_for)

    def _walk(self, r, adv, coverage):
        """Process the entering edges in robot r's swept arc; return its allowed advance."""
        x0 = self.x[r]
        limit = x0 + adv
        cur = x0
        skip = 0.0
        while True:
            # After an edge is handled, look strictly past it (1 nm; intervals of one
            # robot are at least min_gap apart) so rounding cannot return it again.
            e_x, k = self._next_entry(r, cur, skip)
            skip = 1e-9
            if e_x > limit:
                self.waiting[r] = None
                return adv
            s = self._zn[r][k]
            exit_x = e_x + self._ln[r][k]
            holder = self.flag[s]
            if holder == r:
                self.held[r][s] = max(self.held[r][s], exit_x)
                cur = e_x
                continue
            if holder >= 0:
                # Algorithm 8 line 2: stop; the conceptual edge to the holder (who moves
                # inside the zone) is drawn unless a stale edge would make it a cycle.
                opt = holder if not creates_cycle(self.waits_for, r, holder) else None
            else:
                opt = self._decide(r, s, e_x, exit_x, coverage)
                self.decisions += 1
            if opt == CONTINUE:
                self.flag[s] = r
                self.held[r][s] = exit_x
                self.waits_for[r] = -1
                cur = e_x
                continue
            if self.waiting[r] is None or self.waiting[r][0] != s:
                self.stops[r] += 1
                self._seq += 1
                self.waiting[r] = (s, e_x, self._seq)
            self.waits_for[r] = -1 if opt is None else opt
            return max(0.0, min(adv, e_x - self.stop_gap - x0))

    def step(self, t, advances, *, positions=None, progress=None, coverage=None):
        """
        Advance the arbiter by one control period and return each robot's allowance.

        Parameters
        ----------
        t : float
            Current time [s] (non-decreasing).
        advances : (N,) array_like
            Distance each robot would travel in this period under its speed profile [m].
        positions : (N,) array_like, optional
            Current arc lengths on the paths [m], used when ``progress`` is not given:
            the motion since the last call is their wrapped difference in
            ``(-L/2, L/2]`` (so call at least every half lap; small backward jitter is
            allowed).
        progress : (N,) array_like, optional
            Current unrolled arc lengths [m] (preferred; e.g. from a simulator).
        coverage : (N, m) array and float, or callable, optional
            Coverage history for All-Time / Time-Window (see class notes).

        Returns
        -------
        StepResult

        """
        n = self.n
        adv = np.asarray(advances, dtype=float).reshape(n).tolist()
        if not min(adv) >= 0 or not max(adv) < math.inf:
            raise ValueError(f'advances: must be finite and >= 0, got {adv}')
        if progress is not None:
            x = np.asarray(progress, dtype=float).reshape(n).tolist()
        elif positions is not None:
            p = np.asarray(positions, dtype=float).reshape(n)
            x = []
            for r in range(n):
                L = self._L[r]
                d = (p[r] - self.x[r] % L + L / 2) % L - L / 2
                x.append(self.x[r] + float(d))
        else:
            raise ValueError('step: give positions or progress')
        if self._needs_cov and coverage is None:
            self._accumulate(float(t), self.x)
        out = self.step_lists(float(t), adv, x, coverage)
        go = [o >= a for o, a in zip(out, adv)]
        return StepResult(
            advance=np.array(out), go=np.array(go),
            stop_at=np.array([math.inf if g else xr + o for g, xr, o in zip(go, x, out)]))

    def step_lists(self, t, adv, x, coverage=None):
        """
        Run :meth:`step` on plain lists without validation (the simulator's fast path).

        Parameters
        ----------
        t : float
            Time [s].
        adv : list of float
            Requested advances [m].
        x : list of float
            Unrolled positions [m].
        coverage : optional
            As in :meth:`step`.

        Returns
        -------
        list of float
            Allowed advances [m].

        """
        n = self.n
        self.x = x
        self.t = t
        # Algorithm 7: lower the flags of zones whose exit edge has been passed.
        lowered = set()
        for r in range(n):
            h = self.held[r]
            if h:
                for s, ex in list(h.items()):
                    if x[r] >= ex:
                        del h[s]
                        if self.flag[s] == r:
                            self.flag[s] = -1
                            lowered.add(s)
        out = list(adv)
        # Situation 2 of Algorithm 8: robots waiting at a zone whose flag was lowered,
        # in arrival order; then robots whose swept arc reaches an entering edge,
        # nearest (in time) first. Other waiting robots hold at their edge.
        woken = []
        arriving = []
        for r in range(n):
            w = self.waiting[r]
            if w is not None:
                if w[0] in lowered:
                    woken.append((w[2], r))
                else:
                    out[r] = max(0.0, min(adv[r], w[1] - self.stop_gap - x[r]))
                continue
            if self._ne_from[r] <= x[r] < self.next_entry_x[r]:
                e_x = self.next_entry_x[r]
            else:
                e_x = self._next_entry(r, x[r])[0]
            if e_x <= x[r] + adv[r]:
                arriving.append(((e_x - x[r]) / max(adv[r], 1e-300), r))
        for _, r in sorted(woken):
            out[r] = self._walk(r, adv[r], coverage)
        for _, r in sorted(arriving):
            out[r] = self._walk(r, adv[r], coverage)
        ne = self.next_entry_x
        for r in range(n):
            xr = x[r] + out[r]
            if not (self._ne_from[r] <= xr < ne[r]):   # the cached edge is still ahead
                ne[r] = self._next_entry(r, xr)[0]
                self._ne_from[r] = xr
        return out
