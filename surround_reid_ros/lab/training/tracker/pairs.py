"""Training pairs cut from the crop cache, pysot-style: the same vehicle at two times, or (as
negatives) two different vehicles; search crops shifted and scaled so the target is not always
in the middle; light colour and blur augmentation."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from surround_reid_ros.core.tracking.anchors import EXEMPLAR_SIZE, INSTANCE_SIZE
from surround_reid_ros.lab.training.tracker.crops import CONTEXT, CROP, CropIndex


@dataclass(frozen=True)
class PairConfig:
    frame_range: int = 60  # frames between template and search
    negative: float = 0.2  # share of pairs with another vehicle in the search crop
    search_shift: float = 64.0  # pixels of the 255 search crop
    search_scale: float = 0.18
    # a share of the search crops scaled over a wider range (log scale): tracking cuts the search
    # region on the previous smoothed box, so a vehicle that approaches fills it at up to twice
    # the exemplar's scale; 0 keeps pysot's single range
    wide_scale_share: float = 0.0
    wide_scale: float = 0.6
    template_shift: float = 4.0
    template_scale: float = 0.05
    blur: float = 0.15
    colour: float = 0.2


class PairSampler:
    def __init__(self, index: CropIndex, rng: np.random.Generator, config: PairConfig | None = None) -> None:
        self.index = index
        self.images = index.images
        self.rng = rng
        self.config = config or PairConfig()
        order = np.lexsort((index.frames, index.tracks))
        self._by_track: dict[int, np.ndarray] = {}
        for track in np.unique(index.tracks):
            members = order[index.tracks[order] == track]
            self._by_track[int(track)] = members
        self._usable = np.array([t for t, m in self._by_track.items() if len(m) >= 2])
        if len(self._usable) == 0:
            raise ValueError("the crop cache has no vehicle seen in two frames")

    def _cut(self, entry: int, out: int, shift: float, scale: float) -> tuple[np.ndarray, np.ndarray]:
        """A crop of ``out`` pixels around entry's box (jittered); returns it and the box in it (cx, cy, w, h)."""
        box = self.index.boxes[entry]
        side_search = CROP / CONTEXT  # s_x in cache pixels
        side = side_search * out / INSTANCE_SIZE
        s = float(np.exp(self.rng.uniform(-scale, scale)))
        side *= s
        zoom = out / side
        cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
        dx, dy = self.rng.uniform(-shift, shift, 2) / zoom
        ox, oy = cx + dx, cy + dy
        m = np.array([[zoom, 0, (out - 1) / 2 - ox * zoom], [0, zoom, (out - 1) / 2 - oy * zoom]])
        image = cv2.warpAffine(np.ascontiguousarray(self.images[entry]), m, (out, out), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_REPLICATE)
        b = np.array([[box[0], box[1], 1.0], [box[2], box[3], 1.0]]) @ m.T
        return image, np.array([(b[0, 0] + b[1, 0]) / 2, (b[0, 1] + b[1, 1]) / 2, b[1, 0] - b[0, 0], b[1, 1] - b[0, 1]])

    def _augment(self, image: np.ndarray) -> np.ndarray:
        c = self.config
        if self.rng.random() < c.blur:
            k = int(self.rng.choice([3, 5]))
            image = cv2.GaussianBlur(image, (k, k), 0)
        if c.colour > 0:
            gain = 1 + self.rng.uniform(-c.colour, c.colour, 3)
            bias = self.rng.uniform(-20, 20)
            image = np.clip(image.astype(np.float32) * gain + bias, 0, 255).astype(np.uint8)
        return image

    def sample(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """(template 127x127x3, search 255x255x3, target box in the search crop (cx, cy, w, h), negative)."""
        c = self.config
        track = int(self.rng.choice(self._usable))
        members = self._by_track[track]
        i = int(self.rng.integers(len(members)))
        t_entry = members[i]
        negative = self.rng.random() < c.negative
        if negative:
            s_entry = int(self.rng.integers(len(self.index.boxes)))
            while self.index.tracks[s_entry] == track:
                s_entry = int(self.rng.integers(len(self.index.boxes)))
        else:
            frames = self.index.frames[members]
            near = np.flatnonzero((np.abs(frames - frames[i]) <= c.frame_range) & (np.arange(len(members)) != i))
            s_entry = members[int(self.rng.choice(near))] if len(near) else members[(i + 1) % len(members)]
        template, _ = self._cut(t_entry, EXEMPLAR_SIZE, c.template_shift, c.template_scale)
        scale = c.wide_scale if self.rng.random() < c.wide_scale_share else c.search_scale
        search, box = self._cut(s_entry, INSTANCE_SIZE, c.search_shift, scale)
        return self._augment(template), self._augment(search), box, negative
