"""Backbones that give three feature levels at stride 8 (the later ones dilated), as SiamRPN++ needs.

- ``ResNet50Backbone``: pysot's dilated ResNet-50 (layer2 at stride 8, layer3 and layer4
  at stride 8 with dilation 2 and 4), outputs of layer2/3/4 (512, 1024, 2048 channels).
- ``LightBackbone``: inverted-residual (MobileNetV2-style) blocks with the same strides,
  paddings and dilations, so a 127 template gives 15 x 15 features and a 255 search
  region 31 x 31, at a small fraction of ResNet-50's cost (for the CPU).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn


class Bottleneck(nn.Module):
    expansion = 4

    def __init__(self, inplanes: int, planes: int, stride: int = 1, dilation: int = 1,
                 downsample: nn.Module | None = None) -> None:
        super().__init__()
        padding = 2 - stride  # stride 2 blocks shrink without padding, as in pysot
        if downsample is not None and dilation > 1:
            dilation //= 2
            padding = dilation
        if dilation > 1:
            padding = dilation
        self.conv1 = nn.Conv2d(inplanes, planes, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.conv2 = nn.Conv2d(planes, planes, 3, stride=stride, padding=padding, dilation=dilation, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.conv3 = nn.Conv2d(planes, planes * 4, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(planes * 4)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = downsample

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        return self.relu(out + identity)


class ResNet50Backbone(nn.Module):
    out_channels = (512, 1024, 2048)

    def __init__(self) -> None:
        super().__init__()
        self.inplanes = 64
        self.stem = nn.Sequential(nn.Conv2d(3, 64, 7, stride=2, padding=0, bias=False), nn.BatchNorm2d(64),
                                  nn.ReLU(inplace=True), nn.MaxPool2d(3, stride=2, padding=1))
        self.layer1 = self._layer(64, 3)
        self.layer2 = self._layer(128, 4, stride=2)
        self.layer3 = self._layer(256, 6, dilation=2)
        self.layer4 = self._layer(512, 3, dilation=4)

    def _layer(self, planes: int, blocks: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
        downsample = None
        if stride != 1 or self.inplanes != planes * 4:
            if stride == 1 and dilation == 1:
                conv = nn.Conv2d(self.inplanes, planes * 4, 1, stride=stride, bias=False)
            else:
                dd, pad = (dilation // 2, dilation // 2) if dilation > 1 else (1, 0)
                conv = nn.Conv2d(self.inplanes, planes * 4, 3, stride=stride, padding=pad, dilation=dd, bias=False)
            downsample = nn.Sequential(conv, nn.BatchNorm2d(planes * 4))
        layers = [Bottleneck(self.inplanes, planes, stride, dilation, downsample)]
        self.inplanes = planes * 4
        layers += [Bottleneck(self.inplanes, planes, dilation=dilation) for _ in range(1, blocks)]
        return nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        x = self.layer1(self.stem(x))
        p2 = self.layer2(x)
        p3 = self.layer3(p2)
        p4 = self.layer4(p3)
        return [p2, p3, p4]


class InvertedResidual(nn.Module):
    """1x1 expand, 3x3 depthwise (strided or dilated), 1x1 project; residual when shapes allow."""

    def __init__(self, cin: int, cout: int, stride: int = 1, dilation: int = 1, expand: int = 3) -> None:
        super().__init__()
        hidden = cin * expand
        padding = 0 if stride == 2 else dilation
        self.block = nn.Sequential(
            nn.Conv2d(cin, hidden, 1, bias=False), nn.BatchNorm2d(hidden), nn.ReLU6(inplace=True),
            nn.Conv2d(hidden, hidden, 3, stride=stride, padding=padding, dilation=dilation, groups=hidden,
                      bias=False),
            nn.BatchNorm2d(hidden), nn.ReLU6(inplace=True),
            nn.Conv2d(hidden, cout, 1, bias=False), nn.BatchNorm2d(cout),
        )
        self.residual = stride == 1 and cin == cout

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.block(x)
        return x + out if self.residual else out


class LightBackbone(nn.Module):
    """Stride 2, 2 (stem), 2 (stage b), then dilated stages c (x2) and d (x4); outputs b, c, d."""

    def __init__(self, widths: Sequence[int] = (12, 16, 32, 48, 64), expand: int = 3) -> None:
        super().__init__()
        w0, w1, w2, w3, w4 = widths
        self.out_channels = (w2, w3, w4)
        self.stem = nn.Sequential(
            nn.Conv2d(3, w0, 3, stride=2, padding=0, bias=False), nn.BatchNorm2d(w0), nn.ReLU6(inplace=True),
            nn.Conv2d(w0, w0, 3, stride=2, padding=0, groups=w0, bias=False), nn.BatchNorm2d(w0),
            nn.ReLU6(inplace=True), nn.Conv2d(w0, w1, 1, bias=False), nn.BatchNorm2d(w1), nn.ReLU6(inplace=True),
        )
        self.stage_a = InvertedResidual(w1, w1, expand=expand)
        self.stage_b = nn.Sequential(InvertedResidual(w1, w2, stride=2, expand=expand),
                                     InvertedResidual(w2, w2, expand=expand))
        self.stage_c = nn.Sequential(InvertedResidual(w2, w3, dilation=2, expand=expand),
                                     InvertedResidual(w3, w3, dilation=2, expand=expand))
        self.stage_d = nn.Sequential(InvertedResidual(w3, w4, dilation=4, expand=expand),
                                     InvertedResidual(w4, w4, dilation=4, expand=expand))

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        b = self.stage_b(self.stage_a(self.stem(x)))
        c = self.stage_c(b)
        d = self.stage_d(c)
        return [b, c, d]
