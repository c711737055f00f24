"""The RPN head: depthwise cross-correlation per level and a learned weighted sum of the levels.

The template side of each level (``conv_kernel``) runs once per template and is stored
with the track; per frame only the search side runs, for all tracks in one batch.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812
from torch import nn


def xcorr_depthwise(search: torch.Tensor, kernel: torch.Tensor) -> torch.Tensor:
    """Per-sample, per-channel correlation: (B, C, H, W) * (B, C, h, w) -> (B, C, H-h+1, W-w+1)."""
    b, c = kernel.shape[:2]
    # grouped convolution over the folded batch: plain contiguous memory is ~5x faster here than
    # the channels-last layout the rest of the network runs in
    search, kernel = search.contiguous(), kernel.contiguous()
    out = F.conv2d(search.reshape(1, b * c, *search.shape[2:]), kernel.reshape(b * c, 1, *kernel.shape[2:]),
                   groups=b * c)
    return out.reshape(b, c, *out.shape[2:])


def _conv_bn_relu(cin: int, cout: int, separable: bool) -> nn.Sequential:
    if separable:  # depthwise 3x3 + pointwise: the CPU configuration
        return nn.Sequential(nn.Conv2d(cin, cin, 3, groups=cin, bias=False), nn.BatchNorm2d(cin),
                             nn.Conv2d(cin, cout, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))
    return nn.Sequential(nn.Conv2d(cin, cout, 3, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class DepthwiseXCorr(nn.Module):
    def __init__(self, channels: int, hidden: int, out_channels: int, separable: bool = False) -> None:
        super().__init__()
        self.conv_kernel = _conv_bn_relu(channels, hidden, separable)
        self.conv_search = _conv_bn_relu(channels, hidden, separable)
        self.head = nn.Sequential(nn.Conv2d(hidden, hidden, 1, bias=False), nn.BatchNorm2d(hidden),
                                  nn.ReLU(inplace=True), nn.Conv2d(hidden, out_channels, 1))

    def forward(self, kernel: torch.Tensor, search: torch.Tensor) -> torch.Tensor:
        return self.head(xcorr_depthwise(self.conv_search(search), kernel))


class DepthwiseRPN(nn.Module):
    def __init__(self, anchors: int, channels: int, hidden: int, separable: bool = False) -> None:
        super().__init__()
        self.cls = DepthwiseXCorr(channels, hidden, 2 * anchors, separable)
        self.loc = DepthwiseXCorr(channels, hidden, 4 * anchors, separable)


class MultiRPN(nn.Module):
    """One DepthwiseRPN per level; scores and boxes are softmax-weighted sums over the levels."""

    def __init__(self, anchors: int, channels: int, levels: int, hidden: int, separable: bool = False) -> None:
        super().__init__()
        self.rpns = nn.ModuleList(DepthwiseRPN(anchors, channels, hidden, separable) for _ in range(levels))
        self.cls_weight = nn.Parameter(torch.ones(levels))
        self.loc_weight = nn.Parameter(torch.ones(levels))

    def kernels(self, template_features: list[torch.Tensor]) -> list[torch.Tensor]:
        """The template side of every level: [cls_0, loc_0, cls_1, loc_1, ...] (B, hidden, 5, 5)."""
        out = []
        for rpn, z in zip(self.rpns, template_features, strict=True):
            out += [rpn.cls.conv_kernel(z), rpn.loc.conv_kernel(z)]
        return out

    def forward(self, kernels: list[torch.Tensor], search_features: list[torch.Tensor]) -> tuple[torch.Tensor,
                                                                                                 torch.Tensor]:
        cls_w, loc_w = F.softmax(self.cls_weight, 0), F.softmax(self.loc_weight, 0)
        cls = loc = 0
        for i, (rpn, x) in enumerate(zip(self.rpns, search_features, strict=True)):
            cls = cls + cls_w[i] * rpn.cls(kernels[2 * i], x)
            loc = loc + loc_w[i] * rpn.loc(kernels[2 * i + 1], x)
        return cls, loc
