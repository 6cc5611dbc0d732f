"""Evaluation under noise: what reaches the plant, the filter's nominal model, the rows, the
run folder and the `evaluate --noise` command."""

from __future__ import annotations

import argparse
import csv
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from rta_ablation.cli import main
from rta_ablation.envs import as_safe_env
from rta_ablation.envs.noise import ACTION_STREAM, OBSERVATION_STREAM
from rta_ablation.rows import NOISE_COLUMNS, NoiseLevel, rows_to_csv
from rta_ablation.rta import RTAWrapper
from rta_ablation.training import (
    EvalConfig,
    RunConfig,
    RunSpec,
    TrainingConfigError,
    apply_overrides,
    evaluate_run,
    load_yaml,
    make_plain_env,
    resolve_config,
    train,
)
from rta_ablation.training.cli import register
from rta_ablation.training.config import NoiseConfig, parse_noise
from rta_ablation.training.evaluation import Evaluator
from rta_ablation.training.run import build_learner
from rta_ablation.training.schema import to_dict
from tests.training.helpers import ppo_overrides

SEED0 = 1_000_000  # the first evaluation seed


def _config(env: str = "pendulum", rta: str = "implicit_simplex", **extra: Any) -> RunConfig:
    overrides = ppo_overrides(env_overrides={"max_steps": 20}, **extra)
    config, _ = resolve_config(RunSpec(env=env, algo="ppo", rta=rta, seed=3, overrides=overrides))
    return config


def _setting(**fields: Any) -> NoiseConfig:
    (setting,) = parse_noise(fields)
    return setting


def _draws(seed: int, stream: int, size: int, n: int = 1) -> np.ndarray:
    rng = np.random.default_rng([seed, SEED0, stream])
    return np.array([rng.standard_normal(size) for _ in range(n)])


def test_the_evaluated_policy_observes_the_seeded_noise() -> None:
    config = _config()
    noise = _setting(obs_std=[0.0, 0.1, 0.5], seed=9)
    for source in Evaluator.for_runs([config], noise=noise).factories:
        assert source is not None
        obs, _ = source().reset(seed=SEED0)
        exact, _ = make_plain_env(config).reset(seed=SEED0)
        expected = exact + np.array([0.0, 0.1, 0.5]) * _draws(9, OBSERVATION_STREAM, 3)[0]
        np.testing.assert_array_equal(obs, expected.astype(np.float32))


def test_actuation_noise_moves_the_plant_after_the_filter_which_never_sees_it() -> None:
    config = _config()
    env = Evaluator.for_runs([config], noise=_setting(action_std=3.0, seed=5)).factories[1]()
    assert isinstance(env, RTAWrapper)
    exact = make_plain_env(config)
    env.reset(seed=SEED0)
    exact.reset(seed=SEED0)
    z = _draws(5, ACTION_STREAM, 1, n=8)
    intervened = 0
    for k in range(8):
        *_, info = env.step(np.array([15.0]))
        assert info["rta"]["u_desired"][0] == 15.0
        u_actual = info["rta"]["u_actual"]
        intervened += info["rta"]["intervened"]
        exact.step(np.clip(u_actual + 3.0 * z[k], -15.0, 15.0))
        np.testing.assert_array_equal(as_safe_env(env).state, as_safe_env(exact).state)
    assert intervened  # the filter changed some actions: noise comes after its choice


def test_the_plant_is_perturbed_and_the_filter_keeps_the_nominal_model() -> None:
    config = _config()
    noise = _setting(params={"mass": 2.0, "length": 1.25})
    evaluator = Evaluator.for_runs([config], noise=noise)
    for source in evaluator.factories:
        assert source is not None
        plant = as_safe_env(source())
        assert plant.params.mass == 2.0 and plant.params.length == 1.25  # type: ignore[attr-defined]
    env = evaluator.factories[1]()
    assert isinstance(env, RTAWrapper)
    model = env.rta.model  # type: ignore[attr-defined]
    assert (model.params.mass, model.params.length) == (1.0, 1.0)
    # The filter predicts with the nominal model: the plant then moves elsewhere.
    state, u = np.array([0.3, 0.5]), np.array([5.0])
    assert not np.array_equal(model.step(state, u), as_safe_env(env).dynamics.step(state, u))


def test_a_docking_filter_keeps_the_nominal_dynamics_and_task() -> None:
    config = _config("docking2d", "explicit_simplex")
    noise = _setting(params={"mass": 0.5, "mean_motion": 3.0})
    env = Evaluator.for_runs([config], noise=noise).factories[1]()
    assert isinstance(env, RTAWrapper)
    nominal = as_safe_env(make_plain_env(config))
    plant = as_safe_env(env)
    np.testing.assert_array_equal(env.rta.model.b, nominal.dynamics.b)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(plant.dynamics.b, 2.0 * nominal.dynamics.b)  # type: ignore[attr-defined]
    assert plant.params.slope == nominal.params.slope  # type: ignore[attr-defined]


def _rows(config: RunConfig, noise: NoiseConfig | None, episodes: int = 3) -> str:
    model = build_learner(config).model
    evaluator = Evaluator.for_runs([config], noise=noise)
    (rows,) = evaluator.evaluate(model, "final", 0, episodes)
    return rows_to_csv(rows, evaluator.components)


def test_rows_carry_the_setting_and_are_reproducible() -> None:
    config = _config()
    noise = _setting(label="mixed", obs_std=0.2, action_std=[4.0], params={"mass": 1.3}, seed=2)
    text = _rows(config, noise)
    assert text == _rows(config, noise)
    assert text != _rows(config, _setting(label="mixed", obs_std=0.2, action_std=4.0, seed=3))
    rows = list(csv.DictReader(text.splitlines()))
    assert len(rows) == 6
    columns = list(rows[0])
    assert columns[columns.index("worst_constraint") + 1 :][:5] == [*NOISE_COLUMNS, "factor_mass"]
    assert {(r["noise"], r["noise_seed"], r["obs_std"], r["action_std"]) for r in rows} == {
        ("mixed", "2", "0.2", "4.0")
    }
    assert {r["factor_mass"] for r in rows} == {"1.3"}
    nominal = _rows(config, None)
    assert "noise" not in nominal.splitlines()[0].split(",")
    assert [r["eval_seed"] for r in rows] == [
        r["eval_seed"] for r in csv.DictReader(nominal.splitlines())
    ]


def test_noise_level_of_a_setting() -> None:
    setting = _setting(obs_std=[0.1, 0.3, 0.2], params={"mass": 2})
    assert setting.name == "obs=[0.1,0.3,0.2],mass*2"
    assert setting.level() == NoiseLevel("obs=[0.1,0.3,0.2],mass*2", 0, 0.3, 0.0, {"mass": 2.0})
    assert _setting().name == "nominal"
    assert _setting(label="sensors", obs_std=0.1).name == "sensors"


def test_an_empty_noise_list_changes_no_saved_config() -> None:
    assert "noise" not in to_dict(EvalConfig())
    config = _config()
    noisy = apply_overrides(config, {"evaluation.noise": [{"obs_std": 0.1}]})
    assert to_dict(noisy)["evaluation"]["noise"] == [
        {"label": "", "obs_std": 0.1, "action_std": 0.0, "params": {}, "seed": 0}
    ]
    assert apply_overrides(noisy, {"evaluation.noise": []}) == config


@pytest.mark.parametrize(
    ("noise", "match"),
    [
        ([{"obs_sd": 0.1}], r"unknown key\(s\) \['obs_sd'\].*valid keys: \['label', 'obs_std'"),
        (
            [{"params": {"theta_limit": 1.1}}],
            r"evaluation.noise\[0\] \(theta_limit\*1.1\) on env 'pendulum': unknown dynamics "
            r"parameter\(s\) \['theta_limit'\] of PendulumParams to perturb; valid: "
            r"\['g', 'length', 'mass'\]",
        ),
        ([{"obs_std": [0.1, 0.2]}], r"obs_std must be one number or 3 \(one per component\)"),
        ([{"action_std": -1.0}], "action_std must be a number >= 0"),
        ([{"params": {"mass": 0}}], "params maps a parameter name to a factor > 0"),
        ([{"label": "none", "obs_std": 0.1}], "'none' is reserved"),
        ([{"obs_std": 0.1}, {"obs_std": 0.1}], r"repeated noise name\(s\) \['obs=0.1'\]"),
        ([{"seed": -1}], "seed must be an integer"),
    ],
)
def test_bad_noise_settings_fail_before_training(noise: list[Any], match: str) -> None:
    with pytest.raises(TrainingConfigError, match=match):
        _config(**{"evaluation.noise": noise})


def test_a_run_writes_its_rows_under_noise_beside_unchanged_nominal_rows(tmp_path: Path) -> None:
    noise = [{"obs_std": 0.1}, {"label": "heavy", "params": {"mass": 1.5}}]
    spec: dict[str, Any] = {"env": "pendulum", "algo": "ppo", "rta": "implicit_simplex", "seed": 3}
    plain = train(RunSpec(out_dir=tmp_path / "a", overrides=ppo_overrides(), **spec))
    overrides = ppo_overrides(**{"evaluation.noise": noise})
    noisy = train(RunSpec(out_dir=tmp_path / "b", overrides=overrides, **spec))
    for name in ("train_eval.csv", "final_eval.csv"):
        assert (noisy.run_dir / name).read_bytes() == (plain.run_dir / name).read_bytes()
    assert not (plain.run_dir / "noise_eval.csv").exists()
    rows = list(csv.DictReader((noisy.run_dir / "noise_eval.csv").open()))
    assert [(r["noise"], r["eval_rta"]) for r in rows] == [
        (label, mode) for label in ("obs=0.1", "heavy") for mode in ("True",) * 2 + ("False",) * 2
    ]
    saved = load_yaml(RunConfig, noisy.run_dir / "config.yaml")
    assert [s.name for s in saved.evaluation.noise] == ["obs=0.1", "heavy"]
    # Re-evaluating the saved model under the same settings gives the same rows.
    again = evaluate_run(noisy.run_dir, noise=saved.evaluation.noise)
    assert (
        rows_to_csv(again, noisy.final_rows[0].components)
        == (noisy.run_dir / "noise_eval.csv").read_text()
    )


def _cli() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rta-ablate")
    register(parser.add_subparsers(dest="command", required=True))
    return parser


def test_cli_evaluates_a_finished_run_under_noise_into_a_new_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec: dict[str, Any] = {"env": "pendulum", "algo": "ppo", "rta": "implicit_simplex", "seed": 3}
    run_dir = train(RunSpec(out_dir=tmp_path, overrides=ppo_overrides(), **spec)).run_dir
    final = (run_dir / "final_eval.csv").read_bytes()
    levels = tmp_path / "levels.yaml"
    levels.write_text("noise:\n  - {action_std: 2.0}\n  - {params: {length: 1.2}, seed: 4}\n")
    argv = ["evaluate", str(run_dir), "--noise", str(levels), "--noise", "{obs_std: 0.05}"]
    args = _cli().parse_args(argv)
    assert args.handler(args) == 0
    assert "identical to" not in capsys.readouterr().out
    table = run_dir / "noise_eval.csv"
    labels = [r["noise"] for r in csv.DictReader(table.open())]
    assert sorted(set(labels)) == ["act=2", "length*1.2", "obs=0.05"]
    record = yaml.safe_load((run_dir / "noise_eval.yaml").read_text())
    assert [s["seed"] for s in record["noise"]] == [0, 4, 0]
    assert (run_dir / "final_eval.csv").read_bytes() == final

    assert main(argv) == 2  # never overwrites
    assert "exists already; choose a new file with --out" in capsys.readouterr().err
    out = tmp_path / "x.csv"
    bad = ["evaluate", str(run_dir), "--noise", "{params: {moment: 2}}", "--out", str(out)]
    assert main(bad) == 2
    assert "unknown dynamics parameter(s) ['moment']" in capsys.readouterr().err
    assert not out.exists()


def test_noise_in_periodic_evaluation_adds_train_rows_and_changes_nothing_else(
    tmp_path: Path,
) -> None:
    spec: dict[str, Any] = {"env": "pendulum", "algo": "ppo", "rta": "implicit_simplex", "seed": 3}
    noise = [{"obs_std": 0.3, "seed": 4}]
    base = ppo_overrides(n_steps=32, **{"total_timesteps": 64, "evaluation.noise": noise})
    final_only = train(RunSpec(out_dir=tmp_path / "a", overrides=base, **spec))
    periodic = train(
        RunSpec(
            out_dir=tmp_path / "b", overrides={**base, "evaluation.noise_periodic": True}, **spec
        )
    )
    for name in ("train_eval.csv", "final_eval.csv"):
        assert (periodic.run_dir / name).read_bytes() == (final_only.run_dir / name).read_bytes()
    nominal_train = list(csv.DictReader((periodic.run_dir / "train_eval.csv").open()))
    rows = list(csv.DictReader((periodic.run_dir / "noise_eval.csv").open()))
    noisy_train = [r for r in rows if r["phase"] == "train"]
    # Every periodic evaluation (steps 0, 32, 64) is repeated under the setting, same episodes.
    key = ("timestep", "eval_rta", "episode", "eval_seed")
    assert [tuple(r[k] for k in key) for r in noisy_train] == [
        tuple(r[k] for k in key) for r in nominal_train
    ]
    assert {r["timestep"] for r in noisy_train} == {"0", "32", "64"}
    assert {r["noise"] for r in noisy_train} == {"obs=0.3"}
    assert [r["return"] for r in noisy_train] != [r["return"] for r in nominal_train]
    # The final rows under noise come after, the same with and without noise_periodic.
    final_rows = (final_only.run_dir / "noise_eval.csv").read_text().splitlines()
    assert (periodic.run_dir / "noise_eval.csv").read_text().splitlines()[
        1 + len(noisy_train) :
    ] == final_rows[1:]
    saved = yaml.safe_load((periodic.run_dir / "config.yaml").read_text())
    assert saved["evaluation"]["noise_periodic"] is True


def test_noise_in_periodic_evaluation_needs_noise_settings() -> None:
    with pytest.raises(
        TrainingConfigError,
        match=r"evaluation\.noise_periodic is true but evaluation\.noise is empty",
    ):
        _config(**{"evaluation.noise_periodic": True})
    assert "noise_periodic" not in to_dict(EvalConfig())  # run ids of earlier runs stay


def test_a_runs_config_file_records_every_default(tmp_path: Path) -> None:
    spec = RunSpec(env="pendulum", algo="ppo", rta="implicit_simplex", seed=3)
    result = train(dataclasses.replace(spec, out_dir=tmp_path / "a", overrides=ppo_overrides()))
    saved = yaml.safe_load((result.run_dir / "config.yaml").read_text())
    assert saved["punishment_scale"] == 1.0
    assert saved["evaluation"]["noise"] == [] and saved["evaluation"]["noise_periodic"] is False
    assert load_yaml(RunConfig, result.run_dir / "config.yaml") == result.config
