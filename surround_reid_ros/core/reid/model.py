"""Attention-BDBnet: the Batch DropBlock network (Dai et al., ICCV 2019) with the paper's attention module.

backbone (stride 16) -> feature map F, then two branches:

- global: global average pooling, 1x1 conv to 512, BN, ReLU -> embedding; linear ID classifier.
- feature dropping: a Bottleneck block -> F', a mask, global max pooling, 1x1 conv to 1024,
  BN, ReLU -> embedding; linear ID classifier.

``drop`` picks the mask of the second branch:

- ``"none"``: no second branch (global branch only, 512-d).
- ``"batch"``: plain BDB. In training one random rectangle, 0.3 of the height and the full
  width, zeroed for the whole batch; nothing at inference.
- ``"attention"``: a learnt self-adaptive mask (the paper's attention module). A small conv
  head on F' gives A = sigmoid(conv(relu(bn(conv(F'))))), one value per position. In
  training, with probability ``drop_prob`` per batch, the most-attended region of each image
  is zeroed (ADL, Choe & Shim 2019: A >= gamma * max A), capped at ``drop_ratio`` of the
  positions (the area BDB drops), otherwise F' is multiplied by A. The drop forces the branch
  to find evidence outside the single most salient part, like BDB, but on the vehicle rather
  than on a fixed strip (which, in a letterboxed wide crop, is often padding); the soft path
  is what trains A. At inference F' is multiplied by A (the soft mask acts, no drop), so the
  learnt vehicle-region weighting is kept. Left to the ID losses alone A stays nearly flat;
  trained with ``TrainConfig.mask_weight`` it is also pulled towards each crop's vehicle mask
  (which the simulator draws again, ``reid.data.build_reid_masks``), so that it does mark the
  vehicle: the network never needs a mask at inference.

The inference feature is the branches' embeddings concatenated (512 + 1024, or 512).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F  # noqa: N812
from torch import nn

from surround_reid_ros.core.reid.backbone import build_backbone
from surround_reid_ros.core.reid.preprocess import CROP_SIZE
from surround_reid_ros.core.tracking.backbone import Bottleneck

DROPS = ("none", "batch", "attention")


@dataclass
class ReidConfig:
    backbone: str = "light"  # light | resnet50
    light_width: str = "1.0"
    drop: str = "attention"  # none | batch | attention
    num_classes: int = 1
    size: int = CROP_SIZE
    global_dim: int = 512
    drop_dim: int = 1024
    drop_ratio: float = 0.3  # BDB: share of the height dropped; attention: cap on the dropped share
    drop_prob: float = 0.5  # attention: probability of the hard drop (else the soft mask) per batch
    gamma: float = 0.8  # attention: positions above gamma * max(A) count as "most attended"

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def feature_dim(self) -> int:
        return self.global_dim + (0 if self.drop == "none" else self.drop_dim)


class _Embed(nn.Module):
    """Pooled vector -> 1x1 reduction (linear), BN, ReLU: the embedding the losses and the gallery use."""

    def __init__(self, cin: int, dim: int, num_classes: int) -> None:
        super().__init__()
        self.reduce = nn.Sequential(nn.Linear(cin, dim, bias=False), nn.BatchNorm1d(dim), nn.ReLU(inplace=True))
        self.classifier = nn.Linear(dim, num_classes)

    def forward(self, pooled: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        emb = self.reduce(pooled)
        return emb, self.classifier(emb)


class AttentionMask(nn.Module):
    """A = sigmoid of a two-layer conv head: one weight per position of the dropping branch's map."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        hidden = max(16, channels // 8)
        self.head = nn.Sequential(nn.Conv2d(channels, hidden, 1, bias=False), nn.BatchNorm2d(hidden),
                                  nn.ReLU(inplace=True), nn.Conv2d(hidden, 1, 3, padding=1))
        nn.init.constant_(self.head[-1].bias, 1.0)  # start near A ~ 0.73: no feature is suppressed at first

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.head(x))


def adl_drop_mask(att: torch.Tensor, gamma: float, max_ratio: float) -> torch.Tensor:
    """1 where kept, 0 on each image's most-attended positions (A >= gamma * max A), at most
    ``max_ratio`` of them (the top ones) so a flat map does not drop the whole image."""
    flat = att.detach().flatten(1)
    n = flat.shape[1]
    k = max(1, round(max_ratio * n))
    top = torch.zeros_like(flat, dtype=torch.bool).scatter_(1, flat.topk(k, dim=1).indices, True)
    drop = top & (flat >= gamma * flat.max(dim=1, keepdim=True).values)
    return (~drop).float().view_as(att)


class BDBNet(nn.Module):
    def __init__(self, config: ReidConfig) -> None:
        super().__init__()
        if config.drop not in DROPS:
            raise ValueError(f"unknown drop {config.drop!r} ({', '.join(DROPS)})")
        self.config = config
        self.backbone = build_backbone(config.backbone, config.light_width)
        c = self.backbone.out_channels
        self.global_branch = _Embed(c, config.global_dim, config.num_classes)
        if config.drop != "none":
            self.bottleneck = Bottleneck(c, c // 4)
            self.drop_branch = _Embed(c, config.drop_dim, config.num_classes)
        if config.drop == "attention":
            self.attention = AttentionMask(c)
        self._init()

    def _init(self) -> None:
        for m in self.modules():
            if isinstance(m, nn.Conv2d) and m.out_channels > 1:
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.Linear):
                nn.init.normal_(m.weight, std=0.01 if m.out_features == self.config.num_classes else 0.05)
                if m.bias is not None:
                    nn.init.zeros_(m.bias)

    def _batch_drop(self, x: torch.Tensor) -> torch.Tensor:
        h = x.shape[2]
        rh = max(1, round(self.config.drop_ratio * h))
        top = int(torch.randint(0, h - rh + 1, (1,)))
        mask = x.new_ones(1, 1, h, x.shape[3])
        mask[:, :, top:top + rh, :] = 0
        return x * mask

    def _attention_mask(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        att = self.attention(x)
        if self.training and float(torch.rand(())) < self.config.drop_prob:
            return x * adl_drop_mask(att, self.config.gamma, self.config.drop_ratio), att
        return x * att, att

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor | list[torch.Tensor]]:
        """Training: per-branch embeddings and logits (lists, global first). Always: ``feature``,
        the concatenated embeddings (not normalised); attention variant also ``attention``."""
        fmap = self.backbone(x)
        g_emb, g_logits = self.global_branch(F.adaptive_avg_pool2d(fmap, 1).flatten(1))
        out: dict[str, torch.Tensor | list[torch.Tensor]] = {"embeddings": [g_emb], "logits": [g_logits]}
        if self.config.drop != "none":
            d = self.bottleneck(fmap)
            if self.config.drop == "batch":
                d = self._batch_drop(d) if self.training else d
            else:
                d, att = self._attention_mask(d)
                out["attention"] = att
            d_emb, d_logits = self.drop_branch(F.adaptive_max_pool2d(d, 1).flatten(1))
            out["embeddings"].append(d_emb)
            out["logits"].append(d_logits)
        out["feature"] = torch.cat(out["embeddings"], dim=1)
        return out
