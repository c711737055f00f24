"""The rig's camera poses as tf2 static transforms.

Every image, detection and tracklet is stamped in its camera's optical frame and the fusion's
ground positions and markers are in the vehicle frame; /tf_static ties the two together (each
camera's extrinsics, camera -> vehicle, as the rig file gives them), so RViz and Foxglove can
draw the cameras beside the markers, and a consumer can move a camera-frame ray into the vehicle
frame without the rig file. Published transient local, so a subscriber that joins later gets it.
"""

from __future__ import annotations

from typing import Any

from surround_reid_ros.core.geometry.fisheye import matrix_to_quaternion_xyzw
from surround_reid_ros.core.geometry.rig import Rig
from surround_reid_ros.ros.topics import VEHICLE_FRAME, optical_frame


def tf_static_qos() -> Any:
    """What tf2_ros' static broadcaster and listener use: reliable, transient local, keep last 1."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def rig_transforms(rig: Rig, stamp: Any, parent: str = VEHICLE_FRAME) -> Any:
    """tf2_msgs/TFMessage with one transform per rig camera: ``parent`` -> ``{cam}_camera_optical_frame``
    (the camera's position in the vehicle frame and the rotation of its axes: x right, y down, z
    along the optical axis)."""
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    out = TFMessage()
    for cam in rig.names:
        camera = rig[cam]
        t = TransformStamped()
        t.header.stamp, t.header.frame_id, t.child_frame_id = stamp, parent, optical_frame(cam)
        x, y, z = (float(v) for v in camera.translation)
        t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = x, y, z
        qx, qy, qz, qw = (float(v) for v in matrix_to_quaternion_xyzw(camera.rotation))
        t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w = qx, qy, qz, qw
        out.transforms.append(t)
    return out
