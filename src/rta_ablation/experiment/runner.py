"""Run a planned grid: skip finished runs, lock each training, workers or Ray, progress."""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from rta_ablation.errors import MissingDependencyError
from rta_ablation.experiment.grid import Plan, Training, grid_to_yaml
from rta_ablation.experiment.groups import (
    BUSY,
    DONE,
    FAILED,
    SKIPPED,
    Task,
    execute_task,
    group_tasks,
)
from rta_ablation.experiment.store import (
    GRID_FILE,
    LOCKS_DIR,
    PLAN_FILE,
    TrainingLock,
    clear_failure,
    is_done,
    record_failure,
    runs_dir,
)

logger = logging.getLogger(__name__)

BACKENDS = ("local", "ray")


class ParentFailedError(RuntimeError):
    """A training was not started: a training whose model it starts from failed."""


def pending(plan: Plan) -> list[Training]:
    """Trainings with at least one agent whose run folder is not finished."""
    base = runs_dir(plan.results_dir)
    return [t for t in plan.trainings if not all(is_done(base / a.folder) for a in t.agents)]


def execute_training(training: Training, results: Path) -> str:
    """Train one training of the grid and write its agents' run folders (in a worker).

    Returns DONE, SKIPPED (already finished), BUSY (another runner holds its lock) or
    FAILED (the traceback is in `failed/<training_id>.json`; the grid goes on).
    """
    from rta_ablation.training.run import train_shared

    lock = TrainingLock(results, training.training_id)
    if not lock.acquire():
        return BUSY
    try:
        base = runs_dir(results)
        todo = [a for a in training.agents if not is_done(base / a.folder)]
        if not todo:
            return SKIPPED
        clear_failure(results, training.training_id)
        progress = progress_path(results, training.training_id)
        try:
            # We hold the lock: an interrupted attempt's folders are ours to resume from
            # (its checkpoint) or remove.
            train_shared(
                [a.config for a in todo],
                [base / a.folder for a in todo],
                progress_file=progress,
                take_over=True,
            )
        finally:
            progress.unlink(missing_ok=True)
        return DONE
    except Exception as exc:
        what = ", ".join(a.folder for a in training.agents)
        record_failure(results, training.training_id, what, exc)
        return FAILED
    finally:
        lock.release()


def _write_plan(plan: Plan) -> None:
    results = plan.results_dir
    results.mkdir(parents=True, exist_ok=True)
    data = {
        "grid": plan.spec.name,
        "agents": [
            {
                "run_id": a.run_id,
                "training_id": a.training_id,
                "folder": a.folder,
                **({"parent": a.parent} if a.parent else {}),
            }
            for a in plan.agents
        ],
        "trainings": len(plan.trainings),
    }
    for name, text in (
        (PLAN_FILE, json.dumps(data, indent=1) + "\n"),
        (GRID_FILE, grid_to_yaml(plan.spec)),
    ):
        tmp = results / f".{name}.tmp-{os.getpid()}"
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, results / name)


def progress_path(results: Path, training_id: str) -> Path:
    """The progress file a worker keeps for one training (next to its lock)."""
    return results / LOCKS_DIR / f"{training_id}.progress"


def training_steps(training: Training) -> int:
    """The training budget of a grid training (its agents share it)."""
    return int(training.agents[0].config.total_timesteps)


@dataclass
class Progress:
    """Counts of the grid's trainings and an ETA, written to a stream.

    The ETA comes from training steps when workers report them (`steps`): the running and
    queued trainings' remaining steps at the running trainings' joint rate. Before any
    report it falls back to the mean duration of the finished trainings. Final evaluations
    are not in the step rates, so the ETA is a little short for runs with long final
    evaluations.
    """

    total: int
    workers: int
    stream: TextIO = field(default_factory=lambda: sys.stderr)
    done: int = 0
    skipped: int = 0
    failed: int = 0
    blocked: int = 0
    running: int = 0
    waiting: int = 0
    durations: list[float] = field(default_factory=list)
    results: Path | None = None
    steps: dict[str, tuple[int, int, float]] = field(default_factory=dict)
    in_flight: list[str] = field(default_factory=list)
    queued_steps: int = 0
    silent_steps: int = 0
    started: float = field(default_factory=time.monotonic)
    _last: float = -1e9
    _changed: float = field(default_factory=time.monotonic)

    def eta(self) -> str:
        """Time left: mean duration of the trainings done so far × those left ÷ workers,
        less the time since the last one finished."""
        left = self.total - self.done - self.skipped - self.failed - self.blocked
        if left <= 0:
            return "0s"
        reports = [(d, t, e) for d, t, e in self.steps.values() if d and e]
        if reports:
            # All steps left at the running trainings' joint rate (trainings of one group
            # share a worker: their rates add up to its), a running training without a
            # report at their mean rate.
            rates = [done / elapsed for done, _, elapsed in reports]
            silent = len(self.in_flight) - len(reports)
            left_steps = sum(max(t - d, 0) for d, t, _ in reports)
            left_steps += self.silent_steps + self.queued_steps
            rate = sum(rates) + max(silent, 0) * sum(rates) / len(rates)
            return _duration(left_steps / rate)
        if not self.durations:
            return "?"
        seconds = sum(self.durations) / len(self.durations) * left / max(self.workers, 1)
        return _duration(max(seconds - (time.monotonic() - self._changed), 0.0))

    def refresh(self, running: Iterable[Training], queued: Iterable[Training]) -> None:
        """Read the running trainings' progress files (from `results`) and count the queue."""
        from rta_ablation.training.progress import read_progress

        running = list(running)
        self.in_flight = [t.training_id for t in running]
        self.queued_steps = sum(training_steps(t) for t in queued)
        if self.results is None:
            return
        steps = {}
        for training in running:
            found = read_progress(progress_path(self.results, training.training_id))
            if found is not None:
                steps[training.training_id] = found
        self.steps = steps
        self.silent_steps = sum(
            training_steps(t) for t in running if not (steps.get(t.training_id) or (0,))[0]
        )

    def finished(self, training_id: str) -> None:
        """Count a training out of the running ones (before the line that reports it)."""
        if training_id in self.in_flight:
            self.in_flight.remove(training_id)
        self.steps.pop(training_id, None)
        self.running = len(self.in_flight)

    def percent_line(self) -> str:
        """ " (41%, 37%, starting)": one share per running training, its steps so far of
        its budget (at most 100%: PPO trains whole rollouts, which may pass the budget), or
        "starting" before its first report; "" when none runs or none reported yet."""
        shares = []
        for training_id in self.in_flight:
            found = self.steps.get(training_id)
            if found is None or not found[1]:
                shares.append("starting")
            else:
                shares.append(f"{min(100.0, 100.0 * found[0] / found[1]):.0f}%")
        return f" ({', '.join(shares)})" if self.steps and shares else ""

    def show(self, force: bool = False, ended: bool = True) -> None:
        """Print the status line when `force`d (a change), else at most once a minute;
        `ended`: the forced change is a training ending (the ETA counts from it)."""
        now = time.monotonic()
        if force:
            if ended:
                self._changed = now
        elif now - self._last < 60.0:
            return
        self._last = now
        finished = self.done + self.skipped
        self.stream.write(
            f"[{_duration(now - self.started)}] trainings {finished}/{self.total} done "
            f"({self.skipped} already), {self.running} running{self.percent_line()}, "
            f"{self.waiting} locked "
            f"elsewhere, {self.failed} failed"
            + (f", {self.blocked} not started (a parent failed)" if self.blocked else "")
            + f"; ETA {self.eta()}\n"
        )
        self.stream.flush()


def _duration(seconds: float) -> str:
    seconds = int(seconds)
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else (f"{m}m{s:02d}s" if m else f"{s}s")


@dataclass(frozen=True)
class GridOutcome:
    """How a grid run ended (`blocked`: trainings not started because a parent failed)."""

    done: int
    skipped: int
    failed: int
    total: int
    blocked: int = 0


Submit = Callable[[Task], "Future[list[str]]"]
Block = Callable[[Training, Training], None]


def _drive(
    todo: list[Task],
    submit: Submit,
    progress: Progress,
    capacity: int,
    poll: float,
    block: Block | None = None,
) -> None:
    """Keep `capacity` tasks in flight; re-queue trainings locked by another runner until
    that runner finishes them (or dies and leaves a stale lock).

    A task starts only once the trainings of `todo` its trainings come `after` have
    finished (trainings outside `todo` are finished already); when one fails, the tasks
    that depend on it, directly or not, are dropped and their trainings passed to
    `block(training, failed)`. (Tasks of several trainings wait for none: see `groups`.)
    """
    queue = list(todo)
    by_id = {t.training_id: t for task in todo for t in task}
    waits = {_key(task): {p for t in task for p in t.after if p in by_id} for task in todo}
    busy: list[Task] = []
    flight: dict[Future[list[str]], tuple[Task, float]] = {}

    def release(training: Training) -> None:
        for left in waits.values():
            left.discard(training.training_id)

    def drop_children(failed: Training) -> None:
        stack = [failed.training_id]
        while stack:
            tid = stack.pop()
            for child in [task for task in queue if any(tid in t.after for t in task)]:
                queue.remove(child)
                for training in child:
                    progress.blocked += 1
                    if block is not None:
                        block(training, by_id[tid])
                    stack.append(training.training_id)

    def running() -> list[Training]:
        return [t for task, _ in flight.values() for t in task]

    while queue or busy or flight:
        while len(flight) < capacity:
            ready = next((task for task in queue if not waits[_key(task)]), None)
            if ready is None:
                break
            queue.remove(ready)
            flight[submit(ready)] = (ready, time.monotonic())
        in_flight = running()
        started = len(in_flight) != progress.running
        progress.running, progress.waiting = len(in_flight), sum(len(t) for t in busy)
        progress.refresh(in_flight, [t for task in [*queue, *busy] for t in task])
        progress.show(force=started, ended=False)  # a line when the trainings in flight change
        if not flight:
            if not busy:
                assert not queue, "queued trainings wait on trainings never run"
                break
            time.sleep(poll)
            queue, busy = [*busy, *queue], []
            continue
        finished, _ = wait(list(flight), timeout=poll, return_when=FIRST_COMPLETED)
        for future in finished:
            task, t0 = flight.pop(future)
            try:
                statuses = future.result()
            except Exception as exc:
                names = ", ".join(t.training_id for t in task)
                logger.error("training %s: worker failed: %s", names, exc)
                statuses = [FAILED] * len(task)
            for training, status in zip(task, statuses, strict=True):
                progress.finished(training.training_id)
                if status == DONE:
                    progress.done += 1
                    progress.durations.append((time.monotonic() - t0) / len(task))
                    release(training)
                elif status == SKIPPED:
                    progress.skipped += 1
                    release(training)
                elif status == BUSY:
                    busy.append((training,))
                    waits[_key(busy[-1])] = set()
                else:
                    progress.failed += 1
                    drop_children(training)
            progress.show(force=any(status != BUSY for status in statuses))
        if not flight and busy and not any(not waits[_key(task)] for task in queue):
            time.sleep(poll)
            queue, busy = [*busy, *queue], []


def _key(task: Task) -> tuple[str, ...]:
    return tuple(t.training_id for t in task)


def _init_worker() -> None:
    import torch

    # Ctrl-C reaches every process of the terminal's group: the runner alone handles it
    # (it stops the workers), so workers print no tracebacks of their own.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    torch.set_num_threads(1)


class GridInterrupted(KeyboardInterrupt):
    """Ctrl-C during `run_grid`: the workers were stopped; finished runs are kept.

    Unfinished trainings leave a stale lock and a partial folder; the next run of the same
    grid takes the lock over and resumes them from their checkpoints (from step 0 where a
    training had none yet).
    """


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Cancel queued trainings and end the worker processes now (their runs restart later)."""
    handles = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in handles:
        proc.terminate()
    for proc in handles:
        proc.join(timeout=10)


def run_grid(
    plan: Plan,
    workers: int | None = None,
    backend: str = "local",
    address: str | None = None,
    stream: TextIO | None = None,
    poll: float = 2.0,
) -> GridOutcome:
    """Run every unfinished training of `plan`.

    Args:
        plan: the resolved grid.
        workers: local worker processes (one torch thread each; None: 1); with Ray, the
            most trainings kept in flight (None: as many as the cluster has CPUs, one each).
        backend: "local" (worker processes) or "ray" (tasks on an existing Ray cluster; the
            results folder must be shared by its nodes).
        address: Ray cluster address (`ray.init(address=...)`); None starts or joins a local
            instance.
        stream: where progress goes (default stderr).
        poll: seconds between checks of trainings locked by another runner.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; valid: {list(BACKENDS)}")
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    # Before anything is written or printed: a missing Ray is a one-line error.
    ray = _import_ray() if backend == "ray" else None
    _write_plan(plan)
    results = plan.results_dir
    todo = pending(plan)
    progress = Progress(
        total=len(plan.trainings),
        workers=workers or 1,
        stream=stream or sys.stderr,
        results=results,
    )
    progress.skipped = len(plan.trainings) - len(todo)
    tasks = group_tasks(todo, plan.spec.seeds_per_process)
    progress.show(force=True)

    def block(training: Training, failed: Training) -> None:
        record_failure(
            results,
            training.training_id,
            ", ".join(a.folder for a in training.agents),
            ParentFailedError(
                f"not started: training {failed.training_id}, whose model it starts from, "
                f"failed (see failed/{failed.training_id}.json); re-run the grid once it is fixed"
            ),
        )

    with _sigterm_as_interrupt():
        _run_tasks(plan, tasks, progress, workers, backend, address, poll, block, ray)
    progress.running = progress.waiting = 0
    progress.show(force=True)
    return GridOutcome(
        progress.done, progress.skipped, progress.failed, len(plan.trainings), progress.blocked
    )


@contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM (`kill`, a batch scheduler's time limit) stops the grid as Ctrl-C does: the
    workers are stopped rather than left training with no runner. Only where the runner can
    set handlers (its main thread)."""

    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run_tasks(
    plan: Plan,
    tasks: list[Task],
    progress: Progress,
    workers: int | None,
    backend: str,
    address: str | None,
    poll: float,
    block: Callable[[Training, Training], None],
    ray: Any,
) -> None:
    """`run_grid`'s trainings on its backend; an interrupt stops them (`GridInterrupted`)."""
    results = plan.results_dir
    if backend == "local":
        workers = workers or 1
        context = multiprocessing.get_context("spawn")
        pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker)
        try:
            _drive(
                tasks,
                lambda task: pool.submit(execute_task, task, results),
                progress,
                workers,
                poll,
                block,
            )
        except KeyboardInterrupt:
            _stop_workers(pool)
            raise _interrupted(progress, plan) from None
        pool.shutdown(wait=True)
    else:
        try:
            _run_ray(ray, tasks, results, workers, address, progress, poll, block)
        except KeyboardInterrupt:
            raise _interrupted(progress, plan) from None


def _interrupted(progress: Progress, plan: Plan) -> GridInterrupted:
    finished = progress.done + progress.skipped
    return GridInterrupted(
        f"{finished} of {len(plan.trainings)} trainings finished and kept in "
        f"{plan.results_dir}; the unfinished ones start again when the same command is re-run"
    )


RAY_TASK_RETRIES = 3
"""Times Ray runs a training's task again after its worker or node died; each retry resumes
from the training's checkpoint (the results folder must be on storage every node shares)."""


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise MissingDependencyError(
            "--backend ray needs Ray: pip install 'rta-ablation[ray]'"
        ) from None
    return ray


def _run_ray(
    ray: Any,
    todo: Iterable[Task],
    results: Path,
    workers: int | None,
    address: str | None,
    progress: Progress,
    poll: float,
    block: Block | None = None,
) -> None:
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    cpus = max(int(ray.cluster_resources().get("CPU", 1)), 1)
    capacity = min(workers, cpus) if workers is not None else cpus
    progress.workers = capacity
    # A task whose worker dies is run again (Ray's retries on system failures); the
    # training then resumes from its checkpoint. Failures inside a training are recorded
    # by `execute_training` and not retried.
    remote = ray.remote(num_cpus=1, max_retries=RAY_TASK_RETRIES)(_ray_task)
    try:
        _drive(
            list(todo),
            lambda task: remote.remote(task, str(results)).future(),
            progress,
            capacity,
            poll,
            block,
        )
    finally:
        if started_here:
            ray.shutdown()


def _ray_task(task: Task, results: str) -> list[str]:
    _init_worker()
    return execute_task(task, Path(results))
