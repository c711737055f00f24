"""`surround-reid`: The main job on the built-in default: demo."""

from __future__ import annotations

import argparse
from pathlib import Path

from surround_reid_ros.cli.arguments import (
    AddCommand,
    known_scenario,
    non_negative_int,
    positive,
    seconds_of_scene,
)
from surround_reid_ros.core.errors import UserError


def run_demo(args: argparse.Namespace) -> int:
    from surround_reid_ros.lab.demo import run_demo

    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise UserError(f"--out {args.out} is a file; the demo writes a folder")
    return run_demo(Path(args.out), duration_s=args.duration, scenario=known_scenario(args.scenario), seed=args.seed,
                    rate=args.rate, lockstep=not args.no_lockstep)


def register(add: AddCommand) -> None:
    """Add the demo command(s)."""
    p = add("demo", run_demo, "The main job on the built-in default: simulate -> node graph over DDS -> record.")
    p.add_argument("--out", default="demo_output", help="folder for the demo's bags (default demo_output)")
    p.add_argument("--duration", type=seconds_of_scene, default=4.0, help="seconds of input (default 4)")
    p.add_argument("--scenario", default="crossing", help="scenario to simulate (default crossing)")
    p.add_argument("--seed", type=non_negative_int, default=1, help="seed of the scenario (default 1)")
    p.add_argument("--rate", type=positive, default=1.0,
                   help="fastest replay speed (default 1.0); in lockstep the graph sets the pace below it")
    p.add_argument("--no-lockstep", action="store_true",
                   help="replay on the bag's clock at --rate, as a vehicle's cameras would, without waiting for "
                        "the graph's global ids: the graph drops the frames it cannot keep up with (try --rate 0.05)")
