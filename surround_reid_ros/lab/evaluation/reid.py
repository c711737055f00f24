"""Re-ID accuracy with the cross-camera protocol: mAP and CMC rank-k.

Queries: one crop per (identity, camera), the one nearest the middle of its frames (or all
crops). Gallery: all other crops, except those of the query's identity seen by the query's
own camera (finding a vehicle again in the same camera is the tracker's job; re-ID across
cameras is what is measured, as Market-1501's protocol does). Queries whose identity has no
crop in another camera are skipped.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from surround_reid_ros.lab.evaluation.bootstrap import BOOTSTRAP_DRAWS, percentile_interval


@dataclass(frozen=True)
class ReidScores:
    mAP: float  # noqa: N815
    cmc: dict[int, float]  # rank -> share of queries with a true match in the top rank
    queries: int
    ap: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (queries,) each scored query's AP
    scored: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # their rows in the inputs


def select_queries(identities: np.ndarray, cameras: np.ndarray, frames: np.ndarray, mode: str = "one") -> np.ndarray:
    """Indices of the queries: ``one`` per (identity, camera) (middle frame) or ``all``."""
    if mode == "all":
        return np.arange(len(identities))
    groups: dict[tuple[int, int], list[int]] = defaultdict(list)
    for i, (ident, cam) in enumerate(zip(identities.tolist(), cameras.tolist(), strict=True)):
        groups[(ident, cam)].append(i)
    out = []
    for members in groups.values():
        f = frames[members]
        out.append(members[int(np.argmin(np.abs(f - np.median(f))))])
    return np.array(sorted(out), np.int64)


def evaluate_distances(dist: np.ndarray, q_ids: np.ndarray, g_ids: np.ndarray, q_cams: np.ndarray,
                       g_cams: np.ndarray, ranks: Sequence[int] = (1, 5)) -> ReidScores:
    """mAP and CMC of a (queries x gallery) distance matrix, with same-identity same-camera exclusion."""
    aps, scored, hits = [], [], {r: 0 for r in ranks}
    for q in range(dist.shape[0]):
        keep = ~((g_ids == q_ids[q]) & (g_cams == q_cams[q]))
        order = np.argsort(dist[q, keep], kind="stable")
        match = (g_ids[keep] == q_ids[q])[order]
        if not match.any():
            continue
        positions = np.flatnonzero(match)  # 0-based ranks of the true matches
        aps.append(float(np.mean((np.arange(len(positions)) + 1) / (positions + 1))))
        scored.append(q)
        for r in ranks:
            hits[r] += int(positions[0] < r)
    n = len(aps)
    return ReidScores(float(np.mean(aps)) if n else float("nan"),
                      {r: hits[r] / n if n else float("nan") for r in ranks}, n, np.array(aps, float),
                      np.array(scored, np.int64))


def evaluate_features(features: np.ndarray, identities: np.ndarray, cameras: np.ndarray, frames: np.ndarray,
                      mode: str = "one", ranks: Sequence[int] = (1, 5)) -> ReidScores:
    """Queries from ``select_queries``, the rest of the crops as the gallery, Euclidean distances."""
    q = select_queries(identities, cameras, frames, mode)
    g = np.setdiff1d(np.arange(len(identities)), q) if mode == "one" else np.arange(len(identities))
    fq, fg = features[q].astype(np.float64), features[g].astype(np.float64)
    d2 = (fq * fq).sum(1)[:, None] + (fg * fg).sum(1)[None, :] - 2 * fq @ fg.T
    scores = evaluate_distances(np.sqrt(np.maximum(d2, 0)), identities[q], identities[g], cameras[q], cameras[g],
                                ranks)
    return replace(scores, scored=q[scores.scored])  # rows: crop indices


def paired_map_difference(a: ReidScores, b: ReidScores, groups: np.ndarray, draws: int = BOOTSTRAP_DRAWS,
                          level: float = 0.9, seed: int = 0) -> tuple[float, float, float]:
    """mAP of ``a`` minus that of ``b`` on the same queries, with a paired bootstrap interval in
    which whole groups of queries (``groups[row]``: the query's sequence) are drawn again.

    By sequence, not by query: the queries of one scene share its vehicles, light and
    confusers, so drawing queries alone would treat them as independent and narrow the interval.
    """
    if not np.array_equal(a.scored, b.scored):
        raise ValueError("the two scores are of different queries")
    if not len(a.ap):
        return float("nan"), float("nan"), float("nan")
    _, group = np.unique(np.asarray(groups)[a.scored], return_inverse=True)
    n = int(group.max()) + 1
    diff = np.bincount(group, a.ap - b.ap, n)
    count = np.bincount(group, None, n).astype(float)
    picks = np.random.default_rng(seed).integers(0, n, size=(draws, n))
    drawn = diff[picks].sum(1) / np.maximum(count[picks].sum(1), 1)
    return (a.mAP - b.mAP, *percentile_interval(drawn, level))


def attention_on_vehicle(model, images: np.ndarray, masks: np.ndarray, batch: int = 128,
                         device: str = "cpu") -> tuple[float, float]:
    """Where an attention network looks: the mean over crops of the share of its attention map A
    that falls on the crop's own vehicle (``masks``, area-pooled to A's grid), and beside it the
    vehicle's share of the grid (what a flat A would score)."""
    import torch
    import torch.nn.functional as F  # noqa: N812

    from surround_reid_ros.core.reid.preprocess import to_tensor_batch

    on, share = [], []
    with torch.no_grad():
        for s in range(0, len(images), batch):
            att = model(to_tensor_batch(np.asarray(images[s:s + batch])).to(device))["attention"].float().cpu()
            m = torch.from_numpy(np.asarray(masks[s:s + batch], np.float32) / 255)[:, None]
            m = F.adaptive_avg_pool2d(m, att.shape[-2:])
            on.append(((att * m).sum((1, 2, 3)) / att.sum((1, 2, 3)).clamp_min(1e-12)).numpy())
            share.append(m.mean((1, 2, 3)).numpy())
    return float(np.concatenate(on).mean()), float(np.concatenate(share).mean())


def embed_crops(model, images: np.ndarray, batch: int = 128, device: str = "cpu") -> np.ndarray:
    """L2-normalised features of preprocessed uint8 crops, in batches (the extractor's path)."""
    import torch

    from surround_reid_ros.core.reid.preprocess import to_tensor_batch

    out = []
    with torch.no_grad():
        for s in range(0, len(images), batch):
            f = model(to_tensor_batch(np.asarray(images[s:s + batch])).to(device))["feature"]
            out.append(torch.nn.functional.normalize(f.float(), dim=1).cpu().numpy())
    return np.concatenate(out).astype(np.float32) if out else np.zeros((0, model.config.feature_dim), np.float32)


def attention_strip(models: Sequence[tuple[str, object]], images: np.ndarray, masks: np.ndarray | None,
                    count: int = 12, scale: int = 2) -> np.ndarray:
    """A BGR picture: ``count`` crops spread over the set in the top row, their vehicle masks
    under them (when given), then one row per attention network with its map A laid over the
    crop (red: attended). A flat A shows as an even tint."""
    import cv2
    import torch

    from surround_reid_ros.core.reid.preprocess import to_tensor_batch

    picks = np.linspace(0, len(images) - 1, min(count, len(images))).round().astype(int)
    crops = np.asarray(images[picks])
    size = crops.shape[1]
    rows = [np.concatenate(list(crops), 1)]
    if masks is not None:
        rows.append(np.concatenate([cv2.cvtColor(np.ascontiguousarray(m), cv2.COLOR_GRAY2BGR)
                                    for m in np.asarray(masks[picks])], 1))
    for _, model in models:
        with torch.no_grad():
            att = model(to_tensor_batch(crops))["attention"].float().numpy()[:, 0]
        tiles = []
        for crop, a in zip(crops, att, strict=True):
            heat = cv2.resize(a, (size, size), interpolation=cv2.INTER_NEAREST)
            red = np.zeros_like(crop)
            red[..., 2] = np.clip(heat * 255, 0, 255).astype(np.uint8)
            tiles.append(cv2.addWeighted((crop * 0.6).astype(np.uint8), 1.0, red, 0.7, 0))
        rows.append(np.concatenate(tiles, 1))
    strip = np.concatenate(rows, 0)
    return cv2.resize(strip, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
