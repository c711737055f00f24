"""sensor_monitor: watches the camera inputs of the graph and reports their health.

Per camera it subscribes the compressed image, camera_info and detections
(sensor-data QoS), pairs image and detections by header stamp, and reports on
/diagnostics: input rates and drops (node base), stamp sync (matched / unmatched /
late), stamps going backwards, stamp age against the node clock (sim time during
replay), undecodable images and unusable detections (NaN boxes, boxes outside
the image), each camera_info against the rig's calibration (``rig_file``: the one the fusion
projects with). Besides /diagnostics it publishes the rig's camera poses on /tf_static (once,
transient local): it is the graph's front-line health check and the keeper of the rig. A camera
whose image and detection stamps both go back (a bag played again or looped) is paired afresh
(``rewind_reset_s``, io.rewind) and counted as a restart, not as late stamps from then on.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from sensor_msgs.msg import CameraInfo, CompressedImage

from surround_reid_msgs.msg import DetectionArray
from surround_reid_ros.core.geometry.fisheye import FisheyeCamera, image_scale, lens_disagreement_px
from surround_reid_ros.core.params import ParamSpec
from surround_reid_ros.pipeline.images import image_size
from surround_reid_ros.pipeline.rewind import RewindingSync
from surround_reid_ros.pipeline.stamps import stamp_ns
from surround_reid_ros.ros.nodes.base import REWIND_RESET, WARN, BadMessage, SurroundNode
from surround_reid_ros.ros.topics import CAMERAS, TF_STATIC_TOPIC, camera_info_topic, detections_topic, image_topic

_JPEG_MAGIC = b"\xff\xd8"
_PNG_MAGIC = b"\x89PNG"


def check_detections(msg: DetectionArray, width: int | None, height: int | None) -> None:
    """Raise BadMessage for NaN / inverted boxes or boxes outside a known image size."""
    for i, det in enumerate(msg.detections):
        b = det.box
        coords = (b.x_min, b.y_min, b.x_max, b.y_max)
        if not all(math.isfinite(c) for c in coords):
            raise BadMessage(f"non-finite box: detection {i} is {coords}")
        if b.x_max < b.x_min or b.y_max < b.y_min:
            raise BadMessage(f"inverted box: detection {i} is {coords}")
        if width and height and (b.x_max < 0 or b.y_max < 0 or b.x_min > width or b.y_min > height):
            raise BadMessage(f"box outside image: detection {i} is {coords} in {width}x{height}")


def check_image(msg: CompressedImage) -> None:
    data = bytes(msg.data[:4])
    if not (data.startswith(_JPEG_MAGIC) or data.startswith(_PNG_MAGIC)):
        raise BadMessage(f"undecodable image: format {msg.format!r}, {len(msg.data)} bytes")


@dataclass
class CameraHealth:
    sync: RewindingSync
    width: int | None = None
    height: int | None = None
    last_stamp: dict[str, int] = field(default_factory=dict)
    backwards: dict[str, int] = field(default_factory=dict)
    last_age_s: float | None = None
    size_mismatch: int = 0  # images whose size is not camera_info's
    last_size: tuple[tuple[int, int], tuple[int, int]] | None = None  # the last such image's, and camera_info's then
    size_ok: bool = True  # whether the latest image (that tells its size) has camera_info's size
    calibration_key: tuple | None = None  # the camera_info last compared with the rig
    calibration_px: float | None = None  # how far its lens and the rig's put the same rays apart
    calibration_problem: str = ""  # why it does not match the rig ("" when it does)

    def observe_stamp(self, kind: str, stamp: int) -> None:
        previous = self.last_stamp.get(kind)
        if previous is not None and stamp < previous:
            self.backwards[kind] = self.backwards.get(kind, 0) + 1
        self.last_stamp[kind] = stamp


class SensorMonitor(SurroundNode):
    """Health of the camera inputs: rates, drops, stamp sync, stamps going backwards,
    unusable images and detections, silent cameras, all on /diagnostics."""

    INPUTS = ("/cameras/{cam}/image/compressed", "/cameras/{cam}/camera_info", "/cameras/{cam}/detections")
    OUTPUTS = ("/tf_static",)
    PARAMETERS = (
        ParamSpec("cameras", list(CAMERAS), "cameras of the rig to watch"),
        ParamSpec("sync_queue_size", 30, "messages kept per topic while waiting for a stamp partner",
                  min=1, max=1000, unit="messages"),
        REWIND_RESET,
        ParamSpec("rig_file", "", "the rig the fusion projects with (its rig_file): each camera_info is compared "
                  "with its calibration; empty: the shipped WoodScape rig at 1280x720"),
        ParamSpec("calibration_tolerance_px", 2.0, "camera_info whose lens puts rays more than this many pixels "
                  "from where the rig's does is a WARN (the fit of the rig's lens to camera_info's model is within "
                  "0.5 px; 0: no comparison)", unit="px", min=0.0),
        ParamSpec("publish_tf_static", True, "publish the rig's camera poses on /tf_static once, transient local "
                  "(base_link -> each camera's optical frame, the frame_id of its images and detections)"),
    )

    def __init__(self, node_name: str = "sensor_monitor", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        queue = int(self.params["sync_queue_size"])
        rewind_ns, silent_s = int(float(self.params["rewind_reset_s"]) * 1e9), float(self.params["stall_timeout"])
        self.rig = self.rig_parameter()
        self.calibration_tolerance_px = float(self.params["calibration_tolerance_px"])
        self.cameras: dict[str, CameraHealth] = {}
        for cam in self.camera_parameter():
            self.cameras[cam] = CameraHealth(RewindingSync(("image", "detections"), queue, rewind_ns, silent_s))
            self.subscribe_input(CompressedImage, image_topic(cam), self._on_image(cam))
            self.subscribe_input(DetectionArray, detections_topic(cam), self._on_detections(cam))
            self.subscribe_input(CameraInfo, camera_info_topic(cam), self._on_camera_info(cam))
        self.tf_static = self._publish_tf_static() if self.params["publish_tf_static"] else None

    def _publish_tf_static(self) -> Any:
        """The rig's camera poses, once: transient local keeps them for whoever subscribes later."""
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:  # a ROS set-up without tf2_msgs (make setup builds it): the rest works
            self.get_logger().warning("tf2_msgs is not installed: the rig's camera poses are not published "
                                      "on /tf_static")
            return None
        from surround_reid_ros.ros.tf import rig_transforms, tf_static_qos

        publisher = self.create_publisher(TFMessage, TF_STATIC_TOPIC, tf_static_qos())
        publisher.publish(rig_transforms(self.rig, self.get_clock().now().to_msg()))
        return publisher

    def _age(self, health: CameraHealth, stamp: int) -> None:
        # in integers: rclpy's Time refuses a negative stamp, which a bad source can send
        health.last_age_s = (self.get_clock().now().nanoseconds - stamp) / 1e9

    def _on_image(self, cam: str):
        health = self.cameras[cam]

        def callback(msg: CompressedImage) -> None:
            stamp = stamp_ns(msg.header)
            health.observe_stamp("image", stamp)
            check_image(msg)
            size = image_size(msg.data)
            if size is not None and health.width:
                health.size_ok = size == (health.width, health.height)
                if not health.size_ok:
                    health.size_mismatch += 1
                    health.last_size = (size, (health.width, health.height))
                    self.warn_throttled(f"size:{cam}", f"{cam}: an image of {size[0]}x{size[1]}, but camera_info says "
                                        f"{health.width}x{health.height} (boxes, wheel points and the rig's "
                                        "projection assume camera_info's size)")
            self._age(health, stamp)
            health.sync.add("image", stamp, None, time.monotonic())

        return callback

    def _on_detections(self, cam: str):
        health = self.cameras[cam]

        def callback(msg: DetectionArray) -> None:
            stamp = stamp_ns(msg.header)
            health.observe_stamp("detections", stamp)
            check_detections(msg, health.width, health.height)
            health.sync.add("detections", stamp, None, time.monotonic())

        return callback

    def _on_camera_info(self, cam: str):
        health = self.cameras[cam]

        def callback(msg: CameraInfo) -> None:
            if msg.width <= 0 or msg.height <= 0:
                raise BadMessage(f"camera_info without image size: {msg.width}x{msg.height}")
            health.width, health.height = int(msg.width), int(msg.height)
            # by the bytes: a NaN in k or d equals itself there, so it is compared once, not on every message
            key = (msg.width, msg.height, msg.distortion_model, np.asarray(msg.k, float).tobytes(),
                   np.asarray(msg.d, float).tobytes())
            if (key != health.calibration_key and cam in self.rig.names
                    and self.calibration_tolerance_px > 0):  # a new calibration: compare it once
                health.calibration_key = key
                self._compare_calibration(cam, health, msg)

        return callback

    def _compare_calibration(self, cam: str, health: CameraHealth, msg: CameraInfo) -> None:
        """camera_info against the rig's calibration of the camera: the fusion lifts the wheel
        points with the rig's, so a camera whose calibration changed (or a rig file of another
        car) puts every ground point off, by metres far out, without a word."""
        rig_cam = self.rig[cam]
        k, d = np.asarray(msg.k, float), np.asarray(msg.d, float)
        px, problem = math.inf, ""
        size = (int(msg.width), int(msg.height))
        if size != (rig_cam.width, rig_cam.height) and image_scale(size, (rig_cam.width, rig_cam.height)):
            rig_cam = rig_cam.with_intrinsics(rig_cam.intrinsics.scaled(*size))  # a resized stream: its lens so
        if size != (rig_cam.width, rig_cam.height):
            problem = (f"camera_info is for {msg.width}x{msg.height} images, the rig's calibration for "
                       f"{rig_cam.width}x{rig_cam.height} (and not resized from it)")
        elif k.size != 9 or not (np.isfinite(k).all() and np.isfinite(d).all()) or k[0] <= 0 or k[4] <= 0:
            problem = "camera_info's k or d hold a NaN, an inf or a focal length that is not positive"
        else:
            try:
                lens = FisheyeCamera.from_camera_info(msg, (rig_cam.rotation, rig_cam.translation)).intrinsics
                px = lens_disagreement_px(rig_cam, lens)
            except ValueError as exc:  # not a fisheye model, or numbers that make no lens
                problem = f"camera_info does not make a fisheye lens: {exc}"
            else:
                if not math.isfinite(px):
                    problem = "camera_info's lens does not see everything the rig's sees"
                elif px > self.calibration_tolerance_px:
                    problem = (f"camera_info puts rays up to {px:.1f} px from where the rig's calibration does "
                               f"(calibration_tolerance_px {self.calibration_tolerance_px:g})")
        health.calibration_px, health.calibration_problem = px, problem
        if health.calibration_problem:
            self.get_logger().warning(f"{cam}: {health.calibration_problem}: the fusion's ground points come from the "
                                      "rig file (rig_file), so they are off by as much")

    def extra_statuses(self) -> list[DiagnosticStatus]:
        statuses = []
        for cam, h in self.cameras.items():
            h.sync.due(time.monotonic())
            sync, backwards = h.sync.sync, sum(h.backwards.values())
            # counts: a WARN while they grow (a looped bag's restarts are said, and then the camera is in sync)
            level, counted = self.counted_problems(f"camera {cam}", (
                ("stamps that went backwards", backwards), ("starts over of the source", h.sync.restarts),
                ("unmatched image/detection stamps", sync.unmatched), ("late image/detection stamps", sync.late)),
                ok="in sync")
            problems = []
            if not h.size_ok and h.last_size is not None:  # the latest image: a WARN while it lasts, counted always
                (w, ht), (cw, ch) = h.last_size
                problems.append(f"images of {w}x{ht}, not camera_info's {cw}x{ch} ({h.size_mismatch} so far)")
            if h.calibration_problem:
                problems.append(h.calibration_problem)
            if problems:
                level = WARN
            if counted != "in sync":
                problems.append(counted)
            values = [
                KeyValue(key="synced_frames", value=str(sync.matched)),
                KeyValue(key="unmatched", value=str(sync.unmatched)),
                KeyValue(key="late", value=str(sync.late)),
                KeyValue(key="pending", value=str(sync.pending())),
                KeyValue(key="restarts", value=str(h.sync.restarts)),
                KeyValue(key="stamps_backwards", value=str(backwards)),
                KeyValue(key="stamp_age_s", value="nan" if h.last_age_s is None else f"{h.last_age_s:.3f}"),
                KeyValue(key="image_size", value=f"{h.width}x{h.height}" if h.width else "unknown"),
                KeyValue(key="image_size_mismatch", value=str(h.size_mismatch)),
                KeyValue(key="calibration_px", value="nan" if h.calibration_px is None else f"{h.calibration_px:.2f}"),
            ]
            statuses.append(
                DiagnosticStatus(
                    level=level,
                    name=f"{self.get_fully_qualified_name()}: camera {cam}",
                    message="; ".join(problems) or "in sync",
                    hardware_id=cam,
                    values=values,
                )
            )
        return statuses
