"""rta-ablation: how run time assurance filters change the training of RL agents."""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import sys
from collections.abc import Sequence
from types import ModuleType
from typing import Any

__version__ = "0.1.0"

_LAZY = {
    "train": "rta_ablation.training",
    "RunSpec": "rta_ablation.training",
    "register_envs": "rta_ablation.envs.registration",
}
"""Exported names whose modules load numpy, Gymnasium, torch or SB3: imported on first use."""


class _RegisterWithGymnasium:
    """A `sys.meta_path` finder that registers the envs right after Gymnasium is first imported.

    `import rta_ablation` makes `gym.make("rta_ablation/Pendulum-v0")` work without itself
    loading Gymnasium (and numpy), so the command line starts fast: if Gymnasium is already
    loaded the envs are registered at once, else as soon as anything imports it.
    """

    def find_spec(
        self,
        fullname: str,
        path: Sequence[str] | None,
        target: ModuleType | None = None,
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname != "gymnasium":
            return None
        sys.meta_path.remove(self)  # one shot: the search below must not find us again
        # Every remaining finder, not only the path finder: Gymnasium may come from a zip,
        # an editable install's own finder, or the like.
        spec = importlib.util.find_spec(fullname)
        if spec is None or spec.loader is None:
            return spec
        loader = spec.loader
        run_module = loader.exec_module

        def exec_module(module: ModuleType) -> None:
            run_module(module)
            _register()

        loader.exec_module = exec_module  # type: ignore[method-assign]
        return spec


def _register() -> None:
    from rta_ablation.envs.registration import register_envs

    register_envs()


if "gymnasium" in sys.modules:
    _register()
elif not any(isinstance(f, _RegisterWithGymnasium) for f in sys.meta_path):
    sys.meta_path.insert(0, _RegisterWithGymnasium())


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'rta_ablation' has no attribute {name!r}")


__all__ = ["RunSpec", "__version__", "register_envs", "train"]
