"""A discrete-time barrier on a pendulum's angle (Cheng et al. 2019) and its invariant set.

The plant is the pendulum's semi-implicit Euler step with |u| ≤ u_max,

    ω' = ω + Δt·(c_g·sin θ + c_u·u),    θ' = θ + Δt·ω',

and the constraint |θ| ≤ L. Cheng et al. keep it with two affine barriers on the angle,
h₊ = L − θ and h₋ = L + θ, and the discrete condition h(x') ≥ (1 − η)·h(x), which is affine in
u on this plant (θ' is). Both rows together bound the angle step: −η(L + θ) ≤ Δt·ω' ≤ η(L − θ).
So every state the condition lets the plant reach lies in

    C_η = {|θ| ≤ L,  −κ(L + θ) ≤ Δt·ω ≤ κ(L − θ)},    κ = η/(1 − η),

and `certify` checks the conditions under which C_η is invariant (docs/rta.md gives the
argument): the rows are feasible from every state of C_η, a given backup maps C_η into
itself, and an initial box lies inside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rta_ablation.rta.barriers import HalfSpace

GRID_POINTS = 20001
"""Points of the 1-D grids on which `certify` evaluates its functions of θ."""


@dataclass(frozen=True)
class Certificate:
    """Margins of the conditions that make C_η invariant; each must be ≥ 0.

    Attributes:
        feasibility: the CBF rows admit an action in the bounds from every state of C_η
            (units of Δt·ω: rad).
        speed: the speed clip cannot act in C_η (rad/s).
        saturation: the backup stays inside the torque bounds on C_η (N·m).
        backup: the backup maps C_η into itself: the smallest barrier value of C_η over the
            images of its boundary, less the interpolation error bound (rad).
        initial_set: the smallest barrier value of C_η over the initial box's corners (rad).
    """

    feasibility: float
    speed: float
    saturation: float
    backup: float
    initial_set: float

    def failures(self) -> list[str]:
        """Names of the margins below zero."""
        return [name for name, value in vars(self).items() if not value >= 0.0]


@dataclass(frozen=True)
class AngleBarrier:
    """The angle barrier of a pendulum plant and its invariant set C_η.

    Attributes:
        limit: L, the angle bound the barriers keep (rad), below π.
        eta: η in (0, 1): rows h(x') ≥ (1 − η)·h(x).
        dt: control period Δt (s).
        gravity: c_g = 3g/(2l) (1/s²).
        input_gain: c_u = 3/(m·l²) (1/(kg·m²)).
        max_torque: u_max (N·m).
        max_speed: the plant's speed clip (rad/s).
    """

    limit: float
    eta: float
    dt: float
    gravity: float
    input_gain: float
    max_torque: float
    max_speed: float

    def __post_init__(self) -> None:
        if not 0.0 < self.eta < 1.0:
            raise ValueError(f"eta must be in (0, 1), got {self.eta!r}")
        if not 0.0 < self.limit < math.pi:
            raise ValueError(f"the angle limit must be in (0, π), got {self.limit!r}")

    @property
    def kappa(self) -> float:
        """κ = η/(1 − η): the slope of C_η's speed bounds."""
        return self.eta / (1.0 - self.eta)

    def angle_barriers(self) -> tuple[HalfSpace, HalfSpace]:
        """h₊ = L − θ and h₋ = L + θ (state [θ, ω])."""
        return (
            HalfSpace((-1.0, 0.0), self.limit, "angle_upper"),
            HalfSpace((1.0, 0.0), self.limit, "angle_lower"),
        )

    def invariant_set(self) -> tuple[HalfSpace, ...]:
        """The four half-spaces of C_η: the angle barriers and the speed bounds
        κ(L − θ) − Δt·ω ≥ 0, κ(L + θ) + Δt·ω ≥ 0."""
        k, lim, dt = self.kappa, self.limit, self.dt
        return (
            *self.angle_barriers(),
            HalfSpace((-k, -dt), k * lim, "approach_upper"),
            HalfSpace((k, dt), k * lim, "approach_lower"),
        )

    def vertices(self) -> list[tuple[float, float]]:
        """The corners (θ, ω) of C_η, a parallelogram."""
        lim, w = self.limit, 2.0 * self.kappa * self.limit / self.dt
        return [(lim, 0.0), (lim, -w), (-lim, 0.0), (-lim, w)]

    def certify(
        self, gain: float, damping: float, init_theta: float, init_omega: float
    ) -> Certificate:
        """The margins of C_η's invariance for the backup u_b = clip(−gain·θ − damping·ω)
        and the initial box |θ| ≤ init_theta, |ω| ≤ init_omega."""
        lim, eta, k, dt = self.limit, self.eta, self.kappa, self.dt
        theta = np.linspace(-lim, lim, GRID_POINTS)
        step = 2.0 * lim / (GRID_POINTS - 1)
        # Feasibility. From x in C_η the free angle step is Δt·ω + Δt²·c_g·sin θ ≤
        # κ(L − θ) + Δt²·c_g·sin θ; the torque moves θ' by up to Δt²·c_u·u_max. The upper
        # row can be met when (κ − η)(L − θ) + Δt²·c_g·sin θ ≤ Δt²·c_u·u_max (the lower
        # row by symmetry); the left side has |f''| ≤ Δt²·c_g.
        a, b = dt * dt * self.gravity, dt * dt * self.input_gain * self.max_torque
        f = (k - eta) * (lim - theta) + a * np.sin(theta) - b
        feasibility = -(float(f.max()) + a * step * step / 8.0)
        speed = self.max_speed - 2.0 * k * lim / dt
        saturation = self.max_torque - max(abs(gain * t + damping * w) for t, w in self.vertices())
        # Backup invariance. For fixed θ the image's barrier values are affine in ω (the
        # backup is unsaturated), so their minimum over C_η's ω-slice is at its ends, which
        # are the two speed facets; along a facet each value is p·θ + q + r·sin θ.
        low = math.inf
        for omega in (k * (lim - theta) / dt, -k * (lim + theta) / dt):
            u = -gain * theta - damping * omega
            omega_next = omega + dt * (self.gravity * np.sin(theta) + self.input_gain * u)
            theta_next = theta + dt * omega_next
            for h in self.invariant_set():
                w_theta, w_omega = h.weights
                values = h.offset + w_theta * theta_next + w_omega * omega_next
                curvature = (abs(w_theta) * dt + abs(w_omega)) * dt * self.gravity
                low = min(low, float(values.min()) - curvature * step * step / 8.0)
        corners = np.array(
            [[s * init_theta, r * init_omega] for s in (-1.0, 1.0) for r in (-1.0, 1.0)]
        )
        initial = min(float(h.batch(corners).min()) for h in self.invariant_set())
        return Certificate(feasibility, speed, saturation, low, initial)
