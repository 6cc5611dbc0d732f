"""The trainings of a page slice, and merging collected tables."""

from __future__ import annotations

import importlib.util
import io
from pathlib import Path

import pandas as pd

from rta_ablation.report.trainings import training_rows, trainings_table

ROOT = Path(__file__).resolve().parents[2]


def _run(rta: str, config: str, seed: int, started: str, wall: float) -> dict[str, object]:
    return {
        "run": f"{rta}-{config}-{seed}",
        "variant": "act3",
        "env": "docking3d",
        "algo": "ppo",
        "rta": rta,
        "config": config,
        "seed": seed,
        "preset": "sb3",
        "timesteps": 1_056_400,
        "wall_time_s": wall,
        "train_time_s": wall - 60.0,
        "eval_time_s": 60.0,
        "steps_per_s": 1_056_400 / (wall - 60.0),
        "torch_threads": 1,
        "host": "vm",
        "started": started,
        "finished": "",
        "resumed_at": "" if seed == 1 else "400000",
    }


def test_a_shared_training_is_one_row_listing_its_filters() -> None:
    runs = pd.DataFrame(
        [
            _run("implicit_simplex", "baseline", 1, "t0", 1200.0),
            _run("explicit_simplex", "baseline", 1, "t0", 1200.0),
            _run("explicit_simplex", "rta_punishment", 1, "t1", 1300.0),
            _run("explicit_simplex", "baseline", 2, "t2", 900.0),
        ]
    )
    rows = training_rows(runs, "act3", "docking3d", "ppo")
    assert list(zip(rows["config"], rows["seed"], rows["filters"], strict=True)) == [
        ("baseline", 1, "Explicit Simplex, Implicit Simplex"),
        ("baseline", 2, "Explicit Simplex"),
        ("rta_punishment", 1, "Explicit Simplex"),
    ]
    lines = trainings_table(runs, "act3", "docking3d", "ppo")
    assert (
        "| baseline | Explicit Simplex, Implicit Simplex | 1 | sb3 | 1,056,400 | 20.0 |"
        in (lines[2])
    )
    assert lines[3].endswith("| 400000 |")
    # Read back from CSV a single resume is a number, and none is NaN.
    buffer = io.StringIO()
    runs.to_csv(buffer, index=False)
    buffer.seek(0)
    again = trainings_table(pd.read_csv(buffer), "act3", "docking3d", "ppo")
    assert again[3].endswith("| 400000 |") and again[2].endswith("| – |")
    assert trainings_table(runs, "literal", "docking3d", "ppo") == []


def test_merging_tables_takes_a_run_from_the_last_table_that_has_it(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("merge_tables", ROOT / "scripts/merge_tables.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    old = pd.DataFrame({"run": ["a", "a", "b"], "variant": ["x", "x", "x"], "return": [1, 2, 3]})
    new = pd.DataFrame(
        {
            "run": ["b", "c"],
            "variant": ["x", "x"],
            "return": [30, 4],
            "actions": ["sampled", "sampled"],
        }
    )
    merged = module.merge([old, new])
    assert list(merged["run"]) == ["a", "a", "b", "c"]
    assert list(merged["return"]) == [1, 2, 30, 4]
    assert list(merged["actions"]) == ["deterministic", "deterministic", "sampled", "sampled"]
    out = tmp_path / "m.csv.gz"
    assert module.main([str(tmp_path / "none.csv"), "--out", str(out)]) == 2
