"""Polygon meshes: every surface is a flat polygon with a material, drawn back to front.

Faces are quads (4 corners) or octagons (8, for wheels); each is stored with its
boundary already subdivided into ``POINTS`` points, because straight edges turn
into curves through a fisheye lens and the rasteriser fills the projected
boundary. Decals (windows, lights, plates, stripes, wheels) name the face they lie
on so that they are drawn right after it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

POINTS = 24  # boundary points per face after subdivision


class Material(IntEnum):
    PAINT = 0
    GLASS = 1
    TYRE = 2
    RIM = 3
    LIGHT_FRONT = 4
    LIGHT_REAR = 5
    PLATE = 6
    TRIM = 7  # bumpers, grille, mirrors: dark plastic
    WALL = 8
    ROOF = 9
    PAVEMENT = 10
    KERB = 11
    MARKING = 12
    SHADOW = 13
    FOLIAGE = 14
    POLE = 15


def subdivide(corners: np.ndarray, points: int = POINTS) -> np.ndarray:
    """(K, 3) polygon corners -> (points, 3) boundary, each edge split evenly."""
    k = len(corners)
    per_edge = points // k
    if per_edge * k != points:
        raise ValueError(f"{k} corners do not divide {points} boundary points")
    t = np.arange(per_edge)[:, None] / per_edge
    starts, ends = corners, np.roll(corners, -1, axis=0)
    return (starts[:, None, :] * (1 - t) + ends[:, None, :] * t).reshape(points, 3)


def polygon_normal(corners: np.ndarray) -> np.ndarray:
    """Unit normal by Newell's method (counter-clockwise seen from outside -> outward)."""
    nxt = np.roll(corners, -1, axis=0)
    n = np.array([
        np.sum((corners[:, 1] - nxt[:, 1]) * (corners[:, 2] + nxt[:, 2])),
        np.sum((corners[:, 2] - nxt[:, 2]) * (corners[:, 0] + nxt[:, 0])),
        np.sum((corners[:, 0] - nxt[:, 0]) * (corners[:, 1] + nxt[:, 1])),
    ])
    return n / max(np.linalg.norm(n), 1e-12)


@dataclass
class MeshBuilder:
    """Collects faces; ``build()`` freezes them into arrays."""

    boundaries: list[np.ndarray] = field(default_factory=list)
    normals: list[np.ndarray] = field(default_factory=list)
    centres: list[np.ndarray] = field(default_factory=list)
    colours: list[tuple[float, float, float]] = field(default_factory=list)
    materials: list[int] = field(default_factory=list)
    parents: list[int] = field(default_factory=list)
    two_sided: list[bool] = field(default_factory=list)

    def face(self, corners, colour, material: Material, parent: int = -1, two_sided: bool = False,
             points: int = POINTS, outward=None) -> int:
        """Add a face; its winding is turned to face ``outward`` (default: the parent's normal)."""
        c = np.asarray(corners, float)
        normal = polygon_normal(c)
        if outward is None and parent >= 0:
            outward = self.normals[parent]
        if outward is not None and np.dot(normal, outward) < 0:
            c, normal = c[::-1].copy(), -normal
        self.boundaries.append(subdivide(c, points))
        self.normals.append(normal)
        self.centres.append(c.mean(axis=0))
        self.colours.append(tuple(float(v) for v in colour))
        self.materials.append(int(material))
        self.parents.append(parent)
        self.two_sided.append(two_sided)
        return len(self.materials) - 1

    def box(self, x0, x1, y0, y1, z0, z1, colour, material: Material, bottom: bool = False) -> dict[str, int]:
        """Axis-aligned box; returns the face index of each side."""
        faces = {
            "front": self.face([[x1, y0, z0], [x1, y1, z0], [x1, y1, z1], [x1, y0, z1]], colour, material),
            "rear": self.face([[x0, y1, z0], [x0, y0, z0], [x0, y0, z1], [x0, y1, z1]], colour, material),
            "left": self.face([[x0, y1, z0], [x0, y1, z1], [x1, y1, z1], [x1, y1, z0]], colour, material),
            "right": self.face([[x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1]], colour, material),
            "top": self.face([[x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], colour, material),
        }
        if bottom:
            faces["bottom"] = self.face([[x0, y0, z0], [x0, y1, z0], [x1, y1, z0], [x1, y0, z0]], colour, material)
        return faces

    def build(self) -> Mesh:
        return Mesh(
            boundary=np.stack(self.boundaries),
            normal=np.stack(self.normals),
            centre=np.stack(self.centres),
            colour=np.array(self.colours, float),
            material=np.array(self.materials, np.int32),
            parent=np.array(self.parents, np.int32),
            two_sided=np.array(self.two_sided, bool),
        )


@dataclass(frozen=True)
class Mesh:
    """Faces of one object in its own frame (x forward, y left, z up, metres)."""

    boundary: np.ndarray  # (F, POINTS, 3)
    normal: np.ndarray  # (F, 3)
    centre: np.ndarray  # (F, 3)
    colour: np.ndarray  # (F, 3) BGR in [0, 1] before lighting
    material: np.ndarray  # (F,)
    parent: np.ndarray  # (F,) face a decal lies on, -1 for base faces
    two_sided: np.ndarray  # (F,) drawn from both sides (thin things: mirrors, signs)

    writes_id: np.ndarray = field(init=False)  # (F,) base faces and wheels; other decals lie inside their face
    detail: np.ndarray = field(init=False)  # (F,) 0 base face, 1 large decal (glass, tyre), 2 small decal
    radius: float = field(init=False)  # bounding-sphere radius around the mesh origin

    def __post_init__(self) -> None:
        object.__setattr__(self, "writes_id", (self.parent < 0) | (self.material == Material.TYRE))
        large = (self.material == Material.GLASS) | (self.material == Material.TYRE)
        object.__setattr__(self, "detail", np.where(self.parent < 0, 0, np.where(large, 1, 2)).astype(np.int8))
        object.__setattr__(self, "radius", float(np.linalg.norm(self.boundary.reshape(-1, 3), axis=1).max()))

    @property
    def faces(self) -> int:
        return len(self.material)
