"""Group messages of several topics by their header stamp (the exact-time policy of message_filters,
which is not on PyPI), so that nothing a careless or hostile publisher sends can starve the
sample a node waits for."""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

__all__ = ["StampSynchronizer", "Conflict"]


@dataclass(frozen=True)
class Conflict:
    """Two different messages of one topic for one stamp: which one is the machine's cannot be told."""

    topic: str
    stamp: int


class StampSynchronizer:
    """Collects one message per required topic for each stamp; returns the set once complete.

    * A stamp at or before the newest completed one is too late: the message is dropped and
      counted (``late``), never buffered.
    * Two different messages (by their bytes) of one topic for one stamp give a :class:`Conflict`;
      the same bytes twice are one message.
    * At most ``max_pending`` stamps wait. When more arrive, the least complete one goes first,
      and among those the one farthest ahead of the newest completed stamp (``evicted``): a flood
      of one topic at made-up stamps cannot push out the sample that is being completed.
    * Older incomplete stamps are dropped (``dropped``) when a newer stamp completes.
    * A completed stamp more than ``future_tolerance_ns`` ahead of the newest completed one is
      held back (``future``) until a second one within that tolerance of it confirms the new time
      base: one made-up future sample cannot make every real sample "late".
    """

    def __init__(self, topics: Iterable[str], max_pending: int = 50, future_tolerance_ns: int = 1_000_000_000):
        self.topics = tuple(topics)
        self.max_pending = max_pending
        self.future_tolerance_ns = future_tolerance_ns
        self._pending: dict[int, dict[str, tuple[Any, bytes]]] = {}
        self.last_complete: int | None = None
        self._suspect: int | None = None
        self.dropped = self.late = self.evicted = self.future = 0

    def add(self, topic: str, stamp: int, msg: Any, data: bytes = b"") -> tuple[int, dict[str, Any]] | Conflict | None:
        """Add a message (``data``: its bytes, to tell a different message from a repeat); returns
        ``(stamp, {topic: msg})`` when that stamp is complete, a :class:`Conflict`, or None."""
        if self.last_complete is not None and stamp <= self.last_complete:
            self.late += 1
            return None
        slot = self._pending.setdefault(stamp, {})
        if topic in slot:
            if slot[topic][1] != data:
                del self._pending[stamp]
                return Conflict(topic, stamp)
            return None
        slot[topic] = (msg, data)
        if len(self._pending) > self.max_pending:
            self._evict(keep=stamp)
        if len(slot) < len(self.topics):
            return None
        if self.last_complete is not None and stamp - self.last_complete > self.future_tolerance_ns:
            confirmed = self._suspect is not None and 0 < stamp - self._suspect <= self.future_tolerance_ns
            if not confirmed:
                del self._pending[stamp]
                self._suspect = stamp
                self.future += 1
                return None
        self._suspect = None
        for old in [s for s in self._pending if s < stamp]:
            del self._pending[old]
            self.dropped += 1
        del self._pending[stamp]
        self.last_complete = stamp
        return stamp, {t: m for t, (m, _) in slot.items()}

    def _evict(self, keep: int) -> None:
        base = self.last_complete if self.last_complete is not None else min(self._pending)
        victim = min((s for s in self._pending if s != keep),
                     key=lambda s: (len(self._pending[s]), -abs(s - base)), default=None)
        if victim is None:
            return
        del self._pending[victim]
        self.evicted += 1
