"""SiamRPN++ (Li et al., CVPR 2019) as pysot lays it out: backbone -> neck -> multi-level RPN.

``template(z)`` turns exemplar crops into per-track kernels (kept by each track);
``track(kernels, x)`` scores a batch of search crops against their own kernels in one pass.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

from surround_reid_ros.core.tracking.anchors import RATIOS, SCALES
from surround_reid_ros.core.tracking.backbone import LightBackbone, ResNet50Backbone
from surround_reid_ros.core.tracking.head import MultiRPN
from surround_reid_ros.core.tracking.neck import AdjustAllLayer


@dataclass(frozen=True)
class ModelConfig:
    backbone: str = "light"  # "light" or "resnet50"
    neck_channels: int = 64
    head_hidden: int = 64
    separable_head: bool = True
    light_widths: tuple[int, ...] = (12, 16, 32, 48, 64)

    @classmethod
    def resnet50(cls) -> ModelConfig:
        """The paper's configuration (pysot siamrpn_r50_l234_dwxcorr: 256 channels, full 3x3 heads)."""
        return cls(backbone="resnet50", neck_channels=256, head_hidden=256, separable_head=False)

    def to_dict(self) -> dict:
        return asdict(self)


class SiamRPNPP(nn.Module):
    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        self.config = config = config or ModelConfig()
        if config.backbone == "resnet50":
            self.backbone = ResNet50Backbone()
        elif config.backbone == "light":
            self.backbone = LightBackbone(config.light_widths)
        else:
            raise ValueError(f"unknown backbone {config.backbone!r} (light or resnet50)")
        self.neck = AdjustAllLayer(self.backbone.out_channels, config.neck_channels)
        self.anchor_num = len(RATIOS) * len(SCALES)
        self.rpn = MultiRPN(self.anchor_num, config.neck_channels, 3, config.head_hidden, config.separable_head)

    def template(self, z: torch.Tensor) -> list[torch.Tensor]:
        """(B, 3, 127, 127) exemplar crops -> per-level kernels for ``track``."""
        return self.rpn.kernels(self.neck(self.backbone(z)))

    def track(self, kernels: list[torch.Tensor], x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, 3, 255, 255) search crops, with the B tracks' kernels -> cls (B, 2A, 25, 25), loc (B, 4A, 25, 25)."""
        return self.rpn(kernels, self.neck(self.backbone(x)))

    def forward(self, z: torch.Tensor, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.track(self.template(z), x)


def fold_batchnorm(module: nn.Module) -> nn.Module:
    """Fold every Conv2d -> BatchNorm2d pair inside nn.Sequential containers into the convolution
    (inference only: the result computes the same function with one layer less per pair)."""
    for child in module.children():
        fold_batchnorm(child)
    if isinstance(module, nn.Sequential):
        layers = list(module)
        for i in range(len(layers) - 1):
            conv, bn = layers[i], layers[i + 1]
            if isinstance(conv, nn.Conv2d) and isinstance(bn, nn.BatchNorm2d):
                scale = bn.weight.detach() / torch.sqrt(bn.running_var + bn.eps)
                fused = nn.Conv2d(conv.in_channels, conv.out_channels, conv.kernel_size, conv.stride, conv.padding,
                                  conv.dilation, conv.groups, bias=True)
                fused.weight.data = conv.weight.detach() * scale.reshape(-1, 1, 1, 1)
                bias = conv.bias.detach() if conv.bias is not None else torch.zeros_like(bn.running_mean)
                fused.bias.data = (bias - bn.running_mean) * scale + bn.bias.detach()
                module[i] = fused
                module[i + 1] = nn.Identity()
    return module
