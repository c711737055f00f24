"""`surround-reid`: The paper's tables and the parameter sweeps: ablate, tune-fusion, tune-tracker."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from surround_reid_ros.cli.arguments import (
    AddCommand,
    output_file,
    positive_int,
)
from surround_reid_ros.core.errors import UserError
from surround_reid_ros.core.reid.weights import BASELINE as BASELINE_REID_WEIGHTS


def parse_sweep_arguments(args: argparse.Namespace, schema, what: str):
    """The ``--set`` settings, the ``--base`` assignment and the ``--variant`` assignments of
    ``add_sweep_arguments``, typed by ``schema`` (tune-fusion's or tune-tracker's)."""
    from surround_reid_ros.lab.experiments import sweep

    return ([sweep.parse_setting(t, schema, what) for t in args.set or []],
            sweep.parse_base(args.base or [], schema, what),
            sweep.parse_variants(args.variant or [], schema, what))


# -- parser --------------------------------------------------------------------


def add_sweep_arguments(p: argparse.ArgumentParser, names: str, base_example: str, variant_example: str) -> None:
    """The options tune-fusion and tune-tracker share: the settings and the sequences."""
    p.add_argument("--set", action="append", metavar="NAME=V1,V2",
                   help=f"values of one parameter, repeatable: {names}; each value is one variant")
    p.add_argument("--grid", action="store_true", help="every combination of the --set values instead of one "
                                                       "parameter at a time")
    p.add_argument("--base", action="append", metavar="NAME=VALUE",
                   help=f"move the defaults of every variant, repeatable (e.g. {base_example})")
    p.add_argument("--variant", action="append", nargs="+", metavar="NAME=VALUE",
                   help="one variant that sets several parameters together, repeatable (e.g. --variant "
                        f"{variant_example}); after the --set variants")
    p.add_argument("--benchmark", type=Path, default=Path("bags/benchmark"), help="benchmark folder")
    p.add_argument("--split", choices=["train", "test", "holdout"], default="train",
                   help="which split (default train: choose there, confirm on test once; holdout: "
                        "simulate --benchmark DIR --holdout)")
    p.add_argument("--sequences", nargs="+", metavar="PATTERN",
                   help="only sequences whose names match these shell patterns (e.g. '*_00')")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def graph_setting(params: Path | None):
    """The graph file's tracker and fusion setting, where the offline runs start from."""
    from surround_reid_ros.lab.offline import graph_setting as read

    return read(params)


PARAMS_HELP = ("graph params file whose camera trackers' and fusion's sections every run starts from (default: "
               "the package's params/graph.yaml: the nodes' parameters)")


def run_ablate(args: argparse.Namespace) -> int:
    import torch

    from surround_reid_ros.lab.experiments.tracker_ablation import ablate_single_camera
    from surround_reid_ros.lab.simulation.benchmark import simulate_hint

    split = args.split
    if args.tables != [1, 2] and args.study != "single-camera":
        raise UserError("--tables picks single-camera's tables (1, 2); multi-camera has Table 3 only")
    if args.jobs != 1 and args.study != "single-camera":
        raise UserError("--jobs is single-camera's (each row and sequence a process); multi-camera runs in one")
    if args.base and args.study != "single-camera":
        raise UserError("--base moves single-camera's tracker parameters; multi-camera's are tune-fusion's")
    if not (args.benchmark / split).is_dir():
        raise UserError(f"no {split} split under {args.benchmark}; {simulate_hint(args.benchmark, split)}")
    torch.set_num_threads(args.threads)
    setting = graph_setting(args.params)
    if args.study == "single-camera":
        from surround_reid_ros.lab.experiments import sweep
        from surround_reid_ros.lab.experiments.tracker_tuning import SCHEMA, WHAT

        base = sweep.parse_base(args.base or [], SCHEMA, WHAT)
        if args.weights is not None and not args.weights.is_file():
            raise UserError(f"weights {args.weights} not found")
        print(ablate_single_camera(args.benchmark, args.weights, args.max_sequences, json_path=args.json,
                                   plot_path=args.plot, split=split, tables=tuple(sorted(set(args.tables))),
                                   jobs=args.jobs, threads=args.threads, base=base, cache=args.cache,
                                   setting=setting, progress=not args.quiet))
    else:
        from surround_reid_ros.lab.experiments.fusion_ablation import table3

        print(table3(args.benchmark, args.weights, args.reid_weights or [None], args.baseline_weights, args.threads,
                     setting, cache_dir=args.cache, max_sequences=args.max_sequences, split=split, json_path=args.json,
                     plot_path=args.plot, progress=not args.quiet))
    for path in (args.json, args.plot):
        if path is not None:
            print(f"ablate: wrote {path}", file=sys.stderr)
    return 0


def run_tune_fusion(args: argparse.Namespace) -> int:
    import torch

    from surround_reid_ros.lab.experiments.fusion_tuning import (
        SCHEMA,
        WHAT,
        make_variants,
        select_sequences,
        sweep_fusion,
    )

    settings, base, extra = parse_sweep_arguments(args, SCHEMA, WHAT)
    setting = graph_setting(args.params)
    variants = make_variants(settings, grid=args.grid, base=base, extra=extra,
                             start=(setting.fusion.fusion, setting.fusion.spatial))
    bags = select_sequences(args.benchmark, args.split, args.sequences)
    torch.set_num_threads(args.threads)
    print(f"tune-fusion: {len(variants)} variants x {len(bags)} {args.split} sequences; tracks cached in "
          f"{args.cache}", file=sys.stderr)
    print(sweep_fusion(bags, variants, args.cache, args.weights, args.reid_weights, args.threads, setting,
                       json_path=args.json, plot_path=args.plot, explain=args.explain_conflicts,
                       progress=not args.quiet))
    for path in (args.json, args.plot):
        if path is not None:
            print(f"tune-fusion: wrote {path}", file=sys.stderr)
    return 0


def run_tune_tracker(args: argparse.Namespace) -> int:
    from surround_reid_ros.lab.experiments.fusion_tuning import select_sequences
    from surround_reid_ros.lab.experiments.tracker_tuning import SCHEMA, WHAT, make_tracker_variants, tune_tracker

    settings, base, extra = parse_sweep_arguments(args, SCHEMA, WHAT)
    setting = graph_setting(args.params)
    variants = make_tracker_variants(settings, grid=args.grid, base=base, extra=extra,
                                     defaults=setting.tracker.tracking)
    bags = select_sequences(args.benchmark, args.split, args.sequences)
    if args.weights is not None and not args.weights.is_file():
        raise UserError(f"weights {args.weights} not found")
    print(f"tune-tracker: {len(variants)} variants x {len(bags)} {args.split} sequences, {args.jobs} processes",
          file=sys.stderr)
    print(tune_tracker(bags, variants, args.weights, jobs=args.jobs, threads=args.threads, progress=not args.quiet,
                       json_path=args.json,
                       plot_path=args.plot, cache=None if args.no_cache else args.cache, step=setting.tracker.step))
    for path in (args.json, args.plot):
        if path is not None:
            print(f"tune-tracker: wrote {path}", file=sys.stderr)
    return 0


def register(add: AddCommand) -> None:
    """Add the ablate, tune-fusion, tune-tracker command(s)."""
    p = add("ablate", run_ablate, "Reproduce the paper's ablation tables on the test split (single-camera: "
                                  "Tables 1 and 2; multi-camera: Table 3).")
    p.add_argument("study", choices=["single-camera", "multi-camera"], help="which tables")
    p.add_argument("--benchmark", type=Path, default=Path("bags/benchmark"), help="benchmark folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--params", type=Path, metavar="FILE", help=PARAMS_HELP)
    p.add_argument("--weights", type=Path, help="tracker weights (default: the shipped light model)")
    p.add_argument("--max-sequences", type=positive_int, help="only the first N sequences of the split (quick look)")
    p.add_argument("--json", type=output_file, help="also write the tables' numbers to this JSON file")
    p.add_argument("--plot", type=output_file, help="also draw the tables to this PNG")
    p.add_argument("--threads", type=positive_int, default=2,
                   help="torch threads (per process with --jobs; default 2, the README's numbers use 1)")
    p.add_argument("--reid-weights", type=Path, nargs="+", metavar="FILE",
                   help="multi-camera: attention-BDBnet weights (default: shipped); several (e.g. one per "
                        "training seed): the rows that use them are measured with each and pooled")
    p.add_argument("--baseline-weights", type=Path, nargs="+", default=[BASELINE_REID_WEIGHTS], metavar="FILE",
                   help="multi-camera: plain BDB weights of the Baseline row (default: the shipped ones, "
                        "from surround-reid train-reid --drop batch); several: pooled, as --reid-weights")
    p.add_argument("--split", choices=["test", "train", "holdout"], default="test",
                   help="which split (default test, the tables' split; train: for tuning the fusion parameters; "
                        "holdout: 20 sequences that chose nothing, for the row orders, from "
                        "simulate --benchmark DIR --holdout)")
    p.add_argument("--tables", type=int, nargs="+", choices=[1, 2], default=[1, 2], metavar="N",
                   help="single-camera: which of Tables 1 and 2 to run (default both; Table 2's N=4 row is "
                        "Table 1's full method, run again when Table 1 is not)")
    p.add_argument("--jobs", type=positive_int, default=1,
                   help="single-camera: processes, each scoring one (row, sequence) at a time with --threads "
                        "torch threads (default 1; the numbers do not depend on it)")
    p.add_argument("--base", action="append", metavar="NAME=VALUE",
                   help="single-camera: move every row's camera tracker parameters, repeatable (e.g. "
                        "detection_weight=0: the tracker's boxes alone, as the paper's trackers; each row's "
                        "gate and N are set over it)")
    p.add_argument("--cache", type=Path, metavar="DIR",
                   help="multi-camera: read the tracks and each network's crop features from (or keep them in) "
                        "this cache, the one tune-fusion uses (e.g. runs/tune_fusion); single-camera: each "
                        "(row, sequence)'s scores, the cache tune-tracker uses (e.g. runs/tracker_scores); "
                        "an entry made with other --threads, weights, bags or code is made again; "
                        "default: track afresh")

    p = add("tune-fusion", run_tune_fusion,
            "Sweep the fusion's parameters on benchmark sequences: each sequence is tracked once (tracks cached "
            "on disk), every variant replays the tracks through the fusion engine and is scored on global ids.")
    add_sweep_arguments(p, "a FusionParams field (threshold, merge_frames, ...) or spatial.<field> "
                           "(spatial.ground_sigma_m, ...)", "use_appearance=false",
                        "use_appearance=false threshold=0.4")
    p.add_argument("--cache", type=Path, default=Path("runs/tune_fusion"),
                   help="folder of the cached tracks and features (default runs/tune_fusion)")
    p.add_argument("--params", type=Path, metavar="FILE", help=PARAMS_HELP)
    p.add_argument("--weights", type=Path, help="tracker weights (default: the shipped light model)")
    p.add_argument("--reid-weights", type=Path, help="attention-BDBnet weights (default: shipped)")
    p.add_argument("--json", type=output_file, help="also write every variant's numbers and per-sequence IC here")
    p.add_argument("--plot", type=output_file, metavar="OUT.png",
                   help="also draw each variant's IC and its conflicts by distance to this PNG")
    p.add_argument("--threads", type=positive_int, default=1,
                   help="torch threads (default 1, as the README's numbers; part of the cache key)")
    p.add_argument("--explain-conflicts", action="store_true",
                   help="also count each variant's conflict frames by what held the track-to-track merge back "
                        "(one more replay per variant)")

    p = add("tune-tracker", run_tune_tracker,
            "Sweep the camera tracker's parameters on benchmark sequences (Table 1's offline path, scored on "
            "local ids), each variant against the defaults with a bootstrap interval over the sequences.")
    add_sweep_arguments(p, "a CameraTrackerParams field (t1, t2, template_update, n_occluded, ...)",
                        "template_update=iou_t", "template_update=iou_t t1=0.9 t2=0.99")
    p.add_argument("--params", type=Path, metavar="FILE", help=PARAMS_HELP)
    p.add_argument("--weights", type=Path, help="tracker weights (default: the shipped light model)")
    p.add_argument("--jobs", type=positive_int, default=1,
                   help="processes, each running one (variant, sequence) at a time (default 1)")
    p.add_argument("--threads", type=positive_int, default=1, help="torch threads per process (default 1)")
    p.add_argument("--cache", type=Path, default=Path("runs/tracker_scores"),
                   help="folder where each (variant, sequence)'s scores are kept and read again, so a setting "
                        "measured before (the defaults' row of every sweep) is not tracked again; an entry made "
                        "with other --threads, weights, bags or code is made again (default runs/tracker_scores; "
                        "ablate single-camera --cache reads it too)")
    p.add_argument("--no-cache", action="store_true", help="measure every variant afresh and keep nothing")
    p.add_argument("--json", type=output_file,
                   help="also write every variant's parameters, numbers and per-sequence IC")
    p.add_argument("--plot", type=output_file, metavar="OUT.png",
                   help="also draw each variant's IC per camera to this PNG")
