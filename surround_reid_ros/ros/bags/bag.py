"""rosbag2 MCAP bags: open with clear errors, iterate raw CDR, write with the project's types.

Offline code (simulator, scorer) and the DDS player/recorder share these
functions; nothing here imports rclpy.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.errors import ReaderError, WriterError

from surround_reid_ros.core.errors import BagError, first_line
from surround_reid_ros.ros.bags import typestore as ts

BAG_VERSION = 9  # rosbag2 metadata version written by Jazzy
REPAIR_HINT = "`surround-reid repair BAG` recovers its whole messages"


@dataclass(frozen=True)
class RawMessage:
    topic: str
    msgtype: str
    timestamp_ns: int  # log (receive) time
    data: bytes
    connection: Connection


def _explain(path: Path, exc: BaseException) -> str:
    return f"cannot read bag {path}: {first_line(exc)}"


OTHER_SCHEMA_ENCODINGS = ("jsonschema", "protobuf", "flatbuffer", "ros1msg", "omgidl")  # MCAP's, not ROS 2's
ROS2_SCHEMA_ENCODINGS = ("ros2msg", "ros2idl")


def schema_encodings(path: Path) -> set[str]:
    """The schema encodings an MCAP file (or a bag directory's files) declares, read record by record
    as far as the records are whole: what tells another tool's bag from a damaged one."""
    from mcap.records import Schema
    from mcap.stream_reader import StreamReader

    found: set[str] = set()
    for file in sorted(path.glob("*.mcap")) if path.is_dir() else [path]:
        try:
            with file.open("rb") as f:
                for record in StreamReader(f, skip_magic=False, emit_chunks=False).records:
                    if isinstance(record, Schema) and record.encoding:
                        found.add(record.encoding)
        except Exception:  # a damaged file: what was read so far is the answer
            pass
    return found


def open_reader(path: str | Path) -> Reader:
    """An open rosbags Reader on a rosbag2 directory or a bare .mcap file.

    Raises BagError (one line, no traceback) for a missing path, a folder that
    is not a bag, a truncated or corrupt file.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f"bag {path} does not exist")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        mcaps = sorted(path.glob("*.mcap"))
        if len(mcaps) == 1:
            path = mcaps[0]
        else:
            raise BagError(f"{path} is not a rosbag2 bag (no metadata.yaml)")
    try:
        reader = Reader(path)
        reader.open()
    except FileNotFoundError as exc:
        raise BagError(_explain(path, exc)) from None
    except ReaderError as exc:
        never_closed = f" (a recording never closed? {REPAIR_HINT})" if "magic" in str(exc).lower() else ""
        raise BagError(_explain(path, exc) + never_closed) from None
    except KeyError as exc:
        encoding = str(exc.args[0]) if exc.args else ""
        # rosbags knows ROS 2's schemas only: a whole file, of another kind (a named one, or one found in it)
        if encoding in OTHER_SCHEMA_ENCODINGS or (encoding not in ROS2_SCHEMA_ENCODINGS
                                                  and encoding in schema_encodings(path)):
            raise BagError(f"cannot read bag {path}: a channel's schema is {encoding!r}, which a rosbag2 "
                           "reader does not read (ros2msg and ros2idl only): a bag of another tool, not a damaged "
                           "one") from None
        raise BagError(_explain(path, exc) + f" (truncated or corrupt? {REPAIR_HINT})") from None
    except Exception as exc:  # the MCAP/YAML parsers raise many kinds on damaged files
        raise BagError(_explain(path, exc) + f" (truncated or corrupt? {REPAIR_HINT})") from None
    return reader


def iter_raw(
    reader: Reader,
    topics: Iterable[str] | None = None,
    start_ns: int | None = None,
) -> Iterator[RawMessage]:
    """Messages in log-time order, optionally restricted to topics and a start time."""
    wanted = set(topics) if topics is not None else None
    connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
    if not connections:
        return
    try:
        for conn, stamp, data in reader.messages(connections=connections, start=start_ns):
            yield RawMessage(conn.topic, conn.msgtype, stamp, bytes(data), conn)
    except BagError:
        raise
    except Exception as exc:
        raise BagError(f"bag {reader.path} is damaged part-way: {exc}") from None


def check_topics(reader: Reader, topics: Sequence[str]) -> None:
    """Raise BagError naming every requested topic the bag does not have."""
    missing = [t for t in topics if t not in reader.topics]
    if missing:
        have = ", ".join(sorted(reader.topics)) or "none"
        raise BagError(f"bag {reader.path} has no topic {', '.join(missing)} (it has: {have})")


class BagWriter:
    """Writes a rosbag2 MCAP directory with the project's typestore (schemas included).

    Use as a context manager; ``close()`` writes the MCAP summary and metadata.yaml,
    so a bag is only complete after it.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
            self._writer.open()
        except WriterError as exc:
            raise BagError(f"cannot write bag {self.path}: {exc}") from None
        self._connections: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}
        self._synced_folder = False

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Qos] = (), msgdef: str | None = None) -> None:
        """A topic of a type the typestore knows, or of another package's type with its definition
        ``msgdef`` (ros2msg, as a bag's schema carries it): its messages are kept as they are."""
        if topic in self._connections:
            return
        if ts.knows(msgtype):
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=ts.typestore(), offered_qos_profiles=list(qos)
            )
        elif msgdef is not None:
            try:
                rihs01 = ts.foreign_type_hash(msgtype, msgdef)
            except ValueError as exc:
                raise BagError(f"cannot write {topic}: {exc}") from None
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, msgdef=msgdef, rihs01=rihs01, offered_qos_profiles=list(qos)
            )
        else:
            raise BagError(f"cannot record {topic}: message type {msgtype} is unknown to the typestore")
        self.counts[topic] = 0

    def has_topic(self, topic: str) -> bool:
        return topic in self._connections

    def topic_type(self, topic: str) -> str:
        return self._connections[topic].msgtype

    def write_raw(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        self._writer.write(self._connections[topic], timestamp_ns, data)
        self.counts[topic] += 1

    def write(self, topic: str, timestamp_ns: int, msg: Any) -> None:
        """Serialize a rosbags message object of the topic's type and write it."""
        conn = self._connections[topic]
        self.write_raw(topic, timestamp_ns, ts.serialize(msg, conn.msgtype))

    def flush(self, sync: bool = True) -> None:
        """Put what was written so far on disk as complete MCAP chunks, so that a writer that dies
        before ``close`` (SIGKILL, a crash) leaves a file ``repair_bag`` recovers up to here; the
        summary and metadata.yaml still come with ``close``. rosbags' MCAP storage keeps up to 1 MiB
        in memory otherwise. ``sync``: also fsync the file (and, the first time, its folder), so
        that a power cut, which loses what the OS has not written yet, loses no more."""
        storage = getattr(self._writer, "storage", None)
        pending = getattr(storage, "chunk", None)
        if pending is None or not pending.msgs:  # nothing waiting (or a storage without chunks)
            return
        storage.close_chunk()
        storage.bio.flush()
        if sync:
            try:
                os.fsync(storage.bio.fileno())
                if not self._synced_folder:  # the new file's entry in its folder
                    folder = os.open(self.path, os.O_RDONLY)
                    try:
                        os.fsync(folder)
                    finally:
                        os.close(folder)
                    self._synced_folder = True
            except (OSError, AttributeError, ValueError):  # a file system or stream that cannot sync: flushed is all
                pass

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None  # type: ignore[assignment]

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class TopicSummary:
    topic: str
    msgtype: str
    count: int


@dataclass(frozen=True)
class BagSummary:
    path: Path
    duration_s: float
    start_ns: int
    end_ns: int
    message_count: int
    topics: tuple[TopicSummary, ...]

    def format(self) -> str:
        lines = [
            f"bag:       {self.path}",
            f"duration:  {self.duration_s:.3f} s",
            f"messages:  {self.message_count}",
            "topics:",
        ]
        width = max((len(t.topic) for t in self.topics), default=0)
        lines += [f"  {t.topic:<{width}}  {t.count:>7}  {t.msgtype}" for t in self.topics]
        return "\n".join(lines)


def summarize(path: str | Path) -> BagSummary:
    reader = open_reader(path)
    try:
        topics = tuple(
            TopicSummary(name, info.msgtype or "?", info.msgcount) for name, info in sorted(reader.topics.items())
        )
        count = reader.message_count
        return BagSummary(
            Path(path), reader.duration / 1e9 if count else 0.0, reader.start_time, reader.end_time, count, topics
        )
    finally:
        reader.close()
