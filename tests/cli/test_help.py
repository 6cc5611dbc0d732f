"""`rta-ablate --help` lists every sub-command without loading the heavy libraries."""

from __future__ import annotations

import subprocess
import sys

import pytest

from rta_ablation import cli
from rta_ablation.commands import COMMANDS, command_help

HEAVY = (
    "torch",
    "stable_baselines3",
    "pandas",
    "scipy",
    "matplotlib",
    "rliable",
    "osqp",
    "numpy",
    "gymnasium",
)

_PROBE = """
import sys
from rta_ablation.cli import main
try:
    main({argv!r})
except SystemExit:
    pass
print("LOADED", sorted(m for m in {heavy!r} if m in sys.modules))
"""


@pytest.mark.parametrize("argv", [["--help"], ["--version"], ["bogus"]])
def test_help_version_and_bad_names_load_no_heavy_library(argv: list[str]) -> None:
    code = _PROBE.format(argv=argv, heavy=HEAVY)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "LOADED []" in out.stdout, out.stdout + out.stderr


def test_help_lists_every_command_in_order(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        cli.main(["--help"])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    positions = [text.index(f"    {name} ") for name in COMMANDS]
    assert positions == sorted(positions)
    for name in COMMANDS:
        assert command_help(name).split()[0] in text


def test_each_command_gets_its_full_parser() -> None:
    # The full parser and the per-command one agree on every sub-command's options.
    full = cli.build_parser()
    for name in COMMANDS:
        alone = cli.build_parser(name)
        sub_full = full._subparsers._group_actions[0].choices[name]  # type: ignore[union-attr]
        sub_alone = alone._subparsers._group_actions[0].choices[name]  # type: ignore[union-attr]
        assert sub_full.format_help() == sub_alone.format_help()
        assert sub_alone.add_help  # a real parser, not the placeholder
