"""rta-ablation: how run time assurance filters change the training of RL agents."""

from __future__ import annotations

from typing import Any

from rta_ablation.envs.registration import register_envs

__version__ = "0.1.0"

register_envs()

_LAZY = {"train": "rta_ablation.training", "RunSpec": "rta_ablation.training"}
"""Exported names whose modules load torch and stable-baselines3: imported on first use."""


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'rta_ablation' has no attribute {name!r}")


__all__ = ["RunSpec", "__version__", "register_envs", "train"]
