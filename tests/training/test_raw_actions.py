"""Evaluation with the policy's raw (unclipped) desired action, as ACT3's filters see it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch as th

from rta_ablation.training import resolve_config
from rta_ablation.training.evaluation import Evaluator
from rta_ablation.training.run import build_learner
from tests.training.helpers import ppo_overrides, tiny_spec


def test_raw_actions_reach_the_filter_and_only_change_the_rta_metrics(tmp_path: Path) -> None:
    config, _ = resolve_config(
        tiny_spec(
            tmp_path,
            env="docking2d",
            algo="ppo",
            rta="explicit_asif",
            config="baseline",
            seed=7,
            overrides=ppo_overrides(env_overrides={"max_steps": 15}),
        )
    )
    model = build_learner(config).model
    # A policy whose mean thrust is 3 N on each axis: three times the bound.
    with th.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.fill_(3.0)
    rows = {}
    for raw in (False, True):
        evaluator = Evaluator.for_runs([config], raw_actions=raw)
        rows[raw] = evaluator.evaluate(model, "final", 0, 3)[0]
    clipped = [r for r in rows[False] if r.eval_rta]
    raw_rows = [r for r in rows[True] if r.eval_rta]
    # Without RTA the plant clips: the same episodes.
    assert [r for r in rows[False] if not r.eval_rta] == [r for r in rows[True] if not r.eval_rta]
    # With RTA: the ASIF sees u_d = (3, 3); its action is within the bounds, so every step
    # counts as an intervention and the correction includes the clipping, ‖(2, 2)‖ ≈ 2.83.
    for c, r in zip(clipped, raw_rows, strict=True):
        assert r.interventions == r.length
        assert c.interventions < c.length
        assert r.correction >= 2.0 * np.sqrt(2.0) - 1e-9 > c.correction
