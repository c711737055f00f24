"""Trained tracker weights shipped with the package, and loading them.

``siamrpn_light.pt`` (half precision) was trained by ``surround-reid train-tracker`` on the
benchmark's train split, from scratch and then fine-tuned (``--init``); ``siamrpn_light.config.json``
and ``siamrpn_light.train_log.jsonl`` beside it are those runs' configurations and logs (README,
"Single-camera tracking", and docs/tracking.md).
"""

from __future__ import annotations

from pathlib import Path

SHIPPED = Path(__file__).with_name("siamrpn_light.pt")


def load_tracker_model(path: str | Path | None = None, device: str = "cpu"):
    """The SiamRPN++ model of a weights file (default: the shipped light model)."""
    from surround_reid_ros.core.errors import UserError, first_line
    from surround_reid_ros.lab.training.tracker.train import load_weights

    path = Path(path) if path else SHIPPED
    if not path.is_file():
        hint = " (the package ships none yet: run surround-reid train-tracker)" if path == SHIPPED else ""
        raise UserError(f"tracker weights {path} not found{hint}")
    try:
        return load_weights(path, device)
    except Exception as exc:
        raise UserError(f"cannot load tracker weights {path}: {first_line(exc)}") from None
