"""Ground truth of one camera image, read from the renderer's id buffer.

For each vehicle the renderer drew: the box around its visible pixels, the share
of its unoccluded in-image pixels that are visible, the share of its full
projection that falls outside the image (or outside the lens' image circle), and
the wheel-ground contact points of the side that faces the camera with their
visibility. Nothing is guessed from geometry that the id buffer can say.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from surround_reid_ros.core.geometry import FisheyeCamera
from surround_reid_ros.lab.simulation.raster import SHIFT, DrawnObject

VIS_UNKNOWN, VIS_OUTSIDE, VIS_OCCLUDED, VIS_VISIBLE = 0, 1, 2, 3


@dataclass(frozen=True)
class WheelPoint:
    u: float
    v: float
    visibility: int


@dataclass(frozen=True)
class ObjectTruth:
    object_id: int
    body_type: int
    box: tuple[float, float, float, float]  # visible pixels, x_min, y_min, x_max, y_max (inclusive edges)
    visible_pixels: int
    visible_fraction: float
    truncation: float
    front_wheel: WheelPoint
    rear_wheel: WheelPoint
    ground_xy: tuple[float, float]  # footprint centre, ego frame
    yaw: float  # heading relative to the ego


@dataclass
class TruthConfig:
    min_visible_pixels: int = 60
    min_box_side: float = 6.0
    truncation_canvas: int = 256  # longest side of the canvas a full projection is counted on


class TruthExtractor:
    def __init__(self, camera: FisheyeCamera, outside: np.ndarray, config: TruthConfig | None = None,
                 theta_circle: float = np.radians(96.0)) -> None:
        self.camera = camera
        self.inside_lens = (~outside).astype(np.uint8)
        self.config = config or TruthConfig()
        self.theta_circle = theta_circle
        self._scratch = np.zeros((camera.height, camera.width), np.uint8)

    def extract(self, ids: np.ndarray, drawn: list[DrawnObject], vehicles: dict[int, tuple]) -> list[ObjectTruth]:
        """``vehicles``: object id -> (appearance, rotation, translation) in the ego frame."""
        h, w = ids.shape
        kept = []
        for d in drawn:
            if d.object_id not in vehicles:
                continue
            x0, y0 = max(0, int(np.floor(d.bbox[0]))), max(0, int(np.floor(d.bbox[1])))
            x1, y1 = min(w - 1, int(np.ceil(d.bbox[2]))), min(h - 1, int(np.ceil(d.bbox[3])))
            if x1 < x0 or y1 < y0:
                continue
            mask = (ids[y0:y1 + 1, x0:x1 + 1] == d.object_id).view(np.uint8)
            visible = cv2.countNonZero(mask)
            if visible < self.config.min_visible_pixels:
                continue
            bx, by, bw, bh = cv2.boundingRect(mask)
            if min(bw, bh) < self.config.min_box_side:
                continue
            kept.append((d, (x0, y0, x1, y1), visible, (float(x0 + bx), float(y0 + by), float(x0 + bx + bw),
                                                         float(y0 + by + bh))))
        if not kept:
            return []
        wheels = self._wheels(ids, [(d.object_id, *vehicles[d.object_id]) for d, *_ in kept])
        out = []
        for (d, (x0, y0, x1, y1), visible, box), (front, rear) in zip(kept, wheels, strict=True):
            total, inside = self._projection_area(d)
            unoccluded = inside if inside is not None else self._unoccluded_in_image(d, x0, y0, x1, y1)
            visible_fraction = float(np.clip(visible / max(unoccluded, 1), 0.0, 1.0))
            truncation = float(np.clip(1.0 - unoccluded / max(total, 1.0), 0.0, 1.0))
            appearance, rot, trans = vehicles[d.object_id]
            yaw = float(np.arctan2(rot[1, 0], rot[0, 0]))
            out.append(ObjectTruth(d.object_id, int(appearance.model.body), box, int(visible), visible_fraction,
                                   truncation, front, rear, (float(trans[0]), float(trans[1])), yaw))
        return out

    def _unoccluded_in_image(self, d: DrawnObject, x0: int, y0: int, x1: int, y1: int) -> int:
        region = self._scratch[y0:y1 + 1, x0:x1 + 1]
        for poly in d.polygons:
            cv2.fillPoly(self._scratch, [poly], 1, cv2.LINE_8, SHIFT)
        region &= self.inside_lens[y0:y1 + 1, x0:x1 + 1]
        count = cv2.countNonZero(region)
        region[:] = 0
        return count

    def _projection_area(self, d: DrawnObject) -> tuple[float, float | None]:
        """(pixels the whole projection covers, pixels of it inside the image and lens circle, or None
        when that needs the full-resolution count because the projection reaches the image border)."""
        bw, bh = d.bbox[2] - d.bbox[0], d.bbox[3] - d.bbox[1]
        scale = min(1.0, self.config.truncation_canvas / max(bw, bh, 1.0))
        canvas = np.zeros((int(np.ceil(bh * scale)) + 3, int(np.ceil(bw * scale)) + 3), np.uint8)
        offset = np.array([d.bbox[0], d.bbox[1]]) * (1 << SHIFT)
        for poly in d.polygons:  # one call per face: fillPoly's even-odd rule would cut overlaps out
            cv2.fillPoly(canvas, [np.round((poly - offset) * scale).astype(np.int32) + (1 << SHIFT)], 1,
                         cv2.LINE_8, SHIFT)
        total = cv2.countNonZero(canvas) / (scale * scale)
        x0, y0, x1, y1 = (int(np.floor(d.bbox[0])), int(np.floor(d.bbox[1])), int(np.ceil(d.bbox[2])),
                          int(np.ceil(d.bbox[3])))
        h, w = self.inside_lens.shape
        fully_inside = (scale == 1.0 and x0 >= 0 and y0 >= 0 and x1 < w and y1 < h
                        and self.inside_lens[y0:y1 + 1, x0:x1 + 1].all())
        return total, (total if fully_inside else None)

    def _wheels(self, ids, vehicles: list[tuple]) -> list[tuple[WheelPoint, WheelPoint]]:
        """Contact points of the camera-facing side of each (id, appearance, rotation, translation)."""
        cam = self.camera
        points = []
        for _oid, appearance, rot, trans in vehicles:
            contacts = appearance.wheel_contacts()  # [left/right][front/rear]
            centre_cam = cam.vehicle_to_camera(trans[None])[0]
            side_normals = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]) @ rot.T @ cam.rotation
            side = int(np.argmin(side_normals @ centre_cam))  # the side whose normal points at the camera
            points.append(contacts[side] @ rot.T + trans)
        pts = np.concatenate(points)
        pts_cam = cam.vehicle_to_camera(pts)
        uv, in_lens = cam.project_camera(pts_cam)
        ok = in_lens & cam.in_image(uv)
        theta = np.arctan2(np.hypot(pts_cam[:, 0], pts_cam[:, 1]), pts_cam[:, 2])
        h, w = ids.shape
        out = []
        for i, (oid, *_rest) in enumerate(vehicles):
            pair = []
            for j in (2 * i, 2 * i + 1):
                u, v = float(uv[j, 0]), float(uv[j, 1])
                if not ok[j] or theta[j] > self.theta_circle:
                    pair.append(WheelPoint(u, v, VIS_OUTSIDE))
                    continue
                ui, vi = round(u), round(v)
                patch = ids[max(0, vi - 5):min(h, vi + 1), max(0, ui - 2):min(w, ui + 3)]
                pair.append(WheelPoint(u, v, VIS_VISIBLE if (patch == oid).any() else VIS_OCCLUDED))
            out.append((pair[0], pair[1]))
        return out
