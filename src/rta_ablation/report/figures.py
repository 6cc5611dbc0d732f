"""Report figures (matplotlib, imported lazily): training curves and comparisons, PNG and PDF."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from rta_ablation.report.names import CONFIG_ORDER, RTA_ORDER, display_name, ordered
from rta_ablation.report.stats import SeedPlan

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

METRIC_LABELS: dict[str, str] = {"return": "average return", "success": "average success"}
PANEL_WIDTH_IN = 5.0
PANEL_HEIGHT_IN = 3.2
SUCCESS_LIMITS = (-0.05, 1.05)
"""Success axes always span [0, 1] (with a margin), so an all-zero curve reads as zero."""
LINE_STYLES: tuple[tuple[str, float], ...] = (("-", 2.6), ("--", 2.0), ("-.", 1.5), (":", 1.2))
"""(style, width) of a panel's 1st, 2nd, … curve: later curves are thinner and drawn on top,
so curves that coincide stay visible."""


def plot_training_curves(
    curves: pd.DataFrame, env: str, rta: str, algo: str, *, plan: SeedPlan | None = None
) -> Figure:
    """The paper's 4-panel figure: return and success, evaluated with and without the RTA.

    One curve per configuration: mean over seeds with its 95% band (`curves.training_curves`).

    Args:
        curves: output of `curves.training_curves` (metrics "return" and "success").
        env, rta, algo: the experiment group.
        plan: planned seeds, to label curves with fewer seeds "n/N seeds".
    """
    part = curves[(curves["env"] == env) & (curves["rta"] == rta) & (curves["algo"] == algo)]
    modes = [m for m in (True, False) if m in set(part["eval_rta"])]
    panels = [
        [(part[part["eval_rta"] == mode], metric, _mode_title(mode)) for metric in METRIC_LABELS]
        for mode in modes
    ]
    title = f"{display_name('algo', algo)}, {display_name('env', env)}, {display_name('rta', rta)}"
    planned = plan.planned(env, algo) if plan else 0
    return _curve_grid(panels, hue="config", title=title, planned={env: planned})


def plot_noise_training_curves(
    curves: pd.DataFrame, env: str, rta: str, algo: str, config: str
) -> Figure:
    """Training curves evaluated under noise: return and success with and without the RTA,
    one curve per noise setting ("nominal" among them) of one configuration.

    Args:
        curves: output of `curves.training_curves` with `extra=("noise",)`.
        env, rta, algo, config: the runs to draw.
    """
    part = curves[
        (curves["env"] == env)
        & (curves["rta"] == rta)
        & (curves["algo"] == algo)
        & (curves["config"] == config)
    ]
    modes = [m for m in (True, False) if m in set(part["eval_rta"])]
    panels = [
        [(part[part["eval_rta"] == mode], metric, _mode_title(mode)) for metric in METRIC_LABELS]
        for mode in modes
    ]
    title = (
        f"Under noise during training: {display_name('algo', algo)}, "
        f"{display_name('env', env)}, {display_name('rta', rta)}, "
        f"{display_name('config', config)}"
    )
    return _curve_grid(panels, hue="noise", title=title, planned={})


def plot_config_comparison(
    curves: pd.DataFrame,
    algo: str,
    rta: str,
    *,
    eval_rta: bool = False,
    plan: SeedPlan | None = None,
) -> Figure:
    """Configurations side by side: one row of (return, success) panels per env.

    The paper's configuration figure uses PPO, explicit simplex, evaluated without the RTA.

    Args:
        curves: output of `curves.training_curves`.
        algo, rta: the algorithm and RTA approach.
        eval_rta: compare the evaluations with (True) or without (False) the RTA.
        plan: planned seeds, to label curves with fewer seeds.
    """
    part = curves[
        (curves["algo"] == algo) & (curves["rta"] == rta) & (curves["eval_rta"] == eval_rta)
    ]
    envs = ordered("env", part["env"])
    title = (
        f"Configurations: {display_name('algo', algo)}, {display_name('rta', rta)}, "
        f"{_mode_title(eval_rta)}"
    )
    return _per_env_grid(part, envs, algo, plan, hue="config", title=title)


def plot_rta_comparison(
    curves: pd.DataFrame,
    algo: str,
    config: str,
    *,
    eval_rta: bool = False,
    plan: SeedPlan | None = None,
) -> Figure:
    """RTA approaches side by side: one row of (return, success) panels per env.

    Only envs studied with at least two RTA approaches appear.

    The paper's approach figure uses PPO, RTA punishment, evaluated without the RTA.

    Args:
        curves: output of `curves.training_curves`.
        algo, config: the algorithm and configuration.
        eval_rta: compare the evaluations with (True) or without (False) the RTA.
        plan: planned seeds, to label curves with fewer seeds.
    """
    part = curves[
        (curves["algo"] == algo)
        & (curves["config"] == config)
        & (curves["eval_rta"] == eval_rta)
        & (curves["rta"] != "none")
    ]
    approaches = part.groupby("env")["rta"].nunique()
    envs = ordered("env", (str(e) for e, n in approaches.items() if n >= 2))
    title = (
        f"RTA approaches: {display_name('algo', algo)}, {display_name('config', config)}, "
        f"{_mode_title(eval_rta)}"
    )
    return _per_env_grid(part, envs, algo, plan, hue="rta", title=title)


def _per_env_grid(
    part: pd.DataFrame,
    envs: list[str],
    algo: str,
    plan: SeedPlan | None,
    *,
    hue: str,
    title: str,
) -> Figure:
    """One row of (return, success) curve panels per env, one curve per `hue` value."""
    panels = [
        [(part[part["env"] == env], metric, display_name("env", env)) for metric in METRIC_LABELS]
        for env in envs
    ]
    planned = {env: plan.planned(env, algo) if plan else 0 for env in envs}
    return _curve_grid(panels, hue=hue, title=title, planned=planned)


def plot_iqm_intervals(
    iqm: pd.DataFrame,
    env: str,
    algo: str,
    *,
    eval_rta: bool = False,
    plan: SeedPlan | None = None,
) -> Figure:
    """Final IQM with its 95% interval per RTA approach × configuration (return, success).

    Args:
        iqm: output of `stats.iqm_table`.
        env, algo: the env and algorithm.
        eval_rta: the evaluations with (True) or without (False) the RTA.
        plan: planned seeds, to label rows with fewer seeds "n/N seeds".
    """
    part = iqm[(iqm["env"] == env) & (iqm["algo"] == algo) & (iqm["eval_rta"] == eval_rta)]
    labels = [
        (rta, config)
        for rta in ordered("rta", part["rta"])
        for config in ordered("config", part[part["rta"] == rta]["config"])
    ]
    from matplotlib.ticker import MaxNLocator

    planned = plan.planned(env, algo) if plan else 0
    fig, axes = _new_figure(1, 2, (2 * PANEL_WIDTH_IN, 0.8 + 0.28 * max(len(labels), 1)))
    for ax, metric in zip(axes[0], METRIC_LABELS, strict=True):
        for y, (rta, config) in enumerate(labels):
            sel = part[(part["rta"] == rta) & (part["config"] == config)]
            sel = sel[sel["metric"] == metric]
            if sel.empty:
                continue
            r = sel.iloc[0]
            err = np.array([[r["iqm"] - r["lower"]], [r["upper"] - r["iqm"]]], dtype=float)
            ax.errorbar(
                [r["iqm"]],
                [y],
                xerr=np.nan_to_num(err),
                fmt="o",
                color=_color("config", config),
                capsize=3,
            )
        ax.set_yticks(range(len(labels)))
        ax.set_yticklabels([_iqm_label(part, r, c, planned) for r, c in labels], fontsize=7)
        ax.invert_yaxis()
        for y in range(1, len(labels)):
            if labels[y][0] != labels[y - 1][0]:
                ax.axhline(y - 0.5, color="0.6", lw=0.6)
        ax.xaxis.set_major_locator(MaxNLocator(5))
        if metric == "success":
            ax.set_xlim(*SUCCESS_LIMITS)
        ax.set_xlabel(f"IQM final {metric} (95% CI)")
        ax.grid(axis="x", alpha=0.3)
    for ax in axes[0][1:]:
        ax.set_yticklabels([])
    fig.suptitle(
        f"Final IQM: {display_name('algo', algo)}, {display_name('env', env)}, "
        f"{_mode_title(eval_rta)}"
    )
    return fig


LEVEL_METRICS: tuple[tuple[str, str], ...] = (
    ("success_drop", "success drop (with − without RTA)"),
    ("return_drop", "return drop (with − without RTA)"),
)


def plot_level_dependence(levels: pd.DataFrame, env: str, rta: str, algo: str) -> Figure:
    """Dependence against punishment level: the success and return drops with their 95%
    intervals (`dependence.level_dependence`), one line per configuration, the level on a log
    axis.

    Args:
        levels: output of `dependence.level_dependence`.
        env, rta, algo: the experiment group.
    """
    part = levels[(levels["env"] == env) & (levels["rta"] == rta) & (levels["algo"] == algo)]
    fig, axes = _new_figure(1, 2, (2 * PANEL_WIDTH_IN, PANEL_HEIGHT_IN + 0.6))
    handles: dict[str, Any] = {}
    for ax, (column, label) in zip(axes[0], LEVEL_METRICS, strict=True):
        for i, config in enumerate(ordered("config", part["config"])):
            chosen = part[part["config"] == config].sort_values("punishment_scale")
            x = chosen["punishment_scale"].to_numpy(dtype=float)
            y = chosen[column].to_numpy(dtype=float)
            low = y - chosen[f"{column}_lower"].to_numpy(dtype=float)
            high = chosen[f"{column}_upper"].to_numpy(dtype=float) - y
            style, width = LINE_STYLES[i % len(LINE_STYLES)]
            bars = ax.errorbar(
                x,
                y,
                yerr=np.vstack([low, high]),
                color=_color("config", config),
                ls=style,
                lw=width,
                marker="o",
                capsize=3,
            )
            handles.setdefault(display_name("config", config), bars)
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.set_xscale("log")
        values = sorted(set(part["punishment_scale"].astype(float)))
        ax.set_xticks(values, [f"{v:g}" for v in values])
        ax.minorticks_off()
        ax.set_xlabel("punishment level (factor on the punished components)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    if handles:
        fig.legend(
            list(handles.values()), list(handles), loc="outside lower center", ncols=3, fontsize=8
        )
    title = f"{display_name('algo', algo)}, {display_name('env', env)}, {display_name('rta', rta)}"
    fig.suptitle(f"{title}: dependence vs punishment level (mean over seeds, 95% CI)", fontsize=10)
    return fig


NOISE_METRIC_LABELS: dict[str, str] = {
    "success": "average success",
    "return": "average return",
    "violations": "violating steps per episode",
    "interventions": "interventions per episode",
}


def noise_axis_label(axis: str) -> str:
    """The x label of a noise axis: a standard deviation's units or a factor's parameter."""
    if axis == "obs_std":
        return "observation noise std (observation units)"
    if axis == "action_std":
        return "actuation noise std (action units)"
    return f"{axis.removeprefix('factor_')} of the plant (× nominal)"


def plot_noise_curves(curves: pd.DataFrame, env: str, algo: str, config: str) -> Figure:
    """Metrics against the noise level: one column per noise axis, one row per metric.

    One colour per RTA approach; solid lines evaluated with its RTA, dashed without (the
    interventions only with). Points are means over seeds with their 95% interval as a band
    (`curves.noise_curves`); the filters keep their nominal model throughout.

    Args:
        curves: output of `curves.noise_curves`.
        env, algo, config: the experiments to draw (every RTA approach of them).
    """
    part = curves[(curves["env"] == env) & (curves["algo"] == algo) & (curves["config"] == config)]
    axes_names = _axis_order(part["axis"])
    metrics = [m for m in NOISE_METRIC_LABELS if m in set(part["metric"])]
    ncols, nrows = max(len(axes_names), 1), max(len(metrics), 1)
    fig, grid = _new_figure(nrows, ncols, (3.6 * ncols, 2.4 * nrows + 0.8))
    handles: dict[str, Any] = {}
    for c, axis in enumerate(axes_names):
        for r, metric in enumerate(metrics):
            ax: Axes = grid[r][c]
            sel = part[(part["axis"] == axis) & (part["metric"] == metric)]
            for i, rta in enumerate(ordered("rta", sel["rta"])):
                for mode in (True, False):
                    if metric == "interventions" and not mode:
                        continue
                    line = sel[(sel["rta"] == rta) & (sel["eval_rta"] == mode)]
                    if line.empty:
                        continue
                    line = line.sort_values("level")
                    x = line["level"].to_numpy(dtype=float)
                    color = _color("rta", rta)
                    (drawn,) = ax.plot(
                        x,
                        line["mean"].to_numpy(dtype=float),
                        color=color,
                        ls="-" if mode else "--",
                        marker="o" if mode else "s",
                        ms=4,
                        lw=2.0 - 0.3 * i,
                    )
                    ax.fill_between(
                        x,
                        line["lower"].to_numpy(dtype=float),
                        line["upper"].to_numpy(dtype=float),
                        color=color,
                        alpha=0.15 if mode else 0.08,
                        lw=0,
                    )
                    label = f"{display_name('rta', rta)}, {_mode_title(mode)}"
                    handles.setdefault(label, drawn)
            if metric == "success":
                ax.set_ylim(*SUCCESS_LIMITS)
            if r == 0:
                ax.set_title(noise_axis_label(axis), fontsize=9)
            if r == nrows - 1:
                ax.set_xlabel(noise_axis_label(axis), fontsize=8)
            if c == 0:
                ax.set_ylabel(NOISE_METRIC_LABELS[metric], fontsize=8)
            ax.grid(alpha=0.3)
    if not axes_names:
        grid[0][0].text(0.5, 0.5, "no evaluation under noise", ha="center", va="center")
    _bottom_legend(fig, handles, 2)
    fig.suptitle(
        f"Under noise, filters on the nominal model: {display_name('algo', algo)}, "
        f"{display_name('env', env)}, {display_name('config', config)} "
        "(mean over seeds, 95% bootstrap CI)",
        fontsize=10,
    )
    return fig


def _axis_order(axes: pd.Series) -> list[str]:
    names = sorted(set(axes.astype(str)))
    fixed = [a for a in ("obs_std", "action_std") if a in names]
    return fixed + [a for a in names if a not in fixed]


def save_figure(fig: Figure, stem: str | Path, dpi: int = 150) -> tuple[Path, Path]:
    """Write a figure as PNG and PDF (without creation dates, so reruns give the same PDF).

    Args:
        fig: the figure.
        stem: output path without suffix.
        dpi: PNG resolution.

    Returns:
        Paths of the PNG and the PDF.
    """
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    # Not with_suffix: a stem may hold dots (a user's `package.module:attr`).
    png, pdf = stem.with_name(f"{stem.name}.png"), stem.with_name(f"{stem.name}.pdf")
    fig.savefig(png, dpi=dpi, metadata={"Software": None})
    fig.savefig(pdf, metadata={"CreationDate": None, "Producer": None, "Creator": None})
    return png, pdf


def overlay_seed_curves(fig: Figure, train: pd.DataFrame, hue: str = "config") -> None:
    """Draw each seed's own curve, thin, on a figure of `plot_training_curves`.

    The panels are matched by their order (with RTA first, then without; return, then
    success), so `train` must hold the rows the figure was drawn from.

    Args:
        fig: the figure.
        train: its periodic evaluation rows (one env, algorithm and RTA approach).
        hue: the column the figure's curves are coloured by.
    """
    modes = [m for m in (True, False) if m in set(train["eval_rta"])]
    axes = iter(fig.axes)
    for mode in modes:
        part = train[train["eval_rta"] == mode]
        per_seed = part.groupby([hue, "seed", "timestep"])[list(METRIC_LABELS)].mean()
        for metric in METRIC_LABELS:
            ax = next(axes)
            for (name, _seed), curve in per_seed.groupby(level=[0, 1]):
                steps = curve.index.get_level_values("timestep").to_numpy(dtype=float)
                ax.plot(
                    steps,
                    curve[metric].to_numpy(dtype=float),
                    color=_color(hue, str(name)),
                    lw=0.6,
                    alpha=0.6,
                    ls="--",
                )


def save_png(fig: Figure, path: str | Path, dpi: int = 90) -> Path:
    """Write a figure as PNG only, without the software stamp (for committed pages)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, metadata={"Software": None})
    return path


def _new_figure(nrows: int, ncols: int, size: tuple[float, float]) -> tuple[Figure, np.ndarray]:
    """A figure not tied to pyplot (no global state, no GUI backend needed)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, np.asarray(axes)


def _curve_grid(
    panels: Sequence[Sequence[tuple[pd.DataFrame, str, str]]],
    *,
    hue: str,
    title: str,
    planned: dict[str, int],
) -> Figure:
    """Rows × columns of curve panels; one line and band per value of `hue`."""
    nrows = max(len(panels), 1)
    fig, axes = _new_figure(nrows, 2, (2 * PANEL_WIDTH_IN, PANEL_HEIGHT_IN * nrows + 0.6))
    labels = _hue_labels(panels, hue, planned)
    handles: dict[str, Any] = {}
    letters = iter("abcdefghijklmnopqrstuvwxyz")
    for r, row in enumerate(panels):
        for c, (data, metric, row_title) in enumerate(row):
            ax: Axes = axes[r][c]
            sel = data[data["metric"] == metric]
            for i, name in enumerate(ordered(hue, sel[hue])):
                curve = sel[sel[hue] == name].sort_values("timestep")
                color = _color(hue, name)
                x = curve["timestep"].to_numpy(dtype=float)
                style, width = LINE_STYLES[i % len(LINE_STYLES)]
                (line,) = ax.plot(
                    x,
                    curve["mean"].to_numpy(dtype=float),
                    color=color,
                    lw=width,
                    ls=style,
                    zorder=2 + i,
                )
                ax.fill_between(
                    x,
                    curve["lower"].to_numpy(dtype=float),
                    curve["upper"].to_numpy(dtype=float),
                    color=color,
                    alpha=0.2,
                    lw=0,
                )
                handles.setdefault(labels[name], line)
            ax.set_title(f"({next(letters)}) {row_title}: {METRIC_LABELS[metric]}", fontsize=9)
            ax.set_xlabel("timestep")
            ax.set_ylabel(metric)
            ax.grid(alpha=0.3)
            if metric == "success":
                ax.set_ylim(*SUCCESS_LIMITS)
    if not panels:
        axes[0][0].text(0.5, 0.5, "no training evaluations", ha="center", va="center")
    _bottom_legend(fig, handles, 3)
    fig.suptitle(title + " (mean over seeds, 95% CI)", fontsize=10)
    return fig


def _bottom_legend(fig: Figure, handles: dict[str, Any], max_cols: int) -> None:
    """One legend below the panels, in up to `max_cols` columns (none without handles)."""
    if handles:
        fig.legend(
            list(handles.values()),
            list(handles),
            loc="outside lower center",
            ncols=min(len(handles), max_cols),
            fontsize=8,
        )


def _iqm_label(part: pd.DataFrame, rta: str, config: str, planned: int) -> str:
    label = f"{display_name('rta', rta)} / {display_name('config', config)}"
    n = int(part.loc[(part["rta"] == rta) & (part["config"] == config), "n_seeds"].min())
    return f"{label} ({n}/{planned} seeds)" if planned and n < planned else label


def _mode_title(eval_rta: bool) -> str:
    return "evaluated with RTA" if eval_rta else "evaluated without RTA"


def _hue_labels(
    panels: Sequence[Sequence[tuple[pd.DataFrame, str, str]]], hue: str, planned: dict[str, int]
) -> dict[str, str]:
    """Legend label per curve name, with "n/N seeds" when any panel has fewer than planned."""
    counts: dict[str, list[tuple[int, int]]] = {}
    for row in panels:
        for data, _, _ in row:
            for (name, env), group in data.groupby([hue, "env"]):
                counts.setdefault(str(name), []).extend(
                    (int(n), planned.get(str(env), 0)) for n in group["n_seeds"]
                )
    labels = {}
    for name, pairs in counts.items():
        label = display_name(hue, name)
        short = [(n, p) for n, p in pairs if p and n < p]
        if short:
            least = min(n for n, _ in short)
            most = max(n for n, _ in pairs)
            seeds = f"{least}" if least == most else f"{least}–{most}"
            label += f" ({seeds}/{max(p for _, p in pairs)} seeds)"
        labels[name] = label
    return labels


def _color(kind: str, name: str) -> tuple[float, float, float, float]:
    from matplotlib import colormaps

    order = CONFIG_ORDER if kind == "config" else RTA_ORDER
    index = order.index(name) if name in order else len(order) + sum(map(ord, name)) % 5
    return tuple(colormaps["tab10"](index % 10))  # type: ignore[return-value]
