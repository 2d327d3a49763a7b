"""What the machine (simulated plant or hardware driver) reports to the controllers.

A hardware driver must provide exactly :class:`Measurements` and accept a valve command u [V];
the ROS messages of the node graph carry the same fields (docs/hardware_contract.md).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Measurements", "JOINT_NAMES", "CHAMBER_NAMES"]

JOINT_NAMES = ("ankle", "knee", "hip")
#: The order of per-chamber arrays (hydraulic reports): chamber 1 (piston side, A1) of each joint, then chamber 2.
CHAMBER_NAMES = tuple(f"{joint}.chamber{c}" for c in (1, 2) for joint in JOINT_NAMES)


@dataclass(frozen=True)
class Measurements:
    """One sample of what a real exoskeleton measures, all (3,) float arrays, SI units.

    t: sample time [s]; q: joint angles [rad] (ankle, knee, hip); qd: encoder velocity [rad/s];
    p1, p2: absolute chamber pressures [Pa]; f_hm: interaction wrench at the back plate
    [F_x (N), F_y (N), τ_z (N m)] in the world frame (MODEL.md §3).
    """

    t: float
    q: np.ndarray
    qd: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    f_hm: np.ndarray
