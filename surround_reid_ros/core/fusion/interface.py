"""What the fusion engine takes and gives (paper Sec. 3.2-3.3): its parameters, a camera's
tracklets in, the global ids out, and what it needs of the re-ID network."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from surround_reid_ros.core.fusion.regions import RULE_NONE
from surround_reid_ros.core.params import param

TENTATIVE, TRACKED, OCCLUDED, LOST, COASTING = 0, 1, 2, 3, 4  # surround_reid_msgs/Tracklet STATE_*
CAMERA_ORDER = {"left": 0, "front": 1, "right": 2}  # within one stamp (paper: left<->front, then front<->right)


class FeatureSource(Protocol):
    """What the engine needs of the re-ID network (reid.FeatureExtractor provides it).

    The engine decodes the frame and hands it over; a source whose ``decodes_itself`` is true
    gets the frame as given to ``process`` (an array or the function that decodes it) and
    decodes only when it needs pixels (``fusion.tuning.MemoisedFeatures`` often does not).
    """

    def extract(self, image: np.ndarray, boxes: np.ndarray) -> np.ndarray | None: ...


class OutOfOrder(ValueError):
    """A camera frame older than the last one processed for that camera."""


@dataclass(frozen=True)
class FusionParams:
    alpha: float = param(1.0, "weight of the appearance score s1", min=0.0)
    beta: float = param(1.0, "weight of the spatial score s2", min=0.0)
    # least fused score s that inherits an id (tuned on train sequences, docs/design/fusion.md)
    threshold: float = param(0.55, "least fused score s that inherits a global id", min=0.0)
    appearance_only_threshold: float = param(0.8, "least score of a candidate scored on s1 alone (no wheel points to "
                                                  "compare)", min=0.0)
    use_appearance: bool = param(True, "score candidates by re-ID features (s1)")
    use_spatial: bool = param(True, "score and gate candidates by the wheel points on the ground (s2)")
    gallery_size: int = param(10, "features kept per global id (the latest good ones)",
                                  unit="features", min=1, max=1000)
    gallery_every: int = param(5, "frames between gallery updates of one track", unit="frames", min=1, max=1000)
    gallery_min_quality: float = param(0.5, "least C_R of a track whose crop goes into the gallery", min=0.0, max=1.0)
    gallery_ttl_s: float = param(10.0, "seconds unseen after which an id leaves the gallery", unit="s", min=0.0)
    border_px: float = param(4.0, "boxes this close to the image border are cut: no gallery update", unit="px", min=0.0)
    handover_window_s: float = param(1.0, "seconds after it was last seen that another camera's track is a candidate",
                                          unit="s", min=0.0)
    same_camera_window_s: float = param(5.0, "seconds an ended track can be re-identified in its own camera",
                                             unit="s", min=0.0)
    own_camera_fallback: bool = param(False, "also offer a camera's recently ended ids to new targets of the "
                                             "cross-camera rules")
    retry_frames: int = param(30, "frames after a new id during which the target is associated again (0: once, as the "
                                  "paper)", unit="frames", min=0, max=10000)
    retry_every: int = param(1, "frames between those retries", unit="frames", min=1, max=1000)
    merge_frames: int = param(4, "frames of agreeing wheels before two cameras' ids of one vehicle become one, or a "
                                 "track that jumped takes the right id (0: off, the paper)",
                                 unit="frames", min=0, max=10000)
    merge_window_s: float = param(0.1, "how old the other camera's wheel observation may be for that test (s)",
                                       unit="s", min=0.0)
    merge_margin: float = param(0.5, "a rival pair's mean Mahalanobis d^2 must exceed the agreeing pair's by this much",
                                     min=0.0)
    merge_mean_chi2: float = param(4.6, "the agreeing pair's mean Mahalanobis d^2 over its last frames is at most this",
                                        min=0.0)
    merge_fast_margin: float = param(2.0, "two tracks merge after 2 frames already where every rival pair's mean d^2 "
                                          "is this much above theirs (0: only after merge_frames)", min=0.0)
    rear_overlap: bool = param(True, "match the outer sides of left and right with each other where the rig's side "
                                     "cameras overlap (beyond the paper)")


@dataclass(frozen=True)
class TrackletInput:
    local_id: int
    box: np.ndarray  # (4,) x_min, y_min, x_max, y_max
    state: int
    reid_confidence: float = 1.0
    wheels: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))  # (front, rear) x (u, v, visibility)
    age: int | None = None  # the tracker's frames since the track started (None: not known, not checked)


def to_rig_pixels(tracklets: list[TrackletInput], scale: tuple[float, float]) -> list[TrackletInput]:
    """Tracklets of an image resized by ``scale`` (sx, sy), in the rig's pixels: boxes and wheel
    points divided by it, so that the engine's regions, borders and lens all apply as calibrated."""
    sx, sy = scale
    box_scale = np.array([sx, sy, sx, sy])
    out = []
    for tr in tracklets:
        wheels = np.array(tr.wheels, float).reshape(2, 3)
        wheels[:, 0] /= sx
        wheels[:, 1] /= sy
        out.append(replace(tr, box=np.asarray(tr.box, float) / box_scale, wheels=wheels))
    return out


@dataclass
class GlobalAssignment:
    global_id: int  # 0: none yet (tentative)
    local_id: int
    box: np.ndarray
    state: int
    reid_confidence: float
    ground_position: np.ndarray  # (2,) xy in the vehicle frame, NaN when unknown
    rule: int = RULE_NONE
    s1: float = float("nan")
    s2: float = float("nan")
    s: float = float("nan")
