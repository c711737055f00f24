"""`surround-reid ablate multi-camera`: the paper's Table 3 on the benchmark's test split.

Each test bag is tracked once by the three CameraTrackers (shipped weights, default
parameters: the "+IoU_R+C_R, N=4" configuration of Tables 1-2); every row then replays the
same tracklets through the FusionEngine with its own features and scores, and is scored on
global ids: IC per camera, recall, IDF1 and hand-over accuracy, the paper's numbers beside.

Rows: Baseline = plain BDB features (fixed Batch DropBlock mask) and appearance only;
+Attention module = attention-BDBnet features, appearance only; +Attention +Spatial = the
full method (s1 and s2, with the uncertainty gate, and the track-to-track merge that corrects
first associations later). Two extra rows: the full method without that merge (the paper's
association, at a target's first frames only), and the spatial constraint alone. A row whose
features are not given (the Baseline without plain BDB weights) is left out. Below the table:
the rows' order (each pair's IC difference per camera with a paired bootstrap interval over
the sequences, ``evaluation.bootstrap``), each sequence's IC per row, the full method's
switches by kind, and its conflict frames by what held the track-to-track step back
(``fusion.conflicts``).
"""

from __future__ import annotations

import json
import operator
import sys
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import partial, reduce
from pathlib import Path

from surround_reid_ros.core.fusion.interface import FeatureSource, FusionParams
from surround_reid_ros.core.geometry.rig import Rig
from surround_reid_ros.core.progress import progress_bar
from surround_reid_ros.core.text import format_table, format_value
from surround_reid_ros.core.tracking.camera_tracker import CameraTracker
from surround_reid_ros.lab.evaluation.bootstrap import row_differences
from surround_reid_ros.lab.evaluation.metrics import Metrics, summed_per_camera, switch_counts
from surround_reid_ros.lab.evaluation.report import (
    format_paper_table,
    format_row_order,
    format_switch_counts,
    grouped_bars,
    ic_bars,
)
from surround_reid_ros.lab.experiments.fusion_tuning import (
    MemoisedFeatures,
    Tally,
    TrackCache,
    features_key_of,
    format_blockers,
)
from surround_reid_ros.lab.offline import GraphSetting, track_bag
from surround_reid_ros.pipeline.builders import build_fusion_engine
from surround_reid_ros.pipeline.config import FusionConfig
from surround_reid_ros.ros.topics import CAMERAS

PAPER_TABLE3 = {"Baseline": (0.84, 0.85, 0.86), "+Attention module": (0.87, 0.92, 0.89),
                "+Attention +Spatial constraint": (0.94, 0.96, 0.97)}
COLUMNS = ("IC_front", "IC_left", "IC_right", "recall", "IDF1", "hand-over", "paper IC_front", "paper IC_left",
           "paper IC_right")


@dataclass(frozen=True)
class FusionVariant:
    name: str
    features: str | None  # key into the feature sources, None: no appearance
    params: FusionParams


# Each row with the threshold on s that did best for it on train sequences: the appearance rows on
# four (crossing_00, cut_in_00, overtaken_left_00, oncoming_00), spatial only and the full method
# (the engine's defaults) on the ten _00 and ten _01 ones with the shipped trackers (docs/design/fusion.md).
APPEARANCE_ONLY_THRESHOLD = 0.7
FULL_METHOD = "+Attention +Spatial constraint"
SPATIAL_ONLY_THRESHOLD = 0.4
# the paper's order of Table 3, each row above the one before: (row, the row it should be above)
TABLE3_ORDER = (("+Attention module", "Baseline"), (FULL_METHOD, "+Attention module"), (FULL_METHOD, "Baseline"))


def table3_variants(base: FusionParams) -> list[FusionVariant]:
    appearance = replace(base, use_spatial=False, threshold=APPEARANCE_ONLY_THRESHOLD,
                         appearance_only_threshold=APPEARANCE_ONLY_THRESHOLD)
    return [
        FusionVariant("Baseline", "bdb", appearance),
        FusionVariant("+Attention module", "attention", appearance),
        FusionVariant(FULL_METHOD, "attention", base),
        FusionVariant("+Att +Spatial, no merge", "attention", replace(base, merge_frames=0)),
        FusionVariant("Spatial constraint only", None, replace(base, use_appearance=False,
                                                               threshold=SPATIAL_ONLY_THRESHOLD)),
    ]


def _row(name: str, per_camera: dict[str, Metrics]) -> tuple[str, dict]:
    row: dict[str, float] = {f"IC_{c}": per_camera[c].ic for c in CAMERAS if c in per_camera}
    overall = reduce(operator.add, per_camera.values())
    row.update({"recall": overall.recall, "IDF1": overall.idf1, "hand-over": overall.handover_accuracy})
    paper = PAPER_TABLE3.get(name)
    if paper:
        row.update({f"paper IC_{c}": v for c, v in zip(CAMERAS, paper, strict=True)})
    return name, row


def plot_table3(rows: list[tuple[str, dict]], path: Path) -> Path:
    """Table 3 as bars (IC per camera, the paper's values as ticks) beside recall, IDF1 and hand-over."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(12, 3.8), layout="constrained")
    FigureCanvasAgg(figure)
    bars, others = figure.subplots(1, 2)
    ic_bars(bars, rows, "Table 3: IC on global ids")
    grouped_bars(others, rows, ("recall", "IDF1", "hand-over"), "recall, IDF1 and hand-over accuracy")
    figure.savefig(path, dpi=100)
    return path


def ablate_multi_camera(benchmark: Path, make_tracker: Callable[[], CameraTracker], rig: Rig,
                        features: Mapping[str, FeatureSource | Sequence[FeatureSource]],
                        base: FusionParams | None = None, max_sequences: int | None = None, split: str = "test",
                        progress: bool = True, json_path: Path | None = None, plot_path: Path | None = None,
                        cache: TrackCache | None = None, config: FusionConfig | None = None) -> str:
    """Table 3; with ``cache`` the tracks of a bag are read from (or kept in) it instead of tracked
    again, and so are each network's crop features (for sources that name their weights file, as
    ``FeatureExtractor`` does). Each crop's features are computed once per bag and network and
    shared by the rows that use them.

    A feature key may name several networks (e.g. one per training seed): every row that uses it
    then runs once per network, and its numbers pool them (the mean IC over the networks, as each
    has the same matches); its row order interval draws the networks again as well as the sequences
    (``evaluation.bootstrap.ic_difference_over_runs``), and each network's row is printed below."""
    networks = {key: [source] if not isinstance(source, Sequence) else list(source)
                for key, source in features.items()}
    bags = sorted(p for p in (benchmark / split).iterdir() if (p / "metadata.yaml").exists())[:max_sequences]
    config = config or FusionConfig()  # the graph's fusion: its spatial constraint and regions for every row
    variants = [v for v in table3_variants(base or config.fusion) if v.features is None or v.features in networks]
    runs = {v.name: [Tally() for _ in (networks[v.features] if v.features else [None])] for v in variants}
    # each network's features are kept in the cache under its weights' digest (None: not kept)
    digests = {key: [features_key_of(source) if cache is not None else None for source in sources]
               for key, sources in networks.items()}
    begin = time.monotonic()
    bar = progress_bar(len(bags), "ablate multi-camera", progress, unit="sequence")
    for bag in bags:
        frames = cache.tracks(bag, make_tracker) if cache is not None else track_bag(bag, make_tracker)
        # a digest is only there with a cache
        memos = {key: [cache.features(bag, source, digest) if digest else MemoisedFeatures(source)
                       for source, digest in zip(sources, digests[key], strict=True)]
                 for key, sources in networks.items()}
        for v in variants:
            for k, tally in enumerate(runs[v.name]):
                make = partial(build_fusion_engine, replace(config, fusion=v.params), rig,
                               memos[v.features][k] if v.features else None)
                # the full method also with what held its merge back at each conflict frame
                tally.add(bag.name, frames, make(), explain=make if v.name == FULL_METHOD else None)
        for key in networks:
            for memo, digest in zip(memos[key], digests[key], strict=True):
                if digest:
                    cache.keep(bag, memo, digest)
        bar.update(1)
        bar.set_postfix_str(bag.name)
    bar.close()
    print(f"ablate: {len(bags)} sequences in {time.monotonic() - begin:.0f} s", file=sys.stderr)
    switches = {name: [e for t in tallies for e in t.switches] for name, tallies in runs.items()}
    blockers = dict(sum((Counter(t.blockers) for t in runs.get(FULL_METHOD, [])), Counter()))
    # sequence -> row -> IC over the three cameras, pooled over the row's networks
    per_sequence = {b.name: {name: reduce(operator.add, _pooled(t, b.name).values()).ic for name, t in runs.items()}
                    for b in bags}
    rows = [_row(v.name, _pooled(runs[v.name])) for v in variants]
    several = {name: [_row(f"{name} [{k + 1}]", t.per_camera)[1] for k, t in enumerate(tallies)]
               for name, tallies in runs.items() if len(tallies) > 1}
    order = row_differences({name: [t.per_sequence_camera for t in tallies] for name, tallies in runs.items()},
                            TABLE3_ORDER, CAMERAS)
    if json_path is not None:
        json_path.write_text(json.dumps({"sequences": [b.name for b in bags], "table3": dict(rows),
                                         "networks": {name: len(tallies) for name, tallies in runs.items()},
                                         "per_network": several,
                                         "table3_order": [d.to_dict() for d in order],
                                         "per_sequence_ic": per_sequence,
                                         "switches_by_kind": {n: switch_counts(e) for n, e in switches.items()},
                                         "conflict_blockers": {FULL_METHOD: blockers} if FULL_METHOD in runs else {}},
                                        indent=1))
    if plot_path is not None:
        plot_table3(rows, plot_path)
    counts = sorted({len(t) for t in runs.values()} - {1})
    pooled_note = f", rows of {' / '.join(map(str, counts))} networks pooled" if counts else ""
    table = format_paper_table(f"Table 3: cross-camera matching (IC on global ids, {split} split{pooled_note})",
                               rows, COLUMNS)
    if several:
        table += "\n" + format_table(["network", *COLUMNS[:6]],
                                      [[f"{name} [{k + 1}]"] + [format_value(r.get(c)) for c in COLUMNS[:6]]
                                       for name, per in several.items() for k, r in enumerate(per)],
                                      title="each network's row")
    breakdown = format_switch_counts(switch_counts(switches.get(FULL_METHOD, [])),
                                     f"{FULL_METHOD}: global id switches by kind")
    text = table + "\n\n" + format_row_order(order, "Table 3's row order: IC differences, bootstrap over the "
                                                  "sequences" + (" and networks" if several else ""), digits=3)
    text += "\n\n" + format_per_sequence(per_sequence, [v.name for v in variants]) + "\n\n" + breakdown
    if FULL_METHOD in runs:
        text += "\n\n" + format_blockers({FULL_METHOD: blockers})
    return text


def _pooled(tallies: Sequence[Tally], sequence: str | None = None) -> dict[str, Metrics]:
    """Per-camera scores summed over a row's networks (and, without ``sequence``, over sequences)."""
    return summed_per_camera(t.per_camera if sequence is None else t.per_sequence_camera.get(sequence, {})
                             for t in tallies)


def format_per_sequence(per_sequence: dict[str, dict[str, float]], names: list[str]) -> str:
    """Each sequence's IC over the three cameras per row: which scenarios the numbers come from."""
    short = [f"({k + 1})" for k in range(len(names))]
    body = [[seq] + [format_value(ic.get(n)) for n in names] for seq, ic in per_sequence.items()]
    legend = ", ".join(f"{s} {n}" for s, n in zip(short, names, strict=True))
    return format_table(["sequence", *short], body, title="IC over the three cameras per sequence") + "\n" + legend


def table3(benchmark: Path, tracker_weights: Path | None, reid_weights: Sequence[Path | None],
           baseline_weights: Sequence[Path], threads: int, setting: GraphSetting, cache_dir: Path | None = None,
           **options) -> str:
    """Table 3 with the shipped (or given) networks: ``ablate multi-camera``. The attention rows use
    ``reid_weights`` (several: pooled), the Baseline row ``baseline_weights`` (left out, with a
    line saying how to train them, when they are missing); the trackers, the rules' defaults, the
    spatial constraint and the rig are the graph file's (``setting``); ``options`` go to
    ``ablate_multi_camera``."""
    from surround_reid_ros.core.errors import UserError
    from surround_reid_ros.core.reid.extractor import FeatureExtractor
    from surround_reid_ros.lab.experiments.fusion_tuning import track_cache
    from surround_reid_ros.pipeline.builders import camera_tracker_factory, rig_of

    for path in reid_weights:
        if path is not None and not path.is_file():
            raise UserError(f"re-ID weights {path} not found")
    make = camera_tracker_factory(tracker_weights)
    features = {"attention": [FeatureExtractor(path) for path in reid_weights]}
    missing = [path for path in baseline_weights if not path.is_file()]
    if not missing:
        features["bdb"] = [FeatureExtractor(path) for path in baseline_weights]
    else:
        print(f"ablate: no plain BDB weights at {missing[0]}, so no Baseline row; train them with: "
              f"surround-reid train-reid --drop batch --out {missing[0].parent}", file=sys.stderr)
    tracker = setting.tracker
    cache = (track_cache(cache_dir, tracker_weights, (tracker.tracking, tracker.step), threads, reid_weights[0])
             if cache_dir is not None else None)
    return ablate_multi_camera(benchmark, lambda: make(tracker.tracking, tracker.step), rig_of(setting.fusion),
                               features, config=setting.fusion, cache=cache,
                               **options)
