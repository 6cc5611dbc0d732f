"""Which evaluation reading the paper's numbers follow: the same agents' final evaluations
with deterministic and with sampled actions, each beside the paper's mean.

The paper does not say whether its final evaluations act deterministically (the policy's
mean action) or sample from the policy. Where a table holds both readings of the same
trained agents (`scripts/reevaluate_runs.py --actions sampled`), each cell and metric is
compared on the seeds evaluated both ways: the distance of each reading's mean from the
paper's, and which reading is nearer by a clear margin.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import pandas as pd

from rta_ablation.report.names import display_name
from rta_ablation.report.pages import VARIANT_COLUMN, final_rows
from rta_ablation.report.paper import PaperResults, load_paper_results
from rta_ablation.report.tables import format_number

SAMPLED_SUFFIX = "+sampled_actions"
"""What `pages.final_rows` appends to the variant of rows evaluated with sampled actions."""


class ReadingMetric(NamedTuple):
    """A metric compared between the readings: its episode column with and without the RTA,
    its name in `PaperResults`, and the distance from the paper under which a reading
    counts as matching it (`floor` plus `relative` × |paper|)."""

    label: str
    with_rta: str
    without_rta: str
    paper_metric: str
    floor: float
    relative: float = 0.05


READING_METRICS: tuple[ReadingMetric, ...] = (
    ReadingMetric("return", "return", "return", "return", floor=0.5, relative=0.0),
    ReadingMetric("success", "success", "success", "success", floor=0.02, relative=0.0),
    ReadingMetric(
        "interv. / viol.", "interventions", "violations", "interventions_violations", floor=1.0
    ),
)
"""The compared metrics: return, success, and interventions with the RTA on or violating
steps with it off. A return within 0.5 of the paper's, a success within 0.02 and a count
within 1 + 5 % count as matching (returns get no relative part: the pendulum's lie near
1,000, where 5 % would hide every difference between the readings)."""

CLEAR_MARGIN = 2.0
"""A reading is nearer only when its distance from the paper is at most 1 / CLEAR_MARGIN of
the other's; otherwise the two are `alike`."""

VERDICTS: tuple[str, ...] = ("sampled", "deterministic", "both match", "alike")
"""Outcomes of one comparison: one reading clearly nearer, both within the matching
distance, or neither clearly nearer."""

KEY: tuple[str, ...] = (VARIANT_COLUMN, "env", "algo", "rta", "config", "preset", "eval_rta")
"""A cell evaluated both ways (its variant is the deterministic rows')."""

COLUMNS: tuple[str, ...] = (
    *KEY,
    "metric",
    "seeds",
    "paper",
    "deterministic",
    "sampled",
    "verdict",
)
"""Columns of `reading_cells`."""


def verdict(paper: float, deterministic: float, sampled: float, metric: ReadingMetric) -> str:
    """The outcome of one comparison (see `VERDICTS`)."""
    near_det, near_sam = abs(deterministic - paper), abs(sampled - paper)
    tolerance = metric.floor + metric.relative * abs(paper)
    if near_det <= tolerance and near_sam <= tolerance:
        return "both match"
    if near_sam * CLEAR_MARGIN <= near_det:
        return "sampled"
    if near_det * CLEAR_MARGIN <= near_sam:
        return "deterministic"
    return "alike"


def reading_cells(table: pd.DataFrame, paper: PaperResults | None = None) -> pd.DataFrame:
    """One row per cell evaluated both ways and metric the paper reports: each reading's
    mean over the final episodes of the seeds evaluated both ways, the paper's mean and
    the verdict. Empty (with `COLUMNS`) when no cell has both readings.

    Raises:
        ReportDataError: the rows do not have the episode-row schema, or none is final.
    """
    paper = paper if paper is not None else load_paper_results()
    final = final_rows(table)
    variants = final[VARIANT_COLUMN].astype(str)
    sampled = final.loc[variants.str.endswith(SAMPLED_SUFFIX)].copy()
    deterministic = final.loc[~variants.str.endswith(SAMPLED_SUFFIX)]
    sampled[VARIANT_COLUMN] = sampled[VARIANT_COLUMN].str.removesuffix(SAMPLED_SUFFIX)
    by_key = {key: group for key, group in deterministic.groupby(list(KEY), sort=False)}
    records = []
    for key, drawn in sampled.groupby(list(KEY), sort=True):
        acted = by_key.get(key)
        if acted is None:
            continue
        seeds = sorted(set(drawn["seed"].astype(int)) & set(acted["seed"].astype(int)))
        if not seeds:
            continue
        cell = dict(zip(KEY, key, strict=True))
        eval_rta = bool(cell["eval_rta"])
        both = [part.loc[part["seed"].astype(int).isin(seeds)] for part in (acted, drawn)]
        for metric in READING_METRICS:
            found = paper.for_cell(cell, metric.paper_metric)
            column = metric.with_rta if eval_rta else metric.without_rta
            if found is None or math.isnan(found.mean):
                continue
            det, sam = (float(part[column].astype(float).mean()) for part in both)
            records.append(
                {
                    **cell,
                    "eval_rta": eval_rta,
                    "metric": metric.label,
                    "seeds": len(seeds),
                    "paper": found.mean,
                    "deterministic": det,
                    "sampled": sam,
                    "verdict": verdict(found.mean, det, sam, metric),
                }
            )
    return pd.DataFrame.from_records(records, columns=list(COLUMNS))


def readings_section(cells: pd.DataFrame, level: str = "##") -> list[str]:
    """The page's section on the readings (no lines when `cells` is empty): the verdicts
    counted per algorithm and env, then every comparison."""
    if cells.empty:
        return []
    lines = [
        f"{level} Which evaluation reading the paper's numbers follow",
        "",
        "The same agents evaluated with deterministic and with sampled actions "
        "(`scripts/reevaluate_runs.py --actions sampled`), each reading's mean over the "
        "final episodes of the seeds evaluated both ways, beside the paper's mean. A reading "
        f"is nearer when its distance from the paper's mean is at most 1/{CLEAR_MARGIN:g} of "
        "the other's; both match when both lie within "
        + ", ".join(
            f"{m.floor:g}{f' + {100 * m.relative:g} %' if m.relative else ''} ({m.label})"
            for m in READING_METRICS
        )
        + " of it; otherwise they are alike.",
        "",
        "| algorithm | env | comparisons | " + " | ".join(VERDICTS) + " |",
        "| --- | --- | --- | " + " | ".join("---" for _ in VERDICTS) + " |",
    ]
    for (algo, env), part in cells.groupby(["algo", "env"], sort=True):
        counts = part["verdict"].value_counts()
        lines.append(
            f"| {display_name('algo', str(algo))} | {display_name('env', str(env))} | "
            f"{len(part)} | " + " | ".join(str(int(counts.get(v, 0))) for v in VERDICTS) + " |"
        )
    lines += [
        "",
        "| variant | env | algorithm | configuration | filter | RTA | metric | seeds | paper "
        "| deterministic | sampled | nearer |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row in cells.to_dict("records"):
        lines.append(
            "| "
            + " | ".join(
                [
                    f"`{row[VARIANT_COLUMN]}`",
                    display_name("env", str(row["env"])),
                    display_name("algo", str(row["algo"])),
                    f"`{row['config']}`",
                    display_name("rta", str(row["rta"])),
                    "on" if row["eval_rta"] else "off",
                    str(row["metric"]),
                    str(row["seeds"]),
                    *(_number(row[c]) for c in ("paper", "deterministic", "sampled")),
                    str(row["verdict"]),
                ]
            )
            + " |"
        )
    return [*lines, ""]


def _number(value: float) -> str:
    return format_number(value, 2)
