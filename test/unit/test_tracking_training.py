"""train-tracker's pieces: anchor targets for odd boxes, the wide search scale, a run that starts
from shipped weights, saves half-precision weights with their provenance and resumes."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from surround_reid_ros.core.tracking.anchors import AnchorTarget, anchor_grid
from surround_reid_ros.core.tracking.model import ModelConfig
from surround_reid_ros.core.tracking.weights import load_tracker_model
from surround_reid_ros.lab.training.tracker.crops import CROP, load_crop_cache
from surround_reid_ros.lab.training.tracker.pairs import PairConfig, PairSampler
from surround_reid_ros.lab.training.tracker.train import TrainConfig, train


def _tiny_cache(tmp: Path, tracks: int = 3, frames: int = 4) -> Path:
    """Crops of coloured boxes on noise, laid out as build_crop_cache writes them."""
    path = tmp / "crop_cache"
    path.mkdir()
    rng = np.random.default_rng(0)
    images = np.lib.format.open_memmap(path / "crops.npy", mode="w+", dtype=np.uint8,
                                       shape=(tracks * frames, CROP, CROP, 3))
    entries = []
    for t in range(tracks):
        for f in range(frames):
            i = t * frames + f
            images[i] = rng.integers(0, 40, (CROP, CROP, 3))
            half = 40 + 6 * f
            box = [CROP / 2 - half, CROP / 2 - half / 2, CROP / 2 + half, CROP / 2 + half / 2]
            images[i, int(box[1]):int(box[3]), int(box[0]):int(box[2])] = (60 * t + 40, 200 - 50 * t, 120)
            entries.append([t, f, box])
    images.flush()
    (path / "index.json").write_text(json.dumps({"tracks": [f"s/front/{t}" for t in range(tracks)],
                                                 "entries": entries}))
    return path


def test_a_box_no_anchor_fits_gets_its_best_anchors_as_positives() -> None:
    rng = np.random.default_rng(0)
    grid = anchor_grid()
    huge = np.array([127.0, 127.0, 230.0, 150.0])  # larger than every anchor: no IoU reaches 0.6
    labels, _, weights, iou = AnchorTarget()(grid, huge, False, rng)
    assert iou.max() < 0.6 and (labels == 1).sum() == 0 and weights.sum() == 0
    labels, _, weights, iou = AnchorTarget(best_anchor_positive=True)(grid, huge, False, rng)
    assert (labels == 1).sum() > 0 and np.isclose(weights.sum(), 1.0)
    assert (iou[labels == 1] >= 0.9 * iou.max()).all() and (iou[labels == 0] < 0.3).all()
    fits = np.array([127.0, 127.0, 64.0, 64.0])  # an ordinary box keeps pysot's rule
    plain = AnchorTarget()(grid, fits, False, np.random.default_rng(1))[0]
    best = AnchorTarget(best_anchor_positive=True)(grid, fits, False, np.random.default_rng(1))[0]
    assert (plain == best).all()


def test_wide_scale_share_spreads_the_search_box_sizes(tmp_path: Path) -> None:
    index = load_crop_cache(_tiny_cache(tmp_path))

    def log_widths(config: PairConfig) -> np.ndarray:
        sampler = PairSampler(index, np.random.default_rng(0), config)
        out = []
        for _ in range(200):
            _z, _x, box, negative = sampler.sample()
            if not negative:
                out.append(np.log(box[2]))
        return np.array(out)

    narrow, wide = log_widths(PairConfig()), log_widths(PairConfig(wide_scale_share=1.0))
    assert np.ptp(wide) > np.ptp(narrow) + 0.5


def test_train_from_weights_saves_half_weights_with_provenance_and_resumes(tmp_path: Path) -> None:
    cache = _tiny_cache(tmp_path)
    model = ModelConfig(light_widths=(8, 8, 16, 16, 16), neck_channels=16, head_hidden=16)
    cfg = TrainConfig(model=model, batch=4, iterations=0, log_every=1, minutes=5, threads=1,
                      pairs=PairConfig(wide_scale_share=0.4), target=AnchorTarget(best_anchor_positive=True))
    start = train(cache, tmp_path / "start", cfg, device="cpu", progress=False)  # random weights, no step

    cfg.init, cfg.iterations = str(start), 0
    same = train(cache, tmp_path / "tune", cfg, device="cpu", progress=False)
    a, b = load_tracker_model(start).state_dict(), load_tracker_model(same).state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)  # starts from the given weights, not random ones

    cfg.iterations = 3
    out = tmp_path / "tune"
    weights = train(cache, out, cfg, device="cpu", progress=False)
    blob = torch.load(weights, weights_only=False)
    assert all(v.dtype == torch.float16 for v in blob["state_dict"].values() if v.is_floating_point())
    assert any(not torch.equal(a[k], v) for k, v in load_tracker_model(weights).state_dict().items())
    log = [json.loads(line) for line in (out / "train_log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in log] == [1, 2, 3] and all(math.isfinite(r["loss"]) for r in log)
    meta = json.loads((out / "config.json").read_text())
    assert {"command", "commit", "machine"} <= set(meta) and meta["steps"] == 3
    assert meta["init"] == str(start) and meta["pairs"]["wide_scale_share"] == 0.4
    assert meta["target"]["best_anchor_positive"] is True
    cfg.iterations = 4
    train(cache, out, cfg, device="cpu", progress=False)  # resumes at step 3
    assert [json.loads(line)["step"] for line in (out / "train_log.jsonl").read_text().splitlines()][-1] == 4

    cfg.model = ModelConfig()
    with pytest.raises(ValueError, match="model"):
        train(cache, tmp_path / "other", cfg, device="cpu", progress=False)
