"""Implicit docking filters against the task's own limit, design barriers, ACT3's monitor."""

from __future__ import annotations

import numpy as np
import pytest

from rta_ablation import rta
from rta_ablation.envs import make_env
from rta_ablation.rta import RTAConfigError

from .conftest import N, docking_state, state_at_speed

PAIRS = [("explicit_simplex", "implicit_simplex"), ("explicit_asif", "implicit_asif")]


@pytest.fixture(params=["docking2d", "docking3d"])
def offset_env(request: pytest.FixtureRequest):
    env = make_env(request.param, speed_limit_offset=20.0)
    yield env
    env.close()


def _decisions(env, name: str, profile: str, states, actions) -> list[tuple[bool, tuple]]:
    f = rta.make(name, env, profile=profile)
    out = []
    for s, u in zip(states, actions, strict=True):
        r = f.filter(s, u)
        out.append((r.intervened, tuple(np.round(r.u_actual, 9))))
    return out


def _near_limit(dim: int, count: int, seed: int) -> tuple[list, list]:
    """States moving at 0.8–1.1× the paper's limit, 25–150 m out, and random actions."""
    rng = np.random.default_rng(seed)
    states, actions = [], []
    for _ in range(count):
        d = rng.uniform(25.0, 150.0)
        states.append(state_at_speed(dim, rng, d, (0.2 + 2 * N * d) * rng.uniform(0.8, 1.1)))
        actions.append(rng.uniform(-1.0, 1.0, size=dim))
    return states, actions


def test_between_the_two_limits_only_the_implicit_filters_act(offset_env) -> None:
    # At 60 m closing at 0.30 m/s the next state (≈ 59.7 m) is inside the paper's barrier
    # 0.2 + 2n·d ≈ 0.323 m/s but over the task's offset limit 0.2 + 2n·(d − 20) ≈ 0.282 m/s.
    dim = offset_env.unwrapped.params.dim
    s = docking_state(dim, [60.0], [-0.30])
    u = np.zeros(dim)
    assert 0.2 + 2 * N * 39.7 < 0.30 < 0.2 + 2 * N * 59.7
    for explicit, implicit in PAIRS:
        e = rta.make(explicit, offset_env).filter(s, u)
        i = rta.make(implicit, offset_env).filter(s, u)
        assert not e.intervened
        np.testing.assert_array_equal(e.u_actual, u)
        assert i.intervened and i.active_constraints == ("speed_limit",)
        # The implicit filter brakes: its action reduces the closing speed.
        assert i.u_actual[0] > 0.0


@pytest.mark.parametrize("pair", PAIRS)
def test_implicit_decisions_differ_on_many_states_with_the_offset_limit(offset_env, pair) -> None:
    dim = offset_env.unwrapped.params.dim
    states, actions = _near_limit(dim, 200, seed=5)
    e = _decisions(offset_env, pair[0], "paper", states, actions)
    i = _decisions(offset_env, pair[1], "paper", states, actions)
    differ = sum(a != b for a, b in zip(e, i, strict=True))
    # The implicit filter never lets through what the explicit one stops (it is stricter).
    assert all(b[0] for a, b in zip(e, i, strict=True) if a[0] and pair[0].endswith("simplex"))
    assert differ >= 20


@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_with_the_papers_limit_the_implicit_simplex_decides_like_the_explicit(env_name) -> None:
    # The stop-LQR backup only widens the speed margin along its trajectory (docs/rta.md), so
    # with the task's limit equal to the design barrier the backup points never bind.
    env = make_env(env_name)
    dim = env.unwrapped.params.dim
    states, actions = _near_limit(dim, 300, seed=9)
    e = _decisions(env, "explicit_simplex", "paper", states, actions)
    i = _decisions(env, "implicit_simplex", "paper", states, actions)
    assert e == i
    assert 20 <= sum(flag for flag, _ in e) <= 280  # the sample straddles the boundary


@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_act3_profile_keeps_acts_design_barrier_for_its_implicit_simplex(env_name) -> None:
    env = make_env(env_name, speed_limit_offset=20.0)
    dim = env.unwrapped.params.dim
    states, actions = _near_limit(dim, 300, seed=11)
    e = _decisions(env, "explicit_simplex", "act3", states, actions)
    i = _decisions(env, "implicit_simplex", "act3", states, actions)
    assert e == i
    task = _decisions(env, "implicit_simplex", "paper", states, actions)
    assert task != i


def test_act3_monitor_predicts_with_the_raw_desired_action(docking_env) -> None:
    # 2D, at 100 m closing at 0.25 m/s: −1 N (the clipped action) gives ≈ 0.333 m/s, under
    # ACT3's limit ≈ 0.405; the raw −3 N gives ≈ 0.5 m/s, over it. In 3D ACT3's slope is 4n
    # (limit ≈ 0.61): closing at 0.4 m/s gives ≈ 0.483 clipped and ≈ 0.65 raw.
    dim = docking_env.unwrapped.params.dim
    s = docking_state(dim, [100.0], [-0.25 if dim == 2 else -0.4])
    raw = -3.0 * np.eye(dim)[0]
    clipped = -np.eye(dim)[0]
    for name in ("explicit_simplex", "implicit_simplex"):
        act3 = rta.make(name, docking_env, profile="act3")
        assert not act3.filter(s, clipped).intervened
        flagged = act3.filter(s, raw)
        assert flagged.intervened and flagged.backup_used
        # The paper profile clips first: the raw and the clipped action decide alike.
        paper = rta.make(name, docking_env, profile="paper")
        a, b = paper.filter(s, raw), paper.filter(s, clipped)
        assert a.intervened == b.intervened
        np.testing.assert_array_equal(a.u_actual, b.u_actual)


def test_design_barrier_parameters_move_the_explicit_filters(docking_env) -> None:
    # barrier_v0 = 0.2 − 2n·20 is the offset limit's affine piece: at 60 m, 0.30 m/s the
    # explicit simplex now brakes where the default barrier lets the action through.
    dim = docking_env.unwrapped.params.dim
    s = docking_state(dim, [60.0], [-0.30])
    u = np.zeros(dim)
    assert not rta.make("explicit_simplex", docking_env).filter(s, u).intervened
    tight = rta.make("explicit_simplex", docking_env, barrier_v0=0.2 - 2 * N * 20.0)
    assert tight.filter(s, u).intervened
    slow = rta.make("explicit_asif", docking_env, barrier_slope=N)
    assert slow.filter(s, u).intervened


@pytest.mark.parametrize(
    ("name", "params", "match"),
    [
        ("implicit_simplex", {"admissible": "env"}, r"admissible must be one of \['design'"),
        ("explicit_simplex", {"admissible": "task"}, "implicit filters only"),
        ("explicit_asif", {"barrier_v0": -0.1}, "barrier_v0 must be a number >= 0"),
        ("explicit_asif", {"barrier_slope": "fast"}, "barrier_slope must be a number"),
        ("implicit_asif", {"barrier_v0": 0.1}, "with admissible 'task'"),
        ("implicit_simplex", {"horizon": 2.5}, "horizon must be"),
    ],
)
def test_bad_design_parameters_are_named(offset_env, name, params, match) -> None:
    with pytest.raises(RTAConfigError, match=match):
        rta.make(name, offset_env, **params)


def test_admissible_design_gives_the_explicit_barrier_back(offset_env) -> None:
    dim = offset_env.unwrapped.params.dim
    states, actions = _near_limit(dim, 150, seed=13)
    e = _decisions(offset_env, "explicit_simplex", "paper", states, actions)
    f = rta.make("implicit_simplex", offset_env, admissible="design")
    i = [
        (r.intervened, tuple(np.round(r.u_actual, 9)))
        for r in (f.filter(s, u) for s, u in zip(states, actions, strict=True))
    ]
    assert e == i


def test_fast_paths_agree_with_the_plain_check_against_the_task_limit(offset_env) -> None:
    dim = offset_env.unwrapped.params.dim
    f = rta.make("implicit_simplex", offset_env)
    assert f.barriers.barriers[0].h.v0 == pytest.approx(0.2 - 2 * N * 20.0)
    rng = np.random.default_rng(21)
    seen = set()
    for _ in range(300):
        d = rng.uniform(21.0, 190.0)
        s = state_at_speed(dim, rng, d, (0.2 + 2 * N * (d - 20.0)) * rng.uniform(0.7, 1.3))
        expected = f.reference_check(s)
        if f.certificate is not None and f.certificate.safe(s):
            assert expected == ()
        fast = f.fast_check(s) if f.fast_check is not None else None
        if fast is not None:
            assert fast == expected
        seen.add(expected)
    assert () in seen and ("speed_limit",) in seen
