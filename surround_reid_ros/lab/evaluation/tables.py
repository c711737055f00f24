"""The scorer's input: one record per (camera, stamp) with ground-truth and predicted boxes.

Boxes are ``x_min, y_min, x_max, y_max`` in pixels (continuous coordinates, no +1).
Ids are integers; ground-truth ids are global (the same vehicle keeps its id across cameras).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np

Objects = Iterable[tuple[int, Sequence[float]]]


def _ids(values: object, what: str) -> np.ndarray:
    ids = np.asarray(values, dtype=np.int64).reshape(-1)
    if len(np.unique(ids)) != len(ids):
        raise ValueError(f"{what} ids repeat within one frame: {ids.tolist()}")
    return ids


def _boxes(values: object, count: int, what: str) -> np.ndarray:
    boxes = np.asarray(values, dtype=np.float64).reshape(-1, 4) if count else np.zeros((0, 4))
    if boxes.shape != (count, 4):
        raise ValueError(f"{what} boxes must be ({count}, 4), got {boxes.shape}")
    if not np.isfinite(boxes).all():
        raise ValueError(f"{what} boxes must be finite")
    if (boxes[:, 2] < boxes[:, 0]).any() or (boxes[:, 3] < boxes[:, 1]).any():
        raise ValueError(f"{what} boxes must have x_max >= x_min and y_max >= y_min")
    return boxes


@dataclass(frozen=True, eq=False)
class FrameData:
    """Ground truth and tracker output of one camera image.

    Arrays are normalised on construction (int64 ids, float64 (N, 4) boxes) and
    checked, so the scorer never has to guess what a malformed frame meant.
    """

    camera: str
    stamp_ns: int
    gt_ids: np.ndarray
    gt_boxes: np.ndarray
    pred_ids: np.ndarray
    pred_boxes: np.ndarray

    def __post_init__(self) -> None:
        where = f"{self.camera}@{self.stamp_ns}"
        gt_ids = _ids(self.gt_ids, f"{where}: ground-truth")
        pred_ids = _ids(self.pred_ids, f"{where}: predicted")
        object.__setattr__(self, "stamp_ns", int(self.stamp_ns))
        object.__setattr__(self, "gt_ids", gt_ids)
        object.__setattr__(self, "pred_ids", pred_ids)
        object.__setattr__(self, "gt_boxes", _boxes(self.gt_boxes, len(gt_ids), f"{where}: ground-truth"))
        object.__setattr__(self, "pred_boxes", _boxes(self.pred_boxes, len(pred_ids), f"{where}: predicted"))

    @classmethod
    def from_objects(cls, camera: str, stamp_ns: int, gt: Objects = (), pred: Objects = ()) -> FrameData:
        """Build a frame from ``(id, box)`` pairs: the readable form for tests and converters."""
        gt, pred = list(gt), list(pred)
        return cls(camera, stamp_ns,
                   [i for i, _ in gt], [b for _, b in gt],
                   [i for i, _ in pred], [b for _, b in pred])

    @property
    def key(self) -> tuple[int, str]:
        """Processing order of the scorer: stamp first, ties broken by camera name."""
        return self.stamp_ns, self.camera


def sort_frames(frames: Iterable[FrameData]) -> list[FrameData]:
    """Frames in scoring order; a repeated (camera, stamp) is an error, not something to merge silently."""
    ordered = sorted(frames, key=lambda f: f.key)
    for before, after in pairwise(ordered):
        if before.key == after.key:
            raise ValueError(f"two frames for camera {after.camera!r} at stamp {after.stamp_ns}")
    return ordered
