"""Pair messages of several topics that carry the same header stamp (exact-time policy).

message_filters is not available from PyPI; this is the small part of it the
graph needs (image + detections of one camera). Plain Python, no rclpy.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Hashable, Sequence
from typing import Any


class ExactStampSync:
    """Emits a ``{key: msg}`` set once every key has a message with the same stamp.

    Older incomplete stamps are discarded once a newer set completes (they can no
    longer be in order); messages at or before the last emitted stamp are late.
    """

    def __init__(self, keys: Sequence[Hashable], queue_size: int = 30) -> None:
        if not keys:
            raise ValueError("ExactStampSync needs at least one key")
        if queue_size < 1:
            raise ValueError("queue_size must be >= 1")
        self.keys = tuple(keys)
        self.queue_size = queue_size
        self._buffers: dict[Hashable, OrderedDict[int, Any]] = {k: OrderedDict() for k in self.keys}
        self.last_emitted: int | None = None
        self.matched = 0
        self.unmatched = 0  # discarded without a partner
        self.late = 0  # arrived after a newer set was emitted
        self.duplicates = 0

    def add(self, key: Hashable, stamp_ns: int, msg: Any) -> list[tuple[int, dict[Hashable, Any]]]:
        """Add one message; returns the sets completed by it (at most one)."""
        buffer = self._buffers[key]
        if self.last_emitted is not None and stamp_ns <= self.last_emitted:
            self.late += 1
            return []
        if stamp_ns in buffer:
            self.duplicates += 1
        buffer[stamp_ns] = msg
        if len(buffer) > self.queue_size:
            oldest = min(buffer)
            del buffer[oldest]
            self.unmatched += 1
        if not all(stamp_ns in self._buffers[k] for k in self.keys):
            return []
        matched = {k: self._buffers[k].pop(stamp_ns) for k in self.keys}
        for other in self._buffers.values():
            stale = [s for s in other if s < stamp_ns]
            for s in stale:
                del other[s]
            self.unmatched += len(stale)
        self.last_emitted = stamp_ns
        self.matched += 1
        return [(stamp_ns, matched)]

    def restart(self) -> None:
        """Start a new timeline (the source started over): what waits for a partner is discarded,
        counted unmatched, and no stamp is late until the next set."""
        self.unmatched += self.pending()
        for buffer in self._buffers.values():
            buffer.clear()
        self.last_emitted = None

    def pending(self) -> int:
        return sum(len(b) for b in self._buffers.values())
