"""Solvability oracle: which test cases can some careful driver solve, and solve safely?

A privileged family of policies runs on every case:
  * go at step k: the conservative option (WAIT / FOLLOW) until step k, then the proactive
    option (GO / LANE_CHANGE) for good, each driven by the option's own controller
    (`control.options.option_action`), for k in `SWITCH_STEPS`;
  * the rule baseline with every threshold setting of its tuning grid (`evaluate.tune.GRIDS`).
A case is *solvable* when some member succeeds, and *solvable safely* when some member
succeeds without forcing a background car to brake harder than `EnvParams.hard_brake`
(`forced_brake`). The world is calibrated so that at least 99 % of the test cases are solvable
safely (DESIGN.md §2): a case nobody can solve says something about the traffic, not about
the policy that fails it.

    res = solvability("left_turn")             # the 500 test cases at the default params
    res["solvable_safely"], res["unsolved_cases"]  # case indices: `hybridhrl render --case I`
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from hybridhrl.agents.base import make_output
from hybridhrl.agents.rule import RulePolicy, RuleThresholds
from hybridhrl.control.options import CONSERVATIVE, PROACTIVE, option_action
from hybridhrl.control.pid import ControllerParams
from hybridhrl.env.env import IntersectionEnv
from hybridhrl.env.rewards import SUCCESS
from hybridhrl.evaluate.rollout import as_dynamic, case_keys, episode_batch
from hybridhrl.evaluate.seeds import EVAL_SEED, NUM_TEST_CASES
from hybridhrl.evaluate.tune import GRIDS, grid_points
from hybridhrl.scenarios.base import canonical_name

SWITCH_STEPS = tuple(range(0, 201, 5))  # go-at-step-k family: k = 0, 5, ..., 200 [steps]
POLICIES_PER_CALL = 8  # members rolled out together in one compiled call (memory bound)


class SwitchAt(eqx.Module):
    """The conservative option until step `switch_step`, then the proactive one for good."""

    scenario: str = eqx.field(static=True)
    switch_step: jnp.ndarray  # int32 [steps]
    ctrl: ControllerParams = ControllerParams()
    name: str = eqx.field(static=True, default="switch")

    def init(self, key, obs, env_state, env_params):
        del key, obs, env_state, env_params
        return ()

    def act(self, key, policy_state, obs, env_state, env_params):
        del key, obs
        option = jnp.where(env_state.step < self.switch_step, CONSERVATIVE, PROACTIVE)
        action = option_action(self.scenario, option, env_state, env_params, self.ctrl)
        return make_output(action, option), policy_state


def _stack(policies):
    """Policies of one kind stacked along a leading axis of their array leaves."""
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs) if eqx.is_array(xs[0]) else xs[0],
                                  *policies)


@eqx.filter_jit
def _outcomes(env, stacked, params, keys, num_steps):
    """(success, forced brake), each bool (P, E), of P stacked policies on E cases."""
    rec = eqx.filter_vmap(lambda pol: episode_batch(env, pol, params, keys, num_steps))(stacked)
    return rec.outcome == SUCCESS, rec.forced_brake


def member_outcomes(env, policies, params, keys, *, progress=None):
    """(success, forced brake) bool arrays (len(policies), E) of each policy (all of one kind)
    on each case."""
    params = as_dynamic(params)
    num_steps = int(params.max_steps)
    ok, forced = [], []
    for start in range(0, len(policies), POLICIES_PER_CALL):
        group = list(policies[start:start + POLICIES_PER_CALL])
        n = len(group)
        group += [group[-1]] * (POLICIES_PER_CALL - n)  # one compiled shape
        s, f = _outcomes(env, _stack(group), params, keys, num_steps)
        ok.append(np.asarray(s)[:n])
        forced.append(np.asarray(f)[:n])
        if progress is not None:
            progress(n)
    return np.concatenate(ok), np.concatenate(forced)


def family(scenario: str, switch_steps=SWITCH_STEPS, grid: dict | None = None):
    """The oracle's members: (label, policy) for every switch step and rule grid point."""
    name = canonical_name(scenario)
    switch = [(f"switch@{k}", SwitchAt(name, jnp.int32(k))) for k in switch_steps]
    rule = [(f"rule{point}", RulePolicy(name, as_dynamic(dataclasses.replace(
        RuleThresholds(), **point)))) for point in grid_points(GRIDS[name] if grid is None
                                                              else grid)]
    return switch, rule


def solvability(scenario: str, params=None, *, episodes: int = NUM_TEST_CASES,
                seed: int = EVAL_SEED, switch_steps=SWITCH_STEPS, grid: dict | None = None,
                progress=None) -> dict:
    """The oracle's verdict on `episodes` test cases of `seed`.

    Returns {scenario, episodes, seed, solvable, solvable_safely (fractions of cases),
    switch_only, switch_only_safely (the go-at-step-k family alone), best_single (the best
    member's label and success, safe success), unsolved_cases (indices no member solves),
    unsafe_cases (indices solved, but only by forcing a hard brake), hard_share and
    hard_solvable_safely (go straight: the cases whose own lane is blocked)}.
    """
    name = canonical_name(scenario)
    env = IntersectionEnv(name)
    params = env.default_params if params is None else params
    keys = case_keys(seed, episodes)
    switch, rule = family(name, switch_steps, grid)
    members = switch + rule
    if progress is not None:
        progress.total = len(members)
    tick = None if progress is None else progress.update
    parts = [member_outcomes(env, [p for _, p in kind], params, keys, progress=tick)
             for kind in (switch, rule) if kind]  # one kind per stacked call
    ok = np.concatenate([o for o, _ in parts])
    forced = np.concatenate([f for _, f in parts])
    safe = ok & ~forced
    k = len(switch)
    best = int(np.argmax(safe.mean(axis=1)))
    solved, solved_safely = ok.any(axis=0), safe.any(axis=0)
    out = {
        "scenario": name, "episodes": int(episodes), "seed": int(seed),
        "members": len(members),
        "solvable": float(solved.mean()), "solvable_safely": float(solved_safely.mean()),
        "switch_only": float(ok[:k].any(axis=0).mean()),
        "switch_only_safely": float(safe[:k].any(axis=0).mean()),
        "best_single": {"member": members[best][0], "success": float(ok[best].mean()),
                        "safe_success": float(safe[best].mean())},
        "unsolved_cases": np.flatnonzero(~solved).tolist(),
        "unsafe_cases": np.flatnonzero(solved & ~solved_safely).tolist(),
        "hard_share": None, "hard_solvable_safely": None,
    }
    if name == "go_straight":
        hard = _own_lane_blocked(env, params, keys)
        out["hard_share"] = float(hard.mean())
        out["hard_solvable_safely"] = float(solved_safely[hard].mean()) if hard.any() else None
    return out


def _own_lane_blocked(env, params, keys) -> np.ndarray:
    """Go straight: whether each case starts in the blocked lane, bool (E,)."""
    k_reset = jax.vmap(lambda k: jax.random.split(k, 3)[0])(keys)  # `rollout`'s reset key
    _, state = jax.vmap(env.reset, (0, None))(k_reset, params)
    return np.asarray(state.task.blocked_lane == state.task.start_lane)
