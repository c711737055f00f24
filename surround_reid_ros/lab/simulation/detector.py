"""A simulated vehicle detector: ground truth turned into detections with the errors a real
fisheye detector makes, each governed by a documented parameter.

- Misses: the probability of detecting a vehicle falls with occlusion, truncation and
  small size; misses persist (a missed vehicle tends to stay missed for a few frames).
- Box jitter: temporally correlated noise whose size grows with the box and towards the
  image border, where fisheye distortion is strongest.
- False positives: a Poisson number per frame, each living a few frames, placed and sized
  like vehicles on the ground (and so plausible to a tracker).
- Keypoints: wheel-ground points with pixel noise; occluded wheels are still estimated,
  with more noise and low confidence; wheels outside the image are not reported.
- Class: body type to detector class, with a small confusion rate.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from surround_reid_ros.lab.simulation.ground_truth import VIS_OCCLUDED, VIS_OUTSIDE, VIS_VISIBLE, ObjectTruth

CLASS_CAR, CLASS_VAN, CLASS_TRUCK = 1, 2, 3
BODY_TO_CLASS = {1: CLASS_CAR, 2: CLASS_CAR, 3: CLASS_CAR, 4: CLASS_VAN, 5: CLASS_TRUCK}


@dataclass(frozen=True)
class DetectorParams:
    p_detect: float = 0.97  # detection probability of a fully visible, large vehicle
    occlusion_power: float = 0.8  # p *= visible_fraction ** occlusion_power
    truncation_drop: float = 0.6  # p *= 1 - truncation_drop * truncation**2
    small_box_px: float = 18.0  # boxes smaller than this (shorter side) are found less often
    miss_persistence: float = 0.55  # chance that a miss repeats in the next frame
    jitter_base_px: float = 0.6  # box corner noise: base ...
    jitter_rel: float = 0.025  # ... plus this share of the box size ...
    jitter_border: float = 1.5  # ... times (1 + jitter_border * (distance from centre / half diagonal)^2)
    jitter_memory: float = 0.7  # AR(1) coefficient of the jitter from frame to frame
    fp_rate: float = 0.06  # new false positives per frame and camera
    fp_life: tuple[int, int] = (1, 6)  # frames a false positive lives
    kp_noise_px: float = 1.5  # wheel point noise: base ...
    kp_noise_rel: float = 0.03  # ... plus this share of the box height
    kp_occluded_factor: float = 3.0  # noise multiplier for occluded wheels
    class_confusion: float = 0.03


@dataclass
class Detection:
    box: tuple[float, float, float, float]
    class_id: int
    score: float
    front: tuple[float, float, float, int]  # u, v, confidence, visibility
    rear: tuple[float, float, float, int]
    source_id: int  # ground-truth id, -1 for a false positive (for analysis only; not published)


@dataclass
class _FalsePositive:
    box: np.ndarray
    velocity: np.ndarray
    frames_left: int


@dataclass
class SimulatedDetector:
    width: int
    height: int
    rng: np.random.Generator
    params: DetectorParams = field(default_factory=DetectorParams)
    _missed: set[int] = field(default_factory=set)
    _jitter: dict[int, np.ndarray] = field(default_factory=dict)
    _false: list[_FalsePositive] = field(default_factory=list)

    def detect(self, truths: list[ObjectTruth]) -> list[Detection]:
        p = self.params
        out: list[Detection] = []
        centre = np.array([self.width / 2, self.height / 2])
        half_diag = float(np.hypot(*centre))
        for t in truths:
            box = np.array(t.box, float)
            size = box[2:] - box[:2]
            prob = p.p_detect * t.visible_fraction ** p.occlusion_power * (1 - p.truncation_drop * t.truncation ** 2)
            prob *= min(1.0, (min(size) / p.small_box_px) ** 1.5)
            if t.object_id in self._missed:
                prob = min(prob, 1.0 - p.miss_persistence)
            if self.rng.random() >= prob:
                self._missed.add(t.object_id)
                continue
            self._missed.discard(t.object_id)
            mid = (box[:2] + box[2:]) / 2
            border = 1 + p.jitter_border * (np.linalg.norm(mid - centre) / half_diag) ** 2
            sigma = (p.jitter_base_px + p.jitter_rel * np.repeat(size, 1).mean()) * border
            fresh = self.rng.normal(0, sigma, 4)
            prev = self._jitter.get(t.object_id)
            noise = fresh if prev is None else p.jitter_memory * prev + np.sqrt(1 - p.jitter_memory ** 2) * fresh
            self._jitter[t.object_id] = noise
            noisy = box + noise
            noisy = np.array([min(noisy[0], noisy[2] - 2), min(noisy[1], noisy[3] - 2), noisy[2], noisy[3]])
            noisy = np.clip(noisy, [0, 0, 0, 0], [self.width, self.height, self.width, self.height])
            if noisy[2] - noisy[0] < 2 or noisy[3] - noisy[1] < 2:
                continue
            kp_sigma = p.kp_noise_px + p.kp_noise_rel * size[1]
            class_id = BODY_TO_CLASS.get(t.body_type, CLASS_CAR)
            if self.rng.random() < p.class_confusion:
                class_id = int(self.rng.choice([c for c in (CLASS_CAR, CLASS_VAN, CLASS_TRUCK) if c != class_id]))
            score = float(np.clip(0.55 + 0.4 * t.visible_fraction * (1 - t.truncation) + self.rng.normal(0, 0.05),
                                  0.05, 0.99))
            front, rear = self._keypoint(t.front_wheel, kp_sigma), self._keypoint(t.rear_wheel, kp_sigma)
            out.append(Detection(tuple(float(v) for v in noisy), class_id, score, front, rear, t.object_id))
        out.extend(self._false_positives())
        order = self.rng.permutation(len(out))  # detectors report in no particular order
        return [out[i] for i in order]

    def _keypoint(self, wheel, sigma: float) -> tuple[float, float, float, int]:
        if wheel.visibility == VIS_OUTSIDE:
            return (0.0, 0.0, 0.0, VIS_OUTSIDE)
        factor = self.params.kp_occluded_factor if wheel.visibility == VIS_OCCLUDED else 1.0
        u, v = np.array([wheel.u, wheel.v]) + self.rng.normal(0, sigma * factor, 2)
        conf = float(np.clip((0.9 if wheel.visibility == VIS_VISIBLE else 0.4) + self.rng.normal(0, 0.05), 0, 1))
        return (float(u), float(v), conf, int(wheel.visibility))

    def _false_positives(self) -> list[Detection]:
        p = self.params
        for _ in range(self.rng.poisson(p.fp_rate)):
            w = self.rng.uniform(25, 180)
            h = w * self.rng.uniform(0.45, 0.9)
            x = self.rng.uniform(0, self.width - w)
            y = self.rng.uniform(self.height * 0.25, self.height * 0.85 - h)
            life = int(self.rng.integers(p.fp_life[0], p.fp_life[1] + 1))
            self._false.append(_FalsePositive(np.array([x, y, x + w, y + h]), self.rng.normal(0, 2, 2), life))
        out = []
        for fp in self._false:
            fp.box = fp.box + np.tile(fp.velocity, 2) + self.rng.normal(0, 1.0, 4)
            fp.frames_left -= 1
            b = np.clip(fp.box, 0, [self.width, self.height, self.width, self.height])
            if b[2] - b[0] > 4 and b[3] - b[1] > 4:
                score = float(self.rng.uniform(0.3, 0.6))
                wheel_v = float(b[3])
                out.append(Detection(tuple(float(v) for v in b), CLASS_CAR, score,
                                     (float(b[0] + 0.2 * (b[2] - b[0])), wheel_v, 0.3, VIS_VISIBLE),
                                     (float(b[0] + 0.8 * (b[2] - b[0])), wheel_v, 0.3, VIS_VISIBLE), -1))
        self._false = [fp for fp in self._false if fp.frames_left > 0]
        return out
