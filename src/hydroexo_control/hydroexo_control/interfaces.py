"""What crosses the boundary between the machine (plant or hardware driver) and the controllers.

A hardware driver must provide exactly :class:`Measurements` and accept a valve command u [V];
the ROS messages of the node graph carry the same fields (see README, "Hardware contract").
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Measurements", "JOINT_NAMES", "MeasurementError", "validate_measurements"]

JOINT_NAMES = ("ankle", "knee", "hip")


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


class MeasurementError(ValueError):
    """A measurement is not usable (non-finite, wrong size, out of physical range, time going back)."""


def validate_measurements(m: Measurements, p_max: float, t_prev: float | None = None) -> None:
    """Reject a sample a controller must not act on; the message names the field and the value.

    ``p_max`` is the supply pressure [Pa]; pressures must lie in [0, p_max].
    """
    if not np.isfinite(m.t):
        raise MeasurementError(f"stamp is not finite: {m.t!r}")
    if t_prev is not None and m.t < t_prev:
        raise MeasurementError(f"stamp went backwards: {m.t:.6f} s after {t_prev:.6f} s")
    for name in ("q", "qd", "p1", "p2", "f_hm"):
        a = np.asarray(getattr(m, name))
        if a.shape != (3,):
            raise MeasurementError(f"{name} must have 3 elements, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise MeasurementError(f"{name} is not finite: {a.tolist()}")
    for name in ("p1", "p2"):
        a = np.asarray(getattr(m, name))
        if np.any(a < 0.0) or np.any(a > p_max):
            raise MeasurementError(f"{name} outside [0, {p_max:g}] Pa: {a.tolist()}")
