"""fusion: the three cameras' tracklets in, /surround_reid/global_ids out, through the same
FusionEngine the offline ablation runs.

Inputs: each camera's tracklets (reliable: an association must not miss a track's first frame)
and compressed image (sensor-data QoS; kept for ``image_buffer_s`` and decoded only when the
engine needs crops: a new target or a gallery refresh). Crops are cut from the images rather
than carried in the tracklets: most frames need none, so the trackers stay unchanged and the
fusion node decodes an image only a few times per second per camera.

Ordering: frames wait in a short queue and are processed in (stamp, left, front, right) order,
as the paper associates left<->front before front<->right; a frame is taken once every other
camera that is not silent has reached its stamp, or after ``reorder_timeout_s`` — so a camera
that goes silent delays the others by that much, is reported on /diagnostics, and the others
go on. A frame older than what was already processed for its camera is counted and dropped;
but tracklet stamps that go back on every camera that still sends (a bag played again or looped)
start the fusion over (``rewind_reset_s``, io.rewind): the old pass's queued frames are fused,
every id map and the gallery dropped, and the new pass taken (global ids go on counting).
Global ids count from ``first_global_id`` (0: from the wall clock, so that a restarted node never
hands out an id of its earlier runs). A camera whose tracker started over (a restarted node
counts its local ids from 1 again: a local id whose track is younger than before) has its old
local ids forgotten, so that no new vehicle inherits the global id of the one that had its
local id.
A camera whose images are the rig's picture resized (a stream scaled down on the way) has its
tracklets scaled to the rig's pixels, and back for publishing; one whose images are some other
picture (a crop, the wrong rig file) is matched by appearance alone, and said so on
/diagnostics: its pixels cannot be put on the ground. A message of more than ``max_tracklets`` tracklets is cut to them.
One GlobalTrackArray is published per processed frame, stamped with the source image's stamp.
On stopping, the queued frames are fused and published without the reorder wait (``drain``),
and so are the frames of a new pass that a camera had begun.
"""

from __future__ import annotations

import functools
import math
import time
from collections import OrderedDict
from dataclasses import replace
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import CompressedImage
from visualization_msgs.msg import MarkerArray

from surround_reid_msgs.msg import GlobalTrack, GlobalTrackArray, TrackletArray
from surround_reid_ros.core.checkpoints import resolve_device
from surround_reid_ros.core.fusion.interface import OutOfOrder, to_rig_pixels
from surround_reid_ros.core.geometry.fisheye import image_scale
from surround_reid_ros.core.params import ParamSpec
from surround_reid_ros.pipeline.builders import build_feature_extractor, build_fusion_engine
from surround_reid_ros.pipeline.config import FusionConfig
from surround_reid_ros.pipeline.conversions import tracklet_inputs
from surround_reid_ros.pipeline.images import decode_image, image_size
from surround_reid_ros.pipeline.ordering import fusion_order
from surround_reid_ros.pipeline.rewind import RewindDetector, Verdict
from surround_reid_ros.pipeline.stamps import stamp_ns
from surround_reid_ros.ros.markers import vehicle_markers
from surround_reid_ros.ros.nodes.base import OK, REWIND_RESET, WARN, BadMessage, SurroundNode
from surround_reid_ros.ros.qos import reliable_qos
from surround_reid_ros.ros.topics import (
    GLOBAL_IDS_TOPIC,
    MARKERS_TOPIC,
    VEHICLE_FRAME,
    image_topic,
    optical_frame,
    tracklets_topic,
)

GROUND_FRAME = VEHICLE_FRAME
ID_CLOCK_EPOCH_S = 1_767_225_600  # 2026-01-01T00:00:00Z: where the clock's first ids count from
ID_CLOCK_RATE = 10  # new ids a second that the clock's first ids leave room for (uint32 lasts 13 years)
IMAGES_PER_S = 60  # images kept per camera at most: image_buffer_s of a 60 fps camera, whatever their stamps
HELD_FRAMES = 300  # frames of a new pass held while the other cameras finish the old one (the oldest go)
def clock_first_id(now_s: float) -> int:
    """The first global id of a fusion node started at ``now_s`` (Unix time) with
    ``first_global_id: 0``: a node started later begins above every id of an earlier run that made
    fewer than ID_CLOCK_RATE new ids a second on average, so a restarted node does not give a
    planner an id it already knows for another vehicle."""
    return 1 + int(max(0.0, now_s - ID_CLOCK_EPOCH_S) * ID_CLOCK_RATE)


class FusionNode(SurroundNode):
    """Cross-camera re-ID: attention-BDBnet gallery, spatial constraint, the paper's ordered rules."""

    INPUTS = ("/surround_reid/{cam}/tracklets", "/cameras/{cam}/image/compressed")
    OUTPUTS = ("/surround_reid/global_ids", "/surround_reid/markers")
    PARAMETERS = (
        *FusionConfig.parameters(),
        ParamSpec("reorder_timeout_s", 0.3, "longest wait for the other cameras before a frame is processed",
                  min=0.0, max=10.0, unit="s"),
        ParamSpec("max_tracklets", 256, "most tracklets of one message that are fused; beyond them (a faulty or "
                  "foreign publisher) they are counted (tracklets_over_capacity) and warned of", unit="tracklets",
                  min=1, max=4096),
        ParamSpec("image_buffer_s", 2.0, "seconds of images kept per camera for crops", unit="s", min=0.1, max=30.0),
        ParamSpec("no_image_warn_share", 0.1, "share of the frames fused over problem_window_s that found no image "
                  "of their stamp (no appearance compared) above which the fusion is a WARN", min=0.0, max=1.0),
        REWIND_RESET,
        ParamSpec("publish_markers", True, "also publish each frame's vehicles as RViz / Foxglove markers (a disc "
                  "and the global id, coloured by it) on /surround_reid/markers, in the ground frame"),
        ParamSpec("marker_lifetime_s", 0.5, "seconds a camera's markers stay without a new frame from it (0: until "
                  "its next frame replaces them, as RViz reads a zero lifetime)", unit="s", min=0.0, max=60.0),
    )

    def __init__(self, node_name: str = "fusion", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        import torch

        rig = self.rig_parameter()
        self.cameras = self.camera_parameter(rig=rig)
        config = FusionConfig.from_values(self.params)
        torch.set_num_threads(config.threads)
        device = resolve_device(config.device)
        features = build_feature_extractor(replace(config, device=device))
        first_id = config.first_global_id or clock_first_id(time.time())
        self.engine = build_fusion_engine(config, rig, features, first_id)
        regions, fusion = self.engine.regions, self.engine.params
        self.rig_size = {c: (rig[c].width, rig[c].height) for c in self.cameras}
        # camera -> (size of its latest image, its scale to the rig's pixels or None), where not the rig's size
        self.other_size: dict[str, tuple[tuple[int, int], tuple[float, float] | None]] = {}
        self.images_other_size = 0
        self.reorder_s = float(self.params["reorder_timeout_s"])
        self.max_tracklets = int(self.params["max_tracklets"])
        self.over_capacity = 0
        self.image_buffer_ns = int(float(self.params["image_buffer_s"]) * 1e9)
        self.images_kept = max(30, round(IMAGES_PER_S * float(self.params["image_buffer_s"])))
        # camera -> stamp -> (JPEG/PNG bytes, its scale to the rig's pixels: (1, 1) at the rig's size, None
        # when no scaling of the lens fits it)
        self.images: dict[str, OrderedDict[int, tuple[bytes, tuple[float, float] | None]]] = {
            c: OrderedDict() for c in self.cameras}
        self.queue: list[tuple[int, int, str, float, TrackletArray]] = []  # (stamp, order, camera, arrival, msg)
        self.latest: dict[str, int] = {}  # newest tracklet stamp received per camera
        rewind_ns = int(float(self.params["rewind_reset_s"]) * 1e9)
        self.rewind = (RewindDetector(self.cameras, rewind_ns, float(self.params["stall_timeout"]))
                       if rewind_ns > 0 else None)
        self.held: list[tuple[int, int, str, float, TrackletArray]] = []  # frames of a new pass, until it starts
        self.last_arrival: dict[str, float] = {}
        self.frames_done = 0
        self.late = 0
        self.no_image = 0
        self.step_ms = 0.0
        self.publisher = self.create_publisher(GlobalTrackArray, GLOBAL_IDS_TOPIC, reliable_qos())
        self.markers = (self.create_publisher(MarkerArray, MARKERS_TOPIC, reliable_qos())
                        if self.params["publish_markers"] else None)
        self.marker_lifetime_s = float(self.params["marker_lifetime_s"])
        for cam in self.cameras:
            self.subscribe_input(TrackletArray, tracklets_topic(cam), lambda m, c=cam: self._on_tracklets(c, m),
                                 qos=reliable_qos())
            self.subscribe_input(CompressedImage, image_topic(cam), lambda m, c=cam: self._on_image(c, m))
        self._work = self.create_timer(0.01, self._guard(self._process), clock=Clock(clock_type=ClockType.STEADY_TIME))
        r = regions
        self.get_logger().info(f"fusion: regions front split u={r.front_split_u:.0f}, "
                               f"left outer u<{r.left_outer_u:.0f}, right outer u>{r.right_outer_u:.0f}; "
                               f"appearance={'on' if features else 'off'}, "
                               f"spatial={'on' if fusion.use_spatial else 'off'}; global ids from {first_id}"
                               + (f"; {device}, torch threads {torch.get_num_threads()}" if features else ""))

    def _on_image(self, camera: str, msg: CompressedImage) -> None:
        buf = self.images[camera]
        stamp = stamp_ns(msg.header)
        data = bytes(msg.data)
        buf[stamp] = (data, self._fit(camera, data))
        # by distance from the newest stamp either way: a bag that starts over leaves no old pass behind
        for old in [s for s in buf if abs(s - stamp) > self.image_buffer_ns]:
            del buf[old]
        while len(buf) > self.images_kept:  # stamps packed closer than a camera's (a faulty source): by count too
            buf.popitem(last=False)

    def _fit(self, camera: str, data: bytes) -> tuple[float, float] | None:
        """How an image's pixels map to those the rig's calibration of its camera is for (its size
        read from its header): (1, 1) at the rig's size; (sx, sy) for the same picture resized (a
        stream scaled down on the way), whose tracklets are then scaled to the rig's pixels; None
        for another picture (a crop, the wrong rig file), in pixels the camera model does not
        describe: lifted to the ground they would admit wrong candidates and reject true ones, so
        its targets are matched by appearance alone. An image that tells no size (it does not
        decode either) is taken as its camera's last."""
        size = image_size(data)
        if size is None:
            return self._last_fit(camera)
        if size == self.rig_size[camera]:
            self.other_size.pop(camera, None)
            return (1.0, 1.0)
        scale = image_scale(size, self.rig_size[camera])
        self.other_size[camera] = (size, scale)
        self.images_other_size += 1
        w, h = self.rig_size[camera]
        if scale is not None:
            self.info_throttled(f"size:{camera}", f"{image_topic(camera)}: images are {size[0]}x{size[1]}, the rig's "
                                f"calibration of {camera} is for {w}x{h}: their pixels are scaled to the rig's "
                                f"(x{1 / scale[0]:.3g})")
        else:
            self.warn_throttled(f"size:{camera}", f"{image_topic(camera)}: images are {size[0]}x{size[1]}, but the "
                                f"rig's calibration of {camera} is for {w}x{h}, and not resized from it: its targets "
                                "are matched by appearance alone, no spatial constraint (rig_file names the rig; "
                                "`surround-reid rig` writes one)")
        return scale

    def _last_fit(self, camera: str) -> tuple[float, float] | None:
        """The fit of the camera's latest image that told its size ((1, 1) before any other)."""
        known = self.other_size.get(camera)
        return known[1] if known is not None else (1.0, 1.0)

    def _on_tracklets(self, cam: str, msg: TrackletArray) -> None:
        """Tracklets of ``cam``, the camera of the topic they came on; a message that names another
        camera (a foreign publisher) is dropped: taken for that camera it would reset its id map."""
        if msg.camera != cam:
            raise BadMessage(f"camera mismatch: the message says camera {msg.camera!r} on {tracklets_topic(cam)}")
        stamp = stamp_ns(msg.header)
        now = time.monotonic()
        self.last_arrival[cam] = now
        item = (*fusion_order(stamp, cam), cam, now, msg)
        verdict = self.rewind.classify(cam, stamp, now) if self.rewind is not None else Verdict.CURRENT
        if verdict is Verdict.STRAY:  # one stray stamp held as a rewind: late after all
            self._drop_held(cam)
        if verdict in (Verdict.CURRENT, Verdict.STRAY):
            self.latest[cam] = max(self.latest.get(cam, stamp), stamp)
            self.queue.append(item)
            return
        self.held.append(item)
        if len(self.held) > HELD_FRAMES:
            self.held.pop(0)
            self.late += 1
        if verdict is Verdict.RESTART:
            self._start_over()

    def _drop_held(self, camera: str) -> None:
        self.late += sum(h[2] == camera for h in self.held)
        self.held = [h for h in self.held if h[2] != camera]

    def _start_over(self) -> None:
        """The source started over: the old pass's queued frames are fused, then the engine restarts
        and the new pass's frames held so far are queued."""
        self._fuse_queue()
        self.engine.restart()
        self.queue, self.held = self.held, []
        self.latest = {}
        for stamp, _, cam, _, _ in self.queue:
            self.latest[cam] = max(self.latest.get(cam, stamp), stamp)
        self.get_logger().warning(f"tracklet stamps went back {self.rewind.last_jump_ns / 1e9:.1f} s on "
                                  f"{', '.join(sorted(self.latest)) or 'the cameras'} (a bag played again or "
                                  f"looped?): fusion starts over, global ids go on from {self.engine.next_id}")

    def _ready(self, stamp: int, camera: str, arrival: float, now: float) -> bool:
        if now - arrival >= self.reorder_s:
            return True
        for other in self.cameras:
            if other == camera:
                continue
            silent = now - self.last_arrival.get(other, -math.inf) > self.reorder_s
            if not silent and self.latest.get(other, -1) < stamp:
                return False
        return True

    def _process(self) -> None:
        if self.rewind is not None:
            now = time.monotonic()
            for cam in self.rewind.expire(now):  # a stray stamp that nothing followed: late
                self._drop_held(cam)
            if self.rewind.due(now):  # the cameras that did not rewind went silent
                self._start_over()
        if not self.queue:
            return
        self.queue.sort(key=lambda q: (q[0], q[1]))
        now = time.monotonic()
        while self.queue and self._ready(self.queue[0][0], self.queue[0][2], self.queue[0][3], now):
            stamp, _, cam, _, msg = self.queue.pop(0)
            self._fuse(stamp, cam, msg)

    def frames_out(self) -> int:
        return self.frames_done

    def drain(self) -> int:
        """Stopping: every queued frame is fused now, in stamp and camera order, without waiting for
        the other cameras (the launcher lets the trackers' last tracklets arrive first). Frames held
        for a new pass are fused too, after a start over, when they are one (two cameras went back,
        or one camera's frames agree: the others have stopped, as if they went silent); a lone stray
        stamp is counted late."""
        self._process()
        fused = self._fuse_queue()
        if self.held and self.rewind is not None and self.rewind.settle():
            self._start_over()  # the old pass is fused; the held frames are the queue now
            fused += self._fuse_queue()
        if self.held:
            self.late += len(self.held)
            self.get_logger().warning(f"stopping: {len(self.held)} frame(s) stamped well before the others "
                                      "(a stray stamp, not a new pass) are dropped as late")
            self.held = []
        return fused

    def _fuse_queue(self) -> int:
        """Fuse every queued frame now, in stamp and camera order, waiting for no camera; how many."""
        self.queue.sort(key=lambda q: (q[0], q[1]))
        queued, self.queue = self.queue, []
        for stamp, _, cam, _, msg in queued:
            self._fuse(stamp, cam, msg)
        return len(queued)

    def _decoder(self, camera: str, stamp: int):
        @functools.cache  # decoded (and counted) once per frame, however often asked
        def decode() -> np.ndarray | None:
            entry = self.images[camera].get(stamp)
            if entry is None:
                self.no_image += 1
                return None
            image = decode_image(entry[0])
            if image is None:
                self.no_image += 1
            elif entry[1] is not None and entry[1] != (1.0, 1.0):  # a resized stream: crops in the rig's pixels
                import cv2

                image = cv2.resize(image, self.rig_size[camera], interpolation=cv2.INTER_LINEAR)
            return image

        return decode

    def _fuse(self, stamp: int, camera: str, msg: TrackletArray) -> None:
        t0 = time.monotonic()
        entry = self.images[camera].get(stamp)
        fit = entry[1] if entry is not None else self._last_fit(camera)
        inputs = tracklet_inputs(msg, self.max_tracklets)
        scaled = fit is not None and fit != (1.0, 1.0)
        if scaled:
            inputs = to_rig_pixels(inputs, fit)
        if len(msg.tracklets) > self.max_tracklets:
            self.over_capacity += len(msg.tracklets) - self.max_tracklets
            self.warn_throttled(f"capacity:{camera}", f"{tracklets_topic(camera)}: a message of {len(msg.tracklets)} "
                                f"tracklets; only the first max_tracklets ({self.max_tracklets}) are fused")
        try:
            assigned = self.engine.process(camera, stamp, inputs, self._decoder(camera, stamp),
                                           geometry=fit is not None, pixel_scale=min(fit) if scaled else 1.0)
        except OutOfOrder as exc:
            self.late += 1
            self.warn_throttled(f"late:{camera}", f"dropped a late frame: {exc}")
            return
        self.step_ms = 1e3 * (time.monotonic() - t0)
        self.frames_done += 1
        if self.engine.last_forgotten is not None:
            local_id, dropped = self.engine.last_forgotten
            self.engine.last_forgotten = None
            publishers = self._input_publishers(tracklets_topic(camera))
            why = (f"{len(publishers)} nodes publish its tracklets ({', '.join(publishers)}): another graph on this "
                   "domain?" if len(publishers) > 1 else "a restarted node?")
            self.get_logger().warning(f"{camera}: local id {local_id} came back as a new track: the {camera} tracker "
                                      f"started over ({why}); its {dropped} old local id(s) are "
                                      "forgotten, their vehicles can be re-identified")
        out = GlobalTrackArray(camera=camera, ground_frame_id=GROUND_FRAME)
        out.header.stamp = msg.header.stamp  # the source image's stamp
        out.header.frame_id = msg.header.frame_id or optical_frame(camera)
        back = np.array([fit[0], fit[1], fit[0], fit[1]]) if scaled else np.ones(4)  # boxes in the image's pixels
        for a in assigned:
            t = GlobalTrack(global_id=int(a.global_id), camera=camera, local_id=int(a.local_id), s1=a.s1, s2=a.s2,
                            s=a.s, rule=int(a.rule), tracklet_state=int(a.state), reid_confidence=a.reid_confidence)
            t.box.x_min, t.box.y_min, t.box.x_max, t.box.y_max = (float(v) for v in np.asarray(a.box) * back)
            t.ground_position.x, t.ground_position.y = float(a.ground_position[0]), float(a.ground_position[1])
            t.ground_position.z = 0.0 if np.isfinite(a.ground_position).all() else float("nan")
            out.tracks.append(t)
        self.publisher.publish(out)
        if self.markers is not None:
            self.markers.publish(vehicle_markers(camera, out.header, out.tracks, GROUND_FRAME, self.marker_lifetime_s))

    def extra_statuses(self) -> list[DiagnosticStatus]:
        s = self.engine.stats
        values = {"frames_fused": self.frames_done, "queued": len(self.queue), "late_frames_dropped": self.late,
                  "frames_without_image": self.no_image, "new_targets": s.new_targets, "ids_inherited": s.inherited,
                  "new_ids": s.new_ids, "ids_merged": s.merged, "tracks_relabelled": s.relabelled,
                  "features_extracted": s.features, "gallery_ids": len(self.engine.gallery),
                  "restarts": s.restarts, "tracker_restarts": s.tracker_restarts, "id_wraps": s.id_wraps,
                  "images_of_other_size": self.images_other_size, "tracklets_over_capacity": self.over_capacity,
                  "step_ms": round(self.step_ms, 1)}
        now = time.monotonic()
        stall = float(self.params["stall_timeout"])
        silent = [c for c in self.cameras if now - self.last_arrival.get(c, -math.inf) > stall]
        unfit = {c: size for c, (size, scale) in self.other_size.items() if scale is None}
        level, counted = self.counted_problems("fusion", (("tracklets over max_tracklets", self.over_capacity),
                                                          ("late frames dropped", self.late)))
        # as the input statuses say it: how long each camera has been quiet (a replay that ended reads so too)
        quiet = [f"{c} (silent for {now - self.last_arrival[c]:.1f} s)" if c in self.last_arrival
                 else f"{c} (none received yet)" for c in silent]
        problems = [f"no tracklets from {', '.join(quiet)}"] if silent else []
        for c in silent:  # a camera gone for long is an ERROR, as its input says
            level = max(level, self.silence_level(now - self.last_arrival[c]) if c in self.last_arrival else WARN)
        problems += [f"{c} images {w}x{h}, not the rig's {self.rig_size[c][0]}x{self.rig_size[c][1]} nor resized "
                     "from it: appearance only" for c, (w, h) in sorted(unfit.items())]
        level = max(level, WARN if unfit else OK)
        fused = self.grew_recently("fusion:frames", self.frames_done)
        blind = self.grew_recently("fusion:blind", self.no_image)
        if fused and blind / fused > float(self.params["no_image_warn_share"]):
            level = max(level, WARN)
            problems.append(f"{blind} of the {fused} frames fused in the last {self.params['problem_window_s']:g} s "
                            f"found no image of their stamp (no appearance compared; {self.no_image} so far)")
        problems += [f"{c} images {w}x{h}, scaled to the rig's {self.rig_size[c][0]}x{self.rig_size[c][1]}"
                     for c, ((w, h), scale) in sorted(self.other_size.items()) if scale is not None]
        if counted != "ok":
            problems.append(counted)
        message = "; ".join(problems) or "ok"
        return [DiagnosticStatus(level=level, name=f"{self.get_fully_qualified_name()}: fusion", message=message,
                                 hardware_id="fusion",
                                 values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])]
