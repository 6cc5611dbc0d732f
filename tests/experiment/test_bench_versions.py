"""benchmarks/bench_versions.py: how it groups a grid's trainings and schedules them."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "bench_versions", ROOT / "benchmarks" / "bench_versions.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["bench_versions"] = module
    spec.loader.exec_module(module)
    return module


def test_the_paper_grid_falls_into_24_kinds_that_cover_every_training(bench: ModuleType) -> None:
    counts, steps, order = bench.grid_kinds(ROOT / "configs" / "grid.yaml", None)
    assert sum(counts.values()) == len(order) == 640
    assert len(counts) == 24
    assert sum(counts[k] * steps[k] for k in counts) == 592_432_000
    shared = [k for k in counts if not k.trained_with]
    # baseline and baseline_punishment: once per env, algorithm and seed, with all filters
    docking = [k for k in shared if k.env != "pendulum"]
    assert {counts[k] for k in docking} == {20} and len(docking) == 4
    assert all(k.eval_rtas == tuple(sorted(k.eval_rtas)) and len(k.eval_rtas) == 4 for k in docking)
    # three configurations train with each filter
    assert {counts[k] for k in counts if k.trained_with and k.env != "pendulum"} == {30}
    ppo = {k.preset for k in counts if k.algo == "ppo" and k.env != "pendulum"}
    assert ppo == {"sb3"} and {k.preset for k in counts if k.algo == "sac"} == {"spinup"}


def test_a_kind_runs_as_one_training_of_its_representative(bench: ModuleType) -> None:
    counts, _, _ = bench.grid_kinds(ROOT / "configs" / "grid.yaml", ["sb3"])
    assert {k.preset for k in counts} == {"sb3"}
    grid = {"seeds": [7, 8], "task_variant": "act3", "rta_profile": "paper", "preset": "spinup"}
    kind = next(k for k in counts if k.algo == "ppo" and k.trained_with == "implicit_asif")
    tiny = bench.tiny_grid(kind, grid, 10564)
    assert tiny["seeds"] == [7] and tiny["preset"] == "sb3" and tiny["task_variant"] == "act3"
    assert tiny["overrides"] == {"total_timesteps": 10564, "evaluation.final_episodes": 1}
    assert tiny["blocks"] == [
        {"env": kind.env, "algo": "ppo", "rta": ["implicit_asif"], "config": "rta_punishment"}
    ]
    shared = next(k for k in counts if k.algo == "sac" and not k.trained_with)
    assert bench.tiny_grid(shared, grid, 3000)["blocks"][0]["config"] == "baseline"
    # One side's own settings, and the grid's overrides never carried over.
    grid["overrides"] = {"evaluation.forward": "batched"}
    extra = bench.parse_overrides(["evaluation.forward=batched", "sac.batch_size=64"], None)
    assert extra == {"evaluation.forward": "batched", "sac.batch_size": 64}
    assert bench.tiny_grid(kind, grid, 10564, extra=extra)["overrides"] == {
        "total_timesteps": 10564,
        "evaluation.final_episodes": 1,
        **extra,
    }
    assert "evaluation.forward" not in bench.tiny_grid(kind, grid, 10564)["overrides"]


@pytest.mark.parametrize(
    ("durations", "workers", "expected"),
    [([3.0, 1.0, 1.0, 1.0], 2, 3.0), ([1.0] * 10, 3, 4.0), ([5.0, 1.0], 4, 5.0), ([], 2, 0.0)],
)
def test_makespan_starts_each_training_on_the_first_free_core(
    bench: ModuleType, durations: list[float], workers: int, expected: float
) -> None:
    assert bench.makespan(durations, workers) == expected


def _provenance(folder: Path, name: str, **fields: object) -> None:
    run = folder / "runs" / name
    run.mkdir(parents=True)
    (run / "provenance.json").write_text(json.dumps(fields), encoding="utf-8")


def test_a_groups_wall_time_counts_once_and_its_members_evaluations_add_up(
    bench: ModuleType, tmp_path: Path
) -> None:
    group = {"started": "g"}
    # two members of one group (the second ran to the group's end), and one training alone
    # shared by two runs (one provenance copied into both)
    _provenance(tmp_path, "a", started="a", timesteps=100, wall_time_s=30.0, eval_time_s=4.0,
                group=group)  # fmt: skip
    _provenance(tmp_path, "b", started="b", timesteps=100, wall_time_s=40.0, eval_time_s=4.0,
                group=group)  # fmt: skip
    for name in ("c1", "c2"):
        _provenance(tmp_path, name, started="c", timesteps=200, wall_time_s=60.0, eval_time_s=12.0)
    found = bench.measured(tmp_path)
    assert found.per_step == pytest.approx((40.0 + 60.0) / 400)
    assert found.eval_per_step == pytest.approx((4.0 + 4.0 + 12.0) / 400)


def test_recorded_setup_comes_off_the_wall_time(bench: ModuleType, tmp_path: Path) -> None:
    # A group of two whose members built their models one after the other (1.5 s and 1 s),
    # and a training alone of a checkout that records no setup.
    group = {"started": "g"}
    _provenance(tmp_path / "new", "a", started="a", timesteps=100, wall_time_s=30.0,
                eval_time_s=4.0, setup_time_s=1.5, group=group)  # fmt: skip
    _provenance(tmp_path / "new", "b", started="b", timesteps=100, wall_time_s=40.0,
                eval_time_s=4.0, setup_time_s=1.0, group=group)  # fmt: skip
    _provenance(tmp_path / "old", "c", started="c", timesteps=200, wall_time_s=60.0,
                eval_time_s=12.0)  # fmt: skip
    assert bench.measured(tmp_path / "new").per_step == pytest.approx((40.0 - 2.5) / 200)
    assert bench.measured(tmp_path / "old").per_step == pytest.approx(60.0 / 200)


def test_no_finished_training_is_an_error(bench: ModuleType, tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="no finished training"):
        bench.measured(tmp_path)
