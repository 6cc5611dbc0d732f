"""A grid's estimated cost with the old code paths and with the new ones, from one process.

The old paths stay selectable: SB3's own SAC gradient update
(`algorithms.FastPaths(lean_sac_update=False)`) and evaluation episodes played one after
another (`evaluation.batched: false`). Each pass calibrates the cost model twice in this
process, once per SAC update, one right after the other, and prices the grid:

- before: SB3's SAC update, sequential evaluation;
- after: the lean SAC update, batched evaluation (the defaults).

PPO, the envs and the filters are timed in both calibrations alike, so the pair differs by
what the two code paths change, plus the machine's noise (hence several passes, and the
median of the per-pass ratios).

    python benchmarks/bench_grid_estimate.py configs/grid.yaml --passes 3 --workers 16 64
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path
from typing import Any

import torch
import yaml

from rta_ablation.experiment import calibration
from rta_ablation.experiment.cost import Estimate, StepCosts, duration, estimate
from rta_ablation.experiment.grid import parse_grid, plan_grid
from rta_ablation.training import algorithms


def plans(path: Path) -> tuple[Any, Any]:
    """The grid's plan as written, and with every evaluation sequential."""
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    sequential = dict(data)
    sequential["overrides"] = {**(data.get("overrides") or {}), "evaluation.batched": False}
    return plan_grid(parse_grid(data)), plan_grid(parse_grid(sequential))


def calibrate(lean: bool) -> StepCosts:
    """The per-unit costs of this machine with the given SAC update."""
    return calibration.measure(paths=algorithms.FastPaths(lean_sac_update=lean))


def hours(est: Estimate) -> float:
    return est.total.cost.total_s / 3600.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("grid", type=Path, nargs="?", default=Path("configs/grid.yaml"))
    parser.add_argument("--passes", type=int, default=3)
    parser.add_argument("--workers", type=int, nargs="+", default=[16, 64])
    args = parser.parse_args()
    torch.set_num_threads(calibration.TORCH_THREADS)
    batched, sequential = plans(args.grid)
    print(f"{args.grid}: {len(batched.trainings)} trainings")
    rows: list[dict[str, float]] = []
    for i in range(args.passes):
        old, new = calibrate(lean=False), calibrate(lean=True)
        row = {"before": 0.0, "after": 0.0}
        for workers in args.workers:
            before = estimate(sequential, old, workers=workers)
            after = estimate(batched, new, workers=workers)
            row["before"], row["after"] = hours(before), hours(after)
            row[f"before_wall_{workers}"] = before.total.wall_s
            row[f"after_wall_{workers}"] = after.total.wall_s
        before_eval = estimate(sequential, old).total.cost.evaluation_s / 3600.0
        after_eval = estimate(batched, new).total.cost.evaluation_s / 3600.0
        row["before_eval"], row["after_eval"] = before_eval, after_eval
        rows.append(row)
        walls = "; ".join(
            f"wall@{w} {duration(row[f'before_wall_{w}'])} -> {duration(row[f'after_wall_{w}'])}"
            for w in args.workers
        )
        print(
            f"pass {i + 1}: {row['before']:,.0f} -> {row['after']:,.0f} CPU-h "
            f"({row['before'] / row['after']:.2f}x; evaluation {before_eval:,.0f} -> "
            f"{after_eval:,.0f}); {walls}",
            flush=True,
        )

    def median(key: str) -> float:
        return statistics.median(row[key] for row in rows)

    ratio = statistics.median(row["before"] / row["after"] for row in rows)
    print(
        f"\nmedian of {len(rows)} passes: before {median('before'):,.0f} CPU-h, after "
        f"{median('after'):,.0f} CPU-h, ratio {ratio:.2f}x (median of the per-pass ratios)"
    )
    for workers in args.workers:
        print(
            f"  wall time on {workers} workers: before "
            f"{duration(median(f'before_wall_{workers}'))}, after "
            f"{duration(median(f'after_wall_{workers}'))}"
        )


if __name__ == "__main__":
    main()
