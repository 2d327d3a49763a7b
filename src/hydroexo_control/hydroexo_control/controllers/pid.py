"""C1: independent-joint PID with velocity feedforward (paper IV-B, eq. (47))."""
from __future__ import annotations

import numpy as np

from hydroexo_sim.interfaces import Measurements

from .differentiator import DesiredTrajectory
from .gains import PidGains
from .law import Law, LawEvaluator, LawRunner, StateEntry, saturate_expr
from .types import LowLevelOutput

__all__ = ["PidController", "pid_law"]


def _pid_step(s: dict, i: dict, p: dict) -> tuple[dict, dict]:
    z2 = i["q"] - i["ref_q"]
    z2_dot = i["qd"] - i["ref_qd"]
    u_raw = -p["kp"] * z2 - p["ki"] * s["integral"] - p["kd"] * z2_dot + p["vf"] * i["ref_qd"]
    u, saturated = saturate_expr(u_raw, p["u_max"])
    return ({"integral": s["integral"] + p["dt"] * z2},
            {"u": u, "u_raw": u_raw, "saturated": saturated, "z2": z2, "z2_dot": z2_dot})


_LAW: list[Law] = []


def pid_law() -> Law:
    """Eq. (47) with the command saturation, as a :class:`~.law.Law`."""
    if not _LAW:
        _LAW.append(Law.build(
            "pid", state=[("integral", 3)], inputs=[("q", 3), ("qd", 3), ("ref_q", 3), ("ref_qd", 3)],
            params=[("kp", 3), ("ki", 3), ("kd", 3), ("vf", 3), ("dt", 1), ("u_max", 1)],
            outputs=[("u", 3), ("u_raw", 3), ("saturated", 3), ("z2", 3), ("z2_dot", 3)], body=_pid_step))
    return _LAW[0]


class PidController(LawRunner):
    """u = −K_p z2 − K_I ∫z2 dt − K_d ż2 + VF ẋ_2d   [V], eq. (47).

    z2 = q − q̂_m, ż2 = q̇ − q̂̇_m from the encoder velocity, ẋ_2d = q̂̇_m (the differentiator's
    velocity). The integral is the rectangle rule at t_s; no anti-windup, as in the paper (the
    command still saturates at ±u_max and each saturated sample is counted). The per-sample step
    is :func:`pid_law`.
    """

    name = "c1"

    def __init__(self, gains: PidGains, dt: float, u_max: float):
        self.gains, self.dt, self.u_max = gains, float(dt), float(u_max)
        self._ev = LawEvaluator(pid_law())
        self._ev.params[:] = self.law.params.pack({"kp": gains.kp * np.ones(3), "ki": gains.ki * np.ones(3),
                                                   "kd": gains.kd * np.ones(3), "vf": gains.vf * np.ones(3),
                                                   "dt": self.dt, "u_max": self.u_max})
        self._o = self.law.outputs.slices
        self.reset()

    integral = StateEntry("∫z2 dt [rad s].")

    def reset(self, meas: Measurements | None = None) -> None:
        self._ev.state[:] = 0.0
        self.saturation_count = 0

    def restart(self, meas: Measurements) -> None:
        """Bumpless restart mid-run: C1 has no state but its integral, which is kept."""

    def update(self, t: float, meas: Measurements, ref: DesiredTrajectory) -> LowLevelOutput:
        ev, o = self._ev, self._o
        ev.inputs[0:3], ev.inputs[3:6], ev.inputs[6:9], ev.inputs[9:12] = meas.q, meas.qd, ref.q, ref.qd
        out = ev.step().copy()
        sat = out[o["saturated"]] != 0.0
        self.saturation_count += int(sat.any())
        return LowLevelOutput(t, out[o["u"]], out[o["u_raw"]], sat, out[o["z2"]], {"z2_dot": out[o["z2_dot"]]})
