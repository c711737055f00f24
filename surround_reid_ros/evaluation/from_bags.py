"""Turn recorded bags into scorer frames: ground truth from /ground_truth/{cam}/objects, the
system's output from /surround_reid/{cam}/tracklets (local ids) and /surround_reid/global_ids.

Frames are keyed by (camera, header stamp), so output recorded over DDS lines up with
the ground truth of the image it came from whatever its log time.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from surround_reid_ros.errors import BagError
from surround_reid_ros.evaluation.tables import FrameData
from surround_reid_ros.io import typestore as ts
from surround_reid_ros.io.bag import iter_raw, open_reader
from surround_reid_ros.io.messages import stamp_ns
from surround_reid_ros.io.topics import GLOBAL_IDS_TOPIC, camera_of, lookup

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
    # messages of a camera frame that the bag held already (a bag played more than once, as by
    # ``play --loop``), by kind ("ground truth", "tracklets", "global ids"): each frame is scored
    # from its first message only, the first pass
    repeated: dict[str, int] = field(default_factory=dict)

    @property
    def cameras(self) -> list[str]:
        return sorted({cam for cam, _ in self.ground_truth})


def _box(b) -> tuple[float, float, float, float]:
    return (float(b.x_min), float(b.y_min), float(b.x_max), float(b.y_max))


def _wheels(m) -> np.ndarray:
    return np.array([[w.u, w.v, w.visibility] for w in (m.front_wheel, m.rear_wheel)], float)


def read_bag_outputs(run_bag: str | Path, gt_bag: str | Path | None = None, min_visibility: float = 0.0,
                     states: tuple[int, ...] = (STATE_TRACKED, STATE_OCCLUDED)) -> BagOutputs:
    """Ground truth (from ``gt_bag`` or else ``run_bag``) and the system's output of ``run_bag``;
    a camera frame that comes again (a replay that looped) is taken from its first message."""
    gt: Objects = defaultdict(lambda: ([], []))
    local: Objects = defaultdict(lambda: ([], []))
    glob: Objects = defaultdict(lambda: ([], []))
    gt_wheels: Wheels = defaultdict(list)
    local_wheels: Wheels = defaultdict(list)
    seen: dict[str, set[tuple[str, int]]] = defaultdict(set)
    repeated: dict[str, int] = defaultdict(int)

    def first(kind: str, key: tuple[str, int]) -> bool:
        if key in seen[kind]:
            repeated[kind] += 1
            return False
        seen[kind].add(key)
        return True

    sources = [(Path(run_bag), True)]
    if gt_bag is not None:
        sources.append((Path(gt_bag), False))
    for path, is_run in sources:
        reader = open_reader(path)
        try:
            for raw in iter_raw(reader):
                spec = lookup(raw.topic)
                if spec is None:
                    continue
                if raw.msgtype == GT_TYPE and (gt_bag is None or not is_run):
                    msg = ts.deserialize(raw.data, raw.msgtype)
                    key = (msg.camera or camera_of(raw.topic), stamp_ns(msg.header))
                    if not first("ground truth", key):
                        continue
                    ids, boxes = gt[key]
                    for o in msg.objects:
                        if o.visible_fraction >= min_visibility:
                            ids.append(int(o.object_id))
                            boxes.append(_box(o.box))
                            gt_wheels[key].append(_wheels(o))
                elif raw.msgtype == TRACKLET_TYPE and is_run:
                    msg = ts.deserialize(raw.data, raw.msgtype)
                    key = (msg.camera or camera_of(raw.topic), stamp_ns(msg.header))
                    if not first("tracklets", key):
                        continue
                    ids, boxes = local[key]
                    for t in msg.tracklets:
                        if t.state in states:
                            ids.append(int(t.local_id))
                            boxes.append(_box(t.box))
                            local_wheels[key].append(_wheels(t))
                elif raw.msgtype == GLOBAL_TYPE and is_run and raw.topic == GLOBAL_IDS_TOPIC:
                    msg = ts.deserialize(raw.data, raw.msgtype)
                    key = (msg.camera, stamp_ns(msg.header))
                    if not first("global ids", key):
                        continue
                    ids, boxes = glob[key]
                    for t in msg.tracks:
                        if t.tracklet_state in states:
                            ids.append(int(t.global_id))
                            boxes.append(_box(t.box))
        finally:
            reader.close()
    if not gt:
        where = gt_bag or run_bag
        raise BagError(f"bag {where} has no ground truth (/ground_truth/<camera>/objects); pass --gt GT_BAG")
    return BagOutputs(dict(gt), dict(local), dict(glob), dict(gt_wheels), dict(local_wheels), dict(repeated))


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
