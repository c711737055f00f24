"""Camera geometry: the ray-based fisheye model and the surround-view rig."""

from surround_reid_ros.core.geometry.fisheye import FisheyeCamera, FisheyeIntrinsics

__all__ = ["FisheyeCamera", "FisheyeIntrinsics"]
