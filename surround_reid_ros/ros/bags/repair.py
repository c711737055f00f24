"""Recover the messages of a bag whose writer never closed it (a recorder killed, a power cut,
a disk that filled): the MCAP file has no summary, its last chunk may be cut, and metadata.yaml
may be missing, so no indexed reader opens it. The records are read in file order, as far as
they are whole, into a new, complete bag with the same topics, types and offered QoS.

The recorder puts a complete chunk on disk every second (``BagWriter.flush``), so a killed
recording loses at most its last second.
"""

from __future__ import annotations

import shutil
import struct
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.rosbag2.metadata import parse_qos

from surround_reid_ros.core.errors import BagError, first_line
from surround_reid_ros.ros.bags import typestore as ts
from surround_reid_ros.ros.bags.bag import BagWriter
from surround_reid_ros.ros.topics import is_topic_name


@dataclass
class Repaired:
    out: Path
    files: list[Path]
    messages: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None
    stopped: str = ""  # why reading stopped before the end of a file ("" when every file read to its end)
    skipped: dict[str, str] = field(default_factory=dict)  # topic -> why it was left out

    def line(self) -> str:
        span = ((self.end_ns - self.start_ns) / 1e9) if self.start_ns is not None and self.end_ns is not None else 0.0
        where = f"read as far as it is whole: {self.stopped}" if self.stopped else "read to the end"
        text = (f"{', '.join(str(f) for f in self.files)}: {where}; wrote {self.out}: {self.messages} messages "
                f"on {len(self.counts)} topics, {span:.2f} s")
        if self.skipped:
            text += "; left out " + ", ".join(f"{t or repr(t)} ({why})" for t, why in sorted(self.skipped.items()))
        return text


def _mcap_files(src: Path) -> list[Path]:
    if not src.exists():
        raise BagError(f"bag {src} does not exist")
    if src.is_file():
        return [src]
    files = sorted(src.glob("*.mcap"))
    if not files:
        raise BagError(f"{src} holds no .mcap file to repair")
    return files


def repair_bag(src: str | Path, out: str | Path) -> Repaired:
    """Every whole message of the MCAP file(s) at ``src`` (a bag directory or a file), into the new
    bag ``out``. Raises BagError when nothing at all can be read."""
    src, out = Path(src), Path(out)
    files = _mcap_files(src)
    if out.exists():
        raise BagError(f"{out} exists already; name a new directory for the repaired bag")
    report = Repaired(out, files)
    writer = BagWriter(out)
    try:
        for path in files:
            schemas: dict[int, Schema] = {}
            topics: dict[int, str] = {}
            with path.open("rb") as stream:
                try:
                    for record in StreamReader(stream).records:
                        if isinstance(record, Schema):
                            schemas[record.id] = record
                        elif isinstance(record, Channel):
                            topics[record.id] = _add_channel(writer, report, record, schemas)
                        elif isinstance(record, Message):
                            topic = topics.get(record.channel_id, "")
                            if not topic:
                                continue
                            writer.write_raw(topic, record.log_time, bytes(record.data))
                            report.messages += 1
                            report.counts[topic] = report.counts.get(topic, 0) + 1
                            report.start_ns = min(record.log_time, report.start_ns or record.log_time)
                            report.end_ns = max(record.log_time, report.end_ns or record.log_time)
                except EndOfFile:
                    report.stopped = f"{path.name} ends inside a record, with no summary: it was never closed"
                except (McapError, EOFError, ValueError, OSError, KeyError, struct.error) as exc:
                    # the reader raises these on a garbled record, or on one cut short (struct.error:
                    # a record's fields read past the end); what came before is kept
                    if stream.tell() >= path.stat().st_size:
                        report.stopped = f"{path.name} ends inside a record, with no summary: it was never closed"
                    else:
                        report.stopped = f"{path.name}: a damaged record: {first_line(exc)}"
    finally:
        writer.close()
    if report.messages == 0:
        shutil.rmtree(out, ignore_errors=True)
        raise BagError(f"nothing to recover from {src}: no whole message"
                       + (f" ({report.stopped})" if report.stopped else ""))
    return report


def _add_channel(writer: BagWriter, report: Repaired, channel: Channel, schemas: dict[int, Schema]) -> str:
    """The channel's topic in the new bag ("" when it is left out): a type the typestore knows, or
    another package's with the definition its schema carries (kept byte for byte either way)."""
    schema = schemas.get(channel.schema_id)
    msgtype = schema.name if schema is not None else ""
    msgdef = None
    if not is_topic_name(channel.topic):
        report.skipped[channel.topic] = "not a valid ROS topic name"
        return ""
    if channel.message_encoding != "cdr":  # written as it is under rosbag2's CDR, it would not decode
        report.skipped[channel.topic] = f"messages in {channel.message_encoding!r} encoding, not CDR"
        return ""
    if writer.has_topic(channel.topic):  # a second channel of the topic: kept when it is the same type
        if writer.topic_type(channel.topic) == msgtype:
            return channel.topic
        report.skipped[f"{channel.topic} ({msgtype or '?'})"] = (f"a second type on a topic kept as "
                                                                 f"{writer.topic_type(channel.topic)}")
        return ""
    if not ts.knows(msgtype):
        if schema is None or schema.encoding != "ros2msg":
            encoding = (f"schema encoding {schema.encoding!r}" if schema is not None and schema.encoding
                        else "no schema")
            report.skipped[channel.topic] = f"type {msgtype or '?'} unknown to the typestore, and {encoding}"
            return ""
        msgdef = bytes(schema.data).decode("utf-8", "replace")
    try:
        qos = parse_qos(channel.metadata.get("offered_qos_profiles", "") or [])
    except Exception:  # a profile string that does not parse: the topic still plays with the contract's QoS
        qos = []
    try:
        writer.add_topic(channel.topic, msgtype, qos, msgdef)
    except BagError as exc:  # a schema that does not parse
        report.skipped[channel.topic] = first_line(exc)
        return ""
    return channel.topic
