"""Rows under noise in the report: loading beside old tables, the curves, the figure, the
report's noise section, and `collect` on a folder of runs with and without noise."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import matplotlib.image
import pandas as pd
import pytest

from rta_ablation.experiment.store import collect
from rta_ablation.report import build_report, load_rows, noise_curves, noise_points
from rta_ablation.rows import EpisodeRow, NoiseLevel, rows_to_csv
from tests.report.conftest import GOLDEN

SEEDS = (1, 2, 3)
# Per seed, the successes of its two episodes under noise (seed means 1, 0.5, 0).
NOISY_SUCCESS = {1: (1, 1), 2: (1, 0), 3: (0, 0)}
SETTINGS = (
    NoiseLevel("obs=0.1", obs_std=0.1),
    NoiseLevel("obs=0.2", obs_std=0.2),
    NoiseLevel("heavy", factors={"mass": 1.5}),
    NoiseLevel("both", obs_std=0.1, factors={"mass": 1.5}),
)


def _row(seed: int, episode: int, eval_rta: bool, success: int, noise: NoiseLevel | None):
    return EpisodeRow(
        env="pendulum",
        algo="ppo",
        rta="implicit_simplex",
        config="baseline",
        seed=seed,
        preset="spinup",
        phase="final",
        timestep=1000,
        eval_rta=eval_rta,
        episode=episode,
        eval_seed=1_000_000 + episode,
        return_=100.0 * success,
        length=200,
        success=bool(success),
        interventions=4 if eval_rta else 0,
        violations=1 - success,
        correction=0.0,
        infeasible=0,
        termination_reason="timeout" if success else "unsafe",
        worst_constraint=0.1,
        components={"task": 100.0 * success},
        noise=noise,
    )


def _rows(seed: int, noise: NoiseLevel | None) -> list[EpisodeRow]:
    success = (1, 1) if noise is None else NOISY_SUCCESS[seed]
    return [_row(seed, e, mode, success[e], noise) for mode in (True, False) for e in (0, 1)]


@pytest.fixture
def results(tmp_path: Path) -> Path:
    """A results folder: one run folder per seed, each with its nominal final rows; seeds 1
    and 2 also with their rows under noise (seed 3's were never evaluated under noise)."""
    for seed in SEEDS:
        run = tmp_path / "runs" / f"run{seed}"
        run.mkdir(parents=True)
        (run / "provenance.json").write_text(json.dumps({}))
        (run / "final_eval.csv").write_text(rows_to_csv(_rows(seed, None), ["task"]))
        if seed != 3:
            noisy = [r for s in SETTINGS for r in _rows(seed, s)]
            (run / "noise_eval.csv").write_text(rows_to_csv(noisy, ["task"]))
    return tmp_path


def test_tables_without_noise_load_as_before() -> None:
    rows = load_rows(GOLDEN / "tiny_rows.csv")
    assert not any(c.startswith(("noise", "factor_")) or c.endswith("_std") for c in rows)
    assert noise_curves(rows).empty


def test_rows_with_and_without_noise_load_together(results: Path) -> None:
    rows = load_rows(results)
    assert len(rows) == 3 * 4 + 2 * 4 * 4
    nominal = rows[rows["noise"] == "none"]
    assert len(nominal) == 12
    assert (nominal[["obs_std", "action_std", "noise_seed"]] == 0).all().all()
    assert (nominal["factor_mass"] == 1.0).all()
    assert set(rows["noise"]) == {"none", *(s.label for s in SETTINGS)}


def test_collect_fills_the_nominal_values_in_a_mixed_folder(results: Path) -> None:
    table = collect(results)
    assert len(table) == 3 * 4 + 2 * 4 * 4
    nominal = table[table["noise"] == "none"]
    assert set(nominal["run"]) == {"run1", "run2", "run3"}
    assert nominal["factor_mass"].eq(1.0).all() and nominal["obs_std"].eq(0.0).all()
    assert table["noise_seed"].dtype == "int64"


def test_noise_curves_put_each_setting_on_its_axis(results: Path) -> None:
    curves = noise_curves(load_rows(results), reps=200)
    success = curves[(curves["metric"] == "success") & curves["eval_rta"]]
    got = {(r.axis, r.level): (r.n_seeds, r.mean) for r in success.itertuples()}
    # Nominal: every seed's episodes succeed; under noise seed 1 and 2 (means 1 and 0.5).
    assert got == {
        ("obs_std", 0.0): (3, 1.0),
        ("obs_std", 0.1): (2, 0.75),
        ("obs_std", 0.2): (2, 0.75),
        ("factor_mass", 1.0): (3, 1.0),
        ("factor_mass", 1.5): (2, 0.75),
    }
    point = success[(success["axis"] == "obs_std") & (success["level"] == 0.1)].iloc[0]
    assert 0.5 <= point["lower"] <= 0.75 <= point["upper"] <= 1.0
    assert point["noise"] == "obs=0.1"
    # The setting that changes two quantities lies on no axis.
    assert "both" not in set(noise_points(load_rows(results))["noise"])


def test_the_noise_figure_has_a_column_per_axis_and_a_row_per_metric(
    results: Path, tmp_path: Path
) -> None:
    from rta_ablation.report.figures import plot_noise_curves, save_figure

    curves = noise_curves(load_rows(results), reps=50)
    fig = plot_noise_curves(curves, "pendulum", "ppo", "baseline")
    assert len(fig.axes) == 2 * 4
    titles = [ax.get_title() for ax in fig.axes[:2]]
    assert titles == ["observation noise std (observation units)", "mass of the plant (× nominal)"]
    png, _ = save_figure(fig, tmp_path / "noise")
    assert matplotlib.image.imread(png).shape[0] > 100


def test_the_report_adds_its_noise_section_and_keeps_the_rest(
    results: Path, tmp_path: Path
) -> None:
    index = build_report(results, tmp_path / "with", reps=50, figures=True)
    text = index.read_text()
    assert "## Evaluation under noise" in text
    assert "figures/noise_ppo_pendulum_baseline.png" in text
    assert (index.parent / "figures" / "noise_ppo_pendulum_baseline.png").is_file()
    curves = pd.read_csv(index.parent / "noise_curves.csv")
    assert set(curves["axis"]) == {"obs_std", "factor_mass"}
    for run in (results / "runs").iterdir():
        (run / "noise_eval.csv").unlink(missing_ok=True)
    plain = build_report(results, tmp_path / "without", reps=50, figures=False)
    assert "Evaluation under noise" not in plain.read_text()
    for name in ("summary.csv", "dependence.csv", "iqm.csv"):
        assert (index.parent / name).read_text() == (plain.parent / name).read_text()


def test_periodic_rows_under_noise_get_training_curves_beside_the_nominal_ones(
    tmp_path: Path,
) -> None:
    results = tmp_path / "results"
    setting = NoiseLevel("obs=0.1", obs_std=0.1)
    for seed in (1, 2):
        run = results / "runs" / f"run{seed}"
        run.mkdir(parents=True)
        (run / "provenance.json").write_text(json.dumps({}))
        train = [
            dataclasses.replace(r, phase="train", timestep=t)
            for t in (0, 500)
            for r in _rows(seed, None)
        ]
        noisy_train = [
            dataclasses.replace(r, phase="train", timestep=t)
            for t in (0, 500)
            for r in _rows(seed, setting)
        ]
        (run / "train_eval.csv").write_text(rows_to_csv(train, ["task"]))
        (run / "final_eval.csv").write_text(rows_to_csv(_rows(seed, None), ["task"]))
        (run / "noise_eval.csv").write_text(
            rows_to_csv([*noisy_train, *_rows(seed, setting)], ["task"])
        )
    index = build_report(results, tmp_path / "report", reps=50, figures=True)
    curves = pd.read_csv(index.parent / "noise_training_curves.csv")
    success = curves[(curves["metric"] == "success") & (curves["eval_rta"])]
    by_noise = success.groupby("noise")["mean"].agg(set).to_dict()
    # Nominal: every episode succeeds; under noise seed 1 succeeds twice, seed 2 once.
    assert by_noise == {"none": {1.0}, "obs=0.1": {0.75}}
    assert set(success["timestep"]) == {0, 500} and set(success["n_seeds"]) == {2}
    stem = "noise_training_ppo_pendulum_implicit_simplex_baseline"
    assert f"figures/{stem}.png" in index.read_text()
    assert matplotlib.image.imread(index.parent / "figures" / f"{stem}.png").shape[0] > 100
    # The noise curves of the final rows are unchanged by the periodic ones.
    assert set(pd.read_csv(index.parent / "noise_curves.csv")["axis"]) == {"obs_std"}
