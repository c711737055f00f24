"""`surround-reid train-tracker`: SiamRPN++ on crop pairs of the benchmark's train split.

SGD with momentum, a linear warm-up then log-linear decay of the learning rate (pysot's
schedule shape), a wall-clock budget so a run fits the hour a 2-core CPU is given, a
checkpoint every few minutes (a run that is stopped resumes), one JSON line of figures per
logging step, and the final weights in half precision (a few MB) with their config.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from surround_reid_ros.core.checkpoints import load_training_state, save_half_precision, save_training_state
from surround_reid_ros.core.errors import UserError
from surround_reid_ros.core.tracking.anchors import AnchorTarget, anchor_grid
from surround_reid_ros.core.tracking.model import ModelConfig, SiamRPNPP
from surround_reid_ros.lab.training.provenance import provenance
from surround_reid_ros.lab.training.run import prepare_run
from surround_reid_ros.lab.training.tracker.crops import load_crop_cache
from surround_reid_ros.lab.training.tracker.loss import rpn_loss
from surround_reid_ros.lab.training.tracker.pairs import PairConfig, PairSampler


@dataclass
class TrainConfig:
    model: ModelConfig = field(default_factory=ModelConfig)
    pairs: PairConfig = field(default_factory=PairConfig)
    target: AnchorTarget = field(default_factory=AnchorTarget)
    init: str | None = None  # weights to start from (fine-tuning) instead of random ones
    batch: int = 32
    lr: float = 0.01
    lr_end: float = 0.0005
    warmup: float = 0.05  # share of the iterations
    momentum: float = 0.9
    weight_decay: float = 1e-4
    iterations: int = 3000
    minutes: float = 55.0  # stop early when the wall-clock budget is spent
    checkpoint_minutes: float = 5.0
    log_every: int = 20
    seed: int = 0
    threads: int = 2

    def to_dict(self) -> dict:
        d = asdict(self)
        d["model"] = self.model.to_dict()
        return d


def learning_rate(config: TrainConfig, step: int, elapsed_s: float = 0.0) -> float:
    """Warm-up, then log-linear decay over the run: progress is the larger of steps done and
    wall-clock budget spent, so a run cut short by its budget still ends on a small rate."""
    progress = max(step / max(1, config.iterations), elapsed_s / max(1.0, config.minutes * 60))
    if progress < config.warmup:
        return config.lr * (0.1 + 0.9 * progress / config.warmup)
    t = min(1.0, (progress - config.warmup) / max(1e-9, 1 - config.warmup))
    return float(math.exp(math.log(config.lr) * (1 - t) + math.log(config.lr_end) * t))


def _batch(sampler: PairSampler, target: AnchorTarget, anchors: np.ndarray, size: int, rng: np.random.Generator):
    zs, xs, labels, deltas, weights = [], [], [], [], []
    for _ in range(size):
        z, x, box, negative = sampler.sample()
        lab, dlt, wgt, _ = target(anchors, box, negative, rng)
        zs.append(z)
        xs.append(x)
        labels.append(lab)
        deltas.append(dlt)
        weights.append(wgt)

    def images(batch: list[np.ndarray]) -> torch.Tensor:
        # channels-last, as the model: the convolutions' backward pass is 15 % faster on the CPU
        return torch.from_numpy(np.stack(batch).astype(np.float32)).permute(0, 3, 1, 2).contiguous(
            memory_format=torch.channels_last)

    return (images(zs), images(xs), torch.from_numpy(np.stack(labels)), torch.from_numpy(np.stack(deltas)),
            torch.from_numpy(np.stack(weights)))


def train(cache: Path, out: Path, config: TrainConfig, device: str = "auto", progress: bool = True) -> Path:
    rng, dev = prepare_run(out, config.threads, config.seed, device)
    index = load_crop_cache(cache)
    sampler = PairSampler(index, rng, config.pairs)
    target = config.target
    anchors = anchor_grid()
    model = SiamRPNPP(config.model).to(dev)
    if config.init is not None:
        from surround_reid_ros.core.tracking.weights import load_tracker_model  # one line for a file that is not one

        start = load_tracker_model(Path(config.init), str(dev))
        if start.config != config.model:
            raise ValueError(f"{config.init} holds a {start.config} model, not the configured {config.model}")
        model.load_state_dict(start.state_dict())
    model = model.to(memory_format=torch.channels_last).train()
    optimiser = torch.optim.SGD(model.parameters(), lr=config.lr, momentum=config.momentum,
                                weight_decay=config.weight_decay)
    ckpt_path, log_path = out / "checkpoint.pt", out / "train_log.jsonl"
    resumed = load_training_state(ckpt_path, model, optimiser, dev)
    step, elapsed_before = resumed or (0, 0.0)
    if resumed is not None:  # the pairs are drawn on from where the run stopped
        rng = np.random.default_rng([config.seed, step])
        sampler.rng = rng
    meta = {**config.to_dict(), "crops": len(index.boxes), "tracks": len(index.track_names), "device": str(dev),
            **provenance(dev)}
    (out / "config.json").write_text(json.dumps(meta, indent=1))
    begin = time.monotonic()
    last_ckpt = begin
    running: list[float] = []
    with log_path.open("a") as log:
        while step < config.iterations:
            elapsed = elapsed_before + time.monotonic() - begin
            if elapsed > config.minutes * 60:
                print(f"train: wall-clock budget of {config.minutes:.0f} min reached at step {step}", file=sys.stderr)
                break
            lr = learning_rate(config, step, elapsed)
            for group in optimiser.param_groups:
                group["lr"] = lr
            z, x, labels, deltas, weights = (t.to(dev) for t in _batch(sampler, target, anchors, config.batch, rng))
            cls, loc = model(z, x)
            loss, cls_loss, loc_loss = rpn_loss(cls, loc, labels, deltas, weights)
            optimiser.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            optimiser.step()
            step += 1
            running.append(float(loss.detach()))
            if step % config.log_every == 0 or step == 1:
                record = {"step": step, "loss": float(np.mean(running)), "cls": float(cls_loss.detach()),
                          "loc": float(loc_loss.detach()), "lr": lr, "elapsed_s": round(elapsed, 1)}
                running.clear()
                log.write(json.dumps(record) + "\n")
                log.flush()
                if progress:
                    print(f"train: step {step}/{config.iterations} loss {record['loss']:.4f} (cls {record['cls']:.4f}"
                          f", loc {record['loc']:.4f}) lr {lr:.5f} {elapsed / 60:.1f} min", file=sys.stderr,
                          flush=True)
            if time.monotonic() - last_ckpt > config.checkpoint_minutes * 60:
                save_training_state(ckpt_path, model, optimiser, step, elapsed_before + time.monotonic() - begin)
                last_ckpt = time.monotonic()
    save_training_state(ckpt_path, model, optimiser, step, elapsed_before + time.monotonic() - begin)
    meta["steps"] = step
    (out / "config.json").write_text(json.dumps(meta, indent=1))
    weights_path = out / "siamrpn_light.pt"
    save_half_precision(model, weights_path, {"step": step, "train_config": config.to_dict()})
    return weights_path


def train_on_benchmark(benchmark: Path, out: Path, config: TrainConfig, device: str = "auto",
                       progress: bool = True) -> Path:
    """``train-tracker``: the crop cache of the benchmark's train split (made in ``out/crop_cache``
    on first use, read again after), then ``train``; the weights file."""
    from surround_reid_ros.lab.training.tracker.crops import build_crop_cache

    train_dir = benchmark / "train"
    bags = sorted(p for p in train_dir.iterdir() if (p / "metadata.yaml").exists()) if train_dir.is_dir() else []
    if not bags:
        raise UserError(f"no train sequences under {train_dir}; run: surround-reid simulate --benchmark {benchmark}")
    if config.init is not None and not Path(config.init).is_file():
        raise UserError(f"no weights at {config.init}")
    cache = out / "crop_cache"
    if (cache / "index.json").exists():
        print(f"train-tracker: using the crop cache in {cache} ({len(load_crop_cache(cache).boxes)} crops)",
              file=sys.stderr)
    else:
        build_crop_cache(bags, cache, progress=progress)
    try:
        return train(cache, out, config, device=device, progress=progress)
    except ValueError as exc:
        raise UserError(str(exc)) from exc
