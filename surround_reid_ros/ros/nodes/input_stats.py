"""Per-input health figures for /diagnostics: rate, processing latency, drops, losses.

Plain Python (no rclpy) so the arithmetic is tested on its own.

Messages that never reach the callback are not all reported by the middleware: a sensor-data
subscription keeps the last few samples, and when the executor is busy longer than they cover
the oldest are overwritten without a "message lost" event. So the header stamps are watched too:
a camera's frames come at a steady period (the stamps' own, whatever the replay rate), and a gap
of k periods between two stamps means k - 1 frames that did not arrive.
"""

from __future__ import annotations

from bisect import bisect_right
from collections import Counter, deque
from dataclasses import dataclass

GAP_FACTOR = 1.5  # a stamp step above this many periods is a gap
PERIOD_DELTAS = 64  # stamp steps the period is estimated over
PERIOD_QUANTILE = 25  # the first guess when no step length is shared by a tenth of the steps: this percentile
PERIOD_REPEAT = 1.25  # steps within this ratio of each other are one step length
PERIOD_EVERY = 8  # steps between two estimates of the period
PERIOD_CANDIDATES = 5  # repeated step lengths tried as the period, shortest first
PERIOD_EXPLAINS = 0.8  # share of the steps within 0.2 of a whole multiple that makes a candidate the period
RESTART_PERIODS = 8  # a stamp this many periods behind the last one starts the count again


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
    missing: int = 0  # messages missing between header stamps (gaps of the stamps' period)
    missing_share_window: float = 0.0  # missing / (received + missing) over the window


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
        self.missing = 0
        self._missing_events: deque[tuple[float, int]] = deque()  # (arrival, frames missing before it)
        self._last_stamp: int | None = None
        self._steps: deque[int] = deque(maxlen=PERIOD_DELTAS)
        self._period_cache: float | None = None
        self._since_period = 0  # steps since the period was estimated
        self._gap: list[int] | None = None  # the last gap: [stamp before, stamp after, still missing]

    def on_receive(self, now: float) -> None:
        self.received += 1
        self._last = now
        self._arrivals.append(now)

    def on_stamp(self, now: float, stamp_ns: int) -> int:
        """A received message's header stamp; returns how many messages are missing before it.

        A message that arrives late, inside the gap just counted, takes one off the count; a stamp
        far behind the last (a replay started again) starts the count afresh."""
        last = self._last_stamp
        period = self._period()
        if last is None or (stamp_ns < last and (period is None or last - stamp_ns > RESTART_PERIODS * period)):
            self._last_stamp, self._gap = stamp_ns, None
            return 0
        if stamp_ns <= last:  # a repeat, or a late message
            if self._gap is not None and self._gap[0] < stamp_ns < self._gap[1] and self._gap[2] > 0:
                self._gap[2] -= 1
                self.missing -= 1
                self._missing_events.append((now, -1))
            return 0
        self._last_stamp = stamp_ns
        step = stamp_ns - last
        missing = round(step / period) - 1 if period is not None and step > GAP_FACTOR * period else 0
        self._steps.append(step)  # gaps too: where most frames are lost, the period's own steps are few
        self._since_period += 1
        if missing <= 0:
            return 0
        self.missing += missing
        self._missing_events.append((now, missing))
        self._gap = [last, stamp_ns, missing]
        return missing

    def _period(self) -> float | None:
        """The stamps' period from the last steps, gaps included (where most frames are lost, the
        period's own steps are few). Candidates are the medians of step lengths that come more than
        once (within PERIOD_REPEAT of each other), shortest first: the first that makes nearly every
        step a whole multiple of itself (PERIOD_EXPLAINS; a stream of small jitter, however lossy),
        else the first that a tenth of the steps share (a frame re-sent 1 ms on is no period), else a
        low percentile; then refined as the median of each step near a small multiple of it, divided
        by that multiple (jitter does not pull it down). Recomputed every PERIOD_EVERY steps: this
        runs for every message. The 25th percentile of the steps that were no gap, used before, never
        followed a camera from 30 to 10 fps and counted 662 of 2,923 frames missing where 98 % were
        lost (README, "Nodes")."""
        if len(self._steps) < 8:
            return None
        if self._period_cache is not None and self._since_period < PERIOD_EVERY:
            return self._period_cache
        steps = sorted(self._steps)  # each > 0: a stamp that does not go forward is no step
        clusters = []  # (steps in it, its median), shortest first
        for k, a in enumerate(steps):
            end = bisect_right(steps, PERIOD_REPEAT * a, lo=k)
            if end - k >= 2:
                clusters.append((end - k, float(steps[(k + end) // 2])))

        def explains(p: float) -> float:
            return sum(abs(x / p - round(x / p)) < 0.2 for x in steps) / len(steps)

        guess = next((p for _, p in clusters[:PERIOD_CANDIDATES] if explains(p) >= PERIOD_EXPLAINS), None)
        if guess is None:
            guess = next((p for n, p in clusters if n >= max(2, len(steps) // 10)),
                         float(steps[len(steps) * PERIOD_QUANTILE // 100]))
        for _ in range(3):  # the single steps if there are a few, else steps near a small multiple, each / its multiple
            ratios = sorted(x for x in steps if round(x / guess) == 1)
            if len(ratios) < 3:
                ratios = sorted(x / m for x in steps if 1 <= (m := round(x / guess)) <= 4)
            guess = ratios[len(ratios) // 2] if ratios else guess
        self._period_cache, self._since_period = guess, 0
        return guess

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
        while self._missing_events and self._missing_events[0][0] < start:
            self._missing_events.popleft()

    def snapshot(self, now: float) -> InputSnapshot:
        self._trim(now)
        arrivals = self._arrivals
        if len(arrivals) >= 2 and arrivals[-1] > arrivals[0]:
            rate = (len(arrivals) - 1) / (arrivals[-1] - arrivals[0])
        else:
            rate = 0.0
        lat = [latency for _, latency in self._latencies]
        missing_window = max(0, sum(n for _, n in self._missing_events))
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
            missing=self.missing,
            missing_share_window=missing_window / max(1, len(arrivals) + missing_window),
        )
