"""What builds a camera tracker or a fusion engine, as one object per node type, and the one
declaration of each of their parameters (``core.params``).

A node makes its config from its declared ROS parameters, an offline run from the same section of
the graph's params file (``from_values`` takes either as a name -> value mapping), so that a value
changed in params/graph.yaml changes the node and the ablations alike.
"""

from __future__ import annotations

from dataclasses import dataclass

from surround_reid_ros.core.checkpoints import DEVICES
from surround_reid_ros.core.fusion.interface import FusionParams
from surround_reid_ros.core.fusion.spatial import SpatialParams
from surround_reid_ros.core.params import ParameterSet, nested, param
from surround_reid_ros.core.tracking.camera_tracker import CameraTrackerParams
from surround_reid_ros.core.tracking.siamrpn_params import TrackerParams

CAMERAS = ("front", "left", "right")  # the cameras the paper's rules name
# the node parameter of each field of the SiamRPN++ step that has another name there, and those a node sets
STEP_PARAMETER = {"lr": "scale_lr"}
STEP_FIELDS = ("context_amount", "penalty_k", "window_influence", "lr")
REGION_PARAMETERS = ("front_split_u", "left_outer_u", "right_outer_u")  # < 0: from the rig


@dataclass(frozen=True)
class TrackerConfig(ParameterSet):
    """A camera_tracker node: which camera, which network where, and the tracking's parameters."""

    camera: str = param("front", "which camera of the rig this node tracks", choices=CAMERAS)
    weights: str = param("", "tracker weights file; empty: the light model shipped with the package")
    device: str = param("auto", "where the network runs", choices=DEVICES)
    threads: int = param(2, "CPU threads for the network", min=1, max=64)
    step: TrackerParams = nested(TrackerParams, rename=STEP_PARAMETER, only=STEP_FIELDS)
    tracking: CameraTrackerParams = nested(CameraTrackerParams)



@dataclass(frozen=True)
class FusionConfig(ParameterSet):
    """A fusion node: the cameras and rig, the re-ID network, the image regions (negative: from the
    rig), the first global id, and the rules' and the spatial constraint's parameters."""

    cameras: tuple[str, ...] = param(CAMERAS, "cameras whose tracklets are fused")
    rig_file: str = param("", "rig parameter file (params/rig_*.yaml); empty: the shipped WoodScape rig at "
                              "1280x720")
    weights: str = param("", "re-ID weights file; empty: the attention-BDBnet shipped with the package")
    device: str = param("auto", "where the re-ID network runs", choices=DEVICES)
    threads: int = param(2, "CPU threads for the re-ID network", min=1, max=64)
    front_split_u: float = param(-1.0, "front camera: columns left of this are its left side (px; < 0: from the "
                                       "rig's overlap)", unit="px")
    left_outer_u: float = param(-1.0, "left camera: columns left of this are its outer side (px; < 0: from the "
                                      "rig)", unit="px")
    right_outer_u: float = param(-1.0, "right camera: columns right of this are its outer side (px; < 0: from the "
                                       "rig)", unit="px")
    first_global_id: int = param(1, "global id of the first vehicle; 0: from the wall clock (10 a second since "
                                    "2026), so that a restarted fusion node's ids start above its earlier runs' and a "
                                    "planner never gets an id it knows for another vehicle", min=0, max=2**32 - 1)
    fusion: FusionParams = nested(FusionParams)
    spatial: SpatialParams = nested(SpatialParams)

    @property
    def regions(self) -> tuple[float, float, float]:
        return self.front_split_u, self.left_outer_u, self.right_outer_u

