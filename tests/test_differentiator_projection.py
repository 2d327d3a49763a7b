"""Eq. (13) (output differential observer) and the projection of eq. (9)."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hydroexo_control.controllers.differentiator import OutputDifferentiator, quadruple_pole_gains
from hydroexo_control.controllers.projection import proj, projected_euler_step
from hydroexo_sim.signals import JointSinusoid


def test_gains_place_a_quadruple_pole():
    d = OutputDifferentiator.with_pole(100.0, 1e-3)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(d.A)).real, -100.0, rtol=1e-3)
    np.testing.assert_allclose(quadruple_pole_gains(100.0), [400, 6e4, 4e6, 1e8])


def test_discretization_is_exact_for_a_ramping_input():
    """Between samples the input is extrapolated linearly; for an input that is linear between the
    samples, one discrete step equals integrating (13) with a fine ODE solver."""
    d = OutputDifferentiator.with_pole(100.0, 1e-3)
    d.reset([0.1, 0.2, 0.3])
    d.update(0.0, [0.1, 0.2, 0.3])          # sets the previous sample
    xi0 = d.xi.copy()
    u0 = np.array([0.11, 0.19, 0.35])
    slope = (u0 - np.array([0.1, 0.2, 0.3])) / 1e-3
    d.update(1e-3, u0)

    def f(t, x):
        xi = x.reshape(4, 3)
        return (d.A @ xi + np.outer(d.b, u0 + slope * t)).ravel()

    sol = solve_ivp(f, (0, 1e-3), xi0.ravel(), rtol=1e-12, atol=1e-14, method="DOP853")
    np.testing.assert_allclose(d.xi, sol.y[:, -1].reshape(4, 3), rtol=1e-8, atol=1e-9)


@pytest.mark.parametrize("hold,tol", [("foh", (1e-6, 1e-5, 2e-3, 0.1)), ("zoh", (3e-4, 3e-3, 0.2, 5.0))])
def test_estimates_of_the_test_motion(hold, tol):
    """After the start transient ξ1..ξ4 match x_2d and its derivatives; the FOH removes the sampling
    bias that a zero-order hold leaves in the higher derivatives (why FOH is the default)."""
    tr = JointSinusoid()
    d = OutputDifferentiator.with_pole(100.0, 1e-3, hold)
    d.reset(tr(0.0))
    errs = np.zeros(4)
    w, A = tr.omega, 0.2
    for k in range(4000):
        t = k * 1e-3
        out = d.update(t, tr(t))
        if t > 1.0:
            ph = w * t + tr.phase
            true = [tr(t)[0], A * w * math.cos(ph), -A * w * w * math.sin(ph), -A * w**3 * math.cos(ph)]
            est = [out.q[0], out.qd[0], out.qdd[0], out.qddd[0]]
            errs = np.maximum(errs, np.abs(np.subtract(est, true)))
    assert np.all(errs < tol), errs
    if hold == "zoh":
        assert errs[2] > 0.02  # the bias is real, not a tolerance artefact


def test_reset_starts_at_rest_at_the_given_position():
    d = OutputDifferentiator.with_pole(100.0, 1e-3)
    d.reset([-2.0, 0.5, 0.0])
    out = d.update(0.0, [-2.0, 0.5, 0.0])
    np.testing.assert_array_equal(out.q, [-2.0, 0.5, 0.0])
    np.testing.assert_array_equal(np.concatenate([out.qd, out.qdd, out.qddd]), 0.0)
    for _ in range(100):  # a constant input keeps it there
        out = d.update(0.0, [-2.0, 0.5, 0.0])
    np.testing.assert_allclose(out.q, [-2.0, 0.5, 0.0], atol=1e-12)
    with pytest.raises(ValueError):
        OutputDifferentiator([1.0, 2.0, -3.0, 4.0], 1e-3)


def test_proj_blocks_only_outward_rates_on_the_bounds():
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([1.0, 1.0, 1.0])
    theta = np.array([1.0, 0.0, 0.5])
    np.testing.assert_array_equal(proj(theta, np.array([2.0, -2.0, 3.0]), lo, hi), [0.0, 0.0, 3.0])
    np.testing.assert_array_equal(proj(theta, np.array([-2.0, 2.0, -3.0]), lo, hi), [-2.0, 2.0, -3.0])


def test_projected_step_never_leaves_the_bounds():
    rng = np.random.default_rng(1)
    lo, hi = -np.ones(17), np.ones(17)
    theta = np.zeros(17)
    for _ in range(5000):
        rate = rng.normal(scale=300.0, size=17)
        new = projected_euler_step(theta, rate, 1e-3, lo, hi)
        assert np.all(new >= lo) and np.all(new <= hi)
        inside = (theta + 1e-3 * rate > lo) & (theta + 1e-3 * rate < hi)
        np.testing.assert_allclose(new[inside], (theta + 1e-3 * rate)[inside])  # plain Euler inside
        theta = new
    assert np.isclose(np.abs(theta), 1.0).any()  # the bounds were actually reached


def bound_hitting_cases(rng, n=17, draws=200):
    """(θ, rate, dt, lo, hi) with θ on, inside and beyond the bounds and steps that cross them."""
    lo, hi = -rng.uniform(0.5, 2.0, n), rng.uniform(0.5, 2.0, n)
    for _ in range(draws):
        theta = rng.uniform(lo, hi)
        where = rng.integers(0, 5, n)  # 0: inside, 1: on lo, 2: on hi, 3: below lo, 4: above hi
        theta = np.select([where == 1, where == 2, where == 3, where == 4], [lo, hi, lo - 0.1, hi + 0.1], theta)
        rate = rng.normal(scale=1e3, size=n) * rng.integers(0, 2, n)  # some rates exactly 0
        yield theta, rate, float(rng.choice([1e-3, 1e-2, 1.0])), lo, hi


def test_projected_step_is_the_clipped_projection():
    """clip(θ + dt·rate) (the computed form) is clip(θ + dt·Proj(rate)) (the definition), number for number."""
    rng = np.random.default_rng(9)
    for theta, rate, dt, lo, hi in bound_hitting_cases(rng):
        expected = np.clip(theta + dt * proj(theta, rate, lo, hi), lo, hi)
        np.testing.assert_array_equal(projected_euler_step(theta, rate, dt, lo, hi), expected)
