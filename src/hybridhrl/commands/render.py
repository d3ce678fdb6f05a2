"""`hybridhrl render`: drive one episode with a policy and write it to GIF or MP4.

The policy is a name or a checkpoint, resolved by `hybridhrl.evaluate.policies.load_policy`;
the default is the scripted demo driver.
"""

from __future__ import annotations

from hybridhrl.commands import (
    add_scenario_argument,
    float_in,
    int_at_least,
    progress,
    writable_file,
)


def add_arguments(parser):
    add_scenario_argument(parser, allow_both=False, default="left-turn")
    parser.add_argument("--out", default="episode.gif", metavar="FILE",
                        help="output .gif or .mp4 (MP4 needs imageio-ffmpeg; "
                        "default: episode.gif)")
    parser.add_argument("--seed", type=int_at_least(0), default=0,
                        help="episode seed (default: 0)")
    parser.add_argument("--steps", type=int_at_least(1), default=None,
                        help="episode length limit in steps (default: the scenario's max_steps)")
    parser.add_argument("--policy", default="scripted", metavar="NAME",
                        help="who drives: scripted (default), rule, random, or a checkpoint "
                        "(RUN_DIR or RUN_DIR/policy.ckpt from hybridhrl train)")
    parser.add_argument("--train-seed", type=int_at_least(0), default=None, metavar="I",
                        help="a checkpoint: its training seed I drives (default: 0)")
    parser.add_argument("--fps", type=float_in(0.0, 100.0), default=10.0,
                        help="frame rate (default: 10, real time at dt = 0.1 s)")
    parser.add_argument("--scale", type=float_in(0.0, 200.0), default=None, metavar="PX_PER_M",
                        help="pixels per metre (default: 5.5, i.e. about 51 m of each arm)")
    parser.add_argument("--size", type=int_at_least(16), default=640, metavar="PX",
                        help="square image size in pixels (default: 640)")


def run(args) -> int:
    path = writable_file(args.out, (".gif", ".mp4"))
    scenario = args.scenario.replace("-", "_")

    import jax

    from hybridhrl.env.render import (
        DEFAULT_VIEW,
        View,
        check_writer,
        option_caption,
        render_episode,
        rollout_frames,
    )
    from hybridhrl.evaluate.policies import env_for, load_policy

    check_writer(path)

    policy = load_policy(args.policy, scenario, train_seed=args.train_seed)
    env = env_for(scenario, policy)
    params = env.default_params
    scale = DEFAULT_VIEW.pixels_per_metre * args.size / 640 if args.scale is None else args.scale
    view = View(pixels_per_metre=scale, width=args.size, height=args.size)
    max_steps = int(params.max_steps) if args.steps is None else args.steps
    with progress(max_steps, f"{args.scenario} episode") as bar:
        frames, outcome = rollout_frames(
            env, params, jax.random.PRNGKey(args.seed), policy, max_steps, view=view,
            caption_fn=option_caption(scenario), progress=bar.update, return_outcome=True)
    render_episode(frames, path, fps=args.fps)
    print(f"{args.scenario}: {len(frames) - 1} steps, outcome {outcome} -> {path}")
    return 0
