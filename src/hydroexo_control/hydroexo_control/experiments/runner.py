"""Batch runner: one scenario run = plant + the same controller objects the ROS nodes wrap.

The per-sample order is the ROS graph's: measure at t_k -> intent (q_m) -> motion (u) -> plant
holds u over [t_k, t_k + t_s).
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

from hydroexo_sim import PlantFault
from hydroexo_sim.model import ExoModel, WorkspaceError

from ..controllers import ArcController, ControllerGains, nominal_theta_q
from ..runs import RunRecord, RunSpec, Scenario, build_rig, hydraulics_metrics, run_metrics, scenario_gains

__all__ = ["RunResult", "ProgressLine", "simulate"]


@dataclass
class RunResult:
    scenario: str
    spec: RunSpec
    metrics: dict
    series: dict = field(repr=False)
    fault: str | None
    wall_time: float


class ProgressLine:
    """A one-line progress display on stderr (rewritten in place on a terminal)."""

    def __init__(self, prefix: str, total: float, stream=sys.stderr, min_interval: float = 0.5):
        self.prefix, self.total, self.stream = prefix, total, stream
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.min_interval = min_interval if self.tty else 5.0
        self.t0 = self._last = time.perf_counter()

    def __call__(self, t: float, done: bool = False) -> None:
        now = time.perf_counter()
        if not done and now - self._last < self.min_interval:
            return
        self._last = now
        wall = now - self.t0
        rtf = t / wall if wall > 0 else math.inf
        msg = f"{self.prefix} {t:6.2f}/{self.total:.2f} s  {100 * t / self.total:5.1f} %  {rtf:5.2f}x real time"
        end = "\n" if done or not self.tty else ""
        self.stream.write(("\r" if self.tty else "") + msg + end)
        self.stream.flush()


def simulate(scenario: Scenario, spec: RunSpec, gains: ControllerGains | None = None,
             nominal: ExoModel | None = None, progress=None, machine: ExoModel | None = None) -> RunResult:
    """Run one controller combination of ``scenario`` for its duration; a plant fault ends the run
    (``stable`` False in the metrics) — nothing is raised for a fault of the closed loop.
    ``nominal`` is the controllers' design model, ``machine`` the true one (default: the same)."""
    gains = gains or scenario_gains(scenario)
    rig = build_rig(scenario, spec, gains, nominal, machine)
    plant, intent, motion = rig.plant, rig.intent, rig.motion
    n = int(round(scenario.duration / gains.dt))
    record = RunRecord(n + 1)
    low = motion.low_level
    adaptive_q = isinstance(low, ArcController)
    fault, fault_state = None, None
    t0 = time.perf_counter()
    for k in range(n + 1):
        meas = plant.measure()
        t = meas.t
        try:
            if intent is not None:
                io = intent.update(t, meas)
                q_m = io.q_m
            else:
                q_m = rig.reference(t)
            cmd = motion.update(t, meas, q_m)
        except WorkspaceError as exc:
            fault = f"motion intent left the workspace at t = {t:.3f} s: {exc}"
            break
        state, truth = plant.state, plant.truth()
        extra = {}
        if intent is not None:
            extra.update(x_m=io.x_m, theta_f=io.theta_f)
        if adaptive_q:
            extra.update(theta_q=low.theta, theta_o=low.theta_o)
        record.append(t=t, q=state["q"], q_ref=cmd.reference.q, x_h=truth.x_h, x_e=truth.x_e,
                      f=plant.interaction_wrench(), u=cmd.u, p1=state["p1"], p2=state["p2"], **extra)
        if k == n:
            break
        try:
            plant.step(cmd.u)
        except PlantFault as exc:
            fault, fault_state = str(exc), exc.state
            break
        if progress is not None:
            progress(plant.t)
    wall = time.perf_counter() - t0
    series = record.series(scenario)
    if progress is not None:
        progress(series["t"][-1] if series["t"].size else 0.0, done=True)
    metrics = run_metrics(scenario, spec, series, fault, nominal_theta_q(rig.nominal) if adaptive_q else None,
                          low.saturation_count, hydraulics_metrics(plant.hydraulic_events(), plant.model.params))
    metrics["fault_state"] = fault_state
    metrics["wall_time_s"] = wall
    metrics["realtime_factor"] = (series["t"][-1] / wall) if wall > 0 and series["t"].size else None
    return RunResult(scenario.name, spec, metrics, series, fault, wall)
