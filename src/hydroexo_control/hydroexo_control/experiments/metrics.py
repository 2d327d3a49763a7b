"""Per-run metrics (MODEL.md §7; the metrics.json schema of the experiments issue). SI units."""
from __future__ import annotations

import math

import numpy as np

__all__ = ["run_metrics", "rms", "peak"]


def rms(x: np.ndarray) -> list:
    """Root mean square per column; None per column for an empty series (e.g. a run that ended early)."""
    x = np.asarray(x, dtype=float)
    if x.shape[0] == 0:
        return [None] * x.shape[1]
    return np.sqrt(np.mean(x**2, axis=0)).tolist()


def peak(x: np.ndarray) -> list:
    """Largest absolute value per column; None per column for an empty series."""
    x = np.asarray(x, dtype=float)
    if x.shape[0] == 0:
        return [None] * x.shape[1]
    return np.max(np.abs(x), axis=0).tolist()


def _finite_or_none(values) -> list:
    return [float(v) if v is not None and np.isfinite(v) else None for v in values]


def run_metrics(scenario, spec, series: dict, fault: str | None, theta_q_nominal, saturation_count: int) -> dict:
    """Metrics of one run from its recorded series.

    Tracking error is q − x_2d for reference 'trajectory' (Set1), q − q̂_m otherwise. "Last period"
    is the final trajectory period of the requested duration; it is empty (None) if the run ended early.
    """
    t, f, u = series["t"], series["f"], series["u"]
    e = series["q"] - series["q_ref"]
    period = scenario.trajectory.period
    t_end_planned = scenario.duration
    last = t >= t_end_planned - period - 1e-9 if math.isfinite(period) else np.ones_like(t, dtype=bool)
    if fault is not None:
        last = np.zeros_like(t, dtype=bool)
    finite = bool(np.all(np.isfinite(f)) and np.all(np.isfinite(e)))
    theta_q = series["theta_q"][-1] if series["theta_q"].size and np.all(np.isfinite(series["theta_q"][-1])) else None
    theta_o = series["theta_o"][-1] if series["theta_o"].size and np.all(np.isfinite(series["theta_o"][-1])) else None
    theta_f = series["theta_f"][-1] if series["theta_f"].size and np.all(np.isfinite(series["theta_f"][-1])) else None
    delta_err = None
    if spec.high_level is not None and series["theta_f"].size:
        delta_err = rms(series["theta_f"][:, 3:6] - series["x_h"])
    return {
        "label": spec.label,
        "high_level": spec.high_level,
        "low_level": spec.low_level,
        "shank_load_kg": scenario.load_mass if spec.shank_load else 0.0,
        "duration_s": float(t[-1]) if t.size else 0.0,
        "force_rms": rms(f),
        "force_peak": peak(f),
        "force_rms_last_period": rms(f[last]),
        "track_rms": rms(e),
        "track_peak": peak(e),
        "track_rms_last_period": rms(e[last]),
        "u_peak": peak(u),
        "saturation_count": int(saturation_count),
        "theta_q_final": _finite_or_none(theta_q) if theta_q is not None else [None] * 17,
        "theta_q_observer_final": _finite_or_none(theta_o) if theta_o is not None else [None] * 17,
        "theta_q_nominal": _finite_or_none(theta_q_nominal) if theta_q_nominal is not None else [None] * 17,
        "theta_f_final": _finite_or_none(theta_f) if theta_f is not None else [None] * 6,
        "delta_1n_error_rms": delta_err,
        "stable": fault is None and finite,
        "fault": fault,
    }
