"""`surround-reid`: Scoring: eval, eval-reid, eval-tracker, view."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from surround_reid_ros.cli.arguments import (
    AddCommand,
    fraction,
    non_negative_int,
    number,
    output_file,
    positive_int,
)
from surround_reid_ros.core.errors import UserError
from surround_reid_ros.core.tracking.siamrpn_params import TrackerParams


def run_eval(args: argparse.Namespace) -> int:
    from surround_reid_ros.lab.evaluation.run_scores import score_mot_files, score_run_bag

    if args.mot_gt or args.mot_pred:
        if not (args.mot_gt and args.mot_pred):
            raise UserError("--mot-gt and --mot-pred go together")
        scores = score_mot_files(args.mot_gt, args.mot_pred, iou=args.iou, carry=args.carry)
    elif args.run_bag is None:
        raise UserError("give RUN_BAG (or --mot-gt and --mot-pred)")
    else:
        scores = score_run_bag(args.run_bag, args.gt, iou=args.iou, carry=args.carry,
                               min_visibility=args.min_visibility, wheels=args.wheels)
    for note in scores.notes:
        print(f"eval: {note}", file=sys.stderr)
    numbers = _print_scores(scores)
    if scores.diagnostics is not None:
        numbers.update(_print_diagnostics(scores.diagnostics, args.run_bag, args.memory_plot))
    if scores.wheels is not None:
        from surround_reid_ros.lab.evaluation.wheels import format_wheel_table

        print(format_wheel_table(scores.wheels))
        print()
        numbers["wheels"] = scores.to_dict()["wheels"]
    if args.json:
        Path(args.json).write_text(json.dumps(numbers, indent=1))
        print(f"eval: wrote {args.json}")
    if args.plot:
        from surround_reid_ros.lab.evaluation.report import plot_results
        from surround_reid_ros.lab.evaluation.run_scores import TITLES

        name = "global" if "global" in scores.results else next(iter(scores.results))
        plot_results(scores.results[name], args.plot, title=TITLES[name])
        print(f"eval: wrote {args.plot}")
    return 0


def _print_scores(scores) -> dict:
    """The metrics tables (and the global ids' switches by kind); their numbers for the JSON."""
    from surround_reid_ros.lab.evaluation.report import format_metrics_table, format_switch_table
    from surround_reid_ros.lab.evaluation.run_scores import TITLES

    for name, result in scores.results.items():
        print(format_metrics_table(result, title=TITLES[name]))
        print()
        if result.mode == "global" and result.switches:
            print(format_switch_table(result))
    return {k: r.to_dict() for k, r in scores.results.items()}


def _print_diagnostics(diagnostics, run_bag: Path, memory_plot: Path | None) -> dict:
    """What the recorded /diagnostics say: the nodes' inputs, and the graph's memory over the run."""
    from surround_reid_ros.lab.evaluation.diagnostics import (
        format_inputs,
        format_memory,
        last_statuses,
        memory_over_time,
        plot_memory,
    )

    inputs = format_inputs(last_statuses(diagnostics))
    if inputs:
        print(inputs)
    memory = memory_over_time(diagnostics)
    if not memory:
        if memory_plot:
            raise UserError(f"--memory-plot: bag {run_bag} has no process statuses on /diagnostics")
        return {}
    print(format_memory(memory))
    if memory_plot:
        print(f"eval: wrote {plot_memory(memory, memory_plot)}")
    return {"memory": {str(pid): series.to_dict() for pid, series in memory.items()}}


def run_eval_reid(args: argparse.Namespace) -> int:
    import torch

    from surround_reid_ros.core.text import format_table
    from surround_reid_ros.lab.evaluation.compare_reid import compare_networks

    torch.set_num_threads(args.threads)
    crops_base = args.crops or Path(f"runs/reid/crops_{args.split}")
    comparison = compare_networks(args.weights or [None], args.benchmark, args.split, crops_base,
                                  device=args.device, queries=args.queries, attention=args.attention,
                                  progress=not args.quiet)
    print(format_table(comparison.header, comparison.rows, title=comparison.title))
    if args.attention_strip:
        from surround_reid_ros.pipeline.images import write_image

        write_image(args.attention_strip, comparison.attention_picture())
        names = ", ".join(name for models in comparison.with_attention.values() for name, _ in models)
        print(f"eval-reid: attention maps of {names} (one row each, under the crops"
              f"{' and their vehicle masks' if args.attention else ''}) in {args.attention_strip}", file=sys.stderr)
    return 0


def run_eval_tracker(args: argparse.Namespace) -> int:
    import torch

    from surround_reid_ros.core.params import specs_of
    from surround_reid_ros.core.text import format_table
    from surround_reid_ros.lab.experiments.single_target import (
        COMPARISON_HEADER,
        compare_trackers,
        comparison_trackers,
        split_sequences,
    )
    from surround_reid_ros.pipeline.config import STEP_PARAMETER

    step_specs = {s.name: s for s in specs_of(TrackerParams)}  # the SiamRPN++ step's flags are its node parameters
    for flag, value, field in (("--context-amount", args.context_amount, "context_amount"),
                               ("--penalty-k", args.penalty_k, "penalty_k"),
                               ("--window-influence", args.window_influence, "window_influence"),
                               ("--scale-lr", args.scale_lr, "lr")):
        reason = step_specs[field].check(value)
        if reason:
            raise UserError(f"{flag} {value}: {reason} (node parameter {STEP_PARAMETER.get(field, field)})")
    torch.set_num_threads(args.threads)
    sequences = split_sequences(args.benchmark, args.split, args.per_sequence)
    step = TrackerParams(context_amount=args.context_amount, penalty_k=args.penalty_k,
                         window_influence=args.window_influence, lr=args.scale_lr)
    rows = compare_trackers(comparison_trackers(args.weights or [None], step, args.opencv), sequences)
    print(format_table(COMPARISON_HEADER, rows, title=f"single-target accuracy on the {args.split} split (OTB "
                                                      "protocol; intervals: bootstrap over sequences, the difference "
                                                      "paired)"))
    return 0


def run_view(args: argparse.Namespace) -> int:
    from surround_reid_ros.lab.evaluation.visualize import render_strip

    path = render_strip(args.bag, args.out, source=args.source, moments=args.moments, boxes_bag=args.boxes)
    print(f"view: wrote {path}")
    return 0


def register(add: AddCommand) -> None:
    """Add the eval, eval-reid, eval-tracker, view command(s)."""
    p = add("eval", run_eval, "Score recorded tracklets / global ids against the ground truth (IC, MOTA, IDF1, ...) "
                              "and say where the global id switches come from.")
    p.add_argument("run_bag", nargs="?", type=Path, help="bag with the system's output (and maybe ground truth)")
    p.add_argument("--gt", type=Path, metavar="GT_BAG", help="bag with the ground truth, if RUN_BAG has none")
    p.add_argument("--mot-gt", type=Path, metavar="GT_TXT", help="MOTChallenge ground-truth file instead of bags")
    p.add_argument("--mot-pred", type=Path, metavar="PRED_TXT", help="MOTChallenge result file")
    p.add_argument("--iou", type=number(float, above=0, most=1), default=0.5,
                   help="IoU needed for a match (default 0.5)")
    p.add_argument("--carry", choices=["last_frame", "last_known"], default="last_frame",
                   help="pairs the CLEAR-MOT keep rule holds: last frame's (default) or last known "
                        "(py-motmetrics' choice; they differ only after a gap in a track)")
    p.add_argument("--min-visibility", type=fraction, default=0.0,
                   help="ignore ground-truth objects less visible than this (default 0: score all)")
    p.add_argument("--wheels", action="store_true",
                   help="also score the tracklets' wheel-ground points against the true ones (pixels, box "
                        "heights, share beyond the fusion's gate)")
    p.add_argument("--json", type=output_file, metavar="OUT", help="also write the numbers as JSON")
    p.add_argument("--plot", type=output_file, metavar="OUT.png", help="also plot IC and recall per camera")
    p.add_argument("--memory-plot", type=output_file, metavar="OUT.png",
                   help="also plot the graph's processes' resident memory over the recording (from /diagnostics)")

    p = add("eval-reid", run_eval_reid,
            "Cross-camera re-ID accuracy (mAP, CMC rank-1/5) of re-ID weights on the benchmark's test split "
            "(or the holdout split).")
    p.add_argument("weights", type=Path, nargs="*", help="weights files (default: the shipped model)")
    p.add_argument("--benchmark", type=Path, default=Path("bags/benchmark"), help="benchmark folder")
    p.add_argument("--split", choices=("test", "holdout"), default="test",
                   help="which split's crops (default test; holdout: simulate --benchmark DIR --holdout)")
    p.add_argument("--crops", type=Path,
                   help="crop cache of the split (default runs/reid/crops_SPLIT; built on first use)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--queries", choices=("one", "all"), default="one",
                   help="one query per identity and camera (default) or every crop")
    p.add_argument("--attention", action="store_true",
                   help="also report where each attention network looks: the share of its attention map on the "
                        "crop's own vehicle (the crops' vehicle masks are drawn on first use)")
    p.add_argument("--attention-strip", type=output_file, metavar="OUT.png",
                   help="also draw twelve of the split's crops with each attention network's map over them to this PNG")
    p.add_argument("--device", default="cpu", choices=("cpu", "cuda"), help="cpu (default) or cuda")
    p.add_argument("--threads", type=positive_int, default=2, help="torch threads (default 2)")

    p = add("eval-tracker", run_eval_tracker,
            "Single-target accuracy (success AUC, precision at 20 px) on the test split, beside OpenCV trackers.")
    p.add_argument("--benchmark", type=Path, default=Path("bags/benchmark"), help="benchmark folder")
    p.add_argument("--split", choices=("test", "train", "holdout"), default="test",
                   help="which split's vehicles (default test; tune on train; holdout: "
                        "simulate --benchmark DIR --holdout)")
    p.add_argument("--weights", type=Path, nargs="*",
                   help="tracker weights, one row each, the differences paired against the first "
                        "(default: the shipped light model)")
    p.add_argument("--opencv", nargs="*", choices=("mil", "kcf", "csrt"), default=["mil", "kcf", "csrt"],
                   help="OpenCV trackers to run beside (default all three; a bare --opencv runs none)")
    p.add_argument("--per-sequence", type=non_negative_int, default=0,
                   help="at most this many vehicles per bag (0: all)")
    step = TrackerParams()
    p.add_argument("--context-amount", type=float, default=step.context_amount,
                   help=f"SiamRPN++ exemplar context (default {step.context_amount}; node parameter context_amount)")
    p.add_argument("--penalty-k", type=float, default=step.penalty_k,
                   help=f"scale and ratio change penalty (default {step.penalty_k}; node parameter penalty_k)")
    p.add_argument("--window-influence", type=float, default=step.window_influence,
                   help=f"cosine window weight (default {step.window_influence}; node parameter window_influence)")
    p.add_argument("--scale-lr", type=float, default=step.lr,
                   help=f"size smoothing learning rate (default {step.lr}; node parameter scale_lr)")
    p.add_argument("--threads", type=positive_int, default=2, help="CPU threads (default 2)")

    p = add("view", run_view, "Draw an image strip of a bag: the three cameras at a few moments, boxes by id.")
    p.add_argument("bag", type=Path, help="bag with images (and the boxes to draw)")
    p.add_argument("--boxes", type=Path, metavar="RUN_BAG",
                   help="read the boxes from this bag instead: a recorded run (replay's output) of BAG; a frame "
                        "recorded more than once (a looped replay) is drawn from its first pass")
    p.add_argument("--out", type=output_file, default=Path("strip.png"), help="PNG to write (default strip.png)")
    p.add_argument("--source", choices=["gt", "detections", "tracklets", "global"], default="gt",
                   help="which boxes to draw (default gt)")
    p.add_argument("--moments", type=positive_int, default=4, help="rows: moments spread over the bag (default 4)")
