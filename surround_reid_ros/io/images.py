"""Compressed images to pixels, for every reader of the contract's CompressedImage (the nodes,
the offline ablations, the viewer), and pictures to files.

One decoder, because OpenCV answers bad input two ways: garbage bytes give None, but an empty
buffer (a zero-length ``data``, which a camera driver or a cut recording can send) raises
``cv2.error``; a node must count such a frame and go on, not fail.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from surround_reid_ros.errors import UserError


def decode_image(data: bytes | bytearray | memoryview | np.ndarray) -> np.ndarray | None:
    """The BGR image in ``data`` (JPEG or PNG bytes), or None when it is empty or does not decode."""
    if isinstance(data, np.ndarray):
        buf = data.reshape(-1).astype(np.uint8, copy=False)
    else:
        buf = np.frombuffer(data, np.uint8)
    if buf.size == 0:
        return None
    try:
        image = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    except cv2.error:
        return None
    return image if image is not None and image.size else None


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


def write_image(path: str | Path, image: np.ndarray) -> Path:
    """Write a picture (PNG or JPEG by the name), with a one-line error for a name OpenCV cannot
    write (a folder, another suffix, a folder that does not exist)."""
    path = Path(path)
    if path.suffix.lower() not in IMAGE_SUFFIXES:
        folder = " (that is a folder)" if path.is_dir() else ""
        raise UserError(f"{path}: name the picture .png or .jpg{folder}")
    if not path.parent.is_dir():
        raise UserError(f"{path}: the folder {path.parent} does not exist")
    if path.is_dir() or not cv2.imwrite(str(path), image):
        raise UserError(f"cannot write {path}")
    return path
