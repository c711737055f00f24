"""The whole graph offline on one benchmark bag: the three CameraTrackers, then the FusionEngine,
in the order the fusion node processes frames. The same library calls the nodes make, without
DDS, for the multi-camera ablation and for tuning.

Tracking is the expensive part and does not depend on the fusion variant, so it runs once per
bag (``track_bag``) and every fusion variant replays its output (``fuse``); ``fusion.tuning``
keeps the tracks on disk between runs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from surround_reid_ros.core.fusion.engine import CAMERA_ORDER, OCCLUDED, TRACKED, FusionEngine, TrackletInput
from surround_reid_ros.core.tracking.camera_tracker import CameraTracker
from surround_reid_ros.lab.evaluation.tables import FrameData
from surround_reid_ros.lab.experiments.tracker_ablation import benchmark_image, camera_frames
from surround_reid_ros.pipeline.images import decode_image
from surround_reid_ros.ros.topics import CAMERAS

REPORTED = (TRACKED, OCCLUDED)


@dataclass(frozen=True)
class TrackedFrame:
    camera: str
    stamp_ns: int
    jpeg: bytes
    tracklets: list[TrackletInput]
    gt_ids: np.ndarray
    gt_boxes: np.ndarray


@dataclass(frozen=True)
class FrameImage:
    """One camera frame's JPEG, decoded when called: what ``fuse`` hands the engine for crops.
    ``key`` names the frame, for feature memos that need no pixels for boxes seen before."""

    camera: str
    stamp_ns: int
    jpeg: bytes

    @property
    def key(self) -> tuple[str, int]:
        return self.camera, self.stamp_ns

    def __call__(self) -> np.ndarray | None:
        return decode_image(self.jpeg)


def track_bag(bag: Path, make_tracker: Callable[[], CameraTracker]) -> list[TrackedFrame]:
    """Every camera frame of the bag with its tracklets, in the fusion order (stamp, then left, front, right)."""
    frames = []
    for cam in CAMERAS:
        tracker = make_tracker()
        for stamp, jpeg, dets, gt_ids, gt_boxes in camera_frames(bag, cam):
            image = benchmark_image(bag, cam, stamp, jpeg)
            tracks = tracker.step(image, dets)
            inputs = [TrackletInput(int(t.local_id), np.asarray(t.box, float), int(t.report_state),
                                    float(t.reid_confidence), FusionEngine.wheels_of(t.keypoints), int(t.age))
                      for t in tracks]
            frames.append(TrackedFrame(cam, stamp, jpeg, inputs, np.array(gt_ids, np.int64),
                                       np.array(gt_boxes, float).reshape(-1, 4)))
    frames.sort(key=lambda f: (f.stamp_ns, CAMERA_ORDER.get(f.camera, 9)))
    return frames


def fuse(frames: list[TrackedFrame], engine: FusionEngine) -> list[FrameData]:
    """Global ids of every frame, as the scorer's FrameData (reported states only)."""
    out = []
    for f in frames:
        assigned = engine.process(f.camera, f.stamp_ns, f.tracklets, FrameImage(f.camera, f.stamp_ns, f.jpeg))
        shown = [a for a in assigned if a.state in REPORTED and a.global_id > 0]
        out.append(FrameData(f.camera, f.stamp_ns, f.gt_ids, f.gt_boxes,
                             np.array([a.global_id for a in shown], np.int64),
                             np.array([a.box for a in shown], float).reshape(-1, 4)))
    return out
