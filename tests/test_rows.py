"""The episode-row schema sits below the layers that write and read it, and loads nothing heavy."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import rta_ablation.experiment
import rta_ablation.rows

PACKAGE = Path(rta_ablation.rows.__file__).resolve().parent
HEAVY = ("torch", "stable_baselines3", "pandas")


def _imported_modules(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
    return names


def test_training_imports_nothing_from_the_layers_above_it() -> None:
    upward = {
        f"{path.relative_to(PACKAGE)}: {name}"
        for path in sorted((PACKAGE / "training").glob("*.py"))
        for name in _imported_modules(path)
        if name.startswith(("rta_ablation.experiment", "rta_ablation.report"))
    }
    assert not upward


def test_the_schema_loads_no_heavy_library() -> None:
    code = f"import sys, rta_ablation.rows; print(sorted(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_experiment_still_exports_the_schema() -> None:
    assert rta_ablation.experiment.EpisodeRow is rta_ablation.rows.EpisodeRow
    assert rta_ablation.experiment.EPISODE_COLUMNS is rta_ablation.rows.EPISODE_COLUMNS
