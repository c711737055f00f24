"""The image "sides" the paper's association rules talk about, computed from the rig.

Paper Sec. 3.2: a new target on the outer side of the left (right) camera is matched only
within its own camera; elsewhere on the left/right camera it is matched with the front camera;
on the left (right) side of the front camera it is matched with the left (right) camera.

Beyond the paper: a wide fisheye rig's left and right cameras also share the ground behind the
ego, where the front camera does not look. When the rig shows that overlap (``rear_overlap``),
a new target on the outer side of one side camera is matched against the other side camera's
tracks on its outer side as well (``RULE_LEFT_RIGHT`` / ``RULE_RIGHT_LEFT``); the paper's own-camera
match stays.

Which image columns are "outer" or "left side" follows from where the cameras' ground
footprints overlap: a ground point (z = 0, within ``radius_m`` of the rig) seen by camera A
lies in A's overlap with B when B sees it too. Per image column of A we take the share of A's
ground points that B also sees and put the boundary where that share crosses one half (for
the front camera, where the shares of left and right are equal). Vehicles stand on the
ground, so a target's side is decided by the bottom centre of its box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from surround_reid_ros.core.geometry.rig import Rig

# surround_reid_msgs/GlobalTrack RULE_*
RULE_NONE, RULE_KNOWN, RULE_NEW_ID, RULE_SAME_CAMERA = 0, 1, 2, 3
RULE_LEFT_FRONT, RULE_FRONT_LEFT, RULE_FRONT_RIGHT, RULE_RIGHT_FRONT = 4, 5, 6, 7
RULE_LEFT_RIGHT, RULE_RIGHT_LEFT = 8, 9
OPPOSITE = {"left": ("right", RULE_LEFT_RIGHT), "right": ("left", RULE_RIGHT_LEFT)}


@dataclass(frozen=True)
class CameraRegions:
    """Column boundaries, pixels: front's left side is u < front_split_u (the rest its right side);
    the left camera's outer side is u < left_outer_u; the right camera's outer side is u > right_outer_u."""

    front_split_u: float
    left_outer_u: float
    right_outer_u: float
    rear_overlap: bool = False  # the outer sides of left and right see common ground (behind the ego)

    def outer(self, camera: str, u: float) -> bool:
        """Whether column u of the left or right camera is on its outer side."""
        if camera == "left":
            return u < self.left_outer_u
        if camera == "right":
            return u > self.right_outer_u
        return False

    def rule(self, camera: str, u: float) -> tuple[int, str]:
        """The paper's rule for a new target at column u of ``camera``: (RULE_*, camera to match against)."""
        if camera == "front":
            return (RULE_FRONT_LEFT, "left") if u < self.front_split_u else (RULE_FRONT_RIGHT, "right")
        if camera == "left":
            return (RULE_SAME_CAMERA, "left") if u < self.left_outer_u else (RULE_LEFT_FRONT, "front")
        if camera == "right":
            return (RULE_SAME_CAMERA, "right") if u > self.right_outer_u else (RULE_RIGHT_FRONT, "front")
        raise ValueError(f"unknown camera {camera!r} (front, left, right)")


def _ground_grid(radius_m: float, step_m: float) -> np.ndarray:
    xs = np.arange(-radius_m, radius_m + step_m / 2, step_m)
    gx, gy = np.meshgrid(xs, xs)
    keep = np.hypot(gx, gy) <= radius_m
    return np.stack([gx[keep], gy[keep], np.zeros(keep.sum())], axis=1)


def overlap_shares(rig: Rig, camera: str, other: str, radius_m: float = 15.0, step_m: float = 0.1,
                   theta_max_deg: float = 96.0, bins: int = 128) -> tuple[np.ndarray, np.ndarray]:
    """(column centres, share of ``camera``'s ground points in each column that ``other`` sees too)."""
    centre = np.mean([rig[c].translation for c in rig.names], axis=0) * [1, 1, 0]
    pts = _ground_grid(radius_m, step_m) + centre

    def seen(name: str) -> tuple[np.ndarray, np.ndarray]:
        cam = rig[name]
        uv, ok = cam.project(pts)
        p = cam.vehicle_to_camera(pts)
        theta = np.arctan2(np.hypot(p[:, 0], p[:, 1]), p[:, 2])
        return uv, ok & (theta < np.radians(theta_max_deg))

    uv, mine = seen(camera)
    _, theirs = seen(other)
    edges = np.linspace(0, rig[camera].width, bins + 1)
    total, _ = np.histogram(uv[mine, 0], edges)
    both, _ = np.histogram(uv[mine & theirs, 0], edges)
    return (edges[:-1] + edges[1:]) / 2, both / np.maximum(total, 1)


def regions_from_rig(rig: Rig, radius_m: float = 15.0, theta_max_deg: float = 96.0) -> CameraRegions:
    """The three boundaries from the rig's ground-footprint overlaps (see the module docstring)."""
    for name in ("front", "left", "right"):
        if name not in rig.names:
            raise ValueError(f"the rig has no {name} camera (has {', '.join(rig.names)})")
    cols, front_left = overlap_shares(rig, "front", "left", radius_m, theta_max_deg=theta_max_deg)
    _, front_right = overlap_shares(rig, "front", "right", radius_m, theta_max_deg=theta_max_deg)
    both = (front_left > 0) | (front_right > 0)
    diff = np.where(both, front_left - front_right, np.nan)
    sign_change = np.nonzero(np.diff(np.sign(np.nan_to_num(diff, nan=0.0))) < 0)[0]
    split = float(cols[sign_change[0]] + (cols[1] - cols[0]) / 2) if len(sign_change) else rig["front"].width / 2
    lcols, left_front = overlap_shares(rig, "left", "front", radius_m, theta_max_deg=theta_max_deg)
    inner = np.nonzero(left_front > 0.5)[0]
    left_outer = float(lcols[inner[0]]) if len(inner) else float(rig["left"].width)
    rcols, right_front = overlap_shares(rig, "right", "front", radius_m, theta_max_deg=theta_max_deg)
    inner = np.nonzero(right_front > 0.5)[0]
    right_outer = float(rcols[inner[-1]]) if len(inner) else 0.0
    lcols, left_right = overlap_shares(rig, "left", "right", radius_m, theta_max_deg=theta_max_deg)
    rear = bool((left_right[lcols < left_outer] > 0.5).any())
    return CameraRegions(split, left_outer, right_outer, rear)
