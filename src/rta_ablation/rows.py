"""The tidy row of every evaluation episode and its CSV form, for training, grid and reports.

It lives at the package root, below `training/` (which writes the rows) and `experiment/`
and `report/` (which read them), and imports nothing heavy: readers of result tables need
neither torch nor stable-baselines3.
"""

from __future__ import annotations

import csv
import dataclasses
import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

NOMINAL_NOISE = "none"
"""The `noise` label of an episode evaluated without noise, on the nominal plant."""

FACTOR_PREFIX = "factor_"
"""Prefix of a noise table's columns holding the factor on one plant parameter."""

DETERMINISTIC_ACTIONS = "deterministic"
"""The `actions` label of an episode whose policy acted with its distribution's mode (SB3's
`predict(deterministic=True)`): the default evaluation."""
SAMPLED_ACTIONS = "sampled"
"""The `actions` label of an episode whose policy acted with actions drawn from its
distribution, with noise seeded by the episode's reset seed (see `training.evaluation`)."""
ACTION_MODES: tuple[str, ...] = (DETERMINISTIC_ACTIONS, SAMPLED_ACTIONS)
"""The values of `evaluation.actions` and of the rows' `actions` column."""
ACTIONS_COLUMN = "actions"
"""Column of a table that holds rows evaluated with sampled actions: every row's mode. A
table without it holds deterministic rows only (every table written before the setting)."""


@dataclass(frozen=True)
class NoiseLevel:
    """The noise setting an episode was evaluated under (its table's noise columns).

    Attributes:
        label: the setting's name (column `noise`).
        seed: the noise seed (`noise_seed`).
        obs_std: standard deviation of the observation noise, in observation units; the
            largest component's when the components differ (`obs_std`).
        action_std: standard deviation of the actuation noise, in action units; the largest
            component's when they differ (`action_std`).
        factors: plant parameter → factor on its nominal value (`factor_<parameter>`; 1 for
            a parameter the setting leaves nominal).
    """

    label: str
    seed: int = 0
    obs_std: float = 0.0
    action_std: float = 0.0
    factors: dict[str, float] = field(default_factory=dict)

    def columns(self) -> dict[str, Any]:
        """The setting's columns of an episode table."""
        out: dict[str, Any] = {
            "noise": self.label,
            "noise_seed": self.seed,
            "obs_std": self.obs_std,
            "action_std": self.action_std,
        }
        out.update({f"{FACTOR_PREFIX}{k}": v for k, v in sorted(self.factors.items())})
        return out


NOISE_COLUMNS: tuple[str, ...] = ("noise", "noise_seed", "obs_std", "action_std")
"""Columns a table of episodes evaluated under noise adds after `EPISODE_COLUMNS` (then one
`factor_<parameter>` per perturbed plant parameter); tables without noise have none of them."""

NOMINAL_VALUES: dict[str, Any] = NoiseLevel(NOMINAL_NOISE).columns()
"""The noise columns' values of an episode without noise; a factor column's is 1."""


def fill_nominal_noise(table: Any) -> Any:
    """A pandas table of episode rows with the noise columns' gaps (rows of tables without
    noise, concatenated with tables under noise) filled with the nominal values; a table
    without a `noise` column is returned as it is."""
    if "noise" not in table.columns:
        return table
    values = {
        **{c: v for c, v in NOMINAL_VALUES.items() if c in table.columns},
        **{c: 1.0 for c in table.columns if str(c).startswith(FACTOR_PREFIX)},
    }
    out = table.fillna(value=values)
    if "noise_seed" in out.columns:
        out["noise_seed"] = out["noise_seed"].astype("int64")
    out["noise"] = out["noise"].astype(str)
    return out


def fill_actions(table: Any) -> Any:
    """A pandas table of episode rows with the `actions` column's gaps (rows of tables
    without sampled rows, concatenated with tables with them) filled as deterministic; a
    table without the column is returned as it is."""
    if ACTIONS_COLUMN not in table.columns:
        return table
    out = table.copy()
    out[ACTIONS_COLUMN] = out[ACTIONS_COLUMN].fillna(DETERMINISTIC_ACTIONS).astype(str)
    return out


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
        noise: the noise setting of the episode; None for the nominal evaluation (whose
            tables have no noise columns).
        actions: how the policy acted, one of `ACTION_MODES`; a table gets the `actions`
            column when any of its rows is not deterministic.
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
    noise: NoiseLevel | None = None
    actions: str = DETERMINISTIC_ACTIONS

    def to_dict(self) -> dict[str, Any]:
        """Flat dict for a table: `return_` becomes `return`, components `return_<name>`,
        a noise setting its `NoiseLevel.columns`, and sampled actions the `actions`
        column (a deterministic row has none: tables of deterministic rows keep their
        columns)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["return"] = out.pop("return_")
        if out[ACTIONS_COLUMN] == DETERMINISTIC_ACTIONS:
            del out[ACTIONS_COLUMN]
        noise = out.pop("noise")
        if noise is not None:
            out.update(noise.columns())
        for name, value in out.pop("components").items():
            out[f"return_{name}"] = value
        return out


EXPERIMENT_KEY: tuple[str, ...] = ("env", "algo", "rta", "config")
"""Columns naming an episode's experiment: env × algorithm × RTA approach × configuration."""

RUN_KEY: tuple[str, ...] = (*EXPERIMENT_KEY, "seed", "preset")
"""Columns naming the run an episode belongs to: its experiment, training seed and preset."""

EPISODE_KEY: tuple[str, ...] = (*RUN_KEY, "phase", "timestep", "eval_rta", "episode")
"""Columns that identify one evaluation episode of a run."""

EPISODE_METRICS: tuple[str, ...] = (
    "return",
    "length",
    "success",
    "interventions",
    "violations",
    "correction",
)
"""The per-episode metrics a report summarises."""

EPISODE_COLUMNS: tuple[str, ...] = (
    *EPISODE_KEY,
    "eval_seed",
    *EPISODE_METRICS,
    "infeasible",
    "termination_reason",
    "worst_constraint",
)
"""Columns every episode table has (plus one `return_<component>` per reward component)."""

TRAIN_EVAL_FILE = "train_eval.csv"
"""A run folder's table of the evaluations during training."""
FINAL_EVAL_FILE = "final_eval.csv"
"""A run folder's table of the final evaluation."""
NOISE_EVAL_FILE = "noise_eval.csv"
"""A run folder's table of the final evaluation under its `evaluation.noise` settings."""
NOISE_EVAL_GLOB = "noise_eval*.csv"
"""The names of a run folder's tables under noise (`rta-ablate evaluate --noise` can add
more, e.g. `noise_eval_sensors.csv`)."""
PROVENANCE_FILE = "provenance.json"
"""A run folder's provenance record (written last: a run folder is finished with it)."""


def row_columns(
    components: Sequence[str], factors: Sequence[str] | None = None, actions: bool = False
) -> list[str]:
    """CSV columns of an episode table with these reward components; with the noise
    columns and these perturbed parameters' factor columns when `factors` is given, and
    the `actions` column (after the episode columns) when `actions` is true."""
    noise = [] if factors is None else [*NOISE_COLUMNS, *(FACTOR_PREFIX + f for f in factors)]
    mode = [ACTIONS_COLUMN] if actions else []
    return [*EPISODE_COLUMNS, *mode, *noise, *(f"return_{name}" for name in components)]


def rows_to_csv(rows: Sequence[EpisodeRow], components: Sequence[str]) -> str:
    """CSV text of episode rows (floats written exactly, as `repr`).

    Rows evaluated under noise add the noise columns (a nominal row among them gets the
    nominal values, a parameter a setting leaves alone the factor 1). A table with any row
    evaluated with sampled actions gets the `actions` column, for every row."""
    levels = [r.noise for r in rows if r.noise is not None]
    factors = sorted({name for level in levels for name in level.factors}) if levels else None
    nominal = {**NOMINAL_VALUES, **{FACTOR_PREFIX + f: 1.0 for f in factors or ()}}
    actions = any(r.actions != DETERMINISTIC_ACTIONS for r in rows)
    buffer = io.StringIO()
    writer = csv.DictWriter(
        buffer, fieldnames=row_columns(components, factors, actions), lineterminator="\n"
    )
    writer.writeheader()
    for row in rows:
        data = row.to_dict()
        if factors is not None:
            data = {**nominal, **data}
        if actions:
            data[ACTIONS_COLUMN] = row.actions
        writer.writerow(data)
    return buffer.getvalue()


def write_rows(path: Path, rows: Sequence[EpisodeRow], components: Sequence[str]) -> None:
    """Write episode rows as CSV."""
    path.write_text(rows_to_csv(rows, components), encoding="utf-8")
