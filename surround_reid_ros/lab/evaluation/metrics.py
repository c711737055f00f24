"""Sequence scores: the paper's identity consistency (IC) beside CLEAR-MOT, IDF1 and camera hand-overs.

IC (Wu et al., Eq. 8) is ``1 - sum_t IDSW_t / sum_t ID_t``: ID_t counts the ground-truth targets
matched in frame t, and a switch is a target matched to output j while its last known output was
k != j. ``mode="local"`` remembers the last output per (camera, target), which scores each camera's
tracker alone; ``mode="global"`` remembers it per target across cameras (frames in stamp order,
ties by camera name), so a vehicle that drives from the left camera into the front camera and gets
a new id there is a switch, charged to the camera where the new id is matched. A vehicle seen by
two cameras at once under two different ids is therefore charged in every such frame.

Matching (hence FP, FN, recall, precision, Frag) is per camera and never depends on the mode;
only IDSW, IC, MOTA and the overall IDF1 do. Rates with an empty denominator are NaN.
"""

from __future__ import annotations

import bisect
import math
from collections import Counter
from collections.abc import Hashable, Iterable, Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, Literal

import numpy as np
from scipy.optimize import linear_sum_assignment

from surround_reid_ros.lab.evaluation.matching import Carry, ClearMotMatcher
from surround_reid_ros.lab.evaluation.tables import FrameData, sort_frames

Mode = Literal["global", "local"]
MODES: tuple[str, ...] = ("global", "local")
SwitchKind = Literal["same_camera", "handover", "conflict"]
SWITCH_KINDS: tuple[str, ...] = ("conflict", "handover", "same_camera")


def _ratio(numerator: float, denominator: float) -> float:
    return numerator / denominator if denominator else math.nan


def _json_number(value: float) -> float | None:
    return None if math.isnan(value) else float(value)


@dataclass(frozen=True)
class Metrics:
    """Counts of one camera (or of all cameras); every rate is derived from them, so they cannot disagree."""

    frames: int
    num_gt: int  # ground-truth boxes summed over frames (py-motmetrics' num_objects)
    num_pred: int  # predicted boxes summed over frames
    num_gt_ids: int  # distinct ground-truth identities
    num_pred_ids: int  # distinct predicted identities
    matches: int  # true positives, switched ones included: sum_t ID_t
    fp: int
    fn: int
    idsw: int
    frag: int  # tracked -> untracked -> tracked, over the frames where the target is annotated
    idtp: int  # frames of agreement under the best one-to-one gt/pred identity matching (Ristani et al.)
    handovers: int  # camera changes between consecutive matches of a target, counted at the arrival camera
    handovers_correct: int  # those that kept the pred id

    def __add__(self, other: Metrics) -> Metrics:
        """Counts of two independent sequences together (rates are then computed over both)."""
        return Metrics(*(getattr(self, f.name) + getattr(other, f.name) for f in fields(self)))

    @property
    def ic(self) -> float:
        return 1.0 - _ratio(self.idsw, self.matches)

    @property
    def recall(self) -> float:
        return _ratio(self.matches, self.num_gt)

    @property
    def precision(self) -> float:
        return _ratio(self.matches, self.num_pred)

    @property
    def mota(self) -> float:
        return 1.0 - _ratio(self.fn + self.fp + self.idsw, self.num_gt)

    @property
    def idfp(self) -> int:
        return self.num_pred - self.idtp

    @property
    def idfn(self) -> int:
        return self.num_gt - self.idtp

    @property
    def idp(self) -> float:
        return _ratio(self.idtp, self.num_pred)

    @property
    def idr(self) -> float:
        return _ratio(self.idtp, self.num_gt)

    @property
    def idf1(self) -> float:
        return _ratio(2 * self.idtp, self.num_gt + self.num_pred)

    @property
    def handover_accuracy(self) -> float:
        return _ratio(self.handovers_correct, self.handovers)

    RATES = ("ic", "recall", "precision", "mota", "idf1", "idp", "idr", "handover_accuracy")

    def to_dict(self) -> dict[str, int | float | None]:
        """Counts and rates, JSON-ready: a NaN rate (empty denominator) becomes None."""
        out: dict[str, int | float | None] = dict(asdict(self))
        out["idfp"], out["idfn"] = self.idfp, self.idfn
        out.update({name: _json_number(getattr(self, name)) for name in self.RATES})
        return out


def summed_per_camera(parts: Iterable[Mapping[str, Metrics]]) -> dict[str, Metrics]:
    """Per-camera scores of independent runs (sequences, networks) added camera by camera."""
    out: dict[str, Metrics] = {}
    for part in parts:
        for cam, metrics in part.items():
            out[cam] = out[cam] + metrics if cam in out else metrics
    return out


@dataclass(frozen=True)
class SwitchEvent:
    """One identity switch, for finding out why a score is low.

    ``kind`` says where it came from. ``same_camera``: the target stayed in one camera and its
    output changed there (a tracker that jumped or re-started, or a relabelling). ``handover``:
    the target arrived from another camera and got another id there. ``conflict``: the previous
    output is still on this target in the other camera's frame of the same moment (see
    ``_cross_camera_kind``), so one vehicle carries two ids at once, and every frame of the overlap
    is charged until they agree. Only global mode has the last two.
    """

    camera: str
    stamp_ns: int
    gt_id: int
    previous_pred_id: int
    pred_id: int
    previous_camera: str  # where the previous output was matched (the same camera in local mode)
    kind: SwitchKind = "same_camera"


def switch_counts(switches: Iterable[SwitchEvent]) -> dict[str, dict[str, int]]:
    """Switches by kind, then by camera ("front") or camera pair ("left->right", previous -> arrival),
    most frequent first: the breakdown that says which part of the graph to look at."""
    by_kind: dict[str, Counter[str]] = {kind: Counter() for kind in SWITCH_KINDS}
    for event in switches:
        where = event.camera if event.kind == "same_camera" else f"{event.previous_camera}->{event.camera}"
        by_kind[event.kind][where] += 1
    return {kind: dict(counts.most_common()) for kind, counts in by_kind.items()}


@dataclass(frozen=True)
class EvaluationResult:
    mode: str
    iou_threshold: float
    carry: str
    overall: Metrics
    per_camera: dict[str, Metrics]
    switches: tuple[SwitchEvent, ...] = field(default=(), repr=False)

    def to_dict(self) -> dict[str, Any]:
        """Settings, overall and per-camera metrics (NaN as None), switch counts by kind; the
        switch list itself is left out."""
        return {
            "mode": self.mode,
            "iou_threshold": self.iou_threshold,
            "carry": self.carry,
            "overall": self.overall.to_dict(),
            "per_camera": {camera: metrics.to_dict() for camera, metrics in self.per_camera.items()},
            "switches_by_kind": switch_counts(self.switches),
        }


def max_identity_overlap(pair_counts: Mapping[tuple[Hashable, Hashable], int]) -> int:
    """IDTP: the largest total of co-detected frames over one-to-one (gt id, pred id) matchings.

    Minimising IDFP + IDFN as Ristani et al. do is the same optimisation, because
    IDFN = num_gt - IDTP and IDFP = num_pred - IDTP.
    """
    if not pair_counts:
        return 0
    gts = {g: i for i, g in enumerate(sorted({g for g, _ in pair_counts}, key=repr))}
    preds = {p: j for j, p in enumerate(sorted({p for _, p in pair_counts}, key=repr))}
    weights = np.zeros((len(gts), len(preds)), dtype=np.int64)
    for (g, p), count in pair_counts.items():
        weights[gts[g], preds[p]] = count
    rows, cols = linear_sum_assignment(weights, maximize=True)
    return int(weights[rows, cols].sum())


@dataclass
class _CameraTally:
    frames: int = 0
    num_gt: int = 0
    num_pred: int = 0
    matches: int = 0
    idsw: int = 0
    frag: int = 0
    handovers: int = 0
    handovers_correct: int = 0
    gt_ids: set[int] = field(default_factory=set)
    pred_ids: set[int] = field(default_factory=set)
    overlaps: Counter[tuple[int, int]] = field(default_factory=Counter)  # (gt, pred) -> frames with IoU >= thr
    tracked: dict[int, bool] = field(default_factory=dict)  # gt -> tracked in its last annotated frame

    def metrics(self, idtp: int | None = None) -> Metrics:
        return Metrics(
            frames=self.frames, num_gt=self.num_gt, num_pred=self.num_pred,
            num_gt_ids=len(self.gt_ids), num_pred_ids=len(self.pred_ids), matches=self.matches,
            fp=self.num_pred - self.matches, fn=self.num_gt - self.matches, idsw=self.idsw, frag=self.frag,
            idtp=max_identity_overlap(self.overlaps) if idtp is None else idtp,
            handovers=self.handovers, handovers_correct=self.handovers_correct,
        )


def evaluate(frames: Iterable[FrameData], mode: Mode = "global", iou_threshold: float = 0.5,
             carry: Carry = "last_frame") -> EvaluationResult:
    """Score a sequence of frames (any order; sorted by stamp, then camera name).

    ``carry`` chooses which earlier correspondences the CLEAR-MOT keep rule holds on to
    (see ClearMotMatcher); ``"last_known"`` reproduces py-motmetrics exactly.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    matcher = ClearMotMatcher(iou_threshold, carry)
    tallies: dict[str, _CameraTally] = {}
    last_output: dict[Hashable, tuple[int, str]] = {}  # switch state: key -> (pred id, camera)
    last_seen: dict[int, tuple[int, str]] = {}  # hand-over state: gt id -> (pred id, camera), always global
    history: dict[str, tuple[list[int], list[dict[int, int]]]] = {}  # camera -> stamps, {gt id: pred id} per frame
    pending: list[tuple[int, int]] = []  # cross-camera switches (index) and the arrival camera's frame interval
    switches: list[SwitchEvent] = []

    for frame in sort_frames(frames):
        tally = tallies.setdefault(frame.camera, _CameraTally())
        match = matcher.match(frame)
        tally.frames += 1
        tally.num_gt += len(frame.gt_ids)
        tally.num_pred += len(frame.pred_ids)
        tally.matches += len(match)
        tally.gt_ids.update(frame.gt_ids.tolist())
        tally.pred_ids.update(frame.pred_ids.tolist())
        rows, cols = np.nonzero(match.ious >= matcher.iou_threshold)
        tally.overlaps.update(zip(frame.gt_ids[rows].tolist(), frame.pred_ids[cols].tolist(), strict=True))

        matched = dict(zip(frame.gt_ids[match.gt_index].tolist(), frame.pred_ids[match.pred_index].tolist(),
                           strict=True))
        for gt_id in frame.gt_ids.tolist():
            was_tracked, is_tracked = tally.tracked.get(gt_id), gt_id in matched
            if is_tracked and was_tracked is False:
                tally.frag += 1
            if is_tracked or was_tracked is not None:
                tally.tracked[gt_id] = is_tracked

        for gt_id, pred_id in matched.items():
            key: Hashable = gt_id if mode == "global" else (frame.camera, gt_id)
            before = last_output.get(key)
            if before is not None and before[0] != pred_id:
                tally.idsw += 1
                if before[1] != frame.camera:  # a hand-over or a conflict: decided once all frames are known
                    stamps = history.get(frame.camera, ([frame.stamp_ns], []))[0]
                    pending.append((len(switches), frame.stamp_ns - stamps[-1]))
                switches.append(SwitchEvent(frame.camera, frame.stamp_ns, gt_id, before[0], pred_id, before[1]))
            last_output[key] = (pred_id, frame.camera)

            seen = last_seen.get(gt_id)
            if seen is not None and seen[1] != frame.camera:
                tally.handovers += 1
                tally.handovers_correct += int(seen[0] == pred_id)
            last_seen[gt_id] = (pred_id, frame.camera)
        stamps, matches = history.setdefault(frame.camera, ([], []))
        stamps.append(frame.stamp_ns)
        matches.append(matched)

    for index, interval in pending:
        switches[index] = replace(switches[index], kind=_cross_camera_kind(switches[index], interval, history))
    per_camera = {camera: tallies[camera].metrics() for camera in sorted(tallies)}
    return EvaluationResult(mode, matcher.iou_threshold, carry, _overall(tallies, mode), per_camera, tuple(switches))


def _cross_camera_kind(event: SwitchEvent, interval_ns: int,
                       history: Mapping[str, tuple[list[int], list[dict[int, int]]]]) -> SwitchKind:
    """``conflict`` when the previous camera's frame nearest in time to the switch (within half the
    arrival camera's frame interval: the same stamp for synchronised cameras, the interleaved frame
    otherwise; a camera gone silent has none) still shows the target under its previous id, else
    ``handover``. Nearest rather than latest, so that the order in which two cameras' frames of one
    stamp are scored does not decide."""
    stamps, matches = history[event.previous_camera]
    k = bisect.bisect_left(stamps, event.stamp_ns)
    near = [i for i in (k - 1, k) if 0 <= i < len(stamps)]
    i = min(near, key=lambda j: (abs(stamps[j] - event.stamp_ns), -j))
    if 2 * abs(stamps[i] - event.stamp_ns) > interval_ns:
        return "handover"
    return "conflict" if matches[i].get(event.gt_id) == event.previous_pred_id else "handover"


def _overall(tallies: Mapping[str, _CameraTally], mode: str) -> Metrics:
    """Sum of the cameras; identities are pooled across cameras in global mode, (camera, id) in local mode."""
    pooled = _CameraTally()
    for tally in tallies.values():
        for name in ("frames", "num_gt", "num_pred", "matches", "idsw", "frag", "handovers", "handovers_correct"):
            setattr(pooled, name, getattr(pooled, name) + getattr(tally, name))
    if mode == "global":
        for tally in tallies.values():
            pooled.gt_ids |= tally.gt_ids
            pooled.pred_ids |= tally.pred_ids
            pooled.overlaps.update(tally.overlaps)
        return pooled.metrics()
    metrics = pooled.metrics(idtp=sum(max_identity_overlap(t.overlaps) for t in tallies.values()))
    return Metrics(**{**asdict(metrics),
                      "num_gt_ids": sum(len(t.gt_ids) for t in tallies.values()),
                      "num_pred_ids": sum(len(t.pred_ids) for t in tallies.values())})
