"""Outputs shared by the low-level controllers."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["LowLevelOutput"]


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
