"""What a run is, below both the ROS nodes and the batch experiments: the scenario files
(:mod:`.scenario`), the one builder of plant + controllers (:mod:`.rig`), the record of a run's
samples (:mod:`.record`) and its metrics (:mod:`.metrics`). Both the batch runner and the ROS
graph assemble, record and measure a run through these modules, so the two cannot drift apart."""
from .metrics import add_load_change_metrics, hydraulics_metrics, load_change_metrics, run_metrics
from .record import RunRecord, series_from_samples
from .rig import Rig, build_intent, build_motion, build_plant, build_rig, reset_controllers, scenario_gains
from .scenario import RunSpec, Scenario, load_scenario, scenario_names

__all__ = ["RunSpec", "Scenario", "load_scenario", "scenario_names", "Rig", "build_intent", "build_motion",
           "build_plant", "build_rig", "reset_controllers", "scenario_gains", "RunRecord", "series_from_samples",
           "run_metrics", "hydraulics_metrics", "load_change_metrics", "add_load_change_metrics"]
