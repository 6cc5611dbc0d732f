"""Estimators over score arrays: pooled mean ± std, IQM, bootstrap intervals, improvement.

Pure functions of NumPy arrays, as rliable's; `stats`, `dependence` and `curves` build the
report's tables of evaluation rows from them.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import rliable.metrics
import scipy.stats

Statistic = Callable[[np.ndarray], np.ndarray]
"""Maps bootstrap samples of shape (reps, runs, tasks) to one value per rep, shape (reps,)."""


@dataclass(frozen=True)
class MeanStd:
    """Mean and population standard deviation (ddof=0) of pooled values.

    Attributes:
        mean: arithmetic mean (NaN when `n` is 0).
        std: population standard deviation, sqrt(mean((x - mean)^2)) (NaN when `n` is 0).
        n: number of values.
    """

    mean: float
    std: float
    n: int


@dataclass(frozen=True)
class Interval:
    """A point estimate with a two-sided confidence interval.

    Attributes:
        point: the statistic on the observed data.
        lower: lower bound (NaN when it cannot be estimated, e.g. fewer than 2 runs).
        upper: upper bound (NaN likewise).
        confidence: coverage the interval was built for, e.g. 0.95.
    """

    point: float
    lower: float
    upper: float
    confidence: float = 0.95

    def contains(self, value: float) -> bool:
        """Whether `value` lies in [lower, upper]."""
        return bool(self.lower <= value <= self.upper)


def pooled_mean_std(values: Sequence[float] | np.ndarray | pd.Series) -> MeanStd:
    """Mean and population standard deviation of values pooled together (NaNs ignored).

    The paper's cells pool all final episodes of all seeds and use ddof=0: a success rate
    p = 0.438 has std sqrt(p (1 - p)) = 0.4961.

    Args:
        values: the pooled per-episode values.
    """
    arr = np.asarray(values, dtype=float)
    arr = arr[~np.isnan(arr)]
    if arr.size == 0:
        return MeanStd(mean=float("nan"), std=float("nan"), n=0)
    return MeanStd(mean=float(arr.mean()), std=float(arr.std(ddof=0)), n=int(arr.size))


def rng_for(seed: int, *key: object) -> np.random.Generator:
    """A generator that depends only on the report seed and a key naming what it is for.

    Deriving one stream per cell keeps a cell's interval unchanged when other cells are added
    or removed.

    Args:
        seed: the report seed (non-negative).
        *key: names identifying the computation, e.g. ("iqm", "return", "docking2d", ...).
    """
    digest = zlib.crc32("|".join(str(k) for k in key).encode())
    return np.random.default_rng([seed, digest])


def mean_statistic(samples: np.ndarray) -> np.ndarray:
    """Mean over runs and tasks of each bootstrap sample (reps, runs, tasks) → (reps,)."""
    return samples.reshape(samples.shape[0], -1).mean(axis=1)


def iqm_statistic(samples: np.ndarray) -> np.ndarray:
    """Interquartile mean (25% trimmed mean, as rliable) of each sample → (reps,)."""
    flat = samples.reshape(samples.shape[0], -1)
    return np.asarray(scipy.stats.trim_mean(flat, proportiontocut=0.25, axis=1), dtype=float)


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean of a (runs × tasks) score matrix, by `rliable.metrics`."""
    return float(rliable.metrics.aggregate_iqm(np.asarray(scores, dtype=float)))


def stratified_bootstrap_ci(
    scores: np.ndarray,
    statistic: Statistic,
    *,
    rng: np.random.Generator,
    reps: int = 2000,
    confidence: float = 0.95,
) -> Interval:
    """Percentile interval of a statistic by the stratified bootstrap of rliable.

    Within every task (column), runs (rows) are resampled with replacement, independently of
    the other tasks, as `rliable.library.StratifiedBootstrap` does; the interval holds the
    central `confidence` mass of the statistic over `reps` resamples.

    Args:
        scores: (runs × tasks) matrix, or a 1-D array of runs for a single task.
        statistic: vectorised statistic, e.g. `mean_statistic` or `iqm_statistic`.
        rng: the random generator (see `rng_for`).
        reps: bootstrap resamples.
        confidence: interval coverage.

    Returns:
        The statistic on `scores` with its interval; NaN bounds with fewer than 2 runs.
    """
    mat = _as_matrix(scores)
    runs, tasks = mat.shape
    point = float(statistic(mat[None])[0]) if runs else float("nan")
    if runs < 2:
        return Interval(point=point, lower=float("nan"), upper=float("nan"), confidence=confidence)
    idx = rng.integers(0, runs, size=(reps, runs, tasks))
    boot = statistic(mat[idx, np.arange(tasks)])
    lower, upper = _percentiles(boot, confidence)
    return Interval(point=point, lower=lower, upper=upper, confidence=confidence)


def nested_bootstrap_ci(
    groups: Sequence[np.ndarray],
    *,
    rng: np.random.Generator,
    reps: int = 2000,
    confidence: float = 0.95,
) -> Interval:
    """Percentile interval of the mean of group means by a two-stage bootstrap.

    Each resample draws the groups (seeds) with replacement, then, inside every drawn group,
    its values (episodes) with replacement; its statistic is the mean of the drawn groups'
    means. Both sources of spread count: between agents and between episodes of one agent.

    Args:
        groups: one 1-D array of values per group (e.g. paired differences per seed); empty
            groups are dropped.
        rng: the random generator (see `rng_for`).
        reps: bootstrap resamples.
        confidence: interval coverage.

    Returns:
        The mean of the group means with its interval; NaN bounds with fewer than 2 groups,
        NaN everywhere with none.
    """
    arrays = [np.asarray(g, dtype=float).ravel() for g in groups]
    arrays = [a for a in arrays if a.size]
    nan = float("nan")
    if not arrays:
        return Interval(point=nan, lower=nan, upper=nan, confidence=confidence)
    point = float(np.mean([a.mean() for a in arrays]))
    n = len(arrays)
    if n < 2:
        return Interval(point=point, lower=nan, upper=nan, confidence=confidence)
    # inner[k, r, j]: group k's values resampled for draw j of resample r.
    inner = np.stack(
        [a[rng.integers(0, a.size, size=(reps, n, a.size))].mean(axis=2) for a in arrays]
    )
    chosen = rng.integers(0, n, size=(reps, n))
    boot = inner[chosen, np.arange(reps)[:, None], np.arange(n)[None, :]].mean(axis=1)
    lower, upper = _percentiles(boot, confidence)
    return Interval(point=point, lower=lower, upper=upper, confidence=confidence)


def probability_of_improvement(scores_x: np.ndarray, scores_y: np.ndarray) -> float:
    """P(X > Y) averaged over tasks, by `rliable.metrics` (ties count one half).

    Args:
        scores_x: (runs_x × tasks) scores of X, or a 1-D array for one task.
        scores_y: (runs_y × tasks) scores of Y.
    """
    return float(
        rliable.metrics.probability_of_improvement(_as_matrix(scores_x), _as_matrix(scores_y))
    )


def probability_of_improvement_ci(
    scores_x: np.ndarray,
    scores_y: np.ndarray,
    *,
    rng: np.random.Generator,
    reps: int = 2000,
    confidence: float = 0.95,
) -> Interval:
    """Probability of improvement of X over Y with a stratified-bootstrap interval.

    X's and Y's runs are resampled independently within each task (rliable's
    `StratifiedIndependentBootstrap`).

    Args:
        scores_x: (runs_x × tasks) scores of X, or a 1-D array for one task.
        scores_y: (runs_y × tasks) scores of Y, same tasks.
        rng: the random generator (see `rng_for`).
        reps: bootstrap resamples.
        confidence: interval coverage.
    """
    x, y = _as_matrix(scores_x), _as_matrix(scores_y)
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"X has {x.shape[1]} tasks and Y has {y.shape[1]}")
    if len(x) == 0 or len(y) == 0:
        nan = float("nan")
        return Interval(point=nan, lower=nan, upper=nan, confidence=confidence)
    point = probability_of_improvement(x, y)
    if len(x) < 2 or len(y) < 2:
        return Interval(point=point, lower=float("nan"), upper=float("nan"), confidence=confidence)
    tasks = np.arange(x.shape[1])
    xs = x[rng.integers(0, len(x), size=(reps, *x.shape)), tasks]
    ys = y[rng.integers(0, len(y), size=(reps, *y.shape)), tasks]
    lower, upper = _percentiles(_poi_samples(xs, ys), confidence)
    return Interval(point=point, lower=lower, upper=upper, confidence=confidence)


@dataclass(frozen=True)
class Bootstrap:
    """How the report's intervals resample: the report seed, the resamples and the coverage.

    Each interval draws from a stream of its own, `rng_for(seed, *stream)`, named by what it
    is for (e.g. "iqm", the metric and the cell), so a cell's interval is unchanged when other
    cells are added or removed.

    Attributes:
        seed: the report seed (non-negative).
        reps: bootstrap resamples.
        confidence: interval coverage.
    """

    seed: int = 0
    reps: int = 2000
    confidence: float = 0.95

    def interval(self, scores: np.ndarray, statistic: Statistic, *stream: object) -> Interval:
        """`stratified_bootstrap_ci` of (runs × tasks) scores, or of one score per seed."""
        rng = rng_for(self.seed, *stream)
        return stratified_bootstrap_ci(
            scores, statistic, rng=rng, reps=self.reps, confidence=self.confidence
        )

    def nested(self, groups: Sequence[np.ndarray], *stream: object) -> Interval:
        """`nested_bootstrap_ci` of one array of values per group (seed)."""
        rng = rng_for(self.seed, *stream)
        return nested_bootstrap_ci(groups, rng=rng, reps=self.reps, confidence=self.confidence)

    def improvement(self, scores_x: np.ndarray, scores_y: np.ndarray, *stream: object) -> Interval:
        """`probability_of_improvement_ci` of X over Y."""
        rng = rng_for(self.seed, *stream)
        return probability_of_improvement_ci(
            scores_x, scores_y, rng=rng, reps=self.reps, confidence=self.confidence
        )


def _poi_samples(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Vectorised P(X > Y) + P(X = Y)/2 of resamples (reps, runs, tasks) → (reps,)."""
    diff = xs[:, :, None, :] - ys[:, None, :, :]
    per_task = (diff > 0).mean(axis=(1, 2)) + 0.5 * (diff == 0).mean(axis=(1, 2))
    return np.asarray(per_task.mean(axis=1), dtype=float)


def _as_matrix(scores: np.ndarray) -> np.ndarray:
    arr = np.asarray(scores, dtype=float)
    if arr.ndim == 1:
        return arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"scores must be runs × tasks, got shape {arr.shape}")
    return arr


def _percentiles(values: np.ndarray, confidence: float) -> tuple[float, float]:
    alpha = 100 * (1 - confidence) / 2
    lower, upper = np.percentile(values, [alpha, 100 - alpha])
    return float(lower), float(upper)
