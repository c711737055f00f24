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
   frames (two, where no other track comes near) end up under one id (merge,
   relabel, or swap of crossed ids: ``reconciliation``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from surround_reid_ros.core.fusion.gallery import Gallery, score_of_distance
from surround_reid_ros.core.fusion.interface import (
    COASTING,
    LOST,
    OCCLUDED,
    TRACKED,
    FeatureSource,
    FusionParams,
    GlobalAssignment,
    OutOfOrder,
    TrackletInput,
)
from surround_reid_ros.core.fusion.reconciliation import Action, Reconciler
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
from surround_reid_ros.core.fusion.spatial import GroundWheels, SpatialParams, compare, lift_wheels
from surround_reid_ros.core.fusion.state import CameraState, FusionStats, Seen
from surround_reid_ros.core.geometry.rig import Rig

_NO_WHEELS = np.zeros((2, 3))  # no usable wheel point (visibility 0)


@dataclass
class _Frame:
    """One camera frame in the making: its assignments and lifted wheels, in tracklet order, and the
    indices of its new targets, retries and gallery refreshes."""

    camera: str
    stamp_ns: int
    state: CameraState
    out: list[GlobalAssignment] = field(default_factory=list)
    wheels: list[GroundWheels] = field(default_factory=list)
    new: list[int] = field(default_factory=list)
    retry: list[int] = field(default_factory=list)
    refresh: list[int] = field(default_factory=list)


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
        self.cameras = {name: CameraState() for name in rig.names}
        self.stats = FusionStats()
        if not 1 <= first_id < 2**32:
            raise ValueError(f"first_id must be a uint32 above 0, got {first_id}")
        self._next_id = first_id
        self.last_forgotten: tuple[int, int] | None = None  # (the local id that came back, ids dropped)
        self.reconciler = Reconciler(self.params, self.spatial)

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
        self.cameras = {name: CameraState() for name in self.rig.names}
        self.reconciler.clear()
        self.stats.restarts += 1

    def _ids_reused(self, state: CameraState, stamp_ns: int, tracklets: list[TrackletInput]) -> int | None:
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
        self.cameras[camera] = CameraState(seen=state.seen, last_stamp_ns=state.last_stamp_ns)
        self.reconciler.forget_camera(camera)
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
        state = self._start_frame(camera, stamp_ns, tracklets)
        spatial = self.spatial if pixel_scale == 1.0 else replace(
            self.spatial, pixel_sigma_px=self.spatial.pixel_sigma_px / pixel_scale,
            bearing_sigma_px=self.spatial.bearing_sigma_px / pixel_scale)
        frame = _Frame(camera, stamp_ns, state)
        for tr in tracklets:
            self._take(frame, tr, spatial, geometry)
        out, new, retry, refresh = frame.out, frame.new, frame.retry, frame.refresh
        targets = new + retry
        crops = new + refresh  # retries reuse the gallery's latest feature of their id: no crop each frame
        feats = self._extract(image, [out[i].box for i in crops]) if self.params.use_appearance else None
        target_feats: list[np.ndarray | None] = [feats[k] if feats is not None else None for k in range(len(new))]
        target_feats += [self.gallery.latest(out[i].global_id) for i in retry]
        matches = self._associate(camera, stamp_ns, [out[i] for i in targets], [frame.wheels[i] for i in targets],
                                  target_feats, retries=len(retry))
        for k, i in enumerate(targets):
            self._settle(frame, i, matches.get(k), retry=k >= len(new), feature=target_feats[k])
        if feats is not None:
            for k, i in enumerate(refresh):
                self.gallery.add(out[i].global_id, feats[len(new) + k], stamp_ns)
                state.gallery_age[out[i].local_id] = 0
        if self.params.merge_frames > 0 and self.params.use_spatial:
            measured = {a.local_id: (a.global_id, w) for a, w in zip(out, frame.wheels, strict=True)
                        if a.state == TRACKED and a.global_id and w.any}
            if self._apply(self.reconciler.decide(self.cameras, camera, stamp_ns, measured)):  # this frame's too
                for a in out:
                    if a.state != LOST and a.global_id:
                        a.global_id = state.local_to_global.get(a.local_id, a.global_id)
        self._forget(stamp_ns)
        return out

    def _start_frame(self, camera: str, stamp_ns: int, tracklets: list[TrackletInput]) -> CameraState:
        """The camera's state for its frame at ``stamp_ns``: a frame older than its last is refused
        (``OutOfOrder``), a tracker that started over has its old local ids forgotten, ages noted."""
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
        return state

    def _take(self, frame: _Frame, tr: TrackletInput, spatial: SpatialParams, geometry: bool) -> None:
        """One tracklet of the frame: lost ones release their id, known ones keep it (and may be due for
        a retry or a gallery refresh), new tracked or occluded ones become targets (steps 1-2)."""
        state, cam = frame.state, self.rig[frame.camera]
        box = np.asarray(tr.box, float)
        g = (lift_wheels(cam, tr.wheels, float(box[3] - box[1]), spatial, box) if geometry
             else lift_wheels(cam, _NO_WHEELS, float(box[3] - box[1]), spatial))
        frame.wheels.append(g)
        position = np.full(2, np.nan) if g.from_box else g.position()  # published: wheel points only
        a = GlobalAssignment(0, tr.local_id, box, tr.state, tr.reid_confidence, position)
        frame.out.append(a)
        index = len(frame.out) - 1
        gid = state.local_to_global.get(tr.local_id)
        if tr.state == LOST:
            state.ages.pop(tr.local_id, None)
            a.global_id = state.local_to_global.pop(tr.local_id, 0)
            a.rule = RULE_KNOWN if a.global_id else RULE_NONE
            state.gallery_age.pop(tr.local_id, None)
            state.provisional.pop(tr.local_id, None)
        elif tr.state == COASTING:  # its tracker holds it without detections: the id stays, nothing is learnt
            a.global_id, a.rule = (gid, RULE_KNOWN) if gid is not None else (0, RULE_NONE)
        elif gid is not None:
            a.global_id, a.rule = gid, RULE_KNOWN
            self._observe(state, gid, frame.stamp_ns, g, 0.5 * (box[0] + box[2]))
            self._known(frame, tr, index)
        elif tr.state in (TRACKED, OCCLUDED):
            frame.new.append(index)

    def _known(self, frame: _Frame, tr: TrackletInput, index: int) -> None:
        """A tracklet that holds its id: a provisional id is due for a retry every ``retry_every``
        frames; a good track's crop for the gallery every ``gallery_every`` frames (step 5)."""
        state = frame.state
        if tr.local_id in state.provisional:
            age = state.provisional[tr.local_id] = state.provisional[tr.local_id] + 1
            if age > self.params.retry_frames:
                del state.provisional[tr.local_id]
            elif tr.state == TRACKED and age % max(1, self.params.retry_every) == 0:
                frame.retry.append(index)
                return
        age = state.gallery_age.get(tr.local_id, 0) + 1
        state.gallery_age[tr.local_id] = age
        box = frame.out[index].box
        if (age >= self.params.gallery_every and tr.state == TRACKED
                and tr.reid_confidence >= self.params.gallery_min_quality and self._usable_crop(frame.camera, box)):
            frame.refresh.append(index)

    def _settle(self, frame: _Frame, index: int, match: tuple[int, int, float, float, float] | None, retry: bool,
                feature: np.ndarray | None) -> None:
        """A target's outcome (step 4): the id it inherits (a retry keeps its own unless a candidate now
        passes), else a new one; then its map, observation and, for a new target, its gallery feature."""
        state, a = frame.state, frame.out[index]
        if retry:
            if match is None:
                return
            self._reassign(state, a.local_id, a.global_id, match[0])
            state.provisional.pop(a.local_id, None)
            self.stats.reassigned += 1
        elif match is None:
            a.global_id, a.rule = self._new_id(), RULE_NEW_ID
            if self.params.retry_frames > 0:
                state.provisional[a.local_id] = 0
        if match is not None:
            a.global_id, a.rule, a.s1, a.s2, a.s = match
            self._confirm(match[0])
        self.stats.by_rule[a.rule] = self.stats.by_rule.get(a.rule, 0) + 1
        state.local_to_global[a.local_id] = a.global_id
        state.gallery_age[a.local_id] = 0
        self._observe(state, a.global_id, frame.stamp_ns, frame.wheels[index], 0.5 * (a.box[0] + a.box[2]))
        if not retry and feature is not None and self._usable_crop(frame.camera, a.box):
            self.gallery.add(a.global_id, feature, frame.stamp_ns)

    def merge_blocker(self, camera: str, global_id: int, other: str, other_global_id: int, stamp_ns: int) -> str:
        """Why the track-to-track step has not (yet) joined the two ids (``Reconciler.merge_blocker``)."""
        return self.reconciler.merge_blocker(self.cameras, camera, global_id, other, other_global_id, stamp_ns)

    def _apply(self, actions: list[Action]) -> bool:
        """The reconciler's id changes, in turn (an earlier one may rule a later one out); whether any
        id changed."""
        partners = {(a.camera, a.local_id): a.partner for a in actions if a.kind == "swap"}
        changed = False
        for a in actions:
            if a.kind == "merge":
                if not any({a.old, a.new} <= st.live() for st in self.cameras.values()):  # one camera sees both
                    self._merge(a.old, a.new)
                    changed = True
                continue
            st = self.cameras[a.camera]
            if a.kind == "swap":
                partner = partners[(a.camera, a.local_id)]
                if st.local_to_global.get(a.local_id) == a.old and st.local_to_global.get(partner) == a.new:
                    self._swap(st, a.local_id, partner)
                    changed = True
            elif st.local_to_global.get(a.local_id) == a.old and a.new not in st.live():
                self._relabel(st, a.local_id, a.old, a.new)
                changed = True
        return changed

    def _relabel(self, state: CameraState, local_id: int, old: int, new: int) -> None:
        """One track of one camera takes the id ``new``; ``old`` stays with its other tracks."""
        state.local_to_global[local_id] = new
        state.provisional.pop(local_id, None)
        seen = state.seen.pop(old, None)
        if seen is not None:
            state.seen[new] = seen
        self.stats.relabelled += 1

    def _swap(self, state: CameraState, local_id: int, partner: int) -> None:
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

    def _reassign(self, state: CameraState, local_id: int, old: int, new: int) -> None:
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

    def _observe(self, state: CameraState, gid: int, stamp_ns: int, wheels: GroundWheels, u: float) -> None:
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
        state.seen[gid] = Seen(stamp_ns, wheels, velocity, u, stamp_ns if wheels.any else -1)

    def _candidates(self, camera: str, rule: int, other: str, stamp_ns: int) -> list[tuple[int, Seen, int]]:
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
        found: dict[int, tuple[Seen, int]] = {}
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

    def _score(self, feature: np.ndarray | None, wheels: GroundWheels, gid: int, seen: Seen,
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
