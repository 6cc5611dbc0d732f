"""The reproduction page: our final-evaluation cells beside the paper's, from one episode table."""

from __future__ import annotations

import argparse
import hashlib
import math
import os
import shlex
import sys
from collections.abc import Mapping, Sequence
from itertools import combinations
from pathlib import Path
from typing import Any, NamedTuple

import pandas as pd

from rta_ablation.report.cli import non_negative_int, positive_int
from rta_ablation.report.estimators import Bootstrap, mean_statistic
from rta_ablation.report.load import ReportDataError, normalize_rows
from rta_ablation.report.names import (
    ALGO_ORDER,
    CONFIG_ORDER,
    ENV_ORDER,
    display_name,
    trained_with_rta,
)
from rta_ablation.report.paper import PaperResults, load_paper_results
from rta_ablation.report.trainings import trainings_table
from rta_ablation.rows import ACTIONS_COLUMN, DETERMINISTIC_ACTIONS
from rta_ablation.user_code import file_label

VARIANT_COLUMN = "variant"
"""Optional column naming a task setting (e.g. "literal", "act3"); one page section per value."""

RTA_ORDER: tuple[str, ...] = (
    "explicit_simplex",
    "implicit_simplex",
    "explicit_asif",
    "implicit_asif",
    "none",
)
"""Order of the RTA approaches on the page (simplex before ASIF, explicit before implicit)."""

SCRIPT = "scripts/reproduction_page.py"
"""The entry script, as written in the page's footer."""

DEFAULT_OUT = "docs/reproduction.md"
"""Where the script writes the page unless told otherwise."""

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


def load_table(path: str | Path) -> pd.DataFrame:
    """Read a tidy episode table as written by `rta-ablate collect` (optionally gzipped).

    Args:
        path: a `.csv`, `.csv.gz` or `.parquet` file (Parquet needs pyarrow).

    Returns:
        The table as stored; `reproduction_cells` checks and normalises it.

    Raises:
        ReportDataError: the file is missing, of another format, or Parquet cannot be read.
    """
    path = Path(path)
    if not path.is_file():
        raise ReportDataError(f"{path} does not exist")
    name = path.name.lower()
    if name.endswith((".csv", ".csv.gz")):
        return pd.read_csv(path)
    if name.endswith(".parquet"):
        try:
            return pd.read_parquet(path)
        except ImportError as exc:
            message = f"{path}: {exc} (Parquet needs pyarrow: pip install pyarrow)"
            raise ReportDataError(message) from exc
    raise ReportDataError(f"{path}: expected a .csv, .csv.gz or .parquet episode table")


def file_sha256(path: str | Path) -> str:
    """Hex sha256 of a file's bytes (what `sha256sum FILE` prints)."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def final_rows(table: pd.DataFrame) -> pd.DataFrame:
    """The table's final-evaluation rows, normalised, with a string `variant` column.

    Each variant is normalised on its own, so the same episode of two variants is not taken
    for a duplicate. Without a `variant` column every row gets the variant "".

    Args:
        table: episode rows with the columns `normalize_rows` requires.

    Raises:
        ReportDataError: the rows do not have the episode-row schema, or none is final.
    """
    final = _phase_rows(table, "final")
    if final.empty:
        raise ReportDataError("the table holds no final-evaluation rows (phase == 'final')")
    return final


def _with_action_mode(table: pd.DataFrame, variants: pd.Series) -> pd.Series:
    """The variants with `+<mode>_actions` appended for rows evaluated with other than
    deterministic actions (the `actions` column), unless the label says so already: the
    two readings of one agent never pool in a cell."""
    if ACTIONS_COLUMN not in table.columns:
        return variants
    modes = table[ACTIONS_COLUMN].fillna(DETERMINISTIC_ACTIONS).astype(str)
    labels = [
        variant
        if mode == DETERMINISTIC_ACTIONS or f"+{mode}_actions" in variant
        else f"{variant}+{mode}_actions"
        for variant, mode in zip(variants, modes, strict=True)
    ]
    return pd.Series(labels, index=variants.index, dtype=str)


def _phase_rows(table: pd.DataFrame, phase: str) -> pd.DataFrame:
    """Normalised rows of one phase ("final" or "train"), one variant at a time."""
    normalize_rows(table.head(0))  # the schema check, even where no row is of this phase
    if VARIANT_COLUMN in table.columns:
        variants = table[VARIANT_COLUMN].fillna("").astype(str)
    else:
        variants = pd.Series("", index=table.index)
    variants = _with_action_mode(table, variants)
    # One phase only: periodic rows of runs with different budgets share timesteps.
    in_phase = table["phase"].astype(str) == phase if "phase" in table.columns else None
    if in_phase is None and phase != "final":
        return pd.DataFrame()
    frames = []
    for name in sorted(set(variants)):
        chosen = variants == name if in_phase is None else (variants == name) & in_phase
        if not chosen.any():
            continue
        part = normalize_rows(table.loc[chosen])
        part[VARIANT_COLUMN] = name
        frames.append(part)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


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
            found = paper.lookup(
                str(cell["algo"]),
                str(cell["env"]),
                str(cell["rta"]),
                str(cell["config"]),
                eval_rta,
                column.paper_metric,
            )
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
        rtas = sorted({str(r) for r in group["rta"]}, key=lambda name: _rank(RTA_ORDER, name))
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

    final = _phase_rows(table, "final")
    train = _phase_rows(table, "train")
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
            _rank(ENV_ORDER, f.env),
            _rank(ALGO_ORDER, f.algo),
            _rank(RTA_ORDER, f.rta),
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
    """The Markdown reproduction page: one table per (variant, env, algo) slice of the rows.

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


def generated_footer(source_name: str, source_sha256: str, command: str) -> list[str]:
    """The lines that close a generated page: its table, the table's sha256, and the
    command that writes the page again (tests run that command and compare the bytes)."""
    return [
        "---",
        "",
        f"Generated from `{source_name}` (sha256 `{source_sha256}`) by",
        "",
        "```",
        command,
        "```",
    ]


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
    parts = ["python", SCRIPT, source_name, "--out", out_name]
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


def main(argv: Sequence[str] | None = None) -> int:
    """Command line of `scripts/reproduction_page.py`: read a table, write the page.

    Args:
        argv: arguments without the program name; `sys.argv[1:]` by default.

    Returns:
        0, or 2 when the table or the preamble cannot be read (the reason goes to stderr).
    """
    parser = argparse.ArgumentParser(
        prog=SCRIPT,
        description="Write the reproduction page (ours beside the paper's) from an episode table.",
    )
    parser.add_argument(
        "table", help="episode table from `rta-ablate collect`: .csv, .csv.gz or .parquet"
    )
    parser.add_argument("--out", default=DEFAULT_OUT, help=f"page to write (default {DEFAULT_OUT})")
    parser.add_argument("--preamble", default=None, help="Markdown file inserted after the title")
    parser.add_argument(
        "--figures",
        default=None,
        help="folder for training-curve PNGs of each slice's longest runs (shown on the page)",
    )
    parser.add_argument(
        "--runs",
        default=None,
        help="table of one row per run (`rta-ablate collect --runs-out`): each slice lists its "
        "trainings' wall time and steps/s",
    )
    parser.add_argument("--reps", type=positive_int, default=DEFAULT_REPS, help="resamples")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="bootstrap seed")
    args = parser.parse_args(argv)
    try:
        table = load_table(args.table)
        preamble = Path(args.preamble).read_text(encoding="utf-8") if args.preamble else ""
        figures = write_training_figures(table, args.figures) if args.figures else []
        runs = load_table(args.runs) if args.runs else None
        page = build_reproduction_page(
            table,
            source_name=args.table,
            source_sha256=file_sha256(args.table),
            preamble=preamble,
            reps=args.reps,
            seed=args.seed,
            out_name=args.out,
            preamble_name=args.preamble,
            figures=figures,
            figures_name=args.figures,
            runs=runs,
            runs_name=args.runs,
        )
    except (ReportDataError, OSError) as exc:
        print(f"{SCRIPT}: {exc}", file=sys.stderr)
        return 2
    return write_page(args.out, page)


def write_page(out: str | Path, page: str) -> int:
    """Write a generated page (LF line ends), say where, and return the exit code 0."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page, encoding="utf-8", newline="\n")
    print(f"{len(page.splitlines())} lines -> {out}")
    return 0


def format_number(value: float, digits: int) -> str:
    """Fixed-point text with `digits` decimals; "–" for NaN; never a negative zero."""
    if math.isnan(value):
        return "–"
    text = f"{value:.{digits}f}"
    if text.startswith("-") and float(text) == 0.0:
        text = text[1:]
    return text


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
    align = ["---"] * len(header)
    for column in PAGE_COLUMNS:
        header += [column.label, "paper"]
        align += ["---:", "---:"]
    lines = [_md_row(header), _md_row(align)]
    marks = 0
    compared = 0
    row_key = ["rta", "config", "preset", "budget", "eval_rta"]
    for key, row in part.groupby(row_key, sort=False):
        rta, config, preset, _, eval_rta = key
        by_metric = {str(r["metric"]): r for r in row.to_dict("records")}
        first = row.iloc[0]
        steps = f"{int(first['budget']):,}"
        cells = [
            display_name("rta", str(rta)),
            display_name("config", str(config)),
            "on" if eval_rta else "off",
            f"{int(first['n_seeds'])}: {first['seeds']}",
            str(int(first["n_episodes"])),
            steps,
            str(preset) or "–",
        ]
        for column in PAGE_COLUMNS:
            metric = column.metric(bool(eval_rta))
            record = by_metric.get(metric) if metric is not None else None
            if record is None:
                cells += ["", ""]
                continue
            ours, theirs = _metric_cells(record, DIGITS[str(metric)])
            cells += [ours, theirs]
            bounds = (float(record["paper"]), float(record["lower"]), float(record["upper"]))
            compared += int(not any(math.isnan(b) for b in bounds))
            marks += int(bool(record["outside"]))
        lines.append(_md_row(cells))
    summary = f"{MARK}: {marks} of {compared} paper means with an interval of ours lie outside it."
    lines += ["", summary, ""]
    return lines


def _contrast_table(part: pd.DataFrame) -> list[str]:
    """Markdown table of the filter contrasts of one (variant, env, algo) slice."""
    header = ["configuration", "steps", "preset", "filters (A − B)", "seeds", "pairs"]
    header += [_CONTRAST_LABELS[m] for m in CONTRAST_METRICS]
    align = ["---"] * 6 + ["---:"] * len(CONTRAST_METRICS)
    lines = [_md_row(header), _md_row(align)]
    separated = 0
    row_key = ["config", "preset", "budget", "rta_a", "rta_b"]
    for (config, preset, budget, rta_a, rta_b), row in part.groupby(row_key, sort=False):
        by_metric = {str(r["metric"]): r for r in row.to_dict("records")}
        first = row.iloc[0]
        cells = [
            display_name("config", str(config)),
            f"{int(budget):,}",
            str(preset) or "–",
            f"{display_name('rta', str(rta_a))} − {display_name('rta', str(rta_b))}",
            f"{int(first['n_seeds'])}: {first['seeds']}",
            str(int(first["n_pairs"])),
        ]
        for metric in CONTRAST_METRICS:
            record = by_metric[metric]
            digits = DIGITS[metric]
            text = format_number(float(record["difference"]), digits)
            lower, upper = float(record["lower"]), float(record["upper"])
            if not (math.isnan(lower) or math.isnan(upper)):
                text += f" [{format_number(lower, digits)}, {format_number(upper, digits)}]"
            if record["separated"]:
                text += f" {SEPARATED_MARK}"
            cells.append(text)
        separated += int(any(by_metric[m]["separated"] for m in ("interventions", "correction")))
        lines.append(_md_row(cells))
    pairs = part.groupby(row_key, sort=False).ngroups
    lines += [
        "",
        f"{SEPARATED_MARK}: the interval excludes 0. {separated} of {pairs} filter pairs differ "
        "in interventions or correction.",
        "",
    ]
    return lines


def _metric_cells(record: Mapping[str, Any], digits: int) -> tuple[str, str]:
    """Our "mean [lower, upper]" and the paper's mean with its mark."""
    mean, lower, upper = (float(record[k]) for k in ("mean", "lower", "upper"))
    ours = format_number(mean, digits)
    if not (math.isnan(lower) or math.isnan(upper)):
        ours += f" [{format_number(lower, digits)}, {format_number(upper, digits)}]"
    paper = float(record["paper"])
    theirs = "" if math.isnan(paper) else format_number(paper, digits)
    if record["outside"]:
        theirs += f" {MARK}"
    return ours, theirs


def _md_row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"


def _rank(order: Sequence[str], name: str) -> tuple[int, str]:
    """Known names in `order`, unknown ones after them alphabetically."""
    return (order.index(name) if name in order else len(order), name)


_METRIC_ORDER: tuple[str, ...] = tuple(DIGITS)


def _page_order(record: Mapping[str, Any]) -> tuple[Any, ...]:
    return (
        str(record[VARIANT_COLUMN]),
        _rank(ENV_ORDER, str(record["env"])),
        _rank(ALGO_ORDER, str(record["algo"])),
        _rank(RTA_ORDER, str(record["rta"])),
        _rank(CONFIG_ORDER, str(record["config"])),
        -int(record["budget"]),
        str(record["preset"]),
        not record["eval_rta"],
        _rank(_METRIC_ORDER, str(record["metric"])),
    )


def _contrast_order(record: Mapping[str, Any]) -> tuple[Any, ...]:
    return (
        str(record[VARIANT_COLUMN]),
        _rank(ENV_ORDER, str(record["env"])),
        _rank(ALGO_ORDER, str(record["algo"])),
        _rank(CONFIG_ORDER, str(record["config"])),
        -int(record["budget"]),
        str(record["preset"]),
        _rank(RTA_ORDER, str(record["rta_a"])),
        _rank(RTA_ORDER, str(record["rta_b"])),
        _rank(CONTRAST_METRICS, str(record["metric"])),
    )
