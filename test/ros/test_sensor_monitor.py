"""The node base and sensor_monitor over real DDS: bad input is counted, a silent camera is
reported, stamps going backwards are seen, and use_sim_time follows the replayed /clock."""

from __future__ import annotations

import math
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from rclpy.parameter import Parameter

from conftest import run_cli
from surround_reid_ros.core.errors import ParameterError
from surround_reid_ros.ros.bags import typestore as ts
from surround_reid_ros.ros.bags.bag import BagWriter, iter_raw, open_reader, summarize
from surround_reid_ros.ros.topics import CAMERAS, camera_info_topic, detections_topic, image_topic

GRAPH = """
surround_reid_launch:
  ros__parameters:
    namespace: /surround_reid
    nodes: [sensor_monitor]
    sensor_monitor:
      type: sensor_monitor
/surround_reid/sensor_monitor:
  ros__parameters:
    stall_timeout: 0.5
    diagnostics_period: 0.25
    calibration_tolerance_px: 0.0  # the pattern bag's flat cameras are not the rig's fisheyes
"""
SENSOR_TOPICS = [t for cam in CAMERAS for t in (image_topic(cam), detections_topic(cam), camera_info_topic(cam))]


def faulty_bag(source: Path, out: Path) -> None:
    """The pattern bag with faults: left goes silent after 0.5 s, right has a NaN box
    at frame 10, two images swapped (stamps go backwards once) at frames 20/21, an image
    of 160x120 (camera_info says 320x240) at frame 30 and no image at frames 40-45."""
    reader = open_reader(source)
    start = reader.start_time
    raws = list(iter_raw(reader, SENSOR_TOPICS))
    reader.close()
    right_images = [r for r in raws if r.topic == image_topic("right")]
    swap = {right_images[20].timestamp_ns: right_images[21].data, right_images[21].timestamp_ns: right_images[20].data}
    right_dets = [r for r in raws if r.topic == detections_topic("right")]
    no_image = {r.timestamp_ns for r in right_images[40:46]}
    small = right_images[30].timestamp_ns
    with BagWriter(out) as bag:
        for topic in SENSOR_TOPICS:
            bag.add_topic(topic, next(r.msgtype for r in raws if r.topic == topic))
        for raw in raws:
            data = raw.data
            if raw.topic.startswith("/cameras/left/") and raw.timestamp_ns - start > 500_000_000:
                continue
            if raw.topic == image_topic("right") and raw.timestamp_ns in no_image:
                continue
            if raw.topic == image_topic("right") and raw.timestamp_ns in swap:
                data = swap[raw.timestamp_ns]
            if raw.topic == image_topic("right") and raw.timestamp_ns == small:
                msg = ts.deserialize(data, raw.msgtype)
                msg.data = np.frombuffer(cv2.imencode(".jpg", np.zeros((120, 160, 3), np.uint8))[1].tobytes(), np.uint8)
                data = ts.serialize(msg, raw.msgtype)
            if raw.topic == detections_topic("right") and raw.timestamp_ns == right_dets[10].timestamp_ns:
                msg = ts.deserialize(data, raw.msgtype)
                msg.detections[0].box.x_min = math.nan
                data = ts.serialize(msg, raw.msgtype)
            bag.write_raw(raw.topic, raw.timestamp_ns, data)


def test_monitor_reports_faults_and_follows_sim_time(pattern_bag: Path, tmp_path: Path, background) -> None:
    bag = tmp_path / "faulty"
    faulty_bag(pattern_bag, bag)
    params = tmp_path / "graph.yaml"
    params.write_text(GRAPH)
    launch = background("launch", "launch", "--params", params, "--use-sim-time")
    rec = background("record", "record", tmp_path / "diag", "--topics", "/diagnostics", "--quiet")
    launch.wait_for("graph up")
    rec.wait_for("recording /diagnostics")
    play = run_cli("play", bag, "--clock", "--rate", "0.5", "--wait-for-subscribers", "30", "--quiet")
    assert play.returncode == 0, play.stderr
    time.sleep(1.5)
    assert launch.stop() == 0, launch.output()  # bad input never ends the node
    assert rec.stop() == 0

    reader = open_reader(tmp_path / "diag")
    last: dict[str, tuple[int, dict[str, str], str]] = {}
    stamps = []
    for raw in iter_raw(reader):
        msg = ts.deserialize(raw.data, raw.msgtype)
        stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        for status in msg.status:
            last[status.name] = (int(status.level), {kv.key: kv.value for kv in status.values}, status.message)
    reader.close()
    prefix = "/surround_reid/sensor_monitor: "

    level, values, message = last[prefix + f"input {image_topic('left')}"]
    assert level == 1 and "silent for" in message  # WARN
    level, values, _ = last[prefix + f"input {detections_topic('right')}"]
    assert values["dropped"] == "1" and values["dropped[non-finite box]"] == "1"
    assert 55 <= int(values["processed"]) <= 59  # 59 good ones (a busy machine may overwrite a few)
    level, values, _ = last[prefix + f"input {image_topic('right')}"]
    # seen from the stamps (no event tells of messages never sent); the swapped pair is not a gap
    assert 6 <= int(values["missing"]) <= 10  # a busy machine may overwrite a few more
    level, values, message = last[prefix + "camera right"]
    assert level == 1 and values["stamps_backwards"] == "1" and "went backwards" in message
    # one small image among good ones: counted, and no longer a WARN once the images are right again
    assert values["image_size_mismatch"] == "1" and "not camera_info's" not in message
    level, values, message = last[prefix + "camera front"]
    # the front camera has no fault; sensor-data QoS (depth 5) lets a busy machine overwrite a
    # sample, and a lone lost image or detection is then rightly reported as unmatched
    assert 55 <= int(values["synced_frames"]) <= 60
    assert values["stamps_backwards"] == "0" and values["late"] == "0"
    if values["unmatched"] == "0":
        assert level == 0 and message == "in sync"
    else:
        assert level == 1 and "unmatched" in message
    assert values["image_size"] == "320x240"
    level, values, message = last[prefix + "process"]  # the node's process, for a graph's memory
    assert level == 0 and message.startswith(f"pid {values['pid']}, ")
    assert 0 < float(values["rss_mib"]) <= float(values["peak_rss_mib"]) and float(values["cpu_s"]) > 0
    # use_sim_time: diagnostics are stamped with the bag's time (2023), not the wall clock
    summary = summarize(bag)
    replayed = [s for s in stamps if summary.start_ns <= s <= summary.end_ns]
    assert replayed, stamps
    assert all(s == 0 or summary.start_ns <= s <= summary.end_ns for s in stamps)


def test_wrong_parameter_type_is_a_parameter_error() -> None:
    import rclpy

    from surround_reid_ros.ros.nodes.sensor_monitor import SensorMonitor

    rclpy.init()
    try:
        with pytest.raises(ParameterError, match="'sync_queue_size' must be of type integer"):
            SensorMonitor(parameter_overrides=[Parameter("sync_queue_size", value="thirty")])
        with pytest.raises(ParameterError, match="sync_queue_size"):
            SensorMonitor(parameter_overrides=[Parameter("sync_queue_size", value=0)])  # below min 1
        node = SensorMonitor(parameter_overrides=[Parameter("cameras", value=["front"])])
        assert node.params["cameras"] == ["front"]
        assert node.describe_parameter("stall_timeout").description.startswith("seconds without")
        node.destroy_node()
    finally:
        rclpy.shutdown()


def test_a_camera_info_that_disagrees_with_the_rig_is_a_warning() -> None:
    """The fusion lifts wheel points with the rig file's calibration: a camera_info from the
    camera that puts rays elsewhere (a focal length 2 % off, another image size, a pinhole
    model) is said, with how many pixels; the rig's own calibration as camera_info is not."""
    from rclpy.parameter import Parameter

    from surround_reid_ros.core.geometry.rig import load_rig
    from surround_reid_ros.ros.nodes.sensor_monitor import SensorMonitor
    from surround_reid_ros.ros.runtime.session import ros_context

    rig = load_rig((1280, 720))
    with ros_context():
        monitor = SensorMonitor("sensor_monitor", namespace="/surround_reid",
                                parameter_overrides=[Parameter("cameras", value=["front", "left", "right"])])
        try:
            for cam in ("front", "left", "right"):
                monitor._on_camera_info(cam)(rig[cam].to_camera_info(f"{cam}_optical"))
            off = rig["left"].to_camera_info("left_optical")
            off.k[0] *= 1.02
            off.k[4] *= 1.02
            monitor._on_camera_info("left")(off)
            half = rig["front"].with_intrinsics(rig["front"].intrinsics.scaled(640, 360))
            monitor._on_camera_info("front")(half.to_camera_info("front_optical"))  # a resized stream's, right
            resized = next(st for st in monitor.extra_statuses() if st.hardware_id == "front")
            small = rig["right"].to_camera_info("right_optical")
            small.width, small.height = 640, 480
            monitor._on_camera_info("right")(small)
            statuses = {st.hardware_id: st for st in monitor.extra_statuses()}
            broken = rig["front"].to_camera_info("front_optical")
            broken.k[0] = math.nan
            monitor._on_camera_info("front")(broken)
            nan_front = next(st for st in monitor.extra_statuses() if st.hardware_id == "front")
            compared = []
            monitor._compare_calibration = lambda *a: compared.append(a)  # count the comparisons, not their result
            for _ in range(5):  # a NaN never equals itself: before, each message was compared and logged again
                monitor._on_camera_info("front")(broken)
        finally:
            monitor.destroy_node()
    front, left, right = (statuses[c] for c in ("front", "left", "right"))
    values = {kv.key: kv.value for kv in front.values}
    assert float(values["calibration_px"]) < 0.5 and "camera_info" not in front.message, front.message
    assert int(left.level[0] if isinstance(left.level, bytes) else left.level) == 1
    assert "camera_info puts rays up to 14.9 px from where the rig's calibration does" in left.message, left.message
    assert "camera_info is for 640x480 images, the rig's calibration for 1280x720 (and not resized from it)" in (
        right.message), right.message
    values = {kv.key: kv.value for kv in resized.values}
    assert float(values["calibration_px"]) < 0.5 and "camera_info" not in resized.message, resized.message
    assert "camera_info's k or d hold a NaN, an inf or a focal length that is not positive" in nan_front.message
    assert compared == []


def test_the_rigs_camera_poses_are_on_tf_static_for_a_late_subscriber() -> None:
    """Images and tracklets are stamped in the cameras' optical frames and the markers in base_link:
    the monitor publishes the rig's extrinsics on /tf_static (transient local), so a subscriber
    that comes after it (RViz, a recorder) still gets them, and they move a camera-frame point
    where the rig's own camera_to_vehicle does."""
    import rclpy
    from tf2_msgs.msg import TFMessage

    from surround_reid_ros.core.geometry.fisheye import quaternion_xyzw_to_matrix
    from surround_reid_ros.core.geometry.rig import load_rig
    from surround_reid_ros.ros.nodes.sensor_monitor import SensorMonitor
    from surround_reid_ros.ros.runtime.session import ros_context
    from surround_reid_ros.ros.tf import tf_static_qos

    rig = load_rig((1280, 720))
    got: list = []
    with ros_context():
        monitor = SensorMonitor("sensor_monitor", namespace="/tf_test")
        time.sleep(0.5)  # published before anyone listens: only transient local delivers it now
        listener = rclpy.create_node("tf_listener")
        listener.create_subscription(TFMessage, "/tf_static", got.append, tf_static_qos())
        executor = rclpy.executors.SingleThreadedExecutor()
        executor.add_node(listener)
        try:
            deadline = time.monotonic() + 10
            while not got and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.1)
        finally:
            executor.shutdown()
            listener.destroy_node()
            monitor.destroy_node()
    assert len(got) == 1, got
    transforms = {t.child_frame_id: t for t in got[0].transforms}
    assert sorted(transforms) == ["front_camera_optical_frame", "left_camera_optical_frame",
                                  "right_camera_optical_frame"]
    point = np.array([0.3, -0.2, 4.0])  # a point 4 m along a camera's optical axis
    for cam in rig.names:
        t = transforms[f"{cam}_camera_optical_frame"]
        assert t.header.frame_id == "base_link"
        q, p = t.transform.rotation, t.transform.translation
        moved = quaternion_xyzw_to_matrix([q.x, q.y, q.z, q.w]) @ point + [p.x, p.y, p.z]
        assert np.allclose(moved, rig[cam].camera_to_vehicle(point), atol=1e-9), cam
    assert transforms["front_camera_optical_frame"].transform.translation.x > 3  # the front camera is ahead


def test_tf_static_can_be_switched_off() -> None:
    from rclpy.parameter import Parameter

    from surround_reid_ros.ros.nodes.sensor_monitor import SensorMonitor
    from surround_reid_ros.ros.runtime.session import ros_context

    with ros_context():
        monitor = SensorMonitor("sensor_monitor", namespace="/tf_test",
                                parameter_overrides=[Parameter("publish_tf_static", value=False)])
        try:
            assert monitor.tf_static is None
            assert monitor.count_publishers("/tf_static") == 0
        finally:
            monitor.destroy_node()
