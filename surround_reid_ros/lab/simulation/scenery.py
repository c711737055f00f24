"""Static scenery: road markings, kerbs and sidewalks, buildings, trees, poles, shadows.

Everything is built in the world frame (x along the road, y to the left of the
ego's direction of travel, z up) and cut into tiles along x so that the renderer
can cull what a camera cannot see.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from surround_reid_ros.lab.simulation.mesh import POINTS, Material, Mesh, MeshBuilder

GROUND_POINTS = 64  # boundary points of ground faces: long edges curve strongly near the lens
LANE = 3.5
SIDEWALK_HEIGHT = 0.12
WHITE = (0.86, 0.86, 0.84)
YELLOW = (0.15, 0.75, 0.90)


@dataclass(frozen=True)
class StaticPiece:
    mesh: Mesh
    origin: np.ndarray  # world position of the mesh frame (meshes here are built around their centre)
    shadow_caster: bool = False
    footprint: np.ndarray | None = None  # (4, 2) world xy, for building shadows
    height: float = 0.0


@dataclass(frozen=True)
class RoadLayout:
    """A straight street: ego-direction lanes below y = 0, oncoming lanes above."""

    same_lanes: int = 2
    opposite_lanes: int = 1
    parking_left: bool = False
    parking_right: bool = False
    sidewalk: float = 3.0
    x_min: float = -80.0
    x_max: float = 260.0
    crossing_x: float | None = None  # a crossing street at this x (intersection)
    parking_lot: bool = False

    def lane_y(self, lane: int) -> float:
        """Centre of lane ``lane``: 0, 1, ... ego-direction lanes from the centre line outwards
        (negative y); -1, -2, ... oncoming lanes (positive y)."""
        if lane >= 0:
            return -(lane + 0.5) * LANE
        return (-lane - 0.5) * LANE

    @property
    def right_edge(self) -> float:
        return -(self.same_lanes + (1 if self.parking_right else 0)) * LANE

    @property
    def left_edge(self) -> float:
        return (self.opposite_lanes + (1 if self.parking_left else 0)) * LANE


def _ground_quad(b: MeshBuilder, x0, x1, y0, y1, z, colour, material, centre, points: int = GROUND_POINTS) -> None:
    cx, cy = centre
    b.face([[x0 - cx, y0 - cy, z], [x1 - cx, y0 - cy, z], [x1 - cx, y1 - cy, z], [x0 - cx, y1 - cy, z]], colour,
           material, points=points, outward=(0, 0, 1))


class _Small(MeshBuilder):
    """Short ground faces (dashes, patches, bay lines) need fewer boundary points than long ones."""

    def face(self, corners, colour, material, parent=-1, two_sided=False, points=POINTS, outward=None) -> int:
        return super().face(corners, colour, material, parent, two_sided, POINTS, outward)


def ground_tiles(layout: RoadLayout, rng: np.random.Generator, asphalt: tuple[float, float, float],
                 tile: float = 10.0) -> list[StaticPiece]:
    """Markings, patches, kerbs and sidewalks, one mesh per tile of ``tile`` metres along x."""
    pieces = []
    dash, gap = 3.0, 9.0
    pavement = tuple(float(v) for v in np.clip(np.array(asphalt) * 1.6 + rng.uniform(-0.04, 0.04), 0, 1))
    kerb = tuple(min(1.0, v * 1.25) for v in pavement)
    patch = tuple(float(v) * 0.82 for v in asphalt)
    for x0 in np.arange(layout.x_min, layout.x_max, tile):
        x1 = x0 + tile
        b, small = MeshBuilder(), _Small()
        centre = ((x0 + x1) / 2, 0.0)
        if layout.parking_lot:
            _parking_lot_tile(b, small, x0, x1, centre)
        else:
            in_crossing = layout.crossing_x is not None and x1 > layout.crossing_x - 8 and x0 < layout.crossing_x + 8
            # lane lines between same-direction lanes: dashed
            for lane in range(1, layout.same_lanes + (1 if layout.parking_right else 0)):
                y = -lane * LANE
                for d0 in np.arange(np.floor(x0 / (dash + gap)) * (dash + gap), x1, dash + gap):
                    a, e = max(d0, x0), min(d0 + dash, x1)
                    if e > a and not in_crossing:
                        _ground_quad(small, a, e, y - 0.07, y + 0.07, 0.0, WHITE, Material.MARKING, centre)
            for lane in range(1, layout.opposite_lanes):
                y = lane * LANE
                for d0 in np.arange(np.floor(x0 / (dash + gap)) * (dash + gap), x1, dash + gap):
                    a, e = max(d0, x0), min(d0 + dash, x1)
                    if e > a and not in_crossing:
                        _ground_quad(small, a, e, y - 0.07, y + 0.07, 0.0, WHITE, Material.MARKING, centre)
            if not in_crossing:
                if layout.opposite_lanes > 0:  # centre line: solid double
                    _ground_quad(b, x0, x1, -0.22, -0.08, 0.0, WHITE, Material.MARKING, centre)
                    _ground_quad(b, x0, x1, 0.08, 0.22, 0.0, WHITE, Material.MARKING, centre)
                _ground_quad(b, x0, x1, layout.right_edge + 0.25, layout.right_edge + 0.4, 0.0, WHITE,
                             Material.MARKING, centre)
            else:
                stripe_x = layout.crossing_x - 7.0
                if x0 <= stripe_x < x1:  # stop line and zebra crossing before the junction
                    _ground_quad(small, stripe_x, stripe_x + 0.4, layout.right_edge, 0.0, 0.0, WHITE,
                                 Material.MARKING, centre)
            # sidewalks with kerbs on both sides (not across the crossing street)
            if not in_crossing:
                for side in (-1, 1):
                    edge = layout.right_edge if side < 0 else layout.left_edge
                    outer = edge + side * layout.sidewalk
                    lo, hi = sorted((edge, outer))
                    _ground_quad(b, x0, x1, lo, hi, SIDEWALK_HEIGHT, pavement, Material.PAVEMENT, centre)
                    kerb_face = [[x0 - centre[0], edge, 0.0], [x1 - centre[0], edge, 0.0],
                                 [x1 - centre[0], edge, SIDEWALK_HEIGHT], [x0 - centre[0], edge, SIDEWALK_HEIGHT]]
                    b.face(kerb_face, kerb, Material.KERB, points=GROUND_POINTS, outward=(0, -side, 0))
        # repairs and manholes: they make the road surface move past the cameras
        for _ in range(rng.poisson(1.2)):
            px = rng.uniform(x0, x1 - 1.0)
            py = rng.uniform(layout.right_edge + 0.5, layout.left_edge - 1.5)
            w, h = rng.uniform(0.6, 2.5), rng.uniform(0.5, 1.5)
            _ground_quad(small, px, px + w, py, py + h, 0.0, patch, Material.SHADOW, centre)
        for builder in (small, b):  # small faces first: they lie flat on the road, under the kerbs' shade
            if builder.materials:
                pieces.append(StaticPiece(builder.build(), np.array([centre[0], centre[1], 0.0])))
    return pieces


def _parking_lot_tile(b: MeshBuilder, small: MeshBuilder, x0: float, x1: float, centre) -> None:
    """Bays 2.6 m wide on both sides of a 7 m aisle along x (lines across the bays)."""
    for x in np.arange(np.ceil(x0 / 2.6) * 2.6, x1, 2.6):
        for y0, y1 in ((3.5, 8.5), (-8.5, -3.5), (14.5, 19.5), (-19.5, -14.5)):
            _ground_quad(small, x - 0.06, x + 0.06, y0, y1, 0.0, WHITE, Material.MARKING, centre)
    for y in (3.5, -3.5, 14.5, -14.5):
        _ground_quad(b, x0, x1, y - 0.06, y + 0.06, 0.0, WHITE, Material.MARKING, centre)


def buildings(layout: RoadLayout, rng: np.random.Generator) -> list[StaticPiece]:
    """Blocks of houses behind the sidewalks, with window rows and doors."""
    pieces = []
    for side in (-1, 1):
        edge = (layout.right_edge if side < 0 else layout.left_edge) + side * layout.sidewalk
        if layout.parking_lot:
            edge = side * 26.0
        x = layout.x_min
        while x < layout.x_max:
            width = rng.uniform(7, 22)
            if layout.crossing_x is not None and x < layout.crossing_x + 10 and x + width > layout.crossing_x - 10:
                x = layout.crossing_x + 10
                continue
            if rng.random() < 0.15:  # a gap between blocks
                x += rng.uniform(3, 10)
                continue
            depth, height = rng.uniform(8, 14), rng.uniform(5, 18) if not layout.parking_lot else rng.uniform(4, 9)
            setback = rng.uniform(0.0, 1.5)
            y_near = edge + side * setback
            pieces.append(_building(rng, x, x + width, y_near, y_near + side * depth, height))
            x += width + rng.uniform(0, 1.0)
    return pieces


def _building(rng, x0, x1, y_near, y_far, height) -> StaticPiece:
    hue = rng.choice(4)
    wall = [(0.35, 0.45, 0.62), (0.62, 0.66, 0.70), (0.30, 0.33, 0.45), (0.70, 0.74, 0.78)][hue]
    wall = tuple(float(np.clip(v * rng.uniform(0.85, 1.15), 0, 1)) for v in wall)
    glass = (0.30, 0.26, 0.22)
    cx, cy = (x0 + x1) / 2, (y_near + y_far) / 2
    b = MeshBuilder()
    lo_y, hi_y = sorted((y_near - cy, y_far - cy))
    faces = b.box(x0 - cx, x1 - cx, lo_y, hi_y, 0.0, height, wall, Material.WALL)
    front = faces["right"] if y_near < y_far else faces["left"]
    facing = 1.0 if y_near > y_far else -1.0
    yf = (y_near - cy) + facing * 0.01
    floors = max(1, int(height // 3.0))
    n_windows = max(1, int((x1 - x0) // 2.8))
    for f in range(floors):
        z0 = 0.9 + f * 3.0 if f else 1.0
        for w in range(n_windows):
            xa = x0 - cx + 0.8 + w * (x1 - x0 - 1.0) / n_windows
            xb = xa + 1.2
            if f == 0 and w == n_windows // 2:
                b.face([[xa, yf, 0.0], [xb, yf, 0.0], [xb, yf, 2.2], [xa, yf, 2.2]], (0.15, 0.18, 0.22),
                       Material.TRIM, parent=front)
                continue
            b.face([[xa, yf, z0], [xb, yf, z0], [xb, yf, z0 + 1.4], [xa, yf, z0 + 1.4]], glass, Material.GLASS,
                   parent=front)
    footprint = np.array([[x0, y_near], [x1, y_near], [x1, y_far], [x0, y_far]])
    return StaticPiece(b.build(), np.array([cx, cy, 0.0]), True, footprint, height)


def street_furniture(layout: RoadLayout, rng: np.random.Generator) -> list[StaticPiece]:
    """Trees and lamp posts on the sidewalks (and in the parking lot's islands)."""
    pieces = []
    for side in (-1, 1):
        edge = layout.right_edge if side < 0 else layout.left_edge
        y = edge + side * 0.8 if not layout.parking_lot else side * 11.5
        x = layout.x_min + rng.uniform(0, 10)
        while x < layout.x_max:
            if layout.crossing_x is None or abs(x - layout.crossing_x) > 12:
                pieces.append(_tree(rng, x, y) if rng.random() < 0.6 else _pole(x, y))
            x += rng.uniform(12, 30)
    return pieces


def _tree(rng, x, y) -> StaticPiece:
    b = MeshBuilder()
    b.box(-0.15, 0.15, -0.15, 0.15, 0.0, 2.6, (0.12, 0.20, 0.28), Material.POLE)
    r, h = rng.uniform(1.2, 2.2), rng.uniform(2.0, 3.5)
    green = (0.15 * rng.uniform(0.8, 1.2), 0.40 * rng.uniform(0.8, 1.2), 0.22 * rng.uniform(0.8, 1.2))
    b.box(-r, r, -r, r, 2.4, 2.4 + h, green, Material.FOLIAGE, bottom=True)
    return StaticPiece(b.build(), np.array([x, y, 0.0]), True, np.array([[x - r, y - r], [x + r, y - r],
                                                                         [x + r, y + r], [x - r, y + r]]), 2.4 + h)


def _pole(x, y) -> StaticPiece:
    b = MeshBuilder()
    b.box(-0.08, 0.08, -0.08, 0.08, 0.0, 6.0, (0.35, 0.36, 0.36), Material.POLE)
    b.box(-0.3, 0.3, -0.15, 0.15, 5.8, 6.0, (0.30, 0.30, 0.30), Material.POLE, bottom=True)
    return StaticPiece(b.build(), np.array([x, y, 0.0]))


def shadow_polygons(pieces: list[StaticPiece], sun_direction: np.ndarray) -> list[np.ndarray]:
    """Ground shadows (world xy polygons) of the shadow casters for a sun direction."""
    if sun_direction[2] <= 0.05:
        return []
    out = []
    shift = -sun_direction[:2] / sun_direction[2]
    for piece in pieces:
        if not piece.shadow_caster or piece.footprint is None:
            continue
        pts = np.concatenate([piece.footprint, piece.footprint + shift * piece.height])
        out.append(_convex_hull(pts))
    return out


def _convex_hull(points: np.ndarray) -> np.ndarray:
    pts = sorted(map(tuple, points))

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def shadow_meshes(polygons: list[np.ndarray], asphalt: tuple[float, float, float], depth: float) -> list[StaticPiece]:
    """Shadows as dark ground faces (quads from the hull: split into a fan of quads)."""
    pieces = []
    dark = tuple(v * depth for v in asphalt)
    for poly in polygons:
        c = poly.mean(axis=0)
        b = MeshBuilder()
        for i in range(0, len(poly) - 1, 2):
            quad = [c, poly[i], poly[(i + 1) % len(poly)], poly[(i + 2) % len(poly)]]
            q = np.array([[p[0] - c[0], p[1] - c[1], 0.003] for p in quad])
            b.face(q, dark, Material.SHADOW, points=GROUND_POINTS, outward=(0, 0, 1))
        pieces.append(StaticPiece(b.build(), np.array([c[0], c[1], 0.0])))
    return pieces


def point_in_polygon(x: float, y: float, poly: np.ndarray) -> bool:
    inside = False
    n = len(poly)
    for i in range(n):
        (x1, y1), (x2, y2) = poly[i], poly[(i + 1) % n]
        if (y1 > y) != (y2 > y) and x < (x2 - x1) * (y - y1) / (y2 - y1) + x1:
            inside = not inside
    return inside
