"""The paper's five conclusions as measurable claims, each tested on an episode table.

The paper ends with five conclusions ("Conclusions and Future Work"). Each becomes a set
of comparisons between final evaluations, computed from the per-seed means of the rows
the grid's setting gives (its task variant, its preset per env × algorithm, the paper's
budget, one evaluation reading), with a 95% interval over seeds:

1. dependence: per configuration trained with the RTA, the paired drop with − without RTA
   of the same agents (success and return);
2. the punishing configurations are the most effective: their return and success without
   RTA against `baseline`'s;
3. the explicit simplex trains most consistently and with the least dependence: the other
   filters' return drop and spread over seeds against the explicit simplex's;
4. PPO benefits more from training with RTA than SAC: the gain of each RTA configuration
   over `baseline` (without RTA), PPO's minus SAC's;
5. reward shaping matters more than safe exploration: punishing against non-punishing
   configurations, and shaping alone (`baseline_punishment`) against safe exploration alone
   (`rta_no_punishment`).

Intervals are Student t intervals over seeds (`effects`: paired where the agents are the
same, Welch's otherwise, F for a ratio of variances). `rta-ablate report conclusions TABLE
--grid GRID --out PAGE` writes the page.
"""

from __future__ import annotations

import math
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd
import yaml

from rta_ablation.envs.variants import DEFAULT_TASK_VARIANT, TASK_VARIANTS
from rta_ablation.experiment.grid import DEFAULT_PRESET
from rta_ablation.report.effects import (
    CONTRADICTS,
    INCONCLUSIVE,
    SUPPORTS,
    TOO_FEW,
    Effect,
    contrast_effect,
    paired_effect,
    spread_ratio,
)
from rta_ablation.report.load import ReportDataError, read_table
from rta_ablation.report.names import (
    ALGO_ORDER,
    ENV_ORDER,
    RTA_ORDER,
    display_name,
    trained_with_rta,
)
from rta_ablation.report.pages import (
    REPORT_COMMAND,
    VARIANT_COLUMN,
    file_sha256,
    final_rows,
    generated_footer,
    write_page,
)
from rta_ablation.report.paper import PAPER_BUDGETS, PaperResults, load_paper_results
from rta_ablation.report.stats import CELL_KEY
from rta_ablation.report.tables import Cell, Row, Table, number_cell, to_markdown
from rta_ablation.rows import ACTION_MODES, DETERMINISTIC_ACTIONS

PAGE = "conclusions"
"""The page's sub-command of `rta-ablate report`."""
DEFAULT_OUT = "docs/conclusions.md"
DEFAULT_GRID = "configs/grid.yaml"
"""The grid whose setting selects the rows unless told otherwise."""
SUCCESS_MARGIN = 0.05
"""Smallest success drop that counts as dependence (the report's `DependenceRule`)."""
VIOLATION_MARGIN = 1.0
"""Violating steps per episode without the RTA above which an agent trained with it relies
on it for safety (the paper's punishing agents have about 1)."""

HOLDS, IN_PART, DOES_NOT_HOLD, UNDECIDED, NOT_TESTED = (
    "holds",
    "holds in part",
    "does not hold",
    "inconclusive",
    "not tested",
)

RTA_CONFIGS: tuple[str, ...] = ("rta_no_punishment", "rta_punishment", "rta_corrected_action")
"""The paper's configurations trained with the RTA (NSA is not the paper's)."""


@dataclass(frozen=True)
class Comparison:
    """One tested comparison of a conclusion.

    Attributes:
        conclusion: 1–5.
        env, algo: the block (algo "ppo−sac" for conclusion 4).
        what: the comparison in words.
        metric: "return", "success" or "spread of return".
        effect: ours.
        paper: the paper's value of the same comparison from its means (NaN: none).
        outcome: `SUPPORTS`, `CONTRADICTS`, `INCONCLUSIVE` or `TOO_FEW`.
        primary: whether the verdict counts it (secondary rows are context).
    """

    conclusion: int
    env: str
    algo: str
    what: str
    metric: str
    effect: Effect
    paper: float
    outcome: str
    primary: bool = True


@dataclass(frozen=True)
class Conclusion:
    """One of the paper's conclusions as a claim and its test."""

    number: int
    paper_text: str
    claim: str
    test: str
    rule: str


CONCLUSIONS: tuple[Conclusion, ...] = (
    Conclusion(
        1,
        "agents sometimes learn to become dependent on the RTA if trained with one",
        "Some configuration trained with the RTA loses success and return when its RTA is "
        "removed, or breaks the constraints without it.",
        "Per env × algorithm × filter × RTA-trained configuration, the same agents' mean "
        "per-seed drop with − without RTA, in success and in return (paired t interval), and "
        "their violating steps per episode without RTA (t interval over seeds).",
        f"Two counted comparisons per experiment: its performance depends on the RTA when "
        f"the success drop's interval lies above {SUCCESS_MARGIN} and the return drop's above "
        f"0 (the report's dependence rule); its safety does when the violating steps' "
        f"interval lies above {VIOLATION_MARGIN:g} per episode. Holds when at least one "
        "tested experiment depends on its RTA either way, does not hold when every one "
        "clearly does not (each interval on the other side), inconclusive otherwise. The "
        "paper's column for violating steps is its value without RTA.",
    ),
    Conclusion(
        2,
        "baseline punishment and RTA punishment are the most effective configurations",
        "Evaluated without RTA, `baseline_punishment` and `rta_punishment` agents do better "
        "than `baseline` agents.",
        "Per env × algorithm (× filter for `rta_punishment`), the difference of mean return "
        "(and success) without RTA, punishing − `baseline` (Welch t interval over seeds).",
        "Return decides; success is shown beside it.",
    ),
    Conclusion(
        3,
        "the explicit simplex RTA approach is most effective for consistent training results "
        "that do not depend on the RTA for safety",
        "Among agents trained with an RTA, those of the explicit simplex depend least on it "
        "(the smallest return drop with − without RTA, the fewest violating steps without "
        "it) and vary least over seeds (the smallest spread of return without RTA).",
        "Per env × algorithm × RTA-trained configuration and other filter: its mean return "
        "drop − the explicit simplex's and its mean violating steps without RTA − the "
        "explicit simplex's (Welch t intervals), and the ratio of the spreads over "
        "seeds of return without RTA, other / explicit simplex (F interval). The paper's "
        "spread ratio is of its pooled standard deviations (episodes and seeds together).",
        "All three count (above 0, above 0 and above 1 support).",
    ),
    Conclusion(
        4,
        "PPO saw a greater benefit from training with RTA than SAC",
        "The RTA-trained configurations gain more return without RTA over `baseline` under "
        "PPO than under SAC, in the same env and with the same filter.",
        "Per env × filter × RTA-trained configuration, (mean return without RTA of the "
        "configuration − `baseline`'s) under PPO minus the same under SAC (Welch t interval "
        "over the four groups of seeds). Final performance only: the paper also speaks of "
        "sample complexity, which the training curves show and this test does not.",
        "Return decides.",
    ),
    Conclusion(
        5,
        "effective reward shaping is generally more important than safe exploration",
        "Punishing configurations do better without RTA than their non-punishing pairs, and "
        "reward shaping alone (`baseline_punishment`) does better than safe exploration "
        "alone (`rta_no_punishment`).",
        "Per env × algorithm × filter, the difference of mean return without RTA: "
        "`baseline_punishment` − `baseline`, `rta_punishment` − `rta_no_punishment`, and "
        "`baseline_punishment` − `rta_no_punishment` (Welch t intervals).",
        "Return decides; the three comparisons count alike.",
    ),
)


def verdict(comparisons: Sequence[Comparison], conclusion: int) -> str:
    """The verdict of a conclusion from its primary comparisons (see `CONCLUSIONS`)."""
    outcomes = [c.outcome for c in comparisons if c.primary and c.outcome != TOO_FEW]
    if not outcomes:
        return NOT_TESTED
    supports, contradicts = outcomes.count(SUPPORTS), outcomes.count(CONTRADICTS)
    if conclusion == 1:  # "sometimes": one dependent experiment is enough
        if supports:
            return HOLDS
        # It fails only if every experiment is clearly independent of its RTA.
        return DOES_NOT_HOLD if contradicts == len(outcomes) else UNDECIDED
    if supports == len(outcomes):
        return HOLDS
    if supports:
        return IN_PART
    # Intervals that hold the value of no effect are no evidence against the claim.
    return DOES_NOT_HOLD if contradicts else UNDECIDED


class BlockSetting(NamedTuple):
    """What selects an (env, algorithm) block's rows: its task variant, preset and
    evaluation reading (`evaluation.actions`)."""

    variant: str
    preset: str
    actions: str = DETERMINISTIC_ACTIONS


Settings = Mapping[tuple[str, str], tuple[str, ...]]
"""(env, algo) → a `BlockSetting` (or its first fields: the reading then deterministic)."""


def grid_settings(path: str | Path) -> dict[tuple[str, str], BlockSetting]:
    """(env, algo) → the `BlockSetting` of the blocks of a grid file (a block's preset wins
    over the grid's; its `evaluation.actions` override over the grid's, deterministic when
    neither gives one). Only these keys are read, so reading needs no training code.

    Raises:
        ReportDataError: the file cannot be read, has no blocks, or names an unknown
            reading.
    """
    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise ReportDataError(f"{path}: cannot read the grid: {exc}") from None
    if not isinstance(data, dict) or not isinstance(data.get("blocks"), list):
        raise ReportDataError(f"{path}: not a grid file (no blocks list)")
    variant = str(data.get("task_variant", DEFAULT_TASK_VARIANT))
    if variant not in TASK_VARIANTS:
        raise ReportDataError(f"{path}: task_variant {variant!r}; valid: {list(TASK_VARIANTS)}")
    grid_actions = _override_actions(data.get("overrides"), DETERMINISTIC_ACTIONS, path)
    out: dict[tuple[str, str], BlockSetting] = {}
    for block in data["blocks"]:
        preset = str(block.get("preset", data.get("preset", DEFAULT_PRESET)))
        actions = _override_actions(block.get("overrides"), grid_actions, path)
        envs = block["env"] if isinstance(block["env"], list) else [block["env"]]
        algos = block["algo"] if isinstance(block["algo"], list) else [block["algo"]]
        for env in envs:
            for algo in algos:
                out[(str(env), str(algo))] = BlockSetting(variant, preset, actions)
    return out


def _override_actions(overrides: object, default: str, path: str | Path) -> str:
    """The `evaluation.actions` of an overrides mapping (dotted or nested), else `default`."""
    if not isinstance(overrides, Mapping):
        return default
    value = overrides.get("evaluation.actions")
    nested = overrides.get("evaluation")
    if value is None and isinstance(nested, Mapping):
        value = nested.get("actions")
    if value is None:
        return default
    if value not in ACTION_MODES:
        raise ReportDataError(f"{path}: evaluation.actions {value!r}; valid: {list(ACTION_MODES)}")
    return str(value)


def _same_task(label: str, env: str, variant: str) -> bool:
    """Whether a row's variant label is a bare task variant giving `env` the parameters
    of `variant` (the pendulum's task is one under both)."""
    if label not in TASK_VARIANTS or env not in TASK_VARIANTS[variant]:
        return False
    return dict(TASK_VARIANTS[label].get(env, {})) == dict(TASK_VARIANTS[variant][env])


def select_rows(
    table: pd.DataFrame, settings: Settings, actions: str | None = None
) -> pd.DataFrame:
    """The final rows of the grid's setting: per (env, algo) its task and preset, at the
    paper's budget, under its evaluation reading (`actions`, when given, for every block)."""
    final = final_rows(table)
    keep = np.zeros(len(final), dtype=bool)
    for (env, algo), given in settings.items():
        setting = BlockSetting(*given)
        reading = actions or setting.actions
        suffix = "" if reading == DETERMINISTIC_ACTIONS else f"+{reading}_actions"
        chosen = (
            (final["env"] == env)
            & (final["algo"] == algo)
            & (final["preset"] == setting.preset)
            & (final["timestep"] == PAPER_BUDGETS.get((algo, env)))
        ).to_numpy()
        for i in np.flatnonzero(chosen):
            label = str(final[VARIANT_COLUMN].iat[i])
            bare = label.removesuffix(suffix) if label.endswith(suffix) else None
            keep[i] = bare is not None and _same_task(bare, env, setting.variant)
    return final.loc[keep].reset_index(drop=True)


def seed_scores(final: pd.DataFrame) -> pd.DataFrame:
    """Mean return, success and violating steps per cell (`CELL_KEY`) and seed."""
    keys = [*CELL_KEY, "seed"]
    if final.empty:
        return pd.DataFrame(columns=[*keys, *_METRICS])
    return final.groupby(keys, as_index=False)[list(_METRICS)].mean()


_METRICS = ("return", "success", "violations")


class _Scores:
    """Per-seed scores looked up by experiment, and the paper's means beside them."""

    def __init__(self, scores: pd.DataFrame, paper: PaperResults) -> None:
        self.scores = scores
        self.paper = paper
        self.index = {
            key: part.set_index("seed")[list(_METRICS)]
            for key, part in scores.groupby(list(CELL_KEY))
        }

    def seeds(self, env: str, algo: str, rta: str, config: str, eval_rta: bool) -> pd.DataFrame:
        """The seeds' scores of one cell. Without RTA, a configuration trained without it
        is one agent per seed whatever filter labels its rows: its filters' rows pool."""
        if not eval_rta and not trained_with_rta(config) and rta == "*":
            parts = [
                v
                for (e, a, _, c, on), v in self.index.items()
                if (e, a, c, on) == (env, algo, config, False)
            ]
            if not parts:
                return pd.DataFrame(columns=list(_METRICS))
            return pd.concat(parts).groupby(level=0).mean()
        return self.index.get(
            (env, algo, rta, config, eval_rta), pd.DataFrame(columns=list(_METRICS))
        )

    def paper_mean(
        self, env: str, algo: str, rta: str, config: str, eval_rta: bool, metric: str
    ) -> float:
        """The paper's mean of one cell; with rta "*", the mean over its filters' cells."""
        rtas = [r for r in RTA_ORDER if r != "none"] if rta == "*" else [rta]
        found = [self.paper.lookup(algo, env, r, config, eval_rta, metric) for r in rtas]
        values = [f.mean for f in found if f is not None]
        return float(np.mean(values)) if values else math.nan

    def blocks(self) -> list[tuple[str, str]]:
        """The (env, algo) pairs with rows, in the paper's order."""
        present = set(zip(self.scores["env"], self.scores["algo"], strict=True))
        return [(e, a) for e in ENV_ORDER for a in ALGO_ORDER if (e, a) in present]

    def filters(self, env: str, algo: str, config: str) -> list[str]:
        """The filters one configuration has rows with, in the paper's order."""
        have = {k[2] for k in self.index if k[:2] == (env, algo) and k[3] == config}
        return [r for r in RTA_ORDER if r in have and r != "none"]


def _cfg(config: str) -> str:
    return f"`{config}`"


def _dependence(s: _Scores) -> list[Comparison]:
    out = []
    for env, algo in s.blocks():
        for config in RTA_CONFIGS:
            for rta in s.filters(env, algo, config):
                on, off = (
                    s.seeds(env, algo, rta, config, True),
                    s.seeds(env, algo, rta, config, False),
                )
                both = on.index.intersection(off.index)
                effects = {
                    m: paired_effect((on.loc[both, m] - off.loc[both, m]).to_numpy())
                    for m in ("success", "return")
                }
                paper = {
                    m: s.paper_mean(env, algo, rta, config, True, m)
                    - s.paper_mean(env, algo, rta, config, False, m)
                    for m in ("success", "return")
                }
                success, ret = (
                    effects["success"].outcome(SUCCESS_MARGIN),
                    effects["return"].outcome(),
                )
                if TOO_FEW in (success, ret):
                    outcome = TOO_FEW
                elif success == SUPPORTS and ret == SUPPORTS:
                    outcome = SUPPORTS
                else:
                    outcome = INCONCLUSIVE if CONTRADICTS not in (success, ret) else CONTRADICTS
                what = f"{_cfg(config)}, {display_name('rta', rta)}: with − without RTA"
                out.append(
                    Comparison(
                        1, env, algo, what, "success", effects["success"], paper["success"], outcome
                    )
                )
                unsafe = paired_effect(off["violations"].to_numpy())
                out.append(
                    Comparison(
                        1,
                        env,
                        algo,
                        f"{_cfg(config)}, {display_name('rta', rta)}: without RTA",
                        "violating steps",
                        unsafe,
                        s.paper_mean(env, algo, rta, config, False, "interventions_violations"),
                        unsafe.outcome(VIOLATION_MARGIN),
                    )
                )
                out.append(
                    Comparison(
                        1,
                        env,
                        algo,
                        what,
                        "return",
                        effects["return"],
                        paper["return"],
                        ret,
                        primary=False,
                    )
                )
    return out


def _difference(
    s: _Scores,
    number: int,
    env: str,
    algo: str,
    left: tuple[str, str],
    right: tuple[str, str],
    metric: str,
    primary: bool = True,
) -> Comparison:
    """Mean `metric` without RTA of (config, rta) `left` − `right`; rta "*" pools an agent
    trained without RTA over its filters' rows."""
    a = s.seeds(env, algo, left[1], left[0], False)[metric].to_numpy()
    b = s.seeds(env, algo, right[1], right[0], False)[metric].to_numpy()
    effect = contrast_effect([a, b], [1, -1])
    # The paper lists an agent trained without RTA once per filter: take the row of the
    # other side's filter (the mean over its filters when neither side names one).
    named = left[1] if left[1] != "*" else right[1]
    paper = s.paper_mean(env, algo, left[1] if left[1] != "*" else named, left[0], False, metric)
    paper -= s.paper_mean(
        env, algo, right[1] if right[1] != "*" else named, right[0], False, metric
    )

    def name(part: tuple[str, str]) -> str:
        return (
            _cfg(part[0]) if part[1] == "*" else f"{_cfg(part[0])} ({display_name('rta', part[1])})"
        )

    what = f"{name(left)} − {name(right)}, without RTA"
    return Comparison(number, env, algo, what, metric, effect, paper, effect.outcome(), primary)


def _punishing(s: _Scores) -> list[Comparison]:
    out = []
    for env, algo in s.blocks():
        pairs = [(("baseline_punishment", "*"), ("baseline", "*"))]
        pairs += [
            (("rta_punishment", r), ("baseline", "*"))
            for r in s.filters(env, algo, "rta_punishment")
        ]
        for left, right in pairs:
            if (
                s.seeds(env, algo, left[1], left[0], False).empty
                or s.seeds(env, algo, "*", "baseline", False).empty
            ):
                continue
            for metric in ("return", "success"):
                out.append(
                    _difference(s, 2, env, algo, left, right, metric, primary=metric == "return")
                )
    return out


def _explicit_simplex(s: _Scores) -> list[Comparison]:
    out = []
    es = "explicit_simplex"
    for env, algo in s.blocks():
        for config in RTA_CONFIGS:
            filters = s.filters(env, algo, config)
            if es not in filters:
                continue

            def drops(
                rta: str, env: str = env, algo: str = algo, config: str = config
            ) -> np.ndarray:
                on, off = (
                    s.seeds(env, algo, rta, config, True),
                    s.seeds(env, algo, rta, config, False),
                )
                both = on.index.intersection(off.index)
                return (on.loc[both, "return"] - off.loc[both, "return"]).to_numpy()

            def paper_drop(
                rta: str, env: str = env, algo: str = algo, config: str = config
            ) -> float:
                return s.paper_mean(env, algo, rta, config, True, "return") - s.paper_mean(
                    env, algo, rta, config, False, "return"
                )

            for other in filters:
                if other == es:
                    continue
                label = f"{_cfg(config)}: {display_name('rta', other)} vs Explicit Simplex"
                effect = contrast_effect([drops(other), drops(es)], [1, -1])
                paper = paper_drop(other) - paper_drop(es)
                spread = spread_ratio(
                    s.seeds(env, algo, other, config, False)["return"].to_numpy(),
                    s.seeds(env, algo, es, config, False)["return"].to_numpy(),
                )
                paper_spread = math.nan
                po = s.paper.lookup(algo, env, other, config, False, "return")
                pe = s.paper.lookup(algo, env, es, config, False, "return")
                if po is not None and pe is not None and pe.std > 0:
                    paper_spread = po.std / pe.std  # the paper's std pools episodes and seeds
                violations = contrast_effect(
                    [
                        s.seeds(env, algo, other, config, False)["violations"].to_numpy(),
                        s.seeds(env, algo, es, config, False)["violations"].to_numpy(),
                    ],
                    [1, -1],
                )
                paper_violations = s.paper_mean(
                    env, algo, other, config, False, "interventions_violations"
                ) - s.paper_mean(env, algo, es, config, False, "interventions_violations")
                tested = [
                    ("return drop", "return", effect, paper),
                    (
                        "violating steps without RTA",
                        "violating steps",
                        violations,
                        paper_violations,
                    ),
                    ("spread", "spread of return", spread, paper_spread),
                ]
                out += [
                    Comparison(3, env, algo, f"{label}, {what}", metric, e, p, e.outcome())
                    for what, metric, e, p in tested
                ]
    return out


def _ppo_over_sac(s: _Scores) -> list[Comparison]:
    out = []
    envs = [e for e in ENV_ORDER if {(e, "ppo"), (e, "sac")} <= set(s.blocks())]
    for env in envs:
        for config in RTA_CONFIGS:
            for rta in s.filters(env, "ppo", config):
                if rta not in s.filters(env, "sac", config):
                    continue
                groups, paper = [], 0.0
                for algo in ("ppo", "sac"):
                    groups.append(s.seeds(env, algo, rta, config, False)["return"].to_numpy())
                    groups.append(s.seeds(env, algo, "*", "baseline", False)["return"].to_numpy())
                    sign = 1 if algo == "ppo" else -1
                    paper += sign * (
                        s.paper_mean(env, algo, rta, config, False, "return")
                        - s.paper_mean(env, algo, rta, "baseline", False, "return")
                    )
                effect = contrast_effect(groups, [1, -1, -1, 1])
                name = display_name("rta", rta)
                what = f"{_cfg(config)} ({name}) − `baseline`, without RTA: PPO − SAC"
                out.append(
                    Comparison(4, env, "ppo−sac", what, "return", effect, paper, effect.outcome())
                )
    return out


def _shaping(s: _Scores) -> list[Comparison]:
    out = []
    for env, algo in s.blocks():
        rtas = set(s.filters(env, algo, "rta_no_punishment")) | set(
            s.filters(env, algo, "rta_punishment")
        )
        if not s.seeds(env, algo, "*", "baseline_punishment", False).empty:
            out.append(
                _difference(
                    s, 5, env, algo, ("baseline_punishment", "*"), ("baseline", "*"), "return"
                )
            )
        for rta in [r for r in RTA_ORDER if r in rtas]:
            pairs = [
                (("rta_punishment", rta), ("rta_no_punishment", rta)),
                (("baseline_punishment", "*"), ("rta_no_punishment", rta)),
            ]
            for left, right in pairs:
                if (
                    s.seeds(env, algo, left[1], left[0], False).empty
                    or s.seeds(env, algo, right[1], right[0], False).empty
                ):
                    continue
                out.append(_difference(s, 5, env, algo, left, right, "return"))
    return out


def conclusion_comparisons(final: pd.DataFrame, paper: PaperResults) -> list[Comparison]:
    """Every comparison of the five conclusions on these final rows (see `select_rows`)."""
    s = _Scores(seed_scores(final), paper)
    return [*_dependence(s), *_punishing(s), *_explicit_simplex(s), *_ppo_over_sac(s), *_shaping(s)]


def _effect_cell(metric: str, effect: Effect) -> Cell:
    if math.isnan(effect.lower):
        return number_cell(metric, None, effect.point)
    return number_cell(metric, None, effect.point, interval=(effect.lower, effect.upper))


def _block_name(env: str, algo: str) -> str:
    algo_name = "PPO − SAC" if algo == "ppo−sac" else display_name("algo", algo)
    return f"{display_name('env', env)}, {algo_name}"


def comparison_table(number: int, comparisons: Sequence[Comparison]) -> Table:
    """The Markdown table of one conclusion's comparisons."""
    rows = []
    for c in comparisons:
        metric = "success" if c.metric == "success" else "return"
        seeds = " / ".join(str(n) for n in c.effect.seeds)
        rows.append(
            Row(
                (
                    Cell(text=_block_name(c.env, c.algo)),
                    Cell(text=c.what),
                    Cell(text=c.metric),
                    Cell(text=seeds),
                    _effect_cell(metric, c.effect),
                    number_cell(metric, None, c.paper),
                    Cell(text=c.outcome if c.primary else f"({c.outcome})"),
                )
            )
        )
    return Table(
        title=f"Conclusion {number}: the comparisons",
        label=f"conclusion{number}",
        header=("block", "comparison", "metric", "seeds", "ours [95% CI]", "paper", "outcome"),
        align="lllrrrl",
        rows=tuple(rows),
    )


def build_page(
    table: pd.DataFrame,
    settings: Settings,
    *,
    paper: PaperResults | None = None,
    actions: str | None = None,
    command: str = "",
    source_name: str = "",
    source_sha256: str = "",
) -> str:
    """The conclusions page (Markdown) of an episode table under a grid's setting."""
    paper = paper or load_paper_results()
    final = select_rows(table, settings, actions)
    found = conclusion_comparisons(final, paper)
    scores = seed_scores(final)
    lines = [
        "# The paper's five conclusions, tested",
        "",
        'Each of the paper\'s conclusions (its "Conclusions and Future Work") is stated as a '
        "claim that final evaluations can test, with the comparison that tests it, our "
        "effect with a 95% interval over training seeds, the paper's value of the same "
        "comparison from its appendix means (10 seeds; it gives no intervals), and a "
        "verdict. The rows are those of the grid's setting (task variant, preset and "
        f"evaluation reading: {_settings_text(settings, actions)}), at the paper's budgets. "
        "The verdicts are of the runs the table holds; the coverage table says which those "
        "are.",
        "",
        "Intervals are Student t intervals over seeds: paired where the same agents are "
        "evaluated two ways, Welch's where the agents differ, the F distribution for a "
        "ratio of spreads. With two or three seeds a percentile bootstrap interval is about "
        "the range of the seeds and covers far less than 95%; the t interval is wide there, "
        "so an outcome is `supports` or `contradicts` only when the seeds agree by a clear "
        "margin. The outcome of a comparison: `supports` (the interval lies on the claimed "
        "side), `contradicts` (on the other side), `inconclusive` (it holds the value of no "
        "effect), `too few seeds` (a group has fewer than two). Rows in parentheses are "
        "context, not counted. The verdict of a conclusion: `holds` (every counted comparison "
        "supports it), `holds in part` (some do), `does not hold` (none does and some "
        "contradict it), `inconclusive` (every counted comparison is inconclusive: no "
        "evidence either way), `not tested` (no comparison has runs on both sides).",
        "",
        "## Verdicts",
        "",
        *to_markdown(_verdict_table(found)).split("\n"),
        "## Coverage",
        "",
        *_coverage(scores, settings),
    ]
    for c in CONCLUSIONS:
        mine = [x for x in found if x.conclusion == c.number]
        lines += [
            f"## {c.number}. {c.paper_text[0].upper()}{c.paper_text[1:]}",
            "",
            f"**Claim.** {c.claim}",
            "",
            f"**Test.** {c.test} {c.rule}",
            "",
            f"**Verdict: {verdict(mine, c.number)}.**",
            "",
        ]
        if mine:
            lines.append(to_markdown(comparison_table(c.number, mine)).rstrip() + "\n")
        else:
            lines += ["No comparison of this conclusion has runs on both sides in the table.", ""]
    lines += generated_footer(source_name, source_sha256, command)
    return "\n".join(lines) + "\n"


def _settings_text(settings: Settings, actions: str | None) -> str:
    parts = []
    for e in ENV_ORDER:
        for a in ALGO_ORDER:
            if (e, a) in settings:
                setting = BlockSetting(*settings[(e, a)])
                reading = actions or setting.actions
                parts.append(
                    f"{display_name('env', e)} {display_name('algo', a)}: `{setting.variant}`, "
                    f"`{setting.preset}`, {reading} actions"
                )
    return "; ".join(parts)


def _verdict_table(found: Sequence[Comparison]) -> Table:
    """One row per conclusion: the paper's words, the claim, its outcomes and the verdict."""
    rows = []
    for c in CONCLUSIONS:
        mine = [x for x in found if x.conclusion == c.number and x.primary]
        counts = " / ".join(
            str(sum(x.outcome == o for x in mine))
            for o in (SUPPORTS, CONTRADICTS, INCONCLUSIVE, TOO_FEW)
        )
        decided = verdict([x for x in found if x.conclusion == c.number], c.number)
        texts = (str(c.number), c.paper_text, c.claim, counts)
        rows.append(Row((*(Cell(text=t) for t in texts), Cell(text=decided, bold=True))))
    header = (
        "#",
        "the paper",
        "the claim tested",
        "comparisons (supports / contradicts / inconclusive / too few)",
        "verdict",
    )
    return Table(title="", label="verdicts", header=header, align="lllll", rows=tuple(rows))


def _coverage(scores: pd.DataFrame, settings: Settings) -> list[str]:
    configs = ("baseline", "baseline_punishment", *RTA_CONFIGS)
    rows = []
    for env in ENV_ORDER:
        for algo in ALGO_ORDER:
            if (env, algo) not in settings:
                continue
            part = scores[(scores["env"] == env) & (scores["algo"] == algo)]
            cells = [Cell(text=f"{display_name('env', env)}, {display_name('algo', algo)}")]
            for config in configs:
                sel = part[part["config"] == config]
                if sel.empty:
                    text = "–"
                elif not trained_with_rta(config):
                    n = sel["seed"].nunique()
                    text = f"{n} seed{'s' if n != 1 else ''}"
                else:
                    per = sel.groupby("rta")["seed"].nunique()
                    text = ", ".join(
                        f"{display_name('rta', r)} {per[r]}" for r in RTA_ORDER if r in per.index
                    )
                cells.append(Cell(text=text))
            rows.append(Row(tuple(cells)))
    header = ("block", *(f"`{c}`" for c in configs))
    table = Table("", "coverage", header, "l" * len(header), tuple(rows))
    return [
        "Trained agents (seeds) per env × algorithm and configuration in the selected rows; "
        "a configuration trained with the RTA counts per filter.",
        "",
        *to_markdown(table).split("\n"),
    ]


def conclusions_command(source: str, grid: str, actions: str | None, out: str) -> str:
    """The command line that writes the page again."""
    parts = [*REPORT_COMMAND.split(), PAGE, source, "--grid", grid]
    if actions is not None:
        parts += ["--actions", actions]
    return " ".join(shlex.quote(p) for p in [*parts, "--out", out])


def write_conclusions_page(
    source: str,
    out: str = DEFAULT_OUT,
    *,
    grid: str = DEFAULT_GRID,
    actions: str | None = None,
) -> str:
    """Read an episode table, write its conclusions page (`rta-ablate report conclusions`).

    Args:
        source: the episode table (`rta-ablate collect`): .csv, .csv.gz or .parquet; its
            path is written into the page's footer as given.
        out: the page to write.
        grid: the grid file whose setting selects the rows (`grid_settings`).
        actions: the evaluation reading of every block; None (default) each block's own,
            the grid's `evaluation.actions` (`grid_settings`).

    Returns:
        The page written.

    Raises:
        ReportDataError: the table or the grid cannot be read or used.
        OSError: the page cannot be written.
    """
    page = build_page(
        read_table(source),
        grid_settings(grid),
        actions=actions,
        command=conclusions_command(source, grid, actions, out),
        source_name=source,
        source_sha256=file_sha256(source),
    )
    write_page(out, page)
    return page
