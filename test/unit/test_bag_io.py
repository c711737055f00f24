"""Bag reading and writing: summaries, reproducibility, and clear errors on bad bags."""

from __future__ import annotations

from pathlib import Path

import pytest

from surround_reid_ros.core.errors import BagError
from surround_reid_ros.ros.bags import typestore as ts
from surround_reid_ros.ros.bags.bag import check_topics, iter_raw, open_reader, summarize
from surround_reid_ros.ros.bags.pattern_bag import write_pattern_bag
from surround_reid_ros.ros.topics import CAMERAS, lookup


def test_pattern_bag_follows_the_topic_contract(pattern_bag: Path) -> None:
    summary = summarize(pattern_bag)
    assert summary.duration_s == pytest.approx(59 / 30, abs=1e-6)
    for topic in summary.topics:
        spec = lookup(topic.topic)
        assert spec is not None and spec.msgtype == topic.msgtype
    counts = {t.topic: t.count for t in summary.topics}
    for cam in CAMERAS:
        assert counts[f"/cameras/{cam}/image/compressed"] == 60
        assert counts[f"/cameras/{cam}/detections"] == 60


def test_pattern_bag_headers_and_boxes(pattern_bag: Path) -> None:
    reader = open_reader(pattern_bag)
    try:
        stamps: dict[str, list[int]] = {}
        for raw in iter_raw(reader, ["/cameras/left/detections", "/cameras/left/image/compressed"]):
            msg = ts.deserialize(raw.data, raw.msgtype)
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            assert stamp == raw.timestamp_ns  # log time = source image stamp
            assert msg.header.frame_id == "left_camera_optical_frame"
            stamps.setdefault(raw.topic, []).append(stamp)
            if raw.topic.endswith("detections"):
                for det in msg.detections:
                    assert 0 <= det.box.x_min <= det.box.x_max <= 320
                    for wheel in (det.front_wheel, det.rear_wheel):
                        if wheel.visibility == 3:  # VISIBLE
                            assert det.box.x_min <= wheel.u <= det.box.x_max
                            assert wheel.v == det.box.y_max
    finally:
        reader.close()
    assert stamps["/cameras/left/detections"] == stamps["/cameras/left/image/compressed"]


def test_same_seed_same_content(tmp_path: Path) -> None:
    def content(path: Path) -> list[tuple[str, int, bytes]]:
        write_pattern_bag(path, duration_s=0.3, size=(160, 120), seed=5)
        reader = open_reader(path)
        try:
            return [(r.topic, r.timestamp_ns, r.data) for r in iter_raw(reader)]
        finally:
            reader.close()

    assert content(tmp_path / "a") == content(tmp_path / "b")


def test_missing_bag() -> None:
    with pytest.raises(BagError, match="does not exist"):
        open_reader("/nonexistent/bag")


def test_folder_that_is_not_a_bag(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="not a rosbag2 bag"):
        open_reader(tmp_path)


def test_truncated_mcap(pattern_bag: Path, tmp_path: Path) -> None:
    (mcap,) = pattern_bag.glob("*.mcap")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    with pytest.raises(BagError, match=r"cut\.mcap"):
        reader = open_reader(cut)
        list(iter_raw(reader))


def test_garbage_file(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not an mcap file" * 100)
    with pytest.raises(BagError):
        open_reader(junk)


def test_unknown_topic(pattern_bag: Path) -> None:
    reader = open_reader(pattern_bag)
    try:
        with pytest.raises(BagError, match="no topic /nope"):
            check_topics(reader, ["/cameras/front/detections", "/nope"])
    finally:
        reader.close()
