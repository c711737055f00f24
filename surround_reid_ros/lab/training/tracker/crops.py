"""A cache of context crops around every labelled vehicle of the train split.

Each entry is a square crop, ``CROP`` pixels wide, of the region ``CONTEXT`` x the search
size s_x around one ground-truth box (so shift and scale augmentation stay inside it),
plus the box in crop pixels. Pairs for training are cut from these crops, so the bag's
JPEGs are decoded once. Stored as one uint8 memmap and a JSON index.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from surround_reid_ros.core.progress import progress_bar
from surround_reid_ros.core.tracking.anchors import EXEMPLAR_SIZE, INSTANCE_SIZE
from surround_reid_ros.core.tracking.siamrpn_tracker import context_size
from surround_reid_ros.lab.simulation.benchmark import labelled_boxes, labelled_images

CROP = 384
CONTEXT = 1.6  # crop side = CONTEXT * s_x


@dataclass(frozen=True)
class CropIndex:
    path: Path
    boxes: np.ndarray  # (N, 4) box in crop pixels
    tracks: np.ndarray  # (N,) track key index (sequence, camera, object)
    frames: np.ndarray  # (N,) frame number within its sequence
    track_names: list[str]

    @property
    def images(self) -> np.ndarray:
        return np.load(self.path / "crops.npy", mmap_mode="r")


def build_crop_cache(bags: list[Path], out: Path, every: int = 3, min_visible: float = 0.5, min_side: float = 14.0,
                     progress: bool = True) -> CropIndex:
    """Two passes: count the boxes (ground truth only), then decode each image once and crop."""
    out.mkdir(parents=True, exist_ok=True)
    labelled = [labelled_boxes(bag, every, min_visible, min_side) for bag in bags]
    total = sum(len(v) for boxes, _ in labelled for v in boxes.values())
    images = np.lib.format.open_memmap(out / "crops.npy", mode="w+", dtype=np.uint8, shape=(total, CROP, CROP, 3))
    entries = []
    begin = time.monotonic()
    bar = progress_bar(total, "crop cache", progress, unit="crop")
    for bag, (boxes, frame_of) in zip(bags, labelled, strict=True):
        for cam, stamp, image, objects in labelled_images(bag, boxes):
            mean = np.array(cv2.mean(image)[:3])  # the padding colour (cv2.mean: ~20x faster than numpy)
            for oid, box in objects:
                crop, box_c = context_crop(image, box, mean)
                images[len(entries)] = crop
                entries.append((f"{bag.name}/{cam}/{oid}", frame_of[stamp], box_c))
        bar.update(len(entries) - bar.n)
    bar.close()
    if progress:
        print(f"crop cache: {len(entries)} crops of {len(bags)} sequences in {time.monotonic() - begin:.0f} s",
              file=sys.stderr)
    images.flush()
    names = sorted({e[0] for e in entries})
    key = {n: i for i, n in enumerate(names)}
    index = {"tracks": names, "entries": [[key[n], f, [float(v) for v in box]] for n, f, box in entries]}
    (out / "index.json").write_text(json.dumps(index))
    return load_crop_cache(out)


def load_crop_cache(path: Path) -> CropIndex:
    index = json.loads((path / "index.json").read_text())
    entries = index["entries"]
    return CropIndex(path, np.array([e[2] for e in entries], float).reshape(-1, 4),
                     np.array([e[0] for e in entries], np.int64), np.array([e[1] for e in entries], np.int64),
                     index["tracks"])


def context_crop(image: np.ndarray, box: np.ndarray, mean: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The CROP x CROP crop of CONTEXT * s_x around the box, and the box in its pixels."""
    w, h = box[2] - box[0], box[3] - box[1]
    s_x = context_size(w, h, 0.5) * INSTANCE_SIZE / EXEMPLAR_SIZE
    side = CONTEXT * s_x
    scale = CROP / side
    cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
    m = np.array([[scale, 0, (CROP - 1) / 2 - cx * scale], [0, scale, (CROP - 1) / 2 - cy * scale]])
    crop = cv2.warpAffine(image, m, (CROP, CROP), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                          borderValue=tuple(float(v) for v in mean))
    corners = np.array([[box[0], box[1], 1.0], [box[2], box[3], 1.0]]) @ m.T
    return crop, corners.reshape(-1)
