"""The scorer against py-motmetrics on random synthetic sequences: CLEAR-MOT counts, MOTA, Frag, IDF1.

motmetrics 1.4.0's ``distances.iou_matrix`` uses ``np.asfarray`` (gone in NumPy 2), so the distance
matrices (1 - IoU, NaN below IoU 0.5) are built here from its ``distances.boxiou``, an IoU
implementation independent of ours. Our ``carry="last_known"`` is the motmetrics keep rule.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from surround_reid_ros.lab.evaluation import FrameData, evaluate, sort_frames
from surround_reid_ros.lab.evaluation.metrics import Metrics
from surround_reid_ros.lab.evaluation.mot_files import read_mot_sequence, write_mot_file

mm = pytest.importorskip("motmetrics")

MM_METRICS = ["num_frames", "num_objects", "num_predictions", "num_matches", "num_switches", "num_false_positives",
              "num_misses", "num_fragmentations", "mota", "idtp", "idfp", "idfn", "idf1", "num_unique_objects"]
SEEDS = range(6)


def synthetic_frames(seed: int, camera: str = "mot", frames: int = 60, tracks: int = 8, drop: float = 0.08,
                     jitter: float = 0.08, new_id: float = 0.03, swap: float = 0.03, false_alarms: float = 0.7,
                     annotation_gaps: bool = True) -> list[FrameData]:
    """Boxes that drift and cross in a small area, with a tracker that drops, jitters, switches and hallucinates."""
    rng = np.random.default_rng(seed)
    fresh = itertools.count(1000)
    birth = rng.integers(0, frames // 2, tracks)
    death = np.minimum(birth + rng.integers(frames // 4, frames, tracks), frames)
    gap_start = np.where(rng.random(tracks) < 0.4, rng.integers(0, frames, tracks), -100) if annotation_gaps \
        else np.full(tracks, -100)
    position = rng.uniform([0, 0], [300, 80], (tracks, 2))
    velocity = rng.normal(0, 3, (tracks, 2))
    size = rng.uniform([30, 20], [60, 40], (tracks, 2))
    output_id = list(range(1, tracks + 1))
    ghosts = [500, 501, 502]  # false alarms that come back under the same id
    out = []
    for t in range(frames):
        position += velocity + rng.normal(0, 1.0, position.shape)
        alive = [k for k in range(tracks) if birth[k] <= t < death[k] and not 0 <= t - gap_start[k] < 4]
        if len(alive) >= 2 and rng.random() < swap:
            a, b = rng.choice(alive, 2, replace=False)
            output_id[a], output_id[b] = output_id[b], output_id[a]
        gt, pred = [], []
        for k in alive:
            if rng.random() < new_id:
                output_id[k] = next(fresh)
            corner = position[k]
            gt_box = np.array([*corner, *(corner + size[k])])
            gt.append((k + 1, gt_box))
            if rng.random() >= drop:
                noise = rng.normal(0, 6.0 if rng.random() < jitter else 1.5, 4)
                pred.append((output_id[k], gt_box + noise))
        for ghost in rng.choice(ghosts, min(rng.poisson(false_alarms), len(ghosts)), replace=False):
            anchor = gt[rng.integers(len(gt))][1] if gt and rng.random() < 0.5 else rng.uniform(0, 300, 4)
            corner = anchor[:2] + rng.normal(0, 6, 2)
            pred.append((int(ghost), np.array([*corner, *(corner + rng.uniform(20, 60, 2))])))
        out.append(FrameData.from_objects(camera, t, gt, pred))
    return out


def xywh(boxes: np.ndarray) -> np.ndarray:
    return np.column_stack([boxes[:, :2], boxes[:, 2:] - boxes[:, :2]])


def accumulate(frames: list[FrameData]) -> mm.MOTAccumulator:
    acc = mm.MOTAccumulator(auto_id=False)
    for index, frame in enumerate(sort_frames(frames)):
        iou = mm.distances.boxiou(xywh(frame.gt_boxes)[:, None], xywh(frame.pred_boxes)[None, :])
        iou = np.asarray(iou, dtype=float).reshape(len(frame.gt_ids), len(frame.pred_ids))
        acc.update(frame.gt_ids, frame.pred_ids, np.where(iou >= 0.5, 1.0 - iou, np.nan), frameid=index)
    return acc


def assert_agrees(ours: Metrics, row: dict[str, float]) -> None:
    assert ours.num_gt == row["num_objects"]
    assert ours.num_pred == row["num_predictions"]
    assert ours.matches == row["num_matches"] + row["num_switches"]  # motmetrics' num_matches excludes switches
    assert (ours.idsw, ours.fp, ours.fn) == (row["num_switches"], row["num_false_positives"], row["num_misses"])
    assert ours.frag == row["num_fragmentations"]
    assert ours.mota == pytest.approx(row["mota"], abs=1e-12)
    assert (ours.idtp, ours.idfp, ours.idfn) == (row["idtp"], row["idfp"], row["idfn"])
    assert ours.idf1 == pytest.approx(row["idf1"], abs=1e-9)


def summary(acc: mm.MOTAccumulator) -> dict[str, float]:
    return mm.metrics.create().compute(acc, metrics=MM_METRICS, name="seq").loc["seq"].to_dict()


@pytest.mark.parametrize("seed", SEEDS)
def test_single_camera_agrees_with_motmetrics(seed: int) -> None:
    frames = synthetic_frames(seed)
    ours = evaluate(frames, mode="local", carry="last_known").overall
    row = summary(accumulate(frames))
    assert_agrees(ours, row)
    assert ours.frames == row["num_frames"] and ours.num_gt_ids == row["num_unique_objects"]
    # The sequence exercises what is compared.
    assert ours.idsw >= 3 and ours.fp >= 10 and ours.fn >= 10 and ours.frag >= 2 and ours.idtp < ours.matches


@pytest.mark.parametrize("seed", SEEDS)
def test_last_frame_carry_agrees_when_no_track_has_a_gap(seed: int) -> None:
    frames = synthetic_frames(seed, drop=0.0, jitter=0.0, false_alarms=0.0, annotation_gaps=False)
    ours = evaluate(frames, mode="local", carry="last_frame").overall
    assert ours.fn == 0  # every target matched in every frame: no gap, so the two keep rules coincide
    assert_agrees(ours, summary(accumulate(frames)))
    assert ours.idsw >= 2


def three_cameras(seed: int) -> list[FrameData]:
    """Three cameras' sequences over the same stamps and the same gt-id namespace."""
    return [frame for offset, camera in enumerate(("front", "left", "right"))
            for frame in synthetic_frames(10 * seed + offset, camera=camera, frames=40, tracks=6)]


@pytest.mark.parametrize("seed", range(3))
def test_local_mode_per_camera_and_overall_agree_with_motmetrics(seed: int) -> None:
    frames = three_cameras(seed)
    result = evaluate(frames, mode="local", carry="last_known")
    cameras = sorted(result.per_camera)
    accs = [accumulate([f for f in frames if f.camera == camera]) for camera in cameras]
    table = mm.metrics.create().compute_many(accs, metrics=MM_METRICS, names=cameras, generate_overall=True)
    for camera in cameras:
        assert_agrees(result.per_camera[camera], table.loc[camera].to_dict())
    assert_agrees(result.overall, table.loc["OVERALL"].to_dict())  # identities are (camera, id) here


@pytest.mark.parametrize("seed", range(3))
def test_global_idf1_pools_identities_across_cameras(seed: int) -> None:
    frames = three_cameras(seed)
    ours = evaluate(frames, mode="global").overall
    row = summary(accumulate(frames))  # one accumulator over every camera's frames: ids pooled
    assert (ours.idtp, ours.num_gt, ours.num_pred) == (row["idtp"], row["num_objects"], row["num_predictions"])
    assert ours.idf1 == pytest.approx(row["idf1"], abs=1e-9)
    assert ours.idf1 != pytest.approx(evaluate(frames, mode="local").overall.idf1)


@pytest.mark.filterwarnings("ignore:Operation with tuple is deprecated")  # inside motmetrics' loader
def test_mot_files_round_trip_and_read_like_motmetrics(tmp_path: Path) -> None:
    frames = synthetic_frames(7)
    gt_path = write_mot_file(tmp_path / "gt.txt", frames, "gt")
    pred_path = write_mot_file(tmp_path / "pred.txt", frames, "pred")
    with gt_path.open("a") as handle:  # rows with the consider flag 0 must be ignored by both readers
        handle.write("3,999,0,0,50,50,0,1,1.0\n10,998,10,10,40,40,0,1,0.5\n")
    back = read_mot_sequence(gt_path, pred_path)
    non_empty = [f for f in frames if len(f.gt_ids) or len(f.pred_ids)]  # a file has no row for an empty frame
    assert len(non_empty) < len(frames)
    assert evaluate(back, carry="last_known").to_dict() == evaluate(non_empty, carry="last_known").to_dict()

    gt_df = mm.io.loadtxt(gt_path, fmt="mot15-2D", min_confidence=1)
    pred_df = mm.io.loadtxt(pred_path, fmt="mot15-2D")
    by_stamp = {f.stamp_ns: f for f in back}
    for df, ids_of, boxes_of in ((gt_df, "gt_ids", "gt_boxes"), (pred_df, "pred_ids", "pred_boxes")):
        for frame_id, rows in df.groupby(level="FrameId"):
            frame = by_stamp[int(frame_id)]
            assert rows.index.get_level_values("Id").astype(int).tolist() == getattr(frame, ids_of).tolist()
            # motmetrics' loader moves boxes by -1 px (Matlab convention); ours keeps the file's numbers
            expected = rows[["X", "Y", "Width", "Height"]].to_numpy() + np.array([1, 1, 0, 0])
            assert np.allclose(xywh(getattr(frame, boxes_of)), expected, rtol=0, atol=1e-9)
        assert sum(len(getattr(f, ids_of)) for f in back) == len(df)


def test_eval_command_on_mot_files_agrees_with_motmetrics(tmp_path: Path) -> None:
    """`surround-reid eval --mot-gt --mot-pred` prints and writes what py-motmetrics computes."""
    import json

    from conftest import run_cli

    frames = synthetic_frames(11)
    gt, pred = write_mot_file(tmp_path / "gt.txt", frames, "gt"), write_mot_file(tmp_path / "pred.txt", frames, "pred")
    out = tmp_path / "scores.json"
    result = run_cli("eval", "--mot-gt", gt, "--mot-pred", pred, "--carry", "last_known", "--json", out)
    assert result.returncode == 0, result.stderr
    ours = json.loads(out.read_text())["mot"]["overall"]
    row = summary(accumulate(sort_frames(frames)))
    assert ours["idsw"] == row["num_switches"] and ours["fp"] == row["num_false_positives"]
    assert ours["fn"] == row["num_misses"]
    assert ours["mota"] == pytest.approx(row["mota"], abs=1e-9) and ours["idf1"] == pytest.approx(row["idf1"], abs=1e-9)
