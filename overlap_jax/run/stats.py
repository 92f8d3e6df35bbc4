"""Aggregate statistics of scores."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.stats import trim_mean


def iqm(x: Sequence[float] | np.ndarray) -> float:
    """Interquartile mean over every entry (the mean of the middle 50%: scipy's trim_mean at 25%,
    which is what ``rliable.metrics.aggregate_iqm`` computes; the one IQM of the package)."""
    return float(trim_mean(np.asarray(x, dtype=np.float64), 0.25, axis=None))
