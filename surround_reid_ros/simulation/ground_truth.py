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

from surround_reid_ros.geometry import FisheyeCamera
from surround_reid_ros.simulation.raster import SHIFT, DrawnObject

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
        out = []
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
            box = (float(x0 + bx), float(y0 + by), float(x0 + bx + bw), float(y0 + by + bh))
            unoccluded = self._unoccluded_in_image(d, x0, y0, x1, y1)
            total = self._full_projection_area(d)
            visible_fraction = float(np.clip(visible / max(unoccluded, 1), 0.0, 1.0))
            truncation = float(np.clip(1.0 - unoccluded / max(total, 1.0), 0.0, 1.0))
            appearance, rot, trans = vehicles[d.object_id]
            front, rear = self._wheels(ids, d.object_id, appearance, rot, trans)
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

    def _full_projection_area(self, d: DrawnObject) -> float:
        """Pixels the object's projection covers, inside and outside the image (on a scaled canvas)."""
        bw, bh = d.bbox[2] - d.bbox[0], d.bbox[3] - d.bbox[1]
        scale = min(1.0, self.config.truncation_canvas / max(bw, bh, 1.0))
        canvas = np.zeros((int(np.ceil(bh * scale)) + 3, int(np.ceil(bw * scale)) + 3), np.uint8)
        offset = np.array([d.bbox[0], d.bbox[1]]) * (1 << SHIFT)
        polys = [np.round((p - offset) * scale).astype(np.int32) + (1 << SHIFT) for p in d.polygons]
        for poly in polys:  # one call per face: fillPoly's even-odd rule would cut overlaps out
            cv2.fillPoly(canvas, [poly], 1, cv2.LINE_8, SHIFT)
        return cv2.countNonZero(canvas) / (scale * scale)

    def _wheels(self, ids, object_id, appearance, rot, trans) -> tuple[WheelPoint, WheelPoint]:
        contacts = appearance.wheel_contacts()  # [left/right][front/rear]
        cam = self.camera
        # the side facing the camera: its outward normal points towards the camera centre
        centre_cam = cam.vehicle_to_camera(trans[None])[0]
        side_normals = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]) @ rot.T @ cam.rotation
        side = int(np.argmin(side_normals @ centre_cam))
        points = contacts[side] @ rot.T + trans
        uv, in_lens = cam.project(points)
        theta = np.arctan2(np.hypot(*cam.vehicle_to_camera(points)[:, :2].T), cam.vehicle_to_camera(points)[:, 2])
        wheels = []
        h, w = ids.shape
        for (u, v), ok, th in zip(uv, in_lens, theta, strict=True):
            if not ok or th > self.theta_circle:
                wheels.append(WheelPoint(float(u), float(v), VIS_OUTSIDE))
                continue
            ui, vi = round(u), round(v)
            patch = ids[max(0, vi - 5):min(h, vi + 1), max(0, ui - 2):min(w, ui + 3)]
            vis = VIS_VISIBLE if (patch == object_id).any() else VIS_OCCLUDED
            wheels.append(WheelPoint(float(u), float(v), vis))
        return wheels[0], wheels[1]
