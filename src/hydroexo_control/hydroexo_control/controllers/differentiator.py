"""Output differential observer (paper III-D, eq. (13)): q̂_m and its first three derivatives."""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import numpy.typing as npt
from scipy.linalg import expm

from .law import Law, LawEvaluator, LawRunner

__all__ = ["DesiredTrajectory", "OutputDifferentiator", "quadruple_pole_gains", "differentiator_law"]


def quadruple_pole_gains(omega: float) -> np.ndarray:
    """a1..a4 of (13) placing all four poles at −ω: (s + ω)^4 = s^4 + 4ω s^3 + 6ω² s² + 4ω³ s + ω^4."""
    return np.array([4 * omega, 6 * omega**2, 4 * omega**3, omega**4])


@dataclass(frozen=True)
class DesiredTrajectory:
    """ξ of (13) at one sample, per joint (each (3,)).

    q, qd, qdd, qddd: estimated desired position [rad], velocity [rad/s], acceleration [rad/s²],
    jerk [rad/s³].
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    qddd: np.ndarray

    @property
    def xi(self) -> np.ndarray:
        """ξ as a (4, 3) array (rows ξ1..ξ4)."""
        return np.stack([self.q, self.qd, self.qdd, self.qddd])


def _differentiator_step(s: dict, u: dict, p: dict) -> tuple[dict, dict]:
    """ξ(t_k) out; ξ(t_{k+1}) = A_d ξ + B0 q_m + B1 q̇_m, q̇_m the slope from the last input (0 at the first)."""
    xi = ca.reshape(s["xi"], 3, 4).T  # rows ξ1..ξ4, columns the joints (stored row by row)
    slope = ca.if_else(s["started"], (u["q_m"] - s["q_prev"]) / p["dt"], 0.0)
    Ad = ca.reshape(p["Ad"], 4, 4).T
    nxt = Ad @ xi + p["B0"] @ u["q_m"].T + p["B1"] @ slope.T
    return ({"xi": ca.reshape(nxt.T, 12, 1), "q_prev": u["q_m"], "started": 1.0}, {"xi": s["xi"]})


_LAW: list[Law] = []


def differentiator_law() -> Law:
    """Eq. (13) for three joints as a :class:`~.law.Law` (the discrete transition is a parameter)."""
    if not _LAW:
        _LAW.append(Law.build("differentiator", state=[("xi", 12), ("q_prev", 3), ("started", 1)],
                              inputs=[("q_m", 3)], params=[("Ad", 16), ("B0", 4), ("B1", 4), ("dt", 1)],
                              outputs=[("xi", 12)], body=_differentiator_step))
    return _LAW[0]


class OutputDifferentiator(LawRunner):
    """Eq. (13) for three joints, discretized exactly for a piecewise-linear input.

    ξ̇ = A ξ + b q_m with A = [[−a1, 1, 0, 0], [−a2, 0, 1, 0], [−a3, 0, 0, 1], [−a4, 0, 0, 0]],
    b = [a1, a2, a3, a4]. Between samples q_m is extrapolated linearly from its last two samples
    (a causal, delay-free first-order hold): q_m(t_k + τ) = q_m,k + τ (q_m,k − q_m,k−1)/t_s. The
    transition over one period is the exact exponential of the system augmented with (q_m, q̇_m)
    (Van Loan), so the discrete observer is (13) itself for that input. The per-sample step is
    :func:`differentiator_law`.

    Why not a zero-order hold: a held staircase adds a sawtooth of amplitude |q̇_m| t_s / 2 at
    1/t_s, which the high-gain estimates of the 2nd and 3rd derivative turn into a bias that is
    proportional to q̇_m (≈ 0.07 rad/s² in ξ3 on the paper's test motion — 20 % of the true
    acceleration, and the dominant tracking error of C2). ``hold="zoh"`` keeps that variant for
    comparison.
    """

    def __init__(self, a: npt.ArrayLike, dt: float, hold: str = "foh"):
        a = np.asarray(a, dtype=float)
        if a.shape != (4,) or np.any(a <= 0):
            raise ValueError(f"differentiator gains a1..a4 must be 4 positive numbers, got {a!r}")
        if hold not in ("foh", "zoh"):
            raise ValueError(f"hold must be 'foh' or 'zoh', got {hold!r}")
        self.a, self.dt, self.hold = a, float(dt), hold
        A = np.zeros((4, 4))
        A[:, 0] = -a
        A[0, 1] = A[1, 2] = A[2, 3] = 1.0
        aug = np.zeros((6, 6))
        aug[:4, :4], aug[:4, 4], aug[4, 5] = A, a, 1.0
        E = expm(aug * self.dt)
        self.A, self.b = A, a.copy()
        self.Ad, self.B0, self.B1 = E[:4, :4], E[:4, 4], E[:4, 5] if hold == "foh" else np.zeros(4)
        self._ev = LawEvaluator(differentiator_law())
        self._ev.params[:] = self.law.params.pack({"Ad": self.Ad, "B0": self.B0, "B1": self.B1, "dt": self.dt})
        self._s = self.law.state.slices

    @classmethod
    def with_pole(cls, omega: float, dt: float, hold: str = "foh") -> OutputDifferentiator:
        return cls(quadruple_pole_gains(omega), dt, hold)

    @property
    def xi(self) -> np.ndarray:
        """ξ (4, 3): rows ξ1..ξ4 (a view of the law's state)."""
        return self._ev.state[self._s["xi"]].reshape(4, 3)

    def reset(self, q_m0: npt.ArrayLike, qd_m0: npt.ArrayLike | None = None) -> None:
        """ξ1 = q_m(0), ξ2 = q̇_m(0) (0 unless given), ξ3 = ξ4 = 0 (MODEL.md §7; a restart
        mid-motion gives the current rate, so the reference does not jump)."""
        self._ev.state[:] = 0.0
        xi = self.xi
        xi[0] = np.asarray(q_m0, dtype=float)
        if qd_m0 is not None:
            xi[1] = np.asarray(qd_m0, dtype=float)

    def fill(self, q_m: npt.ArrayLike, missed: int) -> None:
        """Advance through ``missed`` samples whose q_m never arrived, on the line from the last
        input to ``q_m`` (the next one), so that ξ stays in step with the sample clock. Skipping
        even one sample instead leaves ξ a period behind: the kink of q_m it then sees reaches
        ξ4 = q⃛_d, and the ARC law, as a burst to ±10 V (Set3)."""
        if missed <= 0 or not self._ev.state[self._s["started"]][0]:
            return
        q_last, q_m = self._ev.state[self._s["q_prev"]].copy(), np.asarray(q_m, dtype=float)
        for j in range(1, missed + 1):
            self.update(0.0, q_last + (j / (missed + 1)) * (q_m - q_last))

    def update(self, t: float, q_m: npt.ArrayLike) -> DesiredTrajectory:
        """Output ξ(t_k), then advance to t_{k+1} with the input extrapolated from q_m(t_k)."""
        self._ev.inputs[:] = q_m
        xi = self._ev.step().reshape(4, 3)
        return DesiredTrajectory(xi[0].copy(), xi[1].copy(), xi[2].copy(), xi[3].copy())
