"""A small synthetic bag in the topic contract, for plumbing tests and the platform demo.

It is NOT the surround-view simulator (that renders vehicles through the real
fisheye rig): here each camera sees flat coloured boxes sliding across a grey
image, with detections and ground truth taken from the same boxes, so every
topic, type, stamp and header of the contract is exercised with real JPEGs.
Camera info describes an ideal equidistant fisheye (D = 0) of the image size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from surround_reid_ros.io import typestore as ts
from surround_reid_ros.io.bag import BagWriter
from surround_reid_ros.io.topics import (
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
    store = ts.typestore()
    types = store.types
    width, height = size
    rng = np.random.default_rng(seed)
    period_ns = round(1e9 / fps)
    frames = max(1, round(duration_s * fps))
    tracks = {cam: [_box_track(rng, width, height) for _ in range(vehicles_per_camera)] for cam in cameras}
    colours = {cam: [tuple(int(c) for c in rng.integers(30, 255, 3)) for _ in range(vehicles_per_camera)]
               for cam in cameras}
    f = width / math.pi  # equidistant: r = f * theta, 180 degrees across the image width
    messages = 0
    with BagWriter(out) as bag:
        for cam in cameras:
            for topic, msgtype in (
                (image_topic(cam), "sensor_msgs/msg/CompressedImage"),
                (camera_info_topic(cam), "sensor_msgs/msg/CameraInfo"),
                (detections_topic(cam), "surround_reid_msgs/msg/DetectionArray"),
                (ground_truth_topic(cam), "surround_reid_msgs/msg/GroundTruthArray"),
            ):
                assert lookup(topic) is not None and lookup(topic).msgtype == msgtype
                bag.add_topic(topic, msgtype)
        for k in range(frames):
            stamp = BASE_STAMP_NS + k * period_ns
            t = k / fps
            for ci, cam in enumerate(cameras):
                sec, nanosec = divmod(stamp, 1_000_000_000)
                header = types["std_msgs/msg/Header"](
                    stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=optical_frame(cam)
                )
                image = np.full((height, width, 3), 90, np.uint8)
                cv2.line(image, (0, int(0.55 * height)), (width, int(0.55 * height)), (200, 200, 200), 2)
                detections, objects = [], []
                for vi, (x0, y, w, h, speed) in enumerate(tracks[cam]):
                    x = (x0 + speed * t) % (width + w) - w
                    x1, y1, x2, y2 = max(0.0, x), y, min(float(width), x + w), y + h
                    if x2 - x1 < 4:
                        continue
                    cv2.rectangle(image, (int(x1), int(y1)), (int(x2), int(y2)), colours[cam][vi], -1)
                    box = types["surround_reid_msgs/msg/PixelBox"](x_min=x1, y_min=y1, x_max=x2, y_max=y2)
                    wheel = types["surround_reid_msgs/msg/WheelKeypoint"]
                    # wheels of the full (untruncated) box; outside the image they are truncated
                    points = []
                    for u in (x + 0.85 * w, x + 0.15 * w):
                        inside = 0.0 <= u <= width
                        points.append(wheel(u=u, v=y2, confidence=1.0 if inside else 0.0,
                                            visibility=3 if inside else 1))  # VISIBLE / OUTSIDE
                    front, rear = points
                    detections.append(types["surround_reid_msgs/msg/Detection"](
                        box=box, class_id=1, score=0.9, front_wheel=front, rear_wheel=rear))
                    point = types["geometry_msgs/msg/Point"](x=float("nan"), y=float("nan"), z=0.0)
                    objects.append(types["surround_reid_msgs/msg/GroundTruthObject"](
                        object_id=100 * (ci + 1) + vi, body_type=1, box=box, visible_fraction=1.0,
                        truncation=float(1.0 - (x2 - x1) / w), front_wheel=front, rear_wheel=rear,
                        ground_position=point, yaw=0.0))
                ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 85])
                assert ok
                bag.write(image_topic(cam), stamp, types["sensor_msgs/msg/CompressedImage"](
                    header=header, format="jpeg", data=np.frombuffer(jpeg.tobytes(), np.uint8)))
                bag.write(detections_topic(cam), stamp, types["surround_reid_msgs/msg/DetectionArray"](
                    header=header, camera=cam, detections=detections))
                bag.write(ground_truth_topic(cam), stamp, types["surround_reid_msgs/msg/GroundTruthArray"](
                    header=header, camera=cam, objects=objects))
                messages += 3
                if k % max(1, round(fps)) == 0:  # camera_info at 1 Hz
                    bag.write(camera_info_topic(cam), stamp, types["sensor_msgs/msg/CameraInfo"](
                        header=header, height=height, width=width, distortion_model="equidistant",
                        d=np.zeros(4), k=np.array([f, 0, width / 2, 0, f, height / 2, 0, 0, 1], float),
                        r=np.eye(3).ravel(), p=np.array([f, 0, width / 2, 0, 0, f, height / 2, 0, 0, 0, 1, 0], float),
                        binning_x=0, binning_y=0,
                        roi=types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                                  do_rectify=False)))
                    messages += 1
    return PatternBagInfo(Path(out), frames, tuple(cameras), messages)
