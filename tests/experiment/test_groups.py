"""The grid's tasks: SAC seeds of a cell grouped per process (`experiment.groups`)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest
import yaml

from rta_ablation.experiment.cost import (
    GROUP_EVAL,
    StepCosts,
    estimate,
    stacked_speedup,
    training_work,
    work_cost,
)
from rta_ablation.experiment.grid import GridError, parse_grid, plan_grid
from rta_ablation.experiment.groups import group_tasks
from rta_ablation.experiment.runner import run_grid
from rta_ablation.experiment.store import runs_dir
from tests.experiment.conftest import rta_cli

TINY_SAC = {
    "sac.start_steps": 100,
    "sac.learning_starts": 100,
    "sac.train_freq": 50,
    "sac.gradient_steps": 5,
    "sac.batch_size": 32,
    "sac.net_arch": [16],
}
SAC_GRID: dict[str, Any] = {
    "name": "groups",
    "seeds": [1, 2, 3],
    "preset": "spinup",
    "seeds_per_process": 2,
    "overrides": {
        "total_timesteps": 300,
        "evaluation.every": 150,
        "evaluation.episodes": 1,
        "evaluation.final_episodes": 2,
        "env_overrides": {"max_steps": 50},
    },
    "blocks": [
        {
            "env": "docking2d",
            "algo": "sac",
            "rta": ["explicit_simplex", "implicit_asif"],
            "config": "baseline",
            "overrides": TINY_SAC,
        },
        {
            "env": "docking2d",
            "algo": "sac",
            "rta": "explicit_simplex",
            "config": "rta_punishment",
            "overrides": TINY_SAC,
        },
        {
            "env": "pendulum",
            "algo": "ppo",
            "rta": "implicit_simplex",
            "config": "baseline",
            "overrides": {"ppo.n_steps": 150, "ppo.n_epochs": 1},
        },
    ],
}


def _plan(tmp_path: Path, **changes: Any) -> Any:
    return plan_grid(parse_grid({**SAC_GRID, **changes}), tmp_path / "results")


def _ids(tasks: list[Any]) -> list[list[int]]:
    return [[t.agents[0].config.seed for t in task] for task in tasks]


def test_the_seeds_of_a_cell_are_split_into_even_groups(tmp_path: Path) -> None:
    plan = _plan(tmp_path)
    tasks = group_tasks(plan.trainings, 2)
    # Per SAC cell, 3 seeds as 2 + 1, in the grid's order; PPO trainings alone.
    assert _ids(tasks) == [[1, 2], [3], [1, 2], [3], [1], [2], [3]]
    assert all(len({t.agents[0].config.configuration for t in task}) == 1 for task in tasks)
    assert _ids(group_tasks(plan.trainings, 1)) == [[s] for s in [1, 2, 3] * 3]
    assert _ids(group_tasks(plan.trainings, 8))[:2] == [[1, 2, 3], [1, 2, 3]]
    ten = _plan(tmp_path, seeds=list(range(10)))
    assert [len(t) for t in group_tasks(ten.trainings, 8)][:2] == [5, 5]


def test_seeds_per_process_is_checked(tmp_path: Path) -> None:
    for bad in (0, -1, "2", 1.5, True):
        with pytest.raises(GridError, match="seeds_per_process: must be an integer >= 1"):
            parse_grid({**SAC_GRID, "seeds_per_process": bad})
    grid = tmp_path / "g.yaml"
    grid.write_text(yaml.safe_dump(SAC_GRID), encoding="utf-8")
    done = rta_cli("run", str(grid), "--dry-run", "--seeds-per-process", "0", cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "rta-ablate run: error: --seeds-per-process must be >= 1, got 0"
    ]


def test_the_cost_model_prices_the_groups(tmp_path: Path) -> None:
    from rta_ablation.experiment.calibration import stored_calibration

    # Without figures of evaluations played together, a group's are priced as alone.
    costs: StepCosts = dataclasses.replace(stored_calibration().costs, vector_group_step={})
    plan = _plan(tmp_path)
    alone = estimate(plan, costs, seeds_per_process=1)
    grouped = estimate(plan, costs)
    assert grouped.seeds_per_process == 2 and grouped.groups == 2 and alone.groups == 0
    sac_alone = next(line for line in alone.kinds if line.label == "docking2d sac")
    sac_grouped = next(line for line in grouped.kinds if line.label == "docking2d sac")
    # 4 of the 6 SAC trainings train in pairs: their gradient steps at the pair's speed-up.
    expected = sac_alone.cost.updates_s * (4 / 6 / stacked_speedup(2) + 2 / 6)
    assert sac_grouped.cost.updates_s == pytest.approx(expected)
    assert sac_grouped.cost.evaluation_s == pytest.approx(sac_alone.cost.evaluation_s)
    assert stacked_speedup(1) == 1.0 and stacked_speedup(3) > stacked_speedup(2)
    assert stacked_speedup(64) == stacked_speedup(8)
    # With them, each grouped training's array modes cost their step in a group of its size.
    vector = {key: 1e-4 for key in ("sac/docking2d/none", "sac/docking2d/explicit_simplex")}
    vector["sac/docking2d/implicit_asif"] = 2e-4
    together = {key: value / 4 for key, value in vector.items()}
    priced = dataclasses.replace(costs, vector_step=vector, vector_group_step={})
    shared = dataclasses.replace(priced, vector_group_step=together)
    before = next(x for x in estimate(plan, priced).kinds if x.label == "docking2d sac")
    after = next(x for x in estimate(plan, shared).kinds if x.label == "docking2d sac")
    sizes = {t.training_id: len(task) for task in group_tasks(plan.trainings, 2) for t in task}
    expected = sum(
        work_cost(
            training_work([g.config for g in t.agents]), shared, sizes[t.training_id]
        ).evaluation_s
        for t in plan.trainings
        if t.agents[0].config.algo == "sac"
    )
    assert after.cost.evaluation_s == pytest.approx(expected, rel=1e-12)
    assert after.cost.evaluation_s < before.cost.evaluation_s


def test_a_step_in_a_group_is_the_line_through_the_two_measurements() -> None:
    costs = StepCosts({}, {}, {}, {}, {}, 0.0)
    key = ("sac", "docking2d", "explicit_asif", "per_row")
    alone = dataclasses.replace(costs, vector_step={"sac/docking2d/explicit_asif": 0.1})
    both = dataclasses.replace(alone, vector_group_step={"sac/docking2d/explicit_asif": 0.03})
    # c(K) = p + f / K through c(1) = 0.1 and c(8) = 0.03: f = 0.08, p = 0.02.
    assert [both.vector_in_group(*key, k) for k in (1, 2, 8)] == pytest.approx([0.1, 0.06, 0.03])
    assert alone.vector_in_group(*key, 8) == 0.1  # no group figure: as alone
    assert both.vector_in_group("sac", "docking2d", "implicit_asif", "per_row", 8) is None
    assert GROUP_EVAL == 8


def test_a_grid_trains_its_groups_and_resumes_nothing(tmp_path: Path) -> None:
    grid = {**SAC_GRID, "blocks": SAC_GRID["blocks"][:1], "seeds": [1, 2]}
    plan = plan_grid(parse_grid(grid), tmp_path / "results")
    outcome = run_grid(plan, workers=1, poll=0.1)
    assert (outcome.done, outcome.failed) == (2, 0)
    base = runs_dir(plan.results_dir)
    groups = []
    for agent in plan.agents:
        provenance = json.loads((base / agent.folder / "provenance.json").read_text())
        groups.append(provenance["group"])
    assert {g["size"] for g in groups} == {2} and {g["index"] for g in groups} == {0, 1}
    assert all(g["stacked"] for g in groups)
    again = run_grid(plan_grid(parse_grid(grid), tmp_path / "results"), poll=0.1)
    assert (again.done, again.skipped) == (0, 2)
    dry = rta_cli("run", str(_write(tmp_path, grid)), "--dry-run", "--no-calibrate", cwd=tmp_path)
    assert dry.returncode == 0, dry.stderr
    assert "seeds per process: up to 2: 2 SAC trainings in 1 groups, 1 tasks in all" in dry.stdout


def _write(tmp_path: Path, grid: dict[str, Any]) -> Path:
    path = tmp_path / "grid.yaml"
    path.write_text(yaml.safe_dump({**grid, "results_dir": str(tmp_path / "results")}))
    return path


def test_a_member_locked_elsewhere_is_busy_and_the_rest_trains(tmp_path: Path) -> None:
    from rta_ablation.experiment.groups import BUSY, DONE, execute_task
    from rta_ablation.experiment.store import TrainingLock

    grid = {**SAC_GRID, "blocks": SAC_GRID["blocks"][1:2], "seeds": [1, 2]}
    plan = plan_grid(parse_grid(grid), tmp_path / "results")
    first, second = plan.trainings
    held = TrainingLock(plan.results_dir, second.training_id)
    assert held.acquire()  # another runner (this live process) holds it
    try:
        assert execute_task((first, second), plan.results_dir) == [DONE, BUSY]
    finally:
        held.release()
    provenance = json.loads(
        (runs_dir(plan.results_dir) / first.agents[0].folder / "provenance.json").read_text()
    )
    assert provenance["group"] == {}  # it trained alone
    assert not (runs_dir(plan.results_dir) / second.agents[0].folder).exists()


def test_a_group_trains_on_ray_as_it_does_locally(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    import os
    import subprocess
    import sys

    def rta_command(*args: str) -> list[str]:
        return [sys.executable, "-m", "rta_ablation.cli", *args]

    grid = {**SAC_GRID, "blocks": SAC_GRID["blocks"][:1], "seeds": [1, 2]}
    path = _write(tmp_path, grid)
    local = run_grid(plan_grid(parse_grid(grid), tmp_path / "local"), workers=1, poll=0.1)
    assert (local.done, local.failed) == (2, 0)
    done = subprocess.run(
        [*rta_command("run", str(path), "--backend", "ray"), "--results", str(tmp_path / "ray")],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=900,
        env={**os.environ, "RAY_USAGE_STATS_ENABLED": "0"},
    )
    assert done.returncode == 0, done.stderr[-3000:]
    plan = plan_grid(parse_grid(grid), tmp_path / "ray")
    assert len(plan.agents) == 4  # two seeds, evaluated with two filters each
    for agent in plan.agents:
        ray_run = runs_dir(tmp_path / "ray") / agent.folder
        local_run = runs_dir(tmp_path / "local") / agent.folder
        group = json.loads((ray_run / "provenance.json").read_text())["group"]
        assert group["size"] == 2 and group["stacked"]
        for table in ("train_eval.csv", "final_eval.csv"):
            assert (ray_run / table).read_bytes() == (local_run / table).read_bytes()
