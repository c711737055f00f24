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
import sys
from pathlib import Path

from surround_reid_ros.core.errors import UserError
from surround_reid_ros.lab.evaluation.diagnostics import (
    format_memory,
    last_statuses,
    memory_over_time,
    read_diagnostics,
)
from surround_reid_ros.ros import diagnostic_names as diag
from surround_reid_ros.ros.bags.bag import summarize
from surround_reid_ros.ros.diagnostic_names import input_status_name
from surround_reid_ros.ros.runtime.replay import replay_bag
from surround_reid_ros.ros.runtime.session import StopFlag
from surround_reid_ros.ros.topics import CAMERAS, GLOBAL_IDS_TOPIC, image_topic


def _step(text: str) -> None:
    print(f"\n== {text}", flush=True)


def run_demo(out: Path, duration_s: float = 4.0, scenario: str = "crossing", seed: int = 1, rate: float = 1.0,
             lockstep: bool = True) -> int:
    # The demo's processes talk only to each other: keep discovery on this machine.
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    out.mkdir(parents=True, exist_ok=True)
    input_bag, recorded = out / "input_bag", out / "graph_output"
    for path in (input_bag, recorded):
        if path.exists():
            shutil.rmtree(path)

    from surround_reid_ros.lab.evaluation.from_bags import frames_for, read_bag_outputs
    from surround_reid_ros.lab.evaluation.metrics import evaluate
    from surround_reid_ros.lab.evaluation.report import format_metrics_table, format_switch_table
    from surround_reid_ros.lab.evaluation.visualize import render_strip
    from surround_reid_ros.lab.simulation.sequence import simulate_sequence

    _step(f"1/5 simulating '{scenario}' (seed {seed}, {duration_s:.0f} s, 3 fisheye cameras at 1280x720, 30 fps) "
          f"into {input_bag}")
    info = simulate_sequence(input_bag, scenario, seed, duration_s)
    print(summarize(input_bag).format())

    _step("2/5 starting the node graph (surround-reid launch --use-sim-time: sensor monitor, three camera "
          "trackers and the fusion node on one executor) and the recorder (surround-reid replay does 2-3)")
    pace = (f"in lockstep with {GLOBAL_IDS_TOPIC} (each time step once the graph has answered the last), "
            f"at most {rate}x" if lockstep else f"at {rate}x on the bag's clock")
    stop = StopFlag()
    stop.install()
    try:
        result = replay_bag(input_bag, recorded, rate=rate, lockstep=lockstep, should_stop=stop.is_set,
                            on_ready=lambda: _step(f"3/5 replaying the bag over DDS with /clock {pace}"))
    except UserError as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return 1
    if not result.ok:
        print(f"demo: launch exited {result.launch_status}, record exited {result.record_status}", file=sys.stderr)
        return 1
    stats = result.stats
    print(f"played {stats.total} messages on {len(result.played)} topics in {stats.wall_s:.1f} s"
          + (f"; {stats.answered} images answered, {stats.unanswered} unanswered, {stats.waited_s:.1f} s of it "
             f"waiting for the graph" if lockstep else f"; worst lag {1e3 * stats.max_lag_s:.0f} ms"))

    _step(f"4/5 what the graph reported (recorded in {recorded})")
    diagnostics = read_diagnostics(recorded)
    statuses = last_statuses(diagnostics)
    print(f"{'camera':<8} {'frames in bag':>13} {'synced':>7} {'tracked':>7} {'dropped':>7} {'missing':>7} "
          f"{'image Hz':>9}  status")
    ok = True
    for cam in CAMERAS:
        cam_status = statuses.get(f"/surround_reid/sensor_monitor: camera {cam}", {})
        image_status = statuses.get(input_status_name("/surround_reid/sensor_monitor", image_topic(cam)), {})
        tracker = statuses.get(f"/surround_reid/tracker_{cam}: tracker {cam}", {})
        tracker_images = statuses.get(input_status_name(f"/surround_reid/tracker_{cam}", image_topic(cam)), {})
        synced = int(cam_status.get("synced_frames", 0))
        ok &= synced >= 0.9 * info.frames  # sensor-data QoS: a busy executor may lose a few
        print(f"{cam:<8} {info.frames:>13} {synced:>7} {tracker.get('frames_tracked', '?'):>7} "
              f"{tracker.get('frames_dropped_behind', '?'):>7} {tracker_images.get(diag.MISSING, '?'):>7} "
              f"{image_status.get(diag.RATE_HZ, '?'):>9}  "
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
