"""Statistics over seeds: an RL result is a distribution, reported per seed, with its mean and an IQM.

The interquartile mean (IQM, the mean of the middle half, as in Agarwal et al., "Deep RL at the
edge of the statistical precipice", NeurIPS 2021) is robust to one lucky or unlucky seed; its 95 %
confidence interval is a percentile bootstrap over seeds (``scipy.stats.bootstrap``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats

__all__ = ["SeedSummary", "summarize", "iqm"]


def iqm(values, axis: int = -1) -> np.ndarray:
    """Interquartile mean: the mean after trimming 25 % of the values at each end (``trim_mean``)."""
    return stats.trim_mean(values, 0.25, axis=axis)


@dataclass(frozen=True)
class SeedSummary:
    """Mean, min, max and IQM of one value over seeds, with the IQM's bootstrap 95 % interval."""

    n: int
    mean: float
    min: float
    max: float
    iqm: float
    iqm_ci_low: float
    iqm_ci_high: float

    def to_dict(self) -> dict:
        return asdict(self)


def summarize(values, *, confidence: float = 0.95, n_resamples: int = 10_000, seed: int = 0) -> SeedSummary:
    """The summary of ``values`` (one per seed, at least 2, finite); the bootstrap is seeded, so repeatable."""
    x = np.asarray(values, dtype=float)
    if x.ndim != 1 or x.size < 2 or not np.all(np.isfinite(x)):
        raise ValueError(f"values: need at least 2 finite numbers, one per seed; got {values!r}")
    if np.ptp(x) == 0:  # every seed equal: the interval is that value (the bootstrap cannot resample a spread)
        low = high = float(x[0])
    else:
        res = stats.bootstrap((x,), iqm, confidence_level=confidence, n_resamples=n_resamples, method="percentile",
                              rng=np.random.default_rng(seed))
        low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    return SeedSummary(n=int(x.size), mean=float(x.mean()), min=float(x.min()), max=float(x.max()),
                       iqm=float(iqm(x)), iqm_ci_low=low, iqm_ci_high=high)
