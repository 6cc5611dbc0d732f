"""Named task variants: sets of env parameters that read the paper's task in different ways.

The paper's text and the public code of its environments' authors differ on the docking task
(docs/reproduction.md): `literal` is the text, `act3` the reward code of the environments'
authors with normalised observations. A variant is only a set of env parameter defaults;
a run's own `env_overrides` win over it, and the resolved values are written into every
run's config.yaml.

The env classes' own parameter defaults (what `gym.make` and `make_env` build) are the
paper's text; a run's task variant, `DEFAULT_TASK_VARIANT` unless it names one, sets the
parameters it trains and evaluates under.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from rta_ablation.envs.interface import InvalidParameterError

_DOCKING_ACT3: Mapping[str, Any] = MappingProxyType(
    {
        # ACT3's reward/done code measures the speed limit from the docking region's edge.
        "speed_limit_offset": 20.0,
        # Positions in units of 100 m (ACT3's later configs), velocities in units of 0.5 m/s
        # (an inferred scale: the order of the speeds the limit allows on the approach).
        "observation_scale": (100.0, 0.5),
    }
)

TASK_VARIANTS: Mapping[str, Mapping[str, Mapping[str, Any]]] = MappingProxyType(
    {
        "literal": MappingProxyType({"pendulum": {}, "docking2d": {}, "docking3d": {}}),
        # The pendulum's task is the same in both readings.
        "act3": MappingProxyType(
            {"pendulum": {}, "docking2d": _DOCKING_ACT3, "docking3d": _DOCKING_ACT3}
        ),
    }
)
"""Variant name → env short name → env parameter defaults."""

DEFAULT_TASK_VARIANT = "act3"
"""The task variant of a run or grid that names none: the reading under which the paper's
docking results reproduce (docs/reproduction.md). `literal` stays available by name."""


def variant_overrides(variant: str, env: str) -> dict[str, Any]:
    """The env parameters of `variant` for the env `env` (a short name).

    Raises:
        InvalidParameterError: unknown variant, naming the valid ones.
    """
    if variant not in TASK_VARIANTS:
        raise InvalidParameterError(
            f"unknown task_variant {variant!r}; valid: {list(TASK_VARIANTS)}"
        )
    return {
        k: (list(v) if isinstance(v, tuple) else v)
        for k, v in TASK_VARIANTS[variant].get(env, {}).items()
    }
