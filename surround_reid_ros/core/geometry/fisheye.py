"""A ray-based fisheye camera valid to the edge of the lens (well past 90 degrees off-axis).

OpenCV's fisheye model parametrises the image by tan(theta) and so stops at 90
degrees; automotive surround-view lenses see 95-112 degrees off-axis in the
image corners. Here every intrinsic form is reduced to one radial function
``rho(theta)`` (pixels from the principal point as a polynomial in the angle
between ray and optical axis), which is inverted numerically:

- WoodScape ``radial_poly``: rho = k1*t + k2*t^2 + k3*t^3 + k4*t^4, v scaled by aspect_ratio,
  principal point = (cx_offset + width/2 - 0.5, cy_offset + height/2 - 0.5).
- Kannala-Brandt as in sensor_msgs/CameraInfo (``distortion_model: equidistant``):
  rho = fx*(t + k1*t^3 + k2*t^5 + k3*t^7 + k4*t^9), v scaled by fy/fx.

Pixel coordinates follow OpenCV: (0, 0) is the centre of the top-left pixel.
The camera frame is the optical frame (z forward, x right, y down); the vehicle
frame is ISO 8855 (x forward, y left, z up, origin on the ground under the rear
axle). Extrinsics map camera to vehicle: p_vehicle = R @ p_camera + t.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

NEWTON_STEPS = 12


def _horner(coeffs: tuple[float, ...], x: np.ndarray) -> np.ndarray:
    """sum_i coeffs[i] x^i, as numpy's polyval computes it (same operations, same result), without
    its per-call overhead: the fisheye inverse calls this a dozen times per lifted point."""
    x = np.asarray(x, float)
    out = np.full_like(x, coeffs[-1])
    for c in coeffs[-2::-1]:
        out = out * x + c
    return out


def quaternion_xyzw_to_matrix(q: Any) -> np.ndarray:
    """Rotation matrix of a quaternion in scipy order [x, y, z, w]; normalised first."""
    x, y, z, w = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quaternion_xyzw(r: np.ndarray) -> np.ndarray:
    """Inverse of quaternion_xyzw_to_matrix (w >= 0), by the largest of the trace and the diagonal
    (Shepperd's method): signs from the off-diagonal terms alone were lost for half turns (w = 0),
    which /tf_static would have published for a camera so mounted."""
    m = np.asarray(r, float)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    k = int(np.argmax([trace, m[0, 0], m[1, 1], m[2, 2]]))
    if k == 0:
        w = np.sqrt(1.0 + trace) / 2
        q = np.array([(m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w), (m[1, 0] - m[0, 1]) / (4 * w), w])
    elif k == 1:
        x = np.sqrt(max(0.0, 1.0 + 2 * m[0, 0] - trace)) / 2
        q = np.array([x, (m[0, 1] + m[1, 0]) / (4 * x), (m[0, 2] + m[2, 0]) / (4 * x), (m[2, 1] - m[1, 2]) / (4 * x)])
    elif k == 2:
        y = np.sqrt(max(0.0, 1.0 + 2 * m[1, 1] - trace)) / 2
        q = np.array([(m[0, 1] + m[1, 0]) / (4 * y), y, (m[1, 2] + m[2, 1]) / (4 * y), (m[0, 2] - m[2, 0]) / (4 * y)])
    else:
        z = np.sqrt(max(0.0, 1.0 + 2 * m[2, 2] - trace)) / 2
        q = np.array([(m[0, 2] + m[2, 0]) / (4 * z), (m[1, 2] + m[2, 1]) / (4 * z), z, (m[1, 0] - m[0, 1]) / (4 * z)])
    q = q if q[3] >= 0 else -q
    return q / np.linalg.norm(q)


@dataclass(frozen=True)
class FisheyeIntrinsics:
    """Image size, principal point and the radial function rho(theta) of one lens."""

    width: int
    height: int
    cx: float
    cy: float
    aspect: float  # v scale relative to u (fy / fx)
    rho_coeffs: tuple[float, ...]  # rho(theta) in pixels, ascending powers of theta (index 0 = constant)
    model: str  # "radial_poly" (WoodScape) or "kannala_brandt"
    theta_max: float = field(default=0.0)  # largest angle the model is valid for (set in __post_init__)

    def __post_init__(self) -> None:
        if self.theta_max <= 0:
            object.__setattr__(self, "theta_max", self._valid_theta())

    # -- constructors ------------------------------------------------------------
    @classmethod
    def woodscape(cls, width: int, height: int, k: Any, cx_offset: float, cy_offset: float,
                  aspect_ratio: float = 1.0) -> FisheyeIntrinsics:
        k1, k2, k3, k4 = (float(v) for v in k)
        return cls(int(width), int(height), cx_offset + width / 2 - 0.5, cy_offset + height / 2 - 0.5,
                   float(aspect_ratio), (0.0, k1, k2, k3, k4), "radial_poly")

    @classmethod
    def kannala_brandt(cls, width: int, height: int, fx: float, fy: float, cx: float, cy: float,
                       d: Any) -> FisheyeIntrinsics:
        k1, k2, k3, k4 = (float(v) for v in d)
        coeffs = (0.0, fx, 0.0, fx * k1, 0.0, fx * k2, 0.0, fx * k3, 0.0, fx * k4)
        return cls(int(width), int(height), float(cx), float(cy), fy / fx, coeffs, "kannala_brandt")

    # -- the radial function -------------------------------------------------------
    def rho(self, theta: np.ndarray) -> np.ndarray:
        return _horner(self.rho_coeffs, theta)

    def drho(self, theta: np.ndarray) -> np.ndarray:
        return _horner(self._drho_coeffs, theta)

    @cached_property
    def _drho_coeffs(self) -> tuple[float, ...]:
        return tuple(float(c) for c in np.polynomial.polynomial.polyder(self.rho_coeffs))

    def _valid_theta(self) -> float:
        """Up to where rho keeps growing (one-to-one), capped just short of 180 degrees."""
        theta = np.linspace(0.0, np.pi - 1e-3, 4000)
        growing = self.drho(theta) > 0
        if not growing[0]:
            raise ValueError("rho(theta) must increase at theta = 0")
        stop = np.argmin(growing) if not growing.all() else len(theta)
        return float(theta[stop - 1])

    def theta_of_rho(self, rho: np.ndarray) -> np.ndarray:
        """Invert rho(theta) by Newton's method (rho is increasing on [0, theta_max])."""
        rho = np.asarray(rho, float)
        theta = np.clip(rho / self.rho_coeffs[1], 0.0, self.theta_max)
        for _ in range(NEWTON_STEPS):
            theta = np.clip(theta - (self.rho(theta) - rho) / self.drho(theta), 0.0, self.theta_max)
        return theta

    def rho_max(self) -> float:
        return float(self.rho(self.theta_max))

    # -- image edits -------------------------------------------------------------
    def cropped(self, left: int, top: int, width: int, height: int) -> FisheyeIntrinsics:
        """The same lens seen through a crop of the image: the principal point moves by the offset."""
        if left < 0 or top < 0 or left + width > self.width or top + height > self.height:
            raise ValueError(f"crop {width}x{height}+{left}+{top} is outside the {self.width}x{self.height} image")
        return replace(self, width=int(width), height=int(height), cx=self.cx - left, cy=self.cy - top)

    def scaled(self, width: int, height: int) -> FisheyeIntrinsics:
        """The same lens in the image resized to ``width`` x ``height``: every pixel length scales
        with the image (rho by the width's factor, the aspect by the ratio of the two), and pixel
        centres move as (x + 0.5) s - 0.5."""
        sx, sy = width / self.width, height / self.height
        return replace(self, width=int(width), height=int(height), cx=(self.cx + 0.5) * sx - 0.5,
                       cy=(self.cy + 0.5) * sy - 0.5, aspect=self.aspect * sy / sx,
                       rho_coeffs=tuple(c * sx for c in self.rho_coeffs))

    def fit_kannala_brandt(self) -> tuple[float, np.ndarray, float]:
        """Least-squares Kannala-Brandt (f, k1..k4) of this lens over the angles the image sees.

        Returns (f, k, max_error_px). Exact (up to rounding) for Kannala-Brandt lenses.
        """
        corners = np.array([[0, 0], [self.width - 1, 0], [0, self.height - 1], [self.width - 1, self.height - 1]])
        rho_corner = np.hypot(corners[:, 0] - self.cx, (corners[:, 1] - self.cy) / self.aspect).max()
        top = min(self.theta_max, float(self.theta_of_rho(np.array([rho_corner]))[0]))
        theta = np.linspace(0.0, top, 2000)
        basis = np.stack([theta ** p for p in (1, 3, 5, 7, 9)], axis=1)
        coef, *_ = np.linalg.lstsq(basis, self.rho(theta), rcond=None)
        error = float(np.abs(basis @ coef - self.rho(theta)).max())
        f = float(coef[0])
        return f, coef[1:] / f, error


@dataclass(frozen=True)
class FisheyeCamera:
    """One calibrated fisheye camera of the rig: intrinsics plus camera->vehicle pose."""

    name: str
    intrinsics: FisheyeIntrinsics
    rotation: np.ndarray  # (3, 3) camera -> vehicle
    translation: np.ndarray  # (3,) camera position in the vehicle frame, metres

    def __post_init__(self) -> None:
        object.__setattr__(self, "rotation", np.asarray(self.rotation, float).reshape(3, 3))
        object.__setattr__(self, "translation", np.asarray(self.translation, float).reshape(3))

    @property
    def width(self) -> int:
        return self.intrinsics.width

    @property
    def height(self) -> int:
        return self.intrinsics.height

    # -- constructors ----------------------------------------------------------------
    @classmethod
    def from_woodscape_json(cls, path: str | Path, name: str | None = None) -> FisheyeCamera:
        """A camera from a WoodScape calibration file (``radial_poly`` model)."""
        data = json.loads(Path(path).read_text())
        intr, extr = data["intrinsic"], data["extrinsic"]
        if intr.get("model", "radial_poly") != "radial_poly":
            raise ValueError(f"{path}: unsupported intrinsic model {intr.get('model')!r}")
        intrinsics = FisheyeIntrinsics.woodscape(
            intr["width"], intr["height"], (intr["k1"], intr["k2"], intr["k3"], intr["k4"]),
            intr["cx_offset"], intr["cy_offset"], intr.get("aspect_ratio", 1.0))
        return cls(name or data.get("name", Path(path).stem), intrinsics,
                   quaternion_xyzw_to_matrix(extr["quaternion"]), np.asarray(extr["translation"], float))

    @classmethod
    def from_camera_info(cls, msg: Any, extrinsics: tuple[Any, Any], name: str = "") -> FisheyeCamera:
        """A camera from a sensor_msgs/CameraInfo (equidistant = Kannala-Brandt k1..k4) and a pose.

        ``extrinsics`` is (rotation 3x3 or quaternion [x, y, z, w], translation): camera -> vehicle.
        """
        if msg.distortion_model not in ("equidistant", "kannala_brandt"):
            raise ValueError(f"camera_info distortion_model {msg.distortion_model!r} is not a fisheye model "
                             "(expected 'equidistant')")
        k = np.asarray(msg.k, float).reshape(3, 3)
        d = np.zeros(4)
        d[: min(4, len(msg.d))] = np.asarray(msg.d, float)[:4]
        intrinsics = FisheyeIntrinsics.kannala_brandt(msg.width, msg.height, k[0, 0], k[1, 1], k[0, 2], k[1, 2], d)
        rotation, translation = extrinsics
        rotation = np.asarray(rotation, float)
        if rotation.shape == (4,):
            rotation = quaternion_xyzw_to_matrix(rotation)
        return cls(name or msg.header.frame_id, intrinsics, rotation, np.asarray(translation, float))

    def camera_info_fields(self) -> dict[str, Any]:
        """The sensor_msgs/CameraInfo fields of this lens (Kannala-Brandt, ``equidistant``).

        A WoodScape lens is converted by a least-squares fit (see ``fit_kannala_brandt``;
        its worst error over the image is below a pixel on the real rig).
        """
        f, kb, _err = self.intrinsics.fit_kannala_brandt()
        fx, fy = f, f * self.intrinsics.aspect
        cx, cy = self.intrinsics.cx, self.intrinsics.cy
        return {
            "width": self.width, "height": self.height, "distortion_model": "equidistant",
            "d": [float(v) for v in kb],
            "k": [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            "r": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            "p": [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        }

    def to_camera_info(self, frame_id: str = "", stamp_ns: int = 0) -> Any:
        """sensor_msgs/CameraInfo (rclpy message) of ``camera_info_fields``."""
        from sensor_msgs.msg import CameraInfo

        msg = CameraInfo(**self.camera_info_fields())
        msg.header.frame_id = frame_id
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        return msg

    def with_intrinsics(self, intrinsics: FisheyeIntrinsics) -> FisheyeCamera:
        return replace(self, intrinsics=intrinsics)

    # -- frames -----------------------------------------------------------------------
    def vehicle_to_camera(self, points: np.ndarray) -> np.ndarray:
        return (np.asarray(points, float) - self.translation) @ self.rotation

    def camera_to_vehicle(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(points, float) @ self.rotation.T + self.translation

    # -- projection -------------------------------------------------------------------
    def project_camera(self, points_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels of camera-frame points, also outside the image; ``in_lens`` where theta <= theta_max."""
        p = np.asarray(points_cam, float)
        chi = np.hypot(p[..., 0], p[..., 1])
        theta = np.arctan2(chi, p[..., 2])
        rho = self.intrinsics.rho(theta)
        scale = np.divide(rho, chi, out=np.zeros_like(rho), where=chi > 1e-12)
        uv = np.stack([self.intrinsics.cx + scale * p[..., 0],
                       self.intrinsics.cy + scale * p[..., 1] * self.intrinsics.aspect], axis=-1)
        in_lens = (theta <= self.intrinsics.theta_max) & (np.linalg.norm(p, axis=-1) > 1e-9)
        return uv, in_lens

    def in_image(self, uv: np.ndarray) -> np.ndarray:
        u, v = uv[..., 0], uv[..., 1]
        return (u >= -0.5) & (v >= -0.5) & (u <= self.width - 0.5) & (v <= self.height - 0.5)

    def project(self, points_vehicle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) vehicle-frame points -> (uv (N, 2), valid (N,)): valid = within the lens and the image."""
        uv, in_lens = self.project_camera(self.vehicle_to_camera(points_vehicle))
        return uv, in_lens & self.in_image(uv)

    def pixel_to_ray(self, uv: np.ndarray, frame: str = "camera") -> np.ndarray:
        """Unit rays (N, 3) through pixels, in the camera frame (default) or the vehicle frame."""
        uv = np.asarray(uv, float)
        x = uv[..., 0] - self.intrinsics.cx
        y = (uv[..., 1] - self.intrinsics.cy) / self.intrinsics.aspect
        rho = np.hypot(x, y)
        theta = self.intrinsics.theta_of_rho(rho)
        s = np.divide(np.sin(theta), rho, out=np.zeros_like(rho), where=rho > 1e-12)
        rays = np.stack([s * x, s * y, np.cos(theta)], axis=-1)
        rays[rho > self.intrinsics.rho_max() + 1e-6] = np.nan  # beyond the lens
        if frame == "vehicle":
            return rays @ self.rotation.T
        if frame != "camera":
            raise ValueError(f"frame must be 'camera' or 'vehicle', got {frame!r}")
        return rays

    def pixel_to_ground(self, uv: np.ndarray) -> np.ndarray:
        """Where the pixels' rays meet the ground z = 0 (vehicle frame); NaN where they do not."""
        rays = self.pixel_to_ray(uv, frame="vehicle")
        dz = rays[..., 2]
        hits = dz < -1e-9
        s = np.where(hits, -self.translation[2] / np.where(hits, dz, -1.0), np.nan)
        return self.translation + s[..., None] * rays

    def ground_jacobian(self, ground_xy: np.ndarray) -> np.ndarray:
        """d(ground x, y)/d(u, v) at ground points (N, 2) -> (N, 2, 2), by central differences.

        How far a ground point moves per pixel of image error: the base of the
        distance-dependent uncertainty region of the spatial constraint.
        """
        pts = np.concatenate([np.asarray(ground_xy, float), np.zeros((len(ground_xy), 1))], axis=1)
        uv, _ = self.project(pts)
        steps = np.array([[0.5, 0.0], [0.0, 0.5]])
        moved = self.pixel_to_ground(np.stack([uv + steps[:, None], uv - steps[:, None]]))[..., :2]  # (2, 2, N, 2)
        return np.moveaxis(moved[0] - moved[1], 0, -1)  # (N, 2 ground, 2 pixel axes)


def image_scale(size: tuple[int, int], rig_size: tuple[int, int]) -> tuple[float, float] | None:
    """(sx, sy) of an image of ``size`` against the rig's calibration at ``rig_size`` when it is the
    same picture resized: both sides scaled by one factor, each rounded to whole pixels (the height
    the width's factor gives is within a pixel of the image's); None otherwise (a crop, another
    camera: its pixels fit no scaling of the lens)."""
    (w, h), (rw, rh) = size, rig_size
    if min(w, h, rw, rh) <= 0:
        return None
    if abs(w / rw * rh - h) > 1.0 and abs(h / rh * rw - w) > 1.0:
        return None
    return w / rw, h / rh


def lens_disagreement_px(camera: FisheyeCamera, other: FisheyeIntrinsics, grid: tuple[int, int] = (32, 18)) -> float:
    """How far apart two lens models put the same rays, in pixels: over a grid of ``camera``'s
    pixels inside its lens, each pixel's ray projected through ``other``, the largest distance
    from where it started (inf when the image sizes differ, or when the other lens does not see
    a ray this one does). A camera_info that came with the images, against the rig's calibration:
    the ground points come from the rig, so a disagreement of pixels is one of metres far out."""
    if (other.width, other.height) != (camera.width, camera.height):
        return math.inf
    u, v = np.meshgrid(np.linspace(0.0, camera.width - 1.0, grid[0]), np.linspace(0.0, camera.height - 1.0, grid[1]))
    uv = np.stack([u.ravel(), v.ravel()], axis=-1)
    rays = camera.pixel_to_ray(uv)
    inside = np.isfinite(rays).all(axis=1)
    if not inside.any():
        return math.inf
    uv_other, in_lens = camera.with_intrinsics(other).project_camera(rays[inside])
    if not in_lens.all():
        return math.inf
    return float(np.max(np.linalg.norm(uv_other - uv[inside], axis=1)))
