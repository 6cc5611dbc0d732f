"""The two evaluation readings beside the paper (`report.readings`)."""

from __future__ import annotations

import pandas as pd
import pytest

from rta_ablation.report.estimators import MeanStd
from rta_ablation.report.paper import PaperResults
from rta_ablation.report.readings import READING_METRICS, reading_cells, verdict
from rta_ablation.report.reproduction import build_reproduction_page
from tests.report.test_reproduction import _cell, _table, _table_rows

RETURN, SUCCESS, COUNTS = READING_METRICS


@pytest.mark.parametrize(
    ("paper", "deterministic", "sampled", "metric", "expected"),
    [
        (-44.4, -11.6, -49.1, RETURN, "sampled"),  # 4.7 against 32.8
        (984.5, 998.0, 984.4, RETURN, "sampled"),  # returns get no relative tolerance
        (-3.5, -21.0, -71.4, RETURN, "deterministic"),
        (10.0, 10.3, 9.6, RETURN, "both match"),  # both within 0.5
        (10.0, 12.0, 7.0, RETURN, "alike"),  # 2 against 3: not half
        (10.0, 12.0, 9.0, RETURN, "sampled"),  # 1 is half of 2: clearly nearer
        (0.0, 0.01, 0.0, SUCCESS, "both match"),
        (375.0, 95.0, 395.0, COUNTS, "sampled"),  # 20 away: just outside 1 + 5 % of 375
        (375.0, 380.0, 390.0, COUNTS, "both match"),
    ],
)
def test_a_verdict_needs_a_clear_margin(
    paper: float, deterministic: float, sampled: float, metric: object, expected: str
) -> None:
    assert verdict(paper, deterministic, sampled, metric) == expected  # type: ignore[arg-type]


def _paper() -> PaperResults:
    key = ("ppo", "docking2d", "explicit_simplex", "baseline")
    return PaperResults(
        values={
            (*key, True, "return"): MeanStd(-10.0, 1.0, 1000),
            (*key, False, "return"): MeanStd(-40.0, 1.0, 1000),
        }
    )


def _both_ways(det: dict[int, list[float]], sam: dict[int, list[float]]) -> pd.DataFrame:
    cells = [
        _cell("explicit_simplex", "baseline", eval_rta, returns, variant="act3", actions=mode)
        for mode, by_seed in (("deterministic", det), ("sampled", sam))
        for eval_rta, returns in (
            (True, by_seed),
            (False, {s: [v - 30 for v in r] for s, r in by_seed.items()}),
        )
    ]
    return _table(*cells)


def test_readings_compare_the_seeds_evaluated_both_ways() -> None:
    # Seed 2 is evaluated deterministically only: it is left out of both means.
    table = _both_ways({1: [-2.0, -4.0], 2: [100.0, 100.0]}, {1: [-9.0, -11.0]})
    cells = reading_cells(table, paper=_paper())
    on = cells.loc[cells["eval_rta"] & (cells["metric"] == "return")].iloc[0]
    assert (on["deterministic"], on["sampled"], on["paper"]) == (-3.0, -10.0, -10.0)
    assert on["verdict"] == "sampled" and on["seeds"] == 1 and on["variant"] == "act3"
    off = cells.loc[~cells["eval_rta"] & (cells["metric"] == "return")].iloc[0]
    assert (off["deterministic"], off["sampled"], off["verdict"]) == (-33.0, -40.0, "sampled")
    # Success and interventions have no paper value here: no row.
    assert set(cells["metric"]) == {"return"}


def test_the_page_shows_the_readings_only_where_both_exist() -> None:
    table = _both_ways({1: [-2.0, -4.0]}, {1: [-9.0, -11.0]})
    page = build_reproduction_page(
        table, source_name="t.csv", source_sha256="0", paper=_paper(), reps=200
    )
    assert "## Which evaluation reading the paper's numbers follow" in page
    (summary,) = _table_rows(page, "| algorithm | env | comparisons")
    assert summary == ["PPO", "2D Spacecraft Docking", "2", "2", "0", "0", "0"]
    alone = table.loc[table["actions"] == "deterministic"]
    page = build_reproduction_page(
        alone, source_name="t.csv", source_sha256="0", paper=_paper(), reps=200
    )
    assert "evaluation reading" not in page
