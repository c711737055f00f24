"""Replay a rosbag2 MCAP over DDS with its original timing, as raw CDR.

Messages are published exactly as stored (no decode / re-encode). Publishers
are reliable keep-last, which matches both reliable and best-effort (sensor
data) subscriptions. With ``clock`` the player also publishes /clock, so nodes
with ``use_sim_time`` follow the bag's time.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from surround_reid_ros.errors import BagError, UserError
from surround_reid_ros.io.bag import check_topics, iter_raw, open_reader
from surround_reid_ros.io.qos import message_class, reliable_qos
from surround_reid_ros.io.topics import CLOCK_TOPIC


@dataclass
class PlayOptions:
    rate: float = 1.0
    start_s: float = 0.0
    loop: bool = False
    clock: bool = False
    clock_hz: float = 100.0
    topics: Sequence[str] | None = None
    wait_for_subscribers_s: float = 0.0
    subscribers: dict[str, int] = field(default_factory=dict)  # topics that need more than one subscriber
    depth: int = 100
    progress: bool = True

    def validate(self) -> None:
        if not self.rate > 0:
            raise UserError(f"--rate must be > 0, got {self.rate}")
        if self.start_s < 0:
            raise UserError(f"--start must be >= 0, got {self.start_s}")
        if not self.clock_hz > 0:
            raise UserError(f"--clock-hz must be > 0, got {self.clock_hz}")


@dataclass
class PlayStats:
    published: dict[str, int] = field(default_factory=dict)
    loops: int = 0
    wall_s: float = 0.0
    max_lag_s: float = 0.0  # worst lateness of a publish behind its scheduled time

    @property
    def total(self) -> int:
        return sum(self.published.values())


class BagPlayer:
    """Publishes one bag through ``node``'s publishers; call :meth:`play`."""

    def __init__(self, node: Node, bag: str | Path, options: PlayOptions) -> None:
        options.validate()
        self.node = node
        self.options = options
        self.bag = Path(bag)
        reader = open_reader(self.bag)
        try:
            if options.topics:
                check_topics(reader, options.topics)
            self.start_ns = reader.start_time
            self.duration_ns = reader.duration
            self.types = {c.topic: c.msgtype for c in reader.connections}
        finally:
            reader.close()
        self.topics = list(options.topics) if options.topics else sorted(self.types)
        if options.start_s * 1e9 > self.duration_ns:
            raise UserError(f"--start {options.start_s} s is past the bag's end ({self.duration_ns / 1e9:.3f} s)")
        self.publishers = {}
        for topic in self.topics:
            try:
                cls = message_class(self.types[topic])
            except (ImportError, AttributeError, ValueError):
                raise BagError(f"cannot play {topic}: message type {self.types[topic]} is not installed") from None
            self.publishers[topic] = node.create_publisher(cls, topic, reliable_qos(options.depth))
        self.clock_pub = node.create_publisher(Clock, CLOCK_TOPIC, reliable_qos()) if options.clock else None

    def _waiting_for(self) -> list[str]:
        want = self.options.subscribers
        return [t for t, p in self.publishers.items() if p.get_subscription_count() < want.get(t, 1)]

    def wait_for_subscribers(self, should_stop: Callable[[], bool]) -> bool:
        """Wait until every publisher has its matched subscriptions (1, or as ``subscribers`` says)."""
        deadline = time.monotonic() + self.options.wait_for_subscribers_s
        while time.monotonic() < deadline and not should_stop():
            if not self._waiting_for():
                time.sleep(0.2)  # discovery reports a match slightly before data can flow
                return True
            time.sleep(0.05)
        return False

    def _publish_clock(self, stamp_ns: int) -> None:
        if self.clock_pub is not None:
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(stamp_ns, 1_000_000_000)
            self.clock_pub.publish(msg)

    def play(self, should_stop: Callable[[], bool]) -> PlayStats:
        opts = self.options
        stats = PlayStats(published={t: 0 for t in self.topics})
        if opts.wait_for_subscribers_s > 0 and not self.wait_for_subscribers(should_stop):
            self.node.get_logger().warning(f"too few subscribers after {opts.wait_for_subscribers_s:.1f} s on: "
                                           f"{self._waiting_for()}")
        begin = time.monotonic()
        clock_period = 1.0 / opts.clock_hz
        first_ns = self.start_ns + int(opts.start_s * 1e9)
        while True:
            reader = open_reader(self.bag)
            try:
                loop_begin = time.monotonic()
                next_clock = loop_begin
                last_report = loop_begin
                for msg in iter_raw(reader, self.topics, start_ns=first_ns):
                    due = loop_begin + (msg.timestamp_ns - first_ns) / 1e9 / opts.rate
                    while True:
                        now = time.monotonic()
                        if should_stop():
                            stats.wall_s = now - begin
                            return stats
                        if now >= due:
                            break
                        if self.clock_pub is not None and now >= next_clock:
                            self._publish_clock(first_ns + int((now - loop_begin) * opts.rate * 1e9))
                            next_clock += clock_period
                        wake = min(due, next_clock) if self.clock_pub is not None else due
                        time.sleep(min(max(wake - now, 0.0), 0.05))
                    stats.max_lag_s = max(stats.max_lag_s, now - due)
                    self._publish_clock(msg.timestamp_ns)
                    self.publishers[msg.topic].publish(msg.data)
                    stats.published[msg.topic] += 1
                    if opts.progress and now - last_report >= 2.0:
                        last_report = now
                        done = (msg.timestamp_ns - self.start_ns) / 1e9
                        print(f"play: {done:7.2f} / {self.duration_ns / 1e9:.2f} s, {stats.total} messages",
                              file=sys.stderr, flush=True)
            finally:
                reader.close()
            stats.loops += 1
            if not opts.loop or should_stop():
                break
        self.flush()
        stats.wall_s = time.monotonic() - begin
        return stats

    def flush(self, timeout_s: float = 5.0) -> bool:
        """Wait until reliable subscribers acknowledged everything published.

        Without it the process can exit while the last samples still wait for a
        retransmission, and a recorder misses the bag's tail.
        """
        pubs = list(self.publishers.values()) + ([self.clock_pub] if self.clock_pub is not None else [])
        deadline = time.monotonic() + timeout_s
        acked = True
        for pub in pubs:
            left = max(deadline - time.monotonic(), 0.0)
            acked &= pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
        if not acked:
            self.node.get_logger().warning(f"play: not every subscriber acknowledged the last messages "
                                           f"within {timeout_s:.1f} s")
        return acked
