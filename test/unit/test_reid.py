"""Re-ID network, losses, sampler, metrics and the feature extractor (fast: tiny inputs, no benchmark needed)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from surround_reid_ros.core.errors import UserError
from surround_reid_ros.core.reid.extractor import FeatureExtractor
from surround_reid_ros.core.reid.model import BDBNet, ReidConfig, adl_drop_mask
from surround_reid_ros.core.reid.preprocess import preprocess_crop
from surround_reid_ros.core.reid.weights import BASELINE, SHIPPED
from surround_reid_ros.lab.evaluation.reid import evaluate_distances, evaluate_features, select_queries
from surround_reid_ros.lab.training.reid.data import PKSampler, load_reid_crops
from surround_reid_ros.lab.training.reid.losses import batch_hard_triplet, smoothed_cross_entropy


@pytest.fixture(autouse=True)
def _one_thread():
    """Tiny tensors: one thread is as fast, and not slowed down by another process on the second core."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.mark.parametrize("drop", ["none", "batch", "attention"])
def test_variant_shapes_train_and_eval(drop: str) -> None:
    torch.manual_seed(0)
    cfg = ReidConfig(light_width="0.5", drop=drop, num_classes=5, size=64)
    model = BDBNet(cfg)
    x = torch.randn(8, 3, 64, 64)
    out = model.train()(x)
    branches = 1 if drop == "none" else 2
    assert len(out["embeddings"]) == len(out["logits"]) == branches
    assert all(logit.shape == (8, 5) for logit in out["logits"])
    assert out["embeddings"][0].shape == (8, 512)
    assert out["feature"].shape == (8, cfg.feature_dim) == (8, 512 if drop == "none" else 1536)
    with torch.no_grad():
        again = model.eval()(x)
        assert again["feature"].shape == (8, cfg.feature_dim)
        assert torch.equal(again["feature"], model(x)["feature"])  # no random drop at inference
    if drop == "attention":
        att = again["attention"]
        assert att.shape == (8, 1, 8, 8) and bool(((att > 0) & (att < 1)).all())


def test_resnet50_backbone_shape() -> None:
    model = BDBNet(ReidConfig(backbone="resnet50", drop="batch", num_classes=3)).eval()
    with torch.no_grad():
        fmap = model.backbone(torch.randn(1, 3, 128, 128))
        assert fmap.shape == (1, 2048, 8, 8)  # stride 16: layer4 at stride 1
        assert model(torch.randn(2, 3, 128, 128))["feature"].shape == (2, 1536)


def test_batch_drop_zeroes_one_full_width_strip_for_the_whole_batch() -> None:
    model = BDBNet(ReidConfig(light_width="0.5", drop="batch", num_classes=2, size=64)).train()
    out = model._batch_drop(torch.ones(3, 4, 10, 6))
    zero_rows = (out == 0).all(dim=3).all(dim=1)  # (batch, rows)
    assert torch.equal(zero_rows[0], zero_rows[1]) and torch.equal(zero_rows[0], zero_rows[2])
    rows = torch.nonzero(zero_rows[0]).flatten()
    assert len(rows) == 3 and int(rows[-1] - rows[0]) == 2  # 0.3 of the height, contiguous


def test_adl_mask_drops_the_most_attended_positions_capped() -> None:
    att = torch.zeros(2, 1, 2, 5)
    att[0, 0] = torch.tensor([[0.1, 0.2, 0.95, 1.0, 0.3], [0.1, 0.1, 0.1, 0.1, 0.1]])
    att[1] = 0.5  # flat: everything is >= gamma * max, but at most 30 % may go
    keep = adl_drop_mask(att, gamma=0.8, max_ratio=0.3)
    assert keep[0, 0, 0].tolist() == [1, 1, 0, 0, 1] and bool(keep[0, 0, 1].all())
    assert int((keep[1] == 0).sum()) <= 3


def test_batch_hard_soft_margin_triplet_by_hand() -> None:
    x = torch.tensor([[0.0, 0.0], [3.0, 0.0], [0.0, 1.0], [0.0, 5.0]])
    labels = torch.tensor([0, 0, 1, 1])
    # hardest positive / negative distance per anchor
    # a0: ap 3, an min(1, 5) = 1;  a1: ap 3, an min(sqrt 10, sqrt 34) = sqrt 10
    # a2: ap 4, an min(1, sqrt 10) = 1;  a3: ap 4, an min(5, sqrt 34) = 5
    margins = [3 - 1, 3 - math.sqrt(10), 4 - 1, 4 - 5]
    expected = float(np.mean([math.log1p(math.exp(m)) for m in margins]))
    assert float(batch_hard_triplet(x, labels)) == pytest.approx(expected, rel=1e-5)
    unit = torch.nn.functional.normalize(x[1:], dim=1)  # drop the zero vector: normalise the rest by hand
    assert float(batch_hard_triplet(3 * x[1:], labels[1:], normalize=True)) == pytest.approx(
        float(batch_hard_triplet(unit, labels[1:])), rel=1e-5)


def test_label_smoothing_by_hand() -> None:
    logits = torch.tensor([[2.0, 0.0, -1.0]])
    logp = torch.log_softmax(logits, 1)[0]
    expected = -(0.9 + 0.1 / 3) * logp[0] - (0.1 / 3) * (logp[1] + logp[2])
    assert float(smoothed_cross_entropy(logits, torch.tensor([0]), 0.1)) == pytest.approx(float(expected), rel=1e-6)
    assert float(smoothed_cross_entropy(torch.zeros(2, 4), torch.tensor([1, 3]))) == pytest.approx(math.log(4))
    plain = torch.nn.functional.cross_entropy(logits, torch.tensor([0]))
    assert float(smoothed_cross_entropy(logits, torch.tensor([0]), 0.0)) == pytest.approx(float(plain))


def test_pk_sampler_batches() -> None:
    identities = np.array([0] * 5 + [1] * 3 + [2] * 1 + [3] * 6 + [4] * 2 + [5] * 4)
    sampler = PKSampler(identities, p=3, k=4, rng=np.random.default_rng(0))
    assert 2 not in sampler.members  # a single crop gives no positive pair
    seen = set()
    for _ in range(6):
        batch = sampler.batch()
        assert batch.shape == (12,)
        groups = identities[batch].reshape(3, 4)
        assert all(len(set(g)) == 1 for g in groups)  # identity-major, K each
        assert len({g[0] for g in groups}) == 3  # P distinct identities
        five = batch[identities[batch] == 0]
        assert len(five) in (0, 4) and (len(five) == 0 or len(set(five)) == 4)  # no repeats when >= K
        seen |= set(groups[:, 0].tolist())
    assert seen == {0, 1, 3, 4, 5}
    with pytest.raises(ValueError, match="identities"):
        PKSampler(identities, p=6, k=4, rng=np.random.default_rng(0))


def test_map_and_cmc_with_same_camera_exclusion() -> None:
    g_ids = np.array([1, 1, 2, 1, 3])
    g_cams = np.array([0, 1, 1, 2, 0])
    q_ids, q_cams = np.array([1, 2]), np.array([0, 0])
    dist = np.array([[0.1, 0.5, 0.2, 0.9, 0.3],   # gallery 0 (id 1, cam 0) is excluded for query 0
                     [0.4, 0.3, 0.8, 0.2, 0.1]])
    scores = evaluate_distances(dist, q_ids, g_ids, q_cams, g_cams, ranks=(1, 2, 3))
    # query 0 ranking without gallery 0: g2 (0.2, id 2), g4 (0.3, id 3), g1 (0.5, id 1 hit), g3 (0.9, hit)
    ap0 = (1 / 3 + 2 / 4) / 2
    # query 1 ranking: g4, g3, g1, g0, g2 (hit at rank 5)
    ap1 = 1 / 5
    assert scores.queries == 2
    assert scores.mAP == pytest.approx((ap0 + ap1) / 2)
    assert scores.cmc == {1: 0.0, 2: 0.0, 3: 0.5}
    assert scores.ap == pytest.approx([ap0, ap1]) and scores.scored.tolist() == [0, 1]
    # a query whose identity only the query's camera saw is skipped
    alone = evaluate_distances(np.array([[0.1, 0.2]]), np.array([7]), np.array([7, 8]), np.array([0]),
                               np.array([0, 1]))
    assert alone.queries == 0 and math.isnan(alone.mAP)


def test_query_selection_and_feature_evaluation() -> None:
    identities = np.array([0, 0, 0, 0, 1, 1, 1])
    cameras = np.array([0, 0, 0, 1, 0, 1, 1])
    frames = np.array([0, 5, 10, 5, 3, 3, 9])
    q = select_queries(identities, cameras, frames)
    assert q.tolist() == [1, 3, 4, 5]  # the middle frame per (identity, camera)
    features = np.eye(2)[identities] + 0.01 * np.arange(7)[:, None]  # identities perfectly separated
    scores = evaluate_features(features, identities, cameras, frames)
    assert scores.mAP == pytest.approx(1.0) and scores.cmc[1] == 1.0


def test_paired_map_difference_draws_whole_sequences() -> None:
    from surround_reid_ros.lab.evaluation.reid import ReidScores, paired_map_difference

    scored = np.arange(6)
    sequences = np.array([0, 0, 0, 1, 1, 1])
    a = ReidScores(0.6, {}, 6, np.array([0.9, 0.9, 0.9, 0.3, 0.3, 0.3]), scored)
    b = ReidScores(0.4, {}, 6, np.array([0.5, 0.5, 0.5, 0.3, 0.3, 0.3]), scored)
    diff, low, high = paired_map_difference(a, b, sequences, draws=500)
    assert diff == pytest.approx(0.2)
    # the draws hold sequence 0 twice (+0.4), once (+0.2) or never (0): nothing else
    assert low == pytest.approx(0.0) and high == pytest.approx(0.4)
    by_query = paired_map_difference(a, b, np.arange(6), draws=500)  # each query its own group: narrower
    assert by_query[1] > low and by_query[2] < high
    with pytest.raises(ValueError, match="different queries"):
        paired_map_difference(a, ReidScores(0.4, {}, 5, b.ap[:5], scored[:5]), sequences)


def test_attention_on_vehicle_share() -> None:
    from surround_reid_ros.lab.evaluation.reid import attention_on_vehicle

    class Looks(torch.nn.Module):  # an "attention network" that looks at the left half only
        def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
            att = torch.zeros(len(x), 1, 8, 8)
            att[..., :4] = 1
            return {"attention": att}

    images = np.zeros((3, 64, 64, 3), np.uint8)
    masks = np.zeros((3, 64, 64), np.uint8)
    masks[:, :, :16] = 255  # the vehicle: the left quarter
    on, share = attention_on_vehicle(Looks(), images, masks, batch=2)
    assert on == pytest.approx(0.5) and share == pytest.approx(0.25)


def test_preprocess_crop_letterboxes_and_clips() -> None:
    image = np.zeros((100, 200, 3), np.uint8)
    image[40:60, 20:100] = 255  # a 80 x 20 white box
    crop = preprocess_crop(image, (20, 40, 100, 60), size=64)
    assert crop.shape == (64, 64, 3) and crop.dtype == np.uint8
    white_rows = np.flatnonzero((crop[:, 32] > 200).all(axis=1))
    assert len(white_rows) == 16 and crop[0, 32, 0] == 114  # aspect kept, grey padding
    assert preprocess_crop(image, (-50, -50, 10, 10), size=32).shape == (32, 32, 3)  # clipped, still a crop
    assert (preprocess_crop(image, (300, 300, 400, 400), size=32) == 114).all()  # fully outside: padding


def _scene() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A grey road with a red car-like box and a blue one of another shape."""
    rng = np.random.default_rng(0)
    image = np.full((240, 320, 3), 90, np.uint8) + rng.integers(0, 10, (240, 320, 3), dtype=np.uint8)
    image[100:140, 20:120] = (30, 30, 200)
    image[130:140, 30:50] = image[130:140, 90:110] = 20  # wheels
    image[60:120, 200:260] = (200, 120, 40)
    image[70:85, 210:250] = (230, 230, 230)  # a window
    return image, np.array([20, 100, 120, 140], float), np.array([200, 60, 260, 120], float)


@pytest.mark.parametrize(("weights", "drop"), [(SHIPPED, "attention"), (BASELINE, "batch")])
def test_extractor_on_shipped_weights(weights: Path, drop: str) -> None:
    """Both shipped networks: the fusion node's attention-BDBnet and Table 3's plain BDB Baseline."""
    extractor = FeatureExtractor(weights)
    assert extractor.model.config.drop == drop
    image, car, other = _scene()
    jittered = car + np.array([3, -2, 2, 3])
    feats = extractor.extract(image, np.stack([car, jittered, other]))
    assert feats.shape == (3, extractor.dim) and feats.dtype == np.float32 and extractor.dim == 1536
    assert np.allclose(np.linalg.norm(feats, axis=1), 1.0, atol=1e-5)
    d = np.linalg.norm(feats[0] - feats[1:], axis=1)
    assert d[0] < d[1]  # the same vehicle, jittered, is closer than a different one
    crop = extractor.crop(image, car)
    assert crop.shape == (extractor.size, extractor.size, 3)
    assert np.allclose(extractor.embed([crop]), feats[:1], atol=1e-5)  # extract = crop + embed, batched
    assert extractor.extract(image, np.zeros((0, 4))).shape == (0, extractor.dim)


def test_extractor_weights_errors(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="not found"):
        FeatureExtractor(tmp_path / "missing.pt")
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a torch file")
    with pytest.raises(UserError, match="cannot load") as info:
        FeatureExtractor(corrupt)
    assert "\n" not in str(info.value)


def _tiny_cache(path: Path, identities: int = 6, per_id: int = 4, size: int = 64) -> Path:
    """A crop cache in data.py's layout: coloured squares, one colour per identity, over two cameras."""
    rng = np.random.default_rng(0)
    n = identities * per_id
    images = np.lib.format.open_memmap(path / "crops.npy", mode="w+", dtype=np.uint8, shape=(n, size, size, 3))
    entries = []
    for i in range(n):
        ident = i // per_id
        images[i] = rng.integers(0, 30, (size, size, 3)) + np.array([40 * ident, 255 - 40 * ident, 120])
        entries.append([ident, i % 2, i, 0])
    images.flush()
    (path / "index.json").write_text(json.dumps({"identities": [f"s/{i}" for i in range(identities)],
                                                 "sequences": ["s"], "entries": entries}))
    return path


def test_train_saves_half_weights_and_resumes(tmp_path: Path) -> None:
    from surround_reid_ros.core.reid.weights import load_reid_model
    from surround_reid_ros.lab.training.reid.train import TrainConfig, train

    cache = _tiny_cache(tmp_path)
    assert len(load_reid_crops(cache)) == 24
    cfg = TrainConfig(model=ReidConfig(light_width="0.5", drop="attention", size=64), p=3, k=4, iterations=3,
                      log_every=1, minutes=5, threads=1)
    out = tmp_path / "run"
    weights = train(cache, out, cfg, device="cpu", progress=False)
    blob = torch.load(weights, weights_only=False)
    assert all(v.dtype == torch.float16 for v in blob["state_dict"].values() if v.is_floating_point())
    assert not any(".classifier." in k for k in blob["state_dict"])
    log = [json.loads(line) for line in (out / "train_log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in log] == [1, 2, 3] and all(math.isfinite(r["loss"]) for r in log)
    meta = json.loads((out / "config.json").read_text())
    assert {"command", "commit", "machine"} <= set(meta) and meta["steps"] == 3
    cfg.iterations = 4
    train(cache, out, cfg, device="cpu", progress=False)  # resumes at step 3
    assert [json.loads(line)["step"] for line in (out / "train_log.jsonl").read_text().splitlines()][-1] == 4
    model = load_reid_model(weights)
    assert model.config.feature_dim == 1536 and not model.training


def test_train_with_vehicle_masks_teaches_the_attention_where_the_vehicle_is(tmp_path: Path) -> None:
    from surround_reid_ros.lab.training.reid.train import TrainConfig, train

    cache = _tiny_cache(tmp_path)
    cfg = TrainConfig(model=ReidConfig(light_width="0.5", drop="attention", size=64), p=3, k=4, iterations=60,
                      log_every=20, minutes=5, threads=1, mask_weight=1.0, lr=3e-3)
    with pytest.raises(UserError, match="no vehicle masks"):
        train(cache, tmp_path / "run", cfg, device="cpu", progress=False)
    images = np.load(cache / "crops.npy", mmap_mode="r+")
    images[:, :, 32:] = 114  # each crop: its vehicle (a coloured block) on the left, letterbox grey on the right
    images.flush()
    masks = np.zeros((24, 64, 64), np.uint8)
    masks[:, :, :32] = 255
    np.save(cache / "masks.npy", masks)
    cfg.model.drop = "batch"
    with pytest.raises(UserError, match="needs drop 'attention'"):
        train(cache, tmp_path / "run", cfg, device="cpu", progress=False)
    cfg.model.drop = "attention"
    weights = train(cache, tmp_path / "run", cfg, device="cpu", progress=False)
    log = [json.loads(line) for line in (tmp_path / "run" / "train_log.jsonl").read_text().splitlines()]
    assert log[-1]["mask"] < 0.8 * log[0]["mask"]
    from surround_reid_ros.core.reid.preprocess import to_tensor_batch
    from surround_reid_ros.core.reid.weights import load_reid_model

    model = load_reid_model(weights)
    mirrored = np.ascontiguousarray(np.asarray(images[:1])[:, :, ::-1])  # the vehicle now on the right
    with torch.no_grad():
        att = model(to_tensor_batch(mirrored))["attention"][0, 0]
    assert float(att[:, 4:].mean()) > float(att[:, :4].mean()) + 0.1  # it attends to the vehicle, wherever it is


def test_crops_from_a_simulated_bag(tmp_path: Path) -> None:
    from surround_reid_ros.lab.simulation.sequence import simulate_sequence
    from surround_reid_ros.lab.training.reid.data import build_reid_crops, crops_for_split

    bag = tmp_path / "train" / "seq"
    simulate_sequence(bag, "parking_lot", seed=3, duration=0.1, size=(640, 360), progress=False, threads=1)
    crops = build_reid_crops([bag], tmp_path / "cache", every=2, min_visible=0.5, min_side=4, size=32,
                             progress=False)
    assert len(crops) > 0 and crops.images.shape == (len(crops), 32, 32, 3)
    assert set(crops.frames.tolist()) <= {0, 2} and set(crops.cameras.tolist()) <= {0, 1, 2}
    assert all(name.startswith("seq/") for name in crops.identity_names) and crops.sequence_names == ["seq"]
    assert crops.images[:].std() > 0  # decoded pixels, not padding only
    stamp = (tmp_path / "cache" / "crops.npy").stat().st_mtime_ns
    again = crops_for_split(tmp_path, "train", tmp_path / "cache", size=32)  # cached: not rebuilt
    assert np.array_equal(again.identities, crops.identities)
    assert (tmp_path / "cache" / "crops.npy").stat().st_mtime_ns == stamp
    bigger = crops_for_split(tmp_path, "train", tmp_path / "cache", size=48, progress=False)  # other size: rebuilt
    assert len(bigger) > 0 and bigger.images.shape[1:] == (48, 48, 3)
    with pytest.raises(UserError, match="no test sequences"):
        crops_for_split(tmp_path, "test", tmp_path / "other")
    # a cache of other sequences than the split's (a test cache given for the holdout split) is rebuilt
    (tmp_path / "holdout").mkdir()
    (tmp_path / "holdout" / "seq_100").symlink_to(bag)
    rebuilt = crops_for_split(tmp_path, "holdout", tmp_path / "cache", size=48, progress=False)
    assert rebuilt.sequence_names == ["seq_100"] and len(rebuilt) > 0
    with pytest.raises(UserError, match="--holdout"):
        crops_for_split(tmp_path / "nowhere", "holdout", tmp_path / "none")


def test_vehicle_masks_drawn_again_match_the_recorded_boxes(tmp_path: Path) -> None:
    """The simulator's second drawing of a bag's frames gives each crop its own vehicle: the mask
    fills the crop's picture to its four edges (the ground-truth box is the tight box of the
    vehicle's visible pixels) and is empty on the padding."""
    from surround_reid_ros.core.reid.preprocess import PAD_VALUE
    from surround_reid_ros.lab.simulation.sequence import simulate_sequence
    from surround_reid_ros.lab.training.reid.data import build_reid_crops, crops_for_split

    bag = tmp_path / "train" / "seq"
    simulate_sequence(bag, "parking_lot", seed=3, duration=0.1, size=(640, 360), progress=False, threads=1)
    cache = tmp_path / "cache"
    crops = build_reid_crops([bag], cache, every=2, min_visible=0.5, min_side=4, size=32, progress=False)
    assert crops.masks is None
    with pytest.raises(UserError, match=r"benchmark\.json"):  # the masks need its index (scenario, seed)
        crops_for_split(tmp_path, "train", cache, size=32, masks=True)
    (tmp_path / "benchmark.json").write_text(json.dumps({
        "duration_s": 0.1, "fps": 30.0, "size": [640, 360],
        "sequences": [{"name": "seq", "scenario": "parking_lot", "seed": 3, "path": "train/seq"}]}))
    masks = crops_for_split(tmp_path, "train", cache, size=32, masks=True, progress=False).masks
    assert masks is not None and masks.shape == (len(crops), 32, 32)
    for image, mask in zip(crops.images, masks, strict=True):
        picture = (image != PAD_VALUE).any(axis=2)
        assert not (mask[~picture] > 127).any()  # nothing of the vehicle on the padding
        rows, cols = np.flatnonzero((mask > 0).any(1)), np.flatnonzero((mask > 0).any(0))
        p_rows, p_cols = np.flatnonzero(picture.any(1)), np.flatnonzero(picture.any(0))
        assert abs(rows[0] - p_rows[0]) <= 1 and abs(rows[-1] - p_rows[-1]) <= 1
        assert abs(cols[0] - p_cols[0]) <= 1 and abs(cols[-1] - p_cols[-1]) <= 1
    other = tmp_path / "elsewhere"
    other.mkdir()
    (other / "benchmark.json").write_text(json.dumps({"duration_s": 0.1, "fps": 30.0, "size": [640, 360],
                                                      "sequences": []}))
    (cache / "masks.npy").unlink()
    with pytest.raises(UserError, match="not in"):
        crops_for_split(other, "train", cache, size=32, masks=True, progress=False)


def test_augment_moves_the_mask_with_the_crop_and_draws_the_same_numbers() -> None:
    from surround_reid_ros.lab.training.reid.data import AugmentConfig, augment

    crop = np.full((32, 32, 3), 114, np.uint8)
    crop[8:24, 2:14] = (0, 0, 255)  # the vehicle: a red block on the left
    mask = np.zeros((32, 32), np.uint8)
    mask[8:24, 2:14] = 255
    cfg = AugmentConfig(flip=1.0, brightness=0, contrast=0, saturation=0, erase=0)
    plain, none = augment(crop, np.random.default_rng(5), cfg)
    moved, moved_mask = augment(crop, np.random.default_rng(5), cfg, mask)
    assert none is None and np.array_equal(plain, moved)  # the mask changes no random draw
    red = (moved[..., 2] > 200) & (moved[..., 0] < 50)
    assert red[:, 16:].sum() > red[:, :16].sum()  # flipped to the right ...
    assert ((moved_mask > 127) == red).mean() > 0.97  # ... and the mask with it
    still = AugmentConfig(flip=0, scale=(1, 1), shift=0, brightness=0, contrast=0, saturation=0, erase=1.0,
                          erase_area=(0.2, 0.2))
    erased, erased_mask = augment(crop, np.random.default_rng(1), still, mask)
    painted = (erased != crop).any(axis=2)
    assert erased_mask.sum() < mask.sum()  # random erasing painted over the vehicle ...
    assert not (erased_mask[painted] > 0).any()  # ... and what it painted is no longer vehicle


def test_attention_mask_loss_prefers_the_vehicle() -> None:
    from surround_reid_ros.lab.training.reid.losses import attention_mask_loss

    masks = torch.zeros(2, 64, 64)
    masks[:, 16:48, 8:40] = 1
    on = torch.full((2, 1, 8, 8), 0.05)
    on[:, :, 2:6, 1:5] = 0.95  # the vehicle's cells
    assert float(attention_mask_loss(on, masks)) < float(attention_mask_loss(1 - on, masks))
    assert float(attention_mask_loss(on, masks)) < float(attention_mask_loss(torch.full_like(on, 0.5), masks))


def test_cli_errors_are_one_line(tmp_path: Path) -> None:
    from conftest import run_cli

    cache = _tiny_cache(tmp_path)
    result = run_cli("eval-reid", tmp_path / "missing.pt", "--crops", cache)
    assert result.returncode == 2 and "re-ID weights" in result.stderr and "not found" in result.stderr
    assert len([line for line in result.stderr.splitlines() if line.strip()]) <= 2  # the crop count, the error
    result = run_cli("train-reid", "--benchmark", tmp_path / "none", "--crops", tmp_path / "no_cache")
    assert result.returncode == 2 and "no train sequences" in result.stderr
    assert "Traceback" not in result.stderr


def test_eval_reid_pairs_the_difference_and_says_where_attention_looks(tmp_path: Path) -> None:
    from conftest import run_cli

    cache = _tiny_cache(tmp_path)
    masks = np.zeros((24, 64, 64), np.uint8)
    masks[:, 16:48, 8:56] = 255
    np.save(cache / "masks.npy", masks)
    strip = tmp_path / "strip.png"
    result = run_cli("eval-reid", SHIPPED, BASELINE, "--crops", cache, "--attention", "--threads", "1",
                     "--attention-strip", strip)
    assert result.returncode == 0, result.stderr
    import cv2

    assert cv2.imread(str(strip)).shape == (2 * 64 * 3 + 4, 2 * 64 * 12, 3)  # crops, masks, one network's maps
    lines = result.stdout.splitlines()
    assert "first minus this mAP (90 %)" in lines[1] and "attention on vehicle" in lines[1]
    shipped, baseline = lines[3].split(), lines[4].split()
    assert shipped[1] == "attention" and 0 < float(shipped[-2]) <= 1 and float(shipped[-1]) == pytest.approx(0.375)
    assert baseline[1] == "batch" and baseline[-2:] == ["-", "-"] and "to" in baseline  # paired difference
    result = run_cli("eval-reid", BASELINE, "--crops", cache, "--attention-strip", strip)
    assert result.returncode == 2 and "none of the weights has an attention map" in result.stderr


def test_crop_folders_per_size_and_cli_default() -> None:
    from surround_reid_ros.cli import build_parser
    from surround_reid_ros.core.reid.preprocess import CROP_SIZE
    from surround_reid_ros.lab.training.reid.data import crops_folder

    assert crops_folder(Path("runs/reid/crops_train"), CROP_SIZE) == Path("runs/reid/crops_train")
    assert crops_folder(Path("runs/reid/crops_train"), 128) == Path("runs/reid/crops_train_128")
    args = build_parser().parse_args(["train-reid"])
    assert args.size == CROP_SIZE == ReidConfig().size  # the command trains what the extractor expects
