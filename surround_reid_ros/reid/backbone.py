"""Re-ID backbones: overall stride 16 (BDB's "last stride 1"), one feature map out.

- ``ResNet50Reid``: the standard ResNet-50 (torchvision layout: 7x7 stem, max pool, layers of
  3/4/6/3 bottlenecks) with layer4 at stride 1, 2048 channels; the fidelity option (no
  pretrained weights offline, so it is trained from scratch like the light one).
- ``LightReid``: inverted-residual (MobileNetV2-style) stages for the 2-core CPU: strides
  2 (stem), 1, 2, 2, 2, then a stride-1 stage and a 1x1 conv to ``out_channels``.

Both reuse the tracker's blocks (``tracking.backbone``) rather than defining their own.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from surround_reid_ros.tracking.backbone import Bottleneck, InvertedResidual

# Width presets of the light backbone: (stem, stage1..stage5, out). "0.5" is the shipped one:
# per training step (64 crops of 128 px) it takes half the time of "1.0" (0.62 vs 1.19 s on
# 2 idle cores), and short runs did not separate their accuracy, so under a fixed wall-clock
# budget the narrower network sees twice the batches.
LIGHT_WIDTHS: dict[str, tuple[int, ...]] = {
    "0.5": (8, 12, 16, 32, 48, 64, 128),
    "1.0": (16, 24, 32, 64, 96, 128, 256),
}


class ResNet50Reid(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.out_channels = 2048
        self.inplanes = 64
        self.stem = nn.Sequential(nn.Conv2d(3, 64, 7, stride=2, padding=3, bias=False), nn.BatchNorm2d(64),
                                  nn.ReLU(inplace=True), nn.MaxPool2d(3, stride=2, padding=1))
        self.layer1 = self._layer(64, 3)
        self.layer2 = self._layer(128, 4, stride=2)
        self.layer3 = self._layer(256, 6, stride=2)
        self.layer4 = self._layer(512, 3, stride=1)  # last stride 1: 8 x 8 maps for a 128 input

    def _layer(self, planes: int, blocks: int, stride: int = 1) -> nn.Sequential:
        downsample = None
        if stride != 1 or self.inplanes != planes * Bottleneck.expansion:
            downsample = nn.Sequential(nn.Conv2d(self.inplanes, planes * 4, 1, stride=stride, bias=False),
                                       nn.BatchNorm2d(planes * 4))
        layers = [_StridedBottleneck(self.inplanes, planes, stride, downsample)]
        self.inplanes = planes * 4
        layers += [Bottleneck(self.inplanes, planes) for _ in range(1, blocks)]
        return nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layer4(self.layer3(self.layer2(self.layer1(self.stem(x)))))


class _StridedBottleneck(Bottleneck):
    """The tracker's Bottleneck shrinks without padding at stride 2 (pysot); torchvision pads by 1,
    which keeps even sizes (128 -> 64 -> 32 -> 16 -> 8) so a 1x1 strided shortcut matches."""

    def __init__(self, inplanes: int, planes: int, stride: int, downsample: nn.Module | None) -> None:
        super().__init__(inplanes, planes, stride, 1, downsample)
        if stride != 1:
            self.conv2.padding = (1, 1)


class LightReid(nn.Module):
    def __init__(self, widths: Sequence[int] = LIGHT_WIDTHS["0.5"], expand: int = 4) -> None:
        super().__init__()
        w0, w1, w2, w3, w4, w5, out = widths
        self.out_channels = out

        def stage(cin: int, cout: int, n: int, stride: int) -> list[nn.Module]:
            return [_PaddedIR(cin, cout, stride, expand)] + [InvertedResidual(cout, cout, expand=expand)
                                                            for _ in range(n - 1)]

        self.stem = nn.Sequential(nn.Conv2d(3, w0, 3, stride=2, padding=1, bias=False), nn.BatchNorm2d(w0),
                                  nn.ReLU6(inplace=True))
        self.body = nn.Sequential(*stage(w0, w1, 1, 1), *stage(w1, w2, 2, 2), *stage(w2, w3, 3, 2),
                                  *stage(w3, w4, 3, 2), *stage(w4, w5, 2, 1))
        self.head = nn.Sequential(nn.Conv2d(w5, out, 1, bias=False), nn.BatchNorm2d(out), nn.ReLU6(inplace=True))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.body(self.stem(x)))


class _PaddedIR(InvertedResidual):
    """The tracker's InvertedResidual does not pad at stride 2 (pysot sizes); pad by 1 here for even sizes."""

    def __init__(self, cin: int, cout: int, stride: int, expand: int) -> None:
        super().__init__(cin, cout, stride=stride, expand=expand)
        self.block[3].padding = (1, 1)


def build_backbone(name: str, light_width: str = "0.5") -> nn.Module:
    if name == "resnet50":
        return ResNet50Reid()
    if name == "light":
        return LightReid(LIGHT_WIDTHS[light_width])
    raise ValueError(f"unknown re-ID backbone {name!r} (light or resnet50)")
