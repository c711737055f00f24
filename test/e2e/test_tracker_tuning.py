"""`tune-tracker`: typed settings over CameraTrackerParams, and a sweep that scores like Table 1."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from conftest import assert_one_line_error, run_cli
from surround_reid_ros.core.errors import UserError
from surround_reid_ros.core.tracking.camera_tracker import CameraTrackerParams
from surround_reid_ros.core.tracking.siamrpn_params import TrackerParams
from surround_reid_ros.lab.experiments import sweep
from surround_reid_ros.lab.experiments.tracker_ablation import run_variant_per_sequence
from surround_reid_ros.lab.experiments.tracker_tuning import SCHEMA, WHAT, make_tracker_variants, tune_tracker
from surround_reid_ros.lab.simulation.sequence import simulate_sequence
from surround_reid_ros.pipeline.builders import camera_tracker_factory


def parse(text: str):
    return sweep.parse_setting(text, SCHEMA, WHAT)


def test_tracker_settings_are_typed_and_a_literal_takes_only_its_choices() -> None:
    assert parse("t2=0.9,0.95") == ("t2", [0.9, 0.95])
    _, values = parse("n_occluded=2,5")
    assert values == [2, 5] and all(type(v) is int for v in values)
    assert parse("template_update=none,iou_t") == ("template_update", ["none", "iou_t"])
    assert parse("wheel_filter=off") == ("wheel_filter", [False])
    for bad, says in [("t9=1", "unknown camera tracker parameter 't9'"), ("template_update=iou_q", "one of none"),
                      ("n_occluded=2.5", "is an int"), ("wheel_filter=maybe", "is a bool"), ("t1", "NAME=VALUE")]:
        with pytest.raises(UserError, match=says):
            parse(bad)
    with pytest.raises(UserError, match="one value per parameter"):
        sweep.parse_base(["t1=0.8,0.9"], SCHEMA, WHAT)


def test_tracker_variants_start_from_the_moved_defaults() -> None:
    base = sweep.parse_base(["template_update=iou_t"], SCHEMA, WHAT)
    grid = make_tracker_variants([parse("t1=0.8,0.9"), parse("t2=0.7,0.95")], grid=True, base=base)
    assert grid[0].name == "defaults" and grid[0].params == CameraTrackerParams(template_update="iou_t")
    # t1=0.8 t2=0.7 is the defaults' row already: not repeated
    assert [v.name for v in grid[1:]] == ["t1=0.8 t2=0.95", "t1=0.9 t2=0.7", "t1=0.9 t2=0.95"]
    assert all(v.params.template_update == "iou_t" for v in grid)
    assert (grid[3].params.t1, grid[3].params.t2) == (0.9, 0.95)


def test_a_variant_sets_several_parameters_together_after_the_set_values() -> None:
    extra = sweep.parse_variants([["template_update=iou_t", "t1=0.9", "t2=0.99"], ["template_update=none"],
                                  ["t1=0.8"]], SCHEMA, WHAT)
    out = make_tracker_variants([parse("m=3")], extra=extra)
    # t1=0.8 is the defaults' row: not repeated
    assert [v.name for v in out] == ["defaults", "m=3", "template_update=iou_t t1=0.9 t2=0.99",
                                     "template_update=none"]
    assert out[2].params == CameraTrackerParams(template_update="iou_t", t1=0.9, t2=0.99)
    # the base moves the variants too; a variant overrides the base where both name a parameter
    based = make_tracker_variants([], base=[("t2", 0.95)], extra=extra[:2])
    assert based[1].params == CameraTrackerParams(template_update="iou_t", t1=0.9, t2=0.99)
    assert based[2].params == CameraTrackerParams(template_update="none", t2=0.95)
    with pytest.raises(UserError, match="--variant names a parameter twice"):
        sweep.parse_variants([["t1=0.9", "t1=0.8"]], SCHEMA, WHAT)
    with pytest.raises(UserError, match="--variant takes one value per parameter"):
        sweep.parse_variants([["t1=0.9,0.8"]], SCHEMA, WHAT)
    with pytest.raises(UserError, match="unknown camera tracker parameter 't9'"):
        sweep.parse_variants([["t9=1"]], SCHEMA, WHAT)


def test_a_sweep_scores_what_table1_scores_whatever_the_processes(tmp_path: Path) -> None:
    bag = tmp_path / "bench" / "train" / "crossing_tiny"
    simulate_sequence(bag, "crossing", seed=2, duration=0.5, progress=False)
    variants = make_tracker_variants([parse("template_update=none")])
    text = tune_tracker([bag], variants, jobs=2, progress=False, json_path=tmp_path / "s.json",
                        plot_path=tmp_path / "s.png")
    numbers = json.loads((tmp_path / "s.json").read_text())
    assert numbers["sequences"] == ["crossing_tiny"]
    assert list(numbers["rows"]) == ["defaults", "template_update=none"]
    assert numbers["variants"]["template_update=none"]["template_update"] == "none"
    # the defaults' row is the offline path of Table 1 with the shipped parameters, number for number
    make = camera_tracker_factory()
    table1 = run_variant_per_sequence(lambda: make(CameraTrackerParams()), [bag])["crossing_tiny"]
    assert {cam: m.ic for cam, m in table1.items()} == numbers["per_sequence_ic"]["defaults"]["crossing_tiny"]
    assert numbers["rows"]["defaults"]["switches"] == sum(m.idsw for m in table1.values())
    assert numbers["rows"]["template_update=none"]["template_updates"] == 0
    assert numbers["rows"]["defaults"]["track_frames"] > 0
    # one sequence: every bootstrap draw is that sequence, so the interval is the difference itself
    (order,) = numbers["order"]
    assert (order["row"], order["minus"]) == ("template_update=none", "defaults")
    front = order["IC_front"]
    assert front["low"] == pytest.approx(front["difference"]) == front["high"]
    assert "Tracker sweep over 1 sequences" in text and "template_update=none minus defaults" in text
    assert (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG"
    # one process gives the same numbers as two
    tune_tracker([bag], variants, jobs=1, progress=False, json_path=tmp_path / "one.json")
    assert json.loads((tmp_path / "one.json").read_text())["rows"] == numbers["rows"]


def test_tune_tracker_bad_setting_or_benchmark(tmp_path: Path) -> None:
    assert_one_line_error(run_cli("tune-tracker", "--set", "t9=0.5"), "unknown camera tracker parameter 't9'")
    assert_one_line_error(run_cli("tune-tracker", "--set", "template_update=iou_q"),
                          "template_update is one of none, iou_t, iou_r")
    assert_one_line_error(run_cli("tune-tracker", "--variant", "t1=0.9", "t1=0.8"), "--variant names a parameter twice")
    assert_one_line_error(run_cli("tune-tracker", "--benchmark", tmp_path), "no train split")
    (tmp_path / "train" / "crossing_00").mkdir(parents=True)
    (tmp_path / "train" / "crossing_00" / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    assert_one_line_error(run_cli("tune-tracker", "--benchmark", tmp_path, "--jobs", "0"), "--jobs")
    assert_one_line_error(run_cli("tune-tracker", "--benchmark", tmp_path, "--weights", tmp_path / "no.pt"),
                          "no.pt not found")


def test_measured_settings_are_read_from_the_score_cache_and_remade_when_anything_changes(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from surround_reid_ros.lab.experiments import tracker_ablation as ablation

    bag = tmp_path / "bench" / "train" / "crossing_tiny"
    simulate_sequence(bag, "crossing", seed=2, duration=0.5, progress=False)
    cache = tmp_path / "scores"
    calls: list[object] = []
    real = ablation._score_job

    def counted(job):
        calls.append(job[3])  # (weights, threads, step, params, bag)
        return real(job)

    monkeypatch.setattr(ablation, "_score_job", counted)
    variants = make_tracker_variants([parse("template_update=none")])
    tune_tracker([bag], variants, progress=False, json_path=tmp_path / "a.json", cache=cache)
    assert len(calls) == 2 and len(list((cache / "crossing_tiny").glob("scores_*.pkl"))) == 2
    first = json.loads((tmp_path / "a.json").read_text())
    # the same sweep again: nothing tracked, the same numbers
    tune_tracker([bag], variants, progress=False, json_path=tmp_path / "b.json", cache=cache)
    assert len(calls) == 2
    assert json.loads((tmp_path / "b.json").read_text())["rows"] == first["rows"]
    # a new variant beside the defaults: only it is tracked, and its numbers are those of a run without the cache
    more = make_tracker_variants([parse("n_occluded=2")])
    tune_tracker([bag], more, progress=False, json_path=tmp_path / "c.json", cache=cache)
    assert [p.n_occluded for p in calls[2:]] == [2]
    tune_tracker([bag], more[1:], progress=False, json_path=tmp_path / "fresh.json")
    assert (json.loads((tmp_path / "c.json").read_text())["rows"]["n_occluded=2"]
            == json.loads((tmp_path / "fresh.json").read_text())["rows"]["n_occluded=2"])
    calls.clear()
    # ablate single-camera reads the same cache: Table 2's N=4 row is the defaults, measured above
    text = ablation.ablate_single_camera(tmp_path / "bench", progress=False, split="train", tables=(2,),
                                         cache=cache, json_path=tmp_path / "t2.json")
    assert sorted(p.n_occluded for p in calls) == [0, 3, 5] and "N=4" in text  # N=2 was measured above too
    assert json.loads((tmp_path / "t2.json").read_text())["table2"]["N=2"]["IDF1"] == \
        json.loads((tmp_path / "c.json").read_text())["rows"]["n_occluded=2"]["IDF1"]
    calls.clear()
    # other torch threads, other code or an unreadable entry: measured again
    tune_tracker([bag], variants[:1], threads=2, progress=False, cache=cache)
    assert len(calls) == 1
    monkeypatch.setattr(ablation, "source_digest", lambda: "edited")
    tune_tracker([bag], variants[:1], progress=False, cache=cache)
    assert len(calls) == 2
    entry = ablation.ScoreCache.for_run(cache, None, 1, TrackerParams()).path((CameraTrackerParams(), bag))
    entry.write_bytes(b"not a pickle")
    tune_tracker([bag], variants[:1], progress=False, cache=cache)
    assert len(calls) == 3


def test_the_source_digest_changes_with_an_edit_of_the_library_and_not_of_a_front_end(tmp_path: Path) -> None:
    from surround_reid_ros.lab.cache import source_digest

    for name in ("core/tracking/a.py", "ros/nodes/fusion.py", "cli/graph.py", "ros/runtime/launcher.py",
                 "lab/training/provenance.py"):
        (tmp_path / "pkg" / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "pkg" / name).write_text("x = 1\n")

    def digest_after(name: str, text: str) -> str:
        (tmp_path / "pkg" / name).write_text(text)
        source_digest.cache_clear()
        return source_digest(tmp_path / "pkg")

    before = digest_after("core/tracking/a.py", "x = 1\n")
    assert digest_after("core/tracking/a.py", "x = 2\n") != before  # the library: made again
    assert digest_after("core/tracking/a.py", "x = 1\n") == before
    assert digest_after("lab/training/provenance.py", "x = 2\n") != before  # not a front end
    digest_after("lab/training/provenance.py", "x = 1\n")
    for front_end in ("cli/graph.py", "ros/nodes/fusion.py", "ros/runtime/launcher.py"):
        assert digest_after(front_end, "x = 3\n") == before, front_end
    (tmp_path / "pkg" / "notes.txt").write_text("not code")
    assert digest_after("core/tracking/a.py", "x = 1\n") == before
    source_digest.cache_clear()


def test_the_library_never_imports_a_front_end() -> None:
    """What keeps an edit of a front end out of the caches' keys honest (``lab.cache.FRONT_ENDS``)."""
    import re

    from surround_reid_ros.lab.cache import FRONT_ENDS, PACKAGE_ROOT

    modules = [f.removesuffix(".py").removesuffix("/").replace("/", ".") for f in FRONT_ENDS]
    pattern = re.compile(r"surround_reid_ros\.(" + "|".join(re.escape(m) for m in modules) + r")\b"
                         r"|from surround_reid_ros import (" + "|".join(m for m in modules if "." not in m) + r")\b")
    offenders = []
    for path in sorted(PACKAGE_ROOT.rglob("*.py")):
        name = path.relative_to(PACKAGE_ROOT).as_posix()
        if any(name == f or (f.endswith("/") and name.startswith(f)) for f in FRONT_ENDS):
            continue
        offenders += [f"{name}: {m.group(0)}" for m in pattern.finditer(path.read_text())]
    assert modules and not offenders, offenders
