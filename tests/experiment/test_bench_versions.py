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


def _eval_csv(folder: Path, rows: list[dict[str, object]]) -> None:
    run = folder / "runs" / "run-1"
    run.mkdir(parents=True)
    fields = list(rows[0])
    lines = [",".join(fields)] + [",".join(str(r[f]) for f in fields) for r in rows]
    (run / "train_eval.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")


def test_rows_compare_by_name_as_identical_within_the_bound_or_different(
    bench: ModuleType, tmp_path: Path
) -> None:
    def row(t: int, episode: int, ret: float, length: int = 100, **extra: object) -> dict:
        named = dict(zip(bench.ROW_KEY, ["docking2d", "sac", "none", "baseline", 1, "spinup",
                                         "train", t, False, episode, 7], strict=True))  # fmt: skip
        return {**named, "return": ret, "length": length, "success": False,
                "termination_reason": "timeout", **extra}  # fmt: skip

    old = [row(0, 0, -10.0), row(0, 1, -20.0), row(0, 2, -5.0), row(10, 0, -3.0),
           row(10, 1, -3.0), row(10, 2, -1.0)]  # fmt: skip
    new = [
        row(0, 0, -10.0),
        row(0, 1, -20.0 * (1 + 5e-7)),  # within the bound
        row(0, 2, -5.0, length=99),  # another outcome
        row(10, 0, -3.0 + 1e-5),  # beyond the bound
        row(10, 1, -3.0),
    ]
    for r in new:  # a column the old side lacks: identical rows stay identical
        r["extra_column"] = 1
    _eval_csv(tmp_path / "old", old)
    _eval_csv(tmp_path / "new", new)
    got = bench.compare_rows(bench.eval_rows(tmp_path / "old"), bench.eval_rows(tmp_path / "new"))
    assert (got.identical, got.within, got.differ, got.unmatched) == (2, 1, 2, 1)
    assert got.first == (1, 1, 1) and not got.same
    assert 4e-7 < got.worst <= 5e-7 + 1e-12
    assert "rows at t=0: 1 identical, 1 within bound, 1 differ" in got.describe()
    same = bench.compare_rows(bench.eval_rows(tmp_path / "old"), bench.eval_rows(tmp_path / "old"))
    assert same.same and same.first == (3, 0, 0)
