"""Batch runner: one scenario run = plant + the same controller laws the ROS nodes wrap.

The per-sample order is the ROS graph's: measure at t_k -> intent (q_m) -> motion (u) -> plant
holds u over [t_k, t_k + t_s). Two engines: the fused closed loop compiled to C (default) and the
objects called one sample at a time (``engine="objects"``, what the nodes do), equal in every metric.
"""
from __future__ import annotations

import math
import sys
import time
import warnings
from dataclasses import dataclass, field

from hydroexo_sim import PlantFault
from hydroexo_sim.model import ExoModel, WorkspaceError

from ..controllers import ArcController, ControllerGains, nominal_theta_q
from ..runs import RunRecord, RunSpec, Scenario, build_rig, hydraulics_metrics, run_metrics, scenario_gains
from ..runs.fused import fused_chunk, run_fused

__all__ = ["RunResult", "ProgressLine", "simulate", "prepare", "ENGINES"]

#: how a run is executed: "compiled" — the fused closed loop in C (:mod:`..runs.fused`), the
#: default; "objects" — the controller objects and the plant called per sample, as the ROS nodes
#: call them (the reference)
ENGINES = ("compiled", "objects")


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
             nominal: ExoModel | None = None, progress=None, machine: ExoModel | None = None,
             engine: str = "compiled") -> RunResult:
    """Run one controller combination of ``scenario`` for its duration; a plant fault ends the run
    (``stable`` False in the metrics) — nothing is raised for a fault of the closed loop.
    ``nominal`` is the controllers' design model, ``machine`` the true one (default: the same).
    ``engine``: one of :data:`ENGINES`; both give the same metrics (a test holds them to 1e-9).
    ``wall_time`` is the loop's alone (not the build, not a first compilation)."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    gains = gains or scenario_gains(scenario)
    if engine == "compiled":
        return _simulate_compiled(scenario, spec, gains, nominal, progress, machine)
    return _simulate_objects(scenario, spec, gains, nominal, progress, machine)


_WARNED: list[bool] = []


def prepare(scenario: Scenario, spec: RunSpec, gains: ControllerGains | None = None,
            nominal: ExoModel | None = None, machine: ExoModel | None = None) -> None:
    """Compile the fused loop ``simulate`` will run for this run (cached in the process and on
    disk): done before forking workers, so that each variant is compiled once."""
    fused_chunk(build_rig(scenario, spec, gains or scenario_gains(scenario), nominal, machine))


def _simulate_compiled(scenario: Scenario, spec: RunSpec, gains: ControllerGains, nominal: ExoModel | None,
                       progress, machine: ExoModel | None) -> RunResult:
    rig = build_rig(scenario, spec, gains, nominal, machine)
    n = int(round(scenario.duration / gains.dt))
    chunk = fused_chunk(rig)
    if not chunk.native:  # no C compiler (or HYDROEXO_CODEGEN=0): the objects are faster than the VM
        if not _WARNED:
            warnings.warn("hydroexo: the fused loop is not compiled to C here; running the controller objects",
                          RuntimeWarning, stacklevel=3)
            _WARNED.append(True)
        return _simulate_objects(scenario, spec, gains, nominal, progress, machine)
    t0 = time.perf_counter()
    res = run_fused(rig, scenario, n, progress, chunk)
    wall = time.perf_counter() - t0
    return _result(scenario, spec, rig, res.series, res.fault, res.fault_state, res.saturation_count, res.events,
                   wall, progress)


def _result(scenario: Scenario, spec: RunSpec, rig, series: dict, fault: str | None, fault_state: dict | None,
            saturation_count: int, events: dict, wall: float, progress) -> RunResult:
    """The run's metrics and result, whichever engine ran it."""
    if progress is not None:
        progress(series["t"][-1] if series["t"].size else 0.0, done=True)
    adaptive_q = isinstance(rig.motion.low_level, ArcController)
    metrics = run_metrics(scenario, spec, series, fault, nominal_theta_q(rig.nominal) if adaptive_q else None,
                          saturation_count, hydraulics_metrics(events, rig.plant.model.params))
    metrics["fault_state"] = fault_state
    metrics["wall_time_s"] = wall
    metrics["realtime_factor"] = (series["t"][-1] / wall) if wall > 0 and series["t"].size else None
    return RunResult(scenario.name, spec, metrics, series, fault, wall)


def _simulate_objects(scenario: Scenario, spec: RunSpec, gains: ControllerGains, nominal: ExoModel | None,
                      progress, machine: ExoModel | None) -> RunResult:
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
    return _result(scenario, spec, rig, record.series(scenario), fault, fault_state, low.saturation_count,
                   plant.hydraulic_events(), wall, progress)
