"""Turn recorded bags into scorer frames: ground truth from /ground_truth/{cam}/objects, the
system's output from /surround_reid/{cam}/tracklets (local ids) and /surround_reid/global_ids.

Frames are keyed by (camera, header stamp), so output recorded over DDS lines up with
the ground truth of the image it came from whatever its log time.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from surround_reid_ros.core.errors import BagError
from surround_reid_ros.lab.evaluation.tables import FrameData
from surround_reid_ros.pipeline.rewind import PassSplitter
from surround_reid_ros.pipeline.stamps import stamp_ns
from surround_reid_ros.ros.bags import typestore as ts
from surround_reid_ros.ros.bags.bag import RawMessage, iter_raw, open_reader
from surround_reid_ros.ros.topics import GLOBAL_IDS_TOPIC, camera_of, lookup

GT_TYPE = "surround_reid_msgs/msg/GroundTruthArray"
TRACKLET_TYPE = "surround_reid_msgs/msg/TrackletArray"
GLOBAL_TYPE = "surround_reid_msgs/msg/GlobalTrackArray"
STATE_TENTATIVE, STATE_TRACKED, STATE_OCCLUDED, STATE_LOST = 0, 1, 2, 3

Objects = dict[tuple[str, int], tuple[list[int], list[tuple[float, float, float, float]]]]
Wheels = dict[tuple[str, int], list[np.ndarray]]  # per frame, beside the boxes: (2, 3) rows (u, v, visibility)


@dataclass
class BagOutputs:
    ground_truth: Objects
    local: Objects  # tracklets: local ids
    global_: Objects  # global ids
    ground_truth_wheels: Wheels = field(default_factory=dict)  # (front, rear) wheel points beside each box
    local_wheels: Wheels = field(default_factory=dict)
    # messages of a camera frame that the first pass held already, by kind ("ground truth",
    # "tracklets", "global ids"): each frame is scored from its first message
    repeated: dict[str, int] = field(default_factory=dict)
    passes: int = 1  # passes of the played bag in the recording (a looped replay: one per loop)
    later_passes: dict[str, int] = field(default_factory=dict)  # messages of the passes after the first, by kind

    @property
    def cameras(self) -> list[str]:
        return sorted({cam for cam, _ in self.ground_truth})


def _box(b) -> tuple[float, float, float, float]:
    return (float(b.x_min), float(b.y_min), float(b.x_max), float(b.y_max))


def _wheels(m) -> np.ndarray:
    return np.array([[w.u, w.v, w.visibility] for w in (m.front_wheel, m.rear_wheel)], float)


# stamps going back by more than this (two messages in a row) start a new pass: a stream of one publisher
# comes in order, so only a replay started again goes back (by the bag's length, 0.47 s for the tests' shortest)
PASS_THRESHOLD_NS = 100_000_000


class FirstPass:
    """The messages of a recording's first pass of the played bag, decoded: ``for raw, msg in
    FirstPass()(raws)``. A replay that looped recorded one pass after another, each under its own
    ids; each stream (a topic, and a camera of it) is split into passes by io.rewind.PassSplitter.
    Messages without a header go through as they are; ``later(raw)`` hears of each one left out."""

    def __init__(self, later: Callable[[RawMessage], None] | None = None) -> None:
        self.later = later
        self.passes = 1

    def __call__(self, raws: Iterable[RawMessage]) -> Iterator[tuple[RawMessage, Any]]:
        splitter = PassSplitter(PASS_THRESHOLD_NS)
        try:
            for raw in raws:
                msg = ts.deserialize(raw.data, raw.msgtype)
                header = getattr(msg, "header", None)
                if header is None:
                    yield raw, msg
                    continue
                camera = getattr(msg, "camera", "") or camera_of(raw.topic) or ""
                yield from self._first(splitter.feed((raw.topic, camera), stamp_ns(header), (raw, msg)))
            yield from self._first(splitter.flush())
        finally:
            self.passes = max(self.passes, splitter.passes)

    def _first(self, decided: list[tuple[int, tuple[RawMessage, Any]]]) -> Iterator[tuple[RawMessage, Any]]:
        for pass_, (raw, msg) in decided:
            if pass_ == 0:
                yield raw, msg
            elif self.later is not None:
                self.later(raw)


def read_bag_outputs(run_bag: str | Path, gt_bag: str | Path | None = None, min_visibility: float = 0.0,
                     states: tuple[int, ...] = (STATE_TRACKED, STATE_OCCLUDED)) -> BagOutputs:
    """Ground truth (from ``gt_bag`` or else ``run_bag``) and the system's output of ``run_bag``,
    of the first pass of the played bag only (a replay that looped recorded one pass after another,
    each under its own ids; io.rewind.PassSplitter tells them apart); a camera frame that comes
    again within the pass is taken from its first message."""
    gt: Objects = defaultdict(lambda: ([], []))
    local: Objects = defaultdict(lambda: ([], []))
    glob: Objects = defaultdict(lambda: ([], []))
    gt_wheels: Wheels = defaultdict(list)
    local_wheels: Wheels = defaultdict(list)
    seen: dict[str, set[tuple[str, int]]] = defaultdict(set)
    repeated: dict[str, int] = defaultdict(int)
    later: dict[str, int] = defaultdict(int)

    def first(kind: str, key: tuple[str, int]) -> bool:
        if key in seen[kind]:
            repeated[kind] += 1
            return False
        seen[kind].add(key)
        return True

    def take(kind: str, camera: str, msg) -> None:
        key = (camera, stamp_ns(msg.header))
        if not first(kind, key):
            return
        if kind == "ground truth":
            ids, boxes = gt[key]
            for o in msg.objects:
                if o.visible_fraction >= min_visibility:
                    ids.append(int(o.object_id))
                    boxes.append(_box(o.box))
                    gt_wheels[key].append(_wheels(o))
        elif kind == "tracklets":
            ids, boxes = local[key]
            for t in msg.tracklets:
                if t.state in states:
                    ids.append(int(t.local_id))
                    boxes.append(_box(t.box))
                    local_wheels[key].append(_wheels(t))
        else:
            ids, boxes = glob[key]
            for t in msg.tracks:
                if t.tracklet_state in states:
                    ids.append(int(t.global_id))
                    boxes.append(_box(t.box))

    def kind_of(topic: str, msgtype: str, is_run: bool) -> str:
        if msgtype == GT_TYPE and (gt_bag is None or not is_run):
            return "ground truth"
        if msgtype == TRACKLET_TYPE and is_run:
            return "tracklets"
        if msgtype == GLOBAL_TYPE and is_run and topic == GLOBAL_IDS_TOPIC:
            return "global ids"
        return ""

    sources = [(Path(run_bag), True)]
    if gt_bag is not None:
        sources.append((Path(gt_bag), False))
    passes = 1
    for path, is_run in sources:
        reader = open_reader(path)
        try:
            kinds = {}  # topic -> what it holds, in this bag
            for conn in reader.connections:
                kinds[conn.topic] = kind_of(conn.topic, conn.msgtype, is_run) if lookup(conn.topic) else ""

            def left_out(raw: RawMessage, kinds: dict[str, str] = kinds) -> None:
                later[kinds[raw.topic]] += 1

            chosen = FirstPass(left_out)
            for raw, msg in chosen(raw for raw in iter_raw(reader) if kinds.get(raw.topic)):
                kind = kinds[raw.topic]
                take(kind, (msg.camera if kind == "global ids" else msg.camera or camera_of(raw.topic)) or "", msg)
        finally:
            reader.close()
        passes = max(passes, chosen.passes)
    if not gt:
        where = gt_bag or run_bag
        raise BagError(f"bag {where} has no ground truth (/ground_truth/<camera>/objects); pass --gt GT_BAG")
    return BagOutputs(dict(gt), dict(local), dict(glob), dict(gt_wheels), dict(local_wheels), dict(repeated),
                      passes, dict(later))


def frames_for(outputs: BagOutputs, which: str) -> list[FrameData]:
    """Scorer frames pairing the ground truth with the 'local' or 'global' output.

    Every ground-truth image is a frame, also when the system published nothing for it
    (its targets are then missed); output for an image without ground truth is ignored.
    """
    pred = outputs.local if which == "local" else outputs.global_
    frames = []
    for (cam, stamp), (gt_ids, gt_boxes) in outputs.ground_truth.items():
        pred_ids, pred_boxes = pred.get((cam, stamp), ([], []))
        frames.append(FrameData(cam, stamp, np.array(gt_ids, np.int64), np.array(gt_boxes, float).reshape(-1, 4),
                                np.array(pred_ids, np.int64), np.array(pred_boxes, float).reshape(-1, 4)))
    return frames
