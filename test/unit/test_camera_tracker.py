"""CameraTracker's bookkeeping: starting, confirming, template updates, occlusion, loss, bad input.

The single-target tracker here is a small deterministic test double that follows a scripted
box per target, so each rule of the mechanism is checked on its own; the SiamRPN++ step itself
is tested in test_tracking_model.py."""

from __future__ import annotations

import numpy as np

from surround_reid_ros.core.tracking.camera_tracker import (
    COASTING,
    LOST,
    OCCLUDED,
    TENTATIVE,
    TRACKED,
    CameraTracker,
    CameraTrackerParams,
    DetectionInput,
)

IMAGE = np.zeros((720, 1280, 3), np.uint8)


class ScriptedTargets:
    """Each target keeps its box and moves by ``velocity``; reports confidence ``score`` (or its
    state's own ``"score"`` where a test sets one)."""

    def __init__(self, velocity=(0.0, 0.0), score=0.9) -> None:
        self.velocity = np.array([*velocity, *velocity], float)
        self.score = score
        self.inits = 0

    def init(self, image, boxes):
        self.inits += len(boxes)
        return [{"box": np.array(b, float)} for b in boxes]

    def track(self, image, states):
        for s in states:
            s["box"] = s["box"] + self.velocity
        return np.stack([s["box"] for s in states]), np.array([s.get("score", self.score) for s in states])

    def correct(self, states, boxes):
        for s, b in zip(states, boxes, strict=True):
            s["box"] = np.array(b, float)


def det(x0, y0, x1, y1, score=0.9) -> DetectionInput:
    return DetectionInput(np.array([x0, y0, x1, y1], float), score)


def test_detections_start_tracks_that_get_confirmed() -> None:
    tracker = CameraTracker(ScriptedTargets(), CameraTrackerParams(confirm_hits=2))
    out = tracker.step(IMAGE, [det(100, 100, 200, 180), det(500, 300, 600, 380), det(900, 300, 950, 340, 0.2)])
    assert [t.local_id for t in out] == [1, 2]  # the low-score detection starts nothing
    assert all(t.is_new and t.state == TENTATIVE for t in out)
    out = tracker.step(IMAGE, [det(101, 100, 201, 180), det(500, 301, 600, 381)])
    assert [(t.local_id, t.state, t.is_new) for t in out] == [(1, TRACKED, False), (2, TRACKED, False)]
    assert tracker.stats.started == 2


def test_a_flood_of_detections_starts_at_most_max_tracks_the_best_scored_first() -> None:
    """A detector gone wrong (3000 boxes in a frame) used to start a tracker on each: minutes and
    gigabytes a frame. Now the camera keeps max_tracks, the best-scoring ones, and counts the rest."""
    rng = np.random.default_rng(0)
    corners = rng.uniform([0, 0], [1200, 680], (3000, 2))
    scores = rng.uniform(0.6, 1.0, 3000)
    flood = [det(x, y, x + 40, y + 30, float(sc)) for (x, y), sc in zip(corners, scores, strict=True)]
    single = ScriptedTargets()
    tracker = CameraTracker(single, CameraTrackerParams(max_tracks=8, new_track_iou=1.1, contested_min_score=0.0))
    tracker.step(IMAGE, flood)
    assert len(tracker.tracks) == 8 and single.inits == 8 and tracker.stats.over_capacity == 2992
    best = sorted(flood, key=lambda d: -d.score)[:8]
    assert sorted(t.box[0] for t in tracker.tracks) == sorted(d.box[0] for d in best)
    tracker.step(IMAGE, flood)  # full: nothing more starts
    assert len(tracker.tracks) == 8 and single.inits == 8


def test_a_detection_beside_a_track_needs_a_higher_score_to_start_another() -> None:
    params = CameraTrackerParams(min_score=0.6, contested_min_score=0.7, new_track_iou=0.1, confirm_hits=1)
    vehicle = det(100, 100, 200, 180)
    beside = (190, 100, 290, 180)  # IoU 0.05 with the track: above 0, below new_track_iou
    for score, started in ((0.65, False), (0.75, True)):
        tracker = CameraTracker(ScriptedTargets(), params)
        tracker.step(IMAGE, [vehicle])
        out = tracker.step(IMAGE, [vehicle, det(*beside, score)])
        assert (len(out) == 2) is started, score
    tracker = CameraTracker(ScriptedTargets(), params)
    tracker.step(IMAGE, [vehicle])
    out = tracker.step(IMAGE, [vehicle, det(600, 300, 700, 380, 0.65)])  # apart from every track: min_score
    assert [t.local_id for t in out] == [1, 2]
    out = tracker.step(IMAGE, [vehicle, det(600, 300, 700, 380, 0.65), det(900, 300, 1000, 380, 0.55)])
    assert len(out) == 2  # below min_score starts nothing anywhere


def test_template_update_when_quality_stays_low() -> None:
    single = ScriptedTargets(velocity=(10.0, 0.0), score=0.4)  # drifting (IoU_R 0.73), unsure (C_R 0.29)
    params = CameraTrackerParams(m=3, t1=0.8, t2=0.5, r=64.0)
    tracker = CameraTracker(single, params)
    tracker.step(IMAGE, [det(100, 100, 200, 180)])
    updated = []
    for _ in range(4):
        out = tracker.step(IMAGE, [det(100, 100, 200, 180)])
        updated.append(out[0].template_updated)
    assert updated == [False, False, True, False]  # after M = 3 low frames, then a fresh window
    assert single.inits == 2 and tracker.stats.template_updates == 1
    # "Default": never update
    single = ScriptedTargets(velocity=(10.0, 0.0), score=0.4)
    tracker = CameraTracker(single, CameraTrackerParams(m=3, t1=0.8, t2=0.5, template_update="none"))
    for _ in range(6):
        tracker.step(IMAGE, [det(100, 100, 200, 180)])
    assert single.inits == 1


def test_matched_detection_corrects_the_box_and_the_next_search() -> None:
    single = ScriptedTargets(velocity=(20.0, 0.0))
    tracker = CameraTracker(single, CameraTrackerParams(detection_weight=0.75, template_update="none"))
    tracker.step(IMAGE, [det(100, 100, 300, 200)])
    out = tracker.step(IMAGE, [det(100, 100, 300, 200)])  # the target drifted 20 px right, the vehicle did not
    np.testing.assert_allclose(out[0].box, [105, 100, 305, 200])  # 0.25 x tracker + 0.75 x detection
    np.testing.assert_allclose(tracker.tracks[0].target["box"], out[0].box)  # next search starts there
    plain = CameraTracker(ScriptedTargets(velocity=(20.0, 0.0)), CameraTrackerParams(detection_weight=0.0))
    plain.step(IMAGE, [det(100, 100, 300, 200)])
    np.testing.assert_allclose(plain.step(IMAGE, [det(100, 100, 300, 200)])[0].box, [120, 100, 320, 200])


def test_drifted_track_recovers_its_detection_instead_of_a_new_id() -> None:
    def run(recover_iou: float) -> list[int]:
        tracker = CameraTracker(ScriptedTargets(), CameraTrackerParams(recover_iou=recover_iou, new_track_iou=0.3))
        tracker.step(IMAGE, [det(100, 100, 200, 200)])
        # the vehicle grew fast (approaching): IoU 0.19 < match_iou, the track's centre inside the detection
        tracker.step(IMAGE, [det(60, 60, 290, 290)])
        return [t.local_id for t in tracker.step(IMAGE, [det(60, 60, 290, 290)])]

    assert run(0.05) == [1]
    assert run(0.0) == [1, 2]  # without the second stage the detection starts a second track


def test_second_stage_leaves_a_neighbours_box_that_covers_the_tracks_centre() -> None:
    def run(recover_containment: float) -> tuple[np.ndarray, int]:
        tracker = CameraTracker(ScriptedTargets(), CameraTrackerParams(recover_containment=recover_containment,
                                                                      template_update="none"))
        tracker.step(IMAGE, [det(100, 100, 200, 200)])
        # its vehicle missed; a nearer neighbour's box covers the track's centre (IoU 0.15) but only 55 % of it
        out = tracker.step(IMAGE, [det(145, 60, 300, 260)])
        return out[0].box, tracker.tracks[0].unsupported

    box, unsupported = run(0.7)
    np.testing.assert_allclose(box, [100, 100, 200, 200])  # stays where its vehicle is, unsupported this frame
    assert unsupported == 1
    box, unsupported = run(0.0)  # without the containment test it slides onto the neighbour
    np.testing.assert_allclose(box, [136, 68, 280, 248])  # 0.2 x its box + 0.8 x the neighbour's
    assert unsupported == 0


class JumpingTargets(ScriptedTargets):
    """Targets move by ``velocity``; at the ``jump_at``-th tracking call the first one jumps to ``jump_to``
    (a Siamese tracker that latched onto another vehicle)."""

    def __init__(self, velocity, jump_at: int, jump_to) -> None:
        super().__init__(velocity)
        self.calls, self.jump_at, self.jump_to = 0, jump_at, np.array(jump_to, float)

    def track(self, image, states):
        self.calls += 1
        if self.calls == self.jump_at:
            states[0]["box"] = self.jump_to - self.velocity
        return super().track(image, states)


def test_motion_prediction_keeps_a_jumped_track_on_its_vehicle() -> None:
    def run(motion_weight: float) -> tuple[np.ndarray, list[int]]:
        tracker = CameraTracker(JumpingTargets((20.0, 0.0), jump_at=8, jump_to=(700, 100, 800, 200)),
                                CameraTrackerParams(motion_weight=motion_weight, template_update="none"))
        for k in range(8):  # a vehicle moving right by 20 px a frame
            tracker.step(IMAGE, [det(100 + 20 * k, 100, 200 + 20 * k, 200)])
        # the tracker jumped onto another vehicle, which the detector reports too
        out = tracker.step(IMAGE, [det(260, 100, 360, 200), det(700, 100, 800, 200)])
        return next(t.box for t in out if t.local_id == 1), sorted(t.local_id for t in out)

    box, ids = run(0.8)
    assert box[0] < 400 and ids == [1, 2]  # track 1 stays with its vehicle, the other one starts track 2
    box, ids = run(0.0)
    assert box[0] > 600 and ids == [1, 2]  # on the tracker's box alone, track 1 takes the other vehicle


def test_a_track_without_a_detection_follows_its_motion_prediction() -> None:
    """The detector misses a moving vehicle for three frames while its Siamese tracker jumps to
    a parked neighbour: with ``unsupported_motion_weight`` 1 the box goes on with the vehicle's
    motion and the returning detection is its own again; with 0 it sits on the neighbour (a
    second box on one vehicle) until the detection returns."""
    def run(weight: float) -> tuple[float, list[int]]:
        tracker = CameraTracker(JumpingTargets((20.0, 0.0), jump_at=8, jump_to=(500, 300, 600, 400)),
                                CameraTrackerParams(unsupported_motion_weight=weight, template_update="none",
                                                    confirm_hits=1))
        parked = det(500, 300, 600, 400)
        for k in range(8):  # a vehicle moving right by 20 px a frame (track 1) beside a parked one (track 2)
            tracker.step(IMAGE, [det(100 + 20 * k, 100, 200 + 20 * k, 200), parked])
        for _ in range(3):  # the detector misses the moving vehicle; its tracker jumps to the parked one
            out = tracker.step(IMAGE, [parked])
        x = next(float(t.box[0]) for t in out if t.local_id == 1)
        out = tracker.step(IMAGE, [det(100 + 20 * 11, 100, 200 + 20 * 11, 200), parked])
        return x, sorted(t.local_id for t in out if t.unsupported == 0)

    x, ids = run(1.0)
    assert abs(x - (100 + 20 * 10)) < 10 and ids == [1, 2]  # predicted on; the detection supports track 1 again
    x, _ = run(0.0)
    assert x > 450  # the tracker's box alone: on the neighbour


def test_a_prediction_that_turned_over_is_not_used() -> None:
    """A long prediction of a shrinking box can reach a negative height; the track keeps the
    tracker's box then instead of reporting an inverted one."""
    tracker = CameraTracker(ScriptedTargets(), CameraTrackerParams(unsupported_motion_weight=1.0, confirm_hits=1))
    tracker.step(IMAGE, [det(100, 100, 200, 180)])
    tracker.tracks[0].motion.x[7] = -200.0  # height shrinking by 200 px a frame
    out = tracker.step(IMAGE, [])
    box = out[0].box
    assert box[2] > box[0] and box[3] > box[1]
    assert np.allclose(box, [100, 100, 200, 180])


def test_occluded_track_keeps_its_id_for_n_frames_then_goes() -> None:
    tracker = CameraTracker(ScriptedTargets(), CameraTrackerParams(n_occluded=2, t_o=0.5, new_track_iou=0.95))
    tracker.step(IMAGE, [det(100, 100, 200, 200), det(300, 100, 400, 200)])
    # the second target jumps behind the first (scripted), its C_R drops with the centre drift
    tracker.tracks[1].target["box"] = np.array([110.0, 100.0, 210.0, 200.0])
    states = []
    for _ in range(4):
        out = tracker.step(IMAGE, [det(100, 100, 200, 200), det(110, 100, 210, 200)])
        states.append({t.local_id: t.state for t in out})
    assert states[0][2] == OCCLUDED and states[0][1] == TRACKED
    assert states[1][2] == OCCLUDED
    assert states[2][2] == LOST  # third consecutive occluded frame > N = 2: removed for good
    assert 2 not in states[3] and tracker.stats.removed_occluded == 1


def test_of_an_overlapping_pair_the_track_without_a_detection_is_the_occluded_one() -> None:
    def run(by_detection: bool) -> dict[int, int]:
        # R large: no centre-drift penalty, so C_R is the scripted C_T
        params = CameraTrackerParams(t_o=0.7, new_track_iou=0.95, r=1000.0, occlusion_by_detection=by_detection)
        tracker = CameraTracker(ScriptedTargets(), params)
        tracker.step(IMAGE, [det(100, 100, 200, 200), det(110, 100, 210, 200)])
        tracker.tracks[0].target["score"] = 0.3  # the visible vehicle's tracker is unsure of itself,
        tracker.tracks[1].target["score"] = 0.9  # the one that slid onto it from behind is not
        out = tracker.step(IMAGE, [det(100, 100, 200, 200)])  # the detector sees only the front vehicle
        return {t.local_id: t.state for t in out}

    assert run(True) == {1: TRACKED, 2: OCCLUDED}
    assert run(False) == {1: OCCLUDED, 2: TENTATIVE}  # the paper's rule alone: the lower C_R


def test_unsupported_track_is_lost_and_reported_once() -> None:
    tracker = CameraTracker(ScriptedTargets(), CameraTrackerParams(max_unsupported=2))
    tracker.step(IMAGE, [det(100, 100, 200, 200)])
    seen = [[(t.local_id, t.state) for t in tracker.step(IMAGE, [])] for _ in range(4)]
    assert seen[0] == [(1, TENTATIVE)] and seen[1] == [(1, TENTATIVE)]
    assert seen[2] == [(1, LOST)] and seen[3] == []


def test_a_track_without_detections_coasts_then_is_tracked_again() -> None:
    """Past ``report_unsupported`` frames without a detection the track is COASTING (kept with its
    id, not reported as tracked); the next detection makes it TRACKED again, with the same id."""
    tracker = CameraTracker(ScriptedTargets(), CameraTrackerParams(confirm_hits=1, report_unsupported=2,
                                                                   max_unsupported=10))
    tracker.step(IMAGE, [det(100, 100, 200, 200)])
    states = [next((t.local_id, t.state, t.report_state) for t in tracker.step(IMAGE, [])) for _ in range(4)]
    assert states == [(1, TRACKED, TRACKED), (1, TRACKED, TRACKED), (1, TRACKED, COASTING), (1, TRACKED, COASTING)]
    out = tracker.step(IMAGE, [det(102, 100, 202, 200)])
    assert [(t.local_id, t.report_state) for t in out] == [(1, TRACKED)] and tracker.stats.started == 1
    # a coasting track is still lost after max_unsupported frames
    reported = [[t.report_state for t in tracker.step(IMAGE, [])] for _ in range(11)]
    assert reported[9] == [COASTING] and reported[10] == [LOST]


def test_bad_detections_are_skipped_and_counted() -> None:
    tracker = CameraTracker(ScriptedTargets())
    out = tracker.step(IMAGE, [det(np.nan, 0, 10, 10), det(50, 50, 40, 60), det(-100, -100, -50, -50),
                               det(10, 10, 60, 60)])
    assert len(out) == 1 and tracker.stats.skipped_detections == 3


def test_bytetrack_peer_keeps_ids_of_moving_boxes() -> None:
    from surround_reid_ros.lab.experiments.bytetrack import ByteTracker

    tracker = ByteTracker()
    ids_seen = []
    for k in range(12):
        dets = [det(100 + 5 * k, 100, 180 + 5 * k, 160, 0.9), det(600 - 4 * k, 300, 700 - 4 * k, 380, 0.65 if k % 3
                                                                 else 0.9)]
        out = tracker.step(IMAGE, dets)
        ids_seen.append(sorted(t.local_id for t in out if t.state == TRACKED))
    assert ids_seen[-1] == [1, 2] and all(ids in ([], [1], [2], [1, 2]) for ids in ids_seen)
    # a box with no detection for longer than max_lost is dropped
    for _ in range(tracker.params.max_lost + 2):
        out = tracker.step(IMAGE, [])
    assert tracker.tracks == []
