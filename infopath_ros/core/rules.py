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
The rules of one step that the simulator and the nodes share, one copy each.

``core.engine.Team.step`` applies them to the whole team at once, the nodes to one
robot (or, for the phase, to the team's laps they read): the laps and the phase of a
step (SPEC §8), the learning weight ``w_r`` and the measurement integrals (4.11)-(4.12),
the speed a robot flies now and the waypoint speed cap (SPEC §8), the persistent switch
(3.4)/(5.4) on the margin gradient, the margin guard's "segments near the blamed
points", and the locational cost ``H`` (4.2) and ``V`` (4.19).

Each function computes with the same operations on a team's arrays as on one robot's,
and all but ``H`` and ``V`` reduce only along a robot's own rows or a waypoint's own
entries, so a node's result is the simulator's row of it bit for bit, given the same
inputs. ``H`` and ``V`` of the team are the sums of the robots' shares to rounding (the
sum runs in another order).
"""

import numpy as np

from .accumulation import persistent_switch
from .paths import steps_before_reaching

#: The phases of a run (SPEC §8), in their order.
PHASES = ('learning', 'shaping', 'done')


def completed_laps(reached, sizes):
    """
    Return the laps each robot has completed: waypoints reached over its path's size.

    A lap of a closed path of ``n_r`` waypoints is ``n_r`` waypoints reached
    (``core.paths.advance_along`` counts them); the phase (SPEC §8) reads these.

    Parameters
    ----------
    reached : (N,) array_like of int, or int
        Waypoints reached since the start.
    sizes : (N,) array_like of int, or int
        Waypoints of each path, ``>= 1``.

    Returns
    -------
    (N,) ndarray of int, or int

    """
    return reached // sizes


def learning_done(laps, learning_laps):
    """
    Return whether the learning phase is over: every robot has flown ``learning_laps``.

    SPEC §8: the team learns on its fixed paths until each robot has travelled them
    ``learning_laps`` times; path shaping starts at the first step where that holds.

    Parameters
    ----------
    laps : (N,) array_like of int
        Completed laps of every robot at the step.
    learning_laps : int
        Laps each robot learns, ``>= 0``.

    Returns
    -------
    bool

    """
    return bool(np.min(laps) >= learning_laps)


def phase_of_step(k, laps, shaping_start, *, learning_laps, shaping_steps):
    """
    Return the phase of step ``k`` and the step shaping started at (SPEC §8).

    Learning while some robot has flown fewer than ``learning_laps`` laps; shaping starts
    at the first step ``K_L`` where every robot has (:func:`learning_done`), and lasts
    ``shaping_steps`` steps (``K_L <= k < K_L + shaping_steps``); then ``'done'``: the
    paths stay. Once shaping has started the phase is a count of steps and ``laps`` is
    not read.

    Parameters
    ----------
    k : int
        The step.
    laps : (N,) array_like of int or None
        Every robot's completed laps at step ``k``; only read while ``shaping_start`` is
        None.
    shaping_start : int or None
        ``K_L`` if known (from an earlier step), else None.
    learning_laps, shaping_steps : int
        The scenario's ``phases``.

    Returns
    -------
    phase : str
        One of :data:`PHASES`.
    shaping_start : int or None
        ``K_L``: the given one, ``k`` if shaping starts at ``k``, None while learning.

    """
    if shaping_start is None:
        if not learning_done(laps, learning_laps):
            return 'learning', None
        shaping_start = int(k)
    return ('shaping' if k - shaping_start < shaping_steps else 'done'), shaping_start


def learning_weight(laps, *, w, learning_laps):
    """
    Return the data weight ``w_r`` of SPEC §4 for each robot in the learning phase.

    ``w_r = w`` while robot ``r`` has flown fewer than ``learning_laps`` laps, else 0 (a
    robot that has learned waits for the others with ``w_r = 0``). In path shaping every
    ``w_r`` is 0; the caller knows the phase.

    Parameters
    ----------
    laps : (N,) array_like of int
        Completed laps.
    w : float
        The weight ``w > 0``.
    learning_laps : int

    Returns
    -------
    (N,) ndarray

    """
    return np.where(np.asarray(laps) < learning_laps, w, 0.0)


def measurement_update(Lam, lam, param_err, k, phi, a_hat, w_r, dt):
    """
    Integrate one step of the data (4.11)-(4.12) and of the integral parameter error.

    ``Lambda_r += dt w_r K K^T``, ``lambda_r += dt w_r K phi`` and
    ``INT w_r (phi_hat_r(p_r) - phi(p_r))^2 dt`` (SPEC §5) += ``dt w_r (K . a_hat_r -
    phi)^2``, with ``K = K(p_r)`` and ``phi = phi(p_r)`` measured at the robot's position.

    Parameters
    ----------
    Lam : (N, m, m) ndarray
        ``Lambda_r`` [s] (the basis is dimensionless).
    lam : (N, m) ndarray
        ``lambda_r`` [field units s].
    param_err : (N,) ndarray
        The integral parameter error so far [field units^2 s].
    k : (N, m) ndarray
        The basis at each robot's position.
    phi : (N,) ndarray
        The measurements [field units].
    a_hat : (N, m) ndarray
        The estimates before the step.
    w_r : (N,) ndarray
        Data weights (:func:`learning_weight`).
    dt : float
        Step [s].

    Returns
    -------
    Lam, lam, param_err : ndarray
        New arrays of the input shapes.

    """
    w_r = np.asarray(w_r, dtype=float)
    param_err = param_err + dt * w_r * (np.einsum('rm,rm->r', k, a_hat) - phi) ** 2
    Lam = Lam + dt * w_r[:, None, None] * k[:, :, None] * k[:, None, :]
    lam = lam + dt * w_r[:, None] * k * phi[:, None]
    return Lam, lam, param_err


def current_speed(segment_speed, target, offsets):
    """
    Return the speed each robot flies now: that of the segment ending at its target.

    A robot heading for waypoint ``target`` flies segment ``target - 1 -> target``, whose
    speed is the profile's entry ``target - 1`` (cyclically, SPEEDLP §3: one speed per
    segment, indexed by its start).

    Parameters
    ----------
    segment_speed : (n,) array_like
        Every robot's segment speeds, concatenated [m/s].
    target : (N,) array_like of int
        Each robot's target waypoint (an index into its own path).
    offsets : (N + 1,) array_like of int
        Robot ``r`` owns entries ``offsets[r]:offsets[r + 1]``.

    Returns
    -------
    (N,) ndarray
        [m/s].

    """
    off = np.asarray(offsets)
    return np.asarray(segment_speed)[off[:-1] + (np.asarray(target) - 1) % np.diff(off)]


def cap_waypoint_speed(u, vmax):
    """
    Scale the waypoint velocities down to at most ``vmax`` (SPEC §8).

    The waypoints must not outrun the robot (Algorithm 1): ``u_i <- u_i min(1, vmax_i /
    ||u_i||)``, with ``vmax`` the ``waypoint_speed_ratio`` times the speed the robot
    flies now (:func:`current_speed`). A positive rescaling keeps each ``u_i`` a descent
    direction of (2.17), so ``V`` stays non-increasing.

    Parameters
    ----------
    u : (n, 2) ndarray
        Waypoint velocities (2.17)/(4.10) [m/s].
    vmax : float or (n,) array_like
        Cap per waypoint [m/s], ``> 0``.

    Returns
    -------
    (n, 2) ndarray
        The capped velocities (a new array).

    """
    speed = np.linalg.norm(u, axis=1)
    return u * np.minimum(1.0, vmax / np.maximum(speed, 1e-300))[:, None]


def shaping_moves(shaping_index, shaping_every):
    """
    Return whether the waypoints move on a step: the multi-rate schedule's move rule.

    With ``phases.shaping_every = P`` the waypoints move on the shaping steps ``0, P, 2P,
    ...`` only, each move as far as ``P`` held steps (``core.engine.held_cell_block``); the
    partition, the switch, the margin guard and the collision filter run on those steps
    only. ``core.engine.Team.step``, the path controllers and the collision arbiter all
    ask this one function, so the simulator and the graph move on the same steps.

    Parameters
    ----------
    shaping_index : int or None
        The step's index within shaping (0 on the first shaping step); None outside
        shaping (learning, or the final 'done' step), where nothing moves.
    shaping_every : int
        ``P >= 1``.

    Returns
    -------
    bool

    """
    return shaping_index is not None and shaping_index % shaping_every == 0


def profile_solved(k, profile_every):
    """
    Return whether step ``k`` solves the speed LP: the multi-rate schedule's profile rule.

    With ``persistent.profile_every = Q`` LP-S (SPEEDLP §3.2) is solved after steps
    ``Q, 2Q, ...`` of the simulator (``Team.step`` counts the steps done), i.e. on the
    graph's steps ``k`` with ``k % Q == 0``; in between the profile of the last solve is
    flown. The simulator, the persistent nodes and the collision arbiter (which reads
    the estimates of those steps) ask this one function.

    Parameters
    ----------
    k : int
        The step (the simulator: steps done).
    profile_every : int
        ``Q >= 1``.

    Returns
    -------
    bool

    """
    return k % profile_every == 0


def laps_not_done_until(k, pos, target, reached, path, top_speed, *, learning_laps, dt):
    """
    Return the last step up to which a robot surely has not flown its learning laps.

    Shaping starts at the first step ``K_L`` where every robot has flown
    ``learning_laps`` laps (:func:`phase_of_step`), i.e. reached ``learning_laps n_r``
    waypoints. A robot that has reached ``reached`` at step ``k`` cannot have reached the
    rest before ``k + s`` (:func:`core.paths.steps_before_reaching`, at its top speed),
    so it has not flown its laps at any step up to ``k + s - 1``, and at ``k`` itself.
    Decision: a bound from the kinematics alone (no prediction of the speeds or of the
    arbiter's holds), so it holds whatever happens next; the paths are fixed while
    learning. Each follower publishes it (``lap_status``) as a held message, so that the
    path controllers learn every robot's laps from a message per hold instead of every
    robot's progress every step (:func:`shaping_no_earlier`).

    Parameters
    ----------
    k : int
        The step.
    pos : (2,) array_like
        The robot's position at step ``k`` [m].
    target, reached : int
        The waypoint it heads for and the waypoints it has reached.
    path : (n, 2) ndarray
        Its path.
    top_speed : float
        The fastest it flies [m/s] (``v_max`` with persistent sensing); 0: unknown.
    learning_laps : int
        Laps each robot learns.
    dt : float
        The step [s].

    Returns
    -------
    int or None
        ``>= k``; None if the robot has flown its laps at step ``k``.

    """
    need = learning_laps * len(path) - int(reached)
    if need <= 0:
        return None
    if top_speed <= 0:
        return int(k)
    s = steps_before_reaching(pos, target, path, need, float(top_speed), dt)
    return int(k) + max(s - 1, 0)


def shaping_no_earlier(k, not_done_until):
    """
    Return a step before which path shaping cannot start, from every robot's lap status.

    ``not_done_until``: for every robot that has not flown its laps at step ``k``, the
    last step up to which it surely has not (:func:`laps_not_done_until`). All must have
    flown theirs at ``K_L``, so ``K_L >= max_r (not_done_until_r + 1)``; ``k`` if none
    is given. The held messages of the learning phase hold up to it
    (:func:`path_held_until`) instead of one step.
    """
    return max([int(k)] + [int(u) + 1 for u in not_done_until])


def path_held_until(k, shaping_start, *, shaping_every, shaping_steps, no_earlier=None):
    """
    Return the last step the path of step ``k`` holds for on the schedule (held messages).

    The waypoints move next on the first move step ``m >= k`` (:func:`shaping_moves`),
    which makes the path of ``m + 1``; so the path of step ``k`` is the path of every step
    up to ``m``, and up to the final step ``K_L + shaping_steps`` when no move is left
    (nothing moves after it). While ``shaping_start`` is unknown (learning) the first
    move is the shaping start ``K_L``, which is not before ``no_earlier``
    (:func:`shaping_no_earlier`): up to that step, or ``k`` alone without it. At
    ``shaping_every = 1`` every shaping step moves, so ``k`` alone there too. The path
    controllers publish ``waypoints`` with it and the persistent nodes bound their
    profile's hold by it (``ros.lockstep``, held messages).
    """
    if shaping_start is None:
        return int(max(k, no_earlier if no_earlier is not None else k))
    final = shaping_start + shaping_steps
    i = max(int(k) - shaping_start, 0)
    m = shaping_start + -(-i // shaping_every) * shaping_every
    return int(max(min(m, final), k))


def zero_b_held_until(k, shaping_start, *, shaping_every, shaping_steps, no_earlier=None):
    """
    Return the last step the ``b_r = 0`` of a step ``k`` that moves nothing holds for.

    ``b_r`` (4.14) is 0 on every step that does not move the waypoints, up to the step
    before the next move step (:func:`path_held_until`, with ``no_earlier`` while
    learning); on the final step nothing is computed, so at most the one before it.
    ``k`` alone while learning without ``no_earlier``. Not for a move step, whose ``b_r``
    is its own.
    """
    if shaping_start is None and no_earlier is None:
        return int(k)
    m = path_held_until(int(k) + 1, shaping_start, shaping_every=shaping_every,
                        shaping_steps=shaping_steps, no_earlier=no_earlier)
    return int(max(m - 1, k))


def profile_held_until(k, profile_every):
    """
    Return the last step the profile solved (or kept) at step ``k`` holds for.

    The step before the next solve, ``(k // Q + 1) Q - 1`` (:func:`profile_solved`);
    ``k`` at ``Q = 1``.
    """
    return (int(k) // profile_every + 1) * profile_every - 1


def switch_moves(grad, u, state, t, tau_dwell):
    """
    Return which waypoints the persistent switch (3.4)/(5.4) lets move, and its new state.

    ``I_i = 0`` where ``(dS_hat/dp_i) . u_i < 0`` and the dwell time has passed
    (``core.accumulation.persistent_switch``), with the directional derivative formed
    from the margin gradient of SPEEDLP §5.3.

    Parameters
    ----------
    grad : (n, 2) ndarray
        ``dS_hat/dp_i`` [field units / (s m)].
    u : (n, 2) ndarray
        The capped velocities [m/s].
    state : SwitchState
        The switches after the previous step.
    t : float
        Time [s].
    tau_dwell : float
        Dwell time [s].

    Returns
    -------
    moving : (n,) ndarray of bool
        ``I_i = 1``.
    state : SwitchState

    """
    on, state = persistent_switch(np.einsum('ic,ic->i', grad, u), state, t, tau_dwell)
    return on > 0, state


def segments_near(old, new, points, radius, nxt, prv):
    """
    Return the waypoints one of whose two segments, before or after the move, reaches ``points``.

    The margin guard (beyond the thesis, ``core.engine.Team._guard``; SPEEDLP §5.3 names
    the discrete-time drop it catches) stops these: segment ``i -> nxt[i]`` reaches a
    point ``q`` when its distance to ``q`` is at most ``radius`` (with a relative
    tolerance of 1e-9), and waypoint ``i`` owns segments ``prv[i] -> i`` and ``i ->
    nxt[i]``, on the old and on the moved path.

    Parameters
    ----------
    old, new : (n, 2) ndarray
        Waypoints before and after the move [m].
    points : (P, 2) ndarray
        The points of interest to reach [m].
    radius : float
        Footprint radius [m].
    nxt, prv : (n,) int ndarray
        Each waypoint's successor and predecessor on its closed path.

    Returns
    -------
    (n,) ndarray of bool

    """
    near = np.zeros(len(old), dtype=bool)
    for p in (old, new):
        a, b = p, p[nxt]
        ab = b - a
        den = np.maximum((ab ** 2).sum(axis=1), 1e-300)
        ap = points[:, None, :] - a[None, :, :]
        t = np.clip((ap * ab[None]).sum(axis=2) / den[None], 0.0, 1.0)
        d2 = ((ap - t[..., None] * ab[None]) ** 2).sum(axis=2)
        seg_hit = np.any(d2 <= (radius * (1 + 1e-9)) ** 2, axis=0)   # segment i: i -> i+1
        near |= seg_hit | seg_hit[prv]
    return near


def locational_cost(kq, kl, km, p, p_next, a, *, W_s, W_n):
    """
    Return the locational cost ``H`` (4.2) of waypoints from their cell moments.

    ``H = sum_i (W_s / 2) (kq_i - 2 p_i . kl_i + |p_i|^2 km_i) . a + (W_n / 2)
    |p_{i+1} - p_i|^2``: the sensing term ``INT_{V_i} ||q - p_i||^2 phi`` expanded in
    the moments of ``K`` over each cell, evaluated with the parameters ``a`` (the true
    ones for SPEC §5). Over a team's waypoints it is ``H``; over one robot's, its share.

    Parameters
    ----------
    kq : (n, m) ndarray
        ``INT_{V_i} |q|^2 K dq`` [m^4].
    kl : (n, 2, m) ndarray
        ``INT_{V_i} q K^T dq`` [m^3].
    km : (n, m) ndarray
        ``INT_{V_i} K dq`` [m^2].
    p, p_next : (n, 2) ndarray
        Waypoints and their successors on their paths [m].
    a : (m,) ndarray
        Parameters of ``phi = K^T a``.
    W_s, W_n : float
        Weights of (2.1).

    Returns
    -------
    float

    """
    second = kq - 2.0 * np.einsum('ic,icm->im', p, kl) + (p ** 2).sum(axis=1)[:, None] * km
    sensing = 0.5 * W_s * float((second @ a).sum())
    path = 0.5 * W_n * float(((p_next - p) ** 2).sum())
    return sensing + path


def lyapunov(H, a_hat, a_true, Gamma):
    """
    Return ``V = H + (1/2) sum_r a_tilde_r^T Gamma^-1 a_tilde_r`` (2.25)/(4.19), SPEC §5.

    Parameters
    ----------
    H : float
        :func:`locational_cost` with the true parameters.
    a_hat : (m,) or (N, m) ndarray
        Estimates (one robot's, or every robot's).
    a_true : (m,) ndarray
        True parameters; ``a_tilde = a_hat - a_true``.
    Gamma : (m,) ndarray
        Diagonal of the adaptation gain.

    Returns
    -------
    float

    """
    a_tilde = a_hat - a_true
    return H + 0.5 * float((a_tilde ** 2 / Gamma).sum())
