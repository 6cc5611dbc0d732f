"""Punishment levels in the report: the level statistics, table, figure and index section."""

from __future__ import annotations

import pandas as pd
import pytest

from rta_ablation.report import ReportDataError, build_report
from rta_ablation.report.dependence import level_dependence
from rta_ablation.report.names import PUNISHING_CONFIGS
from rta_ablation.training.configurations import CONFIGURATIONS

REPS = 200
LEVELS = (0.25, 1.0, 4.0)


def _with_levels(rows: pd.DataFrame) -> pd.DataFrame:
    """`rows` at level 1, plus copies of the punishing runs at 0.25 and 4 whose episodes
    without the RTA fail at level 4 (so the success drop there is the success with RTA)."""
    rows = rows.assign(punishment_scale=1.0)
    punishing = rows[rows["config"] == "rta_punishment"]
    low = punishing.assign(punishment_scale=0.25)
    high = punishing.assign(punishment_scale=4.0)
    high["success"] = high["success"].where(high["eval_rta"], False)
    return pd.concat([rows, low, high], ignore_index=True)


def test_punishing_configurations_are_named_alike_in_the_report() -> None:
    assert PUNISHING_CONFIGS == {n for n, c in CONFIGURATIONS.items() if c.punishes}


def test_level_drops_are_the_paired_seed_means(small_rows: pd.DataFrame) -> None:
    rows = _with_levels(small_rows)
    final = rows[rows["phase"] == "final"]
    frame = level_dependence(final, reps=REPS)
    assert set(frame["config"]) == {"rta_punishment"}
    assert sorted(set(frame["punishment_scale"])) == list(LEVELS)
    for r in frame.itertuples(index=False):
        at = final[
            (final["rta"] == r.rta)
            & (final["config"] == r.config)
            & (final["punishment_scale"] == r.punishment_scale)
        ]
        means = at.groupby(["seed", "eval_rta"])["success"].mean().unstack()
        expected = (means[True] - means[False]).mean()
        assert r.success_drop == pytest.approx(expected, abs=1e-12)
        assert r.success_drop_lower <= r.success_drop <= r.success_drop_upper
        if r.punishment_scale == 4.0:
            assert r.success_drop == pytest.approx(means[True].mean(), abs=1e-12)


def test_report_adds_a_level_section_and_keeps_the_standard_tables(tmp_path, small_rows) -> None:
    plain = build_report(small_rows, tmp_path / "plain", reps=REPS, figures=False)
    index = build_report(_with_levels(small_rows), tmp_path / "levels", reps=REPS)
    out = index.parent
    text = index.read_text()
    assert "## Dependence vs punishment level" in text
    assert "punishment levels: 0.25, 1, 4" in text
    assert (out / "punishment_levels.csv").is_file()
    for rta in ("explicit_simplex", "implicit_simplex"):
        stem = f"levels_ppo_docking2d_{rta}"
        assert (out / "figures" / f"{stem}.png").is_file()
        table = (out / "tables" / f"{stem}.md").read_text()
        assert table.count("| RTA punishment |") == 1 and "| 0.25 |" in table
    # The standard tables keep the level-1 runs only: the same files as without levels.
    for path in sorted((plain.parent / "tables").glob("*.md")):
        assert (out / "tables" / path.name).read_text() == path.read_text(), path.name
    assert (out / "summary.csv").read_text() == (plain.parent / "summary.csv").read_text()


def test_several_levels_without_level_one_are_refused(tmp_path, small_rows) -> None:
    rows = _with_levels(small_rows)
    rows = rows[rows["punishment_scale"] != 1.0]
    with pytest.raises(ReportDataError, match=r"punishment levels \[0.25, 4.0\] but none at 1"):
        build_report(rows, tmp_path, reps=REPS, figures=False)
