"""Pixel box operations shared by the trackers and the scorer; boxes are (x_min, y_min, x_max, y_max)."""

from __future__ import annotations

import numpy as np


def intersection_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Overlap area of every box of ``a`` (N, 4) with every box of ``b`` (M, 4), as an (N, M) array."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    width = np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])
    height = np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])
    return np.clip(width, 0.0, None) * np.clip(height, 0.0, None)


def box_areas(boxes: np.ndarray) -> np.ndarray:
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    return (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of every box of ``a`` (N, 4) with every box of ``b`` (M, 4), as an (N, M) array; a pair
    whose union is empty has IoU 0."""
    inter = intersection_matrix(a, b)
    union = box_areas(a)[:, None] + box_areas(b)[None, :] - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def containment_matrix(inner: np.ndarray, outer: np.ndarray) -> np.ndarray:
    """(N, M): the share of each box of ``inner`` (N, 4) that lies inside each box of ``outer`` (M, 4);
    0 for an empty inner box."""
    inter = intersection_matrix(inner, outer)
    area = box_areas(inner)[:, None]
    return np.divide(inter, area, out=np.zeros_like(inter), where=area > 0)


def valid_box(box: np.ndarray) -> bool:
    """Finite and not inverted: a box the trackers and the fusion can use."""
    box = np.asarray(box, dtype=np.float64)
    return bool(np.isfinite(box).all() and box[2] >= box[0] and box[3] >= box[1])
