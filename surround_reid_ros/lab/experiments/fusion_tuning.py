"""`surround-reid tune-fusion`: sweeps of the fusion's parameters on benchmark sequences.

The camera trackers do not depend on the fusion's parameters, and they are most of the cost, so
each sequence is tracked once (``offline.track_bag``) and its tracks are kept on disk
(``TrackCache``), keyed by what made them: the bag, the tracker weights and parameters, the
torch thread count and the package's source code (``io.cache``). Every variant then replays
those tracks through its own ``FusionEngine`` (``offline.fuse``, the code the ablation and the
node run) and is scored on global ids. Appearance features are memoised per crop
(``MemoisedFeatures``) and kept on disk too, so a sweep costs about the fusion's own work:
seconds per sequence and variant.

A setting is ``NAME=V1,V2,...`` with NAME a ``FusionParams`` field or ``spatial.`` and a
``SpatialParams`` field. Without ``grid`` each value is one variant, the others at their
defaults (one factor at a time); with ``grid`` every combination is. The defaults are always
the first row, and every row says how far its IC is from them.
"""

from __future__ import annotations

import json
import math
import operator
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from fnmatch import fnmatch
from functools import partial, reduce
from pathlib import Path
from typing import Any

import numpy as np

from surround_reid_ros.core.errors import UserError
from surround_reid_ros.core.fusion.engine import FusionEngine
from surround_reid_ros.core.fusion.interface import FeatureSource, FusionParams
from surround_reid_ros.core.fusion.reconciliation import MERGE_BLOCKERS
from surround_reid_ros.core.fusion.spatial import SpatialParams
from surround_reid_ros.core.geometry.rig import Rig
from surround_reid_ros.core.progress import progress_bar
from surround_reid_ros.core.text import format_table, format_value
from surround_reid_ros.core.tracking.camera_tracker import CameraTracker
from surround_reid_ros.lab.cache import bag_digest, file_digest, fingerprint, load, source_digest, store
from surround_reid_ros.lab.evaluation.metrics import Metrics, SwitchEvent, evaluate, summed_per_camera, switch_counts
from surround_reid_ros.lab.evaluation.report import grouped_bars
from surround_reid_ros.lab.evaluation.tables import FrameData
from surround_reid_ros.lab.experiments import sweep
from surround_reid_ros.lab.experiments.conflicts import conflict_blockers
from surround_reid_ros.lab.offline import GraphSetting, TrackedFrame, fuse, track_bag
from surround_reid_ros.pipeline.builders import build_fusion_engine
from surround_reid_ros.pipeline.config import FusionConfig
from surround_reid_ros.ros.topics import CAMERAS

SPATIAL_PREFIX = "spatial."


# -- settings and variants -----------------------------------------------------
SCHEMA = {"": FusionParams, SPATIAL_PREFIX: SpatialParams}
WHAT = "fusion parameter"


def parse_setting(text: str) -> tuple[str, list[bool | int | float]]:
    """``"threshold=0.5,0.6"`` -> ("threshold", [0.5, 0.6]), each value of the field's type."""
    return sweep.parse_setting(text, SCHEMA, WHAT)


@dataclass(frozen=True)
class Variant:
    name: str
    fusion: FusionParams
    spatial: SpatialParams


def make_variants(settings: Sequence[tuple[str, list]], grid: bool = False,
                  base: Sequence[tuple[str, Any]] = (), extra: Sequence[sweep.Assignment] = (),
                  start: tuple[FusionParams, SpatialParams] | None = None) -> list[Variant]:
    """The defaults (``start``, the graph file's, moved by ``base``) first, then one variant per value
    (or per combination), then one per ``extra`` assignment (``--variant``)."""
    fusion, spatial = start or (FusionParams(), SpatialParams())
    defaults = {"": fusion, SPATIAL_PREFIX: spatial}
    return [Variant(name, objs[""], objs[SPATIAL_PREFIX])
            for name, objs in sweep.variants(defaults, settings, SCHEMA, grid, list(base), extra)]


# -- caches --------------------------------------------------------------------
@dataclass
class TrackCache:
    """Tracks (and crop features) per sequence under ``root``: ``<sequence>/tracks-<fp>.pkl`` and,
    one per re-ID network, ``<sequence>/features_<network>-<fp>.pkl``; a file of another
    fingerprint of the same kind (other tracks, other code) is replaced when rebuilt,
    so several networks' features live side by side in one cache."""

    root: Path
    tracker_key: str  # what made the tracks besides the bag (weights digest, parameters, threads)
    features_key: str  # what makes the features (re-ID weights digest)
    tracked: int = 0  # sequences tracked in this run (not read from the cache)

    def _path(self, bag: Path, kind: str, key: str) -> Path:
        return self.root / bag.name / f"{kind}-{fingerprint(source_digest(), bag_digest(bag), key)}.pkl"

    def tracks(self, bag: Path, make_tracker: Callable[[], CameraTracker]) -> list[TrackedFrame]:
        path = self._path(bag, "tracks", self.tracker_key)
        frames = load(path)
        if frames is None:
            frames = track_bag(bag, make_tracker)
            store(path, frames)
            self.tracked += 1
        return frames

    def features_path(self, bag: Path, features_key: str | None = None) -> Path:
        """Where the crop features of ``features_key`` (a weights digest; default this cache's
        network) on this bag's tracks are kept."""
        key = features_key or self.features_key
        return self._path(bag, f"features_{fingerprint(key)[:8]}", self.tracker_key + "|" + key)

    def features(self, bag: Path, source: FeatureSource, features_key: str | None = None) -> MemoisedFeatures:
        """``source`` memoised, with the features kept for it on this bag before (``keep`` writes
        them back)."""
        return MemoisedFeatures(source, load(self.features_path(bag, features_key)) or {})

    def keep(self, bag: Path, memo: MemoisedFeatures, features_key: str | None = None) -> None:
        """Write the memo's features to the cache if it computed any."""
        if memo.computed:
            store(self.features_path(bag, features_key), memo.memo)


def features_key_of(source: object) -> str | None:
    """The cache key of a feature source's network: its weights file's digest (None for a source
    that names no weights file, whose features are then not kept on disk)."""
    weights = getattr(source, "weights", None)
    return file_digest(Path(weights)) if weights is not None and Path(weights).is_file() else None


def track_cache(root: Path, tracker_weights: Path | None, tracker_params: object, threads: int,
                reid_weights: Path | None) -> TrackCache:
    """The cache of tracks made by these weights (None: the shipped ones), parameters and torch
    threads (thread count changes tracks in the sixth decimal), with features of these re-ID weights."""
    from surround_reid_ros.core.reid.weights import SHIPPED as REID_WEIGHTS
    from surround_reid_ros.core.tracking.weights import SHIPPED as TRACKER_WEIGHTS

    tracker_weights, reid_weights = Path(tracker_weights or TRACKER_WEIGHTS), Path(reid_weights or REID_WEIGHTS)
    for path in (tracker_weights, reid_weights):
        if not path.is_file():
            raise UserError(f"weights {path} not found")
    return TrackCache(root, tracker_key=f"{file_digest(tracker_weights)}|{tracker_params!r}|{threads}",
                      features_key=file_digest(reid_weights))


class MemoisedFeatures:
    """A FeatureSource that computes each (frame, box) crop's feature once.

    Frames are named by ``image.key`` (``offline.FrameImage``); the frame is decoded only when a
    box is new. An image without a key is passed through. ``memo`` can be saved and loaded."""

    decodes_itself = True

    def __init__(self, inner: FeatureSource, memo: dict | None = None) -> None:
        self.inner = inner
        self.memo: dict[tuple[str, int, bytes], np.ndarray] = memo if memo is not None else {}
        self.computed = 0

    def extract(self, image, boxes: np.ndarray) -> np.ndarray | None:
        key = getattr(image, "key", None)
        if key is None:
            frame = image() if callable(image) else image
            return None if frame is None else self.inner.extract(frame, boxes)
        keys = [(*key, np.asarray(b, np.float64).tobytes()) for b in boxes]
        missing = [i for i, k in enumerate(keys) if k not in self.memo]
        if missing:
            frame = image()
            if frame is None:
                return None
            new = self.inner.extract(frame, np.asarray(boxes)[missing])
            if new is None:
                return None
            for i, feature in zip(missing, new, strict=True):
                self.memo[keys[i]] = feature
            self.computed += len(missing)
        return np.stack([self.memo[k] for k in keys])


# -- the sweep -----------------------------------------------------------------
RANGE_BINS = ((10.0, "<10 m"), (20.0, "10-20 m"), (math.inf, ">=20 m"))
NO_GROUND = "no ground"
RANGE_NAMES = (*(name for _, name in RANGE_BINS), NO_GROUND)


def switch_ranges(frames: Sequence[FrameData], switches: Sequence[SwitchEvent], rig: Rig) -> dict[str, dict[str, int]]:
    """Switches by kind and by how far from the car (the vehicle frame's origin) their vehicle was:
    the ground point under its ground-truth box's bottom centre, through the camera model; "no
    ground" where that pixel's ray does not meet the ground (at or above the horizon: far)."""
    index = {(f.camera, f.stamp_ns): f for f in frames}
    out: dict[str, dict[str, int]] = {}
    for event in switches:
        frame = index.get((event.camera, event.stamp_ns))
        hit = np.flatnonzero(frame.gt_ids == event.gt_id) if frame is not None else []
        where = NO_GROUND
        if len(hit):
            box = frame.gt_boxes[hit[0]]
            ground = rig[event.camera].pixel_to_ground(np.array([[0.5 * (box[0] + box[2]), box[3]]]))[0]
            distance = float(np.hypot(ground[0], ground[1]))
            if math.isfinite(distance):
                where = next(name for limit, name in RANGE_BINS if distance < limit)
        by_range = out.setdefault(event.kind, {})
        by_range[where] = by_range.get(where, 0) + 1
    return out


@dataclass
class Tally:
    """One variant's scores summed over sequences (the sweep's and Table 3's rows)."""

    per_camera: dict[str, Metrics] = field(default_factory=dict)
    switches: list[SwitchEvent] = field(default_factory=list)
    per_sequence_camera: dict[str, dict[str, Metrics]] = field(default_factory=dict)  # sequence -> camera -> scores
    by_range: dict[str, dict[str, int]] = field(default_factory=dict)
    blockers: dict[str, int] = field(default_factory=dict)  # conflict frames by what held the merge back

    def add(self, sequence: str, frames: list, engine: FusionEngine,
            explain: Callable[[], FusionEngine] | None = None) -> None:
        """One sequence fused by ``engine`` and scored; with ``explain`` (a maker of engines equal to
        a fresh ``engine``), also its conflict frames by what held the track-to-track step back."""
        fused = fuse(frames, engine)
        result = evaluate(fused, mode="global")
        if explain is not None:
            for reason, n in conflict_blockers(frames, result.switches, explain).items():
                self.blockers[reason] = self.blockers.get(reason, 0) + n
        self.per_sequence_camera[sequence] = dict(result.per_camera)
        self.switches += result.switches
        for kind, counts in switch_ranges(fused, result.switches, engine.rig).items():
            mine = self.by_range.setdefault(kind, {})
            for where, n in counts.items():
                mine[where] = mine.get(where, 0) + n
        self.per_camera = summed_per_camera([self.per_camera, result.per_camera])

    @property
    def per_sequence(self) -> dict[str, float]:
        """Each sequence's IC over the three cameras (switches and matches summed, as ``overall``)."""
        return {seq: reduce(operator.add, cams.values()).ic if cams else float("nan")
                for seq, cams in self.per_sequence_camera.items()}

    def row(self) -> dict[str, Any]:
        overall = reduce(operator.add, self.per_camera.values())
        kinds = switch_counts(self.switches)
        row: dict[str, Any] = {f"IC_{c}": self.per_camera[c].ic for c in CAMERAS if c in self.per_camera}
        row.update({"IC": overall.ic, "recall": overall.recall, "IDF1": overall.idf1,
                    "hand-over": overall.handover_accuracy, "switches": overall.idsw})
        row.update({kind: sum(by.values()) for kind, by in kinds.items()})
        conflicts = self.by_range.get("conflict", {})
        row.update({f"conflict {name}": conflicts.get(name, 0) for name in RANGE_NAMES})
        return row


def select_sequences(benchmark: Path, split: str, patterns: Sequence[str] | None) -> list[Path]:
    folder = benchmark / split
    if not folder.is_dir():
        from surround_reid_ros.lab.simulation.benchmark import simulate_hint
        raise UserError(f"no {split} split under {benchmark}; {simulate_hint(benchmark, split)}")
    bags = sorted(p for p in folder.iterdir() if (p / "metadata.yaml").exists())
    if patterns:
        bags = [b for b in bags if any(fnmatch(b.name, pat) for pat in patterns)]
        if not bags:
            raise UserError(f"no {split} sequence matches {' '.join(patterns)}")
    return bags


def tune_fusion(bags: Sequence[Path], make_tracker: Callable[[], CameraTracker], rig: Rig,
                features: FeatureSource | None, variants: Sequence[Variant], cache: TrackCache,
                progress: bool = True, json_path: Path | None = None, plot_path: Path | None = None,
                explain: bool = False, config: FusionConfig | None = None) -> str:
    """Replays every variant over every bag; the table of IC per camera, overall IC (and its
    difference from the defaults), recall, IDF1, hand-over accuracy and switches by kind; with
    ``explain``, also the conflict frames by what held the track-to-track step back
    (``fusion.conflicts``, one more replay per variant)."""
    tallies = {v.name: Tally() for v in variants}
    begin = time.monotonic()
    config = config or FusionConfig()  # each variant's engine is the graph's fusion with its own parameters
    bar = progress_bar(len(bags), "tune-fusion", progress, unit="sequence")
    for bag in bags:
        frames = cache.tracks(bag, make_tracker)
        memo = cache.features(bag, features) if features is not None else None
        for v in variants:
            make = partial(build_fusion_engine, replace(config, fusion=v.fusion, spatial=v.spatial), rig, memo)
            tallies[v.name].add(bag.name, frames, make(), explain=make if explain else None)
        if memo is not None:
            cache.keep(bag, memo)
        bar.update(1)
        bar.set_postfix_str(f"{bag.name}, {cache.tracked} tracked")
    bar.close()
    print(f"tune-fusion: {len(bags)} sequences in {time.monotonic() - begin:.0f} s, {cache.tracked} tracked",
          file=sys.stderr)
    rows = {v.name: tallies[v.name].row() for v in variants}
    if json_path is not None:
        json_path.write_text(json.dumps({
            "sequences": [b.name for b in bags],
            "variants": {v.name: {"fusion": v.fusion.__dict__, "spatial": v.spatial.__dict__} for v in variants},
            "rows": rows, "per_sequence_ic": {v.name: tallies[v.name].per_sequence for v in variants},
            "switches_by_kind": {v.name: switch_counts(tallies[v.name].switches) for v in variants},
            "switches_by_range": {v.name: tallies[v.name].by_range for v in variants},
            **({"conflict_blockers": {v.name: tallies[v.name].blockers for v in variants}} if explain else {})},
            indent=1))
    if plot_path is not None:
        plot_sweep(rows, plot_path)
    table = format_sweep(rows, [b.name for b in bags])
    if explain:
        table += "\n\n" + format_blockers({v.name: tallies[v.name].blockers for v in variants})
    return table


def format_blockers(blockers: dict[str, dict[str, int]]) -> str:
    """Rows: what held the track-to-track step back at a conflict frame; columns: the variants."""
    names = list(blockers)
    body = [[reason, *(str(blockers[n].get(reason, 0)) for n in names)] for reason in MERGE_BLOCKERS]
    body.append(["all conflict frames", *(str(sum(blockers[n].values())) for n in names)])
    title = "Conflict frames by what held the track-to-track step back (FusionEngine.merge_blocker)"
    return format_table(["reason", *names], body, title=title, rule_before=[len(body) - 1])


def plot_sweep(rows: dict[str, dict[str, Any]], path: Path) -> Path:
    """IC per camera and over the three of each variant (the axis zoomed to where they differ), and its
    conflicts stacked by the vehicle's distance from the car."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    items = list(rows.items())
    figure = Figure(figsize=(max(8.0, 1.6 * len(items) + 4), 4.2), layout="constrained")
    FigureCanvasAgg(figure)
    ic_axes, conflict_axes = figure.subplots(1, 2)
    keys = [k for k in items[0][1] if k.startswith("IC_")] + ["IC"]
    values = [row[k] for _, row in items for k in keys if math.isfinite(row[k])]
    low, high = (min(values), max(values)) if values else (0.0, 1.0)
    pad = max(0.002, 0.15 * (high - low))
    grouped_bars(ic_axes, items, keys, "IC on global ids", ylim=(low - pad, min(1.0, high + pad) + pad))
    labels = [name.replace(" ", "\n").replace(SPATIAL_PREFIX, SPATIAL_PREFIX + "\n") for name, _ in items]
    ic_axes.set_xticks(range(len(items)), labels, fontsize=7)
    bottom = np.zeros(len(items))
    for name in RANGE_NAMES:
        counts = np.array([row[f"conflict {name}"] for _, row in items], float)
        conflict_axes.bar(range(len(items)), counts, 0.6, bottom=bottom, label=name)
        bottom += counts
    conflict_axes.set_xticks(range(len(items)), labels, fontsize=7)
    conflict_axes.set_title("conflicts by the vehicle's distance from the car")
    conflict_axes.legend(fontsize=7)
    figure.savefig(path, dpi=100)
    return path


def format_sweep(rows: dict[str, dict[str, Any]], sequences: Sequence[str]) -> str:
    ic_columns = [k for k in next(iter(rows.values())) if k.startswith("IC_")]
    ranges = [f"conflict {name}" for name in RANGE_NAMES]
    header = ["variant", *ic_columns, "IC", "dIC", "recall", "IDF1", "hand-over", "switches", "conflict",
              *RANGE_NAMES, "handover", "same_camera"]
    default_ic = next(iter(rows.values()))["IC"]
    body = []
    for name, row in rows.items():
        diff = row["IC"] - default_ic
        body.append([name, *(format_value(row[c], 4) for c in ic_columns), format_value(row["IC"], 4),
                     f"{diff:+.4f}", format_value(row["recall"], 3), format_value(row["IDF1"], 3),
                     format_value(row["hand-over"], 3), str(row["switches"]), str(row["conflict"]),
                     *(str(row[r]) for r in ranges), str(row["handover"]), str(row["same_camera"])])
    title = (f"Fusion sweep over {len(sequences)} sequences (IC on global ids; dIC: against the defaults; "
             "conflicts by the vehicle's distance from the car)")
    return format_table(header, body, title=title, rule_before=[1])


def sweep_fusion(bags: Sequence[Path], variants: Sequence[Variant], cache_dir: Path, tracker_weights: Path | None,
                 reid_weights: Path | None, threads: int, setting: GraphSetting, **options) -> str:
    """``tune-fusion``: the shipped (or given) networks' tracks of every bag, made by the graph file's
    tracker setting and cached in ``cache_dir``, replayed through every variant on the graph's rig;
    ``options`` go to ``tune_fusion``."""
    from surround_reid_ros.core.reid.extractor import FeatureExtractor
    from surround_reid_ros.pipeline.builders import camera_tracker_factory, rig_of

    tracker = setting.tracker
    cache = track_cache(cache_dir, tracker_weights, (tracker.tracking, tracker.step), threads, reid_weights)
    make = camera_tracker_factory(tracker_weights)
    return tune_fusion(bags, lambda: make(tracker.tracking, tracker.step), rig_of(setting.fusion),
                       FeatureExtractor(reid_weights), variants, cache, config=setting.fusion, **options)
