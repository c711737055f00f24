"""Build contract messages as rosbags objects, for code that writes bags offline
(the simulator, the pattern bag, tests). Field names follow msg_defs/msg."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from surround_reid_ros.ros.bags import typestore as ts

VIS_VISIBLE = 3


def _t(name: str) -> Any:
    return ts.typestore().types[name]


def header(stamp: int, frame_id: str) -> Any:
    sec, nanosec = divmod(int(stamp), 1_000_000_000)
    return _t("std_msgs/msg/Header")(stamp=_t("builtin_interfaces/msg/Time")(sec=sec, nanosec=nanosec),
                                     frame_id=frame_id)


def compressed_image(hdr: Any, jpeg: bytes) -> Any:
    return _t("sensor_msgs/msg/CompressedImage")(header=hdr, format="jpeg",
                                                 data=np.frombuffer(jpeg, np.uint8))


def pixel_box(box: Sequence[float]) -> Any:
    x0, y0, x1, y1 = (float(v) for v in box)
    return _t("surround_reid_msgs/msg/PixelBox")(x_min=x0, y_min=y0, x_max=x1, y_max=y1)


def wheel(u: float, v: float, confidence: float, visibility: int) -> Any:
    return _t("surround_reid_msgs/msg/WheelKeypoint")(u=float(u), v=float(v), confidence=float(confidence),
                                                      visibility=int(visibility))


def detection(box: Sequence[float], class_id: int, score: float, front: Any, rear: Any) -> Any:
    return _t("surround_reid_msgs/msg/Detection")(box=pixel_box(box), class_id=int(class_id), score=float(score),
                                                  front_wheel=front, rear_wheel=rear)


def detection_array(hdr: Any, camera: str, detections: list[Any]) -> Any:
    return _t("surround_reid_msgs/msg/DetectionArray")(header=hdr, camera=camera, detections=detections)


def ground_truth_object(object_id: int, body_type: int, box: Sequence[float], visible_fraction: float,
                        truncation: float, front: Any, rear: Any, ground_xy: Sequence[float], yaw: float) -> Any:
    point = _t("geometry_msgs/msg/Point")(x=float(ground_xy[0]), y=float(ground_xy[1]), z=0.0)
    return _t("surround_reid_msgs/msg/GroundTruthObject")(
        object_id=int(object_id), body_type=int(body_type), box=pixel_box(box),
        visible_fraction=float(visible_fraction), truncation=float(truncation), front_wheel=front, rear_wheel=rear,
        ground_position=point, yaw=float(yaw))


def ground_truth_array(hdr: Any, camera: str, objects: list[Any]) -> Any:
    return _t("surround_reid_msgs/msg/GroundTruthArray")(header=hdr, camera=camera, objects=objects)


def camera_info(hdr: Any, fields: dict[str, Any]) -> Any:
    roi = _t("sensor_msgs/msg/RegionOfInterest")(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return _t("sensor_msgs/msg/CameraInfo")(
        header=hdr, height=int(fields["height"]), width=int(fields["width"]),
        distortion_model=fields["distortion_model"], d=np.asarray(fields["d"], float),
        k=np.asarray(fields["k"], float), r=np.asarray(fields["r"], float), p=np.asarray(fields["p"], float),
        binning_x=0, binning_y=0, roi=roi)


def tracklet(local_id: int, box: Sequence[float], state: int, front: Any, rear: Any, tracking_confidence: float = 1.0,
             iou_r: float = 1.0, age: int = 0, is_new: bool = False) -> Any:
    return _t("surround_reid_msgs/msg/Tracklet")(
        local_id=int(local_id), box=pixel_box(box), tracking_confidence=float(tracking_confidence), iou_r=float(iou_r),
        reid_confidence=float(tracking_confidence * iou_r), occlusion_coefficient=0.0, state=int(state),
        frames_occluded=0, age=int(age), is_new=bool(is_new), template_updated=False, front_wheel=front,
        rear_wheel=rear)


def tracklet_array(hdr: Any, camera: str, tracklets: list[Any]) -> Any:
    return _t("surround_reid_msgs/msg/TrackletArray")(header=hdr, camera=camera, tracklets=tracklets)
