"""High level (eqs. (7)–(12)) and C1 (eq. (47)) against their equations."""
import math

import numpy as np
import pytest

from hydroexo_control.controllers import MotionIntentController, PidController
from hydroexo_control.controllers.differentiator import DesiredTrajectory
from hydroexo_sim.interfaces import Measurements

Q0 = np.array([-2.0, 0.5, 0.0])


def meas(t, f, q=Q0):
    z = np.zeros(3)
    return Measurements(t, np.asarray(q, float), z, z + 1e7, z + 2e7, np.asarray(f, float))


def test_intent_starts_at_the_exoskeleton_pose(model, gains):
    it = MotionIntentController(model, gains.intent_with_c2, gains.dt)
    x_e0 = model.contact_pose(Q0)
    it.reset(x_e0)
    out = it.update(0.0, meas(0.0, [0, 0, 0]))
    np.testing.assert_allclose(out.x_m, x_e0)
    np.testing.assert_allclose(out.q_m, Q0, atol=1e-12)  # q_m does not jump


def test_intent_law_on_hand_checked_inputs(model, gains):
    """Constant F: x1 is its trapezoidal integral, x_m = Δ̂1n + (K1 + x_msn gain) z1, Δ̂̇1n = Γ1 z1."""
    g = gains.intent_with_c2
    it = MotionIntentController(model, g, gains.dt)
    x_e0 = model.contact_pose(Q0)
    it.reset(x_e0)
    F = np.array([4.0, -2.0, 0.5])
    kf0 = model.params.Kf
    delta = x_e0.copy()
    for k in range(50):
        out = it.update(k * gains.dt, meas(k * gains.dt, F))
        x1 = F * gains.dt * k            # trapezoid of a constant, x1(0) = 0
        np.testing.assert_allclose(out.x1, x1, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(out.theta_f[3:], delta, rtol=1e-12)
        np.testing.assert_allclose(out.x_m, delta + (g.k1 * kf0 + g.robust_gain) * x1, rtol=1e-12)
        np.testing.assert_allclose(out.theta_f[:3], kf0)  # K_θ rate is zero in Table 1
        delta = delta + gains.dt * g.gamma_delta * kf0 * x1
    fdrc = MotionIntentController(model, g.without_adaptation(), gains.dt)
    fdrc.reset(x_e0)
    for k in range(50):
        out = fdrc.update(k * gains.dt, meas(k * gains.dt, F))
    np.testing.assert_allclose(out.theta_f[3:], x_e0)  # FDRC: no adaptation


@pytest.mark.parametrize("adaptive", [True, False])
def test_force_loop_matches_its_linear_transfer_function(model, gains, adaptive):
    """With an ideal inner loop (x_e = x_m) and K_f exact, F/x_h = K s² / (s² + k s + γ) for FARC and
    K s / (s + k) for FDRC (Theorem 2's error system), k = k1 + K·(x_msn gain)."""
    g = gains.intent_with_c2 if adaptive else gains.intent_with_c2.without_adaptation()
    it = MotionIntentController(model, g, gains.dt)
    x_e = model.contact_pose(Q0)
    it.reset(x_e)
    K, amp, w = model.params.K, 0.02, math.pi / 2
    peak = np.zeros(3)
    T = 24.0
    for k in range(int(T / gains.dt)):
        t = k * gains.dt
        x_h = model.contact_pose(Q0) + amp * math.sin(w * t) * np.array([1.0, 1.0, 1.0])
        f = K * (x_h - x_e)
        x_e = it.update(t, meas(t, f)).x_m
        if t > T - 4.0:
            peak = np.maximum(peak, np.abs(f))
    kk = g.k1 + K * g.robust_gain
    s = 1j * w
    if adaptive:
        gamma = g.gamma_delta
        expected = np.abs(K * amp * s**2 / (s**2 + kk * s + gamma))
    else:
        expected = np.abs(K * amp * s / (s + kk))
    np.testing.assert_allclose(peak, expected, rtol=0.01)


def test_intent_estimate_stays_in_bounds_and_holds_q_m_outside_workspace(model, gains):
    it = MotionIntentController(model, gains.intent_with_c1, gains.dt)
    it.reset(model.contact_pose(Q0))
    last_q = None
    for k in range(3000):
        out = it.update(k * gains.dt, meas(k * gains.dt, [800.0, 800.0, 300.0]))  # a huge push
        assert np.all(out.theta_f >= it.lo - 1e-15) and np.all(out.theta_f <= it.hi + 1e-15)
        if out.clamped:
            np.testing.assert_array_equal(out.q_m, last_q)
        last_q = out.q_m
    assert out.clamped, "x_m should have left the workspace under this push"


def test_c1_is_eq47(gains):
    g = gains.c1
    c1 = PidController(g, gains.dt, 10.0)
    ref = DesiredTrajectory(np.array([0.1, 0.2, 0.3]), np.array([0.5, -0.5, 0.0]), np.zeros(3), np.zeros(3))
    q = np.array([0.11, 0.18, 0.3])
    qd = np.array([0.4, -0.3, 0.1])
    m = Measurements(0.0, q, qd, np.full(3, 1e7), np.full(3, 1e7), np.zeros(3))
    integral = np.zeros(3)
    for _ in range(3):
        out = c1.update(0.0, m, ref)
        z2, z2d = q - ref.q, qd - ref.qd
        np.testing.assert_allclose(out.u, -g.kp * z2 - g.ki * integral - g.kd * z2d + g.vf * ref.qd)
        integral = integral + gains.dt * z2
    np.testing.assert_allclose(out.tracking_error, q - ref.q)


def test_c1_saturates_and_counts(gains):
    c1 = PidController(gains.c1, gains.dt, 10.0)
    ref = DesiredTrajectory(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    m = Measurements(0.0, np.array([5.0, 0.0, -5.0]), np.zeros(3), np.full(3, 1e7), np.full(3, 1e7), np.zeros(3))
    out = c1.update(0.0, m, ref)
    np.testing.assert_array_equal(out.u, [-10.0, 0.0, 10.0])
    np.testing.assert_array_equal(out.saturated, [True, False, True])
    assert c1.saturation_count == 1


@pytest.mark.parametrize("compile_to_c", [False, True])
def test_saturate_clips_and_zeroes_non_finite_commands(compile_to_c):
    """The saturation every low-level law ends with (VM and C alike)."""
    import casadi as ca

    from hydroexo_control.controllers.law import saturate_expr
    from hydroexo_sim.model.codegen import compiled

    x = ca.SX.sym("u", 9)
    f = ca.Function("saturate_check", [x], list(saturate_expr(x, 10.0)))
    f = compiled(f) if compile_to_c else f
    u_raw = np.array([12.0, -3.0, -10.0, 10.0, -np.inf, np.inf, np.nan, 10.5, -0.0])
    u, sat = (np.asarray(v).ravel() for v in f(u_raw))
    np.testing.assert_array_equal(u, [10.0, -3.0, -10.0, 10.0, 0.0, 0.0, 0.0, 10.0, 0.0])
    np.testing.assert_array_equal(sat != 0, [True, False, False, False, True, True, True, True, False])


def test_the_intent_refuses_to_run_before_reset(model, gains):
    """update() before reset() is a clear error, not arithmetic on an unset state (a typing change
    once made the guard unreachable)."""
    from hydroexo_control.controllers.cascade import make_intent

    intent = make_intent("farc", model, gains, "c2")
    with pytest.raises(RuntimeError, match="before reset"):
        intent.update(0.0, None)
    with pytest.raises(ValueError, match="outside its projection bounds"):
        intent.reset(np.array([5.0, 5.0, 5.0]))
    with pytest.raises(RuntimeError, match="before reset"):  # a refused reset leaves it unset
        intent.update(0.0, None)
