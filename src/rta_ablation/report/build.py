"""Build the whole report (tables, statistics, figures, index) from stored evaluation rows."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from rta_ablation.report import stats, tables
from rta_ablation.report.curves import noise_curves, training_curves
from rta_ablation.report.dependence import (
    DependenceResult,
    DependenceRule,
    dependence_frame,
    dependence_test,
    level_dependence,
)
from rta_ablation.report.load import (
    DEFAULT_LEVEL,
    PARENT_COLUMN,
    PUNISHMENT_COLUMN,
    ReportDataError,
    load_rows,
    normalize_rows,
)
from rta_ablation.report.names import display_name, ordered
from rta_ablation.report.paper import PAPER_BUDGETS, PaperResults, load_paper_results
from rta_ablation.rows import EXPERIMENT_KEY, NOMINAL_NOISE
from rta_ablation.user_code import file_label

if TYPE_CHECKING:
    from matplotlib.figure import Figure

logger = logging.getLogger(__name__)

TABLE1_ALGO = "ppo"
TABLE1_RTA = "implicit_simplex"
TABLE1_CONFIGS: tuple[str, ...] = ("rta_no_punishment", "rta_punishment")
"""Scope of the paper's Table 1: PPO, implicit simplex, the two RTA-trained reward settings."""


@dataclass(frozen=True)
class ReportSettings:
    """Everything that determines a report besides its rows.

    Attributes:
        compare_paper: print the paper's value beside ours where it has one.
        planned_seeds: seeds planned per env × algorithm (None: the most seen in any cell).
        seed: seed of every bootstrap (one stream per cell, see `estimators.rng_for`).
        reps: bootstrap resamples.
        rule: the dependence rule.
        figures: draw figures (the slowest part).
        preset: keep only rows of this preset (needed when the rows hold several).
    """

    compare_paper: bool = False
    planned_seeds: int | None = None
    seed: int = 0
    reps: int = 2000
    rule: DependenceRule = field(default_factory=DependenceRule)
    figures: bool = True
    preset: str | None = None


BELOW_BUDGET = "Not comparable with the paper: below its budget."


@dataclass(frozen=True)
class Budget:
    """Training steps of an (env, algo) slice's runs beside the paper's.

    Attributes:
        env, algo: the slice.
        least, most: fewest and most training steps of its runs (final rows' `timestep`).
        paper: the paper's training steps (None: the paper has no such slice).
    """

    env: str
    algo: str
    least: int
    most: int
    paper: int | None

    @property
    def below_paper(self) -> bool:
        """Some run trained for fewer steps than the paper's agents."""
        return self.paper is not None and self.least < self.paper

    def describe(self) -> str:
        """E.g. "PPO 2D Spacecraft Docking 1,024 steps (paper 1,056,400)"."""
        steps = f"{self.least:,}" if self.least == self.most else f"{self.least:,}–{self.most:,}"
        text = f"{display_name('algo', self.algo)} {display_name('env', self.env)} {steps} steps"
        return text + (f" (paper {self.paper:,})" if self.paper is not None else "")


def training_budgets(final: pd.DataFrame) -> list[Budget]:
    """Each (env, algo) slice's training budget from its final rows, in the paper's order."""
    if final.empty:
        return []
    run = ["env", "algo", "rta", "config", "seed"]
    steps = final.groupby(run)["timestep"].max().reset_index()
    budgets = []
    for env in ordered("env", steps["env"]):
        for algo in ordered("algo", steps.loc[steps["env"] == env, "algo"]):
            part = steps.loc[(steps["env"] == env) & (steps["algo"] == algo), "timestep"]
            least, most = int(part.min()), int(part.max())
            budgets.append(Budget(env, algo, least, most, PAPER_BUDGETS.get((algo, env))))
    return budgets


@dataclass(frozen=True)
class _Entry:
    """One line of the index: a title and the files it links."""

    title: str
    links: tuple[tuple[str, str], ...]
    image: str = ""


def build_report(
    source: str | Path | pd.DataFrame,
    out_dir: str | Path,
    compare_paper: bool = False,
    planned_seeds: int | None = None,
    seed: int = 0,
    *,
    reps: int = 2000,
    rule: DependenceRule | None = None,
    figures: bool = True,
    preset: str | None = None,
) -> Path:
    """Write every table, statistic and figure of the report, and an index linking them.

    Args:
        source: a results folder, a collected `.csv`/`.parquet` table, or a DataFrame of rows.
        out_dir: output folder (created; files of an earlier report are overwritten).
        compare_paper: print the paper's value beside ours where the paper has the cell.
        planned_seeds: seeds planned per env × algorithm; cells with fewer are marked.
        seed: bootstrap seed; the same rows and seed give the same report.
        reps: bootstrap resamples.
        rule: dependence rule (`DependenceRule()` by default).
        figures: also draw the figures (PNG and PDF).
        preset: keep only rows of this training preset.

    Returns:
        Path of `index.md`.

    Raises:
        ReportDataError: no usable rows, or rows of several presets without `preset`.
    """
    settings = ReportSettings(
        compare_paper=compare_paper,
        planned_seeds=planned_seeds,
        seed=seed,
        reps=reps,
        rule=rule or DependenceRule(),
        figures=figures,
        preset=preset,
    )
    rows = normalize_rows(source) if isinstance(source, pd.DataFrame) else load_rows(source)
    rows = _select_preset(rows, settings.preset)
    return _write_report(rows, Path(out_dir), settings)


def _select_preset(rows: pd.DataFrame, preset: str | None) -> pd.DataFrame:
    presets = sorted(set(rows["preset"]))
    if preset is not None:
        if preset not in presets:
            raise ReportDataError(f"no rows of preset {preset!r}; the rows hold {presets}")
        return rows[rows["preset"] == preset].reset_index(drop=True)
    if len(presets) > 1:
        raise ReportDataError(
            f"the rows hold several presets {presets}; choose one (preset=... / --preset)"
        )
    return rows


def split_levels(rows: pd.DataFrame) -> tuple[pd.DataFrame, tuple[float, ...]]:
    """The rows of the standard report and the punishment levels the rows hold.

    Rows of runs that started from another run's model are left out (they share their cells
    with the runs trained from scratch). With several levels, the standard tables and
    figures would pool runs of different levels in one cell, so they keep the runs at level
    1 (the others appear in the level section only); with one level every row is standard.

    Raises:
        ReportDataError: several levels, none of them 1.
    """
    if PARENT_COLUMN in rows.columns and (rows[PARENT_COLUMN] != "").any():
        retrained = rows[PARENT_COLUMN] != ""
        logger.warning(
            "%d rows of runs started from another run's model are left out of the report "
            "(compare them by the `init_from` column of the collected table)",
            int(retrained.sum()),
        )
        rows = rows[~retrained].reset_index(drop=True)
    if PUNISHMENT_COLUMN not in rows.columns:
        return rows, ()
    levels = tuple(sorted(float(v) for v in set(rows[PUNISHMENT_COLUMN])))
    if len(levels) < 2:
        return rows, levels
    if DEFAULT_LEVEL not in levels:
        raise ReportDataError(
            f"the rows hold punishment levels {list(levels)} but none at {DEFAULT_LEVEL:g}: the "
            "standard tables need the level-1 runs (add 1 to the grid's punishment_scale axis)"
        )
    standard = rows[rows[PUNISHMENT_COLUMN] == DEFAULT_LEVEL].reset_index(drop=True)
    return standard, levels


def split_noise(rows: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The nominal rows and the rows evaluated under noise (none without a `noise` column).

    Every part of the report but its noise section reads the nominal rows alone."""
    if "noise" not in rows.columns:
        return rows, rows.iloc[0:0]
    nominal = rows["noise"] == NOMINAL_NOISE
    return rows[nominal].reset_index(drop=True), rows[~nominal].reset_index(drop=True)


def _write_report(rows: pd.DataFrame, out: Path, settings: ReportSettings) -> Path:
    rows, noisy = split_noise(rows)
    all_rows = rows
    rows, levels = split_levels(rows)
    final = rows[rows["phase"] == "final"].reset_index(drop=True)
    train = rows[rows["phase"] == "train"].reset_index(drop=True)
    if final.empty and train.empty:
        raise ReportDataError(
            "no nominal evaluation rows to report"
            + (
                " (rows under noise are reported beside their runs' final_eval.csv)"
                if len(noisy)
                else ""
            )
        )
    for sub in ("tables", "stats", "figures"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    plan = stats.SeedPlan.from_rows(rows, settings.planned_seeds)
    paper = load_paper_results() if settings.compare_paper else None
    reps, seed = settings.reps, settings.seed

    logger.info("summarising %d final-evaluation rows", len(final))
    summary = stats.summarize_final(final, plan)
    dependence = dependence_test(final, settings.rule, reps=reps, seed=seed)
    iqm = stats.iqm_table(final, reps=reps, seed=seed)
    poi = stats.poi_table(final, reps=reps, seed=seed)
    aggregate = stats.aggregate_iqm_table(final, "success", reps=reps, seed=seed)
    curves = training_curves(train)
    data_files = {
        "summary.csv": summary,
        "dependence.csv": dependence_frame(dependence),
        "iqm.csv": iqm,
        "poi.csv": poi,
        "aggregate_success.csv": aggregate,
        "training_curves.csv": curves,
    }
    for name, frame in data_files.items():
        frame.to_csv(out / name, index=False)

    groups = _groups(rows)
    budgets = training_budgets(final)

    def caveat(algo: str, env: str | None = None) -> tuple[str, ...]:
        """The below-budget note of a table with paper values on `algo` (and `env`)."""
        short = [b for b in budgets if b.below_paper and b.algo == algo and env in (None, b.env)]
        if paper is None or not short:
            return ()
        return (f"{BELOW_BUDGET} Trained: {'; '.join(b.describe() for b in short)}.",)

    sections: dict[str, list[_Entry]] = {
        "Dependence on the RTA": [],
        "Appendix tables": [],
        "Statistics": [],
        "Figures": [],
    }
    latex_inputs: list[str] = []

    table1 = _table1(summary, dependence, plan, settings, paper, caveat(TABLE1_ALGO))
    if table1 is not None:
        _write_table(out, "dependence_table1", table1)
        latex_inputs.append("dependence_table1.tex")
        sections["Dependence on the RTA"].append(_table_entry(table1.title, "dependence_table1"))
    dependence_md = []
    dependence_entries: list[_Entry] = []
    for env, rta, algo in groups:
        selected = [r for r in dependence if (r.env, r.rta, r.algo) == (env, rta, algo)]
        if not selected:
            continue
        stem = _stem("dependence", algo, env, rta)
        table = tables.dependence_table(
            summary,
            selected,
            plan=plan,
            rule=settings.rule,
            reps=reps,
            title=f"Dependence on the RTA: {_group_title(env, rta, algo)}",
            label=f"tab:{stem}",
            show_algo_rta=False,
            paper=paper,
            notes=caveat(algo, env),
        )
        _write_table(out, stem, table)
        latex_inputs.append(f"{stem}.tex")
        dependence_md.append(tables.to_markdown(table))
        dependence_entries.append(_table_entry(table.title, stem))
    if dependence_md:
        (out / "tables" / "dependence_all.md").write_text("\n".join(dependence_md))
        flagged = [r for r in dependence if r.dependent]
        sections["Dependence on the RTA"].append(
            _Entry(
                title=f"Every experiment ({len(flagged)} of {len(dependence)} flagged dependent)",
                links=(("Markdown", "tables/dependence_all.md"), ("CSV", "dependence.csv")),
            )
        )
        sections["Dependence on the RTA"].extend(dependence_entries)

    for env, rta, algo in groups:
        stem = _stem("appendix", algo, env, rta)
        table = tables.appendix_table(
            summary,
            env,
            rta,
            algo,
            plan=plan,
            configs=_expected_configs(rows, env, rta),
            paper=paper,
            notes=caveat(algo, env),
        )
        _write_table(out, stem, table)
        latex_inputs.append(f"{stem}.tex")
        sections["Appendix tables"].append(_table_entry(table.title, stem))

        stats_md = [
            tables.to_markdown(tables.iqm_stats_table(iqm, env, rta, algo, reps=reps)),
            tables.to_markdown(tables.poi_stats_table(poi, env, rta, algo, reps=reps)),
        ]
        stats_stem = _stem("stats", algo, env, rta)
        (out / "stats" / f"{stats_stem}.md").write_text("\n".join(stats_md))
        sections["Statistics"].append(
            _Entry(
                title=f"IQM and probability of improvement: {_group_title(env, rta, algo)}",
                links=(("Markdown", f"stats/{stats_stem}.md"),),
            )
        )
    if not aggregate.empty:
        agg_table = tables.aggregate_stats_table(aggregate, reps=reps)
        (out / "stats" / "aggregate_success.md").write_text(tables.to_markdown(agg_table))
        sections["Statistics"].append(
            _Entry(title=agg_table.title, links=(("Markdown", "stats/aggregate_success.md"),))
        )

    if len(levels) > 1:
        level_final = all_rows[all_rows["phase"] == "final"].reset_index(drop=True)
        level_frame = level_dependence(level_final, settings.rule, reps=reps, seed=seed)
        level_frame.to_csv(out / LEVELS_FILE, index=False)
        sections = {
            LEVEL_SECTION: _write_levels(out, level_frame, settings, latex_inputs),
            **sections,
        }
    (out / "tables" / "tables.tex").write_text(_latex_document(latex_inputs))
    if settings.figures:
        sections["Figures"] = _write_figures(out, groups, curves, iqm, plan)
    else:
        del sections["Figures"]
    if not noisy.empty:
        sections["Evaluation under noise"] = _write_noise_section(
            out, pd.concat([final, noisy[noisy["phase"] == "final"]], ignore_index=True), settings
        ) + _write_noise_training(out, train, noisy[noisy["phase"] == "train"], settings)

    index = out / "index.md"
    index.write_text(
        _index_text(rows, summary, dependence, plan, settings, sections, budgets, levels)
    )
    logger.info("report written to %s", index)
    return index


LEVEL_SECTION = "Dependence vs punishment level"
LEVELS_FILE = "punishment_levels.csv"


def _write_levels(
    out: Path, levels: pd.DataFrame, settings: ReportSettings, latex_inputs: list[str]
) -> list[_Entry]:
    """The level table (and figure) of every group swept over more than one level."""
    entries = []
    for env, rta, algo in _groups(levels):
        part = levels[(levels["env"] == env) & (levels["rta"] == rta) & (levels["algo"] == algo)]
        if part["punishment_scale"].nunique() < 2:
            continue
        stem = _stem("levels", algo, env, rta)
        table = tables.level_table(levels, env, rta, algo, rule=settings.rule, reps=settings.reps)
        _write_table(out, stem, table)
        latex_inputs.append(f"{stem}.tex")
        entries.append(_table_entry(table.title, stem))
        if settings.figures:
            from rta_ablation.report import figures

            entries.append(
                _figure_entry(
                    out,
                    f"Dependence vs punishment level: {_group_title(env, rta, algo)}",
                    stem,
                    figures.plot_level_dependence(levels, env, rta, algo),
                )
            )
    entries.append(_Entry(title="Every level", links=(("CSV", LEVELS_FILE),)))
    return entries


def _groups(rows: pd.DataFrame) -> list[tuple[str, str, str]]:
    """(env, rta, algo) groups present, in the paper's order."""
    found = set(rows[["env", "rta", "algo"]].itertuples(index=False, name=None))
    return [
        (env, rta, algo)
        for env in ordered("env", (g[0] for g in found))
        for rta in ordered("rta", (g[1] for g in found if g[0] == env))
        for algo in ordered("algo", (g[2] for g in found if g[:2] == (env, rta)))
        if (env, rta, algo) in found
    ]


def _expected_configs(rows: pd.DataFrame, env: str, rta: str) -> list[str]:
    """Configurations planned for an env: those seen with any RTA approach and algorithm."""
    same_kind = (rows["rta"] == "none") if rta == "none" else (rows["rta"] != "none")
    return ordered("config", rows.loc[(rows["env"] == env) & same_kind, "config"])


def _stem(*names: str) -> str:
    """A file name stem from names, which may be users' references or Gymnasium ids."""
    return "_".join(file_label(name) for name in names)


def _group_title(env: str, rta: str, algo: str) -> str:
    return f"{display_name('algo', algo)} {display_name('env', env)} {display_name('rta', rta)}"


def _table1(
    summary: pd.DataFrame,
    dependence: Sequence[DependenceResult],
    plan: stats.SeedPlan,
    settings: ReportSettings,
    paper: PaperResults | None,
    notes: Sequence[str],
) -> tables.Table | None:
    selected = [
        r
        for r in dependence
        if r.algo == TABLE1_ALGO and r.rta == TABLE1_RTA and r.config in TABLE1_CONFIGS
    ]
    if not selected:
        return None
    return tables.dependence_table(
        summary,
        selected,
        plan=plan,
        rule=settings.rule,
        reps=settings.reps,
        title=(
            "Final evaluation of PPO agents trained with the implicit simplex RTA, with and "
            "without the RTA (the paper's Table 1); shaded rows: dependent by the rule"
        ),
        label="tab:rta_dependence",
        show_algo_rta=False,
        paper=paper,
        notes=notes,
    )


def _write_table(out: Path, stem: str, table: tables.Table) -> None:
    (out / "tables" / f"{stem}.md").write_text(tables.to_markdown(table))
    (out / "tables" / f"{stem}.tex").write_text(tables.to_latex(table))


def _table_entry(title: str, stem: str) -> _Entry:
    return _Entry(
        title=title,
        links=(("Markdown", f"tables/{stem}.md"), ("LaTeX", f"tables/{stem}.tex")),
    )


def _figure_entry(out: Path, title: str, stem: str, fig: Figure) -> _Entry:
    """Save `fig` as figures/STEM.png and .pdf under `out`; its index entry."""
    from rta_ablation.report import figures

    figures.save_figure(fig, out / "figures" / stem)
    return _Entry(
        title=title,
        links=(("PNG", f"figures/{stem}.png"), ("PDF", f"figures/{stem}.pdf")),
        image=f"figures/{stem}.png",
    )


def _latex_document(inputs: Sequence[str]) -> str:
    body = "\n".join(f"\\input{{{name}}}\n\\clearpage" for name in inputs)
    return (
        "\\documentclass{article}\n"
        "\\usepackage[margin=2cm]{geometry}\n"
        "\\usepackage{booktabs}\n"
        "\\usepackage{graphicx}\n"
        "\\usepackage[table]{xcolor}\n"
        "\\begin{document}\n"
        f"{body}\n"
        "\\end{document}\n"
    )


def _write_figures(
    out: Path,
    groups: Sequence[tuple[str, str, str]],
    curves: pd.DataFrame,
    iqm: pd.DataFrame,
    plan: stats.SeedPlan,
) -> list[_Entry]:
    from rta_ablation.report import figures

    entries: list[_Entry] = []

    def save(title: str, stem: str, fig: Figure) -> None:
        entries.append(_figure_entry(out, title, stem, fig))

    if not curves.empty:
        for env, rta, algo in groups:
            part = curves[(curves["env"] == env) & (curves["rta"] == rta)]
            if part[part["algo"] == algo].empty:
                continue
            save(
                f"Training curves: {_group_title(env, rta, algo)}",
                _stem("curves", algo, env, rta),
                figures.plot_training_curves(curves, env, rta, algo, plan=plan),
            )
        without = curves[~curves["eval_rta"].astype(bool)]
        for algo in ordered("algo", without["algo"]):
            by_algo = without[without["algo"] == algo]
            for rta in ordered("rta", by_algo["rta"]):
                save(
                    f"Configurations side by side: {display_name('algo', algo)}, "
                    f"{display_name('rta', rta)}, evaluated without RTA",
                    _stem("compare_configs", algo, rta),
                    figures.plot_config_comparison(curves, algo, rta, eval_rta=False, plan=plan),
                )
            with_rta = by_algo[by_algo["rta"] != "none"]
            for config in ordered("config", with_rta["config"]):
                per_env = with_rta[with_rta["config"] == config].groupby("env")["rta"].nunique()
                if per_env.max() < 2:
                    continue
                save(
                    f"RTA approaches side by side: {display_name('algo', algo)}, "
                    f"{display_name('config', config)}, evaluated without RTA",
                    _stem("compare_rtas", algo, config),
                    figures.plot_rta_comparison(curves, algo, config, eval_rta=False, plan=plan),
                )
    if not iqm.empty:
        without_iqm = iqm[~iqm["eval_rta"].astype(bool)]
        for env in ordered("env", without_iqm["env"]):
            for algo in ordered("algo", without_iqm.loc[without_iqm["env"] == env, "algo"]):
                save(
                    f"Final IQM per RTA approach and configuration: "
                    f"{display_name('algo', algo)} {display_name('env', env)}, without RTA",
                    _stem("iqm", algo, env),
                    figures.plot_iqm_intervals(iqm, env, algo, eval_rta=False, plan=plan),
                )
    return entries


def _level_lines(levels: Sequence[float]) -> list[str]:
    """The index line on punishment levels (none for rows at the paper's level only)."""
    if not levels or tuple(levels) == (DEFAULT_LEVEL,):
        return []
    listed = ", ".join(f"{v:g}" for v in levels)
    if len(levels) == 1:
        return [f"- punishment level: {listed} (the paper's is 1)"]
    return [
        f"- punishment levels: {listed}; every section but '{LEVEL_SECTION}' reports the "
        f"runs at level {DEFAULT_LEVEL:g}"
    ]


NOISE_CURVES_FILE = "noise_curves.csv"


def _write_noise_section(out: Path, final: pd.DataFrame, settings: ReportSettings) -> list[_Entry]:
    """The noise curves' table and (with figures) one figure per env × algorithm ×
    configuration evaluated under noise."""
    curves = noise_curves(final, reps=settings.reps, seed=settings.seed)
    curves.to_csv(out / NOISE_CURVES_FILE, index=False)
    entries = [
        _Entry(
            title="Metrics against the noise level (every setting on one axis)",
            links=(("CSV", NOISE_CURVES_FILE),),
        )
    ]
    if not settings.figures:
        return entries
    from rta_ablation.report import figures

    for env in ordered("env", curves["env"]):
        by_env = curves[curves["env"] == env]
        for algo in ordered("algo", by_env["algo"]):
            for config in ordered("config", by_env.loc[by_env["algo"] == algo, "config"]):
                title = (
                    f"Under noise: {display_name('algo', algo)} {display_name('env', env)}, "
                    f"{display_name('config', config)}"
                )
                fig = figures.plot_noise_curves(curves, env, algo, config)
                entries.append(_figure_entry(out, title, _stem("noise", algo, env, config), fig))
    return entries


NOISE_TRAINING_FILE = "noise_training_curves.csv"


def _write_noise_training(
    out: Path, train: pd.DataFrame, noisy: pd.DataFrame, settings: ReportSettings
) -> list[_Entry]:
    """The training curves of the runs evaluated under noise during training
    (`evaluation.noise_periodic`), beside their nominal curves: a table and, with figures,
    one figure per env × algorithm × RTA × configuration (none without such rows)."""
    if noisy.empty:
        return []
    # The nominal curves of the same runs (the noisy rows' runs, by their identity columns).
    keys = [c for c in (*EXPERIMENT_KEY, "seed", "variant", "run") if c in noisy and c in train]
    nominal = train.merge(noisy[keys].drop_duplicates(), on=keys, how="inner")
    rows = pd.concat([nominal.assign(noise=NOMINAL_NOISE), noisy], ignore_index=True)
    curves = training_curves(rows, extra=("noise",))
    curves.to_csv(out / NOISE_TRAINING_FILE, index=False)
    entries = [
        _Entry(
            title="Training curves under noise (periodic evaluations, every setting)",
            links=(("CSV", NOISE_TRAINING_FILE),),
        )
    ]
    if not settings.figures:
        return entries
    from rta_ablation.report import figures

    groups = curves[list(EXPERIMENT_KEY)].drop_duplicates()
    for env, algo, rta, config in groups.itertuples(index=False):
        title = (
            f"Training under noise: {display_name('algo', algo)} {display_name('env', env)}, "
            f"{display_name('rta', rta)}, {display_name('config', config)}"
        )
        fig = figures.plot_noise_training_curves(curves, env, rta, algo, config)
        stem = _stem("noise_training", algo, env, rta, config)
        entries.append(_figure_entry(out, title, stem, fig))
    return entries


def _index_text(
    rows: pd.DataFrame,
    summary: pd.DataFrame,
    dependence: Sequence[DependenceResult],
    plan: stats.SeedPlan,
    settings: ReportSettings,
    sections: dict[str, list[_Entry]],
    budgets: Sequence[Budget],
    levels: Sequence[float] = (),
) -> str:
    from rta_ablation import __version__

    n_runs = len(rows[["env", "algo", "rta", "config", "seed"]].drop_duplicates())
    lines = ["# RTA ablation report", ""]
    short = [b for b in budgets if b.below_paper]
    if short and settings.compare_paper:
        lines += [
            f"> **{BELOW_BUDGET}** These agents trained for fewer steps than the paper's: "
            f"{'; '.join(b.describe() for b in short)}. The paper's values beside them "
            "show where a full-budget run should land, not what these runs should match.",
            "",
        ]
    lines += [
        f"- training budget: {'; '.join(b.describe() for b in budgets) or '-'}",
        f"- rows: {len(rows)} evaluation episodes of {n_runs} runs "
        f"(preset: {', '.join(sorted(set(rows['preset']))) or '-'})",
        f"- bootstrap: seed {settings.seed}, {settings.reps} resamples, 95% intervals",
        "- planned seeds: "
        + ", ".join(
            f"{display_name('env', e)} {display_name('algo', a)} {n}"
            for (e, a), n in sorted(plan.counts.items())
        ),
        f"- dependence rule: {settings.rule.describe()}",
        f"- paper values shown: {'yes' if settings.compare_paper else 'no'}",
        *_level_lines(levels),
        f"- rta-ablation {__version__}",
        "",
        "## Completeness",
        "",
    ]
    partial = summary[~summary["complete"].astype(bool)] if not summary.empty else summary
    if partial.empty:
        lines.append("Every final-evaluation cell has all planned seeds.")
    else:
        lines.append(
            f"{tables.PARTIAL_MARKER} {len(partial)} cell(s) have fewer seeds than planned; "
            "their rows average only the seeds present and are marked in every table:"
        )
        lines.append("")
        for r in partial.itertuples(index=False):
            lines.append(
                f"- {_group_title(r.env, r.rta, r.algo)}, {display_name('config', r.config)}, "
                f"RTA {'on' if r.eval_rta else 'off'}: {r.n_seeds}/{r.planned_seeds} seeds"
                + (f" (missing {r.missing_seeds})" if r.missing_seeds else "")
            )
    flagged = [r for r in dependence if r.dependent]
    lines += ["", f"Experiments flagged dependent on the RTA: {len(flagged)}", ""]
    lines += [
        f"- {_group_title(r.env, r.rta, r.algo)}, {display_name('config', r.config)}"
        for r in flagged
    ]
    for title, entries in sections.items():
        lines += ["", f"## {title}", ""]
        if not entries:
            lines.append("(none: no rows for this part)")
        for entry in entries:
            links = " · ".join(f"[{name}]({path})" for name, path in entry.links)
            lines.append(f"- {entry.title}: {links}")
            if entry.image:
                lines += ["", f"  ![{entry.title}]({entry.image})", ""]
    lines += [
        "",
        "## Data",
        "",
        "- [summary.csv](summary.csv) · [dependence.csv](dependence.csv) · [iqm.csv](iqm.csv) · "
        "[poi.csv](poi.csv) · [aggregate_success.csv](aggregate_success.csv) · "
        "[training_curves.csv](training_curves.csv)",
        "- [tables.tex](tables/tables.tex): every LaTeX table in one document",
        "",
    ]
    return "\n".join(lines)
