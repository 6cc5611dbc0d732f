"""A grid swept over punishment levels: each run's level reaches its config and the rows."""

from __future__ import annotations

from pathlib import Path

import yaml

from rta_ablation.experiment.grid import load_grid, plan_grid
from rta_ablation.experiment.runner import run_grid
from rta_ablation.experiment.store import collect, finished_runs
from rta_ablation.report import load_rows

from .conftest import TINY_GRID


def test_levels_reach_the_configs_and_the_collected_rows(tmp_path: Path) -> None:
    grid = {
        **TINY_GRID,
        "seeds": [1],
        "blocks": [
            {
                "env": "pendulum",
                "algo": "ppo",
                "rta": "implicit_simplex",
                "config": "rta_punishment",
                "punishment_scale": [1, 2.5],
            }
        ],
    }
    path = tmp_path / "levels.yaml"
    path.write_text(yaml.safe_dump(grid), encoding="utf-8")
    plan = plan_grid(load_grid(path), tmp_path / "results")
    outcome = run_grid(plan, workers=1, poll=0.1)
    assert (outcome.done, outcome.failed) == (2, 0)
    stored = {
        run.name: yaml.safe_load((run / "config.yaml").read_text())
        for run in finished_runs(plan.results_dir)
    }
    # Both levels are recorded (level 1 as every default is; it stays out of the run id).
    assert sorted(c["punishment_scale"] for c in stored.values()) == [1.0, 2.5]
    table = collect(plan.results_dir)
    for run, values in table.groupby("run")["punishment_scale"].unique().items():
        assert list(values) == [stored[run].get("punishment_scale", 1.0)]
    assert set(load_rows(plan.results_dir)["punishment_scale"]) == {1.0, 2.5}
