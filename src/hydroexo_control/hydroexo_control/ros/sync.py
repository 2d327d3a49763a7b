"""Group messages of several topics by their header stamp (the exact-time policy of message_filters,
which is not on PyPI)."""
from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterable
from typing import Any

__all__ = ["StampSynchronizer"]


class StampSynchronizer:
    """Collects one message per required topic for each stamp; returns the set once complete.

    Older incomplete stamps are dropped (and counted) when a newer stamp completes, and at most
    ``max_pending`` stamps are buffered.
    """

    def __init__(self, topics: Iterable[str], max_pending: int = 50):
        self.topics = tuple(topics)
        self.max_pending = max_pending
        self._pending: OrderedDict[int, dict] = OrderedDict()
        self.dropped = 0

    def add(self, topic: str, stamp: int, msg: Any) -> tuple[int, dict[str, Any]] | None:
        """Add a message; returns ``(stamp, {topic: msg})`` when that stamp is complete, else None."""
        slot = self._pending.setdefault(stamp, {})
        slot[topic] = msg
        if len(self._pending) > self.max_pending:
            self._pending.popitem(last=False)
            self.dropped += 1
        if len(slot) < len(self.topics):
            return None
        for old in [s for s in self._pending if s < stamp]:
            del self._pending[old]
            self.dropped += 1
        del self._pending[stamp]
        return stamp, slot
