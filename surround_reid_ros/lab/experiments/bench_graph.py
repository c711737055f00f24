"""`surround-reid bench graph`: end-to-end latency and throughput of the whole node graph.

The graph runs as it does on the vehicle (``surround-reid launch``, its own process, real DDS).
This process replays a bag's camera topics and, on the same executor, a probe subscribes to the
images and to /surround_reid/global_ids: latency is the wall time from an image reaching the
probe (its publication, within a DDS hop) to the global ids of that image's stamp reaching it;
throughput is the global-id frames per second of wall time, beside the rate frames were offered
at. Frames the graph dropped to keep up are counted, not timed. Memory is the peak resident memory
of the graph's processes at the end of the run (each process's own peak, summed). Each replay rate
is one run per layout; with two layouts the runs alternate and a table of their ratios follows.
With ``lockstep`` a last run per layout replays in lockstep with the global ids (``play
--lockstep``: each time step once the graph has answered the last, as fast as it answers): the
graph's capacity with nothing dropped, and its latency when it is never behind.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np

from surround_reid_ros.core.text import format_table
from surround_reid_ros.ros.memory import mib, process_memory, process_name, process_tree
from surround_reid_ros.ros.runtime.graph import usable_cpus
from surround_reid_ros.ros.runtime.probe import GraphInputs
from surround_reid_ros.ros.runtime.session import spinning
from surround_reid_ros.ros.topics import CAMERAS, GLOBAL_IDS_TOPIC, detections_topic, image_topic

LAYOUTS = {"one": "one process", "processes": "one process per node"}
LOCKSTEP_RATE = 100.0  # the fastest a lockstep replay may go: in practice the graph's pace


@dataclass
class GraphRun:
    rate: float
    lockstep: bool = False  # replayed in lockstep with the global ids (rate: only a cap)
    offered: int = 0  # camera frames replayed
    fused: int = 0  # GlobalTrackArray messages received
    play_s: float = 0.0  # wall time of the replay
    out_s: float = 0.0  # wall time from the first image to the last global ids
    latencies_ms: list[float] = field(default_factory=list)
    memory: dict[str, int] = field(default_factory=dict)  # process -> peak resident bytes

    @property
    def out_hz(self) -> float:
        return self.fused / max(self.out_s, 1e-9)

    def latency_ms(self, q: float) -> float:
        return float(np.percentile(self.latencies_ms, q)) if self.latencies_ms else float("nan")

    @property
    def label(self) -> str:
        return "lockstep" if self.lockstep else f"{self.rate:g}x"

    @property
    def peak_memory(self) -> int | None:
        return sum(self.memory.values()) if self.memory else None

    def row(self) -> list[str]:
        return [self.label, str(self.offered), str(self.fused), f"{self.fused / max(1, self.offered):.2f}",
                f"{self.offered / max(self.play_s, 1e-9):.1f}", f"{self.out_hz:.1f}",
                f"{self.latency_ms(50):.0f}", f"{self.latency_ms(99):.0f}", mib(self.peak_memory)]


def graph_memory(pid: int, launcher: str) -> dict[str, int]:
    """Peak resident bytes of each process of the graph started as ``pid`` (``launcher``: what to
    call that process), by name; empty where /proc cannot tell."""
    out = {}
    for p in process_tree(pid):
        memory = process_memory(p)
        if memory is not None:
            out[launcher if p == pid else process_name(p)] = memory.peak
    return out


def _drain(run: GraphRun, lock: threading.Lock, last_global: list[float], quiet_s: float,
           first_output_s: float) -> None:
    """After the replay, wait for what the graph still has in hand: until every frame came back,
    or no global ids came for ``quiet_s``; where none came yet, up to ``first_output_s`` (a slow
    machine's first frames: the graph's first tracks, features and matches)."""
    end = time.monotonic()
    while True:
        now = time.monotonic()
        with lock:
            fused, last = run.fused, last_global[0]
        if fused >= run.offered:
            return
        if (fused == 0 and now - end > first_output_s) or (fused > 0 and now - max(end, last) > quiet_s):
            return
        time.sleep(0.05)


def _run_once(bag: Path, rate: float, params: Path | None, startup_s: float, processes: bool,
              log: IO[str], quiet_s: float = 5.0, first_output_s: float = 60.0, lockstep: bool = False) -> GraphRun:
    """One replay through a freshly launched graph; the graph's log goes to ``log`` (a file, not a
    pipe: nodes that log into a pipe nobody reads block). In ``lockstep`` the replay is paced by
    the global ids, on a node of its own (the lockstep spins its node; the probe's is spun here)."""
    import rclpy
    from sensor_msgs.msg import CompressedImage

    from surround_reid_msgs.msg import GlobalTrackArray
    from surround_reid_ros.core.paths import default_params_file
    from surround_reid_ros.pipeline.graph_file import load_graph
    from surround_reid_ros.pipeline.stamps import stamp_ns
    from surround_reid_ros.ros.bags.player import BagPlayer, PlayOptions
    from surround_reid_ros.ros.qos import reliable_qos, sensor_qos

    nodes = {entry.fqn for entry in load_graph(params or default_params_file()).nodes}
    cmd = [sys.executable, "-m", "surround_reid_ros", "launch", *(["--params", str(params)] if params else []),
           *(["--processes"] if processes else [])]
    graph = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=log, text=True)
    run = GraphRun(LOCKSTEP_RATE if lockstep else rate, lockstep)
    seen_image: dict[tuple[str, int], float] = {}
    last_global = [0.0]
    node = rclpy.create_node("surround_reid_bench_probe")
    lock = threading.Lock()
    inputs = GraphInputs(node, nodes)  # what each graph node reads, from its /diagnostics

    def on_image(cam: str, msg: CompressedImage) -> None:
        with lock:
            seen_image.setdefault((cam, stamp_ns(msg.header)), time.monotonic())

    def on_global(msg: GlobalTrackArray) -> None:
        now = time.monotonic()
        with lock:
            run.fused += 1
            last_global[0] = now
            t0 = seen_image.get((msg.camera, stamp_ns(msg.header)))
        if t0 is not None:
            run.latencies_ms.append(1e3 * (now - t0))

    for cam in CAMERAS:
        node.create_subscription(CompressedImage, image_topic(cam), lambda m, c=cam: on_image(c, m), sensor_qos())
    global_ids = node.create_subscription(GlobalTrackArray, GLOBAL_IDS_TOPIC, on_global, reliable_qos(1000))
    try:
        with spinning(node, 0.05):
            # up: every node reports on /diagnostics (so it is built and spinning, its subscriptions
            # made) and the global ids reach the probe; the replay then waits for each topic's readers
            deadline = time.monotonic() + startup_s
            while global_ids.get_publisher_count() == 0 or not inputs.complete():
                if graph.poll() is not None or time.monotonic() > deadline:
                    log.seek(0)
                    raise RuntimeError(f"the graph did not come up: {log.read()[-2000:]}")
                time.sleep(0.2)
            topics = [t for cam in CAMERAS for t in (image_topic(cam), detections_topic(cam))]
            readers = inputs.readers(topics)
            readers.update({image_topic(cam): readers[image_topic(cam)] + 1 for cam in CAMERAS})  # and the probe
            options = PlayOptions(rate=run.rate, topics=topics, wait_for_subscribers_s=60.0, subscribers=readers,
                                  progress=False, lockstep=GLOBAL_IDS_TOPIC if lockstep else None)
            readers_matched = inputs.reader_side("bench")  # the readers' side, as replay
            player_node = rclpy.create_node("surround_reid_bench_player") if lockstep else node
            try:
                player = BagPlayer(player_node, bag, options)
                stats = player.play(lambda: False, before_start=readers_matched)
            finally:
                if player_node is not node:
                    player_node.destroy_node()
            run.offered = stats.published.get(image_topic(CAMERAS[0]), 0) * len(CAMERAS)
            run.play_s = stats.wall_s
            _drain(run, lock, last_global, quiet_s, first_output_s)
            if run.fused == 0:
                log.seek(0)
                raise RuntimeError(f"the graph published no global ids in {first_output_s:g} s after the replay: "
                                   f"{log.read()[-2000:]}")
            with lock:
                first_image = min(seen_image.values(), default=0.0)
                run.out_s = max(last_global[0] - first_image, 0.0)
            run.memory = graph_memory(graph.pid, "launcher" if processes else "graph")
    finally:
        node.destroy_node()
        if graph.poll() is None:
            graph.send_signal(signal.SIGINT)
        try:
            graph.wait(timeout=20)
        except subprocess.TimeoutExpired:
            graph.kill()  # its node processes end with it (launcher: PR_SET_PDEATHSIG)
            graph.wait()
    return run


def _ratio(a: float | None, b: float | None, digits: int = 2) -> str:
    if a is None or b is None or not (np.isfinite(a) and np.isfinite(b)) or b == 0:
        return "n/a"
    return f"{a / b:.{digits}f}"


def bench_graph(bag: Path, rates: tuple[float, ...], params: Path | None = None, startup_s: float = 120.0,
                layouts: tuple[str, ...] = ("one",), lockstep: bool = False) -> str:
    """One run per replay rate and layout: ``one``, all nodes on one executor in one process
    (``launch``'s default), ``processes``, one process per node (``launch --processes``). Two
    layouts run alternately, rate by rate, and their ratios (the second over the first) follow.
    ``lockstep`` adds a last run per layout paced by the graph's global ids."""
    from surround_reid_ros.ros.bags.bag import open_reader
    from surround_reid_ros.ros.runtime.session import ros_context

    unknown = [name for name in layouts if name not in LAYOUTS]
    if unknown or not layouts:
        raise ValueError(f"layouts are {', '.join(LAYOUTS)}, not {', '.join(unknown) or 'none'}")
    open_reader(bag).close()  # a missing or corrupt bag: one line now, before a graph is started
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    runs: dict[str, list[GraphRun]] = {name: [] for name in layouts}
    with ros_context():
        for rate in [*rates, *([None] if lockstep else [])]:
            for name in layouts:
                pace = f"at {rate:g}x" if rate is not None else "in lockstep with the global ids"
                print(f"bench graph: replaying {bag} {pace}, {LAYOUTS[name]} ...", file=sys.stderr, flush=True)
                with tempfile.TemporaryFile(mode="w+") as log:
                    runs[name].append(_run_once(bag, rate or LOCKSTEP_RATE, params, startup_s, name == "processes",
                                                log, lockstep=rate is None))
    import torch

    where = "GPU available to the graph" if torch.cuda.is_available() else "CPU only"
    headers = ["replay", "frames in", "global-id msgs", "share", "in Hz", "out Hz", "p50 ms", "p99 ms", "peak MiB"]
    out = []
    for name in layouts:
        out.append(format_table(headers, [r.row() for r in runs[name]],
                                f"whole graph, image -> global ids ({usable_cpus()} CPUs, {where}, {LAYOUTS[name]})"))
        last = runs[name][-1]
        if last.memory:
            pace = "in lockstep" if last.lockstep else f"at {last.label}"
            out.append(f"peak resident memory by process {pace} (MiB): "
                       + ", ".join(f"{p} {mib(v)}" for p, v in last.memory.items()) + "\n")
    if len(layouts) == 2:
        first, second = (runs[name] for name in layouts)
        rows = [[a.label, _ratio(b.fused / max(1, b.offered), a.fused / max(1, a.offered)),
                 _ratio(b.out_hz, a.out_hz), _ratio(b.latency_ms(50), a.latency_ms(50)),
                 _ratio(b.latency_ms(99), a.latency_ms(99)), _ratio(b.peak_memory, a.peak_memory)]
                for a, b in zip(first, second, strict=True)]
        out.append(format_table(["replay", "share", "out Hz", "p50", "p99", "peak memory"], rows,
                                f"{LAYOUTS[layouts[1]]} over {LAYOUTS[layouts[0]]}, run alternately"))
    return "\n".join(out)
