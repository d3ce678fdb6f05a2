"""Forced brakes taken apart: who braked for the ego, and what the ego was doing then.

At the first step of an episode in which a background car reacting to the ego braked harder
than `EnvParams.hard_brake` (a forced brake), `brake_moments` records the hardest-braking
car's route (its arm relative to the ego's and its movement), its deceleration, the step and
the ego's speed. `summarize_moments` says which cars brake for the ego, how hard, and when.
The ego's option at that moment is not recorded: on the left turn the hard brake typically
comes when no WAIT stopping point is reachable any more and both options drive GO's profile
(docs/experiments.md, *Where the left-turn forced brakes come from*); what forced it was the
decision to go, earlier.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from hybridhrl.evaluate.rollout import probe_rollout
from hybridhrl.sim.layout import NUM_ARMS, ROUTES_PER_ARM, SOUTH

# A background car's arm counted counter-clockwise from the ego's (the ego starts on SOUTH in
# both scenarios), and its route kind (sim.layout: route_id = 4 * arm + kind).
RELATIVE_ARMS = ("same arm", "from the right", "oncoming", "from the left")
KINDS = ("straight", "straight", "left turn", "right turn")


def brake_probe(state, output, new_state, info) -> dict:
    """Per step: whether it forced a brake, the hardest-braking car's route and deceleration
    [m/s^2], the step's index and the ego's speed [m/s] at its start."""
    v = new_state.vehicles
    braking = jnp.where(v.ego_leader, -v.accel, -jnp.inf)
    return {"forced": info.forced_brake, "route": v.route[jnp.argmax(braking)],
            "decel": info.induced_decel, "step": state.step, "ego_speed": state.ego.speed}


def first_forced(probed: dict, alive) -> dict:
    """The probe's values at each episode's first forced-brake step while it ran (`alive`
    (E, T)), as numpy arrays over the episodes that have one, plus `case` (their indices)."""
    forced = np.asarray(probed["forced"]) & np.asarray(alive)  # (E, T)
    has = forced.any(axis=1)
    step = forced.argmax(axis=1)[has]
    cases = np.flatnonzero(has)
    out = {k: np.asarray(v)[cases, step] for k, v in probed.items() if k != "forced"}
    out["case"] = cases
    return out


def brake_moments(env, policy, params, keys):
    """(EpisodeRecord (E,), first_forced moments) of `policy` on the episodes of `keys`."""
    rec, probed, alive = probe_rollout(env, policy, params, keys, brake_probe)
    return rec, first_forced(probed, alive)


def summarize_moments(m: dict, dt: float) -> dict:
    """{episodes, by_source: [(label, share)] most common first, and the medians of the car's
    deceleration (decel, m/s^2), the time into the episode (time, s; `dt`: the step [s]) and
    the ego's speed (ego_speed, m/s)}; the medians None without forced brakes."""
    n = int(len(m["case"]))
    if n == 0:
        return {"episodes": 0, "by_source": [], "decel": None, "time": None,
                "ego_speed": None}
    route = np.asarray(m["route"])
    arm = (route // ROUTES_PER_ARM - SOUTH) % NUM_ARMS
    labels = [f"{RELATIVE_ARMS[a]} {KINDS[k]}" for a, k in zip(arm, route % ROUTES_PER_ARM,
                                                                  strict=True)]
    names, counts = np.unique(labels, return_counts=True)
    order = np.argsort(-counts, kind="stable")
    return {"episodes": n,
            "by_source": [(str(names[i]), float(counts[i] / n)) for i in order],
            "decel": float(np.median(m["decel"])),
            "time": float(np.median(m["step"]) * dt),
            "ego_speed": float(np.median(m["ego_speed"]))}
