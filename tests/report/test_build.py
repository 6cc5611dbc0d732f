"""The whole report: index links, reproducibility, LaTeX compilation, PNGs, the CLI."""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess

import matplotlib.image
import pytest

from rta_ablation.report import ReportDataError, build_report
from rta_ablation.report import cli as report_cli
from rta_ablation.report.build import BELOW_BUDGET, training_budgets
from rta_ablation.report.paper import PAPER_BUDGETS
from rta_ablation.report.synthetic import SyntheticGrid, synthetic_rows

REPS = 200
LINK = re.compile(r"\]\(([^)]+)\)")


@pytest.fixture(scope="module")
def small_report(tmp_path_factory, small_rows):
    out = tmp_path_factory.mktemp("report")
    rows = small_rows[~((small_rows["config"] == "rta_punishment") & (small_rows["seed"] == 14))]
    return build_report(rows, out, compare_paper=True, reps=REPS)


def test_index_links_every_table_and_figure(small_report):
    out = small_report.parent
    text = small_report.read_text()
    links = set(LINK.findall(text))
    assert links, "the index links nothing"
    for link in links:
        assert (out / link).is_file(), link
    produced = {
        p.relative_to(out).as_posix()
        for p in out.rglob("*")
        if p.suffix in {".md", ".tex", ".png", ".pdf", ".csv"} and p.name != "index.md"
    }
    assert produced == links


def test_report_marks_partial_cells_and_shows_paper_values(small_report):
    out = small_report.parent
    index = small_report.read_text()
    assert "RTA punishment, RTA on: 3/4 seeds (missing 14)" in index
    table = (out / "tables" / "appendix_ppo_docking2d_explicit_simplex.md").read_text()
    assert "| on † |" in table and "3/4 seeds (missing 14)" in table
    assert "|  | paper | -25.5 ± 7.1 |" in table


def test_pngs_open_with_their_size(small_report):
    figures = small_report.parent / "figures"
    curves = matplotlib.image.imread(figures / "curves_ppo_docking2d_explicit_simplex.png")
    assert curves.shape == (1050, 1500, 4)  # 10 × 7 in at 150 dpi
    for png in figures.glob("*.png"):
        image = matplotlib.image.imread(png)
        assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    assert {p.stem for p in figures.glob("*.png")} == {p.stem for p in figures.glob("*.pdf")}


def test_same_seed_same_report(tmp_path, small_rows):
    first = build_report(small_rows, tmp_path / "a", seed=3, reps=REPS, figures=False).parent
    second = build_report(small_rows, tmp_path / "b", seed=3, reps=REPS, figures=False).parent
    other = build_report(small_rows, tmp_path / "c", seed=4, reps=REPS, figures=False).parent
    files = sorted(p.relative_to(first) for p in first.rglob("*") if p.is_file())
    assert files
    for rel in files:
        assert (first / rel).read_bytes() == (second / rel).read_bytes(), rel
    assert (first / "iqm.csv").read_text() != (other / "iqm.csv").read_text()


def test_several_presets_need_a_choice(tmp_path, tiny_rows):
    mixed = tiny_rows.copy()
    mixed.loc[mixed["config"] == "baseline", "preset"] = "spinup"
    with pytest.raises(ReportDataError, match="several presets"):
        build_report(mixed, tmp_path / "r", figures=False, reps=REPS)
    index = build_report(mixed, tmp_path / "r", figures=False, reps=REPS, preset="spinup")
    assert "preset: spinup" in index.read_text()


@pytest.mark.skipif(
    shutil.which("pdflatex") is None and shutil.which("latexmk") is None,
    reason="no LaTeX engine (pdflatex/latexmk) on this machine",
)
def test_latex_compiles(tmp_path, tiny_rows):
    index = build_report(
        tiny_rows, tmp_path / "r", compare_paper=True, reps=REPS, figures=False, planned_seeds=3
    )
    tables = index.parent / "tables"
    if shutil.which("latexmk"):
        command = ["latexmk", "-pdf", "-interaction=nonstopmode", "-halt-on-error", "tables.tex"]
    else:
        command = ["pdflatex", "-interaction=nonstopmode", "-halt-on-error", "tables.tex"]
    result = subprocess.run(command, cwd=tables, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout[-3000:]
    assert (tables / "tables.pdf").stat().st_size > 1000


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rta-ablate")
    report_cli.register(parser.add_subparsers(dest="command"))
    return parser


def test_cli_builds_a_report(tmp_path, tiny_rows, capsys):
    source = tmp_path / "rows.csv"
    tiny_rows.to_csv(source, index=False)
    args = _parser().parse_args(
        ["report", str(source), "--out", str(tmp_path / "out"), "--reps", "100", "--no-figures"]
    )
    assert args.func(args) == 0
    printed = capsys.readouterr().out.strip()
    assert printed.endswith("index.md")
    assert (tmp_path / "out" / "tables" / "tables.tex").is_file()


def test_cli_reports_unusable_input(tmp_path, capsys):
    from rta_ablation.cli import main

    assert main(["report", str(tmp_path / "absent"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rta-ablate report: error: ")
    assert "does not exist" in err[0]


def test_cli_rejects_bad_numbers(tmp_path):
    with pytest.raises(SystemExit):
        _parser().parse_args(["report", "x", "--out", "y", "--planned-seeds", "0"])


def test_a_report_below_the_papers_budget_says_so(small_report):
    index = small_report.read_text()
    budget = "PPO 2D Spacecraft Docking 3,000 steps (paper 1,056,400)"
    assert index.startswith(f"# RTA ablation report\n\n> **{BELOW_BUDGET}**")
    assert f"- training budget: {budget}" in index
    table = small_report.parent / "tables" / "appendix_ppo_docking2d_explicit_simplex.md"
    assert f"{BELOW_BUDGET} Trained: {budget}." in table.read_text()


def test_no_banner_without_paper_values_or_at_the_papers_budget(tmp_path, tiny_rows):
    plain = build_report(tiny_rows, tmp_path / "plain", figures=False, reps=REPS).read_text()
    assert BELOW_BUDGET not in plain and "- training budget: PPO 2D" in plain
    full = tiny_rows.assign(timestep=PAPER_BUDGETS[("ppo", "docking2d")])
    index = build_report(full, tmp_path / "full", figures=False, reps=REPS, compare_paper=True)
    assert BELOW_BUDGET not in "".join(p.read_text() for p in index.parent.rglob("*.md"))


def test_training_budgets_give_the_range_of_a_slice(tiny_rows):
    rows = tiny_rows[tiny_rows["phase"] == "final"]
    rows = rows.assign(timestep=rows["seed"].map({1: 4_000, 2: 2_000_000}))
    (budget,) = training_budgets(rows)
    assert (budget.env, budget.algo, budget.least, budget.most) == (
        "docking2d",
        "ppo",
        4_000,
        2_000_000,
    )
    assert budget.below_paper
    assert budget.describe() == "PPO 2D Spacecraft Docking 4,000–2,000,000 steps (paper 1,056,400)"


def test_a_configuration_the_paper_never_ran_is_reported_without_paper_values(tmp_path):
    grid = SyntheticGrid(
        envs=("pendulum",),
        algos=("sac",),
        rtas=("implicit_simplex",),
        configs=("rta_corrected_action", "nsa"),
        seeds=(1, 2),
        final_episodes=4,
        train_episodes=2,
        timesteps=(0, 8_000, 16_000),
        success={"rta_corrected_action": 0.9, "nsa": 0.8},
    )
    index = build_report(
        synthetic_rows(grid, seed=1), tmp_path, compare_paper=True, reps=REPS, figures=False
    )
    table = (tmp_path / "tables" / "appendix_sac_pendulum_implicit_simplex.md").read_text()
    lines = table.splitlines()
    nsa = [i for i, line in enumerate(lines) if line.startswith("| NSA")]
    corrected = [i for i, line in enumerate(lines) if line.startswith("| RTA Corrected Action")]
    assert nsa and corrected
    # The paper's row follows its configuration's sub-rows, never nsa's.
    assert any("paper" in line for line in lines[corrected[0] : nsa[0]])
    assert not any("paper" in line for line in lines[nsa[0] :] if line.startswith("|"))
    assert "appendix_sac_pendulum_implicit_simplex" in index.read_text()
