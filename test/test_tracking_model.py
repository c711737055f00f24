"""SiamRPN++ pieces: feature sizes, anchors and their targets, batched per-track correlation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from surround_reid_ros.tracking.anchors import (
    SCORE_SIZE,
    AnchorTarget,
    anchor_grid,
    anchor_shapes,
    decode,
    encode,
)
from surround_reid_ros.tracking.backbone import LightBackbone, ResNet50Backbone
from surround_reid_ros.tracking.head import xcorr_depthwise
from surround_reid_ros.tracking.model import ModelConfig, SiamRPNPP


def test_anchor_shapes_and_grid() -> None:
    shapes = anchor_shapes()
    assert shapes.tolist() == [[104, 32], [88, 40], [64, 64], [40, 80], [32, 96]]  # int sides, as pysot
    grid = anchor_grid()
    assert SCORE_SIZE == 25 and grid.shape == (5, 25, 25, 4)
    assert grid[0, 12, 12, 0] == 127 and grid[0, 0, 0, 0] == 127 - 12 * 8  # centred on the search crop


def test_encode_decode_round_trip() -> None:
    grid = anchor_grid()
    box = np.array([130.0, 120.0, 70.0, 40.0])
    assert np.allclose(decode(grid, encode(grid, box)), box)


def test_anchor_targets() -> None:
    rng = np.random.default_rng(0)
    grid = anchor_grid()
    labels, _deltas, weights, iou = AnchorTarget()(grid, np.array([127.0, 127.0, 64.0, 64.0]), False, rng)
    assert 0 < (labels == 1).sum() <= 16 and (labels == 0).sum() <= 64 - (labels == 1).sum()
    assert (iou[labels == 1] > 0.6).all() and (iou[labels == 0] < 0.3).all()
    assert np.isclose(weights.sum(), 1.0)
    labels, _, weights, _ = AnchorTarget()(grid, np.array([127.0, 127.0, 64.0, 64.0]), True, rng)
    assert (labels == 1).sum() == 0 and (labels == 0).sum() == 16 and weights.sum() == 0


@pytest.mark.parametrize("backbone", [LightBackbone(), ResNet50Backbone()], ids=["light", "resnet50"])
def test_backbones_give_three_stride_8_levels(backbone) -> None:
    with torch.no_grad():
        z = backbone(torch.zeros(1, 3, 127, 127))
        x = backbone(torch.zeros(1, 3, 255, 255))
    assert [f.shape[-1] for f in z] == [15, 15, 15] and [f.shape[-1] for f in x] == [31, 31, 31]
    assert tuple(f.shape[1] for f in z) == backbone.out_channels


def test_model_scores_a_25x25_map_per_track() -> None:
    model = SiamRPNPP(ModelConfig()).eval()
    with torch.no_grad():
        kernels = model.template(torch.rand(3, 3, 127, 127))
        cls, loc = model.track(kernels, torch.rand(3, 3, 255, 255))
    assert cls.shape == (3, 10, 25, 25) and loc.shape == (3, 20, 25, 25)
    # light weights: a few MB at most
    assert sum(p.numel() for p in model.parameters()) * 4 < 4e6


def test_batched_correlation_keeps_tracks_apart() -> None:
    """Each search crop is correlated with its own track's kernel only."""
    torch.manual_seed(0)
    x, k = torch.rand(4, 6, 11, 11), torch.rand(4, 6, 3, 3)
    batched = xcorr_depthwise(x, k)
    for i in range(4):
        alone = xcorr_depthwise(x[i:i + 1], k[i:i + 1])
        assert torch.allclose(batched[i:i + 1], alone, atol=1e-6)
    assert not torch.allclose(batched[0], xcorr_depthwise(x[0:1], k[1:2])[0])


def test_unknown_backbone() -> None:
    with pytest.raises(ValueError):
        SiamRPNPP(ModelConfig(backbone="vgg"))
