"""`surround-reid`: Speed benchmarks: bench simulate | tracker | graph."""

from __future__ import annotations

import argparse
from pathlib import Path

from surround_reid_ros.cli.arguments import (
    AddCommand,
    image_size_arg,
    known_scenario,
    positive,
    positive_int,
    seconds_of_scene,
)
from surround_reid_ros.core.errors import UserError


def run_bench(args: argparse.Namespace) -> int:
    if args.target == "simulate":
        from surround_reid_ros.lab.experiments.bench_simulate import bench_simulate

        threads = 3 if args.threads is None else args.threads
        print(bench_simulate(known_scenario(args.scenario), args.seconds, args.size, threads))
        return 0
    if args.target == "tracker":
        import torch

        from surround_reid_ros.lab.experiments.bench_tracker import bench_tracker
        from surround_reid_ros.ros.runtime.graph import usable_cpus

        threads = usable_cpus() if args.threads is None else args.threads
        devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
        for device in devices:
            print(bench_tracker(tuple(args.configs), tuple(args.targets), args.frames, device,
                                max(1, threads if device == "cpu" else 1)))
        return 0
    if args.target == "graph":
        from surround_reid_ros.lab.experiments.bench_graph import bench_graph

        bag = args.bag
        if bag is None:
            candidates = sorted((Path("bags/benchmark") / "test").glob("*/metadata.yaml"))
            if not candidates:
                raise UserError("bench graph needs a bag: --bag DIR, or generate the benchmark with: "
                                "surround-reid simulate --benchmark bags/benchmark")
            bag = candidates[0].parent
        if args.processes and args.layouts:
            raise UserError("give --processes or --layouts, not both (--processes is --layouts processes)")
        layouts = ("processes",) if args.processes else tuple(args.layouts or ["one"])
        if len(set(layouts)) != len(layouts):
            raise UserError(f"--layouts names a layout twice: {' '.join(layouts)}")
        print(bench_graph(Path(bag), tuple(args.rates), args.params, layouts=layouts, lockstep=args.lockstep))
        return 0
    raise UserError(f"unknown benchmark {args.target!r}")


def register(add: AddCommand) -> None:
    """Add the bench command(s)."""
    p = add("bench", run_bench, "Measure speed: 'simulate' (camera-frames/s of the simulator, per stage), "
                                "'tracker' (per-frame tracking cost, batched vs a loop, per stage) or 'graph' "
                                "(end-to-end latency and throughput of the node graph over DDS).")
    p.add_argument("target", choices=["simulate", "tracker", "graph"], help="what to measure")
    p.add_argument("--bag", type=Path, help="graph: bag to replay (default: the first test sequence of "
                                            "bags/benchmark)")
    p.add_argument("--rates", nargs="+", type=positive, default=[0.1, 0.2, 0.4],
                   help="graph: replay rates, one run each (default 0.1 0.2 0.4)")
    p.add_argument("--params", type=Path, help="graph: params file of the graph (default: the shipped one)")
    p.add_argument("--processes", action="store_true",
                   help="graph: one process per node (launch --processes) instead of every node on one "
                        "executor in one process (the same as --layouts processes)")
    p.add_argument("--layouts", nargs="+", choices=["one", "processes"],
                   help="graph: the layouts to run, rate by rate alternately: one (every node in one process, "
                        "the default) and/or processes (one per node); two print their ratios as well")
    p.add_argument("--lockstep", action="store_true",
                   help="graph: a last run per layout replayed in lockstep with the global ids (play --lockstep: "
                        "as fast as the graph answers, nothing dropped): its capacity, and its latency when never "
                        "behind")
    p.add_argument("--configs", nargs="+", default=["light", "resnet50"], choices=["light", "resnet50"],
                   help="tracker: network configurations")
    p.add_argument("--targets", nargs="+", type=positive_int, default=[1, 4, 8, 16], help="tracker: targets per frame")
    p.add_argument("--frames", type=positive_int, default=5, help="tracker: frames averaged")
    p.add_argument("--scenario", default="stop_and_go", help="scenario to simulate (default stop_and_go)")
    p.add_argument("--seconds", type=seconds_of_scene, default=3.0, help="seconds of scenario (default 3)")
    p.add_argument("--size", type=image_size_arg, default=(1280, 720), help="image size WxH (default 1280x720)")
    p.add_argument("--threads", type=positive_int, help="simulate: render threads (default 3, one per camera); "
                                               "tracker: torch threads (default: the usable CPUs; more "
                                               "threads than cores slows torch down)")
