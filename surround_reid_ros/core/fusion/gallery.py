"""Appearance gallery: stored re-ID features per global id and the appearance score s1.

Policy: per global id the ``size`` most recent features that passed the quality gate (C_R and
box checks are the caller's), so the gallery follows the vehicle's appearance as the viewing
angle changes from camera to camera; an id not seen for ``ttl_s`` is evicted with its features.

Distance: Euclidean between L2-normalised features (the paper's D_F; normalised features keep
D_F in [0, 2], so s1 = ln(1/D_F + 1) has a fixed range whatever the network), taken to the
nearest stored feature of the id: one of the stored views is usually closest to how the new
camera sees the vehicle, which an average of views would blur.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

MIN_DISTANCE = 1e-3  # guard of ln(1/D_F + 1) as D_F -> 0 (s1 at most ln 1001 = 6.9)


def score_of_distance(d: float) -> float:
    """ln(1/D + 1) with D clamped away from zero (Eqs. 5 and 6)."""
    return float(np.log(1.0 / max(float(d), MIN_DISTANCE) + 1.0))


@dataclass
class _Entry:
    features: deque = field(default_factory=deque)
    last_seen_ns: int = 0


class Gallery:
    def __init__(self, size: int = 10, ttl_s: float = 10.0) -> None:
        if size < 1:
            raise ValueError(f"gallery size must be >= 1, got {size}")
        self.size = size
        self.ttl_ns = int(ttl_s * 1e9)
        self._entries: dict[int, _Entry] = {}

    def __len__(self) -> int:
        return len(self._entries)

    def __contains__(self, global_id: int) -> bool:
        return global_id in self._entries and bool(self._entries[global_id].features)

    def add(self, global_id: int, feature: np.ndarray, stamp_ns: int) -> None:
        entry = self._entries.setdefault(global_id, _Entry(deque(maxlen=self.size)))
        entry.features.append(np.asarray(feature, np.float32))
        self.seen(global_id, stamp_ns)

    def seen(self, global_id: int, stamp_ns: int) -> None:
        entry = self._entries.setdefault(global_id, _Entry(deque(maxlen=self.size)))
        entry.last_seen_ns = max(entry.last_seen_ns, stamp_ns)

    def count(self, global_id: int) -> int:
        entry = self._entries.get(global_id)
        return len(entry.features) if entry else 0

    def latest(self, global_id: int) -> np.ndarray | None:
        """The id's newest stored feature (None when it has none)."""
        entry = self._entries.get(global_id)
        return entry.features[-1] if entry is not None and entry.features else None

    def distance(self, feature: np.ndarray, global_id: int) -> float:
        """D_F: distance to the id's nearest stored feature; NaN when the id has none."""
        entry = self._entries.get(global_id)
        if entry is None or not entry.features:
            return float("nan")
        stored = np.stack(entry.features)
        return float(np.linalg.norm(stored - np.asarray(feature, np.float32)[None], axis=1).min())

    def merge(self, source: int, target: int) -> None:
        """Move ``source``'s features to ``target`` (an id found to be another one)."""
        entry = self._entries.pop(source, None)
        if entry is None:
            return
        for feature in entry.features:
            self.add(target, feature, entry.last_seen_ns)

    def evict(self, now_ns: int) -> list[int]:
        """Drop ids not seen for ttl_s; returns them."""
        old = [g for g, e in self._entries.items() if now_ns - e.last_seen_ns > self.ttl_ns]
        for g in old:
            del self._entries[g]
        return old
