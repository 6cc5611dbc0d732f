"""A run that starts from another run's trained model: what continues, what is checked."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import torch as th
import yaml

from rta_ablation.training import RunSpec, build_learner, resolve_config, train
from rta_ablation.training.algorithms import load_model
from rta_ablation.training.config import identity_dict, run_id
from rta_ablation.training.run_folder import MODEL_FILE, load_run_config
from rta_ablation.training.schema import TrainingConfigError, to_dict
from tests.training.helpers import ppo_overrides, sac_overrides

PENDULUM = {"env_overrides": {"max_steps": 20}}


@pytest.fixture(scope="module")
def ppo_parent(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("parents")
    spec = RunSpec(
        env="pendulum",
        algo="ppo",
        config="baseline",
        seed=3,
        out_dir=out,
        overrides=ppo_overrides(**PENDULUM),
    )
    return train(spec).run_dir


def _child(parent: Path, tmp_path: Path, **kwargs: object) -> RunSpec:
    fields: dict[str, object] = {
        "env": "pendulum",
        "algo": "ppo",
        "rta": "implicit_simplex",
        "config": "rta_punishment",
        "seed": 4,
        "out_dir": tmp_path,
        "overrides": ppo_overrides(n_steps=32, **PENDULUM),
        "init_from": parent,
    }
    fields.update(kwargs)
    return RunSpec(**fields)  # type: ignore[arg-type]


def _same_parameters(a: th.nn.Module, b: th.nn.Module) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(th.equal(sa[k], sb[k]) for k in sa)


def test_the_child_starts_from_the_parents_parameters(ppo_parent: Path, tmp_path: Path) -> None:
    config, _ = resolve_config(_child(ppo_parent, tmp_path))
    parent_config = load_run_config(ppo_parent)
    assert config.init_from is not None
    assert config.init_from.folder == str(ppo_parent.resolve())
    assert config.init_from.run_id == run_id(parent_config)
    learner = build_learner(config)
    trained = load_model(parent_config, ppo_parent / MODEL_FILE)
    assert _same_parameters(learner.model.policy, trained.policy)
    fresh = build_learner(resolve_config(_child(ppo_parent, tmp_path, init_from=None))[0])
    assert not _same_parameters(fresh.model.policy, trained.policy)
    # The child trains its own budget; its rows count its own steps.
    result = train(_child(ppo_parent, tmp_path))
    assert {r.timestep for r in result.final_rows} == {32}
    stored = yaml.safe_load((result.run_dir / "config.yaml").read_text())
    assert stored["init_from"] == {
        "folder": str(ppo_parent.resolve()),
        "run_id": run_id(parent_config),
    }
    assert result.run_dir.name.endswith(f"_from{run_id(parent_config)}")


def test_the_childs_id_follows_the_parents_id_not_its_folder(
    ppo_parent: Path, tmp_path: Path
) -> None:
    moved = tmp_path / "elsewhere" / ppo_parent.name
    shutil.copytree(ppo_parent, moved)
    here, _ = resolve_config(_child(ppo_parent, tmp_path))
    there, _ = resolve_config(_child(moved, tmp_path))
    assert here.init_from != there.init_from
    assert identity_dict(here) == identity_dict(there)
    fresh, _ = resolve_config(_child(ppo_parent, tmp_path, init_from=None))
    assert "init_from" not in to_dict(fresh) and "init_from" not in identity_dict(fresh)
    assert identity_dict(fresh) != identity_dict(here)


def test_sac_continues_actor_critics_targets_and_entropy_coefficient(tmp_path: Path) -> None:
    overrides = sac_overrides(steps=40, **PENDULUM)
    # Learn from step 10, so the parent's networks and α move away from their start.
    overrides["sac.learning_starts"] = 10
    overrides["sac.ent_coef"] = "auto"
    parent = train(
        RunSpec(env="pendulum", algo="sac", seed=5, out_dir=tmp_path, overrides=overrides)
    ).run_dir
    trained = load_model(load_run_config(parent), parent / MODEL_FILE)
    child, _ = resolve_config(
        RunSpec(
            env="pendulum",
            algo="sac",
            seed=6,
            out_dir=tmp_path,
            overrides=overrides,
            init_from=parent,
        )
    )
    model = build_learner(child).model
    assert _same_parameters(model.policy, trained.policy)
    assert th.equal(model.log_ent_coef, trained.log_ent_coef)
    assert trained.log_ent_coef.item() != 0.0
    assert model.replay_buffer.size() == 0 and model.num_timesteps == 0


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"algo": "sac", "overrides": sac_overrides(**PENDULUM)}, "the parent's algo is 'ppo'"),
        (
            {"env": "docking2d", "rta": "explicit_simplex", "overrides": ppo_overrides()},
            "the parent's env is 'pendulum'",
        ),
        (
            {"overrides": ppo_overrides(**PENDULUM, **{"ppo.net_arch_pi": [16]})},
            r"networks differ from the parent's \(ppo.net_arch_pi \(8,\) -> \(16,\)\)",
        ),
        (
            {"overrides": ppo_overrides(env_overrides={"max_steps": 20, "max_torque": 10.0})},
            "the parent's action space is Box",
        ),
    ],
)
def test_an_incompatible_child_is_refused(
    ppo_parent: Path, tmp_path: Path, change: dict, message: str
) -> None:
    with pytest.raises(TrainingConfigError, match=message):
        resolve_config(_child(ppo_parent, tmp_path, **change))


def test_a_missing_or_unfinished_or_replaced_parent_is_refused(
    ppo_parent: Path, tmp_path: Path
) -> None:
    with pytest.raises(TrainingConfigError, match="init_from: no run folder"):
        resolve_config(_child(tmp_path / "nothing", tmp_path))
    unfinished = tmp_path / "unfinished"
    shutil.copytree(ppo_parent, unfinished)
    (unfinished / "provenance.json").unlink()
    with pytest.raises(TrainingConfigError, match=r"is not a finished run \(no provenance.json\)"):
        resolve_config(_child(unfinished, tmp_path))
    # A folder that holds another run than the one planned is refused at training time.
    copy = tmp_path / "copy"
    shutil.copytree(ppo_parent, copy)
    config, _ = resolve_config(_child(copy, tmp_path))
    text = (copy / "config.yaml").read_text().replace("seed: 3", "seed: 7")
    (copy / "config.yaml").write_text(text)
    with pytest.raises(TrainingConfigError, match=r"not the parent .* this run was planned from"):
        build_learner(config)
