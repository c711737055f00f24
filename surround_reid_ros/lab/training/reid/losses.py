"""Re-ID losses: batch-hard triplet with a soft margin (Hermans et al. 2017) and label-smoothed cross-entropy.

Per branch: triplet on the embedding, cross-entropy on the logits; the total is the sum over
branches (BDB trains both branches with both losses).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812


def pairwise_distances(x: torch.Tensor) -> torch.Tensor:
    """Euclidean distances, with a floor under the square root so the gradient stays finite at 0."""
    sq = (x * x).sum(1)
    d2 = sq[:, None] + sq[None, :] - 2 * x @ x.t()
    return d2.clamp_min(1e-12).sqrt()


def batch_hard_triplet(embeddings: torch.Tensor, labels: torch.Tensor, normalize: bool = False) -> torch.Tensor:
    """mean over anchors of log(1 + exp(d(a, hardest positive) - d(a, hardest negative))).

    ``normalize``: distances between unit-norm embeddings (what the gallery compares). Without
    it the soft margin never saturates on the raw 512/1024-d ReLU embeddings (norms ~15) and
    its gradient swamped the ID loss: in training the cross-entropy stayed at ln(classes).
    """
    if normalize:
        embeddings = F.normalize(embeddings, dim=1)
    dist = pairwise_distances(embeddings)
    same = labels[:, None] == labels[None, :]
    eye = torch.eye(len(labels), dtype=torch.bool, device=labels.device)
    d_ap = dist.masked_fill(~(same & ~eye), float("-inf")).max(1).values
    d_an = dist.masked_fill(same, float("inf")).min(1).values
    valid = torch.isfinite(d_ap) & torch.isfinite(d_an)  # anchors with a positive and a negative
    if not bool(valid.any()):
        return embeddings.sum() * 0
    return F.softplus(d_ap[valid] - d_an[valid]).mean()


def smoothed_cross_entropy(logits: torch.Tensor, labels: torch.Tensor, epsilon: float = 0.1) -> torch.Tensor:
    """Cross-entropy against (1 - eps) one-hot + eps / C uniform (Szegedy et al. 2016)."""
    logp = F.log_softmax(logits, dim=1)
    nll = -logp.gather(1, labels[:, None]).squeeze(1)
    uniform = -logp.mean(1)
    return ((1 - epsilon) * nll + epsilon * uniform).mean()


def reid_loss(out: dict, labels: torch.Tensor, epsilon: float = 0.1,
              normalize: bool = True) -> tuple[torch.Tensor, float, float]:
    """Total loss and its triplet and cross-entropy parts (floats, for the log)."""
    tri = sum(batch_hard_triplet(e, labels, normalize) for e in out["embeddings"])
    ce = sum(smoothed_cross_entropy(logit, labels, epsilon) for logit in out["logits"])
    return tri + ce, float(tri.detach()), float(ce.detach())


def attention_mask_loss(attention: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy of the attention map A (N, 1, h, w) against the share of each of its
    cells that the crop's own vehicle covers (``masks`` (N, H, W) in [0, 1], area-pooled to h x w)."""
    target = F.adaptive_avg_pool2d(masks[:, None].to(attention.dtype), attention.shape[-2:])
    return F.binary_cross_entropy(attention.clamp(1e-6, 1 - 1e-6), target)
