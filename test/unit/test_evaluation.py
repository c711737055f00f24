"""The scorer on hand-built sequences whose every count is worked out by hand, its files and its tables."""

from __future__ import annotations

import json
import math
import random
from pathlib import Path

import numpy as np
import pytest

from surround_reid_ros.core.boxes import iou_matrix
from surround_reid_ros.core.text import format_value
from surround_reid_ros.lab.evaluation import FrameData, evaluate, sort_frames
from surround_reid_ros.lab.evaluation.matching import match_frame
from surround_reid_ros.lab.evaluation.metrics import max_identity_overlap
from surround_reid_ros.lab.evaluation.mot_files import read_mot_file, read_mot_sequence, write_mot_file
from surround_reid_ros.lab.evaluation.report import (
    PAPER_COLUMNS,
    format_metrics_table,
    format_paper_table,
    format_switch_table,
    paper_row,
    plot_results,
)


def box(x: float, width: float = 10.0) -> list[float]:
    """A box of height 10 on y in [0, 10]: IoU between two of them is the 1-D interval IoU on x."""
    return [x, 0.0, x + width, 10.0]


def track(camera: str, stamps: range | list[int], gt_id: int, pred_ids: list[int | None], x: float = 0.0,
          ) -> list[FrameData]:
    """One target at a fixed place; pred_ids[k] is the output id at stamps[k] (None: no output)."""
    return [FrameData.from_objects(camera, t, [(gt_id, box(x))], [] if p is None else [(p, box(x))])
            for t, p in zip(stamps, pred_ids, strict=True)]


# ---------------------------------------------------------------- IoU and matching


def test_iou_matrix_matches_a_scalar_reference() -> None:
    rng = np.random.default_rng(3)
    a = np.sort(rng.uniform(0, 50, (7, 2, 2)), axis=1).transpose(0, 2, 1).reshape(7, 4)[:, [0, 2, 1, 3]]
    b = np.sort(rng.uniform(0, 50, (5, 2, 2)), axis=1).transpose(0, 2, 1).reshape(5, 4)[:, [0, 2, 1, 3]]
    b[0] = [10, 10, 10, 20]  # zero area

    def scalar(p: np.ndarray, q: np.ndarray) -> float:
        w = max(0.0, min(p[2], q[2]) - max(p[0], q[0]))
        h = max(0.0, min(p[3], q[3]) - max(p[1], q[1]))
        union = (p[2] - p[0]) * (p[3] - p[1]) + (q[2] - q[0]) * (q[3] - q[1]) - w * h
        return w * h / union if union > 0 else 0.0

    expected = np.array([[scalar(p, q) for q in b] for p in a])
    assert np.allclose(iou_matrix(a, b), expected, rtol=0, atol=1e-12)
    assert iou_matrix(box(0), box(5))[0, 0] == pytest.approx(5 / 15)
    assert iou_matrix(np.zeros((0, 4)), b).shape == (0, 5)
    assert iou_matrix([[1, 1, 1, 1]], [[1, 1, 1, 1]])[0, 0] == 0.0  # empty union: no overlap, not NaN


# Two gts A=[0,10], B=[4,14] and two outputs p1=[3,13], p2=[1,11]: IoU(A,p1) = IoU(B,p2) = 7/13 >= 0.5,
# but the crossed pairs overlap more (9/11 each), so Hungarian alone prefers A-p2, B-p1.
CROSS_GT = [(1, box(0)), (2, box(4))]
CROSS_PRED = [(11, box(3)), (12, box(1))]


def test_hungarian_alone_prefers_the_crossed_pairs() -> None:
    frame = FrameData.from_objects("front", 0, CROSS_GT, CROSS_PRED)
    plain = match_frame(frame.gt_ids, frame.gt_boxes, frame.pred_ids, frame.pred_boxes, previous={})
    assert frame.pred_ids[plain.pred_index].tolist() == [12, 11]
    assert not plain.kept.any()
    kept = match_frame(frame.gt_ids, frame.gt_boxes, frame.pred_ids, frame.pred_boxes, previous={1: 11, 2: 12})
    assert frame.pred_ids[kept.pred_index].tolist() == [11, 12]
    assert kept.kept.all()
    assert kept.pair_iou == pytest.approx([7 / 13, 7 / 13])


def test_keep_rule_avoids_a_switch_that_pure_hungarian_would_count() -> None:
    first = FrameData.from_objects("front", 0, [(1, box(0)), (2, box(4))], [(11, box(0)), (12, box(4))])
    crossed = FrameData.from_objects("front", 1, CROSS_GT, CROSS_PRED)
    result = evaluate([first, crossed])
    assert result.overall.idsw == 0 and result.overall.ic == 1.0
    assert result.overall.matches == 4


def test_keep_rule_drops_a_pair_whose_overlap_fell_below_the_threshold() -> None:
    first = FrameData.from_objects("front", 0, [(1, box(0))], [(11, box(0)), (12, box(30))])
    # p11 drifted away (IoU 3/17 < 0.5), p12 now sits on the target: a switch.
    second = FrameData.from_objects("front", 1, [(1, box(0))], [(11, box(7)), (12, box(0.5))])
    result = evaluate([first, second])
    assert (result.overall.idsw, result.overall.fp, result.overall.fn) == (1, 2, 0)


def test_hungarian_prefers_more_pairs_over_a_better_single_pair() -> None:
    # A overlaps p1 very well and p2 just enough; B overlaps only p1 (just enough): two pairs beat the
    # single best one (a greedy matcher would take A-p1 and leave B unmatched).
    frame = FrameData.from_objects("front", 0, [(1, box(0)), (2, box(2.5))], [(11, box(0.5)), (12, box(-3))])
    iou = iou_matrix(frame.gt_boxes, frame.pred_boxes)
    assert iou[0, 0] > iou[1, 0] >= 0.5 and iou[0, 1] >= 0.5 and iou[1, 1] < 0.5
    match = match_frame(frame.gt_ids, frame.gt_boxes, frame.pred_ids, frame.pred_boxes, previous={})
    assert frame.pred_ids[match.pred_index].tolist() == [12, 11]


def test_carry_modes_differ_only_after_a_gap() -> None:
    frames = [
        FrameData.from_objects("front", 0, [(1, box(0))], [(11, box(0))]),
        FrameData.from_objects("front", 1, [(1, box(0))], []),  # gt 1 missed: no pair in the last frame
        FrameData.from_objects("front", 2, CROSS_GT, CROSS_PRED),
    ]
    last_known = evaluate(frames, carry="last_known")  # py-motmetrics: keeps 1-11 across the miss
    last_frame = evaluate(frames, carry="last_frame")  # CLEAR-MOT paper: 1-11 is gone, Hungarian gives 1-12
    assert last_known.overall.idsw == 0
    assert last_frame.overall.idsw == 1
    assert last_frame.switches[0].previous_pred_id == 11 and last_frame.switches[0].pred_id == 12
    assert last_known.overall.frag == last_frame.overall.frag == 1


# ---------------------------------------------------------------- CLEAR-MOT counts, IC, IDF1


def test_perfect_tracker() -> None:
    frames = [FrameData.from_objects(cam, t, [(1, box(0)), (2, box(40))], [(7, box(0)), (8, box(40))])
              for cam in ("front", "left") for t in range(5)]
    result = evaluate(frames, mode="local")
    for metrics in [result.overall, *result.per_camera.values()]:
        assert (metrics.ic, metrics.mota, metrics.idf1, metrics.recall, metrics.precision) == (1, 1, 1, 1, 1)
        assert (metrics.idsw, metrics.fp, metrics.fn, metrics.frag) == (0, 0, 0, 0)
    assert result.overall.num_gt == result.overall.matches == 20
    assert result.overall.num_gt_ids == 4  # (camera, id) in local mode
    assert evaluate(frames, mode="global").overall.num_gt_ids == 2


def test_single_id_switch() -> None:
    result = evaluate(track("front", range(4), 1, [7, 7, 8, 8]))
    m = result.overall
    assert (m.idsw, m.matches, m.fp, m.fn) == (1, 4, 0, 0)
    assert m.ic == pytest.approx(1 - 1 / 4)
    assert m.mota == pytest.approx(1 - 1 / 4)
    assert (m.idtp, m.idfp, m.idfn) == (2, 2, 2)
    assert m.idf1 == pytest.approx(2 * 2 / (4 + 4))
    event = result.switches[0]
    assert (event.camera, event.stamp_ns, event.gt_id, event.previous_pred_id, event.pred_id) == ("front", 2, 1, 7, 8)


def test_switching_back_counts_twice() -> None:
    m = evaluate(track("front", range(3), 1, [7, 8, 7])).overall
    assert m.idsw == 2
    assert m.ic == pytest.approx(1 - 2 / 3)
    assert m.idf1 == pytest.approx(2 * 2 / 6)


def test_switch_is_remembered_across_a_miss() -> None:
    m = evaluate(track("front", range(4), 1, [7, None, 8, 8])).overall
    assert (m.idsw, m.fn, m.frag) == (1, 1, 1)
    assert m.ic == pytest.approx(1 - 1 / 3)


def test_fragment_without_switch() -> None:
    m = evaluate(track("front", range(5), 1, [7, 7, None, 7, 7])).overall
    assert (m.frag, m.idsw, m.fn, m.matches) == (1, 0, 1, 4)
    assert m.ic == 1.0
    assert m.recall == pytest.approx(4 / 5)
    assert m.mota == pytest.approx(1 - 1 / 5)
    assert m.idf1 == pytest.approx(2 * 4 / (5 + 4))


def test_fragments_only_count_frames_where_the_target_is_annotated() -> None:
    not_annotated = track("front", [0, 1, 3, 4], 1, [7, 7, 7, 7])  # gt absent at stamp 2
    assert evaluate(not_annotated).overall.frag == 0
    missed_at_start_and_end = track("front", range(6), 1, [None, 7, None, None, 7, None])
    m = evaluate(missed_at_start_and_end).overall
    assert (m.frag, m.fn) == (1, 4)  # only the gap between two tracked stretches is a fragmentation


def test_false_positive() -> None:
    frames = [FrameData.from_objects("front", t, [(1, box(0))], [(7, box(0))] + ([(9, box(50))] if t == 1 else []))
              for t in range(4)]
    m = evaluate(frames).overall
    assert (m.fp, m.fn, m.idsw, m.num_pred) == (1, 0, 0, 5)
    assert m.precision == pytest.approx(4 / 5)
    assert m.mota == pytest.approx(1 - 1 / 4)
    assert m.idf1 == pytest.approx(2 * 4 / (4 + 5))


def test_missed_detection_and_a_misplaced_box() -> None:
    frames = track("front", range(4), 1, [7, None, 7, 7])
    frames[3] = FrameData.from_objects("front", 3, [(1, box(0))], [(7, box(6))])  # IoU 4/16: not a match
    m = evaluate(frames).overall
    assert (m.fn, m.fp, m.matches, m.idsw) == (2, 1, 2, 0)
    assert m.recall == pytest.approx(2 / 4)
    assert m.mota == pytest.approx(1 - 3 / 4)


def test_iou_threshold_is_a_parameter() -> None:
    frames = [FrameData.from_objects("front", 0, [(1, box(0))], [(7, box(4))])]  # IoU 6/14 = 0.43
    assert evaluate(frames).overall.matches == 0
    assert evaluate(frames, iou_threshold=0.4).overall.matches == 1
    with pytest.raises(ValueError, match="iou_threshold"):
        evaluate(frames, iou_threshold=0.0)
    with pytest.raises(ValueError, match="mode"):
        evaluate(frames, mode="both")  # type: ignore[arg-type]


def test_identity_overlap_is_the_best_one_to_one_matching() -> None:
    # Greedy on the largest count (1-a: 5) would give 5 + 1; the optimum pairs 1-b and 2-a: 4 + 4.
    assert max_identity_overlap({(1, "a"): 5, (1, "b"): 4, (2, "a"): 4, (2, "c"): 1}) == 8
    assert max_identity_overlap({}) == 0


# ---------------------------------------------------------------- cameras: local vs global, hand-overs


def left_then_front(front_id: int) -> list[FrameData]:
    """Vehicle 1 leaves the left camera (output 5) and enters the front camera (output front_id)."""
    return track("left", range(3), 1, [5, 5, 5]) + track("front", range(3, 6), 1, [front_id] * 3)


def test_hand_over_with_a_new_id_is_a_switch_only_in_global_mode() -> None:
    local = evaluate(left_then_front(9), mode="local")
    world = evaluate(left_then_front(9), mode="global")
    assert local.overall.idsw == 0 and local.overall.ic == 1.0
    assert world.overall.idsw == 1
    assert world.per_camera["front"].idsw == 1 and world.per_camera["left"].idsw == 0
    assert world.per_camera["front"].ic == pytest.approx(1 - 1 / 3)
    assert world.overall.ic == pytest.approx(1 - 1 / 6)
    assert world.switches[0].previous_camera == "left" and world.switches[0].camera == "front"
    # The matching is the same in both modes; IDF1 pools identities across cameras only in global mode.
    assert (local.overall.fp, local.overall.fn) == (world.overall.fp, world.overall.fn) == (0, 0)
    assert local.overall.idf1 == 1.0
    assert world.overall.idf1 == pytest.approx(2 * 3 / 12)
    assert world.per_camera["front"].idf1 == 1.0


def test_hand_over_accuracy() -> None:
    good = evaluate(left_then_front(5))
    bad = evaluate(left_then_front(9))
    assert (good.overall.handovers, good.overall.handovers_correct, good.overall.handover_accuracy) == (1, 1, 1.0)
    assert (bad.overall.handovers, bad.overall.handovers_correct, bad.overall.handover_accuracy) == (1, 0, 0.0)
    assert bad.per_camera["front"].handovers == 1 and bad.per_camera["left"].handovers == 0  # counted on arrival
    assert good.overall.idsw == 0
    assert math.isnan(evaluate(track("left", range(3), 1, [5, 5, 5])).overall.handover_accuracy)
    # The hand-over does not depend on the mode, and a missed frame in between does not hide it.
    gap = track("left", range(3), 1, [5, 5, None]) + track("front", range(3, 5), 1, [5, 5])
    assert evaluate(gap, mode="local").overall.handovers_correct == 1


def test_round_trip_through_three_cameras() -> None:
    frames = (track("left", range(2), 1, [5, 5]) + track("front", range(2, 4), 1, [5, 6])
              + track("right", range(4, 6), 1, [6, 6]))
    m = evaluate(frames).overall
    assert (m.handovers, m.handovers_correct) == (2, 2)  # left->front kept 5, front->right kept 6
    assert m.idsw == 1  # the switch happened inside the front camera: not a hand-over error


def test_simultaneous_views_with_different_ids_switch_every_frame_in_global_mode() -> None:
    frames = track("front", range(2), 1, [5, 5]) + track("left", range(2), 1, [6, 6])
    world = evaluate(frames, mode="global")  # order: front@0, left@0, front@1, left@1
    assert world.overall.idsw == 3 and world.overall.handovers == 3 and world.overall.handovers_correct == 0
    assert evaluate(frames, mode="local").overall.idsw == 0


def test_frame_order_does_not_matter_and_duplicates_are_refused() -> None:
    frames = left_then_front(9) + track("right", range(6), 2, [3, 3, 4, 4, None, 4], x=50)
    shuffled = frames[:]
    random.Random(0).shuffle(shuffled)
    assert evaluate(shuffled).to_dict() == evaluate(frames).to_dict()
    assert [f.key for f in sort_frames(shuffled)] == sorted(f.key for f in frames)
    with pytest.raises(ValueError, match="two frames for camera 'left' at stamp 1"):
        evaluate([*frames, frames[1]])


def test_to_dict_is_strict_json() -> None:
    result = evaluate([*left_then_front(9), FrameData.from_objects("right", 0)])
    data = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    assert data["mode"] == "global" and data["carry"] == "last_frame"
    assert data["per_camera"]["right"]["ic"] is None  # nothing matched: NaN becomes None
    assert data["per_camera"]["right"]["frames"] == 1
    assert data["per_camera"]["front"]["idsw"] == 1
    assert data["overall"]["ic"] == pytest.approx(1 - 1 / 6)
    assert set(data["per_camera"]) == {"front", "left", "right"}


def test_frame_data_is_checked() -> None:
    with pytest.raises(ValueError, match="ids repeat"):
        FrameData.from_objects("front", 0, [(1, box(0)), (1, box(20))])
    with pytest.raises(ValueError, match="x_max >= x_min"):
        FrameData.from_objects("front", 0, pred=[(1, [10, 0, 0, 10])])
    with pytest.raises(ValueError, match=r"\(2, 4\)"):
        FrameData("front", 0, [1, 2], [[0, 0, 1, 1]], [], [])
    frame = FrameData.from_objects("front", 3)
    assert frame.gt_boxes.shape == (0, 4) and frame.pred_ids.dtype == np.int64


# ---------------------------------------------------------------- MOTChallenge files


GT_TEXT = """\
1,1,10,20,30,40,1,1,1.0
1,2,100,20,30,40,0,1,0.2
1, 3, 200, 20, 30, 40, 1, 1, 0.9

2,1,12,20,30,40,1,3,1.0
3 1 14 20 30 40
"""
PRED_TEXT = """\
1,7,10,20,30,40,0.9,-1,-1,-1
2,7,12.5,20,30,40
4,8,0,0,5,5,0.1
"""


def test_read_mot_files(tmp_path: Path) -> None:
    (tmp_path / "gt.txt").write_text(GT_TEXT)
    (tmp_path / "pred.txt").write_text(PRED_TEXT)
    gt = read_mot_file(tmp_path / "gt.txt", "gt")
    assert gt[1][0] == [1, 3]  # id 2 has the consider flag 0
    assert gt[1][1][0] == [10, 20, 40, 60]
    assert gt[3] == ([1], [[14, 20, 44, 60]])  # six whitespace-separated columns
    frames = read_mot_sequence(tmp_path / "gt.txt", tmp_path / "pred.txt")
    assert [f.stamp_ns for f in frames] == [1, 2, 3, 4] and {f.camera for f in frames} == {"mot"}
    assert frames[1].pred_boxes.tolist() == [[12.5, 20, 42.5, 60]]
    assert frames[2].pred_ids.size == 0 and frames[3].gt_ids.size == 0
    m = evaluate(frames).overall
    assert (m.num_gt, m.num_pred, m.matches, m.fn, m.fp) == (4, 3, 2, 2, 1)
    # A prediction file keeps its zero-confidence rows.
    assert read_mot_file(tmp_path / "gt.txt", "pred")[1][0] == [1, 2, 3]


@pytest.mark.parametrize(("line", "message"), [
    ("1,1,10,20,30", "expected 6 to 10 columns, got 5"),
    ("1,1,10,20,30,40,1,1,1,1,1", "expected 6 to 10 columns, got 11"),
    ("1,1,10,x,30,40", "not a number"),
    ("1,1,10,nan,30,40", "not a finite number"),
    ("1.5,1,10,20,30,40", "frame must be an integer"),
    ("1,2.5,10,20,30,40", "id must be an integer"),
    ("1,1,10,20,-30,40", "negative box size"),
    ("1,1,10,20,30,40\n1,1,50,20,30,40", "id 1 appears twice in frame 1"),
])
def test_malformed_mot_lines_name_file_and_line(tmp_path: Path, line: str, message: str) -> None:
    path = tmp_path / "pred.txt"
    path.write_text("1,5,0,0,1,1\n\n" + line + "\n")
    bad_line = 3 + line.count("\n")
    with pytest.raises(ValueError, match=f"{path}:{bad_line}: {message}"):
        read_mot_file(path, "pred")


def test_write_then_read_mot_files(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)

    def random_box() -> list[float]:
        corner = rng.uniform(0, 100, 2)
        return [*corner, *(corner + rng.uniform(1, 30, 2))]

    frames = [FrameData.from_objects("mot", t, [(i, random_box()) for i in range(3) if rng.random() > 0.2],
                                     [(10 + i, random_box()) for i in range(4)]) for t in range(1, 6)]
    write_mot_file(tmp_path / "gt.txt", frames, "gt")
    write_mot_file(tmp_path / "pred.txt", frames, "pred")
    assert len((tmp_path / "gt.txt").read_text().splitlines()[0].split(",")) == 9
    back = read_mot_sequence(tmp_path / "gt.txt", tmp_path / "pred.txt")
    assert [f.stamp_ns for f in back] == [f.stamp_ns for f in frames]
    for before, after in zip(frames, back, strict=True):
        assert before.gt_ids.tolist() == after.gt_ids.tolist()
        assert before.pred_ids.tolist() == after.pred_ids.tolist()
        assert np.allclose(before.gt_boxes, after.gt_boxes, rtol=0, atol=1e-9)
        assert np.allclose(before.pred_boxes, after.pred_boxes, rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="one camera"):
        write_mot_file(tmp_path / "x.txt", [*frames, FrameData.from_objects("left", 0)], "gt")


# ---------------------------------------------------------------- reports


def test_metrics_table_has_aligned_rows_per_camera_and_overall() -> None:
    result = evaluate([*left_then_front(9), FrameData.from_objects("right", 0)])
    text = format_metrics_table(result)
    lines = text.splitlines()
    assert lines[0] == "global identities, IoU >= 0.5"
    header = lines[1]
    assert header.split()[:6] == ["camera", "IC", "recall", "precision", "MOTA", "IDF1"]
    rows = {line.split()[0]: line for line in lines[2:] if not line.startswith("-")}
    assert list(rows) == ["front", "left", "right", "overall"]
    end_of_ic = header.index("IC") + len("IC")
    assert rows["front"][:end_of_ic].endswith("0.667")  # IC_front = 1 - 1/3, right-aligned under its header
    assert rows["right"][:end_of_ic].endswith("-")  # NaN
    assert rows["overall"].split()[1] == "0.833"
    idsw_end = header.index("IDSW") + len("IDSW")
    assert [rows[r][:idsw_end].split()[-1] for r in rows] == ["1", "0", "0", "1"]


def test_paper_table_layout_with_reference_rows() -> None:
    ours = evaluate(left_then_front(9))
    rows = [("ours (global)", paper_row(ours)), ("ours (local)", paper_row(evaluate(left_then_front(9), "local")))]
    text = format_paper_table("Table 3: identity consistency", rows, columns=(*PAPER_COLUMNS, "idf1"),
                              reference=[("paper", {"IC_front": 0.981, "IC_left": 0.95, "IC_right": 0.9})])
    lines = text.splitlines()
    assert lines[0] == "Table 3: identity consistency"
    assert lines[1].split() == ["method", "IC_front", "IC_left", "IC_right", "idf1"]
    assert lines[3].split() == ["ours", "(global)", "0.667", "1.000", "-", "0.500"]
    assert lines[4].split() == ["ours", "(local)", "1.000", "1.000", "-", "1.000"]
    assert set(lines[5]) == {"-"}  # the quoted numbers sit below a rule
    assert lines[6].split() == ["paper", "0.981", "0.950", "0.900", "-"]
    assert len({len(line) for line in lines[1:3]}) == 1
    assert lines[1].index("IC_left") + len("IC_left") == lines[3].index("1.000") + len("1.000")
    percent = format_paper_table("t", rows[:1], percent=True)
    assert percent.splitlines()[3].split()[-3:] == ["66.7", "100.0", "-"]


def test_format_value() -> None:
    assert [format_value(v) for v in (3, 0.5, math.nan, None, np.int64(4))] == ["3", "0.500", "-", "-", "4"]
    assert format_value(0.98765, digits=4, percent=True) == "98.77"


def test_plot_results_writes_a_png(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    path = plot_results(evaluate(left_then_front(9)), tmp_path / "scores.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_metrics_of_two_sequences_add_up() -> None:
    from surround_reid_ros.lab.evaluation import FrameData, evaluate

    a = evaluate([FrameData.from_objects("front", 0, [(1, (0, 0, 10, 10))], [(7, (0, 0, 10, 10))]),
                  FrameData.from_objects("front", 1, [(1, (0, 0, 10, 10))], [(8, (0, 0, 10, 10))])], mode="local")
    b = evaluate([FrameData.from_objects("front", 0, [(1, (0, 0, 10, 10))], [])], mode="local")
    total = a.per_camera["front"] + b.per_camera["front"]
    assert (total.matches, total.idsw, total.fn, total.num_gt) == (2, 1, 1, 3)
    assert total.ic == 0.5 and total.recall == 2 / 3


def test_switches_are_told_apart_by_kind() -> None:
    # Vehicle 1 is seen by left (id 5) and right (id 6) at the same stamps: two ids at once, a
    # conflict charged at every frame after the first. Vehicle 2 leaves the left camera (id 7) and
    # enters the front camera with id 8: a hand-over. Vehicle 3 stays in the front camera and its
    # id changes from 9 to 10: a switch within one camera.
    frames = []
    for t in range(6):
        left = [(1, box(0)), (2, box(40))] if t < 3 else [(1, box(0))]
        front = [(2, box(40))] if t >= 3 else []
        front.append((3, box(80)))
        frames.append(FrameData.from_objects("left", t, left, [(5, box(0))] + ([(7, box(40))] if t < 3 else [])))
        frames.append(FrameData.from_objects("front", t, front, ([(8, box(40))] if t >= 3 else [])
                                             + [(9 if t < 4 else 10, box(80))]))
        frames.append(FrameData.from_objects("right", t, [(1, box(0))], [(6, box(0))]))
    result = evaluate(frames, mode="global")
    counts = {(e.kind, e.previous_camera, e.camera) for e in result.switches}
    assert counts == {("conflict", "left", "right"), ("conflict", "right", "left"), ("handover", "left", "front"),
                      ("same_camera", "front", "front")}
    by_kind = result.to_dict()["switches_by_kind"]
    assert by_kind == {"conflict": {"left->right": 6, "right->left": 5}, "handover": {"left->front": 1},
                       "same_camera": {"front": 1}}
    assert sum(sum(c.values()) for c in by_kind.values()) == result.overall.idsw == 13
    table = format_switch_table(result)
    assert "conflict (two ids at once)" in table and "left->right" in table and "46.2" in table  # 6 of 13
    # Local ids know no cameras but their own.
    assert {e.kind for e in evaluate(frames, mode="local").switches} == {"same_camera"}


def test_a_camera_gone_silent_does_not_make_a_hand_over_a_conflict() -> None:
    # The left camera stops after stamp 2 with vehicle 1 (id 5) in view; at stamp 3 the vehicle is
    # in the front camera with id 8. Left's latest frame still shows it, but not of that moment:
    # a hand-over.
    frames = track("left", range(3), 1, [5, 5, 5]) + track("front", range(3, 6), 1, [8, 8, 8])
    frames += [FrameData.from_objects("front", t, [], []) for t in range(3)]
    (event,) = evaluate(frames, mode="global").switches
    assert event.kind == "handover"
    assert format_switch_table(evaluate(track("left", range(3), 1, [5, 5, 5]))) == ""
