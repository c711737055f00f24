"""The node base every surround_reid node derives from.

It gives each node: parameters declared from a typed schema (a wrong type in a
params file is one clear error), monitored subscriptions whose rate, processing
latency, drops and middleware losses go to /diagnostics once per second (on the
steady clock, so diagnostics keep coming while a replay is paused), a ``drain``
that the launcher calls on stopping (what was received is published first), and a rule
for failures: a callback raising ``BadMessage`` costs one dropped message and a
throttled warning; any other exception is a bug and ends the node (the
launcher reports it and stops the graph with a non-zero status).
"""

from __future__ import annotations

import difflib
import os
import re
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.qos import QoSCompatibility, QoSProfile, qos_check_compatible
from rclpy.subscription import Subscription

from surround_reid_ros.core.errors import ParameterError, first_line
from surround_reid_ros.core.params import ParamSpec, ParamValue
from surround_reid_ros.pipeline.stamps import stamp_ns
from surround_reid_ros.ros import diagnostic_names as diag
from surround_reid_ros.ros.memory import MIB, process_memory
from surround_reid_ros.ros.nodes.input_stats import InputSnapshot, InputStats
from surround_reid_ros.ros.nodes.parameters import descriptor
from surround_reid_ros.ros.qos import reliable_qos, sensor_qos
from surround_reid_ros.ros.topics import DIAGNOSTICS_TOPIC

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR


class BadMessage(Exception):
    """An input message that cannot be used (undecodable, NaN, out of range): skip and count it."""


class NodeFailure(RuntimeError):
    """An unexpected exception inside a node's callback, tagged with the node's name."""

    def __init__(self, node_name: str, exc: BaseException) -> None:
        super().__init__(f"node {node_name} failed: {type(exc).__name__}: {exc}")
        self.node_name = node_name


BASE_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("diagnostics_period", 1.0, "seconds between /diagnostics messages", unit="s", min=0.05, max=60.0),
    ParamSpec("stall_timeout", 2.0, "seconds without messages after which an input is reported silent",
              min=0.1, max=3600.0, unit="s"),
    ParamSpec("stall_error_timeout", 10.0, "seconds an input that did send has been silent after which it is an "
              "ERROR, not a WARN (a camera gone, not a hiccup; 0: never)", unit="s", min=0.0, max=86400.0),
    ParamSpec("problem_window_s", 10.0, "counted problems (frames dropped, late or backward stamps, a source that "
              "started over) make a status WARN while they grow within this many seconds; their totals stay in "
              "the message and the values", unit="s", min=0.1, max=86400.0),
    ParamSpec("missing_warn_share", 0.1, "share of an input's messages missing between header stamps over the "
              "last 5 s (gaps of the stamps' own period) above which the input is a WARN", min=0.0, max=1.0),
    ParamSpec("max_stamp_ahead_s", 10.0, "a message whose header stamp is zero (unset) or more than this (s) ahead of "
              "the node's clock is dropped and counted: one such stamp would make the messages after it look late, "
              "or the source look as if it had started over (0: no check ahead)", unit="s", min=0.0, max=1e6),
    ParamSpec("drain_timeout_s", 2.0, "seconds a stopping node spends on what it has received and not yet "
              "published (a frame waiting to be tracked, tracklets queued for the fusion, a downstream node's last "
              "inputs) and on its subscribers' acknowledgements, before it exits (0: at once)", unit="s",
              min=0.0, max=60.0),
)


# for the nodes that keep state along the stamps (io.rewind)
REWIND_RESET = ParamSpec("rewind_reset_s", 1.0, "stamps going back by more than this (s) on every input that still "
                         "sends mean that the source started over (a bag played again or looped): the node starts "
                         "over on the new pass (tracks and ids dropped, new ids go on counting) instead of dropping "
                         "it as late (0: off)", unit="s", min=0.0, max=3600.0)


@dataclass
class _Publishers:
    same: list[str]  # of the input's type
    other_type: list[str]  # 'node (type)' of another type
    incompatible: list[str]  # 'node (why)' of the input's type, with a QoS it cannot take


def _type_name(msg_type: Any) -> str:
    """'pkg/msg/Name' of an rclpy message class, as the ROS graph names topic types."""
    module = msg_type.__module__.split(".")
    return f"{module[0]}/{module[1]}/{msg_type.__name__}" if len(module) >= 2 else msg_type.__name__


def _node_of(info: Any) -> str:
    """The fully qualified name of an endpoint's node ('?' while discovery has not named it)."""
    if info.node_name.startswith("_NODE_NAME_UNKNOWN"):
        return "?"
    return f"{info.node_namespace.rstrip('/')}/{info.node_name}"


def _policy(kind: Any) -> str:
    """A QoS policy's name from an incompatible-QoS event (rclpy hands over the rmw enum)."""
    return str(getattr(kind, "name", kind)).removeprefix("RMW_QOS_POLICY_")


def _requested(qos: QoSProfile, policy: str) -> str:
    """What an input's QoS asks for under ``policy`` (as the incompatible-QoS event names it)."""
    value = {"RELIABILITY": qos.reliability, "DURABILITY": qos.durability, "DEADLINE": qos.deadline,
             "LIVELINESS": qos.liveliness, "HISTORY": qos.history}.get(policy)
    if value is None:
        return "see the topic contract"
    return getattr(value, "name", str(value)).lower().replace("_", " ")


def _kv(key: str, value: object) -> KeyValue:
    text = f"{value:.3f}" if isinstance(value, float) else str(value)
    return KeyValue(key=key, value=text)


class SurroundNode(Node):
    """rclpy Node with typed parameters, monitored inputs and /diagnostics."""

    PARAMETERS: ClassVar[tuple[ParamSpec, ...]] = ()
    # the topic contract's patterns (ros.topics.CONTRACT) a node subscribes and publishes besides
    # /diagnostics, for the README and the graph's picture (test_node_contract checks them)
    INPUTS: ClassVar[tuple[str, ...]] = ()
    OUTPUTS: ClassVar[tuple[str, ...]] = ()

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.params: dict[str, ParamValue] = self._declare(BASE_PARAMETERS + self.PARAMETERS)
        self.ignored_parameters = self._warn_unknown_parameters()
        self._inputs: dict[str, InputStats] = {}
        self._input_subscriptions: dict[str, Subscription] = {}
        self._input_qos: dict[str, QoSProfile] = {}
        self._input_types: dict[str, str] = {}  # topic -> its message type, as the ROS graph names types
        self._started = time.monotonic()
        self._warned: dict[str, float] = {}
        self._counts: dict[str, deque[tuple[float, int]]] = {}
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, reliable_qos())
        self._diag_timer = self.create_timer(
            float(self.params["diagnostics_period"]),
            self._guard(self.publish_diagnostics),
            clock=Clock(clock_type=ClockType.STEADY_TIME),
        )

    # -- parameters -------------------------------------------------------------
    def _declare(self, specs: tuple[ParamSpec, ...]) -> dict[str, ParamValue]:
        where = self.get_fully_qualified_name()
        values: dict[str, ParamValue] = {}
        for spec in specs:
            try:
                value = self.declare_parameter(spec.name, spec.default, descriptor(spec)).value
            except InvalidParameterTypeException as exc:
                raise ParameterError(
                    f"{where}: parameter '{spec.name}' must be of type {spec.type_name} ({exc})"
                ) from None
            except InvalidParameterValueException as exc:
                raise ParameterError(f"{where}: parameter '{spec.name}': {exc}") from None
            reason = spec.check_choice(value)
            if reason:
                raise ParameterError(f"{where}: parameter '{spec.name}': {reason}")
            values[spec.name] = value
        return values

    def camera_parameter(self, name: str = "cameras", rig: Any = None) -> list[str]:
        """A list of camera names as the topic contract can name topics after them (and, with
        ``rig``, each one a camera of it): a clear ParameterError otherwise, not rclpy's
        invalid-topic traceback."""
        cameras = [str(c) for c in self.params[name]]  # type: ignore[union-attr]
        where = f"{self.get_fully_qualified_name()}: parameter '{name}'"
        for cam in cameras:
            if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", cam):
                raise ParameterError(f"{where}: {cam!r} is not a camera name (letters, digits, '_')")
            if rig is not None and cam not in rig.names:
                raise ParameterError(f"{where}: camera {cam!r} is not in the rig ({', '.join(rig.names)}; "
                                     "rig_file names the rig)")
        return cameras

    def rig_parameter(self, name: str = "rig_file") -> Any:
        """The rig a ``rig_file`` parameter names (empty: the shipped WoodScape rig at 1280x720);
        a file that is missing or is not a rig file is one clear ParameterError, not a traceback."""
        from surround_reid_ros.core.geometry.rig import Rig, load_rig

        path = str(self.params[name])
        try:
            return Rig.from_yaml(path) if path else load_rig((1280, 720))
        except (ValueError, OSError) as exc:
            raise ParameterError(f"{self.get_fully_qualified_name()}: parameter '{name}': {first_line(exc)}") from None

    def _warn_unknown_parameters(self) -> list[str]:
        """Parameters given to the node (params file, ``-p``) that it does not declare: rclpy drops
        them without a word, so a misspelt name would leave its default in force unnoticed."""
        given = getattr(self, "_parameter_overrides", {})  # rclpy keeps no public list of what it was given
        known = set(self.params) | set(self._parameters)  # ours and rclpy's own (use_sim_time, ...)
        unknown = sorted(n for n in given if n not in known and not n.startswith("qos_overrides."))
        for name in unknown:
            close = difflib.get_close_matches(name, sorted(self.params), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            self.get_logger().warning(f"parameter '{name}' is not one of this node's and is ignored{hint}")
        return unknown

    # -- inputs -----------------------------------------------------------------
    def subscribe_input(
        self,
        msg_type: Any,
        topic: str,
        callback: Callable[[Any], bool | None],
        qos: QoSProfile | None = None,
    ) -> Subscription:
        """Subscribe with sensor-data QoS (default) and statistics.

        The callback returns False to report the message as dropped (e.g. a frame
        skipped to keep up), raises BadMessage for unusable input.
        """
        stats = self._inputs.setdefault(topic, InputStats())

        def on_message(msg: Any) -> None:
            t0 = time.monotonic()
            stats.on_receive(t0)
            header = getattr(msg, "header", None)
            if header is not None:
                stamp = stamp_ns(header)
                wrong = self._wrong_stamp(stamp)
                if wrong:
                    stats.on_dropped("bad stamp")
                    self.warn_throttled(f"stamp:{topic}", f"dropped a message on {topic}: {wrong}")
                    return
                stats.on_stamp(t0, stamp)
            try:
                kept = callback(msg)
            except BadMessage as exc:
                stats.on_dropped(str(exc).split(":")[0] or "bad message")
                self.warn_throttled(f"bad:{topic}", f"dropped a message on {topic}: {exc}")
                return
            except Exception as exc:
                raise NodeFailure(self.get_fully_qualified_name(), exc) from exc
            if kept is False:
                stats.on_dropped("skipped")
            else:
                stats.on_processed(time.monotonic(), time.monotonic() - t0)

        qos = qos if qos is not None else sensor_qos()
        events = SubscriptionEventCallbacks(
            message_lost=lambda info: stats.on_lost(info.total_count_change),
            incompatible_qos=lambda info: self.get_logger().warning(
                f"{topic}: a publisher that cannot be matched: its {_policy(info.last_policy_kind)} is not what this "
                f"input requests ({_requested(qos, _policy(info.last_policy_kind))}); its messages never reach this "
                "node"),
        )
        subscription = self.create_subscription(msg_type, topic, on_message, qos, event_callbacks=events)
        self._input_types[topic] = _type_name(msg_type)
        self._input_qos[topic] = qos
        self._input_subscriptions[topic] = subscription
        return subscription

    def _wrong_stamp(self, stamp: int) -> str:
        """Why a header stamp cannot be used ("" when it can): unset, or far ahead of the clock (a
        clock at 0, use_sim_time before the first /clock, checks nothing ahead)."""
        if stamp == 0:
            return "its header stamp is zero (unset)"
        ahead_s = float(self.params["max_stamp_ahead_s"])
        now = self.get_clock().now().nanoseconds
        if ahead_s > 0 and now > 0 and stamp - now > ahead_s * 1e9:
            return (f"its header stamp is {(stamp - now) / 1e9:.1f} s ahead of the node's clock "
                    f"(more than max_stamp_ahead_s {ahead_s:g})")
        return ""

    def received(self) -> int:
        """Messages received on all inputs so far (the launcher's stop waits for them to settle)."""
        return sum(stats.received for stats in self._inputs.values())

    def drain(self) -> int:
        """Work off what was received and not yet published, at once (override): the launcher calls
        it when the graph stops, so that stopping loses no frame a node already had. Returns the
        frames worked off."""
        return 0

    def frames_out(self) -> int:
        """Frames whose results this node has published (override; what the stop reports)."""
        return 0

    def input_snapshot(self, topic: str) -> InputSnapshot:
        return self._inputs[topic].snapshot(time.monotonic())

    def info_throttled(self, key: str, text: str, period_s: float = 60.0) -> None:
        if self._due(key, period_s):
            self.get_logger().info(text)

    def warn_throttled(self, key: str, text: str, period_s: float = 5.0) -> None:
        if self._due(key, period_s):
            self.get_logger().warning(text)

    def grew_recently(self, key: str, total: int) -> int:
        """How much the count ``total`` (of what ``key`` names) grew over the last problem_window_s:
        what makes a status WARN now, where a count since the start kept it WARN for good."""
        now = time.monotonic()
        history = self._counts.setdefault(key, deque([(self._started, 0)]))
        history.append((now, total))
        since = now - float(self.params["problem_window_s"])
        while len(history) > 1 and history[1][0] <= since:  # keep the newest sample from before the window
            history.popleft()
        return max(0, total - history[0][1])

    def counted_problems(self, scope: str, counts: Sequence[tuple[str, int]], ok: str = "ok") -> tuple[int, str]:
        """(level, message) of counted problems ((what, total) pairs): WARN, naming each that grew
        within problem_window_s with its total; else OK, ``ok`` with the totals so far."""
        window = float(self.params["problem_window_s"])
        grew = [(text, n, self.grew_recently(f"{scope}:{text}", n)) for text, n in counts]
        now = [f"{g} {text} in the last {window:g} s ({n} so far)" for text, n, g in grew if g]
        if now:
            return WARN, ", ".join(now)
        past = [f"{n} {text}" for text, n, _ in grew if n]
        return OK, f"{ok} (so far {', '.join(past)})" if past else ok

    def silence_level(self, silent_s: float) -> int:
        """WARN for an input silent past stall_timeout, ERROR past stall_error_timeout (when set)."""
        error_s = float(self.params["stall_error_timeout"])
        return ERROR if error_s > 0 and silent_s > error_s else WARN

    def _due(self, key: str, period_s: float) -> bool:
        """Whether a throttled line of ``key`` may be logged now (each severity keeps its own call:
        rclpy refuses one call site that logs at two severities)."""
        now = time.monotonic()
        if now - self._warned.get(key, -1e9) < period_s:
            return False
        self._warned[key] = now
        return True

    def _guard(self, fn: Callable[[], None]) -> Callable[[], None]:
        def call() -> None:
            try:
                fn()
            except Exception as exc:
                raise NodeFailure(self.get_fully_qualified_name(), exc) from exc

        return call

    # -- diagnostics ------------------------------------------------------------
    def _input_publishers(self, topic: str) -> list[str]:
        """The nodes publishing ``topic`` in this input's type (fully qualified names; a player or
        another graph too)."""
        return self._publishers_of(topic).same

    def _other_type_publishers(self, topic: str) -> list[str]:
        """Publishers on ``topic`` of another type than this input's ('node (type)'): DDS never
        matches them, and Fast DDS reports no event for it."""
        return self._publishers_of(topic).other_type

    def _publishers_of(self, topic: str) -> _Publishers:
        """The publishers of an input's topic, from one look at the ROS graph: those of its type,
        those of another type, and those whose offered QoS this input cannot take (as the graph
        shows them now: one that has left is no longer said)."""
        want, qos = self._input_types.get(topic), self._input_qos.get(topic)
        out = _Publishers([], [], [])
        for info in self.get_publishers_info_by_topic(topic):
            if want is not None and info.topic_type != want:
                out.other_type.append(f"{_node_of(info)} ({info.topic_type})")
                continue
            out.same.append(_node_of(info))
            if qos is not None:
                compatible, reason = qos_check_compatible(info.qos_profile, qos)
                if compatible == QoSCompatibility.ERROR:
                    why = reason.removeprefix("ERROR:").strip().rstrip(";")
                    out.incompatible.append(f"{_node_of(info)} ({why[:1].lower() + why[1:]})")
        for names in (out.same, out.other_type, out.incompatible):
            names.sort()
        return out

    def input_status(self, topic: str, snap: InputSnapshot) -> DiagnosticStatus:
        stall = float(self.params["stall_timeout"])
        level, message = OK, "ok"
        found = self._publishers_of(topic)
        publishers, other_type = found.same, found.other_type
        if found.incompatible:  # DDS matches them never: their messages are not among those counted
            level, message = WARN, (f"{len(found.incompatible)} publisher(s) with a QoS this input cannot take: "
                                    f"{', '.join(found.incompatible)}; their messages never arrive")
        elif other_type and not snap.received:
            level, message = WARN, (f"publishers of another type than this input's {self._input_types[topic]}: "
                                    f"{', '.join(other_type)}; their messages never arrive")
        elif snap.since_last_s is None:
            if time.monotonic() - self._started > stall:
                level, message = WARN, "no message received yet"
            else:
                message = "waiting for first message"
        elif snap.since_last_s > stall:
            level, message = self.silence_level(snap.since_last_s), f"silent for {snap.since_last_s:.1f} s"
        elif len(publishers) > 1:  # two graphs (or a graph and a player of its outputs) on one domain and namespace
            level, message = WARN, (f"{len(publishers)} publishers ({', '.join(publishers)}), one expected: another "
                                    f"graph or player on ROS_DOMAIN_ID {self._domain()}? Their messages mix (a "
                                    "killed node's stay in discovery until its lease ends)")
            self.warn_throttled(f"publishers:{topic}", f"{topic}: {message}", period_s=30.0)
        elif snap.missing_share_window > float(self.params["missing_warn_share"]):
            level, message = WARN, (f"{100 * snap.missing_share_window:.0f} % of the messages missing between "
                                    f"stamps over the last 5 s ({snap.missing} so far)")
        elif snap.dropped or snap.lost or snap.missing:
            message = f"ok, {snap.dropped} dropped, {snap.lost} lost, {snap.missing} missing between stamps so far"
        values = [
            _kv(diag.RECEIVED, snap.received),
            _kv(diag.PROCESSED, snap.processed),
            _kv(diag.DROPPED, snap.dropped),
            _kv(diag.LOST, snap.lost),
            _kv(diag.MISSING, snap.missing),
            _kv("missing_share_5s", snap.missing_share_window),
            _kv(diag.RATE_HZ, snap.rate_hz),
            _kv(diag.LATENCY_MS_MEAN, snap.latency_ms_mean),
            _kv("latency_ms_max", snap.latency_ms_max),
            _kv("since_last_s", -1.0 if snap.since_last_s is None else snap.since_last_s),
            # publishers this input has matched (its own side of discovery: what a replay waits for)
            _kv(diag.PUBLISHERS, self._input_subscriptions[topic].get_publisher_count()
                if topic in self._input_subscriptions else 0),
            _kv("publisher_nodes", ", ".join(publishers)),
            _kv("incompatible_qos_publishers", ", ".join(found.incompatible)),
            _kv("other_type_publishers", ", ".join(other_type)),
        ] + [_kv(f"dropped[{reason}]", n) for reason, n in sorted(snap.dropped_by_reason.items())]
        subscription = self._input_subscriptions.get(topic)
        shown = subscription.topic_name if subscription is not None else topic  # as remapped, what it reads
        return DiagnosticStatus(
            level=level,
            name=diag.input_status_name(self.get_fully_qualified_name(), shown),
            message=message,
            hardware_id=self.get_fully_qualified_name(),
            values=values,
        )

    def process_status(self) -> DiagnosticStatus:
        """The node's process: resident memory (now and its peak) and CPU time, so that a graph's
        memory can be watched, or a leak seen, in a recorded /diagnostics. Nodes that share a
        process (``launch`` without ``--processes``) report the same one; ``pid`` tells."""
        memory = process_memory()
        times = os.times()
        values = [_kv(diag.PID, os.getpid()), _kv(diag.CPU_S, times.user + times.system),
                  _kv(diag.UPTIME_S, time.monotonic() - self._started),
                  _kv(diag.DIAGNOSTICS_PERIOD_S, float(self.params["diagnostics_period"]))]
        message = f"pid {os.getpid()}"
        if memory is not None:
            values += [_kv(diag.RSS_MIB, memory.rss / MIB), _kv(diag.PEAK_RSS_MIB, memory.peak / MIB)]
            message += f", {memory.rss / MIB:.0f} MiB resident (peak {memory.peak / MIB:.0f})"
        level = OK
        twins = self.namesakes()
        values.append(_kv(diag.NODES_OF_THIS_NAME, twins))
        if twins > 1:
            level = WARN
            text = (f"{twins} nodes named {self.get_fully_qualified_name()} on ROS_DOMAIN_ID {self._domain()}: two "
                    "graphs share these topics and each one's messages reach the other (give one another namespace, "
                    "--ros-args -r __ns:=/other, or another ROS_DOMAIN_ID)")
            message = f"{text}; {message}"
            self.warn_throttled("namesake", text, period_s=30.0)
        return DiagnosticStatus(level=level, name=diag.process_status_name(self.get_fully_qualified_name()),
                                message=message, hardware_id=self.get_fully_qualified_name(), values=values)

    def namesakes(self) -> int:
        """Nodes in the ROS graph with this node's name and namespace, this one included (as
        discovery has seen them so far): more than one means another graph runs beside this one."""
        me = (self.get_name(), self.get_namespace())
        return sum((name, namespace) == me for name, namespace in self.get_node_names_and_namespaces())

    @staticmethod
    def _domain() -> str:
        return os.environ.get("ROS_DOMAIN_ID", "") or "0"

    def extra_statuses(self) -> list[DiagnosticStatus]:
        """Node-specific statuses added to each /diagnostics message (override)."""
        return []

    def publish_diagnostics(self) -> None:
        now = time.monotonic()
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [self.input_status(t, s.snapshot(now)) for t, s in sorted(self._inputs.items())]
        array.status += self.extra_statuses()
        array.status.append(self.process_status())
        self._diagnostics.publish(array)
