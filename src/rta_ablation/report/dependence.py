"""The dependence rule: does an agent trained with its RTA fall when the RTA is removed?"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from rta_ablation.report.estimators import Bootstrap, Interval, mean_statistic
from rta_ablation.report.names import PUNISHING_CONFIGS, trained_with_rta
from rta_ablation.report.stats import seed_means, sort_frame
from rta_ablation.rows import EXPERIMENT_KEY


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
    boot = Bootstrap(seed, reps, rule.confidence)
    final = final[final["rta"] != "none"]
    drops = {m: paired_seed_drops(final, m) for m in ("success", "return")}
    keys = final[list(EXPERIMENT_KEY)].drop_duplicates()
    results = []
    for env, algo, rta, config in sort_frame(keys).itertuples(index=False):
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
            intervals[metric] = boot.interval(
                values, mean_statistic, "dependence", metric, env, algo, rta, config, *stream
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
    return sort_frame(out, extra=(level,)).reset_index(drop=True)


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
