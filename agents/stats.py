"""Statistics over seeds: an RL result is a distribution, reported per seed, with its mean and an IQM.

The interquartile mean (IQM, the mean of the middle half, as in Agarwal et al., "Deep RL at the
edge of the statistical precipice", NeurIPS 2021) is robust to one lucky or unlucky seed; its 95 %
confidence interval is a percentile bootstrap over seeds (``scipy.stats.bootstrap``). Over several
tasks (a policy graded on every scenario of a suite), :func:`summarize_tasks` pools the (seed, task)
scores and bootstraps them stratified, as that paper's ``rliable`` library does: the seeds are resampled
independently within each task (:func:`stratified_bootstrap_ci`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats

__all__ = ["SeedSummary", "summarize", "summarize_tasks", "stratified_bootstrap_ci", "iqm"]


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


def _scores_matrix(scores) -> np.ndarray:
    x = np.asarray(scores, dtype=float)
    if x.ndim != 2 or x.shape[0] < 2 or x.shape[1] < 1 or not np.all(np.isfinite(x)):
        raise ValueError(f"scores: need a finite [seeds, tasks] array with at least 2 seeds and 1 task; got shape "
                         f"{x.shape}")
    return x


def stratified_bootstrap_ci(scores, *, confidence: float = 0.95, n_resamples: int = 10_000,
                            seed: int = 0) -> tuple[float, float]:
    """The percentile ``confidence`` interval of the IQM of all of ``scores[seed, task]``, stratified by task.

    Each bootstrap sample draws, for every task independently, as many seeds as there are with
    replacement (the stratified bootstrap of Agarwal et al. 2021, ``rliable.library.StratifiedBootstrap``),
    and takes the IQM of the pooled samples; the interval is the ``(1 - confidence) / 2`` and
    ``(1 + confidence) / 2`` percentiles over ``n_resamples`` samples. The generator is seeded by
    ``seed``, so the interval is repeatable. With one task this is the ordinary bootstrap over seeds.
    """
    x = _scores_matrix(scores)
    if not 0 < confidence < 1 or n_resamples < 1:
        raise ValueError(f"confidence must be in (0, 1) and n_resamples >= 1; got {confidence}, {n_resamples}")
    n_seeds, n_tasks = x.shape
    rng = np.random.default_rng(seed)
    columns = np.arange(n_tasks)
    stats_ = np.empty(n_resamples)
    chunk = max(1, 2_000_000 // x.size)  # resamples per block: bounded memory for large suites
    for start in range(0, n_resamples, chunk):
        m = min(chunk, n_resamples - start)
        rows = rng.integers(0, n_seeds, size=(m, n_seeds, n_tasks))  # seeds drawn within each task
        stats_[start:start + m] = iqm(x[rows, columns].reshape(m, -1), axis=1)
    low, high = np.percentile(stats_, [50 * (1 - confidence), 50 * (1 + confidence)])
    return float(low), float(high)


def summarize_tasks(scores, *, confidence: float = 0.95, n_resamples: int = 10_000, seed: int = 0) -> SeedSummary:
    """The summary of ``scores[seed, task]`` (at least 2 seeds, finite): ``mean``, ``min`` and ``max`` over the
    seeds' mean scores, ``iqm`` of all (seed, task) scores pooled, with its :func:`stratified_bootstrap_ci`."""
    x = _scores_matrix(scores)
    per_seed = x.mean(axis=1)
    low, high = stratified_bootstrap_ci(x, confidence=confidence, n_resamples=n_resamples, seed=seed)
    return SeedSummary(n=int(x.shape[0]), mean=float(per_seed.mean()), min=float(per_seed.min()),
                       max=float(per_seed.max()), iqm=float(iqm(x.ravel())), iqm_ci_low=low, iqm_ci_high=high)
