"""Trainings in a group (`training.group`) and the stacked SAC update (`stacked_sac`)."""

from __future__ import annotations

import copy
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th

from rta_ablation import rta
from rta_ablation.training import RunSpec, checkpoint, resolve_config, train
from rta_ablation.training import group as group_module
from rta_ablation.training.algorithms import load_model
from rta_ablation.training.evaluation import evaluate_together
from rta_ablation.training.group import Member, train_group
from rta_ablation.training.run_folder import load_run_config
from rta_ablation.training.schema import TrainingConfigError
from rta_ablation.training.stacked_sac import SeedStack, why_not_stackable
from tests.training.helpers import ClipFilter
from tests.training.test_checkpoint import SAC, _assert_same_run

FAILING = "failing_test"
"""A test-only filter that raises on its 300th call."""


class FailingFilter(ClipFilter):
    name = FAILING

    def __init__(self, env: Any, profile: str) -> None:
        super().__init__(env, profile)
        self.calls = 0

    def filter(self, state: np.ndarray, u_desired: np.ndarray) -> Any:
        self.calls += 1
        if self.calls == 300:
            raise RuntimeError("the failing test filter failed")
        return super().filter(state, u_desired)


rta.register(FAILING, FailingFilter, overwrite=True)


def _spec(seed: int, **extra: Any) -> dict[str, Any]:
    return {**SAC, "seed": seed, **extra}


def _members(out: Path, specs: list[dict[str, Any]]) -> list[Member]:
    members = []
    for spec in specs:
        config, _ = resolve_config(RunSpec(**spec))
        members.append(Member([config], [out / config.run_name]))
    return members


def _params(model: Any) -> th.Tensor:
    policy = model.policy
    tensors = [*policy.actor.parameters(), *policy.critic.parameters()]
    tensors += list(policy.critic_target.parameters())
    return th.cat([t.detach().reshape(-1) for t in tensors])


def _model(run_dir: Path) -> Any:
    return load_model(load_run_config(run_dir), run_dir / "model.zip")


@pytest.fixture(scope="module")
def alone(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    out = tmp_path_factory.mktemp("alone")
    return {seed: train(RunSpec(out_dir=out, **_spec(seed))).run_dir for seed in (4, 5)}


def test_unstacked_group_is_bitwise_the_trainings_alone(
    alone: dict[int, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Its periodic evaluations are played together (the implicit ASIF's episodes in its
    # solver's order), every row still the member's alone.
    played = []

    def spied(pairs: Any, *args: Any) -> Any:
        out = evaluate_together(pairs, *args)
        played.append(sum(k[0] == "together" and bool(v) for k, v in pairs[0][0]._vector.items()))
        return out

    monkeypatch.setattr(group_module, "evaluate_together", spied)
    results = train_group(_members(tmp_path, [_spec(4), _spec(5)]), stacked=False)
    for seed, result in zip((4, 5), results, strict=True):
        assert isinstance(result, list), result
        _assert_same_run(alone[seed], result[0].run_dir)
        group = result[0].provenance.group
        assert group["size"] == 2 and group["stacked"] is False
    # At steps 0, 300, 600 and 900 (the last at the end of training), then the final
    # evaluation, all on one joint plan.
    assert played == [1, 1, 1, 1, 1]


def test_stacked_group_is_close_to_alone_and_independent_of_its_partners(
    alone: dict[int, Path], tmp_path: Path
) -> None:
    first = train_group(_members(tmp_path / "a", [_spec(4), _spec(5)]))
    second = train_group(_members(tmp_path / "b", [_spec(4), _spec(7)]))
    for result in (*first, *second):
        assert isinstance(result, list), result
        assert result[0].provenance.group["stacked"] is True
    runs = [r[0].run_dir for r in (*first, *second) if isinstance(r, list)]
    for seed, run_dir in ((4, runs[0]), (5, runs[1])):
        mine, theirs = _params(_model(run_dir)), _params(_model(alone[seed]))
        assert not th.equal(mine, theirs)  # the batched products round differently
        assert float((mine - theirs).abs().max()) < 1e-4
        assert float((mine - theirs).norm() / theirs.norm()) < 1e-5
    # Seed 4 of [4, 5] and of [4, 7]: the same, bit for bit.
    _assert_same_run(runs[0], runs[2])


def test_a_failing_member_fails_alone(alone: dict[int, Path], tmp_path: Path) -> None:
    results = train_group(_members(tmp_path, [_spec(4), _spec(5, rta=FAILING)]), stacked=False)
    ok, failed = results
    assert isinstance(ok, list)
    _assert_same_run(alone[4], ok[0].run_dir)
    assert isinstance(failed, RuntimeError) and "failing test filter" in str(failed)
    # Its folder stays with its checkpoint (taken before the failure), to resume from.
    (partial,) = [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert (partial / checkpoint.CHECKPOINT_FILE).is_file()
    assert not (partial / checkpoint.OWNER_FILE).exists()


def test_a_failed_joint_evaluation_fails_every_member_it_evaluated(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = {"n": 0}

    def failing(pairs: Any, *args: Any) -> Any:
        calls["n"] += 1
        if calls["n"] == 2:  # the evaluation at step 300, after the first checkpoint
            raise RuntimeError("the joint evaluation failed")
        return evaluate_together(pairs, *args)

    monkeypatch.setattr(group_module, "evaluate_together", failing)
    results = train_group(_members(tmp_path, [_spec(4), _spec(5)]), stacked=False)
    assert all(isinstance(r, RuntimeError) and "joint evaluation" in str(r) for r in results)
    # Both folders stay with their checkpoints, to resume from.
    partials = [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert len(partials) == 2
    assert all((p / checkpoint.CHECKPOINT_FILE).is_file() for p in partials)


def test_an_interrupted_group_resumes_each_member(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    specs = [_spec(4), _spec(5)]
    whole = train_group(_members(tmp_path / "whole", specs))
    save = checkpoint.Checkpointer.save
    calls = {"n": 0}

    def interrupting(self: checkpoint.Checkpointer, phase: str) -> bool:
        ok = save(self, phase)
        calls["n"] += 1
        if calls["n"] == 4:  # each member's 2nd checkpoint, at step 400
            raise KeyboardInterrupt
        return ok

    monkeypatch.setattr(checkpoint.Checkpointer, "save", interrupting)
    with pytest.raises(KeyboardInterrupt):
        train_group(_members(tmp_path / "cut", specs))
    monkeypatch.setattr(checkpoint.Checkpointer, "save", save)
    resumed = train_group(_members(tmp_path / "cut", specs))
    for a, b in zip(whole, resumed, strict=True):
        assert isinstance(a, list) and isinstance(b, list)
        _assert_same_run(a[0].run_dir, b[0].run_dir)
        assert b[0].provenance.checkpoints["resumed_at"] == [400]


def test_group_members_must_share_their_schedule(tmp_path: Path) -> None:
    other = _spec(5)
    other["overrides"] = {**other["overrides"], "sac.batch_size": 32}
    with pytest.raises(TrainingConfigError, match="sac"):
        train_group(_members(tmp_path, [_spec(4), other]))
    ppo = {"env": "pendulum", "algo": "ppo", "seed": 1}
    with pytest.raises(TrainingConfigError, match="only SAC"):
        train_group(_members(tmp_path, [ppo]))
    assert not list(tmp_path.iterdir())


# The stack itself, on synthetic replay buffers.


def _models(seeds: list[int], **overrides: Any) -> list[Any]:
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rta_ablation.training import algorithms, make_plain_env

    models = []
    for seed in seeds:
        spec = RunSpec(
            env="docking2d",
            algo="sac",
            preset="spinup",
            seed=seed,
            overrides={"sac.buffer_size": 2000, **overrides},
        )
        config, _ = resolve_config(spec)
        env = DummyVecEnv([lambda config=config: make_plain_env(config)])
        model = algorithms.build_model(config, env)
        model.set_logger(Logger(None, []))
        rng = np.random.default_rng(seed)
        buffer = model.replay_buffer
        for name in ("observations", "next_observations", "rewards"):
            array = getattr(buffer, name)
            array[:] = rng.normal(size=array.shape)
        buffer.actions[:] = rng.uniform(-1.0, 1.0, size=buffer.actions.shape)
        buffer.dones[:] = rng.random(size=buffer.dones.shape) < 0.01
        buffer.full = True
        models.append(model)
    return models


class _Draws:
    def __init__(self, seeds: list[int]) -> None:
        self.states = []
        for seed in seeds:
            np.random.seed(seed)  # noqa: NPY002
            th.manual_seed(seed)
            self.states.append(checkpoint.random_states())

    @contextmanager
    def __call__(self, k: int) -> Iterator[None]:
        checkpoint.set_random_states(self.states[k])
        yield
        self.states[k] = checkpoint.random_states()


def _lean_reference(models: list[Any], seeds: list[int], calls: int, steps: int) -> Any:
    """Copies of the models trained by their own lean updates from the given streams."""
    lean = [copy.deepcopy(m) for m in models]
    reference = _Draws(seeds)
    for k, model in enumerate(lean):
        model.set_logger(models[0].logger)
        with reference(k):
            for _ in range(calls):
                model.train(gradient_steps=steps, batch_size=64)
    return lean, reference


@pytest.mark.parametrize(
    ("batched", "ent_coef"), [(False, 0.2), (True, 0.2), (False, "auto"), (True, "auto")]
)
def test_stack_is_each_lean_update(batched: bool, ent_coef: Any) -> None:
    models = _models([1, 2, 3], **{"sac.ent_coef": ent_coef})
    lean, reference = _lean_reference(models, [11, 12, 13], calls=3, steps=20)
    stack, draws = SeedStack(models, batched=batched), _Draws([11, 12, 13])
    for _ in range(3):
        stack.train(20, 64, draws)
    for k, (model, ref) in enumerate(zip(models, lean, strict=True)):
        if batched:  # differs by the rounding of the batched products alone
            assert not th.equal(_params(model), _params(ref))
        else:  # the rest of the arithmetic is the lean update's
            assert th.equal(_params(model), _params(ref))
        for owner in ("actor", "critic"):
            mine = getattr(model, owner).optimizer.state_dict()["state"]
            theirs = getattr(ref, owner).optimizer.state_dict()["state"]
            assert float(mine[0]["step"]) == float(theirs[0]["step"]) == 60
            if not batched:
                assert all(th.equal(mine[i]["exp_avg"], theirs[i]["exp_avg"]) for i in mine)
        assert model._n_updates == ref._n_updates == 60
        if ent_coef == "auto":
            alpha = model.ent_coef_optimizer.state_dict()["state"][0]
            theirs_alpha = ref.ent_coef_optimizer.state_dict()["state"][0]
            assert float(alpha["step"]) == float(theirs_alpha["step"]) == 60
            if batched:  # (a few ulps at most: α's gradient is a mean over the batch)
                assert th.allclose(model.log_ent_coef, ref.log_ent_coef, rtol=1e-5)
            else:
                assert th.equal(model.log_ent_coef, ref.log_ent_coef)
        # Each agent drew its own numbers: its streams end where the lean update's do.
        assert th.equal(draws.states[k]["torch"], reference.states[k]["torch"])
        assert np.array_equal(draws.states[k]["numpy"][1], reference.states[k]["numpy"][1])


def test_batched_products_differ_by_rounding_and_not_by_partners() -> None:
    models = _models([1, 2, 3])
    solo = copy.deepcopy(models[0])
    solo.set_logger(models[0].logger)
    lean, _ = _lean_reference(models, [11, 12, 13], calls=1, steps=1)
    SeedStack(models).train(1, 64, _Draws([11, 12, 13]))
    SeedStack([solo]).train(1, 64, _Draws([11]))
    for model, ref in zip(models, lean, strict=True):
        mine, theirs = _params(model), _params(ref)
        assert float((mine - theirs).norm() / theirs.norm()) < 1e-6
    # Agent 0 of three equals agent 0 alone: its matrices are computed on their own.
    assert th.equal(_params(models[0]), _params(solo))


def test_why_not_stackable_names_the_reason() -> None:
    assert why_not_stackable(_models([1, 2])) == ""
    auto = _models([2], **{"sac.ent_coef": "auto"})
    assert why_not_stackable(auto) == ""
    assert "entropy" in why_not_stackable(_models([1]) + auto)
    assert "shape" in why_not_stackable(_models([1]) + _models([2], **{"sac.net_arch": [32]}))
    with pytest.raises(ValueError, match="cannot stack"):
        SeedStack(_models([1]) + auto)


@pytest.mark.parametrize("activation", [th.relu, th.tanh])
def test_stacked_layers_in_place_are_the_out_of_place_ones_and_their_gradients(
    activation: Any,
) -> None:
    from rta_ablation.training.stacked_sac import _mlp

    generator = th.Generator().manual_seed(4)
    shapes = [(5, 16), (16, 16), (16, 1)]
    leaves = [
        (th.randn(6, i, o, generator=generator), th.randn(6, 1, o, generator=generator))
        for i, o in shapes
    ]
    x = th.randn(6, 32, 5, generator=generator)
    results = []
    for in_place in (True, False):
        params = [(w.clone().requires_grad_(), b.clone().requires_grad_()) for w, b in leaves]
        layers = [(w, b, activation if k < 2 else None) for k, (w, b) in enumerate(params)]
        if in_place:
            out = _mlp(layers, x)
        else:
            out = x
            for w, b, act in layers:
                out = th.baddbmm(b, out, w)
                out = act(out) if act is not None else out
        (out**2).sum().backward()
        results.append([out.detach(), *(t.grad for pair in params for t in pair)])
    for a, b in zip(*results, strict=True):
        assert th.equal(a, b)
