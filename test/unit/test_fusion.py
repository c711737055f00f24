"""Fusion library: image sides from the rig, the spatial constraint, the gallery, the engine's rules."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from surround_reid_ros.core.fusion.engine import FusionEngine
from surround_reid_ros.core.fusion.gallery import Gallery, score_of_distance
from surround_reid_ros.core.fusion.interface import (
    COASTING,
    LOST,
    TENTATIVE,
    TRACKED,
    FusionParams,
    OutOfOrder,
    TrackletInput,
)
from surround_reid_ros.core.fusion.regions import (
    RULE_FRONT_LEFT,
    RULE_FRONT_RIGHT,
    RULE_KNOWN,
    RULE_LEFT_FRONT,
    RULE_NEW_ID,
    RULE_RIGHT_FRONT,
    RULE_SAME_CAMERA,
    regions_from_rig,
)
from surround_reid_ros.core.fusion.spatial import SpatialParams, compare, lift_wheels, mahalanobis_all, to_axle_centres
from surround_reid_ros.core.geometry.rig import load_rig

VISIBLE = 3


@pytest.fixture(scope="module")
def rig():
    return load_rig((1280, 720))


@pytest.fixture(scope="module")
def regions(rig):
    return regions_from_rig(rig)


def image_u(rig, camera: str, xy: tuple[float, float]) -> float:
    uv, ok = rig[camera].project(np.array([[xy[0], xy[1], 0.0]]))
    assert ok[0], (camera, xy)
    return float(uv[0, 0])


@pytest.mark.parametrize("xy, camera, rule", [
    ((7.0, 3.0), "front", RULE_FRONT_LEFT),  # ahead on the left: front's left side, matched with left
    ((7.0, 3.0), "left", RULE_LEFT_FRONT),  # the same point in the left camera: its inner side, with front
    ((7.0, -3.0), "front", RULE_FRONT_RIGHT),
    ((7.0, -3.0), "right", RULE_RIGHT_FRONT),
    ((-4.0, 3.0), "left", RULE_SAME_CAMERA),  # behind on the left: the left camera's outer side
    ((-4.0, -3.0), "right", RULE_SAME_CAMERA),
])
def test_sides_follow_the_rig_overlap(rig, regions, xy, camera, rule) -> None:
    assert regions.rule(camera, image_u(rig, camera, xy))[0] == rule


def test_sides_are_inside_the_images(rig, regions) -> None:
    assert 0.3 * rig["front"].width < regions.front_split_u < 0.7 * rig["front"].width
    assert 0 < regions.left_outer_u < rig["left"].width
    assert 0 < regions.right_outer_u < rig["right"].width


def wheels_px(rig, camera: str, front_xy, rear_xy) -> np.ndarray:
    pts = np.array([[*front_xy, 0.0], [*rear_xy, 0.0]])
    uv, ok = rig[camera].project(pts)
    assert ok.all()
    return np.column_stack([uv, [VISIBLE, VISIBLE]])


def test_lifted_wheels_return_to_the_ground_point_and_uncertainty_grows_with_distance(rig) -> None:
    params = SpatialParams(ground_sigma_m=0.0, half_track_m=0.0)  # contact points, the pixel-noise part alone
    near = lift_wheels(rig["left"], wheels_px(rig, "left", (4.0, 2.5), (2.0, 2.5)), 80.0, params)
    far = lift_wheels(rig["left"], wheels_px(rig, "left", (4.0, 7.0), (2.0, 7.0)), 80.0, params)
    assert near.ok.all() and far.ok.all()
    np.testing.assert_allclose(near.xy, [[4.0, 2.5], [2.0, 2.5]], atol=1e-3)
    np.testing.assert_allclose(far.xy, [[4.0, 7.0], [2.0, 7.0]], atol=1e-3)
    assert np.linalg.eigvalsh(far.cov[0])[-1] > 4 * np.linalg.eigvalsh(near.cov[0])[-1]


def test_contact_points_of_either_side_give_the_same_axle_centres() -> None:
    heading_x = np.array([[2.0, 0.0], [-1.0, 0.0]])  # a vehicle along x, axle centres at y = 0
    side = np.array([0.0, 0.8])
    left_side, right_side = heading_x + side, heading_x - side

    np.testing.assert_allclose(to_axle_centres(left_side, np.array([0.0, 5.0]), 0.8)[0], heading_x)
    np.testing.assert_allclose(to_axle_centres(right_side, np.array([0.0, -5.0]), 0.8)[0], heading_x)
    same, across = to_axle_centres(left_side, np.array([20.0, 0.5]), 0.8)  # nose-on: which side is unclear
    np.testing.assert_allclose(same, left_side)
    np.testing.assert_allclose(np.abs(across), [0.0, 1.0])


def test_compare_same_vehicle_in_two_cameras_and_a_neighbour(rig) -> None:
    params = SpatialParams()
    front_px = wheels_px(rig, "front", (8.0, 3.0), (5.5, 3.0))
    in_front = lift_wheels(rig["front"], front_px, 60.0, params)
    in_left = lift_wheels(rig["left"], wheels_px(rig, "left", (8.0, 3.0), (5.5, 3.0)), 60.0, params)
    neighbour = lift_wheels(rig["left"], wheels_px(rig, "left", (8.0, 6.5), (5.5, 6.5)), 60.0, params)
    same = compare(in_front, in_left, params)
    other = compare(in_front, neighbour, params)
    assert same.admissible and same.d_k < 0.01 and same.s2 > 4.0  # ln(1/D_K + 1) with D_K ~ 0
    in_metres = compare(in_front, neighbour, SpatialParams(normalised=False))
    assert in_metres.s2 == pytest.approx(math.log(1 / in_metres.d_k + 1))  # the paper's D_K in metres
    assert not other.admissible and other.d_k == pytest.approx(7.0, abs=0.01)
    hidden = front_px.copy()
    hidden[:, 2] = 1  # outside the image: nothing to compare, nothing ruled out
    nothing = compare(lift_wheels(rig["front"], hidden, 60.0, params), in_left, params)
    assert nothing.admissible and not nothing.available


def test_all_pairs_mahalanobis_equals_compare_pair_by_pair(rig) -> None:
    rng = np.random.default_rng(3)
    params = SpatialParams()
    lifted = []
    area = {"left": ([-2.0, 3.0], [10.0, 8.0]), "front": ([5.0, -4.0], [14.0, 4.0]),
            "right": ([-2.0, -8.0], [10.0, -3.0])}
    while len(lifted) < 24:
        camera = ("left", "front", "right")[len(lifted) % 3]
        centre = rng.uniform(*area[camera])
        heading = rng.uniform(-np.pi, np.pi)
        d = 1.3 * np.array([np.cos(heading), np.sin(heading)])
        uv, seen = rig[camera].project(np.array([[*(centre + d), 0.0], [*(centre - d), 0.0]]))
        if not seen.all():
            continue
        px = np.column_stack([uv, [VISIBLE, VISIBLE]])
        k = len(lifted)
        if k % 5 == 0:
            px[1, 2] = 0  # one wheel not seen
        box = np.concatenate([uv.min(axis=0) - 30, uv.max(axis=0) + np.array([30, 5])]) if k % 4 else None
        lifted.append(lift_wheels(rig[camera], px, 80.0, params, box))
    assert any(w.across is not None for w in lifted) and any(w.ok.sum() == 1 for w in lifted)
    assert any(w.centre is not None for w in lifted) and any(w.centre is None for w in lifted)
    a, b = lifted[:10], [w.moved(np.array([0.2, -0.1]), 0.4) for w in lifted[10:]]
    expected = np.array([[compare(x, y, params).mahalanobis2 for y in b] for x in a])
    got = mahalanobis_all(a, b)
    assert np.array_equal(np.isnan(got), np.isnan(expected)) and np.isfinite(got).any()
    np.testing.assert_allclose(got[np.isfinite(got)], expected[np.isfinite(expected)], rtol=1e-9)


def seen_vehicle(rig, camera: str, centre_xy, length: float = 4.5, width: float = 1.8, height: float = 1.5):
    """(wheel pixels (2, 3) of the side facing the camera, bounding box) of a vehicle heading along +x."""
    cx, cy = centre_xy
    corners = np.array([[cx + dx, cy + dy, z] for dx in (-length / 2, length / 2) for dy in (-width / 2, width / 2)
                        for z in (0.0, height)])
    uv, ok = rig[camera].project(corners)
    assert ok.all()
    side = 0.8 if rig[camera].translation[1] > cy else -0.8
    wheels = wheels_px(rig, camera, (cx + 1.35, cy + side), (cx - 1.35, cy + side))
    return wheels, np.array([*uv.min(axis=0), *uv.max(axis=0)])


def test_bearing_centre_is_tight_across_and_loose_along_the_line_of_sight(rig) -> None:
    params = SpatialParams()
    wheels, box = seen_vehicle(rig, "front", (22.0, -3.0))
    lifted = lift_wheels(rig["front"], wheels, float(box[3] - box[1]), params, box)
    assert lifted.centre is not None
    np.testing.assert_allclose(lifted.centre, [22.0, -3.0], atol=0.5)  # the bearing of the box centre
    sight = lifted.centre - rig["front"].translation[:2]
    bearing = sight / np.linalg.norm(sight)
    across = np.array([-bearing[1], bearing[0]])
    assert bearing @ lifted.centre_cov @ bearing > 10 * (across @ lifted.centre_cov @ across)
    off = lift_wheels(rig["front"], wheels, float(box[3] - box[1]), replace(params, bearing_sigma_px=0.0), box)
    assert off.centre is None and lift_wheels(rig["front"], wheels, 40.0, params).centre is None  # no box
    cut = box.copy()
    cut[2] = rig["front"].width - 1.0  # cut by the right border: its centre is not the vehicle's
    assert lift_wheels(rig["front"], wheels, float(box[3] - box[1]), params, cut).centre is None


def test_bearings_rule_out_the_next_lane_where_noisy_wheel_points_do_not(rig) -> None:
    """A vehicle 22 m ahead and 3 m right, seen by the front and the right camera, and a neighbour in
    the next lane out at the same range. Wheel points as noisy as the camera trackers' (0.08 box
    heights per coordinate, their median error), box corners within a pixel: wheels alone admit the
    neighbour in most draws, the box centres' bearings in few; the true pair passes every time."""
    rng = np.random.default_rng(0)
    params = SpatialParams()
    off = replace(params, bearing_sigma_px=0.0)

    def lifted(camera, centre, noise, p):
        wheels, box = seen_vehicle(rig, camera, centre)
        height = float(box[3] - box[1])
        wheels[:, :2] += noise[:4].reshape(2, 2) * 0.08 * height
        return lift_wheels(rig[camera], wheels, height, p, box + noise[4:])

    admitted = {"on": [0, 0], "off": [0, 0]}
    for _ in range(200):
        draws = rng.normal(size=(3, 8))
        for name, p in (("on", params), ("off", off)):
            front = lifted("front", (22.0, -3.0), draws[0], p)
            admitted[name][0] += compare(front, lifted("right", (22.0, -3.0), draws[1], p), p).admissible
            admitted[name][1] += compare(front, lifted("right", (22.0, -6.0), draws[2], p), p).admissible
    assert admitted["on"][0] == admitted["off"][0] == 200
    assert admitted["off"][1] > 100 and admitted["on"][1] < 0.3 * admitted["off"][1]


def test_a_target_without_wheel_points_is_placed_by_its_box_bottom_centre(rig) -> None:
    params = SpatialParams()
    cam = rig["front"]
    uv = cam.project(np.array([[6.0, -4.0, 0.0]]))[0][0]
    box = np.array([uv[0] - 15.0, uv[1] - 50.0, uv[0] + 15.0, uv[1]])  # a sliver; its wheels are not in view
    hidden = np.zeros((2, 3))
    placed = lift_wheels(cam, hidden, 50.0, params, box)
    assert placed.from_box and placed.ok.all() and placed.across is None and placed.centre is None
    np.testing.assert_allclose(placed.xy, [[6.0, -4.0], [6.0, -4.0]], atol=1e-3)  # stands for both axle centres
    assert np.linalg.eigvalsh(placed.cov[0])[0] >= params.box_ground_sigma_m**2
    assert not lift_wheels(cam, hidden, 50.0, replace(params, box_ground_sigma_m=0.0), box).any  # off
    cut = box.copy()
    cut[3] = cam.height  # cut by the bottom border: its bottom is the image's, not the vehicle's
    assert not lift_wheels(cam, hidden, 50.0, params, cut).any
    sky = np.array([600.0, 100.0, 640.0, 150.0])  # the bottom centre's ray misses the ground
    assert not lift_wheels(cam, hidden, 50.0, params, sky).any
    assert not lift_wheels(cam, hidden, 50.0, params, np.full(4, np.nan)).any  # a NaN box: nothing, no error
    seen = lift_wheels(cam, wheels_px(rig, "front", (7.0, -4.0), (5.0, -4.0)), 50.0, params, box)
    assert seen.any and not seen.from_box  # wheel points, when there are any, are what is lifted


def test_gallery_keeps_the_latest_features_and_evicts() -> None:
    gallery = Gallery(size=2, ttl_s=1.0)
    e = np.eye(3, dtype=np.float32)
    gallery.add(7, e[0], 0)
    gallery.add(7, e[1], 10)
    gallery.add(7, e[2], 20)  # pushes e[0] out
    assert gallery.count(7) == 2
    assert gallery.distance(e[1], 7) == pytest.approx(0.0)
    assert gallery.distance(e[0], 7) == pytest.approx(math.sqrt(2))
    assert math.isnan(gallery.distance(e[0], 8))
    assert score_of_distance(0.0) == pytest.approx(math.log(1001))  # D_F -> 0 is guarded
    assert gallery.evict(int(0.5e9)) == []
    assert gallery.evict(int(2e9)) == [7] and 7 not in gallery


def tracklet(rig, camera: str, local_id: int, front_xy, rear_xy, state: int = TRACKED) -> TrackletInput:
    w = wheels_px(rig, camera, front_xy, rear_xy)
    u0, u1 = w[:, 0].min() - 10, w[:, 0].max() + 10
    v1 = w[:, 1].max() + 2
    return TrackletInput(local_id, np.array([u0, v1 - 0.8 * (u1 - u0), u1, v1]), state, 0.9, w)


def test_engine_hands_ids_over_by_the_spatial_constraint(rig) -> None:
    engine = FusionEngine(rig, None, FusionParams(use_appearance=False, threshold=0.3))
    a = ((8.0, 3.0), (5.5, 3.0))  # ahead on the left: seen by left and front
    c = ((12.0, 6.5), (9.5, 6.5))  # a second vehicle farther out, also in both
    b = ((9.0, -3.0), (6.5, -3.0))  # ahead on the right: front and right
    t = 1_000_000_000
    left = engine.process("left", t, [tracklet(rig, "left", 1, *a), tracklet(rig, "left", 2, *c)])
    assert [x.rule for x in left] == [RULE_NEW_ID, RULE_NEW_ID]  # nothing in front yet
    front = engine.process("front", t, [tracklet(rig, "front", 5, *c), tracklet(rig, "front", 6, *b),
                                        tracklet(rig, "front", 7, *a)])
    ids = {x.local_id: x for x in front}
    assert ids[7].global_id == left[0].global_id and ids[7].rule == RULE_FRONT_LEFT
    assert ids[5].global_id == left[1].global_id
    assert ids[7].s2 > 2.0 and math.isnan(ids[7].s1)
    assert ids[6].rule == RULE_NEW_ID and ids[6].global_id not in (left[0].global_id, left[1].global_id)
    right = engine.process("right", t, [tracklet(rig, "right", 3, *b)])
    assert right[0].global_id == ids[6].global_id and right[0].rule == RULE_RIGHT_FRONT
    # next frame: mapped ids are carried over
    again = engine.process("front", t + 33_000_000, [tracklet(rig, "front", 7, *a)])
    assert again[0].rule == RULE_KNOWN and again[0].global_id == left[0].global_id


def test_a_sliver_without_wheel_points_inherits_by_its_box_bottom_centre(rig) -> None:
    b = ((9.0, -3.0), (6.5, -3.0))  # ahead on the right: its wheels in the right camera
    uv = rig["front"].project(np.array([[7.75, -3.0, 0.0]]))[0][0]  # its middle in front
    sliver = TrackletInput(8, np.array([uv[0] - 12.0, uv[1] - 60.0, uv[0] + 12.0, uv[1]]), TRACKED, 0.9,
                           np.zeros((2, 3)))
    inherited = {}
    for sigma in (2.5, 0.0):
        engine = FusionEngine(rig, None, FusionParams(use_appearance=False, threshold=0.3),
                              spatial=replace(SpatialParams(), box_ground_sigma_m=sigma))
        right = engine.process("right", 0, [tracklet(rig, "right", 3, *b)])[0]
        front = engine.process("front", 1000, [sliver])[0]
        inherited[sigma] = (front.global_id == right.global_id, front.rule)
        assert np.isnan(front.ground_position).all()  # published positions are the wheels' only
    assert inherited == {2.5: (True, RULE_FRONT_RIGHT), 0.0: (False, RULE_NEW_ID)}


def test_engine_waits_for_confirmation_releases_lost_ids_and_refuses_old_frames(rig) -> None:
    engine = FusionEngine(rig, None, FusionParams(use_appearance=False))
    a = ((8.0, 3.0), (5.5, 3.0))
    first = engine.process("left", 0, [tracklet(rig, "left", 1, *a, state=TENTATIVE)])
    assert first[0].global_id == 0
    gid = engine.process("left", 10, [tracklet(rig, "left", 1, *a)])[0].global_id
    assert gid > 0
    lost = engine.process("left", 20, [tracklet(rig, "left", 1, *a, state=LOST)])
    assert lost[0].global_id == gid and 1 not in engine.cameras["left"].local_to_global
    with pytest.raises(OutOfOrder):
        engine.process("left", 15, [])
    assert engine.stats.out_of_order == 1


def test_a_coasting_track_keeps_its_id_and_a_new_coasting_one_gets_none(rig) -> None:
    engine = FusionEngine(rig, None, FusionParams(use_appearance=False))
    a, b = ((8.0, 3.0), (5.5, 3.0)), ((12.0, 6.5), (9.5, 6.5))
    gid = engine.process("left", 0, [tracklet(rig, "left", 1, *a)])[0].global_id
    out = engine.process("left", 10, [tracklet(rig, "left", 1, *a, state=COASTING),
                                      tracklet(rig, "left", 2, *b, state=COASTING)])
    assert [(x.global_id, x.state) for x in out] == [(gid, COASTING), (0, COASTING)]
    assert engine.cameras["left"].seen[gid].stamp_ns == 0  # nothing learnt from the tracker's guess
    assert engine.process("left", 20, [tracklet(rig, "left", 1, *a)])[0].global_id == gid


def test_same_camera_rule_reidentifies_within_its_own_camera_only(rig) -> None:
    engine = FusionEngine(rig, None, FusionParams(use_appearance=False, threshold=0.3))
    behind = ((-3.0, 3.0), (-5.5, 3.0))  # the left camera's outer side
    gid = engine.process("left", 0, [tracklet(rig, "left", 1, *behind)])[0].global_id
    engine.process("left", 33_000_000, [tracklet(rig, "left", 1, *behind, state=LOST)])
    back = engine.process("left", 66_000_000, [tracklet(rig, "left", 2, *behind)])[0]
    assert back.rule == RULE_SAME_CAMERA and back.global_id == gid


def test_a_tracker_that_started_over_does_not_hand_its_old_ids_to_new_vehicles(rig) -> None:
    """A restarted tracker node counts its local ids from 1 again: a local id whose track is younger
    than in the camera's last frame is another vehicle, and the camera's old ids are forgotten."""
    engine = FusionEngine(rig, None, FusionParams(use_appearance=False, threshold=0.3))
    a, b = ((8.0, 3.0), (5.5, 3.0)), ((12.0, 7.5), (9.5, 7.5))
    step = 33_333_333
    for k in range(5):
        out = engine.process("left", k * step, [replace(tracklet(rig, "left", 1, *a), age=k),
                                                 replace(tracklet(rig, "left", 2, *b), age=k)])
        engine.process("left", k * step, [replace(tracklet(rig, "left", 1, *a), age=k),
                                          replace(tracklet(rig, "left", 2, *b), age=k)])  # a frame twice: no restart
    gid_a = out[0].global_id
    assert engine.stats.tracker_restarts == 0
    # the tracker restarts: its first vehicle, b this time, is local id 1 again, age 0
    again = engine.process("left", 5 * step, [replace(tracklet(rig, "left", 1, *b), age=0)])
    assert engine.stats.tracker_restarts == 1 and engine.last_forgotten == (1, 2)
    assert again[0].global_id not in (0, gid_a) and again[0].rule != RULE_KNOWN
    assert engine.cameras["left"].local_to_global == {1: again[0].global_id}
    # a local id reported lost and then reused is a new track, no restart
    engine.process("left", 6 * step, [replace(tracklet(rig, "left", 1, *b, state=LOST), age=1)])
    fresh = engine.process("left", 7 * step, [replace(tracklet(rig, "left", 1, *a), age=0)])
    assert engine.stats.tracker_restarts == 1 and fresh[0].global_id not in (0, again[0].global_id)
    # a source that leaves every age at 0 is never taken for a restart
    for k in range(8, 12):
        engine.process("left", k * step, [replace(tracklet(rig, "left", 1, *a), age=0)])
    assert engine.stats.tracker_restarts == 1


def replay(engine: FusionEngine, rig, frames: int, scene: dict[str, list[tuple[int, tuple]]],
           start_ns: int = 0) -> dict[str, dict[int, int]]:
    """``frames`` camera frames (30 Hz) of a static scene: camera -> [(local id, wheels)]; the last ids."""
    ids: dict[str, dict[int, int]] = {}
    for k in range(frames):
        stamp = start_ns + k * 33_333_333
        for camera in ("left", "front", "right"):
            if camera in scene:
                out = engine.process(camera, stamp, [tracklet(rig, camera, lid, *w) for lid, w in scene[camera]])
                ids[camera] = {a.local_id: a.global_id for a in out}
    return ids


AHEAD_LEFT = ((8.0, 3.0), (5.5, 3.0))  # (front, rear) wheels of a vehicle seen by left and front
FARTHER_OUT = ((12.0, 7.5), (9.5, 7.5))  # a second vehicle, also in both


def test_two_ids_of_one_vehicle_are_merged_once_the_wheels_agree_for_long_enough(rig) -> None:
    a, c = AHEAD_LEFT, FARTHER_OUT
    scene = {"left": [(1, a), (2, c)], "front": [(5, c), (7, a)]}
    never = FusionParams(use_appearance=False, threshold=100.0, retry_frames=0)  # first association always fails
    paper = FusionEngine(rig, None, replace(never, merge_frames=0))
    ids = replay(paper, rig, 20, scene)
    assert len({*ids["left"].values(), *ids["front"].values()}) == 4  # the paper's association only: 4 ids
    engine = FusionEngine(rig, None, replace(never, merge_frames=7, merge_fast_margin=0.0))
    early = replay(engine, rig, 5, scene)
    assert len({*early["left"].values(), *early["front"].values()}) == 4  # not yet: too little evidence
    ids = replay(engine, rig, 10, scene, start_ns=5 * 33_333_333)
    assert ids["front"][7] == ids["left"][1] == min(early["left"][1], early["front"][7])  # the older id stays
    assert ids["front"][5] == ids["left"][2] and ids["left"][1] != ids["left"][2]
    assert engine.stats.merged == 2 and engine.stats.relabelled == 0
    # with no other vehicle near either track, two frames are evidence enough (merge_fast_margin)
    fast = FusionEngine(rig, None, replace(never, merge_frames=7))
    ids = replay(fast, rig, 1, scene)
    assert len({*ids["left"].values(), *ids["front"].values()}) == 4  # one comparison: not yet
    ids = replay(fast, rig, 1, scene, start_ns=33_333_333)
    assert ids["front"][7] == ids["left"][1] != ids["front"][5] == ids["left"][2]
    assert fast.stats.merged == 2


def test_a_track_that_jumped_to_another_vehicle_takes_that_vehicles_id(rig) -> None:
    a, c = AHEAD_LEFT, FARTHER_OUT
    engine = FusionEngine(rig, None, FusionParams(use_appearance=False, threshold=0.3))
    ids = replay(engine, rig, 3, {"left": [(1, a), (2, c)], "front": [(5, c)]})
    assert ids["front"][5] == ids["left"][2]  # handed over at its first association
    # the front tracker's target 5 jumps from c to a (c hidden there), bringing c's id along
    ids = replay(engine, rig, 12, {"left": [(1, a), (2, c)], "front": [(5, a)]}, start_ns=3 * 33_333_333)
    assert ids["front"][5] == ids["left"][1] and ids["left"][2] != ids["left"][1]
    assert engine.stats.relabelled == 1 and engine.stats.merged == 0


def test_ids_crossed_between_two_cameras_are_swapped_back(rig) -> None:
    a, c = AHEAD_LEFT, FARTHER_OUT
    engine = FusionEngine(rig, None, FusionParams(use_appearance=False, threshold=0.3))
    ids = replay(engine, rig, 3, {"left": [(1, a), (2, c)], "front": [(5, c), (7, a)]})
    assert ids["front"][7] == ids["left"][1] and ids["front"][5] == ids["left"][2]  # handed over right
    # the front trackers 5 and 7 swap their targets: each camera holds both ids, crossed
    crossed = {"left": [(1, a), (2, c)], "front": [(5, a), (7, c)]}
    ids = replay(engine, rig, 4, crossed, start_ns=3 * 33_333_333)
    assert ids["front"][5] == ids["left"][2]  # too little evidence yet: still crossed
    ids = replay(engine, rig, 8, crossed, start_ns=7 * 33_333_333)
    assert ids["front"][5] == ids["left"][1] and ids["front"][7] == ids["left"][2] != ids["left"][1]
    assert engine.stats.relabelled == 2 and engine.stats.merged == 0


def test_vehicles_the_wheels_cannot_tell_apart_are_not_merged(rig) -> None:
    a = AHEAD_LEFT
    b = ((8.0, 3.3), (5.5, 3.3))  # 0.3 m beside it: well inside the uncertainty
    never = FusionParams(use_appearance=False, threshold=100.0, retry_frames=0)
    engine = FusionEngine(rig, None, never)
    ids = replay(engine, rig, 30, {"left": [(1, a), (2, b)], "front": [(5, a), (6, b)]})
    assert len({*ids["left"].values(), *ids["front"].values()}) == 4
    assert engine.stats.merged == engine.stats.relabelled == 0


def test_a_candidate_without_wheels_needs_the_appearance_only_threshold(rig) -> None:
    from surround_reid_ros.core.reid.extractor import FeatureExtractor

    rng = np.random.default_rng(0)
    image = (90 + rng.integers(0, 10, (720, 1280, 3))).astype(np.uint8)
    image[300:420, 520:760] = (30, 30, 200)  # the same red car in the left and the front image
    image[400:420, 550:590] = image[400:420, 690:730] = 20
    box = np.array([520.0, 300.0, 760.0, 420.0])
    no_wheels = np.zeros((2, 3))
    extractor = FeatureExtractor()
    inherited = {}
    for appearance_only in (0.1, 10.0):
        engine = FusionEngine(rig, extractor, FusionParams(threshold=10.0, appearance_only_threshold=appearance_only,
                                                           retry_frames=0, merge_frames=0),
                              regions=replace(regions_from_rig(rig), front_split_u=1280.0, left_outer_u=0.0),
                              spatial=SpatialParams(box_ground_sigma_m=0.0))  # no ground point from the box either
        left = engine.process("left", 0, [TrackletInput(1, box, TRACKED, 0.9, no_wheels)], image)[0]
        front = engine.process("front", 1000, [TrackletInput(4, box, TRACKED, 0.9, no_wheels)], image)[0]
        assert math.isnan(front.s2) or front.rule == RULE_NEW_ID
        inherited[appearance_only] = front.global_id == left.global_id
    assert inherited == {0.1: True, 10.0: False}  # s1 alone is held to its own threshold, not ``threshold``


def test_fusion_node_declares_every_engine_parameter() -> None:
    from surround_reid_ros.ros.nodes.fusion import FusionNode

    declared = {spec.name for spec in FusionNode.PARAMETERS}
    assert set(FusionParams.__dataclass_fields__) <= declared
    assert set(SpatialParams.__dataclass_fields__) <= declared


def test_merge_blocker_and_conflict_blockers_say_what_keeps_two_ids_of_one_vehicle(rig) -> None:
    from surround_reid_ros.core.fusion.reconciliation import MERGE_BLOCKERS
    from surround_reid_ros.lab.evaluation.metrics import evaluate
    from surround_reid_ros.lab.experiments.conflicts import conflict_blockers
    from surround_reid_ros.lab.offline import TrackedFrame, fuse

    a, b = AHEAD_LEFT, ((8.0, 3.3), (5.5, 3.3))  # two vehicles the wheels cannot tell apart
    scene = {"left": [(1, a), (2, b)], "front": [(5, a), (6, b)]}
    never = FusionParams(use_appearance=False, threshold=100.0, retry_frames=0)  # every target a new id
    engine = FusionEngine(rig, None, never)
    ids = replay(engine, rig, 2, scene)
    assert engine.merge_blocker("front", ids["front"][5], "left", ids["left"][1], 33_333_333) == \
        "fewer comparisons than merge_frames"
    ids = replay(engine, rig, 10, scene, start_ns=2 * 33_333_333)
    last = 11 * 33_333_333
    assert engine.merge_blocker("front", ids["front"][5], "left", ids["left"][1], last) == "a rival within merge_margin"
    assert engine.merge_blocker("front", 10_000, "left", ids["left"][1], last) == "an id no longer held"

    frames = []  # the same scene as scored frames: each vehicle is its own ground truth
    for k in range(12):
        for camera in ("left", "front"):
            tracklets = [tracklet(rig, camera, lid, *w) for lid, w in scene[camera]]
            frames.append(TrackedFrame(camera, k * 33_333_333, b"", tracklets, np.array([1, 2]),
                                       np.stack([t.box for t in tracklets])))
    def blockers(params: FusionParams):
        switches = evaluate(fuse(frames, FusionEngine(rig, None, params)), mode="global").switches
        return conflict_blockers(frames, switches, lambda: FusionEngine(rig, None, params))

    counts = blockers(never)
    assert set(counts) <= set(MERGE_BLOCKERS)
    assert counts["fewer comparisons than merge_frames"] > 0 and counts["a rival within merge_margin"] > 0
    assert sum(counts.values()) >= 2 * 10  # both vehicles, every frame once the ids first differ
    apart = blockers(replace(never, threshold=0.3))
    assert sum(apart.values()) == 0  # handed over at the first association: no conflict at all


def test_global_ids_past_uint32_start_again_at_one_not_at_zero() -> None:
    """GlobalTrack.global_id is a uint32 and 0 means "no id": an id past it wrapped to 0 on the wire."""
    from dataclasses import replace

    engine = FusionEngine(load_rig((1280, 720)), None, first_id=2**32 - 2)
    engine.params = replace(engine.params, use_appearance=False)
    box = np.array([500.0, 300.0, 700.0, 420.0])
    ids = [engine.process("left", k * 10**8, [TrackletInput(k + 1, box, TRACKED)])[0].global_id for k in range(4)]
    assert ids == [2**32 - 2, 2**32 - 1, 1, 2] and engine.stats.id_wraps == 1


def test_markers_keep_their_ids_and_lifetimes_in_the_message_ranges() -> None:
    """Marker.id is an int32 and a Duration's nanosec below 1e9: a large local id or a lifetime
    a hair under a second came out of range before."""
    from types import SimpleNamespace

    from builtin_interfaces.msg import Time

    from surround_reid_ros.ros.markers import vehicle_markers

    track = SimpleNamespace(global_id=7, local_id=2**31, ground_position=SimpleNamespace(x=3.0, y=4.0))
    header = SimpleNamespace(stamp=Time(sec=5))
    _clear, disc, label = vehicle_markers("left", header, [track], "base_link", lifetime_s=0.9999999999).markers
    assert 0 <= disc.id < 2**31 and label.id == disc.id + 1 and label.text == "7"
    assert (disc.lifetime.sec, disc.lifetime.nanosec) == (1, 0)
    assert [m.id for m in vehicle_markers("left", header, [track], "base_link", 0.0).markers[1:]] == [0, 1]
    nowhere = SimpleNamespace(global_id=8, local_id=3, ground_position=SimpleNamespace(x=float("nan"), y=0.0))
    assert len(vehicle_markers("left", header, [nowhere], "base_link").markers) == 1  # only the clear
    # local ids L and L + 2^30 gave one marker id (2L mod 2^31): one vehicle's disc replaced the other's
    twins = [SimpleNamespace(global_id=g, local_id=local, ground_position=SimpleNamespace(x=1.0, y=float(g)))
             for g, local in ((9, 5), (10, 5 + 2**30))]
    ids = [m.id for m in vehicle_markers("left", header, [nowhere, *twins], "base_link").markers[1:]]
    assert ids == [0, 1, 2, 3], ids


def test_a_resized_frames_keypoint_noise_grows_in_the_rigs_pixels(rig) -> None:
    """A half-size stream's wheel points, scaled to the rig's pixels, carry twice its pixels' base
    noise: the ground uncertainty of the same points is larger than at full size."""
    from dataclasses import replace

    def spread(pixel_scale: float) -> float:
        engine = FusionEngine(rig, None)
        engine.params = replace(engine.params, use_appearance=False)
        a = engine.process("left", 0, [tracklet(rig, "left", 1, (4.5, 4.0), (1.8, 4.0))],
                           pixel_scale=pixel_scale)[0]
        return float(np.trace(engine.cameras["left"].seen[a.global_id].wheels.cov[0]))

    assert spread(0.5) > spread(1.0) > 0
