"""Messages in, library inputs out: the one place each field is read.

The functions take rclpy messages and rosbags messages alike (they read fields by name), so a
node and an offline run over a bag convert the same way.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from surround_reid_ros.core.boxes import valid_box
from surround_reid_ros.core.fusion.interface import TrackletInput
from surround_reid_ros.core.tracking.camera_tracker import DetectionInput, Track

NO_WHEELS = np.zeros((2, 3))


def box_array(box: Any) -> np.ndarray:
    """A PixelBox as (x_min, y_min, x_max, y_max)."""
    return np.array([box.x_min, box.y_min, box.x_max, box.y_max], float)


def wheel_array(keypoints: Sequence[Any]) -> np.ndarray:
    """(front, rear) WheelKeypoint-like objects (u, v, visibility) as (2, 3); unknown (visibility 0)
    when the pair is absent."""
    if len(keypoints) != 2:
        return NO_WHEELS.copy()
    return np.array([[k.u, k.v, k.visibility] for k in keypoints], float)


def detection_inputs(msg: Any) -> list[DetectionInput]:
    """A DetectionArray's detections as the camera tracker takes them (it counts and skips the
    unusable ones itself, so that every caller's count agrees)."""
    return [DetectionInput(box_array(d.box), float(d.score), (d.front_wheel, d.rear_wheel)) for d in msg.detections]


def tracklet_input(local_id: int, box: np.ndarray, state: int, reid_confidence: float, keypoints: Sequence[Any],
                   age: int) -> TrackletInput | None:
    """One tracklet as the fusion engine takes it; None for a box that is not finite or inverted."""
    box = np.asarray(box, float)
    if not valid_box(box):
        return None
    return TrackletInput(int(local_id), box, int(state), float(reid_confidence), wheel_array(keypoints), int(age))


def tracklet_inputs(msg: Any, limit: int | None = None) -> list[TrackletInput]:
    """A TrackletArray's tracklets as the engine takes them, the first ``limit`` at most (a foreign
    flood: each new one costs a crop, a gallery lookup and an id); unusable boxes left out."""
    made = (tracklet_input(t.local_id, box_array(t.box), t.state, t.reid_confidence, (t.front_wheel, t.rear_wheel),
                           t.age) for t in msg.tracklets[:limit])
    return [t for t in made if t is not None]


def tracks_as_tracklet_inputs(tracks: Iterable[Track]) -> list[TrackletInput]:
    """A camera tracker's tracks of one frame as the engine takes them: what the camera_tracker node
    publishes, read back as the fusion node reads it, without the message between."""
    made = (tracklet_input(t.local_id, t.box, t.report_state, t.reid_confidence, t.keypoints or (), t.age)
            for t in tracks)
    return [t for t in made if t is not None]
