"""The `run`, `status` and `collect` sub-commands of `rta-ablate`."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from rta_ablation.cli import add_import_option, command_help
from rta_ablation.experiment.grid import GridError, describe, load_grid, plan_grid
from rta_ablation.experiment.runner import BACKENDS, pending, run_grid
from rta_ablation.experiment.store import (
    PLAN_FILE,
    ResultsError,
    TrainingLock,
    collect,
    failures,
    finished_runs,
    partial_folders,
    write_table,
)
from rta_ablation.user_code import UserCodeError, import_modules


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
    run.add_argument("--workers", type=int, default=1, help="parallel trainings (default 1)")
    run.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local worker processes or an existing Ray cluster",
    )
    run.add_argument("--address", help="Ray cluster address (with --backend ray)")
    run.add_argument(
        "--dry-run", action="store_true", help="print the planned agents and trainings, run nothing"
    )
    run.add_argument("--list", action="store_true", help="with --dry-run: one line per agent")
    add_import_option(run)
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
    col.set_defaults(handler=collect_command)


def _error(command: str, message: str) -> int:
    print(f"rta-ablate {command}: error: {message}", file=sys.stderr)
    return 2


def run_command(args: argparse.Namespace) -> int:
    """`rta-ablate run`: validate the whole grid, then run (or describe) it."""
    try:
        if args.workers < 1:
            raise GridError(f"--workers must be >= 1, got {args.workers}")
        import_modules(args.imports)
        spec = load_grid(args.grid)
        imports = tuple(dict.fromkeys([*spec.imports, *args.imports]))
        plan = plan_grid(dataclasses.replace(spec, imports=imports), args.results)
    except (GridError, UserCodeError) as exc:
        return _error("run", str(exc))
    if args.dry_run:
        print(describe(plan))
        print(
            f"already finished: trainings {len(plan.trainings) - len(pending(plan))}"
            f"/{len(plan.trainings)}"
        )
        if args.list:
            for agent in plan.agents:
                print(f"  {agent.folder}  training={agent.training_id}")
        return 0
    try:
        outcome = run_grid(plan, workers=args.workers, backend=args.backend, address=args.address)
    except RuntimeError as exc:
        return _error("run", str(exc))
    print(
        f"{outcome.done} trained, {outcome.skipped} already done, {outcome.failed} failed "
        f"of {outcome.total} trainings -> {plan.results_dir}"
    )
    if outcome.failed:
        print(f"failures: rta-ablate status {plan.results_dir}", file=sys.stderr)
        return 1
    return 0


def status_command(args: argparse.Namespace) -> int:
    """`rta-ablate status`: finished, running (locked), failed and partial runs."""
    results: Path = args.results
    if not results.is_dir():
        return _error("status", f"{results}: no such results folder")
    done = list(finished_runs(results))
    planned = None
    plan_path = results / PLAN_FILE
    if plan_path.is_file():
        planned = json.loads(plan_path.read_text(encoding="utf-8"))
    locks = sorted((results / "locks").glob("*.lock")) if (results / "locks").is_dir() else []
    running = []
    for lock in locks:
        holder = TrainingLock(results, lock.stem).read()
        state = "running" if holder and holder.alive() else "stale"
        running.append(
            f"{lock.stem} ({state}, {holder.host if holder else '?'}:"
            f"{holder.pid if holder else '?'})"
        )
    failed = failures(results)
    total = f"/{len(planned['agents'])}" if planned else ""
    print(
        f"{results}: {len(done)}{total} agents finished, {len(running)} trainings locked, "
        f"{len(failed)} failed, {len(partial_folders(results))} partial folders"
    )
    for line in running:
        print(f"  locked  {line}")
    for record in failed:
        print(f"  failed  {record['training_id']}: {record['error']} ({record['what']})")
    return 1 if failed else 0


def collect_command(args: argparse.Namespace) -> int:
    """`rta-ablate collect`: every episode row of every finished run into one table."""
    import pandas as pd

    try:
        tables = [collect(path) for path in args.results]
        table = tables[0] if len(tables) == 1 else pd.concat(tables, ignore_index=True)
        write_table(table, args.out)
    except ResultsError as exc:
        return _error("collect", str(exc))
    except ImportError as exc:
        return _error("collect", f"{exc} (Parquet needs pyarrow: pip install pyarrow)")
    print(f"{len(table)} episode rows from {table['run'].nunique()} runs -> {args.out}")
    return 0
