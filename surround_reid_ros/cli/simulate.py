"""`surround-reid`: The surround-view simulator: simulate."""

from __future__ import annotations

import argparse
from pathlib import Path

from surround_reid_ros.cli.arguments import (
    AddCommand,
    frame_rate,
    image_size_arg,
    known_scenario,
    non_negative_int,
    positive_int,
    seconds_of_scene,
)
from surround_reid_ros.core.errors import UserError


def run_simulate(args: argparse.Namespace) -> int:
    if args.benchmark is not None:
        from surround_reid_ros.lab.simulation.benchmark import sequences, write_benchmark

        only = args.only
        if only:
            known = {s.name for s in sequences(holdout=True)}
            unknown = [n for n in only if n not in known]
            if unknown:
                raise UserError(f"not benchmark sequences: {', '.join(unknown)} (see bags/README.md)")
        index = write_benchmark(args.benchmark, jobs=args.jobs, only=only, holdout=args.holdout,
                                progress=not args.quiet)
        print(f"simulate: benchmark index {index}")
        return 0
    if args.scenario is None or args.out is None:
        raise UserError("give --scenario NAME --out BAG (or --benchmark DIR)")
    known_scenario(args.scenario)
    if Path(args.out).exists():
        raise UserError(f"{args.out} exists already")
    from surround_reid_ros.lab.simulation.sequence import simulate_sequence

    try:
        info = simulate_sequence(args.out, args.scenario, args.seed, args.duration, args.fps, args.size,
                                 progress=not args.quiet)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    print(f"simulate: {info.scenario} seed {info.seed}: {info.frames} frames x 3 cameras, {info.vehicles} vehicles, "
          f"{info.gt_objects} labelled boxes, {info.images_per_second:.1f} images/s -> {info.path}")
    return 0


def register(add: AddCommand) -> None:
    """Add the simulate command(s)."""
    p = add("simulate", run_simulate,
            "Render a surround-view scenario through the fisheye rig into a rosbag2 MCAP (or the whole benchmark).")
    p.add_argument("--scenario", help="scenario name (see README: overtaken_left, crossing, ...)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="random seed (default 0): same seed, same bag")
    p.add_argument("--duration", type=seconds_of_scene, default=7.0, metavar="SEC", help="seconds (default 7)")
    p.add_argument("--fps", type=frame_rate, default=30.0, help="frames per second (default 30)")
    p.add_argument("--out", type=Path, help="bag directory to create")
    p.add_argument("--size", type=image_size_arg, default=(1280, 720), help="image size WxH (default 1280x720)")
    p.add_argument("--benchmark", type=Path, metavar="DIR",
                   help="write the standard benchmark (36 sequences, train/test) into DIR instead")
    p.add_argument("--only", nargs="+", metavar="NAME", help="with --benchmark: just these sequences")
    p.add_argument("--holdout", action="store_true",
                   help="with --benchmark: the holdout split instead (seeds 100 and 101 of every scenario, "
                        "20 sequences, into DIR/holdout)")
    p.add_argument("--jobs", type=positive_int, help="with --benchmark: parallel processes (default: CPU count)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
