"""Adjust layers: a 1x1 convolution per level to a common width, and the 7 x 7 centre crop of
template features (pysot's AdjustAllLayer)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

TEMPLATE_CROP = 7


class AdjustLayer(nn.Module):
    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.down = nn.Sequential(nn.Conv2d(cin, cout, 1, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.down(x)
        if x.size(3) < 20:  # template features (15 x 15): keep the centre 7 x 7
            left = (x.size(3) - TEMPLATE_CROP) // 2
            x = x[:, :, left:left + TEMPLATE_CROP, left:left + TEMPLATE_CROP]
        return x


class AdjustAllLayer(nn.Module):
    def __init__(self, in_channels: Sequence[int], out_channels: int) -> None:
        super().__init__()
        self.layers = nn.ModuleList(AdjustLayer(c, out_channels) for c in in_channels)

    def forward(self, features: Sequence[torch.Tensor]) -> list[torch.Tensor]:
        return [layer(f) for layer, f in zip(self.layers, features, strict=True)]
