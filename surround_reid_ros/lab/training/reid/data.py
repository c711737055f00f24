"""Re-ID data: ground-truth vehicle crops of the benchmark bags, a P x K identity sampler, augmentation.

One identity is one vehicle of one sequence, ``(sequence, object_id)``, across its three
cameras and all frames. Every ``every``-th frame is kept (consecutive frames at 30 fps are
near duplicates), boxes that are small or mostly hidden are dropped, each JPEG is decoded
once, and the crops (already preprocessed by ``preprocess_crop``, the one function the
extractor also uses) go to a uint8 ``.npy`` memmap with a JSON index beside it.
"""

from __future__ import annotations

import json
import sys
import time
from collections import defaultdict
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from surround_reid_ros.core.progress import progress_bar
from surround_reid_ros.core.reid.preprocess import CROP_SIZE, PAD_VALUE, preprocess_crop
from surround_reid_ros.lab.simulation.benchmark import labelled_boxes, labelled_images
from surround_reid_ros.ros.topics import CAMERAS

MASKS_FILE = "masks.npy"


@dataclass(frozen=True)
class ReidCrops:
    """A crop cache: images (memmap) and, per crop, its identity, camera, frame and sequence."""

    path: Path
    identities: np.ndarray  # (N,) index into identity_names
    cameras: np.ndarray  # (N,) index into CAMERAS
    frames: np.ndarray  # (N,)
    sequences: np.ndarray  # (N,) index into sequence_names
    identity_names: list[str]  # "sequence/object_id"
    sequence_names: list[str]

    @property
    def images(self) -> np.ndarray:
        return np.load(self.path / "crops.npy", mmap_mode="r")

    @property
    def masks(self) -> np.ndarray | None:
        """(N, size, size) uint8, 255 where the crop shows its own vehicle (``build_reid_masks``), or None."""
        path = self.path / MASKS_FILE
        return np.load(path, mmap_mode="r") if path.exists() else None

    def __len__(self) -> int:
        return len(self.identities)


def build_reid_crops(bags: Sequence[Path], out: Path, every: int = 5, min_visible: float = 0.5,
                     min_side: float = 16.0, size: int = CROP_SIZE, progress: bool = True) -> ReidCrops:
    """Two passes per bag: ground truth (cheap) to count and pick boxes, then images, each decoded once."""
    out.mkdir(parents=True, exist_ok=True)
    bags = list(bags)
    picked = [labelled_boxes(bag, every, min_visible, min_side) for bag in bags]
    total = sum(len(v) for boxes, _ in picked for v in boxes.values())
    images = np.lib.format.open_memmap(out / "crops.npy", mode="w+", dtype=np.uint8, shape=(total, size, size, 3))
    entries: list[tuple[str, int, int, int]] = []  # identity name, camera, frame, sequence
    begin = time.monotonic()
    bar = progress_bar(total, "reid crops", progress, unit="crop")
    for b, (bag, (boxes, frame_of)) in enumerate(zip(bags, picked, strict=True)):
        for cam, stamp, image, objects in labelled_images(bag, boxes):
            for oid, box in objects:
                images[len(entries)] = preprocess_crop(image, box, size)
                entries.append((f"{bag.name}/{oid}", CAMERAS.index(cam), frame_of[stamp], b))
        bar.update(len(entries) - bar.n)
    bar.close()
    if progress:
        print(f"reid crops: {len(entries)} of {len(bags)} sequences in {time.monotonic() - begin:.0f} s",
              file=sys.stderr)
    images.flush()
    names = sorted({e[0] for e in entries})
    key = {n: i for i, n in enumerate(names)}
    index = {"identities": names, "sequences": [bag.name for bag in bags], "size": size, "every": every,
             "min_visible": min_visible, "min_side": min_side,
             "columns": ["identity", "camera", "frame", "sequence"],
             "entries": [[key[n], c, f, s] for n, c, f, s in entries]}
    (out / "index.json").write_text(json.dumps(index))
    return load_reid_crops(out)


def build_reid_masks(benchmark: Path, crops: ReidCrops, progress: bool = True) -> np.ndarray:
    """Each crop's vehicle mask, drawn again by the simulator (``ObjectIdRenderer``) and cut
    with the crop's own geometry: 255 on the pixels of the crop's vehicle, 0 on the road,
    other vehicles, scenery, the ego body and the padding (soft at the edges, from INTER_AREA).

    Training-time supervision for the attention mask (``TrainConfig.mask_weight``); the
    network never sees a mask at inference. Written as ``masks.npy`` beside the crops.
    """
    from surround_reid_ros.core.errors import UserError
    from surround_reid_ros.lab.simulation.sequence import ObjectIdRenderer

    index = json.loads((crops.path / "index.json").read_text())
    if not (benchmark / "benchmark.json").exists():
        raise UserError(f"no {benchmark / 'benchmark.json'}: the vehicle masks are drawn again from each "
                        f"sequence's scenario and seed, which the benchmark's index holds")
    meta = json.loads((benchmark / "benchmark.json").read_text())
    info = {s["name"]: s for s in meta["sequences"]}
    size = crops.images.shape[1]
    slot = {(int(i), int(c), int(f), int(q)): n for n, (i, c, f, q) in
            enumerate(zip(crops.identities, crops.cameras, crops.frames, crops.sequences, strict=True))}
    key = {name: i for i, name in enumerate(crops.identity_names)}
    masks = np.lib.format.open_memmap(crops.path / (MASKS_FILE + ".tmp.npy"), mode="w+", dtype=np.uint8,
                                      shape=(len(crops), size, size))
    filled = np.zeros(len(crops), bool)
    begin = time.monotonic()
    bar = progress_bar(len(crops.sequence_names), "reid masks", progress, unit="sequence")
    for q, name in enumerate(crops.sequence_names):
        if name not in info:
            raise UserError(f"{name} is not in {benchmark / 'benchmark.json'}: the crops come from another benchmark")
        seq = info[name]
        renderer = ObjectIdRenderer(seq["scenario"], int(seq["seed"]), meta["duration_s"], meta["fps"],
                                    tuple(meta["size"]))
        boxes, frame_of = labelled_boxes(benchmark / seq["path"], index["every"], index["min_visible"],
                                         index["min_side"])
        for (cam, stamp), objects in boxes.items():
            frame = frame_of[stamp]
            ids = renderer.ids(frame, cam)
            for oid, box in objects:
                n = slot.get((key.get(f"{name}/{oid}", -1), CAMERAS.index(cam), frame, q))
                if n is not None:
                    masks[n] = preprocess_crop(((ids == oid) * 255).astype(np.uint8), box, size, pad=0)
                    filled[n] = True
        bar.update(1)
    bar.close()
    if progress:
        print(f"reid masks: {int(filled.sum())} of {len(crops)} crops in {time.monotonic() - begin:.0f} s",
              file=sys.stderr)
    if not filled.all():
        raise UserError(f"{int((~filled).sum())} of {len(crops)} crops in {crops.path} have no ground truth in "
                        f"{benchmark}: rebuild the crops (delete the folder)")
    masks.flush()
    del masks
    (crops.path / (MASKS_FILE + ".tmp.npy")).replace(crops.path / MASKS_FILE)
    return np.load(crops.path / MASKS_FILE, mmap_mode="r")


def load_reid_crops(path: Path) -> ReidCrops:
    index = json.loads((path / "index.json").read_text())
    e = np.array(index["entries"], np.int64).reshape(-1, 4)
    return ReidCrops(path, e[:, 0], e[:, 1], e[:, 2], e[:, 3], index["identities"], index["sequences"])


def benchmark_bags(benchmark: Path, split: str) -> list[Path]:
    folder = benchmark / split
    return sorted(p for p in folder.iterdir() if (p / "metadata.yaml").exists()) if folder.is_dir() else []


def crops_folder(base: Path, size: int) -> Path:
    """The cache folder for crops of ``size`` px: ``base`` itself at the default size, else ``base_<size>``."""
    return base if size == CROP_SIZE else base.with_name(f"{base.name}_{size}")


def crops_for_split(benchmark: Path, split: str, cache: Path, progress: bool = True,
                    size: int = CROP_SIZE, masks: bool = False) -> ReidCrops:
    """The cached crops of a split, built on first use (and rebuilt when cached at another size,
    or from other sequences than the split's bags, where those are there: a test cache handed to
    the holdout split); with ``masks``, their vehicle masks too (drawn on first use)."""
    from surround_reid_ros.core.errors import UserError

    bags = benchmark_bags(benchmark, split)
    if (cache / "index.json").exists():
        crops = load_reid_crops(cache)
        cached = crops.images.shape[1]
        theirs = sorted(crops.sequence_names)
        if cached == size and (not bags or theirs == [b.name for b in bags]):
            if masks and crops.masks is None:
                build_reid_masks(benchmark, crops, progress)
            return crops
        if progress:
            why = (f"{cached} px crops" if cached != size else
                   f"crops of {len(theirs)} other sequences than the {len(bags)} of the {split} split")
            print(f"reid crops: {cache} holds {why}, rebuilding", file=sys.stderr)
    if not bags:
        from surround_reid_ros.lab.simulation.benchmark import simulate_hint
        raise UserError(f"no {split} sequences under {benchmark / split}; {simulate_hint(benchmark, split)}")
    crops = build_reid_crops(bags, cache, size=size, progress=progress)
    if masks:
        build_reid_masks(benchmark, crops, progress)
    return crops


class PKSampler:
    """Batches of P identities x K crops each, as batch-hard triplet mining needs.

    Identities are drawn without replacement in a shuffled pass (a new pass when fewer than
    P are left), their crops without replacement when they have K or more, else with.
    Identities with fewer than ``min_crops`` crops are left out (no positive pair).
    """

    def __init__(self, identities: np.ndarray, p: int, k: int, rng: np.random.Generator, min_crops: int = 2) -> None:
        self.p, self.k, self.rng = p, k, rng
        by_id: dict[int, list[int]] = defaultdict(list)
        for i, ident in enumerate(np.asarray(identities).tolist()):
            by_id[ident].append(i)
        self.members = {i: np.array(v) for i, v in by_id.items() if len(v) >= min_crops}
        if len(self.members) < p:
            raise ValueError(f"only {len(self.members)} identities with >= {min_crops} crops, P = {p}")
        self._queue: list[int] = []

    def batch(self) -> np.ndarray:
        """Indices of one batch, identity-major: P groups of K."""
        if len(self._queue) < self.p:
            self._queue = [int(i) for i in self.rng.permutation(sorted(self.members))]
        ids, self._queue = self._queue[:self.p], self._queue[self.p:]
        out = []
        for ident in ids:
            members = self.members[ident]
            out.append(self.rng.choice(members, self.k, replace=len(members) < self.k))
        return np.concatenate(out)

    def __iter__(self) -> Iterator[np.ndarray]:
        while True:
            yield self.batch()


@dataclass
class AugmentConfig:
    flip: float = 0.5  # horizontal flip: mirrors wheel order, but colour/shape cues survive
    scale: tuple[float, float] = (0.85, 1.1)  # zoom jitter around the crop centre
    shift: float = 0.08  # translation jitter, share of the side
    # Mild colour jitter: colour is the strongest cue across views (an HSV histogram alone gets
    # mAP 0.116 on the test split); jitter of 0.25 / 0.25 / 0.2 lowered mAP 0.048 -> 0.038.
    brightness: float = 0.1
    contrast: float = 0.1
    saturation: float = 0.05
    erase: float = 0.5  # probability of random erasing
    erase_area: tuple[float, float] = (0.02, 0.25)


def augment(crop: np.ndarray, rng: np.random.Generator, cfg: AugmentConfig,
            mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Geometric jitter (affine, grey border like the letterbox), colour jitter, flip, random erasing.

    ``mask`` (the crop's vehicle mask) follows the geometry, and is cleared where random erasing
    paints over the vehicle; the random draws are the same with and without it.
    """
    size = crop.shape[0]
    s = rng.uniform(*cfg.scale)
    tx, ty = rng.uniform(-cfg.shift, cfg.shift, 2) * size
    c = (size - 1) / 2
    m = np.array([[s, 0, c - s * c + tx], [0, s, c - s * c + ty]], np.float32)
    out = cv2.warpAffine(crop, m, (size, size), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=(PAD_VALUE,) * 3)
    if mask is not None:
        mask = cv2.warpAffine(np.asarray(mask), m, (size, size), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    if rng.random() < cfg.flip:
        out = out[:, ::-1]
        mask = None if mask is None else mask[:, ::-1]
    img = out.astype(np.float32)
    img *= 1 + rng.uniform(-cfg.brightness, cfg.brightness)
    mean = img.mean()
    img = (img - mean) * (1 + rng.uniform(-cfg.contrast, cfg.contrast)) + mean
    grey = img.mean(axis=2, keepdims=True)
    img = (img - grey) * (1 + rng.uniform(-cfg.saturation, cfg.saturation)) + grey
    out = np.clip(img, 0, 255).astype(np.uint8)
    if rng.random() < cfg.erase:
        area = rng.uniform(*cfg.erase_area) * size * size
        aspect = np.exp(rng.uniform(np.log(0.3), np.log(3.3)))
        h = int(min(size, round(np.sqrt(area * aspect))))
        w = int(min(size, round(np.sqrt(area / aspect))))
        y, x = rng.integers(0, size - h + 1), rng.integers(0, size - w + 1)
        out[y:y + h, x:x + w] = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        if mask is not None:
            mask = mask.copy()
            mask[y:y + h, x:x + w] = 0
    return out, mask
