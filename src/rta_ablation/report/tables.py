"""Report tables as LaTeX (booktabs) and Markdown strings: appendix, dependence, statistics."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import pandas as pd

from rta_ablation.report.dependence import DependenceResult, DependenceRule
from rta_ablation.report.names import display_name, ordered
from rta_ablation.report.paper import PaperResults
from rta_ablation.report.stats import SeedPlan

PARTIAL_MARKER = "†"
"""Marks a row computed from fewer seeds than planned (explained in the table's footnote)."""

POOLED_NOTE = (
    "Mean ± std over all final-evaluation episodes pooled across seeds; std is the population "
    "std (ddof = 0)."
)
INTERVENTIONS_NOTE = (
    "Interventions/Violations: steps the RTA intervened (RTA on) or steps violating a "
    "constraint (RTA off). Correction: mean ‖u_act − u_NN‖ per step, RTA on only."
)
PAPER_NOTE = "Rows marked paper: the paper's value for the row above (– where it reports none)."


@dataclass(frozen=True)
class Cell:
    """One table cell: text, or a number with an optional std or interval.

    Attributes:
        text: plain text (escaped for LaTeX).
        mean: the number; NaN or None shows as a dash when `text` is empty.
        std: shown as "mean ± std" when given.
        interval: shown as "mean [lower, upper]" when given.
        digits: decimals (when `significant` is None).
        significant: significant digits of the cell's largest number; its std and interval
            bounds take the same decimals.
        marker: a footnote marker appended to the cell.
        bold: emphasise the cell.
    """

    text: str = ""
    mean: float | None = None
    std: float | None = None
    interval: tuple[float, float] | None = None
    digits: int = 4
    significant: int | None = None
    marker: str = ""
    bold: bool = False


RATE_METRICS = frozenset({"success", "poi"})
"""Metrics in [0, 1] (and their differences): shown with `RATE_DECIMALS` decimals."""
RATE_DECIMALS = 2
SIGNIFICANT = 3
"""Returns, lengths, counts and corrections: this many significant digits."""


def number_cell(
    metric: str,
    digits: int | None,
    mean: float,
    *,
    std: float | None = None,
    interval: tuple[float, float] | None = None,
) -> Cell:
    """A number cell of `metric`: fixed `digits` decimals when given, else `RATE_DECIMALS`
    decimals for rates and `SIGNIFICANT` significant digits for everything else."""
    if digits is not None:
        return Cell(mean=mean, std=std, interval=interval, digits=digits)
    if metric in RATE_METRICS:
        return Cell(mean=mean, std=std, interval=interval, digits=RATE_DECIMALS)
    return Cell(mean=mean, std=std, interval=interval, significant=SIGNIFICANT)


@dataclass(frozen=True)
class Row:
    """A table row.

    Attributes:
        cells: one `Cell` per column.
        highlight: shade the row (LaTeX) — used for agents flagged as dependent.
    """

    cells: tuple[Cell, ...]
    highlight: bool = False


@dataclass(frozen=True)
class Table:
    """A format-neutral table rendered by `to_latex` and `to_markdown`.

    Attributes:
        title: caption (Markdown: a bold line above the table, none when empty).
        label: LaTeX label (also the file stem used by the report).
        header: column names.
        align: LaTeX column spec, one letter per column.
        rows: the body.
        notes: footnote paragraphs shown under the table.
        markdown_align: Markdown aligns the columns as `align` says ("r" right, "c"
            centred); otherwise every column has the plain rule `---`.
    """

    title: str
    label: str
    header: tuple[str, ...]
    align: str
    rows: tuple[Row, ...]
    notes: tuple[str, ...] = field(default_factory=tuple)
    markdown_align: bool = False


def appendix_table(
    summary: pd.DataFrame,
    env: str,
    rta: str,
    algo: str,
    *,
    plan: SeedPlan,
    configs: Sequence[str] | None = None,
    paper: PaperResults | None = None,
    digits: int | None = None,
    notes: Sequence[str] = (),
) -> Table:
    """The paper's appendix table of one env × RTA approach × algorithm.

    Rows are configurations, each with an RTA-on and an RTA-off sub-row (only off for
    `rta == "none"`). A sub-row with fewer seeds than planned gets `PARTIAL_MARKER` and a
    footnote "n/N seeds"; a planned sub-row without any result is shown with dashes.

    Args:
        summary: output of `stats.summarize_final`.
        env, rta, algo: the experiment group.
        plan: planned seeds (for the "n/N seeds" footnotes).
        configs: configurations expected in the table; by default those in `summary`.
        paper: when given, a "paper" row follows each sub-row the paper reports.
        digits: fixed decimals for every number; None: 2 decimals for success, 3
            significant digits for the rest (`number_cell`).
        notes: extra footnotes, shown first.
    """
    part = summary[(summary["env"] == env) & (summary["rta"] == rta) & (summary["algo"] == algo)]
    configs = list(configs) if configs is not None else ordered("config", part["config"])
    modes = (False,) if rta == "none" else (True, False)
    planned = plan.planned(env, algo)
    rows: list[Row] = []
    partial: list[str] = []
    for config in configs:
        for i, eval_rta in enumerate(modes):
            label = _mode_label(eval_rta)
            match = part[(part["config"] == config) & (part["eval_rta"] == eval_rta)]
            first = Cell(text=display_name("config", config) if i == 0 else "")
            record = match.iloc[0] if len(match) else None
            n_seeds = int(record["n_seeds"]) if record is not None else 0
            marker = PARTIAL_MARKER if n_seeds < planned else ""
            if marker:
                partial.append(_partial_text(config, eval_rta, n_seeds, planned, record))
            values = _appendix_values(record, eval_rta, digits)
            rows.append(Row(cells=(first, Cell(text=label, marker=marker), *values)))
            if paper is not None:
                paper_row = _paper_row(paper, algo, env, rta, config, eval_rta, digits)
                if paper_row is not None:
                    rows.append(paper_row)
    table_notes = [*notes, POOLED_NOTE, INTERVENTIONS_NOTE]
    if paper is not None:
        table_notes.append(PAPER_NOTE)
    if partial:
        table_notes.insert(0, _partial_note(partial))
    title = _group_title(env, rta, algo)
    return Table(
        title=title,
        label=f"tab:{algo}_{env}_{rta}",
        header=(
            "Configuration",
            "RTA",
            "Return",
            "Length",
            "Success",
            "Interventions/Violations",
            "Correction",
        ),
        align="llccccc",
        rows=tuple(rows),
        notes=tuple(table_notes),
    )


def dependence_table(
    summary: pd.DataFrame,
    results: Iterable[DependenceResult],
    *,
    plan: SeedPlan,
    rule: DependenceRule,
    reps: int,
    title: str,
    label: str,
    show_algo_rta: bool = True,
    paper: PaperResults | None = None,
    digits: int | None = None,
    notes: Sequence[str] = (),
) -> Table:
    """The dependence table (the paper's Table 1, extended with the explicit test).

    Each experiment has an RTA-on and an RTA-off row with pooled return and success; the on
    row carries the per-seed drops with their intervals and the verdict. Both rows are shaded
    (LaTeX) and the verdict is bold when the rule flags the agent as dependent.

    Args:
        summary: output of `stats.summarize_final`.
        results: output of `dependence.dependence_test`, in the order to show.
        plan: planned seeds.
        rule: the rule the results were computed with (stated in the notes).
        reps: bootstrap resamples used (stated in the notes).
        title: caption.
        label: LaTeX label.
        show_algo_rta: include the RTA-approach and algorithm columns.
        paper: when given, a "paper" row follows each row the paper reports.
        digits: fixed decimals for every number; None: 2 decimals for success, 3
            significant digits for returns (`number_cell`).
        notes: extra footnotes, shown first.
    """
    rows: list[Row] = []
    partial: list[str] = []
    for res in results:
        planned = plan.planned(res.env, res.algo)
        for eval_rta in (True, False):
            match = summary[
                (summary["env"] == res.env)
                & (summary["algo"] == res.algo)
                & (summary["rta"] == res.rta)
                & (summary["config"] == res.config)
                & (summary["eval_rta"] == eval_rta)
            ]
            record = match.iloc[0] if len(match) else None
            n_seeds = int(record["n_seeds"]) if record is not None else 0
            marker = PARTIAL_MARKER if n_seeds < planned else ""
            if marker:
                name = f"{display_name('env', res.env)}, {display_name('rta', res.rta)}, "
                name += display_name("algo", res.algo) + ", "
                partial.append(name + _partial_text(res.config, eval_rta, n_seeds, planned, record))
            lead: list[Cell] = [Cell(text=display_name("env", res.env) if eval_rta else "")]
            if show_algo_rta:
                lead.append(Cell(text=display_name("rta", res.rta) if eval_rta else ""))
                lead.append(Cell(text=display_name("algo", res.algo) if eval_rta else ""))
            lead.append(Cell(text=display_name("config", res.config) if eval_rta else ""))
            lead.append(Cell(text=_mode_label(eval_rta), marker=marker))
            ret = _value(record, "return", digits)
            suc = _value(record, "success", digits)
            if eval_rta:
                tail = (
                    _interval_cell("success", res.success_drop.point, res.success_drop, digits),
                    _interval_cell("return", res.return_drop.point, res.return_drop, digits),
                    Cell(text=res.verdict, bold=res.dependent),
                )
            else:
                tail = (Cell(text=""), Cell(text=""), Cell(text=""))
            rows.append(Row(cells=(*lead, ret, suc, *tail), highlight=res.dependent))
            if paper is not None:
                pr = _paper_values(paper, res.algo, res.env, res.rta, res.config, eval_rta)
                if pr is not None:
                    blanks = [Cell(text="")] * (len(lead) - 1)
                    cells = (
                        *blanks,
                        Cell(text="paper"),
                        _paper_cell("return", pr.get("return"), digits),
                        _paper_cell("success", pr.get("success"), digits),
                        Cell(text=""),
                        Cell(text=""),
                        Cell(text=""),
                    )
                    rows.append(Row(cells=cells, highlight=res.dependent))
    header = ["Environment"]
    if show_algo_rta:
        header += ["RTA approach", "Algorithm"]
    header += ["Configuration", "RTA", "Return", "Success", "Δ success", "Δ return", "Verdict"]
    table_notes = [
        *notes,
        f"Rule — {rule.describe()}.",
        f"Δ: mean over seeds of (with RTA − without RTA) per-seed means, with its "
        f"{round(100 * rule.confidence)}% percentile-bootstrap interval over seeds "
        f"({reps} resamples).",
        "control: not trained with the RTA, so a drop shows the RTA's help at deployment, not a "
        "learned dependence.",
        POOLED_NOTE,
    ]
    if paper is not None:
        table_notes.append(PAPER_NOTE)
    if partial:
        table_notes.insert(0, _partial_note(partial))
    return Table(
        title=title,
        label=label,
        header=tuple(header),
        align="l" * (len(header) - 5) + "ccccl",
        rows=tuple(rows),
        notes=tuple(table_notes),
    )


def level_table(
    levels: pd.DataFrame,
    env: str,
    rta: str,
    algo: str,
    *,
    rule: DependenceRule,
    reps: int,
    digits: int | None = None,
) -> Table:
    """Dependence on the RTA per punishment level: one row per configuration and level.

    Args:
        levels: output of `dependence.level_dependence`.
        env, rta, algo: the experiment group.
        rule: the rule the verdicts were computed with (stated in the notes).
        reps: bootstrap resamples used (stated in the notes).
        digits: fixed decimals for every number; None: `number_cell`'s defaults.
    """
    part = levels[(levels["env"] == env) & (levels["rta"] == rta) & (levels["algo"] == algo)]
    rows = []
    for config in ordered("config", part["config"]):
        chosen = part[part["config"] == config].sort_values("punishment_scale")
        for i, r in enumerate(chosen.itertuples(index=False)):
            success = (r.success_drop_lower, r.success_drop_upper)
            ret = (r.return_drop_lower, r.return_drop_upper)
            cells = (
                Cell(text=display_name("config", config) if i == 0 else ""),
                Cell(text=f"{r.punishment_scale:g}"),
                Cell(text=str(r.n_seeds)),
                number_cell("success", digits, r.success_drop, interval=success),
                number_cell("return", digits, r.return_drop, interval=ret),
                Cell(text=str(r.verdict), bold=bool(r.dependent)),
            )
            rows.append(Row(cells=cells, highlight=bool(r.dependent)))
    return Table(
        title=f"Dependence on the RTA per punishment level: {_group_title(env, rta, algo)}",
        label=f"tab:levels_{algo}_{env}_{rta}",
        header=("Configuration", "Level", "Seeds", "Δ success", "Δ return", "Verdict"),
        align="lrrccl",
        rows=tuple(rows),
        notes=(
            "Level: the factor on the punished safety components of the learning reward "
            "(1: the paper's); the evaluation return is the same at every level.",
            f"Δ: mean over seeds of (with RTA − without RTA) per-seed means, with its "
            f"{round(100 * rule.confidence)}% percentile-bootstrap interval over seeds "
            f"({reps} resamples).",
            f"Rule — {rule.describe()}.",
        ),
    )


def iqm_stats_table(
    iqm: pd.DataFrame, env: str, rta: str, algo: str, *, reps: int, digits: int | None = None
) -> Table:
    """IQM over seeds of final return and success per configuration and evaluation mode.

    Args:
        iqm: output of `stats.iqm_table` with metrics "return" and "success".
        env, rta, algo: the experiment group.
        reps: bootstrap resamples used (stated in the notes).
        digits: fixed decimals; None: per metric (`number_cell`).
    """
    part = iqm[(iqm["env"] == env) & (iqm["rta"] == rta) & (iqm["algo"] == algo)]
    rows: list[Row] = []
    for config in ordered("config", part["config"]):
        for i, eval_rta in enumerate(ordered_modes(part[part["config"] == config]["eval_rta"])):
            sel = part[(part["config"] == config) & (part["eval_rta"] == eval_rta)]
            cells = [
                Cell(text=display_name("config", config) if i == 0 else ""),
                Cell(text=_mode_label(eval_rta)),
                Cell(text=str(int(sel["n_seeds"].max()))),
            ]
            cells += _bootstrap_cells(sel, "iqm", digits)
            rows.append(Row(cells=tuple(cells)))
    title = "IQM of final return and success, "
    title += _group_title(env, rta, algo)
    return Table(
        title=title,
        label=f"tab:iqm_{algo}_{env}_{rta}",
        header=("Configuration", "RTA", "Seeds", "IQM return [95% CI]", "IQM success [95% CI]"),
        align="llccc",
        rows=tuple(rows),
        notes=(
            "IQM: interquartile (25% trimmed) mean over seeds of each seed's mean over its "
            "final episodes; interval: percentile stratified bootstrap over seeds "
            f"({reps} resamples).",
        ),
    )


def poi_stats_table(
    poi: pd.DataFrame, env: str, rta: str, algo: str, *, reps: int, digits: int | None = None
) -> Table:
    """Probability that configuration X beats Y (seeds as runs), return and success.

    Args:
        poi: output of `stats.poi_table` with metrics "return" and "success".
        env, rta, algo: the experiment group.
        reps: bootstrap resamples used (stated in the notes).
        digits: fixed decimals; None: per metric (`number_cell`).
    """
    part = poi[(poi["env"] == env) & (poi["rta"] == rta) & (poi["algo"] == algo)]
    rows: list[Row] = []
    pairs = part[["config_x", "config_y"]].drop_duplicates().itertuples(index=False)
    for cx, cy in pairs:
        for eval_rta in ordered_modes(part["eval_rta"]):
            sel = part[
                (part["config_x"] == cx) & (part["config_y"] == cy) & (part["eval_rta"] == eval_rta)
            ]
            if sel.empty:
                continue
            cells = [
                Cell(text=display_name("config", str(cx))),
                Cell(text=display_name("config", str(cy))),
                Cell(text=_mode_label(eval_rta)),
            ]
            cells += _bootstrap_cells(sel, "poi", digits)
            rows.append(Row(cells=tuple(cells)))
    title = "Probability of improvement between configurations, "
    title += _group_title(env, rta, algo)
    return Table(
        title=title,
        label=f"tab:poi_{algo}_{env}_{rta}",
        header=("X", "Y", "RTA", "P(X > Y) return [95% CI]", "P(X > Y) success [95% CI]"),
        align="lllcc",
        rows=tuple(rows),
        notes=(
            "P(X > Y): probability that a seed of X scores above a seed of Y (ties count one "
            "half; rliable's probability of improvement); interval: independent stratified "
            f"bootstrap of X's and Y's seeds ({reps} resamples).",
        ),
    )


def aggregate_stats_table(
    aggregate: pd.DataFrame, *, reps: int, digits: int | None = None
) -> Table:
    """IQM of a metric across tasks (env × RTA approach) per algorithm and configuration.

    Args:
        aggregate: output of `stats.aggregate_iqm_table`.
        reps: bootstrap resamples used (stated in the notes).
        digits: fixed decimals; None: per metric (`number_cell`).
    """
    rows: list[Row] = []
    for algo in ordered("algo", aggregate["algo"]):
        part = aggregate[aggregate["algo"] == algo]
        for config in ordered("config", part["config"]):
            for eval_rta in ordered_modes(part[part["config"] == config]["eval_rta"]):
                r = part[(part["config"] == config) & (part["eval_rta"] == eval_rta)].iloc[0]
                rows.append(
                    Row(
                        cells=(
                            Cell(text=display_name("algo", algo)),
                            Cell(text=display_name("config", config)),
                            Cell(text=_mode_label(bool(eval_rta))),
                            Cell(text=str(int(r["n_tasks"]))),
                            Cell(text=str(int(r["n_seeds"]))),
                            number_cell(
                                str(r["metric"]),
                                digits,
                                float(r["iqm"]),
                                interval=(float(r["lower"]), float(r["upper"])),
                            ),
                        )
                    )
                )
    metric = str(aggregate["metric"].iloc[0]) if len(aggregate) else "success"
    return Table(
        title=f"IQM of final {metric} across tasks (env × RTA approach)",
        label=f"tab:aggregate_{metric}",
        header=("Algorithm", "Configuration", "RTA", "Tasks", "Seeds", "IQM [95% CI]"),
        align="lllccc",
        rows=tuple(rows),
        notes=(
            "Runs are the seeds present in every task of the row; interval: stratified "
            f"bootstrap (seeds resampled within each task, {reps} resamples).",
        ),
    )


def ordered_modes(values: Iterable[object]) -> list[bool]:
    """Evaluation modes present, with-RTA first."""
    present = {bool(v) for v in values}
    return [m for m in (True, False) if m in present]


def to_markdown(table: Table) -> str:
    """Render a table as GitHub-flavoured Markdown (title in bold, notes below)."""
    lines = [f"**{table.title}**", ""] if table.title else []
    lines.append("| " + " | ".join(_md_escape(h) for h in table.header) + " |")
    plain = ["---"] * len(table.header)
    rules = [_MD_RULES[a] for a in table.align] if table.markdown_align else plain
    lines.append("|" + "|".join(f" {rule} " for rule in rules) + "|")
    for row in table.rows:
        lines.append("| " + " | ".join(_md_cell(c) for c in row.cells) + " |")
    lines.append("")
    for note in table.notes:
        lines.append(note)
        lines.append("")
    return "\n".join(lines)


def to_latex(table: Table) -> str:
    """Render a table as a LaTeX `table` float with booktabs rules.

    Needs the packages booktabs, graphicx, and xcolor loaded with the `table` option (for the
    shading of flagged rows). Wide tables shrink to the line width; narrow ones keep their size.
    """
    lines = [
        "% Needs \\usepackage{booktabs,graphicx} and \\usepackage[table]{xcolor}.",
        "\\begin{table}[htbp]",
        "\\centering",
        f"\\caption{{{_latex_text(table.title)}}}",
        f"\\label{{{table.label}}}",
        "\\resizebox{\\ifdim\\width>\\linewidth\\linewidth\\else\\width\\fi}{!}{%",
        f"\\begin{{tabular}}{{{table.align}}}",
        "\\toprule",
        " & ".join(_latex_text(h) for h in table.header) + " \\\\",
        "\\midrule",
    ]
    for row in table.rows:
        prefix = "\\rowcolor{gray!25} " if row.highlight else ""
        lines.append(prefix + " & ".join(_latex_cell(c) for c in row.cells) + " \\\\")
    lines += ["\\bottomrule", "\\end{tabular}%", "}"]
    if table.notes:
        lines += ["\\par\\smallskip", "\\begin{minipage}{\\linewidth}\\footnotesize"]
        lines.append("\\par\n".join(_latex_text(n) for n in table.notes))
        lines.append("\\end{minipage}")
    lines.append("\\end{table}")
    return "\n".join(lines) + "\n"


def _group_title(env: str, rta: str, algo: str) -> str:
    return f"{display_name('algo', algo)} {display_name('env', env)} {display_name('rta', rta)}"


def _bootstrap_cells(sel: pd.DataFrame, column: str, digits: int | None) -> list[Cell]:
    """Return and success cells: `column` with its [lower, upper] interval, blank if absent.

    A probability of improvement (`column == "poi"`) is a rate whatever the metric."""
    cells = []
    for metric in ("return", "success"):
        m = sel[sel["metric"] == metric]
        if len(m):
            r = m.iloc[0]
            interval = (float(r["lower"]), float(r["upper"]))
            style = column if column == "poi" else metric
            cells.append(number_cell(style, digits, float(r[column]), interval=interval))
        else:
            cells.append(Cell())
    return cells


def _mode_label(eval_rta: bool) -> str:
    return "on" if eval_rta else "off"


def _partial_text(
    config: str, eval_rta: bool, n_seeds: int, planned: int, record: pd.Series | None
) -> str:
    text = (
        f"{display_name('config', config)}, RTA {_mode_label(eval_rta)}: {n_seeds}/{planned} seeds"
    )
    missing = str(record["missing_seeds"]) if record is not None else ""
    if n_seeds == 0:
        text += " (no results)"
    elif missing:
        text += f" (missing {missing})"
    return text


def _partial_note(items: Sequence[str]) -> str:
    return (
        f"{PARTIAL_MARKER} Fewer seeds than planned; the row averages only the seeds present: "
        + "; ".join(items)
        + "."
    )


def _value(record: pd.Series | None, metric: str, digits: int | None) -> Cell:
    if record is None:
        return number_cell(metric, digits, math.nan)
    mean, std = float(record[f"{metric}_mean"]), float(record[f"{metric}_std"])
    return number_cell(metric, digits, mean, std=std)


def _appendix_values(
    record: pd.Series | None, eval_rta: bool, digits: int | None
) -> tuple[Cell, ...]:
    counts = "interventions" if eval_rta else "violations"
    correction = _value(record, "correction", digits) if eval_rta else Cell(text="–")
    return (
        _value(record, "return", digits),
        _value(record, "length", digits),
        _value(record, "success", digits),
        _value(record, counts, digits),
        correction,
    )


def _paper_values(
    paper: PaperResults, algo: str, env: str, rta: str, config: str, eval_rta: bool
) -> dict[str, tuple[float, float]] | None:
    found = {}
    for metric in ("return", "length", "success", "interventions_violations", "correction"):
        value = paper.lookup(algo, env, rta, config, eval_rta, metric)
        if value is not None:
            found[metric] = (value.mean, value.std)
    return found or None


def _paper_cell(metric: str, value: tuple[float, float] | None, digits: int | None) -> Cell:
    if value is None:
        return number_cell(metric, digits, math.nan)
    return number_cell(metric, digits, value[0], std=value[1])


def _paper_row(
    paper: PaperResults,
    algo: str,
    env: str,
    rta: str,
    config: str,
    eval_rta: bool,
    digits: int | None,
) -> Row | None:
    found = _paper_values(paper, algo, env, rta, config, eval_rta)
    if found is None:
        return None
    metrics = ("return", "length", "success", "interventions_violations", "correction")
    return Row(
        cells=(
            Cell(text=""),
            Cell(text="paper"),
            *(_paper_cell(m, found.get(m), digits) for m in metrics),
        )
    )


def _interval_cell(metric: str, point: float, interval: object, digits: int | None) -> Cell:
    lower = float(getattr(interval, "lower", math.nan))
    upper = float(getattr(interval, "upper", math.nan))
    return number_cell(metric, digits, point, interval=(lower, upper))


def _decimals(cell: Cell) -> int:
    """The cell's decimals: fixed, or enough for `significant` digits of its largest number."""
    if cell.significant is None:
        return cell.digits
    numbers = [cell.mean, cell.std, *(cell.interval or ())]
    largest = max((abs(v) for v in numbers if v is not None and math.isfinite(v)), default=0.0)
    if largest == 0.0:
        return 0
    return max(0, cell.significant - 1 - math.floor(math.log10(largest)))


_MD_RULES = {"l": "---", "c": ":---:", "r": "---:"}
"""The Markdown rule under a header of each LaTeX alignment."""


def format_number(value: float, digits: int) -> str:
    """Fixed-point text with `digits` decimals; "–" for NaN; never a negative zero."""
    if math.isnan(value):
        return "–"
    text = f"{value:.{digits}f}"
    if text.startswith("-") and float(text) == 0.0:
        text = text[1:]
    return text


def _md_escape(text: str) -> str:
    return text.replace("|", "\\|")


def _cell_body(cell: Cell, *, latex: bool) -> str:
    """Text as is; no number: blank; NaN: a dash; else the formatted number."""
    if cell.text:
        return _latex_text(cell.text) if latex else _md_escape(cell.text)
    if cell.mean is None:
        return ""
    if math.isnan(cell.mean):
        return "--" if latex else "–"
    return _number_text(cell, latex=latex)


def _md_cell(cell: Cell) -> str:
    body = _cell_body(cell, latex=False)
    if cell.bold and body:
        body = f"**{body}**"
    if cell.marker:
        body = f"{body} {cell.marker}" if body else cell.marker
    return body


def _latex_cell(cell: Cell) -> str:
    body = _cell_body(cell, latex=True)
    if cell.bold and body:
        body = f"\\textbf{{{body}}}"
    if cell.marker:
        body += _latex_text(cell.marker)
    return body


def _number_text(cell: Cell, *, latex: bool) -> str:
    assert cell.mean is not None
    dash = "--" if latex else "–"
    decimals = _decimals(cell)

    def num(value: float) -> str:
        if math.isnan(value):
            return dash
        text = format_number(value, decimals)
        return f"${text}$" if latex else text

    if cell.std is not None:
        if latex and not math.isnan(cell.std):
            return (
                f"${format_number(cell.mean, decimals)} \\pm {format_number(cell.std, decimals)}$"
            )
        pm = "$\\pm$" if latex else "±"
        return f"{num(cell.mean)} {pm} {num(cell.std)}"
    if cell.interval is not None:
        return f"{num(cell.mean)} [{num(cell.interval[0])}, {num(cell.interval[1])}]"
    return num(cell.mean)


_LATEX_SPECIAL = {
    "\\": "\\textbackslash{}",
    "&": "\\&",
    "%": "\\%",
    "$": "\\$",
    "#": "\\#",
    "_": "\\_",
    "{": "\\{",
    "}": "\\}",
    "~": "\\textasciitilde{}",
    "^": "\\textasciicircum{}",
}
_LATEX_UNICODE = {
    "±": "$\\pm$",
    "Δ": "$\\Delta$",
    "†": "$^\\dagger$",
    "–": "--",
    "—": "---",
    "−": "$-$",
    "‖": "$\\|$",
    "×": "$\\times$",
    "≥": "$\\geq$",
    "√": "$\\surd$",
}


def _latex_text(text: str) -> str:
    """Escape LaTeX specials, then spell the few Unicode symbols the report uses."""
    out = "".join(_LATEX_SPECIAL.get(ch, ch) for ch in text)
    for symbol, latex in _LATEX_UNICODE.items():
        out = out.replace(symbol, latex)
    return out
