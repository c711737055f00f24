"""On-disk caches of offline results (tracks, crop features, per-sequence scores).

An entry is named by a fingerprint of everything that made it: the bag's files, the weights'
digests, the parameters, the torch thread count and ``source_digest()``, a digest of the
library's Python sources (the front ends left out), so that a change to the code makes new
entries instead of reading results the old code made. A file is written beside its name and renamed into place,
so an interrupted run leaves no half entry; an unreadable one is made again.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import sys
from functools import cache
from pathlib import Path
from typing import Any

PACKAGE_ROOT = Path(__file__).resolve().parents[1]  # surround_reid_ros/
# The front ends: the command line, the ROS nodes, the graph runtime and the speed benchmarks.
# The library code that offline results come from never imports them (test_tracker_tuning
# checks), so editing them leaves the caches valid; every other file, a new one too, is part of
# ``source_digest``.
FRONT_ENDS = ("cli/", "__main__.py", "lab/demo.py", "ros/nodes/", "ros/runtime/",
              "lab/experiments/bench_graph.py", "lab/experiments/bench_simulate.py",
              "lab/experiments/bench_tracker.py")


def file_digest(path: Path) -> str:
    """The first 16 hex digits of the file's SHA-256."""
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def bag_digest(bag: Path) -> str:
    """Names, sizes and modification times of the bag's files: a re-simulated bag is another bag."""
    parts = [f"{p.name}:{p.stat().st_size}:{p.stat().st_mtime_ns}" for p in sorted(bag.iterdir()) if p.is_file()]
    return hashlib.sha256("|".join(parts).encode()).hexdigest()[:16]


@cache
def source_digest(root: Path = PACKAGE_ROOT) -> str:
    """A digest of the library's ``.py`` files under ``root`` (path and content; every file but
    the ``FRONT_ENDS``): any edit of the code that makes tracks, features or scores, not only a
    version bump, changes it. Computed once per process (a few ms)."""
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        name = path.relative_to(root).as_posix()
        if "__pycache__" in path.parts or any(name == f or (f.endswith("/") and name.startswith(f))
                                              for f in FRONT_ENDS):
            continue
        h.update(name.encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def fingerprint(*parts: object) -> str:
    """12 hex digits naming ``parts`` (their ``repr``, which for the parameter dataclasses lists
    every field)."""
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:12]


def load(path: Path) -> Any | None:
    """The entry at ``path``, or None when there is none or it cannot be read (then a line on
    stderr says so, and the caller makes it again)."""
    try:
        with path.open("rb") as f:
            return pickle.load(f)
    except FileNotFoundError:
        return None
    except Exception as exc:  # a half-written or foreign file: made again
        print(f"surround-reid: ignoring unreadable cache {path} ({exc.__class__.__name__}); rebuilding it",
              file=sys.stderr)
        return None


def store(path: Path, value: Any) -> None:
    """Write ``value`` at ``path`` (``<kind>-<fingerprint>.pkl``) and remove the other
    fingerprints of the same kind beside it: an entry made by older code or an older bag is
    replaced, not kept beside the new one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with tmp.open("wb") as f:
        pickle.dump(value, f, protocol=pickle.HIGHEST_PROTOCOL)
    tmp.replace(path)
    for old in path.parent.glob(f"{path.name.split('-')[0]}-*.pkl"):
        if old != path:
            old.unlink(missing_ok=True)
