"""Daylight: sun direction and strength, sky colour, and flat shading of faces by material."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from surround_reid_ros.lab.simulation.mesh import Material


@dataclass(frozen=True)
class Lighting:
    sun_direction: np.ndarray  # unit vector towards the sun, world frame
    sun: float  # direct light strength
    ambient: float  # sky light strength
    sky_top: tuple[float, float, float]  # BGR [0, 1]
    sky_horizon: tuple[float, float, float]
    asphalt: tuple[float, float, float]
    name: str = "day"

    @classmethod
    def random(cls, rng: np.random.Generator) -> Lighting:
        kind = rng.choice(["sunny", "hazy", "overcast", "low_sun"], p=[0.4, 0.25, 0.2, 0.15])
        elevation = {"sunny": rng.uniform(35, 65), "hazy": rng.uniform(30, 55), "overcast": rng.uniform(30, 60),
                     "low_sun": rng.uniform(8, 20)}[kind]
        azimuth = rng.uniform(0, 2 * np.pi)
        el = np.radians(elevation)
        direction = np.array([np.cos(el) * np.cos(azimuth), np.cos(el) * np.sin(azimuth), np.sin(el)])
        sun, ambient = {"sunny": (0.75, 0.45), "hazy": (0.5, 0.55), "overcast": (0.12, 0.8),
                        "low_sun": (0.65, 0.35)}[kind]
        top = {"sunny": (0.85, 0.55, 0.30), "hazy": (0.80, 0.70, 0.60), "overcast": (0.72, 0.72, 0.70),
               "low_sun": (0.75, 0.55, 0.45)}[kind]
        horizon = {"sunny": (0.95, 0.85, 0.75), "hazy": (0.88, 0.85, 0.82), "overcast": (0.82, 0.82, 0.80),
                   "low_sun": (0.65, 0.75, 0.90)}[kind]
        grey = rng.uniform(0.30, 0.42)
        asphalt = (grey, grey * rng.uniform(0.98, 1.02), grey * rng.uniform(0.98, 1.04))
        return cls(direction, sun, ambient, top, horizon, asphalt, str(kind))

    def shade(self, base: np.ndarray, materials: np.ndarray, normals: np.ndarray, in_shadow: float = 0.0,
              sun_factor: float = 1.0) -> np.ndarray:
        """uint8 BGR colours of faces (world-frame normals) in this light."""
        lambert = np.clip(normals @ self.sun_direction, 0.0, None)
        sky = 0.55 + 0.45 * np.clip(normals[:, 2], -1, 1)  # upward faces see more sky
        direct = self.sun * sun_factor * (1.0 - in_shadow)
        light = self.ambient * sky + direct * lambert
        colour = base * light[:, None]
        glass = materials == Material.GLASS
        if glass.any():
            reflect = (0.25 + 0.55 * np.clip(normals[glass, 2], 0, 1))[:, None] * np.array(self.sky_horizon)
            colour[glass] = 0.45 * colour[glass] + 0.5 * reflect * (0.6 + 0.4 * self.ambient)
        lights = (materials == Material.LIGHT_FRONT) | (materials == Material.LIGHT_REAR)
        colour[lights] = base[lights] * (0.55 + 0.35 * light[lights, None])
        return np.clip(colour * 255.0, 0, 255).astype(np.uint8)
