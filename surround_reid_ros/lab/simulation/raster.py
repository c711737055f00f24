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

from surround_reid_ros.core.geometry import FisheyeCamera
from surround_reid_ros.lab.simulation.mesh import Mesh

SHIFT = 3  # fractional bits of the fill coordinates (sub-pixel edges)
SCALE = float(1 << SHIFT)
# Level of detail by an object's apparent radius in pixels: below these, decals are too small to
# show (a plate on a car 40 px long is about 3 px) and are not drawn.
SMALL_DECALS_PX = 20.0
ANY_DECALS_PX = 8.0
MIN_FACE_PX = 1.0  # faces whose projection is smaller than a pixel both ways are not drawn
CONVEX_PX = 40.0  # projections smaller than this are too little bent by the lens not to be convex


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
            self.radius = self.mesh.radius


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


class MeshBank:
    """Every mesh a rasteriser draws, stacked once, so that each frame gathers faces by index
    instead of concatenating the arrays of a few hundred meshes again."""

    def __init__(self) -> None:
        self._slot: dict[int, int] = {}
        self._meshes: list[Mesh] = []  # keeps the meshes alive while their id() is a key

    def register(self, meshes: list[Mesh]) -> None:
        new = [m for m in {id(m): m for m in meshes}.values() if id(m) not in self._slot]
        if not new:
            return
        for m in new:
            self._slot[id(m)] = len(self._meshes)
            self._meshes.append(m)
        ms = self._meshes
        self.count = np.array([m.faces for m in ms])
        self.start = np.concatenate([[0], np.cumsum(self.count)[:-1]])
        self.normal = np.concatenate([m.normal for m in ms])
        self.centre = np.concatenate([m.centre for m in ms])
        self.parent = np.concatenate([m.parent for m in ms])  # local to its mesh
        self.two_sided = np.concatenate([m.two_sided for m in ms])
        self.detail = np.concatenate([m.detail for m in ms])
        self.writes_id = np.concatenate([m.writes_id for m in ms])
        self.points = np.array([m.boundary.shape[1] for m in ms])
        self.boundary: dict[int, np.ndarray] = {}
        self.boundary_row = np.zeros(len(self.normal), np.int64)  # row of each face in its size's stack
        for size in np.unique(self.points):
            members = np.flatnonzero(self.points == size)
            self.boundary[int(size)] = np.concatenate([ms[i].boundary for i in members])
            rows = np.concatenate([[0], np.cumsum(self.count[members])[:-1]])
            for i, row in zip(members, rows, strict=True):
                self.boundary_row[self.start[i]:self.start[i] + self.count[i]] = row + np.arange(self.count[i])

    def slots(self, meshes: list[Mesh]) -> np.ndarray:
        self.register(meshes)
        return np.array([self._slot[id(m)] for m in meshes])


class FisheyeRasterizer:
    """Draws SceneObjects into one camera's image and id buffer."""

    def __init__(self, camera: FisheyeCamera, theta_clip: float = np.radians(150.0),
                 theta_visible: float | None = None, max_range: float = 120.0, antialias: bool = True) -> None:
        """``antialias=False`` fills with hard edges, for a caller that blurs the image as its lens does."""
        self.camera = camera
        self.line = cv2.LINE_AA if antialias else cv2.LINE_8
        self.bank = MeshBank()
        self.cos_clip = float(np.cos(theta_clip))
        self.theta_clip = theta_clip
        self.theta_visible = theta_visible if theta_visible is not None else theta_clip
        self.max_range = max_range
        self._r_t = camera.rotation.T  # vehicle -> camera
        self._t = camera.translation
        self._pixels_per_radian = float(camera.intrinsics.drho(np.array([0.0]))[0])

    def to_camera(self, obj: SceneObject) -> tuple[np.ndarray, np.ndarray]:
        rot = self._r_t @ obj.rotation
        trans = self._r_t @ (obj.translation - self._t)
        return rot, trans

    def draw(self, image: np.ndarray, ids: np.ndarray | None, objects: list[SceneObject],
             record: bool = False) -> list[DrawnObject]:
        """Draw objects (any order: they are sorted here); returns what was drawn of each vehicle if record.

        The per-face work (culling, sorting, transforming, projecting) is done for all objects
        at once; only the fills run face by face.
        """
        if not objects:
            return []
        rots = np.einsum("ij,ojk->oik", self._r_t, np.stack([o.rotation for o in objects]))
        trans = (np.stack([o.translation for o in objects]) - self._t) @ self._r_t.T
        radius = np.array([o.radius for o in objects])
        dist = np.linalg.norm(trans, axis=1)
        theta = np.arccos(np.clip(trans[:, 2] / np.maximum(dist, 1e-9), -1, 1))
        reach = np.arcsin(np.clip(radius / np.maximum(dist, 1e-9), 0, 1))
        keep = (dist - radius <= self.max_range) & ((dist <= radius) | (theta - reach <= self.theta_visible))
        kept = np.flatnonzero(keep)
        if len(kept) == 0:
            return []
        apparent = self._pixels_per_radian * radius[kept] / np.maximum(dist[kept], 1e-3)
        max_detail = np.where(apparent >= SMALL_DECALS_PX, 2, np.where(apparent >= ANY_DECALS_PX, 1, 0))
        bank = self.bank
        slots = bank.slots([objects[i].mesh for i in kept])
        counts = bank.count[slots]
        offsets = np.concatenate([[0], np.cumsum(counts)[:-1]])
        owner = np.repeat(np.arange(len(kept)), counts)  # index into kept, per face
        local = np.arange(len(owner)) - offsets[owner]
        gidx = bank.start[slots][owner] + local  # the faces in the bank
        rot_f, trans_f = rots[kept][owner], trans[kept][owner]
        normal = np.einsum("fij,fj->fi", rot_f, bank.normal[gidx])
        centre = np.einsum("fij,fj->fi", rot_f, bank.centre[gidx]) + trans_f
        local_parent = bank.parent[gidx]
        parent = np.where(local_parent >= 0, local_parent + offsets[owner], -1)
        has_parent = parent >= 0
        visible = (np.einsum("ij,ij->i", normal, centre) < 0) | bank.two_sided[gidx]
        visible &= bank.detail[gidx] <= max_detail[owner]
        visible[has_parent] &= visible[parent[has_parent]]
        anchor = np.where(has_parent, parent, np.arange(len(parent)))
        depth = np.linalg.norm(centre[anchor], axis=1)
        faces = np.flatnonzero(visible)
        # objects far to near; inside an object faces far to near, decals right after their face
        order = faces[np.lexsort((has_parent[faces], -depth[faces], -dist[kept][owner[faces]]))]
        # transform and project the boundaries, one batch per boundary length
        points = bank.points[slots][owner]
        polys: dict[int, np.ndarray] = {}
        clipped_src: dict[int, np.ndarray] = {}
        for n_pts in np.unique(points[order]):
            group = order[points[order] == n_pts]
            boundary = bank.boundary[int(n_pts)][bank.boundary_row[gidx[group]]]
            pts = np.matmul(boundary, rot_f[group].transpose(0, 2, 1)) + trans_f[group][:, None, :]
            uv, th = self._project_theta(pts)
            inside = th <= self.theta_clip
            seen = (th <= self.theta_visible).any(axis=1)
            lo, hi = uv.min(axis=1), uv.max(axis=1)
            extent = hi - lo
            wanted = seen & (hi[:, 0] >= 0) & (hi[:, 1] >= 0) & (lo[:, 0] < self.camera.width) & (
                lo[:, 1] < self.camera.height) & ((extent[:, 0] >= MIN_FACE_PX) | (extent[:, 1] >= MIN_FACE_PX))
            full = inside.all(axis=1)
            fixed = np.round(uv * SCALE).astype(np.int32)
            small = extent.max(axis=1) < CONVEX_PX
            for k in np.flatnonzero(wanted & full):
                polys[int(group[k])] = (fixed[k], bool(small[k]))
            for k in np.flatnonzero(wanted & ~full & inside.any(axis=1)):
                clipped_src[int(group[k])] = pts[k]
        return self._fill_all(image, ids, [objects[i] for i in kept], owner, local, order, polys, clipped_src,
                              dist[kept], record, bank.writes_id[gidx], has_parent)

    def _fill_all(self, image, ids, objs: list[SceneObject], owner, local, order, polys, clipped_src, dist,
                  record: bool, writes_id: np.ndarray, is_decal: np.ndarray) -> list[DrawnObject]:
        """Fill faces in order. An object's base faces are filled one by one; its decals (which lie
        inside its base faces and do not overlap each other) after them, one call per colour."""
        results: dict[int, DrawnObject] = {}
        vehicle_drawn = False
        colours = [o.colours.tolist() for o in objs]
        writes = writes_id.tolist()
        decal = is_decal.tolist()
        owners = owner.tolist()
        locals_ = local.tolist()
        groups: dict[tuple, list[np.ndarray]] = {}
        id_decals: list[np.ndarray] = []  # wheels: decals that reach outside their face
        current = -1

        def flush() -> None:
            for colour, group in groups.items():
                cv2.fillPoly(image, group, colour, self.line, SHIFT)
            if id_decals and ids is not None:
                cv2.fillPoly(ids, id_decals, int(objs[current].object_id), cv2.LINE_8, SHIFT)
            groups.clear()
            id_decals.clear()

        for f in order.tolist():
            entry = polys.get(f)
            if entry is None:
                src = clipped_src.get(f)
                if src is None:
                    continue
                clipped = _clip_cone(src, self.cos_clip)
                if len(clipped) < 3:
                    continue
                entry = (np.round(self._project_theta(clipped)[0] * SCALE).astype(np.int32), False)
            poly, convex = entry
            o = owners[f]
            if o != current:
                flush()
                current = o
            oid = objs[o].object_id
            colour = colours[o][locals_[f]]
            if record and oid > 0 and writes[f]:  # the silhouette: base faces and wheels
                result = results.get(o)
                if result is None:
                    result = results[o] = DrawnObject(oid, distance=float(dist[o]))
                result.polygons.append(poly)
            if decal[f]:
                groups.setdefault(tuple(colour), []).append(poly)
                if writes[f] and (oid > 0 or vehicle_drawn):
                    id_decals.append(poly)
                continue
            if convex:
                cv2.fillConvexPoly(image, poly, colour, self.line, SHIFT)
            else:
                cv2.fillPoly(image, [poly], colour, self.line, SHIFT)
            # static scenery only needs to write (zeros) over vehicles already drawn behind it
            if ids is not None and writes[f] and (oid > 0 or vehicle_drawn):
                if convex:
                    cv2.fillConvexPoly(ids, poly, oid, cv2.LINE_8, SHIFT)
                else:
                    cv2.fillPoly(ids, [poly], oid, cv2.LINE_8, SHIFT)
                vehicle_drawn |= oid > 0
        flush()
        for result in results.values():
            allpts = np.concatenate(result.polygons) / SCALE if result.polygons else np.zeros((1, 2))
            lo, hi = allpts.min(axis=0), allpts.max(axis=0)
            result.bbox = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
        return [r for r in results.values() if r.polygons]

    def _project_theta(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        chi = np.hypot(pts[..., 0], pts[..., 1])
        theta = np.arctan2(chi, pts[..., 2])
        intr = self.camera.intrinsics
        rho = intr.rho(theta)
        scale = rho / np.maximum(chi, 1e-12)
        uv = np.stack([intr.cx + scale * pts[..., 0], intr.cy + scale * pts[..., 1] * intr.aspect], axis=-1)
        return uv, theta
