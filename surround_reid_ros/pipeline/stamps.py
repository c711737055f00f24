"""Header stamps as integers: what every node and offline reader orders and pairs messages by.
(Apart from the conversions so that a process that only starts nodes imports no numpy or scipy.)"""

from __future__ import annotations

from typing import Any


def stamp_ns(header: Any) -> int:
    """A std_msgs/Header's stamp in nanoseconds (rclpy and rosbags messages alike)."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
