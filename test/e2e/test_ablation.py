"""The single-camera ablation runs end to end on a tiny test split and prints the paper's layout."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from surround_reid_ros.core.geometry.rig import load_rig
from surround_reid_ros.core.tracking.camera_tracker import CameraTrackerParams
from surround_reid_ros.lab.experiments.bytetrack import ByteTracker
from surround_reid_ros.lab.experiments.tracker_ablation import (
    PAPER_TABLE2,
    ablate_single_camera,
    run_variant,
    table_row,
)
from surround_reid_ros.lab.simulation.sequence import simulate_sequence
from surround_reid_ros.pipeline.builders import camera_tracker_factory


def test_ablation_on_a_tiny_split(tmp_path: Path) -> None:
    bag = tmp_path / "bench" / "test" / "crossing_tiny"
    simulate_sequence(bag, "crossing", seed=2, duration=0.5, progress=False)
    peer = run_variant(ByteTracker, [bag])
    assert set(peer) == {"front", "left", "right"}
    assert sum(m.num_gt for m in peer.values()) > 0
    make = camera_tracker_factory()
    ours = run_variant(lambda: make(CameraTrackerParams()), [bag])
    assert sum(m.matches for m in ours.values()) > 0  # the shipped tracker follows something
    text = ablate_single_camera(tmp_path / "bench", progress=False, json_path=tmp_path / "t.json",
                                plot_path=tmp_path / "t.png")
    numbers = json.loads((tmp_path / "t.json").read_text())
    assert numbers["test_sequences"] == ["crossing_tiny"]
    assert set(numbers["table1"]) == {"Default", "+IoU_T+C_T", "+IoU_R+C_R", "ByteTrack (peer)"}
    assert numbers["table2"]["N=4"]["paper IC_front"] == 0.94
    ours_only = {name: {k: v for k, v in row.items() if not k.startswith("paper")}
                 for name, row in [*numbers["table1"].items(), *numbers["table2"].items()]}
    assert ours_only["N=4"] == ours_only["+IoU_R+C_R"]  # the shipped setting in both tables, measured once
    assert (tmp_path / "t.png").read_bytes()[:4] == b"\x89PNG"
    assert "Table 1" in text and "Table 2" in text and "ByteTrack (peer)" in text and "N=4" in text
    assert "0.940" in text  # the paper's +IoU_R+C_R IC_front, printed beside ours
    # Table 1's row order: one sequence, so every bootstrap draw is that sequence and the
    # interval collapses onto the difference itself
    order = {(d["row"], d["minus"]): d for d in numbers["table1_order"]}
    assert set(order) == {("+IoU_T+C_T", "Default"), ("+IoU_R+C_R", "+IoU_T+C_T"), ("+IoU_R+C_R", "Default"),
                          ("+IoU_R+C_R", "ByteTrack (peer)")}
    full_vs_default = order["+IoU_R+C_R", "Default"]["IC_front"]
    assert full_vs_default["difference"] == pytest.approx(numbers["table1"]["+IoU_R+C_R"]["IC_front"]
                                                          - numbers["table1"]["Default"]["IC_front"])
    assert full_vs_default["low"] == pytest.approx(full_vs_default["difference"]) == full_vs_default["high"]
    assert "Table 1's row order" in text and "+IoU_R+C_R minus ByteTrack (peer)" in text
    order2 = {(d["row"], d["minus"]): d for d in numbers["table2_order"]}  # the paper's: up to N = 4, then down
    assert set(order2) == {("N=2", "N=0"), ("N=3", "N=2"), ("N=4", "N=3"), ("N=4", "N=5")}
    assert order2["N=2", "N=0"]["IC_left"]["difference"] == pytest.approx(
        numbers["table2"]["N=2"]["IC_left"] - numbers["table2"]["N=0"]["IC_left"])
    assert "Table 2's row order" in text and "N=4 minus N=5" in text
    # how often each gate re-initialised a template: never without a gate, and for every camera
    updates = numbers["template_updates"]
    assert set(updates) == set(numbers["table1"]) - {"ByteTrack (peer)"} | set(numbers["table2"])
    assert all(updates["Default"][cam]["updates"] == 0 for cam in ("front", "left", "right"))
    assert all(by["track_frames"] >= by["updates"] >= 0 for row in updates.values() for by in row.values())
    assert sum(by["track_frames"] for by in updates["+IoU_R+C_R"].values()) > 0
    assert updates["N=4"] == updates["+IoU_R+C_R"] and "template updates per 1,000 track-frames" in text

    # Table 1 alone on the train split: the same bag there gives the same rows, and no Table 2
    (tmp_path / "bench" / "train").mkdir()
    (tmp_path / "bench" / "train" / "crossing_tiny").symlink_to(bag)
    # ... in two processes, each (row, sequence) a job: the numbers do not depend on how many
    text1 = ablate_single_camera(tmp_path / "bench", progress=False, json_path=tmp_path / "t1.json",
                                 plot_path=tmp_path / "t1.png", split="train", tables=(1,), jobs=2)
    train = json.loads((tmp_path / "t1.json").read_text())
    assert train["split"] == "train" and train["train_sequences"] == ["crossing_tiny"]
    assert train["table1"] == numbers["table1"] and train["table2"] == {} and train["table2_order"] == []
    assert train["template_updates"] == {name: numbers["template_updates"][name] for name in train["table1"]
                                         if name != "ByteTrack (peer)"}
    assert "train split" in text1 and "Table 2" not in text1
    assert (tmp_path / "t1.png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(ValueError, match="subset"):
        ablate_single_camera(tmp_path / "bench", progress=False, tables=(3,))

    # a base moves every row: Table 2 with the tracker's boxes alone, each row as its own run would score it
    text2 = ablate_single_camera(tmp_path / "bench", progress=False, json_path=tmp_path / "t2.json",
                                 tables=(2,), base=[("detection_weight", 0.0)])
    moved = json.loads((tmp_path / "t2.json").read_text())
    assert moved["base"] == {"detection_weight": 0.0} and numbers["base"] == {}
    assert "every row with detection_weight=0.0" in text2 and "Table 1" not in text2
    alone = run_variant(lambda: make(CameraTrackerParams(detection_weight=0.0, n_occluded=2)), [bag])
    assert moved["table2"]["N=2"] == table_row("N=2", alone, PAPER_TABLE2[2])[1]
    # a base the plain gate's row overrides with its own thresholds: the title and the JSON say so
    text3 = ablate_single_camera(tmp_path / "bench", progress=False, json_path=tmp_path / "t3.json",
                                 tables=(1,), base=[("t2", 0.8)])
    assert "every row with t2=0.8; +IoU_T+C_T keeps its own t2=0.99" in text3
    assert json.loads((tmp_path / "t3.json").read_text())["base_not_applied"] == {"+IoU_T+C_T": ["t2"]}
    assert moved["base_not_applied"] == {}


def test_multi_camera_ablation_on_a_tiny_split(tmp_path: Path) -> None:
    from surround_reid_ros.core.reid.extractor import FeatureExtractor
    from surround_reid_ros.core.reid.weights import BASELINE
    from surround_reid_ros.lab.experiments.fusion_ablation import ablate_multi_camera
    from surround_reid_ros.lab.experiments.fusion_tuning import TrackCache

    bag = tmp_path / "bench" / "test" / "crossing_tiny"
    simulate_sequence(bag, "crossing", seed=2, duration=0.5, progress=False)
    make = camera_tracker_factory()
    features = FeatureExtractor()
    text = ablate_multi_camera(tmp_path / "bench", lambda: make(CameraTrackerParams()), load_rig((1280, 720)),
                               {"attention": features, "bdb": FeatureExtractor(BASELINE)}, progress=False,
                               json_path=tmp_path / "t3.json", plot_path=tmp_path / "t3.png")
    rows = json.loads((tmp_path / "t3.json").read_text())["table3"]
    assert set(rows) == {"Baseline", "+Attention module", "+Attention +Spatial constraint",
                         "+Att +Spatial, no merge", "Spatial constraint only"}
    assert all(0.0 <= row["recall"] <= 1.0 and row["recall"] > 0 for row in rows.values())
    assert rows["+Attention +Spatial constraint"]["paper IC_right"] == 0.97
    assert "Table 3" in text and "hand-over" in text
    order = json.loads((tmp_path / "t3.json").read_text())["table3_order"]
    assert [(d["row"], d["minus"]) for d in order] == [("+Attention module", "Baseline"),
                                                       ("+Attention +Spatial constraint", "+Attention module"),
                                                       ("+Attention +Spatial constraint", "Baseline")]
    for d in order:
        for cam in ("front", "left", "right"):
            cell = d[f"IC_{cam}"]
            if cell["difference"] is not None:
                assert cell["difference"] == pytest.approx(rows[d["row"]][f"IC_{cam}"] - rows[d["minus"]][f"IC_{cam}"])
                assert cell["verdict"] in ("above", "below", "level")
    assert "Table 3's row order" in text
    per_sequence = json.loads((tmp_path / "t3.json").read_text())["per_sequence_ic"]
    assert set(per_sequence) == {"crossing_tiny"} and set(per_sequence["crossing_tiny"]) == set(rows)
    assert "IC over the three cameras per sequence" in text and "crossing_tiny" in text
    # every row has its switch breakdown by kind, in counts
    kinds = json.loads((tmp_path / "t3.json").read_text())["switches_by_kind"]
    assert set(kinds) == set(rows) and all(set(k) == {"conflict", "handover", "same_camera"} for k in kinds.values())
    assert all(isinstance(n, int) and n >= 0 for k in kinds.values() for by in k.values() for n in by.values())
    if any(kinds["+Attention +Spatial constraint"].values()):
        assert "switches by kind" in text
    # and the full method's conflict frames, each with what held the merge back
    blockers = json.loads((tmp_path / "t3.json").read_text())["conflict_blockers"]["+Attention +Spatial constraint"]
    assert sum(blockers.values()) == sum(kinds["+Attention +Spatial constraint"]["conflict"].values())
    assert "Conflict frames by what held the track-to-track step back" in text
    assert (tmp_path / "t3.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # without plain BDB features (a --baseline-weights file that is not there) the Baseline row is left out;
    # with a track cache the second run reads the tracks the first left there, and gets the same rows
    cache = TrackCache(tmp_path / "cache", tracker_key="shipped", features_key="attention")
    ablate_multi_camera(tmp_path / "bench", lambda: make(CameraTrackerParams()), load_rig((1280, 720)),
                        {"attention": features}, progress=False, json_path=tmp_path / "t3_no_bdb.json", cache=cache)

    def no_tracking():
        raise AssertionError("tracked again although the tracks are cached")

    ablate_multi_camera(tmp_path / "bench", no_tracking, load_rig((1280, 720)), {"attention": features},
                        progress=False, json_path=tmp_path / "t3_cached.json", cache=cache)
    no_bdb = json.loads((tmp_path / "t3_no_bdb.json").read_text())["table3"]
    assert set(no_bdb) == set(rows) - {"Baseline"} and cache.tracked == 1
    assert json.loads((tmp_path / "t3_cached.json").read_text())["table3"] == no_bdb
    # ... and the crop features of each network: a source of the same weights that cannot compute
    # any gets the same rows from what the first run kept; plain BDB's go into a file of their own
    kept = sorted(p.name.split("-")[0] for p in (tmp_path / "cache" / "crossing_tiny").glob("features_*.pkl"))
    assert len(kept) == 1

    class KeptOnly:
        weights = features.weights

        def extract(self, image, boxes):
            raise AssertionError("features computed again although the cache has them")

    ablate_multi_camera(tmp_path / "bench", no_tracking, load_rig((1280, 720)), {"attention": KeptOnly()},
                        progress=False, json_path=tmp_path / "t3_kept.json", cache=cache)
    assert json.loads((tmp_path / "t3_kept.json").read_text())["table3"] == no_bdb
    ablate_multi_camera(tmp_path / "bench", no_tracking, load_rig((1280, 720)),
                        {"attention": KeptOnly(), "bdb": FeatureExtractor(BASELINE)}, progress=False, cache=cache)
    assert len(list((tmp_path / "cache" / "crossing_tiny").glob("features_*.pkl"))) == 2
    assert no_bdb["+Attention +Spatial constraint"] == pytest.approx(rows["+Attention +Spatial constraint"])
    # a row measured with several networks pools them: the same network twice gives the same row,
    # the same row order (its draws of networks cannot differ), and each network's row below
    twice = ablate_multi_camera(tmp_path / "bench", no_tracking, load_rig((1280, 720)),
                                {"attention": [features, features]}, progress=False,
                                json_path=tmp_path / "t3_twice.json", cache=cache)
    pooled = json.loads((tmp_path / "t3_twice.json").read_text())
    assert set(pooled["table3"]) == set(no_bdb)
    assert all(pooled["table3"][name] == pytest.approx(row) for name, row in no_bdb.items())
    assert pooled["networks"]["+Attention module"] == 2 and pooled["networks"]["Spatial constraint only"] == 1
    assert [r["IC_left"] for r in pooled["per_network"]["+Attention module"]] == pytest.approx(
        [no_bdb["+Attention module"]["IC_left"]] * 2)
    assert pooled["table3_order"] == json.loads((tmp_path / "t3_cached.json").read_text())["table3_order"]
    assert "each network's row" in twice and "+Attention module [2]" in twice and "2 networks pooled" in twice


def test_the_offline_runs_start_from_the_graph_file(tmp_path: Path) -> None:
    """A value changed in the graph file is changed in the ablations and sweeps: they read the
    camera trackers' and the fusion's sections as the nodes do; trackers that disagree are refused."""
    from surround_reid_ros.core.errors import UserError
    from surround_reid_ros.lab.offline import graph_setting

    shipped = graph_setting()
    assert shipped.tracker.tracking == CameraTrackerParams() and shipped.fusion.fusion.threshold == 0.55
    graph = """
surround_reid_launch:
  ros__parameters:
    namespace: /surround_reid
    nodes: [tracker_front, tracker_left, fusion]
    tracker_front: {type: camera_tracker}
    tracker_left: {type: camera_tracker}
    fusion: {type: fusion}
/**/tracker_*: {ros__parameters: {penalty_k: 0.1, t1: 0.5}}
/surround_reid/tracker_left: {ros__parameters: {camera: left}}
/surround_reid/fusion: {ros__parameters: {threshold: 0.6, ground_sigma_m: 1.0}}
"""
    (tmp_path / "graph.yaml").write_text(graph)
    setting = graph_setting(tmp_path / "graph.yaml")
    assert setting.tracker.step.penalty_k == 0.1 and setting.tracker.tracking.t1 == 0.5
    assert setting.fusion.fusion.threshold == 0.6 and setting.fusion.spatial.ground_sigma_m == 1.0
    (tmp_path / "graph.yaml").write_text(graph + "/surround_reid/tracker_left: {ros__parameters: {t1: 0.6}}\n")
    with pytest.raises(UserError, match="tracker_left sets t1 to another value"):
        graph_setting(tmp_path / "graph.yaml")
    (tmp_path / "graph.yaml").write_text(graph + "/surround_reid/fusion: {ros__parameters: {threshold: high}}\n")
    with pytest.raises(UserError, match="parameter 'threshold': expected double"):
        graph_setting(tmp_path / "graph.yaml")
