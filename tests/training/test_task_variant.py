"""A run's task variant, env parameters and filter parameters: resolved, recorded, used."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rta_ablation.training import (
    RunConfig,
    RunSpec,
    TrainingConfigError,
    load_yaml,
    resolve_config,
    train,
)
from rta_ablation.training.factory import make_plain_env, make_rta_env
from tests.training.helpers import collect, ppo_overrides, tiny_spec


def test_variant_and_filter_parameters_are_written_and_rebuild_the_same_envs(
    tmp_path: Path,
) -> None:
    overrides = ppo_overrides(
        task_variant="act3",
        rta_params={"admissible": "design"},
        env_overrides={"max_steps": 20, "speed_limit_offset": 10.0},
    )
    spec = tiny_spec(
        tmp_path,
        env="docking2d",
        algo="ppo",
        rta="implicit_simplex",
        config="rta_punishment",
        seed=3,
        overrides=overrides,
    )
    result = train(spec)
    saved = load_yaml(RunConfig, result.run_dir / "config.yaml")
    assert saved == result.config
    assert saved.task_variant == "act3"
    assert saved.rta_params == {"admissible": "design"}
    params = saved.env_overrides
    # Every parameter is written, the run's own override wins over the variant's value.
    assert params["speed_limit_offset"] == 10.0
    assert params["observation_scale"] == [100.0, 0.5]
    assert params["max_steps"] == 20
    assert params["mean_motion"] == 0.001027 and params["docking_radius"] == 20.0
    provenance = json.loads((result.run_dir / "provenance.json").read_text())
    assert provenance["env_id"] == "rta_ablation/Docking2D-v0"
    # The saved config rebuilds the env and filter the run used.
    env = make_plain_env(saved).unwrapped
    assert env.params.observation_scale == (100.0, 0.5)
    assert env.constraints[0].offset == 10.0
    wrapped = make_rta_env(saved)
    assert wrapped is not None
    # admissible "design" with the paper profile: the implicit simplex checks 0.2 + 2n·d.
    assert wrapped.rta.barriers.barriers[0].h.v0 == pytest.approx(0.2)


def test_the_learner_sees_scaled_observations(tmp_path: Path) -> None:
    learner, recorded = collect(
        tmp_path,
        env="docking2d",
        algo="ppo",
        rta="explicit_simplex",
        config="rta_punishment",
        seed=4,
        overrides=ppo_overrides(task_variant="act3", env_overrides={"max_steps": 20}),
    )
    obs = learner.model.rollout_buffer.observations.reshape(-1, 4)
    # Start 100–150 m out at rest: scaled positions have norm 1.0–1.5, velocities ~0.
    norms = np.linalg.norm(obs[:, :2], axis=1)
    assert norms.max() <= 1.6 and norms.min() >= 0.9
    assert recorded.infos  # the rollout ran under the filter on the true (unscaled) state
    assert all(i["rta"] is not None for i in recorded.infos)


@pytest.mark.parametrize(
    ("rta", "overrides", "match"),
    [
        (
            "implicit_asif",
            {"task_variant": "act4"},
            r"unknown task_variant 'act4'; valid: \['literal', 'act3'\]",
        ),
        ("implicit_asif", {"env_overrides": {"speed_limit_offset": -3.0}}, "speed_limit_offset"),
        ("implicit_asif", {"rta_params": {"admissible": "both"}}, "admissible must be one of"),
        ("implicit_asif", {"rta_params": {"horizon": -1}}, "horizon must be"),
        ("none", {"rta_params": {"horizon": 3}}, "without RTA"),
    ],
)
def test_bad_values_fail_before_training_naming_the_key(rta, overrides, match) -> None:
    config = "rta_punishment" if rta != "none" else "baseline"
    spec = tiny_spec(
        Path("unused"),
        env="docking2d",
        algo="ppo",
        rta=rta,
        config=config,
        seed=1,
        overrides=overrides,
    )
    with pytest.raises(TrainingConfigError, match=match):
        resolve_config(spec)


def test_train_takes_the_task_variant_on_its_command_line() -> None:
    import argparse

    from rta_ablation.training.cli import _overrides, register

    parser = argparse.ArgumentParser(prog="rta-ablate")
    register(parser.add_subparsers(dest="command", required=True))
    argv = ["train", "--env", "docking2d", "--algo", "ppo", "--config", "baseline"]
    args = parser.parse_args([*argv, "--seed", "1", "--task-variant", "act3"])
    overrides = _overrides(args)
    assert overrides == {"task_variant": "act3"}
    config, _ = resolve_config(RunSpec(env="docking2d", algo="ppo", overrides=overrides))
    assert config.task_variant == "act3"
    assert config.env_overrides["speed_limit_offset"] == 20.0
    with pytest.raises(SystemExit):  # an unknown variant is refused, naming the choices
        parser.parse_args([*argv, "--seed", "1", "--task-variant", "text"])
