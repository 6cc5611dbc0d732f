"""The tidy row recorded for every evaluation episode, shared by training, grid and reports.

It lives at the package root, below `training/` (which writes the rows) and `experiment/`
and `report/` (which read them), and imports nothing heavy: readers of result tables need
neither torch nor stable-baselines3.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class EpisodeRow:
    """One evaluation episode.

    Attributes:
        env, algo, rta, config, seed, preset: the run it belongs to (names as in the grid
            YAML; `rta` is "none" for a run without any RTA).
        phase: "train" (periodic evaluation during training) or "final".
        timestep: environment steps of training done when the policy was frozen.
        eval_rta: the episode ran with the RTA filtering the policy's actions.
        episode: index of the episode within its evaluation (0-based).
        eval_seed: seed passed to `reset` (the shared list of evaluation seeds).
        return_: sum of every reward component the env counts in its return.
        length: steps.
        success: docking: docked; pendulum: reached the step limit safely.
        interventions: steps where the RTA intervened (0 when eval_rta is False).
        violations: steps with any constraint φ_i < 0.
        correction: mean over steps of ‖u_actual − u_desired‖₂ (0 when eval_rta is False).
        infeasible: steps where the filter's QP was infeasible and the fallback ran.
        termination_reason: success, crash, out_of_bounds, timeout, unsafe or fuel.
        worst_constraint: the smallest constraint value φ_i reached after any step (negative
            when the episode violated; its size tells a rounding-level touch from a real
            excursion).
        components: per reward component, its sum over the episode.
    """

    env: str
    algo: str
    rta: str
    config: str
    seed: int
    preset: str
    phase: str
    timestep: int
    eval_rta: bool
    episode: int
    eval_seed: int
    return_: float
    length: int
    success: bool
    interventions: int
    violations: int
    correction: float
    infeasible: int
    termination_reason: str
    worst_constraint: float = float("nan")
    components: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Flat dict for a table: `return_` becomes `return`, components `return_<name>`."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["return"] = out.pop("return_")
        for name, value in out.pop("components").items():
            out[f"return_{name}"] = value
        return out


EPISODE_COLUMNS: tuple[str, ...] = (
    "env",
    "algo",
    "rta",
    "config",
    "seed",
    "preset",
    "phase",
    "timestep",
    "eval_rta",
    "episode",
    "eval_seed",
    "return",
    "length",
    "success",
    "interventions",
    "violations",
    "correction",
    "infeasible",
    "termination_reason",
    "worst_constraint",
)
"""Columns every episode table has (plus one `return_<component>` per reward component)."""

TRAIN_EVAL_FILE = "train_eval.csv"
"""A run folder's table of the evaluations during training."""
FINAL_EVAL_FILE = "final_eval.csv"
"""A run folder's table of the final evaluation."""
PROVENANCE_FILE = "provenance.json"
"""A run folder's provenance record (written last: a run folder is finished with it)."""
