"""Environments of the study and the RTA-facing interface they share."""

from rta_ablation.envs.docking import (
    Docking2DEnv,
    Docking3DEnv,
    DockingEnv,
    DockingParams,
    LinearDynamics,
    cwh_continuous,
    discretize,
)
from rta_ablation.envs.interface import (
    INTERVENTION_TERM,
    TERMINATION_REASONS,
    AbsLimit,
    Constraint,
    Dynamics,
    InvalidActionError,
    InvalidParameterError,
    MissingInterfaceError,
    RewardTerm,
    SafeControlEnv,
    SpeedLimit,
    VelocityCap,
    as_safe_env,
    constraint_values,
)
from rta_ablation.envs.pendulum import PendulumDynamics, PendulumEnv, PendulumParams, wrap_angle
from rta_ablation.envs.registration import (
    ENV_IDS,
    UnknownEnvError,
    env_name,
    make_env,
    register_envs,
)
from rta_ablation.envs.variants import TASK_VARIANTS, variant_overrides
from rta_ablation.envs.wrappers import ScaleObservation, docking_scale

__all__ = [
    "ENV_IDS",
    "INTERVENTION_TERM",
    "TASK_VARIANTS",
    "TERMINATION_REASONS",
    "AbsLimit",
    "Constraint",
    "Docking2DEnv",
    "Docking3DEnv",
    "DockingEnv",
    "DockingParams",
    "Dynamics",
    "InvalidActionError",
    "InvalidParameterError",
    "LinearDynamics",
    "MissingInterfaceError",
    "PendulumDynamics",
    "PendulumEnv",
    "PendulumParams",
    "RewardTerm",
    "SafeControlEnv",
    "ScaleObservation",
    "SpeedLimit",
    "UnknownEnvError",
    "VelocityCap",
    "as_safe_env",
    "constraint_values",
    "cwh_continuous",
    "discretize",
    "docking_scale",
    "env_name",
    "make_env",
    "register_envs",
    "variant_overrides",
    "wrap_angle",
]
