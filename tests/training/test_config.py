"""Config dataclasses, their YAML form, and the presets shipped in the package."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from rta_ablation.training import (
    EvalConfig,
    PPOConfig,
    Preset,
    RunConfig,
    SACConfig,
    TrainingConfigError,
    apply_overrides,
    available_presets,
    dump_yaml,
    load_preset,
    load_yaml,
    presets_dir,
)
from rta_ablation.training.config import identity_dict
from rta_ablation.training.schema import from_dict, to_dict

ENVS = ("pendulum", "docking2d", "docking3d")
PRESET_FILES = sorted(presets_dir().glob("*.yaml"))


def test_every_algo_env_flavour_has_a_preset() -> None:
    names = {p.name for p in PRESET_FILES}
    expected = {
        f"{a}_{e}_{f}.yaml" for a in ("ppo", "sac") for e in ENVS for f in ("sb3", "spinup")
    }
    # Users' envs, which have none of their own, take SB3's defaults.
    assert names == expected | {"ppo_any_sb3.yaml", "sac_any_sb3.yaml"}


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_the_any_presets_are_sb3s_defaults_and_serve_users_envs(algo: str) -> None:
    preset = _preset(algo, "any", "sb3")
    assert (preset.evaluation, preset.ppo, preset.sac) == (
        EvalConfig(),
        PPOConfig() if algo == "ppo" else None,
        SACConfig() if algo == "sac" else None,
    )
    user_env = "my_package.envs:make_env"
    assert load_preset("sb3", algo, user_env) == (preset, presets_dir() / f"{algo}_any_sb3.yaml")
    assert available_presets(algo, user_env) == ("sb3",)
    with pytest.raises(TrainingConfigError, match=r"unknown preset 'spinup' .* \['sb3'\]"):
        load_preset("spinup", algo, user_env)
    # The study's own envs keep their own presets only.
    assert available_presets(algo, "pendulum") == ("sb3", "spinup")


@pytest.mark.parametrize("path", PRESET_FILES, ids=lambda p: p.stem)
def test_preset_files_are_complete_serialised_instances(path: Path) -> None:
    preset = load_yaml(Preset, path)
    assert path.stem == f"{preset.algo}_{preset.env}_{preset.name}"
    assert yaml.safe_load(path.read_text()) == to_dict(preset)
    # YAML keeps the last of a repeated key silently: a preset names each key once.
    for node in yaml.compose(path.read_text()).value:
        if isinstance(node[1], yaml.MappingNode):
            keys = [key.value for key, _ in node[1].value]
            assert len(keys) == len(set(keys)), (node[0].value, keys)


def _preset(algo: str, env: str, flavour: str) -> Preset:
    preset: Preset = load_yaml(Preset, presets_dir() / f"{algo}_{env}_{flavour}.yaml")
    return preset


@pytest.mark.parametrize("flavour", ["sb3", "spinup"])
def test_ppo_presets_hold_the_paper_table(flavour: str) -> None:
    pendulum = _preset("ppo", "pendulum", flavour)
    p = pendulum.ppo
    assert p is not None
    assert (p.n_steps, p.n_epochs, pendulum.total_timesteps) == (4000, 80, 400_000)
    assert (p.gamma, p.gae_lambda, p.clip_range, p.target_kl) == (0.0, 0.0, 0.2, 0.01)
    assert p.actor_lr == 3e-4
    assert p.critic_lr == (1e-3 if flavour == "spinup" else 3e-4)
    assert (p.net_arch_pi, p.net_arch_vf, p.activation) == ((64, 64), (64, 64), "tanh")
    assert p.batch_size is None  # full batch
    assert pendulum.evaluation.every == 4000
    for env in ("docking2d", "docking3d"):
        docking = _preset("ppo", env, flavour)
        d = docking.ppo
        assert d is not None
        assert (d.n_steps, d.n_epochs, docking.total_timesteps) == (10564, 34, 1_056_400)
        assert (d.gamma, d.gae_lambda) == (0.988633, 0.904496)
        assert d.actor_lr == d.critic_lr == 0.001344
    if flavour == "spinup":
        assert (p.max_grad_norm, p.log_std_init, p.ortho_init) == (None, -0.5, False)


@pytest.mark.parametrize("flavour", ["sb3", "spinup"])
@pytest.mark.parametrize(
    ("env", "epoch", "epochs"), [("pendulum", 400, 40), ("docking2d", 1000, 1000)]
)
def test_sac_presets_hold_the_paper_table(flavour: str, env: str, epoch: int, epochs: int) -> None:
    preset = _preset("sac", env, flavour)
    s = preset.sac
    assert s is not None
    assert preset.total_timesteps == epoch * epochs
    assert preset.evaluation.every == epoch
    assert (s.buffer_size, s.gamma, s.tau, s.ent_coef, s.learning_rate, s.batch_size) == (
        10_000,
        0.99,
        0.005,
        0.2,
        1e-3,
        256,
    )
    assert (s.learning_starts, s.net_arch, s.activation) == (1, (64, 64), "relu")
    assert s.start_steps == (10_000 if flavour == "spinup" else None)


def test_unknown_yaml_key_names_the_key_and_the_valid_keys(tmp_path: Path) -> None:
    path = tmp_path / "p.yaml"
    data = to_dict(_preset("ppo", "pendulum", "sb3"))
    data["ppo"]["n_stepz"] = 3
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(TrainingConfigError, match=r"'n_stepz'.*valid keys: \['style', 'n_steps'"):
        load_yaml(Preset, path)


def test_wrong_types_are_errors() -> None:
    with pytest.raises(TrainingConfigError, match=r"ppo\.n_steps must be an int"):
        from_dict(PPOConfig, {"n_steps": "many"}, "ppo")
    with pytest.raises(TrainingConfigError, match="style must be one of"):
        from_dict(PPOConfig, {"style": "cleanrl"}, "ppo")
    with pytest.raises(TrainingConfigError, match="positive int"):
        EvalConfig(episodes=0)


def test_yaml_floats_without_a_dot_are_read_as_numbers() -> None:
    assert from_dict(SACConfig, {"learning_rate": "1e-3"}).learning_rate == 1e-3


def test_spinup_style_refuses_sb3_only_settings() -> None:
    with pytest.raises(TrainingConfigError, match="full-batch"):
        PPOConfig(style="spinup", max_grad_norm=None)
    with pytest.raises(TrainingConfigError, match="spinup"):
        PPOConfig(critic_learning_rate=1e-3)


def _run_config() -> RunConfig:
    preset = _preset("sac", "docking3d", "spinup")
    return RunConfig(
        env="docking3d",
        algo="sac",
        rta="implicit_asif",
        configuration="rta_punishment",
        seed=1630,
        preset="spinup",
        total_timesteps=preset.total_timesteps,
        evaluation=preset.evaluation,
        sac=preset.sac,
        punished=("over_speed_limit",),
        env_overrides={"max_steps": 50},
    )


def test_run_config_round_trips_through_yaml(tmp_path: Path) -> None:
    config = _run_config()
    dump_yaml(config, tmp_path / "c.yaml", header="a run")
    assert load_yaml(RunConfig, tmp_path / "c.yaml") == config


def test_dotted_overrides() -> None:
    config = apply_overrides(_run_config(), {"sac.batch_size": 64, "evaluation.episodes": 3})
    assert config.sac is not None and config.sac.batch_size == 64
    assert config.evaluation.episodes == 3
    with pytest.raises(TrainingConfigError, match=r"unknown key 'batch' .*valid keys of sac"):
        apply_overrides(config, {"sac.batch": 64})
    with pytest.raises(TrainingConfigError, match="ppo is None, not a section"):
        apply_overrides(config, {"ppo.n_steps": 64})


def test_configs_saved_before_batched_evaluation_load_with_it_and_keep_their_identity(
    tmp_path: Path,
) -> None:
    config = _run_config()
    data = to_dict(config)
    del data["evaluation"]["batched"]  # a config.yaml written before the keys existed
    del data["evaluation"]["vectorised"]
    del data["checkpoint_every"]
    (tmp_path / "old.yaml").write_text(yaml.safe_dump(data), encoding="utf-8")
    old = load_yaml(RunConfig, tmp_path / "old.yaml")
    assert old == config and old.evaluation.batched and old.checkpoint_every == 100_000
    assert old.evaluation.vectorised and old.evaluation.forward == "per_row"
    sequential = apply_overrides(
        config,
        {"evaluation.batched": False, "evaluation.vectorised": False, "checkpoint_every": 0},
    )
    assert identity_dict(sequential) == identity_dict(config) == data


def test_a_preset_file_is_read_again_once_it_changes(tmp_path: Path) -> None:
    from rta_ablation.training.presets import load_preset, shipped_presets_dir

    text = (shipped_presets_dir() / "sac_pendulum_spinup.yaml").read_text(encoding="utf-8")
    path = tmp_path / "mine.yaml"
    path.write_text(text, encoding="utf-8")
    first, _ = load_preset(str(path), "sac", "pendulum")
    assert load_preset(str(path), "sac", "pendulum")[0] is first  # read once
    path.write_text(text.replace("total_timesteps: 16000", "total_timesteps: 1600"))
    again, _ = load_preset(str(path), "sac", "pendulum")
    assert (first.total_timesteps, again.total_timesteps) == (16000, 1600)


def test_resolving_many_runs_checks_each_filters_parameters() -> None:
    from rta_ablation.training import RunSpec, TrainingConfigError
    from rta_ablation.training.resolve import resolve_config

    def spec(**params: object) -> RunSpec:
        return RunSpec(
            env="docking2d", algo="ppo", rta="implicit_simplex", config="rta_punishment",
            overrides={"rta_params": params},
        )  # fmt: skip

    assert resolve_config(spec())[0] == resolve_config(spec())[0]
    for _ in range(2):  # a filter checked once does not let a bad parameter through later
        with pytest.raises(TrainingConfigError, match="horizon"):
            resolve_config(spec(horizon=-3))
    assert resolve_config(spec(horizon=5))[0].rta_params == {"horizon": 5}


def test_dotted_keys_reach_the_env_and_filter_parameters() -> None:
    config = apply_overrides(
        _run_config(),
        {"env_overrides.max_steps": 100, "rta_params.admissible": "design"},
    )
    assert config.env_overrides["max_steps"] == 100
    assert config.rta_params == {"admissible": "design"}
    with pytest.raises(TrainingConfigError, match=r"unknown key 'budget'"):
        apply_overrides(config, {"evaluation.budget": 3})  # fixed sections stay checked
