"""Render a SUMO episode (`rollout.EpisodeTrace`) with our renderer: the same picture as an
episode of our world (`hybridhrl.env.render`), drawn from the poses SUMO reported.

    doc = evaluate_sumo("left_turn", policy, episodes=10, trace_cases=(3,))
    render_trace("left_turn", params, doc["traces"][3], "case3.gif", outcome="collision")

Every background car is drawn in the plain car colour (the trace keeps no target roles); the
caption names the option the policy chose at each step.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hybridhrl.control.options import OPTION_NAMES
from hybridhrl.env.render import SceneCar, View, check_writer, draw_scene, render_episode
from hybridhrl.scenarios.base import canonical_name, layout_of
from hybridhrl.sim.signal import arm_signals


def trace_frames(scenario: str, params, trace, *, outcome: str | None = None,
                 view: View | None = None) -> list[np.ndarray]:
    """One RGB frame (H, W, 3) uint8 per step of `trace`; the last caption names `outcome`."""
    name = canonical_name(scenario)
    options = OPTION_NAMES[name]
    stop_line = float(np.asarray(layout_of(params).stop_line))
    dt = float(np.asarray(params.dt))
    length = float(np.asarray(params.scene.vehicle_length))
    width = float(np.asarray(params.scene.vehicle_width))
    frames = []
    steps = len(trace.ego)
    for t in range(steps):
        x, y, heading, speed = (float(v) for v in trace.ego[t])
        cars = [SceneCar(float(c[0]), float(c[1]), float(c[2]), length, width)
                for c in np.asarray(trace.cars[t]).reshape(-1, 4)]
        signals = np.asarray(arm_signals(t * dt, params.signal))
        option = int(trace.option[t])
        caption = options[option] if 0 <= option < len(options) else ""
        if t == steps - 1 and outcome:
            caption = f"{caption}   -> {outcome.upper()}"
        header = (f"{name.replace('_', ' ')} in SUMO  |  step {t}  |  t {t * dt:.1f} s  |  "
                  f"ego {speed:.1f} m/s")
        frames.append(draw_scene(params, stop_line, signals, cars, (x, y, heading),
                                 header=header, caption=caption, view=view))
    return frames


def render_trace(scenario: str, params, trace, path, *, outcome: str | None = None,
                 view: View | None = None, fps: float = 10) -> Path:
    """Write `trace` as a GIF (or MP4) at `path`; returns the path."""
    path = check_writer(path)
    return render_episode(trace_frames(scenario, params, trace, outcome=outcome, view=view),
                          path, fps=fps)
