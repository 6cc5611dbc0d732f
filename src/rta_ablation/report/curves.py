"""Curves over seeds: metrics against training steps, and against the noise level."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
import scipy.stats

from rta_ablation.report.estimators import Bootstrap, mean_statistic
from rta_ablation.report.stats import CELL_KEY, seed_means, sort_frame
from rta_ablation.rows import EXPERIMENT_KEY


def training_curves(
    train: pd.DataFrame,
    metrics: Sequence[str] = ("return", "success"),
    confidence: float = 0.95,
    extra: Sequence[str] = (),
) -> pd.DataFrame:
    """Mean over seeds of the per-seed evaluation mean at each timestep, with a t interval.

    The band is mean ± t_{(1+confidence)/2, n−1} · s / √n over the n seeds evaluated at that
    timestep (s with ddof=1); it is NaN with a single seed.

    Args:
        train: evaluation rows recorded during training (phase "train").
        metrics: metrics to follow.
        confidence: band coverage.
        extra: more grouping columns after `CELL_KEY` (e.g. "noise").

    Returns:
        Columns `CELL_KEY`, `extra`, metric, timestep, n_seeds, mean, lower, upper.
    """
    keys = [*CELL_KEY, *extra]
    columns = [*keys, "metric", "timestep", "n_seeds", "mean", "lower", "upper"]
    frames = []
    for metric in metrics:
        per_seed = seed_means(train, metric, by=(*keys, "timestep"))
        grouped = per_seed.groupby([*keys, "timestep"])[metric]
        stats = grouped.agg(["mean", "std", "count"]).reset_index()
        n = stats["count"].to_numpy(dtype=float)
        with np.errstate(invalid="ignore", divide="ignore"):
            tq = scipy.stats.t.ppf(0.5 + confidence / 2, np.where(n > 1, n - 1, np.nan))
            half = tq * stats["std"].to_numpy(dtype=float) / np.sqrt(n)
        stats["lower"] = stats["mean"] - half
        stats["upper"] = stats["mean"] + half
        stats["metric"] = metric
        stats = stats.rename(columns={"count": "n_seeds"})
        frames.append(stats[columns])
    if not frames:
        return pd.DataFrame(columns=columns)
    out = pd.concat(frames, ignore_index=True)
    return sort_frame(out, extra=(*extra, "metric", "timestep"))


NOISE_METRICS: tuple[str, ...] = ("success", "return", "violations", "interventions")
"""Per-episode metrics followed against the noise level."""


NOISE_QUANTITIES: tuple[str, ...] = ("obs_std", "action_std")
"""The noise columns that are a standard deviation (nominal 0); each `factor_<parameter>`
column is a factor (nominal 1)."""


NOISE_CURVE_COLUMNS: tuple[str, ...] = (
    *CELL_KEY,
    "axis",
    "level",
    "noise",
    "metric",
    "n_seeds",
    "mean",
    "lower",
    "upper",
)


def noise_axes(rows: pd.DataFrame) -> list[str]:
    """The quantities an evaluation under noise can vary in `rows`: `NOISE_QUANTITIES`,
    then the factor columns, sorted."""
    factors = sorted(str(c) for c in rows.columns if str(c).startswith("factor_"))
    return [*(q for q in NOISE_QUANTITIES if q in rows.columns), *factors]


def _nominal_level(axis: str) -> float:
    return 1.0 if axis.startswith("factor_") else 0.0


def noise_points(final: pd.DataFrame) -> pd.DataFrame:
    """The final rows placed on the axes of the noise study: columns `axis` and `level`.

    A row whose setting changes one quantity (a standard deviation above 0 or a factor other
    than 1) lies on that quantity's axis at its value; a nominal row (noise "none", or a
    setting that changes nothing) lies at the nominal level of every axis that its
    experiment (env, algorithm, RTA approach, configuration) has; a setting that changes
    several quantities at once lies on none and is left out.

    Args:
        final: final-evaluation rows with the noise columns (`rta_ablation.rows.NoiseLevel`);
            rows without them have no noise, so there are no points.
    """
    axes = noise_axes(final)
    if "noise" not in final.columns or not axes:
        return final.iloc[0:0].assign(axis=pd.Series(dtype=str), level=pd.Series(dtype=float))
    values = final[axes].to_numpy(dtype=float)
    active = values != np.array([_nominal_level(a) for a in axes])
    count = active.sum(axis=1)
    single = final[count == 1].copy()
    which = active[count == 1].argmax(axis=1)
    single["axis"] = np.asarray(axes, dtype=object)[which]
    single["level"] = values[count == 1][np.arange(len(single)), which]
    present = single[[*EXPERIMENT_KEY, "axis"]].drop_duplicates()
    nominal = final[count == 0].merge(present, on=list(EXPERIMENT_KEY))
    nominal["level"] = nominal["axis"].map(_nominal_level).astype(float)
    return pd.concat([single, nominal], ignore_index=True)


def noise_curves(
    final: pd.DataFrame,
    metrics: Sequence[str] = NOISE_METRICS,
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> pd.DataFrame:
    """Each metric against each noise quantity: the mean over seeds of the per-seed mean,
    with a percentile-bootstrap interval resampling seeds, per cell and level.

    Args:
        final: final-evaluation rows, nominal and under noise (see `noise_points`).
        metrics: metrics to follow.
        reps: bootstrap resamples.
        confidence: interval coverage.
        seed: report seed (one stream per cell, axis, level and metric).

    Returns:
        Columns `NOISE_CURVE_COLUMNS`: per cell, axis, level and metric the seeds, the mean
        and its interval (NaN bounds with one seed); `noise` holds the settings' labels.
    """
    points = noise_points(final)
    boot = Bootstrap(seed, reps, confidence)
    records = []
    group_key = [*CELL_KEY, "axis", "level"]
    for metric in metrics:
        if points.empty:
            break
        scores = seed_means(points, metric, by=group_key)
        labels = points.groupby(group_key)["noise"].agg(lambda s: ",".join(sorted(set(s))))
        for key, group in scores.groupby(group_key):
            values = group[metric].to_numpy(dtype=float)
            ci = boot.interval(values, mean_statistic, "noise", metric, *key)
            records.append(
                {
                    **dict(zip(group_key, key, strict=True)),
                    "noise": labels[key],
                    "metric": metric,
                    "n_seeds": len(values),
                    "mean": ci.point,
                    "lower": ci.lower,
                    "upper": ci.upper,
                }
            )
    frame = pd.DataFrame.from_records(records, columns=list(NOISE_CURVE_COLUMNS))
    return sort_frame(frame, extra=("metric", "axis", "level"))
