"""The surround-view world: ego car, traffic, scenery, light, and the named scenarios.

A scenario is a function (rng, duration, fps) -> World that lays out a road, puts
the ego and the other vehicles on it and gives every vehicle a trajectory (one
pose per frame). ``World.scene(k)`` returns what the cameras see at frame k, in
the ego vehicle frame.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from surround_reid_ros.lab.simulation.lighting import Lighting
from surround_reid_ros.lab.simulation.mesh import Material
from surround_reid_ros.lab.simulation.raster import SceneObject
from surround_reid_ros.lab.simulation.scenery import (
    LANE,
    RoadLayout,
    StaticPiece,
    buildings,
    ground_tiles,
    point_in_polygon,
    shadow_meshes,
    shadow_polygons,
    street_furniture,
)
from surround_reid_ros.lab.simulation.vehicles import PAINTS, BodyType, VehicleAppearance, VehicleStyle, random_style

EGO_ID = 1
FIRST_VEHICLE_ID = 10


def rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class Track:
    """A pose per frame in the world frame."""

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray

    @classmethod
    def from_path(cls, x: np.ndarray, y: np.ndarray, yaw0: float = 0.0) -> Track:
        dx, dy = np.gradient(x), np.gradient(y)
        moving = np.hypot(dx, dy) > 1e-4
        yaw = np.full(len(x), yaw0, float)
        if moving.any():
            raw = np.arctan2(dy, dx)
            last = yaw0 if not moving[0] else raw[0]
            for k in range(len(x)):  # keep the heading while stopped
                last = raw[k] if moving[k] else last
                yaw[k] = last
        return cls(np.asarray(x, float), np.asarray(y, float), yaw)


@dataclass
class Vehicle:
    object_id: int
    appearance: VehicleAppearance
    track: Track
    parked: bool = False


@dataclass
class World:
    name: str
    seed: int
    fps: float
    frames: int
    layout: RoadLayout
    ego: Track
    vehicles: list[Vehicle]
    scenery: list[StaticPiece]
    ground: list[StaticPiece]
    shadows: list[np.ndarray]
    lighting: Lighting
    sun_factor: np.ndarray  # per frame: passing clouds
    _static_cache: dict = field(default_factory=dict)

    def meshes(self) -> list:
        """Every mesh of the world (to register with a rasteriser up front)."""
        return [p.mesh for p in self.ground] + [p.mesh for p in self.scenery] + [v.appearance.mesh
                                                                                 for v in self.vehicles]

    def _to_ego(self, k: int, x: float, y: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        ex, ey, eyaw = self.ego.x[k], self.ego.y[k], self.ego.yaw[k]
        back = rot_z(-eyaw)
        return back @ rot_z(yaw), back @ np.array([x - ex, y - ey, 0.0])

    def in_shadow(self, x: float, y: float) -> float:
        """0.8 where (x, y) lies in a building or tree shadow, else 0."""
        boxes = self._static_cache.get("shadow_boxes")
        if boxes is None:
            boxes = np.array([[*p.min(axis=0), *p.max(axis=0)] for p in self.shadows]).reshape(-1, 4)
            self._static_cache["shadow_boxes"] = boxes
        near = np.flatnonzero((boxes[:, 0] <= x) & (x <= boxes[:, 2]) & (boxes[:, 1] <= y) & (y <= boxes[:, 3]))
        return 0.8 if any(point_in_polygon(x, y, self.shadows[i]) for i in near) else 0.0

    def vehicle_pose(self, vehicle: Vehicle, k: int) -> tuple[np.ndarray, np.ndarray]:
        t = vehicle.track
        return self._to_ego(k, t.x[k], t.y[k], t.yaw[k])

    def scene(self, k: int, reach: float = 90.0) -> tuple[list[SceneObject], list[SceneObject]]:
        """(ground objects, solid objects) at frame k, in the ego frame, within ``reach`` metres."""
        ex, ey = self.ego.x[k], self.ego.y[k]
        sun = float(self.sun_factor[k])
        ground, solid = [], []
        for i, piece in enumerate(self.ground):
            if abs(piece.origin[0] - ex) > reach or abs(piece.origin[1] - ey) > reach:
                continue
            rot, trans = self._to_ego(k, piece.origin[0], piece.origin[1], 0.0)
            ground.append(SceneObject(0, piece.mesh, rot, trans, self._static_colours(("g", i), piece, sun)))
        for i, piece in enumerate(self.scenery):
            if abs(piece.origin[0] - ex) > reach + 15:
                continue
            rot, trans = self._to_ego(k, piece.origin[0], piece.origin[1], 0.0)
            solid.append(SceneObject(0, piece.mesh, rot, trans, self._static_colours(("s", i), piece, sun)))
        for v in self.vehicles:
            t = v.track
            if abs(t.x[k] - ex) > reach or abs(t.y[k] - ey) > reach:
                continue
            rot, trans = self.vehicle_pose(v, k)
            mesh = v.appearance.mesh
            key = ("parked", v.object_id, round(sun, 2))
            colours = self._static_cache.get(key) if v.parked else None
            if colours is None:
                normals = mesh.normal @ rot_z(t.yaw[k]).T
                colours = self.lighting.shade(mesh.colour, mesh.material, normals, self.in_shadow(t.x[k], t.y[k]),
                                              sun)
                if v.parked:  # a parked car's light only changes with the clouds
                    self._static_cache[key] = colours
            solid.append(SceneObject(v.object_id, mesh, rot, trans, colours))
        return ground, solid

    def _static_colours(self, key, piece: StaticPiece, sun: float) -> np.ndarray:
        bucket = (key, round(sun, 2))
        cached = self._static_cache.get(bucket)
        if cached is None:
            m = piece.mesh
            flat = (m.material == Material.SHADOW) | (m.material == Material.MARKING)
            cached = self.lighting.shade(m.colour, m.material, m.normal, 0.0, sun)
            if flat.any():  # ground paint and shadows keep their prepared shade
                cached[flat] = np.clip(m.colour[flat] * 255 * (0.6 + 0.4 * sun), 0, 255).astype(np.uint8)
            if len(self._static_cache) > 4000:
                self._static_cache = {k: v for k, v in self._static_cache.items() if k == "shadow_boxes"}
            self._static_cache[bucket] = cached
        return cached


# -- building blocks of scenarios ---------------------------------------------------
def _time(frames: int, fps: float) -> np.ndarray:
    return np.arange(frames) / fps


def _integrate(speed: np.ndarray, fps: float, x0: float) -> np.ndarray:
    return x0 + np.concatenate([[0.0], np.cumsum((speed[1:] + speed[:-1]) / 2) / fps])


def _lane_change(t: np.ndarray, y_from: float, y_to: float, start: float, duration: float = 2.5) -> np.ndarray:
    s = np.clip((t - start) / duration, 0, 1)
    return y_from + (y_to - y_from) * (1 - np.cos(np.pi * s)) / 2


def _cruise(layout: RoadLayout, frames: int, fps: float, speed: float, lane: int) -> Track:
    """The ego at constant speed along the centre of a lane."""
    return Track.from_path(_integrate(np.full(frames, speed), fps, 0.0), np.full(frames, layout.lane_y(lane)))


class _Traffic:
    """Helper that hands out ids and appearances while a scenario is being built."""

    def __init__(self, rng: np.random.Generator, frames: int, fps: float) -> None:
        self.rng, self.frames, self.fps = rng, frames, fps
        self.t = _time(frames, fps)
        self.vehicles: list[Vehicle] = []
        self.next_id = FIRST_VEHICLE_ID

    def appearance(self, body: BodyType | None = None) -> VehicleAppearance:
        if body is None:
            body = BodyType(self.rng.choice([1, 2, 3, 4, 5], p=[0.34, 0.26, 0.24, 0.11, 0.05]))
        return VehicleAppearance.make(body, random_style(self.rng, body))

    def add(self, x: np.ndarray, y: np.ndarray, appearance: VehicleAppearance | None = None,
            yaw0: float = 0.0, parked: bool = False) -> Vehicle:
        v = Vehicle(self.next_id, appearance or self.appearance(), Track.from_path(x, y, yaw0), parked)
        self.next_id += 1
        self.vehicles.append(v)
        return v

    def lane_vehicle(self, lane_y: float, x0: float, speed: float | np.ndarray,
                     y_path: np.ndarray | None = None, appearance: VehicleAppearance | None = None) -> Vehicle:
        v = np.broadcast_to(np.asarray(speed, float), self.t.shape).copy()
        yaw0 = 0.0 if np.mean(v) >= 0 else np.pi
        x = _integrate(v, self.fps, x0)
        y = np.full(self.frames, lane_y) if y_path is None else y_path
        return self.add(x, y, appearance, yaw0=yaw0)

    def parked(self, x: float, y: float, yaw: float, appearance: VehicleAppearance | None = None) -> Vehicle:
        return self.add(np.full(self.frames, x), np.full(self.frames, y), appearance, yaw0=yaw, parked=True)


def _finish(name: str, seed: int, rng: np.random.Generator, fps: float, frames: int, layout: RoadLayout,
            ego: Track, traffic: _Traffic) -> World:
    lighting = Lighting.random(rng)
    scenery = buildings(layout, rng) + street_furniture(layout, rng)
    shadows = shadow_polygons(scenery, lighting.sun_direction) if lighting.sun > 0.3 else []
    ground = shadow_meshes(shadows, lighting.asphalt, 0.55) + ground_tiles(layout, rng, lighting.asphalt)
    # passing clouds: slow changes of direct sun
    t = _time(frames, fps)
    phase, period = rng.uniform(0, 2 * np.pi), rng.uniform(4, 12)
    depth = rng.uniform(0.0, 0.5) if lighting.name in ("sunny", "hazy") else 0.0
    sun_factor = 1.0 - depth * (0.5 + 0.5 * np.sin(2 * np.pi * t / period + phase))
    return World(name, seed, fps, frames, layout, ego, traffic.vehicles, scenery, ground, shadows, lighting,
                 sun_factor)


def _parked_row(traffic: _Traffic, layout: RoadLayout, side: int, x_from: float, x_to: float,
                density: float = 0.7) -> None:
    edge = layout.right_edge if side < 0 else layout.left_edge
    y = edge - side * LANE / 2 + side * 0.4
    x = x_from
    while x < x_to:
        app = traffic.appearance(BodyType(traffic.rng.choice([1, 2, 3, 4], p=[0.35, 0.3, 0.25, 0.1])))
        length = app.model.length
        if traffic.rng.random() < density:
            traffic.parked(x + length / 2, y, 0.0 if traffic.rng.random() < 0.8 else np.pi, app)
        x += length + traffic.rng.uniform(0.8, 3.0)


# -- the scenarios ---------------------------------------------------------------
def _passing(rng, duration, fps, seed, name, side: str, ego_faster: bool) -> World:
    """Overtaking (ego faster) or being overtaken (ego slower), on the ego's left or right."""
    frames = round(duration * fps)
    layout = RoadLayout(same_lanes=3, opposite_lanes=2, parking_left=False,
                        parking_right=bool(rng.random() < 0.5))
    traffic = _Traffic(rng, frames, fps)
    ego_lane = 1
    other_lane = 0 if side == "left" else 2
    ego_speed = rng.uniform(11, 14) if ego_faster else rng.uniform(8, 11)
    ego = _cruise(layout, frames, fps, ego_speed, ego_lane)
    rel = -1.0 if ego_faster else 1.0
    n = int(rng.integers(3, 6))
    gap = rng.uniform(9, 16)
    for i in range(n):
        speed = ego_speed + rel * rng.uniform(3.0, 6.0)
        x0 = (rng.uniform(8, 14) + i * gap) if ego_faster else -(rng.uniform(8, 14) + i * gap)
        traffic.lane_vehicle(layout.lane_y(other_lane), x0, speed)
    # other traffic: the remaining lane and oncoming
    free = 2 if side == "left" else 0
    for _ in range(int(rng.integers(1, 3))):
        traffic.lane_vehicle(layout.lane_y(free), rng.uniform(-30, 40), ego_speed + rng.uniform(-2, 2))
    for _ in range(int(rng.integers(1, 4))):
        traffic.lane_vehicle(layout.lane_y(-1 - int(rng.integers(0, 2))), rng.uniform(40, 120), -rng.uniform(9, 14))
    if layout.parking_right:
        _parked_row(traffic, layout, -1, -40, 160, 0.5)
    return _finish(name, seed, rng, fps, frames, layout, ego, traffic)


def overtaken_left(rng, duration, fps, seed):
    return _passing(rng, duration, fps, seed, "overtaken_left", "left", ego_faster=False)


def overtaken_right(rng, duration, fps, seed):
    return _passing(rng, duration, fps, seed, "overtaken_right", "right", ego_faster=False)


def overtaking_left(rng, duration, fps, seed):
    return _passing(rng, duration, fps, seed, "overtaking_left", "left", ego_faster=True)


def overtaking_right(rng, duration, fps, seed):
    return _passing(rng, duration, fps, seed, "overtaking_right", "right", ego_faster=True)


def oncoming(rng, duration, fps, seed):
    """Two-lane street with oncoming traffic passing on the left, parked cars on the right."""
    frames = round(duration * fps)
    layout = RoadLayout(same_lanes=1, opposite_lanes=1, parking_right=True, parking_left=bool(rng.random() < 0.5))
    traffic = _Traffic(rng, frames, fps)
    ego_speed = rng.uniform(7, 11)
    ego = _cruise(layout, frames, fps, ego_speed, 0)
    x = rng.uniform(15, 30)
    for _ in range(int(rng.integers(4, 8))):
        traffic.lane_vehicle(layout.lane_y(-1), x, -rng.uniform(7, 12))
        x += rng.uniform(10, 25)
    traffic.lane_vehicle(layout.lane_y(0), rng.uniform(14, 22), ego_speed)
    _parked_row(traffic, layout, -1, -40, 150, 0.75)
    if layout.parking_left:
        _parked_row(traffic, layout, 1, -40, 150, 0.6)
    return _finish("oncoming", seed, rng, fps, frames, layout, ego, traffic)


def parking_lot(rng, duration, fps, seed):
    """Ego crawls along an aisle between rows of parked cars; others cross and pull out."""
    frames = round(duration * fps)
    layout = RoadLayout(same_lanes=1, opposite_lanes=1, sidewalk=0.0, parking_lot=True, x_min=-60, x_max=120)
    traffic = _Traffic(rng, frames, fps)
    ego_speed = rng.uniform(2.5, 4.5)
    ego = Track.from_path(_integrate(np.full(frames, ego_speed), fps, 0.0), np.full(frames, -1.2))
    t = traffic.t
    for row_y, yaw in ((6.0, -np.pi / 2), (-6.0, np.pi / 2), (17.0, np.pi / 2), (-17.0, -np.pi / 2)):
        for x in np.arange(-30, 80, 2.6) + 1.3:
            if rng.random() < 0.7:
                app = traffic.appearance(BodyType(rng.choice([1, 2, 3, 4], p=[0.35, 0.3, 0.28, 0.07])))
                traffic.parked(x, row_y + rng.normal(0, 0.1), yaw + rng.normal(0, 0.04), app)
    # cars crossing the aisle along y (left to right and back)
    for _ in range(int(rng.integers(2, 4))):
        x_cross = rng.uniform(8, 30)
        speed = rng.uniform(2.5, 4.0) * rng.choice([-1, 1])
        start = rng.uniform(0, duration * 0.6)
        y0 = 13.0 if speed < 0 else -13.0
        y = y0 + speed * np.clip(t - start, 0, None)
        traffic.add(np.full(frames, x_cross + rng.normal(0, 0.3)), y, yaw0=np.sign(speed) * np.pi / 2)
    # an oncoming car in the aisle
    traffic.lane_vehicle(1.6, rng.uniform(25, 45), -rng.uniform(2.5, 4))
    return _finish("parking_lot", seed, rng, fps, frames, layout, ego, traffic)


def cut_in(rng, duration, fps, seed):
    """Vehicles in the neighbouring lanes overtake and cut in just in front of the ego."""
    frames = round(duration * fps)
    layout = RoadLayout(same_lanes=3, opposite_lanes=1)
    traffic = _Traffic(rng, frames, fps)
    t = traffic.t
    ego_speed = rng.uniform(9, 13)
    ego = _cruise(layout, frames, fps, ego_speed, 1)
    for side_lane in (0, 2):
        speed = ego_speed + rng.uniform(2.5, 4.5)
        x0 = -rng.uniform(6, 14)
        start = (abs(x0) + rng.uniform(6, 10)) / (speed - ego_speed)
        y = _lane_change(t, layout.lane_y(side_lane), layout.lane_y(1), min(start, duration - 2.5))
        traffic.lane_vehicle(layout.lane_y(side_lane), x0, speed, y_path=y)
    traffic.lane_vehicle(layout.lane_y(1), rng.uniform(30, 45), ego_speed + rng.uniform(-0.5, 1.0))
    for _ in range(int(rng.integers(1, 3))):
        lane = int(rng.choice([0, 2]))
        traffic.lane_vehicle(layout.lane_y(lane), rng.uniform(20, 60), ego_speed + rng.uniform(-1, 2))
    traffic.lane_vehicle(layout.lane_y(-1), rng.uniform(40, 100), -rng.uniform(9, 13))
    return _finish("cut_in", seed, rng, fps, frames, layout, ego, traffic)


def stop_and_go(rng, duration, fps, seed):
    """Dense three-lane queue moving in waves: close gaps and vehicles hiding each other."""
    frames = round(duration * fps)
    layout = RoadLayout(same_lanes=3, opposite_lanes=1)
    traffic = _Traffic(rng, frames, fps)
    t = traffic.t
    period = rng.uniform(4, 7)

    def wave(offset: float) -> np.ndarray:
        return np.clip(3.0 + 3.5 * np.sin(2 * np.pi * (t - offset) / period), 0.0, None)

    ego = Track.from_path(_integrate(wave(0.0), fps, 0.0), np.full(frames, layout.lane_y(1)))
    for lane in range(3):
        x = -rng.uniform(18, 28)
        while x < 40:
            if not (lane == 1 and -7 < x < 7):
                lag = -x / 12.0 + rng.normal(0, 0.2)
                traffic.lane_vehicle(layout.lane_y(lane), x, wave(lag))
            x += rng.uniform(6.0, 8.5)
    # a lane change through the queue
    changer = traffic.vehicles[int(rng.integers(len(traffic.vehicles)))]
    y = changer.track.y
    lane_now = round(-y[0] / LANE - 0.5)
    target = 1 if lane_now != 1 else int(rng.choice([0, 2]))
    changer.track = Track.from_path(changer.track.x, _lane_change(t, y[0], layout.lane_y(target), duration * 0.3, 3.0))
    return _finish("stop_and_go", seed, rng, fps, frames, layout, ego, traffic)


def crossing(rng, duration, fps, seed):
    """Ego waits at a junction; cross traffic passes from the left camera through the front to the right."""
    frames = round(duration * fps)
    junction = rng.uniform(16, 20)
    layout = RoadLayout(same_lanes=2, opposite_lanes=1, crossing_x=junction)
    traffic = _Traffic(rng, frames, fps)
    t = traffic.t
    stop_at = junction - 9.0
    x_ego = np.minimum(_integrate(np.full(frames, 6.0), fps, stop_at - 12.0), stop_at)
    ego_speed = np.gradient(x_ego) * fps
    x_ego = _integrate(np.clip(ego_speed, 0, None), fps, stop_at - 12.0)
    ego = Track.from_path(x_ego, np.full(frames, layout.lane_y(1)))
    near_lane, far_lane = junction - 1.75, junction + 1.75
    start = rng.uniform(-45, -25)
    for i in range(int(rng.integers(3, 6))):  # left -> right along the near lane (negative y direction)
        speed = rng.uniform(7, 10)
        y0 = 25 + i * rng.uniform(14, 20) - start * 0.2
        traffic.add(np.full(frames, near_lane), y0 - speed * t, yaw0=-np.pi / 2)
    for _ in range(int(rng.integers(1, 3))):  # right -> left along the far lane
        speed = rng.uniform(7, 10)
        y0 = -rng.uniform(15, 45)
        traffic.add(np.full(frames, far_lane), y0 + speed * t, yaw0=np.pi / 2)
    traffic.lane_vehicle(layout.lane_y(0), stop_at - rng.uniform(9, 12), np.clip(ego_speed, 0, None))
    return _finish("crossing", seed, rng, fps, frames, layout, ego, traffic)


def identical_pair(rng, duration, fps, seed):
    """Two identical black sedans side by side overtake the ego (the paper's Fig. 5b)."""
    frames = round(duration * fps)
    layout = RoadLayout(same_lanes=3, opposite_lanes=1)
    traffic = _Traffic(rng, frames, fps)
    ego_speed = rng.uniform(9, 12)
    ego = _cruise(layout, frames, fps, ego_speed, 2)
    twin = VehicleAppearance.make(BodyType.SEDAN, VehicleStyle(PAINTS["black"]))
    speed = ego_speed + rng.uniform(3, 5)
    x0 = -rng.uniform(12, 20)
    traffic.lane_vehicle(layout.lane_y(1), x0, speed, appearance=twin)
    traffic.lane_vehicle(layout.lane_y(0), x0 + rng.uniform(-1.5, 1.5), speed, appearance=twin)
    for _ in range(int(rng.integers(1, 3))):
        traffic.lane_vehicle(layout.lane_y(int(rng.integers(0, 3))), rng.uniform(25, 60),
                             ego_speed + rng.uniform(-1, 1))
    traffic.lane_vehicle(layout.lane_y(-1), rng.uniform(40, 100), -rng.uniform(9, 13))
    return _finish("identical_pair", seed, rng, fps, frames, layout, ego, traffic)


SCENARIOS: dict[str, Callable[..., World]] = {
    "overtaken_left": overtaken_left,
    "overtaken_right": overtaken_right,
    "overtaking_left": overtaking_left,
    "overtaking_right": overtaking_right,
    "oncoming": oncoming,
    "parking_lot": parking_lot,
    "cut_in": cut_in,
    "stop_and_go": stop_and_go,
    "crossing": crossing,
    "identical_pair": identical_pair,
}


def make_world(scenario: str, seed: int, duration: float = 7.0, fps: float = 30.0) -> World:
    try:
        build = SCENARIOS[scenario]
    except KeyError:
        raise ValueError(f"unknown scenario {scenario!r} (known: {', '.join(SCENARIOS)})") from None
    rng = np.random.default_rng([seed, sum(map(ord, scenario))])
    return build(rng, duration, fps, seed)


def ego_scene_object(mesh, lighting: Lighting) -> SceneObject:
    colours = lighting.shade(mesh.colour, mesh.material, mesh.normal, 0.0, 1.0)
    return SceneObject(EGO_ID, mesh, np.eye(3), np.zeros(3), colours)


