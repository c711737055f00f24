"""The topic contract of the graph: names, message types and QoS of every topic.

Everything that publishes, subscribes, records or replays goes through these
functions so that names and QoS agree across the project (README, "Topic contract").
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import Enum

CAMERAS: tuple[str, ...] = ("front", "left", "right")


def is_topic_name(topic: str) -> bool:
    """Whether ``topic`` is a fully qualified ROS topic name (what a bag of another tool may not hold)."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_full_topic_name import validate_full_topic_name

    try:
        validate_full_topic_name(topic)
    except InvalidTopicNameException:
        return False
    return True


class QosKind(Enum):
    """Which QoS a topic uses: sensor data (best effort) or reliable keep-last."""

    SENSOR = "sensor"
    RELIABLE = "reliable"


@dataclass(frozen=True)
class TopicSpec:
    pattern: str  # topic name, with {cam} for per-camera topics
    msgtype: str  # rosbag2 style: pkg/msg/Name
    qos: QosKind
    description: str


CONTRACT: tuple[TopicSpec, ...] = (
    TopicSpec("/cameras/{cam}/image/compressed", "sensor_msgs/msg/CompressedImage", QosKind.SENSOR,
              "JPEG image of one fisheye camera"),
    TopicSpec("/cameras/{cam}/camera_info", "sensor_msgs/msg/CameraInfo", QosKind.SENSOR,
              "fisheye intrinsics (distortion_model equidistant)"),
    TopicSpec("/cameras/{cam}/detections", "surround_reid_msgs/msg/DetectionArray", QosKind.SENSOR,
              "vehicle boxes and wheel-ground keypoints of one image"),
    TopicSpec("/ground_truth/{cam}/objects", "surround_reid_msgs/msg/GroundTruthArray", QosKind.RELIABLE,
              "simulator ground truth of one image (bags only)"),
    TopicSpec("/surround_reid/{cam}/tracklets", "surround_reid_msgs/msg/TrackletArray", QosKind.RELIABLE,
              "per-camera tracker output"),
    TopicSpec("/surround_reid/global_ids", "surround_reid_msgs/msg/GlobalTrackArray", QosKind.RELIABLE,
              "globally consistent vehicle ids (what planning subscribes to)"),
    TopicSpec("/surround_reid/markers", "visualization_msgs/msg/MarkerArray", QosKind.RELIABLE,
              "the global ids on the ground plane, for RViz / Foxglove (in the ground frame)"),
    TopicSpec("/tf_static", "tf2_msgs/msg/TFMessage", QosKind.RELIABLE,
              "the rig's camera poses (base_link -> each camera's optical frame), transient local"),
    TopicSpec("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", QosKind.RELIABLE,
              "node health: input rates, latency, drops"),
    TopicSpec("/clock", "rosgraph_msgs/msg/Clock", QosKind.RELIABLE, "replay time (surround-reid play --clock)"),
)


def image_topic(cam: str) -> str:
    return f"/cameras/{cam}/image/compressed"


def camera_info_topic(cam: str) -> str:
    return f"/cameras/{cam}/camera_info"


def detections_topic(cam: str) -> str:
    return f"/cameras/{cam}/detections"


def ground_truth_topic(cam: str) -> str:
    return f"/ground_truth/{cam}/objects"


def tracklets_topic(cam: str) -> str:
    return f"/surround_reid/{cam}/tracklets"


GLOBAL_IDS_TOPIC = "/surround_reid/global_ids"
MARKERS_TOPIC = "/surround_reid/markers"
DIAGNOSTICS_TOPIC = "/diagnostics"
CLOCK_TOPIC = "/clock"


VEHICLE_FRAME = "base_link"  # the rig's extrinsics and the fusion's ground positions (ISO 8855: x ahead, z up)
TF_STATIC_TOPIC = "/tf_static"


def optical_frame(cam: str) -> str:
    """frame_id of a camera's optical frame (z forward, x right, y down)."""
    return f"{cam}_camera_optical_frame"


def _regex(pattern: str) -> re.Pattern[str]:
    return re.compile("^" + re.escape(pattern).replace(re.escape("{cam}"), r"(?P<cam>[A-Za-z0-9_]+)") + "$")


_COMPILED = [(spec, _regex(spec.pattern)) for spec in CONTRACT]


def lookup(topic: str) -> TopicSpec | None:
    """The contract entry of a concrete topic name, or None for topics outside it."""
    for spec, regex in _COMPILED:
        if regex.match(topic):
            return spec
    return None


def camera_of(topic: str) -> str | None:
    """Camera name in a per-camera topic, else None."""
    for _spec, regex in _COMPILED:
        match = regex.match(topic)
        if match and "cam" in match.groupdict():
            return match.group("cam")
    return None
