"""The surround-view simulator: determinism, ground truth that agrees with the image and the
camera model, the simulated detector's error model, the scenarios and the benchmark plan."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from surround_reid_ros.core.geometry.rig import Rig, load_rig
from surround_reid_ros.core.paths import params_dir, repo_root
from surround_reid_ros.lab.simulation.benchmark import sequences
from surround_reid_ros.lab.simulation.detector import DetectorParams, SimulatedDetector
from surround_reid_ros.lab.simulation.ground_truth import VIS_VISIBLE, ObjectTruth, TruthExtractor, WheelPoint
from surround_reid_ros.lab.simulation.lighting import Lighting
from surround_reid_ros.lab.simulation.raster import FisheyeRasterizer, SceneObject
from surround_reid_ros.lab.simulation.sequence import simulate_sequence
from surround_reid_ros.lab.simulation.vehicles import BodyType, VehicleAppearance, VehicleStyle
from surround_reid_ros.lab.simulation.world import SCENARIOS, make_world, rot_z
from surround_reid_ros.ros.bags import typestore as ts
from surround_reid_ros.ros.bags.bag import iter_raw, open_reader

RIG = Rig.from_yaml(params_dir() / "rig_woodscape_1280x720.yaml")


def messages(bag: Path) -> list[tuple[str, int, bytes]]:
    reader = open_reader(bag)
    try:
        return [(r.topic, r.timestamp_ns, r.data) for r in iter_raw(reader)]
    finally:
        reader.close()


@pytest.fixture(scope="module")
def overtaken_bag(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("sim") / "overtaken"
    simulate_sequence(path, "overtaken_left", seed=1, duration=0.4, progress=False)
    return path


def test_same_seed_same_bag(tmp_path: Path, overtaken_bag: Path) -> None:
    again = tmp_path / "again"
    simulate_sequence(again, "overtaken_left", seed=1, duration=0.4, progress=False, threads=1)
    assert messages(again) == messages(overtaken_bag)  # byte for byte, whatever the threading
    other = tmp_path / "other"
    simulate_sequence(other, "overtaken_left", seed=4, duration=0.1, progress=False)
    images = [d for t, _, d in messages(other) if t.endswith("compressed")]
    assert images[0] != next(d for t, _, d in messages(overtaken_bag) if t.endswith("compressed"))


def test_bag_follows_the_contract(overtaken_bag: Path) -> None:
    per_topic: dict[str, list[int]] = defaultdict(list)
    for topic, stamp, data in messages(overtaken_bag):
        per_topic[topic].append(stamp)
        if topic.endswith("camera_info"):
            info = ts.deserialize(data, "sensor_msgs/msg/CameraInfo")
            assert info.distortion_model == "equidistant" and (info.width, info.height) == (1280, 720)
    assert len(per_topic) == 12
    stamps = {tuple(s) for s in per_topic.values()}
    assert len(stamps) == 1  # every topic of every camera at the same stamps
    (only,) = stamps
    assert len(only) == 12 and np.allclose(np.diff(only), 1e9 / 30, atol=1)


def test_ground_truth_is_consistent(overtaken_bag: Path) -> None:
    cams = {}
    seen = defaultdict(dict)
    count = 0
    for topic, stamp, data in messages(overtaken_bag):
        if not topic.startswith("/ground_truth/"):
            continue
        msg = ts.deserialize(data, "surround_reid_msgs/msg/GroundTruthArray")
        cam = msg.camera
        cams[cam] = RIG[cam]
        for o in msg.objects:
            count += 1
            b = o.box
            assert 0 <= b.x_min < b.x_max <= 1280 and 0 <= b.y_min < b.y_max <= 720
            assert 0.0 < o.visible_fraction <= 1.0 and 0.0 <= o.truncation <= 1.0
            for wheel in (o.front_wheel, o.rear_wheel):
                if wheel.visibility == VIS_VISIBLE:
                    # a visible wheel's contact point lies at the bottom of the vehicle's visible box
                    assert b.x_min - 3 <= wheel.u <= b.x_max + 3 and b.y_min <= wheel.v <= b.y_max + 4
                    # and the camera model takes it back to the ground next to the vehicle
                    ground = RIG[cam].pixel_to_ground(np.array([[wheel.u, wheel.v]]))[0]
                    centre = np.array([o.ground_position.x, o.ground_position.y])
                    if np.linalg.norm(centre) < 15:
                        assert np.linalg.norm(ground[:2] - centre) < 4.5
            seen[(o.object_id, stamp)][cam] = (o.ground_position.x, o.ground_position.y)
    assert count > 20
    shared = [v for v in seen.values() if len(v) > 1]
    assert shared  # some vehicles are seen by two cameras at once ...
    for views in shared:  # ... and every camera puts them at the same place
        positions = np.array(list(views.values()))
        assert np.allclose(positions, positions[0])


def _scene_two_cars(front_x: float, rear_x: float):
    lighting = Lighting.random(np.random.default_rng(0))
    app = VehicleAppearance.make(BodyType.SEDAN, VehicleStyle((0.5, 0.2, 0.1)))
    objs, poses = [], {}
    for oid, x in ((10, front_x), (11, rear_x)):
        rot, trans = rot_z(0.0), np.array([x, -3.5, 0.0])
        colours = lighting.shade(app.mesh.colour, app.mesh.material, app.mesh.normal)
        objs.append(SceneObject(oid, app.mesh, rot, trans, colours))
        poses[oid] = (app, rot, trans)
    return objs, poses


def test_visible_fraction_comes_from_the_id_buffer() -> None:
    cam = RIG["front"]
    raster = FisheyeRasterizer(cam)
    outside = np.zeros((cam.height, cam.width), bool)
    extractor = TruthExtractor(cam, outside)
    objs, poses = _scene_two_cars(12.0, 18.0)  # the near car hides part of the far one
    image = np.zeros((cam.height, cam.width, 3), np.uint8)
    ids = np.zeros((cam.height, cam.width), np.uint16)
    drawn = raster.draw(image, ids, objs, record=True)
    truths = {t.object_id: t for t in extractor.extract(ids, drawn, poses)}
    # alone, each car covers this many pixels
    alone = {}
    for obj in objs:
        ids_alone = np.zeros_like(ids)
        raster.draw(image.copy(), ids_alone, [obj])
        alone[obj.object_id] = int((ids_alone == obj.object_id).sum())
    for oid, truth in truths.items():
        visible = int((ids == oid).sum())
        assert truth.visible_pixels == visible
        assert truth.visible_fraction == pytest.approx(visible / alone[oid], rel=0.03)
    assert truths[10].visible_fraction > 0.97
    assert truths[11].visible_fraction < 0.9


def test_truncation_at_the_image_border() -> None:
    cam = RIG["front"]
    raster = FisheyeRasterizer(cam)
    extractor = TruthExtractor(cam, np.zeros((cam.height, cam.width), bool))
    lighting = Lighting.random(np.random.default_rng(1))
    app = VehicleAppearance.make(BodyType.SEDAN, VehicleStyle((0.4, 0.4, 0.4)))
    result = {}
    for name, x, y in (("centre", 12.0, 0.0), ("edge", 3.5, 6.0)):
        rot, trans = rot_z(0.0), np.array([x, y, 0.0])  # ahead, and beside the front bumper
        obj = SceneObject(10, app.mesh, rot, trans, lighting.shade(app.mesh.colour, app.mesh.material,
                                                                     app.mesh.normal))
        ids = np.zeros((cam.height, cam.width), np.uint16)
        drawn = raster.draw(np.zeros((cam.height, cam.width, 3), np.uint8), ids, [obj], record=True)
        result[name] = extractor.extract(ids, drawn, {10: (app, rot, trans)})
    assert result["centre"][0].truncation < 0.01
    assert 0.3 < result["edge"][0].truncation < 0.8
    assert result["edge"][0].box[0] == 0.0  # cut by the left image border


def _truth(oid: int, box, visible=1.0, trunc=0.0) -> ObjectTruth:
    w = WheelPoint(box[0] + 5, box[3], VIS_VISIBLE)
    return ObjectTruth(oid, 1, box, 1000, visible, trunc, w, w, (5.0, 0.0), 0.0)


def test_detector_error_model() -> None:
    rng = np.random.default_rng(0)
    det = SimulatedDetector(1280, 720, rng, DetectorParams(fp_rate=0.0))
    full = {0: _truth(0, (590, 320, 690, 400)), 1: _truth(1, (5, 5, 105, 85))}  # image centre, image corner
    hidden = [_truth(100 + i, (100 + 150 * i, 500, 200 + 150 * i, 580), visible=0.15) for i in range(5)]
    found = defaultdict(int)
    errors = defaultdict(list)
    for _ in range(400):
        for d in det.detect([*full.values(), *hidden]):
            found[d.source_id >= 100] += 1
            if d.source_id in full:
                errors[d.source_id].append(abs(d.box[2] - full[d.source_id].box[2]))
    assert 0.9 < found[False] / 800 < 1.0
    assert found[True] / 2000 < 0.5 * found[False] / 800  # occlusion costs detections
    assert np.mean(errors[1]) > 1.5 * np.mean(errors[0])  # boxes are worse where the lens distorts most
    fp = SimulatedDetector(1280, 720, np.random.default_rng(1), DetectorParams(fp_rate=0.5))
    n_fp = sum(sum(d.source_id < 0 for d in fp.detect([])) for _ in range(200))
    assert n_fp > 100  # false positives appear (and live a few frames)


def test_every_scenario_builds_and_moves() -> None:
    for name in SCENARIOS:
        world = make_world(name, seed=0, duration=2.0)
        assert world.frames == 60 and world.vehicles, name
        moving = [v for v in world.vehicles if np.ptp(v.track.x) + np.ptp(v.track.y) > 1.0]
        assert moving, name


def _visible_in(world, k: int, vehicle, cam: str) -> bool:
    _rot, trans = world.vehicle_pose(vehicle, k)
    _, valid = RIG[cam].project((trans + np.array([0, 0, 0.8]))[None])
    return bool(valid[0])


def test_crossing_traffic_is_handed_over_left_front_right() -> None:
    world = make_world("crossing", seed=1, duration=7.0)
    handed = 0
    for v in world.vehicles:
        order = []
        for k in range(0, world.frames, 3):
            for cam in ("left", "front", "right"):
                if _visible_in(world, k, v, cam) and (not order or order[-1] != cam):
                    order.append(cam)
        if "left" in order and "right" in order and order.index("left") < order.index("right"):
            handed += 1
    assert handed >= 1


def test_identical_pair_is_identical() -> None:
    world = make_world("identical_pair", seed=0, duration=1.0)
    twins = [v for v in world.vehicles if v.appearance.style.paint == (0.06, 0.06, 0.06)
             and v.appearance.model.body == BodyType.SEDAN]
    assert len(twins) >= 2 and twins[0].appearance == twins[1].appearance
    assert np.array_equal(twins[0].appearance.mesh.colour, twins[1].appearance.mesh.colour)


def test_benchmark_plan_and_readme() -> None:
    seqs = sequences()
    assert len(seqs) == 36 and len({s.name for s in seqs}) == 36
    test = [s for s in seqs if s.split == "test"]
    assert len(test) == 7  # 80/20 by sequence
    holdout = [s for s in sequences(holdout=True) if s.split == "holdout"]
    assert [s for s in sequences(holdout=True) if s.split != "holdout"] == seqs
    assert len(holdout) == 20 and len({s.name for s in seqs + holdout}) == 56
    assert {s.scenario for s in holdout} == {s.scenario for s in seqs}
    assert not {(s.scenario, s.seed) for s in holdout} & {(s.scenario, s.seed) for s in seqs}
    readme = (repo_root() / "bags" / "README.md").read_text()
    for s in seqs + holdout:
        assert f"| `{s.name}` | {s.scenario} | {s.seed} | {s.split} |" in readme, s.name


def test_rig_for_other_sizes() -> None:
    rig = load_rig((640, 480))
    assert rig["front"].width == 640 and rig["front"].height == 480
    with pytest.raises(ValueError):
        load_rig((2000, 1000))


def test_cli_simulate_errors(tmp_path: Path) -> None:
    from conftest import run_cli

    r = run_cli("simulate", "--scenario", "moon_landing", "--out", tmp_path / "x")
    assert r.returncode == 2 and "unknown scenario" in r.stderr
    r = run_cli("simulate", "--benchmark", tmp_path / "b", "--only", "nope_00")
    assert r.returncode == 2 and "not benchmark sequences" in r.stderr


def test_no_camera_sees_through_the_ego_body() -> None:
    """A pixel left visible must not look through the car's own body: faces are culled from
    behind, so an open shell once let the mirror cameras see the road (and vehicles) on the far
    side of the car through the missing greenhouse, 15 % of their image."""
    from surround_reid_ros.lab.simulation.sequence import CameraPipeline

    world = make_world("crossing", seed=1, duration=0.2)
    for index, name in enumerate(("front", "left", "right")):
        pipe = CameraPipeline(RIG[name], world, 1, index, DetectorParams(), 90)
        v, u = np.nonzero(~pipe.hidden[::3, ::3])
        rays = RIG[name].pixel_to_ray(np.stack([u, v], 1) * 3.0 + 0.5, frame="vehicle")
        inside = np.zeros(len(rays), bool)
        for t in np.linspace(0.05, 5.0, 100):  # the cabin's core, well inside the body's outline
            q = RIG[name].translation + t * rays
            inside |= (q[:, 0] > -0.9) & (q[:, 0] < 3.6) & (np.abs(q[:, 1]) < 0.6) & (q[:, 2] > 0.3) & (q[:, 2] < 1.3)
        assert not inside.any(), f"{name}: {inside.sum()} visible pixels look through the ego body"
        assert pipe.ego_mask.mean() > 0.15  # the body is in every view
