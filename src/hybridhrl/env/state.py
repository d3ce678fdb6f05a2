"""The environment state pytree."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from hybridhrl.scenarios.base import Task
from hybridhrl.sim.bicycle import EgoState
from hybridhrl.sim.vehicles import Vehicles


class EnvState(eqx.Module):
    """Everything that changes during an episode (one scene; batch with vmap)."""

    ego: EgoState
    vehicles: Vehicles
    task: Task
    step: jnp.ndarray  # int32, steps taken in this episode
    wait_time: jnp.ndarray  # total time the ego spent below `wait_speed` [s]
    # The ego's poses before this state, (EGO_HISTORY_STEPS, 4) rows of (x, y, heading,
    # speed), row k = k + 1 steps ago: background drivers perceive the ego one reaction time
    # late (hybridhrl.sim.drivers).
    ego_history: jnp.ndarray
