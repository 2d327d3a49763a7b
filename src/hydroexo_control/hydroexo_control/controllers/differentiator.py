"""Output differential observer (paper III-D, eq. (13)): q̂_m and its first three derivatives."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

__all__ = ["DesiredTrajectory", "OutputDifferentiator", "quadruple_pole_gains"]


def quadruple_pole_gains(omega: float) -> np.ndarray:
    """a1..a4 of (13) placing all four poles at −ω: (s + ω)^4 = s^4 + 4ω s^3 + 6ω² s² + 4ω³ s + ω^4."""
    return np.array([4 * omega, 6 * omega**2, 4 * omega**3, omega**4])


@dataclass(frozen=True)
class DesiredTrajectory:
    """ξ of (13) at one sample, per joint (each (3,)).

    q, qd, qdd, qddd: estimated desired position [rad], velocity [rad/s], acceleration [rad/s²],
    jerk [rad/s³]. ``rates`` (4, 3) is ξ̇ from (13) at the same instant — the exact time derivative
    of (q, qd, qdd, qddd) that the ARC law needs for ∂P̂_Ld/∂t.
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    qddd: np.ndarray
    rates: np.ndarray

    @property
    def xi(self) -> np.ndarray:
        """ξ as a (4, 3) array (rows ξ1..ξ4)."""
        return np.stack([self.q, self.qd, self.qdd, self.qddd])


class OutputDifferentiator:
    """Eq. (13) for three joints, discretized exactly for a zero-order-held input q_m.

    ξ̇ = A ξ + b q_m with A = [[−a1, 1, 0, 0], [−a2, 0, 1, 0], [−a3, 0, 0, 1], [−a4, 0, 0, 0]],
    b = [a1, a2, a3, a4]; ξ_{k+1} = e^{A t_s} ξ_k + A⁻¹(e^{A t_s} − I) b q_m,k (exact under ZOH).
    """

    def __init__(self, a, dt: float):
        a = np.asarray(a, dtype=float)
        if a.shape != (4,) or np.any(a <= 0):
            raise ValueError(f"differentiator gains a1..a4 must be 4 positive numbers, got {a!r}")
        self.a, self.dt = a, float(dt)
        A = np.zeros((4, 4))
        A[:, 0] = -a
        A[0, 1] = A[1, 2] = A[2, 3] = 1.0
        self.A, self.b = A, a.copy()
        self.Ad = expm(A * self.dt)
        self.Bd = np.linalg.solve(A, (self.Ad - np.eye(4)) @ self.b)
        self.xi = np.zeros((4, 3))

    @classmethod
    def with_pole(cls, omega: float, dt: float) -> "OutputDifferentiator":
        return cls(quadruple_pole_gains(omega), dt)

    def reset(self, q_m0) -> None:
        """ξ1 = q_m(0), ξ2 = ξ3 = ξ4 = 0 (MODEL.md §7)."""
        self.xi = np.zeros((4, 3))
        self.xi[0] = np.asarray(q_m0, dtype=float)

    def update(self, t: float, q_m) -> DesiredTrajectory:
        """Output ξ(t_k) with its rate for the input q_m(t_k), then advance to t_{k+1}."""
        q_m = np.asarray(q_m, dtype=float)
        rates = self.A @ self.xi + np.outer(self.b, q_m)
        out = DesiredTrajectory(self.xi[0].copy(), self.xi[1].copy(), self.xi[2].copy(), self.xi[3].copy(), rates)
        self.xi = self.Ad @ self.xi + np.outer(self.Bd, q_m)
        return out
