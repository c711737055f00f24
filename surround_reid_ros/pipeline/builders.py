"""A camera tracker or a fusion engine from its config: what the nodes, the offline runs and the
tests construct, the same way."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from surround_reid_ros.core.checkpoints import resolve_device
from surround_reid_ros.core.fusion.engine import FusionEngine
from surround_reid_ros.core.fusion.interface import FeatureSource
from surround_reid_ros.core.fusion.regions import CameraRegions, regions_from_rig
from surround_reid_ros.core.geometry.rig import Rig, load_rig
from surround_reid_ros.core.tracking.camera_tracker import CameraTracker, CameraTrackerParams
from surround_reid_ros.core.tracking.siamrpn_params import TrackerParams
from surround_reid_ros.pipeline.config import REGION_PARAMETERS, FusionConfig, TrackerConfig

TrackerFactory = Callable[[CameraTrackerParams, TrackerParams], CameraTracker]


def camera_tracker_factory(weights: str | Path | None = None, device: str = "cpu") -> TrackerFactory:
    """Camera trackers that share one SiamRPN++ model (loaded once; a tracker keeps its targets'
    kernels, the model holds no state of theirs)."""
    from surround_reid_ros.core.tracking.siamrpn_tracker import SiamRPNTracker
    from surround_reid_ros.core.tracking.weights import load_tracker_model

    device = resolve_device(device)
    model = load_tracker_model(weights or None, device)

    def make(tracking: CameraTrackerParams, step: TrackerParams | None = None) -> CameraTracker:
        return CameraTracker(SiamRPNTracker(model, step or TrackerParams(), device=device), tracking)

    return make


def build_camera_tracker(config: TrackerConfig) -> CameraTracker:
    """The camera_tracker node's tracker (torch's thread count is the caller's: it is per process)."""
    return camera_tracker_factory(config.weights, config.device)(config.tracking, config.step)


def rig_of(config: FusionConfig) -> Rig:
    """The rig a config names (empty rig_file: the shipped WoodScape rig at 1280x720)."""
    return Rig.from_yaml(config.rig_file) if config.rig_file else load_rig((1280, 720))


def regions_of(config: FusionConfig, rig: Rig) -> CameraRegions:
    """The image regions of the config, each negative one computed from the rig's overlap."""
    computed = regions_from_rig(rig)
    given = dict(zip(REGION_PARAMETERS, config.regions, strict=True))
    return replace(computed, **{k: v for k, v in given.items() if v >= 0})


def build_feature_extractor(config: FusionConfig):
    """The re-ID network of the config, or None when the fusion compares no appearance."""
    if not config.fusion.use_appearance:
        return None
    from surround_reid_ros.core.reid.extractor import FeatureExtractor

    return FeatureExtractor(config.weights or None, device=resolve_device(config.device))


def build_fusion_engine(config: FusionConfig, rig: Rig | None = None, features: FeatureSource | None = None,
                        first_id: int | None = None) -> FusionEngine:
    """The fusion node's engine: ``rig`` and ``features`` when the caller has them already (a node
    that loaded the rig to check its cameras, an offline run that memoises features), else made
    from the config; ``first_id`` when the node chose it (``first_global_id: 0``: from the clock)."""
    rig = rig if rig is not None else rig_of(config)
    return FusionEngine(rig, features, config.fusion, regions_of(config, rig), config.spatial,
                        first_id=first_id if first_id is not None else config.first_global_id)
