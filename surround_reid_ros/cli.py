"""The ``surround-reid`` command: one entry point, one subcommand per job, ``--help`` on each.

Errors the user can fix (a missing bag, a wrong parameter type) print one line
``surround-reid <cmd>: error: ...`` and exit 2; a node that dies ends ``launch``
with status 1.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from surround_reid_ros import __version__
from surround_reid_ros.core.errors import UserError
from surround_reid_ros.core.reid.weights import BASELINE as BASELINE_REID_WEIGHTS
from surround_reid_ros.core.tracking.siamrpn_params import RANGES, TrackerParams


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    if not (0 < w <= MAX_SIDE and 0 < h <= MAX_SIDE):
        raise argparse.ArgumentTypeError(f"each side must be 1 to {MAX_SIDE} px, got {text!r}")
    return w, h


MAX_SIDE = 8192  # px: an image side past any camera's (and the memory of a frame of three)


def _output_file(text: str) -> Path:
    """An argparse type for a file a command writes when it is done (a JSON, a plot): its folder
    is made now, so that a long run does not end on a missing or unwritable folder."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder; give a file name")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise argparse.ArgumentTypeError(f"cannot make the folder of {text}: {e.strerror or e}") from None
    if not os.access(path.parent, os.W_OK):
        raise argparse.ArgumentTypeError(f"cannot write into {path.parent}")
    return path


def _number(kind: type, *, above: float | None = None, least: float | None = None,
            most: float | None = None) -> Callable[[str], Any]:
    """An argparse type: a finite number of ``kind`` in the given bounds, with a message that
    names what was expected (argparse's own would name this function)."""
    what = "an integer" if kind is int else "a number"

    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
        for ok, relation in ((above is None or value > above, f"> {above}"),
                             (least is None or value >= least, f">= {least}"),
                             (most is None or value <= most, f"<= {most}")):
            if not ok:
                raise argparse.ArgumentTypeError(f"must be {relation}, got {text}")
        return value

    return parse


_positive = _number(float, above=0)
_non_negative = _number(float, least=0)
_positive_int = _number(int, least=1)
_non_negative_int = _number(int, least=0)
_fraction = _number(float, least=0, most=1)
_seconds_of_scene = _number(float, above=0, most=3600)  # what a simulated or pattern bag may last
_frame_rate = _number(float, above=0, most=1000)


def _known_scenario(name: str) -> str:
    """A scenario of the simulator, or a one-line error that lists them (before any work starts)."""
    from surround_reid_ros.lab.simulation.world import SCENARIOS

    if name not in SCENARIOS:
        raise UserError(f"unknown scenario {name!r} (known: {', '.join(SCENARIOS)})")
    return name


# -- subcommands ---------------------------------------------------------------
def cmd_play(args: argparse.Namespace) -> int:
    from surround_reid_ros.ros.bags.player import BagPlayer, PlayOptions
    from surround_reid_ros.ros.runtime.session import StopFlag, ros_context

    subscribers = {}
    for item in args.subscribers or []:
        topic, _, count = item.rpartition("=")
        if not topic or not count.isdigit():
            raise UserError(f"--subscribers takes TOPIC=N, got {item!r}")
        subscribers[topic] = int(count)
    options = PlayOptions(rate=args.rate, start_s=args.start, loop=args.loop, clock=args.clock,
                          clock_hz=args.clock_hz, topics=args.topics,
                          wait_for_subscribers_s=args.wait_for_subscribers, subscribers=subscribers,
                          progress=not args.quiet, lockstep=args.lockstep, lockstep_on=args.lockstep_on,
                          lockstep_timeout_s=args.lockstep_timeout)
    options.validate()
    stop = StopFlag()
    stop.install()
    with ros_context():
        import rclpy

        node = rclpy.create_node("surround_reid_player")
        try:
            if options.wait_for_subscribers_s > 0:
                stats = _play_once_read(node, args.bag, options, stop)
            else:
                stats = BagPlayer(node, args.bag, options).play(stop.is_set)
        finally:
            node.destroy_node()
    print(f"play: published {stats.total} messages on {len(stats.published)} topics in {stats.wall_s:.2f} s "
          f"({stats.loops} full pass(es), worst lag {stats.max_lag_s * 1e3:.1f} ms)", file=sys.stderr)
    if args.lockstep:
        print(f"play: lockstep on {args.lockstep}: {stats.answered} answered, {stats.unanswered} unanswered, "
              f"{stats.waited_s:.2f} s waiting for answers", file=sys.stderr)
    return 0


READERS_HEARD_S = 1.2  # play --wait-for-subscribers listens this long for the readers' reports (nodes: 1 s)


def _play_once_read(node: Any, bag: Path, options: Any, stop: Any) -> Any:
    """--wait-for-subscribers: besides the publishers' side of the match, the readers' side where
    the readers say it: this package's nodes report on /diagnostics the publishers each input has
    matched, and the replay starts once every one that reported a played topic in the last
    diagnostics period has matched one more (``GraphInputs.reader_side``)."""
    import time

    import rclpy

    from surround_reid_ros.ros.bags.player import BagPlayer
    from surround_reid_ros.ros.runtime.probe import GraphInputs
    from surround_reid_ros.ros.runtime.session import spinning

    probe = rclpy.create_node("surround_reid_player_probe")
    try:
        inputs = GraphInputs(probe, None)
        with spinning(probe):
            time.sleep(READERS_HEARD_S)  # a diagnostics period: the readers that report
            readers_matched = inputs.reader_side("play", stop.is_set, timeout_s=options.wait_for_subscribers_s)
            return BagPlayer(node, bag, options).play(stop.is_set, before_start=readers_matched)
    finally:
        probe.destroy_node()


def cmd_record(args: argparse.Namespace) -> int:
    from surround_reid_ros.ros.bags.recorder import BagRecorder
    from surround_reid_ros.ros.runtime.session import StopFlag, ros_context

    if not args.topics and not args.all:
        raise UserError("name the topics to record with --topics, or pass --all")
    if Path(args.out).exists():
        raise UserError(f"{args.out} exists already; record writes a new bag directory")
    stop = StopFlag()
    stop.install()
    ros_args = ["--ros-args", "-p", "use_sim_time:=true"] if args.use_sim_time else None
    with ros_context(ros_args):
        import time

        import rclpy

        node = rclpy.create_node("surround_reid_recorder")
        try:
            recorder = BagRecorder(node, args.out, None if args.all else args.topics, progress=not args.quiet)
            deadline = time.monotonic() + args.duration if args.duration else None
            print(f"record: writing {args.out}; Ctrl-C or SIGTERM to stop", file=sys.stderr, flush=True)
            recorder.run(lambda: stop.is_set() or (deadline is not None and time.monotonic() >= deadline))
        finally:
            node.destroy_node()
    counts = recorder.writer.counts
    print(f"record: {sum(counts.values())} messages on {len(counts)} topics in {args.out}", file=sys.stderr)
    return 0


def cmd_launch(args: argparse.Namespace) -> int:
    from surround_reid_ros.core.paths import default_params_file
    from surround_reid_ros.ros.nodes.registry import NODE_TYPES, resolve
    from surround_reid_ros.ros.runtime.graph import load_graph, shared_parameter_conflicts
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


def cmd_replay(args: argparse.Namespace) -> int:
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


def cmd_node(args: argparse.Namespace) -> int:
    from surround_reid_ros.ros.runtime.launcher import run_single_node

    return run_single_node(args.type, args.node_args)


def cmd_status(args: argparse.Namespace) -> int:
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


def cmd_info(args: argparse.Namespace) -> int:
    from surround_reid_ros.ros.bags.bag import summarize

    print(summarize(args.bag).format())
    return 0


def cmd_repair(args: argparse.Namespace) -> int:
    from surround_reid_ros.ros.bags.repair import repair_bag

    out = args.out or Path(f"{Path(args.bag).with_suffix('')}_repaired")
    print(f"repair: {repair_bag(args.bag, out).line()}", file=sys.stderr)
    return 0


def cmd_pattern_bag(args: argparse.Namespace) -> int:
    from surround_reid_ros.ros.bags.pattern_bag import write_pattern_bag

    if Path(args.out).exists():
        raise UserError(f"{args.out} exists already")
    info = write_pattern_bag(args.out, duration_s=args.duration, fps=args.fps, size=args.size, seed=args.seed)
    print(f"pattern-bag: {info.frames} frames x {len(info.cameras)} cameras, {info.messages} messages in {info.path}")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    if args.benchmark is not None:
        from surround_reid_ros.lab.simulation.benchmark import sequences, write_benchmark

        only = args.only
        if only:
            known = {s.name for s in sequences(holdout=True)}
            unknown = [n for n in only if n not in known]
            if unknown:
                raise UserError(f"not benchmark sequences: {', '.join(unknown)} (see bags/README.md)")
        index = write_benchmark(args.benchmark, jobs=args.jobs, only=only, holdout=args.holdout)
        print(f"simulate: benchmark index {index}")
        return 0
    if args.scenario is None or args.out is None:
        raise UserError("give --scenario NAME --out BAG (or --benchmark DIR)")
    _known_scenario(args.scenario)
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


def cmd_eval(args: argparse.Namespace) -> int:
    import json

    from surround_reid_ros.lab.evaluation.metrics import evaluate
    from surround_reid_ros.lab.evaluation.report import format_metrics_table, format_switch_table, plot_results
    from surround_reid_ros.lab.evaluation.wheels import format_wheel_table, wheel_errors

    results = {}
    wheels = None
    if args.mot_gt or args.mot_pred:
        from surround_reid_ros.lab.evaluation.mot_files import read_mot_sequence

        if not (args.mot_gt and args.mot_pred):
            raise UserError("--mot-gt and --mot-pred go together")
        try:
            frames = read_mot_sequence(args.mot_gt, args.mot_pred)
        except (OSError, ValueError) as exc:
            raise UserError(str(exc)) from None
        results["mot"] = evaluate(frames, mode="local", iou_threshold=args.iou, carry=args.carry)
    else:
        if args.run_bag is None:
            raise UserError("give RUN_BAG (or --mot-gt and --mot-pred)")
        from surround_reid_ros.lab.evaluation.from_bags import frames_for, read_bag_outputs

        outputs = read_bag_outputs(args.run_bag, args.gt, min_visibility=args.min_visibility)
        if outputs.passes > 1:
            left = ", ".join(f"{n} {kind}" for kind, n in outputs.later_passes.items())
            print(f"eval: the recording holds {outputs.passes} passes of the played bag (a looped replay, each "
                  f"pass under its own ids): scored the first only, leaving out the others' messages ({left})",
                  file=sys.stderr)
        if outputs.repeated:
            again = ", ".join(f"{n} of {kind}" for kind, n in outputs.repeated.items())
            print(f"eval: camera frames that came again within the pass ({again}) are scored from their first "
                  "message", file=sys.stderr)
        try:
            if outputs.local:
                results["local"] = evaluate(frames_for(outputs, "local"), mode="local", iou_threshold=args.iou,
                                            carry=args.carry)
            if outputs.global_:
                results["global"] = evaluate(frames_for(outputs, "global"), mode="global", iou_threshold=args.iou,
                                             carry=args.carry)
        except ValueError as exc:
            raise UserError(f"{args.run_bag}: {exc}") from None
        if not results:
            raise UserError(f"bag {args.run_bag} has no /surround_reid/<camera>/tracklets or "
                            "/surround_reid/global_ids to score")
        if args.wheels:
            if not outputs.local:
                raise UserError(f"--wheels: bag {args.run_bag} has no /surround_reid/<camera>/tracklets")
            wheels = wheel_errors(outputs, iou_threshold=args.iou)
    titles = {"local": "local ids (camera trackers)", "global": "global ids (fusion)", "mot": "MOTChallenge files"}
    for name, result in results.items():
        print(format_metrics_table(result, title=titles[name]))
        print()
        if result.mode == "global" and result.switches:
            print(format_switch_table(result))
    numbers = {k: r.to_dict() for k, r in results.items()}
    if args.run_bag is not None:
        from surround_reid_ros.lab.evaluation.diagnostics import (
            format_inputs,
            format_memory,
            last_statuses,
            memory_over_time,
            plot_memory,
            read_diagnostics,
        )

        diagnostics = read_diagnostics(args.run_bag)
        inputs = format_inputs(last_statuses(diagnostics))  # recorded with /diagnostics: what the nodes took in
        if inputs:
            print(inputs)
        memory = memory_over_time(diagnostics)  # ... and the graph's memory over the run
        if memory:
            print(format_memory(memory))
            numbers["memory"] = {str(pid): series.to_dict() for pid, series in memory.items()}
            if args.memory_plot:
                print(f"eval: wrote {plot_memory(memory, args.memory_plot)}")
        elif args.memory_plot:
            raise UserError(f"--memory-plot: bag {args.run_bag} has no process statuses on /diagnostics")
    if wheels is not None:
        print(format_wheel_table(wheels))
        print()
        numbers["wheels"] = {f"{cam}/{vis}": e.summary() for (cam, vis), e in wheels.items()}
    if args.json:
        Path(args.json).write_text(json.dumps(numbers, indent=1))
        print(f"eval: wrote {args.json}")
    if args.plot:
        name = "global" if "global" in results else next(iter(results))
        plot_results(results[name], args.plot, title=titles[name])
        print(f"eval: wrote {args.plot}")
    return 0


def cmd_train_tracker(args: argparse.Namespace) -> int:
    from surround_reid_ros.core.tracking.anchors import AnchorTarget
    from surround_reid_ros.lab.training.tracker.crops import build_crop_cache, load_crop_cache
    from surround_reid_ros.lab.training.tracker.pairs import PairConfig
    from surround_reid_ros.lab.training.tracker.train import TrainConfig, train

    train_dir = args.benchmark / "train"
    bags = sorted(p for p in train_dir.iterdir() if (p / "metadata.yaml").exists()) if train_dir.is_dir() else []
    if not bags:
        raise UserError(f"no train sequences under {train_dir}; "
                        f"run: surround-reid simulate --benchmark {args.benchmark}")
    if args.init is not None and not args.init.is_file():
        raise UserError(f"no weights at {args.init}")
    cache = args.out / "crop_cache"
    if (cache / "index.json").exists():
        index = load_crop_cache(cache)
        print(f"train-tracker: using the crop cache in {cache} ({len(index.boxes)} crops)", file=sys.stderr)
    else:
        index = build_crop_cache(bags, cache)
    config = TrainConfig(iterations=args.iterations, minutes=args.minutes, batch=args.batch, seed=args.seed,
                         lr=args.lr, warmup=args.warmup,
                         pairs=PairConfig(wide_scale_share=args.wide_scale_share),
                         target=AnchorTarget(best_anchor_positive=args.best_anchor_positive),
                         init=None if args.init is None else str(args.init))
    try:
        weights = train(cache, args.out, config, device=args.device)
    except ValueError as exc:
        raise UserError(str(exc)) from exc
    size_mb = weights.stat().st_size / 1e6
    print(f"train-tracker: weights {weights} ({size_mb:.1f} MB), log {args.out / 'train_log.jsonl'}")
    return 0


def cmd_train_reid(args: argparse.Namespace) -> int:
    from surround_reid_ros.core.reid.model import ReidConfig
    from surround_reid_ros.lab.training.reid.data import crops_folder, crops_for_split
    from surround_reid_ros.lab.training.reid.train import TrainConfig, train

    if args.mask_weight > 0 and args.drop != "attention":
        raise UserError(f"--mask-weight supervises the attention mask: it needs --drop attention, not {args.drop}")
    folder = crops_folder(args.crops, args.size)
    crops = crops_for_split(args.benchmark, "train", folder, size=args.size, masks=args.mask_weight > 0)
    print(f"train-reid: {len(crops)} crops ({args.size} px) of {len(crops.identity_names)} identities in {folder}",
          file=sys.stderr)
    model = ReidConfig(backbone=args.backbone, light_width=args.width, drop=args.drop, size=args.size)
    config = TrainConfig(model=model, iterations=args.iterations, minutes=args.minutes, seed=args.seed,
                         threads=args.threads, mask_weight=args.mask_weight)
    weights = train(folder, args.out, config, device=args.device)
    size_mb = weights.stat().st_size / 1e6
    print(f"train-reid: weights {weights} ({size_mb:.1f} MB), log {args.out / 'train_log.jsonl'}")
    return 0


def cmd_eval_reid(args: argparse.Namespace) -> int:
    import time

    import torch

    from surround_reid_ros.core.reid.weights import load_reid_model
    from surround_reid_ros.core.text import format_table, format_value
    from surround_reid_ros.lab.evaluation.reid import (
        attention_on_vehicle,
        embed_crops,
        evaluate_features,
        paired_map_difference,
    )
    from surround_reid_ros.lab.training.reid.data import crops_folder, crops_for_split

    torch.set_num_threads(args.threads)
    crops_base = args.crops or Path(f"runs/reid/crops_{args.split}")
    by_size: dict[int, object] = {}
    rows, first, strips = [], {}, {}
    for path in args.weights or [None]:
        model = load_reid_model(path, args.device)
        size = int(model.config.size)
        if size not in by_size:  # each network gets the crops it was trained on (one cache per size)
            by_size[size] = crops_for_split(args.benchmark, args.split, crops_folder(crops_base, size), size=size,
                                            masks=args.attention)
            print(f"eval-reid: {len(by_size[size])} {args.split} crops ({size} px) of "
                  f"{len(by_size[size].identity_names)} identities", file=sys.stderr)
        crops = by_size[size]
        begin = time.monotonic()
        features = embed_crops(model, crops.images, device=args.device)
        ms = 1000 * (time.monotonic() - begin) / max(1, len(crops))
        score = evaluate_features(features, crops.identities, crops.cameras, crops.frames, args.queries)
        name = "shipped" if path is None else f"{path.parent.name}/{path.stem}"
        cfg = model.config
        first.setdefault(size, score)
        diff = ""
        if first[size] is not score:
            diff = "{:+.3f} ({:+.3f} to {:+.3f})".format(*paired_map_difference(first[size], score, crops.sequences))
        row = [name, cfg.drop, cfg.backbone, str(cfg.feature_dim), format_value(score.mAP),
               format_value(score.cmc[1]), format_value(score.cmc[5]), str(score.queries), f"{ms:.1f}", diff]
        if args.attention:
            on, share = (attention_on_vehicle(model, crops.images, crops.masks, device=args.device)
                         if cfg.drop == "attention" else (float("nan"), float("nan")))
            row += [format_value(on), format_value(share)]
        if cfg.drop == "attention" and args.attention_strip:
            strips.setdefault(size, []).append((name, model))
        rows.append(row)
        print(f"eval-reid: {name}: mAP {score.mAP:.3f}, rank-1 {score.cmc[1]:.3f}", file=sys.stderr, flush=True)
    header = ["weights", "drop", "backbone", "dim", "mAP", "rank-1", "rank-5", "queries", "ms/crop",
              "first minus this mAP (90 %)"]
    if args.attention:
        header += ["attention on vehicle", "vehicle share"]
    title = (f"cross-camera re-ID on the {args.split} split (same-camera matches excluded; "
             "interval: paired bootstrap over sequences)")
    print(format_table(header, rows, title=title))
    if args.attention_strip:
        import numpy as np

        from surround_reid_ros.lab.evaluation.reid import attention_strip
        from surround_reid_ros.pipeline.images import write_image

        if not strips:
            raise UserError("--attention-strip: none of the weights has an attention map (drop attention)")
        pictures = [attention_strip(models, by_size[size].images, by_size[size].masks)
                    for size, models in strips.items()]
        width = max(p.shape[1] for p in pictures)
        picture = np.concatenate([np.pad(p, ((0, 4), (0, width - p.shape[1]), (0, 0))) for p in pictures], 0)
        args.attention_strip.parent.mkdir(parents=True, exist_ok=True)
        write_image(args.attention_strip, picture)
        names = ", ".join(name for models in strips.values() for name, _ in models)
        print(f"eval-reid: attention maps of {names} (one row each, under the crops"
              f"{' and their vehicle masks' if args.attention else ''}) in {args.attention_strip}", file=sys.stderr)
    return 0


def cmd_eval_tracker(args: argparse.Namespace) -> int:
    import cv2
    import torch

    from surround_reid_ros.core.text import format_table
    from surround_reid_ros.core.tracking.weights import load_tracker_model
    from surround_reid_ros.lab.experiments.single_target import (
        opencv_factory,
        paired_auc_difference,
        score_tracker,
        siamrpn_factory,
        target_sequences,
    )
    from surround_reid_ros.lab.simulation.benchmark import simulate_hint

    for flag, value, field in (("--context-amount", args.context_amount, "context_amount"),
                               ("--penalty-k", args.penalty_k, "penalty_k"),
                               ("--window-influence", args.window_influence, "window_influence"),
                               ("--scale-lr", args.scale_lr, "lr")):
        low, high = RANGES[field]
        if not (value >= low and (high is None or value <= high)):
            raise UserError(f"{flag} {value}: must be in [{low:g}, {high if high is not None else 'inf'}]")
    torch.set_num_threads(args.threads)
    split_dir = args.benchmark / args.split
    bags = sorted(p for p in split_dir.iterdir() if (p / "metadata.yaml").exists()) if split_dir.is_dir() else []
    if not bags:
        raise UserError(f"no {args.split} sequences under {split_dir}; {simulate_hint(args.benchmark, args.split)}")
    sequences = []
    for bag in bags:
        found = target_sequences(bag)
        step = max(1, len(found) // args.per_sequence) if args.per_sequence else 1
        sequences += found[::step][: args.per_sequence or None]
    if not sequences:
        raise UserError(f"no vehicle of the {len(bags)} {args.split} bags under {split_dir} is labelled long enough "
                        "to start a tracker on")
    print(f"eval-tracker: {len(sequences)} vehicle sequences from {len(bags)} {args.split} bags", file=sys.stderr)
    step = TrackerParams(context_amount=args.context_amount, penalty_k=args.penalty_k,
                         window_influence=args.window_influence, lr=args.scale_lr)
    trackers = {}
    for path in args.weights or [None]:
        name = "SiamRPN++ light (ours)" if path is None else f"SiamRPN++ {path.parent.name}/{path.name}"
        if name in trackers:
            name += f" #{len(trackers) + 1}"
        trackers[name] = siamrpn_factory(load_tracker_model(path), step)
    if "mil" in args.opencv:
        trackers["OpenCV MIL"] = opencv_factory(cv2.TrackerMIL_create)
    for name in args.opencv:
        maker = {"kcf": "TrackerKCF_create", "csrt": "TrackerCSRT_create"}.get(name)
        if maker is None:
            continue
        factory = getattr(cv2, maker, None) or getattr(getattr(cv2, "legacy", None), maker, None)
        if factory is None:
            print(f"eval-tracker: OpenCV {name.upper()} needs opencv-contrib; skipped", file=sys.stderr)
            continue
        trackers[f"OpenCV {name.upper()}"] = opencv_factory(factory)
    rows, scores = [], []
    for name, factory in trackers.items():
        score = score_tracker(name, factory, sequences)
        scores.append(score)
        diff = "" if len(scores) == 1 else "{:+.3f} ({:+.3f} to {:+.3f})".format(
            *paired_auc_difference(scores[0], score))
        rows.append([*score.row(), diff])
        print(f"eval-tracker: {name}: AUC {score.auc:.3f}", file=sys.stderr, flush=True)
    print(format_table(["tracker", "success AUC", "AUC 90 % interval", "precision@20px", "sequences", "frames", "fps",
                        "first minus this (90 %)"],
                       rows, title=f"single-target accuracy on the {args.split} split (OTB protocol; intervals: "
                                   f"bootstrap over sequences, the difference paired)"))
    return 0


def cmd_ablate(args: argparse.Namespace) -> int:
    import torch

    from surround_reid_ros.lab.experiments.tracker_ablation import ablate_single_camera
    from surround_reid_ros.lab.simulation.benchmark import simulate_hint
    from surround_reid_ros.pipeline.builders import camera_tracker_factory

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
    if args.study == "single-camera":
        from surround_reid_ros.lab.experiments import sweep
        from surround_reid_ros.lab.experiments.tracker_tuning import SCHEMA, WHAT

        base = sweep.parse_base(args.base or [], SCHEMA, WHAT)
        if args.weights is not None and not args.weights.is_file():
            raise UserError(f"weights {args.weights} not found")
        print(ablate_single_camera(args.benchmark, args.weights, args.max_sequences, json_path=args.json,
                                   plot_path=args.plot, split=split, tables=tuple(sorted(set(args.tables))),
                                   jobs=args.jobs, threads=args.threads, base=base, cache=args.cache))
    else:
        from surround_reid_ros.core.geometry.rig import load_rig
        from surround_reid_ros.core.reid.extractor import FeatureExtractor
        from surround_reid_ros.core.tracking.camera_tracker import CameraTrackerParams
        from surround_reid_ros.lab.experiments.fusion_ablation import ablate_multi_camera
        from surround_reid_ros.lab.experiments.fusion_tuning import track_cache

        make = camera_tracker_factory(args.weights)
        reid_weights = args.reid_weights or [None]
        for path in reid_weights:
            if path is not None and not path.is_file():
                raise UserError(f"re-ID weights {path} not found")
        features = {"attention": [FeatureExtractor(path) for path in reid_weights]}
        missing = [path for path in args.baseline_weights if not path.is_file()]
        if not missing:
            features["bdb"] = [FeatureExtractor(path) for path in args.baseline_weights]
        else:
            print(f"ablate: no plain BDB weights at {missing[0]}, so no Baseline row; train them with: "
                  f"surround-reid train-reid --drop batch --out {missing[0].parent}", file=sys.stderr)
        params = CameraTrackerParams()
        cache = (track_cache(args.cache, args.weights, params, args.threads, reid_weights[0])
                 if args.cache is not None else None)
        print(ablate_multi_camera(args.benchmark, lambda: make(params), load_rig((1280, 720)),
                                  features, max_sequences=args.max_sequences, split=split, json_path=args.json,
                                  plot_path=args.plot, cache=cache))
    for path in (args.json, args.plot):
        if path is not None:
            print(f"ablate: wrote {path}", file=sys.stderr)
    return 0


def cmd_tune_fusion(args: argparse.Namespace) -> int:
    import torch

    from surround_reid_ros.core.geometry.rig import load_rig
    from surround_reid_ros.core.reid.extractor import FeatureExtractor
    from surround_reid_ros.core.tracking.camera_tracker import CameraTrackerParams
    from surround_reid_ros.lab.experiments.fusion_tuning import (
        SCHEMA,
        WHAT,
        make_variants,
        select_sequences,
        track_cache,
        tune_fusion,
    )
    from surround_reid_ros.pipeline.builders import camera_tracker_factory

    settings, base, extra = parse_sweep_arguments(args, SCHEMA, WHAT)
    variants = make_variants(settings, grid=args.grid, base=base, extra=extra)
    bags = select_sequences(args.benchmark, args.split, args.sequences)
    torch.set_num_threads(args.threads)
    params = CameraTrackerParams()
    cache = track_cache(args.cache, args.weights, params, args.threads, args.reid_weights)
    make = camera_tracker_factory(args.weights)
    print(f"tune-fusion: {len(variants)} variants x {len(bags)} {args.split} sequences; tracks cached in "
          f"{args.cache}", file=sys.stderr)
    print(tune_fusion(bags, lambda: make(params), load_rig((1280, 720)), FeatureExtractor(args.reid_weights),
                      variants, cache, json_path=args.json, plot_path=args.plot, explain=args.explain_conflicts))
    for path in (args.json, args.plot):
        if path is not None:
            print(f"tune-fusion: wrote {path}", file=sys.stderr)
    return 0


def cmd_tune_tracker(args: argparse.Namespace) -> int:
    from surround_reid_ros.lab.experiments.fusion_tuning import select_sequences
    from surround_reid_ros.lab.experiments.tracker_tuning import SCHEMA, WHAT, make_tracker_variants, tune_tracker

    settings, base, extra = parse_sweep_arguments(args, SCHEMA, WHAT)
    variants = make_tracker_variants(settings, grid=args.grid, base=base, extra=extra)
    bags = select_sequences(args.benchmark, args.split, args.sequences)
    if args.weights is not None and not args.weights.is_file():
        raise UserError(f"weights {args.weights} not found")
    print(f"tune-tracker: {len(variants)} variants x {len(bags)} {args.split} sequences, {args.jobs} processes",
          file=sys.stderr)
    print(tune_tracker(bags, variants, args.weights, jobs=args.jobs, threads=args.threads, json_path=args.json,
                       plot_path=args.plot, cache=None if args.no_cache else args.cache))
    for path in (args.json, args.plot):
        if path is not None:
            print(f"tune-tracker: wrote {path}", file=sys.stderr)
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    from surround_reid_ros.lab.evaluation.visualize import render_strip

    path = render_strip(args.bag, args.out, source=args.source, moments=args.moments, boxes_bag=args.boxes)
    print(f"view: wrote {path}")
    return 0


def cmd_rig(args: argparse.Namespace) -> int:
    import numpy as np

    from surround_reid_ros.core.geometry.rig import Rig, write_rig_yaml_from_woodscape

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
        f, _k, err = cam.intrinsics.fit_kannala_brandt()
        corners = np.array([[0, 0], [cam.width - 1, 0], [0, cam.height - 1], [cam.width - 1, cam.height - 1]], float)
        theta = np.degrees(np.arccos(cam.pixel_to_ray(corners)[:, 2])).max()
        axis = cam.rotation[:, 2]
        print(f"  {name:<6} {cam.width}x{cam.height}  at ({cam.translation[0]:.2f}, {cam.translation[1]:.2f}, "
              f"{cam.translation[2]:.2f}) m  looking ({axis[0]:+.2f}, {axis[1]:+.2f}, {axis[2]:+.2f})  "
              f"corners {theta:.1f} deg off-axis  Kannala-Brandt fit f={f:.1f}px, worst {err:.2f}px")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    if args.target == "simulate":
        from surround_reid_ros.lab.experiments.bench_simulate import bench_simulate

        threads = 3 if args.threads is None else args.threads
        print(bench_simulate(_known_scenario(args.scenario), args.seconds, args.size, threads))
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


def cmd_demo(args: argparse.Namespace) -> int:
    from surround_reid_ros.lab.demo import run_demo

    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise UserError(f"--out {args.out} is a file; the demo writes a folder")
    return run_demo(Path(args.out), duration_s=args.duration, scenario=_known_scenario(args.scenario), seed=args.seed,
                    rate=args.rate, lockstep=not args.no_lockstep)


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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="surround-reid",
        description="Vehicle re-ID across the fisheye cameras of a surround-view system (ROS 2 Jazzy).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name: str, func: Callable[[argparse.Namespace], int], help_text: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(func=func)
        return p

    p = add("play", cmd_play, "Publish a rosbag2 MCAP over DDS with its original timing, as raw CDR.")
    p.add_argument("bag", type=Path, help="rosbag2 directory or .mcap file")
    p.add_argument("--rate", type=_positive, default=1.0, help="playback speed factor (default 1.0)")
    p.add_argument("--clock", action="store_true", help="publish /clock from the bag's time (for use_sim_time)")
    p.add_argument("--clock-hz", type=_positive, default=100.0, help="/clock rate between messages (default 100)")
    p.add_argument("--loop", action="store_true", help="start again at the end, until Ctrl-C (the graph's nodes "
                   "see the stamps go back and start over on each pass: their parameter rewind_reset_s)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these topics")
    p.add_argument("--start", type=_non_negative, default=0.0, metavar="S", help="skip the first S seconds of the bag")
    p.add_argument("--wait-for-subscribers", type=_non_negative, default=0.0, metavar="SEC",
                   help="wait up to SEC for every topic to have a subscriber before starting (and for the "
                        "subscribers of this package's nodes to have matched the player back, as their "
                        "/diagnostics say)")
    p.add_argument("--subscribers", nargs="+", metavar="TOPIC=N",
                   help="with --wait-for-subscribers: topics that must have N subscribers")
    p.add_argument("--lockstep", metavar="TOPIC",
                   help="before each new bag time, wait until TOPIC (the graph's output, e.g. "
                        "/surround_reid/global_ids) has answered every image published so far with a message of "
                        "its header stamp: nothing is dropped and the result does not depend on the machine's "
                        "speed; --rate stays the fastest pace")
    p.add_argument("--lockstep-on", nargs="+", metavar="TOPIC",
                   help="with --lockstep: the replayed topics whose messages are answered (default: the image topics)")
    p.add_argument("--lockstep-timeout", type=_positive, default=10.0, metavar="SEC",
                   help="with --lockstep: go on after SEC without an answer, counting it unanswered (default 10)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")

    p = add("record", cmd_record, "Record DDS topics into a rosbag2 MCAP directory until Ctrl-C or SIGTERM.")
    p.add_argument("out", type=Path, help="bag directory to create")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="topics to record")
    p.add_argument("--all", action="store_true", help="record every topic that appears (except /rosout, "
                                                      "/parameter_events)")
    p.add_argument("--duration", type=_positive, metavar="SEC", help="stop by itself after SEC seconds")
    p.add_argument("--use-sim-time", action="store_true", help="log times from /clock instead of the system clock")
    p.add_argument("--quiet", action="store_true", help="no progress lines")

    p = add("launch", cmd_launch, "Start the node graph named in a params file; Ctrl-C stops it (each node first "
                                  "publishes what it has received, within its drain_timeout_s).")
    p.add_argument("--params", type=Path, help="ROS 2 params file with a surround_reid_launch section "
                                               "(default: the package's params/graph.yaml)")
    p.add_argument("--processes", action="store_true", help="one process per node instead of one executor")
    p.add_argument("--respawn", type=_non_negative_int, default=0, metavar="N",
                   help="with --processes: start a node process that dies again, up to N times a minute; one that "
                        "dies more often ends the launch (default 0: any death ends it)")
    p.add_argument("--use-sim-time", action="store_true", help="every node follows /clock")

    p = add("replay", cmd_replay, "Replay a bag through the node graph over DDS and record its outputs "
                                  "(launch, record and play in one; in lockstep with the global ids by default).")
    p.add_argument("bag", type=Path, help="rosbag2 directory or .mcap file with the camera topics (of its "
                   "topics, those the graph reads and does not publish itself are replayed)")
    p.add_argument("--out", type=Path, required=True, help="bag directory to create with the graph's outputs")
    p.add_argument("--params", type=Path, help="params file of the graph (default: the package's params/graph.yaml)")
    p.add_argument("--processes", action="store_true", help="one process per node instead of one executor")
    p.add_argument("--rate", type=_positive, default=1.0,
                   help="fastest replay speed (default 1.0); in lockstep the graph sets the pace below it")
    p.add_argument("--no-lockstep", action="store_true",
                   help="replay on the bag's clock at --rate without waiting for the global ids, as a vehicle's "
                        "cameras would: the graph drops what it cannot keep up with")
    p.add_argument("--quiet", action="store_true", help="no progress lines")

    p = add("node", cmd_node, "Run one node of the graph by type (what launch --processes starts).")
    p.add_argument("type", help="node type, e.g. sensor_monitor, or module:Class")
    p.add_argument("node_args", nargs=argparse.REMAINDER,
                   help="--name N --namespace NS --params FILE --use-sim-time [--ros-args ...]")

    p = add("status", cmd_status, "Listen to the running graph's /diagnostics for a few seconds and print each "
            "node's state: the statuses that are not OK, the inputs' rates and losses, the nodes without "
            "diagnostics.")
    p.add_argument("--seconds", type=_number(float, least=0.1, most=3600), default=2.5, metavar="SEC",
                   help="how long to listen (default 2.5: the nodes report once a second)")
    p.add_argument("--all", action="store_true", help="print every status, not only those that are not OK")
    p.add_argument("--watch", action="store_true", help="print again every SEC seconds, until Ctrl-C")
    p.add_argument("--check", action="store_true", help="exit status from the worst level: 0 OK, 1 WARN, 2 ERROR "
                   "or STALE (3 when no node answered, with or without --check)")
    p.add_argument("--json", type=_output_file, metavar="OUT", help="write the last statuses heard as JSON")

    p = add("info", cmd_info, "Print a bag's duration, topics, types and message counts.")
    p.add_argument("bag", type=Path, help="rosbag2 directory or .mcap file")

    p = add("repair", cmd_repair, "Recover the messages of a bag that was never closed (a recorder killed, a "
            "power cut): every whole message, into a new, complete bag.")
    p.add_argument("bag", type=Path, help="rosbag2 directory or .mcap file that does not open")
    p.add_argument("--out", type=Path, help="the new bag directory (default: BAG_repaired beside it)")

    p = add("pattern-bag", cmd_pattern_bag,
            "Write a small synthetic bag in the topic contract (flat boxes, not the fisheye simulator).")
    p.add_argument("out", type=Path, help="bag directory to create")
    p.add_argument("--duration", type=_seconds_of_scene, default=3.0, help="seconds (default 3)")
    p.add_argument("--fps", type=_frame_rate, default=30.0, help="frames per second (default 30)")
    p.add_argument("--size", type=_size, default=(640, 480), help="image size WxH (default 640x480)")
    p.add_argument("--seed", type=_non_negative_int, default=0, help="random seed (default 0)")

    p = add("simulate", cmd_simulate,
            "Render a surround-view scenario through the fisheye rig into a rosbag2 MCAP (or the whole benchmark).")
    p.add_argument("--scenario", help="scenario name (see README: overtaken_left, crossing, ...)")
    p.add_argument("--seed", type=_non_negative_int, default=0, help="random seed (default 0): same seed, same bag")
    p.add_argument("--duration", type=_seconds_of_scene, default=7.0, metavar="SEC", help="seconds (default 7)")
    p.add_argument("--fps", type=_frame_rate, default=30.0, help="frames per second (default 30)")
    p.add_argument("--out", type=Path, help="bag directory to create")
    p.add_argument("--size", type=_size, default=(1280, 720), help="image size WxH (default 1280x720)")
    p.add_argument("--benchmark", type=Path, metavar="DIR",
                   help="write the standard benchmark (36 sequences, train/test) into DIR instead")
    p.add_argument("--only", nargs="+", metavar="NAME", help="with --benchmark: just these sequences")
    p.add_argument("--holdout", action="store_true",
                   help="with --benchmark: the holdout split instead (seeds 100 and 101 of every scenario, "
                        "20 sequences, into DIR/holdout)")
    p.add_argument("--jobs", type=_positive_int, help="with --benchmark: parallel processes (default: CPU count)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")

    p = add("eval", cmd_eval, "Score recorded tracklets / global ids against the ground truth (IC, MOTA, IDF1, ...) "
                              "and say where the global id switches come from.")
    p.add_argument("run_bag", nargs="?", type=Path, help="bag with the system's output (and maybe ground truth)")
    p.add_argument("--gt", type=Path, metavar="GT_BAG", help="bag with the ground truth, if RUN_BAG has none")
    p.add_argument("--mot-gt", type=Path, metavar="GT_TXT", help="MOTChallenge ground-truth file instead of bags")
    p.add_argument("--mot-pred", type=Path, metavar="PRED_TXT", help="MOTChallenge result file")
    p.add_argument("--iou", type=_number(float, above=0, most=1), default=0.5,
                   help="IoU needed for a match (default 0.5)")
    p.add_argument("--carry", choices=["last_frame", "last_known"], default="last_frame",
                   help="pairs the CLEAR-MOT keep rule holds: last frame's (default) or last known "
                        "(py-motmetrics' choice; they differ only after a gap in a track)")
    p.add_argument("--min-visibility", type=_fraction, default=0.0,
                   help="ignore ground-truth objects less visible than this (default 0: score all)")
    p.add_argument("--wheels", action="store_true",
                   help="also score the tracklets' wheel-ground points against the true ones (pixels, box "
                        "heights, share beyond the fusion's gate)")
    p.add_argument("--json", type=_output_file, metavar="OUT", help="also write the numbers as JSON")
    p.add_argument("--plot", type=_output_file, metavar="OUT.png", help="also plot IC and recall per camera")
    p.add_argument("--memory-plot", type=_output_file, metavar="OUT.png",
                   help="also plot the graph's processes' resident memory over the recording (from /diagnostics)")

    p = add("train-tracker", cmd_train_tracker,
            "Train the light SiamRPN++ on crop pairs of the benchmark's train split (resumes if stopped).")
    p.add_argument("--benchmark", type=Path, default=Path("bags/benchmark"), help="benchmark folder")
    p.add_argument("--out", type=Path, default=Path("runs/tracker"), help="run folder: cache, checkpoint, log")
    p.add_argument("--iterations", type=_positive_int, default=3000, help="SGD steps (default 3000)")
    p.add_argument("--minutes", type=_positive, default=55.0, help="wall-clock budget (default 55)")
    p.add_argument("--batch", type=_positive_int, default=32, help="pairs per step (default 32)")
    p.add_argument("--seed", type=_non_negative_int, default=0, help="random seed (default 0)")
    p.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"), help="cpu, cuda or auto (default)")
    p.add_argument("--lr", type=_positive, default=0.01, help="peak learning rate (default 0.01)")
    p.add_argument("--warmup", type=_number(float, least=0, most=0.9), default=0.05,
                   help="share of the run spent warming up (default 0.05)")
    p.add_argument("--init", type=Path, metavar="WEIGHTS.pt",
                   help="start from these weights (fine-tuning) instead of random ones")
    p.add_argument("--wide-scale-share", type=_fraction, default=0.0,
                   help="share of search crops scaled over +-0.6 in log scale instead of +-0.18 (default 0)")
    p.add_argument("--best-anchor-positive", action="store_true",
                   help="a target no anchor overlaps by 0.6 takes its best anchors as positives")

    p = add("train-reid", cmd_train_reid,
            "Train the attention-BDBnet re-ID network on vehicle crops of the benchmark's train split "
            "(resumes if stopped).")
    p.add_argument("--benchmark", type=Path, default=Path("bags/benchmark"), help="benchmark folder")
    p.add_argument("--out", type=Path, default=Path("runs/reid"), help="run folder: checkpoint, log, weights")
    p.add_argument("--crops", type=Path, default=Path("runs/reid/crops_train"),
                   help="crop cache of the train split (built on first use)")
    p.add_argument("--drop", choices=("none", "batch", "attention"), default="attention",
                   help="feature-dropping branch: none, batch (BDB) or attention (default)")
    p.add_argument("--mask-weight", type=_non_negative, default=0.0,
                   help="attention only: weight of the attention map's cross-entropy against each crop's vehicle "
                        "mask, drawn again by the simulator into CROPS/masks.npy (default 0: unsupervised)")
    p.add_argument("--backbone", choices=("light", "resnet50"), default="light", help="backbone (default light)")
    p.add_argument("--width", choices=("0.5", "1.0"), default="1.0", help="light backbone width (default 1.0)")
    p.add_argument("--size", type=int, default=64, choices=(32, 48, 64, 96, 128, 192, 256),
                   help="crop side in pixels (default 64; crops of another size get their own cache, CROPS_<size>)")
    p.add_argument("--minutes", type=_positive, default=25.0, help="wall-clock budget (default 25)")
    p.add_argument("--iterations", type=_positive_int, default=100_000, help="maximum steps (default 100000)")
    p.add_argument("--seed", type=_non_negative_int, default=0, help="random seed (default 0)")
    p.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"), help="cpu, cuda or auto (default)")
    p.add_argument("--threads", type=_positive_int, default=2,
                   help="torch threads (default 2; use 1 when another process holds a core: 2 threads on one "
                        "free core run several times slower)")

    p = add("eval-reid", cmd_eval_reid,
            "Cross-camera re-ID accuracy (mAP, CMC rank-1/5) of re-ID weights on the benchmark's test split "
            "(or the holdout split).")
    p.add_argument("weights", type=Path, nargs="*", help="weights files (default: the shipped model)")
    p.add_argument("--benchmark", type=Path, default=Path("bags/benchmark"), help="benchmark folder")
    p.add_argument("--split", choices=("test", "holdout"), default="test",
                   help="which split's crops (default test; holdout: simulate --benchmark DIR --holdout)")
    p.add_argument("--crops", type=Path,
                   help="crop cache of the split (default runs/reid/crops_SPLIT; built on first use)")
    p.add_argument("--queries", choices=("one", "all"), default="one",
                   help="one query per identity and camera (default) or every crop")
    p.add_argument("--attention", action="store_true",
                   help="also report where each attention network looks: the share of its attention map on the "
                        "crop's own vehicle (the crops' vehicle masks are drawn on first use)")
    p.add_argument("--attention-strip", type=_output_file, metavar="OUT.png",
                   help="also draw twelve of the split's crops with each attention network's map over them to this PNG")
    p.add_argument("--device", default="cpu", choices=("cpu", "cuda"), help="cpu (default) or cuda")
    p.add_argument("--threads", type=_positive_int, default=2, help="torch threads (default 2)")

    p = add("eval-tracker", cmd_eval_tracker,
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
    p.add_argument("--per-sequence", type=_non_negative_int, default=0,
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
    p.add_argument("--threads", type=_positive_int, default=2, help="CPU threads (default 2)")

    p = add("ablate", cmd_ablate, "Reproduce the paper's ablation tables on the test split (single-camera: "
                                  "Tables 1 and 2; multi-camera: Table 3).")
    p.add_argument("study", choices=["single-camera", "multi-camera"], help="which tables")
    p.add_argument("--benchmark", type=Path, default=Path("bags/benchmark"), help="benchmark folder")
    p.add_argument("--weights", type=Path, help="tracker weights (default: the shipped light model)")
    p.add_argument("--max-sequences", type=_positive_int, help="only the first N sequences of the split (quick look)")
    p.add_argument("--json", type=_output_file, help="also write the tables' numbers to this JSON file")
    p.add_argument("--plot", type=_output_file, help="also draw the tables to this PNG")
    p.add_argument("--threads", type=_positive_int, default=2,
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
    p.add_argument("--jobs", type=_positive_int, default=1,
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

    p = add("tune-fusion", cmd_tune_fusion,
            "Sweep the fusion's parameters on benchmark sequences: each sequence is tracked once (tracks cached "
            "on disk), every variant replays the tracks through the fusion engine and is scored on global ids.")
    add_sweep_arguments(p, "a FusionParams field (threshold, merge_frames, ...) or spatial.<field> "
                           "(spatial.ground_sigma_m, ...)", "use_appearance=false",
                        "use_appearance=false threshold=0.4")
    p.add_argument("--cache", type=Path, default=Path("runs/tune_fusion"),
                   help="folder of the cached tracks and features (default runs/tune_fusion)")
    p.add_argument("--weights", type=Path, help="tracker weights (default: the shipped light model)")
    p.add_argument("--reid-weights", type=Path, help="attention-BDBnet weights (default: shipped)")
    p.add_argument("--json", type=_output_file, help="also write every variant's numbers and per-sequence IC here")
    p.add_argument("--plot", type=_output_file, metavar="OUT.png",
                   help="also draw each variant's IC and its conflicts by distance to this PNG")
    p.add_argument("--threads", type=_positive_int, default=1,
                   help="torch threads (default 1, as the README's numbers; part of the cache key)")
    p.add_argument("--explain-conflicts", action="store_true",
                   help="also count each variant's conflict frames by what held the track-to-track merge back "
                        "(one more replay per variant)")

    p = add("tune-tracker", cmd_tune_tracker,
            "Sweep the camera tracker's parameters on benchmark sequences (Table 1's offline path, scored on "
            "local ids), each variant against the defaults with a bootstrap interval over the sequences.")
    add_sweep_arguments(p, "a CameraTrackerParams field (t1, t2, template_update, n_occluded, ...)",
                        "template_update=iou_t", "template_update=iou_t t1=0.9 t2=0.99")
    p.add_argument("--weights", type=Path, help="tracker weights (default: the shipped light model)")
    p.add_argument("--jobs", type=_positive_int, default=1,
                   help="processes, each running one (variant, sequence) at a time (default 1)")
    p.add_argument("--threads", type=_positive_int, default=1, help="torch threads per process (default 1)")
    p.add_argument("--cache", type=Path, default=Path("runs/tracker_scores"),
                   help="folder where each (variant, sequence)'s scores are kept and read again, so a setting "
                        "measured before (the defaults' row of every sweep) is not tracked again; an entry made "
                        "with other --threads, weights, bags or code is made again (default runs/tracker_scores; "
                        "ablate single-camera --cache reads it too)")
    p.add_argument("--no-cache", action="store_true", help="measure every variant afresh and keep nothing")
    p.add_argument("--json", type=_output_file,
                   help="also write every variant's parameters, numbers and per-sequence IC")
    p.add_argument("--plot", type=_output_file, metavar="OUT.png",
                   help="also draw each variant's IC per camera to this PNG")

    p = add("view", cmd_view, "Draw an image strip of a bag: the three cameras at a few moments, boxes by id.")
    p.add_argument("bag", type=Path, help="bag with images (and the boxes to draw)")
    p.add_argument("--boxes", type=Path, metavar="RUN_BAG",
                   help="read the boxes from this bag instead: a recorded run (replay's output) of BAG; a frame "
                        "recorded more than once (a looped replay) is drawn from its first pass")
    p.add_argument("--out", type=_output_file, default=Path("strip.png"), help="PNG to write (default strip.png)")
    p.add_argument("--source", choices=["gt", "detections", "tracklets", "global"], default="gt",
                   help="which boxes to draw (default gt)")
    p.add_argument("--moments", type=_positive_int, default=4, help="rows: moments spread over the bag (default 4)")

    p = add("rig", cmd_rig, "Show a rig file, or write one from WoodScape calibration JSON files.")
    p.add_argument("rig", nargs="?", type=Path, help="rig YAML to show (default: params/rig_woodscape_1280x720.yaml)")
    p.add_argument("--woodscape", nargs="+", type=Path, metavar="JSON", help="WoodScape calibration files to convert")
    p.add_argument("--cameras", nargs="+", metavar="NAME", help="camera names for --woodscape (default front left "
                                                                "right [rear])")
    p.add_argument("--size", type=_size, help="with --woodscape: image size, a centred crop (e.g. 1280x720)")
    p.add_argument("--out", type=_output_file, help="with --woodscape: rig YAML to write")

    p = add("bench", cmd_bench, "Measure speed: 'simulate' (camera-frames/s of the simulator, per stage), "
                                "'tracker' (per-frame tracking cost, batched vs a loop, per stage) or 'graph' "
                                "(end-to-end latency and throughput of the node graph over DDS).")
    p.add_argument("target", choices=["simulate", "tracker", "graph"], help="what to measure")
    p.add_argument("--bag", type=Path, help="graph: bag to replay (default: the first test sequence of "
                                            "bags/benchmark)")
    p.add_argument("--rates", nargs="+", type=_positive, default=[0.1, 0.2, 0.4],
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
    p.add_argument("--targets", nargs="+", type=_positive_int, default=[1, 4, 8, 16], help="tracker: targets per frame")
    p.add_argument("--frames", type=_positive_int, default=5, help="tracker: frames averaged")
    p.add_argument("--scenario", default="stop_and_go", help="scenario to simulate (default stop_and_go)")
    p.add_argument("--seconds", type=_seconds_of_scene, default=3.0, help="seconds of scenario (default 3)")
    p.add_argument("--size", type=_size, default=(1280, 720), help="image size WxH (default 1280x720)")
    p.add_argument("--threads", type=_positive_int, help="simulate: render threads (default 3, one per camera); "
                                               "tracker: torch threads (default: the usable CPUs; more "
                                               "threads than cores slows torch down)")

    p = add("demo", cmd_demo, "The main job on the built-in default: simulate -> node graph over DDS -> record.")
    p.add_argument("--out", default="demo_output", help="folder for the demo's bags (default demo_output)")
    p.add_argument("--duration", type=_seconds_of_scene, default=4.0, help="seconds of input (default 4)")
    p.add_argument("--scenario", default="crossing", help="scenario to simulate (default crossing)")
    p.add_argument("--seed", type=_non_negative_int, default=1, help="seed of the scenario (default 1)")
    p.add_argument("--rate", type=_positive, default=1.0,
                   help="fastest replay speed (default 1.0); in lockstep the graph sets the pace below it")
    p.add_argument("--no-lockstep", action="store_true",
                   help="replay on the bag's clock at --rate, as a vehicle's cameras would, without waiting for "
                        "the graph's global ids: the graph drops the frames it cannot keep up with (try --rate 0.05)")
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status = args.func(args)
        sys.stdout.flush()
    except UserError as exc:
        print(f"surround-reid {args.command}: error: {exc}", file=sys.stderr)
        sys.exit(exc.exit_code)
    except KeyboardInterrupt:
        sys.exit(130)
    except BrokenPipeError:  # the output went to a reader that left (`surround-reid info BAG | head`)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error as Python exits
        sys.exit(141)
    except OSError as exc:  # the file system's answer (a folder that is not there, no space, no permission)
        where = f": {exc.filename}" if exc.filename else ""
        print(f"surround-reid {args.command}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        sys.exit(1)
    sys.exit(status)


if __name__ == "__main__":
    main()
