"""The monitor's live status line: run time, force RMS so far, tracking error, sample rate, faults."""
from __future__ import annotations

import math
import time

import numpy as np

__all__ = ["StatusLine", "KeepUp"]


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


class KeepUp:
    """Does a realtime run keep up with its period? Fed the plant's running counters (each
    PlantReport, every 0.5 s), it judges the newest ``window_s`` of wall time: the loop lags when
    it stepped at less than ``min_rate_hz`` or more than ``max_late`` of its samples were not
    answered within one period (late or never answered).

    :attr:`lagging` is the newest judgement; :meth:`report` sums the run up for ``summary.json``.
    """

    def __init__(self, min_rate_hz: float = 990.0, max_late: float = 0.05, window_s: float = 1.0):
        self.min_rate_hz, self.max_late, self.window_s = min_rate_hz, max_late, window_s
        self._history: list[tuple[float, int, int]] = []  # (wall_s, steps, on-time answers)
        self.lagging = False
        self.now: tuple[float, float] | None = None  # (rate_hz, late fraction) over the newest window
        self.windows = self.lagging_windows = 0
        self.worst_rate_hz = math.inf
        self.worst_late = 0.0

    def add(self, wall_s: float, steps: int, commands_received: int, commands_late: int) -> bool | None:
        """One report of the plant's counters (``wall_s`` since its first sample); returns whether
        the newest window lags, or None until a window of wall time has passed. Counters that are
        not finite numbers, or go back (a restarted or foreign reporter), restart the judgement."""
        values = (wall_s, steps, commands_received, commands_late)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
            return None
        if self._history and (wall_s <= self._history[-1][0] or steps < self._history[-1][1]):
            self._history = []
        self._history.append((wall_s, steps, commands_received - commands_late))
        start = next((h for h in reversed(self._history) if wall_s - h[0] >= self.window_s), None)
        if start is None:
            return None
        self._history = self._history[self._history.index(start):]
        dt, dsteps, don_time = wall_s - start[0], steps - start[1], self._history[-1][2] - start[2]
        rate = dsteps / dt
        late = 1.0 - don_time / dsteps if dsteps > 0 else 1.0
        self.now = (rate, max(0.0, late))
        self.lagging = rate < self.min_rate_hz or late > self.max_late
        self.windows += 1
        self.lagging_windows += self.lagging
        self.worst_rate_hz = min(self.worst_rate_hz, rate)
        self.worst_late = max(self.worst_late, self.now[1])
        return self.lagging

    def describe(self) -> str:
        """e.g. "655 Hz, 80 % of samples answered late (last 1 s)"."""
        if self.now is None:
            return "not judged yet"
        return f"{self.now[0]:.0f} Hz, {100 * self.now[1]:.0f} % of samples answered late (last {self.window_s:g} s)"

    def report(self) -> dict:
        """``keeps_up`` (no window lagged) and the figures behind it."""
        return {"keeps_up": self.windows > 0 and self.lagging_windows == 0, "windows_judged": self.windows,
                "windows_lagging": self.lagging_windows,
                "worst_rate_hz": None if self.windows == 0 else round(self.worst_rate_hz, 1),
                "worst_late_fraction": None if self.windows == 0 else round(self.worst_late, 4),
                "criteria": {"min_rate_hz": self.min_rate_hz, "max_late_fraction": self.max_late,
                             "window_s": self.window_s}}
