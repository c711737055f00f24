"""SiamRPN++ pieces: feature sizes, anchors and their targets, batched per-track correlation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from surround_reid_ros.core.tracking.anchors import (
    SCORE_SIZE,
    AnchorTarget,
    anchor_grid,
    anchor_shapes,
    decode,
    encode,
)
from surround_reid_ros.core.tracking.backbone import LightBackbone, ResNet50Backbone
from surround_reid_ros.core.tracking.head import xcorr_depthwise
from surround_reid_ros.core.tracking.model import ModelConfig, SiamRPNPP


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


def test_crop_square_centres_and_pads_with_the_mean() -> None:
    from surround_reid_ros.core.tracking.siamrpn_tracker import crop_square

    image = np.zeros((100, 200, 3), np.uint8)
    image[40:60, 90:110] = 255  # a white square centred at (99.5, 49.5)
    mean = np.array([10.0, 20.0, 30.0])
    crop = crop_square(image, (99.5, 49.5), 40.0, 127, mean)
    assert crop.shape == (127, 127, 3)
    assert (crop[63, 63] == 255).all()  # the centre of the crop is the centre of the square
    assert (crop[63, 20] == 0).all()  # image, outside the square
    edge = crop_square(image, (5.0, 5.0), 60.0, 127, mean)
    assert tuple(edge[2, 2]) == (10, 20, 30)  # outside the image: the mean colour


def test_tracking_step_follows_the_score_map() -> None:
    """With a score map peaked at an offset, the tracker moves the box there (no learning involved)."""
    from surround_reid_ros.core.tracking.anchors import anchor_grid
    from surround_reid_ros.core.tracking.siamrpn_tracker import SiamRPNTracker, TrackState

    class Oracle(SiamRPNPP):
        """Scores the anchor 3 cells right and 2 cells down, regressing to the anchor itself."""

        def track(self, kernels, x):
            n = x.shape[0]
            cls = torch.zeros(n, 2, 5, 25, 25)
            cls[:, 1, 2, 12 + 2, 12 + 3] = 20.0  # 1:1 anchor
            loc = torch.zeros(n, 4, 5, 25, 25)
            return cls.reshape(n, 10, 25, 25), loc.reshape(n, 20, 25, 25)

    tracker = SiamRPNTracker(Oracle(ModelConfig()))
    image = np.zeros((720, 1280, 3), np.uint8)
    state = TrackState(np.array([600.0, 300.0]), np.array([64.0, 64.0]), [torch.zeros(1, 64, 5, 5)] * 6)
    boxes, scores = tracker.track(image, [state])
    s_z = np.sqrt((64 + 64) * (64 + 64))  # context 0.5: (w + p)(h + p), p = 64
    scale = 127 / s_z
    assert anchor_grid().shape == (5, 25, 25, 4)
    assert state.centre == pytest.approx([600 + 3 * 8 / scale, 300 + 2 * 8 / scale])
    assert scores[0] > 0.99 and boxes.shape == (1, 4)


def test_folding_batch_norm_keeps_the_function() -> None:
    import copy

    from surround_reid_ros.core.tracking.model import fold_batchnorm

    torch.manual_seed(0)
    model = SiamRPNPP(ModelConfig()).eval()
    for m in model.modules():
        if isinstance(m, torch.nn.BatchNorm2d):  # non-trivial statistics
            m.running_mean.uniform_(-1, 1)
            m.running_var.uniform_(0.5, 2)
            m.weight.data.uniform_(0.5, 1.5)
            m.bias.data.uniform_(-1, 1)
    folded = fold_batchnorm(copy.deepcopy(model)).eval()
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in folded.modules())
    z, x = torch.rand(2, 3, 127, 127) * 255, torch.rand(2, 3, 255, 255) * 255
    with torch.no_grad():
        for a, b in zip(model(z, x), folded(z, x), strict=True):
            assert torch.allclose(a, b, atol=1e-4, rtol=1e-4)


def test_bench_tracker_reports_every_stage_and_the_memory_batched_against_the_loop() -> None:
    from surround_reid_ros.lab.experiments.bench_tracker import STAGES, bench_tracker

    text = bench_tracker(("light",), (1, 3), frames=1, device="cpu", threads=1)
    lines = text.splitlines()
    rows = [line.split() for line in lines[2:-1]]
    assert [(r[0], r[1], r[2]) for r in rows] == [("light", "1", "loop"), ("light", "1", "batched"),
                                                  ("light", "3", "loop"), ("light", "3", "batched")]
    for r in rows:
        stages = [float(v) for v in r[3:3 + len(STAGES)]]
        assert all(v >= 0 for v in stages) and abs(sum(stages) - float(r[3 + len(STAGES)])) < 0.3
        assert len(r) == (11 if r[2] == "loop" else 13)  # loop rows leave the two ratios blank
    peak, time_ratio, memory_ratio = rows[3][-3:]
    assert float(time_ratio) > 0
    if peak != "n/a":  # Linux: a frame's activations are resident memory it adds
        assert float(peak) > 0 and float(memory_ratio) > 0
    assert lines[-1].startswith("network resident after loading") and "light" in lines[-1]
