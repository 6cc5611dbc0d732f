"""Run time assurance filters (simplex and ASIF, explicit and implicit) and their wrapper."""

from rta_ablation.rta.angle_cbf import AngleBarrier, Certificate
from rta_ablation.rta.asif import (
    INTERVENTION_TOLERANCE,
    DiscreteImplicitASIF,
    ExplicitASIF,
    ImplicitASIF,
)
from rta_ablation.rta.backup import AngleFeedback, StopLQR
from rta_ablation.rta.barriers import (
    Barrier,
    BarrierSet,
    HalfSpace,
    Polynomial,
    SmoothSpeedLimit,
)
from rta_ablation.rta.base import (
    ON_INFEASIBLE,
    OneStepPredictor,
    RTAConfigError,
    RTAFilter,
    RTAResult,
    memoryless,
    predicts,
)
from rta_ablation.rta.cap_screen import CapScreen
from rta_ablation.rta.closed_loop import BoxSet, LinearClosedLoop, NonlinearClosedLoop
from rta_ablation.rta.designs import (
    FILTER_NAMES,
    PROFILES,
    DockingProfile,
    PendulumDesign,
    docking_profile,
    pendulum_design,
    register_design,
)
from rta_ablation.rta.qp import BoxQP, box_halfspace_projection, interval_projection
from rta_ablation.rta.registry import available_filters, check_filter, make, register
from rta_ablation.rta.simplex import ExplicitSimplex, ImplicitSimplex
from rta_ablation.rta.wrapper import PredictedStep, RTAWrapper

__all__ = [
    "FILTER_NAMES",
    "INTERVENTION_TOLERANCE",
    "ON_INFEASIBLE",
    "PROFILES",
    "AngleBarrier",
    "AngleFeedback",
    "Barrier",
    "BarrierSet",
    "BoxQP",
    "BoxSet",
    "CapScreen",
    "Certificate",
    "DiscreteImplicitASIF",
    "DockingProfile",
    "ExplicitASIF",
    "ExplicitSimplex",
    "HalfSpace",
    "ImplicitASIF",
    "ImplicitSimplex",
    "LinearClosedLoop",
    "NonlinearClosedLoop",
    "OneStepPredictor",
    "PendulumDesign",
    "Polynomial",
    "PredictedStep",
    "RTAConfigError",
    "RTAFilter",
    "RTAResult",
    "RTAWrapper",
    "SmoothSpeedLimit",
    "StopLQR",
    "available_filters",
    "box_halfspace_projection",
    "check_filter",
    "docking_profile",
    "interval_projection",
    "make",
    "memoryless",
    "pendulum_design",
    "predicts",
    "register",
    "register_design",
]
