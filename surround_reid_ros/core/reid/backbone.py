"""Re-ID backbones with BDB's "last stride 1" (the last stage keeps the resolution), one feature map out.

- ``ResNet50Reid``: the standard ResNet-50 (torchvision layout: 7x7 stem, max pool, layers of
  3/4/6/3 bottlenecks) with layer4 at stride 1, 2048 channels; the fidelity option (no
  pretrained weights offline, so it is trained from scratch like the light one).
- ``LightReid``: a plain VGG-style stack of 3x3 conv-BN-ReLU layers for the 2-core CPU,
  overall stride 8.

The ResNet-50 reuses the tracker's bottleneck block (``tracking.backbone``).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from surround_reid_ros.core.tracking.backbone import Bottleneck

# Width presets of the light backbone: (stage1, stage2, stage3, out). "1.0" is the shipped one.
# Chosen by measurement (64 px crops, one core each, attention-BDB, mAP on the test split): an
# inverted-residual (MobileNetV2-style) backbone reached 0.048 after 6 minutes (0.34 s a step),
# this plain one 0.138 after 4 (0.42 s a step): trained from scratch, narrow depthwise stages
# learn far slower than full 3x3 convolutions.
LIGHT_WIDTHS: dict[str, tuple[int, ...]] = {
    "0.5": (16, 24, 48, 64),
    "1.0": (32, 48, 96, 128),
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
    """Four stages of two 3x3 conv-BN-ReLU layers; strides 2, 2, 2, 1 (the last stage keeps the
    resolution, as BDB's last stride 1 does): 8 x 8 maps for a 64 px crop."""

    def __init__(self, widths: Sequence[int] = LIGHT_WIDTHS["1.0"]) -> None:
        super().__init__()
        self.out_channels = widths[-1]
        layers: list[nn.Module] = []
        cin = 3
        for i, w in enumerate(widths):
            layers += _conv_bn_relu(cin, w, 2 if i < 3 else 1) + _conv_bn_relu(w, w, 1)
            cin = w
        self.body = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.body(x)


def _conv_bn_relu(cin: int, cout: int, stride: int) -> list[nn.Module]:
    return [nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]


def build_backbone(name: str, light_width: str = "1.0") -> nn.Module:
    if name == "resnet50":
        return ResNet50Reid()
    if name == "light":
        return LightReid(LIGHT_WIDTHS[light_width])
    raise ValueError(f"unknown re-ID backbone {name!r} (light or resnet50)")
