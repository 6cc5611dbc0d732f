"""Re-run the final evaluation of finished runs another way: raw or sampled actions.

By default the filters see the policy's unclipped action, as ACT3's filters do: an ASIF
counts clipping as an intervention and `correction` includes it (episodes without RTA do
not change: the plant clips), and only the episodes with the RTA are played. With
`--actions sampled` the policy acts with actions drawn from its Gaussian (noise seeded per
episode, `evaluation.actions: sampled`), clipped as SB3's `predict` clips them, and the
episodes without RTA are played too. Writes one tidy table like `rta-ablate collect`, whose
`variant` is the run's with `+raw_actions` and/or `+sampled_actions` appended, so the rows
never pool with the stored ones.

    python scripts/reevaluate_runs.py results/reproduction_docking2d_ppo \\
        --rta explicit_asif implicit_asif --out raw.csv.gz [--append-to collected.csv.gz]
    python scripts/reevaluate_runs.py results/reproduction_docking2d_sac \\
        --actions sampled --out sampled.csv.gz

With `--append-to`, the output is that table (e.g. `rta-ablate collect`'s) followed by the
new rows, so one table holds both.
"""

from __future__ import annotations

import argparse
import io
import sys
import time
from pathlib import Path

import pandas as pd

from rta_ablation.experiment.store import finished_runs, run_variant, write_table
from rta_ablation.rows import ACTION_MODES, DETERMINISTIC_ACTIONS, SAMPLED_ACTIONS, rows_to_csv
from rta_ablation.training.run import evaluate_run
from rta_ablation.training.run_folder import load_run_config


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path, help="results folder")
    parser.add_argument("--out", type=Path, required=True, help=".csv, .csv.gz or .parquet")
    parser.add_argument("--rta", nargs="*", default=None, help="only runs with these filters")
    parser.add_argument("--config", nargs="*", default=None, help="only these configurations")
    parser.add_argument("--seed", nargs="*", type=int, default=None, help="only these seeds")
    parser.add_argument("--append-to", type=Path, default=None, help="table to put first")
    parser.add_argument(
        "--actions",
        choices=ACTION_MODES,
        default=DETERMINISTIC_ACTIONS,
        help="deterministic (default) or sampled actions; sampled plays the episodes without "
        "RTA too and clips as SB3's predict does",
    )
    parser.add_argument(
        "--episodes", type=int, default=None, help="episodes per mode (default: the run's)"
    )
    args = parser.parse_args(argv)
    sampled = args.actions == SAMPLED_ACTIONS
    suffix = "+sampled_actions" if sampled else "+raw_actions"
    if args.out.exists():
        print(f"reevaluate_runs: error: {args.out} exists already", file=sys.stderr)
        return 2
    frames = []
    for run in finished_runs(args.results):
        config = load_run_config(run)
        if (config.rta == "none" and not sampled) or (args.rta and config.rta not in args.rta):
            continue
        if args.config and config.configuration not in args.config:
            continue
        if args.seed and config.seed not in args.seed:
            continue
        t0 = time.perf_counter()
        rows = evaluate_run(
            run,
            episodes=args.episodes,
            raw_actions=not sampled,
            without_rta=sampled,
            actions=args.actions,
        )
        components = tuple(rows[0].components) if rows else ()
        frame = pd.read_csv(io.StringIO(rows_to_csv(rows, components)))
        frame.insert(0, "run", run.name)
        frame.insert(1, "variant", run_variant(run) + suffix)
        frames.append(frame)
        print(f"{run.name}: {len(rows)} episodes, {time.perf_counter() - t0:.0f} s", flush=True)
    if not frames:
        print("reevaluate_runs: error: no finished run matches", file=sys.stderr)
        return 2
    if args.append_to is not None:
        frames.insert(
            0,
            pd.read_parquet(args.append_to)
            if args.append_to.suffix == ".parquet"
            else pd.read_csv(args.append_to),
        )
    write_table(pd.concat(frames, ignore_index=True), args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
