"""A rosbags typestore that knows ROS 2 Jazzy's standard types and surround_reid_msgs.

The project's definitions are read from the installed interface package
(``share/surround_reid_msgs/msg``), so bags written offline carry exactly the
schema that rclpy uses on the wire.
"""

from __future__ import annotations

import re
from functools import lru_cache
from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from surround_reid_ros.core.paths import MSG_PACKAGE, msg_dirs


def project_type_texts() -> dict[str, str]:
    """Message name (pkg/msg/Name) -> .msg text, from the first folder that has them."""
    for folder in msg_dirs():
        texts = {f"{MSG_PACKAGE}/msg/{p.stem}": p.read_text() for p in sorted(folder.glob("*.msg"))}
        if texts:
            return texts
    raise FileNotFoundError(f"no {MSG_PACKAGE} .msg files found; run `make setup`")


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """The shared typestore (Jazzy + surround_reid_msgs)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for name, text in project_type_texts().items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def knows(msgtype: str) -> bool:
    return msgtype in typestore().fielddefs


def foreign_type_hash(msgtype: str, msgdef: str) -> str:
    """The RIHS01 type hash of a type this typestore does not know (another package's), from its
    definition as a bag's schema carries it (ros2msg: the type's .msg text, then its dependencies'
    after ``MSG: pkg/Name`` lines); what a bag writer needs to keep such a topic. Raises
    ValueError when the definition does not parse."""
    if not msgdef.strip():
        raise ValueError(f"the schema of {msgtype} is empty")
    try:
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(msgdef, msgtype))
        return store.hash_rihs01(msgtype)
    except KeyError as exc:  # a field of a type the definition does not include
        missing = exc.args[0] if exc.args else "?"
        raise ValueError(f"the definition of {msgtype} needs {missing}, which its schema does not define") from None
    except Exception as exc:  # rosbags' parser raises its own errors
        text = re.sub(r"[\x00-\x1f\x7f]", "?", " ".join(str(exc).encode("ascii", "replace").decode().split()))[:200]
        raise ValueError(f"the definition of {msgtype} does not parse: {text}") from None


def serialize(msg: Any, msgtype: str) -> bytes:
    """CDR bytes of a rosbags message object."""
    return bytes(typestore().serialize_cdr(msg, msgtype))


def deserialize(data: bytes | memoryview, msgtype: str) -> Any:
    return typestore().deserialize_cdr(data, msgtype)


def msg_class(msgtype: str) -> Any:
    """The rosbags dataclass of a message type, e.g. for building messages offline."""
    return typestore().types[msgtype]
