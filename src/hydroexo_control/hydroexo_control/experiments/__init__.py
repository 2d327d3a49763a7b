"""Batch experiments: scenario files, the runner (same controller objects as the ROS nodes), metrics,
the paper's claims, figures. CLI: ``python -m hydroexo_control.experiments``."""
from ..runs import RunSpec, Scenario, build_rig, load_scenario, scenario_gains, scenario_names
from .runner import RunResult, simulate

__all__ = ["RunResult", "RunSpec", "Scenario", "build_rig", "load_scenario", "scenario_gains", "scenario_names",
           "simulate"]
