"""The `report` sub-command of `rta-ablate`: the full report, or one of the generated pages."""

from __future__ import annotations

import argparse
from typing import Any

from rta_ablation.commands import command_help
from rta_ablation.report import conclusions, reproduction
from rta_ablation.report.build import build_report
from rta_ablation.report.dependence import DependenceRule
from rta_ablation.report.load import ReportDataError
from rta_ablation.report.pages import REPORT_COMMAND
from rta_ablation.rows import ACTION_MODES

FULL_REPORT = ""
"""The name the full report's parser is registered under (`rta-ablate report RESULTS ...`):
no page's, and not one to type (`_PageOrResults` chooses it)."""


class _PageOrResults(argparse._SubParsersAction):
    """The sub-parsers of `report`, chosen by its first argument: a page's name selects
    that page's parser; anything else is the RESULTS of the full report, whose parser then
    reads every argument (a results folder named like a page is given as `./reproduction`)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # Any first argument is valid (a page, or RESULTS): argparse must not check it.
        self.choices = None  # type: ignore[assignment]

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        if values[0] not in set(self._name_parser_map) - {FULL_REPORT}:
            values = [FULL_REPORT, *values]
        super().__call__(parser, namespace, values, option_string)


def register(
    subparsers: argparse._SubParsersAction[argparse.ArgumentParser],
) -> argparse.ArgumentParser:
    """Add the `report` sub-command to an argparse subparsers object.

    `rta-ablate report RESULTS --out DIR ...` builds the full report; `rta-ablate report
    reproduction TABLE ...` and `rta-ablate report conclusions TABLE ...` write one page each.
    Every parser's default `func` is its command's runner, so a caller can dispatch with
    `args.func(args)`.

    Args:
        subparsers: the object returned by `ArgumentParser.add_subparsers()`.

    Returns:
        The sub-command's parser.
    """
    parser = subparsers.add_parser(
        "report",
        help=command_help("report"),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=(
            f"{REPORT_COMMAND} RESULTS --out DIR [options]: the full report (options below).\n"
            f"{REPORT_COMMAND} PAGE TABLE [options]: one generated page of a collected table\n"
            f"(options: {REPORT_COMMAND} PAGE -h). A results folder named like a page is\n"
            "given as ./NAME."
        ),
    )
    targets = parser.add_subparsers(
        dest="page", metavar="RESULTS | PAGE", action=_PageOrResults, required=True
    )
    full = targets.add_parser(FULL_REPORT, prog=parser.prog, description=_FULL_DESCRIPTION)
    _add_report_arguments(full)
    parser.epilog = full.format_help()
    page = targets.add_parser(
        reproduction.PAGE,
        help="our final-evaluation cells beside the paper's",
        description="Write the reproduction page (ours beside the paper's) from an episode "
        "table; its footer names the command that writes it again.",
    )
    _add_reproduction_arguments(page)
    page = targets.add_parser(
        conclusions.PAGE,
        help="the paper's five conclusions, tested",
        description="Test the paper's five conclusions on an episode table and write the "
        "page; its footer names the command that writes it again.",
    )
    _add_conclusions_arguments(page)
    return parser


_FULL_DESCRIPTION = (
    "Regenerate the paper's appendix tables, the dependence table, rliable statistics and the "
    "training-curve figures from stored evaluation rows (and, when rows evaluated under noise "
    "exist, the metrics against the noise level)."
)
_TABLE_HELP = "episode table from `rta-ablate collect`: .csv, .csv.gz or .parquet"


def _add_report_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "results",
        help="results folder (searched for final_eval.csv / train_eval.csv / noise_eval*.csv) "
        "or a collected "
        ".csv / .parquet table of rows",
    )
    parser.add_argument("--out", required=True, help="output folder of the report")
    parser.add_argument(
        "--compare-paper",
        action="store_true",
        help="print the paper's value beside ours wherever the paper reports the cell",
    )
    parser.add_argument(
        "--planned-seeds",
        type=positive_int,
        default=None,
        help="seeds planned per env × algorithm (default: the most seen in any cell)",
    )
    parser.add_argument("--seed", type=non_negative_int, default=0, help="bootstrap seed")
    parser.add_argument(
        "--reps", type=positive_int, default=2000, help="bootstrap resamples (default 2000)"
    )
    parser.add_argument(
        "--success-margin",
        type=float,
        default=DependenceRule.success_margin,
        help="dependence rule: success drop the CI must exceed (default 0.05)",
    )
    parser.add_argument("--preset", default=None, help="keep only rows of this training preset")
    parser.add_argument("--no-figures", action="store_true", help="skip the figures")
    parser.set_defaults(func=run)


def _add_reproduction_arguments(parser: argparse.ArgumentParser) -> None:
    out = reproduction.DEFAULT_OUT
    parser.add_argument("table", help=_TABLE_HELP)
    parser.add_argument("--out", default=out, help=f"page to write (default {out})")
    parser.add_argument("--preamble", default=None, help="Markdown file inserted after the title")
    parser.add_argument(
        "--figures",
        default=None,
        help="folder for training-curve PNGs of each slice's longest runs (shown on the page)",
    )
    parser.add_argument(
        "--runs",
        default=None,
        help="table of one row per run (`rta-ablate collect --runs-out`): each slice lists its "
        "trainings' wall time and steps/s",
    )
    reps = reproduction.DEFAULT_REPS
    parser.add_argument("--reps", type=positive_int, default=reps, help="bootstrap resamples")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="bootstrap seed")
    parser.set_defaults(func=run_page, write=_write_reproduction)


def _add_conclusions_arguments(parser: argparse.ArgumentParser) -> None:
    out = conclusions.DEFAULT_OUT
    parser.add_argument("table", help=_TABLE_HELP)
    parser.add_argument(
        "--grid", default=conclusions.DEFAULT_GRID, help="grid whose setting selects the rows"
    )
    parser.add_argument(
        "--actions",
        choices=ACTION_MODES,
        default=None,
        help="evaluation reading of every block (default: each block's, the grid's "
        "evaluation.actions)",
    )
    parser.add_argument("--out", default=out, help=f"page to write (default {out})")
    parser.set_defaults(func=run_page, write=_write_conclusions)


def run(args: argparse.Namespace) -> int:
    """Build the report described by parsed arguments.

    Args:
        args: namespace produced by the parser from `register` for `report RESULTS`.

    Returns:
        0 on success.

    Raises:
        ReportDataError: rows that cannot be used (the command line reports it in one line,
            exit code 2).
    """
    index = build_report(
        args.results,
        args.out,
        compare_paper=args.compare_paper,
        planned_seeds=args.planned_seeds,
        seed=args.seed,
        reps=args.reps,
        rule=DependenceRule(success_margin=args.success_margin),
        figures=not args.no_figures,
        preset=args.preset,
    )
    print(index)
    return 0


def run_page(args: argparse.Namespace) -> int:
    """Write the page described by parsed arguments (`report reproduction`, `report
    conclusions`) and say how long it is and where.

    Returns:
        0 on success.

    Raises:
        ReportDataError: rows that cannot be used, or a file that cannot be read or written
            (the command line reports it in one line, exit code 2).
    """
    try:
        page = args.write(args)
    except OSError as err:
        raise ReportDataError(f"{args.page}: {err}") from None
    print(f"{len(page.splitlines())} lines -> {args.out}")
    return 0


def _write_reproduction(args: argparse.Namespace) -> str:
    return reproduction.write_reproduction_page(
        args.table,
        args.out,
        preamble=args.preamble,
        figures=args.figures,
        runs=args.runs,
        reps=args.reps,
        seed=args.seed,
    )


def _write_conclusions(args: argparse.Namespace) -> str:
    return conclusions.write_conclusions_page(
        args.table, args.out, grid=args.grid, actions=args.actions
    )


def positive_int(text: str) -> int:
    """argparse type: an integer ≥ 1."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text}")
    return value


def non_negative_int(text: str) -> int:
    """argparse type: an integer ≥ 0."""
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text}")
    return value
