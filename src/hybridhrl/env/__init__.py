"""Functional environment over the simulator: reset/step, observation, events, reward."""

from hybridhrl.env.env import ACTION_SIZE, IntersectionEnv, layout_of, make_env
from hybridhrl.env.params import EnvConfig, EnvParams, default_params, replace_params
from hybridhrl.env.state import EnvState
from hybridhrl.env.wrappers import AutoReset

__all__ = [
    "ACTION_SIZE",
    "AutoReset",
    "EnvConfig",
    "EnvParams",
    "EnvState",
    "IntersectionEnv",
    "default_params",
    "layout_of",
    "make_env",
    "replace_params",
]
