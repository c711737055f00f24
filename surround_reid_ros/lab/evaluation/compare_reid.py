"""`surround-reid eval-reid`: re-ID networks side by side on one split's crops.

Each network gets the crops of the size it was trained on (one cache per size); every network
after the first of its size is compared with that one by a paired bootstrap over the sequences.
The rows are cells as printed; the models with an attention map are kept for a strip.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from surround_reid_ros.core.errors import UserError
from surround_reid_ros.core.reid.weights import load_reid_model
from surround_reid_ros.core.text import format_value
from surround_reid_ros.lab.evaluation.reid import (
    attention_on_vehicle,
    attention_strip,
    embed_crops,
    evaluate_features,
    paired_map_difference,
)
from surround_reid_ros.lab.training.reid.data import crops_folder, crops_for_split

HEADER = ["weights", "drop", "backbone", "dim", "mAP", "rank-1", "rank-5", "queries", "ms/crop",
          "first minus this mAP (90 %)"]
ATTENTION_HEADER = ["attention on vehicle", "vehicle share"]


@dataclass
class ReidComparison:
    split: str
    attention: bool  # whether the rows say where the attention maps look
    rows: list[list[str]] = field(default_factory=list)
    crops: dict[int, object] = field(default_factory=dict)  # crop size -> the split's crops at that size
    with_attention: dict[int, list[tuple[str, object]]] = field(default_factory=dict)  # size -> (name, model)

    @property
    def header(self) -> list[str]:
        return HEADER + (ATTENTION_HEADER if self.attention else [])

    @property
    def title(self) -> str:
        return (f"cross-camera re-ID on the {self.split} split (same-camera matches excluded; interval: paired "
                "bootstrap over sequences)")

    def attention_picture(self) -> np.ndarray:
        """Each attention network's maps over some crops (one row per network, grouped by crop size)."""
        if not self.with_attention:
            raise UserError("--attention-strip: none of the weights has an attention map (drop attention)")
        pictures = [attention_strip(models, self.crops[size].images, self.crops[size].masks)
                    for size, models in self.with_attention.items()]
        width = max(p.shape[1] for p in pictures)
        return np.concatenate([np.pad(p, ((0, 4), (0, width - p.shape[1]), (0, 0))) for p in pictures], 0)


def compare_networks(weights: Sequence[Path | None], benchmark: Path, split: str, crops_base: Path,
                     device: str = "cpu", queries: str = "one", attention: bool = False,
                     progress: bool = True) -> ReidComparison:
    """mAP, CMC and speed of each weights file (None: the shipped network) on the split's crops."""
    out = ReidComparison(split, attention)
    first = {}
    for path in weights:
        model = load_reid_model(path, device)
        crops = _crops_of_size(out, int(model.config.size), benchmark, crops_base, attention, progress)
        begin = time.monotonic()
        features = embed_crops(model, crops.images, device=device)
        ms = 1000 * (time.monotonic() - begin) / max(1, len(crops))
        score = evaluate_features(features, crops.identities, crops.cameras, crops.frames, queries)
        name = "shipped" if path is None else f"{path.parent.name}/{path.stem}"
        base = first.setdefault(int(model.config.size), score)
        diff = ("" if base is score else
                "{:+.3f} ({:+.3f} to {:+.3f})".format(*paired_map_difference(base, score, crops.sequences)))
        cfg = model.config
        row = [name, cfg.drop, cfg.backbone, str(cfg.feature_dim), format_value(score.mAP),
               format_value(score.cmc[1]), format_value(score.cmc[5]), str(score.queries), f"{ms:.1f}", diff]
        if attention:
            on, share = (attention_on_vehicle(model, crops.images, crops.masks, device=device)
                         if cfg.drop == "attention" else (float("nan"), float("nan")))
            row += [format_value(on), format_value(share)]
        if cfg.drop == "attention":
            out.with_attention.setdefault(int(cfg.size), []).append((name, model))
        out.rows.append(row)
        print(f"eval-reid: {name}: mAP {score.mAP:.3f}, rank-1 {score.cmc[1]:.3f}", file=sys.stderr, flush=True)
    return out


def _crops_of_size(out: ReidComparison, size: int, benchmark: Path, crops_base: Path, masks: bool, progress: bool):
    if size not in out.crops:
        out.crops[size] = crops_for_split(benchmark, out.split, crops_folder(crops_base, size), size=size,
                                          masks=masks, progress=progress)
        print(f"eval-reid: {len(out.crops[size])} {out.split} crops ({size} px) of "
              f"{len(out.crops[size].identity_names)} identities", file=sys.stderr)
    return out.crops[size]
