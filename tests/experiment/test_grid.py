"""Grid files: validation with one-line errors, the paper grid's size, stable ids."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from rta_ablation.cli import main
from rta_ablation.experiment.grid import (
    GridError,
    grid_to_yaml,
    load_grid,
    parse_grid,
    plan_grid,
)

from .conftest import TINY_GRID, rta_cli

ROOT = Path(__file__).resolve().parents[2]


def test_paper_grid_dry_run_plans_880_agents_in_640_trainings(capsys) -> None:
    assert main(["run", str(ROOT / "configs" / "grid.yaml"), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "total: 880 agents, 640 trainings" in out


def test_paper_grid_axes() -> None:
    plan = plan_grid(load_grid(ROOT / "configs" / "grid.yaml"))
    pendulum = [a.config for a in plan.agents if a.config.env == "pendulum"]
    assert {c.rta for c in pendulum} == {"implicit_simplex"}
    assert "baseline_punishment" not in {c.configuration for c in pendulum}
    assert {c.seed for c in pendulum} == {
        1630,
        2241,
        2320,
        2990,
        3281,
        4930,
        5640,
        8005,
        9348,
        9462,
    }
    docking = [a.config for a in plan.agents if a.config.env != "pendulum"]
    assert len({(c.rta, c.configuration) for c in docking}) == 20
    # Docking evaluates with the batched forward pass; the pendulum, whose returns under its
    # filter move with the actions' last bits, with the bitwise one.
    assert {c.evaluation.forward for c in docking} == {"batched"}
    assert {c.evaluation.forward for c in pendulum} == {"per_row"}
    # Paper budgets come from the presets: 100 PPO epochs of 10564 steps on docking.
    assert {c.total_timesteps for c in docking if c.algo == "ppo"} == {1_056_400}
    # The reading that reproduces the paper's docking cells; Spinning Up's semantics except
    # for PPO docking, whose cells reproduce with SB3's PPO (docs/reproduction.md).
    assert {a.config.task_variant for a in plan.agents} == {"act3"}
    assert {c.env_overrides["speed_limit_offset"] for c in docking} == {20.0}
    presets = {(c.env, c.algo): c.preset for c in (a.config for a in plan.agents)}
    assert presets == {
        ("pendulum", "ppo"): "spinup",
        ("pendulum", "sac"): "spinup",
        ("docking2d", "ppo"): "sb3",
        ("docking3d", "ppo"): "sb3",
        ("docking2d", "sac"): "spinup",
        ("docking3d", "sac"): "spinup",
    }


def test_smoke_grid_covers_envs_algorithms_filters_configurations() -> None:
    plan = plan_grid(load_grid(ROOT / "configs" / "smoke.yaml"))
    configs = [a.config for a in plan.agents]
    assert {c.env for c in configs} == {"pendulum", "docking2d", "docking3d"}
    assert {c.algo for c in configs} == {"ppo", "sac"}
    assert len({c.rta for c in configs}) >= 2
    assert len({c.configuration for c in configs}) >= 3
    assert len({c.seed for c in configs}) == 2


def test_ids_are_stable_and_shared_trainings_grouped() -> None:
    first = plan_grid(parse_grid(TINY_GRID))
    second = plan_grid(parse_grid(TINY_GRID))
    assert [a.run_id for a in first.agents] == [a.run_id for a in second.agents]
    assert len(first.agents) == 6 and len(first.trainings) == 4
    shared = [t for t in first.trainings if len(t.agents) == 2]
    assert len(shared) == 2
    assert all(
        {a.config.rta for a in t.agents} == {"explicit_simplex", "implicit_asif"} for t in shared
    )


@pytest.mark.parametrize("grid", ["smoke.yaml", "reproduction/docking2d_ppo_sb3.yaml"])
def test_the_grid_stored_beside_the_results_loads_back_to_the_same_plan(grid: str) -> None:
    text = (Path(__file__).resolve().parents[2] / "configs" / grid).read_text()
    spec = parse_grid(yaml.safe_load(text))
    stored = parse_grid(yaml.safe_load(grid_to_yaml(spec)))
    assert [a.run_id for a in plan_grid(stored).agents] == [
        a.run_id for a in plan_grid(spec).agents
    ]


def test_run_ids_of_the_study_envs_are_those_of_finished_results_folders() -> None:
    """Folder names are how a resumed grid finds its finished runs: these are the tiny
    grid's before runs recorded their imports, and listing modules changes none of them.
    They were trained when `literal` was the default task variant: naming it keeps them."""
    expected = [
        ("pendulum_ppo_implicit_simplex_rta_punishment_sb3_seed1-9a3080fea464", "9a3080fea464"),
        ("pendulum_ppo_implicit_simplex_rta_punishment_sb3_seed2-376827330a07", "376827330a07"),
        ("docking2d_ppo_explicit_simplex_baseline_sb3_seed1-8700e03a233a", "0572c0a5d7aa"),
        ("docking2d_ppo_explicit_simplex_baseline_sb3_seed2-f81e5b5c1295", "334545fbc944"),
        ("docking2d_ppo_implicit_asif_baseline_sb3_seed1-a8570976944d", "0572c0a5d7aa"),
        ("docking2d_ppo_implicit_asif_baseline_sb3_seed2-4cdaa60a829d", "334545fbc944"),
    ]
    literal = {**TINY_GRID, "task_variant": "literal"}
    for grid in (literal, {**literal, "imports": ["tests.user_code_example"]}):
        plan = plan_grid(parse_grid(grid))
        assert [(a.folder, a.training_id) for a in plan.agents] == expected
    # Without a variant the runs are act3's: another task, other ids.
    fresh = plan_grid(parse_grid(TINY_GRID)).agents
    assert {a.config.task_variant for a in fresh} == {"act3"}
    assert not {a.folder for a in fresh} & {folder for folder, _ in expected}
    assert plan.agents[0].config.imports == ("tests.user_code_example",)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"colour": "red"}, "colour: unknown key; valid keys:"),
        (
            {
                "blocks": [
                    {
                        "env": "pendulum",
                        "algo": "ppo",
                        "rta": "none",
                        "config": "baseline",
                        "sede": 3,
                    }
                ]
            },
            "blocks[0].sede: unknown key",
        ),
        (
            {"blocks": [{"env": "cartpole", "algo": "ppo", "rta": "none", "config": "baseline"}]},
            "blocks[0].env: unknown value 'cartpole'; valid: ['pendulum', 'docking2d'",
        ),
        (
            {
                "blocks": [
                    {"env": "pendulum", "algo": ["ppo", "a2c"], "rta": "none", "config": "baseline"}
                ]
            },
            "blocks[0].algo[1]: unknown value 'a2c'",
        ),
        ({"seeds": []}, "seeds: must be a non-empty list"),
        ({"rta_profile": "nasa"}, "rta_profile: unknown value 'nasa'"),
        (
            {"task_variant": "act4"},
            "task_variant: unknown value 'act4'; valid: ['literal', 'act3']",
        ),
        ({"task_variant": 3}, "task_variant: must be a string"),
    ],
)
def test_bad_grids_name_the_key_path_and_the_valid_choices(change, message) -> None:
    with pytest.raises(GridError) as err:
        parse_grid({**TINY_GRID, **change})
    assert message in str(err.value)


def test_a_block_can_choose_its_own_preset() -> None:
    block = {"env": "docking2d", "algo": "ppo", "rta": "explicit_simplex", "config": "baseline"}
    grid = {**TINY_GRID, "preset": "spinup", "blocks": [block, {**block, "preset": "sb3"}]}
    plan = plan_grid(parse_grid(grid))
    presets = sorted({(a.config.preset, a.config.ppo.style) for a in plan.agents})
    assert presets == [("sb3", "sb3"), ("spinup", "spinup")]
    with pytest.raises(GridError, match=r"blocks\[0\]\.preset: must be a preset name"):
        parse_grid({**grid, "blocks": [{**block, "preset": 3}]})


def test_task_variant_reaches_every_run_and_a_block_can_change_it() -> None:
    grid = {
        **TINY_GRID,
        "task_variant": "act3",
        "blocks": [
            {"env": "docking2d", "algo": "ppo", "rta": "explicit_simplex", "config": "baseline"},
            {
                "env": "docking2d",
                "algo": "ppo",
                "rta": "explicit_simplex",
                "config": "baseline",
                "overrides": {"task_variant": "literal"},
            },
        ],
    }
    plan = plan_grid(parse_grid(grid))
    by_variant = {a.config.task_variant: a.config for a in plan.agents}
    assert set(by_variant) == {"act3", "literal"}
    assert by_variant["act3"].env_overrides["speed_limit_offset"] == 20.0
    assert by_variant["literal"].env_overrides["speed_limit_offset"] == 0.0
    # Different tasks are different trainings.
    assert len(plan.trainings) == len(plan.agents) == 2 * len(TINY_GRID["seeds"])


def test_unresolvable_runs_are_caught_before_anything_runs() -> None:
    grid = {
        **TINY_GRID,
        "blocks": [{"env": "pendulum", "algo": "ppo", "rta": "implicit_simplex", "config": "nsa"}],
    }
    # Every name is valid, but NSA needs an off-policy algorithm: only resolving says so.
    with pytest.raises(GridError, match=r"blocks\[0\] \(env=pendulum.*off-policy"):
        plan_grid(parse_grid(grid))
    grid["blocks"][0]["config"] = "rta_punishment"
    grid["blocks"][0]["rta"] = "none"
    with pytest.raises(GridError, match="rta_punishment"):
        plan_grid(parse_grid(grid))


def test_malformed_unknown_and_missing_files_exit_2_with_one_line(tmp_path: Path) -> None:
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("name: x\nseeds: [1\n", encoding="utf-8")
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text(
        yaml.safe_dump(
            {
                **TINY_GRID,
                "blocks": [
                    {
                        "env": "pendulum",
                        "algo": "ppo",
                        "rta": "implicit_simplx",
                        "config": "baseline",
                    }
                ],
            }
        ),
        encoding="utf-8",
    )
    results = tmp_path / "results"
    for path, text in (
        (bad_yaml, "malformed YAML (line 3"),
        (unknown, "unknown value 'implicit_simplx'"),
        (tmp_path / "missing.yaml", "no such grid file"),
    ):
        proc = rta_cli("run", str(path), "--results", str(results), cwd=tmp_path)
        assert proc.returncode == 2, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and text in lines[0], proc.stderr
        assert not results.exists()  # no run started


def test_execution_only_keys_change_no_id() -> None:
    sequential = dict(TINY_GRID, overrides={**TINY_GRID["overrides"], "evaluation.batched": False})
    first = plan_grid(parse_grid(TINY_GRID))
    second = plan_grid(parse_grid(sequential))
    assert {a.config.evaluation.batched for a in first.agents} == {True}
    assert {a.config.evaluation.batched for a in second.agents} == {False}
    assert [(a.run_id, a.training_id, a.folder) for a in first.agents] == [
        (a.run_id, a.training_id, a.folder) for a in second.agents
    ]


LEVEL_GRID = {
    **TINY_GRID,
    "blocks": [
        {
            "env": "pendulum",
            "algo": "ppo",
            "rta": "implicit_simplex",
            "config": ["rta_no_punishment", "rta_punishment"],
            "punishment_scale": [0.25, 1, 4],
        }
    ],
}


def test_punishment_level_axis_expands_the_punishing_configurations_only() -> None:
    plan = plan_grid(parse_grid(LEVEL_GRID))
    levels = sorted((a.config.configuration, a.config.punishment_scale) for a in plan.agents)
    # 2 seeds × (1 unpunished + 3 levels).
    assert len(plan.agents) == 8 and len(plan.trainings) == 8
    assert set(levels) == {
        ("rta_no_punishment", 1.0),
        ("rta_punishment", 0.25),
        ("rta_punishment", 1.0),
        ("rta_punishment", 4.0),
    }
    # Level 1 is the plain run: same id as a grid without the axis.
    plain = plan_grid(parse_grid({**LEVEL_GRID, "blocks": [TINY_GRID["blocks"][0]]}))
    ids = {a.run_id for a in plan.agents}
    assert {a.run_id for a in plain.agents} <= ids
    scaled = [a for a in plan.agents if a.config.punishment_scale == 4.0]
    assert all(a.folder == f"{a.config.run_name}-{a.run_id}" for a in scaled)
    assert all(a.config.run_name.endswith("_punish4") for a in scaled)
    stored = parse_grid(yaml.safe_load(grid_to_yaml(parse_grid(LEVEL_GRID))))
    assert [a.run_id for a in plan_grid(stored).agents] == [a.run_id for a in plan.agents]
    assert "punishment_scale" not in grid_to_yaml(parse_grid(TINY_GRID))


@pytest.mark.parametrize(
    ("block", "message"),
    [
        ({"punishment_scale": [1, 0]}, "blocks[0].punishment_scale[1] must be a finite number > 0"),
        ({"punishment_scale": [2, 2.0]}, "blocks[0].punishment_scale: repeated levels"),
        ({"punishment_scale": []}, "blocks[0].punishment_scale: must name at least one level"),
        (
            {"config": "baseline", "rta": "none", "punishment_scale": 2},
            "blocks[0].punishment_scale: the block has no punishing configuration",
        ),
        (
            {"punishment_scale": 2, "overrides": {"punishment_scale": 3}},
            "given both as an axis and in the block's overrides",
        ),
    ],
)
def test_bad_punishment_levels_name_the_block(block: dict, message: str) -> None:
    grid = {**LEVEL_GRID, "blocks": [{**LEVEL_GRID["blocks"][0], **block}]}
    with pytest.raises(GridError) as err:
        parse_grid(grid)
    assert message in str(err.value)
