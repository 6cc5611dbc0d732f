"""The conclusions page: its intervals, its verdict rules, its row selection, its bytes."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import scipy.stats
import yaml

from rta_ablation.cli import main
from rta_ablation.report.conclusions import (
    DOES_NOT_HOLD,
    HOLDS,
    IN_PART,
    NOT_TESTED,
    UNDECIDED,
    Comparison,
    build_page,
    conclusion_comparisons,
    grid_settings,
    select_rows,
    verdict,
)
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
from rta_ablation.report.load import ReportDataError
from rta_ablation.report.paper import PaperResults

ROOT = Path(__file__).resolve().parents[2]
NO_PAPER = PaperResults(values={})
SETTINGS = {("docking2d", "ppo"): ("act3", "sb3"), ("docking2d", "sac"): ("act3", "spinup")}


def test_paired_interval_is_the_one_sample_t_interval() -> None:
    diffs = [1.0, 2.5, 0.5, 3.0]
    ours = paired_effect(diffs)
    ref = scipy.stats.ttest_1samp(diffs, 0.0).confidence_interval(0.95)
    assert ours.point == pytest.approx(np.mean(diffs))
    assert (ours.lower, ours.upper) == pytest.approx((ref.low, ref.high))
    assert math.isnan(paired_effect([1.0]).lower)


def test_two_group_contrast_is_welchs_interval() -> None:
    a, b = [3.0, 4.0, 6.5], [1.0, 1.5, 0.0, 2.0]
    ours = contrast_effect([a, b], [1, -1])
    ref = scipy.stats.ttest_ind(a, b, equal_var=False).confidence_interval(0.95)
    assert (ours.lower, ours.upper) == pytest.approx((ref.low, ref.high))
    assert ours.seeds == (3, 4)


def test_spread_ratio_interval_covers_the_truth_about_95_percent() -> None:
    rng = np.random.default_rng(0)
    hits = 0
    for _ in range(2000):
        effect = spread_ratio(rng.normal(0, 2, 5), rng.normal(0, 1, 4))
        hits += effect.lower <= 2.0 <= effect.upper
    assert 0.93 < hits / 2000 < 0.97


def test_outcomes_and_verdicts() -> None:
    assert Effect(1.0, 0.5, 1.5, (3,)).outcome() == SUPPORTS
    assert Effect(-1.0, -1.5, -0.5, (3,)).outcome() == CONTRADICTS
    assert Effect(0.1, -0.5, 0.7, (3,)).outcome() == INCONCLUSIVE
    assert Effect(0.1, 0.02, 0.2, (3,)).outcome(margin=0.05) == INCONCLUSIVE
    assert Effect(1.0, math.nan, math.nan, (1,)).outcome() == TOO_FEW

    def c(number: int, outcome: str, primary: bool = True) -> Comparison:
        return Comparison(
            number, "e", "a", "w", "return", Effect(0, 0, 0, (2,)), 0, outcome, primary
        )

    assert verdict([], 2) == NOT_TESTED
    assert verdict([c(2, TOO_FEW)], 2) == NOT_TESTED
    assert verdict([c(2, SUPPORTS), c(2, SUPPORTS), c(2, CONTRADICTS, False)], 2) == HOLDS
    assert verdict([c(2, SUPPORTS), c(2, INCONCLUSIVE)], 2) == IN_PART
    assert verdict([c(2, INCONCLUSIVE), c(2, CONTRADICTS)], 2) == DOES_NOT_HOLD
    # Intervals that all hold "no effect" decide nothing.
    assert verdict([c(2, INCONCLUSIVE), c(2, INCONCLUSIVE)], 2) == UNDECIDED
    # Conclusion 1 claims "sometimes": one dependent experiment is enough, and it fails
    # only when every experiment is clearly independent of its RTA.
    assert verdict([c(1, SUPPORTS), c(1, INCONCLUSIVE), c(1, INCONCLUSIVE)], 1) == HOLDS
    assert verdict([c(1, INCONCLUSIVE), c(1, CONTRADICTS)], 1) == UNDECIDED
    assert verdict([c(1, CONTRADICTS), c(1, CONTRADICTS)], 1) == DOES_NOT_HOLD


def _rows(
    config: str,
    rta: str,
    eval_rta: bool,
    per_seed: dict[int, tuple[float, float]],
    *,
    algo: str = "ppo",
    variant: str = "act3",
    preset: str = "sb3",
    timestep: int = 1_056_400,
) -> list[dict[str, object]]:
    """Four final episodes per seed with the seed's (mean return, success rate in
    quarters)."""
    out = []
    for seed, (ret, success) in per_seed.items():
        for episode in range(4):
            out.append(
                {
                    "run": f"{config}-{rta}-{seed}",
                    "variant": variant,
                    "env": "docking2d",
                    "algo": algo,
                    "rta": rta,
                    "config": config,
                    "seed": seed,
                    "preset": preset,
                    "phase": "final",
                    "timestep": timestep,
                    "eval_rta": eval_rta,
                    "episode": episode,
                    "eval_seed": episode,
                    "return": ret + (episode - 1.5) * 0.01,
                    "length": 100,
                    "success": episode < round(4 * success),
                    "interventions": 0,
                    "violations": 0,
                    "correction": 0.0,
                    "infeasible": 0,
                    "termination_reason": "success",
                    "worst_constraint": 0.0,
                }
            )
    return out


def _table(parts: Sequence[list[dict[str, object]]]) -> pd.DataFrame:
    return pd.DataFrame([r for part in parts for r in part])


SEEDS = (1, 2, 3)


def _synthetic() -> pd.DataFrame:
    """Baseline agents at −10, punishing ones at +2 (both ways); `rta_no_punishment`
    agents dock with the RTA and fail without it (dependent)."""
    parts = []
    for rta in ("explicit_simplex", "implicit_simplex"):
        for on in (True, False):
            parts.append(_rows("baseline", rta, on, {s: (-10.0 + 0.3 * s, 0.5) for s in SEEDS}))
            parts.append(
                _rows("baseline_punishment", rta, on, {s: (2.0 + 0.1 * s, 1.0) for s in SEEDS})
            )
        parts.append(_rows("rta_punishment", rta, True, {s: (2.0 + 0.2 * s, 1.0) for s in SEEDS}))
        parts.append(_rows("rta_punishment", rta, False, {s: (2.0 + 0.2 * s, 1.0) for s in SEEDS}))
    parts.append(
        _rows("rta_no_punishment", "explicit_simplex", True, {s: (5.0 + s, 1.0) for s in SEEDS})
    )
    parts.append(
        _rows("rta_no_punishment", "explicit_simplex", False, {s: (-30.0 - s, 0.1) for s in SEEDS})
    )
    return _table(parts)


def test_the_conclusions_on_a_table_with_known_effects() -> None:
    final = select_rows(_synthetic(), SETTINGS)
    found = conclusion_comparisons(final, NO_PAPER)
    by = {n: [c for c in found if c.conclusion == n] for n in range(1, 6)}
    # 1: the rta_no_punishment agents are dependent; the punishing ones are not.
    dependent = [c for c in by[1] if c.primary and c.outcome == SUPPORTS]
    assert [c.what.split(",")[0] for c in dependent] == ["`rta_no_punishment`"]
    assert verdict(by[1], 1) == HOLDS
    # 2: every punishing configuration beats baseline without RTA by about 12.
    primary = [c for c in by[2] if c.primary]
    assert len(primary) == 3 and {c.outcome for c in primary} == {SUPPORTS}
    assert primary[0].effect.point == pytest.approx(12.0 - 0.4, abs=1e-9)
    assert verdict(by[2], 2) == HOLDS
    # 4: no SAC rows, so PPO and SAC are not compared.
    assert verdict(by[4], 4) == NOT_TESTED
    # 5: shaping beats safe exploration.
    assert verdict(by[5], 5) == HOLDS


def test_selection_keeps_the_grids_setting_only() -> None:
    table = _table(
        [
            _rows("baseline", "explicit_simplex", False, {1: (1.0, 1.0), 2: (2.0, 1.0)}),
            _rows("baseline", "explicit_simplex", False, {3: (9.0, 1.0)}, variant="literal"),
            _rows("baseline", "explicit_simplex", False, {4: (9.0, 1.0)}, preset="spinup"),
            _rows("baseline", "explicit_simplex", False, {5: (9.0, 1.0)}, timestep=211_280),
            _rows(
                "baseline",
                "explicit_simplex",
                False,
                {6: (9.0, 1.0)},
                variant="act3+raw_actions",
            ),
        ]
    )
    kept = select_rows(table, SETTINGS)
    assert sorted(set(kept["seed"])) == [1, 2]
    sampled = table.assign(actions="deterministic")
    sampled.loc[sampled["seed"] == 2, "actions"] = "sampled"
    assert sorted(set(select_rows(sampled, SETTINGS)["seed"])) == [1]
    assert sorted(set(select_rows(sampled, SETTINGS, "sampled")["seed"])) == [2]


def test_the_pendulums_task_is_one_under_both_variants() -> None:
    rows = _rows("baseline", "implicit_simplex", False, {1: (980.0, 1.0)}, variant="literal")
    for row in rows:
        row["env"], row["timestep"], row["preset"] = "pendulum", 400_000, "spinup"
    kept = select_rows(_table([rows]), {("pendulum", "ppo"): ("act3", "spinup")})
    assert len(kept) == 4


def test_grid_settings_read_the_blocks_presets_and_readings() -> None:
    settings = grid_settings(ROOT / "configs" / "grid.yaml")
    assert settings[("docking2d", "ppo")] == ("act3", "sb3", "deterministic")
    assert settings[("docking3d", "sac")] == ("act3", "spinup", "sampled")
    assert settings[("pendulum", "ppo")] == ("act3", "spinup", "deterministic")
    assert settings[("pendulum", "sac")] == ("act3", "spinup", "sampled")


@pytest.mark.parametrize(
    ("grid_overrides", "block_overrides", "expected"),
    [
        (None, None, "deterministic"),
        ({"evaluation.actions": "sampled"}, None, "sampled"),
        (
            {"evaluation.actions": "sampled"},
            {"evaluation.actions": "deterministic"},
            "deterministic",
        ),
        (None, {"evaluation": {"actions": "sampled"}}, "sampled"),
    ],
)
def test_a_blocks_reading_overrides_the_grids(
    tmp_path: Path, grid_overrides: Any, block_overrides: Any, expected: str
) -> None:
    block: dict[str, Any] = {"env": "pendulum", "algo": "sac", "rta": "none", "config": "baseline"}
    if block_overrides:
        block["overrides"] = block_overrides
    grid: dict[str, Any] = {"name": "g", "seeds": [1], "blocks": [block]}
    if grid_overrides:
        grid["overrides"] = grid_overrides
    path = tmp_path / "g.yaml"
    path.write_text(yaml.safe_dump(grid), encoding="utf-8")
    assert grid_settings(path)[("pendulum", "sac")].actions == expected


def test_an_unknown_reading_in_the_grid_is_named(tmp_path: Path) -> None:
    block = {"env": "pendulum", "algo": "sac", "rta": "none", "config": "baseline"}
    grid = {
        "name": "g",
        "seeds": [1],
        "blocks": [{**block, "overrides": {"evaluation.actions": "noisy"}}],
    }
    path = tmp_path / "g.yaml"
    path.write_text(yaml.safe_dump(grid), encoding="utf-8")
    with pytest.raises(
        ReportDataError, match=r"evaluation.actions 'noisy'; valid: \['deterministic', 'sampled'\]"
    ):
        grid_settings(path)


def test_each_block_selects_its_own_reading() -> None:
    table = _table(
        [
            _rows("baseline", "explicit_simplex", False, {1: (1.0, 1.0)}),
            _rows(
                "baseline",
                "explicit_simplex",
                False,
                {2: (2.0, 1.0)},
                variant="act3+sampled_actions",
            ),
        ]
    )
    sampled = {key: (*value, "sampled") for key, value in SETTINGS.items()}
    assert sorted(set(select_rows(table, sampled)["seed"])) == [2]
    assert sorted(set(select_rows(table, SETTINGS)["seed"])) == [1]
    # A reading given for every block wins over the blocks' own.
    assert sorted(set(select_rows(table, sampled, "deterministic")["seed"])) == [1]


def test_grid_settings_default_to_the_grid_loaders_preset(tmp_path: Path) -> None:
    from rta_ablation.experiment.grid import parse_grid

    grid = {
        "name": "g",
        "seeds": [1],
        "blocks": [{"env": "pendulum", "algo": "ppo", "rta": "none", "config": "baseline"}],
    }
    path = tmp_path / "g.yaml"
    path.write_text(yaml.safe_dump(grid), encoding="utf-8")
    assert grid_settings(path)[("pendulum", "ppo")][1] == parse_grid(grid).preset == "sb3"


def test_the_page_names_every_verdict_and_is_byte_identical() -> None:
    table = _synthetic()
    page = build_page(table, SETTINGS, paper=NO_PAPER, command="cmd", source_name="t")
    again = build_page(
        table.sample(frac=1.0, random_state=1),
        SETTINGS,
        paper=NO_PAPER,
        command="cmd",
        source_name="t",
    )
    assert page == again
    for number in range(1, 6):
        assert f"| {number} | " in page
    assert "**not tested**" in page  # conclusion 4


def test_the_committed_page_regenerates_byte_for_byte(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    committed = (ROOT / "docs" / "conclusions.md").read_text(encoding="utf-8")
    program, *args = committed.rsplit("```", 2)[-2].split()
    assert (program, *args[:2]) == ("rta-ablate", "report", "conclusions")
    out_at = args.index("--out") + 1
    assert args[out_at] == "docs/conclusions.md"
    scratch = tmp_path / "page.md"
    args[out_at] = str(scratch)
    monkeypatch.chdir(ROOT)
    assert main(args) == 0
    regenerated = scratch.read_text(encoding="utf-8").replace(str(scratch), "docs/conclusions.md")
    assert regenerated == committed


def test_a_missing_table_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["report", "conclusions", str(tmp_path / "none.csv"), "--out", str(tmp_path / "x.md")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not exist" in err[0]
