"""Outputs shared by the low-level controllers."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["LowLevelOutput", "saturate"]


@dataclass(frozen=True)
class LowLevelOutput:
    """One tick of a low-level controller.

    u: valve command after saturation [V]; u_raw: before; saturated: per joint;
    tracking_error: z2 = q − q̂_m [rad]; diagnostics: law-specific internals (arrays).
    """

    t: float
    u: np.ndarray
    u_raw: np.ndarray
    saturated: np.ndarray
    tracking_error: np.ndarray
    diagnostics: dict = field(default_factory=dict)


def saturate(u_raw: np.ndarray, u_max: float) -> tuple[np.ndarray, np.ndarray]:
    """(clip(u, ±u_max), mask of saturated joints); a non-finite command becomes 0 V (cylinders lock)."""
    u = np.minimum(np.maximum(u_raw, -u_max), u_max)  # np.clip, cheaper on 3 numbers; NaN stays NaN
    saturated = u != u_raw  # clipped (|u| > u_max, ±inf included) or NaN
    if saturated.any():  # rare: only then look for non-finite entries
        u[~np.isfinite(u_raw)] = 0.0
    return u, saturated
