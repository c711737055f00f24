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
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ReidScores:
    mAP: float  # noqa: N815
    cmc: dict[int, float]  # rank -> share of queries with a true match in the top rank
    queries: int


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
    aps, hits = [], {r: 0 for r in ranks}
    for q in range(dist.shape[0]):
        keep = ~((g_ids == q_ids[q]) & (g_cams == q_cams[q]))
        order = np.argsort(dist[q, keep], kind="stable")
        match = (g_ids[keep] == q_ids[q])[order]
        if not match.any():
            continue
        positions = np.flatnonzero(match)  # 0-based ranks of the true matches
        aps.append(float(np.mean((np.arange(len(positions)) + 1) / (positions + 1))))
        for r in ranks:
            hits[r] += int(positions[0] < r)
    n = len(aps)
    return ReidScores(float(np.mean(aps)) if n else float("nan"),
                      {r: hits[r] / n if n else float("nan") for r in ranks}, n)


def evaluate_features(features: np.ndarray, identities: np.ndarray, cameras: np.ndarray, frames: np.ndarray,
                      mode: str = "one", ranks: Sequence[int] = (1, 5)) -> ReidScores:
    """Queries from ``select_queries``, the rest of the crops as the gallery, Euclidean distances."""
    q = select_queries(identities, cameras, frames, mode)
    g = np.setdiff1d(np.arange(len(identities)), q) if mode == "one" else np.arange(len(identities))
    fq, fg = features[q].astype(np.float64), features[g].astype(np.float64)
    d2 = (fq * fq).sum(1)[:, None] + (fg * fg).sum(1)[None, :] - 2 * fq @ fg.T
    return evaluate_distances(np.sqrt(np.maximum(d2, 0)), identities[q], identities[g], cameras[q], cameras[g],
                              ranks)


def embed_crops(model, images: np.ndarray, batch: int = 128, device: str = "cpu") -> np.ndarray:
    """L2-normalised features of preprocessed uint8 crops, in batches (the extractor's path)."""
    import torch

    from surround_reid_ros.reid.data import to_tensor_batch

    out = []
    with torch.no_grad():
        for s in range(0, len(images), batch):
            f = model(to_tensor_batch(np.asarray(images[s:s + batch])).to(device))["feature"]
            out.append(torch.nn.functional.normalize(f.float(), dim=1).cpu().numpy())
    return np.concatenate(out).astype(np.float32) if out else np.zeros((0, model.config.feature_dim), np.float32)
