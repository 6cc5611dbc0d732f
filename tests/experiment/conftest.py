"""A tiny grid for the runner tests: seconds per training, shared and unshared trainings."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

TINY_GRID = {
    "name": "tiny",
    "seeds": [1, 2],
    "preset": "sb3",
    "overrides": {
        "total_timesteps": 64,
        "evaluation.every": 64,
        "evaluation.episodes": 1,
        "evaluation.final_episodes": 1,
        "evaluation.at_start": False,
        "ppo.n_steps": 32,
        "ppo.n_epochs": 1,
        "env_overrides": {"max_steps": 10},
    },
    "blocks": [
        {"env": "pendulum", "algo": "ppo", "rta": "implicit_simplex", "config": ["rta_punishment"]},
        {
            "env": "docking2d",
            "algo": "ppo",
            "rta": ["explicit_simplex", "implicit_asif"],
            "config": ["baseline"],
        },
    ],
}
"""6 agents in 4 trainings: 2 pendulum runs, and 2 docking baselines each evaluated with
two filters."""


@pytest.fixture
def tiny_grid(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(TINY_GRID), encoding="utf-8")
    return path


def rta_cli(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    """`rta-ablate ARGS` in a fresh interpreter run in `cwd`."""
    return subprocess.run(
        [sys.executable, "-m", "rta_ablation.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
