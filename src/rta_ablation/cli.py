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
    return int(handler(args))


if __name__ == "__main__":
    sys.exit(main())
