"""Vectorised evaluation: the envs' and filters' vector forms give bitwise the rows, steps
and decisions of their scalar code."""

from __future__ import annotations

import csv
import io
from typing import Any

import numpy as np
import pytest

from rta_ablation.envs.batch import env_batch, exact_rows, rows_dot, rows_matvec
from rta_ablation.envs.registration import make_env
from rta_ablation.rta import make
from rta_ablation.rta.asif_rows import ASIFRows
from rta_ablation.rta.batch import (
    BatchWrapper,
    OrderedRows,
    RowByRow,
    WouldChangeState,
    apply_together,
    filter_batch,
)
from rta_ablation.training import apply_overrides
from rta_ablation.training.config import NoiseConfig
from rta_ablation.training.evaluation import Evaluator
from rta_ablation.training.vector_eval import VectorPlan
from tests.training.test_batched_eval import _bold_policy, _config, _csv

FILTERS = ("explicit_simplex", "implicit_simplex", "explicit_asif", "implicit_asif")
ACT3 = {"observation_scale": [100.0, 0.5], "speed_limit_offset": 20.0}


def _evaluate(evaluator: Evaluator, model: Any, vectorised: bool, episodes: int) -> list[str]:
    evaluator.vectorised = vectorised
    first = evaluator.evaluate(model, "train", 0, episodes)
    second = evaluator.evaluate(model, "final", 64, episodes)
    return _csv(evaluator, [a + b for a, b in zip(first, second, strict=True)])


@pytest.mark.parametrize("algo", ["ppo", "sac"])
@pytest.mark.parametrize("env", ["docking2d", "docking3d"])
def test_vectorised_rows_equal_sequential_rows_over_thousands_of_steps(env: str, algo: str) -> None:
    # One policy, five runs (no RTA and the four filters), evaluated twice in a row, every
    # episode stepped as arrays (the ASIFs' in the order they use their QP solver).
    configs = [_config(env, algo, rta, {"max_steps": 150, **ACT3}) for rta in ("none", *FILTERS)]
    model = _bold_policy(configs[0])
    sequential = Evaluator.for_runs(configs)
    sequential.batched = False
    expected = _evaluate(sequential, model, False, episodes=6)
    vector = Evaluator.for_runs(configs)
    assert _evaluate(vector, model, True, episodes=6) == expected
    plans = [plan for plan in vector._vector.values() if plan is not None]
    assert len(plans) == 1 and isinstance(plans[0], VectorPlan)
    assert plans[0].scalar == set()
    assert [plans[0].ordered(i) for i in range(6)] == [False] * 4 + [True] * 2  # the ASIFs
    tables = [list(csv.DictReader(io.StringIO(text))) for text in expected]
    assert sum(int(row["length"]) for table in tables for row in table) > 5000
    # Every filter intervened on some episode.
    assert all(sum(int(row["interventions"]) for row in table) > 0 for table in tables[1:])


@pytest.mark.parametrize("env", ["docking2d", "docking3d"])
def test_asif_episodes_side_by_side_solve_their_qps_in_the_sequential_order(
    env: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Without the closed forms every intervening ASIF step goes to OSQP, whose warm start
    # makes each solution depend on the solves before it: the lockstep holds an episode
    # back whenever it would solve before the earlier episodes of its filter have ended.
    held = []
    ordered = OrderedRows.filter_ordered

    def counted(self: OrderedRows, *args: Any) -> Any:
        out, stopped = ordered(self, *args)
        held.append(int(stopped.sum()))
        return out, stopped

    monkeypatch.setattr(OrderedRows, "filter_ordered", counted)
    configs = [_config(env, "ppo", rta, {"max_steps": 150, **ACT3}) for rta in ("none", *FILTERS)]
    model = _bold_policy(configs[0])
    tables, solves = [], []
    for vectorised in (False, True):
        evaluator = Evaluator.for_runs(configs)
        evaluator.batched = vectorised
        for source in (4, 5):
            evaluator._env(source, 0).rta.projection_shortcut = False
        tables.append(_evaluate(evaluator, model, vectorised, episodes=6))
        solves.append([evaluator._env(source, 0).rta.qp.solves for source in (4, 5)])
    assert tables[1] == tables[0]
    assert solves[1] == solves[0] and min(solves[0]) > 1000
    # Later episodes were held (each once: a held lane waits without further calls).
    assert sum(held) >= 5


def _filter_inputs(dim: int, k: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """k docking states and desired actions for a filter: speeds around the limit, and a
    few far above it (the backup saturates there, and the velocity-cap screen fails)."""
    rng = np.random.default_rng(seed)
    radius = rng.uniform(1.0, 200.0, size=(k, 1))
    direction = rng.normal(size=(k, dim))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    speed = (0.2 + 2 * 0.001027 * radius) * rng.uniform(0.5, 1.5, size=(k, 1))
    speed[::50] *= 40.0
    velocity = speed * rng.normal(size=(k, dim)) / np.sqrt(dim)
    states = np.concatenate([radius * direction, velocity], axis=1)
    return states, rng.uniform(-2.0, 2.0, size=(k, dim))


@pytest.mark.parametrize("profile", ["paper", "act3"])
@pytest.mark.parametrize("name", ["explicit_asif", "implicit_asif"])
@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_asif_vector_forms_decide_as_the_filters(
    env_name: str, name: str, profile: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    env = make_env(env_name, **ACT3)
    rta, reference = make(name, env, profile=profile), make(name, env, profile=profile)
    rows = filter_batch(rta)
    assert isinstance(rows, ASIFRows)
    passed_on = []
    ordered = OrderedRows.filter_ordered

    def counted(self: OrderedRows, states: np.ndarray, *args: Any) -> Any:
        passed_on.append(states.shape[0])
        return ordered(self, states, *args)

    monkeypatch.setattr(OrderedRows, "filter_ordered", counted)
    k = 3000
    states, desired = _filter_inputs(env.action_space.shape[0], k, seed=12)
    got = rows.filter_rows(states, desired)
    # The reference instance solves the same QPs in the same order (the vector form
    # passes on, in order, exactly the rows that may need OSQP).
    decisions = [reference.filter(s, u) for s, u in zip(states, desired, strict=True)]
    assert np.array_equal(got.u_actual, np.array([d.u_actual for d in decisions]))
    assert got.intervened.tolist() == [d.intervened for d in decisions]
    assert got.infeasible.tolist() == [d.infeasible for d in decisions]
    assert rta.qp.solves == reference.qp.solves
    statuses = [d.solver_status for d in decisions]
    closed = sum(s in ("skipped", "projected") for s in statuses)
    assert k - closed <= sum(passed_on) < k - statuses.count("skipped")  # some projections
    assert 0.05 < got.intervened.mean() < 0.95


def test_an_asif_with_its_memory_held_refuses_only_the_steps_that_solve() -> None:
    env = make_env("docking2d")
    rta = make("implicit_asif", env, profile="paper")
    rta.projection_shortcut = False
    rng = np.random.default_rng(11)
    refused = answered = 0
    for i in range(300):
        env.reset(seed=i)
        state, desired = env.unwrapped.state, rng.uniform(-2.0, 2.0, size=2)
        before = rta.qp.solves
        try:
            with rta.state_held():
                result = rta.filter(state, desired)
        except WouldChangeState:
            refused += 1
            assert rta.qp.solves == before
            assert rta.filter(state, desired).solver_status not in ("skipped", "projected")
            assert rta.qp.solves == before + 1
        else:
            answered += 1
            assert rta.qp.solves == before
            assert np.array_equal(result.u_actual, rta.filter(state, desired).u_actual)
    assert refused > 10 and answered > 10


@pytest.mark.parametrize("name", ["explicit_asif", "implicit_asif"])
@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_asifs_built_alike_presolve_together_as_each_alone(
    env_name: str, name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Three filters built alike, each with its own memory (OSQP's warm start), and a copy
    # of each applied alone: one presolve for all, then the same rows passed on to each
    # filter, and the same outcomes and held rows, bitwise.
    env = make_env(env_name, **ACT3)
    rng = np.random.default_rng(5)
    pieces, alone = [], []
    for i, k in enumerate((700, 1, 1300)):
        states, desired = _filter_inputs(env.action_space.shape[0], k, seed=20 + i)
        desired[::97] = np.nan  # a diverging policy's rows go to the backup
        free = rng.random(k) < 0.5
        pieces.append((BatchWrapper(make(name, env, profile="act3")), states, desired, free))
        alone.append(BatchWrapper(make(name, env, profile="act3")))
    presolved: list[int] = []
    passed_on: dict[int, int] = {}
    presolve, ordered = ASIFRows.presolve, OrderedRows.filter_ordered

    def count_presolve(self: ASIFRows, states: np.ndarray, *args: Any) -> Any:
        presolved.append(states.shape[0])
        return presolve(self, states, *args)

    def count_passed(self: OrderedRows, states: np.ndarray, *args: Any) -> Any:
        passed_on[id(self.rta)] = passed_on.get(id(self.rta), 0) + states.shape[0]
        return ordered(self, states, *args)

    monkeypatch.setattr(ASIFRows, "presolve", count_presolve)
    monkeypatch.setattr(OrderedRows, "filter_ordered", count_passed)
    got, held = apply_together(pieces)
    assert presolved == [sum(int(np.isfinite(p[2]).all(axis=1).sum()) for p in pieces)]
    start = 0
    for (wrapper, states, desired, free), own in zip(pieces, alone, strict=True):
        want_rows, want_held = own.apply(states, desired, free)
        part = slice(start, start + states.shape[0])
        start = part.stop
        assert want_held is not None and np.array_equal(held[part], want_held)
        go = ~want_held
        for field, want in zip(got, want_rows, strict=True):
            assert np.array_equal(field[part][go], want[go], equal_nan=True)
        assert passed_on.get(id(wrapper.rta), 0) == passed_on.get(id(own.rta), 0)
        assert wrapper.rta.qp.solves == own.rta.qp.solves
    assert start == held.shape[0]
    assert sum(passed_on.values()) > 20  # rows the closed forms leave to each filter
    assert 0.05 < got.intervened.mean() < 0.95
    # A filter whose closed forms are off presolves nothing: every piece goes alone.
    pieces[1][0].rta.projection_shortcut = False
    presolved.clear()
    again, held_again = apply_together(pieces)
    assert len(presolved) == 2 and held_again.shape == held.shape
    assert np.array_equal(again.intervened[~held_again], got.intervened[~held_again])


def test_noisy_envs_and_the_pendulum_keep_the_batched_path() -> None:
    noise = NoiseConfig(label="obs", obs_std=0.05, seed=1)
    config = _config("docking2d", "ppo", "explicit_simplex", {"max_steps": 10})
    model = _bold_policy(config)
    noisy = Evaluator.for_runs([config], noise=noise)
    noisy.evaluate(model, "train", 0, 2)
    assert set(noisy._vector.values()) == {None}
    pendulum = _config("pendulum", "ppo", "implicit_simplex", {"max_steps": 10})
    evaluator = Evaluator.for_runs([pendulum])
    evaluator.evaluate(_bold_policy(pendulum), "train", 0, 2)
    assert set(evaluator._vector.values()) == {None}


def _start_states(dim: int, rng: np.random.Generator, count: int) -> list[np.ndarray]:
    """Starts that reach every ending: near the chief slow (docked) and fast (crash), near
    the edge moving out (out of bounds), and ordinary ones."""
    out = []
    for i in range(count):
        direction = rng.normal(size=dim)
        direction /= np.linalg.norm(direction)
        kind = i % 4
        radius = (20.05, 22.0, 198.0, rng.uniform(50.0, 150.0))[kind]
        speed = (0.1, 0.6, 0.8, rng.uniform(0.0, 2.0))[kind]
        sign = -1.0 if kind < 2 else 1.0
        velocity = sign * speed * direction + rng.normal(scale=0.005, size=dim)
        out.append(np.concatenate([radius * direction, velocity]))
    return out


@pytest.mark.parametrize("overrides", [{}, ACT3, {"max_delta_v": 2.0, "dim": 3}])
def test_a_vector_step_is_the_envs_step_row_by_row(overrides: dict[str, Any]) -> None:
    dim = overrides.get("dim", 2)
    params = {k: v for k, v in overrides.items() if k != "dim"}
    name = "docking3d" if dim == 3 else "docking2d"
    rng = np.random.default_rng(7)
    count = 40
    envs = [make_env(name, max_steps=60, **params) for _ in range(count)]
    batch = env_batch(envs[0])
    assert batch is not None
    for k, (env, state) in enumerate(zip(envs, _start_states(dim, rng, count), strict=True)):
        env.reset(seed=k, options={"state": state} if k % 5 else None)
        batch.start(k, env)
    running = list(range(count))
    reasons = set()
    steps = 0
    while running:
        slots = np.array(running, dtype=np.intp)
        actions = rng.uniform(-1.6, 1.6, size=(len(running), dim)).astype(np.float32)
        actions[np.array(running) % 4 == 0] *= 0.01  # the slow arrivals stay slow
        got = batch.step(slots, actions)
        still = []
        for row, k in enumerate(running):
            obs, reward, terminated, truncated, info = envs[k].step(actions[row])
            steps += 1
            assert np.array_equal(got.observations[row], obs)
            assert got.rewards[row] == reward
            for term, value in info["reward_components"].items():
                assert got.components[term][row] == value, term
            assert got.constraints[row].tolist() == list(info["constraints"].values())
            assert got.violation[row] == info["violation"]
            assert (got.terminated[row], got.truncated[row]) == (terminated, truncated)
            assert got.success[row] == info["is_success"]
            assert got.reasons[row] == info["termination_reason"]
            if terminated or truncated:
                reasons.add(info["termination_reason"])
            else:
                still.append(k)
        running = still
    assert steps > 400
    expected = {"success", "crash", "out_of_bounds", "timeout"}
    assert expected | ({"fuel"} if "max_delta_v" in params else set()) <= reasons


def test_a_vector_step_refuses_bad_actions() -> None:
    env = make_env("docking2d")
    env.reset(seed=0)
    batch = env_batch(env)
    assert batch is not None
    batch.start(0, env)
    with pytest.raises(ValueError, match="NaN or inf"):
        batch.step(np.array([0]), np.array([[np.nan, 0.0]]))
    with pytest.raises(ValueError, match="shape"):
        batch.step(np.array([0]), np.zeros((1, 3)))


@pytest.mark.parametrize("profile", ["paper", "act3"])
@pytest.mark.parametrize("name", ["explicit_simplex", "implicit_simplex"])
@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_simplex_vector_forms_decide_as_the_filters(env_name: str, name: str, profile: str) -> None:
    env = make_env(env_name, **ACT3)
    rta = make(name, env, profile=profile)
    rows = filter_batch(rta)
    assert not isinstance(rows, RowByRow)
    states, desired = _filter_inputs(env.action_space.shape[0], 3000, seed=11)
    got = rows.filter_rows(states, desired)
    decisions = [rta.filter(s, u) for s, u in zip(states, desired, strict=True)]
    assert np.array_equal(got.u_actual, np.array([d.u_actual for d in decisions]))
    assert got.intervened.tolist() == [d.intervened for d in decisions]
    assert 0.05 < got.intervened.mean() < 0.95


def test_the_wrapper_rules_for_rows_match_the_wrapper() -> None:
    from rta_ablation.rta import RTAWrapper

    env = make_env("docking2d")
    rta = make("explicit_simplex", env, profile="paper")
    wrapper = RTAWrapper(env, rta)
    rows = BatchWrapper(rta)
    rng = np.random.default_rng(3)
    states, actions, expected = [], [], []
    for i in range(200):
        env.reset(seed=i)
        action = rng.uniform(-3.0, 3.0, size=2)
        if i % 17 == 0:
            action[i % 2] = np.nan
        states.append(env.unwrapped.state)
        actions.append(action)
        expected.append(wrapper.step(action)[4]["rta"])
    got, held = rows.apply(np.array(states), np.array(actions))
    assert held is None
    assert np.array_equal(got.u_actual, np.array([e["u_actual"] for e in expected]))
    assert got.intervened.tolist() == [e["intervened"] for e in expected]
    assert np.array_equal(
        got.correction, np.array([e["correction"] for e in expected]), equal_nan=True
    )
    assert np.isnan(got.correction).sum() == 12


def test_row_products_are_the_one_vector_products() -> None:
    rng = np.random.default_rng(5)
    for shape in [(4, 4), (6, 6), (24, 4), (36, 6), (2, 2), (3, 3), (10, 4)]:
        matrix = rng.normal(size=shape)
        rows = rng.normal(size=(300, shape[1])) * 50.0
        assert np.array_equal(rows_matvec(matrix, rows), np.array([matrix @ x for x in rows]))
        # Strided views too (the filters pass velocity columns).
        wide = np.concatenate([rows, rows], axis=1)[:, : shape[1]]
        assert np.array_equal(rows_matvec(matrix, wide), np.array([matrix @ x for x in wide]))
    for size in (2, 3):
        rows = rng.normal(size=(300, size))
        assert np.array_equal(rows_dot(rows), np.array([float(x @ x) for x in rows]))
    assert exact_rows([rng.normal(size=(4, 4))], (2, 3), 10.0)


@pytest.mark.parametrize("actions", ["deterministic", "sampled"])
@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_a_batched_forward_pass_changes_last_bits_not_outcomes(algo: str, actions: str) -> None:
    configs = [
        apply_overrides(
            _config("docking2d", algo, rta, {"max_steps": 60, **ACT3}),
            {"evaluation.actions": actions},
        )
        for rta in ("none", "explicit_simplex", "implicit_simplex", "implicit_asif")
    ]
    model = _bold_policy(configs[0])
    rows = {}
    for forward in ("per_row", "batched"):
        evaluator = Evaluator.for_runs(configs)
        evaluator.forward = forward
        rows[forward] = [r for run in evaluator.evaluate(model, "train", 0, 8) for r in run]
    per_row, batched = rows["per_row"], rows["batched"]
    assert per_row != batched  # the matrix products round differently
    for a, b in zip(per_row, batched, strict=True):
        assert (a.success, a.termination_reason, a.length) == (
            b.success,
            b.termination_reason,
            b.length,
        )
        assert abs(a.return_ - b.return_) <= 1e-6 * max(1.0, abs(a.return_))


def test_the_forward_setting_is_checked_and_kept_out_of_per_row_ids() -> None:
    from rta_ablation.training.config import run_id
    from rta_ablation.training.schema import TrainingConfigError, to_dict

    config = _config("docking2d", "ppo", "none", {})
    assert "forward" not in to_dict(config)["evaluation"]
    batched = apply_overrides(config, {"evaluation.forward": "batched"})
    assert to_dict(batched)["evaluation"]["forward"] == "batched"
    assert run_id(batched) != run_id(config)
    with pytest.raises(TrainingConfigError, match="per_row"):
        apply_overrides(config, {"evaluation.forward": "matrix"})
