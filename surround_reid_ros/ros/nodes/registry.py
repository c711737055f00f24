"""Node types the launcher can start, by short name or as ``package.module:Class``."""

from __future__ import annotations

import importlib
from typing import Any

NODE_TYPES: dict[str, str] = {
    "sensor_monitor": "surround_reid_ros.ros.nodes.sensor_monitor:SensorMonitor",
    "camera_tracker": "surround_reid_ros.ros.nodes.camera_tracker:CameraTrackerNode",
    "fusion": "surround_reid_ros.ros.nodes.fusion:FusionNode",
}
# the registry's node types that run a network (they have a ``threads`` parameter; test_launch checks):
# known without importing them, so that ``launch --processes`` does not load OpenCV and numpy into a
# process that only starts and watches the others
NETWORK_NODE_TYPES = frozenset({"camera_tracker", "fusion"})
# likewise those that take a rig_file (default "": the shipped rig), for the launcher's check that they agree
RIG_NODE_TYPES = frozenset({"fusion", "sensor_monitor"})


def resolve(node_type: str) -> Any:
    """The node class for a registry name or a ``module:Class`` path."""
    target = NODE_TYPES.get(node_type, node_type)
    if ":" not in target:
        known = ", ".join(sorted(NODE_TYPES))
        raise LookupError(f"unknown node type {node_type!r} (known: {known}, or give module:Class)")
    module_name, _, class_name = target.partition(":")
    if not module_name or module_name.startswith(".") or not class_name:
        raise LookupError(f"node type {node_type!r}: give an absolute module:Class path")
    try:
        module = importlib.import_module(module_name)
        cls = getattr(module, class_name)
    except (ImportError, AttributeError, ValueError, TypeError) as exc:
        raise LookupError(f"cannot load node type {node_type!r}: {exc}") from None
    from rclpy.node import Node

    if not (isinstance(cls, type) and issubclass(cls, Node)):
        raise LookupError(f"node type {node_type!r}: {target} is not a ROS 2 node class")
    return cls
