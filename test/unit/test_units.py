"""Plain-Python pieces: stamp sync, input statistics, parameter schema, topic contract, graph files."""

from __future__ import annotations

from pathlib import Path

import pytest
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from surround_reid_ros.core.errors import ParameterError
from surround_reid_ros.core.params import ParamSpec
from surround_reid_ros.core.paths import default_params_file
from surround_reid_ros.pipeline.graph_file import load_graph
from surround_reid_ros.pipeline.stamp_sync import ExactStampSync
from surround_reid_ros.ros.nodes.input_stats import InputStats
from surround_reid_ros.ros.qos import adapted_subscription_qos, from_bag_qos, reliable_qos, sensor_qos, to_bag_qos
from surround_reid_ros.ros.topics import CONTRACT, camera_of, lookup


def test_stamp_sync_pairs_equal_stamps_and_discards_stale_ones() -> None:
    sync = ExactStampSync(("image", "det"), queue_size=5)
    assert sync.add("image", 1, "i1") == []
    assert sync.add("image", 2, "i2") == []
    assert sync.add("det", 2, "d2") == [(2, {"image": "i2", "det": "d2"})]
    assert sync.unmatched == 1  # image 1 can no longer find its partner
    assert sync.add("det", 1, "d1") == []  # late: older than what was emitted
    assert sync.late == 1
    assert sync.add("det", 3, "d3") == []
    assert sync.add("image", 3, "i3") == [(3, {"image": "i3", "det": "d3"})]
    assert sync.matched == 2 and sync.pending() == 0


def test_stamp_sync_bounds_its_queues() -> None:
    sync = ExactStampSync(("a", "b"), queue_size=3)
    for stamp in range(10):
        sync.add("a", stamp, stamp)
    assert sync.pending() == 3 and sync.unmatched == 7
    assert sync.add("b", 9, "b9") == [(9, {"a": 9, "b": "b9"})]


def test_input_stats_window() -> None:
    stats = InputStats(window_s=1.0)
    for k in range(11):
        stats.on_receive(10.0 + 0.1 * k)
        stats.on_processed(10.0 + 0.1 * k, 0.002)
    stats.on_dropped("bad box")
    stats.on_lost(3)
    snap = stats.snapshot(11.0)
    assert snap.rate_hz == pytest.approx(10.0)
    assert snap.latency_ms_mean == pytest.approx(2.0)
    assert (snap.received, snap.processed, snap.dropped, snap.lost) == (11, 11, 1, 3)
    assert snap.dropped_by_reason == {"bad box": 1}
    later = stats.snapshot(20.0)
    assert later.rate_hz == 0.0 and later.since_last_s == pytest.approx(9.0)


def test_input_stats_counts_messages_missing_between_stamps() -> None:
    period = 33_333_333  # 30 fps, in the stamps' own time whatever the replay rate
    stats = InputStats(window_s=1.0)
    jitter = [0, 400_000, -300_000, 200_000]
    arrived = [k for k in range(60) if k < 20 or k % 3]  # from frame 20 on, every third frame lost
    for n, k in enumerate(arrived):
        now = 10.0 + 0.05 * n
        stats.on_receive(now)
        stats.on_stamp(now, 5_000_000_000 + k * period + jitter[k % 4])
    lost = 60 - len(arrived)
    assert stats.missing == lost
    snap = stats.snapshot(10.0 + 0.05 * len(arrived))
    assert snap.missing == lost and snap.missing_share_window == pytest.approx(1 / 3, abs=0.06)
    # two messages swapped on the way: the late one fills the gap the early one opened
    base = 5_000_000_000 + 60 * period
    for n, k in enumerate((0, 2, 1, 3, 4)):
        stats.on_stamp(12.0 + 0.05 * n, base + k * period)
    assert stats.missing == lost
    # a replay that starts again (stamps go far back) and a repeated stamp are not gaps
    stats.on_stamp(20.0, 5_000_000_000)
    stats.on_stamp(20.1, 5_000_000_000)
    stats.on_stamp(20.2, 5_000_000_000 + period)
    assert stats.missing == lost and stats.snapshot(30.0).missing_share_window == 0.0
    # a camera that comes back after a second of silence: its missing frames are counted
    assert stats.on_stamp(21.0, 5_000_000_000 + 31 * period) == 29


def test_param_spec_as_rclpy_declares_it() -> None:
    from rcl_interfaces.msg import ParameterType

    from surround_reid_ros.ros.nodes.parameters import descriptor, ros_type

    assert ros_type(ParamSpec("a", 1.0, "x")) == ParameterType.PARAMETER_DOUBLE
    assert ros_type(ParamSpec("a", 1, "x")) == ParameterType.PARAMETER_INTEGER
    assert ros_type(ParamSpec("a", True, "x")) == ParameterType.PARAMETER_BOOL
    assert ros_type(ParamSpec("a", ["x"], "x")) == ParameterType.PARAMETER_STRING_ARRAY
    desc = descriptor(ParamSpec("rate", 2.0, "speed", min=0.0, max=5.0, unit="m/s"))
    assert desc.floating_point_range[0].to_value == 5.0 and desc.description == "speed [m/s]"
    assert descriptor(ParamSpec("n", 3, "count", min=1)).integer_range[0].from_value == 1
    spec = ParamSpec("device", "cpu", "where", choices=("cpu", "cuda", "auto"))
    assert spec.check_choice("cuda") is None and "not one of" in spec.check_choice("tpu")
    assert "one of: cpu, cuda, auto" in descriptor(spec).description
    with pytest.raises(ValueError):
        ParamSpec("empty", [], "no type")


def test_topic_contract() -> None:
    assert lookup("/cameras/left/image/compressed").msgtype == "sensor_msgs/msg/CompressedImage"
    assert lookup("/surround_reid/front/tracklets").msgtype == "surround_reid_msgs/msg/TrackletArray"
    assert lookup("/surround_reid/global_ids").qos.value == "reliable"
    assert lookup("/cameras/left/detections").qos.value == "sensor"
    assert lookup("/nope") is None
    assert camera_of("/ground_truth/right/objects") == "right"
    assert camera_of("/surround_reid/global_ids") is None
    assert len({spec.pattern for spec in CONTRACT}) == len(CONTRACT)


def test_qos_adaptation_and_bag_round_trip() -> None:
    best_effort = adapted_subscription_qos([reliable_qos(), sensor_qos()], depth=100)
    assert best_effort.reliability == ReliabilityPolicy.BEST_EFFORT
    reliable = adapted_subscription_qos([reliable_qos()], depth=100)
    assert reliable.reliability == ReliabilityPolicy.RELIABLE and reliable.durability == DurabilityPolicy.VOLATILE
    back = from_bag_qos(to_bag_qos(sensor_qos()))
    assert back.reliability == ReliabilityPolicy.BEST_EFFORT and back.depth == sensor_qos().depth


def test_default_graph_file_loads() -> None:
    graph = load_graph(default_params_file())
    assert [n.fqn for n in graph.nodes] == ["/surround_reid/sensor_monitor", "/surround_reid/tracker_front",
                                            "/surround_reid/tracker_left", "/surround_reid/tracker_right",
                                            "/surround_reid/fusion"]


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("a: [1,\n", "not valid YAML"),
        ("other:\n  ros__parameters: {x: 1}\n", "no 'surround_reid_launch' section"),
        ("surround_reid_launch:\n  ros__parameters:\n    nodes: []\n", "non-empty list"),
        ("surround_reid_launch:\n  ros__parameters:\n    nodes: [x]\n", "x.type"),
        ("surround_reid_launch:\n  params: {}\n", "no 'ros__parameters'"),
    ],
)
def test_bad_graph_files_are_one_line_errors(tmp_path: Path, text: str, expected: str) -> None:
    path = tmp_path / "p.yaml"
    path.write_text(text)
    with pytest.raises(ParameterError, match=expected):
        load_graph(path)


def test_input_stats_counts_the_missing_of_a_stream_that_loses_most_of_its_frames() -> None:
    """An overloaded graph's input got 18 % of a camera's frames from its first ones on: the period
    was learnt from steps that were gaps, and 35 % of the missing frames went uncounted."""
    import random

    period = 66_666_667  # 15 fps
    rng = random.Random(3)
    arrived = [k for k in range(3000) if k == 0 or rng.random() < 0.18]
    stats = InputStats(window_s=1.0)
    for n, k in enumerate(arrived):
        stats.on_receive(float(n))
        stats.on_stamp(float(n), 7_000_000_000 + k * period + rng.randint(-2_000_000, 2_000_000))
    really = arrived[-1] + 1 - len(arrived)
    # only the steps before the period is known (the first 8) go uncounted
    assert really - 80 <= stats.missing <= really, (stats.missing, really)
    # streams that lose nothing count (about) nothing: jitter, a frame re-sent 1 ms on every 20th
    # frame, a camera going from 30 to 10 fps (the period follows within a few dozen frames)
    p30 = 33_333_333
    lossless = {
        "gaussian jitter 3 ms": [int(k * p30 + rng.gauss(0, 3e6)) for k in range(3000)],
        "uniform jitter 8 ms": [k * p30 + rng.randint(-8_000_000, 8_000_000) for k in range(3000)],
        "re-sent frames": sorted([k * p30 for k in range(3000)] + [k * p30 + 1_000_000 for k in range(0, 3000, 20)]),
        "30 then 10 fps": [k * p30 for k in range(1500)] + [1500 * p30 + 3 * k * p30 for k in range(1500)],
    }
    for name, stamps in lossless.items():
        counted = InputStats(window_s=1.0)
        for n, t in enumerate(stamps):
            counted.on_stamp(float(n), 9_000_000_000 + t)
        assert counted.missing <= (150 if "fps" in name else 30), (name, counted.missing)


def test_progress_bars_are_shown_on_a_terminal_only_and_never_in_ci(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    from surround_reid_ros.core import progress

    monkeypatch.delenv("CI", raising=False)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    assert progress.shown() and not progress.shown(enabled=False)  # --quiet
    assert not progress.progress_bar(3, "x").disable
    monkeypatch.setenv("CI", "true")
    assert not progress.shown() and progress.progress_bar(3, "x").disable
    monkeypatch.delenv("CI")
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False)  # a log file keeps the result lines alone
    assert not progress.shown()
