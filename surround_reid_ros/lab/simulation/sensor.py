"""What the camera does to the rendered scene: sky and road behind everything, lens shading
and the dark corners outside the image circle, auto-exposure that lags the scene,
white balance, sensor noise and JPEG compression."""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from surround_reid_ros.core.geometry import FisheyeCamera
from surround_reid_ros.lab.simulation.lighting import Lighting

NOISE_BANK = 6
_RAYS: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def camera_rays(camera: FisheyeCamera) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel rays (camera frame, vehicle frame) of a camera, computed once per lens and pose."""
    intr = camera.intrinsics
    key = (intr.width, intr.height, intr.cx, intr.cy, intr.aspect, intr.rho_coeffs, camera.rotation.tobytes())
    if key not in _RAYS:
        u, v = np.meshgrid(np.arange(intr.width, dtype=float), np.arange(intr.height, dtype=float))
        rays_cam = camera.pixel_to_ray(np.stack([u, v], -1).reshape(-1, 2))
        if len(_RAYS) > 8:
            _RAYS.clear()
        _RAYS[key] = (rays_cam, rays_cam @ camera.rotation.T)
    return _RAYS[key]


@dataclass
class CameraSensor:
    camera: FisheyeCamera
    lighting: Lighting
    rng: np.random.Generator
    theta_circle: float = np.radians(97.0)  # the lens' image circle: darker and then black beyond
    jpeg_quality: int = 85
    target_level: float = 118.0
    adapt_rate: float = 0.12  # share of the exposure error corrected per frame (AE lag)
    blur_sigma: float = 0.7  # lens point spread, pixels
    base: np.ndarray = field(init=False)
    outside: np.ndarray = field(init=False)  # pixels outside the image circle (no object can be seen there)

    def __post_init__(self) -> None:
        h, w = self.camera.height, self.camera.width
        rays_cam, rays = camera_rays(self.camera)
        theta = np.arccos(np.clip(rays_cam[:, 2], -1, 1))
        self.base = self._sky_and_road(rays).reshape(h, w, 3)
        edge = np.clip((self.theta_circle - theta) / np.radians(2.5), 0, 1)
        vignette = (0.62 + 0.38 * np.cos(np.clip(theta, 0, np.pi / 2) * 0.95) ** 2) * edge
        self.shading = np.repeat((vignette * 255).astype(np.uint8).reshape(h, w, 1), 3, axis=2)
        self.outside = (theta > self.theta_circle - np.radians(1.0)).reshape(h, w)
        self.gain = float(self.rng.uniform(0.9, 1.1))
        self.white = self.rng.uniform(0.95, 1.05, 3)
        noise = self.rng.normal(0, self.rng.uniform(1.5, 3.0), (NOISE_BANK, h, w, 3))
        self._noise_pos = np.clip(noise, 0, 255).astype(np.uint8)
        self._noise_neg = np.clip(-noise, 0, 255).astype(np.uint8)

    def _sky_and_road(self, rays: np.ndarray) -> np.ndarray:
        light = self.lighting
        up = rays[:, 2]
        elevation = np.clip(up, 0, 1) ** 0.6
        sky = (np.array(light.sky_horizon) * (1 - elevation[:, None]) + np.array(light.sky_top) * elevation[:, None])
        glow = np.clip(rays @ light.sun_direction, 0, 1) ** 24 * 0.5 * light.sun
        sky = sky + glow[:, None]
        # the road: asphalt lit by sky and sun, fading to haze towards the horizon
        dist = np.where(up < -1e-3, self.camera.translation[2] / np.maximum(-up, 1e-3), 1e4)
        haze = np.clip(dist / 180.0, 0, 1)[:, None]
        road_light = light.ambient + light.sun * max(0.0, float(light.sun_direction[2]))
        grain = self.rng.normal(0, 0.018, len(rays))[:, None] + self.rng.normal(0, 0.01, (len(rays), 3))
        road = np.array(light.asphalt) * road_light * (1 + grain * np.clip(1 - haze * 3, 0, 1))
        road = road * (1 - haze) + np.array(light.sky_horizon) * 0.8 * haze
        colour = np.where((up < -1e-3)[:, None], road, sky)
        return np.clip(colour * 255, 0, 255).astype(np.uint8)

    def canvas(self) -> np.ndarray:
        return self.base.copy()

    def expose(self, image: np.ndarray) -> np.ndarray:
        """Apply the lens' blur and shading, auto-exposure (updated from this frame), white balance and
        noise, in place. The blur (a point spread of about one pixel, as a real fisheye's) is also what
        smooths the rasteriser's hard polygon edges."""
        cv2.GaussianBlur(image, (3, 3), self.blur_sigma, dst=image)
        small = cv2.resize(image, (64, 36), interpolation=cv2.INTER_AREA)
        level = float(small.mean()) * self.gain + 1e-3
        self.gain *= (self.target_level / level) ** self.adapt_rate * float(np.exp(self.rng.normal(0, 0.01)))
        self.gain = float(np.clip(self.gain, 0.35, 3.0))
        cv2.multiply(image, self.shading, dst=image, scale=1.0 / 255)
        x = np.arange(256, dtype=float)
        lut = np.stack([np.clip(255 * ((x / 255 * self.gain * wb) ** 0.95), 0, 255) for wb in self.white], axis=-1)
        cv2.LUT(image, lut.astype(np.uint8).reshape(256, 1, 3), dst=image)
        k = int(self.rng.integers(NOISE_BANK))
        cv2.add(image, self._noise_pos[k], dst=image)
        cv2.subtract(image, self._noise_neg[k], dst=image)
        return image

    def encode(self, image: np.ndarray) -> bytes:
        ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(self.jpeg_quality)])
        if not ok:
            raise RuntimeError("JPEG encoding failed")
        return data.tobytes()
