"""The discontinuous projection Proj of eq. (9) of every adaptation law ((9), (26), (34)), in numpy.

The laws run its CasADi form, :func:`~.law.projected_euler_step_expr`; this is the reference the
tests hold that form to (tests/test_arc.py, tests/test_differentiator_projection.py)."""
from __future__ import annotations

import numpy as np

__all__ = ["proj", "projected_euler_step"]


def proj(theta: np.ndarray, rate: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Proj_i(•) of (9): zero where θ_i sits on (or beyond) a bound and • points outwards, else •."""
    out = np.where((theta >= hi) & (rate > 0.0), 0.0, rate)
    return np.where((theta <= lo) & (out < 0.0), 0.0, out)


def projected_euler_step(theta: np.ndarray, rate: np.ndarray, dt: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """θ(t + dt) = clip(θ + dt · Proj(rate), lo, hi), for a period dt > 0 [s].

    The clip is the sampled-data form of the projection: an Euler step may overshoot a bound
    between samples, and the estimate must stay in Ω_θ at every sample (the ARC assumption).

    With the clip, Proj needs no separate test: where it zeroes a rate, θ_i is on (or beyond) a
    bound and the rate points outwards, so θ_i + dt·rate_i is on or beyond that bound too and clips
    onto it — where θ_i + dt·0 clips to. So the step is computed as clip(θ + dt·rate), which gives
    the same numbers with a third of the numpy calls (tests check it against :func:`proj`).
    """
    return np.minimum(np.maximum(theta + dt * rate, lo), hi)  # (np.clip costs more on short vectors)
