"""The wheel-point filter: noise averaged away, points moved on between detections, restarts."""

from __future__ import annotations

import numpy as np
from test_camera_tracker import IMAGE, ScriptedTargets

from surround_reid_ros.core.tracking.camera_tracker import CameraTracker, CameraTrackerParams, DetectionInput
from surround_reid_ros.core.tracking.wheel_filter import (
    VIS_OUTSIDE,
    VIS_UNKNOWN,
    VIS_VISIBLE,
    WheelFilter,
    WheelFilterParams,
    WheelPoint,
)

BOX_H = 50.0
SIGMA = 1.5 + 0.03 * BOX_H  # the default measurement noise at this box height


def points(front, rear, visibility=VIS_VISIBLE) -> tuple[WheelPoint, WheelPoint]:
    return WheelPoint(*front, 0.9, visibility), WheelPoint(*rear, 0.9, visibility)


def test_detector_noise_is_averaged_away() -> None:
    rng = np.random.default_rng(3)
    wheels = WheelFilter()
    raw, smooth = [], []
    for frame in range(80):
        truth = np.array([[400.0 + 2 * frame, 300.0], [350.0 + 2 * frame, 302.0]])  # a vehicle moving right
        seen = truth + rng.normal(0, SIGMA, truth.shape)
        out = wheels.step(points(seen[0], seen[1]), BOX_H)
        if frame >= 30:
            raw.append(seen - truth)
            smooth.append(np.array([[out[0].u, out[0].v], [out[1].u, out[1].v]]) - truth)
    rms_raw, rms_smooth = np.sqrt(np.mean(np.square(raw))), np.sqrt(np.mean(np.square(smooth)))
    assert rms_raw > 0.8 * SIGMA
    assert rms_smooth < 0.6 * rms_raw, (rms_raw, rms_smooth)
    assert wheels.restarts == 0


def test_points_move_on_between_detections() -> None:
    wheels = WheelFilter()
    for frame in range(20):
        wheels.step(points((500.0 + 3 * frame, 400.0 - frame), (450.0 + 3 * frame, 401.0 - frame)), BOX_H)
    for _ in range(5):  # no detection supports the track
        out = wheels.step((), BOX_H)
    frame = 24
    assert abs(out[0].u - (500.0 + 3 * frame)) < 1.0 and abs(out[0].v - (400.0 - frame)) < 1.0
    assert abs(out[1].u - (450.0 + 3 * frame)) < 1.0
    assert out[0].visibility == VIS_VISIBLE


def test_a_far_measurement_restarts_the_filter_and_outside_wheels_pass_through() -> None:
    wheels = WheelFilter(WheelFilterParams(gate_chi2=36.0))
    for _ in range(10):
        wheels.step(points((500.0, 400.0), (450.0, 400.0)), BOX_H)
    out = wheels.step(points((700.0, 420.0), (650.0, 420.0)), BOX_H)  # the track is on another vehicle now
    assert wheels.restarts == 2
    assert (out[0].u, out[0].v, out[1].u) == (700.0, 420.0, 650.0)
    out = wheels.step((WheelPoint(1300.0, 420.0, 0.1, VIS_OUTSIDE), WheelPoint(651.0, 420.0, 0.9, VIS_VISIBLE)), BOX_H)
    assert (out[0].u, out[0].visibility) == (1300.0, VIS_OUTSIDE)  # outside the image: reported as the detector has it
    assert wheels.filters[0] is None and wheels.filters[1] is not None
    assert WheelFilter().step((), BOX_H) == ()  # nothing measured yet: nothing reported
    out = wheels.step((WheelPoint(float("nan"), 420.0, 0.9, VIS_VISIBLE), WheelPoint(652.0, 420.0, 0.9, VIS_VISIBLE)),
                      BOX_H)
    assert (out[0].visibility, out[0].u) == (VIS_UNKNOWN, 0.0) and wheels.filters[0] is None  # NaN: not estimated
    assert np.isfinite([out[1].u, out[1].v]).all()


def test_camera_tracker_reports_filtered_points_or_the_detections() -> None:
    rng = np.random.default_rng(5)
    noisy = [rng.normal(0, SIGMA, 4) for _ in range(12)]

    def run(params: CameraTrackerParams) -> list[tuple]:
        tracker = CameraTracker(ScriptedTargets(), params)
        reported = []
        for frame, n in enumerate(noisy):
            kp = points((300.0 + n[0], 350.0 + n[1]), (230.0 + n[2], 350.0 + n[3]))
            dets = [DetectionInput(np.array([220.0, 300.0, 310.0, 350.0]), 0.9, kp)] if frame < 10 else []
            (track,) = tracker.step(IMAGE, dets)
            reported.append(track.keypoints)
        return reported

    raw = run(CameraTrackerParams(wheel_filter=False))
    assert [r[0].u for r in raw[:10]] == [300.0 + n[0] for n in noisy[:10]]  # as they come ...
    assert raw[11] == raw[9]  # ... and frozen without a detection
    smooth = run(CameraTrackerParams())
    spread = np.std([s[0].u for s in smooth[5:10]])
    assert spread < np.std([r[0].u for r in raw[5:10]])
    assert abs(smooth[11][0].u - 300.0) < SIGMA  # a standing vehicle's point stays where it was
