"""`surround-reid eval` on recorded bags: the system's output lined up with the ground truth by stamp."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from conftest import run_cli
from surround_reid_ros.lab.evaluation.from_bags import frames_for, read_bag_outputs
from surround_reid_ros.lab.evaluation.metrics import evaluate
from surround_reid_ros.ros.bags import typestore as ts
from surround_reid_ros.ros.bags.bag import BagWriter, iter_raw, open_reader
from surround_reid_ros.ros.topics import GLOBAL_IDS_TOPIC, tracklets_topic


def write_run_bag(gt_bag: Path, out: Path, switch_from: int | None = None,
                  wheel_shift: tuple[float, float] = (0.0, 0.0)) -> int:
    """A run bag that repeats the ground truth as tracklets and global ids; optionally, from frame
    ``switch_from`` on, object 101 of the front camera gets another id, and the tracklets' wheel
    points are the true ones moved by ``wheel_shift`` pixels. Returns frames of front."""
    types = ts.typestore().types
    reader = open_reader(gt_bag)
    frames = 0
    with BagWriter(out) as bag:
        for cam in ("front", "left", "right"):
            bag.add_topic(tracklets_topic(cam), "surround_reid_msgs/msg/TrackletArray")
        bag.add_topic(GLOBAL_IDS_TOPIC, "surround_reid_msgs/msg/GlobalTrackArray")
        for raw in iter_raw(reader):
            if not raw.topic.startswith("/ground_truth/"):
                continue
            gt = ts.deserialize(raw.data, raw.msgtype)
            if gt.camera == "front":
                frames += 1
            tracklets, tracks = [], []
            wheel = types["surround_reid_msgs/msg/WheelKeypoint"]
            for o in gt.objects:
                front, rear = (wheel(u=w.u + wheel_shift[0], v=w.v + wheel_shift[1], confidence=w.confidence,
                                     visibility=w.visibility) for w in (o.front_wheel, o.rear_wheel))
                oid = o.object_id
                if switch_from is not None and gt.camera == "front" and oid == 101 and frames > switch_from:
                    oid = 999
                tracklets.append(types["surround_reid_msgs/msg/Tracklet"](
                    local_id=oid, box=o.box, tracking_confidence=0.9, iou_r=1.0, reid_confidence=0.9,
                    occlusion_coefficient=0.0, state=1, frames_occluded=0, age=1, is_new=False,
                    template_updated=False, front_wheel=front, rear_wheel=rear))
                tracks.append(types["surround_reid_msgs/msg/GlobalTrack"](
                    global_id=oid, camera=gt.camera, local_id=oid, box=o.box, ground_position=o.ground_position,
                    s1=0.0, s2=0.0, s=0.0, rule=1, tracklet_state=1, reid_confidence=0.9))
            bag.write(tracklets_topic(gt.camera), raw.timestamp_ns + 5_000_000,
                      types["surround_reid_msgs/msg/TrackletArray"](header=gt.header, camera=gt.camera,
                                                                    tracklets=tracklets))
            bag.write(GLOBAL_IDS_TOPIC, raw.timestamp_ns + 9_000_000,
                      types["surround_reid_msgs/msg/GlobalTrackArray"](header=gt.header, camera=gt.camera,
                                                                       ground_frame_id="base_link", tracks=tracks))
    reader.close()
    return frames


def test_perfect_output_scores_one(pattern_bag: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    write_run_bag(pattern_bag, run)
    out_json = tmp_path / "scores.json"
    plot = tmp_path / "scores.png"
    result = run_cli("eval", run, "--gt", pattern_bag, "--json", out_json, "--plot", plot)
    assert result.returncode == 0, result.stderr
    assert "local ids" in result.stdout and "global ids" in result.stdout
    scores = json.loads(out_json.read_text())
    for mode in ("local", "global"):
        overall = scores[mode]["overall"]
        assert overall["ic"] == 1.0 and overall["recall"] == 1.0 and overall["idsw"] == 0
    assert plot.stat().st_size > 1000


def test_an_injected_switch_is_counted(pattern_bag: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    write_run_bag(pattern_bag, run, switch_from=30)
    outputs = read_bag_outputs(run, pattern_bag)
    local = evaluate(frames_for(outputs, "local"), mode="local")
    front = local.per_camera["front"]
    assert front.idsw == 1 and local.per_camera["left"].idsw == 0
    assert front.ic == pytest.approx(1 - 1 / front.matches)
    assert front.recall == 1.0


def test_eval_says_where_the_switches_are(pattern_bag: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    write_run_bag(pattern_bag, run, switch_from=30)
    out_json = tmp_path / "scores.json"
    result = run_cli("eval", run, "--gt", pattern_bag, "--json", out_json)
    assert result.returncode == 0, result.stderr
    world = json.loads(out_json.read_text())["global"]
    kinds = world["switches_by_kind"]
    assert sum(sum(by.values()) for by in kinds.values()) == world["overall"]["idsw"] > 0
    assert kinds["same_camera"] == {"front": 1}  # the injected one; any others are object 101 in two cameras
    assert "global id switches by kind" in result.stdout and "within one camera" in result.stdout


def test_eval_needs_ground_truth_and_output(pattern_bag: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    write_run_bag(pattern_bag, run)
    r = run_cli("eval", run)
    assert r.returncode == 2 and "no ground truth" in r.stderr and "Traceback" not in r.stderr
    r = run_cli("eval", pattern_bag)
    assert r.returncode == 2 and "no /surround_reid/<camera>/tracklets" in r.stderr
    r = run_cli("eval", "--mot-gt", tmp_path / "none.txt", "--mot-pred", tmp_path / "none.txt")
    assert r.returncode == 2


def test_eval_scores_the_wheel_points(pattern_bag: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    write_run_bag(pattern_bag, run, wheel_shift=(3.0, 4.0))  # every wheel 5 px off
    out_json = tmp_path / "scores.json"
    result = run_cli("eval", run, "--gt", pattern_bag, "--wheels", "--json", out_json)
    assert result.returncode == 0, result.stderr
    assert "wheel points against the ground truth" in result.stdout
    wheels = json.loads(out_json.read_text())["wheels"]
    assert wheels and {key.split("/")[0] for key in wheels} <= {"front", "left", "right"}
    for summary in wheels.values():
        assert summary["points"] > 0
        assert summary["median_px"] == pytest.approx(5.0, abs=1e-3)
        assert summary["p90_px"] == pytest.approx(5.0, abs=1e-3)
    plain = tmp_path / "plain"
    write_run_bag(pattern_bag, plain)
    result = run_cli("eval", plain, "--gt", pattern_bag, "--wheels", "--json", out_json)
    assert result.returncode == 0, result.stderr
    assert all(s["median_px"] == pytest.approx(0.0, abs=1e-3) and s["beyond_gate"] == 0.0
               for s in json.loads(out_json.read_text())["wheels"].values())


def test_the_strip_of_a_looped_run_draws_its_first_pass(pattern_bag: Path, tmp_path: Path) -> None:
    """A run recorded while its bag played twice holds every frame twice, the second pass under new
    ids; the strip draws each frame's first pass, as eval scores it."""
    import cv2
    import numpy as np

    from surround_reid_ros.lab.evaluation.visualize import render_strip

    once, looped = tmp_path / "once", tmp_path / "looped"
    write_run_bag(pattern_bag, once)
    reader = open_reader(once)
    raws = list(iter_raw(reader, [GLOBAL_IDS_TOPIC]))
    reader.close()
    pass_ns = raws[-1].timestamp_ns - raws[0].timestamp_ns + 1_000_000_000
    with BagWriter(looped) as bag:
        bag.add_topic(GLOBAL_IDS_TOPIC, "surround_reid_msgs/msg/GlobalTrackArray")
        for raw in raws:
            bag.write_raw(GLOBAL_IDS_TOPIC, raw.timestamp_ns, raw.data)
        for raw in raws:  # the second pass: the same stamps, every global id a new one
            msg = ts.deserialize(raw.data, raw.msgtype)
            for t in msg.tracks:
                t.global_id += 100
            bag.write(GLOBAL_IDS_TOPIC, raw.timestamp_ns + pass_ns, msg)
    strips = {}
    for name, boxes in (("once", once), ("looped", looped)):
        out = render_strip(pattern_bag, tmp_path / f"{name}.png", source="global", moments=3, boxes_bag=boxes)
        strips[name] = cv2.imread(str(out))
    plain = render_strip(pattern_bag, tmp_path / "plain.png", source="gt", moments=3)
    assert strips["once"].shape == cv2.imread(str(plain)).shape
    assert np.array_equal(strips["looped"], strips["once"])


def test_view_draws_a_run_on_its_input_bag(pattern_bag: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    write_run_bag(pattern_bag, run)
    out = tmp_path / "strip.png"
    result = run_cli("view", pattern_bag, "--boxes", run, "--source", "global", "--moments", "2", "--out", out)
    assert result.returncode == 0, result.stderr
    assert out.stat().st_size > 1000
    # the input bag holds no global ids: one line that says where they are, no empty picture
    result = run_cli("view", pattern_bag, "--source", "global", "--out", tmp_path / "none.png")
    assert result.returncode == 2
    assert "has no global boxes" in result.stderr and "--boxes RUN_BAG" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and not (tmp_path / "none.png").exists()


def test_the_strip_shows_an_image_that_does_not_decode_as_a_grey_tile(pattern_bag: Path, tmp_path: Path) -> None:
    """A camera image of zero bytes (OpenCV raises on it) at a drawn moment: that camera's tile is
    grey and says so; the other cameras and moments are drawn as before."""
    import cv2
    import numpy as np

    from surround_reid_ros.lab.evaluation.visualize import render_strip
    from surround_reid_ros.ros.topics import image_topic

    plain = cv2.imread(str(render_strip(pattern_bag, tmp_path / "plain.png", source="gt", moments=1)))
    reader = open_reader(pattern_bag)
    raws = list(iter_raw(reader))
    connections = {c.topic: c.msgtype for c in reader.connections}
    reader.close()
    first = min(r.timestamp_ns for r in raws if r.topic == image_topic("front"))  # moments=1 draws the first
    broken = tmp_path / "broken"
    with BagWriter(broken) as bag:
        for topic, msgtype in connections.items():
            bag.add_topic(topic, msgtype)
        for raw in raws:
            data = raw.data
            if raw.topic == image_topic("front") and raw.timestamp_ns == first:
                msg = ts.deserialize(data, raw.msgtype)
                msg.data = np.zeros(0, np.uint8)
                data = ts.serialize(msg, raw.msgtype)
            bag.write_raw(raw.topic, raw.timestamp_ns, data)
    strip = cv2.imread(str(render_strip(broken, tmp_path / "broken.png", source="gt", moments=1)))
    assert strip.shape == plain.shape
    third = plain.shape[1] // 3  # left, front, right
    assert np.array_equal(strip[:, :third], plain[:, :third])
    assert np.array_equal(strip[:, 2 * third:], plain[:, 2 * third:])
    tile = strip[:, third:2 * third]
    assert (tile == 64).mean() > 0.95 and not np.array_equal(tile, plain[:, third:2 * third])


def test_a_looped_run_is_scored_on_its_first_pass_alone(pattern_bag: Path, tmp_path: Path) -> None:
    """A replay that looped records one pass after another, each under its own ids. eval took each
    frame from its first message, so a frame the first pass missed came from a later pass, under
    that pass's ids: the soak audit's six-pass recording scored IC 0.18. Now only the first pass
    counts: a run whose first pass lost every other frame scores what that pass alone scores."""
    once = tmp_path / "once"
    write_run_bag(pattern_bag, once)
    reader = open_reader(once)
    raws = list(iter_raw(reader))
    reader.close()
    span = raws[-1].timestamp_ns - raws[0].timestamp_ns + 1_000_000_000
    kept = {r.timestamp_ns for r in raws[::4]} | {r.timestamp_ns for r in raws[1::4]}  # every other frame's pair
    first_only, looped = tmp_path / "first_only", tmp_path / "looped"
    for out, passes in ((first_only, 1), (looped, 3)):
        with BagWriter(out) as bag:
            for topic in sorted({r.topic for r in raws}):
                bag.add_topic(topic, next(r.msgtype for r in raws if r.topic == topic))
            for k in range(passes):
                for raw in raws:
                    if k == 0 and raw.timestamp_ns not in kept:
                        continue  # the first pass lost it; the later ones have it
                    msg = ts.deserialize(raw.data, raw.msgtype)
                    for t in getattr(msg, "tracks", None) or getattr(msg, "tracklets", None) or []:
                        if hasattr(t, "global_id"):
                            t.global_id += 1000 * k
                        t.local_id += 1000 * k
                    bag.write(raw.topic, raw.timestamp_ns + k * span, msg)
    scores = {}
    for name, run in (("first_only", first_only), ("looped", looped)):
        result = run_cli("eval", run, "--gt", pattern_bag, "--json", tmp_path / f"{name}.json")
        assert result.returncode == 0, result.stderr
        scores[name] = json.loads((tmp_path / f"{name}.json").read_text())
        if name == "looped":
            assert "the recording holds 3 passes of the played bag" in result.stderr, result.stderr
    for mode in ("local", "global"):
        assert scores["looped"][mode]["overall"] == scores["first_only"][mode]["overall"], mode
    assert scores["looped"]["global"]["overall"]["idsw"] == 0
    outputs = read_bag_outputs(looped, pattern_bag)
    assert outputs.passes == 3 and outputs.repeated == {}


def test_a_stray_late_stamp_is_no_new_pass() -> None:
    from surround_reid_ros.pipeline.rewind import PassSplitter

    splitter = PassSplitter(1_000_000_000)
    stamps = [10, 11, 12, 8, 13, 14, 2, 3, 4, 1]  # s: a stray 4 s late, a new pass from 2 s, a stray at the end
    got = []
    for k, s in enumerate(stamps):
        got += splitter.feed("cam", s * 1_000_000_000, k)
    got += splitter.flush()
    assert sorted(got, key=lambda p: p[1]) == [(0, 0), (0, 1), (0, 2), (0, 3), (0, 4), (0, 5), (1, 6), (1, 7),
                                               (1, 8), (1, 9)]
    assert splitter.passes == 2


def test_a_stamp_far_ahead_or_a_few_late_ones_are_no_new_pass() -> None:
    """The audit: one stamp 60 s ahead made every later message 'back', a second pass, and eval
    dropped three quarters of a camera; two late stamps in a row started a pass too."""
    from surround_reid_ros.pipeline.rewind import PassSplitter

    ms = 1_000_000
    ahead = [k * 33 * ms for k in range(20)] + [60_000 * ms] + [k * 33 * ms for k in range(20, 40)]
    late = [k * 100 * ms for k in range(30)] + [2_500 * ms, 2_550 * ms] + [k * 100 * ms for k in range(30, 40)]
    for stamps in (ahead, late):
        splitter = PassSplitter(100 * ms)
        got = [p for k, s in enumerate(stamps) for p, _ in splitter.feed("cam", s, k)] + [
            p for p, _ in splitter.flush()]
        assert set(got) == {0} and splitter.passes == 1 and len(got) == len(stamps), got
