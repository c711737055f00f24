"""A vehicle box as the re-ID network sees it: the crop and its normalisation, shared by the
feature extractor and the training and test crops, so that online features and the offline
evaluation see the same pixels."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

CROP_SIZE = 64  # side of the square network input: at 64 px a step costs a quarter of 128 px (docs/design/reid.md)
PAD_VALUE = 114  # grey of the letterbox padding (BGR, all channels)
MEAN = np.array([0.406, 0.456, 0.485], np.float32) * 255  # BGR ImageNet statistics
STD = np.array([0.225, 0.224, 0.229], np.float32) * 255


def preprocess_crop(image_bgr: np.ndarray, box_xyxy: Sequence[float], size: int = CROP_SIZE,
                    pad: int = PAD_VALUE) -> np.ndarray:
    """The size x size uint8 BGR crop of a box: the box (clipped to the image) scaled so its
    longer side fills the square, aspect kept, centred on grey padding.

    Aspect-preserving because a side view (wide) and a rear view (square) of one vehicle are
    then both undistorted; INTER_AREA because most boxes shrink and must not alias. A
    single-channel image (a vehicle mask, ``pad`` 0) gets exactly the same geometry.
    """
    h_img, w_img = image_bgr.shape[:2]
    x0, y0, x1, y1 = (float(v) for v in box_xyxy[:4])
    x0, x1 = max(0, int(np.floor(x0))), min(w_img, int(np.ceil(x1)))
    y0, y1 = max(0, int(np.floor(y0))), min(h_img, int(np.ceil(y1)))
    out = np.full((size, size, *image_bgr.shape[2:]), pad, np.uint8)
    if x1 - x0 < 1 or y1 - y0 < 1:
        return out
    patch = image_bgr[y0:y1, x0:x1]
    scale = size / max(x1 - x0, y1 - y0)
    w, h = max(1, min(size, round((x1 - x0) * scale))), max(1, min(size, round((y1 - y0) * scale)))
    interp = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
    resized = cv2.resize(patch, (w, h), interpolation=interp)
    top, left = (size - h) // 2, (size - w) // 2
    out[top:top + h, left:left + w] = resized
    return out


def to_tensor_batch(crops: np.ndarray | Sequence[np.ndarray]):
    """(N, H, W, 3) uint8 BGR -> (N, 3, H, W) float32 tensor, normalised."""
    import torch

    arr = (np.asarray(crops, np.float32) - MEAN) / STD
    return torch.from_numpy(arr).permute(0, 3, 1, 2).contiguous()
