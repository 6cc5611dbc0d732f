"""Per-cell statistics of evaluation rows: pooled summaries, IQM and improvement tables."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations

import pandas as pd

from rta_ablation.report.estimators import Bootstrap, iqm, iqm_statistic
from rta_ablation.report.names import ordered
from rta_ablation.rows import EPISODE_METRICS, EXPERIMENT_KEY

CELL_KEY: tuple[str, ...] = (*EXPERIMENT_KEY, "eval_rta")
"""One table cell: a run configuration evaluated with (True) or without (False) the RTA."""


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
    return sort_frame(pd.DataFrame.from_records(records, columns=columns))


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
    boot = Bootstrap(seed, reps, confidence)
    records = []
    for metric in metrics:
        scores = seed_means(final, metric)
        for key, group in scores.groupby(list(CELL_KEY)):
            values = group[metric].to_numpy()
            ci = boot.interval(values, iqm_statistic, "iqm", metric, *key)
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
    return sort_frame(pd.DataFrame.from_records(records, columns=columns), extra=("metric",))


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
    boot = Bootstrap(seed, reps, confidence)
    records = []
    for metric in metrics:
        scores = seed_means(final, metric)
        for key, group in scores.groupby(group_key):
            by_config = {
                str(c): g[metric].to_numpy() for c, g in group.groupby("config", sort=False)
            }
            for cx, cy in combinations(ordered("config", by_config), 2):
                ci = boot.improvement(by_config[cx], by_config[cy], "poi", metric, *key, cx, cy)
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
    frame = sort_frame(frame, extra=("metric",))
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
    boot = Bootstrap(seed, reps, confidence)
    records = []
    for (algo, config, eval_rta), group in scores.groupby(["algo", "config", "eval_rta"]):
        table = group.pivot_table(index="seed", columns=["env", "rta"], values=metric)
        table = table.dropna(axis=0, how="any")
        mat = table.to_numpy(dtype=float)
        ci = boot.interval(mat, iqm_statistic, "aggregate_iqm", metric, algo, config, eval_rta)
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
    return sort_frame(frame)


def sort_frame(frame: pd.DataFrame, extra: Sequence[str] = ()) -> pd.DataFrame:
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
