"""FusionEngine: per-camera tracklets in, globally consistent ids out (paper Sec. 3.2-3.3).

Frames are processed one camera-frame at a time, in stamp order (for frames of one stamp: left,
front, right — the paper's order, left<->front first, then front<->right). Per frame:

1. a tracklet whose local id is mapped keeps its global id (``RULE_KNOWN``); lost tracklets
   release their local id;
2. a tracklet seen for the first time in state tracked/occluded is a *new target* (tentative
   ones wait until the camera tracker confirms them, so false positives do not spend gallery
   lookups and ids). Its rule comes from the image side it appears on (``CameraRegions``):
   outer side of left/right -> its own camera's recently ended ids; elsewhere on left/right ->
   the front camera's ids; left/right side of the front camera -> the left/right camera's;
3. each candidate gets s1 = ln(1/D_F + 1) from the gallery and, from the wheel points on the
   ground, s2 = ln(1/D_K + 1) and an admissibility test (``spatial``); the candidate's last
   ground observation is moved by its velocity to the new target's stamp and its ellipse grows
   with the time gap; s = (alpha*s1 + beta*s2)/(alpha+beta) over the scores available;
4. new targets and admissible candidates are paired greedily by descending s above
   ``threshold`` (one global id per camera at a time); the rest get new global ids;
5. features of new targets, and every ``gallery_every`` frames of confirmed good tracks
   (C_R >= ``gallery_min_quality``, box not cut by the image border), go into the gallery;
6. beyond the paper, a first association that went wrong is corrected later: tracks of two
   cameras whose wheels have agreed, and only with each other, over their last ``merge_frames``
   frames (two, where no other track comes near) end up under one id (``_reconcile``: merge,
   relabel, or swap of crossed ids).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Container
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from surround_reid_ros.core.fusion.gallery import Gallery, score_of_distance
from surround_reid_ros.core.fusion.regions import (
    OPPOSITE,
    RULE_KNOWN,
    RULE_LEFT_RIGHT,
    RULE_NEW_ID,
    RULE_NONE,
    RULE_RIGHT_LEFT,
    RULE_SAME_CAMERA,
    CameraRegions,
    regions_from_rig,
)
from surround_reid_ros.core.fusion.spatial import GroundWheels, SpatialParams, compare, lift_wheels, mahalanobis_all
from surround_reid_ros.core.geometry.rig import Rig
from surround_reid_ros.core.params import param

MERGE_BLOCKERS = (  # FusionEngine.merge_blocker's answers, in the order it checks them
    "an id no longer held", "never compared recently", "fewer comparisons than merge_frames",
    "mean d^2 above merge_mean_chi2", "a rival within merge_margin", "crossed; the other pair never compared recently",
    "crossed; the other pair short of evidence or above merge_mean_chi2",
    "crossed; the other pair has a rival within merge_margin", "agrees; not acted on this frame")
TENTATIVE, TRACKED, OCCLUDED, LOST, COASTING = 0, 1, 2, 3, 4  # surround_reid_msgs/Tracklet STATE_*
CAMERA_ORDER = {"left": 0, "front": 1, "right": 2}  # within one stamp (paper: left<->front, then front<->right)
_NO_WHEELS = np.zeros((2, 3))  # no usable wheel point (visibility 0)


class FeatureSource(Protocol):
    """What the engine needs of the re-ID network (reid.FeatureExtractor provides it).

    The engine decodes the frame and hands it over; a source whose ``decodes_itself`` is true
    gets the frame as given to ``process`` (an array or the function that decodes it) and
    decodes only when it needs pixels (``fusion.tuning.MemoisedFeatures`` often does not).
    """

    def extract(self, image: np.ndarray, boxes: np.ndarray) -> np.ndarray | None: ...


class OutOfOrder(ValueError):
    """A camera frame older than the last one processed for that camera."""


@dataclass(frozen=True)
class FusionParams:
    alpha: float = param(1.0, "weight of the appearance score s1", min=0.0)
    beta: float = param(1.0, "weight of the spatial score s2", min=0.0)
    # least fused score s that inherits an id (tuned on train sequences, docs/design/fusion.md)
    threshold: float = param(0.55, "least fused score s that inherits a global id", min=0.0)
    appearance_only_threshold: float = param(0.8, "least score of a candidate scored on s1 alone (no wheel points to "
                                                  "compare)", min=0.0)
    use_appearance: bool = param(True, "score candidates by re-ID features (s1)")
    use_spatial: bool = param(True, "score and gate candidates by the wheel points on the ground (s2)")
    gallery_size: int = param(10, "features kept per global id (the latest good ones)",
                                  unit="features", min=1, max=1000)
    gallery_every: int = param(5, "frames between gallery updates of one track", unit="frames", min=1, max=1000)
    gallery_min_quality: float = param(0.5, "least C_R of a track whose crop goes into the gallery", min=0.0, max=1.0)
    gallery_ttl_s: float = param(10.0, "seconds unseen after which an id leaves the gallery", unit="s", min=0.0)
    border_px: float = param(4.0, "boxes this close to the image border are cut: no gallery update", unit="px", min=0.0)
    handover_window_s: float = param(1.0, "seconds after it was last seen that another camera's track is a candidate",
                                          unit="s", min=0.0)
    same_camera_window_s: float = param(5.0, "seconds an ended track can be re-identified in its own camera",
                                             unit="s", min=0.0)
    own_camera_fallback: bool = param(False, "also offer a camera's recently ended ids to new targets of the "
                                             "cross-camera rules")
    retry_frames: int = param(30, "frames after a new id during which the target is associated again (0: once, as the "
                                  "paper)", unit="frames", min=0, max=10000)
    retry_every: int = param(1, "frames between those retries", unit="frames", min=1, max=1000)
    merge_frames: int = param(4, "frames of agreeing wheels before two cameras' ids of one vehicle become one, or a "
                                 "track that jumped takes the right id (0: off, the paper)",
                                 unit="frames", min=0, max=10000)
    merge_window_s: float = param(0.1, "how old the other camera's wheel observation may be for that test (s)",
                                       unit="s", min=0.0)
    merge_margin: float = param(0.5, "a rival pair's mean Mahalanobis d^2 must exceed the agreeing pair's by this much",
                                     min=0.0)
    merge_mean_chi2: float = param(4.6, "the agreeing pair's mean Mahalanobis d^2 over its last frames is at most this",
                                        min=0.0)
    merge_fast_margin: float = param(2.0, "two tracks merge after 2 frames already where every rival pair's mean d^2 "
                                          "is this much above theirs (0: only after merge_frames)", min=0.0)
    rear_overlap: bool = param(True, "match the outer sides of left and right with each other where the rig's side "
                                     "cameras overlap (beyond the paper)")


@dataclass(frozen=True)
class TrackletInput:
    local_id: int
    box: np.ndarray  # (4,) x_min, y_min, x_max, y_max
    state: int
    reid_confidence: float = 1.0
    wheels: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))  # (front, rear) x (u, v, visibility)
    age: int | None = None  # the tracker's frames since the track started (None: not known, not checked)


def to_rig_pixels(tracklets: list[TrackletInput], scale: tuple[float, float]) -> list[TrackletInput]:
    """Tracklets of an image resized by ``scale`` (sx, sy), in the rig's pixels: boxes and wheel
    points divided by it, so that the engine's regions, borders and lens all apply as calibrated."""
    sx, sy = scale
    box_scale = np.array([sx, sy, sx, sy])
    out = []
    for tr in tracklets:
        wheels = np.array(tr.wheels, float).reshape(2, 3)
        wheels[:, 0] /= sx
        wheels[:, 1] /= sy
        out.append(replace(tr, box=np.asarray(tr.box, float) / box_scale, wheels=wheels))
    return out


@dataclass
class GlobalAssignment:
    global_id: int  # 0: none yet (tentative)
    local_id: int
    box: np.ndarray
    state: int
    reid_confidence: float
    ground_position: np.ndarray  # (2,) xy in the vehicle frame, NaN when unknown
    rule: int = RULE_NONE
    s1: float = float("nan")
    s2: float = float("nan")
    s: float = float("nan")


@dataclass
class _Seen:
    stamp_ns: int
    wheels: GroundWheels
    velocity: np.ndarray  # m/s of the wheel midpoint (zeros until two observations)
    u: float = float("nan")  # box centre column at the last observation
    wheels_ns: int = -1  # when ``wheels`` were measured (stamp_ns also moves on frames without wheels)

    def predicted(self, stamp_ns: int, speed_sigma_mps: float) -> GroundWheels:
        """The wheels moved by the velocity to ``stamp_ns``, their uncertainty grown with the gap."""
        dt = max(0.0, (stamp_ns - self.wheels_ns) / 1e9)
        return self.wheels.moved(self.velocity * dt, (speed_sigma_mps * dt) ** 2)


@dataclass
class _CameraState:
    local_to_global: dict[int, int] = field(default_factory=dict)
    seen: dict[int, _Seen] = field(default_factory=dict)  # global id -> last observation in this camera
    gallery_age: dict[int, int] = field(default_factory=dict)  # local id -> frames since its last gallery feature
    provisional: dict[int, int] = field(default_factory=dict)  # local id with a new id -> frames since then
    ages: dict[int, int] = field(default_factory=dict)  # local id -> its track's age in the last frame
    last_stamp_ns: int = -1

    def live(self) -> set[int]:
        return set(self.local_to_global.values())

    def local_of(self) -> dict[int, int]:
        """Global id -> the local id of the track that holds it."""
        return {gid: lid for lid, gid in self.local_to_global.items()}


@dataclass
class FusionStats:
    frames: int = 0
    new_targets: int = 0
    inherited: int = 0
    reassigned: int = 0  # new ids replaced by an inherited one on a retry
    merged: int = 0  # ids of two cameras found to be one vehicle (track-to-track merge)
    relabelled: int = 0  # tracks that had brought another vehicle's id and took the right one
    new_ids: int = 0
    features: int = 0
    out_of_order: int = 0
    restarts: int = 0  # times every id map was dropped because the source started over
    tracker_restarts: int = 0  # times a camera's local ids were dropped because its tracker started over
    id_wraps: int = 0  # times the global ids ran past uint32 and started again at 1
    by_rule: dict[int, int] = field(default_factory=dict)


class FusionEngine:
    def __init__(self, rig: Rig, features: FeatureSource | None, params: FusionParams | None = None,
                 regions: CameraRegions | None = None, spatial: SpatialParams | None = None,
                 first_id: int = 1) -> None:
        self.rig = rig
        self.features = features
        self.params = params or FusionParams()
        self.spatial = spatial or SpatialParams()
        self.regions = regions or regions_from_rig(rig)
        self.gallery = Gallery(self.params.gallery_size, self.params.gallery_ttl_s)
        self.cameras = {name: _CameraState() for name in rig.names}
        self.stats = FusionStats()
        if not 1 <= first_id < 2**32:
            raise ValueError(f"first_id must be a uint32 above 0, got {first_id}")
        self._next_id = first_id
        self.last_forgotten: tuple[int, int] | None = None  # (the local id that came back, ids dropped)
        # (camera, local id, other camera, local id) -> (decayed sum of capped Mahalanobis d^2, decayed
        # count, stamps compared, last stamp compared)
        self._agreement: dict[tuple[str, int, str, int], tuple[float, float, int, int]] = {}

    @property
    def next_id(self) -> int:
        """The global id the next new vehicle gets."""
        return self._next_id

    def restart(self) -> None:
        """Forget every camera's ids, the gallery and the cameras' agreement: the source started
        over (a bag played again), and the old pass's last positions and times mean nothing on the
        new one. Global ids go on counting, so that none of the old pass comes back meaning another
        vehicle."""
        self.gallery = Gallery(self.params.gallery_size, self.params.gallery_ttl_s)
        self.cameras = {name: _CameraState() for name in self.rig.names}
        self._agreement = {}
        self.stats.restarts += 1

    def _ids_reused(self, state: _CameraState, stamp_ns: int, tracklets: list[TrackletInput]) -> int | None:
        """A local id whose track is younger than in the camera's last frame: that is another track
        under an old id, so the camera's tracker started over (a restarted node counts from 1 again).
        Strictly younger: a source that leaves every age at 0 never trips it."""
        if stamp_ns <= state.last_stamp_ns:  # the same frame again proves nothing
            return None
        for tr in tracklets:
            last = state.ages.get(tr.local_id)
            if tr.age is not None and last is not None and tr.age < last:
                return tr.local_id
        return None

    def forget_tracks(self, camera: str) -> int:
        """The camera's tracker started over with ids of its own: its local ids now name other
        vehicles. Its id map and the cameras' agreement about its tracks go, as if every track had
        been reported lost; the vehicles' last positions in the camera and the gallery stay, so that
        they can be re-identified. Returns how many local ids were dropped."""
        state = self.cameras[camera]
        dropped = len(state.local_to_global)
        self.cameras[camera] = _CameraState(seen=state.seen, last_stamp_ns=state.last_stamp_ns)
        self._agreement = {k: v for k, v in self._agreement.items() if camera not in (k[0], k[2])}
        self.stats.tracker_restarts += 1
        return dropped

    def _new_id(self) -> int:
        """The next global id; past the uint32 of GlobalTrack.global_id they start again at 1 (0
        means "none"), counted in ``stats.id_wraps``."""
        gid, self._next_id = self._next_id, self._next_id + 1
        if self._next_id >= 2**32:
            self._next_id = 1
            self.stats.id_wraps += 1
        self.stats.new_ids += 1
        return gid

    def _usable_crop(self, camera: str, box: np.ndarray) -> bool:
        cam = self.rig[camera]
        b = self.params.border_px
        return bool(box[0] > b and box[1] > b and box[2] < cam.width - b and box[3] < cam.height - b)

    def process(self, camera: str, stamp_ns: int, tracklets: list[TrackletInput],
                image: np.ndarray | Callable[[], np.ndarray | None] | None = None,
                geometry: bool = True, pixel_scale: float = 1.0) -> list[GlobalAssignment]:
        """One camera frame; ``image`` (or a function that decodes it) only serves crops when needed.
        ``geometry`` False: the frame's pixels are not the rig's (an image of another size), so no
        point of it goes to the ground: its targets are matched by appearance alone.
        ``pixel_scale``: the frame's image is the rig's resized by this (its tracklets already in
        the rig's pixels, ``to_rig_pixels``), so a pixel of its keypoint noise is 1 / scale of the
        rig's: the base noise terms grow by as much."""
        if camera not in self.cameras:
            raise ValueError(f"unknown camera {camera!r} (rig has {', '.join(self.cameras)})")
        state = self.cameras[camera]
        if stamp_ns < state.last_stamp_ns:
            self.stats.out_of_order += 1
            raise OutOfOrder(f"{camera}: frame at {stamp_ns} ns is older than the last one ({state.last_stamp_ns} ns)")
        reused = self._ids_reused(state, stamp_ns, tracklets)
        if reused is not None:
            self.last_forgotten = (reused, self.forget_tracks(camera))
            state = self.cameras[camera]
        state.last_stamp_ns = stamp_ns
        for tr in tracklets:
            if tr.age is not None:
                state.ages[tr.local_id] = tr.age
        self.stats.frames += 1
        cam = self.rig[camera]
        spatial = self.spatial if pixel_scale == 1.0 else replace(
            self.spatial, pixel_sigma_px=self.spatial.pixel_sigma_px / pixel_scale,
            bearing_sigma_px=self.spatial.bearing_sigma_px / pixel_scale)
        out: list[GlobalAssignment] = []
        wheels: list[GroundWheels] = []
        new: list[int] = []
        retry: list[int] = []
        refresh: list[int] = []
        for tr in tracklets:
            box = np.asarray(tr.box, float)
            g = (lift_wheels(cam, tr.wheels, float(box[3] - box[1]), spatial, box) if geometry
                 else lift_wheels(cam, _NO_WHEELS, float(box[3] - box[1]), spatial))
            wheels.append(g)
            position = np.full(2, np.nan) if g.from_box else g.position()  # published: wheel points only
            a = GlobalAssignment(0, tr.local_id, box, tr.state, tr.reid_confidence, position)
            out.append(a)
            if tr.state == LOST:
                state.ages.pop(tr.local_id, None)
                a.global_id = state.local_to_global.pop(tr.local_id, 0)
                a.rule = RULE_KNOWN if a.global_id else RULE_NONE
                state.gallery_age.pop(tr.local_id, None)
                state.provisional.pop(tr.local_id, None)
                continue
            gid = state.local_to_global.get(tr.local_id)
            if tr.state == COASTING:  # its tracker holds it without detections: the id stays, nothing is learnt
                a.global_id, a.rule = (gid, RULE_KNOWN) if gid is not None else (0, RULE_NONE)
                continue
            if gid is not None:
                a.global_id, a.rule = gid, RULE_KNOWN
                self._observe(state, gid, stamp_ns, g, 0.5 * (box[0] + box[2]))
                if tr.local_id in state.provisional:
                    age = state.provisional[tr.local_id] = state.provisional[tr.local_id] + 1
                    if age > self.params.retry_frames:
                        del state.provisional[tr.local_id]
                    elif tr.state == TRACKED and age % max(1, self.params.retry_every) == 0:
                        retry.append(len(out) - 1)
                        continue
                age = state.gallery_age.get(tr.local_id, 0) + 1
                state.gallery_age[tr.local_id] = age
                if (age >= self.params.gallery_every and tr.state == TRACKED
                        and tr.reid_confidence >= self.params.gallery_min_quality and self._usable_crop(camera, box)):
                    refresh.append(len(out) - 1)
            elif tr.state in (TRACKED, OCCLUDED):
                new.append(len(out) - 1)
        targets = new + retry
        crops = new + refresh  # retries reuse the gallery's latest feature of their id: no crop each frame
        feats = self._extract(image, [out[i].box for i in crops]) if self.params.use_appearance else None
        target_feats: list[np.ndarray | None] = [feats[k] if feats is not None else None for k in range(len(new))]
        target_feats += [self.gallery.latest(out[i].global_id) for i in retry]
        matches = self._associate(camera, stamp_ns, [out[i] for i in targets], [wheels[i] for i in targets],
                                  target_feats, retries=len(retry))
        for k, i in enumerate(targets):
            a = out[i]
            match = matches.get(k)
            if k >= len(new):  # a retry: keep the id it has unless a candidate now passes
                if match is None:
                    continue
                self._reassign(state, a.local_id, a.global_id, match[0])
                state.provisional.pop(a.local_id, None)
                self.stats.reassigned += 1
            elif match is None:
                a.global_id, a.rule = self._new_id(), RULE_NEW_ID
                if self.params.retry_frames > 0:
                    state.provisional[a.local_id] = 0
            a.global_id, a.rule, a.s1, a.s2, a.s = match if match is not None else (a.global_id, a.rule, a.s1,
                                                                                   a.s2, a.s)
            if match is not None:
                self._confirm(match[0])
            self.stats.by_rule[a.rule] = self.stats.by_rule.get(a.rule, 0) + 1
            state.local_to_global[a.local_id] = a.global_id
            state.gallery_age[a.local_id] = 0
            self._observe(state, a.global_id, stamp_ns, wheels[i], 0.5 * (a.box[0] + a.box[2]))
            if k < len(new) and target_feats[k] is not None and self._usable_crop(camera, a.box):
                self.gallery.add(a.global_id, target_feats[k], stamp_ns)
        if feats is not None:
            for k, i in enumerate(refresh):
                self.gallery.add(out[i].global_id, feats[len(new) + k], stamp_ns)
                state.gallery_age[out[i].local_id] = 0
        if self.params.merge_frames > 0 and self.params.use_spatial:
            measured = {a.local_id: (a.global_id, w) for a, w in zip(out, wheels, strict=True)
                        if a.state == TRACKED and a.global_id and w.any}
            if self._reconcile(camera, stamp_ns, measured):  # this frame's ids may have changed too
                for a in out:
                    if a.state != LOST and a.global_id:
                        a.global_id = state.local_to_global.get(a.local_id, a.global_id)
        self._forget(stamp_ns)
        return out

    def _reconcile(self, camera: str, stamp_ns: int, measured: dict[int, tuple[int, GroundWheels]]) -> bool:
        """Track-to-track association after the fact (beyond the paper).

        Per pair of tracks (one of this camera, one of another) an exponentially weighted mean of
        their wheels' Mahalanobis d^2 over about the last ``merge_frames`` frames. A pair with two
        ids, compared at least ``merge_frames`` times, with a mean of at most ``merge_mean_chi2``
        and ``merge_margin`` below every rival pair of either track, is one vehicle under two ids;
        so is one compared twice already whose every rival (compared at least once) is
        ``merge_fast_margin`` above it, where no other vehicle is anywhere near.
        Either it got two ids at its first association, and the younger id gives way to the older
        everywhere (merge); or one of the two trackers jumped to this vehicle from another one and
        brought that vehicle's id along, which the jumping track's id shows by being live,
        elsewhere, on the other camera: that track alone takes the other's id (relabel). When each
        camera holds both ids and the two other tracks that carry them agree as well, two vehicles
        have their ids crossed between the cameras (two trackers swapped targets, or two lane-mates
        were handed over crosswise): the other camera's two tracks swap ids, the camera whose frame
        is being processed keeps its own.
        Returns whether any id changed.
        """
        p = self.params
        here = self.cameras[camera]
        here_live = here.live()
        window_ns = int(p.merge_window_s * 1e9)
        cap = 2 * self.spatial.gate_chi2  # one wild frame weighs, but does not decide alone
        decay = 1.0 - 1.0 / p.merge_frames  # the evidence is about the last frames: a track may have jumped
        actions: list[tuple[str, int, int, str, int]] = []  # (kind, old id, new id, camera, local id)
        here_local_of = here.local_of()
        partners: dict[tuple[str, int], int] = {}  # (camera, local id) of a swap -> the track it swaps with
        for name, st in self.cameras.items():
            if name == camera or not measured:
                continue
            local_of = st.local_of()
            others = [(local_of[g], g, s) for g, s in st.seen.items()
                      if g in local_of and s.wheels.any and 0 <= stamp_ns - s.wheels_ns <= window_ns]
            if not others:
                continue
            predicted = [seen.predicted(stamp_ns, self.spatial.speed_sigma_mps) for _, _, seen in others]
            d2_all = mahalanobis_all([w for _, w in measured.values()], predicted)
            for i, lid in enumerate(measured):
                for j, (other_lid, _other, _seen) in enumerate(others):
                    d2 = d2_all[i, j]
                    if not np.isfinite(d2):
                        continue
                    key = (camera, lid, name, other_lid)
                    total, weight, n, last = self._agreement.get(key, (0.0, 0.0, 0, -1))
                    if stamp_ns > last:
                        self._agreement[key] = (decay * total + min(d2, cap), decay * weight + 1.0, n + 1, stamp_ns)
            means = self._pair_means(camera, name, stamp_ns, measured)
            for lid, olid in means:
                g, h = measured[lid][0], st.local_to_global[olid]
                if g == h or self._pair_blocker(means, lid, olid) is not None:
                    continue
                g_there, h_here = g in local_of, h in here_live
                if not g_there and not h_here:
                    actions.append(("merge", max(g, h), min(g, h), "", 0))
                elif g_there and not h_here:  # this camera's track brought g from another vehicle
                    actions.append(("relabel", g, h, camera, lid))
                elif h_here and not g_there:  # the other camera's track brought h
                    actions.append(("relabel", h, g, name, olid))
                elif (here_local_of[h], local_of[g]) in means:  # ids crossed: two vehicles, each camera has both
                    partner, other_partner = here_local_of[h], local_of[g]
                    if self._pair_blocker(means, partner, other_partner, fast=False) is None:
                        actions.append(("swap", h, g, name, olid))  # the other camera's two tracks swap ids
                        partners[(name, olid)] = other_partner
        changed = False
        for kind, old, new, cam, local_id in actions:  # applied in turn: an earlier one may rule a later one out
            if kind == "merge":
                if not any({old, new} <= st.live() for st in self.cameras.values()):  # one camera sees both
                    self._merge(old, new)
                    changed = True
            elif kind == "swap":
                st = self.cameras[cam]
                partner = partners[(cam, local_id)]
                if st.local_to_global.get(local_id) == old and st.local_to_global.get(partner) == new:
                    self._swap(st, local_id, partner)
                    changed = True
            else:
                st = self.cameras[cam]
                if st.local_to_global.get(local_id) == old and new not in st.live():
                    self._relabel(st, local_id, old, new)
                    changed = True
        stale = p.merge_window_s * 1e9 + 1e9
        self._agreement = {k: v for k, v in self._agreement.items() if stamp_ns - v[3] <= stale}
        return changed

    def _pair_means(self, camera: str, other: str, stamp_ns: int,
                    tracks: Container[int]) -> dict[tuple[int, int], tuple[float, int]]:
        """(local id here, local id there) -> (mean capped d^2, comparisons) of the pairs of ``tracks``
        of ``camera`` with live tracks of ``other`` compared within ``merge_window_s``."""
        window_ns = int(self.params.merge_window_s * 1e9)
        live = self.cameras[other].local_to_global
        return {(lid, olid): (t / w, n) for (c, lid, o, olid), (t, w, n, last) in self._agreement.items()
                if c == camera and o == other and lid in tracks and olid in live and stamp_ns - last <= window_ns}

    def merge_blocker(self, camera: str, global_id: int, other: str, other_global_id: int, stamp_ns: int) -> str:
        """Why the track-to-track step has not (yet) joined ``global_id`` of ``camera`` and
        ``other_global_id`` of ``other``, one vehicle's two ids (a conflict), right after ``camera``'s
        frame at ``stamp_ns``: one of ``MERGE_BLOCKERS``. For diagnostics (``fusion.conflicts``); the
        pairs are those of every track of ``camera``, where the step itself takes this frame's
        tracked ones with wheel points."""
        here, there = self.cameras[camera], self.cameras[other]
        lid, olid = here.local_of().get(global_id), there.local_of().get(other_global_id)
        if lid is None or olid is None:
            return "an id no longer held"
        means = self._pair_means(camera, other, stamp_ns, here.local_to_global)
        if (lid, olid) not in means:
            return "never compared recently"
        blocker = self._pair_blocker(means, lid, olid)
        if blocker is not None:
            return blocker
        if other_global_id in here.live() and global_id in there.live():  # crossed: only a swap joins them
            crossing = (here.local_of()[other_global_id], there.local_of()[global_id])
            if crossing not in means:
                return "crossed; the other pair never compared recently"
            blocker = self._pair_blocker(means, *crossing, fast=False)
            if blocker == "a rival within merge_margin":
                return "crossed; the other pair has a rival within merge_margin"
            if blocker is not None:
                return "crossed; the other pair short of evidence or above merge_mean_chi2"
        return "agrees; not acted on this frame"

    def _pair_blocker(self, means: dict[tuple[int, int], tuple[float, int]], lid: int, olid: int,
                      fast: bool = True) -> str | None:
        """The track-to-track step's test of one compared pair: None where its two tracks are one
        vehicle, else which part failed (a ``MERGE_BLOCKERS`` entry). Short of ``merge_frames``
        comparisons the pair passes only by the fast path (``fast``: at least two, every rival
        ``merge_fast_margin`` above it)."""
        p = self.params
        mean, n = means[(lid, olid)]
        if n < p.merge_frames:
            early = (fast and p.merge_fast_margin > 0 and n >= 2 and mean <= p.merge_mean_chi2
                     and self._unrivalled(means, lid, olid, mean, p.merge_fast_margin, 1))
            return None if early else "fewer comparisons than merge_frames"
        if mean > p.merge_mean_chi2:
            return "mean d^2 above merge_mean_chi2"
        if not self._unrivalled(means, lid, olid, mean):
            return "a rival within merge_margin"  # another vehicle fits about as well: no evidence either way
        return None

    def _unrivalled(self, means: dict[tuple[int, int], tuple[float, int]], lid: int, olid: int, mean: float,
                    margin: float | None = None, min_evidence: int | None = None) -> bool:
        """No pair that shares one of the two tracks (with half the evidence) fits within ``merge_margin``."""
        p = self.params
        margin = p.merge_margin if margin is None else margin
        least = p.merge_frames // 2 if min_evidence is None else min_evidence
        return not any(m < mean + margin for (l2, o2), (m, n2) in means.items()
                       if (l2 == lid) != (o2 == olid) and n2 >= least)

    def _relabel(self, state: _CameraState, local_id: int, old: int, new: int) -> None:
        """One track of one camera takes the id ``new``; ``old`` stays with its other tracks."""
        state.local_to_global[local_id] = new
        state.provisional.pop(local_id, None)
        seen = state.seen.pop(old, None)
        if seen is not None:
            state.seen[new] = seen
        self.stats.relabelled += 1

    def _swap(self, state: _CameraState, local_id: int, partner: int) -> None:
        """Two tracks of one camera exchange their ids and the last observations of those ids; both
        ids are settled then (no more retries), as after a relabel."""
        first, second = state.local_to_global[local_id], state.local_to_global[partner]
        state.local_to_global[local_id], state.local_to_global[partner] = second, first
        state.provisional.pop(local_id, None)
        state.provisional.pop(partner, None)
        seen_first, seen_second = state.seen.pop(first, None), state.seen.pop(second, None)
        if seen_first is not None:
            state.seen[second] = seen_first
        if seen_second is not None:
            state.seen[first] = seen_second
        self.stats.relabelled += 2

    def _merge(self, drop: int, keep: int) -> None:
        """Every track, observation and feature of ``drop`` goes to ``keep``."""
        for st in self.cameras.values():
            for local_id, gid in list(st.local_to_global.items()):
                if gid in (drop, keep):
                    st.local_to_global[local_id] = keep
                    st.provisional.pop(local_id, None)
            seen = st.seen.pop(drop, None)
            if seen is not None and (keep not in st.seen or st.seen[keep].stamp_ns < seen.stamp_ns):
                st.seen[keep] = seen
        self.gallery.merge(drop, keep)
        self.stats.merged += 1

    def _confirm(self, gid: int) -> None:
        """An id another target inherited is settled: the tracks holding it stop retrying."""
        for st in self.cameras.values():
            for local_id in [lid for lid in st.provisional if st.local_to_global.get(lid) == gid]:
                del st.provisional[local_id]

    def _reassign(self, state: _CameraState, local_id: int, old: int, new: int) -> None:
        """A provisional id gives way to an inherited one: its features and observations follow."""
        self.gallery.merge(old, new)
        seen = state.seen.pop(old, None)
        if seen is not None and new not in state.seen:
            state.seen[new] = seen
        state.local_to_global[local_id] = new

    def _extract(self, image, boxes: list[np.ndarray]) -> np.ndarray | None:
        if not boxes or self.features is None or image is None:
            return None
        frame = image if getattr(self.features, "decodes_itself", False) or not callable(image) else image()
        if frame is None:
            return None
        feats = self.features.extract(frame, np.stack(boxes))
        if feats is not None:
            self.stats.features += len(boxes)
        return feats

    @staticmethod
    def wheels_of(keypoints: tuple) -> np.ndarray:
        """(front, rear) WheelKeypoint-like objects (u, v, visibility) -> (2, 3); unknown when absent."""
        if len(keypoints) != 2:
            return np.zeros((2, 3))
        return np.array([[k.u, k.v, k.visibility] for k in keypoints], float)

    def _observe(self, state: _CameraState, gid: int, stamp_ns: int, wheels: GroundWheels, u: float) -> None:
        """Remember where a global id was last seen in this camera (wheels on the ground, box column)."""
        self.gallery.seen(gid, stamp_ns)
        prev = state.seen.get(gid)
        if not wheels.any and prev is not None:
            prev.stamp_ns, prev.u = stamp_ns, u  # still there; its ground position is unknown this frame
            return
        velocity = np.zeros(2)
        if prev is not None and (wheels.from_box or prev.wheels.from_box):
            velocity = prev.velocity  # a box's bottom centre is no point of the vehicle that moves with it
        elif prev is not None and prev.wheels.any and wheels.any and stamp_ns > prev.wheels_ns:
            dt = (stamp_ns - prev.wheels_ns) / 1e9
            measured = (wheels.position() - prev.wheels.position()) / dt
            velocity = 0.7 * prev.velocity + 0.3 * measured if np.isfinite(measured).all() else prev.velocity
        state.seen[gid] = _Seen(stamp_ns, wheels, velocity, u, stamp_ns if wheels.any else -1)

    def _candidates(self, camera: str, rule: int, other: str, stamp_ns: int) -> list[tuple[int, _Seen, int]]:
        """(global id, its last observation, the rule that offers it) for what the target's rule allows."""
        taken = self.cameras[camera].live()
        pools: list[tuple[str, float, int]] = []  # (camera, window, rule)
        if rule == RULE_SAME_CAMERA or self.params.own_camera_fallback:
            pools.append((camera, self.params.same_camera_window_s, RULE_SAME_CAMERA))
        if rule != RULE_SAME_CAMERA:
            pools.append((other, self.params.handover_window_s, rule))
        elif self.params.rear_overlap and self.regions.rear_overlap and camera in OPPOSITE:
            opposite, rear_rule = OPPOSITE[camera]
            if opposite in self.cameras:
                pools.append((opposite, self.params.handover_window_s, rear_rule))
        found: dict[int, tuple[_Seen, int]] = {}
        for name, window_s, offered_by in pools:
            st = self.cameras[name]
            live = st.live()
            for gid, seen in st.seen.items():
                if gid in taken or gid in found:
                    continue
                if name == camera:
                    if gid in live:
                        continue
                elif offered_by in (RULE_LEFT_RIGHT, RULE_RIGHT_LEFT) and not self.regions.outer(name, seen.u):
                    continue  # the rear overlap: only the other camera's outer side
                if 0 <= (stamp_ns - seen.stamp_ns) / 1e9 <= window_s or (name != camera and gid in live):
                    found[gid] = (seen, offered_by)
        return [(gid, seen, offered_by) for gid, (seen, offered_by) in found.items()]

    def _score(self, feature: np.ndarray | None, wheels: GroundWheels, gid: int, seen: _Seen,
               stamp_ns: int) -> tuple[float, float, float] | None:
        """(s1, s2, s) of one candidate, or None when the spatial constraint rules it out."""
        p = self.params
        s1 = s2 = float("nan")
        if p.use_appearance and feature is not None and gid in self.gallery:
            s1 = score_of_distance(self.gallery.distance(feature, gid))
        if (p.use_spatial and seen.wheels.any and wheels.any
                and (stamp_ns - seen.wheels_ns) / 1e9 <= p.handover_window_s):
            match = compare(wheels, seen.predicted(stamp_ns, self.spatial.speed_sigma_mps), self.spatial)
            if not match.admissible:
                return None
            s2 = match.s2
        terms = [(w, v) for w, v in ((p.alpha, s1), (p.beta, s2)) if math.isfinite(v) and w > 0]
        if not terms:
            return None
        s = sum(w * v for w, v in terms) / sum(w for w, _ in terms)
        return s1, s2, s

    def _associate(self, camera: str, stamp_ns: int, targets: list[GlobalAssignment], wheels: list[GroundWheels],
                   feats: list[np.ndarray | None], retries: int = 0) -> dict[int, tuple[int, int, float, float, float]]:
        """Target index -> (global id, rule, s1, s2, s) for the targets that inherit an id.

        The last ``retries`` targets already hold a (provisional) id of their own."""
        pairs = []
        for k, a in enumerate(targets):
            u = 0.5 * (a.box[0] + a.box[2])
            rule, other = self.regions.rule(camera, u)
            if k < len(targets) - retries:
                a.rule = rule
                self.stats.new_targets += 1
            feature = feats[k]
            for gid, seen, offered_by in self._candidates(camera, rule, other, stamp_ns):
                scored = self._score(feature, wheels[k], gid, seen, stamp_ns)
                if scored is not None and scored[2] >= (self.params.threshold if math.isfinite(scored[1])
                                                        else self.params.appearance_only_threshold):
                    pairs.append((scored[2], k, gid, scored, offered_by))
        matches: dict[int, tuple[int, int, float, float, float]] = {}
        used_ids: set[int] = set()
        for _s, k, gid, (s1, s2, s), rule in sorted(pairs, key=lambda p: -p[0]):
            if k in matches or gid in used_ids:
                continue
            used_ids.add(gid)
            matches[k] = (gid, rule, s1, s2, s)
            self.stats.inherited += 1
        return matches

    def _forget(self, now_ns: int) -> None:
        """Drop observations no rule can use any more, and gallery ids unseen for ttl."""
        keep_ns = int(max(self.params.handover_window_s, self.params.same_camera_window_s) * 1e9)
        for st in self.cameras.values():
            live = st.live()
            for gid in [g for g, s in st.seen.items() if g not in live and now_ns - s.stamp_ns > keep_ns]:
                del st.seen[gid]
        self.gallery.evict(now_ns)
