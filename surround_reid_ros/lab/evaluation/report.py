"""Plain-text tables (and an optional PNG) of scores, laid out for terminals and for the paper's tables.

A value that is missing or NaN (an empty denominator) prints as "-".
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from surround_reid_ros.core.text import Value, format_table, format_value
from surround_reid_ros.lab.evaluation.bootstrap import ORDER_LEVEL, RowDifference
from surround_reid_ros.lab.evaluation.metrics import EvaluationResult, Metrics, switch_counts
from surround_reid_ros.ros.topics import CAMERAS

# (header, Metrics attribute) of the per-camera table, rates first, then counts.
METRIC_COLUMNS: tuple[tuple[str, str], ...] = (
    ("IC", "ic"), ("recall", "recall"), ("precision", "precision"), ("MOTA", "mota"), ("IDF1", "idf1"),
    ("GT", "num_gt"), ("FP", "fp"), ("FN", "fn"), ("IDSW", "idsw"), ("Frag", "frag"),
    ("hand-over acc", "handover_accuracy"), ("hand-overs", "handovers"),
)
PAPER_COLUMNS: tuple[str, ...] = tuple(f"IC_{camera}" for camera in CAMERAS)
Row = tuple[str, Mapping[str, Value]]


def format_metrics_table(result: EvaluationResult, title: str | None = None, digits: int = 3) -> str:
    """One row per camera and an overall row, with the columns of METRIC_COLUMNS (without the
    hand-over columns for local ids: a local id never crosses cameras)."""
    columns = [c for c in METRIC_COLUMNS if result.mode != "local" or not c[1].startswith("handover")]
    named: list[tuple[str, Metrics]] = [*result.per_camera.items(), ("overall", result.overall)]
    rows = [[name] + [format_value(getattr(m, attr), digits) for _, attr in columns] for name, m in named]
    if title is None:
        title = f"{result.mode} identities, IoU >= {result.iou_threshold:g}"
    return format_table(["camera"] + [h for h, _ in columns], rows, title, rule_before=[len(rows) - 1])


SWITCH_KIND_NAMES = {
    "conflict": "conflict (two ids at once)",
    "handover": "hand-over to another id",
    "same_camera": "within one camera",
}


def format_switch_table(result: EvaluationResult, title: str | None = None) -> str:
    """Where the switches come from (``SwitchEvent.kind``): one row per kind and camera or camera
    pair (previous -> arrival), with its share of all switches. Empty string when there are none."""
    if title is None:
        title = f"{result.mode} id switches by kind ({len(result.switches)} in all)"
    return format_switch_counts(switch_counts(result.switches), title)


def format_switch_counts(counts: Mapping[str, Mapping[str, int]], title: str) -> str:
    """``switch_counts``' output as a table (its order kept); empty string when there are none."""
    total = sum(sum(c.values()) for c in counts.values())
    if not total:
        return ""
    rows = [[SWITCH_KIND_NAMES[kind], where, str(count), format_value(count / total, 3, percent=True)]
            for kind, by_where in counts.items() for where, count in by_where.items()]
    return format_table(["kind", "camera(s)", "IDSW", "% of IDSW"], rows, title)


def paper_row(result: EvaluationResult, extra: Sequence[str] = ("recall", "idf1")) -> dict[str, Value]:
    """A method's row for format_paper_table: IC per camera, then overall ``extra`` Metrics attributes."""
    row: dict[str, Value] = {}
    for column in PAPER_COLUMNS:
        metrics = result.per_camera.get(column.removeprefix("IC_"))
        row[column] = None if metrics is None else metrics.ic
    row.update({name: getattr(result.overall, name) for name in extra})
    return row


def format_paper_table(title: str, rows: Sequence[Row], columns: Sequence[str] = PAPER_COLUMNS,
                       reference: Sequence[Row] = (),
                       digits: int = 3, percent: bool = False) -> str:
    """The paper's layout: one row per method, IC_front / IC_left / IC_right (and any extra columns).

    ``reference`` rows (the numbers printed in the paper) come last, below a rule, so that
    measured and quoted numbers are never confused; a column a row lacks prints "-".
    """
    def cells(name: str, values: Mapping[str, Value]) -> list[str]:
        return [name] + [format_value(values.get(column), digits, percent) for column in columns]

    body = [cells(name, values) for name, values in rows]
    quoted = [cells(name, values) for name, values in reference]
    return format_table(["method", *columns], body + quoted, title, rule_before=[len(body)] if quoted else [])


def format_row_order(differences: Sequence[RowDifference], title: str, cameras: Sequence[str] = CAMERAS,
                     digits: int = 4, level: float = ORDER_LEVEL) -> str:
    """Whether a table's rows are in the order the paper's are: each pair's IC difference per camera
    with its bootstrap interval over sequences, and "above" / "below" / "level" (the interval
    holds 0, or leaves it out by less than one switch: ``RowDifference.verdict``)."""
    def cell(difference: RowDifference, cam: str) -> str:
        d, low, high = difference.per_camera[cam]
        if math.isnan(d):
            return "-"
        return f"{d:+.{digits}f} ({low:+.{digits}f}..{high:+.{digits}f}) {difference.verdict(cam)}"

    body = [[f"{d.row} minus {d.minus}"] + [cell(d, c) for c in cameras] for d in differences]
    header = ["rows", *(f"IC_{c}, {round(100 * level)} % interval" for c in cameras)]
    return format_table(header, body, title)


def plot_results(result: EvaluationResult, path: str | Path, title: str | None = None) -> Path:
    """Bars of IC, recall and IDF1 per camera and overall, saved as a PNG (matplotlib Agg, no display)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    names = [*result.per_camera, "overall"]
    metrics = [*result.per_camera.values(), result.overall]
    figure = Figure(figsize=(1.6 * len(names) + 2.5, 3.5), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    width = 0.25
    for offset, (label, attr) in enumerate((("IC", "ic"), ("recall", "recall"), ("IDF1", "idf1"))):
        values = [getattr(m, attr) for m in metrics]
        xs = [i + (offset - 1) * width for i in range(len(names))]
        axes.bar(xs, [0.0 if math.isnan(v) else v for v in values], width, label=label)
    axes.set_xticks(range(len(names)), names)
    axes.set_ylim(0.0, 1.05)
    axes.set_ylabel("score")
    axes.set_title(title or f"{result.mode} identities, IoU >= {result.iou_threshold:g}")
    axes.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0))
    path = Path(path)
    figure.savefig(path, dpi=100)
    return path


def grouped_bars(axes, rows: Sequence[Row], keys: Sequence[str], title: str,
                 ylim: tuple[float, float] = (0.0, 1.04), legend: bool = True) -> list[list[float]]:
    """One group of bars per row, one bar per key (missing values left out); returns the bars' x."""
    width = 0.8 / len(keys)
    xs_per_key = []
    for k, key in enumerate(keys):
        xs = [i + (k - (len(keys) - 1) / 2) * width for i in range(len(rows))]
        axes.bar(xs, [row.get(key, math.nan) for _, row in rows], width, label=key)
        xs_per_key.append(xs)
    axes.set_xticks(range(len(rows)), tick_labels(rows), fontsize=8)
    axes.set_ylim(*ylim)
    axes.set_title(title)
    if legend:
        axes.legend(fontsize=7, loc="upper left", ncol=len(keys))
    return xs_per_key


def ic_bars(axes, rows: Sequence[Row], title: str, ylim: tuple[float, float] = (0.0, 1.04)) -> None:
    """IC per camera of each row as grouped bars, the paper's values (``paper IC_<cam>``) as black
    ticks over them: the picture of the paper's ablation tables."""
    xs_per_cam = grouped_bars(axes, rows, [f"IC_{cam}" for cam in CAMERAS], title, ylim, legend=False)
    for k, (cam, xs) in enumerate(zip(CAMERAS, xs_per_cam, strict=True)):
        axes.scatter(xs, [row.get(f"paper IC_{cam}", math.nan) for _, row in rows], marker="_", s=200,
                     color="black", label="paper" if k == 0 else None)
    axes.legend(fontsize=7, loc="upper left", ncol=4)


def tick_labels(rows: Sequence[Row]) -> list[str]:
    """Row names for an axis, long ones broken before each "+" and at "constraint" so they do not collide."""
    return [name.replace(" +", "\n+").replace(" constraint", "\nconstraint") for name, _ in rows]
