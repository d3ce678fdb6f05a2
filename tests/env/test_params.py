"""Bad input fails at construction with a ValueError naming the field and the allowed range."""

from __future__ import annotations

import jax.numpy as jnp
import pytest

from hybridhrl import EnvConfig, EnvParams, IntersectionEnv, default_params, replace_params
from hybridhrl.env.params import param_names
from hybridhrl.scenarios import SceneParams, get_scenario


@pytest.mark.parametrize("field, value, match", [
    ("dt", 0.0, r"EnvParams\.dt = 0\.0 is out of range; allowed \(0\.0, 1\.0\]"),
    ("dt", -0.1, r"EnvParams\.dt .*allowed \(0\.0"),
    ("lane_width", 0.0, r"EnvParams\.lane_width .*allowed \(0\.0, 10\.0\]"),
    ("lane_width", -3.5, r"EnvParams\.lane_width"),
    ("max_steps", 0, r"EnvParams\.max_steps"),
    ("stuck_limit", 0.0, r"EnvParams\.stuck_limit"),
])
def test_invalid_env_params_raise(field, value, match):
    with pytest.raises(ValueError, match=match):
        EnvParams(**{field: value})
    with pytest.raises(ValueError, match=match):
        default_params("left_turn", **{field: value})


def test_negative_density_raises_naming_the_field():
    with pytest.raises(ValueError, match=r"SceneParams\.density = -1.* allowed \[0\.0, inf\]"):
        default_params("left_turn", density=-1)
    with pytest.raises(ValueError, match=r"SceneParams\.density"):
        SceneParams(density=-0.5)
    with pytest.raises(ValueError, match=r"SceneParams\.density"):
        replace_params(default_params("go_straight"), density=jnp.array([10.0, -1.0]))


@pytest.mark.parametrize("field, value", [
    ("turn_left_prob", 1.5), ("max_accel", -1.0), ("ns_green", 0.0), ("max_steer", 3.0),
    ("success_reward", -1.0), ("vehicle_width", 5.0),
])
def test_nested_fields_are_checked(field, value):
    with pytest.raises(ValueError, match=field):
        default_params("left_turn", **{field: value})


def test_unknown_field_raises_and_lists_the_known_ones():
    with pytest.raises(ValueError, match=r"EnvParams has no field 'densty'; known fields"):
        replace_params(default_params(), densty=10.0)
    with pytest.raises(ValueError, match="no field"):
        default_params("go_straight", not_a_field=1)


@pytest.mark.parametrize("kwargs, match", [
    ({"max_vehicles": 0}, r"EnvConfig\.max_vehicles = 0 is out of range; allowed \[2, 64\]"),
    ({"max_vehicles": 65}, r"EnvConfig\.max_vehicles"),
    ({"max_vehicles": 3.5}, r"EnvConfig\.max_vehicles .*integer"),
    ({"scenario": "roundabout"}, r"EnvConfig\.scenario = 'roundabout' is not allowed; choose"),
    ({"observation": "pixels"}, r"EnvConfig\.observation"),
])
def test_invalid_config_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        EnvConfig(**kwargs)
    with pytest.raises(ValueError, match=match):
        IntersectionEnv(**kwargs)


def test_unknown_scenario_everywhere():
    for make in (lambda: IntersectionEnv("roundabout"), lambda: default_params("roundabout"),
                 lambda: get_scenario("roundabout")):
        with pytest.raises(ValueError, match="left_turn"):
            make()


def test_dashes_are_accepted_and_defaults_valid():
    assert EnvConfig(scenario="left-turn").scenario == "left_turn"
    assert IntersectionEnv("go-straight").config.scenario == "go_straight"
    p = default_params("go_straight", density=25.0, dt=0.05)
    assert p.scene.density == 25.0 and p.dt == 0.05
    # Scenario defaults are applied; unrelated fields keep the global defaults.
    assert p.scene.ego_distance_max == 40.0 and p.lane_width == 3.5


def test_every_flat_name_round_trips():
    p = default_params()
    names = param_names(p)
    assert {"density", "dt", "max_accel", "ns_green", "success_reward", "leave_after"} <= set(names)
    p2 = replace_params(p, leave_after=40.0, wheelbase=2.8, **{"idm.max_accel": 2.0})
    assert p2.traffic.idm.max_accel == 2.0 and p2.traffic.leave_after == 40.0
    assert p2.ego.wheelbase == 2.8 and p2.ego.max_accel == p.ego.max_accel
    assert p.traffic.idm.max_accel == 1.25  # the original is untouched
    # A bare name shared by two groups means the first (the ego's); qualified names pick.
    p3 = replace_params(p, max_accel=4.0, **{"scene.density": 12.0})
    assert p3.ego.max_accel == 4.0 and p3.traffic.idm.max_accel == 1.25
    assert p3.scene.density == 12.0
    with pytest.raises(ValueError, match="twice"):
        replace_params(p, density=1.0, **{"scene.density": 2.0})
