"""play -> DDS -> record across separate processes: nothing lost, order and stamps kept."""

from __future__ import annotations

import signal
import time
from collections import defaultdict
from pathlib import Path

import pytest
from mcap_ros2.reader import read_ros2_messages

from conftest import run_cli
from surround_reid_ros.ros.bags import typestore as ts
from surround_reid_ros.ros.bags.bag import iter_raw, open_reader, summarize

S0 = 1_700_000_000_000_000_000  # a bag's start, ns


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
    from surround_reid_ros.ros.bags.pattern_bag import write_pattern_bag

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


def _play_against_an_echo(bag: Path, *play_args: str, skip_step: int | None = None,
                          restamp_ns: int = 0) -> tuple[object, list[tuple[str, int]], list[tuple[str, int]]]:
    """``play --lockstep /echo`` against a node in this process that answers every image with its
    header on /echo 20 ms later (but the left image of time step ``skip_step``; stamps moved by
    ``restamp_ns``): the play's result, the images seen, and those that came while an older one
    was still unanswered."""
    import threading

    import rclpy
    from sensor_msgs.msg import CompressedImage

    from surround_reid_ros.pipeline.stamps import stamp_ns
    from surround_reid_ros.ros.qos import reliable_qos
    from surround_reid_ros.ros.runtime.session import ros_context, spinning
    from surround_reid_ros.ros.topics import CAMERAS, image_topic

    seen: list[tuple[str, int]] = []
    waiting: dict[int, int] = {}  # stamp -> answers not sent yet
    early: list[tuple[str, int]] = []
    stamps: list[int] = []
    lock = threading.Lock()
    with ros_context():
        node = rclpy.create_node("lockstep_echo")
        echo = node.create_publisher(CompressedImage, "/echo", reliable_qos())

        def on_image(cam: str, msg: CompressedImage) -> None:
            stamp = stamp_ns(msg.header)
            with lock:
                if stamp not in stamps:
                    stamps.append(stamp)
                if any(s < stamp for s in waiting):
                    early.append((cam, stamp))
                seen.append((cam, stamp))
                if cam == "left" and len(stamps) == skip_step:
                    return
                waiting[stamp] = waiting.get(stamp, 0) + 1
            answer = CompressedImage(header=msg.header)
            answer.header.stamp.nanosec = (answer.header.stamp.nanosec + restamp_ns) % 1_000_000_000

            def send() -> None:
                timer.cancel()
                with lock:
                    waiting[stamp] -= 1
                    if not waiting[stamp]:
                        del waiting[stamp]
                echo.publish(answer)

            timer = node.create_timer(0.02, send)

        for cam in CAMERAS:
            node.create_subscription(CompressedImage, image_topic(cam), lambda m, c=cam: on_image(c, m),
                                     reliable_qos(100))
        try:
            with spinning(node, 0.01):
                play = run_cli("play", bag, "--topics", *[image_topic(c) for c in CAMERAS],
                               "--wait-for-subscribers", "30", "--lockstep", "/echo", *play_args, "--quiet",
                               timeout=60)
        finally:
            node.destroy_node()
    return play, seen, early


def test_play_in_lockstep_waits_for_each_answer_and_gives_up_on_a_missing_one(pattern_bag: Path) -> None:
    """The replay never sends a newer image while one is unanswered; the missing answer costs one
    --lockstep-timeout and is counted."""
    play, seen, early = _play_against_an_echo(pattern_bag, "--lockstep-timeout", "1", skip_step=10)
    assert play.returncode == 0, play.stderr
    images = 3 * 60  # 2 s at 30 fps, three cameras
    assert len(seen) == images and not early, early
    assert f"{images - 1} answered, 1 unanswered" in play.stderr, play.stderr
    assert "1 message(s) unanswered on /echo after 1.0 s; going on" in play.stderr
    waited = float(play.stderr.split("unanswered, ")[1].split(" s waiting")[0])
    wall = float(play.stderr.split(" topics in ")[1].split(" s ")[0])
    # the bag's pace stays the fastest (59 steps of 1/30 s), plus the one timeout
    assert waited >= 1.0 and wall >= 59 / 30 + 1.0 - 1 / 30, (waited, wall)


def test_play_in_lockstep_waits_for_a_dropped_frame_about_as_long_as_the_graph_takes(pattern_bag: Path) -> None:
    """With the default --lockstep-timeout (10 s): once the graph has answered 10 images, a frame it
    never answers costs ten times its recent answer time (at least 1 s), not the whole timeout."""
    play, seen, early = _play_against_an_echo(pattern_bag, skip_step=30)
    assert play.returncode == 0, play.stderr
    assert len(seen) == 3 * 60 and not early and "179 answered, 1 unanswered" in play.stderr, play.stderr
    (line,) = [x for x in play.stderr.splitlines() if "unanswered on /echo after" in x]
    assert "(10 x the graph's recent answer time; --lockstep-timeout 10 s at most)" in line, line
    assert 1.0 <= float(line.split(" after ")[1].split(" s ")[0]) < 10.0, line


def test_the_lockstep_wait_follows_the_graphs_pace() -> None:
    from surround_reid_ros.ros.bags.player import ADAPT_AFTER, answer_wait_s

    assert answer_wait_s([0.05] * (ADAPT_AFTER - 1), 10.0) == 10.0  # too few answers to judge by
    assert answer_wait_s([0.05] * ADAPT_AFTER, 10.0) == 1.0  # a fast graph: the 1 s floor
    assert answer_wait_s([0.3] * 40, 10.0) == pytest.approx(3.0)  # ten times its pace
    assert answer_wait_s([3.0] + [0.3] * 40, 10.0) == pytest.approx(3.0)  # one slow (warm-up) answer does not set it
    assert answer_wait_s([2.0] * 40, 10.0) == 10.0  # never past --lockstep-timeout
    assert answer_wait_s([0.01] * 40, 0.5) == 0.5  # nor a floor above it


def test_play_in_lockstep_says_when_the_answers_carry_other_stamps(pattern_bag: Path) -> None:
    """Answers stamped otherwise than their source (here 1 ns later) never count: each step waits
    out the timeout, and the warning names the likely cause."""
    play, seen, _ = _play_against_an_echo(pattern_bag, "--start", "1.8", "--lockstep-timeout", "0.2",
                                          restamp_ns=1)
    assert play.returncode == 0, play.stderr
    assert seen and f"0 answered, {len(seen)} unanswered" in play.stderr, play.stderr
    assert "carried a stamp that no waiting message had: does /echo keep its source's header stamp?" in play.stderr


def test_play_lockstep_refuses_what_it_cannot_pace(pattern_bag: Path) -> None:
    from surround_reid_ros.ros.topics import image_topic

    play = run_cli("play", pattern_bag, "--lockstep", image_topic("front"), "--quiet")
    assert play.returncode == 2 and "is one of the topics replayed" in play.stderr, play.stderr
    play = run_cli("play", pattern_bag, "--lockstep-on", image_topic("front"), "--quiet")
    assert play.returncode == 2 and "--lockstep-on needs --lockstep" in play.stderr, play.stderr
    play = run_cli("play", pattern_bag, "--lockstep", "/nobody", "--lockstep-timeout", "1", "--quiet")
    assert play.returncode == 2 and "nobody publishes it after 1 s" in play.stderr, play.stderr


def test_a_recorder_killed_outright_leaves_a_bag_repair_recovers(pattern_bag: Path, tmp_path: Path,
                                                                 background) -> None:
    """SIGKILL gives the recorder no chance to close its bag (no summary, no metadata.yaml); what it
    had received is on disk in whole chunks every second, and `repair` turns it into a bag."""
    source = by_topic(pattern_bag)
    out = tmp_path / "killed"
    rec = background("record", "record", out, "--topics", *source, "--quiet")
    rec.wait_for("record: writing")
    play = run_cli("play", pattern_bag, "--wait-for-subscribers", "30", "--quiet")
    assert play.returncode == 0, play.stderr
    time.sleep(2.0)  # the recorder's next flush (every second)
    assert rec.stop(signal.SIGKILL) == -signal.SIGKILL
    assert not (out / "metadata.yaml").exists()
    opened = run_cli("info", out)
    assert opened.returncode == 2 and "surround-reid repair" in opened.stderr, opened.stderr
    fixed = tmp_path / "fixed"
    repaired = run_cli("repair", out, "--out", fixed)
    assert repaired.returncode == 0, repaired.stderr
    assert "never closed" in repaired.stderr and f"wrote {fixed}" in repaired.stderr, repaired.stderr
    recorded = by_topic(fixed)
    assert recorded.keys() == source.keys()
    for topic, messages in source.items():  # every message the recorder had received, in order
        source_data = [d for _, d in messages]
        assert unpadded([d for _, d in recorded[topic]], source_data) == source_data, topic


def test_repair_keeps_the_whole_messages_of_a_cut_bag(pattern_bag: Path, tmp_path: Path) -> None:
    from surround_reid_ros.core.errors import BagError
    from surround_reid_ros.ros.bags.bag import BagWriter
    from surround_reid_ros.ros.bags.repair import repair_bag

    # a bag written in chunks (as the recorder does), then cut in the middle of its data
    whole = tmp_path / "whole"
    reader = open_reader(pattern_bag)
    raws = list(iter_raw(reader))
    reader.close()
    with BagWriter(whole) as bag:
        for raw in raws:
            bag.add_topic(raw.topic, raw.msgtype)
            bag.write_raw(raw.topic, raw.timestamp_ns, raw.data)
            if len(bag.counts) and sum(bag.counts.values()) % 20 == 0:
                bag.flush()
    (mcap,) = whole.glob("*.mcap")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    report = repair_bag(cut, tmp_path / "fixed")
    assert 20 <= report.messages < len(raws) and report.messages % 20 == 0  # whole chunks, nothing made up
    reader = open_reader(tmp_path / "fixed")
    got = [(r.topic, r.timestamp_ns, r.data) for r in iter_raw(reader)]
    reader.close()
    assert sorted(got) == sorted((r.topic, r.timestamp_ns, r.data) for r in raws[: report.messages])
    # a complete bag comes through whole; garbage is a one-line error, and nothing is left behind
    assert repair_bag(whole, tmp_path / "again").messages == len(raws)
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x00" * 1000)
    with pytest.raises(BagError, match="nothing to recover"):
        repair_bag(junk, tmp_path / "none")
    assert not (tmp_path / "none").exists()


def test_another_packages_type_is_repaired_whole_and_left_out_of_play(pattern_bag: Path, tmp_path: Path) -> None:
    """A bag with a topic of a type this machine has no package for (a lab's own message): repair
    keeps it byte for byte from the definition in the file's schema (before, it was left out), and
    play plays the other topics and says which it leaves out, as ros2 bag play does (before, the
    whole play was refused); named with --topics, it is a one-line error."""
    import struct

    from surround_reid_ros.ros.bags.bag import BagWriter
    from surround_reid_ros.ros.bags.repair import repair_bag

    reader = open_reader(pattern_bag)
    raws = [r for r in iter_raw(reader) if r.topic.startswith("/cameras/front/")][:40]
    reader.close()
    tag = "lab_msgs/msg/Tag"
    whole = tmp_path / "whole"
    with BagWriter(whole) as bag:
        bag.add_topic("/lab/tag", tag, msgdef="int32 id\nstring label\nlab_msgs/Corner[] corners\n"
                      "================================================================================\n"
                      "MSG: lab_msgs/Corner\nfloat32 u\nfloat32 v\n")
        for k, raw in enumerate(raws):
            bag.add_topic(raw.topic, raw.msgtype)
            bag.write_raw(raw.topic, raw.timestamp_ns, raw.data)
            bag.write_raw("/lab/tag", raw.timestamp_ns, bytes([0, 1, 0, 0]) + struct.pack("<iI", k, 3) + b"ab\x00"
                          + b"\x00" + struct.pack("<I", 0))
            if k % 10 == 9:
                bag.flush()
    (mcap,) = whole.glob("*.mcap")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(mcap.read_bytes()[: int(mcap.stat().st_size * 0.7)])
    report = repair_bag(cut, tmp_path / "fixed")
    assert not report.skipped and report.counts.get("/lab/tag", 0) >= 10, report.line()
    reader = open_reader(tmp_path / "fixed")
    got = {(r.topic, r.timestamp_ns, r.data) for r in iter_raw(reader, ["/lab/tag"])}
    reader.close()
    reader = open_reader(whole)
    sent = {(r.topic, r.timestamp_ns, r.data) for r in iter_raw(reader, ["/lab/tag"])}
    reader.close()
    assert got and got <= sent  # whole messages, as written
    played = run_cli("play", tmp_path / "fixed", "--quiet", "--rate", "10")
    assert played.returncode == 0, played.stderr
    assert "play: not playing /lab/tag (lab_msgs/msg/Tag): the message type is not installed" in played.stderr
    named = run_cli("play", tmp_path / "fixed", "--topics", "/lab/tag")
    assert named.returncode == 2 and "cannot play /lab/tag: message type lab_msgs/msg/Tag is not installed" in (
        named.stderr), named.stderr


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
def test_repair_of_a_bag_cut_anywhere_keeps_what_is_whole_or_says_why_not(tmp_path: Path, compression: str) -> None:
    """A bag as another writer makes it (the mcap library, chunks compressed as rosbag2 can
    compress them), cut at every 53rd byte: each cut gives the messages of its whole chunks, in
    order, or a one-line BagError when none is whole; never a traceback (a cut inside a message
    index raised struct.error through repair)."""
    import struct

    from mcap.writer import CompressionType, Writer

    from surround_reid_ros.core.errors import BagError
    from surround_reid_ros.ros.bags.repair import repair_bag

    whole = tmp_path / "whole.mcap"
    with whole.open("wb") as f:
        writer = Writer(f, compression=CompressionType[compression.upper()], chunk_size=600)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema("std_msgs/msg/Int32", "ros2msg", b"int32 data\n")
        channel = writer.register_channel("/n", "cdr", schema)
        for k in range(120):
            writer.add_message(channel, log_time=S0 + k * 10**6, publish_time=S0 + k * 10**6,
                               data=bytes([0, 1, 0, 0]) + struct.pack("<i", k))
        writer.finish()
    data = whole.read_bytes()
    counts = []
    for k, size in enumerate(range(0, len(data), 53)):
        cut = tmp_path / f"cut{k}.mcap"
        cut.write_bytes(data[:size])
        try:
            report = repair_bag(cut, tmp_path / f"fixed{k}")
        except BagError as exc:
            assert "\n" not in str(exc) and "nothing to recover" in str(exc), exc
            counts.append(0)
            continue
        reader = open_reader(tmp_path / f"fixed{k}")
        values = [struct.unpack("<i", bytes(r.data)[4:8])[0] for r in iter_raw(reader)]
        reader.close()
        assert values == list(range(len(values))) and report.messages == len(values)  # a prefix, nothing made up
        counts.append(len(values))
    assert counts == sorted(counts) and counts[-1] >= 100, counts  # more of the file, more messages
    assert repair_bag(whole, tmp_path / "all").messages == 120


def test_bags_of_other_tools_and_schemas_that_do_not_parse_are_said_so(tmp_path: Path) -> None:
    """A whole MCAP file with a jsonschema channel, or one of an encoding no one names, is not a
    damaged rosbag2 bag (before: "truncated or corrupt? repair it"); repair leaves out, each with its
    reason, a topic whose ros2msg schema is empty or needs a type it does not define, and keeps the rest."""
    import struct

    from mcap.writer import Writer

    from surround_reid_ros.ros.bags.repair import repair_bag

    def bag(path: Path, schemas: list[tuple[str, str, bytes]]) -> Path:
        with path.open("wb") as f:
            writer = Writer(f)
            writer.start(profile="ros2", library="test")
            for k, (name, encoding, text) in enumerate(schemas):
                channel = writer.register_channel(f"/t{k}", "cdr", writer.register_schema(name, encoding, text))
                for n in range(3):
                    writer.add_message(channel, log_time=S0 + n, publish_time=S0 + n,
                                       data=bytes([0, 1, 0, 0]) + struct.pack("<i", n))
            writer.finish()
        return path

    for encoding in ("jsonschema", "xyz"):  # an encoding MCAP names, and one nobody does
        other = bag(tmp_path / f"{encoding}.mcap", [("foo/Bar", encoding, b"{}")])
        result = run_cli("info", other)
        assert result.returncode == 2 and f"a channel's schema is '{encoding}'" in result.stderr, result.stderr
        assert "corrupt" not in result.stderr
    mixed = bag(tmp_path / "mixed.mcap", [("std_msgs/msg/Int32", "ros2msg", b"int32 data\n"),
                                          ("lab_msgs/msg/Empty", "ros2msg", b""),
                                          ("lab_msgs/msg/Pair", "ros2msg", b"lab_msgs/Other a\n")])
    report = repair_bag(mixed, tmp_path / "fixed")
    assert report.counts == {"/t0": 3}
    assert report.skipped == {
        "/t1": "cannot write /t1: the schema of lab_msgs/msg/Empty is empty",
        "/t2": "cannot write /t2: the definition of lab_msgs/msg/Pair needs lab_msgs/msg/Other, which its schema "
               "does not define"}, report.skipped


def test_topics_no_publisher_can_have_are_left_out_of_play_and_repair(tmp_path: Path) -> None:
    """Another tool's bag with a channel named '' or 'not a topic', and one topic of two types:
    play went down with rclpy's exceptions, and repair kept them (the two types merged under one)."""
    import struct

    from mcap.writer import Writer

    from surround_reid_ros.ros.bags.repair import repair_bag

    path = tmp_path / "odd.mcap"
    with path.open("wb") as f:
        writer = Writer(f)
        writer.start(profile="ros2", library="test")
        int32 = writer.register_schema("std_msgs/msg/Int32", "ros2msg", b"int32 data\n")
        text = writer.register_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
        channels = [writer.register_channel(t, "cdr", schema) for t, schema in
                    (("/fine", int32), ("", int32), ("not a topic", int32), ("/two", int32), ("/two", text))]
        for n in range(3):
            for k, channel in enumerate(channels):
                data = bytes([0, 1, 0, 0]) + (struct.pack("<I", 2) + b"a\x00" if k == 4 else struct.pack("<i", n))
                writer.add_message(channel, log_time=S0 + n * 10**6, publish_time=S0, data=data)
        writer.finish()
    played = run_cli("play", path, "--quiet", "--rate", "10")
    assert played.returncode == 0, played.stderr
    assert ("play: not playing '': not a valid ROS topic name; '/two': messages of 2 types under one topic "
            "(std_msgs/msg/Int32, std_msgs/msg/String); 'not a topic': not a valid ROS topic name") in played.stderr
    report = repair_bag(path, tmp_path / "fixed")
    assert set(report.counts) == {"/fine", "/two"} and report.counts["/two"] == 3
    assert report.skipped == {"": "not a valid ROS topic name", "not a topic": "not a valid ROS topic name",
                              "/two (std_msgs/msg/String)": "a second type on a topic kept as std_msgs/msg/Int32"}


def test_play_says_when_the_bags_timing_makes_it_wait(tmp_path: Path, background) -> None:
    """A bag whose next message is far off (a stamp of 0 beside a real one, a paused recording) made
    play publish nothing for as long, centuries here, without a word: it now says what it waits for
    and how to skip it, and Ctrl-C still stops it at once."""
    import struct

    from mcap.writer import Writer

    path = tmp_path / "gap.mcap"
    with path.open("wb") as f:
        writer = Writer(f)
        writer.start(profile="ros2", library="test")
        channel = writer.register_channel("/n", "cdr", writer.register_schema("std_msgs/msg/Int32", "ros2msg",
                                                                              b"int32 data\n"))
        for n, t in enumerate((0, 2**62)):
            writer.add_message(channel, log_time=t, publish_time=t, data=bytes([0, 1, 0, 0]) + struct.pack("<i", n))
        writer.finish()
    play = background("play", "play", path, "--quiet")
    play.wait_for("play: the bag's next message is at")
    line = next(x for x in play.output().splitlines() if "next message" in x)
    assert line == ("play: the bag's next message is at 4611686018.43 s: waiting 146 years, as its timing says "
                    "(--start 4611686018 skips to it; Ctrl-C stops)"), line
    assert play.stop(timeout=10) == 0, play.output()
    skipped = run_cli("play", path, "--quiet", "--start", "4611686018")
    assert skipped.returncode == 0 and "next message" not in skipped.stderr, skipped.stderr


def test_messages_not_in_cdr_are_left_out_of_play_and_repair(tmp_path: Path) -> None:
    """A channel of JSON messages under a ros2msg schema: play published the JSON text as CDR (a
    subscriber read garbage) and repair relabelled it as CDR; both now leave it out with the reason."""
    import struct

    from mcap.writer import Writer

    from surround_reid_ros.ros.bags.repair import repair_bag

    path = tmp_path / "json.mcap"
    with path.open("wb") as f:
        writer = Writer(f)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema("std_msgs/msg/Int32", "ros2msg", b"int32 data\n")
        text, cdr = writer.register_channel("/j", "json", schema), writer.register_channel("/c", "cdr", schema)
        for n in range(3):
            writer.add_message(text, log_time=S0 + n, publish_time=S0, data=b'{"data": %d}' % n)
            writer.add_message(cdr, log_time=S0 + n, publish_time=S0, data=bytes([0, 1, 0, 0]) + struct.pack("<i", n))
        writer.finish()
    played = run_cli("play", path, "--quiet")
    assert played.returncode == 0, played.stderr
    assert "play: not playing '/j': messages in 'json' encoding, not CDR" in played.stderr, played.stderr
    asked = run_cli("play", path, "--quiet", "--topics", "/j")
    assert asked.returncode == 2 and "messages in 'json' encoding, not CDR" in asked.stderr, asked.stderr
    report = repair_bag(path, tmp_path / "fixed")
    assert report.counts == {"/c": 3} and report.skipped == {"/j": "messages in 'json' encoding, not CDR"}


def test_a_topic_recorded_transient_local_is_played_so(tmp_path: Path, background) -> None:
    """/tf_static is published once, transient local: played back volatile (as every topic was), a
    subscriber that joins after its one message never gets the rig's camera poses. play now keeps
    the durability the bag recorded, as rosbag2 does, and record writes it down."""
    from rclpy.serialization import serialize_message
    from rclpy.time import Time

    from surround_reid_ros.core.geometry.rig import load_rig
    from surround_reid_ros.ros.bags.bag import BagWriter
    from surround_reid_ros.ros.qos import from_bag_qos, to_bag_qos
    from surround_reid_ros.ros.tf import rig_transforms, tf_static_qos

    source = tmp_path / "tf"
    with BagWriter(source) as bag:
        bag.add_topic("/tf_static", "tf2_msgs/msg/TFMessage", [to_bag_qos(tf_static_qos())])
        bag.add_topic("/n", "std_msgs/msg/Int32")
        cdr = serialize_message(rig_transforms(load_rig((1280, 720)), Time(seconds=1).to_msg()))
        bag.write_raw("/tf_static", S0, cdr)
        for n in range(100):  # 10 s of something else: the recorder comes long after /tf_static's message, and
            # finds the player still there on a slow machine
            bag.write_raw("/n", S0 + n * 100_000_000, bytes([0, 1, 0, 0]) + n.to_bytes(4, "little"))
    play = background("play", "play", source, "--quiet")
    time.sleep(1.0)
    out = tmp_path / "recorded"
    rec = background("record", "record", out, "--topics", "/tf_static", "--quiet")
    rec.wait_for("recording /tf_static", timeout=20)
    assert play.popen.wait(timeout=60) == 0, play.output()
    time.sleep(0.5)
    assert rec.stop() == 0, rec.output()
    recorded = by_topic(out)
    assert [d[: len(cdr)] for _, d in recorded["/tf_static"]] == [cdr]
    reader = open_reader(out)
    try:
        (conn,) = [c for c in reader.connections if c.topic == "/tf_static"]
        assert from_bag_qos(conn.ext.offered_qos_profiles[0]).durability == tf_static_qos().durability
    finally:
        reader.close()


def test_waiting_for_subscribers_that_never_come_says_how_to_play_fewer_topics(pattern_bag: Path) -> None:
    """The soak audit: `play --wait-for-subscribers 30` of a whole bag always waited the 30 s, for
    the ground truth that no node reads; the warning now says how to leave such topics out."""
    play = run_cli("play", pattern_bag, "--wait-for-subscribers", "0.5", "--quiet", "--rate", "10")
    assert play.returncode == 0, play.stderr
    assert "too few subscribers after 0.5 s on: [" in play.stderr, play.stderr
    assert "no node reads them? --topics names the topics to play" in play.stderr, play.stderr
