"""Bootstrap intervals shared by the evaluations: the percentile interval of resampled values
(single-target AUC, re-ID mAP) and the IC difference of two ablation rows (the tables' row order).

Every one resamples whole sequences, not frames or queries: within a sequence the same vehicles,
light and confusers recur, so its frames are not independent draws, and resampling them alone
would make an interval too narrow. A row measured with several networks (training seeds) has
them drawn again too.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields

import numpy as np

from surround_reid_ros.lab.evaluation.metrics import Metrics

BOOTSTRAP_DRAWS = 2000  # resamples per interval
ORDER_LEVEL = 0.9  # the intervals of the ablation tables' row order


def percentile_interval(values: np.ndarray, level: float) -> tuple[float, float]:
    """The central ``level`` share of ``values`` (e.g. 0.9: the 5th and 95th percentiles)."""
    tail = (1 - level) / 2 * 100
    low, high = np.percentile(values, [tail, 100 - tail])
    return float(low), float(high)


def paired_ic_difference(a: Sequence[Metrics], b: Sequence[Metrics], draws: int = BOOTSTRAP_DRAWS,
                         level: float = ORDER_LEVEL, seed: int = 0) -> tuple[float, float, float]:
    """IC of ``a`` minus IC of ``b`` (``a[i]`` and ``b[i]``: the same sequence scored two ways), with
    a paired bootstrap interval: the same sequences are drawn for both, and each draw pools the
    switches and matches of its sequences, as the tables pool them (a longer sequence weighs more)."""
    return ic_difference_over_runs([a], [b], draws, level, seed)


def ic_difference_over_runs(a: Sequence[Sequence[Metrics]], b: Sequence[Sequence[Metrics]],
                            draws: int = BOOTSTRAP_DRAWS, level: float = ORDER_LEVEL,
                            seed: int = 0) -> tuple[float, float, float]:
    """The same for rows measured with several networks each (``a[k][i]``: network k, e.g. one
    training seed, on sequence i): each row's IC pools its networks, and each draw also draws
    every row's networks again (a hierarchical bootstrap, independently per row, since the two
    rows' networks are not pairs), so that the interval holds the seed's spread as well as the
    sequences'. With one network a row it is the paired bootstrap over sequences."""
    if not a or not b:
        raise ValueError("a row without a run")
    n = len(a[0])
    if any(len(run) != n for run in (*a, *b)):
        raise ValueError(f"runs over different numbers of sequences: {sorted({len(r) for r in (*a, *b)})}")
    switches = [np.array([[m.idsw for m in run] for run in row], float).reshape(len(row), n) for row in (a, b)]
    matches = [np.array([[m.matches for m in run] for run in row], float).reshape(len(row), n) for row in (a, b)]
    if not (matches[0].sum() and matches[1].sum()):  # no IC to compare (an empty table cell)
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    sequence_counts = _draw_counts(rng, n, draws)
    drawn = []
    for sw, m in zip(switches, matches, strict=True):
        run_counts = _draw_counts(rng, len(sw), draws) if len(sw) > 1 else np.ones((draws, 1))
        pooled = [np.einsum("dk,kn,dn->d", run_counts, x, sequence_counts) for x in (sw, m)]
        drawn.append(1 - pooled[0] / np.maximum(pooled[1], 1))
    whole = [1 - sw.sum() / m.sum() for sw, m in zip(switches, matches, strict=True)]
    return (float(whole[0] - whole[1]), *percentile_interval(drawn[0] - drawn[1], level))


def _draw_counts(rng: np.random.Generator, n: int, draws: int) -> np.ndarray:
    """(draws, n): how often each of n items is drawn in each resample of n with replacement."""
    picks = rng.integers(0, n, size=(draws, n))
    return np.stack([np.bincount(row, minlength=n) for row in picks]).astype(float)


@dataclass(frozen=True)
class RowDifference:
    """One row of a table minus another, per camera: (difference, low, high) of IC, and the IC of
    one switch there (``resolution``: 1 / the matches of one run over all the sequences)."""

    row: str
    minus: str
    per_camera: dict[str, tuple[float, float, float]]
    resolution: dict[str, float] = field(default_factory=dict)

    def verdict(self, camera: str) -> str:
        """"above" / "below" when the interval leaves out 0 by at least one switch's worth of IC,
        else "level" (also with no scores). The margin matters: two rows with the same switches
        but a few more matches in one still differ in IC, by far less than a switch, and an
        interval built of such draws says nothing about the order of the rows' switches."""
        _, low, high = self.per_camera[camera]
        margin = self.resolution.get(camera, 0.0)
        return "above" if low >= margin and low > 0 else "below" if high <= -margin and high < 0 else "level"

    def to_dict(self) -> dict:
        return {"row": self.row, "minus": self.minus,
                **{f"IC_{c}": {"difference": _number(d), "low": _number(lo), "high": _number(hi),
                                 "one_switch": _number(self.resolution.get(c, float("nan"))),
                                 "verdict": self.verdict(c)} for c, (d, lo, hi) in self.per_camera.items()}}


def _number(value: float) -> float | None:
    return None if np.isnan(value) else value


PerSequence = Mapping[str, Mapping[str, Metrics]]  # sequence -> camera -> that sequence's metrics


def row_differences(rows: Mapping[str, PerSequence | Sequence[PerSequence]], pairs: Sequence[tuple[str, str]],
                    cameras: Sequence[str], level: float = ORDER_LEVEL) -> list[RowDifference]:
    """The IC difference per camera of each (row, minus) pair of ``rows`` (pairs naming a row that
    is not there are left out). A row is one run's scores, or a list of runs (one per network,
    ``ic_difference_over_runs``); a camera a sequence has no score on counts as empty."""
    empty = Metrics(*(0 for _ in fields(Metrics)))
    runs = {name: [row] if isinstance(row, Mapping) else list(row) for name, row in rows.items()}
    out = []
    for row, minus in pairs:
        if row not in runs or minus not in runs:
            continue
        sequences = sorted({s for run in runs[row] + runs[minus] for s in run})
        per_camera, resolution = {}, {}
        for cam in cameras:
            a = [[run.get(s, {}).get(cam, empty) for s in sequences] for run in runs[row]]
            b = [[run.get(s, {}).get(cam, empty) for s in sequences] for run in runs[minus]]
            per_camera[cam] = ic_difference_over_runs(a, b, level=level)
            matches = min(sum(m.matches for run in side for m in run) / len(side) for side in (a, b))
            resolution[cam] = 1 / matches if matches else float("nan")
        out.append(RowDifference(row, minus, per_camera, resolution))
    return out
