"""Vehicle models: five body types built from a lower body, a cabin and decals.

Dimensions are typical European values (metres). A ``VehicleStyle`` fixes paint,
two-tone roof, stripes, logo panels and plate colour, so that two vehicles with
the same model and style are pixel-identical (the paper's Fig. 5b case).
Frame: origin at the centre of the ground footprint, x forward, y left, z up.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from surround_reid_ros.lab.simulation.mesh import Material, Mesh, MeshBuilder


class BodyType(IntEnum):
    """Values match surround_reid_msgs/GroundTruthObject BODY_*."""

    SEDAN = 1
    HATCHBACK = 2
    SUV = 3
    VAN = 4
    TRUCK = 5


@dataclass(frozen=True)
class BodyModel:
    body: BodyType
    length: float
    width: float
    height: float
    wheelbase: float
    wheel_radius: float
    clearance: float
    belt: float  # height of the window line
    hood: float  # length of the bonnet in front of the windshield base
    tail: float  # length behind the cabin base (boot)
    rake_front: float  # horizontal set-back of the roof front over the windshield
    rake_rear: float

    @property
    def axle_x(self) -> tuple[float, float]:
        """x of the front and rear axle (wheelbase centred slightly forward of the middle)."""
        shift = 0.05 * (self.length - self.wheelbase)
        return self.wheelbase / 2 + shift, -self.wheelbase / 2 + shift


MODELS: dict[BodyType, BodyModel] = {
    BodyType.SEDAN: BodyModel(BodyType.SEDAN, 4.70, 1.82, 1.45, 2.80, 0.32, 0.16, 0.92, 1.25, 0.95, 0.55, 0.50),
    BodyType.HATCHBACK: BodyModel(BodyType.HATCHBACK, 4.10, 1.76, 1.48, 2.56, 0.31, 0.15, 0.92, 1.00, 0.25, 0.55,
                                  0.15),
    BodyType.SUV: BodyModel(BodyType.SUV, 4.75, 1.90, 1.75, 2.85, 0.36, 0.22, 1.10, 1.15, 0.35, 0.50, 0.20),
    BodyType.VAN: BodyModel(BodyType.VAN, 5.30, 2.00, 2.35, 3.30, 0.34, 0.20, 1.15, 0.80, 0.05, 0.55, 0.05),
    BodyType.TRUCK: BodyModel(BodyType.TRUCK, 7.40, 2.40, 3.20, 4.40, 0.48, 0.30, 1.55, 0.10, 0.00, 0.00, 0.00),
}

GLASS = (0.32, 0.28, 0.24)
TYRE = (0.07, 0.07, 0.07)
RIM = (0.55, 0.56, 0.58)
TRIM = (0.12, 0.12, 0.13)
HEADLIGHT = (0.85, 0.88, 0.90)
TAILLIGHT = (0.10, 0.10, 0.75)  # BGR red


@dataclass(frozen=True)
class VehicleStyle:
    paint: tuple[float, float, float]  # BGR in [0, 1]
    roof: tuple[float, float, float] | None = None  # two-tone roof
    stripe: tuple[float, float, float] | None = None  # side stripe
    panel: tuple[float, float, float] | None = None  # logo / livery panel on van and truck sides
    plate: tuple[float, float, float] = (0.92, 0.92, 0.92)
    dirt: float = 0.0  # 0..1 darkening of the lower body


PAINTS: dict[str, tuple[float, float, float]] = {
    "black": (0.06, 0.06, 0.06), "white": (0.88, 0.88, 0.87), "silver": (0.62, 0.62, 0.60),
    "grey": (0.38, 0.38, 0.37), "red": (0.10, 0.10, 0.62), "blue": (0.55, 0.25, 0.08),
    "dark_blue": (0.30, 0.12, 0.05), "green": (0.18, 0.38, 0.12), "yellow": (0.10, 0.72, 0.85),
    "orange": (0.05, 0.38, 0.85), "brown": (0.12, 0.22, 0.35), "beige": (0.58, 0.70, 0.76),
}


def random_style(rng: np.random.Generator, body: BodyType) -> VehicleStyle:
    names = list(PAINTS)
    weights = np.array([5, 5, 5, 4, 2, 2, 2, 1, 0.5, 0.5, 1, 1], float)
    paint = PAINTS[names[rng.choice(len(names), p=weights / weights.sum())]]
    paint = tuple(float(np.clip(c * rng.uniform(0.9, 1.1), 0, 1)) for c in paint)
    roof = PAINTS["black"] if body in (BodyType.HATCHBACK, BodyType.SUV) and rng.random() < 0.2 else None
    stripe = PAINTS[names[rng.integers(len(names))]] if rng.random() < 0.15 else None
    panel = None
    if body in (BodyType.VAN, BodyType.TRUCK) and rng.random() < 0.6:
        panel = PAINTS[names[rng.integers(len(names))]]
    plate = (0.15, 0.80, 0.92) if rng.random() < 0.1 else (0.92, 0.92, 0.92)
    return VehicleStyle(paint, roof, stripe, panel, plate, float(rng.uniform(0, 0.35)))


def _wheel(builder: MeshBuilder, x: float, y_side: float, sign: float, radius: float, parent: int) -> None:
    """Tyre disc and rim on the vehicle's side (octagons, facing outwards)."""
    angles = np.arange(8) * np.pi / 4 + np.pi / 8
    for r, colour, material in ((radius, TYRE, Material.TYRE), (0.62 * radius, RIM, Material.RIM)):
        ring = np.stack([x + r * np.cos(angles), np.full(8, y_side + sign * 0.005), radius + r * np.sin(angles)], 1)
        builder.face(ring, colour, material, parent=parent, outward=(0.0, sign, 0.0))


def build_vehicle_mesh(model: BodyModel, style: VehicleStyle) -> Mesh:
    b = MeshBuilder()
    L, W, H = model.length, model.width, model.height  # noqa: N806 (conventional names)
    x0, x1, y0, y1 = -L / 2, L / 2, -W / 2, W / 2
    c, belt = model.clearance, model.belt
    lower = tuple(float(v * (1 - 0.4 * style.dirt)) for v in style.paint)
    if model.body == BodyType.TRUCK:
        return _build_truck(b, model, style)
    xw, xr = x1 - model.hood, x0 + model.tail  # cabin base, front and rear
    # lower body (no top: hood and boot are separate so the cabin sits between them)
    front = b.face([[x1, y0, c], [x1, y1, c], [x1, y1, belt], [x1, y0, belt]], style.paint, Material.PAINT)
    rear = b.face([[x0, y1, c], [x0, y0, c], [x0, y0, belt], [x0, y1, belt]], style.paint, Material.PAINT)
    left = b.face([[x0, y1, c], [x0, y1, belt], [x1, y1, belt], [x1, y1, c]], style.paint, Material.PAINT)
    right = b.face([[x0, y0, c], [x1, y0, c], [x1, y0, belt], [x0, y0, belt]], style.paint, Material.PAINT)
    if model.hood > 0.05:
        b.face([[xw, y0, belt], [x1, y0, belt], [x1, y1, belt], [xw, y1, belt]], style.paint, Material.PAINT)
    if model.tail > 0.05:
        b.face([[x0, y0, belt], [xr, y0, belt], [xr, y1, belt], [x0, y1, belt]], style.paint, Material.PAINT)
    # cabin
    inset, top_inset = 0.04, 0.16
    cy0, cy1, ty0, ty1 = y0 + inset, y1 - inset, y0 + top_inset, y1 - top_inset
    xtf, xtr = xw - model.rake_front, xr + model.rake_rear
    roof_colour = style.roof or style.paint
    b.face([[xw, cy0, belt], [xw, cy1, belt], [xtf, ty1, H], [xtf, ty0, H]], GLASS, Material.GLASS)
    b.face([[xr, cy1, belt], [xr, cy0, belt], [xtr, ty0, H], [xtr, ty1, H]], GLASS, Material.GLASS)
    cab_left = b.face([[xr, cy1, belt], [xtr, ty1, H], [xtf, ty1, H], [xw, cy1, belt]], roof_colour, Material.PAINT)
    cab_right = b.face([[xr, cy0, belt], [xw, cy0, belt], [xtf, ty0, H], [xtr, ty0, H]], roof_colour,
                       Material.PAINT)
    b.face([[xtr, ty0, H], [xtf, ty0, H], [xtf, ty1, H], [xtr, ty1, H]], roof_colour, Material.ROOF)
    # side windows: inset of the cabin sides (van: only the front door window)
    glass_rear = xtr + 0.1 if model.body != BodyType.VAN else xw - 1.0
    for face, y, sign in ((cab_left, cy1, 1.0), (cab_right, cy0, -1.0)):
        yy = y + sign * 0.004 - sign * 0.02
        wz0, wz1 = belt + 0.06, H - 0.07
        xa0, xa1 = glass_rear, xw - 0.12
        xb0, xb1 = glass_rear + (xtr - xr) * 0.0, xtf - 0.08
        quad = [[xa0, yy, wz0], [xb0, yy - sign * 0.1, wz1], [xb1, yy - sign * 0.1, wz1], [xa1, yy, wz0]]
        if sign < 0:
            quad = quad[::-1]
        b.face(quad, GLASS, Material.GLASS, parent=face)
        # door pillar (B pillar) splits the window
        xp = (xa0 + xa1) / 2 + 0.1
        pillar = [[xp - 0.05, yy + sign * 0.002, wz0], [xp - 0.05, yy - sign * 0.098, wz1],
                  [xp + 0.05, yy - sign * 0.098, wz1], [xp + 0.05, yy + sign * 0.002, wz0]]
        if sign < 0:
            pillar = pillar[::-1]
        b.face(pillar, roof_colour, Material.PAINT, parent=face)
    _front_rear_details(b, model, style, front, rear, x0, x1, y0, y1, c, belt)
    _side_details(b, model, style, left, right, x0, x1, y0, y1, c, belt, lower)
    return b.build()


def _front_rear_details(b, model, style, front, rear, x0, x1, y0, y1, c, belt) -> None:
    hz0, hz1 = belt - 0.16, belt - 0.05
    for side in (1, -1):
        ya, yb = (y1 - 0.08, y1 - 0.42) if side > 0 else (y0 + 0.42, y0 + 0.08)
        b.face([[x1 + 0.003, yb, hz0], [x1 + 0.003, ya, hz0], [x1 + 0.003, ya, hz1], [x1 + 0.003, yb, hz1]],
               HEADLIGHT, Material.LIGHT_FRONT, parent=front)
        b.face([[x0 - 0.003, ya, hz0], [x0 - 0.003, yb, hz0], [x0 - 0.003, yb, hz1], [x0 - 0.003, ya, hz1]],
               TAILLIGHT, Material.LIGHT_REAR, parent=rear)
    gz0 = c + 0.16
    b.face([[x1 + 0.003, -0.35, gz0], [x1 + 0.003, 0.35, gz0], [x1 + 0.003, 0.35, hz0 - 0.02],
            [x1 + 0.003, -0.35, hz0 - 0.02]], TRIM, Material.TRIM, parent=front)
    b.face([[x1 + 0.003, y0, c], [x1 + 0.003, y1, c], [x1 + 0.003, y1, c + 0.12], [x1 + 0.003, y0, c + 0.12]],
           TRIM, Material.TRIM, parent=front)
    b.face([[x0 - 0.003, y1, c], [x0 - 0.003, y0, c], [x0 - 0.003, y0, c + 0.12], [x0 - 0.003, y1, c + 0.12]],
           TRIM, Material.TRIM, parent=rear)
    pz0, pz1 = c + 0.14, c + 0.25
    b.face([[x1 + 0.006, -0.26, pz0], [x1 + 0.006, 0.26, pz0], [x1 + 0.006, 0.26, pz1], [x1 + 0.006, -0.26, pz1]],
           style.plate, Material.PLATE, parent=front)
    b.face([[x0 - 0.006, 0.26, pz0], [x0 - 0.006, -0.26, pz0], [x0 - 0.006, -0.26, pz1], [x0 - 0.006, 0.26, pz1]],
           style.plate, Material.PLATE, parent=rear)


def _side_details(b, model, style, left, right, x0, x1, y0, y1, c, belt, lower) -> None:
    xf, xb = model.axle_x
    for face, y, sign in ((left, y1, 1.0), (right, y0, -1.0)):
        yy = y + sign * 0.003

        def quad(xa, xb_, za, zb, yq=yy, s=sign):
            q = [[xa, yq, za], [xa, yq, zb], [xb_, yq, zb], [xb_, yq, za]]
            return q if s > 0 else [[xa, yq, za], [xb_, yq, za], [xb_, yq, zb], [xa, yq, zb]]

        if style.dirt > 0.05:
            b.face(quad(x0, x1, c, c + 0.18), lower, Material.PAINT, parent=face)
        if style.stripe is not None:
            mid = c + 0.55 * (belt - c)
            b.face(quad(x0 + 0.1, x1 - 0.1, mid, mid + 0.08), style.stripe, Material.PAINT, parent=face)
        if style.panel is not None and model.body == BodyType.VAN:
            b.face(quad(x0 + 0.3, x1 - 1.6, c + 0.35, model.height - 0.35), style.panel, Material.PAINT, parent=face)
        b.face(quad(x0, x1, c, c + 0.09), TRIM, Material.TRIM, parent=face)  # sill
        for x in (xf, xb):
            _wheel(b, x, y, sign, model.wheel_radius, parent=face)
        # wing mirror: a small two-sided plate off the side
        xm = x1 - model.hood - 0.15
        mirror = [[xm, y, belt + 0.02], [xm, y + sign * 0.18, belt + 0.02], [xm, y + sign * 0.18, belt + 0.17],
                  [xm, y, belt + 0.17]]
        b.face(mirror, style.paint, Material.PAINT, two_sided=True)


def _build_truck(b: MeshBuilder, model: BodyModel, style: VehicleStyle) -> Mesh:
    """Box truck: a cab at the front and a taller cargo box behind it."""
    L, W, H = model.length, model.width, model.height  # noqa: N806
    x0, x1 = -L / 2, L / 2
    cab_len = 2.0
    c = model.clearance
    cab = b.box(x1 - cab_len, x1, -W / 2 + 0.05, W / 2 - 0.05, c, 2.6, style.paint, Material.PAINT)
    cargo_colour = style.panel or PAINTS["white"]
    cargo = b.box(x0, x1 - cab_len - 0.15, -W / 2, W / 2, c + 0.55, H, cargo_colour, Material.PAINT)
    xf1, ww = x1 + 0.003, W / 2 - 0.15
    b.face([[xf1, -ww, 1.55], [xf1, ww, 1.55], [xf1, ww, 2.45], [xf1, -ww, 2.45]], GLASS, Material.GLASS,
           parent=cab["front"])
    for side in (1, -1):
        y = side * (W / 2 - 0.05 + 0.004)
        q = [[x1 - 1.1, y, 1.55], [x1 - 1.1, y, 2.4], [x1 - 0.3, y, 2.4], [x1 - 0.3, y, 1.55]]
        b.face(q if side > 0 else q[::-1], GLASS, Material.GLASS, parent=cab["left" if side > 0 else "right"])
        ya, yb = side * (W / 2 - 0.15), side * (W / 2 - 0.5)
        q = [[xf1, yb, 0.75], [xf1, ya, 0.75], [xf1, ya, 0.95], [xf1, yb, 0.95]]
        b.face(q if side > 0 else q[::-1], HEADLIGHT, Material.LIGHT_FRONT, parent=cab["front"])
        xr = x0 - 0.003
        q = [[xr, ya, c + 0.6], [xr, yb, c + 0.6], [xr, yb, c + 0.8], [xr, ya, c + 0.8]]
        b.face(q if side < 0 else q[::-1], TAILLIGHT, Material.LIGHT_REAR, parent=cargo["rear"])
    b.face([[xf1, -0.26, 0.45], [xf1, 0.26, 0.45], [xf1, 0.26, 0.56], [xf1, -0.26, 0.56]], style.plate,
           Material.PLATE, parent=cab["front"])
    xf, xb = model.axle_x
    for name, y, sign in (("left", W / 2, 1.0), ("right", -W / 2, -1.0)):
        _wheel(b, xf, y - sign * 0.05, sign, model.wheel_radius, parent=cab[name])
        _wheel(b, xb, y, sign, model.wheel_radius, parent=cargo[name])
    return b.build()


@dataclass(frozen=True)
class VehicleAppearance:
    """Everything that fixes how one vehicle looks: two equal appearances render identically."""

    model: BodyModel
    style: VehicleStyle
    mesh: Mesh = field(compare=False, repr=False, default=None)  # type: ignore[assignment]

    @classmethod
    def make(cls, body: BodyType, style: VehicleStyle) -> VehicleAppearance:
        model = MODELS[body]
        return cls(model, style, build_vehicle_mesh(model, style))

    def wheel_contacts(self) -> np.ndarray:
        """(2 sides, 2 wheels, 3): ground contact points [left/right][front/rear] in the vehicle frame."""
        xf, xb = self.model.axle_x
        half = self.model.width / 2 - 0.1
        return np.array([[[xf, half, 0.0], [xb, half, 0.0]], [[xf, -half, 0.0], [xb, -half, 0.0]]])


SEAM_M = 0.03  # the greenhouse reaches this far below the shoulder: no crack where edges are subdivided apart


def ego_body_mesh() -> Mesh:
    """The ego car's own body as its cameras see it (vehicle frame: origin under the rear axle).

    Shaped to the WoodScape rig: the front camera sits in the grille above the bumper,
    the mirror cameras under the wing mirrors just outside doors that tuck in towards
    the sill and narrow towards both ends, the rear camera above the rear bumper. The shell is
    closed above the sill (decks, greenhouse, roof): faces are culled from behind, so through an
    open one a mirror camera would see the road on the car's far side.
    """
    b = MeshBuilder()
    paint = (0.52, 0.53, 0.55)
    xs = [-1.05, -0.2, 0.9, 2.6, 3.3, 3.74]  # plan view: the side is widest between the axles
    half = [0.74, 0.86, 0.895, 0.895, 0.84, 0.70]
    zs = [0.25, 0.55, 0.92]
    inset = [0.07, 0.0, 0.035]  # tuck-in of the door towards the sill and the shoulder
    shoulder_z = zs[-1]

    def shoulder(x: float) -> float:
        return float(np.interp(x, xs, half)) - inset[-1]

    cabin_base_x = (-0.6, -0.2, 0.9, 2.45)  # the windows' lower edge, rear screen to windscreen
    cabin_roof_x = (0.05, 1.65)
    roof_half, roof_z = 0.68, 1.45
    for sign in (1.0, -1.0):
        for i in range(len(xs) - 1):
            for j in range(len(zs) - 1):
                corners = [[xs[a], sign * (half[a] - inset[b]), zs[b]]
                           for a, b in ((i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1))]
                b.face(corners, paint, Material.PAINT, outward=(0.0, sign, 0.0))
        for x in (2.80, 0.0):
            _wheel(b, x, sign * 0.80, sign, 0.32, parent=-1)
        # the greenhouse: a mirror camera looking across the car sees its own windows
        base = [(x, shoulder(x)) for x in cabin_base_x]
        roof_edge = [(x, roof_half) for x in cabin_roof_x[::-1]]
        b.face([[x, sign * h, shoulder_z - SEAM_M] for x, h in base] + [[x, sign * h, roof_z] for x, h in roof_edge],
               GLASS, Material.GLASS, outward=(0.0, sign, 0.0))
    # the decks at shoulder height in front of and behind the greenhouse, its front and rear screens, the roof
    for end, pitch in ((-1, 1.0), (0, -1.0)):  # the front end, then the rear end
        xe, xr = cabin_base_x[end], cabin_roof_x[end]
        low, high = sorted((xe, xs[end]))
        outline = sorted({low, high, *(x for x in xs if low < x < high)})
        deck = [[x, shoulder(x), shoulder_z] for x in outline] + [[x, -shoulder(x), shoulder_z] for x in outline[::-1]]
        b.face(deck, paint, Material.PAINT, outward=(0, 0, 1))
        b.face([[xe, -shoulder(xe), shoulder_z], [xe, shoulder(xe), shoulder_z],
                [xr, roof_half, roof_z], [xr, -roof_half, roof_z]],
               GLASS, Material.GLASS, outward=(pitch, 0, 0.5))
    xr0, xr1 = cabin_roof_x[0], cabin_roof_x[-1]
    b.face([[xr0, -roof_half, roof_z], [xr1, -roof_half, roof_z],
            [xr1, roof_half, roof_z], [xr0, roof_half, roof_z]],
           paint, Material.ROOF, outward=(0, 0, 1))
    # bumpers: the front camera looks over the front one, the rear camera over the rear one
    for x_face, x_in, sign in ((3.80, 3.55, 1.0), (-1.10, -0.85, -1.0)):
        top = 0.60 if sign > 0 else 0.82
        b.face([[x_face, -0.62, 0.22], [x_face, 0.62, 0.22], [x_face, 0.62, top], [x_face, -0.62, top]], paint,
               Material.PAINT, outward=(sign, 0, 0))
        b.face([[x_in, -0.70, top], [x_face, -0.62, top], [x_face, 0.62, top], [x_in, 0.70, top]], paint,
               Material.PAINT, outward=(0, 0, 1))
        plate_x = x_face + sign * 0.004
        b.face([[plate_x, -0.26, 0.30], [plate_x, 0.26, 0.30], [plate_x, 0.26, 0.42], [plate_x, -0.26, 0.42]],
               (0.92, 0.92, 0.92), Material.PLATE, outward=(sign, 0, 0))
    return b.build()
