"""What builds a camera tracker or a fusion engine, as one object per node type.

A node makes its config from its declared ROS parameters, an offline run from the same section of
the graph's params file (``from_values`` takes either as a name -> value mapping), so that a value
changed in params/graph.yaml changes the node and the ablations alike.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, TypeVar

from surround_reid_ros.core.fusion.engine import FusionParams
from surround_reid_ros.core.fusion.spatial import SpatialParams
from surround_reid_ros.core.tracking.camera_tracker import CameraTrackerParams
from surround_reid_ros.core.tracking.siamrpn_params import TrackerParams

T = TypeVar("T")
# the node parameter of each field of the SiamRPN++ step that has another name there
STEP_PARAMETER = {"lr": "scale_lr"}
STEP_FIELDS = ("context_amount", "penalty_k", "window_influence", "lr")  # what a node sets of TrackerParams
REGION_PARAMETERS = ("front_split_u", "left_outer_u", "right_outer_u")  # < 0: from the rig


def dataclass_from(cls: type[T], values: Mapping[str, Any], names: Mapping[str, str] | None = None,
                   only: tuple[str, ...] | None = None) -> T:
    """``cls`` with each field that ``values`` names (under ``names[field]`` where given) taken from
    it, typed as the field's default; the others keep their defaults."""
    names = names or {}
    default = cls()
    kwargs = {}
    for f in fields(cls):  # type: ignore[arg-type]
        key = names.get(f.name, f.name)
        if (only is None or f.name in only) and key in values:
            kwargs[f.name] = _typed(getattr(default, f.name), values[key])
    return cls(**kwargs)


def _typed(default: Any, value: Any) -> Any:
    """``value`` as the type of ``default`` (a params file's 1 for a double field is 1.0)."""
    if isinstance(default, (bool, str)):
        return value
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


@dataclass(frozen=True)
class TrackerConfig:
    """A camera_tracker node: which camera, which network where, and the tracking's parameters."""

    camera: str = "front"
    weights: str = ""  # empty: the shipped light model
    device: str = "auto"
    threads: int = 2
    step: TrackerParams = field(default_factory=TrackerParams)
    tracking: CameraTrackerParams = field(default_factory=CameraTrackerParams)

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> TrackerConfig:
        top = {k: values[k] for k in ("camera", "weights", "device", "threads") if k in values}
        return cls(**top, step=dataclass_from(TrackerParams, values, STEP_PARAMETER, STEP_FIELDS),
                   tracking=dataclass_from(CameraTrackerParams, values))


@dataclass(frozen=True)
class FusionConfig:
    """A fusion node: the cameras and rig, the re-ID network, the rules' and the spatial constraint's
    parameters, the image regions (negative: from the rig) and the first global id."""

    cameras: tuple[str, ...] = ("front", "left", "right")
    rig_file: str = ""  # empty: the shipped WoodScape rig at 1280x720
    weights: str = ""  # empty: the shipped attention-BDBnet
    device: str = "auto"
    threads: int = 2
    first_global_id: int = 1
    regions: tuple[float, float, float] = (-1.0, -1.0, -1.0)  # front_split_u, left_outer_u, right_outer_u
    fusion: FusionParams = field(default_factory=FusionParams)
    spatial: SpatialParams = field(default_factory=SpatialParams)

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> FusionConfig:
        top: dict[str, Any] = {k: values[k] for k in ("rig_file", "weights", "device", "threads", "first_global_id")
                               if k in values}
        if "cameras" in values:
            top["cameras"] = tuple(str(c) for c in values["cameras"])
        if any(k in values for k in REGION_PARAMETERS):
            top["regions"] = tuple(float(values.get(k, -1.0)) for k in REGION_PARAMETERS)
        return cls(**top, fusion=dataclass_from(FusionParams, values), spatial=dataclass_from(SpatialParams, values))
