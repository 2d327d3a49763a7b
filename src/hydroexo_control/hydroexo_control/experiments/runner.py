"""Batch runner: one scenario run = plant + the same controller objects the ROS nodes wrap.

The per-sample order is the ROS graph's: measure at t_k -> intent (q_m) -> motion (u) -> plant
holds u over [t_k, t_k + t_s).
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from hydroexo_sim import HydraulicExoPlant, MeasurementNoise, PlantDisturbances, PlantFault

from ..controllers import ArcController, ControllerGains, nominal_theta_q
from ..controllers.cascade import MotionController, make_intent
from ..config import config_path
from ..model import ExoModel, WorkspaceError
from ..signals import HumanMotion
from .metrics import hydraulics_metrics, run_metrics
from .scenario import RunSpec, Scenario

__all__ = ["RunResult", "Rig", "build_intent", "build_plant", "build_rig", "reset_controllers", "simulate",
           "scenario_gains"]


def scenario_gains(scenario: Scenario) -> ControllerGains:
    """config/controllers.yaml with the scenario's gain_overrides applied (validated together)."""
    return ControllerGains.from_yaml(config_path("controllers.yaml"), scenario.gain_overrides, scenario.source)


@dataclass
class Rig:
    """Everything one run needs, built from a scenario and a run spec (shared with the ROS bring-up)."""

    plant: HydraulicExoPlant
    intent: object | None
    motion: MotionController
    nominal: ExoModel
    reference: object          # x_2d(t) for reference 'trajectory'


def build_plant(scenario: Scenario, spec: RunSpec, gains: ControllerGains,
                nominal: ExoModel | None = None) -> HydraulicExoPlant:
    """The true machine of one run (with the scenario's shank load unless the run opts out), reset
    to the start state of MODEL.md §7."""
    nominal = nominal or ExoModel.default()
    attach = spec.attach_time(scenario)
    loaded = nominal.with_shank_load(scenario.load_mass, scenario.load_at) if attach is not None else nominal
    truth = loaded if attach == 0.0 else nominal  # a load attached later: the plant starts without it
    traj = scenario.trajectory
    plant = HydraulicExoPlant(truth, HumanMotion(traj, truth), gains.dt, scenario.substeps,
                              PlantDisturbances(**scenario.disturbances), MeasurementNoise(**scenario.noise))
    if attach is not None and attach > 0.0:
        plant.schedule_load_change(attach, loaded)
    plant.reset(traj(0.0))
    return plant


def build_intent(scenario: Scenario, spec: RunSpec, gains: ControllerGains, nominal: ExoModel):
    """The high level of one run, or None when the scenario feeds x_2d to the low level (Set1)."""
    if spec.high_level is None:
        return None
    return make_intent(spec.high_level, nominal, gains, spec.low_level)


def build_rig(scenario: Scenario, spec: RunSpec, gains: ControllerGains, nominal: ExoModel | None = None) -> Rig:
    """Plant (true machine) and controllers (nominal model), reset on the first measurement."""
    nominal = nominal or ExoModel.default()
    plant = build_plant(scenario, spec, gains, nominal)
    meas = plant.measure()
    motion = MotionController(spec.low_level, nominal, gains)
    intent = build_intent(scenario, spec, gains, nominal)
    reset_controllers(intent, motion, meas, scenario, nominal)
    return Rig(plant, intent, motion, nominal, scenario.trajectory)


def reset_controllers(intent, motion: MotionController, meas, scenario: Scenario, nominal: ExoModel) -> None:
    """Activate on the first measurement: Δ̂1n(0) = x_e(q(0)), differentiator at q_m(0), observer at q(0)."""
    if intent is not None:
        intent.reset(nominal.contact_pose(meas.q), meas.t)
        q_m0 = nominal.invkine(nominal.contact_pose(meas.q))
    else:
        q_m0 = scenario.trajectory(meas.t)
    motion.reset(meas, q_m0)


@dataclass
class RunResult:
    scenario: str
    spec: RunSpec
    metrics: dict
    series: dict = field(repr=False)
    fault: str | None
    wall_time: float


class _Series:
    """Preallocated time series of one run."""

    def __init__(self, n: int):
        z3 = lambda: np.full((n, 3), np.nan)  # noqa: E731
        self.t = np.full(n, np.nan)
        self.q, self.q_ref, self.f, self.u, self.p1, self.p2, self.x_m, self.x_h, self.x_e = (z3() for _ in range(9))
        self.theta_f = np.full((n, 6), np.nan)
        self.theta_q = np.full((n, 17), np.nan)
        self.theta_o = np.full((n, 17), np.nan)
        self.n = 0

    def as_dict(self) -> dict:
        k = self.n
        return {name: getattr(self, name)[:k] for name in
                ("t", "q", "q_ref", "f", "u", "p1", "p2", "x_m", "x_h", "x_e", "theta_f", "theta_q", "theta_o")}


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
             nominal: ExoModel | None = None, progress=None) -> RunResult:
    """Run one controller combination of ``scenario`` for its duration; a plant fault ends the run
    (``stable`` False in the metrics) — nothing is raised for a fault of the closed loop."""
    gains = gains or scenario_gains(scenario)
    rig = build_rig(scenario, spec, gains, nominal)
    plant, intent, motion = rig.plant, rig.intent, rig.motion
    n = int(round(scenario.duration / gains.dt))
    s = _Series(n + 1)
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
        i = s.n
        state = plant.state
        s.t[i], s.q[i], s.q_ref[i] = t, state["q"], cmd.reference.q
        truth = plant.truth()
        s.x_h[i], s.x_e[i] = truth.x_h, truth.x_e
        s.f[i], s.u[i], s.p1[i], s.p2[i] = plant.interaction_wrench(), cmd.u, state["p1"], state["p2"]
        if intent is not None:
            s.x_m[i], s.theta_f[i] = io.x_m, io.theta_f
        if adaptive_q:
            s.theta_q[i], s.theta_o[i] = low.theta, low.theta_o
        s.n += 1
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
    if progress is not None:
        progress(s.t[s.n - 1] if s.n else 0.0, done=True)
    series = s.as_dict()
    if scenario.reference == "trajectory":  # Set1: error against x_2d itself (MODEL.md §7)
        series["q_ref"] = scenario.trajectory.sample(series["t"]).T
    metrics = run_metrics(scenario, spec, series, fault, nominal_theta_q(rig.nominal) if adaptive_q else None,
                          low.saturation_count, hydraulics_metrics(plant.hydraulic_events(), plant.model.params))
    metrics["fault_state"] = fault_state
    metrics["wall_time_s"] = wall
    metrics["realtime_factor"] = (series["t"][-1] / wall) if wall > 0 and series["t"].size else None
    return RunResult(scenario.name, spec, metrics, series, fault, wall)
