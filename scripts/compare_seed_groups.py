"""Trainings alone against the same trainings in groups: the same algorithm, statistically?

Reads two results folders of one grid (the same runs: `run_id`s), one trained with every
seed alone (`--seeds-per-process 1`) and one with the seeds in groups, and compares them
seed by seed (the same seed is the same agent up to the batched products' rounding):

- the final evaluation: per seed and evaluation mode (with and without the RTA) the mean
  return and success; the paired difference group − alone over seeds with its 95% t
  interval, and each arm's interquartile mean (IQM) over seeds with its 95% stratified
  bootstrap interval (rliable's estimator);
- the learning curves (the periodic evaluations): per evaluation step, each arm's IQM of
  the per-seed mean return with its interval, and the paired difference of the curves' mean
  over the steps (a seed's area under its curve);
- how many seeds are bitwise the same (final rows equal);
- the throughput: agent-steps per second of training time, from each run's provenance.

Prints the tables as Markdown; `--out` also writes them to a file, `--figure` the curves.

    python scripts/compare_seed_groups.py results/seed_groups_pendulum_alone \
        results/seed_groups_pendulum_group --figure docs/figures/studies/seed_groups_pendulum.png
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from rta_ablation.experiment.store import collect, finished_runs
from rta_ablation.report.effects import paired_effect
from rta_ablation.report.estimators import iqm_statistic, rng_for, stratified_bootstrap_ci

KEYS = ["env", "algo", "rta", "config", "seed"]


def _load(folder: Path) -> pd.DataFrame:
    rows = collect(folder)
    rows["mode"] = np.where(rows["eval_rta"].astype(bool), "with RTA", "without RTA")
    return rows


def _provenance(folder: Path) -> pd.DataFrame:
    records = []
    for run in finished_runs(folder):
        data = json.loads((run / "provenance.json").read_text(encoding="utf-8"))
        group = data.get("group") or {}
        records.append(
            {
                "run": run.name,
                "train_time_s": data["train_time_s"],
                "timesteps": data["timesteps"],
                "group_size": group.get("size", 1),
                "agent_steps_per_s": group.get(
                    "agent_steps_per_s", data["timesteps"] / max(data["train_time_s"], 1e-9)
                ),
            }
        )
    return pd.DataFrame(records)


def _interval(values: np.ndarray, key: str) -> str:
    ci = stratified_bootstrap_ci(values, iqm_statistic, rng=rng_for(0, key))
    return f"{ci.point:.2f} [{ci.lower:.2f}, {ci.upper:.2f}]"


def _effect(values: np.ndarray) -> str:
    e = paired_effect(values)
    return f"{e.point:+.3f} [{e.lower:+.3f}, {e.upper:+.3f}]"


def final_table(alone: pd.DataFrame, group: pd.DataFrame) -> list[str]:
    lines = [
        "| mode | metric | alone: IQM over seeds | group: IQM over seeds | "
        "group − alone, paired mean over seeds | seeds |",
        "|---|---|---|---|---|---:|",
    ]
    for mode in sorted(alone["mode"].unique()):
        for metric, column in (("return", "return"), ("success", "success")):
            per_seed = []
            for rows in (alone, group):
                final = rows[(rows["phase"] == "final") & (rows["mode"] == mode)]
                per_seed.append(final.groupby("seed")[column].mean().astype(float))
            a, g = per_seed[0].align(per_seed[1], join="inner")
            lines.append(
                f"| {mode} | {metric} | {_interval(a.to_numpy(), f'a{mode}{metric}')} | "
                f"{_interval(g.to_numpy(), f'g{mode}{metric}')} | "
                f"{_effect((g - a).to_numpy())} | {len(a)} |"
            )
    return lines


def curves(rows: pd.DataFrame, mode: str) -> pd.DataFrame:
    """Per seed (rows) and evaluation step (columns), the mean return."""
    train = rows[(rows["phase"] == "train") & (rows["mode"] == mode)]
    return train.groupby(["seed", "timestep"])["return"].mean().unstack("timestep")


def curve_table(alone: pd.DataFrame, group: pd.DataFrame, points: int) -> list[str]:
    lines = []
    for mode in sorted(alone["mode"].unique()):
        a, g = curves(alone, mode), curves(group, mode)
        a, g = a.align(g, join="inner")
        steps = list(a.columns)
        chosen = sorted(
            {steps[round(i * (len(steps) - 1) / max(points - 1, 1))] for i in range(points)}
        )
        lines += [
            "",
            f"Learning curve, {mode}: IQM of the per-seed mean return over seeds, 95% interval",
            "",
            "| step | alone | group | group − alone (paired) |",
            "|---:|---|---|---|",
        ]
        for step in chosen:
            lines.append(
                f"| {int(step):,} | {_interval(a[step].to_numpy(), f'ca{mode}{step}')} | "
                f"{_interval(g[step].to_numpy(), f'cg{mode}{step}')} | "
                f"{_effect((g[step] - a[step]).to_numpy())} |"
            )
        area = (g.mean(axis=1) - a.mean(axis=1)).to_numpy()
        lines.append(
            f"| mean over the {len(steps)} steps | {_interval(a.mean(axis=1).to_numpy(), 'aa')} | "
            f"{_interval(g.mean(axis=1).to_numpy(), 'ga')} | {_effect(area)} |"
        )
    return lines


def same_rows(alone: pd.DataFrame, group: pd.DataFrame) -> str:
    equal = 0
    seeds = sorted(set(alone["seed"]) & set(group["seed"]))
    columns = ["phase", "timestep", "eval_rta", "episode", "return", "length", "success"]
    for seed in seeds:
        a = alone[alone["seed"] == seed][columns].reset_index(drop=True)
        g = group[group["seed"] == seed][columns].reset_index(drop=True)
        equal += bool(a.equals(g))
    return (
        f"seeds whose rows are all bitwise the same alone and in the group: {equal} of {len(seeds)}"
    )


def throughput(alone: Path, group: Path) -> list[str]:
    a, g = _provenance(alone), _provenance(group)
    a_rate = a["timesteps"].sum() / a["train_time_s"].sum()
    g_rate = float(g["agent_steps_per_s"].median())
    return [
        "",
        f"training throughput (training time without evaluations, from provenance.json): "
        f"alone {a_rate:.0f} agent-steps/s over {len(a)} trainings one after another; "
        f"group sizes {sorted(set(g['group_size']))}: {g_rate:.0f} agent-steps/s "
        f"({g_rate / a_rate:.2f}x)",
    ]


def figure(alone: pd.DataFrame, group: pd.DataFrame, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    modes = sorted(alone["mode"].unique())
    fig, axes = plt.subplots(1, len(modes), figsize=(5 * len(modes), 3.5), squeeze=False)
    for ax, mode in zip(axes[0], modes, strict=True):
        for rows, label in ((alone, "alone"), (group, "in a group")):
            c = curves(rows, mode)
            points = [
                stratified_bootstrap_ci(c[s].to_numpy(), iqm_statistic, rng=rng_for(1, label, s))
                for s in c.columns
            ]
            x = np.asarray(c.columns, dtype=float)
            ax.plot(x, [p.point for p in points], label=label)
            ax.fill_between(
                x, [p.lower for p in points], [p.upper for p in points], alpha=0.25, linewidth=0
            )
        ax.set_title(f"{mode}: IQM over seeds, 95% CI")
        ax.set_xlabel("training step")
        ax.set_ylabel("evaluation return")
        ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("alone", type=Path, help="results folder, every seed trained alone")
    parser.add_argument("group", type=Path, help="results folder, the seeds in groups")
    parser.add_argument("--points", type=int, default=5, help="learning-curve steps shown")
    parser.add_argument("--out", type=Path, help="also write the tables to this file")
    parser.add_argument("--figure", type=Path, help="write the learning curves here")
    args = parser.parse_args(argv)
    alone, group = _load(args.alone), _load(args.group)
    first = alone.iloc[0]
    lines = [
        f"{first['env']} {first['algo']} {first['config']}: {args.alone} against {args.group}",
        "",
        "Final evaluation",
        "",
        *final_table(alone, group),
        *curve_table(alone, group, args.points),
        "",
        same_rows(alone, group),
        *throughput(args.alone, args.group),
    ]
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text + "\n", encoding="utf-8")
    if args.figure:
        figure(alone, group, args.figure)
    return 0


if __name__ == "__main__":
    sys.exit(main())
