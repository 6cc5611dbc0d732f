"""`rta-ablate`: the command line (train, evaluate, run, status, collect, report)."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from rta_ablation import __version__


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command."""
    from rta_ablation.experiment.cli import register as register_grid
    from rta_ablation.report.cli import register as register_report
    from rta_ablation.training.cli import register as register_training

    parser = argparse.ArgumentParser(
        prog="rta-ablate",
        description="How run time assurance filters change the training of RL agents.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    register_training(sub)
    register_grid(sub)
    register_report(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `rta-ablate` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
    )
    handler = getattr(args, "handler", None) or args.func
    command = f"{parser.prog} {args.command}"
    try:
        return int(handler(args))
    except KeyboardInterrupt as exc:
        if args.verbose:
            raise
        detail = str(exc) or _INTERRUPTED.get(args.command, "nothing unfinished was kept")
        print(f"{command}: interrupted: {detail}", file=sys.stderr)
        return 130
    except Exception as exc:
        if args.verbose:
            raise
        if _is_user_error(exc):
            print(f"{command}: error: {exc}", file=sys.stderr)
            return 2
        print(
            f"{command}: unexpected {type(exc).__name__}: {exc} (run with -v for the traceback)",
            file=sys.stderr,
        )
        return 1


_INTERRUPTED: dict[str, str] = {
    "train": "the unfinished run was not kept (run folders appear only when complete)",
    "evaluate": "no rows were written",
    "collect": "no table was written",
}
"""What Ctrl-C leaves behind, per command (`run` says it itself: how many runs it kept)."""


def _is_user_error(exc: Exception) -> bool:
    """Errors caused by the input (bad names, values, files): one line and exit 2."""
    from rta_ablation.envs.interface import InvalidActionError, InvalidParameterError
    from rta_ablation.experiment.grid import GridError
    from rta_ablation.experiment.store import ResultsError
    from rta_ablation.report.load import ReportDataError
    from rta_ablation.rta.base import RTAConfigError
    from rta_ablation.training.config import TrainingConfigError
    from rta_ablation.training.run import RunExistsError

    user = (
        GridError,
        InvalidActionError,
        InvalidParameterError,
        ReportDataError,
        ResultsError,
        RTAConfigError,
        RunExistsError,
        TrainingConfigError,
    )
    return isinstance(exc, user)


if __name__ == "__main__":
    sys.exit(main())
