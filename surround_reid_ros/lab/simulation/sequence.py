"""One scenario to one rosbag2 MCAP in the topic contract: images, camera_info, detections
and ground truth of the three cameras at 30 fps, stamps in sync.

The same (scenario, seed, duration, size) always gives the same messages: every random
choice comes from generators seeded by them, per camera, so threads do not matter.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from surround_reid_ros.core.geometry import FisheyeCamera
from surround_reid_ros.core.geometry.rig import load_rig
from surround_reid_ros.core.progress import progress_bar
from surround_reid_ros.lab.simulation.detector import DetectorParams, SimulatedDetector
from surround_reid_ros.lab.simulation.ground_truth import ObjectTruth, TruthExtractor
from surround_reid_ros.lab.simulation.raster import FisheyeRasterizer
from surround_reid_ros.lab.simulation.sensor import CameraSensor
from surround_reid_ros.lab.simulation.vehicles import ego_body_mesh
from surround_reid_ros.lab.simulation.world import EGO_ID, World, ego_scene_object, make_world
from surround_reid_ros.ros.bags import messages as msgs
from surround_reid_ros.ros.bags.bag import BagWriter
from surround_reid_ros.ros.bags.pattern_bag import BASE_STAMP_NS
from surround_reid_ros.ros.topics import (
    camera_info_topic,
    detections_topic,
    ground_truth_topic,
    image_topic,
    lookup,
    optical_frame,
)

CAMERA_ORDER = ("front", "left", "right")
STAGES = ("sky+road", "vehicles+scenery", "truth+detector", "sensor", "jpeg")


@dataclass
class CameraPipeline:
    """Everything one camera needs to turn the scene into an image, ground truth and detections."""

    camera: FisheyeCamera
    world: World
    seed: int
    index: int
    detector_params: DetectorParams
    jpeg_quality: int
    raster: FisheyeRasterizer = field(init=False)
    sensor: CameraSensor = field(init=False)
    truth: TruthExtractor = field(init=False)
    detector: SimulatedDetector = field(init=False)
    stage_seconds: dict[str, float] = field(default_factory=dict)  # where the time goes, per stage

    def __post_init__(self) -> None:
        rng = np.random.default_rng([self.seed, 7919, self.index])
        self.sensor = CameraSensor(self.camera, self.world.lighting, rng, jpeg_quality=self.jpeg_quality)
        self.raster = FisheyeRasterizer(self.camera, theta_visible=self.sensor.theta_circle + np.radians(2),
                                        antialias=False)  # the sensor's lens blur smooths the edges
        self.raster.bank.register(self.world.meshes())
        self.truth = TruthExtractor(self.camera, self.sensor.outside, theta_circle=self.sensor.theta_circle)
        self.detector = SimulatedDetector(self.camera.width, self.camera.height,
                                          np.random.default_rng([self.seed, 104729, self.index]),
                                          self.detector_params)
        # the ego body never moves in its own cameras: draw it once
        h, w = self.camera.height, self.camera.width
        self.ego_image = np.zeros((h, w, 3), np.uint8)
        ego_ids = np.zeros((h, w), np.uint16)
        self.raster.draw(self.ego_image, ego_ids, [ego_scene_object(ego_body_mesh(), self.world.lighting)])
        self.ego_mask = (ego_ids == EGO_ID).astype(np.uint8)
        self.hidden = (self.ego_mask > 0) | self.sensor.outside  # no vehicle can be seen here

    def draw_objects(self, image: np.ndarray, ids: np.ndarray, solid) -> list:
        """Vehicles and scenery into the image and the object-id buffer, the ego body over them,
        ids cleared where nothing can be seen; returns the raster's record of what was drawn."""
        drawn = self.raster.draw(image, ids, solid, record=True)
        cv2.copyTo(self.ego_image, self.ego_mask, image)
        ids[self.hidden] = 0
        return drawn

    def render(self, ground, solid, vehicles) -> tuple[bytes, list[ObjectTruth], list]:
        clock = time.perf_counter
        t0 = clock()
        image = self.sensor.canvas()
        ids = np.zeros(image.shape[:2], np.uint16)
        self.raster.draw(image, None, ground)
        t1 = clock()
        drawn = self.draw_objects(image, ids, solid)
        t2 = clock()
        truths = self.truth.extract(ids, drawn, vehicles)
        detections = self.detector.detect(truths)
        t3 = clock()
        image = self.sensor.expose(image)
        t4 = clock()
        jpeg = self.sensor.encode(image)
        t5 = clock()
        for stage, seconds in zip(STAGES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4), strict=True):
            self.stage_seconds[stage] = self.stage_seconds.get(stage, 0.0) + seconds
        return jpeg, truths, detections


class ObjectIdRenderer:
    """The object-id buffer of any frame and camera of a simulated sequence, without the image.

    The world is a function of (scenario, seed, duration, fps) and of the frame number, so the
    pixels each vehicle covers in a recorded bag can be drawn again afterwards (about 7 ms a
    camera at 1280 x 720): the re-ID trainer's vehicle masks come from here.
    """

    def __init__(self, scenario: str, seed: int, duration: float = 7.0, fps: float = 30.0,
                 size: tuple[int, int] = (1280, 720)) -> None:
        self.world = make_world(scenario, seed, duration, fps)
        rig = load_rig(size)
        self.pipes = {cam: CameraPipeline(rig[cam], self.world, seed, i, DetectorParams(), 90)
                      for i, cam in enumerate(CAMERA_ORDER)}
        self._scratch = {cam: np.zeros((p.camera.height, p.camera.width, 3), np.uint8)  # colours, discarded
                         for cam, p in self.pipes.items()}
        self._frame: int | None = None
        self._solid: list = []

    def ids(self, frame: int, camera: str) -> np.ndarray:
        """(H, W) uint16 object ids (0: road, sky, ego body or outside the lens circle)."""
        if frame != self._frame:
            self._frame, self._solid = frame, self.world.scene(frame)[1]
        scratch = self._scratch[camera]
        ids = np.zeros(scratch.shape[:2], np.uint16)
        self.pipes[camera].draw_objects(scratch, ids, self._solid)
        return ids


@dataclass(frozen=True)
class SequenceInfo:
    path: Path
    scenario: str
    seed: int
    frames: int
    vehicles: int
    images: int
    seconds: float
    gt_objects: int
    detections: int
    stage_seconds: dict[str, float]  # summed over cameras (threads overlap them)

    @property
    def images_per_second(self) -> float:
        return self.images / self.seconds if self.seconds > 0 else float("nan")


def _wheel_msg(w) -> object:
    return msgs.wheel(w.u, w.v, 1.0, w.visibility)


def simulate_sequence(out: str | Path, scenario: str, seed: int, duration: float = 7.0, fps: float = 30.0,
                      size: tuple[int, int] = (1280, 720), detector: DetectorParams | None = None,
                      progress: bool = True, threads: int = 3) -> SequenceInfo:
    out = Path(out)
    world = make_world(scenario, seed, duration, fps)
    rig = load_rig(size)
    quality = int(np.random.default_rng([seed, 31]).integers(80, 93))
    pipes = {cam: CameraPipeline(rig[cam], world, seed, i, detector or DetectorParams(), quality)
             for i, cam in enumerate(CAMERA_ORDER)}
    info_fields = {cam: rig[cam].camera_info_fields() for cam in CAMERA_ORDER}
    period_ns = round(1e9 / fps)
    n_gt = n_det = 0
    scene_seconds = 0.0
    begin = time.monotonic()
    last_report = begin
    with (BagWriter(out) as bag, ThreadPoolExecutor(max_workers=max(1, threads)) as pool,
          progress_bar(world.frames, f"simulate {scenario}/{seed}", progress, unit="frame") as bar):
        for cam in CAMERA_ORDER:
            for topic in (image_topic(cam), camera_info_topic(cam), detections_topic(cam), ground_truth_topic(cam)):
                bag.add_topic(topic, lookup(topic).msgtype)
        for k in range(world.frames):
            stamp = BASE_STAMP_NS + k * period_ns
            t_scene = time.perf_counter()
            ground, solid = world.scene(k)
            scene_seconds += time.perf_counter() - t_scene
            vehicles = {v.object_id: (v.appearance, *world.vehicle_pose(v, k)) for v in world.vehicles}
            results = list(pool.map(CameraPipeline.render, [pipes[c] for c in CAMERA_ORDER], [ground] * 3,
                                    [solid] * 3, [vehicles] * 3))
            for cam, (jpeg, truths, dets) in zip(CAMERA_ORDER, results, strict=True):
                hdr = msgs.header(stamp, optical_frame(cam))
                bag.write(image_topic(cam), stamp, msgs.compressed_image(hdr, jpeg))
                bag.write(camera_info_topic(cam), stamp, msgs.camera_info(hdr, info_fields[cam]))
                bag.write(detections_topic(cam), stamp, msgs.detection_array(hdr, cam, [
                    msgs.detection(d.box, d.class_id, d.score, msgs.wheel(*d.front), msgs.wheel(*d.rear))
                    for d in dets]))
                bag.write(ground_truth_topic(cam), stamp, msgs.ground_truth_array(hdr, cam, [
                    msgs.ground_truth_object(t.object_id, t.body_type, t.box, t.visible_fraction, t.truncation,
                                             _wheel_msg(t.front_wheel), _wheel_msg(t.rear_wheel), t.ground_xy, t.yaw)
                    for t in truths]))
                n_gt += len(truths)
                n_det += len(dets)
            now = time.monotonic()
            bar.update(1)
            if now - last_report >= 0.5:
                last_report = now
                bar.set_postfix_str(f"{3 * (k + 1) / (now - begin):.1f} images/s", refresh=False)
    seconds = time.monotonic() - begin
    stages: dict[str, float] = {"scene": scene_seconds}
    for pipe in pipes.values():
        for stage, value in pipe.stage_seconds.items():
            stages[stage] = stages.get(stage, 0.0) + value
    return SequenceInfo(out, scenario, seed, world.frames, len(world.vehicles), 3 * world.frames, seconds, n_gt,
                        n_det, stages)
