"""The fusion node over DDS: tracklets made from the ground truth and the images in, global ids
out with the source stamps; the same vehicle in two cameras gets one id; a camera that goes
silent is reported and the others go on; a late frame is counted, never fatal."""

from __future__ import annotations

import time
from collections import defaultdict
from pathlib import Path

import pytest

from conftest import run_cli
from surround_reid_ros.core.reid.weights import SHIPPED
from surround_reid_ros.pipeline.stamps import stamp_ns
from surround_reid_ros.ros.bags import messages as msgs
from surround_reid_ros.ros.bags import typestore as ts
from surround_reid_ros.ros.bags.bag import BagWriter, iter_raw, open_reader
from surround_reid_ros.ros.topics import CAMERAS, GLOBAL_IDS_TOPIC, ground_truth_topic, image_topic, tracklets_topic

TRACKLETS = "surround_reid_msgs/msg/TrackletArray"
SILENT_AFTER_NS = 600_000_000  # the right camera's tracklets stop after 0.6 s of the bag

GRAPH = """
surround_reid_launch:
  ros__parameters:
    namespace: /surround_reid
    nodes: [fusion]
    fusion:
      type: fusion
/surround_reid/fusion:
  ros__parameters:
    weights: "{weights}"
    threads: 1
    stall_timeout: 1.0
    # ground-truth wheel points: the rendering's noise only, not the trackers' (0.1 of the box
    # height), and the threshold that suits exact points
    pixel_sigma_rel: 0.03
    threshold: 0.4
"""


@pytest.fixture(scope="module")
def tracklet_bag(tmp_path_factory) -> Path:
    """2 s of the crossing scenario: images and tracklets made from the ground truth (local id =
    object id + 100 x camera index); the right camera's tracklets stop early; one late left frame."""
    from surround_reid_ros.lab.simulation.sequence import simulate_sequence

    root = tmp_path_factory.mktemp("fusion_node")
    full = root / "full"
    simulate_sequence(full, "crossing", seed=1, duration=2.0, progress=False)
    out = root / "tracklets"
    reader = open_reader(full)
    start = reader.start_time
    with BagWriter(out) as bag:
        for cam in CAMERAS:
            bag.add_topic(image_topic(cam), "sensor_msgs/msg/CompressedImage")
            bag.add_topic(tracklets_topic(cam), TRACKLETS)
            bag.add_topic(ground_truth_topic(cam), "surround_reid_msgs/msg/GroundTruthArray")
        first_left = None
        last = 0
        for raw in iter_raw(reader, [t for c in CAMERAS for t in (image_topic(c), ground_truth_topic(c))]):
            bag.write_raw(raw.topic, raw.timestamp_ns, raw.data)
            last = raw.timestamp_ns
            if not raw.topic.startswith("/ground_truth/"):
                continue
            gt = ts.deserialize(raw.data, raw.msgtype)
            if gt.camera == "right" and raw.timestamp_ns - start > SILENT_AFTER_NS:
                continue
            offset = 100 * (CAMERAS.index(gt.camera) + 1)
            items = [msgs.tracklet(o.object_id + offset, (o.box.x_min, o.box.y_min, o.box.x_max, o.box.y_max), 1,
                                   o.front_wheel, o.rear_wheel) for o in gt.objects if o.visible_fraction >= 0.3]
            data = ts.serialize(msgs.tracklet_array(gt.header, gt.camera, items), TRACKLETS)
            bag.write_raw(tracklets_topic(gt.camera), raw.timestamp_ns, data)
            if gt.camera == "left" and first_left is None:
                first_left = data
        bag.write_raw(tracklets_topic("left"), last + 1, first_left)  # replayed last, stamped first: late
    reader.close()
    return out


def test_fusion_node_publishes_consistent_global_ids(tracklet_bag: Path, tmp_path: Path, background) -> None:
    if not SHIPPED.exists():
        pytest.fail(f"the package must ship re-ID weights at {SHIPPED}")
    params = tmp_path / "graph.yaml"
    params.write_text(GRAPH.format(weights=SHIPPED))
    launch = background("launch", "launch", "--params", params)
    rec = background("record", "record", tmp_path / "out", "--topics", GLOBAL_IDS_TOPIC, "/diagnostics", "--quiet")
    launch.wait_for("graph up", timeout=60)
    rec.wait_for(f"recording {GLOBAL_IDS_TOPIC}", timeout=60)
    # in lockstep: each tracklet array is answered by its global ids before the next bag time, but
    # the late one, which the node drops (given up on after the timeout)
    play = run_cli("play", tracklet_bag, "--wait-for-subscribers", "60", "--quiet",
                   "--topics", *[t for c in CAMERAS for t in (image_topic(c), tracklets_topic(c))],
                   "--lockstep", GLOBAL_IDS_TOPIC, "--lockstep-on", *[tracklets_topic(c) for c in CAMERAS],
                   "--lockstep-timeout", "2", timeout=120)
    assert play.returncode == 0, play.stderr
    assert " answered, 1 unanswered" in play.stderr, play.stderr
    time.sleep(3.0)  # the late frame goes back 2 s: a rewind until nothing follows it for stall_timeout (2 s)
    assert launch.stop() == 0, launch.output()
    assert rec.stop() == 0

    sent: dict[str, set[int]] = defaultdict(set)
    truth: dict[tuple[str, int], dict[int, int]] = {}  # (camera, stamp) -> local id -> object id
    reader = open_reader(tracklet_bag)
    for raw in iter_raw(reader, [tracklets_topic(c) for c in CAMERAS]):
        msg = ts.deserialize(raw.data, raw.msgtype)
        stamp = stamp_ns(msg.header)
        sent[msg.camera].add(stamp)
        truth[(msg.camera, stamp)] = {t.local_id: t.local_id % 100 for t in msg.tracklets}
    reader.close()

    got: dict[str, list[int]] = defaultdict(list)
    ids: dict[tuple[int, int], dict[str, int]] = defaultdict(dict)  # (stamp, object) -> camera -> global id
    fusion_status: dict[str, str] = {}
    level = None
    reader = open_reader(tmp_path / "out")
    for raw in iter_raw(reader):
        msg = ts.deserialize(raw.data, raw.msgtype)
        if raw.topic == "/diagnostics":
            for st in msg.status:
                if st.name.endswith(": fusion"):
                    fusion_status = {kv.key: kv.value for kv in st.values} | {"_message": st.message}
                    level = int(st.level[0]) if hasattr(st.level, "__len__") else int(st.level)
            continue
        stamp = stamp_ns(msg.header)
        got[msg.camera].append(stamp)
        assert msg.header.frame_id == f"{msg.camera}_camera_optical_frame" and msg.ground_frame_id == "base_link"
        for t in msg.tracks:
            assert t.global_id > 0 and t.camera == msg.camera
            ids[(stamp, truth[(msg.camera, stamp)][t.local_id])][msg.camera] = t.global_id
    reader.close()

    for cam in CAMERAS:  # one GlobalTrackArray per frame, with the source stamp, in order
        assert set(got[cam]) == sent[cam], (cam, len(got[cam]), len(sent[cam]), fusion_status)
        assert got[cam] == sorted(got[cam])
    shared = [set(v.values()) for v in ids.values() if len(v) >= 2]
    assert len(shared) >= 20  # the scenario has vehicles in two cameras at once
    agree = sum(len(v) == 1 for v in shared) / len(shared)
    assert agree >= 0.9, agree  # a vehicle in two cameras at one stamp carries one global id
    assert int(fusion_status["late_frames_dropped"]) == 1
    assert level == 1 and "right (silent for" in fusion_status["_message"]  # WARN: the silent camera, how long
