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
from rta_ablation.rta.angle_cbf import AngleBarrier
from rta_ablation.rta.asif import BARRIER_MODES, DiscreteImplicitASIF, ExplicitASIF, ImplicitASIF
from rta_ablation.rta.backup import AngleFeedback, StopLQR
from rta_ablation.rta.barriers import (
    Barrier,
    BarrierSet,
    Polynomial,
    SmoothSpeedLimit,
)
from rta_ablation.rta.base import ON_INFEASIBLE, RTAConfigError, RTAFilter
from rta_ablation.rta.closed_loop import BoxSet, LinearClosedLoop, NonlinearClosedLoop
from rta_ablation.rta.simplex import BrakingCertificate, ExplicitSimplex, ImplicitSimplex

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


@dataclass(frozen=True)
class PendulumDesign:
    """The numbers of the pendulum filters (the same under every profile).

    Attributes:
        gain: the backup's angle gain (N·m/rad), the paper's 32/π.
        simplex_horizon: backup steps the implicit simplex simulates (the paper's 100).
        eta: η of the angle barrier rows h(x') ≥ (1 − η)·h(x) (explicit filters).
        damping: rate gain (N·m·s/rad) of the backup of the explicit filters and the
            implicit ASIF, which need a set the backup keeps invariant (docs/rta.md).
        asif_horizon: backup steps of the implicit ASIF's trajectory.
        angle_margin: the barriers keep |θ| ≤ theta_limit − angle_margin (rad), so that a
            row met to the solver's tolerance cannot cross the env's limit by rounding.
    """

    gain: float = 32.0 / math.pi
    simplex_horizon: int = 100
    eta: float = 0.21
    damping: float = 2.2
    asif_horizon: int = 20
    angle_margin: float = 1e-6


PENDULUM_PARAMS: dict[str, tuple[str, ...]] = {
    "implicit_simplex": ("horizon", "gain"),
    "explicit_simplex": ("eta", "gain", "damping"),
    "explicit_asif": ("eta", "gain", "damping", "on_infeasible", "barrier"),
    "implicit_asif": ("horizon", "eta", "gain", "damping", "on_infeasible"),
}
"""The parameters each pendulum filter takes."""


def pendulum_design(profile: str) -> PendulumDesign:
    """The pendulum design numbers of `profile` (both profiles use the same ones)."""
    if profile not in PROFILES:
        raise RTAConfigError(f"unknown RTA profile {profile!r}; valid profiles: {list(PROFILES)}")
    return PendulumDesign()


def _number(params: Mapping[str, Any], key: str, default: float, low: float, high: float) -> float:
    value = params.get(key, default)
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and low <= value < high):
        raise RTAConfigError(f"{key} must be a number in [{low}, {high}), got {value!r}")
    return float(value)


def angle_barrier(
    dyn: PendulumDynamics, limit: AbsLimit, eta: float, margin: float
) -> AngleBarrier:
    """The angle barrier of the pendulum plant `dyn` for its constraint `limit`."""
    p = dyn.params
    return AngleBarrier(
        limit=limit.limit - margin,
        eta=eta,
        dt=p.dt,
        gravity=3.0 * p.g / (2.0 * p.length),
        input_gain=3.0 / (p.mass * p.length**2),
        max_torque=p.max_torque,
        max_speed=p.max_speed,
    )


def build_pendulum_filter(
    name: str, env: SafeControlEnv, profile: str, params: Mapping[str, Any]
) -> RTAFilter:
    """One of the four pendulum filters.

    The implicit simplex is the paper's (parameters `horizon`, default 100, and `gain`,
    default 32/π N·m/rad). The explicit filters keep the invariant set C_η of the angle
    barrier (`angle_cbf`), the implicit ASIF the env's angle limit along its backup
    trajectory with C_η as terminal set; they take `eta`, `gain`, `damping`, and the ASIFs
    `on_infeasible` (the implicit ASIF also `horizon`). C_η's invariance is certified for
    the env's parameters when the filter is built (`AngleBarrier.certify`).
    """
    if name not in PENDULUM_PARAMS:
        raise RTAConfigError(f"unknown pendulum filter {name!r}; valid: {sorted(PENDULUM_PARAMS)}")
    design = pendulum_design(profile)
    _check_params(name, params, PENDULUM_PARAMS[name])
    if params.get("barrier", "discrete") != "discrete":
        raise RTAConfigError(
            "barrier must be 'discrete' for the pendulum's explicit ASIF (its plant has no "
            f"continuous linear model), got {params['barrier']!r}"
        )
    dyn = env.dynamics
    assert isinstance(dyn, PendulumDynamics)
    p = dyn.params
    limits = [c for c in env.constraints if isinstance(c, AbsLimit)]
    gain = _number(params, "gain", design.gain, 0.0, math.inf)
    if name == "implicit_simplex":
        barriers = BarrierSet([Barrier(c, Polynomial(0.0, 0.0)) for c in limits])
        backup = AngleFeedback(gain, -p.max_torque, p.max_torque)
        recovered = BoxSet((p.init_theta, p.init_omega))
        horizon = int(params.get("horizon", design.simplex_horizon))
        return ImplicitSimplex(
            dyn,
            backup,
            barriers,
            horizon,
            recovered=recovered,
            fast_check=_pendulum_check(dyn, backup, limits, recovered, horizon),
        )
    if len(limits) != 1 or limits[0].index != 0:
        raise RTAConfigError("the pendulum filters need exactly one AbsLimit on the angle θ")
    eta = _number(params, "eta", design.eta, 1e-9, 1.0)
    damping = _number(params, "damping", design.damping, 0.0, math.inf)
    cbf = angle_barrier(dyn, limits[0], eta, design.angle_margin)
    failed = cbf.certify(gain, damping, p.init_theta, p.init_omega).failures()
    if failed:
        raise RTAConfigError(
            f"with eta={eta}, gain={gain}, damping={damping} the set C_eta of filter "
            f"{name!r} is not certified invariant ({', '.join(failed)} < 0); see docs/rta.md "
            "for the conditions"
        )
    backup = AngleFeedback(gain, -p.max_torque, p.max_torque, damping=damping)
    invariant = BarrierSet([Barrier(h, Polynomial(0.0, 0.0)) for h in cbf.invariant_set()])
    on_infeasible = params.get("on_infeasible", "backup")
    if name == "explicit_simplex":
        return ExplicitSimplex(dyn, backup, invariant)
    if name == "explicit_asif":
        # α(h)·Δt = η·h: the discrete condition h(x') ≥ h(x) − min(α(h)Δt, h) is Cheng et
        # al.'s h(x') ≥ (1 − η)·h(x).
        rows = BarrierSet([Barrier(h, Polynomial(eta / p.dt, 0.0)) for h in cbf.angle_barriers()])
        _, b_u = dyn.jacobians(np.zeros(2), np.zeros(1))
        return ExplicitASIF(dyn, None, None, b_u, backup, rows, on_infeasible, barrier="discrete")
    horizon = int(params.get("horizon", design.asif_horizon))
    admissible = BarrierSet([Barrier(h, Polynomial(0.0, 0.0)) for h in cbf.angle_barriers()])
    return DiscreteImplicitASIF(
        dyn,
        NonlinearClosedLoop(dyn, backup, horizon, _pendulum_rollout(dyn, backup, horizon)),
        backup,
        admissible,
        terminal=invariant,
        on_infeasible=on_infeasible,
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


def _pendulum_rollout(
    dyn: PendulumDynamics, backup: AngleFeedback, steps: int
) -> Callable[[FloatArray], tuple[FloatArray, FloatArray]]:
    """The backup trajectory and its sensitivities on plain floats (≈10× the generic loop).

    One closed-loop step has the Jacobian [[1 + Δt·j_θ, Δt·j_ω], [j_θ, j_ω]] with
    j_θ = ∂ω'/∂θ + b·∂u/∂θ, j_ω = 1 + b·∂u/∂ω, b = ∂ω'/∂u; all of it is 0 where the speed
    clip acts, and the backup's part where the torque saturates.
    """
    p = dyn.params
    dt, k_grav, b_u = p.dt, -3.0 * p.g / (2.0 * p.length), 3.0 / (p.mass * p.length**2) * p.dt
    gain, damping, low, high = backup.gain, backup.damping, backup.low, backup.high
    assert (backup.index, backup.rate_index) == (0, 1)

    def rollout(start: FloatArray) -> tuple[FloatArray, FloatArray]:
        theta, omega = float(start[0]), float(start[1])
        s00, s01, s10, s11 = 1.0, 0.0, 0.0, 1.0
        traj, sens = [(theta, omega)], [(s00, s01, s10, s11)]
        for _ in range(steps):
            raw = -gain * theta
            if damping:
                raw -= damping * omega
            u = min(max(raw, low), high)
            pre = omega + (k_grav * math.sin(theta + math.pi) + b_u / dt * u) * dt
            if abs(pre) > p.max_speed:
                j_t, j_w = 0.0, 0.0
            else:
                j_t, j_w = k_grav * math.cos(theta + math.pi) * dt, 1.0
                if low <= raw <= high:
                    j_t, j_w = j_t - b_u * gain, j_w - b_u * damping
            a00, a01 = 1.0 + dt * j_t, dt * j_w
            s00, s01, s10, s11 = (
                a00 * s00 + a01 * s10,
                a00 * s01 + a01 * s11,
                j_t * s00 + j_w * s10,
                j_t * s01 + j_w * s11,
            )
            theta, omega = dyn.step_scalar(theta, omega, u)
            traj.append((theta, omega))
            sens.append((s00, s01, s10, s11))
        return np.array(traj), np.array(sens).reshape(-1, 2, 2)

    return rollout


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
