"""Table strings: golden files from the hand-made rows, partial-seed marking, LaTeX text.

The golden input (golden/tiny_rows.csv) is PPO / 2D docking / explicit simplex with seeds 1
and 2, two final episodes per seed and mode. Pooled by hand (population std):

- baseline, on: return 1, 3, 2, 6 → 3 ± √3.5 = 1.8708; length 100, 300, 200, 400 →
  250 ± √12500 = 111.8034; success 1, 0, 1, 1 → 0.75 ± √(0.75·0.25) = 0.4330;
  interventions 2, 4, 6, 8 → 5 ± √5 = 2.2361; correction 0.5, 1.5, 1, 1 → 1 ± √0.125 = 0.3536.
- baseline, off: return −1, 1, 0, 0 → 0 ± √0.5 = 0.7071; length 50, 150, 100, 100 →
  100 ± √1250 = 35.3553; success 0, 1, 0, 1 → 0.5 ± 0.5; violations 10, 0, 20, 10 →
  10 ± √50 = 7.0711.
- RTA no punishment: every episode alike (on: 2, 400, 1, 3, 0.3; off: −20, 100, 0, 4), std 0.
- RTA punishment, on: return 2, 2, 4, 4 → 3 ± 1; length 500, 500, 700, 700 → 600 ± 100;
  interventions 0, 2, 1, 1 → 1 ± √0.5 = 0.7071; correction 0, 0.2, 0.1, 0.1 → 0.1 ± 0.0707.
- RTA punishment, off: seed 1 only (1/2 seeds): return −10, 2 → −4 ± 6; length 20, 600 →
  310 ± 290; success 0.5 ± 0.5; violations 5, 1 → 3 ± 2.

Dependence (per-seed drops with RTA − without): baseline success 0 and 0.5 → 0.25, whose
bootstrap over two values ranges over {0, 0.25, 0.5}: interval [0, 0.5]; return 2 and 4 →
3 [2, 4]; RTA no punishment success 1 [1, 1], return 22 [22, 22] → dependent; RTA punishment
has one paired seed (success 1 − 0.5 = 0.5, return 2 − (−4) = 6) → too few seeds.
The paper rows are the paper's PPO 2D docking explicit-simplex table.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from rta_ablation.report import (
    DependenceRule,
    SeedPlan,
    appendix_table,
    dependence_table,
    dependence_test,
    load_paper_results,
    summarize_final,
    to_latex,
    to_markdown,
)
from rta_ablation.report.tables import Cell, Row, Table, number_cell

GOLDEN = Path(__file__).parent / "golden"
GROUP = ("docking2d", "explicit_simplex", "ppo")


def _render(rows: pd.DataFrame) -> dict[str, str]:
    """Every golden string rendered from `rows`."""
    plan = SeedPlan.from_rows(rows)
    summary = summarize_final(rows, plan)
    appendix = appendix_table(summary, *GROUP, plan=plan)
    with_paper = appendix_table(summary, *GROUP, plan=plan, paper=load_paper_results())
    dependence = dependence_table(
        summary,
        dependence_test(rows, reps=400, seed=0),
        plan=plan,
        rule=DependenceRule(),
        reps=400,
        title="Dependence on the RTA: PPO 2D Spacecraft Docking Explicit Simplex",
        label="tab:dependence",
        show_algo_rta=False,
    )
    return {
        "appendix_ppo_docking2d_explicit_simplex.md": to_markdown(appendix),
        "appendix_ppo_docking2d_explicit_simplex.tex": to_latex(appendix),
        "appendix_ppo_docking2d_explicit_simplex_paper.md": to_markdown(with_paper),
        "dependence_ppo_docking2d_explicit_simplex.md": to_markdown(dependence),
        "dependence_ppo_docking2d_explicit_simplex.tex": to_latex(dependence),
    }


@pytest.mark.parametrize(
    "name",
    [
        "appendix_ppo_docking2d_explicit_simplex.md",
        "appendix_ppo_docking2d_explicit_simplex.tex",
        "appendix_ppo_docking2d_explicit_simplex_paper.md",
        "dependence_ppo_docking2d_explicit_simplex.md",
        "dependence_ppo_docking2d_explicit_simplex.tex",
    ],
)
def test_golden(tiny_rows, name):
    expected = (GOLDEN / name).read_text()
    assert _render(tiny_rows)[name] == expected


def test_hand_computed_cells_appear_in_the_markdown(tiny_rows):
    text = _render(tiny_rows)["appendix_ppo_docking2d_explicit_simplex.md"]
    assert (
        "| baseline | on | 3.00 ± 1.87 | 250 ± 112 | 0.75 ± 0.43 | 5.00 ± 2.24 | 1.00 ± 0.35 |"
    ) in text
    assert "|  | off † | -4.00 ± 6.00 | 310 ± 290 |" in text
    assert "RTA punishment, RTA off: 1/2 seeds (missing 2)" in text


@pytest.mark.parametrize(
    ("metric", "mean", "spread", "text"),
    [
        ("return", 987.97, 0.52, "988 ± 1"),
        ("return", -19.58, 12.34, "-19.6 ± 12.3"),
        ("return", 200.0, 0.0, "200 ± 0"),
        ("return", 0.0, 0.0, "0 ± 0"),
        ("return", 0.0, 0.25, "0.000 ± 0.250"),
        ("length", 1000.0, 0.0, "1000 ± 0"),
        ("success", 0.0, 0.0, "0.00 ± 0.00"),
        ("success", 0.7, 0.458, "0.70 ± 0.46"),
    ],
)
def test_numbers_have_three_significant_digits_and_rates_two_decimals(metric, mean, spread, text):
    cell = number_cell(metric, None, mean, std=spread)
    assert to_markdown(Table("t", "tab:t", ("x",), "c", (Row(cells=(cell,)),))).count(text) == 1


def test_fixed_digits_override_the_metric_style():
    cell = number_cell("return", 4, 987.97, interval=(986.5, 989.25))
    table = Table("t", "tab:t", ("x",), "c", (Row(cells=(cell,)),))
    assert "987.9700 [986.5000, 989.2500]" in to_markdown(table)


def test_a_cell_without_any_result_is_shown_as_missing(tiny_rows):
    rows = tiny_rows[~((tiny_rows["config"] == "rta_punishment") & ~tiny_rows["eval_rta"])]
    plan = SeedPlan.from_rows(rows)
    table = appendix_table(summarize_final(rows, plan), *GROUP, plan=plan)
    text = to_markdown(table)
    assert "|  | off † | – | – | – | – | – |" in text
    assert "RTA punishment, RTA off: 0/2 seeds (no results)" in text


def test_planned_configuration_absent_from_one_group_is_listed(tiny_rows):
    plan = SeedPlan.from_rows(tiny_rows)
    summary = summarize_final(tiny_rows, plan)
    configs = ["baseline", "baseline_punishment"]
    text = to_markdown(appendix_table(summary, *GROUP, plan=plan, configs=configs))
    assert "| baseline punishment | on † | – |" in text


def test_dependent_rows_are_shaded_in_latex(tiny_rows):
    tex = _render(tiny_rows)["dependence_ppo_docking2d_explicit_simplex.tex"]
    shaded = [line for line in tex.splitlines() if line.startswith("\\rowcolor")]
    assert len(shaded) == 2 and "RTA no punishment" in shaded[0]
    assert "\\textbf{dependent}" in shaded[0]


def test_latex_escapes_text():
    table = Table(
        title="a_b & 50%",
        label="tab:x",
        header=("Δ #",),
        align="l",
        rows=(Row(cells=(Cell(text="x^2 {y}"),)),),
    )
    tex = to_latex(table)
    assert "\\caption{a\\_b \\& 50\\%}" in tex
    assert "$\\Delta$ \\#" in tex
    assert "x\\textasciicircum{}2 \\{y\\}" in tex


def test_nan_bounds_render_as_dashes_outside_math():
    cell = Cell(mean=0.5, interval=(float("nan"), float("nan")), digits=2)
    table = Table(title="t", label="tab:t", header=("v",), align="c", rows=(Row(cells=(cell,)),))
    assert "$0.50$ [--, --]" in to_latex(table)
    assert "| 0.50 [–, –] |" in to_markdown(table)
