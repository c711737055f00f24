"""CLEAR-MOT correspondences for one camera image (Bernardin & Stiefelhagen 2008).

Per frame: first keep the previous correspondences that are still valid (IoU >= threshold),
so a tracker is not charged a switch just because another pairing overlaps a bit more; then
assign the rest with the Hungarian method on cost 1 - IoU, accepting only valid pairs.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.optimize import linear_sum_assignment

from surround_reid_ros.core.boxes import iou_matrix
from surround_reid_ros.lab.evaluation.tables import FrameData

Carry = Literal["last_frame", "last_known"]
CARRY_MODES: tuple[str, ...] = ("last_frame", "last_known")


@dataclass(frozen=True)
class FrameMatch:
    """The correspondences of one frame, as index pairs into the frame's gt and pred arrays (sorted by gt)."""

    gt_index: np.ndarray
    pred_index: np.ndarray
    kept: np.ndarray  # True where the pair was carried over from before, not found by the Hungarian step
    ious: np.ndarray  # (N, M) IoU of every gt with every pred of the frame, for the identity measures

    def __len__(self) -> int:
        return len(self.gt_index)

    @property
    def pair_iou(self) -> np.ndarray:
        return self.ious[self.gt_index, self.pred_index]


def _hungarian(iou: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Most valid pairs first, then least total 1 - IoU among them (what py-motmetrics does)."""
    if not valid.any():
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    # An invalid edge costs more than any r valid ones (each <= 1), so trading one valid pair
    # for an invalid one never pays: the optimum has the most valid pairs, then the least cost.
    invalid_cost = float(min(iou.shape) + 1)
    rows, cols = linear_sum_assignment(np.where(valid, 1.0 - iou, invalid_cost))
    accepted = valid[rows, cols]
    return rows[accepted], cols[accepted]


def match_frame(gt_ids: np.ndarray, gt_boxes: np.ndarray, pred_ids: np.ndarray, pred_boxes: np.ndarray,
                previous: Mapping[int, int], iou_threshold: float = 0.5) -> FrameMatch:
    """CLEAR-MOT matching of one frame; ``previous`` maps gt id -> pred id of the correspondences to keep."""
    iou = iou_matrix(gt_boxes, pred_boxes)
    valid = iou >= iou_threshold
    column = {int(p): j for j, p in enumerate(pred_ids)}
    gt_free = np.ones(len(gt_ids), dtype=bool)
    pred_free = np.ones(len(pred_ids), dtype=bool)
    kept_pairs: list[tuple[int, int]] = []
    for i, gt_id in enumerate(gt_ids):  # gt order decides if two gts claim one pred (only with last_known)
        before = previous.get(int(gt_id))
        j = None if before is None else column.get(before)
        if j is not None and pred_free[j] and valid[i, j]:
            kept_pairs.append((i, j))
            gt_free[i] = pred_free[j] = False
    free_rows, free_cols = np.flatnonzero(gt_free), np.flatnonzero(pred_free)
    rows, cols = _hungarian(iou[np.ix_(free_rows, free_cols)], valid[np.ix_(free_rows, free_cols)])
    gt_index = np.array([i for i, _ in kept_pairs] + free_rows[rows].tolist(), dtype=np.int64)
    pred_index = np.array([j for _, j in kept_pairs] + free_cols[cols].tolist(), dtype=np.int64)
    kept = np.arange(len(gt_index)) < len(kept_pairs)
    order = np.argsort(gt_index, kind="stable")
    gt_index, pred_index, kept = gt_index[order], pred_index[order], kept[order]
    return FrameMatch(gt_index, pred_index, kept, iou)


class ClearMotMatcher:
    """Matches frames camera by camera, remembering each camera's correspondences for the keep rule.

    ``carry="last_frame"`` keeps only the pairs of the camera's previous frame, as the CLEAR-MOT
    paper (and TrackEval) do. ``carry="last_known"`` keeps a gt's last correspondence across frames
    where it was missed, as py-motmetrics does. The two differ only after a gap in a track.
    """

    def __init__(self, iou_threshold: float = 0.5, carry: Carry = "last_frame") -> None:
        if not 0.0 < iou_threshold <= 1.0:
            raise ValueError(f"iou_threshold must be in (0, 1], got {iou_threshold}")
        if carry not in CARRY_MODES:
            raise ValueError(f"carry must be one of {CARRY_MODES}, got {carry!r}")
        self.iou_threshold = float(iou_threshold)
        self.carry = carry
        self._previous: dict[str, dict[int, int]] = {}

    def match(self, frame: FrameData) -> FrameMatch:
        previous = self._previous.setdefault(frame.camera, {})
        result = match_frame(frame.gt_ids, frame.gt_boxes, frame.pred_ids, frame.pred_boxes,
                             previous, self.iou_threshold)
        pairs = dict(zip(frame.gt_ids[result.gt_index].tolist(), frame.pred_ids[result.pred_index].tolist(),
                         strict=True))
        if self.carry == "last_frame":
            self._previous[frame.camera] = pairs
        else:
            previous.update(pairs)
        return result
