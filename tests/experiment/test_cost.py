"""The cost model: work counted from configs, its price, the schedule, the cache, the CLI."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest
from stable_baselines3.common.logger import Logger

from rta_ablation.cli import main
from rta_ablation.experiment import calibration
from rta_ablation.experiment.cost import (
    Assumptions,
    Cost,
    CostModelError,
    LinearCost,
    ModeSteps,
    StepCosts,
    UpdateSteps,
    estimate,
    evaluation_calls,
    evaluation_points,
    makespan,
    training_work,
    work_cost,
)
from rta_ablation.experiment.grid import load_grid, parse_grid, plan_grid
from rta_ablation.training.evaluation import PeriodicEvaluation
from rta_ablation.training.resolve import RunSpec, resolve_config

from .conftest import TINY_GRID

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "configs" / "smoke.yaml"

COSTS = StepCosts(
    rollout_step={"ppo/pendulum": 1.0, "sac/pendulum": 2.0, "ppo/docking2d": 1.0},
    warmup_step={"pendulum": 0.5},
    eval_step={"ppo/pendulum": 0.25, "sac/pendulum": 0.5, "ppo/docking2d": 0.25},
    filter_step={
        "pendulum/implicit_simplex": 0.5,
        "docking2d/explicit_simplex": 0.125,
        "docking2d/implicit_asif": 0.375,
    },
    update={
        "ppo_sb3": LinearCost(1.0, 0.01),
        "ppo_spinup_actor": LinearCost(2.0, 0.01),
        "ppo_spinup_critic": LinearCost(1.0, 0.02),
        "sac": LinearCost(3.0, 0.0),
    },
    setup_s=10.0,
    eval_call={"ppo/pendulum": 0.125, "sac/pendulum": 0.25, "ppo/docking2d": 0.125},
    shared_lane=frozenset({"docking2d/implicit_asif"}),
)
"""Hand-computable per-unit costs (seconds)."""


def _config(algo: str, rta: str = "none", preset: str = "spinup", **overrides: Any) -> Any:
    spec = RunSpec(
        env="pendulum",
        algo=algo,
        rta=rta,
        config="baseline" if rta == "none" else "rta_no_punishment",
        preset=preset,
        overrides={"env_overrides": {"max_steps": 50}, **overrides},
    )
    return resolve_config(spec)[0]


PPO = {
    "total_timesteps": 1000,
    "ppo.n_steps": 300,
    "ppo.n_epochs": 5,
    "evaluation.every": 600,
    "evaluation.episodes": 2,
    "evaluation.final_episodes": 3,
}
SAC = {
    "total_timesteps": 1000,
    "sac.train_freq": 50,
    "sac.gradient_steps": 50,
    "sac.learning_starts": 120,
    "sac.start_steps": 300,
    "evaluation.every": 250,
    "evaluation.episodes": 1,
    "evaluation.final_episodes": 2,
}


def test_ppo_work_is_counted_from_the_config() -> None:
    work = training_work([_config("ppo", "implicit_simplex", **PPO)])
    # 4 rollouts of 300 steps (SB3 trains whole rollouts), 5 epochs each.
    assert work.steps == 1200 and work.warmup_steps == 0
    assert work.updates == (
        UpdateSteps("ppo_spinup_actor", 20.0, 300),
        UpdateSteps("ppo_spinup_critic", 20, 300),
    )
    # Evaluations at steps 0, 600 and 1200 (the callback sees 0, 300, …, 1200), 2 episodes
    # each, then 3 final ones; 50 steps per episode; with and without the filter.
    assert work.eval_points == 3
    assert work.evaluation == (ModeSteps("none", 450.0), ModeSteps("implicit_simplex", 450.0))
    assert work.train_filter == "implicit_simplex"


def test_sac_work_counts_warm_up_and_gradient_steps() -> None:
    work = training_work([_config("sac", **SAC)])
    assert work.steps == 1000 and work.warmup_steps == 300
    # SB3 trains after each 50-step rollout that ends past learning_starts = 120: 3rd to 20th.
    assert work.updates == (UpdateSteps("sac", 900.0, 256),)
    # Steps 0, 250, 500, 750 and the end (1000): 5 evaluations of 1 episode, 2 final ones.
    assert work.eval_points == 5
    assert work.evaluation == (ModeSteps("none", 350.0),)
    assert work.train_filter == "none"


def test_sb3_ppo_minibatches_and_the_epoch_fraction() -> None:
    config = _config("ppo", preset="sb3", **{**PPO, "ppo.batch_size": 128})
    work = training_work([config], Assumptions(ppo_epoch_fraction=0.5))
    # 300 samples: two minibatches of 128 and one of 44 per epoch; KL stop after half of
    # the 20 epochs (sb3 preset: target_kl 0.01).
    assert work.updates == (UpdateSteps("ppo_sb3", 20.0, 128), UpdateSteps("ppo_sb3", 10.0, 44))
    no_kl = _config("ppo", preset="sb3", **{**PPO, "ppo.target_kl": None})
    assert training_work([no_kl], Assumptions(ppo_epoch_fraction=0.5)).updates == (
        UpdateSteps("ppo_sb3", 20.0, 300),
    )


def test_a_shared_training_is_evaluated_with_each_filter() -> None:
    plan = plan_grid(parse_grid(TINY_GRID))
    shared = next(t for t in plan.trainings if len(t.agents) == 2)
    work = training_work([a.config for a in shared.agents])
    assert [m.filter for m in work.evaluation] == ["none", "explicit_simplex", "implicit_asif"]
    assert work.train_filter == "none"  # baseline trains without its RTA


SEQUENTIAL = {"evaluation.batched": False}


def test_the_price_of_work_is_exact_and_its_phases_sum_to_the_total() -> None:
    config = _config("ppo", "implicit_simplex", **PPO, **SEQUENTIAL)
    ppo = work_cost(training_work([config]), COSTS)
    # Rollouts 1200 × (1 + 0.5); updates 20 × (2 + 3) + 20 × (1 + 6);
    # evaluation 450 × 0.25 + 450 × (0.25 + 0.5).
    assert ppo == Cost(updates_s=240.0, rollouts_s=1800.0, evaluation_s=450.0, setup_s=10.0)
    assert ppo.total_s == 2500.0
    sac = work_cost(training_work([_config("sac", **SAC, **SEQUENTIAL)]), COSTS)
    # Rollouts 700 × 2 + 300 warm-up × 0.5; 900 gradient steps × 3; 350 × 0.5.
    assert sac == Cost(updates_s=2700.0, rollouts_s=1550.0, evaluation_s=175.0, setup_s=10.0)
    half = work_cost(
        training_work([_config("sac", **SAC, **SEQUENTIAL)], Assumptions(episode_fraction=0.5)),
        COSTS,
    )
    assert half.evaluation_s == 87.5


def test_a_batched_evaluation_pays_the_policy_call_once_per_lockstep() -> None:
    work = training_work([_config("ppo", "implicit_simplex", **PPO)])
    assert work.batched and work.eval_episodes == (2, 3) and work.episode_steps == 50
    # 3 periodic evaluations and the final one, each 50 locksteps long: 200 calls for 900
    # episode steps; the call's 0.125 is paid 200 times, not 900.
    assert evaluation_calls(work, COSTS) == 200
    assert work_cost(work, COSTS).evaluation_s == 450.0 + 0.125 * (200 - 900)
    sac = training_work([_config("sac", **SAC)], Assumptions(episode_fraction=0.5))
    # 5 + 1 evaluations of 25 locksteps; 175 episode steps at 0.5, the call 0.25.
    assert work_cost(sac, COSTS).evaluation_s == 87.5 + 0.25 * (150 - 175)
    # A filter that is not memoryless plays its episodes back to back on one env: each
    # periodic evaluation lasts 2 episodes, the final one 3.
    shared = dataclasses.replace(COSTS, shared_lane=frozenset({"pendulum/implicit_simplex"}))
    assert evaluation_calls(work, shared) == (3 * 2 + 3) * 50
    # Unless its episodes step as arrays (a filter that guards its memory, as the ASIFs).
    arrays = dataclasses.replace(shared, vector_step={"ppo/pendulum/implicit_simplex": 0.5})
    assert evaluation_calls(work, arrays) == evaluation_calls(work, COSTS)
    scalar = dataclasses.replace(work, vectorised=False)
    assert evaluation_calls(scalar, arrays) == (3 * 2 + 3) * 50
    # A run's actual count replaces the planned one.
    assert evaluation_calls(dataclasses.replace(work, eval_calls=123.0), COSTS) == 123.0
    with pytest.raises(CostModelError, match="batched evaluation call"):
        work_cost(work, dataclasses.replace(COSTS, eval_call={}))


def test_evaluations_under_noise_are_counted() -> None:
    noise = [{"obs_std": 0.1}, {"action_std": 0.5}]
    final_only = training_work(
        [_config("ppo", "implicit_simplex", **PPO, **{"evaluation.noise": noise})]
    )
    # The final evaluation (3 episodes of 50 steps per mode) is played twice more.
    assert final_only.eval_repeats == (1, 3)
    assert final_only.evaluation == (
        ModeSteps("none", 450.0 + 2 * 150),
        ModeSteps("implicit_simplex", 450.0 + 2 * 150),
    )
    # 3 periodic evaluations played once, the final one three times: 50 locksteps each.
    assert evaluation_calls(final_only, COSTS) == (3 + 3) * 50
    periodic = training_work(
        [
            _config(
                "ppo",
                "implicit_simplex",
                **PPO,
                **{"evaluation.noise": noise, "evaluation.noise_periodic": True},
            )
        ]
    )
    assert periodic.eval_repeats == (3, 3)
    assert periodic.evaluation[0] == ModeSteps("none", 3 * 450.0)
    assert evaluation_calls(periodic, COSTS) == 3 * 200
    shared = dataclasses.replace(COSTS, shared_lane=frozenset({"pendulum/implicit_simplex"}))
    assert evaluation_calls(periodic, shared) == 3 * (3 * 2 + 3) * 50


@pytest.mark.parametrize(
    ("total", "rollout", "every", "at_start"),
    [(1000, 300, 600, True), (1000, 50, 400, True), (1000, 50, 400, False), (90, 40, 10, True)],
)
def test_evaluation_points_replay_the_periodic_evaluation(total, rollout, every, at_start) -> None:
    """The count is what `PeriodicEvaluation` does when SB3 calls it at every rollout."""

    class Evaluator:
        labels = ("run",)
        seconds = 0.0
        calls: list[int] = []  # noqa: RUF012

        def evaluate(self, model: Any, phase: str, t: int, episodes: int) -> list[list[Any]]:
            self.calls.append(t)
            return [[]]

    class Model:
        num_timesteps = 0
        logger = Logger(None, [])

        def get_env(self) -> None:
            return None

    evaluator, model = Evaluator(), Model()
    callback = PeriodicEvaluation(evaluator, every, 1, total, at_start=at_start)  # type: ignore[arg-type]
    callback.init_callback(model)  # type: ignore[arg-type]
    callback.on_training_start({}, {})
    while model.num_timesteps < total:
        callback.on_rollout_start()
        model.num_timesteps += rollout
    callback.on_training_end()
    assert evaluation_points(total, rollout, every, at_start) == len(evaluator.calls)


def test_makespan_replays_the_runners_order() -> None:
    assert makespan([3.0, 1.0, 1.0, 1.0], 2) == 3.0
    # The largest training last: it starts when a worker frees up (the tail).
    assert makespan([1.0, 1.0, 3.0], 2) == 4.0
    assert makespan([2.0, 2.0], 64) == 2.0
    with pytest.raises(CostModelError):
        makespan([1.0], 0)


def test_estimate_blocks_sum_to_the_total() -> None:
    plan = plan_grid(parse_grid(TINY_GRID))
    est = estimate(plan, COSTS, workers=2)
    assert [b.trainings for b in est.blocks] == [2, 2]
    assert [k.label for k in est.kinds] == ["pendulum ppo", "docking2d ppo"]
    for lines in (est.blocks, est.kinds):
        total = sum((line.cost for line in lines), Cost())
        assert est.total.cost.total_s == pytest.approx(total.total_s)
    assert est.total.steps == sum(b.steps for b in est.blocks)
    # Two pendulum trainings, then two equal docking ones: each worker runs one of each.
    assert est.total.wall_s == pytest.approx(est.total.cost.total_s / 2)
    assert est.remaining is None
    left = estimate(plan, COSTS, workers=2, pending=plan.trainings[:1]).remaining
    assert left is not None and left.trainings == 1


def test_assumptions_out_of_range_are_errors() -> None:
    with pytest.raises(CostModelError, match="episode_fraction must lie in"):
        Assumptions(episode_fraction=0.0)
    with pytest.raises(CostModelError, match="ppo_epoch_fraction"):
        Assumptions(ppo_epoch_fraction=1.5)


def test_a_filter_without_a_calibrated_cost_names_what_to_do() -> None:
    costs = dataclasses.replace(COSTS, filter_step={})
    with pytest.raises(CostModelError, match="--recalibrate"):
        work_cost(training_work([_config("ppo", "implicit_simplex", **PPO)]), costs)


def test_the_calibration_is_cached_per_host(tmp_path: Path) -> None:
    path = tmp_path / "cache.json"
    measured: list[int] = []

    def fake() -> StepCosts:
        measured.append(1)
        return COSTS

    first, fresh = calibration.calibration_for_this_machine(path=path, measure_fn=fake, host="a")
    assert fresh and first.costs == COSTS and first.host == "a" and first.measured
    again, fresh = calibration.calibration_for_this_machine(path=path, measure_fn=fake, host="a")
    assert not fresh and again == first and len(measured) == 1
    other, fresh = calibration.calibration_for_this_machine(path=path, measure_fn=fake, host="b")
    assert fresh and len(measured) == 2
    keys = json.loads(path.read_text(encoding="utf-8"))["calibrations"]
    assert sorted(keys) == [first.key, other.key]
    assert "a|" in first.key and "torch threads 1" in first.key
    _, fresh = calibration.calibration_for_this_machine(
        recalibrate=True, path=path, measure_fn=fake, host="a"
    )
    assert fresh and len(measured) == 3


def test_the_stored_figures_price_the_paper_grid() -> None:
    stored = calibration.stored_calibration()
    plan = plan_grid(load_grid(SMOKE))
    est = estimate(plan, stored.costs, workers=16)
    assert est.total.trainings == 40 and est.total.cost.total_s > 0


def test_dry_run_without_calibration_uses_the_stored_figures(capsys) -> None:
    assert main(["run", str(SMOKE), "--dry-run", "--no-calibrate", "--workers", "16"]) == 0
    out = capsys.readouterr().out
    assert "per-step costs: stored figures (--no-calibrate)" in out
    assert "not on this machine" in out
    header = next(line for line in out.splitlines() if " rollouts " in line)
    assert header.split() == [
        "trainings",
        "steps",
        "updates",
        "rollouts",
        "eval",
        "total",
        "wall@16",
    ]
    total = next(line for line in out.splitlines() if line.startswith("total "))
    assert total.split()[1:3] == ["40", "40,960"]
    assert "block 0 (pendulum; ppo)" in out and "docking3d sac " in out
    assert "split: updates" in out and "assumes: evaluation episodes at full length" in out


def test_dry_run_uses_this_hosts_cached_calibration(capsys) -> None:
    assert main(["run", str(SMOKE), "--dry-run", "--episode-fraction", "0.5"]) == 0
    out = capsys.readouterr()
    assert "per-step costs: measured on this machine" in out.out
    assert "cached in" in out.out and "calibrating" not in out.err
    assert "evaluation episodes at 0.5 of max_steps" in out.out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--no-calibrate"], "--no-calibrate: only with --dry-run"),
        (["--dry-run", "--epoch-fraction", "0"], "ppo_epoch_fraction must lie in (0, 1]"),
    ],
)
def test_cost_options_errors_are_one_line(capsys, argv, message) -> None:
    assert main(["run", str(SMOKE), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_the_calibration_splits_off_the_batched_call_and_knows_the_shared_lanes() -> None:
    from rta_ablation.training.evaluation import env_memoryless
    from rta_ablation.training.factory import make_rta_env
    from rta_ablation.training.run import build_learner

    learner = build_learner(calibration._config("docking2d", "ppo", "none", {}))
    call = calibration._evaluation_call(learner)()
    per_step = calibration._evaluation(learner)()
    assert 0.0 <= call <= per_step * 2  # the two are separate timings of noisy CPU time
    # The ASIFs keep their QP solver's warm start between calls; the simplex filters do not.
    asif = make_rta_env(calibration._config("docking2d", "ppo", "explicit_asif", {}))
    simplex = make_rta_env(calibration._config("docking2d", "ppo", "explicit_simplex", {}))
    assert not env_memoryless(asif) and env_memoryless(simplex) and env_memoryless(None)


def test_a_vectorised_evaluation_prices_its_array_modes_by_their_own_step() -> None:
    episodes = {"evaluation.episodes": 3, "evaluation.final_episodes": 2}
    plan = plan_grid(parse_grid({**TINY_GRID, "overrides": {**TINY_GRID["overrides"], **episodes}}))
    shared = next(t for t in plan.trainings if len(t.agents) == 2)
    work = training_work([a.config for a in shared.agents])
    assert work.batched and work.vectorised
    vector = {"ppo/docking2d/none": 0.0625, "ppo/docking2d/explicit_simplex": 0.09375}
    costs = dataclasses.replace(COSTS, vector_step=vector)
    (plain, simplex, asif) = work.evaluation
    # The implicit ASIF plays its episodes back to back: L locksteps in all. The array modes
    # run one episode's steps per evaluation; the ASIF's episodes ride along at the
    # per-episode part of a step and pay the call alone for the rest of the locksteps.
    locksteps = evaluation_calls(work, costs)
    repeats, final_repeats = work.eval_repeats
    array_locksteps = (work.eval_points * repeats + final_repeats) * work.episode_steps
    assert 0 < array_locksteps < locksteps
    expected = (
        plain.steps * 0.0625
        + simplex.steps * 0.09375
        + asif.steps * (0.25 - 0.125 + 0.375)
        + 0.125 * (locksteps - array_locksteps)
    )
    assert work_cost(work, costs).evaluation_s == pytest.approx(expected, rel=1e-12)
    # The batched forward pass has figures of its own.
    fast = {f"{key}/batched": value / 2 for key, value in vector.items()}
    batched = dataclasses.replace(work, forward="batched")
    cheaper = work_cost(batched, dataclasses.replace(COSTS, vector_step={**vector, **fast}))
    assert cheaper.evaluation_s == pytest.approx(
        expected - (plain.steps * 0.0625 + simplex.steps * 0.09375) / 2, rel=1e-12
    )
    # Sampled actions too, under both forward modes; a calibration without sampled figures
    # prices them as deterministic ones.
    slow = {f"{key}/sampled/per_row": value * 2 for key, value in vector.items()}
    sampled = dataclasses.replace(work, actions="sampled")
    dearer = work_cost(sampled, dataclasses.replace(COSTS, vector_step={**vector, **slow}))
    assert dearer.evaluation_s == pytest.approx(
        expected + plain.steps * 0.0625 + simplex.steps * 0.09375, rel=1e-12
    )
    assert work_cost(sampled, costs).evaluation_s == pytest.approx(expected, rel=1e-12)
    both = {f"{key}/sampled/batched": value / 4 for key, value in vector.items()}
    sampled_batched = dataclasses.replace(sampled, forward="batched")
    priced = work_cost(sampled_batched, dataclasses.replace(COSTS, vector_step={**vector, **both}))
    assert priced.evaluation_s == pytest.approx(
        expected - 3 * (plain.steps * 0.0625 + simplex.steps * 0.09375) / 4, rel=1e-12
    )
    # Without the setting, or without the figures, the batched price of before.
    plain_work = dataclasses.replace(work, vectorised=False)
    before = work_cost(plain_work, costs).evaluation_s
    assert work_cost(work, COSTS).evaluation_s == before
    assert before == pytest.approx(
        sum(m.steps * (0.25 + COSTS.filter("docking2d", m.filter)) for m in work.evaluation)
        + 0.125 * (locksteps - sum(m.steps for m in work.evaluation)),
        rel=1e-12,
    )


def test_the_calibration_times_the_array_modes_only() -> None:
    from rta_ablation.training.run import build_learner

    learner = build_learner(calibration._config("docking2d", "sac", "none", {}))
    for name in ("none", "explicit_simplex", "implicit_simplex", "explicit_asif", "implicit_asif"):
        sample = calibration._vector_evaluation(learner, name)
        assert sample is not None and sample() > 0.0
    pendulum = build_learner(calibration._config("pendulum", "ppo", "none", {}))
    assert calibration._vector_evaluation(pendulum, "none") is None
    # Evaluations played together, as a group's: the array modes only too.
    for name in ("none", "explicit_asif"):
        together = calibration._vector_group_evaluation(learner, name, "per_row")
        assert together is not None and together() > 0.0
    assert calibration._vector_group_evaluation(pendulum, "none", "per_row") is None
