"""The SiamRPN++ tracking step's hyper-parameters, apart from the step itself so that nodes and
commands can declare them without importing torch."""

from __future__ import annotations

from dataclasses import dataclass

from surround_reid_ros.core.params import param
from surround_reid_ros.core.tracking.anchors import EXEMPLAR_SIZE, INSTANCE_SIZE


@dataclass(frozen=True)
class TrackerParams:
    """pysot's values for siamrpn_r50_l234_dwxcorr."""

    context_amount: float = param(0.5, "SiamRPN++ exemplar context: the square's side is sqrt((w + p)(h + p)), p = "
                                       "this x (w + h)", min=0.0, max=2.0)
    penalty_k: float = param(0.05, "SiamRPN++ scale and ratio change penalty k", min=0.0)
    window_influence: float = param(0.42, "SiamRPN++ cosine window's weight in the score map", min=0.0, max=1.0)
    # size smoothing (the node's and eval-tracker's scale_lr)
    lr: float = param(0.38, "SiamRPN++ size smoothing: the learning rate towards the new box's size", min=0.0, max=1.0)
    exemplar_size: int = EXEMPLAR_SIZE
    instance_size: int = INSTANCE_SIZE
