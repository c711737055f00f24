"""Compressed images to pixels, for every reader of the contract's CompressedImage (the nodes,
the offline ablations, the viewer).

One decoder, because OpenCV answers bad input two ways: garbage bytes give None, but an empty
buffer (a zero-length ``data``, which a camera driver or a cut recording can send) raises
``cv2.error``; a node must count such a frame and go on, not fail.
"""

from __future__ import annotations

import cv2
import numpy as np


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
