"""Bad input gives one clear error line and a non-zero exit, never a traceback."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from conftest import assert_one_line_error, run_cli


def test_every_command_has_help() -> None:
    top = run_cli("--help")
    assert top.returncode == 0
    commands = ["play", "record", "launch", "replay", "node", "status", "info", "repair", "pattern-bag", "simulate",
                "eval", "rig", "bench", "train-tracker", "eval-tracker", "train-reid", "eval-reid", "ablate",
                "tune-fusion", "tune-tracker", "view", "demo"]
    for command in commands:
        assert command in top.stdout
        result = run_cli(command, "--help")
        assert result.returncode == 0 and "usage: surround-reid" in result.stdout, command


def test_tune_fusion_bad_setting_or_benchmark(tmp_path: Path) -> None:
    assert_one_line_error(run_cli("tune-fusion", "--set", "thresold=0.5"), "unknown fusion parameter 'thresold'")
    assert_one_line_error(run_cli("tune-fusion", "--set", "merge_frames=four"), "merge_frames is an int")
    assert_one_line_error(run_cli("tune-fusion", "--base", "threshold=0.5,0.6"), "one value per parameter")
    assert_one_line_error(run_cli("tune-fusion", "--benchmark", tmp_path), "no train split")
    (tmp_path / "train" / "crossing_00").mkdir(parents=True)
    (tmp_path / "train" / "crossing_00" / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    assert_one_line_error(run_cli("tune-fusion", "--benchmark", tmp_path, "--sequences", "*_07"),
                          "no train sequence matches *_07")


def test_play_missing_bag() -> None:
    assert_one_line_error(run_cli("play", "/no/such/bag"), "does not exist")


def test_play_corrupt_bag(pattern_bag: Path, tmp_path: Path) -> None:
    (mcap,) = pattern_bag.glob("*.mcap")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(mcap.read_bytes()[:20000])
    assert_one_line_error(run_cli("play", cut), "cut.mcap")


def test_play_unknown_topic(pattern_bag: Path) -> None:
    assert_one_line_error(run_cli("play", pattern_bag, "--topics", "/cameras/rear/detections"),
                          "no topic /cameras/rear/detections")


def test_play_bad_rate(pattern_bag: Path) -> None:
    assert_one_line_error(run_cli("play", pattern_bag, "--rate", "0"), "--rate")


def test_info(pattern_bag: Path) -> None:
    result = run_cli("info", pattern_bag)
    assert result.returncode == 0
    assert "/cameras/front/image/compressed" in result.stdout and "CompressedImage" in result.stdout
    assert_one_line_error(run_cli("info", "/no/such/bag"), "does not exist")


def test_record_needs_topics(tmp_path: Path) -> None:
    assert_one_line_error(run_cli("record", tmp_path / "x"), "--topics")


def test_record_refuses_to_overwrite(tmp_path: Path) -> None:
    assert_one_line_error(run_cli("record", tmp_path, "--topics", "/a"), "exists already")


@pytest.mark.parametrize("mode", [[], ["--processes"]], ids=["one-process", "processes"])
def test_launch_wrong_parameter_type(tmp_path: Path, mode: list[str]) -> None:
    params = tmp_path / "graph.yaml"
    params.write_text(
        "surround_reid_launch:\n  ros__parameters:\n    namespace: /surround_reid\n"
        "    nodes: [sensor_monitor]\n    sensor_monitor:\n      type: sensor_monitor\n"
        "/surround_reid/sensor_monitor:\n  ros__parameters:\n    sync_queue_size: thirty\n"
    )
    result = run_cli("launch", "--params", params, *mode, timeout=60)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert "parameter 'sync_queue_size' must be of type integer" in result.stderr


def test_launch_missing_params_file(tmp_path: Path) -> None:
    assert_one_line_error(run_cli("launch", "--params", tmp_path / "none.yaml"), "does not exist")


def test_launch_unknown_node_type(tmp_path: Path) -> None:
    params = tmp_path / "graph.yaml"
    params.write_text("surround_reid_launch:\n  ros__parameters:\n    nodes: [a]\n    a:\n      type: warp_drive\n")
    assert_one_line_error(run_cli("launch", "--params", params), "unknown node type 'warp_drive'")


def test_rig_command(tmp_path: Path) -> None:
    shown = run_cli("rig")
    assert shown.returncode == 0 and "front" in shown.stdout and "deg off-axis" in shown.stdout
    calib = Path(__file__).parents[1] / "data" / "woodscape_calib"
    out = tmp_path / "rig.yaml"
    made = run_cli("rig", "--woodscape", calib / "00164_FV.json", calib / "00167_RV.json", "--cameras", "front",
                   "rear", "--size", "1280x800", "--out", out)
    assert made.returncode == 0, made.stderr
    assert "rear   1280x800" in made.stdout
    assert_one_line_error(run_cli("rig", "--woodscape", tmp_path / "none.json", "--out", out), "no such calibration")


def test_ablate_missing_reid_weights(tmp_path: Path) -> None:
    (tmp_path / "test").mkdir()
    assert_one_line_error(run_cli("ablate", "multi-camera", "--benchmark", tmp_path, "--reid-weights",
                                  tmp_path / "seed0.pt"), "re-ID weights", "seed0.pt not found")


def test_ablate_tables_only_for_single_camera(tmp_path: Path) -> None:
    (tmp_path / "test").mkdir()
    assert_one_line_error(run_cli("ablate", "multi-camera", "--benchmark", tmp_path, "--tables", "1"),
                          "--tables", "Table 3 only")
    assert_one_line_error(run_cli("ablate", "single-camera", "--benchmark", tmp_path, "--split", "train"),
                          "no train split")
    assert_one_line_error(run_cli("ablate", "multi-camera", "--benchmark", tmp_path, "--jobs", "2"),
                          "--jobs is single-camera's")
    assert_one_line_error(run_cli("ablate", "single-camera", "--benchmark", tmp_path, "--jobs", "0"), "--jobs")
    assert_one_line_error(run_cli("ablate", "multi-camera", "--benchmark", tmp_path, "--base", "t1=0.9"),
                          "--base moves single-camera's")
    assert_one_line_error(run_cli("ablate", "single-camera", "--benchmark", tmp_path, "--base", "t9=0.9"),
                          "unknown camera tracker parameter 't9'")


def test_holdout_split_hint_and_output_files_checked_first(tmp_path: Path) -> None:
    """A missing holdout split names the command that writes it; an output file's folder is made
    before the long work (a run must not end on a missing folder), and a bad one is refused."""
    assert_one_line_error(run_cli("ablate", "single-camera", "--benchmark", tmp_path, "--split", "holdout"),
                          "no holdout split", f"simulate --benchmark {tmp_path} --holdout")
    nested = tmp_path / "runs" / "deep" / "table.json"
    assert_one_line_error(run_cli("tune-tracker", "--benchmark", tmp_path, "--json", nested), "no train split")
    assert nested.parent.is_dir() and not nested.exists()
    assert_one_line_error(run_cli("tune-tracker", "--benchmark", tmp_path, "--json", tmp_path), "is a folder")
    (tmp_path / "plain_file").write_text("x")
    assert_one_line_error(run_cli("ablate", "single-camera", "--benchmark", tmp_path, "--plot",
                                  tmp_path / "plain_file" / "t.png"), "cannot make the folder")


def test_bench_graph_bad_bag_or_layouts(pattern_bag: Path, tmp_path: Path) -> None:
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(next(pattern_bag.glob("*.mcap")).read_bytes()[:20000])
    for bag, fragment in ((tmp_path / "none", "does not exist"), (cut, "cut.mcap")):
        result = run_cli("bench", "graph", "--bag", bag)
        assert_one_line_error(result, fragment)
        assert "replaying" not in result.stderr  # refused before a graph was started
    assert_one_line_error(run_cli("bench", "graph", "--bag", pattern_bag, "--processes", "--layouts", "one"),
                          "not both")
    assert_one_line_error(run_cli("bench", "graph", "--bag", pattern_bag, "--layouts", "one", "one"), "twice")


def test_eval_memory_plot_needs_process_statuses(pattern_bag: Path, tmp_path: Path) -> None:
    from surround_reid_ros.pipeline.stamps import stamp_ns
    from surround_reid_ros.ros.bags import messages as msgs
    from surround_reid_ros.ros.bags import typestore as ts
    from surround_reid_ros.ros.bags.bag import BagWriter, iter_raw, open_reader
    from surround_reid_ros.ros.topics import ground_truth_topic, tracklets_topic

    reader = open_reader(pattern_bag)
    stamps = [stamp_ns(ts.deserialize(r.data, r.msgtype).header)
              for r in iter_raw(reader, [ground_truth_topic("front")])][:3]
    reader.close()
    run = tmp_path / "run"  # tracklets to score against the pattern bag, but no /diagnostics recorded
    with BagWriter(run) as bag:
        bag.add_topic(tracklets_topic("front"), "surround_reid_msgs/msg/TrackletArray")
        for stamp in stamps:
            bag.write(tracklets_topic("front"), stamp, msgs.tracklet_array(msgs.header(stamp, "front"), "front", []))
    assert_one_line_error(run_cli("eval", run, "--gt", pattern_bag, "--memory-plot", tmp_path / "m.png"),
                          "has no process statuses")
    # with the nodes' process statuses recorded beside the tracklets: the table, the JSON and the plot
    types = ts.typestore().types
    with BagWriter(tmp_path / "run2") as bag:
        bag.add_topic(tracklets_topic("front"), "surround_reid_msgs/msg/TrackletArray")
        bag.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
        for k, stamp in enumerate(stamps):
            bag.write(tracklets_topic("front"), stamp, msgs.tracklet_array(msgs.header(stamp, "front"), "front", []))
            kvs = [types["diagnostic_msgs/msg/KeyValue"](key=key, value=str(v))
                   for key, v in (("pid", 7), ("rss_mib", 100.0 + k), ("peak_rss_mib", 103.0))]
            status = types["diagnostic_msgs/msg/DiagnosticStatus"](
                level=0, name="/g/tracker_front: process", message="", hardware_id="", values=kvs)
            bag.write("/diagnostics", stamp, types["diagnostic_msgs/msg/DiagnosticArray"](
                header=msgs.header(stamp, ""), status=[status]))
    result = run_cli("eval", tmp_path / "run2", "--gt", pattern_bag, "--json", tmp_path / "e.json",
                     "--memory-plot", tmp_path / "m.png")
    assert result.returncode == 0, result.stderr
    assert "the graph's processes over the recording" in result.stdout and (tmp_path / "m.png").is_file()
    memory = json.loads((tmp_path / "e.json").read_text())["memory"]["7"]
    assert memory["nodes"] == ["/g/tracker_front"] and memory["last_mib"] == 102.0 and memory["peak_mib"] == 103.0


@pytest.mark.parametrize(("argv", "fragment"), [
    (["play", "BAG", "--start", "nan"], "--start: must be a finite number, got nan"),
    (["play", "BAG", "--rate", "1e-300"], "--rate must be a finite number >= 0.001"),  # would never end
    (["play", "BAG", "--subscribers", "/a=2"], "--subscribers needs --wait-for-subscribers"),
    (["pattern-bag", "OUT", "--duration", "inf"], "--duration: must be a finite number"),
    (["pattern-bag", "OUT", "--duration", "abc"], "--duration: expected a number, got 'abc'"),
    (["pattern-bag", "OUT", "--fps", "1e9"], "--fps: must be <= 1000"),  # wrote gigabytes before
    (["pattern-bag", "OUT", "--size", "100000x100000"], "each side must be 1 to 8192 px"),
    (["pattern-bag", "OUT", "--seed", "-1"], "--seed: must be >= 0"),
    (["simulate", "--scenario", "crossing", "--duration", "1e12", "--out", "OUT"], "--duration: must be <= 3600"),
    (["demo", "--out", "OUT", "--scenario", "nosuch"], "unknown scenario 'nosuch' (known: "),
    (["bench", "simulate", "--scenario", "nosuch"], "unknown scenario 'nosuch'"),
    (["bench", "tracker", "--targets", "0"], "--targets: must be >= 1, got 0"),
    (["eval", "--mot-gt", "BAG", "--mot-pred", "BAG", "--iou", "0"], "--iou: must be > 0"),
    (["view", "BAG", "--moments", "1.5"], "--moments: expected an integer, got '1.5'"),
    (["view", "BAG", "--out", "OUT"], "name the picture .png or .jpg"),
    (["ablate", "single-camera", "--max-sequences", "0"], "--max-sequences: must be >= 1"),
    (["train-tracker", "--device", "tpu"], "invalid choice: 'tpu'"),
    (["record", "/proc/no/such/folder/bag", "--topics", "/a"], "No such file or directory"),
    (["node", "os:getcwd"], "os:getcwd is not a ROS 2 node class"),
    (["node", "sensor_monitor", "--bogus"], "unrecognized arguments: --bogus (ROS arguments go after --ros-args)"),
    (["node", "sensor_monitor", "--name", "bad!name"], "Invalid node name"),
    (["rig", "RIG"], "is not valid YAML at line 2"),
    (["replay", "EMPTY", "--out", "OUT"], "holds no messages: nothing to replay"),
])
def test_bad_arguments_are_one_line_errors(argv: list[str], fragment: str, pattern_bag: Path, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """In this process, through the command's own entry point: no traceback, a line that names the
    problem, a non-zero status, and nothing written."""
    from surround_reid_ros.cli import main
    from surround_reid_ros.ros.bags.bag import BagWriter

    (tmp_path / "rig.yaml").write_text("{not: yaml\n")
    with BagWriter(tmp_path / "empty") as empty:
        empty.add_topic("/cameras/front/detections", "surround_reid_msgs/msg/DetectionArray")
    names = {"BAG": str(pattern_bag), "OUT": str(tmp_path / "out"), "RIG": str(tmp_path / "rig.yaml"),
             "EMPTY": str(tmp_path / "empty")}
    with pytest.raises(SystemExit) as stopped:
        main([names.get(a, a) for a in argv])
    err = capsys.readouterr().err
    assert stopped.value.code not in (0, None), err
    lines = [line for line in err.splitlines() if "error" in line]
    assert len(lines) == 1 and fragment in lines[0], err
    assert not (tmp_path / "out").exists()


def test_a_bag_info_piped_into_head_ends_quietly(pattern_bag: Path) -> None:
    import subprocess

    from conftest import cli_cmd

    piped = subprocess.run(" ".join([*cli_cmd("info", pattern_bag), "| head -n 1"]), shell=True,
                           capture_output=True, text=True, timeout=60, executable="/bin/bash")
    assert piped.stdout.startswith("bag:") and "Traceback" not in piped.stderr, piped.stderr


def test_a_misspelt_parameter_is_named_with_the_one_meant(capfd: pytest.CaptureFixture[str]) -> None:
    from rclpy.parameter import Parameter

    from surround_reid_ros.ros.nodes.sensor_monitor import SensorMonitor
    from surround_reid_ros.ros.runtime.session import ros_context

    with ros_context():
        node = SensorMonitor("sensor_monitor", parameter_overrides=[
            Parameter("stall_timout", value=1.0), Parameter("stall_timeout", value=3.0)])
        try:
            assert node.ignored_parameters == ["stall_timout"] and node.params["stall_timeout"] == 3.0
        finally:
            node.destroy_node()
    err = capfd.readouterr().err
    assert "parameter 'stall_timout' is not one of this node's and is ignored (did you mean 'stall_timeout'?)" in err
