"""The table of `rta-ablate`'s sub-commands and the options several of them share.

It sits at the package root so that each floor's command module (`training/cli.py`,
`experiment/cli.py`, `report/cli.py`) reads its own help line here, below it, and the
top-level `rta_ablation.cli` lists every sub-command without importing any floor (its
`--help` stays fast).
"""

from __future__ import annotations

import argparse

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
SB3 or pandas, so the command line imports only the one it names."""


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
