"""The wheel carries the package data (presets, the paper's table) that the code reads, and
works installed into a fresh venv outside the checkout."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest
import yaml

from rta_ablation.training.presets import PRESETS_ENV_VAR, shipped_presets_dir

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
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
    (built,) = out.glob("rta_ablation-*.whl")
    return built


@pytest.fixture(scope="module")
def wheel_names(wheel: Path) -> set[str]:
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


@pytest.fixture(scope="module")
def installed(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv holding only the wheel; the dependencies come from this venv's
    site-packages through a path file (so no download, and no second torch install). That
    folder's own path files (this checkout's editable install among them) are not read."""
    venv = tmp_path_factory.mktemp("venv") / "v"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    Path(site, "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    pip = [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "-q"]
    subprocess.run([*pip, str(wheel)], check=True, capture_output=True)
    return venv


def _outside(venv: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", PRESETS_ENV_VAR)}
    return subprocess.run(
        [str(venv / "bin" / args[0]), *args[1:]],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )


def test_the_installed_package_is_the_wheels(installed: Path, tmp_path: Path) -> None:
    code = "import rta_ablation; print(rta_ablation.__file__)"
    out = _outside(installed, tmp_path, "python", "-c", code)
    assert out.returncode == 0, out.stderr
    assert Path(out.stdout.strip()).is_relative_to(installed)


def test_train_with_a_preset_outside_the_checkout(installed: Path, tmp_path: Path) -> None:
    args = ("--env", "pendulum", "--algo", "ppo", "--config", "baseline", "--seed", "3")
    out = _outside(
        installed,
        tmp_path,
        "rta-ablate",
        "train",
        *args,
        *("--preset", "spinup", "--out", "runs", "--name", "r", "--total-steps", "256"),
        *("--eval-every", "256", "--eval-episodes", "1", "--final-episodes", "1"),
        *("--set", "ppo.n_steps=128", "--set", "ppo.n_epochs=1"),
    )
    assert out.returncode == 0, out.stderr
    config = yaml.safe_load((tmp_path / "runs" / "r" / "config.yaml").read_text())
    assert config["preset"] == "spinup" and config["total_timesteps"] == 256
    assert (tmp_path / "runs" / "r" / "final_eval.csv").is_file()


def test_a_copy_of_the_smoke_grid_runs_and_reports(installed: Path, tmp_path: Path) -> None:
    # The smoke grid's own file, cut to one seed and two of its blocks to keep the test short.
    grid = yaml.safe_load((ROOT / "configs" / "smoke.yaml").read_text())
    grid["seeds"] = grid["seeds"][:1]
    pendulum_ppo, docking2d_ppo = grid["blocks"][0], grid["blocks"][2]
    pendulum_ppo["config"] = pendulum_ppo["config"][:2]
    docking2d_ppo["rta"], docking2d_ppo["config"] = "explicit_simplex", "baseline"
    grid["blocks"] = [pendulum_ppo, docking2d_ppo]
    (tmp_path / "smoke.yaml").write_text(yaml.safe_dump(grid, sort_keys=False))
    run = _outside(installed, tmp_path, "rta-ablate", "run", "smoke.yaml", "--workers", "2")
    assert run.returncode == 0, run.stderr
    results = tmp_path / "results" / "smoke"
    assert len(list((results / "runs").iterdir())) == 3
    report = _outside(
        installed,
        tmp_path,
        "rta-ablate",
        *("report", str(results), "--out", "report", "--compare-paper"),
    )
    assert report.returncode == 0, report.stderr
    index = (tmp_path / "report" / "index.md").read_text()
    assert "Not comparable with the paper: below its budget." in index
    assert "PPO 2D Spacecraft Docking 1,024 steps (paper 1,056,400)" in index
