"""`surround-reid tune-tracker`: sweeps of the camera tracker's parameters on benchmark sequences.

A variant is a ``CameraTrackerParams``; it runs over each sequence on the offline path of
Table 1 (``ablation.run_variant_per_sequence``: the CameraTracker the node runs, on the bag's
images and detections) and is scored on local ids per camera. Unlike `tune-fusion` the tracks
cannot be shared between variants (the parameters change them), but each (variant, sequence)'s
scores can: with a cache (``ablation.ScoreCache``) a setting measured before, the defaults' row
of every sweep first of all, is read instead of tracked again. Each (variant, sequence) is one
job of ``ablation.score_jobs``, so ``jobs`` processes share the work and the numbers do not
depend on how many there are.

The table has IC per camera and over the cameras, its difference from the defaults' row, recall,
IDF1, the switches and how often templates were re-initialised (per 1,000 track-frames); below
it each variant's IC difference from the defaults per camera with a paired bootstrap interval
over the sequences (``evaluation.bootstrap``), which says whether it is above, below or level.
A setting is ``NAME=V1,V2`` with NAME a ``CameraTrackerParams`` field (``evaluation.sweep``).
"""

from __future__ import annotations

import json
import operator
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from functools import reduce
from pathlib import Path
from typing import Any

from surround_reid_ros.core.text import format_table, format_value
from surround_reid_ros.core.tracking.camera_tracker import CameraTrackerParams
from surround_reid_ros.core.tracking.siamrpn_params import TrackerParams
from surround_reid_ros.lab.evaluation.bootstrap import row_differences
from surround_reid_ros.lab.evaluation.metrics import Metrics, summed_per_camera
from surround_reid_ros.lab.evaluation.report import format_row_order, grouped_bars
from surround_reid_ros.lab.experiments import sweep
from surround_reid_ros.lab.experiments.tracker_ablation import score_jobs, table_row
from surround_reid_ros.ros.topics import CAMERAS

SCHEMA = {"": CameraTrackerParams}
WHAT = "camera tracker parameter"


@dataclass(frozen=True)
class TrackerVariant:
    name: str
    params: CameraTrackerParams


def make_tracker_variants(settings: Sequence[tuple[str, list]], grid: bool = False,
                          base: Sequence[tuple[str, Any]] = (),
                          extra: Sequence[sweep.Assignment] = (),
                          defaults: CameraTrackerParams | None = None) -> list[TrackerVariant]:
    """The defaults (``defaults``, the graph file's, moved by ``base``) first, then one variant per
    value (or per combination), then one per ``extra`` assignment (``--variant``)."""
    start = {"": defaults or CameraTrackerParams()}
    return [TrackerVariant(name, objs[""])
            for name, objs in sweep.variants(start, settings, SCHEMA, grid, list(base), extra)]


def tune_tracker(bags: Sequence[Path], variants: Sequence[TrackerVariant], weights: Path | None = None,
                 jobs: int = 1, threads: int = 1, progress: bool = True, json_path: Path | None = None,
                 plot_path: Path | None = None, cache: Path | None = None, step: TrackerParams | None = None) -> str:
    """Every variant on every bag; the sweep table and each variant's IC difference from the first.
    ``cache``: a folder where each (variant, sequence)'s scores are kept and read again
    (``ablation.ScoreCache``), so the defaults' row, rerun by every sweep, is measured once."""
    todo = [(v, bag) for v in variants for bag in bags]
    names = {v.params: v.name for v in variants}
    results = score_jobs([(v.params, bag) for v, bag in todo], weights, jobs, threads,
                         "tune-tracker" if progress else None, cache, step=step,
                         label=lambda job: f"{names[job[0]]} on {job[1].name}")
    per_sequence: dict[str, dict[str, dict[str, Metrics]]] = {v.name: {} for v in variants}
    updates: dict[str, Counter] = {v.name: Counter() for v in variants}
    for (variant, bag), (scores, counts) in zip(todo, results, strict=True):
        per_sequence[variant.name][bag.name] = scores
        updates[variant.name].update(counts)
    rows = {v.name: _row(per_sequence[v.name], updates[v.name]) for v in variants}
    first = variants[0].name
    order = row_differences(per_sequence, [(v.name, first) for v in variants[1:]], CAMERAS)
    text = format_tracker_sweep(rows, [b.name for b in bags])
    if order:
        text += "\n\n" + format_row_order(order, f"IC differences from {first}, paired bootstrap over the sequences",
                                          digits=5)
    if json_path is not None:
        json_path.write_text(json.dumps({
            "sequences": [b.name for b in bags],
            "variants": {v.name: asdict(v.params) for v in variants},
            "rows": rows,
            "per_sequence_ic": {name: {seq: {cam: m.ic for cam, m in cams.items()} for seq, cams in runs.items()}
                                for name, runs in per_sequence.items()},
            "order": [d.to_dict() for d in order]}, indent=1))
    if plot_path is not None:
        plot_tracker_sweep(rows, plot_path)
    return text


def _row(per_sequence: dict[str, dict[str, Metrics]], updates: Counter) -> dict[str, Any]:
    """Table 1's row (IC per camera, recall, IDF1), with IC over the cameras, switches and updates."""
    per_camera = summed_per_camera(per_sequence.values())
    overall = reduce(operator.add, per_camera.values())
    _, row = table_row("", per_camera, None)
    row.update(IC=overall.ic, switches=overall.idsw, template_updates=sum(updates[c, "updates"] for c in CAMERAS),
               track_frames=sum(updates[c, "track_frames"] for c in CAMERAS))
    return row


def format_tracker_sweep(rows: dict[str, dict[str, Any]], sequences: Sequence[str]) -> str:
    ic_columns = [k for k in next(iter(rows.values())) if k.startswith("IC_")]
    header = ["variant", *ic_columns, "IC", "dIC", "recall", "IDF1", "switches", "updates/1k"]
    first_ic = next(iter(rows.values()))["IC"]
    body = []
    for name, row in rows.items():
        rate = 1000 * row["template_updates"] / row["track_frames"] if row["track_frames"] else float("nan")
        body.append([name, *(format_value(row[c], 4) for c in ic_columns), format_value(row["IC"], 4),
                     f"{row['IC'] - first_ic:+.4f}", format_value(row["recall"], 3), format_value(row["IDF1"], 3),
                     str(row["switches"]), format_value(rate, 1)])
    title = (f"Tracker sweep over {len(sequences)} sequences (IC on local ids; dIC: against the first row; "
             "updates/1k: template updates per 1,000 track-frames)")
    return format_table(header, body, title=title, rule_before=[1])


def plot_tracker_sweep(rows: dict[str, dict[str, Any]], path: Path) -> Path:
    """IC per camera of each variant as grouped bars, a setting per line under each group."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(max(5.0, 1.6 * len(rows) + 1), 4.2), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots()
    items = [(name.replace(" ", "\n"), row) for name, row in rows.items()]
    keys = [k for k in next(iter(rows.values())) if k.startswith("IC_")]
    lowest = min(row[k] for _, row in items for k in keys)
    grouped_bars(axes, items, keys, "Tracker sweep: IC on local ids", ylim=(max(0.0, lowest - 0.004), 1.0))
    axes.tick_params(axis="x", labelsize=7)
    figure.savefig(path, dpi=100)
    return path
