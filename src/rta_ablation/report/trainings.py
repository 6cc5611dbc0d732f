"""What each training behind a page cost: one row per training, from `collect --runs-out`."""

from __future__ import annotations

import math

import pandas as pd

from rta_ablation.report.names import display_name, ordered
from rta_ablation.report.tables import Cell, Row, Table, to_markdown

TRAINING_KEY: tuple[str, ...] = ("config", "seed", "preset", "timesteps", "started")
"""Runs that share a training (one agent evaluated with several filters) share these."""

TRAININGS_HEADER: tuple[str, ...] = (
    "configuration",
    "filter(s)",
    "seed",
    "preset",
    "steps",
    "wall (min)",
    "training (min)",
    "evaluation (min)",
    "training steps/s",
    "resumed at",
)
"""Columns of `trainings_table`."""


def training_rows(runs: pd.DataFrame, variant: str, env: str, algo: str) -> pd.DataFrame:
    """The trainings of one page slice: per training its configuration, the filter it
    trained with (or the filters it was evaluated with), seed, preset, budget, times and
    steps/s, in the paper's order of configurations, then seed."""
    part = runs[
        (runs["variant"].fillna("").astype(str) == variant)
        & (runs["env"] == env)
        & (runs["algo"] == algo)
    ]
    if part.empty:
        return part
    out = []
    for _, group in part.groupby(list(TRAINING_KEY), sort=False):
        first = group.iloc[0]
        rtas = [r for r in ordered("rta", group["rta"].unique())]
        out.append({**first.to_dict(), "filters": ", ".join(display_name("rta", r) for r in rtas)})
    frame = pd.DataFrame(out)
    configs = {c: i for i, c in enumerate(ordered("config", frame["config"].unique()))}
    frame["_order"] = frame["config"].map(configs)
    return frame.sort_values(["_order", "preset", "timesteps", "seed", "filters"]).drop(
        columns="_order"
    )


def _minutes(seconds: object) -> str:
    value = float(seconds)  # type: ignore[arg-type]
    return "–" if math.isnan(value) else f"{value / 60:.1f}"


def _resumed(value: object) -> str:
    """The steps a training resumed from, as the runs table holds them: space-separated
    text, or a number where pandas read a single resume from CSV as one ("–": none)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value) or "–"


def trainings_table(runs: pd.DataFrame, variant: str, env: str, algo: str) -> list[str]:
    """Markdown lines of `training_rows` (empty when the slice has no recorded run)."""
    rows = training_rows(runs, variant, env, algo)
    if rows.empty:
        return []
    body = []
    for r in rows.itertuples(index=False):
        resumed = _resumed(r.resumed_at)
        texts = (
            display_name("config", str(r.config)),
            str(r.filters),
            str(int(r.seed)),
            str(r.preset),
            f"{int(r.timesteps):,}",
            _minutes(r.wall_time_s),
            _minutes(r.train_time_s),
            _minutes(r.eval_time_s),
            f"{float(r.steps_per_s):.0f}",
            resumed,
        )
        body.append(Row(tuple(Cell(text=t) for t in texts)))
    table = Table(
        title="",
        label="",
        header=TRAININGS_HEADER,
        align="llrlrrrrrl",
        rows=tuple(body),
        markdown_align=True,
    )
    return to_markdown(table).split("\n")
