"""The headless renderer: frames, highlighted ego/targets, signal lamps, GIF files, rollouts."""

from __future__ import annotations

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl import IntersectionEnv, replace_params
from hybridhrl.env import render
from hybridhrl.sim.signal import GREEN, RED


def _reset(scenario, seed=0, **overrides):
    from hybridhrl import default_params

    env = IntersectionEnv(scenario)
    params = default_params(scenario, **overrides)
    obs, state = jax.jit(env.reset)(jax.random.PRNGKey(seed), params)
    return env, params, state


@pytest.fixture(scope="module", params=["left_turn", "go_straight"])
def scene(request):
    return _reset(request.param, seed=3)


def _pixel(view, x, y):
    col, row = view.to_pixels(float(x), float(y))
    return int(round(float(row))), int(round(float(col)))


def test_frame_shape_and_dtype(scene):
    env, params, state = scene
    frame = render.render_frame(env, state, params, caption="WAIT")
    assert frame.shape == (640, 640, 3)
    assert frame.dtype == np.uint8
    small = render.render_frame(env, state, params,
                                view=render.View(pixels_per_metre=2.0, width=200, height=120))
    assert small.shape == (120, 200, 3)


def test_ego_drawn_in_its_colour_at_its_position(scene):
    env, params, state = scene
    frame = render.render_frame(env, state, params)
    row, col = render.ego_pixel(state)
    assert tuple(frame[row, col]) == render.EGO
    # Nowhere near the ego's mirror image across the centre line is there an ego pixel.
    mrow, mcol = _pixel(render.DEFAULT_VIEW, -float(state.ego.x), float(state.ego.y))
    assert tuple(frame[mrow, mcol]) != render.EGO


def test_targets_highlighted_and_other_cars_not(scene):
    env, params, state = scene
    frame = render.render_frame(env, state, params)

    @jax.jit
    def poses_and_targets(state, params):
        layout = render.layout_of(params)
        vx, vy, _ = render.vehicle_poses(layout, state.vehicles)
        return vx, vy, *env.scenario.targets(layout, state.ego, state.vehicles, state.task)

    vx, vy, idx, present = poses_and_targets(state, params)
    targets = {int(i) for i, p in zip(idx, present, strict=True) if p}
    assert targets, "the test scene should have at least one target"
    view = render.DEFAULT_VIEW
    half_w, half_h = view.width / 2 / view.pixels_per_metre, view.height / 2 / view.pixels_per_metre
    checked = 0
    for i in np.flatnonzero(np.asarray(state.vehicles.valid)):
        if abs(float(vx[i])) > half_w - 3 or abs(float(vy[i])) > half_h - 3:
            continue
        colour = tuple(frame[_pixel(view, vx[i], vy[i])])
        held = bool(state.vehicles.held[i])
        expected = render.TARGET if i in targets else (render.HELD if held else render.CAR)
        assert colour == expected, (i, colour, expected)
        checked += 1
    assert checked >= 2


def test_signal_lamps_follow_the_signal_state():
    from hybridhrl.sim.signal import arm_signals

    env, params, state = _reset("left_turn")
    view = render.DEFAULT_VIEW
    h, stop = 2.0 * params.lane_width, float(render.layout_of(params).stop_line)

    def lamp_colours(params):
        frame = render.render_frame(env, state, params)
        out = []
        for arm in range(4):
            (x, y), = render._rot([[h + 1.6, -stop]], arm)
            out.append(tuple(frame[_pixel(view, x, y)]))
        return out

    assert lamp_colours(params) == [render.SIGNAL_COLOURS[GREEN], render.SIGNAL_RED] * 2
    # Offset the cycle into east-west green: the lamps swap.
    from hybridhrl.env.params import replace_params

    ew = replace_params(params, ns_green=10.0, offset=16.0)
    assert [int(s) for s in arm_signals(0.0, ew.signal)] == [RED, GREEN, RED, GREEN]
    assert lamp_colours(ew) == [render.SIGNAL_RED, render.SIGNAL_COLOURS[GREEN]] * 2


def test_batched_state_is_rejected(scene):
    env, params, state = scene
    batched = jax.tree_util.tree_map(lambda a: jnp.stack([a, a]), state)
    with pytest.raises(ValueError, match="one scene"):
        render.render_frame(env, batched, params)


def test_gif_written_and_readable(tmp_path, scene):
    import imageio.v3 as iio

    env, params, state = scene
    frames = [render.render_frame(env, state, params, caption=f"frame {i}") for i in range(3)]
    path = render.render_episode(frames, tmp_path / "ep.gif", fps=10)
    back = iio.imread(path, index=None)
    assert back.shape[0] == 3 and back.shape[1:3] == (640, 640)
    row, col = render.ego_pixel(state)
    assert np.abs(back[0, row, col, :3].astype(int) - np.array(render.EGO)).max() <= 8


def test_render_episode_rejects_bad_input(tmp_path, scene):
    env, params, state = scene
    frame = render.render_frame(env, state, params)
    with pytest.raises(ValueError, match="suffix"):
        render.render_episode([frame], tmp_path / "ep.avi")
    with pytest.raises(ValueError, match="at least one frame"):
        render.render_episode([], tmp_path / "ep.gif")
    with pytest.raises(ValueError, match="fps"):
        render.render_episode([frame], tmp_path / "ep.gif", fps=0)


def test_mp4_needs_imageio_ffmpeg(tmp_path, scene):
    env, params, state = scene
    frames = [render.render_frame(env, state, params)] * 2
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="imageio-ffmpeg"):
            render.render_episode(frames, tmp_path / "ep.mp4")
    else:
        assert render.render_episode(frames, tmp_path / "ep.mp4").stat().st_size > 0


def test_rollout_frames_runs_an_episode():
    from hybridhrl.agents.base import make_output

    env, params, _ = _reset("left_turn")

    class Brake:
        """A Policy that brakes and counts its steps in its state."""

        def init(self, key, obs, state, params):
            return jnp.int32(0)

        def act(self, key, count, obs, state, params):
            return make_output(jnp.array([-1.0, 0.0])), count + 1

    brake = Brake()
    frames, outcome = render.rollout_frames(env, params, jax.random.PRNGKey(0), brake, 4,
                                            return_outcome=True)
    assert len(frames) == 5
    assert outcome == "running"
    assert all(f.shape == (640, 640, 3) and f.dtype == np.uint8 for f in frames)
    # An episode that ends stops early: a step limit of 2 makes step 2 a timeout.
    short = replace_params(params, max_steps=2)
    frames, outcome = render.rollout_frames(env, short, jax.random.PRNGKey(0), brake, 10,
                                            return_outcome=True)
    assert len(frames) == 3 and outcome == "timeout"


def test_no_display_or_gui_toolkit_needed():
    code = ("import os, sys; os.environ.pop('DISPLAY', None); "
            "import hybridhrl.env.render as r; "
            "bad = [m for m in ('tkinter', 'matplotlib.pyplot', 'PyQt5', 'pyglet') "
            "if m in sys.modules]; assert not bad, bad; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={"PATH": "", "HOME": "/nonexistent", "JAX_PLATFORMS": "cpu"},
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_a_test_case_key_renders_the_evaluated_episode():
    """rollout_frames uses evaluate.rollout's key scheme: `hybridhrl render --case I` shows
    the episode the evaluation counts as case I."""
    from hybridhrl.evaluate.policies import load_policy
    from hybridhrl.evaluate.rollout import OUTCOMES, case_keys, rollout

    env, params, _ = _reset("go_straight")
    short = replace_params(params, max_steps=60)
    policy = load_policy("rule", "go_straight")
    keys = case_keys(episodes=3)
    rec, _ = rollout(env, policy, short, keys)
    for i in range(3):
        frames, outcome = render.rollout_frames(env, short, keys[i], policy, 60,
                                                view=render.View(width=64, height=64),
                                                return_outcome=True)
        assert len(frames) - 1 == int(rec.steps[i])
        assert outcome == OUTCOMES[int(rec.outcome[i])].replace("_", "-")
