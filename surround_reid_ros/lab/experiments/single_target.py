"""Single-target accuracy, OTB style, on the benchmark's test split.

Every vehicle seen long enough in a camera becomes one sequence: the tracker starts from
its first ground-truth box and follows it frame by frame until its last labelled frame.
Success AUC is the mean, over IoU thresholds 0, 0.05, ..., 1, of the share of frames whose
IoU exceeds the threshold; precision at 20 px is the share of frames whose centre error
is at most 20 pixels. Frames where the vehicle is not labelled (fully hidden) are not scored.
The AUC's 90 % interval comes from a bootstrap over sequences (frames within one sequence are
not independent draws), so two trackers whose intervals overlap widely are not told apart.
"""

from __future__ import annotations

import sys
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from surround_reid_ros.core.errors import UserError
from surround_reid_ros.core.tracking.quality import box_iou
from surround_reid_ros.core.tracking.siamrpn_params import TrackerParams
from surround_reid_ros.lab.evaluation.bootstrap import BOOTSTRAP_DRAWS, percentile_interval
from surround_reid_ros.pipeline.images import decode_image
from surround_reid_ros.ros.bags import typestore as ts
from surround_reid_ros.ros.bags.bag import iter_raw, open_reader
from surround_reid_ros.ros.topics import CAMERAS, ground_truth_topic, image_topic

THRESHOLDS = np.linspace(0, 1, 21)


@dataclass
class TargetSequence:
    name: str
    images: list[bytes]  # JPEGs, first to last labelled frame
    boxes: list[np.ndarray | None]  # ground truth per frame (None: not labelled)


def target_sequences(bag: Path, min_frames: int = 20, min_visible: float = 0.3,
                     min_side: float = 16.0) -> list[TargetSequence]:
    reader = open_reader(bag)
    try:
        labels: dict[tuple[str, int], dict[int, np.ndarray]] = defaultdict(dict)
        for raw in iter_raw(reader, [ground_truth_topic(c) for c in CAMERAS]):
            msg = ts.deserialize(raw.data, raw.msgtype)
            for o in msg.objects:
                box = np.array([o.box.x_min, o.box.y_min, o.box.x_max, o.box.y_max], float)
                if o.visible_fraction >= min_visible and min(box[2:] - box[:2]) >= min_side:
                    labels[(msg.camera, int(o.object_id))][raw.timestamp_ns] = box
        images: dict[str, dict[int, bytes]] = defaultdict(dict)
        for raw in iter_raw(reader, [image_topic(c) for c in CAMERAS]):
            images[raw.topic.split("/")[2]][raw.timestamp_ns] = bytes(ts.deserialize(raw.data, raw.msgtype).data)
    finally:
        reader.close()
    out = []
    for (cam, oid), boxes in sorted(labels.items()):
        if len(boxes) < min_frames:
            continue
        stamps = sorted(images[cam])
        first, last = min(boxes), max(boxes)
        span = [s for s in stamps if first <= s <= last]
        out.append(TargetSequence(f"{bag.name}/{cam}/{oid}", [images[cam][s] for s in span],
                                  [boxes.get(s) for s in span]))
    return out


@dataclass
class SingleTargetScore:
    name: str
    auc: float
    precision20: float
    frames: int
    fps: float
    auc_interval: tuple[float, float] = (float("nan"), float("nan"))  # 90 %, bootstrap over sequences
    per_sequence: list[np.ndarray] = field(default_factory=list, repr=False)  # IoU of each scored frame

    @property
    def sequences(self) -> int:
        return sum(1 for s in self.per_sequence if len(s))

    def row(self) -> list[str]:
        low, high = self.auc_interval
        return [self.name, f"{self.auc:.3f}", f"{low:.3f}-{high:.3f}", f"{self.precision20:.3f}",
                str(self.sequences), str(self.frames), f"{self.fps:.1f}"]


def success_auc(ious: np.ndarray) -> float:
    """Mean over the IoU thresholds of the share of frames above each (OTB's success AUC)."""
    return float(np.mean([(ious > t).mean() for t in THRESHOLDS])) if len(ious) else 0.0


def _bootstrap_aucs(per_sequence: list[np.ndarray], picks: np.ndarray) -> np.ndarray:
    """The success AUC of each draw, a draw being a row of sequence indices."""
    above = np.array([[(s > t).sum() for t in THRESHOLDS] for s in per_sequence], float)  # (S, T)
    frames = np.array([len(s) for s in per_sequence], float)
    return (above[picks].sum(axis=1) / np.maximum(frames[picks].sum(axis=1), 1)[:, None]).mean(axis=1)


def bootstrap_auc_interval(per_sequence: list[np.ndarray], draws: int = BOOTSTRAP_DRAWS, level: float = 0.9,
                           seed: int = 0) -> tuple[float, float]:
    """Percentile interval of the success AUC when the sequences are drawn again with replacement."""
    if not any(len(s) for s in per_sequence):
        return float("nan"), float("nan")
    picks = np.random.default_rng(seed).integers(0, len(per_sequence), size=(draws, len(per_sequence)))
    return percentile_interval(_bootstrap_aucs(per_sequence, picks), level)


def paired_auc_difference(a: SingleTargetScore, b: SingleTargetScore, draws: int = BOOTSTRAP_DRAWS,
                          level: float = 0.9, seed: int = 0) -> tuple[float, float, float]:
    """AUC of ``a`` minus that of ``b`` on the same sequences, with its paired bootstrap interval
    (both trackers scored on the same draw): tighter than comparing two separate intervals, since
    the sequences that are hard for one tend to be hard for the other."""
    if len(a.per_sequence) != len(b.per_sequence):
        raise ValueError("the two scores are of different sequences")
    n = len(a.per_sequence)
    picks = np.random.default_rng(seed).integers(0, n, size=(draws, n))
    diff = _bootstrap_aucs(a.per_sequence, picks) - _bootstrap_aucs(b.per_sequence, picks)
    return (a.auc - b.auc, *percentile_interval(diff, level))


Tracker = Callable[[np.ndarray, np.ndarray], None]  # init(image, box)


def score_tracker(name: str, make: Callable[[], tuple[Callable, Callable]], sequences: list[TargetSequence]
                  ) -> SingleTargetScore:
    """``make()`` returns (init(image, box_xyxy), update(image) -> box_xyxy or None) for a fresh tracker."""
    per_sequence: list[np.ndarray] = []
    errors: list[float] = []
    seconds = 0.0
    frames = 0
    for seq in sequences:
        ious: list[float] = []
        init, update = make()
        first = decode_image(seq.images[0])
        init(first, seq.boxes[0])
        for jpeg, gt in zip(seq.images[1:], seq.boxes[1:], strict=True):
            image = decode_image(jpeg)
            t0 = time.perf_counter()
            box = update(image)
            seconds += time.perf_counter() - t0
            frames += 1
            if gt is None:
                continue
            if box is None:
                ious.append(0.0)
                errors.append(np.inf)
                continue
            ious.append(float(box_iou(box, gt)[0]))
            errors.append(float(np.linalg.norm((box[:2] + box[2:]) / 2 - (gt[:2] + gt[2:]) / 2)))
        per_sequence.append(np.array(ious))
    ious_a, errors_a = np.concatenate(per_sequence) if per_sequence else np.zeros(0), np.array(errors)
    return SingleTargetScore(name, success_auc(ious_a), float((errors_a <= 20).mean()) if len(errors_a) else 0.0,
                             len(ious_a), frames / seconds if seconds > 0 else float("nan"),
                             bootstrap_auc_interval(per_sequence), per_sequence)


def siamrpn_factory(model, params: TrackerParams | None = None) -> Callable[[], tuple[Callable, Callable]]:
    """Our tracker with the tracking step's hyper-parameters ``params`` (default pysot's)."""
    from surround_reid_ros.core.tracking.siamrpn_tracker import SiamRPNTracker

    tracker = SiamRPNTracker(model, params)

    def make():
        state = {}

        def init(image, box):
            state["s"] = tracker.init(image, np.asarray(box)[None])

        def update(image):
            boxes, _ = tracker.track(image, state["s"])
            return boxes[0]

        return init, update

    return make


def opencv_factory(create: Callable) -> Callable[[], tuple[Callable, Callable]]:
    def make():
        tracker = create()

        def init(image, box):
            x0, y0, x1, y1 = (round(float(v)) for v in box)
            tracker.init(image, (x0, y0, max(1, x1 - x0), max(1, y1 - y0)))

        def update(image):
            ok, (x, y, w, h) = tracker.update(image)
            return np.array([x, y, x + w, y + h], float) if ok else None

        return init, update

    return make


# -- eval-tracker: the trackers side by side -------------------------------------
COMPARISON_HEADER = ["tracker", "success AUC", "AUC 90 % interval", "precision@20px", "sequences", "frames", "fps",
                     "first minus this (90 %)"]


def split_sequences(benchmark: Path, split: str, per_sequence: int = 0) -> list[TargetSequence]:
    """The labelled vehicles of a split's bags, at most ``per_sequence`` per bag (0: all), spread over it."""
    from surround_reid_ros.lab.simulation.benchmark import simulate_hint

    split_dir = benchmark / split
    bags = sorted(p for p in split_dir.iterdir() if (p / "metadata.yaml").exists()) if split_dir.is_dir() else []
    if not bags:
        raise UserError(f"no {split} sequences under {split_dir}; {simulate_hint(benchmark, split)}")
    sequences = []
    for bag in bags:
        found = target_sequences(bag)
        step = max(1, len(found) // per_sequence) if per_sequence else 1
        sequences += found[::step][: per_sequence or None]
    if not sequences:
        raise UserError(f"no vehicle of the {len(bags)} {split} bags under {split_dir} is labelled long enough "
                        "to start a tracker on")
    print(f"eval-tracker: {len(sequences)} vehicle sequences from {len(bags)} {split} bags", file=sys.stderr)
    return sequences


def comparison_trackers(weights: Sequence[Path | None], step: TrackerParams, opencv: Sequence[str]
                        ) -> dict[str, Callable[[], tuple[Callable, Callable]]]:
    """Name -> factory of each tracker to compare: SiamRPN++ per weights file, then OpenCV's (those this
    OpenCV build has; KCF and CSRT need opencv-contrib)."""
    import cv2

    from surround_reid_ros.core.tracking.weights import load_tracker_model

    trackers = {}
    for path in weights:
        name = "SiamRPN++ light (ours)" if path is None else f"SiamRPN++ {path.parent.name}/{path.name}"
        if name in trackers:
            name += f" #{len(trackers) + 1}"
        trackers[name] = siamrpn_factory(load_tracker_model(path), step)
    if "mil" in opencv:
        trackers["OpenCV MIL"] = opencv_factory(cv2.TrackerMIL_create)
    for name in opencv:
        maker = {"kcf": "TrackerKCF_create", "csrt": "TrackerCSRT_create"}.get(name)
        if maker is None:
            continue
        factory = getattr(cv2, maker, None) or getattr(getattr(cv2, "legacy", None), maker, None)
        if factory is None:
            print(f"eval-tracker: OpenCV {name.upper()} needs opencv-contrib; skipped", file=sys.stderr)
            continue
        trackers[f"OpenCV {name.upper()}"] = opencv_factory(factory)
    return trackers


def compare_trackers(trackers: dict[str, Callable[[], tuple[Callable, Callable]]],
                     sequences: list[TargetSequence]) -> list[list[str]]:
    """One row per tracker (``COMPARISON_HEADER``), each after the first with its paired AUC difference."""
    rows, scores = [], []
    for name, factory in trackers.items():
        score = score_tracker(name, factory, sequences)
        scores.append(score)
        diff = "" if len(scores) == 1 else "{:+.3f} ({:+.3f} to {:+.3f})".format(
            *paired_auc_difference(scores[0], score))
        rows.append([*score.row(), diff])
        print(f"eval-tracker: {name}: AUC {score.auc:.3f}", file=sys.stderr, flush=True)
    return rows
