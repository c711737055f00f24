"""Trained re-ID weights shipped with the package, and loading them.

``bdb_attention_light.pt`` (half precision, ID classifiers removed) was trained by
``surround-reid train-reid --drop attention --backbone light`` (seed 0, 4,500 steps) on the
benchmark's train split as generated now: the fusion node's features. ``bdb_batch_light.pt`` is
plain BDB (fixed Batch DropBlock mask), trained the same way with ``--drop batch``: the features
of Table 3's Baseline row. The ``.config.json`` and ``.train_log.jsonl`` beside each are that
run's configuration (command, commit, machine) and log. Seed 0 is train-reid's default; no seed
was chosen by its score (docs/design/reid.md).
"""

from __future__ import annotations

from pathlib import Path

SHIPPED = Path(__file__).with_name("bdb_attention_light.pt")
BASELINE = Path(__file__).with_name("bdb_batch_light.pt")


def load_reid_model(path: str | Path | None = None, device: str = "cpu"):
    """The BDBNet of a weights file (default: the shipped attention/light model), in eval mode."""
    from surround_reid_ros.core.checkpoints import load_network

    return load_network(path, SHIPPED, "re-ID", _build, device, "surround-reid train-reid")


def _build(path: Path, device: str):
    from surround_reid_ros.core.checkpoints import read_half_precision
    from surround_reid_ros.core.reid.model import BDBNet, ReidConfig

    config, state = read_half_precision(path, device)
    model = BDBNet(ReidConfig(**config))
    missing, unexpected = model.load_state_dict(state, strict=False)
    if unexpected or any(".classifier." not in k for k in missing):  # only the training's ID classifiers may lack
        raise ValueError(f"weights do not match the model (missing {missing[:3]}, unexpected {unexpected[:3]})")
    return model.to(device).eval()
