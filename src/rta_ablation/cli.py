"""`rta-ablate`: the command line (train, evaluate, run, status, collect, report)."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from rta_ablation import __version__

COMMANDS: dict[str, tuple[str, str]] = {
    "train": (
        "rta_ablation.training.cli",
        "train one (env, algo, RTA, configuration, seed, preset) run",
    ),
    "evaluate": ("rta_ablation.training.cli", "re-run the final evaluation of a saved run"),
    "run": (
        "rta_ablation.experiment.cli",
        "run a grid of trainings from a YAML file (resumable, parallel)",
    ),
    "status": ("rta_ablation.experiment.cli", "progress of a results folder"),
    "collect": ("rta_ablation.experiment.cli", "one tidy table of every evaluation episode"),
    "report": (
        "rta_ablation.report.cli",
        "tables, statistics and figures from stored evaluation rows",
    ),
}
"""Sub-command → (module whose `register` adds it, one-line help). The modules load torch,
SB3 or pandas, so `main` imports only the one a command line names."""


def command_help(name: str) -> str:
    """The one-line help of a sub-command (as `rta-ablate --help` lists it)."""
    return COMMANDS[name][1]


def add_import_option(parser: argparse.ArgumentParser) -> None:
    """Add `--import MODULE` (repeatable, into `imports`) to a sub-command's parser."""
    parser.add_argument(
        "--import",
        dest="imports",
        action="append",
        default=[],
        metavar="MODULE",
        help="import this module first, e.g. one that registers your envs or filters "
        "(repeatable; found on sys.path or in the current folder)",
    )


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser: every sub-command's full parser, or only `command`'s.

    Args:
        command: build only the module of this sub-command; "" builds no module (only the
            list of sub-commands, for `--help`, `--version` and unknown names); None builds
            them all.
    """
    import importlib

    parser = argparse.ArgumentParser(
        prog="rta-ablate",
        description="How run time assurance filters change the training of RL agents.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    modules = list(dict.fromkeys(module for module, _ in COMMANDS.values()))
    if command is not None:
        modules = [COMMANDS[command][0]] if command in COMMANDS else []
    registered: set[str] = set()
    for module in modules:
        before = set(sub.choices)
        importlib.import_module(module).register(sub)
        registered |= set(sub.choices) - before
    for name, (_, text) in COMMANDS.items():
        if name not in registered:
            sub.add_parser(name, help=text, add_help=False)
    # Sub-commands in the table's order, wherever their module put them.
    sub._choices_actions.sort(key=lambda action: list(COMMANDS).index(action.dest))
    return parser


def _named_command(argv: Sequence[str]) -> str:
    """The sub-command a command line names ("" if none: help, version or a bad name)."""
    for arg in argv:
        if not arg.startswith("-"):
            return arg if arg in COMMANDS else ""
    return ""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `rta-ablate` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(_named_command(argv))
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
    from rta_ablation.envs.interface import (
        InvalidActionError,
        InvalidParameterError,
        MissingInterfaceError,
    )
    from rta_ablation.envs.registration import UnknownEnvError
    from rta_ablation.experiment.cost import CostModelError
    from rta_ablation.experiment.grid import GridError
    from rta_ablation.experiment.store import ResultsError
    from rta_ablation.report.load import ReportDataError
    from rta_ablation.rta.base import RTAConfigError
    from rta_ablation.training.config import TrainingConfigError
    from rta_ablation.training.run import RunExistsError
    from rta_ablation.user_code import UserCodeError

    user = (
        CostModelError,
        GridError,
        InvalidActionError,
        InvalidParameterError,
        MissingInterfaceError,
        ReportDataError,
        ResultsError,
        RTAConfigError,
        RunExistsError,
        TrainingConfigError,
        UnknownEnvError,
        UserCodeError,
    )
    return isinstance(exc, user)


if __name__ == "__main__":
    sys.exit(main())
