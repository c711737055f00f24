"""MOTChallenge text files (gt.txt, pred.txt) in and out of the scorer's FrameData.

One row per box: ``frame, id, bb_left, bb_top, bb_width, bb_height[, conf, x, y, z]`` for
tracker output, ``frame, id, bb_left, bb_top, bb_width, bb_height[, conf, class, visibility]``
for ground truth; 6 to 10 columns, comma or whitespace separated, blank lines skipped.

Choices (documented because MOTChallenge tools differ here):
- ground truth: a row whose 7th column (the "consider" flag, MOT16+) is 0 is dropped; the class
  and visibility columns are not used (no distractor-class handling, our targets are vehicles);
- tracker output: every row counts, whatever its confidence;
- boxes are continuous: x_max = bb_left + bb_width (no +1 pixel convention), as py-motmetrics;
- the frame number becomes ``stamp_ns`` and every frame has camera name ``camera`` ("mot").
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path
from typing import Literal

from surround_reid_ros.lab.evaluation.tables import FrameData, sort_frames

Kind = Literal["gt", "pred"]
MOT_CAMERA = "mot"

Rows = dict[int, tuple[list[int], list[list[float]]]]


def _integer(text: str, value: float, what: str) -> int:
    if not value.is_integer():
        raise ValueError(f"{what} must be an integer, got {text!r}")
    return int(value)


def _parse_line(line: str) -> tuple[list[str], list[float]] | None:
    """The fields of one row and their numbers, or None for a blank line."""
    text = line.strip()
    if not text:
        return None
    fields = [f.strip() for f in text.split(",")] if "," in text else text.split()
    if not 6 <= len(fields) <= 10:
        raise ValueError(f"expected 6 to 10 columns, got {len(fields)}")
    try:
        values = [float(f) for f in fields]
    except ValueError:
        raise ValueError(f"not a number in {text!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"not a finite number in {text!r}")
    return fields, values


def read_mot_file(path: str | Path, kind: Kind) -> Rows:
    """Rows of one file grouped by frame: frame -> (ids, boxes as x_min, y_min, x_max, y_max).

    Raises ValueError naming the file and line for a malformed row or an id repeated within a frame.
    """
    if kind not in ("gt", "pred"):
        raise ValueError(f"kind must be 'gt' or 'pred', got {kind!r}")
    path = Path(path)
    rows: Rows = {}
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise ValueError(f"{path} is not a text file (a MOTChallenge file is comma-separated text)") from None
    for number, line in enumerate(text.splitlines(keepends=True), start=1):
        try:
            parsed = _parse_line(line)
            if parsed is None:
                continue
            fields, values = parsed
            if kind == "gt" and len(values) >= 7 and values[6] == 0:
                continue
            frame = _integer(fields[0], values[0], "frame")
            track = _integer(fields[1], values[1], "id")
            left, top, width, height = values[2:6]
            if width < 0 or height < 0:
                raise ValueError(f"negative box size {width} x {height}")
            ids, boxes = rows.setdefault(frame, ([], []))
            if track in ids:
                raise ValueError(f"id {track} appears twice in frame {frame}")
            ids.append(track)
            boxes.append([left, top, left + width, top + height])
        except ValueError as exc:
            raise ValueError(f"{path}:{number}: {exc}") from None
    return rows


def read_mot_sequence(gt_path: str | Path, pred_path: str | Path, camera: str = MOT_CAMERA) -> list[FrameData]:
    """A ground-truth file and a tracker file as one scored sequence.

    The sequence has every frame that has a row in either file; a frame with no box at all
    cannot be told apart from one that is not there, so it is absent (it changes only ``frames``).
    """
    gt, pred = read_mot_file(gt_path, "gt"), read_mot_file(pred_path, "pred")
    empty: tuple[list[int], list[list[float]]] = ([], [])
    return sort_frames(
        FrameData(camera, frame, *gt.get(frame, empty), *pred.get(frame, empty)) for frame in sorted(gt | pred)
    )


def _number(value: float) -> str:
    return repr(float(value))


def write_mot_file(path: str | Path, frames: Iterable[FrameData], kind: Kind) -> Path:
    """Write one side of a single-camera sequence (gt: 9 columns, flag 1; pred: 10 columns, conf 1)."""
    if kind not in ("gt", "pred"):
        raise ValueError(f"kind must be 'gt' or 'pred', got {kind!r}")
    frames = sort_frames(frames)
    cameras = {f.camera for f in frames}
    if len(cameras) > 1:
        raise ValueError(f"a MOTChallenge file holds one camera, got {sorted(cameras)}")
    tail = "1,1,1.0" if kind == "gt" else "1,-1,-1,-1"
    lines = []
    for frame in frames:
        ids, boxes = (frame.gt_ids, frame.gt_boxes) if kind == "gt" else (frame.pred_ids, frame.pred_boxes)
        for track, (x0, y0, x1, y1) in zip(ids.tolist(), boxes.tolist(), strict=True):
            box = ",".join(_number(v) for v in (x0, y0, x1 - x0, y1 - y0))
            lines.append(f"{frame.stamp_ns},{track},{box},{tail}\n")
    path = Path(path)
    path.write_text("".join(lines))
    return path

