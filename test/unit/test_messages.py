"""The generated messages round-trip through rclpy, rosbags and an independent MCAP reader."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from mcap_ros2.reader import read_ros2_messages
from rclpy.serialization import deserialize_message, serialize_message

from surround_reid_ros.core.paths import msg_dirs
from surround_reid_ros.ros.bags import typestore as ts
from surround_reid_ros.ros.bags.bag import BagWriter, iter_raw, open_reader
from surround_reid_ros.ros.qos import message_class

MSG_NAMES = sorted(p.stem for p in msg_dirs()[-1].glob("*.msg"))


def make_global_tracks():
    from surround_reid_msgs.msg import GlobalTrack, GlobalTrackArray

    msg = GlobalTrackArray(camera="left", ground_frame_id="base_link")
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_700_000_123, 456_789
    msg.header.frame_id = "left_camera_optical_frame"
    for i in range(3):
        t = GlobalTrack(global_id=10 + i, camera="left", local_id=i, rule=GlobalTrack.RULE_LEFT_FRONT)
        t.box.x_min, t.box.y_min, t.box.x_max, t.box.y_max = 1.5 * i, 2.0, 100.25 + i, 200.5
        t.ground_position.x, t.ground_position.y = 4.0 + i, -1.25
        t.s1, t.s2, t.s = 0.5, 0.25, 0.375
        t.reid_confidence = 0.875
        msg.tracks.append(t)
    return msg


def make_tracklets():
    from surround_reid_msgs.msg import Tracklet, TrackletArray, WheelKeypoint

    msg = TrackletArray(camera="front")
    msg.header.stamp.sec = 42
    tr = Tracklet(local_id=7, state=Tracklet.STATE_OCCLUDED, frames_occluded=3, age=12, is_new=False,
                  template_updated=True, tracking_confidence=0.75, iou_r=0.5, reid_confidence=0.375,
                  occlusion_coefficient=0.625)
    tr.front_wheel = WheelKeypoint(u=10.5, v=20.25, confidence=0.5, visibility=WheelKeypoint.VISIBILITY_OCCLUDED)
    msg.tracklets.append(tr)
    return msg


@pytest.mark.parametrize("name", MSG_NAMES)
def test_every_message_imports_and_round_trips_in_rclpy(name: str) -> None:
    cls = message_class(f"surround_reid_msgs/msg/{name}")
    msg = cls()
    assert deserialize_message(serialize_message(msg), cls) == msg
    assert ts.knows(f"surround_reid_msgs/msg/{name}")


def test_array_messages_carry_a_header() -> None:
    for name in MSG_NAMES:
        if name.endswith("Array"):
            assert "header" in message_class(f"surround_reid_msgs/msg/{name}").get_fields_and_field_types()


@pytest.mark.parametrize("make", [make_global_tracks, make_tracklets])
def test_rclpy_and_rosbags_agree_on_the_wire(make) -> None:
    """rosbags reads what rclpy writes and vice versa (CDR padding bytes are unspecified)."""
    msg = make()
    msgtype = f"surround_reid_msgs/msg/{type(msg).__name__}"
    wire = serialize_message(msg)
    decoded = ts.deserialize(wire, msgtype)
    again = ts.serialize(decoded, msgtype)
    assert len(again) == len(wire)
    assert deserialize_message(again, type(msg)) == msg
    assert deserialize_message(wire, type(msg)) == msg


def test_bag_round_trip_through_mcap_ros2_support(tmp_path: Path) -> None:
    msg = make_global_tracks()
    bag = tmp_path / "bag"
    with BagWriter(bag) as writer:
        writer.add_topic("/surround_reid/global_ids", "surround_reid_msgs/msg/GlobalTrackArray")
        for k in range(5):
            msg.header.stamp.nanosec = k
            writer.write_raw("/surround_reid/global_ids", 1000 + k, serialize_message(msg))
    # rosbags reads it back
    reader = open_reader(bag)
    raws = list(iter_raw(reader))
    reader.close()
    assert [r.timestamp_ns for r in raws] == [1000 + k for k in range(5)]
    # an independent reader decodes it from the schema inside the file
    (mcap_file,) = bag.glob("*.mcap")
    decoded = list(read_ros2_messages(str(mcap_file)))
    assert len(decoded) == 5
    first = decoded[0].ros_msg
    assert decoded[0].channel.topic == "/surround_reid/global_ids"
    assert decoded[0].schema.name == "surround_reid_msgs/msg/GlobalTrackArray"
    assert first.camera == "left" and first.header.frame_id == "left_camera_optical_frame"
    assert [t.global_id for t in first.tracks] == [10, 11, 12]
    assert math.isclose(first.tracks[2].box.x_max, 102.25)
    assert first.tracks[0].rule == 4
    assert [d.ros_msg.header.stamp.nanosec for d in decoded] == list(range(5))
