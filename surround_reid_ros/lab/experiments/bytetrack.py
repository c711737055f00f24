"""The peer row of Table 1: tracking-by-detection on the same detections, the way users would
otherwise track vehicles — a constant-velocity Kalman filter per track and ByteTrack's two-stage
association (high-score detections first, then the low-score ones for the tracks left over),
Hungarian on IoU. Written here from the ByteTrack paper's description (Zhang et al., ECCV 2022).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from surround_reid_ros.core.boxes import iou_matrix
from surround_reid_ros.core.tracking.camera_tracker import LOST, TENTATIVE, TRACKED, DetectionInput
from surround_reid_ros.core.tracking.kalman import KalmanBox


@dataclass(frozen=True)
class ByteTrackParams:
    high_score: float = 0.6  # first-stage detections
    low_score: float = 0.1  # second stage: between low_score and high_score
    new_track_score: float = 0.7  # an unmatched high detection above this starts a track
    match_iou: float = 0.2  # 1 - IoU must be below 0.8 in the first stage (ByteTrack's thresh)
    second_iou: float = 0.5
    max_lost: int = 30  # frames a track may go unmatched before it is removed
    confirm_hits: int = 2


@dataclass
class ByteTrackTrack:
    local_id: int
    kalman: KalmanBox
    box: np.ndarray
    state: int = TENTATIVE
    hits: int = 1
    missed: int = 0
    age: int = 0
    is_new: bool = True
    keypoints: tuple = ()
    tracking_confidence: float = 1.0

    @property
    def report_state(self) -> int:
        """The state published, as CameraTracker's tracks have it: the peer reports only boxes a
        detection confirmed this frame, so it never coasts."""
        return self.state


@dataclass
class ByteTracker:
    params: ByteTrackParams = field(default_factory=ByteTrackParams)
    tracks: list[ByteTrackTrack] = field(default_factory=list)
    _next_id: int = 1

    def step(self, image: np.ndarray, detections: list[DetectionInput]) -> list[ByteTrackTrack]:
        p = self.params
        dets = [d for d in detections if np.isfinite(d.box).all() and d.box[2] > d.box[0] and d.box[3] > d.box[1]]
        for t in self.tracks:
            t.kalman.predict()
            t.box = t.kalman.box
            t.age += 1
            t.is_new = False
        high = [d for d in dets if d.score >= p.high_score]
        low = [d for d in dets if p.low_score <= d.score < p.high_score]
        pool = list(range(len(self.tracks)))
        matched_high, pool, unmatched_high = self._match(pool, high, p.match_iou)
        matched_low, pool, _ = self._match(pool, low, p.second_iou)
        for ti, d in matched_high + matched_low:
            t = self.tracks[ti]
            t.kalman.update(d.box)
            t.box, t.hits, t.missed, t.keypoints = t.kalman.box, t.hits + 1, 0, d.keypoints
            t.tracking_confidence = d.score
            if t.hits >= p.confirm_hits:
                t.state = TRACKED
        report = []
        for ti in pool:
            self.tracks[ti].missed += 1
        keep = []
        for t in self.tracks:
            if t.missed > p.max_lost or (t.state == TENTATIVE and t.missed > 0):
                t.state = LOST
                report.append(t)
            else:
                keep.append(t)
        self.tracks = keep
        for d in unmatched_high:
            if d.score >= p.new_track_score:
                self.tracks.append(ByteTrackTrack(self._next_id, KalmanBox(d.box), d.box.copy(), keypoints=d.keypoints,
                                                  tracking_confidence=d.score))
                self._next_id += 1
        # tracks that missed this frame are reported only while they are still matched recently
        return [t for t in self.tracks if t.missed == 0] + report

    def _match(self, pool: list[int], dets: list[DetectionInput], min_iou: float):
        if not pool or not dets:
            return [], pool, dets
        iou = iou_matrix(np.stack([self.tracks[i].box for i in pool]), np.stack([d.box for d in dets]))
        rows, cols = linear_sum_assignment(-iou)
        pairs = [(r, c) for r, c in zip(rows, cols, strict=True) if iou[r, c] >= min_iou]
        used_r, used_c = {r for r, _ in pairs}, {c for _, c in pairs}
        return ([(pool[r], dets[c]) for r, c in pairs], [pool[r] for r in range(len(pool)) if r not in used_r],
                [dets[c] for c in range(len(dets)) if c not in used_c])
