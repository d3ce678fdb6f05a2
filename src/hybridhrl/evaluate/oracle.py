"""Solvability oracle: which test cases can some careful driver solve, and solve safely?

A privileged family of policies runs on every case:
  * go at step k: the conservative option (WAIT / FOLLOW) until step k, then the proactive
    option (GO / LANE_CHANGE) for good, each driven by the option's own controller
    (`control.options.option_action`), for k = 0, 5, ... (`switch_steps_of`);
  * the rule baseline with every threshold setting of its tuning grid (`evaluate.tune.GRIDS`).
A case is *solvable* when some member succeeds, and *solvable safely* when some member
succeeds without forcing a background car to brake harder than `EnvParams.hard_brake`
(`forced_brake`). The world is calibrated so that at least 99 % of the test cases are solvable
safely (DESIGN.md §2): a case nobody can solve says something about the traffic, not about
the policy that fails it.

    res = solvability("left_turn")             # the 500 test cases at the default params
    res["solvable_safely"], res["unsolved_cases"]  # case indices: `hybridhrl render --case I`

With a `policy` the report also places that policy's failures: how many of the cases it does
not solve safely the family does (failures the traffic does not force), and how it does on
the cases nobody solves. `hybridhrl oracle` prints it.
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
from hybridhrl.evaluate.brakes import brake_moments, summarize_moments
from hybridhrl.evaluate.policies import env_for
from hybridhrl.evaluate.rollout import as_dynamic, case_keys, episode_batch
from hybridhrl.evaluate.seeds import EVAL_SEED, NUM_TEST_CASES
from hybridhrl.evaluate.tune import GRIDS, grid_points
from hybridhrl.scenarios.base import canonical_name

SWITCH_EVERY = 5  # [steps] between the switch times of the go-at-step-k family
SWITCH_MARGIN = 100  # [steps] the last switch leaves this long before the time limit


def switch_steps_of(params) -> tuple:
    """The go-at-step-k family's switch times for `params`: k = 0, 5, ..., up to
    `max_steps - SWITCH_MARGIN` (0, 5, ..., 200 for the default 300 steps)."""
    return tuple(range(0, max(int(params.max_steps) - SWITCH_MARGIN, 0) + 1, SWITCH_EVERY))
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


def family(scenario: str, switch_steps, grid: dict | None = None):
    """The oracle's members: (label, policy) for every switch step and rule grid point."""
    name = canonical_name(scenario)
    switch = [(f"go at step {k}", SwitchAt(name, jnp.int32(k))) for k in switch_steps]

    def rule_at(point):
        return RulePolicy(name, as_dynamic(dataclasses.replace(RuleThresholds(), **point)))

    rule = [(rule_label(p), rule_at(p)) for p in grid_points(GRIDS[name] if grid is None
                                                              else grid)]
    return switch, rule


def rule_label(point: dict) -> str:
    """How the oracle names the rule at a grid point: rule(lt_time_gap=3.2)."""
    return f"rule({', '.join(f'{k}={v:g}' for k, v in point.items())})"


def oracle_rollouts(scenario: str, params=None, switch_steps=None, grid: dict | None = None,
                    with_policy: bool = False) -> int:
    """How many policies `solvability` rolls out (its progress total)."""
    if switch_steps is None:
        params = IntersectionEnv(scenario).default_params if params is None else params
        switch_steps = switch_steps_of(params)
    switch, rule = family(scenario, switch_steps, grid)
    return len(switch) + len(rule) + int(with_policy)


def solvability(scenario: str, params=None, *, episodes: int = NUM_TEST_CASES,
                seed: int = EVAL_SEED, switch_steps=None, grid: dict | None = None,
                policy=None, progress=None) -> dict:
    """The oracle's verdict on `episodes` test cases of `seed`.

    Returns {scenario, episodes, seed, members, solvable, solvable_safely (fractions of
    cases), switch_only, switch_only_safely (the go-at-step-k family alone), best_single (the
    best member's label, success and safe success), unsolved_cases (indices no member
    solves), unsafe_cases (indices solved, but only by forcing a hard brake), hard_share and
    hard_solvable_safely (go straight: the cases whose own lane is blocked), policy}; `policy`
    (with a `policy`, else None) is {success, safe_success, failures_solvable_safely (share of
    the cases it does not solve safely that some member does), safe_success_where_unsolvable
    (on the cases no member solves safely), union_solvable_safely}. `progress(n)` is told
    after each batch of policies.
    """
    name = canonical_name(scenario)
    env = IntersectionEnv(name)
    params = env.default_params if params is None else params
    keys = case_keys(seed, episodes)
    switch_steps = switch_steps_of(params) if switch_steps is None else switch_steps
    switch, rule = family(name, switch_steps, grid)
    members = switch + rule
    parts = [member_outcomes(env, [p for _, p in kind], params, keys, progress=progress)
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
        "hard_share": None, "hard_solvable_safely": None, "policy": None,
    }
    if name == "go_straight":
        hard = _own_lane_blocked(env, params, keys)
        out["hard_share"] = float(hard.mean())
        out["hard_solvable_safely"] = float(solved_safely[hard].mean()) if hard.any() else None
    if policy is not None:
        out["policy"] = _place(env_for(name, policy), policy, params, keys, solved_safely)
        if progress is not None:
            progress(1)
    return out


def _place(env, policy, params, keys, solved_safely) -> dict:
    """Where `policy`'s failures lie relative to the family's safe solutions, and its forced
    brakes taken apart (`evaluate.brakes`)."""
    rec, moments = brake_moments(env, policy, params, keys)
    won = np.asarray(rec.outcome) == SUCCESS
    safe = won & ~np.asarray(rec.forced_brake)
    share = lambda mask, where: float(mask[where].mean()) if where.any() else None  # noqa: E731
    return {"success": float(won.mean()), "safe_success": float(safe.mean()),
            "failures_solvable_safely": share(solved_safely, ~safe),
            "safe_success_where_unsolvable": share(safe, ~solved_safely),
            "union_solvable_safely": float((safe | solved_safely).mean()),
            "brakes": summarize_moments(moments, float(params.dt))}


def format_oracle(res: dict, policy_label: str | None = None) -> str:
    """The oracle's result as the lines `hybridhrl oracle` prints."""
    pct = lambda x: "-" if x is None else f"{100 * x:.1f} %"  # noqa: E731
    best = res["best_single"]
    lines = [f"{res['scenario']}: {res['episodes']} cases, {res['members']} oracle members: "
             f"solvable {pct(res['solvable'])}, solvable safely {pct(res['solvable_safely'])} "
             f"(go-at-step-k alone {pct(res['switch_only_safely'])})",
             f"  best single member {best['member']}: success {pct(best['success'])}, safe "
             f"success {pct(best['safe_success'])}"]
    if res["hard_share"] is not None:
        lines.append(f"  own lane blocked ({pct(res['hard_share'])} of cases): solvable "
                     f"safely {pct(res['hard_solvable_safely'])}")
    for key, what in (("unsolved_cases", "unsolvable"),
                      ("unsafe_cases", "solvable only by forcing a hard brake")):
        cases = res[key]
        if cases:
            shown = ", ".join(str(i) for i in cases[:20]) + (" ..." if len(cases) > 20 else "")
            lines.append(f"  {len(cases)} cases {what}: {shown}")
    v = res["policy"]
    if v is not None:
        lines.append(f"  {policy_label or 'policy'}: success {pct(v['success'])}, safe "
                     f"success {pct(v['safe_success'])}; of its unsafe or failed cases the "
                     f"oracle solves safely {pct(v['failures_solvable_safely'])}; safe success "
                     f"where the oracle has none {pct(v['safe_success_where_unsolvable'])}")
        b = v.get("brakes")
        if b and b["episodes"]:
            lines.append(f"  its {b['episodes']} forced brakes: "
                         + ", ".join(f"{label} {pct(x)}" for label, x in b["by_source"][:3])
                         + f"; median {b['decel']:.1f} m/s², {b['time']:.1f} s into the "
                         f"episode, ego at {b['ego_speed']:.1f} m/s")
    if res["unsolved_cases"] or res["unsafe_cases"]:
        lines.append("  render a case: hybridhrl render --scenario "
                     f"{res['scenario'].replace('_', '-')} --policy rule --case I")
    return "\n".join(lines)


def _own_lane_blocked(env, params, keys) -> np.ndarray:
    """Go straight: whether each case starts in the blocked lane, bool (E,)."""
    k_reset = jax.vmap(lambda k: jax.random.split(k, 3)[0])(keys)  # `rollout`'s reset key
    _, state = jax.vmap(env.reset, (0, None))(k_reset, params)
    return np.asarray(state.task.blocked_lane == state.task.start_lane)
