"""Playing a bag into the graph and recording the graph, each as one call in its own rclpy
context (``surround-reid play`` / ``record``; ``replay`` runs both beside a launch)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from surround_reid_ros.ros.bags.player import BagPlayer, PlayOptions, PlayStats
from surround_reid_ros.ros.bags.recorder import BagRecorder
from surround_reid_ros.ros.runtime.session import ros_context, spinning

READERS_HEARD_S = 1.2  # how long the player listens for the readers' reports before waiting (nodes: 1 s)


def play_bag(bag: Path, options: PlayOptions, should_stop: Callable[[], bool]) -> PlayStats:
    """Publish the bag as ``options`` say, until it ends (or loops until ``should_stop``)."""
    options.validate()
    with ros_context():
        import rclpy

        node = rclpy.create_node("surround_reid_player")
        try:
            if options.wait_for_subscribers_s > 0:
                return _play_once_read(node, bag, options, should_stop)
            return BagPlayer(node, bag, options).play(should_stop)
        finally:
            node.destroy_node()


def _play_once_read(node, bag: Path, options: PlayOptions, should_stop: Callable[[], bool]) -> PlayStats:
    """Waiting for subscribers: besides the publishers' side of the match, the readers' side where
    the readers say it: this package's nodes report on /diagnostics the publishers each input has
    matched, and the replay starts once every one that reported a played topic in the last
    diagnostics period has matched one more (``GraphInputs.reader_side``)."""
    import rclpy

    from surround_reid_ros.ros.runtime.probe import GraphInputs

    probe = rclpy.create_node("surround_reid_player_probe")
    try:
        inputs = GraphInputs(probe, None)
        with spinning(probe):
            time.sleep(READERS_HEARD_S)  # a diagnostics period: the readers that report
            readers_matched = inputs.reader_side("play", should_stop, timeout_s=options.wait_for_subscribers_s)
            return BagPlayer(node, bag, options).play(should_stop, before_start=readers_matched)
    finally:
        probe.destroy_node()


def record_bag(out: Path, topics: Sequence[str] | None, should_stop: Callable[[], bool], duration_s: float = 0.0,
               use_sim_time: bool = False, progress: bool = True) -> dict[str, int]:
    """Record ``topics`` (None: every topic that appears) into a new bag until ``should_stop`` or
    ``duration_s`` (0: no limit); the messages written per topic."""
    ros_args = ["--ros-args", "-p", "use_sim_time:=true"] if use_sim_time else None
    with ros_context(ros_args):
        import rclpy

        node = rclpy.create_node("surround_reid_recorder")
        try:
            recorder = BagRecorder(node, out, topics, progress=progress)
            deadline = time.monotonic() + duration_s if duration_s else None
            print(f"record: writing {out}; Ctrl-C or SIGTERM to stop", file=sys.stderr, flush=True)
            recorder.run(lambda: should_stop() or (deadline is not None and time.monotonic() >= deadline))
        finally:
            node.destroy_node()
    return dict(recorder.writer.counts)
