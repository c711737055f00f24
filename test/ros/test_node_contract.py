"""What each node declares it reads and writes (INPUTS, OUTPUTS: README's topic lines and the graph's
picture) is what it subscribes and publishes once made, camera by camera."""

from __future__ import annotations

import pytest
from rclpy.parameter import Parameter

from surround_reid_ros.ros.nodes.registry import NODE_TYPES, resolve
from surround_reid_ros.ros.runtime.session import ros_context
from surround_reid_ros.ros.topics import DIAGNOSTICS_TOPIC, lookup

OVERRIDES = {"camera_tracker": [Parameter("camera", value="left"), Parameter("threads", value=1)],
             "fusion": [Parameter("threads", value=1)]}


def contract_patterns(topics: list[str]) -> set[str]:
    """The contract's pattern of each topic (rclpy's own /rosout and /parameter_events are not in it)."""
    return {spec.pattern for spec in map(lookup, topics) if spec is not None}


@pytest.mark.parametrize("node_type", sorted(NODE_TYPES))
def test_a_node_subscribes_and_publishes_what_it_declares(node_type: str) -> None:
    cls = resolve(node_type)
    with ros_context():
        node = cls(f"contract_{node_type}", parameter_overrides=OVERRIDES.get(node_type, []))
        try:
            subscribed = [s.topic_name for s in node.subscriptions]
            published = [p.topic_name for p in node.publishers]
        finally:
            node.destroy_node()
    assert contract_patterns(subscribed) == set(cls.INPUTS)
    assert contract_patterns(published) == {*cls.OUTPUTS, DIAGNOSTICS_TOPIC}
    if node_type == "camera_tracker":  # its camera's topics alone
        per_camera = [t for t in subscribed + published if lookup(t) is not None and "{cam}" in lookup(t).pattern]
        assert per_camera and all("/left/" in topic for topic in per_camera)
