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
The accumulation field of persistent sensing and the persistent controller's switch.

Implements SPEC §6: the field (6.1) at the POIs, integrated exactly on a time grid with
the Lindley closed form of SPEEDLP §5.2; robot positions along a closed polyline under
a piecewise-constant (per segment) periodic speed profile; and the switching rule
(3.4)/(5.4) with its dwell time.

Time is in seconds, positions in metres (ENU), the field in field units.
"""

from dataclasses import dataclass

import numpy as np

from .errors import ConfigError

__all__ = [
    'SwitchState', 'coverage_indicators', 'persistent_switch', 'positions_on_path',
    'simulate_accumulation', 'simulate_profiles',
]


def _finite(arr, name):
    if not np.all(np.isfinite(arr)):
        raise ConfigError(name, 'NaN or inf', 'must be finite')


def positions_on_path(waypoints, speeds, times, *, time_offset=0.0):
    """
    Return the position of a robot flying a closed polyline at constant speed per segment.

    The robot is at waypoint 0 at time ``-time_offset`` and flies segment ``j`` (waypoint
    ``j`` to ``j + 1``, wrapping) at ``speeds[j]``; the motion is periodic with period
    ``T = sum_j l_j / v_j`` (SPEEDLP §1.2).  Zero-length segments take no time.

    Parameters
    ----------
    waypoints : (n, 2) array_like
        Closed path [m], ``n >= 3``.
    speeds : float or (n,) array_like
        Speed on each segment [m/s], ``> 0``.
    times : (K,) array_like
        Query times [s].
    time_offset : float, keyword-only
        Phase of the robot [s]: the position at ``t`` is the one at ``t + time_offset``
        of the zero-phase motion.

    Returns
    -------
    (K, 2) ndarray
        Positions [m].

    """
    w = np.asarray(waypoints, dtype=float)
    if w.ndim != 2 or w.shape[1] != 2 or w.shape[0] < 3:
        raise ConfigError('waypoints', f'shape {w.shape}', 'expected (n, 2) with n >= 3')
    _finite(w, 'waypoints')
    v = np.broadcast_to(np.asarray(speeds, dtype=float), (w.shape[0],))
    _finite(v, 'speeds')
    if np.any(v <= 0):
        raise ConfigError('speeds', float(v[v <= 0][0]), 'speeds must be > 0')
    t = np.asarray(times, dtype=float).reshape(-1)
    _finite(t, 'times')
    e = np.roll(w, -1, axis=0) - w
    seg_len = np.hypot(e[:, 0], e[:, 1])
    seg_t = seg_len / v
    period = float(seg_t.sum())
    if period <= 0:
        raise ConfigError('waypoints', 'all equal', 'the path has zero length')
    t_start = np.concatenate([[0.0], np.cumsum(seg_t)[:-1]])
    tau = np.mod(t + float(time_offset), period)
    # side='right' skips zero-duration (zero-length) segments.
    j = np.clip(np.searchsorted(t_start, tau, side='right') - 1, 0, w.shape[0] - 1)
    frac = np.where(seg_t[j] > 0, (tau - t_start[j]) / np.where(seg_t[j] > 0, seg_t[j], 1.0),
                    0.0)
    return w[j] + np.clip(frac, 0.0, 1.0)[:, None] * e[j]


def coverage_indicators(positions, pois, rho):
    """
    Return which robot footprint covers which POI (``||q_i - p_r|| <= rho``, SPEC §6).

    Parameters
    ----------
    positions : (K, N, 2) or (K, 2) array_like
        Robot positions over time [m]; ``(K, 2)`` means one robot.
    pois : (m, 2) array_like
        POIs [m].
    rho : float or (N,) array_like
        Footprint radius [m], ``> 0``.

    Returns
    -------
    (K, N, m) ndarray of bool
        Coverage indicators.

    """
    x = np.asarray(positions, dtype=float)
    if x.ndim == 2:
        x = x[:, None, :]
    if x.ndim != 3 or x.shape[2] != 2:
        raise ConfigError('positions', f'shape {x.shape}', 'expected (K, N, 2) or (K, 2)')
    q = np.asarray(pois, dtype=float)
    if q.ndim != 2 or q.shape[1] != 2 or q.shape[0] == 0:
        raise ConfigError('pois', f'shape {q.shape}', 'expected a non-empty (m, 2) array')
    r = np.broadcast_to(np.asarray(rho, dtype=float), (x.shape[1],))
    if not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise ConfigError('rho', rho, 'the footprint radius must be finite and > 0')
    d2 = np.sum((x[:, :, None, :] - q[None, None, :, :]) ** 2, axis=-1)
    return d2 <= (r ** 2)[None, :, None]


def _broadcast_consumption(c, n, m):
    """
    Return the consumption rates ``c_{r,i}`` of (6.1) as an ``(n, m)`` array (robot, POI).

    Accepted: a scalar (every robot, every POI), ``(n,)`` (one rate per robot), ``(m,)``
    when ``n == 1`` (one robot, a rate per POI) or ``(n, m)``. Only the shape is checked;
    the callers check the values (the field allows ``c = 0``, the speed LPs need ``c > 0``).
    """
    cc = np.asarray(c, dtype=float)
    if cc.ndim == 0:
        cc = np.full((n, m), float(cc))
    elif cc.ndim == 1 and cc.shape[0] == n:
        cc = np.repeat(cc[:, None], m, axis=1)
    elif cc.ndim == 1 and n == 1 and cc.shape[0] == m:
        cc = cc[None, :]
    if cc.shape != (n, m):
        raise ConfigError('c', f'shape {cc.shape}', f'expected a scalar, ({n},) or ({n}, {m})')
    return cc


def _consumption_matrix(c, n, m):
    cc = _broadcast_consumption(c, n, m)
    _finite(cc, 'c')
    if np.any(cc < 0):
        raise ConfigError('c', float(cc[cc < 0][0]), 'consumption rates must be >= 0')
    return cc


def simulate_accumulation(phi, c, covered, dt, *, z0=0.0, chunk_size=8192):
    """
    Integrate the accumulation field (6.1) exactly on a uniform time grid.

    Step ``k`` covers ``[k dt, (k + 1) dt)`` with the coverage ``covered[k]`` held
    constant, so the rate ``x_k / dt = phi - sum_r c_r 1[covered]`` is constant in the step
    and the projected dynamics ``[.]^+_Z`` are exactly the discrete Lindley recursion
    ``Z_k = max(0, Z_(k-1) + x_k)``.  It is evaluated with the closed form of SPEEDLP §5.2,
    ``Z_k = A_k - min(-Z_0, min_(j<=k) A_j)``, ``A_k = sum_(l<=k) x_l`` (``cumsum`` plus
    ``minimum.accumulate``), chunk by chunk, carrying ``Z`` over (each chunk restarts
    ``A`` at 0, which keeps the round-off of long runs at the chunk's scale).

    Parameters
    ----------
    phi : (m,) array_like
        Production rate at each POI [field units / s]; negative values are allowed (the
        field then decays to and stays at 0).
    c : float, (N,) or (N, m) array_like
        Consumption rates [field units / s], ``>= 0``.
    covered : (K, N, m) or (K, m) array_like of bool
        Coverage indicators per step (``(K, m)`` means one robot).
    dt : float
        Step [s], ``> 0``.
    z0 : float or (m,) array_like, keyword-only
        Initial field, ``>= 0``.
    chunk_size : int, keyword-only
        Steps per vectorised chunk (memory ``chunk_size * m`` floats).

    Returns
    -------
    (K + 1, m) ndarray
        ``Z`` at times ``0, dt, ..., K dt`` (row 0 is ``z0``).

    """
    p = np.asarray(phi, dtype=float).reshape(-1)
    _finite(p, 'phi')
    m = p.size
    cov = np.asarray(covered)
    if cov.ndim == 2:
        cov = cov[:, None, :]
    if cov.ndim != 3 or cov.shape[2] != m:
        raise ConfigError('covered', f'shape {cov.shape}', f'expected (K, N, {m}) or (K, {m})')
    cc = _consumption_matrix(c, cov.shape[1], m)
    if not (np.isfinite(dt) and dt > 0):
        raise ConfigError('dt', dt, 'must be > 0')
    z = np.broadcast_to(np.asarray(z0, dtype=float), (m,)).copy()
    _finite(z, 'z0')
    if np.any(z < 0):
        raise ConfigError('z0', float(z[z < 0][0]), 'the field is >= 0')
    chunk_size = int(chunk_size)
    if chunk_size < 1:
        raise ConfigError('chunk_size', chunk_size, 'must be >= 1')
    n_steps = cov.shape[0]
    out = np.empty((n_steps + 1, m))
    out[0] = z
    for k0 in range(0, n_steps, chunk_size):
        blk = cov[k0:k0 + chunk_size].astype(float)
        x = dt * (p[None, :] - np.einsum('krm,rm->km', blk, cc))
        acc = np.cumsum(x, axis=0)
        low = np.minimum(np.minimum.accumulate(acc, axis=0), -z[None, :])
        zz = np.maximum(acc - low, 0.0)        # >= 0 in exact arithmetic; clip round-off
        out[k0 + 1:k0 + 1 + zz.shape[0]] = zz
        z = zz[-1]
    return out


def simulate_profiles(paths, speeds, pois, phi, c, rho, *, t_end, dt, time_offsets=None,
                      z0=0.0, chunk_size=8192):
    """
    Simulate the field (6.1) while every robot flies its periodic speed profile.

    Robot positions are sampled at the **midpoint** of each step (``positions_on_path``),
    coverage is held over the step, and the field is integrated with
    ``simulate_accumulation``.  Memory stays ``O(chunk_size * N * m)``.

    Parameters
    ----------
    paths : list of (n_r, 2) array_like
        Closed paths [m].
    speeds : list of (n_r,) array_like
        Speed per segment [m/s].
    pois : (m, 2) array_like
        POIs [m].
    phi : (m,) array_like
        True production rates.
    c : float, (N,) or (N, m) array_like
        Consumption rates.
    rho : float or (N,) array_like
        Footprint radius [m].
    t_end, dt : float, keyword-only
        Horizon and step [s].
    time_offsets : (N,) array_like, optional, keyword-only
        Phase of each robot [s] (``positions_on_path``); zeros by default.
    z0 : float or (m,) array_like, keyword-only
        Initial field.
    chunk_size : int, keyword-only
        Steps per chunk.

    Returns
    -------
    times : (K + 1,) ndarray
        ``0, dt, ..., K dt`` [s].
    Z : (K + 1, m) ndarray
        The field at those times.

    """
    if isinstance(paths, np.ndarray) and paths.ndim == 2:
        paths, speeds = [paths], [speeds]
    n = len(paths)
    if len(speeds) != n:
        raise ConfigError('speeds', f'{len(speeds)} entries', f'expected one per robot ({n})')
    offs = np.zeros(n) if time_offsets is None else np.asarray(time_offsets, dtype=float)
    if offs.shape != (n,):
        raise ConfigError('time_offsets', f'shape {offs.shape}', f'expected ({n},)')
    if not (np.isfinite(dt) and dt > 0):
        raise ConfigError('dt', dt, 'must be > 0')
    if not (np.isfinite(t_end) and t_end > 0):
        raise ConfigError('t_end', t_end, 'must be > 0')
    n_steps = int(round(t_end / dt))
    p = np.asarray(phi, dtype=float)
    z = np.broadcast_to(np.asarray(z0, dtype=float), p.shape).copy()
    rr = np.broadcast_to(np.asarray(rho, dtype=float), (n,))
    out = [z[None, :]]
    for k0 in range(0, n_steps, chunk_size):
        k = np.arange(k0, min(k0 + chunk_size, n_steps))
        tm = (k + 0.5) * dt
        pos = np.stack([positions_on_path(paths[r], speeds[r], tm, time_offset=offs[r])
                        for r in range(n)], axis=1)
        cov = coverage_indicators(pos, pois, rr)
        zz = simulate_accumulation(p, c, cov, dt, z0=z, chunk_size=chunk_size)[1:]
        out.append(zz)
        z = zz[-1]
    return np.arange(n_steps + 1) * dt, np.concatenate(out)


@dataclass(frozen=True)
class SwitchState:
    """
    Dwell-time state of the persistent controller's switches (SPEC (3.4)/(5.4)).

    Attributes
    ----------
    on : (n,) ndarray of bool
        Current ``I_i`` (True = the waypoint moves).
    t_up : (n,) ndarray
        Last time ``I_i`` switched from 0 to 1 [s]; ``-inf`` if never.

    """

    on: np.ndarray
    t_up: np.ndarray

    @classmethod
    def initial(cls, n):
        """
        Return the start state: every switch on, never switched up.

        With ``t_up = -inf`` a waypoint may be stopped at the first step (the dwell only
        protects a waypoint that was just switched back on).
        """
        return cls(np.ones(int(n), dtype=bool), np.full(int(n), -np.inf))


def persistent_switch(grad_dot_u, state, t, tau_dwell):
    """
    Apply the switching rule of the persistent informative controller.

    SPEC §6, (3.4)/(5.4)::

        I_i = 0  if  (dS_hat/dp_i) . u_i < 0  and  t - t_i^up > tau_dwell
        I_i = 1  otherwise

    ``t_i^up`` is updated to ``t`` whenever ``I_i`` switches from 0 to 1, so a waypoint
    just switched on keeps moving for at least ``tau_dwell``.  ``I_i = 0`` only ever
    happens with ``grad_dot_u < 0``; ``grad_dot_u = 0`` keeps the waypoint moving.

    One-sided derivative (Remark 3): where the arg-max POI changes the margin is not
    differentiable; the thesis uses the derivative at ``t + eps``.  Pass the
    directional derivative ``grad . u_i`` from ``speed_lp`` gradients: they are taken at
    the LP vertex HiGHS returns at the current waypoints, i.e. with the active set the
    motion is about to use; when the motion changes the active set, the next control
    step sees the new one.  That is the one-sided choice this rule implements.

    Parameters
    ----------
    grad_dot_u : (n,) array_like
        ``(dS_hat/dp_i) . u_i`` for each waypoint, e.g.
        ``np.einsum('ij,ij->i', grad, u)`` [field units / s^2].
    state : SwitchState
        State after the previous step (``SwitchState.initial(n)`` at the start).
    t : float
        Current time [s].
    tau_dwell : float
        Dwell time [s], ``>= 0`` (0.009 s with a 0.01 s step in the thesis).

    Returns
    -------
    I : (n,) ndarray of float
        ``I_i`` in ``{0, 1}``; the waypoint velocity is ``I_i u_i``.
    state : SwitchState
        The new state (the input is not modified).

    """
    g = np.asarray(grad_dot_u, dtype=float).reshape(-1)
    if not isinstance(state, SwitchState) or state.on.shape != g.shape:
        raise ConfigError('state', getattr(state, 'on', state),
                          f'expected a SwitchState for {g.size} waypoints')
    if np.any(np.isnan(g)):
        raise ConfigError('grad_dot_u', 'NaN', 'must not contain NaN')
    if not (np.isfinite(t)):
        raise ConfigError('t', t, 'must be finite')
    if not (np.isfinite(tau_dwell) and tau_dwell >= 0):
        raise ConfigError('tau_dwell', tau_dwell, 'must be >= 0')
    off = (g < 0) & (t - state.t_up > tau_dwell)
    on = ~off
    t_up = np.where(on & ~state.on, float(t), state.t_up)
    return on.astype(float), SwitchState(on, t_up)
