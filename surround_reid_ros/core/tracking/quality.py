"""The paper's quality evaluation mechanism (Sec. 3.1), as plain numpy.

- Centre drift IoU_R = S / (2 R^2 - S) (Eq. 1): S is the overlap of two R x R squares
  centred on a target's boxes in consecutive frames. Unlike the boxes' IoU it does not
  fall when only the size changes, which fisheye distortion does all the time.
- Re-ID confidence C_R = C_T x IoU_R (Eq. 2).
- Template update when the M-frame averages satisfy IoU_RM < T1 and C_RM < T2 (Eq. 3).
- Occlusion coefficient OC = I_N / A (Eq. 4): of two tracks whose overlap is severe
  (OC > T_O), the one with the lower C_R is the occluded one; it keeps its tracker and id
  for up to N consecutive occluded frames, then is removed for good.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

UpdateMetric = Literal["none", "iou_t", "iou_r"]


def box_centres(boxes: np.ndarray) -> np.ndarray:
    boxes = np.asarray(boxes, float).reshape(-1, 4)
    return (boxes[:, :2] + boxes[:, 2:]) / 2


def iou_r(previous: np.ndarray, current: np.ndarray, r: float) -> np.ndarray:
    """Centre-drift overlap of R x R squares around the centres of paired boxes (N, 4) -> (N,)."""
    if r <= 0:
        raise ValueError(f"R must be > 0, got {r}")
    d = np.abs(box_centres(previous) - box_centres(current))
    s = np.clip(r - d[:, 0], 0, None) * np.clip(r - d[:, 1], 0, None)
    return s / (2 * r * r - s)


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of paired boxes (N, 4), (N, 4) -> (N,): the plain IoU_T the paper compares with."""
    a, b = np.asarray(a, float).reshape(-1, 4), np.asarray(b, float).reshape(-1, 4)
    w = np.clip(np.minimum(a[:, 2], b[:, 2]) - np.maximum(a[:, 0], b[:, 0]), 0, None)
    h = np.clip(np.minimum(a[:, 3], b[:, 3]) - np.maximum(a[:, 1], b[:, 1]), 0, None)
    inter = w * h
    union = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1]) + (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]) - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def reid_confidence(tracking_confidence: np.ndarray, drift: np.ndarray) -> np.ndarray:
    """C_R = C_T x IoU_R."""
    return np.asarray(tracking_confidence, float) * np.asarray(drift, float)


@dataclass
class TemplateUpdateGate:
    """Decides when a track's template is re-initialised (Eq. 3), for one track.

    ``metric``: "none" never updates (the paper's Default row), "iou_t" gates on the
    plain IoU_T and C_T, "iou_r" on IoU_R and C_R (the paper's method).
    """

    m: int = 5
    t1: float = 0.7
    t2: float = 0.6
    metric: UpdateMetric = "iou_r"
    _overlap: deque = field(default_factory=deque, repr=False)
    _confidence: deque = field(default_factory=deque, repr=False)

    def __post_init__(self) -> None:
        if self.m < 1:
            raise ValueError("M must be >= 1")
        if self.metric not in ("none", "iou_t", "iou_r"):
            raise ValueError(f"unknown template update metric {self.metric!r}")

    def observe(self, overlap: float, confidence: float) -> bool:
        """Add this frame's (IoU, confidence) of the chosen metric; True when the template should update."""
        if self.metric == "none":
            return False
        self._overlap.append(float(overlap))
        self._confidence.append(float(confidence))
        while len(self._overlap) > self.m:
            self._overlap.popleft()
            self._confidence.popleft()
        if len(self._overlap) < self.m:
            return False
        return float(np.mean(self._overlap)) < self.t1 and float(np.mean(self._confidence)) < self.t2

    def reset(self) -> None:
        """Start a fresh M-frame window (after an update)."""
        self._overlap.clear()
        self._confidence.clear()


def occlusion_coefficients(boxes: np.ndarray) -> np.ndarray:
    """OC[i, j] = area(box_i & box_j) / area(box_i), zero on the diagonal."""
    b = np.asarray(boxes, float).reshape(-1, 4)
    w = np.clip(np.minimum(b[:, None, 2], b[None, :, 2]) - np.maximum(b[:, None, 0], b[None, :, 0]), 0, None)
    h = np.clip(np.minimum(b[:, None, 3], b[None, :, 3]) - np.maximum(b[:, None, 1], b[None, :, 1]), 0, None)
    area = np.clip((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]), 1e-9, None)
    oc = w * h / area[:, None]
    np.fill_diagonal(oc, 0.0)
    return oc


def occluded(boxes: np.ndarray, c_r: np.ndarray, t_o: float, prefer: np.ndarray | None = None,
             tie: float = 1e-3, seen: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(occluded mask (N,), largest OC per track (N,)): of each severely overlapping pair
    (OC > T_O for either box), the track with the lower C_R is occluded. When the two C_R are
    within ``tie``, the one with the higher ``prefer`` is (e.g. the one already occluded:
    the paper judges occlusion over consecutive frames), then the more covered one.

    ``seen`` (N,) bool, optional: tracks with outside evidence of being in view this frame (a
    matched detection). Of a pair where only one is seen, the other one is occluded whatever
    their C_R; between two seen or two unseen tracks C_R decides as above."""
    oc = occlusion_coefficients(boxes)
    c_r = np.asarray(c_r, float)
    prefer = np.zeros(len(c_r)) if prefer is None else np.asarray(prefer, float)
    severe = np.maximum(oc, oc.T) > t_o
    close = np.abs(c_r[:, None] - c_r[None, :]) <= tie
    lower = (c_r[:, None] < c_r[None, :]) & ~close
    tied = close & ((prefer[:, None] > prefer[None, :]) | ((prefer[:, None] == prefer[None, :]) & (oc > oc.T)))
    behind = lower | tied  # behind[i, j]: of the pair (i, j), i is the occluded one
    if seen is not None:
        v = np.asarray(seen, bool)
        behind = np.where(v[:, None] != v[None, :], ~v[:, None] & v[None, :], behind)
    mask = (severe & behind).any(axis=1)
    return mask, oc.max(axis=1) if len(oc) else np.zeros(0)


@dataclass
class OcclusionCounter:
    """Consecutive occluded frames of one track; the track is removed after more than N."""

    n: int = 4
    frames: int = 0

    def observe(self, is_occluded: bool) -> bool:
        """Count this frame; True when the track must now be removed for good."""
        self.frames = self.frames + 1 if is_occluded else 0
        return self.frames > self.n
