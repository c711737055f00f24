"""A constant-velocity Kalman filter on a box (SORT / ByteTrack's parameterisation): the peer
tracker's motion model, and the camera tracker's motion term in its detection association."""

from __future__ import annotations

import numpy as np


class KalmanBox:
    """State (cx, cy, a, h, vcx, vcy, va, vh), as in SORT / ByteTrack, with noise relative to h."""

    def __init__(self, box: np.ndarray) -> None:
        self.x = np.concatenate([_xyah(box), np.zeros(4)])
        h = self.x[3]
        std = [2 * 0.05 * h, 2 * 0.05 * h, 1e-2, 2 * 0.05 * h, 10 * 0.00625 * h, 10 * 0.00625 * h, 1e-5,
               10 * 0.00625 * h]
        self.p = np.diag(np.square(std))
        self.f = np.eye(8)
        self.f[:4, 4:] = np.eye(4)
        self.h = np.eye(4, 8)

    def predict(self) -> None:
        h = self.x[3]
        q = np.diag(np.square([0.05 * h, 0.05 * h, 1e-2, 0.05 * h, 0.00625 * h, 0.00625 * h, 1e-5, 0.00625 * h]))
        self.x = self.f @ self.x
        self.p = self.f @ self.p @ self.f.T + q

    def update(self, box: np.ndarray) -> None:
        z = _xyah(box)
        r = np.diag(np.square([0.05 * self.x[3], 0.05 * self.x[3], 1e-1, 0.05 * self.x[3]]))
        s = self.h @ self.p @ self.h.T + r
        k = self.p @ self.h.T @ np.linalg.inv(s)
        self.x = self.x + k @ (z - self.h @ self.x)
        self.p = (np.eye(8) - k @ self.h) @ self.p

    @property
    def box(self) -> np.ndarray:
        cx, cy, a, h = self.x[:4]
        w = a * h
        return np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2])


def _xyah(box: np.ndarray) -> np.ndarray:
    """(cx, cy, aspect w/h, h) of a box x_min, y_min, x_max, y_max: the filter's measurement."""
    w, h = box[2] - box[0], box[3] - box[1]
    return np.array([(box[0] + box[2]) / 2, (box[1] + box[3]) / 2, w / max(h, 1e-6), h], float)
