"""Tidy table of the learners' per-update scalars (TensorBoard) of finished runs.

One row per run and update: `run`, `env`, `algo`, `rta`, `config`, `seed`, `preset`,
`timestep`, then one column per scalar (PPO: `approx_kl`, `actor_steps`, `std`,
`policy_gradient_loss`, `value_loss`; whatever `train/*` tags the run logged). With
`--summary`, it also prints each run's medians over quarters of its training.

    python scripts/training_diagnostics.py results/reproduction_docking2d_ppo \\
        --config rta_punishment baseline --out docs/data/training_diagnostics.csv.gz --summary
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from rta_ablation.experiment.store import finished_runs, write_table
from rta_ablation.training.configurations import CONFIGURATIONS
from rta_ablation.training.run_folder import load_run_config


def run_scalars(run: Path) -> pd.DataFrame:
    """The `train/*` scalars of one run folder, one row per logged step."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    frames = []
    for events in sorted((run / "tensorboard").rglob("events.out.tfevents.*")):
        acc = EventAccumulator(str(events), size_guidance={"scalars": 0})
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            if not tag.startswith("train/"):
                continue
            values = acc.Scalars(tag)
            frames.append(
                pd.DataFrame(
                    {
                        "timestep": [v.step for v in values],
                        "name": tag.removeprefix("train/"),
                        "value": [v.value for v in values],
                    }
                )
            )
    if not frames:
        return pd.DataFrame()
    long = pd.concat(frames, ignore_index=True)
    wide = long.pivot_table(index="timestep", columns="name", values="value", aggfunc="last")
    wide.columns.name = None
    return wide.reset_index()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path, nargs="+", help="results folder(s)")
    parser.add_argument("--out", type=Path, required=True, help=".csv, .csv.gz or .parquet")
    parser.add_argument("--config", nargs="*", default=None, help="only these configurations")
    parser.add_argument("--rta", nargs="*", default=None, help="only runs with these filters")
    parser.add_argument("--summary", action="store_true", help="print medians per quarter")
    args = parser.parse_args(argv)
    if args.out.exists():
        print(f"training_diagnostics: error: {args.out} exists already", file=sys.stderr)
        return 2
    frames = []
    seen: set[tuple[object, ...]] = set()
    for results in args.results:
        for run in finished_runs(results):
            config = load_run_config(run)
            if args.config and config.configuration not in args.config:
                continue
            if args.rta and config.rta not in args.rta:
                continue
            # Runs of a shared training carry the same learner: keep one of them.
            with_rta = CONFIGURATIONS[config.configuration].rta_in_training
            key = (
                config.env,
                config.algo,
                config.configuration,
                config.seed,
                config.preset,
                config.total_timesteps,
                config.task_variant,
                config.rta if with_rta else "*",
            )
            if key in seen:
                continue
            seen.add(key)
            scalars = run_scalars(run)
            if scalars.empty:
                continue
            labels = {
                "run": run.name,
                "env": config.env,
                "algo": config.algo,
                "rta": config.rta if key[-1] != "*" else "(trained without)",
                "config": config.configuration,
                "seed": config.seed,
                "preset": config.preset,
            }
            frames.append(scalars.assign(**labels)[[*labels, *scalars.columns]])
    if not frames:
        print("training_diagnostics: error: no finished run matches", file=sys.stderr)
        return 2
    table = pd.concat(frames, ignore_index=True)
    write_table(table, args.out)
    print(f"{len(table)} updates of {table['run'].nunique()} runs -> {args.out}")
    if args.summary:
        table["quarter"] = table.groupby("run")["timestep"].transform(
            lambda t: pd.qcut(t.rank(method="first"), 4, labels=["Q1", "Q2", "Q3", "Q4"])
        )
        columns = [c for c in ("approx_kl", "actor_steps", "std") if c in table.columns]
        summary = table.groupby(["config", "rta", "seed", "quarter"], observed=True)[columns]
        print(summary.median().unstack("quarter").round(3).to_string())
    return 0


if __name__ == "__main__":
    sys.exit(main())
