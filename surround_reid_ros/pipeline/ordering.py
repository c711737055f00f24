"""The order the fusion takes camera frames in: by stamp, and within a stamp left, front, right, as
the paper associates left<->front before front<->right. The fusion node's queue and the offline
runs sort with the same key."""

from __future__ import annotations

from surround_reid_ros.core.fusion.interface import CAMERA_ORDER

UNORDERED = 9  # a camera the paper's rules do not name: after the named ones of its stamp


def fusion_order(stamp_ns: int, camera: str) -> tuple[int, int]:
    """The sort key of one camera frame."""
    return int(stamp_ns), CAMERA_ORDER.get(camera, UNORDERED)
