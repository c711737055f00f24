"""SiamRPN losses as pysot defines them: cross-entropy on the sampled anchors (positives and
negatives weighted equally) and an L1 box loss on the positives."""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812

CLS_WEIGHT = 1.0
LOC_WEIGHT = 1.2


def _select_nll(logp: torch.Tensor, labels: torch.Tensor, value: int) -> torch.Tensor:
    mask = labels == value
    if not mask.any():
        return logp.sum() * 0.0
    return F.nll_loss(logp[mask], labels[mask])


def rpn_loss(cls: torch.Tensor, loc: torch.Tensor, labels: torch.Tensor, deltas: torch.Tensor,
             weights: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """cls (B, 2A, S, S), loc (B, 4A, S, S); labels (B, A, S, S) in {1, 0, -1}, deltas (B, A, S, S, 4),
    weights (B, A, S, S). Returns (total, cls loss, loc loss)."""
    b, _, s, _ = cls.shape
    a = cls.shape[1] // 2
    logp = F.log_softmax(cls.reshape(b, 2, a, s, s), dim=1).permute(0, 2, 3, 4, 1).reshape(-1, 2)
    flat = labels.reshape(-1)
    cls_loss = 0.5 * _select_nll(logp, flat, 1) + 0.5 * _select_nll(logp, flat, 0)
    pred = loc.reshape(b, 4, a, s, s).permute(0, 2, 3, 4, 1)
    loc_loss = ((pred - deltas).abs().sum(dim=-1) * weights).sum() / b
    return CLS_WEIGHT * cls_loss + LOC_WEIGHT * loc_loss, cls_loss, loc_loss
