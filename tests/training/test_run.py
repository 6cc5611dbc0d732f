"""A run end to end: its folder, reproducibility, re-evaluation, the CLI and bad input."""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np
import pytest

from rta_ablation import rta
from rta_ablation.cli import main
from rta_ablation.rows import EPISODE_COLUMNS, rows_to_csv
from rta_ablation.training import (
    RunConfig,
    RunExistsError,
    RunSpec,
    TrainingConfigError,
    evaluate_run,
    load_yaml,
    resolve_config,
    train,
    train_config,
    train_shared,
)
from rta_ablation.training.algorithms import load_model
from rta_ablation.training.cli import register
from tests.training.helpers import CLIP, ClipFilter, ppo_overrides, sac_overrides

PPO_RUN = {
    "env": "docking2d",
    "algo": "ppo",
    "rta": CLIP,
    "config": "rta_punishment",
    "seed": 2241,
    "overrides": ppo_overrides(env_overrides={"max_steps": 20}),
}


def _spec(tmp_path: Path, **kwargs: object) -> RunSpec:
    fields = {**PPO_RUN, **kwargs}
    return RunSpec(out_dir=tmp_path, **fields)  # type: ignore[arg-type]


def _read(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def test_run_folder_contents(tmp_path: Path) -> None:
    result = train(_spec(tmp_path))
    run_dir = tmp_path / "docking2d_ppo_clip_test_rta_punishment_sb3_seed2241"
    assert result.run_dir == run_dir
    assert sorted(p.name for p in run_dir.iterdir()) == [
        "config.yaml",
        "final_eval.csv",
        "model.zip",
        "provenance.json",
        "tensorboard",
        "train_eval.csv",
    ]
    assert list((run_dir / "tensorboard").iterdir())
    assert [p.name for p in tmp_path.iterdir()] == [run_dir.name]  # no partial folder left

    config = load_yaml(RunConfig, run_dir / "config.yaml")
    assert config == result.config
    assert config.punished == ("over_speed_limit", "rta_intervening")
    assert config.preset == "sb3"

    provenance = json.loads((run_dir / "provenance.json").read_text())
    assert provenance["timesteps"] == 64
    assert provenance["learning_components"] == [
        "proximity",
        "terminal",
        "over_speed_limit",
        "rta_intervening",
    ]
    assert provenance["versions"]["stable-baselines3"].startswith("2.9")
    assert provenance["steps_per_s"] > 0

    train_rows = _read(run_dir / "train_eval.csv")
    final_rows = _read(run_dir / "final_eval.csv")
    # Evaluations at t = 0 and t = 64, 2 episodes with and 2 without the RTA each.
    assert [(r["timestep"], r["eval_rta"], r["eval_seed"]) for r in train_rows] == [
        (t, m, s) for t in ("0", "64") for m in ("True", "False") for s in ("1000000", "1000001")
    ]
    assert len(final_rows) == 4 and {r["phase"] for r in final_rows} == {"final"}
    assert list(final_rows[0])[: len(EPISODE_COLUMNS)] == list(EPISODE_COLUMNS)
    for row in final_rows:
        components = sum(float(row[f"return_{c}"]) for c in provenance["learning_components"])
        assert float(row["return"]) == pytest.approx(components)
        if row["eval_rta"] == "False":
            assert row["interventions"] == "0" and float(row["correction"]) == 0.0
    for row in result.final_rows:
        assert row.length == 20 and row.termination_reason == "timeout"


def test_same_seed_gives_identical_evaluation_rows(tmp_path: Path) -> None:
    first = train(_spec(tmp_path / "a"))
    second = train(_spec(tmp_path / "b"))
    for name in ("train_eval.csv", "final_eval.csv"):
        assert (first.run_dir / name).read_text() == (second.run_dir / name).read_text()
    other = train(_spec(tmp_path / "c", seed=2320))
    assert (other.run_dir / "final_eval.csv").read_text() != (
        first.run_dir / "final_eval.csv"
    ).read_text()


def test_evaluate_reproduces_the_final_evaluation(tmp_path: Path) -> None:
    spec = RunSpec(
        env="pendulum",
        algo="sac",
        rta="implicit_simplex",
        config="rta_corrected_action",
        seed=1630,
        preset="spinup",
        out_dir=tmp_path,
        overrides=sac_overrides(40, env_overrides={"max_steps": 20}),
    )
    result = train(spec)
    rows = evaluate_run(result.run_dir)
    components = tuple(rows[0].components)
    assert rows_to_csv(rows, components) == (result.run_dir / "final_eval.csv").read_text()
    assert len(evaluate_run(result.run_dir, episodes=1)) == 2


def test_finished_run_folder_is_never_overwritten(tmp_path: Path) -> None:
    result = train(_spec(tmp_path))
    before = (result.run_dir / "final_eval.csv").read_text()
    with pytest.raises(RunExistsError, match="exists already"):
        train(_spec(tmp_path))
    assert (result.run_dir / "final_eval.csv").read_text() == before
    assert len(list(tmp_path.iterdir())) == 1


class _Exploding(ClipFilter):
    calls = 0

    def filter(self, state: np.ndarray, u_desired: np.ndarray) -> rta.RTAResult:
        _Exploding.calls += 1
        if _Exploding.calls > 30:
            raise RuntimeError("filter failure")
        return super().filter(state, u_desired)


def test_failed_run_leaves_no_folder(tmp_path: Path) -> None:
    rta.register("exploding_test", _Exploding, overwrite=True)
    _Exploding.calls = 0
    with pytest.raises(RuntimeError, match="filter failure"):
        train(_spec(tmp_path, rta="exploding_test"))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"env": "cartpole"}, r"unknown env 'cartpole'; valid envs: \['pendulum', 'docking2d'"),
        ({"algo": "td3"}, r"unknown algorithm 'td3'; valid algorithms: \['ppo', 'sac'\]"),
        ({"rta": "magic"}, r"unknown RTA 'magic'; valid RTAs: \['none', 'explicit_simplex'"),
        ({"config": "shield"}, r"unknown configuration 'shield'; valid configurations: \['base"),
        ({"rta": "none"}, r"'rta_punishment' trains with an RTA: choose --rta from \['explicit"),
        ({"preset": "rllib"}, r"unknown preset 'rllib' for ppo on docking2d; valid presets: "),
        ({"overrides": {"ppo.lr": 1.0}}, r"unknown key 'lr' .* valid keys of ppo: \['style'"),
        ({"overrides": {"seed": 3}}, r"change the run's identity"),
        ({"overrides": {"punished": ["unsafe"]}}, r"valid: \['over_speed_limit', 'rta_inter"),
        (
            {"config": "rta_no_punishment", "overrides": {"punished": ["over_speed_limit"]}},
            "does not punish",
        ),
    ],
)
def test_bad_input_fails_before_training_listing_the_choices(
    tmp_path: Path, change: dict[str, object], message: str
) -> None:
    with pytest.raises(TrainingConfigError, match=message):
        train(_spec(tmp_path, **change))
    assert not tmp_path.exists() or list(tmp_path.iterdir()) == []


def test_filter_setting_not_defined_for_the_env_fails_before_training(tmp_path: Path) -> None:
    # The pendulum has all four filters; its explicit ASIF has no backup window.
    bad = {"rta_params": {"horizon": 5}}
    match = r"unknown parameter\(s\) \['horizon'\] for filter 'explicit_asif'; valid: \['barrier'"
    with pytest.raises(TrainingConfigError, match=match):
        resolve_config(_spec(tmp_path, env="pendulum", rta="explicit_asif", overrides=bad))
    with pytest.raises(TrainingConfigError, match=match):
        train(_spec(tmp_path, env="pendulum", rta="explicit_asif", overrides=bad))
    assert not tmp_path.exists() or list(tmp_path.iterdir()) == []


def test_baseline_accepts_an_rta_for_evaluation(tmp_path: Path) -> None:
    config, _ = resolve_config(_spec(tmp_path, config="baseline", rta="implicit_asif"))
    assert config.rta == "implicit_asif" and config.punished == ()
    config, _ = resolve_config(_spec(tmp_path, config="baseline", rta="none"))
    assert config.rta == "none"


def _cli() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rta-ablate")
    register(parser.add_subparsers(dest="command", required=True))
    return parser


def test_cli_train_and_evaluate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = [
        "train",
        "--env",
        "pendulum",
        "--algo",
        "ppo",
        "--rta",
        "implicit_simplex",
        "--config",
        "rta_no_punishment",
        "--seed",
        "1630",
        "--preset",
        "spinup",
        "--out",
        str(tmp_path),
        "--total-steps",
        "64",
        "--eval-every",
        "64",
        "--eval-episodes",
        "1",
        "--final-episodes",
        "2",
        "--set",
        "ppo.n_steps=64",
        "--set",
        "ppo.net_arch_pi=[8]",
        "--set",
        "ppo.net_arch_vf=[8]",
        "--set",
        "env_overrides={max_steps: 10}",
    ]
    args = _cli().parse_args(argv)
    assert args.handler(args) == 0
    run_dir = Path(capsys.readouterr().out.strip())
    assert run_dir == tmp_path / "pendulum_ppo_implicit_simplex_rta_no_punishment_spinup_seed1630"
    config = load_yaml(RunConfig, run_dir / "config.yaml")
    assert config.ppo is not None and config.ppo.n_steps == 64 and config.ppo.style == "spinup"

    out = tmp_path / "again.csv"
    args = _cli().parse_args(["evaluate", str(run_dir), "--out", str(out)])
    assert args.handler(args) == 0
    printed = capsys.readouterr().out
    assert "identical to final_eval.csv: yes" in printed
    assert out.read_text() == (run_dir / "final_eval.csv").read_text()
    args = _cli().parse_args(["evaluate", str(run_dir), "--sequential"])
    assert args.handler(args) == 0
    assert "identical to final_eval.csv: yes" in capsys.readouterr().out


def test_cli_reports_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = [
        "train",
        "--env",
        "pendulum",
        "--algo",
        "ppo",
        "--config",
        "rta_punishment",
        "--seed",
        "1",
        "--out",
        str(tmp_path),
    ]
    # The command line decides the exit code: a user error is one line and 2.
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("rta-ablate train: error: ") and err.count("\n") == 1
    assert "trains with an RTA: choose --rta from" in err


def test_shared_training_equals_separate_runs(tmp_path: Path) -> None:
    def config(rta_name: str) -> RunConfig:
        spec = _spec(tmp_path, config="baseline_punishment", rta=rta_name)
        return resolve_config(spec)[0]

    configs = [config("explicit_asif"), config("implicit_simplex"), config("none")]
    shared = train_shared(configs, [tmp_path / "shared" / c.run_name for c in configs])
    assert [r.config.rta for r in shared] == ["explicit_asif", "implicit_simplex", "none"]
    assert {r.eval_rta for r in shared[2].final_rows} == {False}
    for result in shared:
        alone = train_config(result.config, tmp_path / "alone" / result.config.run_name)
        for name in ("config.yaml", "train_eval.csv", "final_eval.csv"):
            assert (result.run_dir / name).read_text() == (alone.run_dir / name).read_text()
        assert list((result.run_dir / "tensorboard").iterdir())


def test_runs_training_with_the_rta_cannot_share(tmp_path: Path) -> None:
    configs = [resolve_config(_spec(tmp_path, rta=name))[0] for name in (CLIP, "explicit_asif")]
    with pytest.raises(TrainingConfigError, match="each RTA needs its own training"):
        train_shared(configs, [tmp_path / "a", tmp_path / "b"])
    other_seed = resolve_config(_spec(tmp_path, config="baseline", seed=1))[0]
    base = resolve_config(_spec(tmp_path, config="baseline"))[0]
    with pytest.raises(TrainingConfigError, match="may differ only in"):
        train_shared([base, other_seed], [tmp_path / "a", tmp_path / "b"])


def test_evaluations_do_not_change_training(tmp_path: Path) -> None:
    often = train(_spec(tmp_path / "a", overrides=ppo_overrides(32, **{"total_timesteps": 96})))
    rarely = train(
        _spec(
            tmp_path / "b",
            overrides=ppo_overrides(32, **{"total_timesteps": 96, "evaluation.every": 96}),
        )
    )
    assert len(often.train_rows) == 2 * len(rarely.train_rows)
    assert (often.run_dir / "final_eval.csv").read_text() == (
        rarely.run_dir / "final_eval.csv"
    ).read_text()


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_distribution_checks_off_changes_nothing(tmp_path: Path, monkeypatch, algo) -> None:
    from rta_ablation.training import algorithms

    overrides = (
        ppo_overrides(env_overrides={"max_steps": 20})
        if algo == "ppo"
        else sac_overrides(40, **{"sac.learning_starts": 10, "env_overrides": {"max_steps": 20}})
    )
    rows = []
    for validate in (True, False):
        monkeypatch.setattr(algorithms, "VALIDATE_DISTRIBUTIONS", validate)
        result = train(
            _spec(tmp_path / str(validate), algo=algo, rta="explicit_simplex", overrides=overrides)
        )
        params = np.concatenate(
            [
                p.detach().numpy().ravel()
                for p in load_model(result.config, result.run_dir / "model.zip").policy.parameters()
            ]
        )
        rows.append((result.train_rows, result.final_rows, params))
    assert rows[0][0] == rows[1][0] and rows[0][1] == rows[1][1]
    np.testing.assert_array_equal(rows[0][2], rows[1][2])


@pytest.mark.parametrize("preset", ["sb3", "spinup"])
def test_lean_rollout_forward_changes_nothing(tmp_path: Path, monkeypatch, preset) -> None:
    # Three rollouts of 64 steps with two hidden layers of each activation the presets use:
    # rows, every parameter and the rollout buffer's last contents are bitwise the same.
    from rta_ablation.training import algorithms

    overrides = ppo_overrides(
        total_timesteps=192,
        **{"ppo.net_arch_pi": [16, 16], "ppo.net_arch_vf": [16, 16], "evaluation.every": 64},
        env_overrides={"max_steps": 30},
    )
    outcomes = []
    for lean in (True, False):
        result = train(
            _spec(
                tmp_path / str(lean),
                rta="explicit_simplex",
                preset=preset,
                overrides={**overrides, "task_variant": "act3"},
            ),
            algorithms.FastPaths(lean_forward=lean),
        )
        model = load_model(result.config, result.run_dir / "model.zip")
        params = np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])
        outcomes.append((result.train_rows, result.final_rows, params))
    assert outcomes[0][0] == outcomes[1][0] and outcomes[0][1] == outcomes[1][1]
    np.testing.assert_array_equal(outcomes[0][2], outcomes[1][2])


def test_lean_forward_matches_sb3_call_by_call() -> None:
    import torch as th

    from rta_ablation.training.run import build_learner
    from rta_ablation.training.sb3_hooks import install_lean_forward

    for preset, activation in (("sb3", "tanh"), ("spinup", "relu")):
        config, _ = resolve_config(
            RunSpec(
                env="docking2d",
                algo="ppo",
                rta="explicit_simplex",
                config="rta_punishment",
                seed=3,
                preset=preset,
                overrides={"ppo.activation": activation},
            )
        )
        policy = build_learner(config).model.policy
        sb3_forward = type(policy).forward.__get__(policy)
        assert install_lean_forward(policy)
        obs = th.as_tensor(np.random.default_rng(0).normal(size=(5, 4)).astype(np.float32))
        for deterministic in (False, True):
            th.manual_seed(11)
            with th.no_grad():
                expected = sb3_forward(obs, deterministic=deterministic)
                after = th.randn(1)
            th.manual_seed(11)
            with th.no_grad():
                got = policy(obs, deterministic=deterministic)
                assert th.equal(th.randn(1), after)  # the same random draws were consumed
            for e, g in zip(expected, got, strict=True):
                assert e.shape == g.shape and th.equal(e, g)


def test_provenance_records_the_code_as_the_training_found_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A commit made while the training runs (here: the tree's answer changes once the first
    # evaluation has played) does not reach the run's provenance.
    import subprocess

    from rta_ablation.training import evaluation, provenance

    tree = {"commit": "a" * 40, "status": ""}

    def fake_git(args: list[str], **kwargs: object) -> subprocess.CompletedProcess[str]:
        out = tree["commit"] if "rev-parse" in args else tree["status"]
        return subprocess.CompletedProcess(args, 0, stdout=out + "\n", stderr="")

    evaluate = evaluation.Evaluator.evaluate

    def committing(self: evaluation.Evaluator, *args: object, **kwargs: object) -> object:
        tree.update(commit="b" * 40, status=" M src/x.py")
        return evaluate(self, *args, **kwargs)  # type: ignore[arg-type]

    provenance._git_state.cache_clear()
    monkeypatch.setattr(provenance.subprocess, "run", fake_git)
    monkeypatch.setattr(evaluation.Evaluator, "evaluate", committing)
    try:
        result = train(_spec(tmp_path, algo="sac", overrides=sac_overrides(40)))
    finally:
        provenance._git_state.cache_clear()
    recorded = json.loads((result.run_dir / "provenance.json").read_text())
    assert tree["commit"] == "b" * 40  # the tree did change during the training
    assert recorded["git_commit"] == "a" * 40 and recorded["git_dirty"] is False


def test_provenance_records_the_setup_inside_the_training_time(tmp_path: Path) -> None:
    result = train(_spec(tmp_path, algo="sac", overrides=sac_overrides(40)))
    recorded = json.loads((result.run_dir / "provenance.json").read_text())
    assert 0.0 < recorded["setup_time_s"] < recorded["train_time_s"] <= recorded["wall_time_s"]
