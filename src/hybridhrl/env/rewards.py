"""Rewards from a step's events and signals: the scalar default reward and the per-layer hybrid
reward (paper Algorithm 3), and the outcome names both use.

Options are indexed alike in both scenarios (`hybridhrl.control.options`): 0 = the
conservative option (WAIT in the left turn, FOLLOW in go straight), 1 = the proactive option
(GO, LANE_CHANGE).

Credit assignment of the hybrid reward (DESIGN.md §4), pinned down by tests/env/test_rewards.py:

  event                           active option        layer penalized
  collision, forced brake         proactive            behavior
  collision, forced brake         conservative         throttle
  timeout                         conservative         behavior
  timeout                         proactive            throttle
  off-road, lane-centre deviation any                  steering
  longitudinal jerk over limit    any                  throttle
  lateral jerk over limit         any                  steering
  unsafe (min TTC below limit)    any                  behavior   (our choice; the paper's
                                                                   "unsafe penalty" is a
                                                                   decision-level signal)
  time penalty                    any                  every layer
  success                         any                  every layer rewarded

The three-layer agent's trajectory layer receives every action-layer term once
(`trajectory_reward`), so the throttle and steering columns stay comparable across agents.
"""

from __future__ import annotations

import jax.numpy as jnp

from hybridhrl.control.options import PROACTIVE

# How an episode ends, in precedence order (collision over off-road over success; the rest
# is a timeout). The index of a name is its outcome code in evaluation records.
OUTCOMES = ("success", "collision", "off_road", "timeout")
SUCCESS, COLLISION, OFF_ROAD, TIMEOUT = range(4)
LAYERS = ("behavior", "throttle", "steering")


def step_penalties(info, w):
    """Per-step shaping terms (all >= 0), each a scalar: time, jerk_long, jerk_lat, lane,
    unsafe, forced_brake."""
    return {
        "time": jnp.asarray(w.time_penalty, jnp.float32),
        "jerk_long": w.jerk_penalty * (jnp.abs(info.jerk_long) > w.jerk_limit),
        "jerk_lat": w.jerk_penalty * (jnp.abs(info.jerk_lat) > w.jerk_limit),
        "lane": w.lane_deviation_penalty * info.lane_deviation,
        "unsafe": w.unsafe_penalty * (info.min_ttc < w.unsafe_ttc),
        "forced_brake": w.forced_brake_penalty * info.forced_brake,
    }


def default_reward(info, w):
    """The scalar reward a flat agent sees: success bonus minus failure penalties minus all
    shaping terms."""
    shaping = sum(step_penalties(info, w).values())
    terminal = (
        w.success_reward * info.success
        - w.collision_penalty * info.collision
        - w.off_road_penalty * info.off_road
        - w.timeout_penalty * info.timeout
    )
    return (terminal - shaping).astype(jnp.float32)


def reward_terms(info, option, w):
    """Every signed reward term of the hybrid reward with the layer it is credited to.

    Args:
      info: the env's `StepInfo`, fields of shape (...).
      option: int option index (0 conservative, 1 proactive), shape (...).
      w: `RewardParams`.

    Returns:
      dict layer -> dict term name -> signed value (negative for penalties), shape (...).
    """
    proactive = jnp.asarray(option) == PROACTIVE
    f = lambda flag: jnp.asarray(flag, jnp.float32)  # noqa: E731
    shaping = step_penalties(info, w)
    collision = w.collision_penalty * f(info.collision)
    timeout = w.timeout_penalty * f(info.timeout)
    success = w.success_reward * f(info.success)
    zero = jnp.zeros_like(collision * f(proactive))
    return {
        "behavior": {
            "time": -shaping["time"] + zero,
            "success": success + zero,
            "collision": jnp.where(proactive, -collision, 0.0),
            "forced_brake": jnp.where(proactive, -shaping["forced_brake"], 0.0),
            "timeout": jnp.where(proactive, 0.0, -timeout),
            "unsafe": -shaping["unsafe"] + zero,
        },
        "throttle": {
            "time": -shaping["time"] + zero,
            "success": success + zero,
            "collision": jnp.where(proactive, 0.0, -collision),
            "forced_brake": jnp.where(proactive, 0.0, -shaping["forced_brake"]),
            "timeout": jnp.where(proactive, -timeout, 0.0),
            "jerk": -shaping["jerk_long"] + zero,
        },
        "steering": {
            "time": -shaping["time"] + zero,
            "success": success + zero,
            "off_road": -w.off_road_penalty * f(info.off_road) + zero,
            "lane": -shaping["lane"] + zero,
            "jerk": -shaping["jerk_lat"] + zero,
        },
    }


def hybrid_reward(info, option, w):
    """Per-layer rewards: dict with 'behavior', 'throttle', 'steering', each shape (...)."""
    terms = reward_terms(info, option, w)
    return {layer: sum(parts.values()) for layer, parts in terms.items()}


def trajectory_reward(info, option, w):
    """Reward of the three-layer agent's trajectory layer: every action-layer term once."""
    terms = reward_terms(info, option, w)
    action_terms = {**terms["throttle"], **{f"s_{k}": v for k, v in terms["steering"].items()
                                             if k not in ("time", "success")}}
    return sum(action_terms.values())
