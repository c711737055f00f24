"""Record DDS topics into a rosbag2 MCAP directory, as raw CDR.

Topics are subscribed once a publisher appears, with a QoS adapted to the
publishers (best effort if any publisher is), and their offered QoS goes into
metadata.yaml. ``close`` writes the MCAP summary: call it on every exit path
(the CLI does on Ctrl-C and SIGTERM) so the bag reads back completely. What was received is
put on disk every ``FLUSH_S`` as complete chunks, so that a recorder killed outright (SIGKILL,
a crash, the machine going down) leaves a bag that ``surround-reid repair`` recovers up to
its last second.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from surround_reid_ros.core.errors import UserError
from surround_reid_ros.core.progress import progress_bar
from surround_reid_ros.ros.bags import typestore as ts
from surround_reid_ros.ros.bags.bag import BagWriter
from surround_reid_ros.ros.qos import adapted_subscription_qos, message_class, to_bag_qos

# Topics every node publishes; recorded only when named explicitly.
_ALWAYS_SKIPPED = {"/rosout", "/parameter_events"}
FLUSH_S = 1.0  # seconds between putting the received messages on disk


class BagRecorder:
    def __init__(
        self,
        node: Node,
        out: str | Path,
        topics: Sequence[str] | None,
        depth: int = 1000,
        progress: bool = True,
    ) -> None:
        if topics is not None:
            bad = [t for t in topics if not t.startswith("/")]
            if bad:
                raise UserError(f"topic names must be absolute (start with /): {', '.join(bad)}")
        self.node = node
        self.wanted = set(topics) if topics is not None else None
        self.depth = depth
        self.progress = progress
        self.writer = BagWriter(out)
        self._subscriptions: dict[str, object] = {}
        self._skipped: set[str] = set()
        self.received = 0

    @property
    def subscribed(self) -> list[str]:
        return sorted(self._subscriptions)

    def _wanted(self, topic: str) -> bool:
        if self.wanted is None:
            return topic not in _ALWAYS_SKIPPED
        return topic in self.wanted

    def discover(self) -> None:
        """Subscribe every wanted topic that now has a publisher."""
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self._subscriptions or topic in self._skipped or not self._wanted(topic):
                continue
            infos = self.node.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            msgtype = types[0]
            if len(types) > 1 or not ts.knows(msgtype):
                why = "several types" if len(types) > 1 else f"unknown type {msgtype}"
                self.node.get_logger().error(f"not recording {topic}: {why}")
                self._skipped.add(topic)
                continue
            profiles = [info.qos_profile for info in infos]
            self.writer.add_topic(topic, msgtype, [to_bag_qos(p) for p in profiles])
            self._subscriptions[topic] = self.node.create_subscription(
                message_class(msgtype),
                topic,
                self._callback(topic),
                adapted_subscription_qos(profiles, self.depth),
                raw=True,
            )
            print(f"record: recording {topic} [{msgtype}]", file=sys.stderr, flush=True)

    def _callback(self, topic: str) -> Callable[[bytes], None]:
        def on_message(data: bytes) -> None:
            self.writer.write_raw(topic, self.node.get_clock().now().nanoseconds, data)
            self.received += 1

        return on_message

    def run(self, should_stop: Callable[[], bool], executor: SingleThreadedExecutor | None = None) -> None:
        """Record until should_stop(), then take what is still queued and close the bag."""
        executor = executor or SingleThreadedExecutor(context=self.node.context)
        executor.add_node(self.node)
        next_discovery = 0.0
        last_report = next_flush = time.monotonic()
        bar = progress_bar(None, "record", self.progress, unit="msg")
        try:
            while not should_stop():
                now = time.monotonic()
                if now >= next_discovery:
                    self.discover()
                    next_discovery = now + 0.2
                executor.spin_once(timeout_sec=0.05)
                if now >= next_flush:
                    self.writer.flush()
                    next_flush = now + FLUSH_S
                if now - last_report >= 0.5:
                    last_report = now
                    bar.update(self.received - bar.n)
                    bar.set_postfix_str(f"{len(self._subscriptions)} topics", refresh=False)
            self._drain(executor)
        finally:
            bar.close()
            executor.remove_node(self.node)
            self.close()

    def _drain(self, executor: SingleThreadedExecutor, window_s: float = 0.25) -> None:
        """Take messages already delivered to the subscriptions before closing.

        Bounded in time: a publisher that keeps sending must not hold the stop up.
        """
        end = time.monotonic() + window_s
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        for sub in self._subscriptions.values():
            self.node.destroy_subscription(sub)  # type: ignore[arg-type]
        self._subscriptions.clear()
        self.writer.close()
