"""Effects over seeds with Student t intervals, and on which side of no effect they lie.

The conclusions page tests its claims with these rather than with the bootstrap of
`estimators`: with two or three seeds a percentile bootstrap interval is about the range of
the seeds and covers far less than its nominal 95%; the t interval is wide there, as it
should be.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.stats

CONFIDENCE = 0.95
"""Coverage of every interval."""

SUPPORTS, CONTRADICTS, INCONCLUSIVE, TOO_FEW = (
    "supports",
    "contradicts",
    "inconclusive",
    "too few seeds",
)
"""The outcomes of an effect tested against a claimed direction (`Effect.outcome`)."""


@dataclass(frozen=True)
class Effect:
    """An effect over seeds with its interval.

    Attributes:
        point: the estimate (a difference, or a ratio when `null` is 1).
        lower, upper: the `CONFIDENCE` interval; NaN with fewer than two seeds in a group.
        seeds: seeds per group behind it.
        null: the value of no effect (0 for differences, 1 for ratios).
    """

    point: float
    lower: float
    upper: float
    seeds: tuple[int, ...]
    null: float = 0.0

    def outcome(self, margin: float = 0.0) -> str:
        """`SUPPORTS` when the interval lies above `null + margin` (the claimed direction),
        `CONTRADICTS` when it lies below `null`, else `INCONCLUSIVE` (`TOO_FEW` without an
        interval)."""
        if math.isnan(self.lower) or math.isnan(self.upper):
            return TOO_FEW
        if self.lower > self.null + margin:
            return SUPPORTS
        if self.upper < self.null:
            return CONTRADICTS
        return INCONCLUSIVE


def _t_interval(point: float, se: float, df: float, seeds: tuple[int, ...]) -> Effect:
    if not math.isfinite(df) or df <= 0 or not math.isfinite(se):
        return Effect(point, math.nan, math.nan, seeds)
    half = float(scipy.stats.t.ppf(0.5 + CONFIDENCE / 2, df)) * se
    return Effect(point, point - half, point + half, seeds)


def paired_effect(differences: Sequence[float] | np.ndarray) -> Effect:
    """The mean of per-seed differences of the same agents, with its t interval."""
    values = np.asarray(differences, dtype=float)
    n = len(values)
    point = float(values.mean()) if n else math.nan
    if n < 2:
        return Effect(point, math.nan, math.nan, (n,))
    se = float(values.std(ddof=1)) / math.sqrt(n)
    return _t_interval(point, se, n - 1, (n,))


def contrast_effect(groups: Sequence[Sequence[float] | np.ndarray], signs: Sequence[int]) -> Effect:
    """Σ sign·mean(group) over independent groups of seed scores, with Welch's t interval
    (Welch–Satterthwaite degrees of freedom); e.g. signs (1, −1) is a difference of means."""
    arrays = [np.asarray(g, dtype=float) for g in groups]
    seeds = tuple(len(a) for a in arrays)
    point = (
        float(sum(s * a.mean() for s, a in zip(signs, arrays, strict=True)))
        if all(seeds)
        else math.nan
    )
    if min(seeds) < 2:
        return Effect(point, math.nan, math.nan, seeds)
    parts = [a.var(ddof=1) / len(a) for a in arrays]
    se2 = float(sum(parts))
    if se2 == 0.0:
        return Effect(point, point, point, seeds)
    df = se2**2 / sum(p**2 / (len(a) - 1) for p, a in zip(parts, arrays, strict=True))
    return _t_interval(point, math.sqrt(se2), df, seeds)


def spread_ratio(
    other: Sequence[float] | np.ndarray, reference: Sequence[float] | np.ndarray
) -> Effect:
    """SD(other) / SD(reference) over seeds, with the F interval of the ratio of
    variances (its square root); NaN bounds when a group has fewer than two seeds or a
    reference without spread."""
    a, b = np.asarray(other, dtype=float), np.asarray(reference, dtype=float)
    seeds = (len(a), len(b))
    if min(seeds) < 2:
        return Effect(math.nan, math.nan, math.nan, seeds, null=1.0)
    va, vb = float(a.var(ddof=1)), float(b.var(ddof=1))
    if vb == 0.0:
        return Effect(math.inf if va > 0 else math.nan, math.nan, math.nan, seeds, null=1.0)
    ratio = va / vb
    dfa, dfb = len(a) - 1, len(b) - 1
    hi = float(scipy.stats.f.ppf(0.5 + CONFIDENCE / 2, dfa, dfb))
    lo = float(scipy.stats.f.ppf(0.5 - CONFIDENCE / 2, dfa, dfb))
    return Effect(math.sqrt(ratio), math.sqrt(ratio / hi), math.sqrt(ratio / lo), seeds, 1.0)
