"""Hybrid reward mechanism (paper Algorithm 3): events + active option -> one reward per layer.

Options are indexed the same way in both scenarios (see `hybridhrl.agents.options`):
  0 = the conservative option (WAIT in the left turn, FOLLOW in go straight),
  1 = the proactive option (GO, LANE_CHANGE).

Credit assignment (DESIGN.md §4), pinned down by tests/train/test_hybrid_reward.py:

  event                           active option        layer penalized
  collision                       proactive            behavior (and throttle, scaled by
                                                       `proactive_collision_share`, 0 by
                                                       default)
  collision                       conservative         throttle (and behavior, scaled by
                                                       `conservative_collision_share`, 0 by
                                                       default)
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

from hybridhrl.env.reward import step_penalties

CONSERVATIVE, PROACTIVE = 0, 1
LAYERS = ("behavior", "throttle", "steering")


def reward_terms(info, option, w):
    """Every signed reward term with the layer it is credited to.

    Args:
      info: the env's step info (event flags and signals), scalars or arrays of shape (...).
      option: int option index (0 conservative, 1 proactive), shape (...).
      w: `RewardParams`.

    Returns:
      dict layer -> dict term name -> signed value (negative for penalties), shape (...).
    """
    proactive = jnp.asarray(option) == PROACTIVE
    f = lambda flag: jnp.asarray(flag, jnp.float32)  # noqa: E731
    shaping = step_penalties(info, w)
    collision = w.collision_penalty * f(info["collision"])
    timeout = w.timeout_penalty * f(info["timeout"])
    success = w.success_reward * f(info["success"])
    zero = jnp.zeros_like(collision * f(proactive))
    return {
        "behavior": {
            "time": -shaping["time"] + zero,
            "success": success + zero,
            "collision": jnp.where(proactive, -collision,
                                   -w.conservative_collision_share * collision),
            "timeout": jnp.where(proactive, 0.0, -timeout),
            "unsafe": -shaping["unsafe"] + zero,
        },
        "throttle": {
            "time": -shaping["time"] + zero,
            "success": success + zero,
            "collision": jnp.where(proactive, -w.proactive_collision_share * collision,
                                   -collision),
            "timeout": jnp.where(proactive, -timeout, 0.0),
            "jerk": -shaping["jerk_long"] + zero,
        },
        "steering": {
            "time": -shaping["time"] + zero,
            "success": success + zero,
            "off_road": -w.off_road_penalty * f(info["off_road"]) + zero,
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
