"""The peer learners' policy: a behavior-level network under the `Policy` interface.

    policy = PPOPolicy(actor=actor, level=ActionLevel("left_turn", "behavior"))

The network is the multilayer perceptron an off-the-shelf learner trains (`hybridhrl.train.ppo`
and `train.pqn` train rejax's PPO and PQN through the gymnax adapter and copy their weights
here): hidden dense layers, each followed by a LayerNorm where the learner has one (PQN) and
one activation, then a dense layer to one score per behavior option (PPO's logits, PQN's
Q-values). The policy reads the adapter's observation (the env's vector clipped to
[-OBS_BOUND, OBS_BOUND], `env.levels.clip_observation`), picks the option of the highest score
every step (PPO: the distribution's mode, no sampling at evaluation; PQN: the greedy option)
and lets that option's built-in controller drive, exactly as the behavior level of
`hybridhrl.env.gymnax` does in training. Nothing here imports rejax or flax: a peer run's
checkpoint loads without the `rl` extra.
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
LAYER_NORM_EPS = 1e-6  # flax.linen.LayerNorm's epsilon (rejax PQN's layers)


class PPOActor(eqx.Module):
    """Dense layers: kernels[i] (in_i, out_i), biases[i] (out_i,); the last gives the scores
    (num_options,). `activation` (one of ACTIVATIONS) follows every layer but the last, after
    that layer's LayerNorm where `norms` has them: norms[i] = (scale (out_i,), bias (out_i,))
    for each hidden layer, or () for none."""

    kernels: tuple
    biases: tuple
    activation: str = eqx.field(static=True)
    norms: tuple = ()

    def __call__(self, obs):
        x = obs
        act = ACTIVATIONS[self.activation]
        for i, (w, b) in enumerate(zip(self.kernels, self.biases, strict=True)):
            x = x @ w + b
            if i < len(self.kernels) - 1:
                if self.norms:
                    x = layer_norm(x, *self.norms[i])
                x = act(x)
        return x


def layer_norm(x, scale, bias):
    """LayerNorm over the last axis, as flax.linen.LayerNorm computes it."""
    mean = jnp.mean(x, axis=-1, keepdims=True)
    var = jnp.maximum(jnp.mean(jnp.square(x), axis=-1, keepdims=True) - jnp.square(mean), 0.0)
    return (x - mean) * jax.lax.rsqrt(var + LAYER_NORM_EPS) * scale + bias


def actor_like(obs_size: int, hidden, activation: str, num_actions: int = 2,
               layer_norm: bool = False) -> PPOActor:
    """A zero actor of the given shape (the structure a checkpoint is read into)."""
    if activation not in ACTIVATIONS:
        raise ValueError(f"activation = {activation!r} must be one of {sorted(ACTIVATIONS)}")
    sizes = (int(obs_size), *(int(h) for h in hidden), int(num_actions))
    pairs = zip(sizes[:-1], sizes[1:], strict=True)
    norms = tuple((jnp.zeros((h,)), jnp.zeros((h,))) for h in sizes[1:-1]) if layer_norm else ()
    return PPOActor(kernels=tuple(jnp.zeros((a, b)) for a, b in pairs),
                    biases=tuple(jnp.zeros((b,)) for b in sizes[1:]), activation=activation,
                    norms=norms)


class PPOPolicy(eqx.Module):
    """Greedy behavior-level policy of a peer learner's network: every step the option of the
    highest score, driven by its controller (`level.decode`). No policy state."""

    actor: PPOActor
    level: ActionLevel = eqx.field(static=True)
    name: str = eqx.field(static=True, default="ppo")
    observation: str = eqx.field(static=True, default="paper")

    def init(self, key, obs, env_state, env_params):
        del key, obs, env_state, env_params
        return ()

    def act(self, key, policy_state, obs, env_state, env_params):
        del key
        option = jnp.argmax(self.actor(clip_observation(obs))).astype(jnp.int32)
        action, option = self.level.decode(option, env_state, env_params)
        return make_output(action, option), policy_state


def network_of(config: dict) -> tuple[tuple[int, ...], str, bool]:
    """(hidden sizes, activation, layer norm) of a peer run's config dict (a checkpoint
    header's)."""
    net = config["network"]
    return (tuple(int(h) for h in net["hidden"]), str(net["activation"]),
            bool(net.get("layer_norm", False)))


def policy_like(config: dict):
    """The stacked actors (leaves (S, ...)) a peer run's policy checkpoint of `config` holds."""
    hidden, activation, norm = network_of(config)
    seeds = int(config["num_seeds"])

    def stacked():  # traced only: reading a checkpoint compiles nothing
        one = actor_like(observation_size(config["observation"]), hidden, activation,
                         layer_norm=norm)
        return jax.tree_util.tree_map(lambda x: jnp.zeros((seeds, *x.shape), x.dtype), one)

    return eqx.filter_eval_shape(stacked)


def policy_of(config: dict, actor: PPOActor) -> PPOPolicy:
    """The greedy policy of one seed's actor under the run's `config`."""
    level = ActionLevel(config["scenario"], "behavior", ctrl=ControllerParams())
    return PPOPolicy(actor=actor, level=level, name=config["agent"],
                     observation=config["observation"])
