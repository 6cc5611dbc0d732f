"""The grid's tasks: its trainings, the seeds of a SAC cell grouped to train in one process.

A task is what one worker process runs: one training, or up to `seeds_per_process`
trainings of one cell (SAC; the same training in all but the seed) trained together by
`rta_ablation.training.group.train_group`. Trainings that start from a parent's model
(they wait for it) and PPO trainings are tasks of their own.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from rta_ablation.experiment.grid import Training, training_view
from rta_ablation.experiment.store import (
    TrainingLock,
    clear_failure,
    is_done,
    record_failure,
    runs_dir,
)

Task = tuple[Training, ...]
"""The trainings one worker process runs (together when more than one)."""

DONE, SKIPPED, BUSY, FAILED = "done", "skipped", "busy", "failed"


def cell_key(training: Training) -> str | None:
    """What the trainings of one group share (all of the training but its seed); None for
    a training that trains alone (PPO, or one that waits for a parent)."""
    config = training.agents[0].config
    if config.algo != "sac" or training.after:
        return None
    view = dict(training_view(config))
    view.pop("seed", None)
    return json.dumps(view, sort_keys=True, default=str)


def group_tasks(trainings: Sequence[Training], seeds_per_process: int) -> list[Task]:
    """The trainings as tasks, in their order (a group where its first training is).

    The trainings of one cell are split into ceil(n / K) groups of near-equal size (so 10
    seeds with K = 8 train as 5 + 5, not 8 + 2), each in the order of the grid.
    """
    if seeds_per_process < 1:
        raise ValueError(f"seeds_per_process must be >= 1, got {seeds_per_process}")
    cells: dict[str, list[Training]] = {}
    for training in trainings:
        key = cell_key(training)
        if key is not None:
            cells.setdefault(key, []).append(training)
    chunk_of: dict[str, Task] = {}
    for members in cells.values():
        parts = -(-len(members) // seeds_per_process)
        size, extra = divmod(len(members), parts)
        start = 0
        for i in range(parts):
            end = start + size + (1 if i < extra else 0)
            task = tuple(members[start:end])
            for t in task:
                chunk_of[t.training_id] = task
            start = end
    tasks: list[Task] = []
    seen: set[str] = set()
    for training in trainings:
        if training.training_id in seen:
            continue
        task = chunk_of.get(training.training_id, (training,))
        seen.update(t.training_id for t in task)
        tasks.append(task)
    return tasks


def execute_task(task: Task, results: Path) -> list[str]:
    """Run one task in this (worker) process; a status per training (as
    `runner.execute_training`'s): DONE, SKIPPED, BUSY or FAILED (recorded in `failed/`)."""
    from rta_ablation.experiment.runner import execute_training, progress_path
    from rta_ablation.training.group import Member, train_group

    if len(task) == 1:
        return [execute_training(task[0], results)]
    base = runs_dir(results)
    statuses: dict[str, str] = {}
    locks: dict[str, TrainingLock] = {}
    members: list[tuple[Training, Member]] = []
    try:
        for training in task:
            lock = TrainingLock(results, training.training_id)
            if not lock.acquire():
                statuses[training.training_id] = BUSY
                continue
            locks[training.training_id] = lock
            todo = [a for a in training.agents if not is_done(base / a.folder)]
            if not todo:
                statuses[training.training_id] = SKIPPED
                continue
            clear_failure(results, training.training_id)
            member = Member(
                [a.config for a in todo],
                [base / a.folder for a in todo],
                progress_path(results, training.training_id),
            )
            members.append((training, member))
        if len(members) == 1:
            training = members[0][0]
            locks.pop(training.training_id).release()  # execute_training takes it again
            statuses[training.training_id] = execute_training(training, results)
        elif members:
            try:
                outcome = train_group([m for _, m in members], take_over=True)
            except Exception as exc:  # the group could not start: each member fails
                outcome = [exc] * len(members)
            for (training, member), result in zip(members, outcome, strict=True):
                if isinstance(result, BaseException):
                    what = ", ".join(a.folder for a in training.agents)
                    record_failure(results, training.training_id, what, result)
                    statuses[training.training_id] = FAILED
                else:
                    statuses[training.training_id] = DONE
                if member.progress_file is not None:
                    member.progress_file.unlink(missing_ok=True)
    finally:
        for lock in locks.values():
            lock.release()
    return [statuses[t.training_id] for t in task]
