"""The PPO peer learner's policy: a behavior-level actor network under the `Policy` interface.

    policy = PPOPolicy(actor=actor, level=ActionLevel("left_turn", "behavior"))

The actor is the multilayer perceptron an off-the-shelf PPO trains (`hybridhrl.train.ppo`
trains rejax's through the gymnax adapter and copies its weights here): hidden dense layers
with one activation, then a dense layer to one logit per behavior option. The policy reads the
adapter's observation (the env's vector clipped to [-OBS_BOUND, OBS_BOUND],
`env.levels.clip_observation`), picks the most likely option (the distribution's mode: no
sampling at evaluation) every step, and lets that option's built-in controller drive, exactly
as the behavior level of `hybridhrl.env.gymnax` does in training. Nothing here imports rejax
or flax: a PPO checkpoint loads without the `rl` extra.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from hybridhrl.agents.base import make_output
from hybridhrl.control.pid import ControllerParams
from hybridhrl.env.levels import ActionLevel, clip_observation
from hybridhrl.env.observation import observation_size

ACTIVATIONS = {"tanh": jnp.tanh, "relu": jax.nn.relu, "swish": jax.nn.swish}
AGENT = "ppo"  # the `agent` of a PPO run's config (checkpoint header, summary)


class PPOActor(eqx.Module):
    """Dense layers: kernels[i] (in_i, out_i), biases[i] (out_i,); the last gives the logits
    (num_options,). `activation` (one of ACTIVATIONS) follows every layer but the last."""

    kernels: tuple
    biases: tuple
    activation: str = eqx.field(static=True)

    def __call__(self, obs):
        x = obs
        act = ACTIVATIONS[self.activation]
        for i, (w, b) in enumerate(zip(self.kernels, self.biases, strict=True)):
            x = x @ w + b
            if i < len(self.kernels) - 1:
                x = act(x)
        return x


def actor_like(obs_size: int, hidden, activation: str, num_actions: int = 2) -> PPOActor:
    """A zero actor of the given shape (the structure a checkpoint is read into)."""
    if activation not in ACTIVATIONS:
        raise ValueError(f"activation = {activation!r} must be one of {sorted(ACTIVATIONS)}")
    sizes = (int(obs_size), *(int(h) for h in hidden), int(num_actions))
    pairs = zip(sizes[:-1], sizes[1:], strict=True)
    return PPOActor(kernels=tuple(jnp.zeros((a, b)) for a, b in pairs),
                    biases=tuple(jnp.zeros((b,)) for b in sizes[1:]), activation=activation)


class PPOPolicy(eqx.Module):
    """Greedy behavior-level policy of a PPO actor: every step the most likely option, driven
    by its controller (`level.decode`). No policy state."""

    actor: PPOActor
    level: ActionLevel = eqx.field(static=True)
    name: str = eqx.field(static=True, default=AGENT)
    observation: str = eqx.field(static=True, default="paper")

    def init(self, key, obs, env_state, env_params):
        del key, obs, env_state, env_params
        return ()

    def act(self, key, policy_state, obs, env_state, env_params):
        del key
        option = jnp.argmax(self.actor(clip_observation(obs))).astype(jnp.int32)
        action, option = self.level.decode(option, env_state, env_params)
        return make_output(action, option), policy_state


def network_of(config: dict) -> tuple[tuple[int, ...], str]:
    """(hidden sizes, activation) of a PPO config dict (a checkpoint header's)."""
    net = config["network"]
    return tuple(int(h) for h in net["hidden"]), str(net["activation"])


def policy_like(config: dict):
    """The stacked actors (leaves (S, ...)) a PPO policy checkpoint of `config` holds."""
    hidden, activation = network_of(config)
    one = actor_like(observation_size(config["observation"]), hidden, activation)
    seeds = int(config["num_seeds"])
    return jax.tree_util.tree_map(lambda x: jnp.zeros((seeds, *x.shape), x.dtype), one)


def policy_of(config: dict, actor: PPOActor) -> PPOPolicy:
    """The greedy policy of one seed's actor under the run's `config`."""
    level = ActionLevel(config["scenario"], "behavior", ctrl=ControllerParams())
    return PPOPolicy(actor=actor, level=level, observation=config["observation"])
