"""High level: human motion intent inference, FARC / FDRC (paper III-C, eqs. (7)–(12)).

Input: the measured interaction wrench F_hm. Output: the desired contact pose x_m and the desired
joint positions q_m = invkine(x_m). State: the force integral x1 and the estimate θ̂_F = [K̂_θ, Δ̂1n].
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
import numpy.typing as npt

from hydroexo_sim.interfaces import Measurements
from hydroexo_sim.model import ExoModel
from hydroexo_sim.model import equations as eq
from hydroexo_sim.model.exo_model import _geometry_key

from .gains import IntentGains
from .law import Law, LawEvaluator, LawRunner, StateEntry, projected_euler_step_expr

__all__ = ["IntentOutput", "MotionIntentController", "intent_law"]


@dataclass(frozen=True)
class IntentOutput:
    """One tick of the high level (all (3,) arrays; θ̂_F is (6,))."""

    t: float
    x_m: np.ndarray        # desired contact pose [m, m, rad]
    q_m: np.ndarray        # desired joints = invkine(x_m) [rad] (12)
    x1: np.ndarray         # force integral [N s, N s, N m s] (5)
    z1: np.ndarray         # x1 − x1d
    theta_f: np.ndarray    # [K̂_θ (m/N, m/N, rad/(N m)), Δ̂1n (m, m, rad)]
    clamped: bool          # x_m was outside the workspace; the last reachable q_m is held


def _intent_body(model: ExoModel) -> Callable[[dict, dict, dict], tuple[dict, dict]]:
    def step(s: dict, i: dict, p: dict) -> tuple[dict, dict]:
        """One sample of (5), (9), (12): integrate F_hm (trapezoid; not at the first sample), x_m,
        q_m = invkine(x_m) (the last reachable one held outside the workspace), then θ̂_F by (9)."""
        f = i["f_hm"]
        f_d = p["force_scale"] * f
        x1 = ca.if_else(s["started"], s["x1"] + 0.5 * p["dt"] * (f + s["f_prev"]), s["x1"])
        x1d = ca.if_else(s["started"], s["x1d"] + 0.5 * p["dt"] * (f_d + s["fd_prev"]), s["x1d"])
        z1 = x1 - x1d
        theta = s["theta_f"]
        x_m = (-theta[0:3] * f_d + theta[3:6]) + (p["K1"] * z1 + p["robust_gain"] * z1)
        q_ik, reachable = eq.invkine(model.params, x_m)
        q_m = ca.if_else(reachable, q_ik, s["q_m_last"])
        rate = p["gamma"] * ca.vertcat(-f_d * z1, z1)
        nxt = {"x1": x1, "x1d": x1d, "theta_f": projected_euler_step_expr(theta, rate, p["dt"], p["lo"], p["hi"]),
               "f_prev": f, "fd_prev": f_d, "q_m_last": q_m, "started": 1.0,
               "has_q_m": ca.logic_or(s["has_q_m"], reachable)}
        out = {"x_m": x_m, "q_m": q_m, "x1": x1, "z1": z1, "theta_f": theta, "clamped": 1.0 - reachable,
               "valid": ca.logic_or(s["has_q_m"], reachable)}
        return nxt, out
    return step


_LAWS: dict = {}


def intent_law(model: ExoModel) -> Law:
    """FARC/FDRC of (5), (9), (12) for ``model``'s geometry as a :class:`~.law.Law`; the gains are
    parameters. Output ``valid`` is 0 when x_m left the workspace before any reachable q_m."""
    key = _geometry_key(model.params)
    if key not in _LAWS:
        _LAWS[key] = Law.build(
            "intent",
            state=[("x1", 3), ("x1d", 3), ("theta_f", 6), ("f_prev", 3), ("fd_prev", 3), ("q_m_last", 3),
                   ("started", 1), ("has_q_m", 1)],
            inputs=[("f_hm", 3)],
            params=[("dt", 1), ("force_scale", 1), ("K1", 3), ("robust_gain", 3), ("gamma", 6), ("lo", 6),
                    ("hi", 6)],
            outputs=[("x_m", 3), ("q_m", 3), ("x1", 3), ("z1", 3), ("theta_f", 6), ("clamped", 1), ("valid", 1)],
            body=_intent_body(model))
    return _LAWS[key]


class MotionIntentController(LawRunner):
    """FARC (adaptive) or FDRC (``gains.without_adaptation()``) of eq. (9).

    x_m = x_ma + x_ms,  x_ma = −K̂_f ẋ1d + Δ̂1n,  x_ms = K1 z1 + x_msn,
    θ̂̇_F = Proj(−Γ1 Y_θFᵀ z1) with Y_θF = [diag(ẋ1d), −I], so Δ̂̇1n = Γ1 z1 and K̂̇_θ = −Γ1 ẋ1d z1.
    K1 = diag(k1)·K_f,0 and Γ1 = diag(γ)·K_f,0 (MODEL.md §6); x_msn = (h1²/(4ε1)) z1 meets (10).
    The desired force is F_d = s·F_hm (s = ``desired_force_scale``, 0 by default). The per-sample
    step is :func:`intent_law`.
    """

    def __init__(self, model: ExoModel, gains: IntentGains, dt: float):
        self.model, self.gains, self.dt = model, gains, float(dt)
        self.kf0 = model.params.Kf.copy()
        self.K1 = gains.k1 * self.kf0
        self.gamma = np.concatenate([gains.gamma_k_theta * self.kf0, gains.gamma_delta * self.kf0])
        self.lo = np.concatenate([self.kf0 * gains.k_theta_scale[0], gains.delta_min])
        self.hi = np.concatenate([self.kf0 * gains.k_theta_scale[1], gains.delta_max])
        self._ev = LawEvaluator(intent_law(model))
        self._ev.params[:] = self.law.params.pack({
            "dt": self.dt, "force_scale": gains.desired_force_scale, "K1": self.K1,
            "robust_gain": gains.robust_gain * np.ones(3), "gamma": self.gamma, "lo": self.lo, "hi": self.hi})
        self._s, self._o = self.law.state.slices, self.law.outputs.slices
        self._reset_done = False
        self._ev.state[self._s["theta_f"]] = np.nan  # set by reset()

    @property
    def adaptive(self) -> bool:
        return bool(np.any(self.gamma > 0))

    theta_f = StateEntry("θ̂_F = [K̂_θ, Δ̂1n] (6,) for the next sample.")
    x1 = StateEntry("The force integral x1 (3,) so far.")

    def reset(self, x_e0: npt.ArrayLike, t0: float = 0.0) -> None:
        """Start at the exoskeleton's pose x_e(0): Δ̂1n(0) = x_e(0) (so x_m(0) = x_e(0)), x1 = 0."""
        x_e0 = np.asarray(x_e0, dtype=float)
        self._reset_done = False
        theta_f = np.concatenate([self.kf0, x_e0])
        if np.any(theta_f < self.lo) or np.any(theta_f > self.hi):
            raise ValueError(f"initial θ_F = {theta_f.tolist()} lies outside its projection bounds "
                             f"[{self.lo.tolist()}, {self.hi.tolist()}] (intent.bounds in the gains file)")
        self._ev.state[:] = 0.0
        self._ev.state[self._s["theta_f"]] = theta_f
        self._reset_done = True
        self.t = t0

    def update(self, t: float, meas: Measurements) -> IntentOutput:
        """One sample: integrate F_hm (trapezoid), compute x_m and q_m, then adapt θ̂_F.

        Raises :class:`~hydroexo_sim.model.WorkspaceError` if x_m lies outside the workspace before
        any reachable q_m (else the last reachable q_m is held and ``clamped`` set)."""
        if not self._reset_done:
            raise RuntimeError("MotionIntentController.update() before reset(x_e0)")
        ev, o = self._ev, self._o
        ev.inputs[:] = meas.f_hm
        out = ev.evaluate().copy()
        x_m = out[o["x_m"]]
        if out[o["valid"]][0] != 1.0:  # the state stays: as if this sample never came
            self.model.invkine(x_m)  # raises WorkspaceError naming why
        ev.commit()
        self.t = t
        return IntentOutput(t, x_m, out[o["q_m"]], out[o["x1"]], out[o["z1"]], out[o["theta_f"]],
                            bool(out[o["clamped"]][0]))
