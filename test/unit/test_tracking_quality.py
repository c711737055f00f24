"""The quality evaluation mechanism: IoU_R, C_R, the template update gate, occlusion."""

from __future__ import annotations

import numpy as np
import pytest

from surround_reid_ros.core.tracking.quality import (
    OcclusionCounter,
    TemplateUpdateGate,
    box_iou,
    iou_r,
    occluded,
    occlusion_coefficients,
    reid_confidence,
)


def test_iou_r_by_hand() -> None:
    prev = np.array([[0, 0, 10, 10]])
    assert iou_r(prev, prev, r=20.0)[0] == 1.0
    moved = np.array([[5, 0, 15, 10]])  # centre moves 5 px: S = 15 * 20 = 300, 2R^2 - S = 500
    assert iou_r(prev, moved, r=20.0)[0] == pytest.approx(300 / 500)
    far = np.array([[100, 100, 110, 110]])
    assert iou_r(prev, far, r=20.0)[0] == 0.0
    with pytest.raises(ValueError):
        iou_r(prev, prev, r=0.0)


def test_iou_r_ignores_size_change_unlike_iou() -> None:
    """The paper's Fig. 2c: a stable centre with a growing box keeps IoU_R high while IoU falls."""
    prev = np.array([[40, 40, 60, 60]])
    grown = np.array([[30, 30, 70, 70]])
    assert iou_r(prev, grown, r=32.0)[0] == 1.0
    assert box_iou(prev, grown)[0] == pytest.approx(0.25)


def test_reid_confidence() -> None:
    assert reid_confidence(np.array([0.8]), np.array([0.5]))[0] == pytest.approx(0.4)


def test_template_gate_needs_m_low_frames() -> None:
    gate = TemplateUpdateGate(m=3, t1=0.7, t2=0.6, metric="iou_r")
    assert not gate.observe(0.5, 0.4)
    assert not gate.observe(0.5, 0.4)
    assert gate.observe(0.5, 0.4)  # three frames whose means are below both thresholds
    gate.reset()
    assert not gate.observe(0.5, 0.4)
    gate = TemplateUpdateGate(m=2, t1=0.7, t2=0.6)
    gate.observe(0.9, 0.4)
    assert not gate.observe(0.6, 0.4)  # C_R is low but the mean IoU_R (0.75) is not below T1 ...
    assert not TemplateUpdateGate(m=1, t1=0.7, t2=0.6).observe(0.5, 0.7)  # ... C_R must be low too
    assert not TemplateUpdateGate(m=1, metric="none").observe(0.0, 0.0)  # Default: never
    with pytest.raises(ValueError):
        TemplateUpdateGate(metric="magic")


def test_occlusion_coefficient_and_who_is_occluded() -> None:
    boxes = np.array([[0, 0, 10, 10], [5, 0, 25, 10], [100, 100, 110, 110]], float)
    oc = occlusion_coefficients(boxes)
    assert oc[0, 1] == pytest.approx(0.5) and oc[1, 0] == pytest.approx(0.25) and oc[0, 2] == 0.0
    mask, worst = occluded(boxes, c_r=np.array([0.9, 0.3, 0.5]), t_o=0.4)
    assert mask.tolist() == [False, True, False]  # severe pair (0, 1): the lower C_R is occluded
    assert worst[0] == pytest.approx(0.5)
    mask, _ = occluded(boxes, c_r=np.array([0.9, 0.3, 0.5]), t_o=0.6)
    assert not mask.any()


def test_a_track_seen_by_the_detector_is_not_the_occluded_one_of_its_pair() -> None:
    boxes = np.array([[0, 0, 100, 100], [10, 0, 110, 100], [500, 0, 600, 100], [505, 0, 605, 100]], float)
    c_r = np.array([0.3, 0.9, 0.3, 0.9])
    mask, _ = occluded(boxes, c_r, t_o=0.7, seen=np.array([True, False, True, True]))
    # pair 1: only track 0 has a detection, so track 1 is occluded despite its higher C_R;
    # pair 2: both have one, so C_R decides as without detections
    assert mask.tolist() == [False, True, True, False]
    assert occluded(boxes, c_r, t_o=0.7)[0].tolist() == [True, False, True, False]


def test_occluded_track_is_kept_n_frames() -> None:
    counter = OcclusionCounter(n=4)
    assert [counter.observe(True) for _ in range(4)] == [False] * 4
    assert counter.observe(True)  # the 5th consecutive occluded frame removes it
    counter = OcclusionCounter(n=2)
    counter.observe(True), counter.observe(True)
    assert not counter.observe(False) and counter.frames == 0  # seen again: the count restarts
    assert not OcclusionCounter(n=0).observe(False) and OcclusionCounter(n=0).observe(True)


def test_ties_keep_the_already_occluded_track_occluded() -> None:
    boxes = np.array([[0, 0, 10, 10], [0, 0, 10, 10]], float)
    mask, _ = occluded(boxes, c_r=np.array([0.5, 0.5]), t_o=0.4, prefer=np.array([0.0, 1.0]))
    assert mask.tolist() == [False, True]
    mask, _ = occluded(boxes, c_r=np.array([0.5, 0.5]), t_o=0.4, prefer=np.array([1.0, 0.0]))
    assert mask.tolist() == [True, False]
