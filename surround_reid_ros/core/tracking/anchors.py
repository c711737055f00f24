"""SiamRPN anchors and training targets (pysot's scheme: stride 8, five ratios, one scale).

Anchors are (cx, cy, w, h) in pixels of the 255 x 255 search crop, centred on its
centre; the RPN regresses (dx, dy, dw, dh) = ((x - ax) / aw, (y - ay) / ah, log(w / aw), log(h / ah)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STRIDE = 8
RATIOS = (0.33, 0.5, 1.0, 2.0, 3.0)
SCALES = (8,)
EXEMPLAR_SIZE = 127
INSTANCE_SIZE = 255
BASE_SIZE = 8
SCORE_SIZE = (INSTANCE_SIZE - EXEMPLAR_SIZE) // STRIDE + 1 + BASE_SIZE  # 25


def anchor_shapes(stride: int = STRIDE, ratios=RATIOS, scales=SCALES) -> np.ndarray:
    """(A, 2) anchor widths and heights: area stride^2 * scale^2 per ratio h/w (integer sides, as pysot)."""
    size = stride * stride
    shapes = []
    for r in ratios:
        ws = int(np.sqrt(size / r))
        hs = int(ws * r)
        for s in scales:
            shapes.append((ws * s, hs * s))
    return np.array(shapes, float)


def anchor_grid(score_size: int = SCORE_SIZE, stride: int = STRIDE, ratios=RATIOS, scales=SCALES,
                centre: float = INSTANCE_SIZE // 2) -> np.ndarray:
    """(A, S, S, 4) anchors (cx, cy, w, h) over the score map, in search-crop pixels."""
    shapes = anchor_shapes(stride, ratios, scales)
    offsets = centre - score_size // 2 * stride + stride * np.arange(score_size)
    cy, cx = np.meshgrid(offsets, offsets, indexing="ij")
    grid = np.zeros((len(shapes), score_size, score_size, 4))
    grid[..., 0] = cx
    grid[..., 1] = cy
    grid[..., 2] = shapes[:, 0, None, None]
    grid[..., 3] = shapes[:, 1, None, None]
    return grid


def encode(anchors: np.ndarray, box_cxcywh: np.ndarray) -> np.ndarray:
    """Regression targets (..., 4) of a box for anchors (..., 4)."""
    a = anchors
    return np.stack([(box_cxcywh[0] - a[..., 0]) / a[..., 2], (box_cxcywh[1] - a[..., 1]) / a[..., 3],
                     np.log(box_cxcywh[2] / a[..., 2]), np.log(box_cxcywh[3] / a[..., 3])], axis=-1)


def decode(anchors: np.ndarray, deltas: np.ndarray) -> np.ndarray:
    """Boxes (cx, cy, w, h) from anchors and regressed deltas (..., 4)."""
    return np.stack([deltas[..., 0] * anchors[..., 2] + anchors[..., 0],
                     deltas[..., 1] * anchors[..., 3] + anchors[..., 1],
                     np.exp(deltas[..., 2]) * anchors[..., 2], np.exp(deltas[..., 3]) * anchors[..., 3]], axis=-1)


def _iou_cxcywh(anchors: np.ndarray, box: np.ndarray) -> np.ndarray:
    ax0, ay0 = anchors[..., 0] - anchors[..., 2] / 2, anchors[..., 1] - anchors[..., 3] / 2
    ax1, ay1 = anchors[..., 0] + anchors[..., 2] / 2, anchors[..., 1] + anchors[..., 3] / 2
    bx0, by0, bx1, by1 = box[0] - box[2] / 2, box[1] - box[3] / 2, box[0] + box[2] / 2, box[1] + box[3] / 2
    w = np.clip(np.minimum(ax1, bx1) - np.maximum(ax0, bx0), 0, None)
    h = np.clip(np.minimum(ay1, by1) - np.maximum(ay0, by0), 0, None)
    inter = w * h
    return inter / (anchors[..., 2] * anchors[..., 3] + box[2] * box[3] - inter)


@dataclass(frozen=True)
class AnchorTarget:
    """Training labels of one search crop: 1 positive, 0 negative, -1 ignored (pysot's sampling)."""

    thr_high: float = 0.6
    thr_low: float = 0.3
    pos_num: int = 16
    neg_num: int = 16
    total_num: int = 64
    # a target that no anchor overlaps by thr_high (a vehicle much larger or smaller than the
    # anchors, or of an odd ratio) takes its best-overlapping anchors as positives, Faster R-CNN's
    # rule; off, such a crop trains the classifier on negatives only
    best_anchor_positive: bool = False

    def __call__(self, anchors: np.ndarray, box_cxcywh: np.ndarray, negative_pair: bool,
                 rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(labels (A,S,S), deltas (A,S,S,4), loc weights (A,S,S), IoUs (A,S,S))."""
        shape = anchors.shape[:-1]
        labels = -np.ones(shape, np.int64)
        deltas = encode(anchors, box_cxcywh).astype(np.float32)
        weights = np.zeros(shape, np.float32)
        iou = _iou_cxcywh(anchors, box_cxcywh)

        def pick(mask: np.ndarray, keep: int) -> np.ndarray:
            idx = np.flatnonzero(mask)
            return idx if len(idx) <= keep else rng.choice(idx, keep, replace=False)

        flat = labels.reshape(-1)
        if negative_pair:
            # the target is not in this crop: anchors around the centre are negatives
            centre = np.zeros(shape, bool)
            s = shape[1]
            lo, hi = s // 2 - 3, s // 2 + 4
            centre[:, lo:hi, lo:hi] = True
            flat[pick(centre.reshape(-1), self.neg_num)] = 0
            return labels, deltas, weights, iou
        positive = iou > self.thr_high
        if self.best_anchor_positive and not positive.any() and iou.max() > 0:
            positive = iou >= 0.9 * iou.max()
        pos = pick(positive.reshape(-1), self.pos_num)
        neg = pick(((iou < self.thr_low) & ~positive).reshape(-1), self.total_num - self.pos_num)
        flat[pos] = 1
        flat[neg] = 0
        weights.reshape(-1)[pos] = 1.0 / max(len(pos), 1)
        return labels, deltas, weights, iou
