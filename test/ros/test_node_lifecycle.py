"""Nodes stopping and starting again, over real DDS in this process.

Stopping the graph loses nothing the nodes had received (runtime.launcher.drain): a camera
tracker's frame that waits to be tracked is tracked and published, the fusion gets those last
tracklets and fuses them, and a frame the fusion still queued for the other cameras is fused
too, and so are the frames of a new pass that one camera had begun (a bag played again) when
the others stopped; each one's global ids reach a subscriber. A camera tracker that is restarted while the
fusion runs counts its local ids from 1 again: the fusion sees the ids come back on younger
tracks and gives the new vehicles new global ids, not the old vehicles'. A fusion node told to
take its first global id from the clock starts above an earlier run's ids."""

from __future__ import annotations

import math
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest

from surround_reid_ros.core.tracking.weights import SHIPPED

S = 1_000_000_000


def _header(stamp_ns: int, frame_id: str):
    from std_msgs.msg import Header

    h = Header(frame_id=frame_id)
    h.stamp.sec, h.stamp.nanosec = divmod(stamp_ns, S)
    return h


def _tracklets(camera: str, stamp_ns: int):
    from surround_reid_msgs.msg import TrackletArray

    return TrackletArray(header=_header(stamp_ns, f"{camera}_optical"), camera=camera)


def _left_frame(stamp_ns: int, box: tuple[int, int, int, int] = (500, 300, 700, 420)):
    """A grey 1280x720 image with one dark car-sized block at ``box``, and its detection."""
    from sensor_msgs.msg import CompressedImage

    from surround_reid_msgs.msg import Detection, DetectionArray

    image = np.full((720, 1280, 3), 128, np.uint8)
    cv2.rectangle(image, box[:2], box[2:], (40, 40, 160), -1)
    jpeg = cv2.imencode(".jpg", image)[1].tobytes()
    img = CompressedImage(header=_header(stamp_ns, "left_optical"), format="jpeg", data=jpeg)
    det = Detection(score=0.9)
    det.box.x_min, det.box.y_min, det.box.x_max, det.box.y_max = (float(v) for v in box)
    return img, DetectionArray(header=_header(stamp_ns, "left_optical"), camera="left", detections=[det])


def _wait(executor, done, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not done():
        assert time.monotonic() < deadline, what
        executor.spin_once(timeout_sec=0.05)


def test_stopping_works_off_the_frames_the_nodes_hold(capsys: pytest.CaptureFixture[str]) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from surround_reid_msgs.msg import GlobalTrackArray, TrackletArray
    from surround_reid_ros.pipeline.stamps import stamp_ns
    from surround_reid_ros.ros.nodes.camera_tracker import CameraTrackerNode
    from surround_reid_ros.ros.nodes.fusion import FusionNode
    from surround_reid_ros.ros.qos import reliable_qos
    from surround_reid_ros.ros.runtime import launcher
    from surround_reid_ros.ros.runtime.session import StopFlag, ros_context
    from surround_reid_ros.ros.topics import GLOBAL_IDS_TOPIC, tracklets_topic

    if not SHIPPED.exists():
        pytest.fail(f"the package must ship tracker weights at {SHIPPED}")
    with ros_context():
        tracker = CameraTrackerNode("tracker_left", namespace="/surround_reid", parameter_overrides=[
            Parameter("camera", value="left"), Parameter("threads", value=1)])
        # a reorder wait far longer than the drain: only the drain can fuse what waits for the left camera
        fusion = FusionNode("fusion", namespace="/surround_reid", parameter_overrides=[
            Parameter("use_appearance", value=False), Parameter("reorder_timeout_s", value=10.0)])
        listener = rclpy.create_node("listener")
        got: list[tuple[str, int]] = []
        left_tracklets: list[int] = []
        listener.create_subscription(GlobalTrackArray, GLOBAL_IDS_TOPIC,
                                     lambda m: got.append((m.camera, stamp_ns(m.header) // S)), reliable_qos())
        listener.create_subscription(TrackletArray, tracklets_topic("left"),
                                     lambda m: left_tracklets.append(stamp_ns(m.header) // S), reliable_qos())
        nodes = [tracker, fusion, listener]
        try:
            setup = SingleThreadedExecutor()
            for node in nodes:
                setup.add_node(node)
            fusion_reads_left = fusion._input_subscriptions[tracklets_topic("left")]
            _wait(setup, lambda: fusion_reads_left.get_publisher_count() >= 1
                  and fusion.publisher.get_subscription_count() >= 1
                  and tracker.publisher.get_subscription_count() >= 2, 20.0, "discovery")
            # frame 1 of every camera: fused as usual
            for cam in ("left", "front", "right"):
                fusion._on_tracklets(cam, _tracklets(cam, 1 * S))
            _wait(setup, lambda: len(got) == 3, 10.0, f"frame 1 fused: {got}")
            for node in nodes:
                setup.remove_node(node)
            setup.shutdown()

            # what the nodes hold when the stop comes: the tracker a left frame 2 it has not
            # tracked; the fusion front and right frames 2 and a front frame 3, all waiting for left
            for cam in ("front", "right"):
                fusion._on_tracklets(cam, _tracklets(cam, 2 * S))
            fusion._on_tracklets("front", _tracklets("front", 3 * S))
            image, detections = _left_frame(2 * S)
            tracker._take("image", image)
            tracker._take("detections", detections)
            assert tracker.pending is not None and len(fusion.queue) == 3

            stop = StopFlag()
            stop.set()  # the graph is told to stop before it spins again
            assert launcher._spin(nodes, stop) == 0
            said = capsys.readouterr().err

            after = SingleThreadedExecutor()
            after.add_node(listener)
            _wait(after, lambda: len(got) == 7, 5.0, f"global ids of every frame: {got}")
            after.shutdown()
        finally:
            for node in nodes:
                node.destroy_node()
    assert left_tracklets == [2]  # the tracker's waiting frame was tracked and published
    assert tracker.frames_done == 1 and tracker.pending is None
    assert fusion.frames_done == 7 and not fusion.queue
    # left 2 reached the fusion before the rest of stamp 2 was fused: the paper's order holds
    assert ("stopping: published 5 more frame(s) of what the nodes had received (/surround_reid/tracker_left 1, "
            "/surround_reid/fusion 4)") in said, said
    assert got == [("left", 1), ("front", 1), ("right", 1), ("left", 2), ("front", 2), ("right", 2), ("front", 3)]


def test_a_restarted_tracker_does_not_pass_its_old_ids_to_new_vehicles() -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from surround_reid_msgs.msg import GlobalTrackArray
    from surround_reid_ros.pipeline.stamps import stamp_ns
    from surround_reid_ros.ros.nodes.camera_tracker import CameraTrackerNode
    from surround_reid_ros.ros.nodes.fusion import FusionNode
    from surround_reid_ros.ros.qos import reliable_qos
    from surround_reid_ros.ros.runtime.session import ros_context
    from surround_reid_ros.ros.topics import GLOBAL_IDS_TOPIC, tracklets_topic

    if not SHIPPED.exists():
        pytest.fail(f"the package must ship tracker weights at {SHIPPED}")

    def tracker_node() -> CameraTrackerNode:
        return CameraTrackerNode("tracker_left", namespace="/surround_reid", parameter_overrides=[
            Parameter("camera", value="left"), Parameter("threads", value=1)])

    with ros_context():
        fusion = FusionNode("fusion", namespace="/surround_reid", parameter_overrides=[
            Parameter("use_appearance", value=False)])
        listener = rclpy.create_node("listener")
        ids: dict[int, dict[int, int]] = {}  # stamp (s) -> local id -> global id, of the left camera
        listener.create_subscription(
            GlobalTrackArray, GLOBAL_IDS_TOPIC,
            lambda m: ids.__setitem__(stamp_ns(m.header) // S, {t.local_id: t.global_id for t in m.tracks}),
            reliable_qos())
        executor = SingleThreadedExecutor()
        tracker = tracker_node()
        for node in (fusion, listener, tracker):
            executor.add_node(node)
        left_in = fusion._input_subscriptions[tracklets_topic("left")]
        try:
            def run(first: int, frames: int, box: tuple[int, int, int, int]) -> None:
                _wait(executor, lambda: left_in.get_publisher_count() == 1
                      and fusion.publisher.get_subscription_count() >= 1, 20.0, "discovery")
                for k in range(first, first + frames):
                    image, detections = _left_frame(k * S, box)
                    tracker._take("image", image)
                    tracker._take("detections", detections)
                    _wait(executor, lambda k=k: k in ids, 10.0, f"global ids of frame {k}")

            run(1, 6, (500, 300, 700, 420))
            old = ids[6]
            assert list(old) == [1] and old[1] > 0  # one vehicle, local id 1, a global id
            # the tracker node is restarted (a crash and a respawn): another vehicle, elsewhere,
            # becomes its local id 1 again
            executor.remove_node(tracker)
            tracker.destroy_node()
            tracker = tracker_node()
            executor.add_node(tracker)
            run(7, 6, (150, 350, 330, 460))
            executor.shutdown()
        finally:
            for node in (fusion, listener, tracker):
                node.destroy_node()
    new = ids[12]
    assert list(new) == [1] and new[1] > 0 and new[1] != old[1], (old, new)
    assert fusion.engine.stats.tracker_restarts == 1


def test_a_restarted_fusion_node_can_start_its_global_ids_above_its_earlier_runs() -> None:
    from rclpy.parameter import Parameter

    from surround_reid_ros.core.errors import ParameterError
    from surround_reid_ros.core.fusion.interface import TRACKED, TrackletInput
    from surround_reid_ros.ros.nodes.fusion import FusionNode, clock_first_id
    from surround_reid_ros.ros.runtime.session import ros_context

    def fusion(name: str, first: int) -> FusionNode:
        return FusionNode(name, namespace="/surround_reid", parameter_overrides=[
            Parameter("use_appearance", value=False), Parameter("first_global_id", value=first)])

    with ros_context():
        nodes = []
        try:
            for k, first in enumerate((0, 0, 500, 1)):
                nodes.append(fusion(f"fusion_{k}", first))
                time.sleep(0.25)  # a restart, later
            earlier, later, fixed, default = (n.engine.next_id for n in nodes)
            assert abs(earlier - clock_first_id(time.time())) < 100  # the clock's, 10 a second
            assert 1 < earlier < later and (fixed, default) == (500, 1)
            vehicle = TrackletInput(1, np.array([500.0, 300.0, 700.0, 420.0]), TRACKED)
            assert nodes[1].engine.process("left", 0, [vehicle])[0].global_id == later
            with pytest.raises(ParameterError, match="first_global_id"):
                fusion("fusion_bad", -1)
        finally:
            for node in nodes:
                node.destroy_node()


def test_stopping_fuses_a_new_pass_one_camera_had_begun_and_drops_a_stray_stamp() -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from surround_reid_msgs.msg import GlobalTrackArray
    from surround_reid_ros.pipeline.stamps import stamp_ns
    from surround_reid_ros.ros.nodes.fusion import FusionNode
    from surround_reid_ros.ros.qos import reliable_qos
    from surround_reid_ros.ros.runtime.session import ros_context
    from surround_reid_ros.ros.topics import GLOBAL_IDS_TOPIC

    frame = S // 10
    with ros_context():
        fusion = FusionNode("fusion", namespace="/surround_reid",
                            parameter_overrides=[Parameter("use_appearance", value=False)])
        sink = rclpy.create_node("sink")
        got: list[tuple[str, int]] = []
        reader = sink.create_subscription(GlobalTrackArray, GLOBAL_IDS_TOPIC,
                                          lambda m: got.append((m.camera, stamp_ns(m.header))), reliable_qos(100))
        executor = SingleThreadedExecutor()
        for node in (fusion, sink):
            executor.add_node(node)
        try:
            _wait(executor, lambda: fusion.publisher.get_subscription_count() > 0 and reader.get_publisher_count() > 0,
                  20.0, "discovery")
            for k in range(30):  # 3 s of both cameras
                for cam in ("left", "front"):
                    fusion._on_tracklets(cam, _tracklets(cam, 10 * S + k * frame))
            # the bag is played again: the left camera's first two frames come back, then all stops
            fusion._on_tracklets("left", _tracklets("left", 10 * S))
            fusion._on_tracklets("left", _tracklets("left", 10 * S + frame))
            assert len(fusion.held) == 2
            fusion.drain()
            assert fusion.frames_done == 62 and fusion.late == 0 and fusion.held == []
            _wait(executor, lambda: len(got) >= 62, 10.0, "the global ids of the 62 frames")
            assert len(got) == 62 and got[-2:] == [("left", 10 * S), ("left", 10 * S + frame)]
            # a stray stamp, well before the others, is no new pass: dropped as late at stop
            for cam in ("left", "front"):
                fusion._on_tracklets(cam, _tracklets(cam, 10 * S + 2 * frame))
            fusion._on_tracklets("front", _tracklets("front", 0))
            fusion.drain()
            assert fusion.frames_done == 64 and fusion.late == 1 and fusion.held == []
        finally:
            executor.shutdown()
            sink.destroy_node()
            fusion.destroy_node()


def test_a_frame_stamped_far_ahead_or_unset_is_dropped_not_taken_for_a_restart() -> None:
    """One left frame (image and detections) stamped a day ahead of the clock, and one stamped 0:
    before, either made the tracker start over (every later frame looked like a new pass) and
    drop its tracks; now they are counted as bad stamps and the vehicle keeps its local id."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import CompressedImage

    from surround_reid_msgs.msg import DetectionArray, TrackletArray
    from surround_reid_ros.pipeline.stamps import stamp_ns
    from surround_reid_ros.ros.nodes.camera_tracker import CameraTrackerNode
    from surround_reid_ros.ros.qos import reliable_qos
    from surround_reid_ros.ros.runtime.session import ros_context
    from surround_reid_ros.ros.topics import detections_topic, image_topic, tracklets_topic

    if not SHIPPED.exists():
        pytest.fail(f"the package must ship tracker weights at {SHIPPED}")
    base = time.time_ns() - 60 * S  # a minute ago: behind the node's clock, as a live camera's
    frame = S // 10
    with ros_context():
        tracker = CameraTrackerNode("tracker_left", namespace="/surround_reid", parameter_overrides=[
            Parameter("camera", value="left"), Parameter("threads", value=1)])
        source = rclpy.create_node("camera_left")
        images = source.create_publisher(CompressedImage, image_topic("left"), reliable_qos())
        detections = source.create_publisher(DetectionArray, detections_topic("left"), reliable_qos())
        got: list[tuple[int, list[int]]] = []
        source.create_subscription(TrackletArray, tracklets_topic("left"),
                                   lambda m: got.append((stamp_ns(m.header), [t.local_id for t in m.tracklets])),
                                   reliable_qos())
        executor = SingleThreadedExecutor()
        for node in (tracker, source):
            executor.add_node(node)
        try:
            _wait(executor, lambda: images.get_subscription_count() and detections.get_subscription_count()
                  and tracker.publisher.get_subscription_count(), 20.0, "discovery")

            def send(stamp: int, answered: bool) -> None:
                image, dets = _left_frame(stamp)
                images.publish(image)
                detections.publish(dets)
                if answered:
                    _wait(executor, lambda: got and got[-1][0] == stamp, 10.0, f"tracklets of {stamp}")
                else:
                    end = time.monotonic() + 0.5
                    while time.monotonic() < end:
                        executor.spin_once(timeout_sec=0.05)

            for k in range(4):
                send(base + k * frame, True)
            send(base + 86_400 * S, False)  # a day ahead
            send(0, False)  # unset
            for k in range(4, 8):
                send(base + k * frame, True)
            executor.shutdown()
            snapshot = tracker.input_snapshot(image_topic("left"))
        finally:
            tracker.destroy_node()
            source.destroy_node()
    assert [s for s, _ in got] == [base + k * frame for k in range(8)]
    assert {i for _, ids in got for i in ids} == {1}  # one vehicle, one local id throughout
    assert tracker.tracker.stats.restarts == 0 and tracker.sync.restarts == 0
    assert snapshot.dropped_by_reason.get("bad stamp") == 2, snapshot


def test_the_fusion_trusts_the_topic_not_the_camera_field_and_bounds_its_images() -> None:
    """Tracklets on the left topic that say camera front (a foreign publisher) are dropped: taken
    for the front camera, they reset its id map. Images packed a microsecond apart (a faulty
    source) are kept by count too, not only by the stamps' span."""
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import CompressedImage

    from surround_reid_ros.ros.nodes.base import BadMessage
    from surround_reid_ros.ros.nodes.fusion import FusionNode
    from surround_reid_ros.ros.runtime.session import ros_context

    with ros_context():
        fusion = FusionNode("fusion", namespace="/surround_reid",
                            parameter_overrides=[Parameter("use_appearance", value=False)])
        try:
            with pytest.raises(BadMessage, match="camera mismatch: the message says camera 'front' on "
                                                 "/surround_reid/left/tracklets"):
                fusion._on_tracklets("left", _tracklets("front", 10 * S))
            fusion._on_tracklets("left", _tracklets("left", 10 * S))
            assert [q[2] for q in fusion.queue] == ["left"]
            for k in range(5000):
                fusion._on_image("front", CompressedImage(header=_header(10 * S + 1000 * k, "front_optical"),
                                                          data=b"\xff\xd8" * 1000))
            assert len(fusion.images["front"]) == fusion.images_kept == 120  # 2 s at 60 images a second
            assert max(fusion.images["front"]) == 10 * S + 1000 * 4999  # the newest kept
            # a PNG cut inside its header (a driver's or a recording's): its size was read as 0x0, and
            # taken for a stream resized by 0 the node divided by it and died
            png = cv2.imencode(".png", np.zeros((720, 1280, 3), np.uint8))[1].tobytes()
            for cut in (17, 22, 23):
                fusion._on_image("left", CompressedImage(header=_header(11 * S + cut, "left_optical"),
                                                         data=png[:cut]))
            assert "left" not in fusion.other_size and fusion.images["left"][11 * S + 17][1] == (1.0, 1.0)
        finally:
            fusion.destroy_node()


def test_a_stopping_node_waits_for_its_upstream_graph_nodes_in_other_processes() -> None:
    """launch --processes stops every node process at once, and a fusion that drained on its own
    left before a busy tracker's last tracklets came (the second audit lost 2-3 frames a camera so).
    With the graph's other nodes as peers, it waits until they have left (a tracker leaves once its
    last tracklets are acknowledged), up to three times drain_timeout_s. The tracker here sends its last
    frame 1 s into the stop, then leaves."""
    import threading

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from surround_reid_msgs.msg import TrackletArray
    from surround_reid_ros.ros.nodes.fusion import FusionNode
    from surround_reid_ros.ros.qos import reliable_qos
    from surround_reid_ros.ros.runtime import launcher
    from surround_reid_ros.ros.runtime.session import ros_context
    from surround_reid_ros.ros.topics import tracklets_topic

    with ros_context():
        fusion = FusionNode("fusion", namespace="/surround_reid",
                            parameter_overrides=[Parameter("use_appearance", value=False)])
        tracker = rclpy.create_node("tracker_left", namespace="/surround_reid")  # the other process's, as DDS shows it
        out = tracker.create_publisher(TrackletArray, tracklets_topic("left"), reliable_qos())
        executor = SingleThreadedExecutor()
        executor.add_node(fusion)
        try:
            reader = fusion._input_subscriptions[tracklets_topic("left")]
            _wait(executor, lambda: reader.get_publisher_count() == 1, 10.0, "discovery")

            def last_frame_then_leave() -> None:
                time.sleep(1.0)
                out.publish(_tracklets("left", 5 * S))
                time.sleep(0.3)
                tracker.destroy_node()

            worker = threading.Thread(target=last_frame_then_leave)
            worker.start()
            drained = launcher.drain(executor, [fusion], peers=["/surround_reid/tracker_left", "/surround_reid/x"])
            worker.join()
            executor.shutdown()
        finally:
            fusion.destroy_node()
    assert fusion.frames_done == 1 and drained.frames == {"/surround_reid/fusion": 1}, drained
    assert drained.settled, drained  # it left once the tracker had, before its deadline



def test_a_stop_that_runs_out_of_time_names_the_upstream_node_it_waited_for() -> None:
    """An upstream graph node that never leaves: the fusion stops at UPSTREAM_WAIT x its
    drain_timeout_s, and the launcher's line names that node and that time (before, it said
    "inputs were still coming when drain_timeout_s ran out", after three times that)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from surround_reid_msgs.msg import TrackletArray
    from surround_reid_ros.ros.nodes.fusion import FusionNode
    from surround_reid_ros.ros.qos import reliable_qos
    from surround_reid_ros.ros.runtime import launcher
    from surround_reid_ros.ros.runtime.session import ros_context
    from surround_reid_ros.ros.topics import tracklets_topic

    with ros_context():
        fusion = FusionNode("fusion", namespace="/surround_reid", parameter_overrides=[
            Parameter("use_appearance", value=False), Parameter("drain_timeout_s", value=0.3)])
        tracker = rclpy.create_node("tracker_right", namespace="/surround_reid")
        tracker.create_publisher(TrackletArray, tracklets_topic("right"), reliable_qos())
        executor = SingleThreadedExecutor()
        executor.add_node(fusion)
        try:
            reader = fusion._input_subscriptions[tracklets_topic("right")]
            _wait(executor, lambda: reader.get_publisher_count() == 1, 10.0, "discovery")
            drained = launcher.drain(executor, [fusion], peers=["/surround_reid/tracker_right"])
            executor.shutdown()
        finally:
            fusion.destroy_node()
            tracker.destroy_node()
    assert not drained.settled and drained.upstream == ("/surround_reid/tracker_right",), drained
    assert drained.seconds >= launcher.UPSTREAM_WAIT * 0.3
    assert "; /surround_reid/tracker_right had not stopped yet when the 0.9 s for stopping ran out" in drained.line()

def test_images_resized_from_the_rigs_are_scaled_to_it_and_other_sizes_turn_the_spatial_constraint_off() -> None:
    """The rig's calibration is for 1280x720. A front camera that sends the same picture at 640x360
    (a stream scaled down on the way) has its tracklets scaled to the rig's pixels: its vehicles
    land where they would at full size, and its boxes come back in the image's pixels. A right
    camera at 640x480 (not a scaling of 16:9: a crop, the wrong rig) has tracklets in pixels the
    camera model does not describe, so its wheel points are not put on the ground (no ground
    position, no s2) and /diagnostics says why. A message of more tracklets than max_tracklets is
    cut to them, and counted. Each frame's vehicles are drawn as markers where they stand."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import CompressedImage
    from visualization_msgs.msg import Marker, MarkerArray

    from surround_reid_msgs.msg import GlobalTrackArray, Tracklet, WheelKeypoint
    from surround_reid_ros.core.geometry.rig import load_rig
    from surround_reid_ros.ros.nodes.fusion import FusionNode
    from surround_reid_ros.ros.qos import reliable_qos
    from surround_reid_ros.ros.runtime.session import ros_context
    from surround_reid_ros.ros.topics import GLOBAL_IDS_TOPIC, MARKERS_TOPIC

    rig = load_rig((1280, 720))
    where = {"front": [6.0, 0.0, 0.0], "left": [0.0, 4.0, 0.0], "right": [0.0, -4.0, 0.0]}  # metres from the ego

    def frame(camera: str, stamp: int, size: tuple[int, int], count: int = 1):
        cam = rig[camera]
        (front, rear), _ = cam.project(np.array([[2.0, 0.0, 0.0], [-0.7, 0.0, 0.0]]) + np.array(where[camera]))
        s = np.array(size) / (1280, 720)  # the picture resized (or, for 640x480, squeezed: no lens fits it)
        front, rear = front * s, rear * s
        jpeg = cv2.imencode(".jpg", np.full((size[1], size[0], 3), 128, np.uint8))[1].tobytes()
        image = CompressedImage(header=_header(stamp, f"{camera}_optical"), format="jpeg", data=jpeg)
        msg = _tracklets(camera, stamp)
        for k in range(count):
            t = Tracklet(local_id=k + 1, state=Tracklet.STATE_TRACKED, reid_confidence=0.9, age=stamp // S)
            t.box.x_min, t.box.x_max = min(front[0], rear[0]) - 5 * s[0], max(front[0], rear[0]) + 5 * s[0]
            t.box.y_max = max(front[1], rear[1]) + 2 * s[1]
            t.box.y_min = t.box.y_max - 80 * s[1]
            t.front_wheel, t.rear_wheel = (WheelKeypoint(u=float(p[0]), v=float(p[1]), confidence=1.0, visibility=3)
                                           for p in (front, rear))
            msg.tracklets.append(t)
        return image, msg

    sizes = {"left": ((1280, 720), 1), "front": ((640, 360), 5), "right": ((640, 480), 1)}
    with ros_context():
        fusion = FusionNode("fusion", namespace="/surround_reid", parameter_overrides=[
            Parameter("use_appearance", value=False), Parameter("max_tracklets", value=3)])
        listener = rclpy.create_node("listener")
        got: dict[str, list] = {c: [] for c in sizes}
        listener.create_subscription(GlobalTrackArray, GLOBAL_IDS_TOPIC,
                                     lambda m: got[m.camera].append(list(m.tracks)), reliable_qos())
        markers: dict[str, list] = {c: [] for c in sizes}  # camera (the namespace) -> marker arrays
        listener.create_subscription(MarkerArray, MARKERS_TOPIC,
                                     lambda m: markers[m.markers[0].ns].append(list(m.markers)), reliable_qos())
        executor = SingleThreadedExecutor()
        for node in (fusion, listener):
            executor.add_node(node)
        try:
            _wait(executor, lambda: fusion.publisher.get_subscription_count() >= 1
                  and fusion.markers.get_subscription_count() >= 1, 20.0, "discovery")
            sent = {}
            for k in (1, 2):
                for camera, (size, count) in sizes.items():
                    image, msg = frame(camera, k * S, size, count)
                    sent[camera] = msg
                    fusion._on_image(camera, image)
                    fusion._on_tracklets(camera, msg)
            fusion.drain()
            _wait(executor, lambda: all(len(got[c]) == 2 and len(markers[c]) == 2 for c in sizes), 10.0,
                  "global ids and markers")
            status = fusion.extra_statuses()[0]
            executor.shutdown()
        finally:
            fusion.destroy_node()
            listener.destroy_node()
    left, front, right = (got[c][-1] for c in ("left", "front", "right"))
    assert len(left) == 1 and np.isfinite([left[0].ground_position.x, left[0].ground_position.y]).all()
    # the resized camera: the ground where the wheels stand (their midpoint, 0.65 m ahead of the vehicle's
    # centre), within the half-pixel rounding of its points; its boxes as sent, in its own pixels
    assert len(front) == 3
    for t in front:
        assert (t.ground_position.x, t.ground_position.y) == pytest.approx((6.65, 0.0), abs=0.15), t.ground_position
    box = sent["front"].tracklets[0].box
    assert (front[0].box.x_min, front[0].box.y_max) == pytest.approx((box.x_min, box.y_max))
    assert len(right) == 1 and math.isnan(right[0].ground_position.x) and math.isnan(right[0].s2)
    values = {kv.key: kv.value for kv in status.values}
    assert values["images_of_other_size"] == "4" and values["tracklets_over_capacity"] == "4"
    assert int(status.level[0] if isinstance(status.level, bytes) else status.level) == 1  # WARN
    assert "right images 640x480, not the rig's 1280x720 nor resized from it: appearance only" in status.message
    assert "front images 640x360, scaled to the rig's 1280x720" in status.message
    assert "4 tracklets over max_tracklets" in status.message
    # the markers: per frame the camera's namespace cleared, then a disc and the id where the wheels stand
    clear, disc, label = markers["left"][-1]
    assert clear.action == Marker.DELETEALL and (disc.type, label.type) == (Marker.CYLINDER, Marker.TEXT_VIEW_FACING)
    assert label.text == str(left[0].global_id) and disc.header.frame_id == "base_link"
    assert (disc.pose.position.x, disc.pose.position.y) == pytest.approx((left[0].ground_position.x,
                                                                         left[0].ground_position.y))
    assert [m.action for m in markers["right"][-1]] == [Marker.DELETEALL]  # no ground position: nothing to show


def test_a_second_graph_on_the_same_domain_and_namespace_is_a_warning_that_names_it() -> None:
    """Two graphs on one ROS_DOMAIN_ID and namespace: each one's trackers feed the other's fusion
    and the local ids of two trackers of one camera mix. Nothing in DDS stops it, so each node
    says it on /diagnostics: its input has more than one publisher (named), and its own name is
    taken twice."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from surround_reid_msgs.msg import TrackletArray
    from surround_reid_ros.ros.nodes.fusion import FusionNode
    from surround_reid_ros.ros.qos import reliable_qos
    from surround_reid_ros.ros.runtime.session import ros_context
    from surround_reid_ros.ros.topics import tracklets_topic

    topic = tracklets_topic("left")
    with ros_context():
        fusion = FusionNode("fusion", namespace="/surround_reid",
                            parameter_overrides=[Parameter("use_appearance", value=False)])
        ours = rclpy.create_node("tracker_left", namespace="/surround_reid")
        theirs = rclpy.create_node("tracker_left", namespace="/lab")  # another graph, remapped to our topics
        pubs = [n.create_publisher(TrackletArray, topic, reliable_qos()) for n in (ours, theirs)]
        executor = SingleThreadedExecutor()
        executor.add_node(fusion)
        try:
            reader = fusion._input_subscriptions[topic]
            _wait(executor, lambda: reader.get_publisher_count() == 2, 10.0, "discovery")
            for k, pub in enumerate(pubs):
                pub.publish(_tracklets("left", (5 + k) * S))
            _wait(executor, lambda: fusion.received() == 2, 10.0, "tracklets")
            alone = fusion.process_status()
            twin = FusionNode("fusion", namespace="/surround_reid",
                              parameter_overrides=[Parameter("use_appearance", value=False)])
            try:
                _wait(executor, lambda: fusion.namesakes() == 2, 10.0, "the second fusion node in the graph")
                process = fusion.process_status()
                inputs = fusion.input_status(topic, fusion.input_snapshot(topic))
            finally:
                twin.destroy_node()
            executor.shutdown()
        finally:
            for node in (fusion, ours, theirs):
                node.destroy_node()

    def level(status) -> int:
        return int(status.level[0] if isinstance(status.level, bytes) else status.level)

    assert level(alone) == 0 and "nodes named" not in alone.message
    assert level(process) == 1 and process.message.startswith("2 nodes named /surround_reid/fusion on ROS_DOMAIN_ID")
    assert level(inputs) == 1, inputs.message
    assert inputs.message.startswith("2 publishers (/lab/tracker_left, /surround_reid/tracker_left), one expected")


def test_a_publisher_dds_cannot_match_with_an_input_is_a_warning_not_a_silent_camera() -> None:
    """A tracker that publishes its tracklets best effort (the fusion's input is reliable: DDS
    matches them never), and a source that publishes another type on a camera's image topic:
    either looked like a camera that sends nothing. Each input says why on /diagnostics."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from surround_reid_msgs.msg import TrackletArray
    from surround_reid_ros.ros.nodes.fusion import FusionNode
    from surround_reid_ros.ros.qos import sensor_qos
    from surround_reid_ros.ros.runtime.session import ros_context
    from surround_reid_ros.ros.topics import image_topic, tracklets_topic

    tracklets, images = tracklets_topic("left"), image_topic("right")
    with ros_context():
        fusion = FusionNode("fusion", namespace="/surround_reid",
                            parameter_overrides=[Parameter("use_appearance", value=False)])
        source = rclpy.create_node("foreign")
        source.create_publisher(TrackletArray, tracklets, sensor_qos())
        # another type on a topic this process subscribes: Fast DDS refuses it within one process
        other = subprocess.Popen([sys.executable, "-c", "import rclpy, time; from std_msgs.msg import String; "
                                  "rclpy.init(); n = rclpy.create_node('foreign_type'); "
                                  f"n.create_publisher(String, '{images}', 10); time.sleep(30)"])
        executor = SingleThreadedExecutor()
        for node in (fusion, source):
            executor.add_node(node)
        try:
            _wait(executor, lambda: fusion._publishers_of(tracklets).incompatible, 10.0, "the best-effort publisher")
            _wait(executor, lambda: fusion._other_type_publishers(images) == ["/foreign_type (std_msgs/msg/String)"],
                  20.0, "the other type's publisher, named")
            statuses = {t: fusion.input_status(t, fusion.input_snapshot(t)) for t in (tracklets, images)}
            source.destroy_node()  # the best-effort publisher leaves: its warning goes with it
            _wait(executor, lambda: not fusion._publishers_of(tracklets).incompatible, 10.0, "it to leave the graph")
            after = fusion.input_status(tracklets, fusion.input_snapshot(tracklets))
            executor.shutdown()
        finally:
            other.kill()
            other.wait()
            fusion.destroy_node()
    qos, kind = statuses[tracklets], statuses[images]
    assert int(qos.level[0] if isinstance(qos.level, bytes) else qos.level) == 1
    assert qos.message == ("1 publisher(s) with a QoS this input cannot take: /foreign (best effort publisher and "
                           "reliable subscription); their messages never arrive"), qos.message
    assert "cannot take" not in after.message, after.message
    assert kind.message == ("publishers of another type than this input's sensor_msgs/msg/CompressedImage: "
                            "/foreign_type (std_msgs/msg/String); their messages never arrive"), kind.message


def _level(status) -> int:
    return int(status.level[0] if isinstance(status.level, bytes) else status.level)


def test_a_camera_silent_past_stall_error_timeout_is_an_error_and_counted_problems_pass() -> None:
    """No status ever went past WARN: a camera gone for minutes read as a hiccup did. An input that
    sent and then fell silent is a WARN past stall_timeout and an ERROR past stall_error_timeout,
    the fusion's camera too. Counted problems (here the fusion's late frames) are a WARN while they
    grow and OK, with their total, once problem_window_s has passed without more: a looped bag's
    restarts had kept the graph at WARN for good."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from surround_reid_msgs.msg import TrackletArray
    from surround_reid_ros.ros.nodes.fusion import FusionNode
    from surround_reid_ros.ros.qos import reliable_qos
    from surround_reid_ros.ros.runtime.session import ros_context
    from surround_reid_ros.ros.topics import tracklets_topic

    topic = tracklets_topic("left")
    with ros_context():
        fusion = FusionNode("fusion", namespace="/surround_reid", parameter_overrides=[
            Parameter("use_appearance", value=False), Parameter("stall_timeout", value=0.3),
            Parameter("stall_error_timeout", value=1.0), Parameter("problem_window_s", value=1.0)])
        source = rclpy.create_node("tracker_left")
        pub = source.create_publisher(TrackletArray, topic, reliable_qos())
        executor = SingleThreadedExecutor()
        for node in (fusion, source):
            executor.add_node(node)
        try:
            _wait(executor, lambda: pub.get_subscription_count() > 0, 10.0, "the fusion to subscribe")
            pub.publish(TrackletArray(header=_header(2_000_000_000, "left_camera_optical_frame"), camera="left"))
            _wait(executor, lambda: fusion.input_snapshot(topic).received == 1, 10.0, "the frame")
            levels = []
            fusion.late = 3  # as if three frames had come too late
            for wait_s in (0.5, 1.0):  # silent 0.5 s: WARN; then 1.5 s: ERROR
                t_end = time.monotonic() + wait_s
                while time.monotonic() < t_end:
                    executor.spin_once(timeout_sec=0.05)
                own = fusion.extra_statuses()[0]
                levels.append((_level(fusion.input_status(topic, fusion.input_snapshot(topic))), _level(own),
                               own.message))
            executor.shutdown()
        finally:
            source.destroy_node()
            fusion.destroy_node()
    (warn_input, warn_fusion, first), (error_input, error_fusion, later) = levels
    assert (warn_input, warn_fusion, error_input, error_fusion) == (1, 1, 2, 2), levels
    assert "3 late frames dropped in the last 1 s (3 so far)" in first, first
    assert "ok (so far 3 late frames dropped)" in later and "in the last" not in later, later


def test_frames_fused_without_their_image_are_a_warning() -> None:
    """In one process the fusion's image subscription missed 70 % of the frames its trackers sent
    (soak audit): those frames compared no appearance, and its status said "ok". Now a share of
    them above no_image_warn_share within problem_window_s is a WARN that says how many."""
    from rclpy.parameter import Parameter

    from surround_reid_ros.ros.nodes.fusion import FusionNode
    from surround_reid_ros.ros.runtime.session import ros_context

    with ros_context():
        fusion = FusionNode("fusion", namespace="/surround_reid", parameter_overrides=[
            Parameter("use_appearance", value=False), Parameter("stall_timeout", value=60.0)])
        try:
            fusion.last_arrival = dict.fromkeys(fusion.cameras, time.monotonic())
            fusion.frames_done, fusion.no_image = 100, 5
            fine = fusion.extra_statuses()[0]
            fusion.frames_done, fusion.no_image = 200, 75
            blind = fusion.extra_statuses()[0]
        finally:
            fusion.destroy_node()
    assert _level(fine) == 0 and fine.message == "ok", fine.message
    assert _level(blind) == 1, blind.message
    assert blind.message == ("75 of the 200 frames fused in the last 10 s found no image of their stamp (no "
                             "appearance compared; 75 so far)"), blind.message
