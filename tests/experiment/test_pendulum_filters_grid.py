"""A pendulum grid with all four filters, end to end through the CLI: run, then collect."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import yaml

from rta_ablation.rta import FILTER_NAMES

from .conftest import rta_cli

GRID = {
    "name": "pendulum_filters_tiny",
    "seeds": [7],
    "preset": "sb3",
    "overrides": {
        "total_timesteps": 64,
        "evaluation.every": 64,
        "evaluation.episodes": 1,
        "evaluation.final_episodes": 2,
        "evaluation.at_start": False,
        "ppo.n_steps": 32,
        "ppo.n_epochs": 1,
        "env_overrides": {"max_steps": 20},
    },
    "blocks": [
        {"env": "pendulum", "algo": "ppo", "rta": list(FILTER_NAMES), "config": "baseline"},
        {"env": "pendulum", "algo": "ppo", "rta": "implicit_asif", "config": "rta_punishment"},
    ],
}


def test_a_pendulum_grid_with_the_four_filters_runs_and_collects(tmp_path: Path) -> None:
    grid = tmp_path / "grid.yaml"
    grid.write_text(yaml.safe_dump(GRID), encoding="utf-8")
    results = tmp_path / "results"
    proc = rta_cli("run", str(grid), "--results", str(results), "--workers", "1", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    table_path = tmp_path / "rows.csv"
    proc = rta_cli("collect", str(results), "--out", str(table_path), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    table = pd.read_csv(table_path)
    final = table[table["phase"] == "final"]
    # One baseline training evaluated with each filter, plus one agent trained with the
    # implicit ASIF; every agent has its episodes with and without the RTA.
    assert sorted(set(final["rta"])) == sorted(FILTER_NAMES)
    with_rta = final[final["eval_rta"].astype(bool)]
    assert with_rta.groupby("rta").size().to_dict() == {
        "explicit_asif": 2,
        "explicit_simplex": 2,
        "implicit_asif": 4,
        "implicit_simplex": 2,
    }
    assert (with_rta["violations"] == 0).all()
    assert len(final[~final["eval_rta"].astype(bool)]) == 10
