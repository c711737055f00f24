"""`surround-reid ablate single-camera`: the paper's Tables 1 and 2 on the benchmark's test split.

(``split="train"`` runs them on the 29 train sequences instead: four times the sequences for the
row order, on the split where the tracker's parameters were chosen, so it is not a test score.)

Every variant runs the same CameraTracker offline over the test bags (the code the
camera_tracker node runs), and is scored on local ids per camera with the project's scorer:
IC beside recall and IDF1, and the paper's numbers beside ours. Below each table, its row order
in the paper (Table 1: each gate above the one before; Table 2: up to N = 4, then down at 5):
each pair's IC difference per camera with a paired bootstrap interval over the sequences
(``evaluation.bootstrap``), which says whether a row is above the one before or level with it.
"""

from __future__ import annotations

import json
import operator
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass, replace
from functools import partial, reduce
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from surround_reid_ros.core.progress import progress_bar
from surround_reid_ros.core.tracking.camera_tracker import (
    OCCLUDED,
    TRACKED,
    CameraTrackerParams,
)
from surround_reid_ros.core.tracking.siamrpn_params import TrackerParams
from surround_reid_ros.lab.cache import bag_digest, file_digest, fingerprint, load, source_digest, store
from surround_reid_ros.lab.evaluation.bootstrap import row_differences
from surround_reid_ros.lab.evaluation.metrics import Metrics, evaluate, summed_per_camera
from surround_reid_ros.lab.evaluation.report import format_paper_table, format_row_order, ic_bars
from surround_reid_ros.lab.evaluation.tables import FrameData
from surround_reid_ros.lab.experiments import sweep
from surround_reid_ros.lab.experiments.bytetrack import ByteTracker
from surround_reid_ros.lab.offline import GraphSetting, graph_setting, tracked_frames
from surround_reid_ros.pipeline.builders import TrackerFactory, camera_tracker_factory
from surround_reid_ros.ros.topics import CAMERAS

PAPER_TABLE1 = {"Default": (0.82, 0.81, 0.87), "+IoU_T+C_T": (0.88, 0.91, 0.90), "+IoU_R+C_R": (0.94, 0.96, 0.97)}
PAPER_TABLE2 = {0: (0.83, 0.81, 0.80), 2: (0.85, 0.83, 0.84), 3: (0.92, 0.90, 0.93), 4: (0.94, 0.96, 0.97),
                5: (0.93, 0.91, 0.92)}
REPORTED = (TRACKED, OCCLUDED)
# Table 1's gates, each with the thresholds that did best for it (fewest switches) on the ten
# `_00` train sequences (`surround-reid tune-tracker`, README): the IoU_R ones are the defaults;
# C_T stays near 1 (median 0.99), so the plain gate fires only with T2 close to it.
TABLE1_GATES: dict[str, dict] = {
    "Default": {"template_update": "none"},
    "+IoU_T+C_T": {"template_update": "iou_t", "t1": 0.9, "t2": 0.99},
    "+IoU_R+C_R": {"template_update": "iou_r"},
}
# the paper's order of Table 1 (each row above the one before) and the peer below our full method:
# (row, the row it should be above)
TABLE1_ORDER = (("+IoU_T+C_T", "Default"), ("+IoU_R+C_R", "+IoU_T+C_T"), ("+IoU_R+C_R", "Default"),
                ("+IoU_R+C_R", "ByteTrack (peer)"))
# the paper's order of Table 2: IC rises with N up to 4 (0.94 / 0.96 / 0.97) and falls at 5
TABLE2_ORDER = (("N=2", "N=0"), ("N=3", "N=2"), ("N=4", "N=3"), ("N=4", "N=5"))


def run_variant_per_sequence(make: Callable[[], object], bags: list[Path],
                             updates: Counter | None = None) -> dict[str, dict[str, Metrics]]:
    """Local-id scores per bag and camera (each bag scored on its own: ids restart). ``updates``,
    if given, counts per camera the template updates (``(camera, "updates")``) among the tracks
    the tracker returned (``(camera, "track_frames")``)."""
    scores: dict[str, dict[str, Metrics]] = {}
    for bag in bags:
        frames = []
        for cam, stamp, _jpeg, stepped, gt_ids, gt_boxes in tracked_frames(bag, make):
            if updates is not None:
                updates[cam, "updates"] += sum(t.template_updated for t in stepped)
                updates[cam, "track_frames"] += len(stepped)
            out = [t for t in stepped if t.report_state in REPORTED]
            frames.append(FrameData(cam, stamp, np.array(gt_ids, np.int64), np.array(gt_boxes, float).reshape(-1, 4),
                                    np.array([t.local_id for t in out], np.int64),
                                    np.array([t.box for t in out], float).reshape(-1, 4)))
        scores[bag.name] = dict(evaluate(frames, mode="local").per_camera)
    return scores


def run_variant(make: Callable[[], object], bags: list[Path]) -> dict[str, Metrics]:
    """Local-id scores per camera, summed over the bags."""
    return summed_per_camera(run_variant_per_sequence(make, bags).values())


def table_row(name: str, per_camera: dict[str, Metrics], paper: tuple[float, float, float] | None) -> tuple[str, dict]:
    row: dict[str, float] = {f"IC_{c}": per_camera[c].ic for c in CAMERAS if c in per_camera}
    overall = reduce(operator.add, per_camera.values())
    row["recall"] = overall.recall
    row["IDF1"] = overall.idf1
    if paper:
        row.update({f"paper IC_{c}": v for c, v in zip(CAMERAS, paper, strict=True)})
    return name, row


def plot_ablation(table1: list[tuple[str, dict]], table2: list[tuple[str, dict]], path: Path) -> Path:
    """Table 1 as bars and Table 2 as IC against N, ours (solid) beside the paper's (dashed); a
    table that was not run gets no panel."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    panels = int(bool(table1)) + int(bool(table2))
    figure = Figure(figsize=(5.5 * panels, 3.8), layout="constrained")
    FigureCanvasAgg(figure)
    axes = list(np.atleast_1d(figure.subplots(1, panels)))
    if table1:
        ic_bars(axes.pop(0), table1, "Table 1: template update", ylim=(0.75, 1.04))
    if table2:
        lines = axes.pop(0)
        ns = [int(name.removeprefix("N=")) for name, _ in table2]
        for cam in CAMERAS:
            line = lines.plot(ns, [row[f"IC_{cam}"] for _, row in table2], marker="o", label=f"IC_{cam}")[0]
            lines.plot(ns, [row[f"paper IC_{cam}"] for _, row in table2], linestyle="--", color=line.get_color())
        lines.set_xlabel("N (frames an occluded vehicle keeps its id)")
        lines.set_title("Table 2: ours (solid), paper (dashed)")
        lines.legend(fontsize=8)
    figure.savefig(path, dpi=100)
    return path


Job = tuple[CameraTrackerParams | None, Path]  # a setting (None: the ByteTrack peer) on one sequence
_FACTORIES: dict[Path | None, TrackerFactory] = {}  # per process: weights -> factory


def _score_job(job: tuple[Path | None, int, TrackerParams, CameraTrackerParams | None, Path]
               ) -> tuple[dict[str, Metrics], Counter | None]:
    """One setting on one sequence: local-id scores per camera and the template updates counted."""
    import torch

    weights, threads, step, params, bag = job
    torch.set_num_threads(threads)
    if params is None:  # the peer has no template to update: nothing counted
        make: Callable[[], object] = ByteTracker
        updates = None
    else:
        if weights not in _FACTORIES:
            _FACTORIES[weights] = camera_tracker_factory(weights)
        make, updates = partial(_FACTORIES[weights], params, step), Counter()
    scores = run_variant_per_sequence(make, [bag], updates)
    return scores[bag.name], updates


@dataclass(frozen=True)
class ScoreCache:
    """Each (setting, sequence)'s scores and template updates under ``root``, as
    ``<sequence>/scores_<setting>-<fingerprint>.pkl``: the fingerprint names the bag's files, the
    tracker weights' digest, the torch thread count (it moves the network's sixth decimal, then
    the tracks) and the library's sources (``io.cache``), so a setting measured once is read
    again by the next tune-tracker or ablate run, and one measured by other code is made again."""

    root: Path
    key: str  # the tracker weights' digest, the thread count and the SiamRPN++ step's parameters

    @classmethod
    def for_run(cls, root: Path, weights: Path | None, threads: int, step: TrackerParams) -> ScoreCache:
        from surround_reid_ros.core.tracking.weights import SHIPPED

        path = Path(weights or SHIPPED)
        return cls(root, f"{file_digest(path) if path.is_file() else path}|{threads}|{step!r}")

    def path(self, job: Job) -> Path:
        params, bag = job
        setting = "ByteTrack (peer)" if params is None else repr(params)
        return self.root / bag.name / (f"scores_{fingerprint(setting)[:8]}-"
                                       f"{fingerprint(source_digest(), bag_digest(bag), self.key, setting)}.pkl")


def score_jobs(jobs: Sequence[Job], weights: Path | None = None, processes: int = 1, threads: int = 1,
               progress: str | None = None, cache: Path | None = None, step: TrackerParams | None = None,
               label: Callable[[Job], str] = lambda job: job[1].name
               ) -> list[tuple[dict[str, Metrics], Counter | None]]:
    """Each (setting, sequence) scored on local ids per camera, with its template updates; in
    ``processes`` worker processes (spawned, one model each) or, for 1, in this one. Every job
    is independent, so the numbers do not depend on ``processes``; ``progress`` names a progress bar
    of the jobs (None: none), each result labelled ``label(job)`` as it comes in (in order). With
    ``cache`` a job measured before is read from it (``ScoreCache``) and every job measured now is
    kept there. ``step``: the SiamRPN++ step's parameters of every setting (default pysot's)."""
    step = step or TrackerParams()
    store_of = ScoreCache.for_run(cache, weights, threads, step) if cache is not None else None
    out: list[tuple[dict[str, Metrics], Counter | None] | None] = [
        load(store_of.path(job)) if store_of is not None else None for job in jobs]
    missing = [i for i, result in enumerate(out) if result is None]
    if store_of is not None and len(missing) < len(jobs):
        print(f"{len(jobs) - len(missing)} of {len(jobs)} (setting, sequence) scores read from {cache}",
              file=sys.stderr, flush=True)
    args = [(weights, threads, step, *jobs[i]) for i in missing]
    with (ProcessPoolExecutor(max_workers=processes, mp_context=get_context("spawn"))
          if processes > 1 and len(args) > 1 else nullcontext()) as pool:
        mapped = iter(pool.map(_score_job, args) if pool is not None else map(_score_job, args))
        begin = time.monotonic()
        with progress_bar(len(jobs), progress or "", progress is not None, unit="job") as bar:
            for k, job in enumerate(jobs):
                if out[k] is None:
                    out[k] = next(mapped)
                    if store_of is not None:
                        store(store_of.path(job), out[k])
                bar.update(1)
                bar.set_postfix_str(label(job))
    if progress is not None:
        print(f"{progress}: {len(jobs)} jobs in {time.monotonic() - begin:.0f} s", file=sys.stderr)
    return out  # type: ignore[return-value]  # every slot is filled above


def ablate_single_camera(benchmark: Path, weights: Path | None = None, max_sequences: int | None = None,
                         progress: bool = True, json_path: Path | None = None, plot_path: Path | None = None,
                         split: str = "test", tables: tuple[int, ...] = (1, 2), jobs: int = 1,
                         threads: int = 1, base: Sequence[tuple[str, Any]] = (), cache: Path | None = None,
                         setting: GraphSetting | None = None) -> str:
    """The tables in ``tables`` (1: template update with its row order, 2: N) as text; every
    (row, sequence) is one job of ``score_jobs`` (``jobs`` processes, ``threads`` torch threads each).
    ``base`` moves every row's CameraTrackerParams (e.g. ``[("detection_weight", 0.0)]``: the
    tracker's boxes alone, as the paper's trackers); each row's own setting (its gate, its N) is
    applied over it. ``cache``: a folder where each (row, sequence)'s scores are kept and read
    again (``ScoreCache``, shared with tune-tracker)."""
    if not tables or set(tables) - {1, 2}:
        raise ValueError(f"tables must be a non-empty subset of (1, 2), not {tables!r}")
    bags = sorted(p for p in (benchmark / split).iterdir() if (p / "metadata.yaml").exists())[:max_sequences]
    moved = dict(base)
    # a row's own setting wins over the base: say where it does (the plain gate's own T1 / T2)
    overridden = {name: sorted(set(gate) & set(moved)) for name, gate in TABLE1_GATES.items()} if 1 in tables else {}
    kept = {name: keys for name, keys in overridden.items() if keys}
    where = f"{split} split" + (f"; every row with {sweep.variant_name(list(base))}" if moved else "")
    where += "".join(f"; {name} keeps its own {', '.join(f'{k}={TABLE1_GATES[name][k]}' for k in keys)}"
                     for name, keys in kept.items())
    setting = setting or graph_setting()  # the graph file's trackers: every row's parameters before its own
    start = replace(setting.tracker.tracking, **moved)
    columns = ("IC_front", "IC_left", "IC_right", "recall", "IDF1", "paper IC_front", "paper IC_left",
               "paper IC_right")
    # row name -> (setting, the paper's IC); None: the peer
    rows: dict[str, tuple[CameraTrackerParams | None, tuple | None]] = {}
    if 1 in tables:
        rows.update({name: (replace(start, **gate), PAPER_TABLE1[name]) for name, gate in TABLE1_GATES.items()})
        rows["ByteTrack (peer)"] = (None, None)
    if 2 in tables:
        rows.update({f"N={n}": (replace(start, n_occluded=n), PAPER_TABLE2[n]) for n in (0, 2, 3, 4, 5)})
    settings = list(dict.fromkeys(setting for setting, _ in rows.values()))  # a repeated setting runs once
    todo = [(setting, bag) for setting in settings for bag in bags]

    def label(job: Job) -> str:
        return f"{' = '.join(n for n, (s, _) in rows.items() if s == job[0])} on {job[1].name}"

    results = score_jobs(todo, weights, jobs, threads, "ablate" if progress else None, cache,
                         step=setting.tracker.step, label=label)
    # setting -> sequence -> camera -> scores, and the template updates counted per camera
    measured: dict[CameraTrackerParams | None, dict[str, dict[str, Metrics]]] = {s: {} for s in settings}
    counted: dict[CameraTrackerParams | None, Counter] = {s: Counter() for s in settings}
    for (setting, bag), (scores, updates) in zip(todo, results, strict=True):
        measured[setting][bag.name] = scores
        counted[setting].update(updates or {})
    of_row = {name: measured[setting] for name, (setting, _) in rows.items()}
    updates_of_row = {name: {cam: {kind: counted[setting][cam, kind] for kind in ("updates", "track_frames")}
                             for cam in CAMERAS}
                      for name, (setting, _) in rows.items() if setting is not None}

    def row(name: str) -> tuple[str, dict]:
        return table_row(name, summed_per_camera(of_row[name].values()), rows[name][1])

    table1 = [row(name) for name in [*TABLE1_GATES, "ByteTrack (peer)"]] if 1 in tables else []
    table2 = [row(f"N={n}") for n in (0, 2, 3, 4, 5)] if 2 in tables else []
    order = row_differences(of_row, TABLE1_ORDER, CAMERAS) if 1 in tables else []
    order2 = row_differences(of_row, TABLE2_ORDER, CAMERAS) if 2 in tables else []
    parts = []
    if 1 in tables:
        parts += [format_paper_table(f"Table 1: template update (IC on local ids, {where})", table1, columns),
                  format_update_rates({name: updates_of_row[name] for name in TABLE1_GATES}),
                  format_row_order(order, "Table 1's row order: IC differences, paired bootstrap over the sequences",
                                   digits=5)]
    if 2 in tables:
        parts += [format_paper_table(f"Table 2: frames N an occluded vehicle keeps its id ({where})",
                                     table2, columns),
                  format_row_order(order2, "Table 2's row order: IC differences, paired bootstrap over the sequences",
                                   digits=5)]
    if json_path is not None:
        json_path.write_text(json.dumps({"split": split, f"{split}_sequences": [b.name for b in bags],
                                         "base": moved, "base_not_applied": kept,
                                         "table1": dict(table1), "table2": dict(table2),
                                         "table1_order": [d.to_dict() for d in order],
                                         "table2_order": [d.to_dict() for d in order2],
                                         "template_updates": updates_of_row}, indent=1))
    if plot_path is not None:
        plot_ablation(table1, table2, plot_path)
    return "\n\n".join(parts)


def format_update_rates(updates: dict[str, dict[str, dict[str, int]]]) -> str:
    """How often each row's gate re-initialised a template: per 1,000 track-frames and camera."""
    lines = ["template updates per 1,000 track-frames (front / left / right; in all)"]
    for name, by_camera in updates.items():
        rates = [1000 * c["updates"] / c["track_frames"] if c["track_frames"] else float("nan")
                 for c in (by_camera[cam] for cam in CAMERAS)]
        total = sum(c["updates"] for c in by_camera.values())
        lines.append(f"  {name:<12} " + " / ".join(f"{r:.1f}" for r in rates) + f"  ({total})")
    return "\n".join(lines)
