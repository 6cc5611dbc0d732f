"""Summarise a retraining study's collected rows: from scratch against retrained, with and
without the RTA at evaluation; prints a Markdown table and draws a figure.

Usage: python scripts/retraining_study.py ROWS.csv.gz FIGURE.png [--reps 2000]
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from rta_ablation.report.figures import save_png
from rta_ablation.report.load import PARENT_COLUMN, load_rows
from rta_ablation.report.names import display_name
from rta_ablation.report.stats import mean_statistic, rng_for, stratified_bootstrap_ci

if TYPE_CHECKING:
    from matplotlib.figure import Figure

METRICS = ("success", "return")


def arm(row: pd.Series) -> str:
    """Which arm of the study a run is: retrained, trained from scratch, or the parent."""
    if row[PARENT_COLUMN]:
        return f"retrained ({display_name('config', row['config'])})"
    return f"from scratch ({display_name('config', row['config'])})"


def summarise(rows: pd.DataFrame, reps: int = 2000, seed: int = 0) -> pd.DataFrame:
    """Mean over seeds of the per-seed final mean, with a 95% bootstrap interval over seeds,
    per env, arm, evaluation mode and metric."""
    final = rows[rows["phase"] == "final"].copy()
    if PARENT_COLUMN not in final.columns:
        final[PARENT_COLUMN] = ""
    final["arm"] = final.apply(arm, axis=1)
    records = []
    keys = ["env", "arm", "eval_rta"]
    for metric in METRICS:
        per_seed = final.groupby([*keys, "seed"], as_index=False)[metric].mean()
        steps = final.groupby(keys)["timestep"].max()
        for (env, name, eval_rta), part in per_seed.groupby(keys):
            ci = stratified_bootstrap_ci(
                part[metric].to_numpy(dtype=float),
                mean_statistic,
                rng=rng_for(seed, "retraining", metric, env, name, eval_rta),
                reps=reps,
            )
            records.append(
                {
                    "env": env,
                    "arm": name,
                    "eval_rta": bool(eval_rta),
                    "metric": metric,
                    "n_seeds": len(part),
                    "steps": int(steps[(env, name, eval_rta)]),
                    "mean": ci.point,
                    "lower": ci.lower,
                    "upper": ci.upper,
                }
            )
    return pd.DataFrame.from_records(records)


def markdown(summary: pd.DataFrame) -> str:
    """One line per env, arm and evaluation mode: success and return with intervals."""
    lines = [
        "| env | arm | own steps | RTA at evaluation | seeds | success [95% CI] | "
        "return [95% CI] |",
        "|---|---|---:|---|---:|---|---|",
    ]
    wide = summary.set_index(["env", "arm", "eval_rta", "metric"])
    for env, name, eval_rta in sorted(
        {k[:3] for k in wide.index}, key=lambda k: (k[0], k[1], not k[2])
    ):
        cells = []
        for metric, digits in (("success", 2), ("return", 1)):
            r = wide.loc[(env, name, eval_rta, metric)]
            cells.append(
                f"{r['mean']:.{digits}f} [{r['lower']:.{digits}f}, {r['upper']:.{digits}f}]"
            )
        r = wide.loc[(env, name, eval_rta, "success")]
        lines.append(
            f"| {display_name('env', env)} | {name} | {int(r['steps']):,} | "
            f"{'on' if eval_rta else 'off'} | {int(r['n_seeds'])} | {cells[0]} | {cells[1]} |"
        )
    return "\n".join(lines)


def plot(summary: pd.DataFrame) -> Figure:
    """Per env, success and return of each arm with and without the RTA, with intervals."""
    from matplotlib.figure import Figure

    envs = sorted(set(summary["env"]))
    fig = Figure(figsize=(10, 3.2 * len(envs) + 0.4), layout="constrained")
    axes = fig.subplots(len(envs), 2, squeeze=False)
    for r, env in enumerate(envs):
        for c, metric in enumerate(METRICS):
            ax = axes[r][c]
            part = summary[(summary["env"] == env) & (summary["metric"] == metric)]
            arms = sorted(set(part["arm"]))
            for k, eval_rta in enumerate((True, False)):
                sel = part[part["eval_rta"] == eval_rta].set_index("arm").reindex(arms)
                x = [i + (k - 0.5) * 0.35 for i in range(len(arms))]
                y = sel["mean"].to_numpy(dtype=float)
                err = [
                    y - sel["lower"].to_numpy(dtype=float),
                    sel["upper"].to_numpy(dtype=float) - y,
                ]
                ax.bar(
                    x,
                    y,
                    width=0.35,
                    yerr=err,
                    capsize=3,
                    label=f"RTA {'on' if eval_rta else 'off'}",
                )
            ax.set_xticks(range(len(arms)), arms, fontsize=7)
            ax.set_title(f"{display_name('env', env)}: final {metric}", fontsize=9)
            ax.grid(alpha=0.3, axis="y")
            if r == 0 and c == 0:
                ax.legend(fontsize=8)
    fig.suptitle(
        "Trained with the RTA from scratch vs retrained with it (mean over seeds, 95% CI)",
        fontsize=10,
    )
    return fig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rows", type=Path)
    parser.add_argument("figure", type=Path)
    parser.add_argument("--reps", type=int, default=2000)
    args = parser.parse_args()
    summary = summarise(load_rows(args.rows), reps=args.reps)
    print(markdown(summary))
    save_png(plot(summary), args.figure)


if __name__ == "__main__":
    main()
