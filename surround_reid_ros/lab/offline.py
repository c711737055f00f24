"""The whole graph offline on one benchmark bag: the three CameraTrackers, then the FusionEngine,
in the order the fusion node processes frames. The same library calls the nodes make, without
DDS, for the multi-camera ablation and for tuning.

Tracking is the expensive part and does not depend on the fusion variant, so it runs once per
bag (``track_bag``) and every fusion variant replays its output (``fuse``); ``fusion.tuning``
keeps the tracks on disk between runs.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from surround_reid_ros.core.errors import BagError
from surround_reid_ros.core.fusion.engine import FusionEngine
from surround_reid_ros.core.fusion.interface import OCCLUDED, TRACKED, TrackletInput
from surround_reid_ros.core.tracking.camera_tracker import CameraTracker
from surround_reid_ros.lab.evaluation.tables import FrameData
from surround_reid_ros.pipeline.config import FusionConfig, TrackerConfig
from surround_reid_ros.pipeline.conversions import detection_inputs, tracks_as_tracklet_inputs
from surround_reid_ros.pipeline.images import decode_image
from surround_reid_ros.pipeline.ordering import fusion_order
from surround_reid_ros.ros.bags import typestore as ts
from surround_reid_ros.ros.bags.bag import iter_raw, open_reader
from surround_reid_ros.ros.topics import CAMERAS, detections_topic, ground_truth_topic, image_topic

REPORTED = (TRACKED, OCCLUDED)


@dataclass(frozen=True)
class TrackedFrame:
    camera: str
    stamp_ns: int
    jpeg: bytes
    tracklets: list[TrackletInput]
    gt_ids: np.ndarray
    gt_boxes: np.ndarray


@dataclass(frozen=True)
class FrameImage:
    """One camera frame's JPEG, decoded when called: what ``fuse`` hands the engine for crops.
    ``key`` names the frame, for feature memos that need no pixels for boxes seen before."""

    camera: str
    stamp_ns: int
    jpeg: bytes

    @property
    def key(self) -> tuple[str, int]:
        return self.camera, self.stamp_ns

    def __call__(self) -> np.ndarray | None:
        return decode_image(self.jpeg)


def benchmark_image(bag: Path, camera: str, stamp_ns: int, jpeg: bytes) -> np.ndarray:
    """A benchmark frame's image; a clear error when it does not decode (a corrupt bag)."""
    image = decode_image(jpeg)
    if image is None:
        raise BagError(f"bag {bag}: the {camera} image at {stamp_ns} ns does not decode "
                       "(a corrupt benchmark bag? simulate it again)")
    return image


def camera_frames(bag: Path, camera: str):
    """(stamp, JPEG, detections, ground truth ids, ground truth boxes) per frame of one camera."""
    reader = open_reader(bag)
    try:
        items: dict[int, dict] = {}
        for raw in iter_raw(reader, [image_topic(camera), detections_topic(camera), ground_truth_topic(camera)]):
            msg = ts.deserialize(raw.data, raw.msgtype)
            slot = items.setdefault(raw.timestamp_ns, {})
            if raw.topic.endswith("/compressed"):
                slot["jpeg"] = bytes(msg.data)
            elif raw.topic.endswith("/detections"):
                slot["dets"] = detection_inputs(msg)
            else:
                slot["gt"] = ([int(o.object_id) for o in msg.objects],
                              [(o.box.x_min, o.box.y_min, o.box.x_max, o.box.y_max) for o in msg.objects])
        for stamp in sorted(items):
            s = items[stamp]
            if "jpeg" in s:
                yield stamp, s["jpeg"], s.get("dets", []), *s.get("gt", ([], []))
    finally:
        reader.close()


def tracked_frames(bag: Path, make_tracker: Callable[[], CameraTracker]) -> Iterator[tuple]:
    """Each camera of the bag tracked by a tracker of its own, as the camera_tracker nodes do: per
    frame (camera, stamp, JPEG, the tracks the tracker returned, ground truth ids, boxes), camera by
    camera."""
    for cam in CAMERAS:
        tracker = make_tracker()
        for stamp, jpeg, dets, gt_ids, gt_boxes in camera_frames(bag, cam):
            yield cam, stamp, jpeg, tracker.step(benchmark_image(bag, cam, stamp, jpeg), dets), gt_ids, gt_boxes


def track_bag(bag: Path, make_tracker: Callable[[], CameraTracker]) -> list[TrackedFrame]:
    """Every camera frame of the bag with its tracklets, in the fusion order (stamp, then left, front, right)."""
    frames = [TrackedFrame(cam, stamp, jpeg, tracks_as_tracklet_inputs(tracks), np.array(gt_ids, np.int64),
                           np.array(gt_boxes, float).reshape(-1, 4))
              for cam, stamp, jpeg, tracks, gt_ids, gt_boxes in tracked_frames(bag, make_tracker)]
    frames.sort(key=lambda f: fusion_order(f.stamp_ns, f.camera))
    return frames


def fuse(frames: list[TrackedFrame], engine: FusionEngine) -> list[FrameData]:
    """Global ids of every frame, as the scorer's FrameData (reported states only)."""
    out = []
    for f in frames:
        assigned = engine.process(f.camera, f.stamp_ns, f.tracklets, FrameImage(f.camera, f.stamp_ns, f.jpeg))
        shown = [a for a in assigned if a.state in REPORTED and a.global_id > 0]
        out.append(FrameData(f.camera, f.stamp_ns, f.gt_ids, f.gt_boxes,
                             np.array([a.global_id for a in shown], np.int64),
                             np.array([a.box for a in shown], float).reshape(-1, 4)))
    return out


@dataclass(frozen=True)
class GraphSetting:
    """What the graph file gives its camera trackers and its fusion node: where every offline run
    starts from, so that a value changed in params/graph.yaml is changed in the ablations too."""

    tracker: TrackerConfig
    fusion: FusionConfig


def graph_setting(params_file: Path | None = None) -> GraphSetting:
    """The tracker and fusion configs of a graph file (default: the package's params/graph.yaml).
    The experiments run one tracker setting on every camera, so the file's camera trackers must
    agree on every tracking parameter: a UserError names the first that does not."""
    from dataclasses import replace

    from surround_reid_ros.core.errors import UserError
    from surround_reid_ros.core.paths import default_params_file
    from surround_reid_ros.pipeline.graph_file import load_graph, load_params_yaml

    graph = load_graph(params_file or default_params_file())
    data = load_params_yaml(graph.params_file)

    def config(entry, cls):
        try:
            return cls.from_values(data.node_parameters(entry.fqn), where=f"{graph.params_file}: {entry.fqn}: ")
        except ValueError as exc:
            raise UserError(str(exc)) from None

    trackers = [(e.fqn, config(e, TrackerConfig)) for e in graph.nodes if e.type == "camera_tracker"]
    fusions = [config(e, FusionConfig) for e in graph.nodes if e.type == "fusion"]
    tracker = replace(trackers[0][1], camera="front") if trackers else TrackerConfig()
    for fqn, other in trackers[1:]:
        for part in ("step", "tracking"):
            differ = [f for f, v in vars(getattr(other, part)).items() if getattr(getattr(tracker, part), f) != v]
            if differ:
                raise UserError(f"{graph.params_file}: {fqn} sets {differ[0]} to another value than "
                                f"{trackers[0][0]}; the offline runs take one tracker setting for every camera")
    return GraphSetting(tracker, fusions[0] if fusions else FusionConfig())
