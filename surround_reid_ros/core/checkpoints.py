"""The weights files of both networks (SiamRPN++ and attention-BDBnet) and where they run.

A shipped weights file is half precision with the model's configuration beside the state
(``save_half_precision``); ``load_network`` turns one into a model in eval mode or into one
clear ``UserError``. ``resolve_device`` is the one rule for ``auto`` / ``cpu`` / ``cuda``
that the nodes, the training and the experiments share.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from surround_reid_ros.core.errors import UserError, first_line

DEVICES = ("auto", "cpu", "cuda")


def resolve_device(name: str) -> str:
    """``auto``: a GPU when torch sees one, else the CPU; ``cpu`` or ``cuda`` as asked (a clear
    error for ``cuda`` without a GPU, or for any other name)."""
    import torch

    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name not in DEVICES:
        raise UserError(f"device {name!r}: expected auto, cpu or cuda")
    if name == "cuda" and not torch.cuda.is_available():
        raise UserError("device cuda: torch sees no CUDA device here (use cpu or auto)")
    return name


def save_half_precision(model: Any, path: Path, meta: dict, keep: Callable[[str], bool] = lambda _k: True) -> None:
    """The weights the package ships: floating tensors in half precision, the entries ``keep``
    accepts, the model's configuration (``model.config.to_dict()``) and ``meta``."""
    import torch

    state = {k: (v.half() if v.is_floating_point() else v) for k, v in model.state_dict().items() if keep(k)}
    torch.save({"config": model.config.to_dict(), "state_dict": state, "meta": meta}, path)


def save_training_state(path: Path, model: Any, optimiser: Any, step: int, elapsed: float) -> None:
    """A training run's checkpoint (written beside and renamed into place: a run stopped while
    writing resumes from the one before)."""
    import torch

    tmp = path.with_suffix(".tmp")
    torch.save({"model": model.state_dict(), "optimiser": optimiser.state_dict(), "step": step, "elapsed": elapsed},
               tmp)
    tmp.replace(path)


def load_training_state(path: Path, model: Any, optimiser: Any, device: Any) -> tuple[int, float] | None:
    """Resume a training run from its checkpoint (``save_training_state``): the model's and the
    optimiser's state restored, (step, seconds trained) returned; None where there is none yet."""
    import torch

    if not path.exists():
        return None
    state = torch.load(path, map_location=device, weights_only=False)
    model.load_state_dict(state["model"])
    optimiser.load_state_dict(state["optimiser"])
    return state["step"], state["elapsed"]


def read_half_precision(path: Path, device: str = "cpu") -> tuple[dict, dict]:
    """(configuration, state in full precision) of a file ``save_half_precision`` wrote."""
    import torch

    blob = torch.load(path, map_location=device, weights_only=False)
    return blob["config"], {k: v.float() if v.is_floating_point() else v for k, v in blob["state_dict"].items()}


def load_network(path: str | Path | None, shipped: Path, what: str, build: Callable[[Path, str], Any],
                 device: str = "cpu", train_command: str = "") -> Any:
    """``build(path, device)`` of a weights file (None or "": the ``shipped`` one); a missing or
    unreadable file is one line naming ``what`` it should have been."""
    path = Path(path) if path else shipped
    if not path.is_file():
        hint = f" (the package ships none yet: run {train_command})" if path == shipped and train_command else ""
        raise UserError(f"{what} weights {path} not found{hint}")
    try:
        return build(path, device)
    except Exception as exc:
        raise UserError(f"cannot load {what} weights {path}: {first_line(exc)}") from None
