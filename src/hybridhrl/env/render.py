"""Headless top-down rendering of one scene to RGB arrays, and episodes to GIF/MP4.

    frame = render_frame(env, state, params, caption="GO")      # (H, W, 3) uint8
    frames = rollout_frames(env, params, key, policy_fn, max_steps=200)
    render_episode(frames, "episode.gif", fps=10)

Drawn with Pillow's ImageDraw (no display, no matplotlib). What a frame shows: the road
surface (both roads up to the arm ends), centre lines (yellow), lane dividers (dashed white),
stop lines, one signal lamp per arm beside its stop line (the stop line is tinted in the
signal's colour too), background vehicles as oriented boxes (valid slots only; standing
blockers in grey), the ego in red, its three target vehicles in orange numbered in the
scenario's role order, and a text overlay (scenario, step, time, ego speed, optional caption).

The world frame is x east, y north [m]; a `View` maps it to pixels (y up on screen).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

try:  # Pillow is in the [plot] extra; fail with a clear message only when rendering is used.
    from PIL import Image, ImageDraw, ImageFont
except ImportError:  # pragma: no cover - exercised only without the extra
    Image = ImageDraw = ImageFont = None

from hybridhrl._checks import check_range
from hybridhrl._policy_step import policy_step
from hybridhrl.control.options import OPTION_NAMES
from hybridhrl.env.rewards import OUTCOMES
from hybridhrl.scenarios.base import canonical_name, layout_of
from hybridhrl.sim.signal import GREEN, YELLOW, arm_signals
from hybridhrl.sim.vehicles import vehicle_poses

# Colours (RGB).
GRASS = (86, 120, 78)
ROAD = (70, 70, 74)
CENTRE_LINE = (235, 200, 40)
LANE_LINE = (230, 230, 230)
STOP_LINE = (245, 245, 245)
SIGNAL_COLOURS = {GREEN: (40, 220, 70), YELLOW: (250, 200, 20)}
SIGNAL_RED = (230, 40, 40)
CAR = (90, 150, 230)
HELD = (150, 150, 160)  # a standing blocker (go straight)
TARGET = (255, 150, 30)
EGO = (230, 30, 60)
OUTLINE = (20, 20, 20)
TEXT = (255, 255, 255)
TEXT_BG = (0, 0, 0, 160)

DASH = 3.0  # [m] length of a lane-divider dash (and of the gap between dashes)
LINE_WIDTH = 0.15  # [m] painted line width
STOP_LINE_WIDTH = 0.4  # [m]
LAMP_RADIUS = 1.1  # [m]


@dataclasses.dataclass(frozen=True)
class View:
    """What part of the world a frame shows.

    Attributes:
      centre: world point (x, y) [m] at the image centre.
      pixels_per_metre: scale; the default 5.5 px/m at 640 px shows +-58 m, i.e. the box and
        about 51 m of each arm.
      width, height: image size [px].
    """

    centre: tuple[float, float] = (0.0, 0.0)
    pixels_per_metre: float = 5.5
    width: int = 640
    height: int = 640

    def __post_init__(self):
        check_range("View", "pixels_per_metre", self.pixels_per_metre, 0.0, 200.0,
                    low_open=True)
        check_range("View", "width", self.width, 16, 8192)
        check_range("View", "height", self.height, 16, 8192)

    def to_pixels(self, x, y):
        """World coordinates [m] (arrays) to pixel coordinates (column, row), floats."""
        col = (np.asarray(x) - self.centre[0]) * self.pixels_per_metre + 0.5 * self.width
        row = 0.5 * self.height - (np.asarray(y) - self.centre[1]) * self.pixels_per_metre
        return col, row


DEFAULT_VIEW = View()


def _require_pillow():
    if Image is None:
        raise ImportError("rendering needs Pillow: pip install 'hybridhrl[plot]'")


def _rot(points, arm: int):
    """Rotate (K, 2) south-arm points by `arm` quarter turns counter-clockwise."""
    a = arm * math.pi / 2
    c, s = math.cos(a), math.sin(a)
    p = np.asarray(points, np.float64)
    return np.stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1]], axis=-1)


def _polygon(draw, view: View, pts, fill, outline=None, width=1):
    col, row = view.to_pixels(pts[:, 0], pts[:, 1])
    draw.polygon(list(zip(col.tolist(), row.tolist(), strict=True)), fill=fill,
                 outline=outline, width=width)


def _rect(cx0, cy0, cx1, cy1):
    """Axis-aligned rectangle corners (4, 2) in world metres."""
    return np.array([[cx0, cy0], [cx1, cy0], [cx1, cy1], [cx0, cy1]], np.float64)


def _thin_rect(x0, y0, x1, y1, half_width):
    """Corners (4, 2) of a thin rectangle along the segment (x0, y0) -> (x1, y1)."""
    d = np.array([x1 - x0, y1 - y0], np.float64)
    n = np.array([-d[1], d[0]]) / max(np.hypot(*d), 1e-9) * half_width
    p0, p1 = np.array([x0, y0]), np.array([x1, y1])
    return np.stack([p0 + n, p1 + n, p1 - n, p0 - n])


@functools.lru_cache(maxsize=16)
def _background(lane_width: float, arm_length: float, stop_line: float, view: View):
    """The static picture (grass, roads, markings) as an RGB uint8 array, cached."""
    _require_pillow()
    w, a, h = lane_width, arm_length, 2.0 * lane_width
    img = Image.new("RGB", (view.width, view.height), GRASS)
    draw = ImageDraw.Draw(img)
    _polygon(draw, view, _rect(-h, -a, h, a), ROAD)
    _polygon(draw, view, _rect(-a, -h, a, h), ROAD)
    lw = 0.5 * max(LINE_WIDTH, 1.0 / view.pixels_per_metre)
    for arm in range(4):
        marks = []
        # Centre line from the arm end to the stop line (south arm: x = 0, y in [-a, -stop]).
        marks.append((_thin_rect(0.0, -a, 0.0, -stop_line, 1.5 * lw), CENTRE_LINE))
        # Dashed lane dividers between the two lanes of each direction.
        for x_div in (-w, w):
            y = -a
            while y < -h:
                y_end = min(y + DASH, -h)
                marks.append((_thin_rect(x_div, y, x_div, y_end, lw), LANE_LINE))
                y += 2 * DASH
        # Road edges (solid white) along the arm.
        for x_edge in (-h + 0.3, h - 0.3):
            marks.append((_thin_rect(x_edge, -a, x_edge, -h, lw), LANE_LINE))
        # Stop line across the incoming (x > 0) half.
        marks.append((_thin_rect(0.0, -stop_line, h, -stop_line, 0.5 * STOP_LINE_WIDTH),
                       STOP_LINE))
        for pts, colour in marks:
            _polygon(draw, view, _rot(pts, arm), colour)
    return np.asarray(img, np.uint8)


@functools.partial(jax.jit, static_argnums=0)
def _scene_arrays(env, state, params):
    """Everything a frame needs from a state, computed on device in one call."""
    layout = layout_of(params)
    vx, vy, vh = vehicle_poses(layout, state.vehicles)
    idx, present = env.scenario.targets(layout, state.ego, state.vehicles, state.task,
                                        env.config.observation)
    time = state.step.astype(jnp.float32) * params.dt
    return {
        "vx": vx, "vy": vy, "vh": vh,
        "vlen": state.vehicles.length, "vwid": state.vehicles.width,
        "valid": state.vehicles.valid, "held": state.vehicles.held,
        "targets": idx, "present": present,
        "signals": arm_signals(time, params.signal),
        "time": time,
        "stop_line": layout.stop_line,
        "ego": (state.ego.x, state.ego.y, state.ego.heading, state.ego.speed),
        "step": state.step,
    }


def _box(x, y, heading, length, width):
    """Corners (4, 2) of an oriented box centred at (x, y) [m]."""
    c, s = math.cos(heading), math.sin(heading)
    hl, hw = 0.5 * length, 0.5 * width
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    return np.stack([x + c * local[:, 0] - s * local[:, 1],
                     y + s * local[:, 0] + c * local[:, 1]], axis=-1)


def _draw_car(draw, view, x, y, heading, length, width, fill):
    """An oriented box with a dark outline and a windscreen mark toward the front."""
    outline_px = max(1, round(0.12 * view.pixels_per_metre))
    _polygon(draw, view, _box(x, y, heading, length, width), fill, OUTLINE, outline_px)
    # Windscreen: a dark band across the box, 15-30 % of the length behind the front.
    fx = x + math.cos(heading) * 0.275 * length
    fy = y + math.sin(heading) * 0.275 * length
    _polygon(draw, view, _box(fx, fy, heading, 0.12 * length, 0.8 * width), OUTLINE)


@functools.lru_cache(maxsize=8)
def _font(size: int):
    _require_pillow()
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # pragma: no cover - very old Pillow without scalable default font
        return ImageFont.load_default()


def render_frame(env, state, params, *, caption: str | None = None,
                 view: View | None = None) -> np.ndarray:
    """Draw one (unbatched) scene.

    Args:
      env: the `IntersectionEnv` the state belongs to (gives the scenario's target roles).
      state: one `EnvState` (no batch axis).
      params: its `EnvParams`.
      caption: optional text drawn at the bottom (e.g. the active option and the outcome).
      view: the `View`; `DEFAULT_VIEW` shows the box and ~51 m of each arm at 640x640.

    Returns:
      RGB image, shape (view.height, view.width, 3), dtype uint8.
    """
    view = view or DEFAULT_VIEW
    if jnp.ndim(state.step) != 0:
        raise ValueError(f"render_frame draws one scene; got a batch of shape "
                         f"{jnp.shape(state.step)} (index it first)")
    s = jax.device_get(_scene_arrays(env, state, params))
    targets = [int(i) for i, p in zip(s["targets"], s["present"], strict=True) if p]
    valid = np.asarray(s["valid"])
    car = lambda i, fill, label=None: SceneCar(  # noqa: E731
        float(s["vx"][i]), float(s["vy"][i]), float(s["vh"][i]), float(s["vlen"][i]),
        float(s["vwid"][i]), fill, label)
    cars = [car(i, HELD if s["held"][i] else CAR) for i in np.flatnonzero(valid)
            if i not in targets]
    cars += [car(i, TARGET, str(rank + 1)) for rank, i in enumerate(targets) if valid[i]]
    ex, ey, eh, ev = (float(v) for v in s["ego"])
    name = env.config.scenario.replace("_", " ")
    header = (f"{name}  |  step {int(s['step'])}  |  t {float(s['time']):.1f} s  |  "
              f"ego {ev:.1f} m/s")
    return draw_scene(params, float(s["stop_line"]), s["signals"], cars, (ex, ey, eh),
                      header=header, caption=caption, view=view)


@dataclasses.dataclass(frozen=True)
class SceneCar:
    """A background car to draw: pose [m, m, rad], size [m], fill colour, optional label."""

    x: float
    y: float
    heading: float
    length: float
    width: float
    fill: tuple = CAR
    label: str | None = None  # drawn beside the car (the target role numbers)


def draw_scene(params, stop_line: float, signals, cars: Sequence[SceneCar], ego, *,
               header: str, caption: str | None = None, view: View | None = None) -> np.ndarray:
    """Draw a scene given as poses (what `render_frame` draws from a state, and what a SUMO
    trace holds).

    Args:
      params: the `EnvParams` (lane width, arm length, ego size).
      stop_line: distance of the stop lines from the centre [m].
      signals: (4,) signal state of each arm (`hybridhrl.sim.signal`).
      cars: drawn in order, then the ego on top, then the cars' labels.
      ego: (x, y, heading) of the ego [m, m, rad].
      header, caption: text at the top and (optional) at the bottom.

    Returns:
      RGB image, shape (view.height, view.width, 3), dtype uint8.
    """
    _require_pillow()
    view = view or DEFAULT_VIEW
    lane_width = float(np.asarray(params.lane_width))
    arm_length = float(np.asarray(params.arm_length))
    bg = _background(lane_width, arm_length, stop_line, view)
    img = Image.fromarray(bg.copy())
    draw = ImageDraw.Draw(img, "RGBA")
    ppm = view.pixels_per_metre

    # Signal lamps beside the kerb at each stop line (south arm: x = H + 1.5, y = -stop_line).
    h = 2.0 * lane_width
    for arm in range(4):
        colour = SIGNAL_COLOURS.get(int(signals[arm]), SIGNAL_RED)
        (lx, ly), = _rot([[h + 1.6, -stop_line]], arm)
        col, row = view.to_pixels(lx, ly)
        r = max(2.0, LAMP_RADIUS * ppm)
        draw.ellipse([col - r, row - r, col + r, row + r], fill=colour, outline=OUTLINE)
        # Also colour the stop line itself so the state reads at a glance.
        bar = _rot(_thin_rect(0.2, -stop_line, h - 0.2, -stop_line, 0.5 * STOP_LINE_WIDTH), arm)
        _polygon(draw, view, bar, colour + (150,))

    for c in cars:
        _draw_car(draw, view, c.x, c.y, c.heading, c.length, c.width, c.fill)
    ex, ey, eh = (float(v) for v in ego)
    _draw_car(draw, view, ex, ey, eh, float(np.asarray(params.ego.length)),
              float(np.asarray(params.ego.width)), EGO)
    # Labels last, so that no car covers them.
    font_small = _font(max(11, round(3.0 * ppm)))
    for c in cars:
        if c.label is None:
            continue
        col, row = view.to_pixels(c.x, c.y)
        draw.text((col + 1.4 * ppm, row), c.label, fill=c.fill, font=font_small,
                  anchor="lm", stroke_width=2, stroke_fill=OUTLINE)

    # Text overlay.
    font = _font(max(10, round(view.height / 40)))
    _label(draw, (6, 6), header, font, anchor="la")
    if caption:
        _label(draw, (6, view.height - 6), caption, font, anchor="ld")
    return np.asarray(img.convert("RGB"), np.uint8)


def _label(draw, xy, text, font, anchor):
    """Text on a translucent dark box."""
    x0, y0, x1, y1 = draw.textbbox(xy, text, font=font, anchor=anchor)
    draw.rectangle([x0 - 4, y0 - 3, x1 + 4, y1 + 3], fill=TEXT_BG)
    draw.text(xy, text, fill=TEXT, font=font, anchor=anchor)


def ego_pixel(state, view: View | None = None) -> tuple[int, int]:
    """(row, column) of the ego's centre in a frame drawn with `view`."""
    view = view or DEFAULT_VIEW
    col, row = view.to_pixels(float(state.ego.x), float(state.ego.y))
    return int(round(float(row))), int(round(float(col)))


# ---------------------------------------------------------------------------- episodes
def outcome_of(info) -> str:
    """The episode's outcome from the last step's `StepInfo`: success / collision / off-road /
    timeout."""
    for key in OUTCOMES:
        if bool(getattr(info, key)):
            return key.replace("_", "-")
    return "running"


@functools.partial(jax.jit, static_argnums=0)
def _jit_reset(env, key, params):
    return env.reset(key, params)


@functools.partial(jax.jit, static_argnums=0)
def _jit_step(env, key, state, action, params):
    return env.step(key, state, action, params)


def rollout_frames(env, params, key, policy, max_steps: int, *,
                   view: View | None = None, caption_fn=None, progress=None,
                   return_outcome: bool = False):
    """Run one episode (Python loop over jitted steps) and render every state.

    Args:
      env, params: the environment and its params.
      key: PRNG key of the episode (reset, policy init and steps).
      policy: any object with the `agents.base.Policy` methods `init` and `act` (learned,
        rule or scripted); both are jitted here.
      max_steps: stop after this many steps even if the episode is still running.
      view: the `View` of every frame.
      caption_fn: optional (step, policy output, info) -> str for each frame after the
        first; the default shows throttle and steering.
      progress: optional callable invoked once per step (e.g. a tqdm bar's `update`).
      return_outcome: also return the outcome string ('success', 'collision', ...).

    Returns:
      frames, a list of (H, W, 3) uint8 arrays (max_steps + 1 at most); with
      `return_outcome`, (frames, outcome).
    """
    check_range("rollout_frames", "max_steps", max_steps, 0)
    key_reset, key_init, key_run = jax.random.split(key, 3)
    obs, state = _jit_reset(env, key_reset, params)
    act = eqx.filter_jit(lambda t, *a: policy_step(policy, t, *a))  # plans when due
    policy_state = eqx.filter_jit(policy.init)(key_init, obs, state, params)
    frames = [render_frame(env, state, params, caption="start", view=view)]
    outcome = "running"
    for t in range(int(max_steps)):
        # The key scheme of `evaluate.rollout`: a test case's key renders that very episode.
        key_act, key_step = jax.random.split(jax.random.fold_in(key_run, t))
        out, policy_state = act(jnp.int32(t), key_act, policy_state, obs, state, params)
        action = jnp.asarray(out.action, jnp.float32)
        obs, state, _, terminated, truncated, info = _jit_step(env, key_step, state, action,
                                                               params)
        done = bool(terminated | truncated)
        if done:
            outcome = outcome_of(info)
        caption = caption_fn(t, out, info) if caption_fn else _default_caption(action)
        if done:
            caption = f"{caption}   -> {outcome.upper()}"
        frames.append(render_frame(env, state, params, caption=caption, view=view))
        if progress is not None:
            progress()
        if done:
            break
    return (frames, outcome) if return_outcome else frames


def _default_caption(action) -> str:
    throttle, steer = (round(float(a), 2) + 0.0 for a in np.asarray(action)[:2])  # no "-0.00"
    return f"throttle {throttle:+.2f}   steer {steer:+.2f}"


def _palette_image(frames: Sequence[np.ndarray]):
    """One 128-colour palette for a whole episode (from the first, middle and last frame
    plus every named colour), so that per-frame quantization is a fast lookup."""
    picks = [frames[0], frames[len(frames) // 2], frames[-1]]
    named = [GRASS, ROAD, CENTRE_LINE, LANE_LINE, STOP_LINE, SIGNAL_RED, CAR, HELD, TARGET,
             EGO, OUTLINE, TEXT, *SIGNAL_COLOURS.values()]
    swatch = np.repeat(np.array(named, np.uint8)[None], picks[0].shape[1] // len(named) + 1,
                       axis=0).reshape(-1, 3)[: picks[0].shape[1]]
    sample = np.concatenate([*(np.asarray(f, np.uint8) for f in picks),
                             np.repeat(swatch[None], 8, axis=0)], axis=0)
    return Image.fromarray(sample).quantize(colors=128, method=Image.Quantize.MEDIANCUT)


def render_episode(frames: Sequence[np.ndarray], path, fps: float = 10) -> Path:
    """Write frames to a GIF, or to an MP4 when `path` ends in .mp4 (needs imageio-ffmpeg).

    GIFs are written with Pillow using one shared palette (fast, and small because only
    changed regions are stored); MP4 with imageio's ffmpeg plugin.

    Returns the path written. Raises ValueError for no frames, a bad fps or an unknown
    suffix, ImportError when the writer's package is missing, OSError when the file cannot
    be written.
    """
    path = check_writer(path)
    if len(frames) == 0:
        raise ValueError("render_episode needs at least one frame")
    check_range("render_episode", "fps", fps, 0.0, 100.0, low_open=True)
    suffix = path.suffix.lower()
    if suffix == ".gif":
        _require_pillow()
        palette = _palette_image(frames)
        images = [Image.fromarray(np.asarray(f, np.uint8)).quantize(
            palette=palette, dither=Image.Dither.NONE) for f in frames]
        images[0].save(path, format="GIF", save_all=True, append_images=images[1:],
                       duration=round(1000.0 / fps), loop=0, optimize=True)
    else:
        import imageio.v3 as iio

        stack = np.stack([np.asarray(f, np.uint8) for f in frames])
        iio.imwrite(path, stack, extension=".mp4", fps=fps, codec="libx264",
                    macro_block_size=8)
    return path


def check_writer(path) -> Path:
    """Fail early (before rolling out) when `path` cannot be written as an episode.

    Raises ValueError for a suffix other than .gif/.mp4, ImportError when the writer's
    package (Pillow for GIF; imageio and imageio-ffmpeg for MP4) is missing.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".gif":
        _require_pillow()
    elif suffix == ".mp4":
        try:
            import imageio.v3  # noqa: F401
            import imageio_ffmpeg  # noqa: F401
        except ImportError as err:
            raise ImportError("writing MP4 needs imageio and imageio-ffmpeg: pip install "
                              "'hybridhrl[plot,video]' (or write a .gif)") from err
    else:
        raise ValueError(f"episode file {str(path)!r}: unknown suffix {suffix!r}; "
                         "use .gif or .mp4")
    return path


def option_caption(scenario: str):
    """A caption_fn for `rollout_frames`: the option's name (when the policy reports one),
    throttle and steering."""
    names = OPTION_NAMES[canonical_name(scenario)]

    def caption(t, out, info):
        text = _default_caption(out.action)
        option = int(out.option)
        return f"{names[option]}   {text}" if 0 <= option < len(names) else text

    return caption
