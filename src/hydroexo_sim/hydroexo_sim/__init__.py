"""hydroexo_sim: the plant simulator of the 3-DOF hydraulic leg exoskeleton (eq. (1) of the paper)."""
from .plant import HydraulicExoPlant, MeasurementNoise, PlantDisturbances, PlantFault, PlantTruth

__all__ = ["HydraulicExoPlant", "MeasurementNoise", "PlantDisturbances", "PlantFault", "PlantTruth"]
