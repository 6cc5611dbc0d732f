"""`rta-ablate report`: RESULTS builds the full report, a page's name writes that page."""

from __future__ import annotations

import argparse

import pytest

from rta_ablation import cli
from rta_ablation.report import cli as report_cli


def _parse(*argv: str) -> argparse.Namespace:
    return cli.build_parser("report").parse_args(["report", *argv])


def test_results_build_the_full_report() -> None:
    args = _parse("results/grid", "--out", "report", "--reps", "10")
    assert args.func is report_cli.run
    assert (args.results, args.out, args.reps) == ("results/grid", "report", 10)


def test_a_results_folder_named_like_a_page_is_given_as_a_path() -> None:
    args = _parse("./reproduction", "--out", "report")
    assert args.func is report_cli.run and args.results == "./reproduction"


def test_the_pages_have_their_own_options() -> None:
    page = _parse("reproduction", "t.csv.gz", "--preamble", "notes.md", "--seed", "3")
    assert (page.func, page.page) == (report_cli.run_page, "reproduction")
    assert (page.table, page.out, page.preamble, page.seed) == (
        "t.csv.gz",
        "docs/reproduction.md",
        "notes.md",
        3,
    )
    claims = _parse("conclusions", "t.csv.gz", "--grid", "g.yaml", "--actions", "sampled")
    assert (claims.func, claims.page) == (report_cli.run_page, "conclusions")
    assert (claims.table, claims.grid, claims.actions, claims.out) == (
        "t.csv.gz",
        "g.yaml",
        "sampled",
        "docs/conclusions.md",
    )
    with pytest.raises(SystemExit):
        _parse("conclusions", "t.csv.gz", "--preamble", "notes.md")


def test_help_names_the_pages_and_the_full_reports_options(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(SystemExit) as stop:
        cli.main(["report", "--help"])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    assert "reproduction" in text and "conclusions" in text
    assert "--compare-paper" in text and "./NAME" in text
