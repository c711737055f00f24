"""`surround-reid train-reid`: attention-BDBnet on P x K batches of the benchmark's train crops.

Same house style as the tracker's trainer (``tracking.training.train``): a wall-clock budget
for the 2-core CPU, its warm-up + log-linear decay schedule (``learning_rate``, imported),
a checkpoint every few minutes with resume, one JSON line per logging step, and final
weights in half precision with a config.json that records command, commit and machine.

AdamW rather than the paper's SGD: there are no ImageNet weights offline, and from scratch
under a short budget Adam's per-parameter step sizes get the light network going without a
learning-rate search. Decoupled weight decay (AdamW), because with Adam's coupled L2 (and the
raw-distance triplet, see ``losses``) the ID cross-entropy of a 48-identity probe did not fall
in 100 steps (3.90 -> 3.80), while without them it did (3.70 -> 2.37).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from surround_reid_ros.core.checkpoints import load_training_state, save_half_precision, save_training_state
from surround_reid_ros.core.errors import UserError
from surround_reid_ros.core.reid.model import BDBNet, ReidConfig
from surround_reid_ros.core.reid.preprocess import to_tensor_batch
from surround_reid_ros.lab.training.provenance import provenance
from surround_reid_ros.lab.training.reid.data import AugmentConfig, PKSampler, ReidCrops, augment, load_reid_crops
from surround_reid_ros.lab.training.reid.losses import attention_mask_loss, reid_loss
from surround_reid_ros.lab.training.run import prepare_run
from surround_reid_ros.lab.training.tracker.train import learning_rate


@dataclass
class TrainConfig:
    model: ReidConfig = field(default_factory=ReidConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    p: int = 16  # identities per batch
    k: int = 4  # crops per identity
    lr: float = 1e-3
    lr_end: float = 1e-5
    warmup: float = 0.05  # share of the run
    weight_decay: float = 5e-4  # decoupled (AdamW)
    epsilon: float = 0.1  # label smoothing
    normalize_triplet: bool = True  # triplet distances between unit-norm embeddings
    iterations: int = 100_000  # in practice the wall-clock budget ends the run
    minutes: float = 25.0
    checkpoint_minutes: float = 4.0
    log_every: int = 20
    seed: int = 0
    threads: int = 2
    # attention variant: weight of the attention map's cross-entropy against the crop's vehicle
    # mask (drawn again by the simulator); 0 leaves the mask to learn from the ID losses alone
    mask_weight: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)


def _batch(crops: ReidCrops, images: np.ndarray, idx: np.ndarray, label_of: dict[int, int],
           rng: np.random.Generator, cfg: AugmentConfig,
           masks: np.ndarray | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    pairs = [augment(np.asarray(images[i]), rng, cfg, None if masks is None else np.asarray(masks[i])) for i in idx]
    x = to_tensor_batch(np.stack([p[0] for p in pairs]))
    y = torch.tensor([label_of[int(crops.identities[i])] for i in idx], dtype=torch.long)
    m = None if masks is None else torch.from_numpy(np.stack([p[1] for p in pairs]).astype(np.float32) / 255)
    return x, y, m


def train(crops_dir: Path, out: Path, config: TrainConfig, device: str = "auto", progress: bool = True) -> Path:
    rng, dev = prepare_run(out, config.threads, config.seed, device)
    crops = load_reid_crops(crops_dir)
    images = crops.images
    if images.shape[1] != config.model.size:
        raise UserError(f"crops in {crops_dir} are {images.shape[1]} px, the model takes {config.model.size} px")
    masks = None
    if config.mask_weight > 0:
        if config.model.drop != "attention":
            raise UserError(f"mask_weight supervises the attention mask: it needs drop 'attention', not "
                            f"{config.model.drop!r}")
        masks = crops.masks
        if masks is None:
            raise UserError(f"no vehicle masks in {crops_dir} (reid.data.build_reid_masks draws them)")
    try:
        sampler = PKSampler(crops.identities, config.p, config.k, rng)
    except ValueError as exc:  # too few identities for a P x K batch
        raise UserError(f"the crops in {crops_dir} cannot fill a {config.p} x {config.k} identity batch: {exc}; "
                        "train on the benchmark's full train split (surround-reid simulate --benchmark)") from None
    label_of = {ident: i for i, ident in enumerate(sorted(sampler.members))}
    config.model.num_classes = len(label_of)
    model = BDBNet(config.model).to(dev).train()
    optimiser = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    ckpt_path, log_path = out / "checkpoint.pt", out / "train_log.jsonl"
    resumed = load_training_state(ckpt_path, model, optimiser, dev)
    step, elapsed_before = resumed or (0, 0.0)
    if resumed is not None:  # the data and torch draw on from where the run stopped
        rng = np.random.default_rng([config.seed, step])
        sampler.rng = rng
        torch.manual_seed(config.seed + step)
        if progress:
            print(f"train-reid: resuming at step {step} ({elapsed_before / 60:.1f} min)", file=sys.stderr)
    meta = {**config.to_dict(), "crops": len(crops), "identities": len(label_of), "device": str(dev),
            **provenance(dev)}
    (out / "config.json").write_text(json.dumps(meta, indent=1))
    begin = time.monotonic()
    last_ckpt = begin
    running: list[tuple[float, float, float]] = []
    with log_path.open("a") as log:
        while step < config.iterations:
            elapsed = elapsed_before + time.monotonic() - begin
            if elapsed > config.minutes * 60:
                if progress:
                    print(f"train-reid: wall-clock budget of {config.minutes:g} min reached at step {step}",
                          file=sys.stderr)
                break
            lr = learning_rate(config, step, elapsed)  # type: ignore[arg-type]  (same fields as the tracker's)
            for group in optimiser.param_groups:
                group["lr"] = lr
            x, y, m = _batch(crops, images, sampler.batch(), label_of, rng, config.augment, masks)
            out_ = model(x.to(dev))
            loss, tri, ce = reid_loss(out_, y.to(dev), config.epsilon, config.normalize_triplet)
            att = 0.0
            if m is not None:
                att_loss = attention_mask_loss(out_["attention"], m.to(dev))
                loss = loss + config.mask_weight * att_loss
                att = float(att_loss.detach())
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            step += 1
            running.append((float(loss.detach()), tri, ce, att))
            if step % config.log_every == 0 or step == 1:
                mean = np.mean(running, axis=0)
                record = {"step": step, "loss": float(mean[0]), "triplet": float(mean[1]), "ce": float(mean[2]),
                          "lr": lr, "elapsed_s": round(elapsed, 1)}
                if masks is not None:
                    record["mask"] = float(mean[3])
                running.clear()
                log.write(json.dumps(record) + "\n")
                log.flush()
                if progress:
                    extra = f", mask {record['mask']:.4f}" if masks is not None else ""
                    print(f"train-reid: step {step} loss {record['loss']:.4f} (triplet {record['triplet']:.4f}, "
                          f"ce {record['ce']:.4f}{extra}) lr {lr:.6f} {elapsed / 60:.1f} min",
                          file=sys.stderr, flush=True)
            if time.monotonic() - last_ckpt > config.checkpoint_minutes * 60:
                save_training_state(ckpt_path, model, optimiser, step, elapsed_before + time.monotonic() - begin)
                last_ckpt = time.monotonic()
    save_training_state(ckpt_path, model, optimiser, step, elapsed_before + time.monotonic() - begin)
    meta["steps"] = step
    (out / "config.json").write_text(json.dumps(meta, indent=1))
    weights_path = out / f"bdb_{config.model.drop}_{config.model.backbone}.pt"
    save_half_precision(model, weights_path, {"step": step, "train_config": config.to_dict()},
                        keep=lambda key: ".classifier." not in key)  # the ID classifiers: training only
    return weights_path
