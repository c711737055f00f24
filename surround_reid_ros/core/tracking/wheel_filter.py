"""A track's wheel-ground points, smoothed over frames: one constant-velocity Kalman filter per
wheel, in pixels.

Why: the detector measures each wheel point afresh every frame, with noise that does not
repeat from frame to frame, and says nothing on frames where it misses the vehicle. Passed
through as they come, the points a track reports jitter by that noise and stand still between
detections; the fusion's spatial constraint and track-to-track merge compare them between
cameras every frame. The filter averages the noise away over the frames a vehicle is detected
and moves the points on by their velocity between detections. A measurement far outside the
prediction (``gate_chi2``) restarts the filter: the track may be on another vehicle now.
A wheel outside the image is passed on as the detector gives it; a non-finite point is
reported as not estimated.

Measurement noise is the detector's: ``sigma_px`` + ``sigma_rel`` x box height per coordinate,
times ``occluded_factor`` for a wheel it marks occluded; process noise is a random acceleration
of ``accel_rel`` x box height per frame^2. Values measured on train sequences (docs/design/tracking.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

VIS_UNKNOWN, VIS_OUTSIDE, VIS_OCCLUDED, VIS_VISIBLE = 0, 1, 2, 3  # surround_reid_msgs/WheelKeypoint
_F = np.array([[1.0, 0, 1, 0], [0, 1, 0, 1], [0, 0, 1, 0], [0, 0, 0, 1]])
_G = np.array([[0.5, 0], [0, 0.5], [1, 0], [0, 1]])  # white acceleration over one frame


@dataclass(frozen=True)
class WheelPoint:
    """One wheel-ground point as a tracklet reports it (the fields of surround_reid_msgs/WheelKeypoint)."""

    u: float
    v: float
    confidence: float
    visibility: int


@dataclass(frozen=True)
class WheelFilterParams:
    sigma_px: float = 1.5  # the detector's wheel-point noise: base ...
    sigma_rel: float = 0.03  # ... plus this share of the box height
    occluded_factor: float = 3.0  # ... times this for a wheel marked occluded
    accel_rel: float = 0.005  # process noise: acceleration, share of the box height per frame^2
    gate_chi2: float = 36.0  # innovation d^2 (2 dof) beyond which the filter restarts on the measurement


class PointFilter:
    """State (u, v, du, dv) of one wheel point, pixels and pixels per frame."""

    def __init__(self, uv: np.ndarray, var: float) -> None:
        self.restart(uv, var)

    def restart(self, uv: np.ndarray, var: float) -> None:
        """At ``uv`` with variance ``var`` (its velocity unknown at the same scale)."""
        self.x = np.array([uv[0], uv[1], 0.0, 0.0])
        self.p = np.diag([var, var, var, var])

    def predict(self, accel_var: float) -> None:
        self.x = _F @ self.x
        self.p = _F @ self.p @ _F.T + accel_var * _G @ _G.T

    def update(self, uv: np.ndarray, var: float, gate_chi2: float) -> bool:
        """Fold in a measurement; False (and a restart on it) when it lies beyond the gate."""
        s_inv = np.linalg.inv(self.p[:2, :2] + var * np.eye(2))
        innovation = uv - self.x[:2]
        if float(innovation @ s_inv @ innovation) > gate_chi2:
            self.restart(uv, var)
            return False
        k = self.p[:, :2] @ s_inv
        self.x = self.x + k @ innovation
        self.p = self.p - k @ self.p[:2, :]
        return True


class WheelFilter:
    """The (front, rear) wheel points of one track."""

    def __init__(self, params: WheelFilterParams | None = None) -> None:
        self.params = params or WheelFilterParams()
        self.filters: list[PointFilter | None] = [None, None]
        self.reported: list[WheelPoint | None] = [None, None]  # what each wheel reports now
        self.restarts = 0

    def step(self, keypoints: tuple, box_height: float) -> tuple[WheelPoint, WheelPoint] | tuple[()]:
        """One frame: ``keypoints`` the matched detection's (front, rear) points (objects with u, v,
        confidence, visibility), or () when no detection supported the track. Returns the points
        to report; () when nothing was ever measured."""
        p = self.params
        h = max(float(box_height), 1.0)
        for k in range(2):
            flt = self.filters[k]
            if flt is not None:
                flt.predict((p.accel_rel * h) ** 2)
            if keypoints:
                flt = self._measure(k, keypoints[k], h)
            if flt is not None:
                last = self.reported[k]
                self.reported[k] = WheelPoint(float(flt.x[0]), float(flt.x[1]), last.confidence, last.visibility)
        if self.reported[0] is None or self.reported[1] is None:
            return ()
        return self.reported[0], self.reported[1]

    def _measure(self, k: int, point, h: float) -> PointFilter | None:
        """Fold wheel ``k``'s detected point into its filter; returns the filter (None: not followed)."""
        p = self.params
        visibility = int(point.visibility)
        uv = np.array([point.u, point.v], float)
        if not np.isfinite(uv).all():  # a broken point: reported as not estimated
            self.filters[k] = None
            self.reported[k] = WheelPoint(0.0, 0.0, 0.0, VIS_UNKNOWN)
            return None
        if visibility not in (VIS_VISIBLE, VIS_OCCLUDED):  # outside the image or unknown: nothing to follow
            self.filters[k] = None
            self.reported[k] = WheelPoint(float(point.u), float(point.v), float(point.confidence), visibility)
            return None
        sigma = (p.sigma_px + p.sigma_rel * h) * (p.occluded_factor if visibility == VIS_OCCLUDED else 1.0)
        flt = self.filters[k]
        if flt is None:
            flt = self.filters[k] = PointFilter(uv, sigma**2)
        elif not flt.update(uv, sigma**2, p.gate_chi2):
            self.restarts += 1
        self.reported[k] = WheelPoint(float(point.u), float(point.v), float(point.confidence), visibility)
        return flt
