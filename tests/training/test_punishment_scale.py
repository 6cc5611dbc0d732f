"""The punishment level scales the punished components in what reaches the learner only."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rta_ablation.training import RunSpec, resolve_config
from rta_ablation.training.config import identity_dict
from rta_ablation.training.schema import TrainingConfigError, to_dict
from tests.training.helpers import CLIP, Recorded, collect, ppo_overrides, sac_overrides

PUNISHED = ("rta_intervening", "unsafe")


def _expected(recorded: Recorded, scale: float) -> np.ndarray:
    """task + scale · (each punished component), summed in the learner's order."""
    out = []
    for info in recorded.infos:
        values = info["components"]
        total = 0.0
        for name, weight in (("task", 1.0), *((n, scale) for n in PUNISHED)):
            total += weight * values[name]
        out.append(total)
    return np.array(out)


def _punished_steps(recorded: Recorded) -> np.ndarray:
    return np.array([any(i["components"][n] != 0.0 for n in PUNISHED) for i in recorded.infos])


@pytest.mark.parametrize("scale", [0.25, 4.0])
def test_ppo_rollout_buffer_holds_the_scaled_punishment(tmp_path: Path, scale: float) -> None:
    learner, recorded = collect(
        tmp_path,
        env="pendulum",
        algo="ppo",
        rta=CLIP,
        config="rta_punishment",
        overrides=ppo_overrides(punishment_scale=scale, env_overrides={"max_steps": 400}),
    )
    assert learner.config.punishment_scale == scale
    rewards = recorded.buffer["rewards"]
    truncated = np.array([i["truncated"] for i in recorded.infos])
    assert not truncated.any()
    punished = _punished_steps(recorded)
    assert punished.any() and (~punished).any()
    np.testing.assert_array_equal(rewards, _expected(recorded, scale).astype(np.float32))
    # The level changed the stored reward exactly on the punished steps.
    unscaled = _expected(recorded, 1.0).astype(np.float32)
    np.testing.assert_array_equal(rewards != unscaled, punished)


def test_sac_replay_buffer_holds_the_scaled_punishment(tmp_path: Path) -> None:
    learner, recorded = collect(
        tmp_path,
        env="pendulum",
        algo="sac",
        rta=CLIP,
        config="baseline_punishment",
        overrides=sac_overrides(punishment_scale=3.0, env_overrides={"max_steps": 4}),
    )
    n = len(recorded.infos)
    rewards = learner.model.replay_buffer.rewards[:n, 0]
    punished = _punished_steps(recorded)
    assert punished.any()
    np.testing.assert_array_equal(rewards, _expected(recorded, 3.0).astype(np.float32))


def test_the_default_level_is_left_out_of_the_config_and_its_id() -> None:
    spec = RunSpec(env="pendulum", algo="ppo", rta="implicit_simplex", config="rta_punishment")
    plain, _ = resolve_config(spec)
    one, _ = resolve_config(RunSpec(**{**spec.__dict__, "overrides": {"punishment_scale": 1}}))
    scaled, _ = resolve_config(RunSpec(**{**spec.__dict__, "overrides": {"punishment_scale": 2}}))
    assert "punishment_scale" not in to_dict(plain)
    assert identity_dict(one) == identity_dict(plain)
    assert to_dict(scaled)["punishment_scale"] == 2.0
    assert identity_dict(scaled) != identity_dict(plain)


@pytest.mark.parametrize(
    ("config", "scale", "message"),
    [
        ("baseline", 2.0, "configuration 'baseline', which punishes nothing"),
        ("rta_no_punishment", 0.5, "which punishes nothing"),
        ("rta_punishment", 0.0, r"punishment_scale must be a finite number > 0, got 0.0"),
        ("rta_punishment", -1.0, "must be a finite number > 0"),
        ("rta_punishment", float("nan"), "must be a finite number > 0"),
        ("rta_punishment", "high", "punishment_scale must be a number"),
    ],
)
def test_bad_levels_are_refused(config: str, scale: object, message: str) -> None:
    spec = RunSpec(
        env="pendulum",
        algo="ppo",
        rta="implicit_simplex",
        config=config,
        overrides={"punishment_scale": scale},
    )
    with pytest.raises(TrainingConfigError, match=message):
        resolve_config(spec)
