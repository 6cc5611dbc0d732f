"""The `run`, `status` and `collect` sub-commands of `rta-ablate`."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

from rta_ablation.commands import add_import_option, command_help
from rta_ablation.experiment.cost import Assumptions
from rta_ablation.experiment.grid import (
    DEFAULT_SEEDS_PER_PROCESS,
    GridError,
    Plan,
    Training,
    describe,
    load_grid,
    plan_grid,
)
from rta_ablation.experiment.runner import BACKENDS, pending, run_grid
from rta_ablation.experiment.store import (
    PLAN_FILE,
    ResultsError,
    TrainingLock,
    collect,
    collect_runs,
    failures,
    finished_runs,
    partial_folders,
    write_table,
)
from rta_ablation.user_code import import_modules


def register(subparsers: Any) -> None:
    """Add `run`, `status` and `collect` to an argparse subparsers object."""
    run = subparsers.add_parser(
        "run",
        help=command_help("run"),
        description="Train and evaluate every agent of a grid file. Finished runs are "
        "skipped, so re-running the same command resumes an interrupted grid.",
    )
    run.add_argument("grid", type=Path, help="grid YAML file (see configs/)")
    run.add_argument("--results", type=Path, help="results folder (default: results/<name>)")
    run.add_argument(
        "--workers",
        type=int,
        default=None,
        help="parallel trainings (default: 1 locally; on Ray, the cluster's CPUs, which this "
        "caps); with --dry-run, those of the wall time estimate (default 1)",
    )
    run.add_argument(
        "--seeds-per-process",
        type=int,
        default=None,
        metavar="K",
        help="train up to K seeds of a SAC cell together in one worker process, their "
        "gradient updates stacked (default: the grid's seeds_per_process, else "
        f"{DEFAULT_SEEDS_PER_PROCESS}; 1 trains every training alone)",
    )
    run.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local worker processes or an existing Ray cluster",
    )
    run.add_argument("--address", help="Ray cluster address (with --backend ray)")
    run.add_argument(
        "--dry-run",
        action="store_true",
        help="print the planned agents and trainings and what they cost, run nothing",
    )
    run.add_argument("--list", action="store_true", help="with --dry-run: one line per agent")
    add_import_option(run)
    cost = run.add_argument_group(
        "cost estimate (with --dry-run; see docs/grid.md)",
        "The dry run also prints the CPU-hours by phase (updates, rollouts, evaluation) and "
        "the wall time on --workers, from per-step costs measured on this machine (a short "
        "calibration, cached per host).",
    )
    calibrate = cost.add_mutually_exclusive_group()
    calibrate.add_argument(
        "--no-calibrate",
        action="store_true",
        help="use the figures stored in the package (measured on another machine)",
    )
    calibrate.add_argument(
        "--recalibrate", action="store_true", help="measure again even if cached"
    )
    cost.add_argument(
        "--episode-fraction",
        type=float,
        default=1.0,
        metavar="F",
        help="evaluation episode length as a share of the env's max_steps (default 1: the "
        "upper bound)",
    )
    cost.add_argument(
        "--epoch-fraction",
        type=float,
        default=1.0,
        metavar="F",
        help="share of the PPO actor epochs run before the KL stop (default 1: the upper bound)",
    )
    run.set_defaults(handler=run_command)

    status = subparsers.add_parser(
        "status",
        help=command_help("status"),
        description="Count the finished agents of a results folder against its plan, and list "
        "the trainings locked by a runner (running or stale), the failed ones with their error, "
        "and partial folders left by interrupted attempts. Exit code 1 if any training failed.",
    )
    status.add_argument("results", type=Path, help="results folder")
    status.set_defaults(handler=status_command)

    col = subparsers.add_parser(
        "collect",
        help=command_help("collect"),
        description="Write every episode row of every finished run of one or more results "
        "folders into one table (columns: run, variant, then the episode rows').",
    )
    col.add_argument("results", type=Path, nargs="+", help="results folder(s)")
    col.add_argument(
        "--out", type=Path, required=True, help="output .csv, .csv.gz or .parquet file"
    )
    col.add_argument(
        "--runs-out",
        type=Path,
        help="also write one row per finished run (what it is, wall and training time, "
        "steps/s, host, resumes) to this .csv, .csv.gz or .parquet file",
    )
    col.set_defaults(handler=collect_command)


def run_command(args: argparse.Namespace) -> int:
    """`rta-ablate run`: validate the whole grid, then run (or describe) it."""
    if args.workers is not None and args.workers < 1:
        raise GridError(f"--workers must be >= 1, got {args.workers}")
    if args.seeds_per_process is not None and args.seeds_per_process < 1:
        raise GridError(f"--seeds-per-process must be >= 1, got {args.seeds_per_process}")
    cost_flags = [
        flag
        for flag, given in (
            ("--no-calibrate", args.no_calibrate),
            ("--recalibrate", args.recalibrate),
            ("--episode-fraction", args.episode_fraction != 1.0),
            ("--epoch-fraction", args.epoch_fraction != 1.0),
        )
        if given
    ]
    if cost_flags and not args.dry_run:
        raise GridError(f"{', '.join(cost_flags)}: only with --dry-run")
    assumptions = Assumptions(args.episode_fraction, args.epoch_fraction)
    import_modules(args.imports)
    spec = load_grid(args.grid)
    imports = tuple(dict.fromkeys([*spec.imports, *args.imports]))
    spec = dataclasses.replace(spec, imports=imports)
    if args.seeds_per_process is not None:
        spec = dataclasses.replace(spec, seeds_per_process=args.seeds_per_process)
    plan = plan_grid(spec, args.results)
    if args.dry_run:
        print(describe(plan))
        todo = pending(plan)
        done = len(plan.trainings) - len(todo)
        print(f"already finished: trainings {done}/{len(plan.trainings)}")
        if args.list:
            folders = {a.run_id: a.folder for a in plan.agents}
            for agent in plan.agents:
                parent = f"  from={folders[agent.parent]}" if agent.parent else ""
                print(f"  {agent.folder}  training={agent.training_id}{parent}")
        print(_cost_estimate(plan, todo, args, assumptions))
        return 0
    outcome = run_grid(plan, workers=args.workers, backend=args.backend, address=args.address)
    blocked = f", {outcome.blocked} not started (a parent failed)" if outcome.blocked else ""
    print(
        f"{outcome.done} trained, {outcome.skipped} already done, {outcome.failed} failed"
        f"{blocked} of {outcome.total} trainings -> {plan.results_dir}"
    )
    if outcome.failed or outcome.blocked:
        print(f"failures: rta-ablate status {plan.results_dir}", file=sys.stderr)
        return 1
    return 0


def _cost_estimate(
    plan: Plan, todo: list[Training], args: argparse.Namespace, assumptions: Assumptions
) -> str:
    """The dry run's cost table, from the stored figures or this machine's calibration."""
    from rta_ablation.experiment import calibration
    from rta_ablation.experiment.cost import estimate, format_estimate

    if args.no_calibrate:
        found = calibration.stored_calibration()
        source = (
            f"per-step costs: stored figures (--no-calibrate) measured on {found.describe()}, "
            "not on this machine"
        )
    else:
        found, fresh = calibration.calibration_for_this_machine(
            recalibrate=args.recalibrate,
            notify=lambda line: print(line, file=sys.stderr, flush=True),
        )
        when = "just now" if fresh else f"cached in {calibration.cache_path()}"
        source = f"per-step costs: measured on this machine, {found.describe()} ({when})"
    if found.busy:
        source += (
            f"\n  the machine was busy then (load {found.load_average:.1f} on {found.cpus} CPUs, "
            f"wall {found.load_factor:.1f}x CPU time): the figures overstate an idle machine's"
        )
    est = estimate(plan, found.costs, args.workers or 1, assumptions, pending=todo)
    return format_estimate(est, source)


def status_command(args: argparse.Namespace) -> int:
    """`rta-ablate status`: finished, running (locked), failed and partial runs."""
    results: Path = args.results
    if not results.is_dir():
        raise ResultsError(f"{results}: no such results folder")
    done = list(finished_runs(results))
    planned = None
    plan_path = results / PLAN_FILE
    if plan_path.is_file():
        planned = json.loads(plan_path.read_text(encoding="utf-8"))
    locks = sorted((results / "locks").glob("*.lock")) if (results / "locks").is_dir() else []
    running = []
    for lock in locks:
        held = TrainingLock(results, lock.stem)
        holder = held.read()
        state = "running" if holder and holder.alive(held.age()) else "stale"
        running.append(
            f"{lock.stem} ({state}, {holder.host if holder else '?'}:"
            f"{holder.pid if holder else '?'})"
        )
    failed = failures(results)
    total = f"/{len(planned['agents'])}" if planned else ""
    partials = partial_folders(results)
    print(
        f"{results}: {len(done)}{total} agents finished, {len(running)} trainings locked, "
        f"{len(failed)} failed, {len(partials)} partial folders"
    )
    for line in running:
        print(f"  locked  {line}")
    for folder in partials:
        print(f"  partial {folder.name}: {_checkpoint_line(folder)}")
    for record in failed:
        print(f"  failed  {record['training_id']}: {record['error']} ({record['what']})")
    return 1 if failed else 0


def _checkpoint_line(folder: Path) -> str:
    """What an unfinished run's temporary folder holds to resume from."""
    from rta_ablation.training.checkpoint import CHECKPOINT_FILE, CheckpointError, read_header

    path = folder / CHECKPOINT_FILE
    if not path.is_file():
        return "no checkpoint (starts from step 0)"
    try:
        header = read_header(path)
    except CheckpointError as exc:
        return f"unusable checkpoint ({exc}; starts from step 0)"
    age = max(time.time() - header.saved_at, 0.0)
    when = "after training" if header.phase == "trained" else f"at step {header.steps:,}"
    return f"checkpoint {when} of {header.total:,}, {_age(age)} old"


def _age(seconds: float) -> str:
    minutes = int(seconds // 60)
    if minutes < 1:
        return f"{int(seconds)} s"
    if minutes < 120:
        return f"{minutes} min"
    return f"{minutes / 60:.1f} h"


def collect_command(args: argparse.Namespace) -> int:
    """`rta-ablate collect`: every episode row of every finished run into one table."""
    import pandas as pd

    tables = [collect(path) for path in args.results]
    table = tables[0] if len(tables) == 1 else pd.concat(tables, ignore_index=True)
    runs = None
    if args.runs_out is not None:
        runs = pd.concat([collect_runs(path) for path in args.results], ignore_index=True)
    write_table(table, args.out)
    if runs is not None:
        write_table(runs, args.runs_out)
    print(f"{len(table)} episode rows from {table['run'].nunique()} runs -> {args.out}")
    if runs is not None:
        print(f"{len(runs)} runs -> {args.runs_out}")
    return 0
