"""The OTB-style single-target scoring behind ``eval-tracker``."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from conftest import run_cli
from surround_reid_ros.core.tracking.weights import SHIPPED, load_tracker_model
from surround_reid_ros.lab.experiments.single_target import (
    THRESHOLDS,
    SingleTargetScore,
    TargetSequence,
    bootstrap_auc_interval,
    paired_auc_difference,
    score_tracker,
    siamrpn_factory,
    success_auc,
    target_sequences,
)
from surround_reid_ros.lab.simulation.sequence import simulate_sequence


def moving_box_sequence(name: str, frames: int = 30, step: float = 3.0, hidden: tuple[int, ...] = ()) -> TargetSequence:
    """A textured car-sized patch sliding right over a grey, noisy background, as JPEGs."""
    rng = np.random.default_rng(len(name))
    patch = rng.integers(0, 255, (40, 64, 3), dtype=np.uint8)
    images, boxes = [], []
    for i in range(frames):
        image = np.full((240, 320, 3), 110, np.uint8) + rng.integers(0, 12, (240, 320, 3), dtype=np.uint8)
        x0, y0 = 60 + step * i, 100
        image[y0:y0 + 40, int(x0):int(x0) + 64] = patch
        images.append(cv2.imencode(".jpg", image)[1].tobytes())
        boxes.append(None if i in hidden else np.array([int(x0), y0, int(x0) + 64, y0 + 40], float))
    return TargetSequence(name, images, boxes)


def oracle_factory(sequence: TargetSequence, lose_after: int | None = None):
    """A 'tracker' that reports the ground truth (or nothing from frame ``lose_after`` on)."""
    def make():
        frame = {"i": 0}

        def init(image, box):
            frame["i"] = 0

        def update(image):
            frame["i"] += 1
            if lose_after is not None and frame["i"] >= lose_after:
                return None
            box = sequence.boxes[frame["i"]]
            return box if box is not None else np.zeros(4)

        return init, update
    return make


def test_perfect_tracker_scores_the_otb_maximum_and_hidden_frames_are_not_scored():
    seq = moving_box_sequence("a", hidden=(5, 6))
    score = score_tracker("oracle", oracle_factory(seq), [seq])
    # IoU 1 clears every threshold but the last (IoU > 1): 20 of 21
    assert score.auc == pytest.approx(20 / 21)
    assert score.precision20 == 1.0
    assert score.frames == 29 - 2
    assert score.auc_interval == pytest.approx((20 / 21, 20 / 21))


def test_a_lost_target_scores_zero_in_every_remaining_frame():
    seq = moving_box_sequence("b")
    score = score_tracker("lost", oracle_factory(seq, lose_after=10), [seq])
    assert score.auc == pytest.approx(20 / 21 * 9 / 29)
    assert score.precision20 == pytest.approx(9 / 29)


def test_bootstrap_interval_spans_the_spread_between_sequences():
    good, bad = np.full(50, 0.9), np.zeros(50)
    low, high = bootstrap_auc_interval([good, bad, good, bad])
    point = success_auc(np.concatenate([good, bad, good, bad]))
    assert low < point < high
    assert bootstrap_auc_interval([good, bad, good, bad]) == (low, high)  # seeded
    assert bootstrap_auc_interval([]) != bootstrap_auc_interval([])  # nan: no sequence, no interval
    assert len(THRESHOLDS) == 21


def test_paired_difference_sees_a_small_consistent_lead_that_separate_intervals_hide():
    rng = np.random.default_rng(1)
    hard = [np.full(40, q) for q in rng.uniform(0.1, 0.9, 30)]  # sequences of very different difficulty
    a = SingleTargetScore("a", success_auc(np.concatenate(hard)), 0.0, 1200, 0.0,
                          bootstrap_auc_interval(hard), hard)
    better = [s + 0.06 for s in hard]
    b = SingleTargetScore("b", success_auc(np.concatenate(better)), 0.0, 1200, 0.0,
                          bootstrap_auc_interval(better), better)
    assert b.auc_interval[0] < a.auc_interval[1]  # the two intervals overlap ...
    diff, low, high = paired_auc_difference(b, a)
    assert 0 < low <= diff <= high  # ... but b is ahead on every draw of the same sequences
    assert b.sequences == 30
    with pytest.raises(ValueError):
        paired_auc_difference(a, SingleTargetScore("c", 0.0, 0.0, 0, 0.0, per_sequence=hard[:3]))


def frozen_factory():
    """The baseline any tracker must beat: the box stays where it started."""
    def make():
        box = {}

        def init(image, b):
            box["b"] = np.asarray(b, float)

        def update(image):
            return box["b"]

        return init, update
    return make


@pytest.fixture(scope="module")
def small_benchmark(tmp_path_factory) -> Path:
    """A benchmark folder with one 2-second test sequence (no train split)."""
    root = tmp_path_factory.mktemp("bench")
    simulate_sequence(root / "test" / "overtaken", "overtaken_left", seed=2, duration=2.0, progress=False, threads=1)
    return root


def test_shipped_siamrpn_follows_simulated_vehicles(small_benchmark: Path):
    bag = small_benchmark / "test" / "overtaken"
    def travel(seq: TargetSequence) -> float:
        centres = [(b[:2] + b[2:]) / 2 for b in seq.boxes if b is not None]
        return float(np.linalg.norm(centres[-1] - centres[0]))

    # the vehicles that move across the image: a box left where it started loses them
    sequences = [s for s in target_sequences(bag, min_frames=20) if travel(s) > 80]
    assert sequences, "the scenario has moving vehicles labelled for 20 frames or more"
    ours = score_tracker("siamrpn", siamrpn_factory(load_tracker_model(None)), sequences)
    frozen = score_tracker("frozen", frozen_factory(), sequences)
    assert ours.frames == frozen.frames > 0
    assert ours.auc > frozen.auc + 0.1, (ours, frozen)


def test_eval_tracker_command(small_benchmark: Path):
    # two vehicles of the bag (all 15 cost 45 s more, mostly MIL's)
    result = run_cli("eval-tracker", "--benchmark", small_benchmark, "--opencv", "mil", "--threads", "1",
                     "--weights", SHIPPED, SHIPPED, "--per-sequence", "2")
    assert result.returncode == 0, result.stderr
    rows = [line for line in result.stdout.splitlines() if line.startswith(("SiamRPN++", "OpenCV"))]
    assert len(rows) == 3 and rows[2].startswith("OpenCV MIL"), result.stdout
    assert [row.split()[-7 if i else -3] for i, row in enumerate(rows)] == ["2"] * 3, rows  # the sequences column
    assert "first minus this (90 %)" in result.stdout
    assert "+0.000 (+0.000 to +0.000)" in rows[1]  # one model against itself, on the same draws
    assert " to " in rows[2]  # MIL's paired difference and its interval
    missing = run_cli("eval-tracker", "--benchmark", small_benchmark, "--split", "train")
    assert missing.returncode != 0
    assert "no train sequences under" in missing.stderr and "Traceback" not in missing.stderr
    unknown = run_cli("eval-tracker", "--benchmark", small_benchmark, "--opencv", "tld")
    assert unknown.returncode == 2 and "invalid choice: 'tld'" in unknown.stderr
