"""All vehicles of one camera: one SiamRPN++ target per vehicle, the paper's quality evaluation
mechanism on top, and detections to start, confirm and refresh tracks. No rclpy here: the
camera_tracker node and the offline ablation call the same ``CameraTracker.step``.

Per frame:
1. every active target is tracked in one batched pass (C_T per target);
2. IoU_R against the target's previous box, C_R = C_T x IoU_R;
3. detections are matched to tracks in two stages: Hungarian on IoU (at least ``match_iou``),
   then, among what is left, a drifted track whose box centre lies inside a detection
   (IoU at least ``recover_iou``) that holds most of its box (``recover_containment``): a
   vehicle that grows fast as it approaches keeps its id, and a track whose vehicle the
   detector missed does not claim the neighbour's box that covers its centre.
   The IoU of the first stage blends the tracker's box with a constant-velocity prediction
   (a Kalman filter fed the detection-corrected boxes; ``motion_weight``): where two vehicles
   cross, a Siamese tracker may jump to the one in front, the prediction does not;
4. template update (Eq. 3): a matched track whose M-frame means fall below T1 and T2 gets
   its template re-initialised from the detection, and that frame is tracked again (Fig. 4);
   then every matched track's box moves towards its detection by ``detection_weight`` and the
   tracker's state with it (the next search crop is centred and sized on the corrected box);
   a track no detection supports this frame moves its box towards its motion prediction by
   ``unsupported_motion_weight``, and its tracker's state with it (a Siamese tracker behind a
   vehicle it cannot see slides onto the one in front; the prediction goes on with its own);
5. occlusion (Eq. 4): of two tracks with OC > T_O the one with lower C_R is occluded; it keeps
   tracker and id for up to N consecutive occluded frames, then is removed for good. With
   ``occlusion_by_detection`` a track matched to a detection this frame is in view, so of a
   pair where only one has a detection the other is the occluded one (a Siamese tracker that
   slid onto the vehicle in front scores high there: its C_R would make the visible vehicle's
   track the occluded one); C_R decides between two tracks with detections or two without;
6. detections no track explains (IoU with every track below ``new_track_iou``) start new
   tracks (new targets for the fusion node) if they score at least ``min_score``, or at least
   ``contested_min_score`` where they overlap a track at all: a partly hidden vehicle beside
   or behind a tracked one is where duplicates, re-births and swaps begin, and the detector
   scores it low;
7. a track that no detection has supported for ``max_unsupported`` frames is lost; one
   unsupported for more than ``report_unsupported`` frames is reported as coasting
   (``report_state``; kept with tracker and id, its box the tracker's guess alone) until a
   detection supports it again (only what is published changes: the rules above read ``state``);
8. (beyond the paper) each track's wheel-ground points, which the fusion lifts to the ground,
   are smoothed over frames by a Kalman filter per wheel (``wheel_filter``, ``wheel_filter.py``)
   and move on with their velocity between detections, instead of the detection's noisy points
   as they come, frozen while no detection supports the track.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from scipy.optimize import linear_sum_assignment

from surround_reid_ros.core.boxes import containment_matrix, iou_matrix
from surround_reid_ros.core.params import param
from surround_reid_ros.core.tracking.kalman import KalmanBox
from surround_reid_ros.core.tracking.quality import (
    OcclusionCounter,
    TemplateUpdateGate,
    UpdateMetric,
    box_centres,
    box_iou,
    iou_r,
    occluded,
)
from surround_reid_ros.core.tracking.wheel_filter import WheelFilter, WheelFilterParams

TENTATIVE, TRACKED, OCCLUDED, LOST, COASTING = 0, 1, 2, 3, 4  # surround_reid_msgs/Tracklet STATE_*


def _usable(box: np.ndarray) -> bool:
    """A predicted box with a finite extent of at least 2 px each way (a long prediction of a
    shrinking box can turn over)."""
    return bool(np.isfinite(box).all() and box[2] - box[0] >= 2 and box[3] - box[1] >= 2)


class SingleTargetTracker(Protocol):
    """What CameraTracker needs of the per-target tracker (SiamRPNTracker provides it)."""

    def init(self, image: np.ndarray, boxes: np.ndarray) -> list: ...

    def track(self, image: np.ndarray, states: list) -> tuple[np.ndarray, np.ndarray]: ...

    def correct(self, states: list, boxes: np.ndarray) -> None: ...


@dataclass(frozen=True)
class CameraTrackerParams:
    r: float = param(64.0, "side of the IoU_R squares, pixels", unit="px", min=1.0)
    m: int = param(5, "frames averaged by the template update rule (M)", unit="frames", min=1, max=100)
    t1: float = param(0.8, "IoU_R threshold of the template update (T1)", min=0.0, max=1.0)
    t2: float = param(0.7, "C_R threshold of the template update (T2)", min=0.0, max=1.0)
    template_update: UpdateMetric = param("iou_r", "template update gate", choices=('none', 'iou_t', 'iou_r'))
    t_o: float = param(0.7, "occlusion coefficient of severe occlusion (T_O)", min=0.0, max=1.0)
    n_occluded: int = param(4, "frames an occluded track keeps its id (N)", unit="frames", min=0, max=1000)
    match_iou: float = param(0.3, "least IoU of a detection supporting a track", min=0.0, max=1.0)
    new_track_iou: float = param(0.1, "IoU with a track above which a detection starts nothing", min=0.0, max=1.0)
    min_score: float = param(0.6, "least detection score that starts a track", min=0.0, max=1.0)
    contested_min_score: float = param(0.7, "least score of a detection that overlaps a track (IoU above 0, below "
                                            "new_track_iou) to start another beside it", min=0.0, max=1.0)
    confirm_hits: int = param(2, "supported frames before a track is reported as tracked",
                                 unit="frames", min=1, max=100)
    max_unsupported: int = param(15, "frames without detections before a track is lost",
                                     unit="frames", min=1, max=10000)
    report_unsupported: int = param(5, "frames without detections after which a kept track is published as coasting "
                                       "(state 4: id kept, box the tracker's guess)", unit="frames", min=0, max=10000)
    detection_weight: float = param(0.8, "weight of the matched detection in a track's box (0: the tracker's box)",
                                         min=0.0, max=1.0)
    recover_iou: float = param(0.05, "second association stage: least IoU for a drifted track whose centre lies in a "
                                     "detection (0: off)", min=0.0, max=1.0)
    # ... and the least share of the track's box inside that detection: a track grown over by its approaching
    # vehicle's box passes, one beside a neighbour whose box covers its centre does not (0: off; 0.85 chosen
    # on train A / B / C: docs/design/tracking.md)
    recover_containment: float = param(0.85, "second association stage: least share of the track's box inside that "
                                             "detection (0: off)", min=0.0, max=1.0)
    motion_weight: float = param(0.8, "share of the motion-predicted box's IoU in the first association stage (0: the "
                                      "tracker's box only)", min=0.0, max=1.0)
    unsupported_motion_weight: float = param(0.3, "weight of the motion prediction in the box of a track without a "
                                                  "detection this frame (0: the tracker's box alone)", min=0.0, max=1.0)
    occlusion_by_detection: bool = param(True, "of two severely overlapping tracks, the one without a detection this "
                                               "frame is the occluded one (false: the lower C_R alone, as the paper)")
    wheel_filter: bool = param(True, "smooth each track's wheel points over frames with a constant-velocity Kalman "
                                     "filter (false: the matched detection's points as they come, kept between "
                                     "detections)")
    # most tracks one camera keeps: a detector gone wrong (thousands of boxes in a frame) would otherwise start a
    # tracker on each, and one frame would take minutes and gigabytes; the best-scoring new detections go first
    max_tracks: int = param(64, "most vehicles tracked at once in the camera; beyond them, the best-scoring new "
                                "detections start first and the rest are counted (over_capacity) and warned of",
                                unit="tracks", min=1, max=1024)
    # the wheel filter's values (WheelFilterParams has what each means)
    wheel_sigma_px: float = param(WheelFilterParams.sigma_px, "the detector's wheel-point noise, pixels: base",
                                                              unit="px", min=0.0)
    wheel_sigma_rel: float = param(WheelFilterParams.sigma_rel, "the detector's wheel-point noise: share of the box "
                                                                "height added to the base", min=0.0, max=1.0)
    wheel_occluded_factor: float = param(WheelFilterParams.occluded_factor, "noise multiplier for a wheel the detector "
                                                                            "marks occluded", min=1.0)
    wheel_accel_rel: float = param(WheelFilterParams.accel_rel, "wheel filter process noise: acceleration, share of "
                                                                "the box height per frame^2", min=0.0, max=1.0)
    wheel_gate_chi2: float = param(WheelFilterParams.gate_chi2, "a wheel point this far from the filter's prediction "
                                                                "(Mahalanobis d^2) restarts the filter", min=0.0)

    def wheel_filter_params(self) -> WheelFilterParams:
        return WheelFilterParams(self.wheel_sigma_px, self.wheel_sigma_rel, self.wheel_occluded_factor,
                                 self.wheel_accel_rel, self.wheel_gate_chi2)


@dataclass(frozen=True)
class DetectionInput:
    box: np.ndarray  # (4,) x_min, y_min, x_max, y_max
    score: float
    keypoints: tuple = ()  # (front, rear) wheel points as the message carries them, passed through


@dataclass
class Track:
    local_id: int
    target: object  # the single-target tracker's state
    box: np.ndarray
    gate: TemplateUpdateGate
    occlusion: OcclusionCounter
    state: int = TENTATIVE
    tracking_confidence: float = 1.0
    iou_r: float = 1.0
    iou_t: float = 1.0  # plain IoU with the previous box (the ablation's "+IoU_T + C_T" gate)
    reid_confidence: float = 1.0
    occlusion_coefficient: float = 0.0
    age: int = 0
    hits: int = 1
    unsupported: int = 0
    is_new: bool = True
    template_updated: bool = False
    report_state: int = TENTATIVE  # the state published: ``state``, or COASTING (see step 7)
    keypoints: tuple = ()  # the (front, rear) wheel points reported this frame
    wheels: WheelFilter | None = None  # smooths them over frames (``wheel_filter``)
    motion: KalmanBox = field(init=False)  # constant-velocity prediction from the detection-corrected boxes

    def __post_init__(self) -> None:
        self.motion = KalmanBox(self.box)


@dataclass
class TrackerStats:
    started: int = 0
    lost: int = 0
    removed_occluded: int = 0
    template_updates: int = 0
    skipped_detections: int = 0  # non-finite or empty boxes
    restarts: int = 0  # times the tracks were dropped because the source started over
    over_capacity: int = 0  # new detections that started nothing because max_tracks were tracked


@dataclass
class CameraTracker:
    single: SingleTargetTracker
    params: CameraTrackerParams = field(default_factory=CameraTrackerParams)
    tracks: list[Track] = field(default_factory=list)
    stats: TrackerStats = field(default_factory=TrackerStats)
    _next_id: int = 1

    @property
    def next_id(self) -> int:
        """The local id the next new track gets."""
        return self._next_id

    def restart(self) -> None:
        """Drop every track: the source started over (a bag played again), and a track of the old
        pass would be searched for where the new pass has no vehicle. Local ids go on counting, so
        that no id of the old pass comes back meaning another vehicle."""
        self.tracks = []
        self.stats.restarts += 1

    def step(self, image: np.ndarray, detections: list[DetectionInput]) -> list[Track]:
        """Advance one frame; returns the tracks to report (lost ones once, with state LOST)."""
        p = self.params
        dets = self._clean(detections, image.shape[1], image.shape[0])
        for t in self.tracks:
            t.is_new = t.template_updated = False
            t.age += 1
            t.motion.predict()
        self._track_targets(image)
        matches, free = self._associate(dets)  # 3: detections to tracks
        measured = self._support(image, matches, dets)
        matched_ids = {ti for ti, _ in matches}
        unmatched = [i for i in range(len(self.tracks)) if i not in matched_ids]
        for ti in unmatched:
            self.tracks[ti].unsupported += 1
        self._retrack(image, [ti for ti, _ in matches if self.tracks[ti].template_updated])
        if p.detection_weight > 0:  # the matched detection corrects the box (and next search)
            self._pull([self.tracks[ti] for ti, _ in matches], [dets[di].box for _, di in matches],
                       p.detection_weight)
        if p.unsupported_motion_weight > 0:  # no detection: the motion prediction steers the box
            lone = [self.tracks[ti] for ti in unmatched if _usable(self.tracks[ti].motion.box)]
            self._pull(lone, [t.motion.box for t in lone], p.unsupported_motion_weight)
        for ti, _ in matches:
            self.tracks[ti].motion.update(self.tracks[ti].box)
        for ti, t in enumerate(self.tracks):
            self._report_wheels(t, measured.get(ti, ()))
        report = self._occlusion()
        self._start_tracks(image, [dets[i] for i in free if dets[i].score >= p.min_score])
        for t in self.tracks + report:  # 7: what is published
            coasting = t.state in (TRACKED, OCCLUDED) and t.unsupported > p.report_unsupported
            t.report_state = COASTING if coasting else t.state
        return self.tracks + report

    def _track_targets(self, image: np.ndarray) -> None:
        """Steps 1-2: every target tracked in one batch; its centre drift IoU_R and C_R = C_T x IoU_R."""
        if not self.tracks:
            return
        previous = np.stack([t.box for t in self.tracks])
        boxes, scores = self.single.track(image, [t.target for t in self.tracks])
        drift = iou_r(previous, boxes, self.params.r)
        plain = box_iou(previous, boxes)
        for t, box, c_t, d, iou_t in zip(self.tracks, boxes, scores, drift, plain, strict=True):
            t.box, t.tracking_confidence, t.iou_r = box, float(c_t), float(d)
            t.reid_confidence = float(c_t * d)
            t.iou_t = float(iou_t)

    def _support(self, image: np.ndarray, matches: list[tuple[int, int]], dets: list[DetectionInput]
                 ) -> dict[int, tuple]:
        """The matched tracks' hits, confirmation and the template update gate (step 4, Eq. 3: a
        template re-initialised from the detection); track index -> its detection's wheel points."""
        p = self.params
        measured: dict[int, tuple] = {}
        for ti, di in matches:
            t, d = self.tracks[ti], dets[di]
            t.hits += 1
            t.unsupported = 0
            measured[ti] = d.keypoints
            if t.state == TENTATIVE and t.hits >= p.confirm_hits:
                t.state = TRACKED
            overlap, conf = ((t.iou_r, t.reid_confidence) if p.template_update == "iou_r"
                             else (t.iou_t, t.tracking_confidence))
            if t.gate.observe(overlap, conf):
                t.target = self.single.init(image, d.box[None])[0]
                t.gate.reset()
                t.template_updated = True
                self.stats.template_updates += 1
        return measured

    def _retrack(self, image: np.ndarray, updated: list[int]) -> None:
        """Fig. 4: the tracks whose template was updated are tracked again on this frame."""
        if not updated:
            return
        boxes, scores = self.single.track(image, [self.tracks[i].target for i in updated])
        for i, box, c_t in zip(updated, boxes, scores, strict=True):
            t = self.tracks[i]
            t.box, t.tracking_confidence = box, float(c_t)
            t.reid_confidence = float(c_t * t.iou_r)

    def _occlusion(self) -> list[Track]:
        """Step 5 (Eq. 4) and 7: of two severely overlapping tracks the one with lower C_R (or without a
        detection) is occluded, kept up to N frames; unsupported ones past ``max_unsupported`` are lost.
        The tracks lost this frame, reported once."""
        p = self.params
        report: list[Track] = []
        if not self.tracks:
            return report
        prefer = np.array([float(t.state == OCCLUDED) + 1e-6 * t.local_id for t in self.tracks])
        seen = np.array([t.unsupported == 0 for t in self.tracks]) if p.occlusion_by_detection else None
        mask, worst = occluded(np.stack([t.box for t in self.tracks]),
                               np.array([t.reid_confidence for t in self.tracks]), p.t_o, prefer, seen=seen)
        keep = []
        for t, is_occ, oc in zip(self.tracks, mask, worst, strict=True):
            t.occlusion_coefficient = float(oc)
            if t.occlusion.observe(bool(is_occ)):
                t.state = LOST
                self.stats.removed_occluded += 1
                report.append(t)
                continue
            if is_occ:
                t.state = OCCLUDED
            elif t.state == OCCLUDED:
                t.state = TRACKED
            if not is_occ and t.unsupported > p.max_unsupported:
                t.state = LOST
                self.stats.lost += 1
                report.append(t)
                continue
            keep.append(t)
        self.tracks = keep
        return report

    def _start_tracks(self, image: np.ndarray, starters: list[DetectionInput]) -> None:
        """Step 6: detections no track explains start tracks, the best-scoring first up to ``max_tracks``."""
        p = self.params
        if not starters:
            return
        fresh = starters
        if self.tracks:  # each detection's largest overlap with a track decides whether, and at what score
            nearest = iou_matrix(np.stack([d.box for d in starters]), np.stack([t.box for t in self.tracks]))
            fresh = [d for d, iou in zip(starters, nearest.max(axis=1), strict=True)
                     if iou < p.new_track_iou and (iou <= 0 or d.score >= p.contested_min_score)]
        room = max(0, p.max_tracks - len(self.tracks))
        if len(fresh) > room:
            self.stats.over_capacity += len(fresh) - room
            fresh = sorted(fresh, key=lambda d: -d.score)[:room]
        if not fresh:
            return
        targets = self.single.init(image, np.stack([d.box for d in fresh]))
        for d, target in zip(fresh, targets, strict=True):
            track = Track(self._next_id, target, d.box.copy(), TemplateUpdateGate(p.m, p.t1, p.t2, p.template_update),
                          OcclusionCounter(p.n_occluded),
                          wheels=WheelFilter(p.wheel_filter_params()) if p.wheel_filter else None,
                          state=TRACKED if p.confirm_hits <= 1 else TENTATIVE)
            self._report_wheels(track, d.keypoints)
            self.tracks.append(track)
            self._next_id += 1
            self.stats.started += 1

    def _pull(self, tracks: list[Track], boxes: list[np.ndarray], weight: float) -> None:
        """Move each track's box towards its box in ``boxes`` by ``weight``, and its tracker's state
        with it (the next search crop is centred and sized on the result)."""
        if not tracks:
            return
        for t, box in zip(tracks, boxes, strict=True):
            t.box = (1 - weight) * t.box + weight * box
        self.single.correct([t.target for t in tracks], np.stack([t.box for t in tracks]))

    @staticmethod
    def _report_wheels(track: Track, keypoints: tuple) -> None:
        """The wheel points a track reports: its filter's, or the detection's as they come (kept
        between detections)."""
        if track.wheels is not None:
            track.keypoints = track.wheels.step(keypoints, float(track.box[3] - track.box[1]))
        elif keypoints:
            track.keypoints = keypoints

    def _clean(self, detections: list[DetectionInput], width: int, height: int) -> list[DetectionInput]:
        out = []
        for d in detections:
            b = np.asarray(d.box, float)
            if b.shape != (4,) or not np.isfinite(b).all() or b[2] <= b[0] or b[3] <= b[1]:
                self.stats.skipped_detections += 1
                continue
            clipped = np.clip(b, [0, 0, 0, 0], [width, height, width, height])
            if clipped[2] - clipped[0] < 2 or clipped[3] - clipped[1] < 2:
                self.stats.skipped_detections += 1
                continue
            out.append(DetectionInput(clipped, float(d.score), d.keypoints))
        return out

    def _associate(self, dets: list[DetectionInput]) -> tuple[list[tuple[int, int]], list[int]]:
        if not self.tracks or not dets:
            return [], list(range(len(dets)))
        det_boxes = np.stack([d.box for d in dets])
        track_boxes = np.stack([t.box for t in self.tracks])
        iou = iou_matrix(track_boxes, det_boxes)
        w = self.params.motion_weight
        if w > 0:
            predicted = np.stack([t.motion.box for t in self.tracks])
            iou = (1 - w) * iou + w * iou_matrix(predicted, det_boxes)
        rows, cols = linear_sum_assignment(-iou)
        matches = [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if iou[r, c] >= self.params.match_iou]
        if self.params.recover_iou > 0:  # a drifted track whose centre lies in a leftover detection keeps its id
            tracks_used, dets_used = {r for r, _ in matches}, {c for _, c in matches}
            tracks_left = [i for i in range(len(self.tracks)) if i not in tracks_used]
            dets_left = [j for j in range(len(dets)) if j not in dets_used]
            if tracks_left and dets_left:
                sub = iou[np.ix_(tracks_left, dets_left)]
                own = track_boxes[tracks_left]
                centres = box_centres(own)[:, None, :]
                boxes = det_boxes[dets_left][None]
                inside = ((centres >= boxes[..., :2]) & (centres <= boxes[..., 2:])).all(axis=-1)
                sub = np.where(inside & (sub >= self.params.recover_iou), sub, 0.0)
                if self.params.recover_containment > 0:
                    sub = np.where(containment_matrix(own, boxes[0]) >= self.params.recover_containment, sub, 0.0)
                for r, c in zip(*linear_sum_assignment(-sub), strict=True):
                    if sub[r, c] > 0:
                        matches.append((tracks_left[r], dets_left[c]))
        used = {c for _, c in matches}
        return matches, [j for j in range(len(dets)) if j not in used]
