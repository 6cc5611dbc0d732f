"""Statistics of evaluation rows: pooled cells, bootstrap CIs, IQM, improvement, dependence."""

from __future__ import annotations

import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations

import numpy as np
import pandas as pd
import rliable.metrics
import scipy.stats

from rta_ablation.report.names import PUNISHING_CONFIGS, ordered, trained_with_rta
from rta_ablation.rows import EPISODE_METRICS, EXPERIMENT_KEY

CELL_KEY: tuple[str, ...] = (*EXPERIMENT_KEY, "eval_rta")
"""One table cell: a run configuration evaluated with (True) or without (False) the RTA."""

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


@dataclass(frozen=True)
class SeedPlan:
    """How many seeds each env × algorithm was meant to have, to detect partial cells.

    Attributes:
        counts: planned number of seeds per (env, algo).
        seen: every seed seen in the rows per (env, algo), sorted.
    """

    counts: Mapping[tuple[str, str], int]
    seen: Mapping[tuple[str, str], tuple[int, ...]]

    @classmethod
    def from_rows(cls, rows: pd.DataFrame, planned_seeds: int | None = None) -> SeedPlan:
        """Derive the plan from the rows.

        Args:
            rows: episode rows (any phase).
            planned_seeds: seeds planned for every env × algorithm; by default the largest
                number of distinct seeds of any cell (env, algo, rta, config, eval_rta, phase)
                of that env × algorithm.
        """
        counts: dict[tuple[str, str], int] = {}
        seen: dict[tuple[str, str], tuple[int, ...]] = {}
        if rows.empty:
            return cls(counts=counts, seen=seen)
        per_cell = rows.groupby([*CELL_KEY, "phase"])["seed"].nunique()
        most = per_cell.groupby(level=["env", "algo"]).max()
        for (env, algo), n in most.items():
            counts[(str(env), str(algo))] = int(planned_seeds if planned_seeds is not None else n)
        for (env, algo), seeds in rows.groupby(["env", "algo"])["seed"]:
            seen[(str(env), str(algo))] = tuple(sorted(int(s) for s in seeds.unique()))
        return cls(counts=counts, seen=seen)

    def planned(self, env: str, algo: str) -> int:
        """Planned seeds of one env × algorithm (0 if it never appears)."""
        return self.counts.get((env, algo), 0)

    def missing(self, env: str, algo: str, seeds: Iterable[int]) -> tuple[int, ...]:
        """Seeds seen elsewhere for this env × algorithm but absent from `seeds`."""
        present = set(seeds)
        return tuple(s for s in self.seen.get((env, algo), ()) if s not in present)


@dataclass(frozen=True)
class DependenceRule:
    """The explicit rule that flags an agent as dependent on its RTA.

    For every seed, the drop is (mean over that seed's final episodes evaluated with the RTA)
    minus (the same without the RTA), for success and for return. The mean drop over seeds gets
    a percentile-bootstrap interval resampling seeds. A configuration trained with the RTA is
    "dependent" when the lower bound of the success drop exceeds `success_margin` and the lower
    bound of the return drop exceeds `return_margin`: both fall significantly when the RTA is
    removed, the paper's criterion made testable.

    Attributes:
        success_margin: smallest success-rate drop that counts (0.05 = 5 percentage points).
        return_margin: smallest return drop that counts (0: any significant drop; returns are
            on different scales in different envs).
        confidence: coverage of the bootstrap intervals.
        min_seeds: fewer paired seeds than this give the verdict "too few seeds".
    """

    success_margin: float = 0.05
    return_margin: float = 0.0
    confidence: float = 0.95
    min_seeds: int = 2

    def describe(self) -> str:
        """One sentence stating the rule, for captions and the index."""
        pct = round(100 * self.confidence)
        return (
            f"dependent: trained with the RTA, and the {pct}% bootstrap CI (over seeds) of the "
            f"per-seed drop with RTA minus without lies above {self.success_margin:g} for "
            f"success and above {self.return_margin:g} for return"
        )


@dataclass(frozen=True)
class DependenceResult:
    """The dependence test of one env × algorithm × RTA approach × configuration.

    Attributes:
        env, algo, rta, config: the experiment.
        n_seeds: seeds with final episodes both with and without the RTA.
        trained_with_rta: whether the configuration trains with the RTA; otherwise the drop
            measures how much the RTA helps at deployment, not a learned dependence.
        success_drop: mean over seeds of success with RTA minus without, with its interval.
        return_drop: the same for return.
        verdict: "dependent", "not dependent", "control" (not trained with the RTA) or
            "too few seeds".
    """

    env: str
    algo: str
    rta: str
    config: str
    n_seeds: int
    trained_with_rta: bool
    success_drop: Interval
    return_drop: Interval
    verdict: str

    @property
    def dependent(self) -> bool:
        """Whether the rule flags this agent as dependent on the RTA."""
        return self.verdict == "dependent"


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


def seed_means(rows: pd.DataFrame, metric: str, by: Sequence[str] = CELL_KEY) -> pd.DataFrame:
    """Mean of `metric` per seed within each group: the score of one run.

    Args:
        rows: episode rows.
        metric: a metric column, e.g. "return".
        by: grouping columns (the seed is added).

    Returns:
        Columns `by` + "seed" + `metric`, one row per group and seed.
    """
    return rows.groupby([*by, "seed"], as_index=False)[metric].mean()


def summarize_final(final: pd.DataFrame, plan: SeedPlan | None = None) -> pd.DataFrame:
    """Mean ± population std of every metric per cell, pooling all episodes of all seeds.

    Args:
        final: final-evaluation rows.
        plan: planned seeds; by default `SeedPlan.from_rows(final)`.

    Returns:
        One row per cell (`CELL_KEY`) with `n_seeds`, `planned_seeds`, `n_episodes`,
        `missing_seeds` (text), `complete` and `<metric>_mean`, `<metric>_std` for
        `EPISODE_METRICS`.
    """
    plan = plan or SeedPlan.from_rows(final)
    columns = [
        *CELL_KEY,
        "n_seeds",
        "planned_seeds",
        "n_episodes",
        "missing_seeds",
        "complete",
        *(f"{m}_{s}" for m in EPISODE_METRICS for s in ("mean", "std")),
    ]
    if final.empty:
        return pd.DataFrame(columns=columns)
    grouped = final.groupby(list(CELL_KEY))
    means = grouped[list(EPISODE_METRICS)].mean()
    stds = grouped[list(EPISODE_METRICS)].std(ddof=0)
    records = []
    for key, group in grouped:
        env, algo = str(key[0]), str(key[1])
        seeds = sorted(int(s) for s in group["seed"].unique())
        planned = plan.planned(env, algo)
        record: dict[str, object] = dict(zip(CELL_KEY, key, strict=True))
        record.update(
            n_seeds=len(seeds),
            planned_seeds=planned,
            n_episodes=len(group),
            missing_seeds=", ".join(str(s) for s in plan.missing(env, algo, seeds)),
            complete=len(seeds) >= planned,
        )
        for m in EPISODE_METRICS:
            record[f"{m}_mean"] = float(means.loc[key, m])
            record[f"{m}_std"] = float(stds.loc[key, m])
        records.append(record)
    return _sort_frame(pd.DataFrame.from_records(records, columns=columns))


def iqm_table(
    final: pd.DataFrame,
    metrics: Sequence[str] = ("return", "success"),
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> pd.DataFrame:
    """IQM over seeds of the per-seed mean, with a stratified-bootstrap interval, per cell.

    Args:
        final: final-evaluation rows.
        metrics: metrics to summarise.
        reps: bootstrap resamples.
        confidence: interval coverage.
        seed: report seed.

    Returns:
        One row per cell and metric: `CELL_KEY`, metric, n_seeds, mean (of seed means),
        iqm, lower, upper.
    """
    records = []
    for metric in metrics:
        scores = seed_means(final, metric)
        for key, group in scores.groupby(list(CELL_KEY)):
            values = group[metric].to_numpy()
            ci = stratified_bootstrap_ci(
                values,
                iqm_statistic,
                rng=rng_for(seed, "iqm", metric, *key),
                reps=reps,
                confidence=confidence,
            )
            records.append(
                {
                    **dict(zip(CELL_KEY, key, strict=True)),
                    "metric": metric,
                    "n_seeds": len(values),
                    "mean": float(values.mean()),
                    "iqm": iqm(values[:, None]),
                    "lower": ci.lower,
                    "upper": ci.upper,
                }
            )
    columns = [*CELL_KEY, "metric", "n_seeds", "mean", "iqm", "lower", "upper"]
    return _sort_frame(pd.DataFrame.from_records(records, columns=columns), extra=("metric",))


def poi_table(
    final: pd.DataFrame,
    metrics: Sequence[str] = ("return", "success"),
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> pd.DataFrame:
    """Probability of improvement between every pair of configurations of one experiment.

    Runs are seeds, scores their mean final `metric`; pairs (X, Y) follow the paper's order of
    configurations, X first. P(Y > X) is 1 - P(X > Y).

    Args:
        final: final-evaluation rows.
        metrics: metrics to compare.
        reps: bootstrap resamples.
        confidence: interval coverage.
        seed: report seed.

    Returns:
        Columns env, algo, rta, eval_rta, metric, config_x, config_y, n_x, n_y, poi, lower,
        upper.
    """
    group_key = ["env", "algo", "rta", "eval_rta"]
    records = []
    for metric in metrics:
        scores = seed_means(final, metric)
        for key, group in scores.groupby(group_key):
            by_config = {
                str(c): g[metric].to_numpy() for c, g in group.groupby("config", sort=False)
            }
            for cx, cy in combinations(ordered("config", by_config), 2):
                ci = probability_of_improvement_ci(
                    by_config[cx],
                    by_config[cy],
                    rng=rng_for(seed, "poi", metric, *key, cx, cy),
                    reps=reps,
                    confidence=confidence,
                )
                records.append(
                    {
                        **dict(zip(group_key, key, strict=True)),
                        "metric": metric,
                        "config_x": cx,
                        "config_y": cy,
                        "n_x": len(by_config[cx]),
                        "n_y": len(by_config[cy]),
                        "poi": ci.point,
                        "lower": ci.lower,
                        "upper": ci.upper,
                    }
                )
    columns = [*group_key, "metric", "config_x", "config_y", "n_x", "n_y", "poi", "lower", "upper"]
    frame = pd.DataFrame.from_records(records, columns=columns)
    if frame.empty:
        return frame
    frame = _sort_frame(frame, extra=("metric",))
    return frame


def aggregate_iqm_table(
    final: pd.DataFrame,
    metric: str = "success",
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> pd.DataFrame:
    """IQM across tasks (env × RTA approach) per algorithm × configuration × evaluation mode.

    Runs are the seeds common to every task of the group, so the score matrix is
    (seeds × tasks) and the bootstrap is stratified by task. Only meaningful for a metric on
    one scale across envs, such as success.

    Args:
        final: final-evaluation rows.
        metric: the metric to aggregate.
        reps: bootstrap resamples.
        confidence: interval coverage.
        seed: report seed.

    Returns:
        Columns algo, config, eval_rta, metric, n_tasks, n_seeds, iqm, lower, upper.
    """
    scores = seed_means(final, metric)
    records = []
    for (algo, config, eval_rta), group in scores.groupby(["algo", "config", "eval_rta"]):
        table = group.pivot_table(index="seed", columns=["env", "rta"], values=metric)
        table = table.dropna(axis=0, how="any")
        mat = table.to_numpy(dtype=float)
        ci = stratified_bootstrap_ci(
            mat,
            iqm_statistic,
            rng=rng_for(seed, "aggregate_iqm", metric, algo, config, eval_rta),
            reps=reps,
            confidence=confidence,
        )
        records.append(
            {
                "algo": algo,
                "config": config,
                "eval_rta": eval_rta,
                "metric": metric,
                "n_tasks": mat.shape[1],
                "n_seeds": mat.shape[0],
                "iqm": iqm(mat) if mat.size else float("nan"),
                "lower": ci.lower,
                "upper": ci.upper,
            }
        )
    columns = ["algo", "config", "eval_rta", "metric", "n_tasks", "n_seeds", "iqm", "lower"]
    frame = pd.DataFrame.from_records(records, columns=[*columns, "upper"])
    return _sort_frame(frame)


def paired_seed_drops(final: pd.DataFrame, metric: str) -> pd.DataFrame:
    """Per experiment and seed: mean `metric` with RTA, without, and the drop (with − without).

    Only seeds evaluated both ways appear.

    Args:
        final: final-evaluation rows.
        metric: e.g. "success" or "return".

    Returns:
        Columns env, algo, rta, config, seed, with_rta, without_rta, drop.
    """
    scores = seed_means(final, metric)
    wide = scores.pivot_table(index=[*EXPERIMENT_KEY, "seed"], columns="eval_rta", values=metric)
    for flag in (True, False):
        if flag not in wide.columns:
            wide[flag] = np.nan
    wide = wide.dropna(subset=[True, False]).reset_index()
    out = wide[[*EXPERIMENT_KEY, "seed"]].copy()
    out["with_rta"] = wide[True].to_numpy(dtype=float)
    out["without_rta"] = wide[False].to_numpy(dtype=float)
    out["drop"] = out["with_rta"] - out["without_rta"]
    return out


def dependence_test(
    final: pd.DataFrame,
    rule: DependenceRule | None = None,
    *,
    reps: int = 2000,
    seed: int = 0,
    stream: Sequence[object] = (),
) -> tuple[DependenceResult, ...]:
    """Apply the dependence rule to every experiment evaluated both with and without its RTA.

    Args:
        final: final-evaluation rows.
        rule: the rule; `DependenceRule()` by default.
        reps: bootstrap resamples.
        seed: report seed.
        stream: extra names of each bootstrap's random stream (e.g. the punishment level),
            so subsets of the rows reported side by side get streams of their own.

    Returns:
        One result per experiment (env, algo, rta, config), in the paper's order.
    """
    rule = rule or DependenceRule()
    final = final[final["rta"] != "none"]
    drops = {m: paired_seed_drops(final, m) for m in ("success", "return")}
    keys = final[list(EXPERIMENT_KEY)].drop_duplicates()
    results = []
    for env, algo, rta, config in _sort_frame(keys).itertuples(index=False):
        intervals = {}
        n_seeds = 0
        for metric, frame in drops.items():
            sel = frame[
                (frame["env"] == env)
                & (frame["algo"] == algo)
                & (frame["rta"] == rta)
                & (frame["config"] == config)
            ]
            values = sel["drop"].to_numpy(dtype=float)
            n_seeds = len(values)
            intervals[metric] = stratified_bootstrap_ci(
                values,
                mean_statistic,
                rng=rng_for(seed, "dependence", metric, env, algo, rta, config, *stream),
                reps=reps,
                confidence=rule.confidence,
            )
        trained = trained_with_rta(str(config))
        success, ret = intervals["success"], intervals["return"]
        if n_seeds < rule.min_seeds:
            verdict = "too few seeds"
        elif not trained:
            verdict = "control"
        elif success.lower > rule.success_margin and ret.lower > rule.return_margin:
            verdict = "dependent"
        else:
            verdict = "not dependent"
        results.append(
            DependenceResult(
                env=str(env),
                algo=str(algo),
                rta=str(rta),
                config=str(config),
                n_seeds=n_seeds,
                trained_with_rta=trained,
                success_drop=success,
                return_drop=ret,
                verdict=verdict,
            )
        )
    return tuple(results)


def level_dependence(
    final: pd.DataFrame,
    rule: DependenceRule | None = None,
    *,
    reps: int = 2000,
    seed: int = 0,
    level: str = "punishment_scale",
) -> pd.DataFrame:
    """`dependence_test` at each punishment level of the punishing configurations.

    Args:
        final: final-evaluation rows with a `level` column.
        rule: the rule; `DependenceRule()` by default.
        reps: bootstrap resamples.
        seed: report seed.
        level: the column holding each row's level.

    Returns:
        `dependence_frame` columns with `level` after `config`, one row per experiment and
        level, sorted by experiment, then level; only configurations that punish.
    """
    punishing = final[final["config"].map(lambda c: c in PUNISHING_CONFIGS)]
    frames = []
    for value in sorted(set(punishing[level])):
        at = punishing[punishing[level] == value]
        frame = dependence_frame(
            dependence_test(at, rule, reps=reps, seed=seed, stream=(level, repr(float(value))))
        )
        frame.insert(4, level, float(value))
        frames.append(frame)
    if not frames:
        return dependence_frame(()).assign(**{level: []})
    out = pd.concat(frames, ignore_index=True)
    return _sort_frame(out, extra=(level,)).reset_index(drop=True)


def dependence_frame(results: Iterable[DependenceResult]) -> pd.DataFrame:
    """The dependence results as a flat table (one row per experiment)."""
    records = [
        {
            "env": r.env,
            "algo": r.algo,
            "rta": r.rta,
            "config": r.config,
            "n_seeds": r.n_seeds,
            "trained_with_rta": r.trained_with_rta,
            "success_drop": r.success_drop.point,
            "success_drop_lower": r.success_drop.lower,
            "success_drop_upper": r.success_drop.upper,
            "return_drop": r.return_drop.point,
            "return_drop_lower": r.return_drop.lower,
            "return_drop_upper": r.return_drop.upper,
            "verdict": r.verdict,
            "dependent": r.dependent,
        }
        for r in results
    ]
    columns = [
        "env",
        "algo",
        "rta",
        "config",
        "n_seeds",
        "trained_with_rta",
        "success_drop",
        "success_drop_lower",
        "success_drop_upper",
        "return_drop",
        "return_drop_lower",
        "return_drop_upper",
        "verdict",
        "dependent",
    ]
    return pd.DataFrame.from_records(records, columns=columns)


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
    return _sort_frame(out, extra=(*extra, "metric", "timestep"))


def _sort_frame(frame: pd.DataFrame, extra: Sequence[str] = ()) -> pd.DataFrame:
    """Rows in the paper's order of env, RTA approach, algorithm, configuration."""
    if frame.empty:
        return frame.reset_index(drop=True)
    keys: list[str] = []
    ranks: dict[str, pd.Series] = {}
    for kind in ("env", "rta", "algo", "config"):
        if kind in frame.columns:
            order = {name: i for i, name in enumerate(ordered(kind, frame[kind].astype(str)))}
            ranks[f"_rank_{kind}"] = frame[kind].astype(str).map(order)
            keys.append(f"_rank_{kind}")
    ranked = frame.assign(**ranks)
    if "eval_rta" in frame.columns:
        ranked["_rank_eval"] = ~ranked["eval_rta"].astype(bool)
        keys.append("_rank_eval")
    keys.extend(c for c in extra if c in frame.columns)
    ranked = ranked.sort_values(keys, kind="stable")
    return ranked.drop(columns=[k for k in keys if k.startswith("_rank")]).reset_index(drop=True)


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
    records = []
    group_key = [*CELL_KEY, "axis", "level"]
    for metric in metrics:
        if points.empty:
            break
        scores = seed_means(points, metric, by=group_key)
        labels = points.groupby(group_key)["noise"].agg(lambda s: ",".join(sorted(set(s))))
        for key, group in scores.groupby(group_key):
            values = group[metric].to_numpy(dtype=float)
            ci = stratified_bootstrap_ci(
                values,
                mean_statistic,
                rng=rng_for(seed, "noise", metric, *key),
                reps=reps,
                confidence=confidence,
            )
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
    return _sort_frame(frame, extra=("metric", "axis", "level"))
