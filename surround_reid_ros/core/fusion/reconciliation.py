"""Track-to-track association after the fact (beyond the paper): which global ids of two cameras
are one vehicle, from how well their tracks' wheels have agreed over the last frames.

Per pair of tracks (one of the camera being processed, one of another) an exponentially weighted
mean of their wheels' Mahalanobis d^2 over about the last ``merge_frames`` frames. A pair with two
ids, compared at least ``merge_frames`` times, with a mean of at most ``merge_mean_chi2`` and
``merge_margin`` below every rival pair of either track, is one vehicle under two ids; so is one
compared twice already whose every rival (compared at least once) is ``merge_fast_margin`` above
it, where no other vehicle is anywhere near. Either it got two ids at its first association, and
the younger id gives way to the older everywhere (merge); or one of the two trackers jumped to
this vehicle from another one and brought that vehicle's id along, which the jumping track's id
shows by being live, elsewhere, on the other camera: that track alone takes the other's id
(relabel). When each camera holds both ids and the two other tracks that carry them agree as
well, two vehicles have their ids crossed between the cameras (two trackers swapped targets, or
two lane-mates were handed over crosswise): the other camera's two tracks swap ids, the camera
whose frame is being processed keeps its own.

The ``Reconciler`` decides; the engine applies its ``Action``s to its id maps.
"""

from __future__ import annotations

from collections.abc import Container, Mapping
from dataclasses import dataclass

import numpy as np

from surround_reid_ros.core.fusion.spatial import GroundWheels, SpatialParams, mahalanobis_all
from surround_reid_ros.core.fusion.state import CameraState

MERGE_BLOCKERS = (  # Reconciler.merge_blocker's answers, in the order it checks them
    "an id no longer held", "never compared recently", "fewer comparisons than merge_frames",
    "mean d^2 above merge_mean_chi2", "a rival within merge_margin", "crossed; the other pair never compared recently",
    "crossed; the other pair short of evidence or above merge_mean_chi2",
    "crossed; the other pair has a rival within merge_margin", "agrees; not acted on this frame")
PairMeans = dict[tuple[int, int], tuple[float, int]]  # (local id here, there) -> (mean capped d^2, comparisons)


@dataclass(frozen=True)
class Action:
    """One id change: ``merge`` (``old`` gives way to ``new`` everywhere), ``relabel`` (the track
    ``local_id`` of ``camera`` takes ``new``) or ``swap`` (that track and ``partner`` exchange ids)."""

    kind: str
    old: int
    new: int
    camera: str = ""
    local_id: int = 0
    partner: int = 0


class Reconciler:
    def __init__(self, params, spatial: SpatialParams) -> None:
        self.params = params  # FusionParams: the merge_* fields
        self.spatial = spatial
        # (camera, local id, other camera, local id) -> (decayed sum of capped Mahalanobis d^2, decayed
        # count, stamps compared, last stamp compared)
        self.agreement: dict[tuple[str, int, str, int], tuple[float, float, int, int]] = {}

    def clear(self) -> None:
        self.agreement = {}

    def forget_camera(self, camera: str) -> None:
        """Its tracks name other vehicles now (its tracker started over)."""
        self.agreement = {k: v for k, v in self.agreement.items() if camera not in (k[0], k[2])}

    def decide(self, cameras: Mapping[str, CameraState], camera: str, stamp_ns: int,
               measured: dict[int, tuple[int, GroundWheels]]) -> list[Action]:
        """The id changes that ``camera``'s frame at ``stamp_ns`` calls for; ``measured``: its tracked
        tracks with wheel points, local id -> (global id, wheels). Applied in turn, an earlier one may
        rule a later one out (the engine checks each)."""
        here = cameras[camera]
        actions: list[Action] = []
        for name, st in cameras.items():
            if name == camera or not measured:
                continue
            if self._compare(st, camera, name, stamp_ns, measured):
                means = self.pair_means(cameras, camera, name, stamp_ns, measured)
                actions += self._actions(here, st, camera, name, measured, means)
        stale = self.params.merge_window_s * 1e9 + 1e9
        self.agreement = {k: v for k, v in self.agreement.items() if stamp_ns - v[3] <= stale}
        return actions

    def _compare(self, st: CameraState, camera: str, name: str, stamp_ns: int,
                 measured: dict[int, tuple[int, GroundWheels]]) -> bool:
        """Add this frame's d^2 of every measured track with each live track of camera ``name`` seen
        within ``merge_window_s``; whether there was any."""
        p = self.params
        window_ns = int(p.merge_window_s * 1e9)
        cap = 2 * self.spatial.gate_chi2  # one wild frame weighs, but does not decide alone
        decay = 1.0 - 1.0 / p.merge_frames  # the evidence is about the last frames: a track may have jumped
        local_of = st.local_of()
        others = [(local_of[g], s) for g, s in st.seen.items()
                  if g in local_of and s.wheels.any and 0 <= stamp_ns - s.wheels_ns <= window_ns]
        if not others:
            return False
        predicted = [seen.predicted(stamp_ns, self.spatial.speed_sigma_mps) for _, seen in others]
        d2_all = mahalanobis_all([w for _, w in measured.values()], predicted)
        for i, lid in enumerate(measured):
            for j, (other_lid, _seen) in enumerate(others):
                d2 = d2_all[i, j]
                if not np.isfinite(d2):
                    continue
                key = (camera, lid, name, other_lid)
                total, weight, n, last = self.agreement.get(key, (0.0, 0.0, 0, -1))
                if stamp_ns > last:
                    self.agreement[key] = (decay * total + min(d2, cap), decay * weight + 1.0, n + 1, stamp_ns)
        return True

    def _actions(self, here: CameraState, st: CameraState, camera: str, name: str,
                 measured: dict[int, tuple[int, GroundWheels]], means: PairMeans) -> list[Action]:
        here_live, here_local_of, local_of = here.live(), here.local_of(), st.local_of()
        actions = []
        for lid, olid in means:
            g, h = measured[lid][0], st.local_to_global[olid]
            if g == h or self.pair_blocker(means, lid, olid) is not None:
                continue
            g_there, h_here = g in local_of, h in here_live
            if not g_there and not h_here:
                actions.append(Action("merge", max(g, h), min(g, h)))
            elif g_there and not h_here:  # this camera's track brought g from another vehicle
                actions.append(Action("relabel", g, h, camera, lid))
            elif h_here and not g_there:  # the other camera's track brought h
                actions.append(Action("relabel", h, g, name, olid))
            elif (here_local_of[h], local_of[g]) in means:  # ids crossed: two vehicles, each camera has both
                partner, other_partner = here_local_of[h], local_of[g]
                if self.pair_blocker(means, partner, other_partner, fast=False) is None:
                    actions.append(Action("swap", h, g, name, olid, other_partner))  # the other camera's swap
        return actions

    def pair_means(self, cameras: Mapping[str, CameraState], camera: str, other: str, stamp_ns: int,
                   tracks: Container[int]) -> PairMeans:
        """The pairs of ``tracks`` of ``camera`` with live tracks of ``other`` compared within
        ``merge_window_s``."""
        window_ns = int(self.params.merge_window_s * 1e9)
        live = cameras[other].local_to_global
        return {(lid, olid): (t / w, n) for (c, lid, o, olid), (t, w, n, last) in self.agreement.items()
                if c == camera and o == other and lid in tracks and olid in live and stamp_ns - last <= window_ns}

    def merge_blocker(self, cameras: Mapping[str, CameraState], camera: str, global_id: int, other: str,
                      other_global_id: int, stamp_ns: int) -> str:
        """Why the step has not (yet) joined ``global_id`` of ``camera`` and ``other_global_id`` of
        ``other``, one vehicle's two ids (a conflict), right after ``camera``'s frame at ``stamp_ns``:
        one of ``MERGE_BLOCKERS``. For diagnostics (``experiments.conflicts``); the pairs are those of
        every track of ``camera``, where the step itself takes this frame's tracked ones with wheels."""
        here, there = cameras[camera], cameras[other]
        lid, olid = here.local_of().get(global_id), there.local_of().get(other_global_id)
        if lid is None or olid is None:
            return "an id no longer held"
        means = self.pair_means(cameras, camera, other, stamp_ns, here.local_to_global)
        if (lid, olid) not in means:
            return "never compared recently"
        blocker = self.pair_blocker(means, lid, olid)
        if blocker is not None:
            return blocker
        if other_global_id in here.live() and global_id in there.live():  # crossed: only a swap joins them
            crossing = (here.local_of()[other_global_id], there.local_of()[global_id])
            if crossing not in means:
                return "crossed; the other pair never compared recently"
            blocker = self.pair_blocker(means, *crossing, fast=False)
            if blocker == "a rival within merge_margin":
                return "crossed; the other pair has a rival within merge_margin"
            if blocker is not None:
                return "crossed; the other pair short of evidence or above merge_mean_chi2"
        return "agrees; not acted on this frame"

    def pair_blocker(self, means: PairMeans, lid: int, olid: int, fast: bool = True) -> str | None:
        """The test of one compared pair: None where its two tracks are one vehicle, else which part
        failed (a ``MERGE_BLOCKERS`` entry). Short of ``merge_frames`` comparisons the pair passes
        only by the fast path (``fast``: at least two, every rival ``merge_fast_margin`` above it)."""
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

    def _unrivalled(self, means: PairMeans, lid: int, olid: int, mean: float, margin: float | None = None,
                    min_evidence: int | None = None) -> bool:
        """No pair that shares one of the two tracks (with half the evidence) fits within ``merge_margin``."""
        p = self.params
        margin = p.merge_margin if margin is None else margin
        least = p.merge_frames // 2 if min_evidence is None else min_evidence
        return not any(m < mean + margin for (l2, o2), (m, n2) in means.items()
                       if (l2 == lid) != (o2 == olid) and n2 >= least)
