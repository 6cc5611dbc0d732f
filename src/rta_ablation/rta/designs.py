"""The filter designs of the study, built from an env's dynamics and constraints per profile."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from rta_ablation.envs.docking import LinearDynamics
from rta_ablation.envs.interface import (
    AbsLimit,
    FloatArray,
    SafeControlEnv,
    SpeedLimit,
    VelocityCap,
)
from rta_ablation.envs.pendulum import PendulumDynamics
from rta_ablation.rta.asif import BARRIER_MODES, ExplicitASIF, ImplicitASIF
from rta_ablation.rta.backup import AngleFeedback, StopLQR
from rta_ablation.rta.barriers import (
    Barrier,
    BarrierSet,
    Polynomial,
    SmoothSpeedLimit,
)
from rta_ablation.rta.base import ON_INFEASIBLE, RTAConfigError, RTAFilter
from rta_ablation.rta.simplex import (
    BoxSet,
    BrakingCertificate,
    ExplicitSimplex,
    ImplicitSimplex,
    LinearClosedLoop,
)

PROFILES = ("paper", "act3")
FILTER_NAMES = ("explicit_simplex", "implicit_simplex", "explicit_asif", "implicit_asif")
ADMISSIBLE = ("design", "task")
"""What an implicit docking filter checks along its backup trajectory: its design barrier
(as the explicit filters do), or the task's own speed limit (the env's constraint)."""


@dataclass(frozen=True)
class DockingProfile:
    """The numbers that differ between the `paper` and `act3` docking designs.

    Attributes:
        slope_factor: the speed-limit slope is the env's slope times this.
        smoothing: δ of the smoothed norms ‖z‖_δ = √(‖z‖² + δ).
        offset: constant tightening of the speed limit (m/s).
        alpha_speed: strengthener of the speed limit.
        alpha_cap: strengthener of the velocity caps.
        exact_model: predict with the exact zero-order hold instead of the env's own step.
        explicit_negative_boost: explicit ASIF uses 10·α(h) − 0.01 where h < 0.
        on_infeasible: default fallback of an infeasible QP.
        implicit_admissible: default `admissible` of the implicit filters (see ADMISSIBLE).
        predict_raw: the simplex monitors predict the next state with the raw desired action
            (ACT3's monitor does; only the returned control is clipped) instead of the
            clipped one.
    """

    slope_factor: float
    smoothing: float
    offset: float
    alpha_speed: Polynomial
    alpha_cap: Polynomial
    exact_model: bool
    explicit_negative_boost: bool
    on_infeasible: str
    implicit_admissible: str
    predict_raw: bool


def docking_profile(profile: str, dim: int) -> DockingProfile:
    """The docking design numbers of `profile` (see docs/rta.md) for a `dim`-D task."""
    cap = Polynomial(0.0005, 0.001)
    if profile == "paper":
        return DockingProfile(
            1.0, 0.0, 0.0, Polynomial(0.05, 0.1), cap, False, False, "backup", "task", False
        )
    if profile == "act3":
        speed = Polynomial(0.01, 0.1) if dim == 2 else Polynomial(0.05, 0.005)
        return DockingProfile(
            1.0 if dim == 2 else 2.0,
            1e-5,
            1e-4,
            speed,
            cap,
            True,
            True,
            "passthrough",
            "design",
            True,
        )
    raise RTAConfigError(f"unknown RTA profile {profile!r}; valid profiles: {list(PROFILES)}")


def _check_params(name: str, params: Mapping[str, Any], valid: tuple[str, ...]) -> None:
    unknown = sorted(set(params) - set(valid))
    if unknown:
        raise RTAConfigError(
            f"unknown parameter(s) {unknown} for filter {name!r}; valid: {sorted(valid)}"
        )
    if "on_infeasible" in params and params["on_infeasible"] not in ON_INFEASIBLE:
        raise RTAConfigError(
            f"on_infeasible must be one of {list(ON_INFEASIBLE)}, got {params['on_infeasible']!r}"
        )
    if "barrier" in params and params["barrier"] not in BARRIER_MODES:
        raise RTAConfigError(
            f"barrier must be one of {list(BARRIER_MODES)}, got {params['barrier']!r}"
        )
    if "admissible" in params and params["admissible"] not in ADMISSIBLE:
        raise RTAConfigError(
            f"admissible must be one of {list(ADMISSIBLE)}, got {params['admissible']!r}"
        )
    for key, low in (("barrier_v0", 0.0), ("barrier_slope", 0.0), ("horizon", 0)):
        if key in params:
            value = params[key]
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            if key == "horizon":
                ok = ok and isinstance(value, int)
            if not (ok and math.isfinite(value) and value >= low):
                raise RTAConfigError(f"{key} must be a number >= {low}, got {value!r}")


def _negative_boost(h: FloatArray, alpha: FloatArray) -> FloatArray:
    return 10.0 * alpha - 0.01


def build_docking_filter(
    name: str, env: SafeControlEnv, profile: str, params: Mapping[str, Any]
) -> RTAFilter:
    """One of the four docking filters (Dunlap et al. 2021) for a linear position/velocity env.

    Parameters: `horizon` (backup steps, default 5), `on_infeasible`, `barrier`
    (explicit ASIF: continuous | discrete), `lqr_q`, `lqr_r`; the design barrier's
    `barrier_v0` (m/s) and `barrier_slope` (1/s), by default the task's ν_D and c (times the
    profile's slope factor); `admissible` (implicit filters: design | task, see ADMISSIBLE).
    """
    _check_params(
        name,
        params,
        (
            "horizon",
            "on_infeasible",
            "barrier",
            "lqr_q",
            "lqr_r",
            "barrier_v0",
            "barrier_slope",
            "admissible",
        ),
    )
    if "admissible" in params and not name.startswith("implicit_"):
        raise RTAConfigError(
            f"admissible is a parameter of the implicit filters only, not of {name!r}"
        )
    dyn = env.dynamics
    assert isinstance(dyn, LinearDynamics)
    dim = dyn.action_dim
    prof = docking_profile(profile, dim)
    speed = [c for c in env.constraints if isinstance(c, SpeedLimit)]
    caps = [c for c in env.constraints if isinstance(c, VelocityCap)]
    if len(speed) != 1:
        raise RTAConfigError("the docking filters need exactly one SpeedLimit constraint")
    s = speed[0]
    v0 = float(params.get("barrier_v0", s.v0))
    slope = float(params.get("barrier_slope", s.slope * prof.slope_factor))
    if name.startswith("implicit_") and params.get("admissible", prof.implicit_admissible) == (
        "task"
    ):
        # The task's limit v0 + c·max(d − offset, 0) as one smooth barrier: its affine piece
        # (v0 − c·offset) + c·d, equal to it wherever d ≥ offset (everywhere outside the
        # docking region, where episodes run) and stricter by ≤ c·offset inside.
        if "barrier_v0" in params or "barrier_slope" in params:
            raise RTAConfigError(
                "barrier_v0 and barrier_slope set the design barrier; with admissible 'task' "
                "the implicit filters use the task's limit (set admissible: design)"
            )
        v0, slope = s.v0 - s.slope * s.offset, s.slope
    barriers = BarrierSet(
        [
            Barrier(
                SmoothSpeedLimit(
                    s.position_index,
                    s.velocity_index,
                    v0,
                    slope,
                    prof.smoothing,
                    prof.offset,
                    name=s.name,
                ),
                prof.alpha_speed,
            )
        ]
        + [Barrier(c, prof.alpha_cap) for c in caps]
    )
    model = (
        LinearDynamics(dyn.a_c, dyn.b_c, dyn.dt, "zoh", dyn.action_low, dyn.action_high)
        if prof.exact_model
        else dyn
    )
    backup = StopLQR(
        dyn.a_c,
        dyn.b_c,
        dyn.velocity_index,
        dyn.action_low,
        dyn.action_high,
        q=float(params.get("lqr_q", 0.05)),
        r=float(params.get("lqr_r", 1000.0)),
    )
    horizon = int(params.get("horizon", 5))
    on_infeasible = params.get("on_infeasible", prof.on_infeasible)
    if name == "explicit_simplex":
        return ExplicitSimplex(model, backup, barriers, predict_raw=prof.predict_raw)
    closed_loop = LinearClosedLoop(model, model.a, model.b, backup, backup.k_full, horizon)
    if name == "implicit_simplex":
        speed_barrier = barriers.barriers[0].h
        assert isinstance(speed_barrier, SmoothSpeedLimit)
        certificate = BrakingCertificate(
            closed_loop,
            backup.k_v,
            dyn.position_index,
            dyn.velocity_index,
            speed_barrier.v0,
            speed_barrier.slope,
            speed_barrier.delta,
            speed_barrier.offset,
            min((c.v_max for c in caps), default=None),
            float(min(np.min(np.abs(dyn.action_low)), np.min(np.abs(dyn.action_high)))),
        )
        return ImplicitSimplex(
            model,
            backup,
            barriers,
            horizon,
            closed_loop=closed_loop,
            fast_check=closed_loop.unsaturated_check(barriers),
            certificate=certificate,
            predict_raw=prof.predict_raw,
        )
    if name == "explicit_asif":
        return ExplicitASIF(
            model,
            dyn.a_c,
            dyn.b_c,
            model.b,
            backup,
            barriers,
            on_infeasible,
            barrier=params.get("barrier", "continuous"),
            negative_rule=_negative_boost if prof.explicit_negative_boost else None,
        )
    if name == "implicit_asif":
        return ImplicitASIF(model, dyn.a_c, dyn.b_c, closed_loop, backup, barriers, on_infeasible)
    raise RTAConfigError(f"unknown docking filter {name!r}; valid: {list(FILTER_NAMES)}")


def build_pendulum_filter(
    name: str, env: SafeControlEnv, profile: str, params: Mapping[str, Any]
) -> RTAFilter:
    """The paper's pendulum implicit simplex (the only filter the pendulum has).

    Parameters: `horizon` (default 100), `gain` (default 32/π N·m/rad).
    """
    if name != "implicit_simplex":
        raise RTAConfigError(
            f"filter {name!r} is not defined for the pendulum; valid: ['implicit_simplex']"
        )
    if profile not in PROFILES:
        raise RTAConfigError(f"unknown RTA profile {profile!r}; valid profiles: {list(PROFILES)}")
    _check_params(name, params, ("horizon", "gain"))
    dyn = env.dynamics
    assert isinstance(dyn, PendulumDynamics)
    p = dyn.params
    limits = [c for c in env.constraints if isinstance(c, AbsLimit)]
    barriers = BarrierSet([Barrier(c, Polynomial(0.0, 0.0)) for c in limits])
    backup = AngleFeedback(float(params.get("gain", 32.0 / math.pi)), -p.max_torque, p.max_torque)
    recovered = BoxSet((p.init_theta, p.init_omega))
    horizon = int(params.get("horizon", 100))
    return ImplicitSimplex(
        dyn,
        backup,
        barriers,
        horizon,
        recovered=recovered,
        fast_check=_pendulum_check(dyn, backup, limits, recovered, horizon),
    )


def _pendulum_check(
    dyn: PendulumDynamics,
    backup: AngleFeedback,
    limits: list[AbsLimit],
    recovered: BoxSet,
    horizon: int,
) -> Callable[[FloatArray], tuple[str, ...]]:
    """The implicit simplex's backup-trajectory check on plain floats (≈20× the generic loop)."""
    theta_max, omega_max = recovered.bounds
    bounds = [(c.index, c.limit, c.name) for c in limits]
    gain, low, high = backup.gain, backup.low, backup.high

    def check(start: FloatArray) -> tuple[str, ...]:
        x = (float(start[0]), float(start[1]))
        for k in range(horizon + 1):
            if k > 0:
                u = min(max(-gain * x[0], low), high)
                x = dyn.step_scalar(x[0], x[1], u)
            bad = tuple(name for i, lim, name in bounds if abs(x[i]) > lim)
            if bad:
                return bad
            if abs(x[0]) <= theta_max and abs(x[1]) <= omega_max:
                return ()
        return ()

    return check


DesignBuilder = Callable[[str, SafeControlEnv, str, Mapping[str, Any]], RTAFilter]

DESIGNS: dict[type, DesignBuilder] = {
    LinearDynamics: build_docking_filter,
    PendulumDynamics: build_pendulum_filter,
}
"""Which builder makes the named filters for an env, by the type of its dynamics."""


def design_for(env: SafeControlEnv) -> DesignBuilder:
    """The design builder registered for the env's dynamics type."""
    for kind in type(env.dynamics).__mro__:
        if kind in DESIGNS:
            return DESIGNS[kind]
    raise RTAConfigError(
        f"no RTA design is registered for dynamics {type(env.dynamics).__name__}; register "
        "one with rta_ablation.rta.register_design (see docs/rta.md)"
    )


def register_design(dynamics_type: type, builder: DesignBuilder) -> None:
    """Make the built-in filter names available for envs whose dynamics are `dynamics_type`."""
    DESIGNS[dynamics_type] = builder
