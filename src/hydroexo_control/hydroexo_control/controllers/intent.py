"""High level: human motion intent inference, FARC / FDRC (paper III-C, eqs. (7)–(12)).

Input: the measured interaction wrench F_hm. Output: the desired contact pose x_m and the desired
joint positions q_m = invkine(x_m). State: the force integral x1 and the estimate θ̂_F = [K̂_θ, Δ̂1n].
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from hydroexo_sim.interfaces import Measurements
from hydroexo_sim.model import ExoModel, WorkspaceError

from .gains import IntentGains
from .projection import projected_euler_step

__all__ = ["IntentOutput", "MotionIntentController"]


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


class MotionIntentController:
    """FARC (adaptive) or FDRC (``gains.without_adaptation()``) of eq. (9).

    x_m = x_ma + x_ms,  x_ma = −K̂_f ẋ1d + Δ̂1n,  x_ms = K1 z1 + x_msn,
    θ̂̇_F = Proj(−Γ1 Y_θFᵀ z1) with Y_θF = [diag(ẋ1d), −I], so Δ̂̇1n = Γ1 z1 and K̂̇_θ = −Γ1 ẋ1d z1.
    K1 = diag(k1)·K_f,0 and Γ1 = diag(γ)·K_f,0 (MODEL.md §6); x_msn = (h1²/(4ε1)) z1 meets (10).
    The desired force is F_d = s·F_hm (s = ``desired_force_scale``, 0 by default).
    """

    def __init__(self, model: ExoModel, gains: IntentGains, dt: float):
        self.model, self.gains, self.dt = model, gains, float(dt)
        self.kf0 = model.params.Kf.copy()
        self.K1 = gains.k1 * self.kf0
        self.gamma = np.concatenate([gains.gamma_k_theta * self.kf0, gains.gamma_delta * self.kf0])
        self.lo = np.concatenate([self.kf0 * gains.k_theta_scale[0], gains.delta_min])
        self.hi = np.concatenate([self.kf0 * gains.k_theta_scale[1], gains.delta_max])
        self._reset_done = False
        self.theta_f: np.ndarray = np.full(6, np.nan)  # set by reset()

    @property
    def adaptive(self) -> bool:
        return bool(np.any(self.gamma > 0))

    def reset(self, x_e0: npt.ArrayLike, t0: float = 0.0) -> None:
        """Start at the exoskeleton's pose x_e(0): Δ̂1n(0) = x_e(0) (so x_m(0) = x_e(0)), x1 = 0."""
        x_e0 = np.asarray(x_e0, dtype=float)
        self._reset_done = False
        self.x1 = np.zeros(3)
        self.x1d = np.zeros(3)
        self.theta_f = np.concatenate([self.kf0, x_e0])
        if np.any(self.theta_f < self.lo) or np.any(self.theta_f > self.hi):
            raise ValueError(f"initial θ_F = {self.theta_f.tolist()} lies outside its projection bounds "
                             f"[{self.lo.tolist()}, {self.hi.tolist()}] (intent.bounds in the gains file)")
        self._reset_done = True
        self._f_prev: np.ndarray | None = None
        self._fd_prev = np.zeros(3)
        self._q_m_last: np.ndarray | None = None
        self.t = t0

    def update(self, t: float, meas: Measurements) -> IntentOutput:
        """One sample: integrate F_hm (trapezoid), compute x_m and q_m, then adapt θ̂_F."""
        if not self._reset_done:
            raise RuntimeError("MotionIntentController.update() before reset(x_e0)")
        f = np.asarray(meas.f_hm, dtype=float)
        f_d = self.gains.desired_force_scale * f
        if self._f_prev is not None:
            self.x1 = self.x1 + 0.5 * self.dt * (f + self._f_prev)
            self.x1d = self.x1d + 0.5 * self.dt * (f_d + self._fd_prev)
        self._f_prev, self._fd_prev = f, f_d
        z1 = self.x1 - self.x1d
        k_theta, delta = self.theta_f[:3], self.theta_f[3:]
        x_ma = -k_theta * f_d + delta
        x_ms = self.K1 * z1 + self.gains.robust_gain * z1
        x_m = x_ma + x_ms
        clamped = False
        try:
            q_m = self.model.invkine(x_m)
            self._q_m_last = q_m
        except WorkspaceError:
            if self._q_m_last is None:
                raise
            q_m, clamped = self._q_m_last, True
        theta_rate = self.gamma * np.concatenate([-f_d * z1, z1])
        out = IntentOutput(t, x_m, q_m, self.x1.copy(), z1, self.theta_f.copy(), clamped)
        self.theta_f = projected_euler_step(self.theta_f, theta_rate, self.dt, self.lo, self.hi)
        self.t = t
        return out
