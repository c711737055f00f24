"""camera_tracker: one per camera. Image and detections in (sensor-data QoS, paired by stamp),
tracklets out (reliable), through the same CameraTracker the offline ablation runs.

When tracking falls behind, only the newest synchronised frame is kept: older ones are
dropped and counted on /diagnostics, never queued without bound. An image that does not
decode, or detections with NaN or inverted boxes, cost that frame or those boxes and a count,
never the node. Stamps that go back on both inputs (a bag played again or looped) start the
tracking over (``rewind_reset_s``, io.rewind) instead of dropping the new pass as late.
On stopping, the frame waiting to be tracked is tracked and published (``drain``).
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import CompressedImage

from surround_reid_msgs.msg import DetectionArray, Tracklet, TrackletArray, WheelKeypoint
from surround_reid_ros.core.checkpoints import resolve_device
from surround_reid_ros.core.params import ParamSpec
from surround_reid_ros.pipeline.builders import build_camera_tracker
from surround_reid_ros.pipeline.config import TrackerConfig
from surround_reid_ros.pipeline.conversions import detection_inputs
from surround_reid_ros.pipeline.images import decode_image
from surround_reid_ros.pipeline.rewind import RewindingSync
from surround_reid_ros.pipeline.stamps import stamp_ns
from surround_reid_ros.ros.nodes.base import REWIND_RESET, SurroundNode
from surround_reid_ros.ros.qos import reliable_qos
from surround_reid_ros.ros.topics import detections_topic, image_topic, optical_frame, tracklets_topic


class CameraTrackerNode(SurroundNode):
    """SiamRPN++ trackers with the quality evaluation mechanism for the vehicles of one camera."""

    INPUTS = ("/cameras/{cam}/image/compressed", "/cameras/{cam}/detections")
    OUTPUTS = ("/surround_reid/{cam}/tracklets",)
    PARAMETERS = (
        *TrackerConfig.parameters(),
        ParamSpec("sync_queue_size", 10, "frames kept per topic while waiting for a stamp partner", unit="frames",
                  min=1, max=100),
        REWIND_RESET,
    )

    def __init__(self, node_name: str = "camera_tracker", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        import torch

        config = TrackerConfig.from_values(self.params)
        self.camera = config.camera
        torch.set_num_threads(config.threads)
        device = resolve_device(config.device)
        self.tracker = build_camera_tracker(replace(config, device=device))
        self.sync = RewindingSync(("image", "detections"), int(self.params["sync_queue_size"]),
                                  int(float(self.params["rewind_reset_s"]) * 1e9), float(self.params["stall_timeout"]))
        self.pending: tuple[int, CompressedImage, DetectionArray] | None = None
        self.frames_dropped = 0
        self.frames_done = 0
        self.bad_images = 0
        self.step_ms = 0.0
        self.publisher = self.create_publisher(TrackletArray, tracklets_topic(self.camera), reliable_qos())
        self.subscribe_input(CompressedImage, image_topic(self.camera), self._on_image)
        self.subscribe_input(DetectionArray, detections_topic(self.camera), self._on_detections)
        # frames are processed from a timer so that messages arriving meanwhile are taken first and
        # only the newest synchronised frame is worked on (steady clock: also while a replay pauses)
        self._work = self.create_timer(0.005, self._guard(self._process), clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"camera_tracker {self.camera}: {device}, torch threads {torch.get_num_threads()}")

    def _on_image(self, msg: CompressedImage) -> None:
        self._take("image", msg)

    def _on_detections(self, msg: DetectionArray) -> None:
        self._take("detections", msg)

    def _take(self, key: str, msg: Any) -> None:
        restarted, ready = self.sync.add(key, stamp_ns(msg.header), msg, time.monotonic())
        if restarted:
            self._start_over()
        self._offer(ready)

    def _start_over(self) -> None:
        """The source started over: the old pass's newest frame is tracked, then every track dropped."""
        self._track_pending()
        self.tracker.restart()
        back = self.sync.detector.last_jump_ns / 1e9
        self.get_logger().warning(f"{self.camera}: stamps went back {back:.1f} s on the image and the detections (a "
                                  f"bag played again or looped?): tracking starts over, local ids go on from "
                                  f"{self.tracker.next_id}")

    def _offer(self, ready: list) -> None:
        for stamp, pair in ready:
            if self.pending is not None:
                self.frames_dropped += 1  # tracking is behind: keep only the newest frame
            self.pending = (stamp, pair["image"], pair["detections"])

    def _process(self) -> None:
        restarted, ready = self.sync.due(time.monotonic())  # a rewind the silent input will not confirm
        if restarted:
            self._start_over()
            self._offer(ready)
        self._track_pending()

    def frames_out(self) -> int:
        return self.frames_done

    def drain(self) -> int:
        """Stopping: the frame waiting to be tracked is tracked and published."""
        waiting = int(self.pending is not None)
        self._process()
        return waiting

    def _track_pending(self) -> None:
        if self.pending is None:
            return
        _stamp, image_msg, det_msg = self.pending
        self.pending = None
        image = decode_image(bytes(image_msg.data))
        if image is None:
            self.bad_images += 1
            self.warn_throttled("image", f"{image_topic(self.camera)}: an image did not decode; frame skipped")
            return
        detections = detection_inputs(det_msg)
        t0 = time.monotonic()
        over = self.tracker.stats.over_capacity
        tracks = self.tracker.step(image, detections)
        if self.tracker.stats.over_capacity > over:
            self.warn_throttled("capacity", f"{self.tracker.stats.over_capacity - over} new detection(s) started no "
                                f"track: max_tracks ({self.tracker.params.max_tracks}) are tracked already")
        self.step_ms = 1e3 * (time.monotonic() - t0)
        self.frames_done += 1
        self.publisher.publish(self._message(image_msg, tracks))

    def _message(self, image_msg: CompressedImage, tracks) -> TrackletArray:
        out = TrackletArray(camera=self.camera)
        out.header.stamp = image_msg.header.stamp  # the source image's stamp
        out.header.frame_id = image_msg.header.frame_id or optical_frame(self.camera)
        for t in tracks:
            msg = Tracklet(local_id=int(t.local_id), state=int(t.report_state),
                           tracking_confidence=t.tracking_confidence, iou_r=t.iou_r, reid_confidence=t.reid_confidence,
                           occlusion_coefficient=t.occlusion_coefficient, frames_occluded=int(t.occlusion.frames),
                           age=int(t.age), is_new=bool(t.is_new), template_updated=bool(t.template_updated))
            msg.box.x_min, msg.box.y_min, msg.box.x_max, msg.box.y_max = (float(v) for v in t.box)
            if t.keypoints:  # the tracker's filtered points (or the detection's): copied field by field
                msg.front_wheel, msg.rear_wheel = (
                    WheelKeypoint(u=float(k.u), v=float(k.v), confidence=float(k.confidence),
                                  visibility=int(k.visibility)) for k in t.keypoints)
            else:
                msg.front_wheel = msg.rear_wheel = WheelKeypoint()
            out.tracklets.append(msg)
        return out

    def extra_statuses(self) -> list[DiagnosticStatus]:
        s = self.tracker.stats
        values = {"frames_tracked": self.frames_done, "frames_dropped_behind": self.frames_dropped,
                  "bad_images": self.bad_images, "skipped_detections": s.skipped_detections,
                  "active_tracks": len(self.tracker.tracks), "tracks_started": s.started, "tracks_lost": s.lost,
                  "removed_occluded": s.removed_occluded, "template_updates": s.template_updates,
                  "step_ms": round(self.step_ms, 1), "unmatched_stamps": self.sync.sync.unmatched,
                  "late_stamps": self.sync.sync.late, "restarts": s.restarts, "over_capacity": s.over_capacity}
        counts = (("frames dropped to keep up", self.frames_dropped), ("images that do not decode", self.bad_images),
                  ("detections over max_tracks", s.over_capacity), ("late stamps", self.sync.sync.late))
        level, message = self.counted_problems("tracker", counts)
        return [DiagnosticStatus(level=level, name=f"{self.get_fully_qualified_name()}: tracker {self.camera}",
                                 message=message, hardware_id=self.camera,
                                 values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])]
