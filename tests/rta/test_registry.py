"""Building filters by name; bad names, profiles, parameters and inputs."""

from __future__ import annotations

import numpy as np
import pytest

from rta_ablation import rta
from rta_ablation.envs import InvalidActionError, make_env


@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
@pytest.mark.parametrize("profile", rta.PROFILES)
@pytest.mark.parametrize("name", rta.FILTER_NAMES)
def test_every_docking_filter_builds_from_an_id_or_an_instance(env_name, profile, name) -> None:
    by_id = rta.make(name, env_name, profile=profile)
    by_env = rta.make(name, make_env(env_name), profile=profile)
    assert isinstance(by_id, rta.RTAFilter) and by_id.name == by_env.name == name


def test_act3_profile_values() -> None:
    p2, p3 = rta.docking_profile("act3", 2), rta.docking_profile("act3", 3)
    assert (p2.slope_factor, p3.slope_factor) == (1.0, 2.0)
    assert (p2.alpha_speed.linear, p2.alpha_speed.cubic) == (0.01, 0.1)
    assert (p3.alpha_speed.linear, p3.alpha_speed.cubic) == (0.05, 0.005)
    f = rta.make("explicit_simplex", "docking3d", profile="act3")
    speed = f.barriers.barriers[0].h
    assert speed.slope == pytest.approx(4 * 0.001027)
    assert (speed.delta, speed.offset) == (1e-5, 1e-4)
    assert f.model.discretization == "zoh"
    assert rta.make("explicit_simplex", "docking3d").model.discretization == "euler"


def test_unknown_filter_lists_the_valid_ones() -> None:
    with pytest.raises(rta.RTAConfigError, match=r"valid filters: .*explicit_simplex"):
        rta.make("simplex", "docking2d")


def test_unknown_profile_lists_the_valid_ones() -> None:
    with pytest.raises(rta.RTAConfigError, match=r"valid profiles: \['paper', 'act3'\]"):
        rta.make("explicit_asif", "docking2d", profile="mine")


@pytest.mark.parametrize("profile", rta.PROFILES)
@pytest.mark.parametrize("name", rta.FILTER_NAMES)
def test_every_pendulum_filter_builds(profile, name) -> None:
    f = rta.make(name, "pendulum", profile=profile)
    assert isinstance(f, rta.RTAFilter) and f.name == name


def test_a_docking_parameter_on_the_pendulum_is_named_with_the_valid_ones() -> None:
    with pytest.raises(
        rta.RTAConfigError,
        match=r"unknown parameter\(s\) \['lqr_q'\] for filter 'explicit_asif'; valid: "
        r"\['barrier', 'damping', 'eta', 'gain', 'on_infeasible'\]",
    ):
        rta.make("explicit_asif", "pendulum", lqr_q=0.1)


def test_bad_on_infeasible_is_named() -> None:
    with pytest.raises(rta.RTAConfigError, match="on_infeasible must be one of"):
        rta.make("explicit_asif", "docking2d", on_infeasible="ignore")


@pytest.mark.parametrize("name", rta.FILTER_NAMES)
def test_bad_inputs_raise_a_clear_error(name: str) -> None:
    f = rta.make(name, "docking2d")
    good_state = np.array([100.0, 0.0, 0.0, 0.0])
    with pytest.raises(InvalidActionError, match="NaN or inf"):
        f.filter(good_state, np.array([np.nan, 0.0]))
    with pytest.raises(InvalidActionError, match="state contains NaN or inf"):
        f.filter(np.array([np.inf, 0.0, 0.0, 0.0]), np.zeros(2))
    with pytest.raises(InvalidActionError, match=r"u_desired must have shape \(2,\)"):
        f.filter(good_state, np.zeros(3))
    with pytest.raises(InvalidActionError, match=r"state must have shape \(4,\)"):
        f.filter(np.zeros(6), np.zeros(2))


def test_user_filters_join_the_registry() -> None:
    class Passthrough:
        name = "passthrough_test"

        def __init__(self, env, profile):
            self.env = env

        def filter(self, state, u_desired):
            return rta.RTAResult(np.asarray(u_desired, dtype=float), False)

        def reset(self) -> None:
            pass

        def backup(self, state):
            return np.zeros(2)

    rta.register("passthrough_test", Passthrough, overwrite=True)
    assert "passthrough_test" in rta.available_filters()
    assert isinstance(rta.make("passthrough_test", "docking2d"), Passthrough)
    with pytest.raises(rta.RTAConfigError, match="already registered"):
        rta.register("explicit_asif", Passthrough)


def test_a_filter_factory_is_named_by_reference_and_its_product_checked() -> None:
    from tests import user_code_example as user

    env = user.make_env()
    built = rta.make(f"{user.__name__}:braking_simplex", env, limit=0.5)
    assert isinstance(built, rta.RTAFilter) and built.limit == 0.5
    rta.check_filter(f"{user.__name__}:braking_simplex")
    rta.register("not_a_filter_test", lambda env, profile: object(), overwrite=True)
    with pytest.raises(rta.RTAConfigError, match="built a object, which lacks name, filter, reset"):
        rta.make("not_a_filter_test", env)
    with pytest.raises(rta.RTAConfigError, match=r"or a filter factory package.module:attr"):
        rta.check_filter("half_thrust")
