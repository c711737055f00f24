"""How close the camera trackers' wheel-ground points are to the true ones (`surround-reid eval
--wheels`).

The fusion's spatial constraint and track-to-track merge stand on these points (docs/design/fusion.md
measures how much: exact points would lift the train sequences from 0.90 to
0.94), so their accuracy is worth a number of its own. Each tracklet is paired with the
ground-truth vehicle it overlaps, frame by frame as the scorer pairs them (``match_frame``, IoU at
least ``iou_threshold``); each wheel that
both report in the image (visible or occluded) gives one error, in pixels, in box heights of the
vehicle's true box, and as the d^2 the fusion's pixel noise model gives it (sigma =
``pixel_sigma_px`` + ``pixel_sigma_rel`` x the tracklet's box height per coordinate; 2 dof, so
9.21 is the 99 % gate). Grouped by camera and by what the ground truth says of the wheel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from surround_reid_ros.core.fusion.spatial import SpatialParams
from surround_reid_ros.core.text import format_table
from surround_reid_ros.lab.evaluation.from_bags import BagOutputs
from surround_reid_ros.lab.evaluation.matching import match_frame

VIS_OCCLUDED, VIS_VISIBLE = 2, 3  # surround_reid_msgs/WheelKeypoint
GATE_CHI2 = 9.21
VISIBILITY_NAMES = {VIS_VISIBLE: "visible", VIS_OCCLUDED: "occluded"}


@dataclass
class WheelErrors:
    pixels: np.ndarray  # error of each compared wheel point, px
    box_heights: np.ndarray  # the same in heights of the vehicle's true box
    d2: np.ndarray  # under the fusion's pixel noise model

    def summary(self) -> dict[str, float]:
        if not len(self.pixels):
            return {"points": 0}
        return {"points": len(self.pixels), "median_px": float(np.median(self.pixels)),
                "p90_px": float(np.percentile(self.pixels, 90)), "median_box": float(np.median(self.box_heights)),
                "p90_box": float(np.percentile(self.box_heights, 90)),
                "beyond_gate": float(np.mean(self.d2 > GATE_CHI2))}


def wheel_errors(outputs: BagOutputs, iou_threshold: float = 0.5,
                 spatial: SpatialParams | None = None) -> dict[tuple[str, str], WheelErrors]:
    """(camera, "visible" | "occluded") -> the errors of the tracklets' wheel points there."""
    sp = spatial or SpatialParams()
    found: dict[tuple[str, str], list[tuple[float, float, float]]] = {}
    for key, (gt_ids, gt_boxes) in outputs.ground_truth.items():
        pred_ids, pred_boxes = outputs.local.get(key, ([], []))
        gt_wheels, pred_wheels = outputs.ground_truth_wheels.get(key, []), outputs.local_wheels.get(key, [])
        if not gt_boxes or not pred_boxes or len(gt_wheels) != len(gt_boxes) or len(pred_wheels) != len(pred_boxes):
            continue
        g, p = np.array(gt_boxes, float), np.array(pred_boxes, float)
        match = match_frame(np.array(gt_ids), g, np.array(pred_ids), p, {}, iou_threshold)  # the scorer's pairing
        for i, j in zip(match.gt_index, match.pred_index, strict=True):
            true_h, pred_h = max(g[i, 3] - g[i, 1], 1.0), max(p[j, 3] - p[j, 1], 0.0)
            sigma = sp.pixel_sigma_px + sp.pixel_sigma_rel * pred_h
            for truth, seen in zip(gt_wheels[i], pred_wheels[j], strict=True):
                if int(truth[2]) not in VISIBILITY_NAMES or int(seen[2]) not in VISIBILITY_NAMES:
                    continue
                err = float(np.hypot(*(seen[:2] - truth[:2])))
                if not np.isfinite(err):
                    continue
                found.setdefault((key[0], VISIBILITY_NAMES[int(truth[2])]), []).append(
                    (err, err / true_h, (err / sigma) ** 2))
    return {k: WheelErrors(*(np.array(col) for col in zip(*rows, strict=True))) for k, rows in sorted(found.items())}


def format_wheel_table(errors: dict[tuple[str, str], WheelErrors]) -> str:
    rows = []
    for (camera, visibility), e in errors.items():
        s = e.summary()
        rows.append([camera, visibility, str(s["points"]), f"{s['median_px']:.1f}", f"{s['p90_px']:.1f}",
                     f"{s['median_box']:.3f}", f"{s['p90_box']:.3f}", f"{100 * s['beyond_gate']:.1f}"])
    head = ["camera", "true wheel", "points", "median px", "p90 px", "median (box h)", "p90 (box h)",
            "% beyond gate"]
    return format_table(head, rows, title="tracklets' wheel points against the ground truth")
