"""The `report` sub-command of `rta-ablate`: argument parsing and the call to `build_report`."""

from __future__ import annotations

import argparse
import sys

from rta_ablation.cli import command_help
from rta_ablation.report.build import build_report
from rta_ablation.report.dependence import DependenceRule
from rta_ablation.report.load import ReportDataError


def register(
    subparsers: argparse._SubParsersAction[argparse.ArgumentParser],
) -> argparse.ArgumentParser:
    """Add the `report` sub-command to an argparse subparsers object.

    The parser's default `func` is `run`, so a caller can dispatch with `args.func(args)`.

    Args:
        subparsers: the object returned by `ArgumentParser.add_subparsers()`.

    Returns:
        The sub-command's parser.
    """
    parser = subparsers.add_parser(
        "report",
        help=command_help("report"),
        description=(
            "Regenerate the paper's appendix tables, the dependence table, rliable statistics "
            "and the training-curve figures from stored evaluation rows (and, when rows "
            "evaluated under noise exist, the metrics against the noise level)."
        ),
    )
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
    return parser


def run(args: argparse.Namespace) -> int:
    """Build the report described by parsed arguments.

    Args:
        args: namespace produced by the parser from `register`.

    Returns:
        0 on success, 2 when the rows cannot be used (the reason goes to stderr).
    """
    try:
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
    except ReportDataError as err:
        print(f"rta-ablate report: {err}", file=sys.stderr)
        return 2
    print(index)
    return 0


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
