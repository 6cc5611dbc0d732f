"""Summarise a retraining study's collected rows: from scratch against retrained, with and
without the RTA at evaluation, per env and filter; prints a Markdown table and draws a figure.

Usage: python scripts/retraining_study.py ROWS.csv.gz FIGURE.png [--reps 2000]
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from rta_ablation.report.estimators import Bootstrap, mean_statistic
from rta_ablation.report.figures import save_png
from rta_ablation.report.load import PARENT_COLUMN, load_rows
from rta_ablation.report.names import display_name

if TYPE_CHECKING:
    from matplotlib.figure import Figure

METRICS = ("success", "return", "violations", "interventions")
"""Per-episode metrics summarised; interventions only with the RTA on (0 without it)."""
DIGITS = {"success": 2, "return": 1, "violations": 1, "interventions": 1}


def arm(row: pd.Series) -> str:
    """Which arm of the study a run is: retrained, trained from scratch, or the parent."""
    if row[PARENT_COLUMN]:
        return f"retrained ({display_name('config', row['config'])})"
    return f"from scratch ({display_name('config', row['config'])})"


def summarise(rows: pd.DataFrame, reps: int = 2000, seed: int = 0) -> pd.DataFrame:
    """Mean over seeds of the per-seed final mean, with a 95% bootstrap interval over seeds,
    per env, filter, arm, evaluation mode and metric."""
    final = rows[rows["phase"] == "final"].copy()
    if PARENT_COLUMN not in final.columns:
        final[PARENT_COLUMN] = ""
    final["arm"] = final.apply(arm, axis=1)
    boot = Bootstrap(seed, reps)
    records = []
    keys = ["env", "rta", "arm", "eval_rta"]
    for metric in METRICS:
        per_seed = final.groupby([*keys, "seed"], as_index=False)[metric].mean()
        steps = final.groupby(keys)["timestep"].max()
        for (env, rta, name, eval_rta), part in per_seed.groupby(keys):
            scores = part[metric].to_numpy(dtype=float)
            ci = boot.interval(scores, mean_statistic, "retraining", metric, env, name, eval_rta)
            records.append(
                {
                    "env": env,
                    "rta": rta,
                    "arm": name,
                    "eval_rta": bool(eval_rta),
                    "metric": metric,
                    "n_seeds": len(part),
                    "steps": int(steps[(env, rta, name, eval_rta)]),
                    "mean": ci.point,
                    "lower": ci.lower,
                    "upper": ci.upper,
                }
            )
    return pd.DataFrame.from_records(records)


def markdown(summary: pd.DataFrame) -> str:
    """One line per env, filter, arm and evaluation mode: each metric with its interval
    (interventions only with the RTA on)."""
    lines = [
        "| env | filter | arm | own steps | RTA at evaluation | seeds | "
        + " | ".join(f"{m} [95% CI]" for m in METRICS)
        + " |",
        "|---|---|---|---:|---|---:|" + "---|" * len(METRICS),
    ]
    wide = summary.set_index(["env", "rta", "arm", "eval_rta", "metric"])
    for env, rta, name, eval_rta in sorted(
        {k[:4] for k in wide.index}, key=lambda k: (k[0], k[1], k[2], not k[3])
    ):
        cells = []
        for metric in METRICS:
            r = wide.loc[(env, rta, name, eval_rta, metric)]
            d = DIGITS[metric]
            cells.append(
                "–"
                if metric == "interventions" and not eval_rta
                else f"{r['mean']:.{d}f} [{r['lower']:.{d}f}, {r['upper']:.{d}f}]"
            )
        r = wide.loc[(env, rta, name, eval_rta, "success")]
        lines.append(
            f"| {display_name('env', env)} | {display_name('rta', rta)} | {name} | "
            f"{int(r['steps']):,} | {'on' if eval_rta else 'off'} | {int(r['n_seeds'])} | "
            + " | ".join(cells)
            + " |"
        )
    return "\n".join(lines)


def plot(summary: pd.DataFrame) -> Figure:
    """Per env and filter, a row of panels (one per metric): each arm with and without the
    RTA, with intervals."""
    from matplotlib.figure import Figure

    groups = sorted({(e, r) for e, r in zip(summary["env"], summary["rta"], strict=True)})
    fig = Figure(figsize=(4.2 * len(METRICS), 3.4 * len(groups) + 0.4), layout="constrained")
    axes = fig.subplots(len(groups), len(METRICS), squeeze=False)
    for r, (env, rta) in enumerate(groups):
        for c, metric in enumerate(METRICS):
            ax = axes[r][c]
            part = summary[
                (summary["env"] == env) & (summary["rta"] == rta) & (summary["metric"] == metric)
            ]
            arms = sorted(set(part["arm"]))
            modes = (True,) if metric == "interventions" else (True, False)
            for k, eval_rta in enumerate(modes):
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
                    color=f"C{k}",
                    label=f"RTA {'on' if eval_rta else 'off'}",
                )
            ax.set_xticks(range(len(arms)), [a.replace(" (", "\n(") for a in arms], fontsize=7)
            ax.set_title(
                f"{display_name('env', env)}, {display_name('rta', rta)}: final {metric}",
                fontsize=9,
            )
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
