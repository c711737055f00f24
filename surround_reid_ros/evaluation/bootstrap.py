"""Bootstrap intervals shared by the evaluations: the percentile interval of resampled values
(single-target AUC, re-ID mAP) and the paired difference of two ablation rows' IC.

Every one resamples whole sequences, not frames or queries: within a sequence the same vehicles,
light and confusers recur, so its frames are not independent draws, and resampling them alone
would make an interval too narrow.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields

import numpy as np

from surround_reid_ros.evaluation.metrics import Metrics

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
    if len(a) != len(b):
        raise ValueError(f"{len(a)} sequences against {len(b)}")
    switches = np.array([[m.idsw for m in a], [m.idsw for m in b]], float).reshape(2, -1)
    matches = np.array([[m.matches for m in a], [m.matches for m in b]], float).reshape(2, -1)
    if not (matches[0].sum() and matches[1].sum()):  # no IC to compare (an empty table cell)
        return float("nan"), float("nan"), float("nan")
    picks = np.random.default_rng(seed).integers(0, len(a), size=(draws, len(a)))
    drawn = [1 - switches[k][picks].sum(1) / np.maximum(matches[k][picks].sum(1), 1) for k in (0, 1)]
    whole = [1 - switches[k].sum() / matches[k].sum() for k in (0, 1)]
    return (float(whole[0] - whole[1]), *percentile_interval(drawn[0] - drawn[1], level))


@dataclass(frozen=True)
class RowDifference:
    """One row of a table minus another, per camera: (difference, low, high) of IC."""

    row: str
    minus: str
    per_camera: dict[str, tuple[float, float, float]]

    def verdict(self, camera: str) -> str:
        """"above" / "below" when the interval leaves out 0, else "level" (also with no scores)."""
        _, low, high = self.per_camera[camera]
        return "above" if low > 0 else "below" if high < 0 else "level"

    def to_dict(self) -> dict:
        return {"row": self.row, "minus": self.minus,
                **{f"IC_{c}": {"difference": _number(d), "low": _number(lo), "high": _number(hi),
                                 "verdict": self.verdict(c)} for c, (d, lo, hi) in self.per_camera.items()}}


def _number(value: float) -> float | None:
    return None if np.isnan(value) else value


PerSequence = Mapping[str, Mapping[str, Metrics]]  # sequence -> camera -> that sequence's metrics


def row_differences(rows: Mapping[str, PerSequence], pairs: Sequence[tuple[str, str]], cameras: Sequence[str],
                    level: float = ORDER_LEVEL) -> list[RowDifference]:
    """The paired IC difference per camera of each (row, minus) pair of ``rows`` (pairs naming a
    row that is not there are left out); a camera a sequence has no score on counts as empty."""
    empty = Metrics(*(0 for _ in fields(Metrics)))
    out = []
    for row, minus in pairs:
        if row not in rows or minus not in rows:
            continue
        sequences = sorted(set(rows[row]) | set(rows[minus]))
        per_camera = {}
        for cam in cameras:
            a = [rows[row].get(s, {}).get(cam, empty) for s in sequences]
            b = [rows[minus].get(s, {}).get(cam, empty) for s in sequences]
            per_camera[cam] = paired_ic_difference(a, b, level=level)
        out.append(RowDifference(row, minus, per_camera))
    return out
