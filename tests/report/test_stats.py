"""Statistics on hand-computable and known-distribution inputs."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import rliable.metrics
import scipy.stats

from rta_ablation.report import (
    DependenceRule,
    SeedPlan,
    dependence_test,
    iqm,
    iqm_statistic,
    iqm_table,
    mean_statistic,
    nested_bootstrap_ci,
    poi_table,
    pooled_mean_std,
    probability_of_improvement,
    probability_of_improvement_ci,
    rng_for,
    stratified_bootstrap_ci,
    summarize_final,
    training_curves,
)
from rta_ablation.report.synthetic import SyntheticGrid, synthetic_rows

REPS = 400


def _episodes(config: str, seed: int, eval_rta: bool, success: list[int], ret: list[float]):
    """Final rows of one seed and mode with the given per-episode success and return."""
    return [
        {
            "env": "docking2d",
            "algo": "ppo",
            "rta": "explicit_simplex",
            "config": config,
            "seed": seed,
            "preset": "sb3",
            "phase": "final",
            "timestep": 100,
            "eval_rta": eval_rta,
            "episode": i,
            "return": r,
            "length": 10,
            "success": s,
            "interventions": 0,
            "violations": 0,
            "correction": 0.0,
        }
        for i, (s, r) in enumerate(zip(success, ret, strict=True))
    ]


def test_pooled_std_is_the_population_std():
    # values 1, 3, 2, 6: mean 3, squared deviations 4 + 0 + 1 + 9 = 14, 14 / 4 = 3.5
    result = pooled_mean_std([1.0, 3.0, 2.0, 6.0])
    assert result.mean == 3.0
    assert result.std == pytest.approx(math.sqrt(3.5))
    assert result.n == 4


def test_success_std_matches_the_papers_bernoulli_example():
    # the paper: success 0.438 over 1000 episodes has std 0.4961 = sqrt(0.438 · 0.562)
    values = np.r_[np.ones(438), np.zeros(562)]
    result = pooled_mean_std(values)
    assert result.mean == pytest.approx(0.438)
    assert round(result.std, 4) == 0.4961


def test_pooled_ignores_nan_and_handles_empty():
    assert pooled_mean_std([1.0, np.nan, 3.0]).mean == 2.0
    empty = pooled_mean_std([])
    assert empty.n == 0 and math.isnan(empty.mean) and math.isnan(empty.std)


def test_summary_pools_all_episodes_of_all_seeds(tiny_rows):
    summary = summarize_final(tiny_rows, SeedPlan.from_rows(tiny_rows))
    row = summary[(summary["config"] == "baseline") & summary["eval_rta"]].iloc[0]
    assert row["n_seeds"] == 2 and row["n_episodes"] == 4 and bool(row["complete"])
    assert row["return_mean"] == 3.0
    assert row["return_std"] == pytest.approx(math.sqrt(3.5))
    assert row["success_mean"] == 0.75
    assert row["success_std"] == pytest.approx(math.sqrt(0.75 * 0.25))
    # interventions 2, 4, 6, 8: mean 5, population variance 20 / 4 = 5
    assert row["interventions_std"] == pytest.approx(math.sqrt(5.0))


def test_summary_reports_partial_cells(tiny_rows):
    summary = summarize_final(tiny_rows, SeedPlan.from_rows(tiny_rows))
    row = summary[(summary["config"] == "rta_punishment") & ~summary["eval_rta"]].iloc[0]
    assert (row["n_seeds"], row["planned_seeds"], row["missing_seeds"]) == (1, 2, "2")
    assert not bool(row["complete"])
    assert row["return_mean"] == -4.0 and row["return_std"] == 6.0


def test_planned_seeds_override_marks_every_cell_partial(tiny_rows):
    summary = summarize_final(tiny_rows, SeedPlan.from_rows(tiny_rows, planned_seeds=10))
    assert set(summary["planned_seeds"]) == {10}
    assert not summary["complete"].any()


def test_iqm_is_the_25_percent_trimmed_mean():
    scores = np.arange(1.0, 9.0)  # trims 1, 2 and 7, 8: mean of 3, 4, 5, 6
    assert iqm(scores[:, None]) == 4.5
    assert iqm_statistic(scores[None, :, None])[0] == 4.5
    matrix = np.random.default_rng(0).normal(size=(10, 3))
    assert iqm(matrix) == pytest.approx(float(rliable.metrics.aggregate_iqm(matrix)))
    assert iqm_statistic(matrix[None])[0] == pytest.approx(iqm(matrix))


def test_bootstrap_is_reproducible_from_its_seed():
    scores = np.random.default_rng(1).normal(size=12)
    first = stratified_bootstrap_ci(scores, mean_statistic, rng=rng_for(0, "x"), reps=REPS)
    again = stratified_bootstrap_ci(scores, mean_statistic, rng=rng_for(0, "x"), reps=REPS)
    other = stratified_bootstrap_ci(scores, mean_statistic, rng=rng_for(1, "x"), reps=REPS)
    assert first == again
    assert first != other
    assert first.point == pytest.approx(scores.mean())


def test_bootstrap_ci_covers_the_true_mean_about_95_percent_of_the_time():
    rng = np.random.default_rng(2024)
    trials, covered = 300, 0
    for trial in range(trials):
        sample = rng.normal(5.0, 2.0, size=40)
        ci = stratified_bootstrap_ci(sample, mean_statistic, rng=rng_for(7, trial), reps=REPS)
        covered += ci.contains(5.0)
    # percentile bootstrap of a mean of 40 normals: close to nominal, a little below
    assert 0.88 <= covered / trials <= 0.99


def test_iqm_ci_over_ten_seeds_covers_the_centre_of_a_symmetric_distribution():
    # the IQM of a symmetric distribution is its centre; 10 runs as in the paper's grid
    rng = np.random.default_rng(1)
    trials, covered = 300, 0
    for trial in range(trials):
        sample = rng.normal(0.0, 1.0, size=10)
        ci = stratified_bootstrap_ci(sample, iqm_statistic, rng=rng_for(0, trial), reps=REPS)
        covered += ci.contains(0.0)
    assert 0.85 <= covered / trials <= 0.99


def test_stratified_bootstrap_resamples_runs_within_each_task():
    # task 0 is constant, task 1 varies: resampling within tasks keeps task 0's column intact
    scores = np.column_stack([np.full(6, 2.0), np.arange(6.0)])
    seen = []

    def record(samples):
        seen.append(samples)
        return mean_statistic(samples)

    stratified_bootstrap_ci(scores, record, rng=rng_for(0, "strata"), reps=50)
    boot = seen[-1]
    assert boot.shape == (50, 6, 2)
    assert np.all(boot[:, :, 0] == 2.0)
    assert set(np.unique(boot[:, :, 1])) <= set(range(6))


def test_bootstrap_needs_two_runs():
    ci = stratified_bootstrap_ci([3.0], mean_statistic, rng=rng_for(0), reps=REPS)
    assert ci.point == 3.0 and math.isnan(ci.lower) and math.isnan(ci.upper)


def test_probability_of_improvement_counts_ties_as_half():
    # X = (2, 3), Y = (1, 2): X wins 2>1, 3>1, 3>2 and ties 2=2 → (3 + 0.5) / 4
    assert probability_of_improvement(np.array([2.0, 3.0]), np.array([1.0, 2.0])) == 0.875
    x, y = np.random.default_rng(3).normal(size=(2, 9, 1))
    assert probability_of_improvement(x, y) == pytest.approx(
        float(rliable.metrics.probability_of_improvement(x, y))
    )


def test_probability_of_improvement_interval():
    x = np.array([5.0, 6.0, 7.0, 8.0])
    y = np.array([1.0, 2.0, 3.0, 4.0])
    separated = probability_of_improvement_ci(x, y, rng=rng_for(0, "poi"), reps=REPS)
    assert (separated.point, separated.lower, separated.upper) == (1.0, 1.0, 1.0)
    same = probability_of_improvement_ci(x, x, rng=rng_for(0, "poi"), reps=REPS)
    assert same.point == 0.5 and same.lower < 0.5 < same.upper


def test_per_cell_iqm_and_poi_tables(tiny_rows):
    table = iqm_table(tiny_rows, reps=REPS)
    cell = table[
        (table["config"] == "baseline") & table["eval_rta"] & (table["metric"] == "return")
    ].iloc[0]
    # per-seed mean returns with RTA: seed 1 (1 + 3) / 2 = 2, seed 2 (2 + 6) / 2 = 4
    assert cell["mean"] == 3.0 and cell["iqm"] == 3.0 and cell["n_seeds"] == 2
    poi = poi_table(tiny_rows, metrics=("return",), reps=REPS)
    pair = poi[
        (poi["config_x"] == "baseline")
        & (poi["config_y"] == "rta_no_punishment")
        & ~poi["eval_rta"]
    ].iloc[0]
    # without RTA: baseline seeds 0, 0 against rta_no_punishment −20, −20: always better
    assert pair["poi"] == 1.0


def test_dependence_flags_a_constructed_dependent_agent(tiny_rows):
    results = {r.config: r for r in dependence_test(tiny_rows, reps=REPS)}
    dependent = results["rta_no_punishment"]
    # every seed: success 1 with the RTA, 0 without; return 2 against −20
    assert dependent.dependent and dependent.verdict == "dependent"
    assert (dependent.success_drop.lower, dependent.success_drop.upper) == (1.0, 1.0)
    assert dependent.return_drop.point == 22.0


def test_dependence_control_and_too_few_seeds(tiny_rows):
    results = {r.config: r for r in dependence_test(tiny_rows, reps=REPS)}
    control = results["baseline"]
    assert control.verdict == "control" and not control.dependent
    # success drops per seed: 0.5 − 0.5 = 0 and 1 − 0.5 = 0.5; the mean is 0.25 and two
    # values give bootstrap means 0, 0.25, 0.5 with probabilities 1/4, 1/2, 1/4
    assert control.success_drop.point == 0.25
    assert (control.success_drop.lower, control.success_drop.upper) == (0.0, 0.5)
    assert (control.return_drop.lower, control.return_drop.upper) == (2.0, 4.0)
    partial = results["rta_punishment"]
    assert partial.n_seeds == 1 and partial.verdict == "too few seeds"


@pytest.mark.parametrize(("drop", "expected"), [(0.04, "not dependent"), (0.06, "dependent")])
def test_dependence_margin_on_success(drop, expected):
    # 50 episodes per seed; with the RTA 50% succeed, without it 50% − drop; returns follow
    rows = []
    n_fail = round(drop * 50)
    for seed in range(5):
        on = [1] * 25 + [0] * 25
        off = [1] * (25 - n_fail) + [0] * (25 + n_fail)
        rows += _episodes("rta_punishment", seed, True, on, [float(s) for s in on])
        rows += _episodes("rta_punishment", seed, False, off, [float(s) for s in off])
    (result,) = dependence_test(pd.DataFrame(rows), DependenceRule(success_margin=0.05), reps=REPS)
    assert result.success_drop.point == pytest.approx(drop)
    assert result.verdict == expected


def test_dependence_needs_the_return_to_drop_too():
    # success falls without the RTA but return rises: not the paper's dependence
    rows = []
    for seed in range(4):
        rows += _episodes("rta_no_punishment", seed, True, [1, 1], [-30.0, -30.0])
        rows += _episodes("rta_no_punishment", seed, False, [0, 0], [-20.0, -20.0])
    (result,) = dependence_test(pd.DataFrame(rows), reps=REPS)
    assert result.success_drop.lower == 1.0
    assert result.verdict == "not dependent"


def test_dependence_on_synthetic_distributions():
    grid = SyntheticGrid(
        configs=("rta_no_punishment", "rta_punishment"),
        seeds=tuple(range(10)),
        final_episodes=100,
        timesteps=(),
        dependent=("rta_no_punishment",),
    )
    rows = synthetic_rows(grid, seed=5)
    results = {r.config: r for r in dependence_test(rows, reps=REPS)}
    # p_off = 0.35 p_on with p_on ≈ 0.9: expected drop ≈ 0.58
    assert results["rta_no_punishment"].dependent
    assert results["rta_no_punishment"].success_drop.contains(0.65 * 0.9)
    assert results["rta_punishment"].verdict == "not dependent"
    assert results["rta_punishment"].success_drop.contains(0.0)


def test_training_curve_band_is_a_t_interval():
    rows = []
    for seed, value in zip((1, 2, 3), (1.0, 2.0, 3.0), strict=True):
        for r in _episodes("baseline", seed, False, [1, 1], [value, value]):
            rows.append({**r, "phase": "train", "timestep": 500})
    curves = training_curves(pd.DataFrame(rows), metrics=("return",))
    (row,) = curves.itertuples(index=False)
    half = scipy.stats.t.ppf(0.975, 2) * 1.0 / math.sqrt(3)  # s = 1 over seeds 1, 2, 3
    assert (row.mean, row.n_seeds) == (2.0, 3)
    assert row.lower == pytest.approx(2.0 - half) and row.upper == pytest.approx(2.0 + half)


def test_rng_streams_depend_on_seed_and_key_only():
    a = rng_for(0, "iqm", "return").random(3)
    assert np.array_equal(a, rng_for(0, "iqm", "return").random(3))
    assert not np.array_equal(a, rng_for(0, "iqm", "success").random(3))


def test_matches_rliable_library_bootstrap_when_it_runs():
    scores = np.random.default_rng(11).normal(size=(10, 2))
    np.random.seed(0)  # noqa: NPY002 - rliable resamples with numpy's global generator
    try:
        from rliable import library

        _, theirs = library.get_interval_estimates(
            {"x": scores}, lambda s: np.array([rliable.metrics.aggregate_iqm(s)]), reps=4000
        )
    except Exception as err:  # rliable.library needs an `arch` release compatible with it
        pytest.skip(f"rliable.library does not run here: {type(err).__name__}: {err}")
    ours = stratified_bootstrap_ci(scores, iqm_statistic, rng=rng_for(0, "cmp"), reps=4000)
    lower, upper = theirs["x"][:, 0]
    assert ours.lower == pytest.approx(lower, abs=0.1)
    assert ours.upper == pytest.approx(upper, abs=0.1)


def test_nested_bootstrap_point_and_degenerate_cases():
    rng = np.random.default_rng(0)
    none = nested_bootstrap_ci([], rng=rng)
    assert math.isnan(none.point) and math.isnan(none.lower)
    one = nested_bootstrap_ci([np.array([1.0, 3.0])], rng=rng)
    assert one.point == 2.0 and math.isnan(one.lower) and math.isnan(one.upper)
    # Constant groups: only the seeds vary, so the interval is that of the seed bootstrap
    # (over 2 seeds, the range of the two means).
    flat = nested_bootstrap_ci([np.full(5, 1.0), np.full(50, 4.0)], rng=rng, reps=400)
    assert (flat.point, flat.lower, flat.upper) == (2.5, 1.0, 4.0)


def test_nested_bootstrap_counts_the_spread_within_groups():
    # Two groups with equal means: a seed-level bootstrap of the means gives a point
    # interval; the two-stage one also resamples the episodes and is wide.
    rng = np.random.default_rng(1)
    groups = [np.array([-5.0, 5.0] * 5), np.array([-5.0, 5.0] * 5)]
    seed_only = stratified_bootstrap_ci(np.array([0.0, 0.0]), mean_statistic, rng=rng)
    nested = nested_bootstrap_ci(groups, rng=rng, reps=2000)
    assert seed_only.lower == seed_only.upper == 0.0
    assert nested.lower < -1.0 and nested.upper > 1.0 and nested.point == 0.0


def test_nested_bootstrap_covers_the_true_mean_about_95_percent_of_the_time():
    # Seed effects N(0, 1), episodes N(seed effect, 2), 8 seeds of 20 episodes.
    rng = np.random.default_rng(7)
    hits = 0
    trials = 200
    for _ in range(trials):
        effects = rng.normal(0.0, 1.0, size=8)
        groups = [rng.normal(e, 2.0, size=20) for e in effects]
        ci = nested_bootstrap_ci(groups, rng=rng, reps=400)
        hits += int(ci.lower <= 0.0 <= ci.upper)
    assert 0.85 <= hits / trials <= 1.0
