"""Config validation and the named presets."""

from __future__ import annotations

import pytest

from hybridhrl.train.config import PRESETS, TrainConfig, from_dict, load_preset


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("scenario", ["left_turn", "go-straight"])
def test_presets_load_for_every_agent(name, scenario):
    for agent in ("hybrid2", "hybrid3", "ddqn", "hybrid2-noheur"):
        c = load_preset(name, scenario, agent)
        assert c.agent == agent and c.scenario == scenario.replace("-", "_")
        assert from_dict(c.to_dict()) == c  # JSON round trip (checkpoint headers)


def test_bad_values_name_the_field():
    with pytest.raises(ValueError, match="TrainConfig.agent"):
        TrainConfig(agent="ppo")
    with pytest.raises(ValueError, match="TrainConfig.num_envs"):
        TrainConfig(num_envs=0)
    with pytest.raises(ValueError, match="ExplorationConfig.reading"):
        TrainConfig(exploration={"reading": "paper_maybe"})
    with pytest.raises(ValueError, match="ExplorationConfig.eta"):
        TrainConfig(exploration={"eta": 1.5})
    with pytest.raises(ValueError, match="TrainConfig.stopping_rule"):
        TrainConfig(stopping_rule="yes")
    with pytest.raises(ValueError, match="TrainConfig.learning_rate = 'abc' must be a number"):
        TrainConfig(learning_rate="abc")
    with pytest.raises(ValueError, match="no field 'lr'"):
        from_dict({"lr": 0.1})
    with pytest.raises(ValueError, match="preset"):
        load_preset("huge")
    with pytest.raises(ValueError, match="TrainConfig.option_sequence = 3 must divide "
                                         "batch_size = 128"):
        TrainConfig(batch_size=128, option_sequence=3)
    with pytest.raises(ValueError, match="TrainConfig.option_lambda = 0.9 needs "
                                         "option_sequence > 1"):
        TrainConfig(option_lambda=0.9)
    with pytest.raises(ValueError, match="TrainConfig.option_lambda"):
        TrainConfig(option_lambda=1.5, option_sequence=4)
    with pytest.raises(ValueError, match="NetworkConfig.lookahead_mode"):
        TrainConfig(network={"lookahead_mode": "far"})
    with pytest.raises(ValueError, match="NetworkConfig.waypoints_on_road = 1 must be true"):
        TrainConfig(network={"waypoints_on_road": 1})


def test_overrides_merge_nested():
    c = load_preset("smoke", "left_turn", "hybrid2", exploration={"eta": 0.9}, num_envs=3)
    assert c.exploration.eta == 0.9 and c.num_envs == 3
    assert c.exploration.period_episodes == load_preset("smoke").exploration.period_episodes
    assert hash(c) == hash(from_dict(c.to_dict()))


def test_preset_base_merges_under_it(tmp_path):
    child = tmp_path / "child.json"
    child.write_text('{"base": "paper", "_doc": "x", "batch_size": 64,'
                     ' "per_scenario": {"left_turn": {"env_overrides": {"density": 50}}}}')
    base, c = load_preset("paper"), load_preset(str(child))
    assert c.batch_size == 64
    assert c.env_overrides == {**base.env_overrides, "density": 50}
    assert c.total_steps == base.total_steps  # kept from the base's per_scenario block
    assert c.replace(batch_size=base.batch_size, env_overrides=base.env_overrides) == base


def test_preset_base_relative_path_cycle_and_bad_value(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(f'{{"base": "{b}"}}')
    b.write_text(f'{{"base": "{a}"}}')
    with pytest.raises(ValueError, match="comes back to itself"):
        load_preset(str(a))
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "c.json").write_text('{"base": "../d.json", "batch_size": 32}')
    (tmp_path / "d.json").write_text('{"base": "smoke", "batch_size": 16, "num_envs": 3}')
    c = load_preset(str(tmp_path / "sub" / "c.json"))  # relative to the file, not the cwd
    assert (c.batch_size, c.num_envs) == (32, 3)
    a.write_text('{"base": 3}')
    with pytest.raises(ValueError, match="base = 3"):
        load_preset(str(a))


def test_per_agent_block_inside_a_scenario_applies_there_alone(tmp_path):
    path = tmp_path / "p.json"
    path.write_text('{"base": "paper-conflict", "per_scenario": {"left_turn":'
                    ' {"per_agent": {"hybrid2": {"replay_capacity": 1280000}}}}}')

    def diff(scenario, agent):
        a, b = load_preset("paper", scenario, agent), load_preset(str(path), scenario, agent)
        return {k: v for k, v in b.to_dict().items() if a.to_dict()[k] != v}
    assert diff("left_turn", "hybrid2") == {"observation": "conflict",
                                            "replay_capacity": 1_280_000}
    for scenario, agent in (("left_turn", "hybrid3"), ("go_straight", "hybrid2")):
        assert diff(scenario, agent) == {"observation": "conflict"}


@pytest.mark.parametrize("name", PRESETS)
def test_presets_are_package_data(name):
    """Inside the package (pyproject's package-data), so a non-editable install has them."""
    from pathlib import Path

    import hybridhrl
    from hybridhrl.train.config import preset_path

    package = Path(hybridhrl.__file__).resolve().parent
    assert preset_path(name) == package / "configs" / f"{name}.json"


def test_ensemble_size_must_divide_the_seeds():
    with pytest.raises(ValueError, match="TrainConfig.ensemble_size = 2 must divide num_seeds"):
        TrainConfig(num_seeds=3, ensemble_size=2)
    assert TrainConfig(num_seeds=6, ensemble_size=3).ensemble_size == 3


def test_paper_ensemble_is_paper_conflict_timed_with_four_snapshots():
    for scenario in ("left_turn", "go_straight"):
        a, b = load_preset("paper-conflict", scenario), load_preset("paper-ensemble", scenario)
        assert (b.snapshot_ensemble, b.observation, b.eval_every) == (4, "conflict_time", 2)
        assert b.replace(snapshot_ensemble=1, observation="conflict",
                         eval_every=a.eval_every) == a
        assert b.num_evaluations == b.total_steps // (b.chunk_steps * 2) >= 4


def test_paper_lambda_departs_from_paper_only_where_it_measured_better():
    """Each departure of `paper-lambda` lands on the agent it was measured on."""
    gs3, gs2 = (load_preset("paper-lambda", "go_straight", a) for a in ("hybrid3", "hybrid2"))
    assert (gs3.observation, gs2.observation) == ("task_lanes", "paper")
    assert gs3.network.waypoints_on_road and gs3.network.lookahead_mode == "controller"
    assert (gs3.network.waypoint_margin, gs2.network.waypoint_margin) == (0.5, 0.0)
    assert (gs3.network.option_margin, gs2.network.option_margin) == (0.25, 0.0)
    assert (gs3.option_sequence, gs3.option_lambda) == (8, 0.9)
    lt2, lt3 = (load_preset("paper-lambda", "left_turn", a) for a in ("hybrid2", "hybrid3"))
    assert (lt2.observation, lt3.observation) == ("conflict_time", "paper")
    assert lt3.network.waypoint_margin == 0.0  # it costs the left turn
    assert lt2.option_sequence == load_preset("paper", "left_turn").option_sequence
    assert lt2.replace(observation="paper") == load_preset("paper", "left_turn", "hybrid2")


def test_removed_options_load_when_inert_and_are_refused_otherwise():
    """A config written before the options were removed (e.g. a checkpoint header) loads
    when they were at their inert values; an active one is refused by name."""
    old = {**load_preset("smoke").to_dict(), "lr_end_factor": 1.0, "target_tau": 0.0,
           "policy_ema": 0.0, "grad_clip": 0.0, "demo_margin_weight": 0.0, "demo_margin": 0.8,
           "commit_rule": False}
    assert from_dict(old) == load_preset("smoke")
    for name, value in (("target_tau", 0.5), ("commit_rule", True), ("policy_ema", 0.1)):
        with pytest.raises(ValueError, match=f"TrainConfig.{name} = .* was removed"):
            from_dict({**old, name: value})


def test_a_boolean_world_field_takes_true_or_false_only():
    c = TrainConfig(env_overrides={"forced_brake_is_collision": True})
    assert c.env_params().forced_brake_is_collision is True
    for bad in (1, 0.0, "yes"):
        with pytest.raises(ValueError, match=r"forced_brake_is_collision.*must be true or false"):
            TrainConfig(env_overrides={"forced_brake_is_collision": bad})
    with pytest.raises(ValueError, match="density"):
        TrainConfig(env_overrides={"density": True})


def test_validation_world_counts_forced_brakes_apart_and_uses_the_default_reward():
    from hybridhrl.train.loop import eval_params_of

    c = TrainConfig(env_overrides={"forced_brake_is_collision": True, "density": 12.0,
                                   "lane_deviation_penalty": 1.0})
    ev = eval_params_of(c, c.env_params())
    assert ev.forced_brake_is_collision is False
    assert float(ev.scene.density) == 12.0  # the training world's traffic is kept
    assert ev.reward == TrainConfig().env_params().reward


def test_a_waypoint_margin_needs_the_options_own_waypoint():
    from hybridhrl.train.config import NetworkConfig

    assert NetworkConfig(waypoint_margin=0.3).waypoint_margin == 0.3
    with pytest.raises(ValueError, match="NetworkConfig.waypoint_margin"):
        NetworkConfig(waypoint_margin=0.3, lateral_offsets=(-1.0, 1.0))
    with pytest.raises(ValueError, match="NetworkConfig.waypoint_margin"):
        NetworkConfig(waypoint_margin=-0.1)
    assert NetworkConfig(option_margin=0.25).option_margin == 0.25  # any option set holds it
    with pytest.raises(ValueError, match="NetworkConfig.option_margin"):
        NetworkConfig(option_margin=-0.1)


def test_commit_is_a_left_turn_boolean():
    assert TrainConfig(network={"commit": True}).network.commit
    with pytest.raises(ValueError, match="network.commit = true applies to the left turn"):
        TrainConfig(scenario="go_straight", network={"commit": True})
    with pytest.raises(ValueError, match="network.commit = true needs the behavior options"):
        TrainConfig(agent="ddqn", network={"commit": True})
    with pytest.raises(ValueError, match="NetworkConfig.commit"):
        TrainConfig(network={"commit": "yes"})
