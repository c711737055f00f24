"""Compressed images to pixels, for every reader of the contract's CompressedImage (the nodes,
the offline ablations, the viewer), and pictures to files.

One decoder, because OpenCV answers bad input two ways: garbage bytes give None, but an empty
buffer (a zero-length ``data``, which a camera driver or a cut recording can send) raises
``cv2.error``; a node must count such a frame and go on, not fail.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from surround_reid_ros.core.errors import UserError


def decode_image(data: bytes | bytearray | memoryview | np.ndarray) -> np.ndarray | None:
    """The BGR image in ``data`` (JPEG or PNG bytes), or None when it is empty or does not decode."""
    import cv2  # here: a node that only reads image sizes (the sensor monitor) does without OpenCV

    if isinstance(data, np.ndarray):
        buf = data.reshape(-1).astype(np.uint8, copy=False)
    else:
        buf = np.frombuffer(data, np.uint8)
    if buf.size == 0:
        return None
    try:
        # as the pixels came from the camera: an EXIF orientation would turn them from the box and wheel
        # coordinates of the same frame (and from the size in the header, which the fusion reads)
        image = cv2.imdecode(buf, cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
    except cv2.error:
        return None
    return image if image is not None and image.size else None


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


def write_image(path: str | Path, image: np.ndarray) -> Path:
    """Write a picture (PNG or JPEG by the name), with a one-line error for a name OpenCV cannot
    write (a folder, another suffix, a folder that does not exist)."""
    import cv2

    path = Path(path)
    if path.suffix.lower() not in IMAGE_SUFFIXES:
        folder = " (that is a folder)" if path.is_dir() else ""
        raise UserError(f"{path}: name the picture .png or .jpg{folder}")
    if not path.parent.is_dir():
        raise UserError(f"{path}: the folder {path.parent} does not exist")
    if path.is_dir() or not cv2.imwrite(str(path), image):
        raise UserError(f"cannot write {path}")
    return path


def image_size(data: bytes | bytearray | memoryview | np.ndarray) -> tuple[int, int] | None:
    """(width, height) from a JPEG's frame header or a PNG's IHDR, without decoding the pixels
    (a monitor that checks every frame cannot afford a decode); None when neither is found. The
    JPEG's segments are stepped over by their lengths, however long (EXIF and ICC segments run to
    64 KiB each), and fill bytes before a marker are skipped."""
    buf = memoryview(data).cast("B") if not isinstance(data, np.ndarray) else memoryview(data.reshape(-1))
    if bytes(buf[:8]) == b"\x89PNG\r\n\x1a\n":
        if len(buf) < 24 or bytes(buf[12:16]) != b"IHDR":  # cut before the size
            return None
        return _size(int.from_bytes(buf[16:20], "big"), int.from_bytes(buf[20:24], "big"))
    if bytes(buf[:2]) != b"\xff\xd8":
        return None
    at, end = 2, len(buf)
    while at + 1 < end:
        if buf[at] != 0xFF:
            return None
        while at + 1 < end and buf[at + 1] == 0xFF:  # fill bytes (T.81 B.1.1.2)
            at += 1
        if at + 1 >= end:
            return None
        marker = buf[at + 1]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:  # markers without a length
            at += 2
            continue
        if marker in (0xD9, 0xDA):  # the end, or the scan: no frame header before it
            return None
        if at + 4 > end:
            return None
        length = int.from_bytes(buf[at + 2:at + 4], "big")
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):  # SOFn: precision, height, width
            if at + 9 > end:
                return None
            return _size(int.from_bytes(buf[at + 7:at + 9], "big"), int.from_bytes(buf[at + 5:at + 7], "big"))
        if length < 2:
            return None
        at += 2 + length
    return None


def _size(width: int, height: int) -> tuple[int, int] | None:
    """A size an image can have: none for a side of 0 (a header that names none, as a JPEG whose
    height comes later in a DNL segment, or one cut or damaged)."""
    return (width, height) if width > 0 and height > 0 else None
