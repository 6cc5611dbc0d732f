"""Canonical order and display names of envs, algorithms, RTA approaches and configurations."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

ENV_ORDER: tuple[str, ...] = ("pendulum", "docking2d", "docking3d")
ALGO_ORDER: tuple[str, ...] = ("ppo", "sac")
RTA_ORDER: tuple[str, ...] = (
    "explicit_simplex",
    "explicit_asif",
    "implicit_simplex",
    "implicit_asif",
    "none",
)
REPRODUCTION_RTA_ORDER: tuple[str, ...] = (
    "explicit_simplex",
    "implicit_simplex",
    "explicit_asif",
    "implicit_asif",
    "none",
)
"""The RTA approaches in the reproduction page's order: simplex before ASIF, explicit before
implicit (the paper's `RTA_ORDER` puts both explicit filters first)."""
CONFIG_ORDER: tuple[str, ...] = (
    "baseline",
    "baseline_punishment",
    "rta_no_punishment",
    "rta_punishment",
    "rta_corrected_action",
    "nsa",
)

TRAINED_WITH_RTA: frozenset[str] = frozenset(
    {"rta_no_punishment", "rta_punishment", "rta_corrected_action", "nsa"}
)
"""Configurations whose training runs with the RTA filtering actions (training.md)."""

PUNISHING_CONFIGS: frozenset[str] = frozenset({"baseline_punishment", "rta_punishment"})
"""Configurations that add safety components to the learning reward: those a punishment
level (`punishment_scale`) applies to."""

_DISPLAY: dict[str, dict[str, str]] = {
    "env": {
        "pendulum": "Pendulum",
        "docking2d": "2D Spacecraft Docking",
        "docking3d": "3D Spacecraft Docking",
    },
    "algo": {"ppo": "PPO", "sac": "SAC"},
    "rta": {
        "explicit_simplex": "Explicit Simplex",
        "explicit_asif": "Explicit ASIF",
        "implicit_simplex": "Implicit Simplex",
        "implicit_asif": "Implicit ASIF",
        "none": "No RTA",
    },
    "config": {
        "baseline": "baseline",
        "baseline_punishment": "baseline punishment",
        "rta_no_punishment": "RTA no punishment",
        "rta_punishment": "RTA punishment",
        "rta_corrected_action": "RTA Corrected Action",
        "nsa": "NSA",
    },
    "noise": {"none": "nominal"},
}

_ORDER: dict[str, tuple[str, ...]] = {
    "env": ENV_ORDER,
    "algo": ALGO_ORDER,
    "rta": RTA_ORDER,
    "config": CONFIG_ORDER,
    "noise": ("none",),
}


def display_name(kind: str, name: str) -> str:
    """The paper's spelling of a short name (`docking2d` → "2D Spacecraft Docking").

    Args:
        kind: one of "env", "algo", "rta", "config", "noise".
        name: the short name used in the grid and in the rows.

    Returns:
        The display name; an unknown name is shown with underscores as spaces.
    """
    return _DISPLAY[kind].get(name, name.replace("_", " "))


def ordered(kind: str, names: Iterable[str]) -> list[str]:
    """Distinct names in the paper's order; unknown names follow, alphabetically.

    Args:
        kind: one of "env", "algo", "rta", "config", "noise".
        names: names to sort (duplicates are dropped).
    """
    order = _ORDER[kind]
    return sorted(set(names), key=lambda name: rank(order, name))


def rank(order: Sequence[str], name: str) -> tuple[int, str]:
    """Sort key of a name: its place in `order`, unknown names after it, alphabetically."""
    return (order.index(name) if name in order else len(order), name)


def trained_with_rta(config: str) -> bool:
    """Whether a configuration trains with the RTA active (so it could learn to depend on it)."""
    return config in TRAINED_WITH_RTA
