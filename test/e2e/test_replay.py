"""`surround-reid replay`: a bag through a freshly launched graph over DDS, its outputs recorded,
in lockstep with the global ids; then `eval` scores what it recorded."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from conftest import TRACKERS_AND_FUSION, run_cli
from surround_reid_ros.pipeline.stamps import stamp_ns
from surround_reid_ros.ros.bags import messages as msgs
from surround_reid_ros.ros.bags import typestore as ts
from surround_reid_ros.ros.bags.bag import BagWriter, iter_raw, open_reader
from surround_reid_ros.ros.topics import CAMERAS, GLOBAL_IDS_TOPIC, MARKERS_TOPIC, image_topic, tracklets_topic

TRACKLETS = "surround_reid_msgs/msg/TrackletArray"
RECORDED_ID = 999  # the local id of the tracklets a bag recorded with everything already holds


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory) -> Path:
    from surround_reid_ros.lab.simulation.sequence import simulate_sequence

    out = tmp_path_factory.mktemp("replay") / "crossing"
    simulate_sequence(out, "crossing", seed=1, duration=0.5, progress=False)
    return out


def _with_recorded_tracklets(bag: Path, out: Path) -> Path:
    """``bag`` as a bag recorded with everything on a vehicle would be: the front camera's
    tracklets of an earlier run beside its images (one tracklet, local id RECORDED_ID, a frame)."""
    reader = open_reader(bag)
    try:
        with BagWriter(out) as writer:
            for conn in reader.connections:
                writer.add_topic(conn.topic, conn.msgtype)
            writer.add_topic(tracklets_topic("front"), TRACKLETS)
            for raw in iter_raw(reader):
                writer.write_raw(raw.topic, raw.timestamp_ns, raw.data)
                if raw.topic == image_topic("front"):
                    hdr = ts.deserialize(raw.data, raw.msgtype).header
                    wheel = msgs.wheel(0.0, 0.0, 0.0, 0)
                    array = msgs.tracklet_array(hdr, "front", [msgs.tracklet(RECORDED_ID, (10, 10, 90, 60), 1,
                                                                             wheel, wheel)])
                    writer.write_raw(tracklets_topic("front"), raw.timestamp_ns + 1, ts.serialize(array, TRACKLETS))
    finally:
        reader.close()
    return out


def test_replay_records_the_graphs_answer_to_every_image(short_bag: Path, tmp_path: Path) -> None:
    params = tmp_path / "graph.yaml"
    params.write_text(TRACKERS_AND_FUSION)
    bag = _with_recorded_tracklets(short_bag, tmp_path / "recorded_all")
    out = tmp_path / "run"
    replay = run_cli("replay", bag, "--out", out, "--params", params, "--quiet", timeout=300)
    assert replay.returncode == 0, replay.stderr[-3000:]
    # the graph reads the images and the detections (no sensor monitor here: no camera_info), not the ground
    # truth; and the bag's tracklets, which the fusion node reads too, are the front tracker's own output
    assert "on 6 topics" in replay.stderr and "45 images answered, 0 unanswered" in replay.stderr, replay.stderr
    assert (f"not replaying the bag's {tracklets_topic('front')}: the graph publishes it (/surround_reid/"
            "tracker_front)") in replay.stderr, replay.stderr
    assert f"surround-reid eval {out} --gt {bag}" in replay.stderr
    reader = open_reader(out)
    try:
        counts = {c.topic: c.msgcount for c in reader.connections}
    finally:
        reader.close()
    assert counts[GLOBAL_IDS_TOPIC] == 45 and all(counts[tracklets_topic(c)] == 15 for c in CAMERAS), counts
    reader = open_reader(out)
    try:
        local_ids = {t.local_id for raw in iter_raw(reader, [tracklets_topic("front")])
                     for t in ts.deserialize(raw.data, raw.msgtype).tracklets}
    finally:
        reader.close()
    assert RECORDED_ID not in local_ids, local_ids

    scored = run_cli("eval", out, "--gt", bag, "--json", tmp_path / "scores.json")
    assert scored.returncode == 0, scored.stderr
    numbers = json.loads((tmp_path / "scores.json").read_text())
    assert numbers["global"]["overall"]["recall"] > 0.5, numbers["global"]["overall"]


def test_replay_refuses_bad_input_before_starting_a_graph(short_bag: Path, tmp_path: Path) -> None:
    gone = run_cli("replay", tmp_path / "nothing", "--out", tmp_path / "run")
    assert gone.returncode == 2 and "does not exist" in gone.stderr and "graph up" not in gone.stderr, gone.stderr
    (tmp_path / "taken").mkdir()
    taken = run_cli("replay", short_bag, "--out", tmp_path / "taken")
    assert taken.returncode == 2 and "exists already" in taken.stderr and "graph up" not in taken.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("surround_reid_launch: [")
    params = run_cli("replay", short_bag, "--out", tmp_path / "run", "--params", bad)
    assert params.returncode == 2 and "not valid YAML" in params.stderr and "graph up" not in params.stderr


def _played_twice(bag: Path, out: Path) -> Path:
    """``bag`` and then ``bag`` again, as ``play --loop`` sends it: the second pass's header stamps
    are the first's, its log times after them."""
    reader = open_reader(bag)
    try:
        lap = reader.end_time - reader.start_time + 33_333_333
        with BagWriter(out) as writer:
            for conn in reader.connections:
                writer.add_topic(conn.topic, conn.msgtype)
            for offset in (0, lap):
                for raw in iter_raw(reader):
                    writer.write_raw(raw.topic, raw.timestamp_ns + offset, raw.data)
    finally:
        reader.close()
    return out


def test_a_bag_that_starts_over_is_tracked_again_with_new_ids(short_bag: Path, tmp_path: Path) -> None:
    # the bag is 0.5 s long: a rewind from its end to its start is 0.47 s, over the 0.3 s set here
    params = tmp_path / "graph.yaml"
    graph = TRACKERS_AND_FUSION.replace("threads: 1}", "threads: 1, rewind_reset_s: 0.3}")
    graph = graph.replace("nodes: [", "nodes: [sensor_monitor, ").replace(
        "    fusion: {type: fusion}\n", "    fusion: {type: fusion}\n    sensor_monitor: {type: sensor_monitor}\n")
    params.write_text(graph + "/surround_reid/sensor_monitor: {ros__parameters: {rewind_reset_s: 0.3}}\n")
    bag = _played_twice(short_bag, tmp_path / "twice")
    out = tmp_path / "run"
    replay = run_cli("replay", bag, "--out", out, "--params", params, "--quiet", timeout=300)
    assert replay.returncode == 0, replay.stderr[-3000:]
    assert "90 images answered, 0 unanswered" in replay.stderr, replay.stderr
    assert "tracking starts over, local ids go on from" in replay.stderr, replay.stderr
    assert "fusion starts over, global ids go on from" in replay.stderr, replay.stderr

    laps: dict[str, list[tuple]] = {}  # topic (and camera) -> each frame's (stamp, ids, boxes), as recorded
    restarts: dict[str, int] = {}
    markers = 0
    tf_static: list[int] = []
    reader = open_reader(out)
    try:
        for raw in iter_raw(reader):
            msg = ts.deserialize(raw.data, raw.msgtype)
            if raw.topic == "/diagnostics":
                for st in msg.status:
                    values = {kv.key: kv.value for kv in st.values}
                    if "restarts" in values and st.name.startswith("/surround_reid/"):
                        restarts[st.name] = int(values["restarts"])
                continue
            if raw.topic == MARKERS_TOPIC:  # the global ids drawn: recorded beside them
                markers += 1
                continue
            if raw.topic == "/tf_static":  # the rig's camera poses, once
                tf_static.append(len(msg.transforms))
                continue
            key = f"{raw.topic}:{msg.camera}"
            items = msg.tracks if raw.topic == GLOBAL_IDS_TOPIC else msg.tracklets
            ids = [t.global_id if raw.topic == GLOBAL_IDS_TOPIC else t.local_id for t in items]
            boxes = [(t.box.x_min, t.box.y_min, t.box.x_max, t.box.y_max) for t in items]
            laps.setdefault(key, []).append((stamp_ns(msg.header), ids, boxes))
    finally:
        reader.close()
    # three trackers, the fusion node and the sensor monitor's three cameras, once each
    assert len(restarts) == 7 and set(restarts.values()) == {1}, restarts
    assert markers == sum(len(v) for k, v in laps.items() if k.startswith(GLOBAL_IDS_TOPIC))  # one per frame
    assert tf_static == [3], tf_static  # the monitor's camera poses, recorded though sent before the recorder came
    assert len(laps) == 6
    for key, frames in laps.items():
        assert len(frames) == 30, (key, len(frames))
        first, second = frames[:15], frames[15:]
        assert [f[0] for f in first] == [f[0] for f in second]  # the same stamps again
        # started over: the second pass gives what the first gave, frame by frame, under new ids
        assert [f[2] for f in first] == [f[2] for f in second], key
        old = {i for f in first for i in f[1]} - {0}  # global id 0: a tentative track, no id yet
        new = {i for f in second for i in f[1]} - {0}
        assert new and not old & new and min(new) > max(old, default=0), (key, old, new)
        rename = {}
        for a, b in zip(first, second, strict=True):
            for i, j in zip(a[1], b[1], strict=True):
                assert rename.setdefault(i, j) == j, key
    # scored, each frame counts once, from the first pass, and eval says so
    scored = run_cli("eval", out, "--gt", bag, "--json", tmp_path / "scores.json")
    assert scored.returncode == 0, scored.stderr
    assert "the recording holds 2 passes of the played bag" in scored.stderr, scored.stderr
    assert all(f"45 {kind}" in scored.stderr for kind in ("tracklets", "global ids", "ground truth")), scored.stderr
    numbers = json.loads((tmp_path / "scores.json").read_text())
    assert numbers["global"]["overall"]["recall"] > 0.5 and numbers["global"]["overall"]["fp"] < 45, numbers
