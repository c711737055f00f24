"""The camera_tracker node over DDS: a simulated bag in, tracklets out with the image's stamps;
bad detections and images (an empty one, garbage bytes) counted, never fatal."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import run_cli
from surround_reid_ros.core.tracking.weights import SHIPPED
from surround_reid_ros.ros.bags import typestore as ts
from surround_reid_ros.ros.bags.bag import BagWriter, iter_raw, open_reader
from surround_reid_ros.ros.topics import detections_topic, image_topic, tracklets_topic

BAD_IMAGES = (25, 27)  # the 26th and 28th of the 30 images

GRAPH = """
surround_reid_launch:
  ros__parameters:
    namespace: /surround_reid
    nodes: [tracker_front]
    tracker_front:
      type: camera_tracker
/surround_reid/tracker_front:
  ros__parameters:
    camera: front
    weights: "{weights}"
    threads: 1
"""


@pytest.fixture(scope="module")
def front_bag(tmp_path_factory) -> Path:
    """1 s of the crossing scenario, front camera only, one detection made NaN, and near the end
    one image emptied (zero bytes, which OpenCV refuses with an exception) and one garbled."""
    from surround_reid_ros.lab.simulation.sequence import simulate_sequence

    root = tmp_path_factory.mktemp("tracker_node")
    full = root / "full"
    simulate_sequence(full, "crossing", seed=1, duration=1.0, progress=False)
    out = root / "front"
    reader = open_reader(full)
    topics = [image_topic("front"), detections_topic("front")]
    images = 0
    with BagWriter(out) as bag:
        for t in topics:
            bag.add_topic(t, next(c.msgtype for c in reader.connections if c.topic == t))
        for k, raw in enumerate(iter_raw(reader, topics)):
            data = raw.data
            if raw.topic.endswith("detections") and k == 21:
                msg = ts.deserialize(data, raw.msgtype)
                if msg.detections:
                    msg.detections[0].box.x_min = math.nan
                    data = ts.serialize(msg, raw.msgtype)
            if raw.topic.endswith("compressed"):
                if images in BAD_IMAGES:
                    msg = ts.deserialize(data, raw.msgtype)
                    msg.data = (np.zeros(0, np.uint8) if images == BAD_IMAGES[0]
                                else np.frombuffer(b"\xff\xd8 no jpeg", np.uint8))
                    data = ts.serialize(msg, raw.msgtype)
                images += 1
            bag.write_raw(raw.topic, raw.timestamp_ns, data)
    reader.close()
    return out


def weights_file() -> Path:
    if not SHIPPED.exists():
        pytest.fail(f"the package must ship tracker weights at {SHIPPED}")
    return SHIPPED


def test_tracker_node_publishes_tracklets_per_frame(front_bag: Path, tmp_path: Path, background) -> None:
    params = tmp_path / "graph.yaml"
    params.write_text(GRAPH.format(weights=weights_file()))
    launch = background("launch", "launch", "--params", params)
    rec = background("record", "record", tmp_path / "out", "--topics", tracklets_topic("front"), "/diagnostics",
                     "--quiet")
    launch.wait_for("graph up", timeout=60)
    rec.wait_for(f"recording {tracklets_topic('front')}", timeout=60)  # the recorder is ready before replay
    # in lockstep with the node's tracklets: every frame is tracked, whatever the test machine's speed
    # (the two bad images get no tracklets: each is waited for 3 s, then the play goes on)
    play = run_cli("play", front_bag, "--wait-for-subscribers", "60", "--quiet",
                   "--lockstep", tracklets_topic("front"), "--lockstep-timeout", "3", timeout=120)
    assert play.returncode == 0, play.stderr
    assert " answered, 2 unanswered" in play.stderr, play.stderr
    time.sleep(1.5)  # the node's next /diagnostics
    assert launch.stop() == 0, launch.output()
    assert rec.stop() == 0
    image_stamps = []
    reader = open_reader(front_bag)
    for raw in iter_raw(reader, [image_topic("front")]):
        image_stamps.append(raw.timestamp_ns)
    reader.close()
    reader = open_reader(tmp_path / "out")
    stamps, ids, wheels = [], set(), []
    status = {}
    for raw in iter_raw(reader):
        msg = ts.deserialize(raw.data, raw.msgtype)
        if raw.topic == "/diagnostics":
            for st in msg.status:
                if st.name.endswith("tracker front"):
                    status = {kv.key: kv.value for kv in st.values}
            continue
        stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        assert msg.camera == "front" and msg.header.frame_id == "front_camera_optical_frame"
        ids |= {t.local_id for t in msg.tracklets}
        wheels += [(w.u, w.v, w.visibility) for t in msg.tracklets for w in (t.front_wheel, t.rear_wheel)]
    reader.close()
    assert set(stamps) <= set(image_stamps)  # every tracklet array carries its image's stamp
    assert len(stamps) == len(image_stamps) - 2  # none dropped but the two bad images
    assert int(status["bad_images"]) == 2
    assert stamps == sorted(stamps) and ids
    assert int(status["skipped_detections"]) >= 1  # the NaN box was counted and skipped
    assert int(status["frames_tracked"]) == len(stamps)
    seen = [(u, v) for u, v, vis in wheels if vis in (2, 3)]  # the trackers' (filtered) wheel points come through
    assert seen and all(math.isfinite(u) and math.isfinite(v) and -50 < u < 1330 and -50 < v < 770 for u, v in seen)


def test_tracking_step_parameters_reach_the_siamrpn_tracker() -> None:
    import rclpy
    from rclpy.parameter import Parameter

    from surround_reid_ros.core.errors import ParameterError
    from surround_reid_ros.ros.nodes.camera_tracker import CameraTrackerNode

    rclpy.init()
    try:
        node = CameraTrackerNode(parameter_overrides=[Parameter("penalty_k", value=0.15),
                                                      Parameter("scale_lr", value=0.5),
                                                      Parameter("threads", value=1)])
        step = node.tracker.single.params
        assert (step.penalty_k, step.lr, step.window_influence, step.context_amount) == (0.15, 0.5, 0.42, 0.5)
        node.destroy_node()
        with pytest.raises(ParameterError, match="window_influence"):
            CameraTrackerNode(parameter_overrides=[Parameter("window_influence", value=1.5)])
    finally:
        rclpy.shutdown()


def test_params_file_sets_the_tracking_step_the_offline_tables_use() -> None:
    """The shipped graph.yaml and TrackerParams (which ablate and eval-tracker default to) agree."""
    from surround_reid_ros.core.paths import default_params_file
    from surround_reid_ros.core.tracking.siamrpn_params import TrackerParams
    from surround_reid_ros.pipeline.graph_file import load_params_yaml

    data = load_params_yaml(default_params_file())
    default = TrackerParams()
    for cam in ("front", "left", "right"):
        section = data.node_parameters(f"/surround_reid/tracker_{cam}")
        assert (section["context_amount"], section["penalty_k"], section["window_influence"], section["scale_lr"]) == (
            default.context_amount, default.penalty_k, default.window_influence, default.lr)
