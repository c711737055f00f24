"""A small synthetic bag in the topic contract, for plumbing tests and the platform demo.

It is NOT the surround-view simulator (that renders vehicles through the real
fisheye rig): here each camera sees flat coloured boxes sliding across a grey
image, with detections and ground truth taken from the same boxes, so every
topic, type, stamp and header of the contract is exercised with real JPEGs.
Camera info describes an ideal equidistant fisheye (D = 0) of the image size, or, at a size the
package ships a rig for (1280x720, 1280x966) or one its 1280x720 picture resizes to (640x360),
that rig's calibration, which the graph's sensor monitor checks camera_info against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from surround_reid_ros.core.geometry.fisheye import image_scale
from surround_reid_ros.core.geometry.rig import Rig, load_rig, shipped_rig_file
from surround_reid_ros.ros.bags import messages as msgs
from surround_reid_ros.ros.bags.bag import BagWriter
from surround_reid_ros.ros.topics import (
    CAMERAS,
    camera_info_topic,
    detections_topic,
    ground_truth_topic,
    image_topic,
    lookup,
    optical_frame,
)

BASE_STAMP_NS = 1_700_000_000_000_000_000  # fixed epoch so that bags are reproducible


@dataclass(frozen=True)
class PatternBagInfo:
    path: Path
    frames: int
    cameras: tuple[str, ...]
    messages: int


def _box_track(rng: np.random.Generator, width: int, height: int) -> tuple[float, float, float, float, float]:
    w = rng.uniform(0.12, 0.3) * width
    h = w * rng.uniform(0.5, 0.9)
    y = rng.uniform(0.35, 0.95) * height - h
    speed = rng.uniform(-0.35, 0.35) * width  # px / s
    x0 = rng.uniform(0, width - w)
    return x0, y, w, h, speed


def write_pattern_bag(
    out: str | Path,
    duration_s: float = 3.0,
    fps: float = 30.0,
    size: tuple[int, int] = (640, 480),
    cameras: tuple[str, ...] = CAMERAS,
    vehicles_per_camera: int = 3,
    seed: int = 0,
) -> PatternBagInfo:
    width, height = size
    rng = np.random.default_rng(seed)
    period_ns = round(1e9 / fps)
    frames = max(1, round(duration_s * fps))
    tracks = {cam: [_box_track(rng, width, height) for _ in range(vehicles_per_camera)] for cam in cameras}
    colours = {cam: [tuple(int(c) for c in rng.integers(30, 255, 3)) for _ in range(vehicles_per_camera)]
               for cam in cameras}
    f = width / math.pi  # equidistant: r = f * theta, 180 degrees across the image width
    synthetic = {"width": width, "height": height, "distortion_model": "equidistant", "d": [0.0] * 4,
                 "k": [f, 0, width / 2, 0, f, height / 2, 0, 0, 1], "r": [1, 0, 0, 0, 1, 0, 0, 0, 1],
                 "p": [f, 0, width / 2, 0, 0, f, height / 2, 0, 0, 0, 1, 0]}
    # at a size the package ships a rig for, that rig's calibration: the graph's sensor monitor
    # checks camera_info against it, and a plumbing bag should not make it warn
    rig = _rig_for((width, height))
    fields = {cam: rig[cam].camera_info_fields() if rig is not None and cam in rig.names else synthetic
              for cam in cameras}
    messages = 0
    with BagWriter(out) as bag:
        for cam in cameras:
            for topic in (image_topic(cam), camera_info_topic(cam), detections_topic(cam), ground_truth_topic(cam)):
                bag.add_topic(topic, lookup(topic).msgtype)
        for k in range(frames):
            stamp = BASE_STAMP_NS + k * period_ns
            t = k / fps
            for ci, cam in enumerate(cameras):
                hdr = msgs.header(stamp, optical_frame(cam))
                image = np.full((height, width, 3), 90, np.uint8)
                cv2.line(image, (0, int(0.55 * height)), (width, int(0.55 * height)), (200, 200, 200), 2)
                detections, objects = [], []
                for vi, (x0, y, w, h, speed) in enumerate(tracks[cam]):
                    x = (x0 + speed * t) % (width + w) - w
                    box = (max(0.0, x), y, min(float(width), x + w), y + h)
                    if box[2] - box[0] < 4:
                        continue
                    cv2.rectangle(image, (int(box[0]), int(box[1])), (int(box[2]), int(box[3])), colours[cam][vi], -1)
                    # wheels of the full (untruncated) box; outside the image they are truncated
                    points = []
                    for u in (x + 0.85 * w, x + 0.15 * w):
                        inside = 0.0 <= u <= width
                        points.append(msgs.wheel(u, box[3], 1.0 if inside else 0.0, 3 if inside else 1))
                    front, rear = points  # VISIBLE (3) / OUTSIDE (1)
                    detections.append(msgs.detection(box, 1, 0.9, front, rear))
                    objects.append(msgs.ground_truth_object(100 * (ci + 1) + vi, 1, box, 1.0,
                                                            1.0 - (box[2] - box[0]) / w, front, rear,
                                                            (math.nan, math.nan), 0.0))
                ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 85])
                assert ok
                bag.write(image_topic(cam), stamp, msgs.compressed_image(hdr, jpeg.tobytes()))
                bag.write(detections_topic(cam), stamp, msgs.detection_array(hdr, cam, detections))
                bag.write(ground_truth_topic(cam), stamp, msgs.ground_truth_array(hdr, cam, objects))
                messages += 3
                if k % max(1, round(fps)) == 0:  # camera_info at 1 Hz
                    bag.write(camera_info_topic(cam), stamp, msgs.camera_info(hdr, fields[cam]))
                    messages += 1
    return PatternBagInfo(Path(out), frames, tuple(cameras), messages)


def _rig_for(size: tuple[int, int]) -> Rig | None:
    """The package's rig at ``size``: its file there, or its 1280x720 one with every lens resized
    to it (the picture resized, as the fusion takes such a stream); None for other sizes."""
    if shipped_rig_file(size) is not None:
        return load_rig(size)
    if image_scale(size, (1280, 720)) is None:
        return None
    base = load_rig((1280, 720))
    return Rig(base.name, {n: c.with_intrinsics(c.intrinsics.scaled(*size)) for n, c in base.cameras.items()})
