"""`surround-reid`: Training the networks: train-tracker, train-reid."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from surround_reid_ros.cli.arguments import (
    AddCommand,
    fraction,
    non_negative,
    non_negative_int,
    number,
    positive,
    positive_int,
)
from surround_reid_ros.core.errors import UserError


def run_train_tracker(args: argparse.Namespace) -> int:
    from surround_reid_ros.core.tracking.anchors import AnchorTarget
    from surround_reid_ros.lab.training.tracker.pairs import PairConfig
    from surround_reid_ros.lab.training.tracker.train import TrainConfig, train_on_benchmark

    config = TrainConfig(iterations=args.iterations, minutes=args.minutes, batch=args.batch, seed=args.seed,
                         lr=args.lr, warmup=args.warmup,
                         pairs=PairConfig(wide_scale_share=args.wide_scale_share),
                         target=AnchorTarget(best_anchor_positive=args.best_anchor_positive),
                         init=None if args.init is None else str(args.init))
    weights = train_on_benchmark(args.benchmark, args.out, config, device=args.device, progress=not args.quiet)
    size_mb = weights.stat().st_size / 1e6
    print(f"train-tracker: weights {weights} ({size_mb:.1f} MB), log {args.out / 'train_log.jsonl'}")
    return 0


def run_train_reid(args: argparse.Namespace) -> int:
    from surround_reid_ros.core.reid.model import ReidConfig
    from surround_reid_ros.lab.training.reid.data import crops_folder, crops_for_split
    from surround_reid_ros.lab.training.reid.train import TrainConfig, train

    if args.mask_weight > 0 and args.drop != "attention":
        raise UserError(f"--mask-weight supervises the attention mask: it needs --drop attention, not {args.drop}")
    folder = crops_folder(args.crops, args.size)
    crops = crops_for_split(args.benchmark, "train", folder, size=args.size, masks=args.mask_weight > 0,
                            progress=not args.quiet)
    print(f"train-reid: {len(crops)} crops ({args.size} px) of {len(crops.identity_names)} identities in {folder}",
          file=sys.stderr)
    model = ReidConfig(backbone=args.backbone, light_width=args.width, drop=args.drop, size=args.size)
    config = TrainConfig(model=model, iterations=args.iterations, minutes=args.minutes, seed=args.seed,
                         threads=args.threads, mask_weight=args.mask_weight)
    weights = train(folder, args.out, config, device=args.device, progress=not args.quiet)
    size_mb = weights.stat().st_size / 1e6
    print(f"train-reid: weights {weights} ({size_mb:.1f} MB), log {args.out / 'train_log.jsonl'}")
    return 0


def register(add: AddCommand) -> None:
    """Add the train-tracker, train-reid command(s)."""
    p = add("train-tracker", run_train_tracker,
            "Train the light SiamRPN++ on crop pairs of the benchmark's train split (resumes if stopped).")
    p.add_argument("--benchmark", type=Path, default=Path("bags/benchmark"), help="benchmark folder")
    p.add_argument("--out", type=Path, default=Path("runs/tracker"), help="run folder: cache, checkpoint, log")
    p.add_argument("--iterations", type=positive_int, default=3000, help="SGD steps (default 3000)")
    p.add_argument("--minutes", type=positive, default=55.0, help="wall-clock budget (default 55)")
    p.add_argument("--batch", type=positive_int, default=32, help="pairs per step (default 32)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--seed", type=non_negative_int, default=0, help="random seed (default 0)")
    p.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"), help="cpu, cuda or auto (default)")
    p.add_argument("--lr", type=positive, default=0.01, help="peak learning rate (default 0.01)")
    p.add_argument("--warmup", type=number(float, least=0, most=0.9), default=0.05,
                   help="share of the run spent warming up (default 0.05)")
    p.add_argument("--init", type=Path, metavar="WEIGHTS.pt",
                   help="start from these weights (fine-tuning) instead of random ones")
    p.add_argument("--wide-scale-share", type=fraction, default=0.0,
                   help="share of search crops scaled over +-0.6 in log scale instead of +-0.18 (default 0)")
    p.add_argument("--best-anchor-positive", action="store_true",
                   help="a target no anchor overlaps by 0.6 takes its best anchors as positives")

    p = add("train-reid", run_train_reid,
            "Train the attention-BDBnet re-ID network on vehicle crops of the benchmark's train split "
            "(resumes if stopped).")
    p.add_argument("--benchmark", type=Path, default=Path("bags/benchmark"), help="benchmark folder")
    p.add_argument("--out", type=Path, default=Path("runs/reid"), help="run folder: checkpoint, log, weights")
    p.add_argument("--crops", type=Path, default=Path("runs/reid/crops_train"),
                   help="crop cache of the train split (built on first use)")
    p.add_argument("--drop", choices=("none", "batch", "attention"), default="attention",
                   help="feature-dropping branch: none, batch (BDB) or attention (default)")
    p.add_argument("--mask-weight", type=non_negative, default=0.0,
                   help="attention only: weight of the attention map's cross-entropy against each crop's vehicle "
                        "mask, drawn again by the simulator into CROPS/masks.npy (default 0: unsupervised)")
    p.add_argument("--backbone", choices=("light", "resnet50"), default="light", help="backbone (default light)")
    p.add_argument("--width", choices=("0.5", "1.0"), default="1.0", help="light backbone width (default 1.0)")
    p.add_argument("--size", type=int, default=64, choices=(32, 48, 64, 96, 128, 192, 256),
                   help="crop side in pixels (default 64; crops of another size get their own cache, CROPS_<size>)")
    p.add_argument("--minutes", type=positive, default=25.0, help="wall-clock budget (default 25)")
    p.add_argument("--iterations", type=positive_int, default=100_000, help="maximum steps (default 100000)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--seed", type=non_negative_int, default=0, help="random seed (default 0)")
    p.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"), help="cpu, cuda or auto (default)")
    p.add_argument("--threads", type=positive_int, default=2,
                   help="torch threads (default 2; use 1 when another process holds a core: 2 threads on one "
                        "free core run several times slower)")
