"""Replay a rosbag2 MCAP over DDS with its original timing, as raw CDR.

Messages are published exactly as stored (no decode / re-encode). Publishers
are reliable keep-last, which matches both reliable and best-effort (sensor
data) subscriptions. With ``clock`` the player also publishes /clock, so nodes
with ``use_sim_time`` follow the bag's time.

With ``lockstep`` the replay waits, before each new bag time, until the graph has answered every
message of the ``lockstep_on`` topics published so far (one message with the same header stamp
on the ``lockstep`` topic each: for this graph, one GlobalTrackArray per image). The graph then
never falls behind and drops nothing, so what it outputs does not depend on the machine's speed;
``rate`` stays the fastest the replay may go, and /clock holds while it waits.
"""

from __future__ import annotations

import math
import struct
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from rosbags.interfaces import QosDurability
from rosgraph_msgs.msg import Clock

from surround_reid_ros.core.errors import BagError, UserError
from surround_reid_ros.core.progress import progress_bar
from surround_reid_ros.pipeline.stamps import stamp_ns
from surround_reid_ros.ros.bags.bag import check_topics, iter_raw, open_reader
from surround_reid_ros.ros.qos import message_class, reliable_qos
from surround_reid_ros.ros.topics import CLOCK_TOPIC, is_topic_name

MIN_RATE = 1e-3  # playback speed factors below this would take years
GAP_NOTICE_S = 5.0  # a wait this long (wall time) for the bag's next message is said, once per gap


def human_duration(seconds: float) -> str:
    """A duration as a person reads it: '12.5 s', '3.2 min', '4.1 h', '2.3 days', '292 years'."""
    for unit, size, from_s in (("years", 365.25 * 86400, 2 * 365.25 * 86400), ("days", 86400, 2 * 86400),
                               ("h", 3600, 3600), ("min", 60, 60)):
        if seconds >= from_s:
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds:.1f} s"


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
    lockstep: str | None = None  # the topic that answers each message of lockstep_on
    lockstep_on: Sequence[str] | None = None  # default: the replayed image topics
    lockstep_timeout_s: float = 10.0

    def validate(self) -> None:
        checks = (("--rate", self.rate, self.rate >= MIN_RATE, f">= {MIN_RATE}"),
                  ("--start", self.start_s, self.start_s >= 0, ">= 0"),
                  ("--clock-hz", self.clock_hz, self.clock_hz > 0, "> 0"),
                  ("--lockstep-timeout", self.lockstep_timeout_s, self.lockstep_timeout_s > 0, "> 0"),
                  ("--wait-for-subscribers", self.wait_for_subscribers_s, self.wait_for_subscribers_s >= 0, ">= 0"))
        for flag, value, ok, relation in checks:
            if not (ok and math.isfinite(value)):
                raise UserError(f"{flag} must be a finite number {relation}, got {value}")
        if self.subscribers and not self.wait_for_subscribers_s > 0:
            raise UserError("--subscribers needs --wait-for-subscribers SEC (how long to wait for them)")
        if self.lockstep_on and not self.lockstep:
            raise UserError("--lockstep-on needs --lockstep TOPIC (the topic that answers them)")


@dataclass
class PlayStats:
    published: dict[str, int] = field(default_factory=dict)
    loops: int = 0
    wall_s: float = 0.0
    max_lag_s: float = 0.0  # worst lateness of a publish behind its scheduled time
    answered: int = 0  # lockstep: messages the graph answered in time
    unanswered: int = 0  # lockstep: messages given up on after lockstep_timeout_s
    waited_s: float = 0.0  # lockstep: wall time spent waiting for answers

    @property
    def total(self) -> int:
        return sum(self.published.values())


IMAGE_TYPES = ("sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/Image")


def header_stamp_ns(data: bytes | memoryview) -> int:
    """The header stamp of a CDR-serialized message whose first field is a std_msgs/Header
    (the 4-byte encapsulation, then int32 sec and uint32 nanosec), read without a decode."""
    endian = "<" if data[1] & 1 else ">"  # 0x0001 CDR little-endian, 0x0000 big-endian
    sec, nanosec = struct.unpack_from(endian + "iI", data, 4)
    return sec * 1_000_000_000 + nanosec


def _starts_with_header(msgtype: str) -> bool:
    fields = message_class(msgtype).get_fields_and_field_types()
    return next(iter(fields.items()), None) == ("header", "std_msgs/Header")


ADAPT_AFTER = 10  # answers before the wait for one adapts to the graph's pace
ADAPT_FACTOR = 10.0  # the wait: this many times the graph's recent 95th-percentile answer time
ADAPT_FLOOR_S = 1.0


def answer_wait_s(latencies: Sequence[float], timeout_s: float) -> float:
    """How long the player waits for the graph's answers: ``timeout_s`` until the graph has answered
    ``ADAPT_AFTER`` messages, then ten times its recent 95th-percentile answer time, at least 1 s and
    at most ``timeout_s``. A message the graph drops (an image that does not decode, a late stamp)
    then costs about a second instead of the whole timeout, and a graph that slows down (a loaded
    machine) still gets ten times its pace; the first answers, slow while the networks warm up, do
    not set it."""
    if len(latencies) < ADAPT_AFTER:
        return timeout_s
    ordered = sorted(latencies)
    p95 = ordered[int(0.95 * (len(ordered) - 1))]
    return min(timeout_s, max(ADAPT_FLOOR_S, ADAPT_FACTOR * p95))


class Lockstep:
    """Counts the graph's answers to the messages published on the lockstep topics, by header
    stamp, and waits for them (``answer_wait_s``); spins ``node`` itself (so ``node`` must be in no
    other executor)."""

    def __init__(self, node: Node, topic: str, timeout_s: float) -> None:
        self.node = node
        self.topic = topic
        self.timeout_s = timeout_s
        self.outstanding: dict[int, int] = {}  # header stamp -> messages not answered yet
        self.last_sent_ns: int | None = None  # bag time of the newest message waiting for its answer
        self.answered = 0
        self.unanswered = 0
        self.stray = 0  # answers whose stamp no waiting message had (late, or stamped otherwise)
        self._sent_at: dict[int, float] = {}  # header stamp -> when its first message went out
        self.latencies: deque[float] = deque(maxlen=100)  # recent answer times (s), for answer_wait_s
        self.subscription = None
        self.executor = None

    def connect(self, timeout_s: float, should_stop: Callable[[], bool]) -> None:
        """Subscribe to the answer topic once the graph publishes it (its type is the graph's)."""
        from rclpy.executors import SingleThreadedExecutor

        deadline = time.monotonic() + timeout_s
        msgtype = None
        while msgtype is None:
            types = dict(self.node.get_topic_names_and_types()).get(self.topic)
            if types:
                msgtype = types[0]
            elif should_stop():
                raise KeyboardInterrupt  # stopped while waiting (Ctrl-C): no error to report
            elif time.monotonic() > deadline:
                raise UserError(f"--lockstep {self.topic}: nobody publishes it after {timeout_s:.0f} s "
                                f"(is the graph up?)")
            else:
                time.sleep(0.05)
        if not _starts_with_header(msgtype):
            raise UserError(f"--lockstep {self.topic}: its type {msgtype} does not begin with a std_msgs/Header")
        self.subscription = self.node.create_subscription(message_class(msgtype), self.topic, self._on_answer,
                                                          reliable_qos(1000))
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        while self.subscription.get_publisher_count() == 0:
            if should_stop():
                raise KeyboardInterrupt
            if time.monotonic() > deadline:
                raise UserError(f"--lockstep {self.topic}: no publisher matched after {timeout_s:.0f} s")
            self.executor.spin_once(timeout_sec=0.05)

    def _on_answer(self, msg: object) -> None:
        stamp = stamp_ns(msg.header)
        left = self.outstanding.get(stamp)
        if left is None:
            self.stray += 1
        else:
            self.answered += 1
            self.latencies.append(time.monotonic() - self._sent_at.get(stamp, time.monotonic()))
            if left > 1:
                self.outstanding[stamp] = left - 1
            else:
                del self.outstanding[stamp]

    def sent(self, data: bytes | memoryview, bag_ns: int) -> None:
        stamp = header_stamp_ns(data)
        self.outstanding[stamp] = self.outstanding.get(stamp, 0) + 1
        self._sent_at.setdefault(stamp, time.monotonic())
        self.last_sent_ns = bag_ns

    def due_before(self, bag_ns: int) -> bool:
        """Whether messages of an earlier bag time still wait for their answers."""
        return bool(self.outstanding) and self.last_sent_ns is not None and self.last_sent_ns < bag_ns

    def wait(self, should_stop: Callable[[], bool]) -> float:
        """Spin until every message sent is answered, or the timeout; the seconds waited."""
        begin = time.monotonic()
        wait_s = answer_wait_s(self.latencies, self.timeout_s)
        deadline = begin + wait_s
        while self.outstanding and time.monotonic() < deadline and not should_stop():
            self.executor.spin_once(timeout_sec=0.01)
        if self.outstanding:
            missed = sum(self.outstanding.values())
            self.unanswered += missed
            if not should_stop():
                stray = (f" ({self.stray} answer(s) so far carried a stamp that no waiting message had: "
                         f"does {self.topic} keep its source's header stamp?)" if self.stray else "")
                paced = (f" ({ADAPT_FACTOR:.0f} x the graph's recent answer time; --lockstep-timeout "
                         f"{self.timeout_s:g} s at most)" if wait_s < self.timeout_s else "")
                self.node.get_logger().warning(f"play: {missed} message(s) unanswered on {self.topic} after "
                                               f"{wait_s:.1f} s{paced}; going on{stray}")
            self.outstanding.clear()
        self._sent_at.clear()
        self.last_sent_ns = None
        return time.monotonic() - begin

    def close(self) -> None:
        if self.executor is not None:
            self.executor.remove_node(self.node)
            self.executor.shutdown()
        if self.subscription is not None:
            self.node.destroy_subscription(self.subscription)


def _unplayable(topic: str, types: set[str], encodings: set[str]) -> str:
    """Why a bag's topic cannot be published ("" when it can): a name that is no ROS topic name,
    messages of two types under one name (a bag of another tool; one publisher has one type), or
    messages not in CDR (a JSON channel, published as it is, would not decode)."""
    if not is_topic_name(topic):
        return "not a valid ROS topic name"
    if len(types) > 1:
        return f"messages of {len(types)} types under one topic ({', '.join(sorted(types))})"
    if encodings - {"cdr"}:
        return f"messages in {', '.join(repr(e) for e in sorted(encodings - {'cdr'}))} encoding, not CDR"
    return ""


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
            types_of: dict[str, set[str]] = {}
            encodings_of: dict[str, set[str]] = {}
            offered: dict[str, list] = {}
            for c in reader.connections:
                types_of.setdefault(c.topic, set()).add(c.msgtype)
                encodings_of.setdefault(c.topic, set()).add(getattr(c.ext, "serialization_format", "cdr"))
                offered.setdefault(c.topic, []).extend(getattr(c.ext, "offered_qos_profiles", None) or [])
        finally:
            reader.close()
        self.topics = list(options.topics) if options.topics else sorted(self.types)
        # topics whose every recorded publisher was transient local are played so, as rosbag2 does
        self.latched = {t for t, profiles in offered.items()
                        if profiles and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in profiles)}
        unplayable = {t: why for t in self.topics
                      if (why := _unplayable(t, types_of.get(t, set()), encodings_of.get(t, set())))}
        if unplayable:
            left = "; ".join(f"{t!r}: {why}" for t, why in unplayable.items())
            if options.topics:
                raise BagError(f"cannot play {left}")
            self.topics = [t for t in self.topics if t not in unplayable]
            if not self.topics:
                raise BagError(f"nothing to play in {self.bag}: {left}")
            print(f"play: not playing {left}", file=sys.stderr, flush=True)
        if options.start_s * 1e9 > self.duration_ns:
            raise UserError(f"--start {options.start_s} s is past the bag's end ({self.duration_ns / 1e9:.3f} s)")
        self.publishers = {}
        self.not_installed: list[str] = []  # topics left out: their type's Python package is not here
        for topic in self.topics:
            try:
                cls = message_class(self.types[topic])
            except (ImportError, AttributeError, ValueError):
                if options.topics:  # asked for by name: an error, not a topic quietly left out
                    raise BagError(f"cannot play {topic}: message type {self.types[topic]} is not installed") from None
                self.not_installed.append(topic)  # as ros2 bag play, the other topics play
                continue
            qos = reliable_qos(options.depth)
            if topic in self.latched:  # as recorded (/tf_static): a subscriber that joins later still gets it
                qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
            self.publishers[topic] = node.create_publisher(cls, topic, qos)
        if self.not_installed:
            self.topics = [t for t in self.topics if t not in self.not_installed]
            left = ", ".join(f"{t} ({self.types[t]})" for t in self.not_installed)
            if not self.topics:
                raise BagError(f"nothing to play in {self.bag}: no message type of its topics is installed ({left})")
            print(f"play: not playing {left}: the message type is not installed", file=sys.stderr, flush=True)
        self.clock_pub = node.create_publisher(Clock, CLOCK_TOPIC, reliable_qos()) if options.clock else None
        self.lockstep_on: set[str] = set()
        if options.lockstep:
            if options.lockstep in self.topics:
                raise UserError(f"--lockstep {options.lockstep} is one of the topics replayed; name the graph's output")
            on = list(options.lockstep_on or [t for t in self.topics if self.types[t] in IMAGE_TYPES])
            if not on:
                raise UserError("--lockstep: no image topic is replayed; name the answered topics with --lockstep-on")
            for topic in on:
                if topic not in self.publishers:
                    raise UserError(f"--lockstep-on {topic} is not among the topics replayed")
                if not _starts_with_header(self.types[topic]):
                    raise UserError(f"--lockstep-on {topic}: its type {self.types[topic]} has no leading header")
            self.lockstep_on = set(on)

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

    def play(self, should_stop: Callable[[], bool],
             before_start: Callable[[list[str]], None] | None = None) -> PlayStats:
        """Play the bag; ``before_start(topics played)`` runs once the subscribers are matched, before
        the first message (a caller that can hear the readers' side waits there for them to match too)."""
        opts = self.options
        stats = PlayStats(published={t: 0 for t in self.topics})
        if opts.wait_for_subscribers_s > 0 and not self.wait_for_subscribers(should_stop):
            if should_stop():  # stopped while waiting: nothing was played, and no warning is due
                return stats
            waiting = self._waiting_for()
            unread = any(self.publishers[t].get_subscription_count() == 0 for t in waiting)
            hint = ("; no node reads them? --topics names the topics to play (replay plays only what its graph "
                    "reads)" if unread and not opts.topics else "")
            self.node.get_logger().warning(f"too few subscribers after {opts.wait_for_subscribers_s:.1f} s on: "
                                           f"{waiting}{hint}")
        if before_start is not None:
            before_start(self.topics)
        lockstep = None
        if opts.lockstep:
            lockstep = Lockstep(self.node, opts.lockstep, opts.lockstep_timeout_s)
            try:
                lockstep.connect(max(opts.wait_for_subscribers_s, opts.lockstep_timeout_s), should_stop)
            except BaseException:
                lockstep.close()
                raise
        try:
            return self._play(stats, lockstep, should_stop)
        finally:
            if lockstep is not None:
                stats.answered, stats.unanswered = lockstep.answered, lockstep.unanswered
                lockstep.close()

    def _play(self, stats: PlayStats, lockstep: Lockstep | None, should_stop: Callable[[], bool]) -> PlayStats:
        opts = self.options
        begin = time.monotonic()
        clock_period = 1.0 / opts.clock_hz
        first_ns = self.start_ns + int(opts.start_s * 1e9)
        while True:
            reader = open_reader(self.bag)
            bar = progress_bar(self.duration_ns / 1e9, "play", opts.progress, unit="s")
            try:
                loop_begin = time.monotonic()
                next_clock = loop_begin
                last_report = loop_begin
                for msg in iter_raw(reader, self.topics, start_ns=first_ns):
                    if lockstep is not None and lockstep.due_before(msg.timestamp_ns):
                        stats.waited_s += lockstep.wait(should_stop)
                        late = time.monotonic() - (loop_begin + (msg.timestamp_ns - first_ns) / 1e9 / opts.rate)
                        if late > 0:  # answered after this message was due: the schedule (and /clock) go on from now
                            loop_begin += late
                            next_clock += late
                    due = loop_begin + (msg.timestamp_ns - first_ns) / 1e9 / opts.rate
                    if (wait := due - time.monotonic()) > GAP_NOTICE_S:  # a gap in the bag: say why nothing comes
                        self._say_gap(msg.timestamp_ns, wait)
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
                    if lockstep is not None and msg.topic in self.lockstep_on:
                        lockstep.sent(msg.data, msg.timestamp_ns)
                    if now - last_report >= 0.5:
                        last_report = now
                        bar.update((msg.timestamp_ns - self.start_ns) / 1e9 - bar.n)
                        bar.set_postfix_str(f"{stats.total} messages", refresh=False)
            finally:
                bar.close()
                reader.close()
            if lockstep is not None:  # the bag's last frames are answered before a loop or the end
                stats.waited_s += lockstep.wait(should_stop)
            stats.loops += 1
            if not opts.loop or should_stop():
                break
        self.flush()
        stats.wall_s = time.monotonic() - begin
        return stats

    def _say_gap(self, next_ns: int, wait_s: float) -> None:
        """One line for a wait the bag's timing makes (a recording paused, or a stamp far off), so a
        player that publishes nothing for minutes, or centuries, is not taken for a hung one."""
        at = (next_ns - self.start_ns) / 1e9
        rate = f" at --rate {self.options.rate:g}" if self.options.rate != 1.0 else ""
        print(f"play: the bag's next message is at {at:.2f} s: waiting {human_duration(wait_s)}{rate}, "
              f"as its timing says (--start {math.floor(at)} skips to it; Ctrl-C stops)", file=sys.stderr, flush=True)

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
