"""The SiamRPN++ tracking step's hyper-parameters, apart from the step itself so that nodes and
commands can declare them without importing torch."""

from __future__ import annotations

from dataclasses import dataclass

from surround_reid_ros.core.tracking.anchors import EXEMPLAR_SIZE, INSTANCE_SIZE


@dataclass(frozen=True)
class TrackerParams:
    """pysot's values for siamrpn_r50_l234_dwxcorr."""

    context_amount: float = 0.5
    penalty_k: float = 0.05
    window_influence: float = 0.42
    lr: float = 0.38  # size smoothing (the node's and eval-tracker's scale_lr)
    exemplar_size: int = EXEMPLAR_SIZE
    instance_size: int = INSTANCE_SIZE


# Allowed range (low, high; None: unbounded) of each tunable field, for the node's parameters and
# eval-tracker's flags alike.
RANGES: dict[str, tuple[float, float | None]] = {
    "context_amount": (0.0, 2.0),
    "penalty_k": (0.0, None),
    "window_influence": (0.0, 1.0),
    "lr": (0.0, 1.0),
}
