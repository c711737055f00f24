"""QoS of the topic contract, and conversion between rclpy and rosbag2 QoS records."""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from surround_reid_ros.ros.topics import QosKind, lookup

RELIABLE_DEPTH = 10


def sensor_qos() -> QoSProfile:
    """Best-effort keep-last(5) volatile: what camera drivers publish and inputs subscribe with."""
    return QoSProfile(
        history=qos_profile_sensor_data.history,
        depth=qos_profile_sensor_data.depth,
        reliability=qos_profile_sensor_data.reliability,
        durability=qos_profile_sensor_data.durability,
    )


def reliable_qos(depth: int = RELIABLE_DEPTH) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


def contract_qos(topic: str) -> QoSProfile:
    """The QoS the contract gives a topic (reliable for topics outside it)."""
    spec = lookup(topic)
    return sensor_qos() if spec is not None and spec.qos is QosKind.SENSOR else reliable_qos()


def adapted_subscription_qos(publisher_qos: Sequence[QoSProfile], depth: int) -> QoSProfile:
    """A subscription QoS that matches every given publisher (as ros2 bag record does).

    Reliable only when all publishers are reliable; transient-local only when all are.
    """
    reliable = bool(publisher_qos) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in publisher_qos)
    latched = bool(publisher_qos) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in publisher_qos)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def _time(duration: Duration) -> QosTime:
    ns = duration.nanoseconds
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def to_bag_qos(profile: QoSProfile) -> Qos:
    """rclpy QoSProfile -> rosbag2 offered_qos_profiles entry."""
    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=_time(profile.deadline),
        lifespan=_time(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def from_bag_qos(qos: Qos) -> QoSProfile:
    """rosbag2 offered QoS -> rclpy QoSProfile (reliability and durability kept)."""
    return QoSProfile(
        history=HistoryPolicy(qos.history.value),
        depth=max(1, qos.depth),
        reliability=ReliabilityPolicy(qos.reliability.value),
        durability=DurabilityPolicy(qos.durability.value),
        liveliness=LivelinessPolicy(qos.liveliness.value),
    )


def message_class(msgtype: str) -> Any:
    """The rclpy message class of ``pkg/msg/Name`` (imports ``pkg.msg``)."""
    parts = msgtype.split("/")
    if (len(parts) != 3 or parts[1] != "msg" or not all(p.isidentifier() for p in parts)
            or parts[2].startswith("_")):
        raise ValueError(f"not a message type name: {msgtype!r}")
    module = importlib.import_module(f"{parts[0]}.msg")
    cls = getattr(module, parts[2])
    if not (isinstance(cls, type) and hasattr(cls, "_TYPE_SUPPORT")):
        raise ValueError(f"{msgtype} is not a message class")
    return cls
