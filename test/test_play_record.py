"""play -> DDS -> record across separate processes: nothing lost, order and stamps kept."""

from __future__ import annotations

import signal
import time
from collections import defaultdict
from pathlib import Path

from mcap_ros2.reader import read_ros2_messages

from conftest import run_cli
from surround_reid_ros.io import typestore as ts
from surround_reid_ros.io.bag import iter_raw, open_reader, summarize


def by_topic(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    reader = open_reader(bag)
    try:
        out: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
        for raw in iter_raw(reader):
            out[raw.topic].append((raw.timestamp_ns, raw.data))
        return dict(out)
    finally:
        reader.close()


def unpadded(recorded: list[bytes], source: list[bytes]) -> list[bytes]:
    """Recorded payloads with the DDS alignment padding (< 4 zero bytes at the end) removed.

    Fast DDS pads serialized payloads to a multiple of 4 bytes; everything before
    the padding must be the bag's bytes exactly (replay does not re-encode).
    """
    out = []
    for rec, src in zip(recorded, source, strict=False):
        extra = rec[len(src):]
        out.append(rec[: len(src)] if len(extra) < 4 and not any(extra) else rec)
    return out + recorded[len(source):]


def test_play_to_record_loses_nothing(pattern_bag: Path, tmp_path: Path, background) -> None:
    source = by_topic(pattern_bag)
    out = tmp_path / "recorded"
    rec = background("record", "record", out, "--topics", *source, "/clock", "--quiet")
    rec.wait_for("record: writing")
    play = run_cli("play", pattern_bag, "--clock", "--wait-for-subscribers", "30", "--quiet")
    assert play.returncode == 0, play.stderr
    time.sleep(0.5)
    assert rec.stop() == 0, rec.output()
    recorded = by_topic(out)
    for topic, messages in source.items():
        source_data = [d for _, d in messages]
        assert unpadded([d for _, d in recorded[topic]], source_data) == source_data, topic  # all, in order
        stamps = [t for t, _ in recorded[topic]]
        assert stamps == sorted(stamps)
        # replay keeps the timing: recorded spacing follows the bag's spacing
        if len(messages) > 10:
            span_bag = (messages[-1][0] - messages[0][0]) / 1e9
            span_rec = (stamps[-1] - stamps[0]) / 1e9
            assert abs(span_rec - span_bag) < 0.25 * span_bag + 0.2
    clock = [ts.deserialize(d, "rosgraph_msgs/msg/Clock").clock for _, d in recorded["/clock"]]
    clock_ns = [c.sec * 1_000_000_000 + c.nanosec for c in clock]
    assert clock_ns == sorted(clock_ns)
    summary = summarize(pattern_bag)
    assert summary.start_ns <= clock_ns[0] and clock_ns[-1] <= summary.end_ns
    assert len(clock_ns) > len(source["/cameras/front/image/compressed"])  # ticks between messages too


def test_play_rate_and_start(pattern_bag: Path, tmp_path: Path, background) -> None:
    out = tmp_path / "recorded"
    topic = "/cameras/front/detections"
    rec = background("record", "record", out, "--topics", topic, "--quiet")
    rec.wait_for("record: writing")
    begin = time.monotonic()
    play = run_cli("play", pattern_bag, "--rate", "4", "--start", "1.0", "--topics", topic,
                   "--wait-for-subscribers", "30", "--quiet")
    assert play.returncode == 0, play.stderr
    assert time.monotonic() - begin < 15
    time.sleep(0.3)
    assert rec.stop() == 0
    recorded = by_topic(out)[topic]
    source = by_topic(pattern_bag)[topic]
    expected = [d for t, d in source if t >= source[0][0] + 1_000_000_000]
    got = unpadded([d for _, d in recorded], expected)
    assert got == expected, (len(got), len(expected), play.stderr)
    span = (recorded[-1][0] - recorded[0][0]) / 1e9
    assert span < 0.75, span  # about 1 s of bag at 4x (0.25 s), with room for a loaded machine


def test_record_stopped_by_sigterm_reads_back_completely(pattern_bag: Path, tmp_path: Path, background) -> None:
    topics = ["/cameras/front/image/compressed", "/cameras/front/detections"]
    out = tmp_path / "recorded"
    rec = background("record", "record", out, "--topics", *topics, "--quiet")
    rec.wait_for("record: writing")
    play = background("play", "play", pattern_bag, "--topics", *topics, "--wait-for-subscribers", "30",
                      "--rate", "0.5", "--quiet")
    for topic in topics:
        rec.wait_for(f"recording {topic}")
    time.sleep(1.5)  # the 2 s bag takes 4 s at rate 0.5: stop the recorder part-way
    assert rec.stop(signal.SIGTERM) == 0, rec.output()
    play.stop()
    recorded = by_topic(out)
    source = by_topic(pattern_bag)
    total = sum(len(v) for v in recorded.values())
    assert 0 < total < sum(len(source[t]) for t in topics)
    for topic in topics:  # what arrived is the start of the stream, unbroken
        got = [d for _, d in recorded[topic]]
        start = [d for _, d in source[topic]][: len(got)]
        assert unpadded(got, start) == start
    # the MCAP summary and metadata were written: both readers see every message
    assert summarize(out).message_count == total
    (mcap_file,) = out.glob("*.mcap")
    decoded = list(read_ros2_messages(str(mcap_file)))
    assert len(decoded) == total
    assert all(m.ros_msg.header.frame_id == "front_camera_optical_frame" for m in decoded)


def test_loop_and_record_all(tmp_path: Path, background) -> None:
    from surround_reid_ros.io.pattern_bag import write_pattern_bag

    bag = tmp_path / "short"
    write_pattern_bag(bag, duration_s=0.3, size=(160, 120), cameras=("front",))
    source = by_topic(bag)
    out = tmp_path / "recorded"
    rec = background("record", "record", out, "--all", "--quiet")
    rec.wait_for("record: writing")
    play = background("play", "play", bag, "--loop", "--wait-for-subscribers", "30", "--quiet")
    for topic in source:
        rec.wait_for(f"recording {topic}")
    time.sleep(1.5)
    assert play.stop() == 0
    assert "full pass(es)" in play.output()
    time.sleep(0.3)
    assert rec.stop() == 0
    recorded = by_topic(out)
    assert set(source) <= set(recorded) and "/rosout" not in recorded
    images = "/cameras/front/image/compressed"
    assert len(recorded[images]) > 2 * len(source[images])  # several passes
