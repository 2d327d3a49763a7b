"""Fault latching and health reporting shared by the nodes (diagnostic_msgs/DiagnosticArray)."""
from __future__ import annotations

from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

__all__ = ["FaultLatch", "diagnostics"]


class FaultLatch:
    """The first fault is kept (and logged once) until :meth:`clear`; later ones are only counted.

    A latched node commands its safe state on every sample until cleared (see README, faults).
    """

    def __init__(self, logger: Any) -> None:
        self.logger = logger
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
        self.logger.error(f"FAULT{where}: {reason} -> safe state until cleared")
        return True

    def clear(self) -> str:
        old, self.reason, self.t, self.kind = self.reason, "", None, ""
        if old:
            self.cleared += 1
            self.logger.warning(f"fault cleared: {old}")
        return old


def diagnostics(stamp: Any, name: str, hardware_id: str, level: int, message: str, values: dict) -> DiagnosticArray:
    st = DiagnosticStatus(name=name, hardware_id=hardware_id, level=bytes([level]) if isinstance(level, int) else level,
                          message=message)
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    arr.status = [st]
    return arr
