"""Trained tracker weights shipped with the package, and loading them.

``siamrpn_light.pt`` (half precision) was trained by ``surround-reid train-tracker`` on the
benchmark's train split, from scratch and then fine-tuned (``--init``); ``siamrpn_light.config.json``
and ``siamrpn_light.train_log.jsonl`` beside it are those runs' configurations and logs
(docs/design/tracking.md).
"""

from __future__ import annotations

from pathlib import Path

SHIPPED = Path(__file__).with_name("siamrpn_light.pt")


def load_tracker_model(path: str | Path | None = None, device: str = "cpu"):
    """The SiamRPN++ model of a weights file (default: the shipped light model), in eval mode."""
    from surround_reid_ros.core.checkpoints import load_network

    return load_network(path, SHIPPED, "tracker", _build, device, "surround-reid train-tracker")


def _build(path: Path, device: str):
    from surround_reid_ros.core.checkpoints import read_half_precision
    from surround_reid_ros.core.tracking.model import ModelConfig, SiamRPNPP

    config, state = read_half_precision(path, device)
    model = SiamRPNPP(ModelConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in config.items()}))
    model.load_state_dict(state)
    return model.to(device).eval()
