"""The wheel carries the package data (presets, the paper's table) that the code reads."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from rta_ablation.training.presets import shipped_presets_dir

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def wheel_names(tmp_path_factory: pytest.TempPathFactory) -> set[str]:
    # Build from a copy, so the checkout gets no build/ or egg-info folders.
    src = tmp_path_factory.mktemp("src")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    shutil.copytree(
        ROOT / "src", src / "src", ignore=shutil.ignore_patterns("*.egg-info", "__pycache__")
    )
    out = tmp_path_factory.mktemp("wheel")
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q"]
    subprocess.run([*cmd, "-w", str(out), str(src)], check=True, capture_output=True)
    (wheel,) = out.glob("rta_ablation-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        return set(archive.namelist())


def test_the_wheel_ships_every_preset_and_the_paper_table(wheel_names: set[str]) -> None:
    presets = sorted(p.name for p in shipped_presets_dir().glob("*.yaml"))
    # {ppo, sac} × {pendulum, docking2d, docking3d} × {sb3, spinup}, and {ppo, sac}_any_sb3.
    assert len(presets) == 14
    for name in presets:
        assert f"rta_ablation/data/presets/{name}" in wheel_names
    assert "rta_ablation/data/paper_results.csv" in wheel_names
    assert "rta_ablation/py.typed" in wheel_names


def test_presets_are_found_in_the_package_not_the_checkout() -> None:
    import rta_ablation

    package = Path(rta_ablation.__file__).resolve().parent
    assert shipped_presets_dir().resolve() == package / "data" / "presets"
