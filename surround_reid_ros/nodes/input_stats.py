"""Per-input health figures for /diagnostics: rate, processing latency, drops, losses.

Plain Python (no rclpy) so the arithmetic is tested on its own.
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass


@dataclass(frozen=True)
class InputSnapshot:
    received: int
    processed: int
    dropped: int
    lost: int  # reported lost by the middleware (best-effort gaps)
    rate_hz: float  # receive rate over the window
    latency_ms_mean: float  # processing time of the callback over the window
    latency_ms_max: float
    since_last_s: float | None  # None before the first message
    dropped_by_reason: dict[str, int]


class InputStats:
    """Counts and sliding-window figures of one subscription."""

    def __init__(self, window_s: float = 5.0) -> None:
        self.window_s = window_s
        self.received = 0
        self.processed = 0
        self.dropped = 0
        self.lost = 0
        self.dropped_by_reason: Counter[str] = Counter()
        self._arrivals: deque[float] = deque()
        self._latencies: deque[tuple[float, float]] = deque()
        self._last: float | None = None

    def on_receive(self, now: float) -> None:
        self.received += 1
        self._last = now
        self._arrivals.append(now)

    def on_processed(self, now: float, latency_s: float) -> None:
        self.processed += 1
        self._latencies.append((now, latency_s))

    def on_dropped(self, reason: str) -> None:
        self.dropped += 1
        self.dropped_by_reason[reason] += 1

    def on_lost(self, count: int) -> None:
        self.lost += max(0, int(count))

    def _trim(self, now: float) -> None:
        start = now - self.window_s
        while self._arrivals and self._arrivals[0] < start:
            self._arrivals.popleft()
        while self._latencies and self._latencies[0][0] < start:
            self._latencies.popleft()

    def snapshot(self, now: float) -> InputSnapshot:
        self._trim(now)
        arrivals = self._arrivals
        if len(arrivals) >= 2 and arrivals[-1] > arrivals[0]:
            rate = (len(arrivals) - 1) / (arrivals[-1] - arrivals[0])
        else:
            rate = 0.0
        lat = [latency for _, latency in self._latencies]
        return InputSnapshot(
            received=self.received,
            processed=self.processed,
            dropped=self.dropped,
            lost=self.lost,
            rate_hz=rate,
            latency_ms_mean=1e3 * sum(lat) / len(lat) if lat else 0.0,
            latency_ms_max=1e3 * max(lat) if lat else 0.0,
            since_last_s=None if self._last is None else now - self._last,
            dropped_by_reason=dict(self.dropped_by_reason),
        )
