"""The reproduction page: our final-evaluation cells beside the paper's, from one episode table."""

from __future__ import annotations

import math
import os
import shlex
from collections.abc import Mapping, Sequence
from itertools import combinations
from pathlib import Path
from typing import Any, NamedTuple

import pandas as pd

from rta_ablation.report.estimators import Bootstrap, mean_statistic
from rta_ablation.report.load import read_table
from rta_ablation.report.names import (
    ALGO_ORDER,
    CONFIG_ORDER,
    ENV_ORDER,
    REPRODUCTION_RTA_ORDER,
    display_name,
    rank,
    trained_with_rta,
)
from rta_ablation.report.pages import (
    REPORT_COMMAND,
    VARIANT_COLUMN,
    file_sha256,
    final_rows,
    generated_footer,
    phase_rows,
    write_page,
)
from rta_ablation.report.paper import PaperResults, load_paper_results
from rta_ablation.report.readings import reading_cells, readings_section
from rta_ablation.report.tables import Cell, Row, Table, to_markdown
from rta_ablation.report.trainings import trainings_table
from rta_ablation.user_code import file_label

PAGE = "reproduction"
"""The page's sub-command of `rta-ablate report`."""

DEFAULT_OUT = "docs/reproduction.md"
"""Where the page is written unless told otherwise."""

DEFAULT_REPS = 2000
"""Bootstrap resamples per cell and metric."""

CONFIDENCE = 0.95
"""Coverage of the page's intervals."""

MARK = "†"
"""Marks a paper mean outside our interval."""

SEPARATED_MARK = "‡"
"""Marks a filter contrast whose interval excludes 0."""

_CONTRAST_LABELS: dict[str, str] = {
    "interventions": "Δ interventions",
    "correction": "Δ correction",
    "return": "Δ return",
    "violations": "Δ violations (RTA on)",
}

CELL_COLUMNS: tuple[str, ...] = (
    VARIANT_COLUMN,
    "env",
    "algo",
    "rta",
    "config",
    "preset",
    "budget",
    "eval_rta",
)
"""One page row: a run configuration (preset and training budget) evaluated with or without
its RTA. `budget` is the final rows' `timestep`: runs of different budgets never pool."""

DIGITS: dict[str, int] = {
    "return": 2,
    "success": 2,
    "length": 1,
    "interventions": 1,
    "violations": 1,
    "correction": 2,
}
"""Decimals of each metric on the page."""


class PageColumn(NamedTuple):
    """One metric column of the page.

    Attributes:
        label: column header.
        with_rta: episode column shown for cells evaluated with the RTA (None: blank).
        without_rta: episode column shown for cells evaluated without it (None: blank).
        paper_metric: the metric's name in `PaperResults`.
    """

    label: str
    with_rta: str | None
    without_rta: str | None
    paper_metric: str

    def metric(self, eval_rta: bool) -> str | None:
        """The episode column this page column shows for one evaluation mode."""
        return self.with_rta if eval_rta else self.without_rta


PAGE_COLUMNS: tuple[PageColumn, ...] = (
    PageColumn("return", "return", "return", "return"),
    PageColumn("success", "success", "success", "success"),
    PageColumn("length", "length", "length", "length"),
    PageColumn("interv. / viol.", "interventions", "violations", "interventions_violations"),
    PageColumn("correction", "correction", None, "correction"),
)
"""Metric columns in page order; interventions with the RTA on, violating steps with it off."""

RESULT_COLUMNS: tuple[str, ...] = (
    *CELL_COLUMNS,
    "metric",
    "n_seeds",
    "seeds",
    "n_episodes",
    "mean",
    "lower",
    "upper",
    "paper",
    "outside",
)
"""Columns of `reproduction_cells`."""

CONTRAST_METRICS: tuple[str, ...] = ("interventions", "correction", "return", "violations")
"""Metrics compared between two filters on the same agents (all with the RTA on)."""

CONTRAST_KEY: tuple[str, ...] = (VARIANT_COLUMN, "env", "algo", "config", "preset", "budget")
"""Agents of one contrast group: one training per seed, evaluated with several filters."""

CONTRAST_COLUMNS: tuple[str, ...] = (
    *CONTRAST_KEY,
    "rta_a",
    "rta_b",
    "metric",
    "n_seeds",
    "seeds",
    "n_pairs",
    "difference",
    "lower",
    "upper",
    "separated",
)
"""Columns of `filter_contrasts`."""


def reproduction_cells(
    table: pd.DataFrame,
    *,
    paper: PaperResults | None = None,
    reps: int = DEFAULT_REPS,
    seed: int = 0,
    confidence: float = CONFIDENCE,
) -> pd.DataFrame:
    """Our value, its bootstrap interval and the paper's value for every cell and metric.

    Only rows with phase "final" count. A cell is (variant, env, algo, rta, config, preset,
    eval_rta). `mean` pools every final episode of every seed (the paper's convention);
    `lower`/`upper` are the percentile bootstrap interval over seeds: seeds are resampled with
    replacement and each resample's statistic is the mean of the per-seed means (NaN with
    fewer than 2 seeds). Each cell and metric draws from its own stream
    (`rng_for(seed, "reproduction", metric, *cell)`), so adding cells changes no interval.
    Metrics: return, success, length, interventions and correction with the RTA on; return,
    success, length and violations with it off.

    Args:
        table: episode rows (any phase; extra columns are ignored).
        paper: the paper's values; the shipped reference table by default.
        reps: bootstrap resamples.
        seed: bootstrap seed.
        confidence: interval coverage.

    Returns:
        One row per cell and metric with `RESULT_COLUMNS`, in page order: `seeds` lists the
        seeds ("1, 2, 3"), `budget` is the training steps of the cell's runs (the `timestep`
        of their final rows), `paper` the paper's mean (NaN where it has none) and `outside`
        whether it lies outside [lower, upper].

    Raises:
        ReportDataError: the rows do not have the episode-row schema, or none is final.
    """
    paper = paper if paper is not None else load_paper_results()
    final = final_rows(table).sort_values(["seed", "episode"], kind="stable")
    boot = Bootstrap(seed, reps, confidence)
    final = final.assign(budget=final["timestep"].astype(int))
    records = []
    for key, group in final.groupby(list(CELL_COLUMNS), sort=False):
        cell = dict(zip(CELL_COLUMNS, key, strict=True))
        eval_rta = bool(cell["eval_rta"])
        seeds = sorted(int(s) for s in group["seed"].unique())
        for column in PAGE_COLUMNS:
            metric = column.metric(eval_rta)
            if metric is None:
                continue
            per_seed = group.groupby("seed")[metric].mean().dropna().to_numpy(dtype=float)
            interval = boot.interval(per_seed, mean_statistic, "reproduction", metric, *key)
            found = paper.for_cell(cell, column.paper_metric)
            paper_mean = found.mean if found is not None else math.nan
            bounded = not (math.isnan(interval.lower) or math.isnan(interval.upper))
            records.append(
                {
                    **cell,
                    "eval_rta": eval_rta,
                    "metric": metric,
                    "n_seeds": len(seeds),
                    "seeds": ", ".join(str(s) for s in seeds),
                    "n_episodes": len(group),
                    "mean": float(group[metric].mean()),
                    "lower": interval.lower,
                    "upper": interval.upper,
                    "paper": paper_mean,
                    "outside": bool(
                        bounded and not math.isnan(paper_mean) and not interval.contains(paper_mean)
                    ),
                }
            )
    records.sort(key=_page_order)
    return pd.DataFrame.from_records(records, columns=list(RESULT_COLUMNS))


def filter_contrasts(
    table: pd.DataFrame,
    *,
    reps: int = DEFAULT_REPS,
    seed: int = 0,
    confidence: float = CONFIDENCE,
) -> pd.DataFrame:
    """Paired differences between filters that evaluated the same agents.

    A configuration that trains without the RTA (`baseline`, `baseline_punishment`) trains
    one agent per seed whatever filter its runs name, and each run evaluates that agent with
    its own filter on the same initial states (`eval_seed`). Comparing two filters on those
    agents removes the spread between agents, which dominates the seed intervals of
    `reproduction_cells`. For filters A and B, each seed contributes the differences A − B
    of its final RTA-on episodes paired by `eval_seed` (by `episode` without that column);
    the estimate is the mean over seeds of their mean difference, with a two-stage
    bootstrap interval (`nested_bootstrap_ci`: seeds, then episode pairs within each seed;
    stream `rng_for(seed, "contrast", metric, *key, A, B)`). `separated` is True when the
    interval excludes 0. Configurations trained with the RTA have a different agent per
    filter and are left out.

    Args:
        table: episode rows (any phase; extra columns are ignored).
        reps: bootstrap resamples.
        seed: bootstrap seed.
        confidence: interval coverage.

    Returns:
        One row per group, filter pair (in page order, A before B) and metric with
        `CONTRAST_COLUMNS`; no rows where no group has two filters.

    Raises:
        ReportDataError: the rows do not have the episode-row schema, or none is final.
    """
    final = final_rows(table)
    final = final.assign(budget=final["timestep"].astype(int))
    shared = ~final["config"].astype(str).map(trained_with_rta).astype(bool)
    on = final.loc[final["eval_rta"].astype(bool) & (final["rta"] != "none") & shared]
    pair_on = "eval_seed" if "eval_seed" in on.columns else "episode"
    boot = Bootstrap(seed, reps, confidence)
    records = []
    for key, group in on.groupby(list(CONTRAST_KEY), sort=False):
        rtas = sorted(
            {str(r) for r in group["rta"]}, key=lambda name: rank(REPRODUCTION_RTA_ORDER, name)
        )
        by_rta = {
            rta: group.loc[group["rta"] == rta, ["seed", pair_on, *CONTRAST_METRICS]]
            for rta in rtas
        }
        for rta_a, rta_b in combinations(rtas, 2):
            pairs = by_rta[rta_a].merge(by_rta[rta_b], on=["seed", pair_on], suffixes=("_a", "_b"))
            if pairs.empty:
                continue
            seeds = sorted(int(s) for s in pairs["seed"].unique())
            for metric in CONTRAST_METRICS:
                diff = pairs[f"{metric}_a"] - pairs[f"{metric}_b"]
                per_seed = [diff[pairs["seed"] == s].dropna().to_numpy(float) for s in seeds]
                interval = boot.nested(per_seed, "contrast", metric, *key, rta_a, rta_b)
                bounded = not (math.isnan(interval.lower) or math.isnan(interval.upper))
                records.append(
                    {
                        **dict(zip(CONTRAST_KEY, key, strict=True)),
                        "rta_a": rta_a,
                        "rta_b": rta_b,
                        "metric": metric,
                        "n_seeds": len(seeds),
                        "seeds": ", ".join(str(s) for s in seeds),
                        "n_pairs": int(diff.notna().sum()),
                        "difference": interval.point,
                        "lower": interval.lower,
                        "upper": interval.upper,
                        "separated": bool(bounded and not interval.contains(0.0)),
                    }
                )
    records.sort(key=_contrast_order)
    return pd.DataFrame.from_records(records, columns=list(CONTRAST_COLUMNS))


class CurveFigure(NamedTuple):
    """One training-curve figure of the page.

    Attributes:
        variant, env, algo: the page slice it belongs to.
        rta: the RTA approach of its runs.
        preset: their training preset.
        budget: their training steps.
        path: where the PNG was written.
    """

    variant: str
    env: str
    algo: str
    rta: str
    preset: str
    budget: int
    path: Path


def write_training_figures(table: pd.DataFrame, out_dir: str | Path) -> list[CurveFigure]:
    """Training curves (the paper's 4-panel figure) of each slice's longest runs, as PNG.

    For every (variant, env, algo) slice, the runs of the largest training budget are drawn,
    one figure per RTA approach and preset: return and success of the periodic evaluations,
    with and without the RTA, one curve per configuration (mean over seeds, 95% t band;
    `curves.training_curves`) and a thin dashed curve per seed. Runs of shorter budgets
    (screens) are left out: their evaluation schedules differ.

    Args:
        table: episode rows with "train" and "final" phases (runs without periodic rows are
            skipped).
        out_dir: folder for the PNG files (created).

    Returns:
        The figures written, in page order.
    """
    from rta_ablation.report.curves import training_curves
    from rta_ablation.report.figures import overlay_seed_curves, plot_training_curves, save_png

    final = phase_rows(table, "final")
    train = phase_rows(table, "train")
    if final.empty or train.empty or "run" not in final.columns:
        return []
    budget = final.groupby([VARIANT_COLUMN, "run"])["timestep"].max().rename("budget")
    train = train.join(budget, on=[VARIANT_COLUMN, "run"], how="inner")
    out = Path(out_dir)
    written = []
    for (variant, env, algo), part in train.groupby([VARIANT_COLUMN, "env", "algo"]):
        longest = part.loc[part["budget"] == part["budget"].max()]
        for (rta, preset), runs in longest.groupby(["rta", "preset"]):
            curves = training_curves(runs)
            fig = plot_training_curves(curves, str(env), str(rta), str(algo))
            overlay_seed_curves(fig, runs)
            top = int(runs["budget"].iloc[0])
            fig.suptitle(
                f"{display_name('algo', str(algo))}, {display_name('env', str(env))}, "
                f"{display_name('rta', str(rta))}: {variant or 'runs'}, {preset}, "
                f"{top:,} steps (mean over seeds with 95% CI; dashed: each seed)",
                fontsize=10,
            )
            name = file_label(f"{variant}_{env}_{algo}_{rta}_{preset}_{top}") + ".png"
            written.append(
                CurveFigure(
                    str(variant), str(env), str(algo), str(rta), str(preset), top, out / name
                )
            )
            save_png(fig, out / name)
    written.sort(
        key=lambda f: (
            f.variant,
            rank(ENV_ORDER, f.env),
            rank(ALGO_ORDER, f.algo),
            rank(REPRODUCTION_RTA_ORDER, f.rta),
            f.preset,
        )
    )
    return written


def build_reproduction_page(
    table: pd.DataFrame,
    *,
    source_name: str,
    source_sha256: str,
    preamble: str = "",
    reps: int = DEFAULT_REPS,
    seed: int = 0,
    out_name: str = DEFAULT_OUT,
    preamble_name: str | None = None,
    paper: PaperResults | None = None,
    figures: Sequence[CurveFigure] = (),
    figures_name: str | None = None,
    runs: pd.DataFrame | None = None,
    runs_name: str | None = None,
) -> str:
    """The Markdown reproduction page: one table per (variant, env, algo) slice of the rows,
    after a section comparing the two evaluation readings where the rows hold both
    (`readings`).

    The same inputs give the same bytes: nothing depends on the clock, the machine or the
    order of the table's rows beyond that of episodes with equal seed and index.

    Args:
        table: episode rows (see `reproduction_cells`).
        source_name: the input table's path as the footer's command names it.
        source_sha256: hex sha256 of the input file (`file_sha256`).
        preamble: Markdown inserted after the title (hand-written discussion).
        reps: bootstrap resamples.
        seed: bootstrap seed.
        out_name: the page's path in the footer's command.
        preamble_name: the preamble file in the footer's command (None: no `--preamble`).
        paper: the paper's values; the shipped reference table by default.
        figures: training-curve figures to show under their slices (`write_training_figures`).
        figures_name: the figures folder in the footer's command (`--figures`).
        runs: one row per run (`rta-ablate collect --runs-out`): each slice then lists its
            trainings' wall time and steps/s.
        runs_name: that table's path in the footer's command (`--runs`).

    Returns:
        The page, ending with one newline.

    Raises:
        ReportDataError: the rows do not have the episode-row schema, or none is final.
    """
    cells = reproduction_cells(table, paper=paper, reps=reps, seed=seed)
    contrasts = filter_contrasts(table, reps=reps, seed=seed)
    lines = ["# Reproduction: our final evaluations beside the paper's", ""]
    if preamble.strip():
        lines += [preamble.strip("\n").rstrip(), ""]
    lines += _legend(reps, seed)
    lines += readings_section(reading_cells(table, paper=paper))
    variants = list(dict.fromkeys(cells[VARIANT_COLUMN]))
    named = variants != [""]
    for variant in variants:
        in_variant = cells.loc[cells[VARIANT_COLUMN] == variant]
        if named:
            title = f"`{variant}`" if variant else "(unnamed)"
            lines += [f"## Variant {title}", ""]
        for (env, algo), part in in_variant.groupby(["env", "algo"], sort=False):
            level = "###" if named else "##"
            heading = f"{display_name('env', str(env))}, {display_name('algo', str(algo))}"
            lines += [f"{level} {heading}", ""]
            lines += _slice_table(part)
            paired = contrasts.loc[
                (contrasts[VARIANT_COLUMN] == variant)
                & (contrasts["env"] == env)
                & (contrasts["algo"] == algo)
            ]
            if not paired.empty:
                lines += [f"{level}# {heading}: filters compared on the same agents", ""]
                lines += _contrast_table(paired)
            costs = [] if runs is None else trainings_table(runs, variant, str(env), str(algo))
            if costs:
                lines += [f"{level}# {heading}: the trainings", "", *costs]
            shown = [
                f for f in figures if (f.variant, f.env, f.algo) == (variant, str(env), str(algo))
            ]
            for figure in shown:
                link = Path(os.path.relpath(figure.path, Path(out_name).parent)).as_posix()
                caption = (
                    f"Training curves, {display_name('rta', figure.rta)}, {figure.preset}, "
                    f"{figure.budget:,} steps"
                )
                lines += [f"![{caption}]({link})", ""]
    command = regenerate_command(
        source_name, out_name, preamble_name, reps, seed, figures_name, runs_name
    )
    lines += generated_footer(source_name, source_sha256, command)
    return "\n".join(lines) + "\n"


def regenerate_command(
    source_name: str,
    out_name: str = DEFAULT_OUT,
    preamble_name: str | None = None,
    reps: int = DEFAULT_REPS,
    seed: int = 0,
    figures_name: str | None = None,
    runs_name: str | None = None,
) -> str:
    """The command line that writes the page again (default options left out)."""
    parts = [*REPORT_COMMAND.split(), PAGE, source_name, "--out", out_name]
    if preamble_name is not None:
        parts += ["--preamble", preamble_name]
    if figures_name is not None:
        parts += ["--figures", figures_name]
    if runs_name is not None:
        parts += ["--runs", runs_name]
    if reps != DEFAULT_REPS:
        parts += ["--reps", str(reps)]
    if seed != 0:
        parts += ["--seed", str(seed)]
    return " ".join(shlex.quote(p) for p in parts)


def write_reproduction_page(
    source: str,
    out: str = DEFAULT_OUT,
    *,
    preamble: str | None = None,
    figures: str | None = None,
    runs: str | None = None,
    reps: int = DEFAULT_REPS,
    seed: int = 0,
) -> str:
    """Read an episode table, write its reproduction page (`rta-ablate report reproduction`).

    The paths are written into the page's footer as given, so give them relative to the
    folder the footer's command is to run from.

    Args:
        source: the episode table (`rta-ablate collect`): .csv, .csv.gz or .parquet.
        out: the page to write.
        preamble: a Markdown file inserted after the title.
        figures: a folder for the training-curve PNGs of each slice's longest runs (shown on
            the page; `write_training_figures`).
        runs: a table of one row per run (`rta-ablate collect --runs-out`): each slice then
            lists its trainings.
        reps: bootstrap resamples.
        seed: bootstrap seed.

    Returns:
        The page written.

    Raises:
        ReportDataError: a table cannot be read or used.
        OSError: the preamble cannot be read, or a file cannot be written.
    """
    table = read_table(source)
    page = build_reproduction_page(
        table,
        source_name=source,
        source_sha256=file_sha256(source),
        preamble=Path(preamble).read_text(encoding="utf-8") if preamble else "",
        reps=reps,
        seed=seed,
        out_name=out,
        preamble_name=preamble,
        figures=write_training_figures(table, figures) if figures else (),
        figures_name=figures,
        runs=read_table(runs) if runs else None,
        runs_name=runs,
    )
    write_page(out, page)
    return page


def _legend(reps: int, seed: int) -> list[str]:
    pct = round(100 * CONFIDENCE)
    return [
        "## How to read the tables",
        "",
        "- One row per cell: a training configuration evaluated with (**on**) or without "
        "(**off**) its RTA. **seeds**: the training seeds with final episodes; **episodes**: "
        "final episodes pooled; **steps**: the training budget (the `timestep` of the final "
        "rows; runs of different budgets are different rows); **preset**: the training "
        "preset.",
        "- Each metric: our mean over all final episodes of all seeds (the paper's convention: "
        f"the mean over all episodes of its 10 seeds), then in brackets a {pct}% bootstrap "
        "confidence interval over seeds: seeds resampled with replacement, each resample's "
        f"statistic the mean of the per-seed means, percentile interval of {reps} resamples, "
        f"random seed {seed} (one stream per cell and metric). The interval is about the mean of "
        "the seed means, which equals our mean when every seed has as many episodes. No "
        "interval with a single seed.",
        "- **paper**: the paper's mean for the same cell, blank where it reports none. "
        f"**{MARK}**: the paper's mean lies outside our interval (compared before rounding).",
        "- **interv. / viol.**: steps where the RTA intervened (on), or steps violating a "
        "constraint (off). **correction**: mean over steps of ‖u_act − u_des‖₂, RTA on only.",
        "- With 2 or 3 seeds the interval is wide and coarse: over 2 seeds a resample's mean "
        "can take only 3 distinct values (either seed twice, or one of each), so the interval "
        f"is the range of the two seed means. Read the {MARK} marks as indicative, not as "
        "tests.",
        "- **Filters compared on the same agents**: a configuration trained without the RTA "
        "has one agent per seed, evaluated with every filter on the same initial states. For "
        "filters A and B, Δ is the mean over seeds of the mean paired difference A − B of "
        f"their episodes; the {pct}% interval is a two-stage bootstrap (seeds, then episode "
        f"pairs within each seed). **{SEPARATED_MARK}**: the interval excludes 0.",
        "",
    ]


def _slice_table(part: pd.DataFrame) -> list[str]:
    """Markdown table of one (variant, env, algo) slice; `part` is in page order."""
    header = ["RTA", "configuration", "eval RTA", "seeds", "episodes", "steps", "preset"]
    for column in PAGE_COLUMNS:
        header += [column.label, "paper"]
    rows = []
    marks = 0
    compared = 0
    row_key = ["rta", "config", "preset", "budget", "eval_rta"]
    for key, row in part.groupby(row_key, sort=False):
        rta, config, preset, budget, eval_rta = key
        by_metric = {str(r["metric"]): r for r in row.to_dict("records")}
        first = row.iloc[0]
        texts = [
            display_name("rta", str(rta)),
            display_name("config", str(config)),
            "on" if eval_rta else "off",
            f"{int(first['n_seeds'])}: {first['seeds']}",
            str(int(first["n_episodes"])),
            f"{int(budget):,}",
            str(preset) or "–",
        ]
        cells = [Cell(text=t) for t in texts]
        for column in PAGE_COLUMNS:
            metric = column.metric(bool(eval_rta))
            record = by_metric.get(metric) if metric is not None else None
            if record is None:
                cells += [Cell(), Cell()]
                continue
            cells += _metric_cells(record, DIGITS[str(metric)])
            bounds = (float(record["paper"]), float(record["lower"]), float(record["upper"]))
            compared += int(not any(math.isnan(b) for b in bounds))
            marks += int(bool(record["outside"]))
        rows.append(Row(tuple(cells)))
    summary = f"{MARK}: {marks} of {compared} paper means with an interval of ours lie outside it."
    return _markdown_lines(header, 7, rows, summary)


def _contrast_table(part: pd.DataFrame) -> list[str]:
    """Markdown table of the filter contrasts of one (variant, env, algo) slice."""
    header = ["configuration", "steps", "preset", "filters (A − B)", "seeds", "pairs"]
    header += [_CONTRAST_LABELS[m] for m in CONTRAST_METRICS]
    rows = []
    separated = 0
    row_key = ["config", "preset", "budget", "rta_a", "rta_b"]
    for (config, preset, budget, rta_a, rta_b), row in part.groupby(row_key, sort=False):
        by_metric = {str(r["metric"]): r for r in row.to_dict("records")}
        first = row.iloc[0]
        texts = [
            display_name("config", str(config)),
            f"{int(budget):,}",
            str(preset) or "–",
            f"{display_name('rta', str(rta_a))} − {display_name('rta', str(rta_b))}",
            f"{int(first['n_seeds'])}: {first['seeds']}",
            str(int(first["n_pairs"])),
        ]
        cells = [Cell(text=t) for t in texts]
        for metric in CONTRAST_METRICS:
            record = by_metric[metric]
            mark = SEPARATED_MARK if record["separated"] else ""
            cells.append(_interval_cell(record, "difference", DIGITS[metric], mark))
        separated += int(any(by_metric[m]["separated"] for m in ("interventions", "correction")))
        rows.append(Row(tuple(cells)))
    pairs = part.groupby(row_key, sort=False).ngroups
    summary = (
        f"{SEPARATED_MARK}: the interval excludes 0. {separated} of {pairs} filter pairs differ "
        "in interventions or correction."
    )
    return _markdown_lines(header, 6, rows, summary)


def _markdown_lines(header: Sequence[str], texts: int, rows: Sequence[Row], note: str) -> list[str]:
    """The lines of a page table: `texts` left-aligned columns, then right-aligned numbers,
    and a note below."""
    align = "l" * texts + "r" * (len(header) - texts)
    table = Table("", "", tuple(header), align, tuple(rows), (note,), markdown_align=True)
    return to_markdown(table).split("\n")


def _metric_cells(record: Mapping[str, Any], digits: int) -> list[Cell]:
    """Our "mean [lower, upper]" and the paper's mean with its mark."""
    paper = float(record["paper"])
    mark = MARK if record["outside"] else ""
    theirs = Cell(mean=None if math.isnan(paper) else paper, digits=digits, marker=mark)
    return [_interval_cell(record, "mean", digits), theirs]


def _interval_cell(record: Mapping[str, Any], column: str, digits: int, mark: str = "") -> Cell:
    """`record[column]` with the record's [lower, upper] where both bounds are known."""
    lower, upper = float(record["lower"]), float(record["upper"])
    interval = None if math.isnan(lower) or math.isnan(upper) else (lower, upper)
    return Cell(mean=float(record[column]), interval=interval, digits=digits, marker=mark)


_METRIC_ORDER: tuple[str, ...] = tuple(DIGITS)


def _page_order(record: Mapping[str, Any]) -> tuple[Any, ...]:
    return (
        str(record[VARIANT_COLUMN]),
        rank(ENV_ORDER, str(record["env"])),
        rank(ALGO_ORDER, str(record["algo"])),
        rank(REPRODUCTION_RTA_ORDER, str(record["rta"])),
        rank(CONFIG_ORDER, str(record["config"])),
        -int(record["budget"]),
        str(record["preset"]),
        not record["eval_rta"],
        rank(_METRIC_ORDER, str(record["metric"])),
    )


def _contrast_order(record: Mapping[str, Any]) -> tuple[Any, ...]:
    return (
        str(record[VARIANT_COLUMN]),
        rank(ENV_ORDER, str(record["env"])),
        rank(ALGO_ORDER, str(record["algo"])),
        rank(CONFIG_ORDER, str(record["config"])),
        -int(record["budget"]),
        str(record["preset"]),
        rank(REPRODUCTION_RTA_ORDER, str(record["rta_a"])),
        rank(REPRODUCTION_RTA_ORDER, str(record["rta_b"])),
        rank(CONTRAST_METRICS, str(record["metric"])),
    )
