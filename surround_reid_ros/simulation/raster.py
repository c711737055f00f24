"""Fill projected polygons through a fisheye lens, with a per-pixel object-id buffer.

Each face's subdivided boundary is taken to the camera frame, clipped to the cone
the lens can image (theta <= theta_clip), projected through the ray-based fisheye
model and filled (anti-aliased colour, exact ids). Objects are drawn far to near,
faces of one object far to near with decals right after the face they lie on;
back faces are culled. The id buffer is the only source of visibility for the
ground truth, so what the image shows and what the labels say cannot disagree.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from surround_reid_ros.geometry import FisheyeCamera
from surround_reid_ros.simulation.mesh import Mesh

SHIFT = 3  # fractional bits of the fill coordinates (sub-pixel edges)
SCALE = float(1 << SHIFT)


@dataclass
class SceneObject:
    """One mesh placed in the ego vehicle frame for one frame."""

    object_id: int  # written to the id buffer; 0 for static scenery
    mesh: Mesh
    rotation: np.ndarray  # (3, 3) object -> ego vehicle
    translation: np.ndarray  # (3,) object origin in the ego vehicle frame
    colours: np.ndarray  # (F, 3) uint8 BGR, already lit
    radius: float = 0.0  # bounding-sphere radius around the origin (0: computed)

    def __post_init__(self) -> None:
        if self.radius <= 0:
            lo, hi = self.mesh.bounds()
            self.radius = float(np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi))))


@dataclass
class DrawnObject:
    """What was drawn of one object: its filled polygons, for the ground truth."""

    object_id: int
    polygons: list[np.ndarray] = field(default_factory=list)  # int32 (P, 2) fill coordinates << SHIFT
    bbox: tuple[float, float, float, float] = (np.inf, np.inf, -np.inf, -np.inf)  # unclipped projection
    distance: float = 0.0


def _clip_cone(points: np.ndarray, cos_clip: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a closed 3D polyline to theta <= theta_clip."""
    f = points[:, 2] - cos_clip * np.linalg.norm(points, axis=1)
    out = []
    n = len(points)
    for i in range(n):
        j = (i + 1) % n
        a, b, fa, fb = points[i], points[j], f[i], f[j]
        if fa >= 0:
            out.append(a)
        if (fa >= 0) != (fb >= 0):
            t = fa / (fa - fb)
            out.append(a + t * (b - a))
    return np.array(out) if out else np.empty((0, 3))


class FisheyeRasterizer:
    """Draws SceneObjects into one camera's image and id buffer."""

    def __init__(self, camera: FisheyeCamera, theta_clip: float = np.radians(150.0),
                 theta_visible: float | None = None, max_range: float = 120.0) -> None:
        self.camera = camera
        self.cos_clip = float(np.cos(theta_clip))
        self.theta_clip = theta_clip
        self.theta_visible = theta_visible if theta_visible is not None else theta_clip
        self.max_range = max_range
        self._r_t = camera.rotation.T  # vehicle -> camera
        self._t = camera.translation

    def to_camera(self, obj: SceneObject) -> tuple[np.ndarray, np.ndarray]:
        rot = self._r_t @ obj.rotation
        trans = self._r_t @ (obj.translation - self._t)
        return rot, trans

    def draw(self, image: np.ndarray, ids: np.ndarray | None, objects: list[SceneObject],
             record: bool = False) -> list[DrawnObject]:
        """Draw objects (any order: they are sorted here); returns what was drawn of each if record."""
        placed = []
        for obj in objects:
            rot, trans = self.to_camera(obj)
            dist = float(np.linalg.norm(trans))
            if dist - obj.radius > self.max_range:
                continue
            # the bounding sphere must reach into the cone the lens sees
            if dist > obj.radius:
                theta = np.arccos(np.clip(trans[2] / dist, -1, 1))
                if theta - np.arcsin(min(1.0, obj.radius / dist)) > self.theta_visible:
                    continue
            faces = self._visible_faces(obj.mesh, rot, trans)
            if len(faces):
                placed.append((dist, obj, rot, trans, faces))
        placed.sort(key=lambda item: -item[0])
        # project every face of every object in one go per boundary size
        groups: dict[int, list[int]] = {}
        for i, item in enumerate(placed):
            groups.setdefault(item[1].mesh.boundary.shape[1], []).append(i)
        projected: list[tuple[np.ndarray, np.ndarray, np.ndarray] | None] = [None] * len(placed)
        for indices in groups.values():
            pts = np.concatenate([placed[i][1].mesh.boundary[placed[i][4]] @ placed[i][2].T + placed[i][3]
                                  for i in indices])
            uv, theta = self._project_theta(pts)
            inside = theta <= self.theta_clip
            seen = (theta <= self.theta_visible).any(axis=1)
            lo, hi = uv.min(axis=1), uv.max(axis=1)
            on_image = (hi[:, 0] >= 0) & (hi[:, 1] >= 0) & (lo[:, 0] < self.camera.width) & (
                lo[:, 1] < self.camera.height)
            start = 0
            for i in indices:
                n = len(placed[i][4])
                sl = slice(start, start + n)
                projected[i] = (pts[sl], uv[sl], inside[sl], seen[sl] & on_image[sl])
                start += n
        drawn: list[DrawnObject] = []
        for (dist, obj, _rot, _trans, faces), proj in zip(placed, projected, strict=True):
            result = self._fill(image, ids, obj, faces, *proj, record and obj.object_id > 0)
            if result is not None:
                result.distance = dist
                drawn.append(result)
        return drawn

    def _project_theta(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        chi = np.hypot(pts[..., 0], pts[..., 1])
        theta = np.arctan2(chi, pts[..., 2])
        intr = self.camera.intrinsics
        rho = intr.rho(theta)
        scale = rho / np.maximum(chi, 1e-12)
        uv = np.stack([intr.cx + scale * pts[..., 0], intr.cy + scale * pts[..., 1] * intr.aspect], axis=-1)
        return uv, theta

    @staticmethod
    def _visible_faces(mesh: Mesh, rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
        """Front-facing faces (decals only with their face), far to near, decals after their face."""
        normals = mesh.normal @ rot.T
        centres = mesh.centre @ rot.T + trans
        visible = (np.einsum("ij,ij->i", normals, centres) < 0) | mesh.two_sided
        parent = mesh.parent
        has_parent = parent >= 0
        visible[has_parent] &= visible[parent[has_parent]]
        faces = np.flatnonzero(visible)
        if len(faces) == 0:
            return faces
        anchor = np.where(has_parent, parent, np.arange(mesh.faces))
        depth = np.linalg.norm(centres[anchor[faces]], axis=1)
        return faces[np.lexsort((has_parent[faces], -depth))]

    def _fill(self, image, ids, obj: SceneObject, faces, pts, uv, inside, wanted,
              record: bool) -> DrawnObject | None:
        mesh = obj.mesh
        full = inside.all(axis=1)
        polys = np.round(uv * SCALE).astype(np.int32)
        colours = obj.colours[faces].tolist()
        writes_id = mesh.writes_id[faces].tolist() if ids is not None else None
        result = DrawnObject(obj.object_id) if record else None
        oid = int(obj.object_id)
        for k in np.flatnonzero(wanted).tolist():
            if full[k]:
                poly = polys[k]
            else:
                clipped = _clip_cone(pts[k], self.cos_clip)
                if len(clipped) < 3:
                    continue
                poly = np.round(self._project_theta(clipped)[0] * SCALE).astype(np.int32)
            cv2.fillPoly(image, [poly], colours[k], cv2.LINE_AA, SHIFT)
            if writes_id is not None and writes_id[k]:
                cv2.fillPoly(ids, [poly], oid, cv2.LINE_8, SHIFT)
            if result is not None:
                result.polygons.append(poly)
        if result is not None:
            if not result.polygons:
                return None
            allpts = np.concatenate(result.polygons) / SCALE
            lo, hi = allpts.min(axis=0), allpts.max(axis=0)
            result.bbox = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
        return result
