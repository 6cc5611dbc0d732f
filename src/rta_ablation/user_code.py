"""Users' own code: modules to import first and `package.module:attr` references to call.

Both are found like `python -m` finds modules: on `sys.path`, with the current folder added.
A module imported first can register envs (`gymnasium.register`) and filters
(`rta_ablation.rta.register`) at import time; a reference names an env or filter factory
directly. Runs record their modules, so every later process (`evaluate`, grid workers, Ray
tasks, a resumed grid, the report) imports them again.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable, Iterable
from types import ModuleType
from typing import Any

from rta_ablation.errors import UserError

REFERENCE_FORM = "package.module:attr"
"""How a reference to a user's class or function is written."""

IMPORTS_HINT = "modules that register names: --import, a grid's imports: or RunSpec.imports"
"""How to make a name registered by a user's module known to every process."""


class UserCodeError(UserError, ValueError):
    """A user's module cannot be imported, or a reference does not name a class or function."""


def import_modules(modules: Iterable[str]) -> None:
    """Import each module in order (importing one again does nothing).

    Raises:
        UserCodeError: a name that is not a module name, or an import that failed, naming
            the module and the exception it raised.
    """
    for name in modules:
        _import(name)


def is_reference(name: str) -> bool:
    """Whether `name` is written as a reference (`package.module:attr`) rather than a name."""
    return ":" in name


def load_reference(reference: str) -> Callable[..., Any]:
    """The class or function `package.module:attr` names (`attr` may be dotted).

    Raises:
        UserCodeError: malformed, the module cannot be imported, it has no such attribute,
            or the attribute cannot be called.
    """
    module_name, _, attr = reference.partition(":")
    if not module_name or not all(part.isidentifier() for part in attr.split(".")):
        raise UserCodeError(f"{reference!r} is not a reference of the form {REFERENCE_FORM}")
    obj: Any = _import(module_name)
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise UserCodeError(
                f"{reference}: module {module_name!r} has no attribute {attr!r}"
            ) from None
    if not callable(obj):
        raise UserCodeError(
            f"{reference}: {attr} is a {type(obj).__name__}, not a class or function"
        )
    return obj


def file_label(name: str) -> str:
    """`name` fit for a file name: each character other than a letter, a digit, `_`, `.` or
    `-` becomes `-` (the study's own names are unchanged; references and Gymnasium ids
    hold `:` and `/`)."""
    return "".join(c if c.isalnum() or c in "-_." else "-" for c in name)


def _import(name: object) -> ModuleType:
    if not isinstance(name, str) or not name.strip():
        raise UserCodeError(f"a module to import must be a module name, got {name!r}")
    here = os.getcwd()
    if "" not in sys.path and here not in sys.path:
        sys.path.append(here)
    try:
        return importlib.import_module(name)
    except Exception as exc:
        raise UserCodeError(f"cannot import module {name!r}: {type(exc).__name__}: {exc}") from exc
