"""surround_reid_ros: vehicle re-ID across the fisheye cameras of a surround-view system."""

__version__ = "0.1.0"
