"""A user's own env and filter (tests/user_code_example.py) through every door: Python, the
CLI, a 2-worker grid, Ray, and `evaluate`, `report` and a resumed grid in fresh processes
that find the user's module only through what the runs recorded."""

from __future__ import annotations

import io
from pathlib import Path

import pytest
import yaml

from rta_ablation import cli, rta
from rta_ablation.experiment.grid import parse_grid, plan_grid
from rta_ablation.experiment.runner import run_grid
from rta_ablation.experiment.store import collect, runs_dir
from rta_ablation.training import RunSpec, train
from rta_ablation.training.resolve import resolve_config
from rta_ablation.training.run import evaluate_run
from rta_ablation.training.run_folder import load_run_config
from tests import user_code_example as user

from .conftest import rta_cli

ROOT = Path(__file__).resolve().parents[2]
MODULE = user.__name__
ENV = f"{MODULE}:make_env"
FACTORY = f"{MODULE}:braking_simplex"

TINY = {
    "total_timesteps": 64,
    "evaluation.every": 64,
    "evaluation.episodes": 1,
    "evaluation.final_episodes": 2,
    "evaluation.at_start": False,
    "ppo.n_steps": 32,
    "ppo.n_epochs": 1,
    "ppo.batch_size": 32,
    "env_overrides": {"max_steps": 10},
}
"""Seconds per training: 64 steps, 10-step episodes, 2 final episodes per mode."""

TINY_FLAGS = [
    "--total-steps=64",
    "--eval-every=64",
    "--eval-episodes=1",
    "--final-episodes=2",
    "--set=evaluation.at_start=false",
    "--set=ppo.n_steps=32",
    "--set=ppo.n_epochs=1",
    "--set=ppo.batch_size=32",
    "--set=env_overrides={max_steps: 10}",
]

GRID = {
    "name": "user_code",
    "imports": [MODULE],
    "seeds": [1],
    "overrides": TINY,
    "blocks": [
        # One training evaluated with the registered filter and with the factory by reference.
        {"env": ENV, "algo": "ppo", "rta": [user.FILTER_NAME, FACTORY], "config": "baseline"},
        {"env": user.ENV_ID, "algo": "ppo", "rta": user.FILTER_NAME, "config": "rta_punishment"},
    ],
}
"""3 agents in 2 trainings; the env id and the filter name exist only once MODULE is imported."""


def test_python_trains_and_evaluates_the_users_env_and_filter(tmp_path: Path) -> None:
    # A filter limit of 5 cm: the filter brakes on almost every step of an episode.
    overrides = {**TINY, "rta_params": {"limit": 0.05}}
    result = train(
        RunSpec(
            env=ENV,
            algo="ppo",
            rta=user.FILTER_NAME,
            config="rta_punishment",
            seed=1,
            out_dir=tmp_path,
            overrides=overrides,
            imports=[MODULE],
        )
    )
    assert result.run_dir.name == (
        "tests.user_code_example-make_env_ppo_user_braking_rta_punishment_sb3_seed1"
    )
    config = load_run_config(result.run_dir)
    assert (config.env, config.rta, config.imports) == (ENV, user.FILTER_NAME, (MODULE,))
    assert (config.punished, config.env_overrides) == (("rta_intervening",), {"max_steps": 10})
    assert result.provenance.preset_file.endswith("ppo_any_sb3.yaml")
    with_rta = [r for r in result.final_rows if r.eval_rta]
    without = [r for r in result.final_rows if not r.eval_rta]
    assert len(with_rta) == len(without) == 2
    assert all(r.interventions > 0 for r in with_rta)
    assert all(r.interventions == 0 and r.length == 10 for r in without)
    assert evaluate_run(result.run_dir) == list(result.final_rows)


def test_the_study_envs_gymnasium_ids_are_their_short_names() -> None:
    by_id, _ = resolve_config(RunSpec(env="rta_ablation/Pendulum-v0", algo="ppo"))
    by_name, _ = resolve_config(RunSpec(env="pendulum", algo="ppo"))
    assert by_id == by_name


def test_cli_train_then_evaluate_in_a_process_given_no_import(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    train_args = ["train", "--env", user.ENV_ID, "--algo", "ppo", "--rta", user.FILTER_NAME]
    code = cli.main(
        [
            *train_args,
            "--config=rta_punishment",
            "--seed=2",
            f"--out={tmp_path}",
            f"--import={MODULE}",
            *TINY_FLAGS,
        ]
    )
    assert code == 0
    run_dir = Path(capsys.readouterr().out.strip().splitlines()[-1])
    saved = yaml.safe_load((run_dir / "config.yaml").read_text(encoding="utf-8"))
    assert (saved["env"], saved["imports"]) == (user.ENV_ID, [MODULE])
    # The env id and the filter name exist only once MODULE is imported.
    proc = rta_cli("evaluate", str(run_dir), cwd=ROOT, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "identical to final_eval.csv: yes" in proc.stdout


def test_a_two_worker_grid_then_report_and_resume(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    grid, results = tmp_path / "grid.yaml", tmp_path / "results"
    grid.write_text(yaml.safe_dump(GRID), encoding="utf-8")
    # A fresh interpreter: the grid's `imports:` make its names valid.
    proc = rta_cli(
        "run", str(grid), "--results", str(results), "--workers", "2", cwd=ROOT, timeout=600
    )
    assert proc.returncode == 0, proc.stderr
    assert "2 trained, 0 already done, 0 failed of 2 trainings" in proc.stdout
    table = collect(results)
    final = table[table["phase"] == "final"]
    assert sorted(set(zip(final["env"], final["rta"], final["config"], strict=True))) == [
        (ENV, FACTORY, "baseline"),
        (ENV, user.FILTER_NAME, "baseline"),
        (user.ENV_ID, user.FILTER_NAME, "rta_punishment"),
    ]
    assert len(final) == 3 * 2 * 2
    assert set(table["variant"]) == {"act3+max_steps=10"}
    assert {load_run_config(run).imports for run in runs_dir(results).iterdir()} == {(MODULE,)}

    # Figures are left out for time; tests/report/test_figures.py saves one under such a name.
    report = tmp_path / "report"
    assert cli.main(["report", str(results), f"--out={report}", "--reps=20", "--no-figures"]) == 0
    stem = "ppo_tests.user_code_example-make_env_tests.user_code_example-braking_simplex"
    assert f"tables/appendix_{stem}.md" in (report / "index.md").read_text(encoding="utf-8")
    assert (report / "tables" / f"appendix_{stem}.md").is_file()

    assert cli.main(["run", str(grid), "--results", str(results)]) == 0
    assert "0 trained, 2 already done" in capsys.readouterr().out


@pytest.mark.slow
def test_ray_tasks_import_the_users_module(tmp_path: Path) -> None:
    ray = pytest.importorskip("ray", reason="Ray is part of the dev install; see pyproject")
    plan = plan_grid(parse_grid(GRID), tmp_path / "results")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        outcome = run_grid(plan, workers=2, backend="ray", stream=io.StringIO(), poll=0.5)
    finally:
        ray.shutdown()
    assert (outcome.done, outcome.failed) == (2, 0)


def _error_line(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    assert cli.main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


def test_evaluate_imports_what_it_is_given(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    line = _error_line(capsys, ["evaluate", str(tmp_path), "--import=no_such_module_4711"])
    assert line.startswith("rta-ablate evaluate: error: cannot import module 'no_such_module")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["--env=pendulum", "--import=no_such_module_4711"],
            "cannot import module 'no_such_module_4711': ModuleNotFoundError: No module named",
        ),
        (
            [f"--env={MODULE}:NoInterfaceEnv"],
            "NoInterfaceEnv does not expose the RTA interface: it lacks dynamics, constraints, "
            "reward_terms (see docs/interface.md)",
        ),
        (
            [f"--env={MODULE}:no_such_factory"],
            f"{MODULE}:no_such_factory: module {MODULE!r} has no attribute 'no_such_factory'",
        ),
        (
            ["--env=CartPole"],
            "unknown env 'CartPole'; valid envs: ['pendulum', 'docking2d', 'docking3d'], a "
            "registered Gymnasium id or an env factory package.module:attr",
        ),
        (
            ["--env=pendulum", "--rta=half_thrust"],
            "unknown RTA 'half_thrust'; valid RTAs: ['none', 'explicit_simplex'",
        ),
        ([f"--env={ENV}", f"--rta={MODULE}:ENV_ID"], "ENV_ID is a str, not a class or function"),
    ],
)
def test_bad_user_code_in_train_is_one_line_naming_it(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: list[str], message: str
) -> None:
    base = ["train", "--algo=ppo", "--config=baseline", "--seed=1", f"--out={tmp_path}"]
    line = _error_line(capsys, [*base, *argv])
    assert line.startswith("rta-ablate train: error: ") and message in line
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"imports": ["no_such_module_4711"]}, "imports[0]: cannot import module"),
        ({"imports": MODULE}, "imports: must be a list of module names"),
        (
            {"blocks": [{**GRID["blocks"][0], "rta": "half_thrust"}]},
            "blocks[0].rta: unknown value 'half_thrust'; valid: ['none', 'explicit_simplex', "
            "'implicit_simplex', 'explicit_asif', 'implicit_asif'",
        ),
        (
            {"blocks": [{**GRID["blocks"][0], "env": f"{MODULE}:NoInterfaceEnv"}]},
            f"{MODULE}:NoInterfaceEnv cannot take the env parameters {{'max_steps': 10}}: got "
            "an unexpected keyword argument 'max_steps'",
        ),
        (
            {
                "blocks": [
                    {
                        **GRID["blocks"][0],
                        "env": f"{MODULE}:NoInterfaceEnv",
                        "overrides": {"env_overrides": {}},
                    }
                ]
            },
            "NoInterfaceEnv does not expose the RTA interface: it lacks dynamics",
        ),
    ],
)
def test_bad_user_code_in_a_grid_is_one_line_naming_it(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, change: dict[str, object], message: str
) -> None:
    grid = tmp_path / "grid.yaml"
    grid.write_text(yaml.safe_dump({**GRID, **change}), encoding="utf-8")
    line = _error_line(capsys, ["run", str(grid), "--dry-run"])
    assert line.startswith("rta-ablate run: error: ") and message in line


def test_a_registered_filter_is_named_among_the_valid_ones() -> None:
    assert user.FILTER_NAME in rta.available_filters()
    spec = parse_grid(GRID)
    assert spec.imports == (MODULE,)
    assert spec.blocks[0].rta == (user.FILTER_NAME, FACTORY)
