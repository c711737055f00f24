"""The paired IC difference of two ablation rows, on examples small enough to work out by hand."""

from __future__ import annotations

import math
from dataclasses import fields

import pytest

from surround_reid_ros.lab.evaluation.bootstrap import ic_difference_over_runs, paired_ic_difference, row_differences
from surround_reid_ros.lab.evaluation.metrics import Metrics
from surround_reid_ros.lab.evaluation.report import format_row_order


def scores(idsw: int, matches: int) -> Metrics:
    counts = {f.name: 0 for f in fields(Metrics)}
    return Metrics(**{**counts, "idsw": idsw, "matches": matches, "num_gt": matches})


def test_two_sequences_give_the_three_possible_draws() -> None:
    # a: 1 and 0 switches in 100 matches each; b: 3 and 0. Whole: 0.995 - 0.985 = 0.010.
    # A draw of sequence 0 twice differs by 0.02 (p = 1/4), of sequence 1 twice by 0 (p = 1/4),
    # of one each by 0.01: the 90 % interval is [0, 0.02], and it holds 0: "level".
    a, b = [scores(1, 100), scores(0, 100)], [scores(3, 100), scores(0, 100)]
    difference, low, high = paired_ic_difference(a, b)
    assert difference == pytest.approx(0.01)
    assert (low, high) == pytest.approx((0.0, 0.02))
    order = row_differences({"new": dict(enumerate({"front": m} for m in a)),
                             "old": dict(enumerate({"front": m} for m in b))}, [("new", "old")], ["front"])
    assert order[0].verdict("front") == "level"


def test_a_row_better_on_every_sequence_is_above_and_the_reverse_below() -> None:
    a = [scores(0, 200), scores(1, 300), scores(0, 150)]
    b = [scores(4, 200), scores(6, 300), scores(2, 150)]
    rows = {"new": {f"s{i}": {"front": m, "left": m} for i, m in enumerate(a)},
            "old": {f"s{i}": {"front": m, "left": n} for i, (m, n) in enumerate(zip(b, a, strict=True))}}
    (forward,) = row_differences(rows, [("new", "old"), ("new", "missing row")], ["front", "left"])
    assert forward.verdict("front") == "above" and forward.per_camera["front"][1] > 0
    assert forward.per_camera["left"] == (0.0, 0.0, 0.0) and forward.verdict("left") == "level"
    (backward,) = row_differences(rows, [("old", "new")], ["front", "left"])
    assert backward.verdict("front") == "below"
    assert backward.per_camera["front"][0] == pytest.approx(-forward.per_camera["front"][0])
    text = format_row_order([forward, backward], "order", cameras=["front", "left"])
    assert "new minus old" in text and "above" in text and "below" in text and "90 % interval" in text
    assert forward.to_dict()["IC_front"]["verdict"] == "above"


def test_more_matches_under_the_same_switches_is_level() -> None:
    # every draw favours a by a few matches' worth (IC 0.99500 against 0.99495), far below one switch
    a, b = [scores(5, 1000), scores(5, 1000)], [scores(5, 990), scores(5, 990)]
    (order,) = row_differences({"a": {f"s{i}": {"front": m} for i, m in enumerate(a)},
                                "b": {f"s{i}": {"front": m} for i, m in enumerate(b)}}, [("a", "b")], ["front"])
    difference, low, high = order.per_camera["front"]
    assert 0 < low <= difference <= high < order.resolution["front"] == pytest.approx(1 / 1980)
    assert order.verdict("front") == "level" and order.to_dict()["IC_front"]["one_switch"] == pytest.approx(1 / 1980)


def test_a_camera_without_matches_has_no_difference() -> None:
    rows = {"new": {"s0": {"front": scores(0, 10)}}, "old": {"s0": {}}}
    (order,) = row_differences(rows, [("new", "old")], ["front"])
    assert all(math.isnan(v) for v in order.per_camera["front"])
    assert order.verdict("front") == "level" and order.to_dict()["IC_front"]["difference"] is None
    assert format_row_order([order], "order", cameras=["front"]).splitlines()[-1].split()[-1] == "-"
    with pytest.raises(ValueError, match="different numbers of sequences"):
        paired_ic_difference([scores(0, 1)] * 2, [scores(0, 1)])


def test_several_networks_a_row_carry_the_seed_spread() -> None:
    # one sequence, so only the networks are drawn again: row a's two networks score 1.00 and 0.90,
    # row b's one 0.95. Pooled, a is level with b; a draw of a's good network twice is +0.05
    # (p = 1/4), one of each 0, the bad one twice -0.05: the interval is [-0.05, +0.05].
    good, bad, mid = scores(0, 100), scores(10, 100), scores(5, 100)
    difference, low, high = ic_difference_over_runs([[good], [bad]], [[mid]])
    assert difference == pytest.approx(0.0)
    assert (low, high) == pytest.approx((-0.05, 0.05))
    # networks that agree add nothing: the same interval as one network
    a, b = [scores(1, 100), scores(0, 120)], [scores(3, 100), scores(2, 120)]
    assert ic_difference_over_runs([a, a, a], [b, b]) == pytest.approx(paired_ic_difference(a, b))
    # rows given as lists of runs
    rows = {"new": [{"s0": {"front": good}}, {"s0": {"front": bad}}], "old": {"s0": {"front": mid}}}
    (order,) = row_differences(rows, [("new", "old")], ["front"])
    assert order.per_camera["front"] == pytest.approx((0.0, -0.05, 0.05))
    with pytest.raises(ValueError, match="without a run"):
        ic_difference_over_runs([], [b])
