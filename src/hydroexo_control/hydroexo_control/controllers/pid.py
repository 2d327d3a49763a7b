"""C1: independent-joint PID with velocity feedforward (paper IV-B, eq. (47))."""
from __future__ import annotations

import numpy as np

from hydroexo_sim.interfaces import Measurements

from .differentiator import DesiredTrajectory
from .gains import PidGains
from .types import LowLevelOutput, saturate

__all__ = ["PidController"]


class PidController:
    """u = −K_p z2 − K_I ∫z2 dt − K_d ż2 + VF ẋ_2d   [V], eq. (47).

    z2 = q − q̂_m, ż2 = q̇ − q̂̇_m from the encoder velocity, ẋ_2d = q̂̇_m (the differentiator's
    velocity). The integral is the rectangle rule at t_s; no anti-windup, as in the paper (the
    command still saturates at ±u_max and each saturated sample is counted).
    """

    name = "c1"

    def __init__(self, gains: PidGains, dt: float, u_max: float):
        self.gains, self.dt, self.u_max = gains, float(dt), float(u_max)
        self.reset()

    def reset(self, meas: Measurements | None = None) -> None:
        self.integral = np.zeros(3)
        self.saturation_count = 0

    def restart(self, meas: Measurements) -> None:
        """Bumpless restart mid-run: C1 has no state but its integral, which is kept."""

    def update(self, t: float, meas: Measurements, ref: DesiredTrajectory) -> LowLevelOutput:
        g = self.gains
        z2 = meas.q - ref.q
        z2_dot = meas.qd - ref.qd
        u_raw = -g.kp * z2 - g.ki * self.integral - g.kd * z2_dot + g.vf * ref.qd
        self.integral = self.integral + self.dt * z2
        u, sat = saturate(u_raw, self.u_max)
        self.saturation_count += int(sat.any())
        return LowLevelOutput(t, u, u_raw, sat, z2, {"z2_dot": z2_dot})
