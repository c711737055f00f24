"""Ground-plane spatial constraint (paper Sec. 3.2, Eq. 6 and Fig. 7).

The wheel-ground keypoints of a target go to the ground plane (z = 0, vehicle frame) through
the camera model. Each lifted point carries a 2x2 covariance: the keypoint's pixel noise
pushed through the Jacobian d(ground)/d(pixel) of the camera model, plus an isotropic ground
term for what pixels do not explain (calibration, the slightly different contact points two
cameras see). The Jacobian grows with distance from the camera (a pixel covers more ground
far away, most near the horizon), so the uncertainty ellipse does too: Fig. 7's regions,
derived rather than drawn.

Beyond the paper: each camera sees the wheels of the vehicle side that faces it, and two
cameras can face opposite sides (a vehicle ahead and slightly left is seen on its right side by
the front camera and on its left side by the left one): their contact points are then a track
width apart although the vehicle is the same. With both wheels of a side lifted, the front-rear
line gives the heading, the camera's position tells which side it sees, and both points move
half a track width towards the vehicle's centre line (``half_track_m``): D_f and D_r then
compare the front and rear axle centres, the same points whichever side a camera sees. A target
with only one usable wheel keeps its contact point with half a track width of extra uncertainty.

When a camera's seen side is unclear, the comparison tries both.

Two observations of the same wheel are compatible when their difference lies inside the
joint ellipse: Mahalanobis d^2 = dx^T (S_a + S_b)^-1 dx <= ``gate_chi2`` (chi-square, 2 dof;
9.21 keeps 99 % of true pairs). A candidate is admissible when every wheel seen by both is.
D_K = D_f + D_r (when only one wheel pair is available, twice its distance) and
s2 = ln(1/D_K + 1). The paper measures D_f and D_r in metres and notes that the error grows with
distance from the camera, so that far targets need a looser standard than near ones; with
``normalised`` (the default, chosen by measurement) each distance is taken in units of its
uncertainty (sqrt of the Mahalanobis d^2), which is that standard made explicit: the same pair
of observations scores alike at 5 m and at 50 m. With ``normalised`` off, metres, as the paper.

Beyond the paper, the box centre's bearing: wheel points measure range poorly far away and, as the
trackers report them, are not steady across the line of sight either; a box centre's column is.
Each lifted target also gets a centre point on its box centre's bearing at the wheels' range, tight
across the bearing (its pixel noise through the camera model) and as loose as the wheels along it.
Two cameras' centre points agree only where their bearings cross near the wheels (the rig's
baseline makes that a triangulation); the larger of the wheels' and the centres' d^2 decides.

Beyond the paper, a target without a usable wheel point (mostly a sliver of a vehicle at the
image's left or right edge, whose wheels are outside the image) is placed on the ground by its
box's bottom centre, standing for both axle centres with ``box_ground_sigma_m`` of isotropic
uncertainty (about half a vehicle's length: how far the bottom centre of the visible part lies
from either axle). A box cut by the bottom border has no such point (its bottom is the image's).
The engine estimates no speed from such a point, and publishes no ground position for it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from surround_reid_ros.core.geometry.fisheye import FisheyeCamera
from surround_reid_ros.core.params import param

VIS_OCCLUDED, VIS_VISIBLE = 2, 3  # surround_reid_msgs/WheelKeypoint VISIBILITY_*
MIN_DISTANCE_M = 1e-3  # guard of ln(1/D + 1) as D -> 0
CUT_BORDER_PX = 4.0  # a box this close to the left or right image border is cut: its centre is no bearing


@dataclass(frozen=True)
class SpatialParams:
    pixel_sigma_px: float = param(1.5, "wheel point pixel noise: base (px)", unit="px", min=0.0)
    # ... plus this share of the box height. The camera trackers' wheel points lie 0.06-0.09 box
    # heights from the true ones at the median, 0.16-0.25 at p90 (train sequences); 0.07 did best
    # with the 4-frame track-to-track merge on 29 train sequences (docs/design/fusion.md).
    pixel_sigma_rel: float = param(0.07, "wheel point pixel noise: share of the box height", min=0.0)
    # isotropic ground-plane term (calibration, contact-point definition): 0.5 until the bearing term took over
    # the precision across the line of sight, 0.7 since (docs/design/fusion.md)
    ground_sigma_m: float = param(0.7, "isotropic ground uncertainty added to each lifted wheel point (m)",
                                       unit="m", min=0.0)
    gate_chi2: float = param(9.21, "Mahalanobis gate of the uncertainty region (chi-square, 2 dof)", min=0.0)
    max_range_m: float = param(100.0, "wheel points lifted farther than this from the camera are not used (m)",
                                      unit="m", min=0.0)
    speed_sigma_mps: float = param(3.0, "growth of a candidate's position uncertainty per second since seen (m/s)",
                                        unit="m/s", min=0.0)
    half_track_m: float = param(0.8, "half the track width: wheel contact points are moved to the axle centres (m; 0: "
                                     "off)", unit="m", min=0.0)
    normalised: bool = param(True, "D_K in units of the projection uncertainty instead of metres")
    # The box centre's bearing (beyond the paper; 0: off): its noise in pixels, base ... (1 and 0.2
    # chosen on train A / B, checked on C and the test split: docs/design/fusion.md)
    bearing_sigma_px: float = param(1.0, "box centre's bearing noise, base (px; 0: no bearing term): two cameras' "
                                         "tracks of one vehicle must also have bearings that cross near their wheels",
                                         unit="px", min=0.0)
    bearing_sigma_rel: float = param(0.2, "box centre's bearing noise: share of the box width", min=0.0)
    bearing_ground_sigma_m: float = param(0.25, "uncertainty across the bearing beyond the pixels' (silhouette centre "
                                                "vs footprint; m)", unit="m", min=0.0)
    # a target without wheel points: its box's bottom centre on the ground, with this uncertainty (0: off;
    # chosen on train A / B, checked on C: docs/design/fusion.md)
    box_ground_sigma_m: float = param(2.5, "a target without usable wheel points is placed at its box's bottom centre "
                                           "on the ground with this uncertainty (m; 0: off)", unit="m", min=0.0)


@dataclass(frozen=True)
class GroundWheels:
    """A target's wheel points on the ground: (2, 2) xy (front, rear), (2, 2, 2) covariances,
    (2,) which of them are usable; ``across``: for a target whose seen side is unclear, the unit
    vector across it (its axle centres lie half a track width to one side or the other of xy)."""

    xy: np.ndarray
    cov: np.ndarray
    ok: np.ndarray
    across: np.ndarray | None = None
    half_track_m: float = 0.0
    centre: np.ndarray | None = None  # (2,) on the box centre's bearing at the wheels' range ...
    centre_cov: np.ndarray | None = None  # ... (2, 2): tight across the bearing, the wheels' along it
    from_box: bool = False  # xy is the box's bottom centre, not wheel points (no wheel was usable)

    def hypotheses(self) -> list[np.ndarray]:
        """The (2, 2) axle-centre (or contact) points this observation may stand for."""
        if self.across is None:
            return [self.xy]
        shift = self.half_track_m * self.across
        return [self.xy + shift, self.xy - shift]

    @property
    def any(self) -> bool:
        return bool(self.ok.any())

    def position(self) -> np.ndarray:
        """Mean of the usable wheel points (NaN when none)."""
        return self.xy[self.ok].mean(axis=0) if self.any else np.full(2, np.nan)

    def moved(self, shift: np.ndarray, extra_var: float) -> GroundWheels:
        """Shifted by ``shift`` with ``extra_var`` (m^2) added to each covariance (prediction)."""
        extra = extra_var * np.eye(2)
        centre = None if self.centre is None else self.centre + shift
        centre_cov = None if self.centre_cov is None else self.centre_cov + extra
        return GroundWheels(self.xy + shift, self.cov + extra, self.ok, self.across, self.half_track_m, centre,
                            centre_cov, self.from_box)


def lift_wheels(camera: FisheyeCamera, wheels: np.ndarray, box_height: float, params: SpatialParams,
                box: np.ndarray | None = None) -> GroundWheels:
    """Wheel points (2, 3) rows (u, v, visibility) of one target -> GroundWheels; with its ``box``
    and ``bearing_sigma_px`` on, also the centre point on the box centre's bearing; with no usable
    wheel point, its ``box`` and ``box_ground_sigma_m`` on, the box's bottom centre."""
    wheels = np.asarray(wheels, float).reshape(2, 3)
    uv = wheels[:, :2]
    usable = np.isin(wheels[:, 2], (VIS_VISIBLE, VIS_OCCLUDED)) & np.isfinite(uv).all(axis=1)
    ground = camera.pixel_to_ground(np.where(usable[:, None], uv, camera.intrinsics.cx))[:, :2]
    usable &= _on_ground(camera, ground, params)
    if not usable.any() and box is not None and params.box_ground_sigma_m > 0:
        placed = _box_ground(camera, np.asarray(box, float), box_height, params)
        if placed is not None:
            return placed
    xy = np.where(usable[:, None], ground, 0.0)
    cov = np.tile(np.eye(2) * 1e6, (2, 1, 1))
    if usable.any():
        cov[usable] = _ground_cov(camera, xy[usable], box_height, params)
    across = None
    if params.half_track_m > 0 and usable.all():
        xy, across = to_axle_centres(xy, camera.translation[:2], params.half_track_m)
    elif params.half_track_m > 0:
        cov[usable] += params.half_track_m**2 * np.eye(2)  # one wheel: no heading, the side is unknown
    centre = centre_cov = None
    if params.bearing_sigma_px > 0 and box is not None and usable.any():
        centre, centre_cov = _bearing_centre(camera, np.asarray(box, float), xy[usable], cov[usable],
                                             across is not None, params)
    return GroundWheels(xy, cov, usable, across, params.half_track_m, centre, centre_cov)


def _box_ground(camera: FisheyeCamera, box: np.ndarray, box_height: float,
                params: SpatialParams) -> GroundWheels | None:
    """The box's bottom centre lifted to the ground as both axle centres of a target whose wheel
    points are not usable; None where the box is cut by the bottom border, or its bottom centre
    does not reach the ground within ``max_range_m``."""
    if not np.isfinite(box).all() or box[3] >= camera.height - CUT_BORDER_PX:
        return None
    point = camera.pixel_to_ground(np.array([[0.5 * (box[0] + box[2]), box[3]]]))[:, :2]
    if not _on_ground(camera, point, params)[0]:
        return None
    cov = _ground_cov(camera, point, box_height, params, params.box_ground_sigma_m)
    return GroundWheels(np.repeat(point, 2, axis=0), np.repeat(cov, 2, axis=0), np.ones(2, bool), None,
                        params.half_track_m, from_box=True)


def _on_ground(camera: FisheyeCamera, ground: np.ndarray, params: SpatialParams) -> np.ndarray:
    """Which lifted points (N, 2) met the ground within ``max_range_m`` of the camera."""
    hit = np.isfinite(ground).all(axis=1)
    reach = np.linalg.norm(np.where(hit[:, None], ground, np.inf) - camera.translation[:2], axis=1)
    return hit & (reach <= params.max_range_m)


def _ground_cov(camera: FisheyeCamera, xy: np.ndarray, box_height: float, params: SpatialParams,
                extra_sigma_m: float = 0.0) -> np.ndarray:
    """(N, 2, 2) covariances of ground points (N, 2) lifted from pixels: the pixel noise (grown with
    the box height) through the camera model's Jacobian, plus the isotropic ground term and
    ``extra_sigma_m``."""
    jac = camera.ground_jacobian(xy)
    sigma = params.pixel_sigma_px + params.pixel_sigma_rel * max(box_height, 0.0)
    return sigma**2 * jac @ jac.transpose(0, 2, 1) + (params.ground_sigma_m**2 + extra_sigma_m**2) * np.eye(2)


def _bearing_centre(camera: FisheyeCamera, box: np.ndarray, points: np.ndarray, covs: np.ndarray, two_sides: bool,
                    params: SpatialParams) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The point on the box centre's bearing (horizontal direction of its ray from the camera) at the
    range of the wheels' mean, and its covariance: along the bearing the wheels' own (range is what
    wheel points measure worst), across it the bearing's pixel noise through the camera model (a
    box centre is a steadier column than a wheel point) plus ``bearing_ground_sigma_m``. Two cameras'
    centre points then meet only where their bearings cross near the wheels: a wide-baseline
    triangulation. None for a box cut by the left or right image border (its centre is not the
    vehicle's)."""
    if box[0] <= CUT_BORDER_PX or box[2] >= camera.width - CUT_BORDER_PX:
        return None, None
    uc, vc = 0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3])
    steps = np.array([[0.0, 0.0], [0.5, 0.0], [-0.5, 0.0], [0.0, 0.5], [0.0, -0.5]])
    rays = camera.pixel_to_ray(np.array([uc, vc]) + steps, frame="vehicle")[:, :2]
    norms = np.linalg.norm(rays, axis=1)
    if not np.isfinite(rays).all() or (norms < 1e-6).any():
        return None, None
    dirs = rays / norms[:, None]
    bearing = dirs[0]
    # radians of bearing per pixel of noise in u and v (at the image's edges bearing turns with v too)
    per_px = float(np.hypot(*(np.arccos(np.clip(dirs[i] @ dirs[i + 1], -1.0, 1.0)) for i in (1, 3))))
    origin = camera.translation[:2]
    reach = float((points.mean(axis=0) - origin) @ bearing)
    if reach <= 0:
        return None, None
    across = np.array([-bearing[1], bearing[0]])
    along_var = float(bearing @ covs.mean(axis=0) @ bearing) + (params.half_track_m**2 if two_sides else 0.0)
    sigma_px = params.bearing_sigma_px + params.bearing_sigma_rel * float(box[2] - box[0])
    across_var = (reach * per_px * sigma_px) ** 2 + params.bearing_ground_sigma_m**2
    cov = along_var * np.outer(bearing, bearing) + across_var * np.outer(across, across)
    return origin + reach * bearing, cov


def to_axle_centres(wheels_xy: np.ndarray, camera_xy: np.ndarray,
                    half_track_m: float) -> tuple[np.ndarray, np.ndarray | None]:
    """(front, rear) contact points of the side a camera sees -> the front and rear axle centres.

    The camera sees the side it stands beside. When it stands less than a track width from the
    side line's extension, it may be inside the vehicle's width band (a vehicle seen nose- or
    tail-on) where either side fits: the points stay and the unit vector across the vehicle is
    returned, so that a comparison can try both sides.
    """
    heading = wheels_xy[0] - wheels_xy[1]
    length = float(np.linalg.norm(heading))
    if length < 1e-6:
        return wheels_xy, None
    left = np.array([-heading[1], heading[0]]) / length  # the vehicle's left, perpendicular to its heading
    offset = float((camera_xy - wheels_xy.mean(axis=0)) @ left)
    if abs(offset) < 2 * half_track_m:
        return wheels_xy, left
    return wheels_xy - np.sign(offset) * half_track_m * left, None


@dataclass(frozen=True)
class SpatialMatch:
    d_k: float  # D_f + D_r, metres (NaN: no wheel seen by both)
    s2: float  # ln(1/D_K + 1) (NaN when d_k is)
    admissible: bool  # inside the uncertainty region (True when there is nothing to check)
    mahalanobis2: float  # the largest d^2 of the compared wheels

    @property
    def available(self) -> bool:
        return bool(np.isfinite(self.d_k))


def compare(a: GroundWheels, b: GroundWheels, params: SpatialParams) -> SpatialMatch:
    """D_K, s2 and the admissibility of two targets' lifted wheels."""
    both = a.ok & b.ok
    if not both.any():
        return SpatialMatch(float("nan"), float("nan"), True, float("nan"))
    inverse = np.linalg.inv(a.cov[both] + b.cov[both])
    best: tuple[float, float, float] | None = None
    scale = 2 / int(both.sum())  # D_K = D_f + D_r; twice the one distance when only one wheel pair is seen
    for pa in a.hypotheses():  # a target seen nose- or tail-on: the side that fits best
        for pb in b.hypotheses():
            diff = pa[both] - pb[both]
            m2 = np.einsum("ni,nij,nj->n", diff, inverse, diff)
            d_k = float(np.linalg.norm(diff, axis=1).sum() * scale)
            d_norm = float(np.sqrt(m2).sum() * scale)
            if best is None or d_norm < best[1]:
                best = (d_k, d_norm, float(m2.max()))
    d_k, d_norm, m2_max = best
    if a.centre is not None and b.centre is not None:  # the bearings must cross near the wheels too
        diff = a.centre - b.centre
        m2_max = max(m2_max, float(diff @ np.linalg.solve(a.centre_cov + b.centre_cov, diff)))
    s2 = float(np.log(1.0 / max(d_norm if params.normalised else d_k, MIN_DISTANCE_M) + 1.0))
    return SpatialMatch(d_k, s2, m2_max <= params.gate_chi2, m2_max)


def mahalanobis_all(a: list[GroundWheels], b: list[GroundWheels]) -> np.ndarray:
    """``compare(a_i, b_j).mahalanobis2`` for every pair at once, (len(a), len(b)); NaN where no
    wheel is seen by both. The same side hypotheses and the same choice among them (least
    normalised D_K) as ``compare``, for the track-to-track merge that tests every pair each frame."""
    def points(ws: list[GroundWheels]) -> np.ndarray:  # (n, 2 hypotheses, 2 wheels, 2)
        shift = np.stack([w.half_track_m * w.across if w.across is not None else np.zeros(2) for w in ws])
        xy = np.stack([w.xy for w in ws])
        return np.stack([xy + shift[:, None], xy - shift[:, None]], axis=1)

    both = np.stack([w.ok for w in a])[:, None] & np.stack([w.ok for w in b])[None]  # (A, B, 2)
    s = np.stack([w.cov for w in a])[:, None] + np.stack([w.cov for w in b])[None]  # (A, B, 2, 2, 2)
    det = s[..., 0, 0] * s[..., 1, 1] - s[..., 0, 1] * s[..., 1, 0]
    inverse = np.stack([np.stack([s[..., 1, 1], -s[..., 0, 1]], -1), np.stack([-s[..., 1, 0], s[..., 0, 0]], -1)],
                       -2) / det[..., None, None]
    diff = points(a)[:, None, :, None] - points(b)[None, :, None, :]  # (A, B, ha, hb, 2, 2)
    m2 = np.einsum("abhkwi,abwij,abhkwj->abhkw", diff, inverse, diff)
    mask = both[:, :, None, None, :]
    d_norm = np.where(mask, np.sqrt(np.maximum(m2, 0.0)), 0.0).sum(axis=-1)  # (A, B, ha, hb)
    m2_max = np.where(mask, m2, -np.inf).max(axis=-1)
    flat = d_norm.reshape(*d_norm.shape[:2], -1)
    best = np.take_along_axis(m2_max.reshape(flat.shape), flat.argmin(axis=-1)[..., None], axis=-1)[..., 0]
    has_a = np.array([w.centre is not None for w in a])
    has_b = np.array([w.centre is not None for w in b])
    if has_a.any() and has_b.any():
        ca = np.stack([w.centre if w.centre is not None else np.zeros(2) for w in a])
        cb = np.stack([w.centre if w.centre is not None else np.zeros(2) for w in b])
        sa = np.stack([w.centre_cov if w.centre_cov is not None else np.eye(2) for w in a])
        sb = np.stack([w.centre_cov if w.centre_cov is not None else np.eye(2) for w in b])
        sc = sa[:, None] + sb[None]  # (A, B, 2, 2)
        dc = ca[:, None] - cb[None]
        m2c = np.einsum("abi,abij,abj->ab", dc, np.linalg.inv(sc), dc)
        best = np.where(has_a[:, None] & has_b[None], np.maximum(best, m2c), best)
    best[~both.any(axis=-1)] = np.nan
    return best
