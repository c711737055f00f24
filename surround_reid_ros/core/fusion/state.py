"""What the fusion engine keeps per camera and counts: each global id's last observation in a
camera, each camera's map of local to global ids, and the engine's statistics."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from surround_reid_ros.core.fusion.spatial import GroundWheels


@dataclass
class Seen:
    stamp_ns: int
    wheels: GroundWheels
    velocity: np.ndarray  # m/s of the wheel midpoint (zeros until two observations)
    u: float = float("nan")  # box centre column at the last observation
    wheels_ns: int = -1  # when ``wheels`` were measured (stamp_ns also moves on frames without wheels)

    def predicted(self, stamp_ns: int, speed_sigma_mps: float) -> GroundWheels:
        """The wheels moved by the velocity to ``stamp_ns``, their uncertainty grown with the gap."""
        dt = max(0.0, (stamp_ns - self.wheels_ns) / 1e9)
        return self.wheels.moved(self.velocity * dt, (speed_sigma_mps * dt) ** 2)


@dataclass
class CameraState:
    local_to_global: dict[int, int] = field(default_factory=dict)
    seen: dict[int, Seen] = field(default_factory=dict)  # global id -> last observation in this camera
    gallery_age: dict[int, int] = field(default_factory=dict)  # local id -> frames since its last gallery feature
    provisional: dict[int, int] = field(default_factory=dict)  # local id with a new id -> frames since then
    ages: dict[int, int] = field(default_factory=dict)  # local id -> its track's age in the last frame
    last_stamp_ns: int = -1

    def live(self) -> set[int]:
        return set(self.local_to_global.values())

    def local_of(self) -> dict[int, int]:
        """Global id -> the local id of the track that holds it."""
        return {gid: lid for lid, gid in self.local_to_global.items()}


@dataclass
class FusionStats:
    frames: int = 0
    new_targets: int = 0
    inherited: int = 0
    reassigned: int = 0  # new ids replaced by an inherited one on a retry
    merged: int = 0  # ids of two cameras found to be one vehicle (track-to-track merge)
    relabelled: int = 0  # tracks that had brought another vehicle's id and took the right one
    new_ids: int = 0
    features: int = 0
    out_of_order: int = 0
    restarts: int = 0  # times every id map was dropped because the source started over
    tracker_restarts: int = 0  # times a camera's local ids were dropped because its tracker started over
    id_wraps: int = 0  # times the global ids ran past uint32 and started again at 1
    by_rule: dict[int, int] = field(default_factory=dict)
