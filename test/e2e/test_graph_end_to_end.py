"""The whole graph over DDS on a tiny bag: three camera_tracker nodes and the fusion node, the
shipped weights, global ids scored against the simulator's ground truth. The replay is in
lockstep with the graph's global ids (`play --lockstep`), so the score is the graph's, not the
test machine's speed: every image is answered and none dropped."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from conftest import TRACKERS_AND_FUSION, run_cli
from surround_reid_ros.lab.evaluation.from_bags import frames_for, read_bag_outputs
from surround_reid_ros.lab.evaluation.metrics import evaluate
from surround_reid_ros.ros.topics import (
    CAMERAS,
    DIAGNOSTICS_TOPIC,
    GLOBAL_IDS_TOPIC,
    detections_topic,
    image_topic,
    tracklets_topic,
)


@pytest.fixture(scope="module")
def crossing_bag(tmp_path_factory) -> Path:
    from surround_reid_ros.lab.simulation.sequence import simulate_sequence

    out = tmp_path_factory.mktemp("e2e") / "crossing"
    simulate_sequence(out, "crossing", seed=1, duration=1.5, progress=False)
    return out


def test_graph_gives_one_global_id_per_vehicle(crossing_bag: Path, tmp_path: Path, background) -> None:
    params = tmp_path / "graph.yaml"
    params.write_text(TRACKERS_AND_FUSION)
    launch = background("launch", "launch", "--params", params)
    rec = background("record", "record", tmp_path / "out", "--topics", GLOBAL_IDS_TOPIC, DIAGNOSTICS_TOPIC,
                     *[tracklets_topic(c) for c in CAMERAS], "--quiet")
    launch.wait_for("graph up", timeout=90)
    rec.wait_for(f"recording {GLOBAL_IDS_TOPIC}", timeout=60)
    subscribers = [f"{image_topic(c)}=2" for c in CAMERAS]  # each camera's tracker and the fusion node
    play = run_cli("play", crossing_bag, "--rate", "1.0", "--wait-for-subscribers", "60", "--quiet",
                   "--topics", *[t for c in CAMERAS for t in (image_topic(c), detections_topic(c))],
                   "--subscribers", *subscribers, "--lockstep", GLOBAL_IDS_TOPIC, timeout=180)
    assert play.returncode == 0, play.stderr
    assert f"lockstep on {GLOBAL_IDS_TOPIC}: 135 answered, 0 unanswered" in play.stderr, play.stderr
    time.sleep(1.5)  # every image is answered already; the nodes' next /diagnostics
    assert launch.stop() == 0, launch.output()
    assert rec.stop() == 0

    outputs = read_bag_outputs(tmp_path / "out", crossing_bag)
    frames = frames_for(outputs, "global")
    # images the graph published global ids for (frames_for has every ground-truth image)
    per_camera = {c: sum(cam == c for cam, _ in outputs.global_) for c in CAMERAS}
    assert per_camera == {c: 45 for c in CAMERAS}, per_camera  # 1.5 s at 30 fps per camera, none dropped
    result = evaluate(frames, mode="global")
    overall = result.overall
    # measured here (lockstep, 2026-12-21): IC 1.0, hand-over accuracy 1.0, recall 0.82; without
    # cross-camera association (a new global id for every track) IC was 0.19 on four train sequences
    assert overall.recall > 0.5, overall
    assert overall.handover_accuracy > 0.4, overall  # vehicles keep their id from one camera to the next
    assert overall.ic > 0.5, {c: m.ic for c, m in result.per_camera.items()}
    # the graph's memory over the run, from the nodes' process statuses: one process, four nodes
    from surround_reid_ros.lab.evaluation.diagnostics import memory_over_time, read_diagnostics

    (series,) = memory_over_time(read_diagnostics(tmp_path / "out")).values()
    assert series.pid == launch.popen.pid and len(series.nodes) == 4
    assert 0 < min(series.rss_mib) <= max(series.rss_mib) <= series.peak_mib

    # one implementation: the offline path (the library on the bag, no DDS: what `ablate` and
    # `tune-fusion` run) gives these global ids, frame by frame, up to the ids' numbering
    offline = _offline_global_ids(crossing_bag)
    assert sorted((f.camera, f.stamp_ns) for f in offline) == sorted((f.camera, f.stamp_ns) for f in frames)
    by_frame = {(f.camera, f.stamp_ns): f for f in offline}
    renamed: dict[int, int] = {}
    for f in frames:
        g = by_frame[(f.camera, f.stamp_ns)]
        ours, theirs = np.argsort(f.pred_boxes[:, 0], kind="stable"), np.argsort(g.pred_boxes[:, 0], kind="stable")
        assert np.allclose(f.pred_boxes[ours], g.pred_boxes[theirs], atol=1e-3), (f.camera, f.stamp_ns)
        for a, b in zip(f.pred_ids[ours], g.pred_ids[theirs], strict=True):
            assert renamed.setdefault(int(a), int(b)) == b, (f.camera, f.stamp_ns, a, b)
    assert len(set(renamed.values())) == len(renamed)  # one to one
    assert evaluate(offline, mode="global").overall == overall


def _offline_global_ids(bag: Path) -> list:
    import torch

    from surround_reid_ros.core.fusion.engine import FusionEngine
    from surround_reid_ros.core.fusion.interface import FusionParams
    from surround_reid_ros.core.geometry.rig import load_rig
    from surround_reid_ros.core.reid.extractor import FeatureExtractor
    from surround_reid_ros.core.tracking.camera_tracker import CameraTrackerParams
    from surround_reid_ros.lab.offline import fuse, track_bag
    from surround_reid_ros.pipeline.builders import camera_tracker_factory

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the graph's nodes
    try:
        make = camera_tracker_factory(None)
        frames = track_bag(bag, lambda: make(CameraTrackerParams()))
        return fuse(frames, FusionEngine(load_rig((1280, 720)), FeatureExtractor(None), FusionParams()))
    finally:
        torch.set_num_threads(threads)
