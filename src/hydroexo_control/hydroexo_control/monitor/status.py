"""The monitor's live status line: run time, force RMS so far, tracking error, sample rate, faults."""
from __future__ import annotations

import math
import time

import numpy as np

__all__ = ["StatusLine"]


class StatusLine:
    """Running statistics of the interaction wrench and the newest tracking error, formatted.

    ``t`` in the line is the run's time: the sample's stamp in lockstep (simulated time), the time
    since the first sample in realtime (stamps there are wall-clock times).
    """

    def __init__(self, mode: str):
        self.mode = mode
        self.f_sq = [0.0, 0.0, 0.0]  # Σ F² per axis
        self.n = 0
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self.tracking_error: list[float] | None = None  # of the newest controller state that had one
        self._last = (0, time.monotonic())

    def wrench(self, ns: int, fx: float, fy: float, tz: float) -> None:
        if self.first_ns is None:
            self.first_ns = ns
        self.last_ns = ns
        sq = self.f_sq
        sq[0] += fx * fx
        sq[1] += fy * fy
        sq[2] += tz * tz
        self.n += 1

    def controller_error(self, error) -> None:
        """The newest tracking error [rad]; a safe-state answer (NaN) does not replace a real one."""
        if all(math.isfinite(x) for x in error):
            self.tracking_error = [float(x) for x in error]

    def run_time(self) -> float:
        """The run's time [s] at the newest sample."""
        if self.last_ns is None:
            return 0.0
        return (self.last_ns - (self.first_ns or 0)) * 1e-9 if self.mode == "realtime" else self.last_ns * 1e-9

    def line(self, faults: str) -> str:
        if self.n == 0:
            return "[monitor] waiting for the first sample ..."
        n_now, t_now = self.n, time.monotonic()
        n_prev, t_prev = self._last
        self._last = (n_now, t_now)
        rate = (n_now - n_prev) / (t_now - t_prev) if t_now > t_prev else 0.0
        f = np.sqrt(np.array(self.f_sq) / self.n)
        err = "-" if self.tracking_error is None else "[" + ", ".join(f"{x:.2e}" for x in self.tracking_error) + "] rad"
        return (f"[monitor] t = {self.run_time():7.3f} s | F_rms = [{f[0]:.3g} N, {f[1]:.3g} N, {f[2]:.3g} N m]"
                f" | tracking error {err} | {rate:6.0f} samples/s | faults: {faults or 'none'}")
