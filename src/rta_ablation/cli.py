"""`rta-ablate`: the command line (train, evaluate, run, status, collect, report)."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from rta_ablation import __version__
from rta_ablation.commands import COMMANDS
from rta_ablation.errors import UserError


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
        _forget_interrupt()
        return 130
    except Exception as exc:
        if args.verbose:
            raise
        if isinstance(exc, UserError):
            print(f"{command}: error: {exc}", file=sys.stderr)
            return 2
        print(
            f"{command}: unexpected {type(exc).__name__}: {exc} (run with -v for the traceback)",
            file=sys.stderr,
        )
        return 1


def _forget_interrupt() -> None:
    """Let the interpreter exit with the code returned after a handled Ctrl-C.

    CPython (3.11) marks a KeyboardInterrupt as unhandled when it escapes code run by
    `exec` of a string (as dataclasses and lazy imports do), even if a caller catches it,
    and then ends the process by SIGINT instead of with the exit code. Each `exec` of a
    string clears that mark first, so one that succeeds forgets the handled interrupt.
    """
    exec("None")  # a constant, run only for the side effect above


_INTERRUPTED: dict[str, str] = {
    "train": "the unfinished run was not kept (run folders appear only when complete)",
    "evaluate": "no rows were written",
    "collect": "no table was written",
}
"""What Ctrl-C leaves behind, per command (`run` says it itself: how many runs it kept)."""


if __name__ == "__main__":
    sys.exit(main())
