"""How much a batched forward pass changes an evaluation: per-row against batched rows.

For each run folder given, re-runs its final evaluation (`--episodes` per mode, with and
without its RTA) twice from its saved model: with `evaluation.forward: per_row` (bitwise
the stored rows) and with `batched` (one forward pass per lockstep). Prints per run and
mode how many episodes end the same way (success, termination reason and length alike),
the largest differences in return, interventions and violating steps, and the means of
both. `--rta` re-evaluates each model under other filters too (as a `baseline` agent is).

    python benchmarks/compare_forward.py results/reproduction_docking2d_sac/runs/* --episodes 100
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
from pathlib import Path

import torch as th

from rta_ablation.training.algorithms import load_model
from rta_ablation.training.evaluation import Evaluator
from rta_ablation.training.resolve import resolve
from rta_ablation.training.run_folder import load_run_config


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="finished run folders")
    parser.add_argument("--episodes", type=int, default=100, help="episodes per mode")
    parser.add_argument("--rta", nargs="*", default=[], help="filters to evaluate instead")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    print(
        f"{'run':62s} {'mode':18s} {'same':>8s} {'max|Δret|':>10s} {'max|Δint|':>9s} "
        f"{'max|Δviol|':>10s} {'mean ret per_row':>16s} {'batched':>10s}"
    )
    for run in args.runs:
        base = resolve(load_run_config(run)).config
        model = load_model(base, run / "model.zip")
        for rta in args.rta or [base.rta]:
            config = dataclasses.replace(base, rta=rta)
            per_mode = {}
            for forward in ("per_row", "batched"):
                evaluator = Evaluator.for_runs([config])
                evaluator.forward = forward
                rows = evaluator.evaluate(model, "final", model.num_timesteps, args.episodes)[0]
                per_mode[forward] = rows
            for with_rta in (True, False):
                a = [r for r in per_mode["per_row"] if r.eval_rta is with_rta]
                b = [r for r in per_mode["batched"] if r.eval_rta is with_rta]
                if not a:
                    continue
                same = sum(
                    (x.success, x.termination_reason, x.length)
                    == (y.success, y.termination_reason, y.length)
                    for x, y in zip(a, b, strict=True)
                )
                gap = max(abs(x.return_ - y.return_) for x, y in zip(a, b, strict=True))
                d_int = max(
                    abs(x.interventions - y.interventions) for x, y in zip(a, b, strict=True)
                )
                d_viol = max(abs(x.violations - y.violations) for x, y in zip(a, b, strict=True))
                mode = rta if with_rta else "no RTA"
                print(
                    f"{run.name[:62]:62s} {mode:18s} {same:4d}/{len(a):<3d} {gap:10.2e} "
                    f"{d_int:9d} {d_viol:10d} {statistics.mean(x.return_ for x in a):16.4f} "
                    f"{statistics.mean(y.return_ for y in b):10.4f}"
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
