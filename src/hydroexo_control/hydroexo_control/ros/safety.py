"""Fault latching and health reporting shared by the nodes (diagnostic_msgs/DiagnosticArray)."""
from __future__ import annotations

import math
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

__all__ = ["FaultLatch", "LogThrottle", "diagnostics"]


class LogThrottle:
    """At most one message per ``period_s`` (monotonic clock); those held back are counted and
    the count is told with the next one that passes.

    Why: rclpy looks up its caller's source file and line for every log call (≈ 0.3–1 ms of CPU
    here, more than a whole control period), and under load a stale-data outage recurs every few
    periods: logging each one took a fifth of the loop's CPU and made the lag worse.
    """

    def __init__(self, period_s: float = 1.0) -> None:
        self.period_s = period_s
        self.last = -math.inf
        self.held = 0

    def admit(self) -> str | None:
        """None if a message passed less than ``period_s`` ago (this one is counted, not logged);
        else the note to append to the message ("" or how many were held back). The caller logs:
        rclpy ties a severity to each call site, so the throttle must not log for several."""
        now = time.monotonic()
        if now - self.last < self.period_s:
            self.held += 1
            return None
        note = f" (and {self.held} more like it since the last one, {now - self.last:.1f} s ago)" if self.held else ""
        self.last, self.held = now, 0
        return note


class FaultLatch:
    """The first fault is kept (and logged once) until :meth:`clear`; later ones are only counted.

    A latched node commands its safe state on every sample until cleared (see README, faults).
    Stale-data faults, which clear themselves and may recur every few periods under load, are
    logged (trip and clear) at most once a second each, with the count of those not logged.
    """

    def __init__(self, logger: Any) -> None:
        self.logger = logger
        self._stale_trips, self._stale_clears = LogThrottle(), LogThrottle()
        self.kind = ""
        self.reason = ""
        self.t: float | None = None
        self.count = 0
        self.cleared = 0

    @property
    def active(self) -> bool:
        return bool(self.reason)

    def trip(self, reason: str, t: float | None = None, kind: str = "bad") -> bool:
        """Latch ``reason``; returns True (and logs) only for the first fault since the last clear.

        ``kind`` "bad" (unusable data: cleared only by :meth:`clear`) or "stale" (missing data:
        the node clears it itself when fresh data resumes). A bad-data fault is never downgraded.
        """
        self.count += 1
        if self.reason:
            if kind == "bad" and self.kind == "stale":
                self.kind, self.reason = kind, reason
            return False
        self.kind, self.reason, self.t = kind, reason, t
        where = f" at t = {t:.3f} s" if t is not None else ""
        message = f"FAULT{where}: {reason} -> safe state until cleared"
        if kind != "stale":
            self.logger.error(message)
        elif (note := self._stale_trips.admit()) is not None:
            self.logger.error(message + note)
        return True

    def clear(self) -> str:
        old, kind, self.reason, self.t, self.kind = self.reason, self.kind, "", None, ""
        if old:
            self.cleared += 1
            if kind != "stale":
                self.logger.warning(f"fault cleared: {old}")
            elif (note := self._stale_clears.admit()) is not None:
                self.logger.warning(f"fault cleared: {old}{note}")
        return old


def diagnostics(stamp: Any, name: str, hardware_id: str, level: int, message: str, values: dict) -> DiagnosticArray:
    st = DiagnosticStatus(name=name, hardware_id=hardware_id, level=bytes([level]) if isinstance(level, int) else level,
                          message=message)
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    arr.status = [st]
    return arr
