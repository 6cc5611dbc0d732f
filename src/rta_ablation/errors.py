"""The base of every error caused by a user's input, which the command line reports in one line.

It sits at the package root, below every floor, so that an error class anywhere can derive
from it and `rta_ablation.cli` can tell a user's mistake (a bad name, value, file or missing
optional package: one line on stderr, exit code 2) from a fault (a traceback with `-v`)
without importing the floors.
"""

from __future__ import annotations


class UserError(Exception):
    """An error caused by the input (names, values, files, the installed extras), not by a
    fault; its message says what is wrong and what is valid.

    Subclasses also derive from the built-in exception a caller would catch without the
    package (`ValueError`, `KeyError`, `FileExistsError`, ...).
    """


class MissingDependencyError(UserError, ImportError):
    """An optional package a requested feature needs is not installed; the message names
    the install command."""
