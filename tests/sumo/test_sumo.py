"""The SUMO backend: our geometry and signal in SUMO, the ego placed exactly, a scripted
collision detected, SUMO's traffic reacting to the ego, determinism, no teleports.

Skipped when the `sumo` extra is not installed (the dev extra installs it, so CI runs these).
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("libsumo")

from hybridhrl.agents.base import make_output  # noqa: E402
from hybridhrl.env.params import default_params  # noqa: E402
from hybridhrl.env.rewards import OUTCOMES  # noqa: E402
from hybridhrl.evaluate.comfort import EXTREMES, comfortable  # noqa: E402
from hybridhrl.evaluate.policies import env_for, load_policy  # noqa: E402
from hybridhrl.evaluate.rollout import case_keys, rollout  # noqa: E402
from hybridhrl.sim.layout import project_to_route, route_table  # noqa: E402
from hybridhrl.sim.signal import SignalParams, arm_signals  # noqa: E402
from hybridhrl.sumo import network as net  # noqa: E402
from hybridhrl.sumo.rollout import evaluate_sumo  # noqa: E402
from hybridhrl.sumo.world import SumoWorld  # noqa: E402

# No car in the scene and none entering (each lane's first car waits for `min_spacing`).
NO_TRAFFIC = {"density": 0.0, "min_spacing": 1e5, "entry_gap_min": 1e5, "entry_gap_mean": 1e5}
# One policy object per scenario for the whole module: SUMO steps compile once per policy.
RULE = {s: load_policy("rule", s) for s in ("left_turn", "go_straight")}
LETTER = {0: "G", 1: "y", 2: "r"}  # our GREEN, YELLOW, RED as SUMO's state letters


def _resample(poly, num=1500):
    """`num` points evenly spaced along the polyline (Q, 2)."""
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=-1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    at = np.linspace(0.0, s[-1], num)
    return np.stack([np.interp(at, s, poly[:, 0]), np.interp(at, s, poly[:, 1])], axis=-1)


def _to_polyline(points, poly):
    """Distance of each point (P, 2) to the polyline (Q, 2) [m]."""
    a, b, q = poly[:-1][None], poly[1:][None], points[:, None]
    ab = b - a
    t = np.clip(((q - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(q - (a + t[..., None] * ab), axis=-1).min(axis=1)


def test_sumo_lane_centres_are_our_routes():
    """Along every route, SUMO's lane centres (in-lane, internal lanes, out-lane) lie within
    0.1 m of our closed-form route, and ours within 0.1 m of SUMO's."""
    params = default_params("left_turn")
    project = jax.jit(jax.vmap(project_to_route, in_axes=(None, 0, 0, 0)))
    with SumoWorld(params) as world:
        layout = world.layout
        sumo = [np.concatenate(world.lane_shapes(rid)) for rid in range(16)]
        pts = np.stack([_resample(p) for p in sumo])  # (16, P, 2)
        rids = np.repeat(np.arange(16, dtype=np.int32)[:, None], pts.shape[1], axis=1)
        _, lat, _ = project(layout.routes, rids, pts[..., 0], pts[..., 1])
        worst = float(np.max(np.abs(np.asarray(lat))))
        for rid in range(16):
            x, y, _, _ = route_table(layout, rid, 400)
            ours = np.stack([np.asarray(x), np.asarray(y)], axis=-1)
            worst = max(worst, float(np.max(_to_polyline(ours, sumo[rid]))))
            # The in-lane ends at our stop line.
            end = np.asarray(world.lane_shapes(rid)[0])[-1]
            assert abs(end[0]) == pytest.approx(float(layout.stop_line), abs=1e-3) or abs(
                end[1]) == pytest.approx(float(layout.stop_line), abs=1e-3)
    assert worst < 0.1, worst


def test_signal_program_follows_our_cycle():
    """SUMO's signal states are `arm_signals` of a short cycle with an offset, link by link
    (left turns permissive 'g' on green)."""
    sig = SignalParams(ns_green=4.0, ns_yellow=1.0, all_red=0.5, ew_green=3.0, ew_yellow=1.0,
                       offset=2.0)
    params = dataclasses.replace(default_params("left_turn", **NO_TRAFFIC), signal=sig)
    scene = _scene(params)
    ego = scene[0]
    with SumoWorld(params) as world:
        links = net.signal_links(world.net_file)
        world.reset(*scene, seed=1)
        for step in range(1, 120):
            world.step(np.array([float(ego.x), float(ego.y), float(ego.heading), 0.0]))
            t = world.lib.simulation.getTime() - 0.1  # our time of that state
            ours = np.asarray(arm_signals(t, sig))
            want = "".join("g" if (left and ours[arm] == 0) else LETTER[int(ours[arm])]
                           for arm, left in links)
            got = world.lib.trafficlight.getRedYellowGreenState(net.JUNCTION)
            assert got == want, (step, t, got, want)


def _scene(params, scenario="left_turn", index=0):
    """Our initial scene (ego, vehicles, task) of test case `index`, as numpy."""
    from hybridhrl.sumo.rollout import case_inputs

    env = env_for(scenario, RULE[scenario])
    scene, _, _, _ = case_inputs(env, params, case_keys(20200101, index + 1)[index])
    return scene


def test_scripted_left_turn_without_traffic_is_the_same_in_both_simulators():
    """The rule drives our left-turn path with no traffic: our world's trajectory and the
    SUMO run's match, and SUMO holds the ego where we put it, within 0.05 m."""
    params = default_params("left_turn", **NO_TRAFFIC)
    policy = RULE["left_turn"]
    env = env_for("left_turn", policy)
    rec, traj = rollout(env, policy, params, case_keys(20200101, 1), trajectory=True)
    doc = evaluate_sumo("left_turn", policy, episodes=1, params=params, trace_cases=(0,))
    tr = doc["traces"][0]
    steps = int(rec.steps[0])
    assert doc["records"]["outcome"] == [OUTCOMES[int(rec.outcome[0])]] == ["success"]
    assert doc["records"]["steps"] == [steps]
    # Trajectory row k of our rollout is the state after step k + 1; trace row k is state k.
    ours = np.stack([np.asarray(traj.x[0]), np.asarray(traj.y[0])], axis=-1)[:steps]
    in_sumo = tr.ego[1:steps + 1, :2]
    assert np.max(np.linalg.norm(ours - in_sumo, axis=-1)) < 0.05
    assert np.max(np.linalg.norm(tr.sumo_ego[:, :2] - tr.ego[:, :2], axis=-1)) < 0.05
    # The same ego trajectory, so the same comfort extremes (SUMO's records build them
    # from the host loop's states).
    for name in EXTREMES:
        assert doc["metrics"][name] == pytest.approx(float(getattr(rec, name)[0]), rel=1e-3,
                                                     abs=1e-3), name
    assert doc["records"]["comfortable"] == comfortable(rec).tolist()


class FullThrottle(eqx.Module):
    """Straight ahead at full throttle: into whatever stands in the lane."""

    name: str = eqx.field(static=True, default="full-throttle")

    def init(self, key, obs, env_state, env_params):
        return ()

    def act(self, key, policy_state, obs, env_state, env_params):
        return make_output(jnp.array([1.0, 0.0]), 0, -1), policy_state


FULL_THROTTLE = FullThrottle()


def _blocked_own_lane_case(params, episodes=40):
    """The first go-straight test case whose ego starts behind the blocker in its lane."""
    from hybridhrl.sumo.rollout import case_inputs

    env = env_for("go_straight", FULL_THROTTLE)
    for i, key in enumerate(case_keys(20200101, episodes)):
        (_, _, task), _, _, _ = case_inputs(env, params, key)
        if task.blocked_lane == task.start_lane:
            return i
    raise AssertionError("no test case with the ego behind the blocker")


def test_scripted_collision_in_sumo_is_a_collision(tmp_path):
    """Full throttle into the go-straight blocker: our box test calls it a collision, and SUMO
    reports it too, with nobody teleported. The same case alone (`cases`) traces the same
    episode, and its rendering has a frame per step with the ego drawn where it was."""
    from PIL import Image

    from hybridhrl.env import render
    from hybridhrl.sumo.render import render_trace, trace_frames

    params = default_params("go_straight")
    i = _blocked_own_lane_case(params)
    doc = evaluate_sumo("go_straight", FULL_THROTTLE, episodes=i + 1, params=params)
    assert doc["records"]["outcome"][i] == "collision"
    assert doc["sumo"]["collisions_reported"] >= 1
    assert doc["sumo"]["teleports"] == 0
    alone = evaluate_sumo("go_straight", FULL_THROTTLE, cases=(i,), trace_cases=(i,),
                          params=params)
    assert alone["episodes"] == 1
    assert alone["records"]["outcome"] == ["collision"]
    assert alone["records"]["steps"] == [doc["records"]["steps"][i]]
    trace = alone["traces"][i]
    frames = trace_frames("go_straight", params, trace, outcome="collision")
    assert len(frames) == len(trace.ego) == doc["records"]["steps"][i] + 1
    x, y = trace.ego[-1][:2]
    col, row = render.DEFAULT_VIEW.to_pixels(float(x), float(y))
    assert tuple(frames[-1][int(round(row)), int(round(col))]) == render.EGO
    gif = render_trace("go_straight", params, trace, tmp_path / "crash.gif")
    with Image.open(gif) as im:
        assert im.n_frames == len(frames)


def test_sumo_runs_are_deterministic_and_traffic_reacts_to_the_ego():
    """Three left-turn cases of the rule twice: identical records; SUMO's oncoming cars brake
    for the turning ego (some induced braking); no teleports."""
    params = default_params("left_turn")
    policy = RULE["left_turn"]
    a = evaluate_sumo("left_turn", policy, episodes=3, params=params)
    b = evaluate_sumo("left_turn", policy, episodes=3, params=params)
    assert a["records"] == b["records"]
    assert a["metrics"] == b["metrics"]
    assert a["sumo"]["teleports"] == 0
    assert a["metrics"]["max_induced_decel"] > 0.5
    assert set(a) >= {"scenario", "policy", "episodes", "seed", "metrics", "records",
                      "backend", "sumo_model"}


def test_idm_traffic_differs_from_krauss():
    """`model='idm'` drives SUMO's cars with IDM: the same case unfolds differently."""
    params = default_params("left_turn")
    policy = RULE["left_turn"]
    k = evaluate_sumo("left_turn", policy, episodes=1, params=params, trace_cases=(0,))
    i = evaluate_sumo("left_turn", policy, episodes=1, params=params, model="idm",
                      trace_cases=(0,))
    assert i["sumo_model"] == "idm"
    cars_k, cars_i = k["traces"][0].cars[20], i["traces"][0].cars[20]
    assert cars_k.shape != cars_i.shape or not np.allclose(cars_k, cars_i)
