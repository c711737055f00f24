"""`tune-fusion`: settings parse to typed variants, crop features are memoised exactly, and a
sweep replays cached tracks with the numbers a direct track-and-fuse run gives."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from surround_reid_ros.core.errors import UserError
from surround_reid_ros.core.fusion.engine import FusionEngine
from surround_reid_ros.core.fusion.interface import FusionParams
from surround_reid_ros.core.fusion.spatial import SpatialParams
from surround_reid_ros.core.geometry.rig import load_rig
from surround_reid_ros.core.reid.extractor import FeatureExtractor
from surround_reid_ros.core.tracking.camera_tracker import CameraTrackerParams
from surround_reid_ros.lab.evaluation.metrics import evaluate
from surround_reid_ros.lab.experiments import sweep
from surround_reid_ros.lab.experiments.fusion_tuning import (
    SCHEMA,
    WHAT,
    MemoisedFeatures,
    TrackCache,
    make_variants,
    parse_setting,
    tune_fusion,
)
from surround_reid_ros.lab.offline import FrameImage, fuse, track_bag
from surround_reid_ros.lab.simulation.sequence import simulate_sequence
from surround_reid_ros.pipeline.builders import camera_tracker_factory


def test_settings_take_the_fields_types_and_unknown_or_bad_ones_are_user_errors() -> None:
    assert parse_setting("threshold=0.5, 0.6") == ("threshold", [0.5, 0.6])
    name, values = parse_setting("merge_frames=3,5")
    assert name == "merge_frames"
    assert values == [3, 5] and all(type(v) is int for v in values)
    assert parse_setting("rear_overlap=false,yes") == ("rear_overlap", [False, True])
    assert parse_setting("spatial.ground_sigma_m=0.4") == ("spatial.ground_sigma_m", [0.4])
    for bad, says in [("thresold=0.5", "unknown fusion parameter"), ("spatial.nope=1", "unknown"),
                      ("merge_frames=3.5", "is an int"), ("rear_overlap=maybe", "is a bool"),
                      ("threshold", "NAME=VALUE"), ("threshold=", "NAME=VALUE")]:
        with pytest.raises(UserError, match=says):
            parse_setting(bad)


def test_variants_one_factor_at_a_time_or_a_grid_after_the_defaults() -> None:
    settings = [parse_setting("threshold=0.5,0.6"), parse_setting("spatial.ground_sigma_m=0.3,0.7")]
    single = make_variants(settings)
    assert single[0].name == "defaults" and single[0].fusion == FusionParams() and single[0].spatial == SpatialParams()
    # the shipped values (spatial.ground_sigma_m=0.7) are the defaults' row already: not repeated
    assert [v.name for v in single[1:]] == ["threshold=0.5", "threshold=0.6", "spatial.ground_sigma_m=0.3"]
    assert single[3].spatial.ground_sigma_m == 0.3 and single[3].fusion == FusionParams()
    grid = make_variants(settings, grid=True)
    assert len(grid) == 1 + 4
    assert grid[1].name == "threshold=0.5 spatial.ground_sigma_m=0.3"
    assert (grid[1].fusion.threshold, grid[1].spatial.ground_sigma_m) == (0.5, 0.3)
    based = make_variants([parse_setting("threshold=0.3")], base=[("use_appearance", False)])
    assert all(not v.fusion.use_appearance for v in based) and based[1].fusion.threshold == 0.3
    extra = sweep.parse_variants([["use_appearance=false", "spatial.ground_sigma_m=0.4"]], SCHEMA, WHAT)
    joint = make_variants([parse_setting("threshold=0.5")], extra=extra)
    assert [v.name for v in joint] == ["defaults", "threshold=0.5", "use_appearance=False spatial.ground_sigma_m=0.4"]
    assert not joint[2].fusion.use_appearance and joint[2].spatial.ground_sigma_m == 0.4
    assert joint[2].fusion.threshold == FusionParams().threshold


def test_memoised_features_equal_the_extractors_and_decode_only_for_new_boxes() -> None:
    extractor = FeatureExtractor()
    rng = np.random.default_rng(0)
    pixels = rng.integers(0, 255, (720, 1280, 3), dtype=np.uint8)
    decoded = []

    class Frame:
        key = ("front", 123)

        def __call__(self) -> np.ndarray:
            decoded.append(1)
            return pixels

    boxes = np.array([[100.0, 200.0, 300.0, 330.0], [600.0, 300.0, 700.0, 380.0]])
    memo = MemoisedFeatures(extractor)
    first = memo.extract(Frame(), boxes)
    np.testing.assert_allclose(first, extractor.extract(pixels, boxes), atol=1e-5)
    again = memo.extract(Frame(), boxes[::-1])
    np.testing.assert_array_equal(again, first[::-1])
    assert len(decoded) == 1 and memo.computed == 2
    more = memo.extract(Frame(), np.vstack([boxes[:1], [[10.0, 10.0, 90.0, 70.0]]]))
    assert len(decoded) == 2 and memo.computed == 3
    np.testing.assert_array_equal(more[0], first[0])
    # a frame of another stamp is another crop, even with the same box
    other = type("Other", (Frame,), {"key": ("front", 124)})
    memo.extract(other(), boxes[:1])
    assert memo.computed == 4
    # an image without a key (the node's arrays) is passed through
    np.testing.assert_allclose(memo.extract(pixels, boxes), first, atol=1e-5)


def test_a_sweep_replays_cached_tracks_with_the_direct_runs_numbers(tmp_path: Path) -> None:
    bag = tmp_path / "bench" / "train" / "crossing_tiny"
    simulate_sequence(bag, "crossing", seed=2, duration=0.5, progress=False)
    rig = load_rig((1280, 720))
    make = camera_tracker_factory()
    extractor = FeatureExtractor()
    direct = evaluate(fuse(track_bag(bag, lambda: make(CameraTrackerParams())), FusionEngine(rig, extractor)),
                      mode="global")
    variants = make_variants([parse_setting("threshold=0.9"), parse_setting("use_spatial=false")])
    cache = TrackCache(tmp_path / "cache", tracker_key="shipped|1", features_key="attention")
    text = tune_fusion([bag], lambda: make(CameraTrackerParams()), rig, extractor, variants, cache, progress=False,
                       json_path=tmp_path / "sweep.json", plot_path=tmp_path / "sweep.png")
    assert cache.tracked == 1
    numbers = json.loads((tmp_path / "sweep.json").read_text())
    assert list(numbers["rows"]) == ["defaults", "threshold=0.9", "use_spatial=False"]
    assert numbers["rows"]["defaults"]["IC"] == pytest.approx(direct.overall.ic)
    assert numbers["rows"]["defaults"]["IDF1"] == pytest.approx(direct.overall.idf1)
    assert numbers["rows"]["defaults"]["switches"] == direct.overall.idsw
    assert numbers["variants"]["threshold=0.9"]["fusion"]["threshold"] == 0.9
    kinds = numbers["switches_by_kind"]["defaults"]
    assert sum(sum(by.values()) for by in kinds.values()) == direct.overall.idsw
    by_range = numbers["switches_by_range"]["defaults"]
    assert sum(sum(by.values()) for by in by_range.values()) == direct.overall.idsw
    assert sum(numbers["rows"]["defaults"][f"conflict {r}"] for r in ("<10 m", "10-20 m", ">=20 m", "no ground")) \
        == numbers["rows"]["defaults"]["conflict"]
    assert (tmp_path / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "Fusion sweep over 1 sequences" in text and "threshold=0.9" in text and "+0.0000" in text
    (tracks,) = (tmp_path / "cache" / "crossing_tiny").glob("tracks-*.pkl")
    (features,) = (tmp_path / "cache" / "crossing_tiny").glob("features_*.pkl")

    def no_tracking():
        raise AssertionError("tracked again although the tracks are cached")

    cache = TrackCache(tmp_path / "cache", tracker_key="shipped|1", features_key="attention")
    text = tune_fusion([bag], no_tracking, rig, extractor, variants, cache, progress=False,
                       json_path=tmp_path / "again.json", explain=True)
    assert cache.tracked == 0
    again = json.loads((tmp_path / "again.json").read_text())
    assert again["rows"] == numbers["rows"]
    for name, row in again["rows"].items():  # every conflict frame has one reason
        assert sum(again["conflict_blockers"][name].values()) == row["conflict"]
    assert "Conflict frames by what held the track-to-track step back" in text
    # other tracker settings are other tracks: tracked again, the old file replaced; a corrupt file is rebuilt
    cache = TrackCache(tmp_path / "cache", tracker_key="other|1", features_key="attention")
    tune_fusion([bag], lambda: make(CameraTrackerParams()), rig, extractor, variants[:1], cache, progress=False)
    assert cache.tracked == 1 and not tracks.exists() and not features.exists()
    (tracks,) = (tmp_path / "cache" / "crossing_tiny").glob("tracks-*.pkl")
    tracks.write_bytes(b"not a pickle")
    tune_fusion([bag], lambda: make(CameraTrackerParams()), rig, extractor, variants[:1], cache, progress=False)
    assert cache.tracked == 2


def test_frame_image_names_its_frame_and_decodes(tmp_path: Path) -> None:
    import cv2

    _ok, jpeg = cv2.imencode(".jpg", np.full((8, 8, 3), 128, np.uint8))
    image = FrameImage("left", 5, jpeg.tobytes())
    assert image.key == ("left", 5) and image().shape == (8, 8, 3)


def test_switches_are_binned_by_the_vehicles_distance_from_the_car() -> None:
    from surround_reid_ros.lab.evaluation.metrics import SwitchEvent
    from surround_reid_ros.lab.evaluation.tables import FrameData
    from surround_reid_ros.lab.experiments.fusion_tuning import switch_ranges

    rig = load_rig((1280, 720))

    def box_on(xy: tuple[float, float]) -> list[float]:  # a box whose bottom centre is that ground point
        uv, ok = rig["left"].project(np.array([[xy[0], xy[1], 0.0]]))
        assert ok[0]
        u, v = uv[0]
        return [u - 10, v - 15, u + 10, v]

    frame = FrameData("left", 1, np.array([7, 8, 9]), np.array([box_on((-4.0, 3.0)), box_on((-12.0, 4.0)),
                                                                  box_on((-30.0, 3.0))]), np.array([1]),
                      np.array([box_on((-4.0, 3.0))]))
    events = [SwitchEvent("left", 1, gt, 1, 2, "right", "conflict") for gt in (7, 8, 9)]
    events.append(SwitchEvent("left", 1, 9, 1, 2, "left", "same_camera"))
    events.append(SwitchEvent("left", 2, 9, 1, 2, "left", "same_camera"))  # no such frame
    above = FrameData("left", 3, np.array([9]), np.array([[90.0, 85.0, 110.0, 100.0]]), np.array([1]),
                      np.array([[90.0, 85.0, 110.0, 100.0]]))  # the box's bottom above the horizon
    events.append(SwitchEvent("left", 3, 9, 1, 2, "right", "conflict"))
    assert switch_ranges([frame, above], events, rig) == {
        "conflict": {"<10 m": 1, "10-20 m": 1, ">=20 m": 1, "no ground": 1},
        "same_camera": {">=20 m": 1, "no ground": 1}}
