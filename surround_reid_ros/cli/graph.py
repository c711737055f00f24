"""`surround-reid`: The node graph: launch, replay, node, status, rig."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from surround_reid_ros.cli.arguments import (
    AddCommand,
    image_size_arg,
    non_negative_int,
    number,
    output_file,
    positive,
)
from surround_reid_ros.core.errors import UserError


def run_launch(args: argparse.Namespace) -> int:
    from surround_reid_ros.core.paths import default_params_file
    from surround_reid_ros.pipeline.graph_file import load_graph
    from surround_reid_ros.ros.nodes.registry import NODE_TYPES, resolve
    from surround_reid_ros.ros.runtime.graph import shared_parameter_conflicts
    from surround_reid_ros.ros.runtime.launcher import launch_in_process, launch_processes
    from surround_reid_ros.ros.runtime.session import StopFlag

    graph = load_graph(args.params or default_params_file())
    for entry in graph.nodes:  # a node type that does not load is said before any node starts
        if entry.type not in NODE_TYPES:
            try:
                resolve(entry.type)
            except LookupError as exc:
                raise UserError(f"node {entry.fqn}: {exc}") from None
    for line in shared_parameter_conflicts(graph):
        print(f"launch: warning: {line}", file=sys.stderr, flush=True)
    stop = StopFlag()
    stop.install()
    if args.respawn and not args.processes:
        raise UserError("--respawn needs --processes: in one process a node's failure ends the process")
    if args.processes:
        return launch_processes(graph, stop, use_sim_time=args.use_sim_time, respawn=args.respawn)
    return launch_in_process(graph, stop, use_sim_time=args.use_sim_time)


def run_replay(args: argparse.Namespace) -> int:
    from surround_reid_ros.ros.runtime.replay import replay_bag
    from surround_reid_ros.ros.runtime.session import StopFlag

    stop = StopFlag()
    stop.install()
    result = replay_bag(args.bag, args.out, params=args.params, processes=args.processes, rate=args.rate,
                        lockstep=not args.no_lockstep, progress=not args.quiet, should_stop=stop.is_set)
    stats = result.stats
    print(f"replay: played {stats.total} messages on {len(result.played)} topics in {stats.wall_s:.1f} s"
          + (f", {stats.answered} images answered, {stats.unanswered} unanswered" if not args.no_lockstep else ""),
          file=sys.stderr)
    if not result.ok:
        print(f"replay: launch exited {result.launch_status}, record exited {result.record_status}", file=sys.stderr)
        return 1
    print(f"replay: the graph's outputs are in {result.out}; score them with: "
          f"surround-reid eval {result.out} --gt {args.bag}", file=sys.stderr)
    return 0


def run_node(args: argparse.Namespace) -> int:
    from surround_reid_ros.ros.runtime.launcher import run_single_node

    return run_single_node(args.type, args.node_args)


def run_status(args: argparse.Namespace) -> int:
    from surround_reid_ros.ros.runtime.session import StopFlag, ros_context
    from surround_reid_ros.ros.runtime.status import (
        DISCOVERY_S,
        NOTHING_HEARD,
        check_json_path,
        format_status,
        listen,
        write_status_json,
    )

    if args.json:
        check_json_path(args.json)  # before listening, not after a --watch
    stop = StopFlag()
    stop.install()
    with ros_context():
        import rclpy

        node = rclpy.create_node(f"surround_reid_status_{os.getpid()}")
        try:
            while True:
                status = listen(node, args.seconds, stop.is_set)
                if status.statuses or not stop.is_set():
                    print(format_status(status, every=args.all), flush=True)
                if not args.watch or stop.is_set():
                    break
        finally:
            node.destroy_node()
    if args.json:
        write_status_json(status, args.json)
    if stop.is_set() and not args.watch:
        return 130  # interrupted: what was heard so far is printed
    if not status.statuses and not status.not_heard():
        if not stop.is_set():
            print(f"status: no /diagnostics on ROS_DOMAIN_ID {status.domain} (none published in "
                  f"{max(args.seconds, DISCOVERY_S):g} s): no node of this package runs on this domain, or "
                  "discovery is blocked", file=sys.stderr)
        return NOTHING_HEARD
    return min(status.worst(), 2) if args.check else 0


def run_rig(args: argparse.Namespace) -> int:
    from surround_reid_ros.core.geometry.rig import Rig, camera_summary, write_rig_yaml_from_woodscape

    if args.woodscape:
        if args.out is None:
            raise UserError("--woodscape needs --out FILE")
        names = args.cameras or ["front", "left", "right", "rear"][: len(args.woodscape)]
        if len(names) != len(args.woodscape):
            raise UserError(f"{len(args.woodscape)} JSON files but {len(names)} camera names")
        missing = [p for p in args.woodscape if not p.is_file()]
        if missing:
            raise UserError(f"no such calibration file: {missing[0]}")
        try:
            write_rig_yaml_from_woodscape(dict(zip(names, args.woodscape, strict=True)), args.out,
                                          size=args.size, comment="Rig written by surround-reid rig --woodscape")
        except (KeyError, TypeError, ValueError) as exc:
            what = f"no entry {exc}" if isinstance(exc, KeyError) else str(exc)
            raise UserError(f"cannot convert the calibration (WoodScape JSON with intrinsic and extrinsic): "
                            f"{what}") from None
        path = args.out
    else:
        from surround_reid_ros.core.paths import params_dir

        path = args.rig or params_dir() / "rig_woodscape_1280x720.yaml"
    try:
        rig = Rig.from_yaml(path)
    except (OSError, ValueError) as exc:
        raise UserError(str(exc)) from None
    print(f"rig {rig.name} ({path}):")
    for name, cam in rig.cameras.items():
        print(f"  {camera_summary(name, cam)}")
    return 0


def run_params(args: argparse.Namespace) -> int:
    import json

    from surround_reid_ros.core.paths import repo_root
    from surround_reid_ros.ros.nodes import schema
    from surround_reid_ros.ros.nodes.registry import NODE_TYPES

    if args.write or args.check:
        root = repo_root()
        if root is None:
            raise UserError("--write and --check work on a source checkout (README.md, params/); this is an install")
        try:
            stale = schema.stale_files(root)
        except ValueError as exc:  # README lost a block's markers
            raise UserError(f"README.md: {exc}") from None
        if args.write:
            for path in schema.write_generated(root):
                print(f"params: wrote {path.relative_to(root)}", file=sys.stderr)
            return 0
        for path in stale:
            print(f"params: {path.relative_to(root)} is not what the declarations make (surround-reid params "
                  "--write)", file=sys.stderr)
        return 1 if stale else 0
    if args.node_type is None:
        raise UserError(f"name a node type ({', '.join(NODE_TYPES)}), or give --write or --check")
    if args.node_type not in NODE_TYPES:
        raise UserError(f"unknown node type {args.node_type!r} (known: {', '.join(NODE_TYPES)})")
    if args.format == "yaml":
        print(schema.defaults_file(args.node_type), end="")
    elif args.format == "schema":
        print(json.dumps(schema.json_schema(args.node_type), indent=2))
    else:
        print(schema.parameter_table(schema.base_parameters() + schema.node_parameters(args.node_type)))
    return 0


def register(add: AddCommand) -> None:
    """Add the launch, replay, node, status, rig command(s)."""
    p = add("launch", run_launch, "Start the node graph named in a params file; Ctrl-C stops it (each node first "
                                  "publishes what it has received, within its drain_timeout_s).")
    p.add_argument("--params", type=Path, help="ROS 2 params file with a surround_reid_launch section "
                                               "(default: the package's params/graph.yaml)")
    p.add_argument("--processes", action="store_true", help="one process per node instead of one executor")
    p.add_argument("--respawn", type=non_negative_int, default=0, metavar="N",
                   help="with --processes: start a node process that dies again, up to N times a minute; one that "
                        "dies more often ends the launch (default 0: any death ends it)")
    p.add_argument("--use-sim-time", action="store_true", help="every node follows /clock")

    p = add("replay", run_replay, "Replay a bag through the node graph over DDS and record its outputs "
                                  "(launch, record and play in one; in lockstep with the global ids by default).")
    p.add_argument("bag", type=Path, help="rosbag2 directory or .mcap file with the camera topics (of its "
                   "topics, those the graph reads and does not publish itself are replayed)")
    p.add_argument("--out", type=Path, required=True, help="bag directory to create with the graph's outputs")
    p.add_argument("--params", type=Path, help="params file of the graph (default: the package's params/graph.yaml)")
    p.add_argument("--processes", action="store_true", help="one process per node instead of one executor")
    p.add_argument("--rate", type=positive, default=1.0,
                   help="fastest replay speed (default 1.0); in lockstep the graph sets the pace below it")
    p.add_argument("--no-lockstep", action="store_true",
                   help="replay on the bag's clock at --rate without waiting for the global ids, as a vehicle's "
                        "cameras would: the graph drops what it cannot keep up with")
    p.add_argument("--quiet", action="store_true", help="no progress bar")

    p = add("node", run_node, "Run one node of the graph by type (what launch --processes starts).")
    p.add_argument("type", help="node type, e.g. sensor_monitor, or module:Class")
    p.add_argument("node_args", nargs=argparse.REMAINDER,
                   help="--name N --namespace NS --params FILE --use-sim-time [--ros-args ...]")

    p = add("status", run_status, "Listen to the running graph's /diagnostics for a few seconds and print each "
            "node's state: the statuses that are not OK, the inputs' rates and losses, the nodes without "
            "diagnostics.")
    p.add_argument("--seconds", type=number(float, least=0.1, most=3600), default=2.5, metavar="SEC",
                   help="how long to listen (default 2.5: the nodes report once a second)")
    p.add_argument("--all", action="store_true", help="print every status, not only those that are not OK")
    p.add_argument("--watch", action="store_true", help="print again every SEC seconds, until Ctrl-C")
    p.add_argument("--check", action="store_true", help="exit status from the worst level: 0 OK, 1 WARN, 2 ERROR "
                   "or STALE (3 when no node answered, with or without --check)")
    p.add_argument("--json", type=output_file, metavar="OUT", help="write the last statuses heard as JSON")

    p = add("rig", run_rig, "Show a rig file, or write one from WoodScape calibration JSON files.")
    p.add_argument("rig", nargs="?", type=Path, help="rig YAML to show (default: params/rig_woodscape_1280x720.yaml)")
    p.add_argument("--woodscape", nargs="+", type=Path, metavar="JSON", help="WoodScape calibration files to convert")
    p.add_argument("--cameras", nargs="+", metavar="NAME", help="camera names for --woodscape (default front left "
                                                                "right [rear])")
    p.add_argument("--size", type=image_size_arg, help="with --woodscape: image size, a centred crop (e.g. 1280x720)")
    p.add_argument("--out", type=output_file, help="with --woodscape: rig YAML to write")

    p = add("params", run_params, "Print a node type's parameters (a table, a params file of its defaults, or "
                                  "its JSON schema), or write every file generated from the declarations "
                                  "(README's tables and graph, params/defaults, params/schema).")
    p.add_argument("node_type", nargs="?", help="sensor_monitor, camera_tracker or fusion")
    p.add_argument("--format", choices=("table", "yaml", "schema"), default="table",
                   help="table (markdown, as README), yaml (a params file of the defaults) or schema (JSON schema)")
    p.add_argument("--write", action="store_true", help="rewrite the generated files of this source checkout")
    p.add_argument("--check", action="store_true",
                   help="exit 1 naming each generated file that is not what the declarations make")
