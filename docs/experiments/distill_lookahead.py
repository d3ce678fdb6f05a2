"""Can an observation carry the look-ahead planner's left-turn decision? (docs/experiments.md,
"Distilling the look-ahead's GO into the agent's observation").

The look-ahead planner (`agents.lookahead`, 16 sampled futures per decision on the privileged
world) decides WAIT or GO every 0.5 s and commits to GO once the share of its futures that fail
is 0. This script fits an MLP (128-128, sigmoid output) to that risk over an observation, by
supervised learning with soft labels (binary cross-entropy), and drives a *student* that is
the look-ahead in every respect (its comfort controllers, its commit, its hard stop) but the
decision: it commits when the predicted risk is at most tau, tau chosen on the 200 tuning
cases, scored on the 500 test cases. Labels come at every decision before the commit of the
teacher's own episodes (500 training cases), then of the student's (DAgger: 200 cases and at
most 6,000 decisions per iteration, labelled by the teacher). With --no-commit the student
re-decides at every decision (GO while the predicted risk is at most tau, else WAIT) and its
rounds label every decision state. A supervised learner with 16 futures'
outcomes at every decision state has far more signal than an RL learner's one return per
chosen GO: what it cannot reach, that observation and decision structure do not carry.

    python docs/experiments/distill_lookahead.py --observation conflict_time [--iterations 4]
    python docs/experiments/distill_lookahead.py --observation full --iterations 0   # data scaling

Observations: the env's modes (paper, conflict_time, ...) or `full`: the ego's 6 paper
features and every car slot (present, dx, dy, cos and sin of heading, speed, acceleration),
nearest first. The teacher's labelled states are cached in --cache (about 15 minutes of two
cores to make; every observation reuses them).
"""

from __future__ import annotations

import argparse
import os
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from hybridhrl.agents.lookahead import LookaheadPlanner
from hybridhrl.env.env import IntersectionEnv
from hybridhrl.env.params import default_params
from hybridhrl.evaluate.metrics import summarize
from hybridhrl.evaluate.rollout import case_keys, rollout
from hybridhrl.evaluate.seeds import TUNE_SEED
from hybridhrl.scenarios.base import layout_of
from hybridhrl.sim.vehicles import vehicle_poses
from hybridhrl.train import distill

TAUS = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)  # commit thresholds on the predicted risk
DAGGER_EPISODES, DAGGER_MAX = 200, 6000
SHOWN = ("success", "collision", "forced_brake", "safe_success", "comfortable")


def parse_args():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--observation", default="conflict_time",
                   help="an env observation mode, or 'full' (every car slot)")
    p.add_argument("--iterations", type=int, default=4,
                   help="fit-and-evaluate rounds (DAgger between them); 0: data scaling")
    p.add_argument("--episodes", type=int, default=500, help="teacher episodes (training cases)")
    p.add_argument("--no-commit", dest="commit", action="store_false",
                   help="the student re-decides WAIT or GO at every decision (may abort a GO)")
    p.add_argument("--cache", default=os.path.expanduser("~/.cache/hybridhrl/distill"))
    return p.parse_args()


class World:
    """The left turn with one observation, and its look-ahead teacher."""

    def __init__(self, observation: str):
        self.mode = observation
        self.env = IntersectionEnv("left_turn",
                                   observation="paper" if observation == "full" else observation)
        self.params = default_params("left_turn")
        self.layout = layout_of(self.params)
        self.teacher = LookaheadPlanner("left_turn")
        # The teacher's risk of a batch of states, compiled once for every DAgger round.
        self.risk = jax.jit(jax.vmap(lambda k, s: self.teacher.risk(k, s, self.params)))

    def observe(self, state, obs=None):
        """The student's input at `state` (obs: the env's observation, when at hand)."""
        if obs is None:
            obs, _ = self.env.observe(self.layout, state, self.params)
        if self.mode != "full":
            return obs
        veh, ego = state.vehicles, state.ego
        vx, vy, vh = vehicle_poses(self.layout, veh)
        dx, dy = (vx - ego.x) / 50.0, (vy - ego.y) / 50.0
        f = jnp.stack([veh.valid.astype(jnp.float32), dx, dy, jnp.cos(vh), jnp.sin(vh),
                       veh.speed / 15.0, veh.accel / 5.0], -1) * veh.valid[:, None]
        d = jnp.where(veh.valid, jnp.hypot(dx, dy), 1e3)
        return jnp.concatenate([obs[:6], f[jnp.argsort(d)].ravel()])


class Student(eqx.Module):
    """The look-ahead with its decision replaced: commit when sigmoid(net(obs)) <= tau."""

    net: eqx.nn.MLP
    tau: jnp.ndarray
    inner: LookaheadPlanner
    world: World = eqx.field(static=True)
    commit: bool = eqx.field(static=True, default=True)  # False: re-decide at every decision
    decision_every: int = eqx.field(static=True, default=5)
    name: str = eqx.field(static=True, default="student")

    def init(self, key, obs, env_state, env_params):
        return self.inner.init(key, obs, env_state, env_params)

    def plan(self, key, s, obs, env_state, env_params):
        risk = jax.nn.sigmoid(self.net(self.world.observe(env_state, obs))[0])
        go = risk <= self.tau
        if self.commit:
            go = s.committed | go
        return eqx.tree_at(lambda z: (z.committed, z.changing), s, (go, go))

    def act(self, key, s, obs, env_state, env_params):
        return self.inner.act(key, s, obs, env_state, env_params)


def decision_states(world, policy, keys, chunk=100):
    """(states at each decision before the commit (N, ...), EpisodeRecord) of `policy`: every
    decision of a student that may abort (the package's `train.distill.decision_states`)."""
    return distill.decision_states(world, policy, keys, chunk=chunk,
                                   all_decisions=not getattr(policy, "commit", True))


def label(world, states, key, chunk=2048):
    """The teacher's risk of committing at each of `states` (N,), fresh futures per state."""
    n = jax.tree_util.tree_leaves(states)[0].shape[0]
    out = []
    for i in range(0, n, chunk):
        part = jax.tree_util.tree_map(lambda a, i=i: a[i:i + chunk], states)
        m = min(chunk, n - i)
        part = jax.tree_util.tree_map(  # pad to one shape: one compile
            lambda a, m=m: jnp.concatenate([a, jnp.repeat(a[-1:], chunk - m, 0)]), part)
        keys = jax.random.split(jax.random.fold_in(key, i), chunk)
        out.append(np.asarray(world.risk(keys, part))[:m])
    return np.concatenate(out)


def features(world, states):
    return np.asarray(jax.jit(jax.vmap(world.observe))(jax.tree_util.tree_map(jnp.asarray,
                                                                             states)))


def fit(net, X, y, key, steps=4000, batch=512):
    """Adam 1e-3 on the soft-label cross-entropy of sigmoid(net(x)) against the risk."""
    opt = optax.adam(1e-3)
    opt_state = opt.init(eqx.filter(net, eqx.is_array))

    @eqx.filter_jit
    def update(net, opt_state, xb, yb):
        def loss(n):
            return jnp.mean(optax.sigmoid_binary_cross_entropy(jax.vmap(n)(xb)[:, 0], yb))
        value, grad = eqx.filter_value_and_grad(loss)(net)
        upd, opt_state = opt.update(grad, opt_state, eqx.filter(net, eqx.is_array))
        return eqx.apply_updates(net, upd), opt_state, value

    X, y = jnp.asarray(X), jnp.asarray(y)
    for i in range(steps):
        idx = jax.random.randint(jax.random.fold_in(key, i), (batch,), 0, X.shape[0])
        net, opt_state, value = update(net, opt_state, X[idx], y[idx])
    return net, float(value)


def score(rec):
    s = summarize(rec)
    return {k: round(s[k], 3) for k in SHOWN}


def tuned_test(world, net, commit):
    """(tau with the best tuning safe success, tuning safe success per tau, test metrics)."""
    tune = case_keys(seed=TUNE_SEED, episodes=200)
    student = lambda tau: Student(net, jnp.float32(tau), world.teacher, world, commit)  # noqa: E731
    safe = {t: score(rollout(world.env, student(t), world.params, tune)[0])["safe_success"]
            for t in TAUS}
    best = max(TAUS, key=safe.get)
    test, _ = rollout(world.env, student(best), world.params, case_keys(episodes=500))
    return best, safe, score(test)


def teacher_data(world, episodes, cache):
    """The teacher's decision states and their risk labels, cached (observation-free)."""
    path = os.path.join(cache, f"teacher_states_{episodes}.npz")
    _, template = world.env.reset(jax.random.PRNGKey(0), world.params)
    treedef = jax.tree_util.tree_structure(template)
    if os.path.exists(path):
        z = np.load(path)
        leaves = [z[f"l{i}"] for i in range(treedef.num_leaves)]
        return jax.tree_util.tree_unflatten(treedef, leaves), z["y"]
    states, rec = decision_states(world, world.teacher, case_keys(seed=500, episodes=episodes))
    y = label(world, states, jax.random.PRNGKey(11))
    print(f"teacher on its training cases: {score(rec)}", flush=True)
    os.makedirs(cache, exist_ok=True)
    tmp = path + ".tmp.npz"
    np.savez(tmp, y=y, **{f"l{i}": a for i, a in enumerate(jax.tree_util.tree_leaves(states))})
    os.replace(tmp, path)
    return states, y


def main():
    args = parse_args()
    t0 = time.time()
    world = World(args.observation)
    states, y = teacher_data(world, args.episodes, args.cache)
    X = features(world, states)
    print(f"{len(y)} teacher decisions, mean risk {y.mean():.3f}, risk 0 in {np.mean(y == 0):.3f}"
          f"  [{time.time() - t0:.0f} s]", flush=True)
    new_net = lambda: eqx.nn.MLP(X.shape[1], 1, 128, 2, key=jax.random.PRNGKey(1))  # noqa: E731
    if args.iterations == 0:  # data scaling on the teacher's decisions alone
        for frac in (0.25, 0.5, 1.0):
            pick = np.random.default_rng(0).permutation(len(y))[:int(frac * len(y))]
            net, loss = fit(new_net(), X[pick], y[pick], jax.random.PRNGKey(7))
            tau, _, test = tuned_test(world, net, args.commit)
            print(f"{len(pick)} decisions: loss {loss:.4f}, tau {tau}, test {test}", flush=True)
        return
    net = new_net()
    for it in range(1, args.iterations + 1):
        net, loss = fit(net, X, y, jax.random.PRNGKey(100 + it))
        tau, safe, test = tuned_test(world, net, args.commit)
        print(f"iteration {it}: {len(y)} decisions, loss {loss:.4f}, tuning safe success by tau "
              f"{safe}, tau {tau}; test {test}  [{time.time() - t0:.0f} s]", flush=True)
        if it == args.iterations:
            break
        student = Student(net, jnp.float32(tau), world.teacher, world, args.commit)
        keys = case_keys(seed=500 + it, episodes=args.episodes)[:DAGGER_EPISODES]
        new, rec = decision_states(world, student, keys)
        pick = np.random.default_rng(it).permutation(len(new.ego.x))[:DAGGER_MAX]
        new = jax.tree_util.tree_map(lambda a, pick=pick: a[pick], new)
        y_new = label(world, new, jax.random.PRNGKey(11 + it))
        print(f"  student on training cases {score(rec)}: +{len(y_new)} decisions", flush=True)
        X, y = np.concatenate([X, features(world, new)]), np.concatenate([y, y_new])


if __name__ == "__main__":
    main()
