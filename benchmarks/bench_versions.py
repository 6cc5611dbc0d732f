"""Two checkouts of the package priced on one grid by real short trainings, side by side.

The cost model (`rta-ablate run GRID --dry-run`) times the code it ships with. Comparing it
with an older commit, which has no cost model of its own, needs a measurement both can run:
this script runs each kind of training of the grid for a short budget through each
checkout's own grid runner (`python -m rta_ablation.cli run`, the checkout's `src` first on
PYTHONPATH) and prices the whole grid from the measured seconds per training step.

Kinds: the grid's trainings grouped by env, algorithm, preset and what trains: one group per
filter for the configurations that train with a filter (represented by `rta_punishment`),
and one for those that train without one (represented by `baseline`, evaluated with every
filter the grid pairs it with, as the runner does). A group's cost per training step,
periodic evaluations included (the final evaluation is cut to one episode per arm), times
its trainings' steps gives its CPU-seconds; the grid's CPU-hours are the sum. Setup (model
building, process start) is left out on both sides alike: older checkouts start a
training's clock after building its model, newer ones before it and record how long it took
(provenance `setup_time_s`, subtracted here).

The periodic evaluation rows of the two checkouts are compared row by row, matched by name
(`compare_rows`): byte-identical, within the batched forward pass's documented bound (the
same success, termination reason and length, returns within 1e-6 relative), or different;
counted apart at timestep 0, where both sides evaluate their initial policies, so that
trainings that are not bitwise alike (SAC seeds trained as a group) are compared there.
Kind by kind, the two checkouts train at the same time, one runner each with `--workers`
worker processes (so both see the same machine; `--one-at-a-time` runs them one after the
other instead); `--repeats` runs the whole comparison again and the medians are reported.
Prints one line per kind and the totals with their ratio, for the whole trainings and for
their periodic evaluations alone (each run's `eval_time_s`); `--out` writes the table.
`--sac-seeds K` with `--new-args=--seeds-per-process=K` prices the SAC kinds as groups of K
seeds (PPO trains alone: one seed per PPO kind is enough). The grid's own `overrides` are
not carried over (an older checkout may not know them); `--new-overrides KEY=VALUE ...`
(and `--old-overrides`) set run settings on one side, e.g. `evaluation.forward=batched`,
whose rows then differ from the old side's (the comparison says so).

    git worktree add ../old dd63dab
    python benchmarks/bench_versions.py --old ../old/src --new src --grid configs/grid.yaml
    python benchmarks/bench_versions.py --old ../old/src --only sac:docking2d \
        --rta explicit_simplex --presets sb3 spinup --repeats 3   # SAC docking, both presets
"""

from __future__ import annotations

import argparse
import csv
import heapq
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from rta_ablation.experiment.grid import load_grid, plan_grid
from rta_ablation.training.configurations import CONFIGURATIONS

SHARED_REPRESENTATIVE = "baseline"
FILTER_REPRESENTATIVE = "rta_punishment"


@dataclass(frozen=True)
class Kind:
    """A group of the grid's trainings with the same cost per step."""

    env: str
    algo: str
    preset: str
    trained_with: str  # a filter name, or "" for trainings without a filter
    eval_rtas: tuple[str, ...]
    n_steps: int  # PPO rollout length (the short budget is a multiple of it); 0 for SAC

    @property
    def label(self) -> str:
        what = self.trained_with or f"no filter, evaluated with {len(self.eval_rtas)}"
        return f"{self.algo} {self.env} {self.preset} ({what})"


def grid_kinds(
    grid: Path, presets: list[str] | None
) -> tuple[Counter[Kind], dict[Kind, int], list[Kind]]:
    """The grid's kinds, how many trainings each has, their steps per training, and the
    kind of each training in the runner's order."""
    plan = plan_grid(load_grid(grid))
    counts: Counter[Kind] = Counter()
    steps: dict[Kind, int] = {}
    order: list[Kind] = []
    for training in plan.trainings:
        config = training.agents[0].config
        with_filter = CONFIGURATIONS[config.configuration].rta_in_training
        for preset in presets or [config.preset]:
            kind = Kind(
                env=config.env,
                algo=config.algo,
                preset=preset,
                trained_with=config.rta if with_filter else "",
                eval_rtas=tuple(sorted(agent.config.rta for agent in training.agents)),
                n_steps=config.ppo.n_steps if config.ppo is not None else 0,
            )
            counts[kind] += 1
            steps[kind] = config.total_timesteps
            order.append(kind)
    return counts, steps, order


def makespan(durations: list[float], workers: int) -> float:
    """Wall time of trainings started in order on the first free of `workers` cores."""
    free = [0.0] * workers
    for seconds in durations:
        heapq.heapreplace(free, free[0] + seconds)
    return max(free)


def short_budget(kind: Kind, args: argparse.Namespace) -> int:
    if kind.algo == "ppo":
        return kind.n_steps * args.ppo_epochs
    return int(args.sac_steps)


def tiny_grid(
    kind: Kind,
    grid: dict[str, Any],
    budget: int,
    seeds: int = 1,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """A grid file of `seeds` trainings of `kind` (the grid's first seeds), with the grid's
    top-level settings (not its overrides: `extra`, dotted keys, are added instead)."""
    config = FILTER_REPRESENTATIVE if kind.trained_with else SHARED_REPRESENTATIVE
    rtas = [kind.trained_with] if kind.trained_with else list(kind.eval_rtas)
    out: dict[str, Any] = {k: grid[k] for k in ("rta_profile", "task_variant") if k in grid}
    out.update(
        name="bench",
        preset=kind.preset,
        seeds=list(grid["seeds"][:seeds]),
        overrides={"total_timesteps": budget, "evaluation.final_episodes": 1, **(extra or {})},
        blocks=[{"env": kind.env, "algo": kind.algo, "rta": rtas, "config": config}],
    )
    return out


def parse_overrides(pairs: Sequence[str], parser: argparse.ArgumentParser | None) -> dict[str, Any]:
    """`KEY=VALUE` pairs as dotted-key overrides (the values read as YAML)."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            message = f"an override is KEY=VALUE; got {pair!r}"
            if parser is None:
                raise ValueError(message)
            parser.error(message)
        out[key] = yaml.safe_load(value)
    return out


ROW_KEY = ("env", "algo", "rta", "config", "seed", "preset", "phase", "timestep", "eval_rta",
           "episode", "eval_seed")  # fmt: skip
"""The fields that name an evaluation row (run ids differ where the settings do)."""
OUTCOME = ("success", "termination_reason", "length")
RETURN_BOUND = 1e-6
"""The documented bound of a batched forward pass: returns within 1e-6 relative."""


def eval_rows(results: Path) -> dict[tuple[str, ...], dict[str, str]]:
    """The periodic evaluation rows of every run under `results`, by `ROW_KEY`."""
    rows: dict[tuple[str, ...], dict[str, str]] = {}
    for path in results.glob("runs/*/train_eval.csv"):
        with path.open(newline="", encoding="utf-8") as handle:
            for row in csv.DictReader(handle):
                rows[tuple(row[k] for k in ROW_KEY)] = row
    return rows


@dataclass(frozen=True)
class RowComparison:
    """How one side's evaluation rows compare with the other's, row by row (matched by
    `ROW_KEY`): byte-identical, within the bound (the same `OUTCOME`, returns within
    `RETURN_BOUND` relative), or different; `first`: the counts at the first evaluation
    (timestep 0, before any update: both sides' policies are their initial ones), where
    trainings that are not bitwise alike (SAC seeds trained as a group) can still be
    compared; `unmatched`: rows of one side only."""

    identical: int
    within: int
    differ: int
    unmatched: int
    first: tuple[int, int, int]
    worst: float

    @property
    def same(self) -> bool:
        return self.within == self.differ == self.unmatched == 0

    def describe(self) -> str:
        i, w, d = self.first
        text = (
            f"rows at t=0: {i} identical, {w} within bound, {d} differ; all {self.identical} / "
            f"{self.within} / {self.differ}"
        )
        if self.within:
            text += f" (max |rel. d return| within {self.worst:.1e})"
        return text + (f", {self.unmatched} unmatched" if self.unmatched else "")


def compare_rows(
    old: dict[tuple[str, ...], dict[str, str]], new: dict[tuple[str, ...], dict[str, str]]
) -> RowComparison:
    """`RowComparison` of two sides' `eval_rows`."""
    counts: Counter[str] = Counter()
    first: Counter[str] = Counter()
    worst = 0.0
    at = ROW_KEY.index("timestep")
    for key in old.keys() & new.keys():
        a, b = old[key], new[key]
        if all(a[f] == b[f] for f in a.keys() & b.keys()):  # a newer side may add columns
            verdict = "identical"
        else:
            ra, rb = float(a["return"]), float(b["return"])
            rel = abs(ra - rb) / max(1.0, abs(ra))
            if all(a[f] == b[f] for f in OUTCOME) and rel <= RETURN_BOUND:
                verdict = "within"
                worst = max(worst, rel)
            else:
                verdict = "differ"
        counts[verdict] += 1
        if key[at] == "0":
            first[verdict] += 1
    return RowComparison(
        counts["identical"],
        counts["within"],
        counts["differ"],
        len(old.keys() ^ new.keys()),
        (first["identical"], first["within"], first["differ"]),
        worst,
    )


def start_checkout(
    src: Path, grid_file: Path, results: Path, workers: int, extra: Sequence[str] = ()
) -> Any:
    """Start `src`'s grid runner on `grid_file` (a process; `finish_checkout` waits for it)."""
    env = {**os.environ, "PYTHONPATH": str(src.resolve())}
    cmd = [sys.executable, "-m", "rta_ablation.cli", "run", str(grid_file), "--workers",
           str(workers), "--results", str(results), *extra]  # fmt: skip
    return subprocess.Popen(
        cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )


@dataclass(frozen=True)
class Measured:
    """A runner's trainings of one kind: seconds per training step, in all and of their
    periodic evaluations (provenance `eval_time_s`)."""

    per_step: float
    eval_per_step: float


def measured(results: Path) -> Measured:
    """What the runs under `results` cost per training step (see `Measured`)."""
    steps = 0
    evaluation = 0.0
    seen: set[str] = set()
    walls: dict[str, float] = {}
    setups: dict[str, float] = {}
    for prov_file in sorted(results.glob("runs/*/provenance.json")):
        prov = json.loads(prov_file.read_text(encoding="utf-8"))
        if prov["started"] in seen:  # agents of one shared training copy one provenance
            continue
        seen.add(prov["started"])
        steps += prov["timesteps"]
        evaluation += prov.get("eval_time_s", 0.0)
        # The trainings of one group share its process: the group's wall time, once (its
        # last member's, which runs from the group's start). Each member's evaluation time
        # is its share of the evaluations played together, so those add up.
        key = (prov.get("group") or {}).get("started") or prov["started"]
        walls[key] = max(walls.get(key, 0.0), prov["wall_time_s"])
        # Building the model and callbacks: outside a checkout's clock until the clock
        # moved before it; its provenance then says how long it took (`setup_time_s`,
        # the members' of a group one after another at its start), which comes off here.
        setups[key] = setups.get(key, 0.0) + prov.get("setup_time_s", 0.0)
    if not steps:
        raise SystemExit(f"no finished training under {results}")
    return Measured(sum(walls[k] - setups[k] for k in walls) / steps, evaluation / steps)


def median_per_step(values: Sequence[Measured]) -> float:
    """The median over repeats of the seconds per training step."""
    return statistics.median(m.per_step for m in values)


def finish_checkout(src: Path, process: Any, results: Path) -> Measured:
    """What the trainings the runner `process` wrote to `results` cost per step."""
    _, stderr = process.communicate()
    if process.returncode != 0:
        raise SystemExit(f"{src}: {' '.join(process.args)} failed:\n{stderr[-2000:]}")
    return measured(results)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", type=Path, required=True, help="the older checkout's src/")
    parser.add_argument("--new", type=Path, default=Path("src"), help="this checkout's src/")
    parser.add_argument("--grid", type=Path, default=Path("configs/grid.yaml"))
    parser.add_argument("--sac-steps", type=int, default=3000, help="short SAC budget")
    parser.add_argument("--ppo-epochs", type=int, default=1, help="short PPO budget (epochs)")
    parser.add_argument("--workers", type=int, default=1, help="workers of each runner")
    parser.add_argument(
        "--one-at-a-time",
        dest="side_by_side",
        action="store_false",
        help="run the two checkouts one after the other (default: at the same time, one "
        "runner each, which needs 2 x --workers free cores)",
    )
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument(
        "--only", nargs="+", default=None, help="kinds to run, as algo:env (e.g. sac:docking2d)"
    )
    parser.add_argument(
        "--presets", nargs="+", default=None, help="run every kind under these presets instead"
    )
    parser.add_argument(
        "--rta", nargs="+", default=None, help="only the kinds that train with these filters"
    )
    parser.add_argument(
        "--filters-only",
        action="store_true",
        help="only the kinds that train with a filter (with --only: a throughput figure)",
    )
    parser.add_argument(
        "--wall-workers",
        type=int,
        nargs="+",
        default=[16, 64],
        help="also print the grid's wall time on this many cores (every kind run)",
    )
    parser.add_argument(
        "--seeds", type=int, default=1, help="trainings of each kind (the grid's first seeds)"
    )
    parser.add_argument(
        "--sac-seeds",
        type=int,
        default=None,
        help="trainings of each SAC kind (default: --seeds); more than one forms the groups "
        "of --new-args=--seeds-per-process=K",
    )
    parser.add_argument(
        "--old-args",
        nargs="+",
        default=[],
        help="extra arguments of the old checkout's runner (as --new-args)",
    )
    parser.add_argument(
        "--new-args",
        nargs="+",
        default=[],
        help="extra arguments of the new checkout's runner, e.g. --new-args=--seeds-per-process=4",
    )
    for side in ("old", "new"):
        parser.add_argument(
            f"--{side}-overrides",
            nargs="+",
            default=[],
            metavar="KEY=VALUE",
            help=f"dotted-key run settings of the {side} checkout's trainings (YAML values), "
            "e.g. evaluation.forward=batched",
        )
    parser.add_argument("--out", type=Path, default=None, help="write the per-kind table (CSV)")
    args = parser.parse_args(argv)
    old_overrides = parse_overrides(args.old_overrides, parser)
    new_overrides = parse_overrides(args.new_overrides, parser)

    grid_data = yaml.safe_load(args.grid.read_text(encoding="utf-8"))
    counts, full_steps, order = grid_kinds(args.grid, args.presets)
    kinds = [
        kind
        for kind in counts
        if (args.only is None or f"{kind.algo}:{kind.env}" in args.only)
        and (not args.filters_only or kind.trained_with)
        and (args.rta is None or kind.trained_with in args.rta)
    ]
    checkouts = {"old": args.old, "new": args.new}
    print(
        f"{args.grid}: {sum(counts.values())} trainings in {len(counts)} kinds; running "
        f"{len(kinds)} kinds x {len(checkouts)} checkouts x {args.repeats} repeat(s), "
        f"{args.workers} worker(s) per runner, "
        + ("side by side" if args.side_by_side else "one checkout at a time"),
        flush=True,
    )
    measures: dict[tuple[Kind, str], list[Measured]] = {}
    comparisons: dict[Kind, list[RowComparison]] = {}
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench_versions_") as tmp:
        for repeat in range(args.repeats):
            for i, kind in enumerate(kinds):
                budget = short_budget(kind, args)
                seeds = args.sac_seeds if kind.algo == "sac" and args.sac_seeds else args.seeds
                grid_files = {}
                for name in checkouts:
                    grid_files[name] = Path(tmp) / f"kind{i}_{name}.yaml"
                    extra = new_overrides if name == "new" else old_overrides
                    grid_files[name].write_text(
                        yaml.safe_dump(tiny_grid(kind, grid_data, budget, seeds, extra))
                    )
                figures = []
                rows_of: dict[str, dict[tuple[str, ...], dict[str, str]]] = {}
                folders = {name: Path(tmp) / f"r{repeat}_{i}_{name}" for name in checkouts}
                running: dict[str, Any] = {}
                for name, src in checkouts.items():
                    extra = args.new_args if name == "new" else args.old_args
                    running[name] = start_checkout(
                        src, grid_files[name], folders[name], args.workers, extra
                    )
                    if not args.side_by_side:
                        running[name].wait()
                for name, src in checkouts.items():
                    value = finish_checkout(src, running[name], folders[name])
                    measures.setdefault((kind, name), []).append(value)
                    share = value.eval_per_step / value.per_step
                    figures.append(f"{name} {1.0 / value.per_step:7.1f} steps/s ({share:.0%} eval)")
                    rows_of[name] = eval_rows(folders[name])
                compared = compare_rows(rows_of["old"], rows_of["new"])
                comparisons.setdefault(kind, []).append(compared)
                figures.append(f"{len(rows_of['new'])} evaluation rows: " + compared.describe())
                elapsed = time.perf_counter() - started
                print(
                    f"[{elapsed / 60:5.1f} min] repeat {repeat}, {kind.label}, {budget} steps: "
                    + ", ".join(figures),
                    flush=True,
                )

    rows = []
    totals = {name: 0.0 for name in checkouts}
    eval_totals = {name: 0.0 for name in checkouts}
    for kind in kinds:
        row: dict[str, Any] = {
            "algo": kind.algo,
            "env": kind.env,
            "preset": kind.preset,
            "trained_with": kind.trained_with or "none",
            "eval_rtas": len(kind.eval_rtas),
            "trainings": counts[kind],
            "steps_per_training": full_steps[kind],
        }
        for name in checkouts:
            sec = median_per_step(measures[(kind, name)])
            row[f"{name}_steps_per_s"] = 1.0 / sec
            row[f"{name}_cpu_h"] = counts[kind] * full_steps[kind] * sec / 3600.0
            totals[name] += row[f"{name}_cpu_h"]
            eval_sec = statistics.median(m.eval_per_step for m in measures[(kind, name)])
            row[f"{name}_eval_cpu_h"] = counts[kind] * full_steps[kind] * eval_sec / 3600.0
            eval_totals[name] += row[f"{name}_eval_cpu_h"]
        row["speedup"] = row["old_cpu_h"] / row["new_cpu_h"]
        done = comparisons[kind]
        row["rows_identical"] = all(c.same for c in done)
        for field, index in (("identical", 0), ("within_bound", 1), ("differ", 2)):
            row[f"rows_t0_{field}"] = sum(c.first[index] for c in done)
        row["rows_differ"] = sum(c.differ for c in done)
        rows.append(row)

    print(f"\nmedians of {args.repeats} repeat(s); CPU-hours of the grid's trainings of each kind:")
    print(f"{'kind':58s} {'n':>4s} {'old st/s':>9s} {'new st/s':>9s} {'old CPU-h':>10s} "
          f"{'new CPU-h':>10s} {'speed':>6s}")  # fmt: skip
    for kind, row in zip(kinds, rows, strict=True):
        print(
            f"{kind.label:58s} {row['trainings']:4d} {row['old_steps_per_s']:9.1f} "
            f"{row['new_steps_per_s']:9.1f} {row['old_cpu_h']:10.1f} {row['new_cpu_h']:10.1f} "
            f"{row['speedup']:5.2f}x"
        )

    def total(field: str) -> int:
        return sum(int(row[field]) for row in rows)

    print(
        "periodic evaluation rows at t=0 (both sides' initial policies): "
        f"{total('rows_t0_identical')} identical, {total('rows_t0_within_bound')} within the "
        f"bound (same success, termination reason and length; returns within {RETURN_BOUND:g} "
        f"relative), {total('rows_t0_differ')} differ"
    )
    same = [kind.label for kind, row in zip(kinds, rows, strict=True) if row["rows_identical"]]
    print(
        f"all periodic evaluation rows identical in {len(same)} of {len(kinds)} kinds; "
        f"{total('rows_differ')} rows differ in all (later rows of trainings that are not "
        "bitwise alike, such as SAC seeds trained as a group, compare different policies)"
    )
    print(
        f"total: old {totals['old']:,.0f} CPU-h, new {totals['new']:,.0f} CPU-h, "
        f"{totals['old'] / totals['new']:.2f}x lower"
    )
    eval_ratio = (
        f"{eval_totals['old'] / eval_totals['new']:.2f}x lower" if eval_totals["new"] else "-"
    )
    print(
        f"of which periodic evaluation: old {eval_totals['old']:,.1f} CPU-h, new "
        f"{eval_totals['new']:,.1f} CPU-h, {eval_ratio}"
    )
    if set(kinds) == set(counts):
        for workers in args.wall_workers:
            walls = {
                name: makespan(
                    [full_steps[k] * median_per_step(measures[(k, name)]) for k in order],
                    workers,
                )
                for name in checkouts
            }
            print(
                f"wall time on {workers} cores (trainings in the runner's order, each on the "
                f"first free core): old {walls['old'] / 3600:,.1f} h, new "
                f"{walls['new'] / 3600:,.1f} h"
            )
    if args.out is not None:
        import pandas as pd

        pd.DataFrame(rows).to_csv(args.out, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
