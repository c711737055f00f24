"""`surround-reid`: Bag tools: play, record, info, repair, pattern-bag."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from surround_reid_ros.cli.arguments import (
    AddCommand,
    frame_rate,
    image_size_arg,
    non_negative,
    non_negative_int,
    positive,
    seconds_of_scene,
)
from surround_reid_ros.core.errors import UserError


def run_play(args: argparse.Namespace) -> int:
    from surround_reid_ros.ros.bags.player import PlayOptions
    from surround_reid_ros.ros.runtime.playback import play_bag
    from surround_reid_ros.ros.runtime.session import StopFlag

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
    stop = StopFlag()
    stop.install()
    stats = play_bag(args.bag, options, stop.is_set)
    print(f"play: published {stats.total} messages on {len(stats.published)} topics in {stats.wall_s:.2f} s "
          f"({stats.loops} full pass(es), worst lag {stats.max_lag_s * 1e3:.1f} ms)", file=sys.stderr)
    if args.lockstep:
        print(f"play: lockstep on {args.lockstep}: {stats.answered} answered, {stats.unanswered} unanswered, "
              f"{stats.waited_s:.2f} s waiting for answers", file=sys.stderr)
    return 0


def run_record(args: argparse.Namespace) -> int:
    from surround_reid_ros.ros.runtime.playback import record_bag
    from surround_reid_ros.ros.runtime.session import StopFlag

    if not args.topics and not args.all:
        raise UserError("name the topics to record with --topics, or pass --all")
    if Path(args.out).exists():
        raise UserError(f"{args.out} exists already; record writes a new bag directory")
    stop = StopFlag()
    stop.install()
    counts = record_bag(args.out, None if args.all else args.topics, stop.is_set, duration_s=args.duration or 0.0,
                        use_sim_time=args.use_sim_time, progress=not args.quiet)
    print(f"record: {sum(counts.values())} messages on {len(counts)} topics in {args.out}", file=sys.stderr)
    return 0


def run_info(args: argparse.Namespace) -> int:
    from surround_reid_ros.ros.bags.bag import summarize

    print(summarize(args.bag).format())
    return 0


def run_repair(args: argparse.Namespace) -> int:
    from surround_reid_ros.ros.bags.repair import repair_bag

    out = args.out or Path(f"{Path(args.bag).with_suffix('')}_repaired")
    print(f"repair: {repair_bag(args.bag, out).line()}", file=sys.stderr)
    return 0


def run_pattern_bag(args: argparse.Namespace) -> int:
    from surround_reid_ros.ros.bags.pattern_bag import write_pattern_bag

    if Path(args.out).exists():
        raise UserError(f"{args.out} exists already")
    info = write_pattern_bag(args.out, duration_s=args.duration, fps=args.fps, size=args.size, seed=args.seed)
    print(f"pattern-bag: {info.frames} frames x {len(info.cameras)} cameras, {info.messages} messages in {info.path}")
    return 0


def register(add: AddCommand) -> None:
    """Add the play, record, info, repair, pattern-bag command(s)."""
    p = add("play", run_play, "Publish a rosbag2 MCAP over DDS with its original timing, as raw CDR.")
    p.add_argument("bag", type=Path, help="rosbag2 directory or .mcap file")
    p.add_argument("--rate", type=positive, default=1.0, help="playback speed factor (default 1.0)")
    p.add_argument("--clock", action="store_true", help="publish /clock from the bag's time (for use_sim_time)")
    p.add_argument("--clock-hz", type=positive, default=100.0, help="/clock rate between messages (default 100)")
    p.add_argument("--loop", action="store_true", help="start again at the end, until Ctrl-C (the graph's nodes "
                   "see the stamps go back and start over on each pass: their parameter rewind_reset_s)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these topics")
    p.add_argument("--start", type=non_negative, default=0.0, metavar="S", help="skip the first S seconds of the bag")
    p.add_argument("--wait-for-subscribers", type=non_negative, default=0.0, metavar="SEC",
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
    p.add_argument("--lockstep-timeout", type=positive, default=10.0, metavar="SEC",
                   help="with --lockstep: go on after SEC without an answer, counting it unanswered (default 10)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")

    p = add("record", run_record, "Record DDS topics into a rosbag2 MCAP directory until Ctrl-C or SIGTERM.")
    p.add_argument("out", type=Path, help="bag directory to create")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="topics to record")
    p.add_argument("--all", action="store_true", help="record every topic that appears (except /rosout, "
                                                      "/parameter_events)")
    p.add_argument("--duration", type=positive, metavar="SEC", help="stop by itself after SEC seconds")
    p.add_argument("--use-sim-time", action="store_true", help="log times from /clock instead of the system clock")
    p.add_argument("--quiet", action="store_true", help="no progress bar")

    p = add("info", run_info, "Print a bag's duration, topics, types and message counts.")
    p.add_argument("bag", type=Path, help="rosbag2 directory or .mcap file")

    p = add("repair", run_repair, "Recover the messages of a bag that was never closed (a recorder killed, a "
            "power cut): every whole message, into a new, complete bag.")
    p.add_argument("bag", type=Path, help="rosbag2 directory or .mcap file that does not open")
    p.add_argument("--out", type=Path, help="the new bag directory (default: BAG_repaired beside it)")

    p = add("pattern-bag", run_pattern_bag,
            "Write a small synthetic bag in the topic contract (flat boxes, not the fisheye simulator).")
    p.add_argument("out", type=Path, help="bag directory to create")
    p.add_argument("--duration", type=seconds_of_scene, default=3.0, help="seconds (default 3)")
    p.add_argument("--fps", type=frame_rate, default=30.0, help="frames per second (default 30)")
    p.add_argument("--size", type=image_size_arg, default=(640, 480), help="image size WxH (default 640x480)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="random seed (default 0)")
