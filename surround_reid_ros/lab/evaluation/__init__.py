"""Offline scoring of tracker output against ground truth: CLEAR-MOT, IDF1, the paper's IC, hand-overs.

Pure numpy/scipy (no rclpy), so the same scorer runs on bags, MOTChallenge files and unit tests.
"""

from surround_reid_ros.lab.evaluation.metrics import EvaluationResult, Metrics, SwitchEvent, evaluate
from surround_reid_ros.lab.evaluation.tables import FrameData, sort_frames

__all__ = ["EvaluationResult", "FrameData", "Metrics", "SwitchEvent", "evaluate", "sort_frames"]
