"""The percentile interval of bootstrap draws, shared by the single-target and the re-ID evaluations."""

from __future__ import annotations

import numpy as np

BOOTSTRAP_DRAWS = 2000  # resamples per interval


def percentile_interval(values: np.ndarray, level: float) -> tuple[float, float]:
    """The central ``level`` share of ``values`` (e.g. 0.9: the 5th and 95th percentiles)."""
    tail = (1 - level) / 2 * 100
    low, high = np.percentile(values, [tail, 100 - tail])
    return float(low), float(high)
