"""`make demo`: the main job on the built-in default, as far as the project has built it.

Simulate a short surround-view scenario through the WoodScape rig (vehicles crossing in
front of the ego from the left camera to the right one), start the node graph (sensor
monitor, the three camera trackers and the fusion node) in its own process, replay the bag
over DDS with /clock, record the tracklets, the global ids and /diagnostics, report what the
graph saw, score the global ids (IC per camera, recall, hand-over accuracy) and the trackers'
local ids against the ground truth, and draw an image strip of the three cameras with the
boxes coloured by global id.

The replay is in lockstep with the graph's global ids (``play --lockstep``), so the scores are
the graph's, not the machine's speed; ``lockstep=False`` replays on the bag's clock alone, as a
vehicle's cameras would, and the graph drops the frames it cannot keep up with.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from surround_reid_ros.io.bag import summarize
from surround_reid_ros.io.diagnostics import format_memory, last_statuses, memory_over_time, read_diagnostics
from surround_reid_ros.io.topics import (
    CAMERAS,
    DIAGNOSTICS_TOPIC,
    GLOBAL_IDS_TOPIC,
    camera_info_topic,
    detections_topic,
    image_topic,
    tracklets_topic,
)


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "surround_reid_ros", *args]


def _step(text: str) -> None:
    print(f"\n== {text}", flush=True)


def _stop(proc: subprocess.Popen[bytes], name: str, timeout: float = 10.0) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        print(f"demo: {name} did not stop in {timeout:.0f} s; killing it", file=sys.stderr)
        proc.kill()
        return proc.wait()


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


def run_demo(out: Path, duration_s: float = 4.0, scenario: str = "crossing", seed: int = 1, rate: float = 1.0,
             lockstep: bool = True) -> int:
    # The demo's processes talk only to each other: keep discovery on this machine.
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    out.mkdir(parents=True, exist_ok=True)
    input_bag, recorded = out / "input_bag", out / "graph_output"
    for path in (input_bag, recorded):
        if path.exists():
            shutil.rmtree(path)

    from surround_reid_ros.evaluation.from_bags import frames_for, read_bag_outputs
    from surround_reid_ros.evaluation.metrics import evaluate
    from surround_reid_ros.evaluation.report import format_metrics_table, format_switch_table
    from surround_reid_ros.evaluation.visualize import render_strip
    from surround_reid_ros.simulation.sequence import simulate_sequence

    _step(f"1/5 simulating '{scenario}' (seed {seed}, {duration_s:.0f} s, 3 fisheye cameras at 1280x720, 30 fps) "
          f"into {input_bag}")
    info = simulate_sequence(input_bag, scenario, seed, duration_s)
    print(summarize(input_bag).format())

    _step("2/5 starting the node graph (surround-reid launch --use-sim-time: sensor monitor, three camera "
          "trackers and the fusion node on one executor) and the recorder")
    launch = subprocess.Popen(_cli("launch", "--use-sim-time"))
    outputs = [DIAGNOSTICS_TOPIC, GLOBAL_IDS_TOPIC] + [tracklets_topic(cam) for cam in CAMERAS]
    record = subprocess.Popen(_cli("record", str(recorded), "--topics", *outputs, "--quiet"),
                              stderr=subprocess.PIPE, text=True)
    recording = _watch_for(record, f"recording {GLOBAL_IDS_TOPIC}")  # the recorder has the fusion node
    try:
        sensor_topics = [t for cam in CAMERAS for t in (image_topic(cam), camera_info_topic(cam),
                                                        detections_topic(cam))]
        pace = (f"in lockstep with {GLOBAL_IDS_TOPIC} (each time step once the graph has answered the last), "
                f"at most {rate}x" if lockstep else f"at {rate}x on the bag's clock")
        _step(f"3/5 replaying the bag over DDS with /clock {pace}")
        # images wait for the monitor, their camera's tracker and the fusion node; detections for the
        # monitor and the tracker
        both = [f"{image_topic(cam)}=3" for cam in CAMERAS] + [f"{detections_topic(cam)}=2" for cam in CAMERAS]
        deadline = time.monotonic() + 120.0
        while not recording.wait(0.5):
            if record.poll() is not None or launch.poll() is not None or time.monotonic() > deadline:
                print(f"demo: the recorder did not subscribe to {GLOBAL_IDS_TOPIC} (is the graph up?)",
                      file=sys.stderr)
                return 1
        play = subprocess.run(_cli("play", str(input_bag), "--clock", "--rate", str(rate),
                                   "--wait-for-subscribers", "90", "--subscribers", *both,
                                   "--topics", *sensor_topics,
                                   *(["--lockstep", GLOBAL_IDS_TOPIC] if lockstep else [])))
        if play.returncode != 0:
            print("demo: play failed", file=sys.stderr)
            return 1
        time.sleep(1.5 if lockstep else 3.0)  # the last frames (without lockstep), the nodes' last report
        if launch.poll() is not None:
            print(f"demo: the node graph died (status {launch.returncode})", file=sys.stderr)
            return 1
    finally:
        launch_status = _stop(launch, "launch")
        record_status = _stop(record, "record")
    if launch_status != 0 or record_status != 0:
        print(f"demo: launch exited {launch_status}, record exited {record_status}", file=sys.stderr)
        return 1

    _step(f"4/5 what the graph reported (recorded in {recorded})")
    diagnostics = read_diagnostics(recorded)
    statuses = last_statuses(diagnostics)
    print(f"{'camera':<8} {'frames in bag':>13} {'synced':>7} {'tracked':>7} {'dropped':>7} {'missing':>7} "
          f"{'image Hz':>9}  status")
    ok = True
    for cam in CAMERAS:
        cam_status = statuses.get(f"/surround_reid/sensor_monitor: camera {cam}", {})
        image_status = statuses.get(f"/surround_reid/sensor_monitor: input {image_topic(cam)}", {})
        tracker = statuses.get(f"/surround_reid/tracker_{cam}: tracker {cam}", {})
        tracker_images = statuses.get(f"/surround_reid/tracker_{cam}: input {image_topic(cam)}", {})
        synced = int(cam_status.get("synced_frames", 0))
        ok &= synced >= 0.9 * info.frames  # sensor-data QoS: a busy executor may lose a few
        print(f"{cam:<8} {info.frames:>13} {synced:>7} {tracker.get('frames_tracked', '?'):>7} "
              f"{tracker.get('frames_dropped_behind', '?'):>7} {tracker_images.get('missing', '?'):>7} "
              f"{image_status.get('rate_hz', '?'):>9}  "
              f"{cam_status.get('_message', 'no status')}")
    fusion = statuses.get("/surround_reid/fusion: fusion", {})
    print(f"fusion: {fusion.get('frames_fused', '?')} frames fused, {fusion.get('new_targets', '?')} new targets, "
          f"{fusion.get('ids_inherited', '?')} inherited an id, {fusion.get('new_ids', '?')} new global ids, "
          f"{fusion.get('ids_merged', '?')} merged, {fusion.get('tracks_relabelled', '?')} relabelled "
          f"(its last status, once the replay had ended: {fusion.get('_message', 'no status')})")
    memory = memory_over_time(diagnostics)
    if memory:
        print()
        print(format_memory(memory), end="")
    scores = read_bag_outputs(recorded, input_bag)
    if not scores.global_:
        print("demo: the fusion node published no global ids", file=sys.stderr)
        ok = False
    else:
        result = evaluate(frames_for(scores, "global"), mode="global")
        print()
        print(format_metrics_table(result, title="the graph's global ids against the ground truth "
                                                 "(IC = 1 - IDSW/ID, paper Eq. 8)"))
        print(format_switch_table(result), end="")
    if scores.local:
        result = evaluate(frames_for(scores, "local"), mode="local")
        print()
        print(format_metrics_table(result, title="camera trackers alone, local ids"))
    strip = render_strip(input_bag, out / "global_ids_strip.png", source="global", moments=4, boxes_bag=recorded)
    _step(f"5/5 image strip of the three cameras, boxes coloured by global id: {strip}")
    print(f"{info.gt_objects} labelled boxes of {info.vehicles} vehicles; the simulated detector reported "
          f"{info.detections} boxes")
    if not ok:
        print("\ndemo: the graph lost more than a tenth of the frames (see the table above)", file=sys.stderr)
        return 1
    print(f"\ndemo: done; bags and the strip are in {out}/")
    return 0
