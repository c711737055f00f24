"""`surround-reid replay`: one bag through the node graph over DDS, the graph's outputs recorded.

What takes three terminals by hand (``launch``, ``record``, ``play``) in one command: the graph
starts in its own process on sim time, a recorder takes its outputs (tracklets, global ids,
/diagnostics) into a new bag, and once every node of the graph has reported on /diagnostics and
the recorder holds the global ids, the bag's topics that the graph reads, and does not itself
publish, are replayed with /clock (a bag recorded with everything holds the trackers' tracklets
too: fed back, the fusion node would read each frame twice). By default in lockstep with the
global ids (``play --lockstep``): nothing is dropped, and the run gives the global ids that the
offline path gives on the same bag. ``eval OUT --gt BAG`` scores what was recorded; ``make
demo`` runs its graph this way.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from surround_reid_ros.core.errors import UserError
from surround_reid_ros.ros.bags.player import PlayStats
from surround_reid_ros.ros.topics import (
    CAMERAS,
    DIAGNOSTICS_TOPIC,
    GLOBAL_IDS_TOPIC,
    MARKERS_TOPIC,
    TF_STATIC_TOPIC,
    tracklets_topic,
)

if TYPE_CHECKING:
    from surround_reid_ros.ros.runtime.probe import GraphInputs

OUTPUTS = (DIAGNOSTICS_TOPIC, GLOBAL_IDS_TOPIC, MARKERS_TOPIC, TF_STATIC_TOPIC,
           *(tracklets_topic(cam) for cam in CAMERAS))


@dataclass
class ReplayResult:
    out: Path  # the recorded outputs
    played: list[str]  # the bag's topics that were replayed (those the graph reads)
    echoes: dict[str, list[str]]  # the bag's topics not replayed because graph nodes publish them, by topic
    stats: PlayStats
    launch_status: int
    record_status: int

    @property
    def ok(self) -> bool:
        return self.launch_status == 0 and self.record_status == 0


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "surround_reid_ros", *args]


def _watch_for(proc: subprocess.Popen[str], text: str) -> threading.Event:
    """Pass ``proc``'s stderr through, and set the event returned once a line holds ``text``."""
    seen = threading.Event()

    def pump() -> None:
        for line in proc.stderr:
            sys.stderr.write(line)
            if text in line:
                seen.set()

    threading.Thread(target=pump, daemon=True).start()
    return seen


def _stop(proc: subprocess.Popen, name: str, timeout: float = 20.0) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        print(f"replay: {name} did not stop in {timeout:.0f} s; killing it", file=sys.stderr)
        proc.kill()
        return proc.wait()


def _play(bag: Path, played: list[str], readers: dict[str, int], inputs: GraphInputs, rate: float,
          lockstep: bool, progress: bool, should_stop: Callable[[], bool]) -> PlayStats:
    """Play ``played`` of ``bag`` from a node of its own, once every reader in the graph has matched
    its publishers (``GraphInputs.reader_side``)."""
    import rclpy

    from surround_reid_ros.ros.bags.player import BagPlayer, PlayOptions

    readers_matched = inputs.reader_side("replay", should_stop)
    player_node = rclpy.create_node("surround_reid_player")
    try:
        options = PlayOptions(rate=rate, clock=True, topics=played, wait_for_subscribers_s=60.0,
                              subscribers={t: readers[t] for t in played}, progress=progress,
                              lockstep=GLOBAL_IDS_TOPIC if lockstep else None)
        player = BagPlayer(player_node, bag, options)
        return player.play(should_stop, before_start=readers_matched)
    finally:
        player_node.destroy_node()


def replay_bag(bag: Path, out: Path, params: Path | None = None, processes: bool = False, rate: float = 1.0,
               lockstep: bool = True, startup_s: float = 120.0, progress: bool = True,
               should_stop: Callable[[], bool] = lambda: False,
               on_ready: Callable[[], None] | None = None) -> ReplayResult:
    """Replay ``bag`` through a freshly launched graph (``params``, default the shipped one) and
    record its outputs into ``out``; ``on_ready`` is called when the replay starts."""
    import rclpy

    from surround_reid_ros.core.paths import default_params_file
    from surround_reid_ros.pipeline.graph_file import load_graph
    from surround_reid_ros.ros.bags.bag import open_reader
    from surround_reid_ros.ros.bags.player import PlayOptions
    from surround_reid_ros.ros.runtime.probe import GraphInputs
    from surround_reid_ros.ros.runtime.session import ros_context, spinning

    reader = open_reader(bag)  # a missing or corrupt bag, a params file error: one line, before anything starts
    bag_topics = {c.topic for c in reader.connections}
    messages = reader.message_count
    reader.close()
    if not messages:
        raise UserError(f"bag {bag} holds no messages: nothing to replay")
    if out.exists():
        raise UserError(f"{out} exists already; replay records into a new bag directory")
    graph = load_graph(params or default_params_file())
    PlayOptions(rate=rate).validate()
    # the graph, the recorder and the player talk only to each other (as the demo's and bench graph's):
    # another machine's graph on the same domain cannot answer for this one (the variable set wins)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    launch = subprocess.Popen(_cli("launch", "--use-sim-time", *(["--params", str(params)] if params else []),
                                   *(["--processes"] if processes else [])))
    record = subprocess.Popen(_cli("record", str(out), "--topics", *OUTPUTS, "--quiet"), stderr=subprocess.PIPE,
                              text=True)
    recording = _watch_for(record, f"recording {GLOBAL_IDS_TOPIC}")  # the recorder has the fusion node
    stats = PlayStats()
    played: list[str] = []
    echoes: dict[str, list[str]] = {}
    try:
        with ros_context():
            probe = rclpy.create_node("surround_reid_replay_probe")
            try:
                inputs = GraphInputs(probe, [e.fqn for e in graph.nodes])
                with spinning(probe):
                    deadline = time.monotonic() + startup_s
                    while not (inputs.complete() and recording.is_set()):
                        if launch.poll() is not None:
                            raise UserError(f"the node graph exited (status {launch.returncode}) before the replay")
                        if record.poll() is not None:
                            raise UserError(f"the recorder exited (status {record.returncode}) before the replay")
                        if time.monotonic() > deadline or should_stop():
                            waiting = inputs.missing() or [f"the recorder on {GLOBAL_IDS_TOPIC}"]
                            raise UserError(f"the graph was not up after {startup_s:.0f} s: no word from "
                                            f"{', '.join(waiting)}")
                        time.sleep(0.1)
                    readers = inputs.readers(sorted(bag_topics))
                    echoes = inputs.writers(t for t, n in readers.items() if n > 0)
                    for topic, names in echoes.items():
                        print(f"replay: not replaying the bag's {topic}: the graph publishes it "
                              f"({', '.join(names)})", file=sys.stderr)
                    played = [t for t, n in readers.items() if n > 0 and t not in echoes]
                    if not played:
                        raise UserError(f"the graph reads none of the bag's topics that it does not publish itself "
                                        f"({', '.join(sorted(bag_topics))})")
                    if on_ready is not None:
                        on_ready()
                    # the probe goes on hearing /diagnostics: the readers' side of the player's publishers
                    stats = _play(bag, played, readers, inputs, rate, lockstep, progress, should_stop)
            finally:
                probe.destroy_node()
        # no wait for the last frames: stopping, the graph works off what it has received, publishes a
        # last /diagnostics and waits for the recorder's acknowledgements (runtime.launcher.drain)
        if launch.poll() is not None:
            raise UserError(f"the node graph exited (status {launch.returncode}) during the replay")
    finally:
        launch_status = _stop(launch, "launch")
        record_status = _stop(record, "record")
    return ReplayResult(out, played, echoes, stats, launch_status, record_status)
