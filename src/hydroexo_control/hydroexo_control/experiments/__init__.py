"""Batch experiments: scenario files, the runner (same controller objects as the ROS nodes), metrics,
the paper's claims, figures. CLI: ``python -m hydroexo_control.experiments``."""
from .runner import RunResult, build_rig, scenario_gains, simulate
from .scenario import RunSpec, Scenario, load_scenario, scenario_names

__all__ = ["RunResult", "RunSpec", "Scenario", "build_rig", "load_scenario", "scenario_gains", "scenario_names",
           "simulate"]
