"""Grids whose blocks start from other blocks' trained models: plan, order, failure, resume."""

from __future__ import annotations

from concurrent.futures import Future
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml

from rta_ablation.experiment.cost import makespan
from rta_ablation.experiment.grid import Agent, GridError, Training, parse_grid, plan_grid
from rta_ablation.experiment.groups import Task
from rta_ablation.experiment.runner import DONE, FAILED, Progress, _drive, run_grid
from rta_ablation.experiment.store import failures, finished_runs, runs_dir
from rta_ablation.training.config import run_id
from rta_ablation.training.run_folder import load_run_config

from .conftest import TINY_GRID

RETRAIN_GRID = {
    **TINY_GRID,
    "blocks": [
        {"name": "pretrain", "env": "pendulum", "algo": "ppo", "rta": "none", "config": "baseline"},
        {
            "env": "pendulum",
            "algo": "ppo",
            "rta": "implicit_simplex",
            "config": "rta_punishment",
            "overrides": {"total_timesteps": 32},
            "init_from": {"block": "pretrain"},
        },
    ],
}
"""2 baselines, then 2 retrainings with the RTA (seed s from the baseline of seed s)."""


def _by_seed(agents: tuple[Agent, ...], config: str) -> dict[int, Agent]:
    return {a.config.seed: a for a in agents if a.config.configuration == config}


def test_children_start_from_the_parent_block_run_of_their_seed(tmp_path: Path) -> None:
    plan = plan_grid(parse_grid(RETRAIN_GRID), tmp_path / "a")
    parents, children = _by_seed(plan.agents, "baseline"), _by_seed(plan.agents, "rta_punishment")
    assert sorted(children) == [1, 2]
    for seed, child in children.items():
        parent = parents[seed]
        assert child.parent == parent.run_id
        assert child.config.init_from is not None
        assert child.config.init_from.run_id == parent.run_id
        assert child.config.init_from.folder == str(
            runs_dir(tmp_path / "a").resolve() / parent.folder
        )
        training = next(t for t in plan.trainings if child in t.agents)
        assert training.after == (parent.training_id,)
    # Moving the results folder moves the recorded folders, never an id.
    moved = plan_grid(parse_grid(RETRAIN_GRID), tmp_path / "b")
    assert [a.run_id for a in moved.agents] == [a.run_id for a in plan.agents]
    assert [t.training_id for t in moved.trainings] == [t.training_id for t in plan.trainings]
    # The grid stored beside the results plans the same agents.
    from rta_ablation.experiment.grid import grid_to_yaml

    stored = parse_grid(yaml.safe_load(grid_to_yaml(parse_grid(RETRAIN_GRID))))
    assert [a.run_id for a in plan_grid(stored, tmp_path / "a").agents] == [
        a.run_id for a in plan.agents
    ]


@pytest.mark.parametrize(
    ("init_from", "message"),
    [
        ({"block": 1}, "blocks[1].init_from.block: index 1 is not an earlier block"),
        ({"block": "later"}, "no earlier block named 'later'; earlier names: ['pretrain']"),
        ({"block": 0, "run": "x"}, "give exactly one of `block`"),
        ({"run": "x", "rta": "none"}, "['rta'] narrow a parent block"),
        ({"block": 0, "colour": 1}, "blocks[1].init_from.colour: unknown key"),
        (3, "must be a run folder or a mapping"),
    ],
)
def test_bad_parent_references_name_the_block(init_from: object, message: str) -> None:
    blocks = [RETRAIN_GRID["blocks"][0], {**RETRAIN_GRID["blocks"][1], "init_from": init_from}]
    with pytest.raises(GridError) as err:
        parse_grid({**RETRAIN_GRID, "blocks": blocks})
    assert message in str(err.value)


def test_ambiguous_or_missing_parents_are_refused_at_planning() -> None:
    two = {
        **RETRAIN_GRID["blocks"][0],
        "rta": ["none"],
        "config": ["baseline", "rta_no_punishment"],
    }
    two["rta"] = ["implicit_simplex"]
    grid = {**RETRAIN_GRID, "blocks": [two, RETRAIN_GRID["blocks"][1]]}
    with pytest.raises(GridError, match=r"has 2 runs with .* narrow init_from with rta, config"):
        plan_grid(parse_grid(grid))
    child = {**RETRAIN_GRID["blocks"][1], "init_from": {"block": 0, "config": "baseline"}}
    assert plan_grid(parse_grid({**grid, "blocks": [two, child]}))
    other_seed = {**RETRAIN_GRID["blocks"][1], "seeds": [9]}
    with pytest.raises(GridError, match=r"seed=9.*has no run with"):
        plan_grid(parse_grid({**RETRAIN_GRID, "blocks": [two, other_seed]}))
    wider = {**RETRAIN_GRID["blocks"][1], "overrides": {"ppo.net_arch_pi": [32, 32]}}
    with pytest.raises(GridError, match="networks differ from the parent's"):
        plan_grid(parse_grid({**RETRAIN_GRID, "blocks": [RETRAIN_GRID["blocks"][0], wider]}))


def _training(tid: str, after: tuple[str, ...] = ()) -> Training:
    # The driver reads only the budget of a training's agents (for its ETA).
    agent = SimpleNamespace(config=SimpleNamespace(total_timesteps=1))
    return Training(tid, (agent,), after)  # type: ignore[arg-type]


def _drive_with(
    statuses: dict[str, str], todo: list[Training], capacity: int, tasks: list[Task] | None = None
):
    started: list[str] = []
    blocked: list[tuple[str, str]] = []

    def submit(task: Task) -> Future[list[str]]:
        started.extend(t.training_id for t in task)
        future: Future[list[str]] = Future()
        future.set_result([statuses.get(t.training_id, DONE) for t in task])
        return future

    progress = Progress(total=len(todo), workers=capacity, stream=open("/dev/null", "w"))
    _drive(
        tasks if tasks is not None else [(t,) for t in todo],
        submit,
        progress,
        capacity,
        0.01,
        lambda t, parent: blocked.append((t.training_id, parent.training_id)),
    )
    return started, blocked, progress


def test_the_driver_starts_children_after_their_parents_and_skips_those_of_failures() -> None:
    todo = [
        _training("child", ("parent",)),
        _training("parent"),
        _training("grandchild", ("child",)),
        _training("other"),
    ]
    started, blocked, progress = _drive_with({}, todo, capacity=2)
    assert started.index("parent") < started.index("child") < started.index("grandchild")
    assert sorted(started) == ["child", "grandchild", "other", "parent"] and not blocked
    started, blocked, progress = _drive_with({"parent": FAILED}, todo, capacity=2)
    assert sorted(started) == ["other", "parent"]
    assert blocked == [("child", "parent"), ("grandchild", "child")]
    assert (progress.failed, progress.blocked, progress.done) == (1, 2, 1)


def test_the_driver_counts_a_group_task_training_by_training() -> None:
    a, b, c = _training("a"), _training("b"), _training("c", ("a",))
    statuses = {"b": FAILED}
    started, blocked, progress = _drive_with(statuses, [a, b, c], 2, tasks=[(a, b), (c,)])
    assert started == ["a", "b", "c"] and not blocked  # c waits for a, which finished
    assert (progress.done, progress.failed) == (2, 1)


def test_the_cost_model_waits_for_parents() -> None:
    # Two workers: the child (1 s) waits for its parent (2 s) although a worker is free.
    assert makespan([2.0, 1.0], 2) == 2.0
    assert makespan([2.0, 1.0], 2, after=[[], [0]]) == 3.0
    # An independent job fills the free worker meanwhile.
    assert makespan([2.0, 1.0, 1.5], 2, after=[[], [0], []]) == 3.0


def test_a_retraining_grid_runs_parents_first_and_resumes_nothing(tmp_path: Path) -> None:
    plan = plan_grid(parse_grid(RETRAIN_GRID), tmp_path / "results")
    outcome = run_grid(plan, workers=2, poll=0.1)
    assert (outcome.done, outcome.failed, outcome.blocked) == (4, 0, 0)
    import json

    def times(folder: str) -> dict[str, str]:
        return json.loads((runs_dir(plan.results_dir) / folder / "provenance.json").read_text())

    parents, children = _by_seed(plan.agents, "baseline"), _by_seed(plan.agents, "rta_punishment")
    for seed, child in children.items():
        assert times(child.folder)["started"] >= times(parents[seed].folder)["finished"]
        stored = load_run_config(runs_dir(plan.results_dir) / parents[seed].folder)
        assert run_id(stored) == parents[seed].run_id == child.config.init_from.run_id
    again = run_grid(plan_grid(parse_grid(RETRAIN_GRID), tmp_path / "results"), poll=0.1)
    assert (again.done, again.skipped) == (0, 4)
    assert len(list(finished_runs(plan.results_dir))) == 4 and not failures(plan.results_dir)
