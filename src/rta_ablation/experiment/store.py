"""The results folder: run folders, locks, failure records, status and the collected table."""

from __future__ import annotations

import gzip
import json
import os
import shutil
import socket
import threading
import time
import traceback
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from rta_ablation.errors import MissingDependencyError, UserError
from rta_ablation.rows import (
    EPISODE_COLUMNS,
    FINAL_EVAL_FILE,
    NOISE_EVAL_GLOB,
    PROVENANCE_FILE,
    RUN_KEY,
    TRAIN_EVAL_FILE,
    fill_actions,
    fill_nominal_noise,
)

RUNS_DIR = "runs"
LOCKS_DIR = "locks"
FAILED_DIR = "failed"
PLAN_FILE = "plan.json"
GRID_FILE = "grid.yaml"


class ResultsError(UserError, ValueError):
    """A results folder is missing or holds something unexpected."""


def runs_dir(results: Path) -> Path:
    """Folder holding one sub-folder per finished agent."""
    return results / RUNS_DIR


def is_done(run_dir: Path) -> bool:
    """A run folder counts as done when it exists under its final name with its provenance
    (folders are renamed into place only when complete)."""
    return (run_dir / PROVENANCE_FILE).is_file() and (run_dir / FINAL_EVAL_FILE).is_file()


def finished_runs(results: Path) -> Iterator[Path]:
    """Every finished run folder under `results` (partial `.…partial-…` folders excluded)."""
    base = runs_dir(results)
    if not base.is_dir():
        return
    for child in sorted(base.iterdir()):
        if child.is_dir() and not child.name.startswith(".") and is_done(child):
            yield child


def partial_folders(results: Path) -> list[Path]:
    """Temporary folders left by interrupted trainings."""
    base = runs_dir(results)
    if not base.is_dir():
        return []
    return sorted(p for p in base.iterdir() if p.name.startswith(".") and "partial-" in p.name)


LOCK_HEARTBEAT = 30.0
"""Seconds between two touches of a held lock file by its holder's heartbeat thread."""
LOCK_STALE_AFTER = 600.0
"""A lock of another host untouched for this long is stale (20 missed heartbeats: room
for clock skew between the nodes of a shared file system)."""


@dataclass(frozen=True)
class LockInfo:
    """Who holds a training's lock."""

    host: str
    pid: int
    since: float

    def alive(self, heartbeat_age: float | None = None) -> bool:
        """The holder still runs. On this host, by its process; on another host, by the
        lock's heartbeat: a lock whose file was last touched (`heartbeat_age` seconds ago)
        more than `LOCK_STALE_AFTER` ago is a dead holder's (a node lost with its
        trainings); without an age, a lock of another host counts as alive."""
        if self.host != socket.gethostname():
            return heartbeat_age is None or heartbeat_age < LOCK_STALE_AFTER
        try:
            os.kill(self.pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True


class TrainingLock:
    """An exclusive per-training lock file, safe between processes and hosts on one folder.

    Created with O_EXCL, so two runners can never both hold it. A lock whose holder died
    on this host (SIGKILL, power loss of a worker) is stale and is taken over.
    """

    def __init__(self, results: Path, training_id: str) -> None:
        self.path = results / LOCKS_DIR / f"{training_id}.lock"
        self.held = False

    def read(self) -> LockInfo | None:
        """The current holder, or None when unlocked (or unreadable mid-write)."""
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
            return LockInfo(str(data["host"]), int(data["pid"]), float(data["since"]))
        except (FileNotFoundError, ValueError, KeyError):
            return None

    def acquire(self) -> bool:
        """Take the lock; False when another live process holds it."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                holder = self.read()
                if holder is None:
                    # Being written by its creator this instant, or corrupt: treat an old
                    # unreadable file as stale, a fresh one as held.
                    try:
                        age = time.time() - self.path.stat().st_mtime
                    except FileNotFoundError:
                        continue
                    if age < 60:
                        return False
                elif holder.alive(self.age()):
                    return False
                self._break_stale()
                continue
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                json.dump(
                    {"host": socket.gethostname(), "pid": os.getpid(), "since": time.time()}, fh
                )
            self.held = True
            self._start_heartbeat()
            return True
        return False

    def age(self) -> float | None:
        """Seconds since the lock file was last touched (None: no lock)."""
        try:
            return time.time() - self.path.stat().st_mtime
        except FileNotFoundError:
            return None

    def _start_heartbeat(self) -> None:
        """Touch the lock file every `LOCK_HEARTBEAT` s while held, so runners on other
        hosts can tell a live holder from a lost node."""
        stop = threading.Event()
        path = self.path

        def beat() -> None:
            while not stop.wait(LOCK_HEARTBEAT):
                try:
                    os.utime(path)
                except OSError:
                    return

        thread = threading.Thread(target=beat, name="lock-heartbeat", daemon=True)
        thread.start()
        self._heartbeat = stop

    def _break_stale(self) -> None:
        # Rename first so that of two runners breaking the same stale lock only one wins.
        grave = self.path.with_name(f"{self.path.name}.stale-{os.getpid()}")
        try:
            os.rename(self.path, grave)
        except FileNotFoundError:
            return
        grave.unlink(missing_ok=True)

    def release(self) -> None:
        """Give the lock back (only by its holder)."""
        if self.held:
            stop = getattr(self, "_heartbeat", None)
            if stop is not None:
                stop.set()
            self.path.unlink(missing_ok=True)
            self.held = False


def record_failure(results: Path, training_id: str, what: str, exc: BaseException) -> Path:
    """Write the traceback of a failed training; returns the record's path."""
    folder = results / FAILED_DIR
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{training_id}.json"
    record = {
        "training_id": training_id,
        "what": what,
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "time": time.time(),
        "error": f"{type(exc).__name__}: {exc}",
        "traceback": "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)),
    }
    tmp = path.with_suffix(f".tmp-{os.getpid()}")
    tmp.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    return path


def clear_failure(results: Path, training_id: str) -> None:
    """Move a training's failure record into `failed/history/` (kept, not deleted)."""
    path = results / FAILED_DIR / f"{training_id}.json"
    if path.is_file():
        history = results / FAILED_DIR / "history"
        history.mkdir(parents=True, exist_ok=True)
        shutil.move(str(path), history / f"{training_id}-{int(time.time())}.json")


def failures(results: Path) -> list[dict[str, Any]]:
    """The current failure records."""
    folder = results / FAILED_DIR
    if not folder.is_dir():
        return []
    return [json.loads(p.read_text(encoding="utf-8")) for p in sorted(folder.glob("*.json"))]


RUN_COLUMNS: tuple[str, ...] = (
    "run",
    "variant",
    *RUN_KEY,
    "timesteps",
    "wall_time_s",
    "train_time_s",
    "eval_time_s",
    "steps_per_s",
    "torch_threads",
    "host",
    "started",
    "finished",
    "resumed_at",
)
"""Columns of `collect_runs`: one row per finished run, from its config and provenance."""


def collect_runs(results: Path) -> pd.DataFrame:
    """One row per finished run under `results`: what it is and what it cost (its
    `provenance.json`: wall, training and evaluation seconds, training steps/s, host, the
    steps its training resumed from, space-separated). Runs sharing a training show the
    training's figures each.

    Raises:
        ResultsError: `results` is not a folder or holds no finished run.
    """
    from rta_ablation.training.run_folder import load_run_config

    if not results.is_dir():
        raise ResultsError(f"{results}: no such results folder")
    records = []
    for run in finished_runs(results):
        config = load_run_config(run)
        record = json.loads((run / PROVENANCE_FILE).read_text(encoding="utf-8"))
        resumed = record.get("checkpoints", {}).get("resumed_at", [])
        records.append(
            {
                "run": run.name,
                "variant": run_variant(run),
                "env": config.env,
                "algo": config.algo,
                "rta": config.rta,
                "config": config.configuration,
                "seed": config.seed,
                "preset": config.preset,
                **{k: record.get(k) for k in RUN_COLUMNS[8:17]},
                "resumed_at": " ".join(str(s) for s in resumed),
            }
        )
    if not records:
        raise ResultsError(f"{results}: no finished run found under {runs_dir(results)}")
    return pd.DataFrame.from_records(records, columns=list(RUN_COLUMNS))


def collect(results: Path) -> pd.DataFrame:
    """One tidy table of every evaluation episode of every finished run under `results`.

    Columns: `run` (its folder), `variant` (see `run_variant`), the `SETTING_COLUMNS` some
    run departs from the default of, then the episode rows'. Tables under noise
    (`noise_eval*.csv`) add their noise columns; the other rows get the nominal values there
    (`rows.NOMINAL_VALUES`).

    Raises:
        ResultsError: `results` is not a folder or holds no finished run.
    """
    if not results.is_dir():
        raise ResultsError(f"{results}: no such results folder")
    frames = []
    for run in finished_runs(results):
        noise_files = sorted(p.name for p in run.glob(NOISE_EVAL_GLOB))
        for name in (TRAIN_EVAL_FILE, FINAL_EVAL_FILE, *noise_files):
            path = run / name
            if path.is_file():
                frame = pd.read_csv(path)
                frame.insert(0, "run", run.name)
                frames.append(frame)
    if not frames:
        raise ResultsError(f"{results}: no finished run found under {runs_dir(results)}")
    table = fill_actions(fill_nominal_noise(pd.concat(frames, ignore_index=True)))
    runs = table["run"].unique()
    variants = {run: run_variant(runs_dir(results) / run) for run in runs}
    table.insert(1, "variant", table["run"].map(variants))
    settings = {run: run_settings(runs_dir(results) / run) for run in runs}
    for position, (column, default) in enumerate(SETTING_COLUMNS.items(), start=2):
        values = {run: found[column] for run, found in settings.items()}
        if any(value != default for value in values.values()):
            table.insert(position, column, table["run"].map(values))
    missing = [c for c in EPISODE_COLUMNS if c not in table.columns]
    if missing:
        raise ResultsError(f"{results}: episode tables lack columns {missing}")
    table["eval_rta"] = table["eval_rta"].astype(bool)
    table["success"] = table["success"].astype(bool)
    return table


def run_variant(run_dir: Path) -> str:
    """The task reading a run was trained and evaluated under, as a label.

    Its `task_variant`, then every env parameter that differs from that variant's value and
    every filter parameter, e.g. `literal`, `act3` or `literal+speed_limit_offset=20.0`: rows
    of runs whose tasks differ never share a label. Runs without a config give "".
    """
    from rta_ablation.training.resolve import variant_env_params
    from rta_ablation.training.run_folder import load_run_config

    try:
        config = load_run_config(run_dir)
    except (OSError, ValueError):
        return ""
    expected = variant_env_params(config.env, config.task_variant)
    extra = [f"{k}={v}" for k, v in sorted(config.env_overrides.items()) if expected.get(k) != v]
    extra += [f"{k}={v}" for k, v in sorted(config.rta_params.items())]
    return "+".join([config.task_variant, *extra])


SETTING_COLUMNS: dict[str, Any] = {"punishment_scale": 1.0, "init_from": ""}
"""Training settings that split a cell without changing its task, each with its default:
a collected table has the column (after `variant`) only when some run departs from it.
`init_from` is the folder name of the run a run started from."""


def run_settings(run_dir: Path) -> dict[str, Any]:
    """The `SETTING_COLUMNS` values of a run (the defaults for a run without a config)."""
    from rta_ablation.training.run_folder import load_run_config

    try:
        config = load_run_config(run_dir)
    except (OSError, ValueError):
        return dict(SETTING_COLUMNS)
    parent = Path(config.init_from.folder).name if config.init_from is not None else ""
    return {"punishment_scale": config.punishment_scale, "init_from": parent}


def write_table(table: pd.DataFrame, out: Path) -> None:
    """Write `table` as CSV (`.csv`, or gzip-compressed `.csv.gz` with a fixed header
    time, so equal tables give equal files) or Parquet by the suffix of `out`, atomically."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    if out.suffix == ".parquet":
        try:
            table.to_parquet(tmp, index=False)
        except ImportError as exc:
            raise MissingDependencyError(
                f"{out}: {exc} (Parquet needs pyarrow: pip install pyarrow)"
            ) from None
    elif out.suffix == ".csv":
        table.to_csv(tmp, index=False)
    elif out.name.endswith(".csv.gz"):
        # No file name or time in the gzip header: the bytes depend on the table alone.
        data = table.to_csv(index=False).encode("utf-8")
        with (
            tmp.open("wb") as raw,
            gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0) as gz,
        ):
            gz.write(data)
    else:
        raise ResultsError(f"{out}: unknown table format; use .csv, .csv.gz or .parquet")
    os.replace(tmp, out)
