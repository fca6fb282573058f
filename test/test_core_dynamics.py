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
Tests of the quadrotor model and its PX4-like controller (``infopath_ros.core.dynamics``).

Cross-checks: the vertical small-step response against the matrix exponential of the
linear closed loop, free fall against the closed-form drag solution, ``constrain_xy``
against a brute-force search, and the yaw-rate feed-forward against finite differences.
"""

from infopath_ros.core import dynamics as dyn
from infopath_ros.core.errors import ConfigError
import numpy as np
import pytest
from scipy.linalg import expm

DT = 0.01


def _fly(state, setpoint, seconds, *, dt=DT, **kw):
    out = [state]
    for _ in range(int(round(seconds / dt))):
        out.append(dyn.step(out[-1], setpoint, dt, **kw))
    return out


@pytest.mark.parametrize('pos, yaw', [([0.0, 0.0, -5.0], 0.0), ([3.0, -7.0, -40.0], 2.5),
                                      ([-1.0, 2.0, -0.5], -1.2)])
def test_hover_at_trim_is_a_fixed_point(pos, yaw):
    s0 = dyn.initial_state(pos, yaw)
    assert not s0.landed
    traj = _fly(s0, dyn.Setpoint.hold(pos, yaw), 5.0)
    end = traj[-1]
    np.testing.assert_allclose(end.pos, s0.pos, atol=1e-9)
    np.testing.assert_allclose(end.vel, 0.0, atol=1e-9)
    np.testing.assert_allclose(np.abs(end.q @ s0.q), 1.0, atol=1e-12)
    np.testing.assert_allclose(end.thrust, dyn.QuadParams().hover_thrust, atol=1e-9)
    np.testing.assert_allclose(end.vel_int, 0.0, atol=1e-9)


@pytest.mark.parametrize('target', [[25.0, -15.0, -10.0], [10.0, -5.0, -2.0],
                                    [-8.0, 3.0, -9.0], [0.0, 0.0, -1.0]])
@pytest.mark.parametrize('ctrl', [dyn.ControllerParams(),
                                  dyn.ControllerParams(xy_vel_max=4.0, z_vel_max_up=1.0,
                                                       z_vel_max_dn=0.8)])
def test_position_step_respects_the_limits_and_converges(target, ctrl):
    start = np.array([0.0, 0.0, -5.0])
    traj = _fly(dyn.initial_state(start), dyn.Setpoint.hold(target, 0.3), 40.0, ctrl=ctrl)
    vel = np.array([s.vel for s in traj])
    tilt = np.array([s.tilt_rad for s in traj])
    # The PI velocity loop may pass its saturated setpoint transiently (as PX4's does: the
    # integrator charged while accelerating); 10 % of the limit bounds it (measured <= 7 %).
    assert np.hypot(vel[:, 0], vel[:, 1]).max() <= 1.10 * ctrl.xy_vel_max
    assert -vel[:, 2].min() <= 1.10 * ctrl.z_vel_max_up
    assert vel[:, 2].max() <= 1.10 * ctrl.z_vel_max_dn
    assert np.degrees(tilt.max()) <= ctrl.tiltmax_air_deg + 1e-6
    # The velocity setpoint itself never exceeds the limits.
    vsp = np.array([s.vel_sp for s in traj[1:]])
    assert np.hypot(vsp[:, 0], vsp[:, 1]).max() <= ctrl.xy_vel_max + 1e-9
    assert (-vsp[:, 2]).max() <= ctrl.z_vel_max_up + 1e-9
    assert vsp[:, 2].max() <= ctrl.z_vel_max_dn + 1e-9
    # Per-axis overshoot: at most 15 % of that axis's step (PX4's gains, damping ~0.7),
    # and nothing vertically (the braking curve).
    step = np.asarray(target) - start
    pos = np.array([s.pos for s in traj])
    over = np.max(np.sign(step) * (pos - target), axis=0)
    assert np.all(over <= 0.15 * np.abs(step) + 1e-6), over
    assert over[2] <= 1e-3
    np.testing.assert_allclose(traj[-1].pos, target, atol=0.01)
    np.testing.assert_allclose(traj[-1].vel, 0.0, atol=0.01)
    np.testing.assert_allclose(traj[-1].yaw, 0.3, atol=1e-3)


def test_small_vertical_step_matches_the_linear_closed_loop():
    # Below every limit the vertical loop is linear: x = [z, vz, I],
    # vz' = Kv (Kp (z_sp - z) - vz) + I - (c/m) vz,  I' = Ki (Kp (z_sp - z) - vz).
    ctrl, quad = dyn.ControllerParams(), dyn.QuadParams()
    dt = 0.001
    z0, z_sp = -5.0, -5.2
    traj = _fly(dyn.initial_state([0.0, 0.0, z0]), dyn.Setpoint.hold([0.0, 0.0, z_sp]), 6.0,
                dt=dt)
    kp, kv, ki, cm = ctrl.z_p, ctrl.z_vel_p, ctrl.z_vel_i, quad.drag_n_s_per_m / quad.mass_kg
    a = np.array([[0.0, 1.0, 0.0], [-kv * kp, -kv - cm, 1.0], [-ki * kp, -ki, 0.0]])
    b = np.array([0.0, kv * kp, ki * kp]) * z_sp
    x_eq = -np.linalg.solve(a, b)
    ts = np.arange(len(traj)) * dt
    x0 = np.array([z0, 0.0, 0.0])
    z_lin = np.array([(x_eq + expm(a * t) @ (x0 - x_eq))[0] for t in ts[::100]])
    z_sim = np.array([s.pos[2] for s in traj[::100]])
    # Euler at 1 ms against the exact solution: within 0.5 % of the 0.2 m step.
    np.testing.assert_allclose(z_sim, z_lin, atol=1e-3)
    np.testing.assert_allclose(x_eq[0], z_sp, atol=1e-12)


def test_velocity_setpoint_is_clamped_and_feed_forward_has_priority():
    ctrl = dyn.ControllerParams(xy_vel_max=6.0)
    s = dyn.initial_state([0.0, 0.0, -10.0])
    traj = _fly(s, dyn.Setpoint(vel=[20.0, 0.0, -10.0]), 15.0, ctrl=ctrl)
    np.testing.assert_allclose(traj[-1].vel, [6.0, 0.0, -ctrl.z_vel_max_up], atol=0.05)
    np.testing.assert_allclose(traj[-1].vel_sp, [6.0, 0.0, -ctrl.z_vel_max_up], atol=1e-12)


def test_constrain_xy_against_brute_force():
    rng = np.random.default_rng(0)
    s_grid = np.linspace(0.0, 1.0, 20001)
    for _ in range(200):
        v0, v1 = rng.normal(size=2) * 5, rng.normal(size=2) * 3
        vmax = rng.uniform(0.5, 6.0)
        out = dyn.constrain_xy(v0, v1, vmax)
        assert np.hypot(*out) <= vmax + 1e-9
        if np.hypot(*(v0 + v1)) <= vmax:
            np.testing.assert_allclose(out, v0 + v1, atol=1e-12)
        elif np.hypot(*v1) >= vmax:
            np.testing.assert_allclose(out, v1 / np.hypot(*v1) * vmax, atol=1e-12)
        else:
            cand = v1 + s_grid[:, None] * v0
            ok = np.hypot(cand[:, 0], cand[:, 1]) <= vmax
            s_best = s_grid[ok].max()
            np.testing.assert_allclose(out, v1 + s_best * v0, atol=5e-4 * np.hypot(*v0))


def test_yaw_step_respects_the_rate_limit_and_yaw_rate_feed_forward():
    ctrl = dyn.ControllerParams(yawrate_max_deg=30.0)
    s = dyn.initial_state([0.0, 0.0, -3.0], 0.0)
    traj = _fly(s, dyn.Setpoint.hold([0.0, 0.0, -3.0], np.pi / 2), 8.0, ctrl=ctrl)
    rates = np.array([st.rate for st in traj])
    assert np.abs(rates[:, 2]).max() <= np.radians(30.0) + 1e-12
    np.testing.assert_allclose(traj[-1].yaw, np.pi / 2, atol=1e-3)
    # Pure rate feed-forward (yaw NaN): the heading advances at the commanded rate,
    # measured by finite differences of the unwrapped yaw.
    traj = _fly(s, dyn.Setpoint(pos=[0.0, 0.0, -3.0], yaw_rate=0.4), 4.0)
    yaw = np.unwrap([st.yaw for st in traj])
    np.testing.assert_allclose(np.diff(yaw[100:]) / DT, 0.4, atol=1e-9)


def test_free_fall_when_disarmed_matches_the_drag_solution_and_stops_on_ground():
    quad = dyn.QuadParams()
    s = dyn.initial_state([0.0, 0.0, -50.0])
    dt = 0.0005
    traj = _fly(s, dyn.Setpoint(), 2.0, dt=dt, armed=False)
    k = quad.drag_n_s_per_m / quad.mass_kg
    t = 2.0
    v_exact = dyn.GRAVITY / k * (1 - np.exp(-k * t))
    z_exact = -50.0 + dyn.GRAVITY / k * (t - (1 - np.exp(-k * t)) / k)
    np.testing.assert_allclose(traj[-1].vel[2], v_exact, rtol=1e-3)
    np.testing.assert_allclose(traj[-1].pos[2], z_exact, atol=0.02)
    end = _fly(traj[-1], dyn.Setpoint(), 5.0, armed=False)[-1]
    assert end.landed and end.pos[2] == 0.0 and np.all(end.vel == 0.0)


def test_ground_contact_and_lift_off():
    s = dyn.initial_state([1.0, 2.0, 0.0], 0.7)
    assert s.landed and s.thrust == 0.0
    rest = _fly(s, dyn.Setpoint.hold([1.0, 2.0, 0.0], 0.7), 2.0)[-1]
    np.testing.assert_allclose(rest.pos, [1.0, 2.0, 0.0], atol=1e-9)
    assert rest.landed
    up = _fly(rest, dyn.Setpoint.hold([1.0, 2.0, -2.0], 0.7), 10.0)[-1]
    assert not up.landed
    np.testing.assert_allclose(up.pos, [1.0, 2.0, -2.0], atol=0.01)


def test_controller_acts_on_the_estimate():
    # An estimate that reads 1 m north of the truth makes the truth settle 1 m south.
    s = dyn.initial_state([0.0, 0.0, -5.0])
    offset = np.array([1.0, 0.0, 0.0])
    sp = dyn.Setpoint.hold([0.0, 0.0, -5.0], 0.0)
    for _ in range(2000):
        est = dyn.QuadState(**{**s.__dict__, 'pos': s.pos + offset})
        s = dyn.step(s, sp, DT, estimate=est)
    np.testing.assert_allclose(s.pos, -offset + [0.0, 0.0, -5.0], atol=0.01)


def test_inputs_not_mutated_and_bad_input_raises():
    s = dyn.initial_state([0.0, 0.0, -5.0])
    pos0 = s.pos.copy()
    sp = dyn.Setpoint.hold([1.0, 0.0, -5.0])
    dyn.step(s, sp, DT)
    np.testing.assert_array_equal(s.pos, pos0)
    assert not s.pos.flags.writeable
    with pytest.raises(ValueError, match='dt'):
        dyn.step(s, sp, 0.0)
    with pytest.raises(ValueError, match='setpoint.pos'):
        dyn.Setpoint(pos=[1.0, 2.0])
    with pytest.raises(ConfigError, match='controller.xy_vel_max'):
        dyn.ControllerParams(xy_vel_max=-1.0)
    with pytest.raises(ConfigError, match='quad.hover_thrust'):
        dyn.QuadParams(hover_thrust=1.5)
    c = dyn.ControllerParams.from_px4({'MPC_XY_VEL_MAX': 5.0, 'MPC_TILTMAX_AIR': 30.0,
                                       'NOT_A_PARAM': 1.0})
    assert c.xy_vel_max == 5.0 and c.tiltmax_air_deg == 30.0
    assert not dyn.Setpoint().is_valid()
    assert dyn.Setpoint(vel=[0.0, 0.0, 0.0]).is_valid()
