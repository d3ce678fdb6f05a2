"""`hybridhrl render`: drive one episode with a policy and write it to GIF or MP4.

The policy is a name or a checkpoint, resolved by `hybridhrl.evaluate.policies.load_policy`;
the default is the scripted demo driver.
"""

from __future__ import annotations

from hybridhrl.agents.names import policy_choices
from hybridhrl.commands import (
    EPISODES_MAX,
    UserError,
    add_scenario_argument,
    check_output_file,
    check_policy,
    float_in,
    int_in,
    make_parent,
    progress,
    seed_type,
)

MAX_EPISODE_STEPS = 100_000  # frames are kept in memory


def add_arguments(parser):
    add_scenario_argument(parser, allow_both=False, default="left-turn")
    parser.add_argument("--out", default="episode.gif", metavar="FILE",
                        help="output .gif or .mp4 (MP4 needs imageio-ffmpeg; "
                        "default: episode.gif)")
    parser.add_argument("--seed", type=seed_type(), default=None,
                        help="episode seed, 0 to 2**31-1 (default: 0)")
    parser.add_argument("--case", type=int_in(0, EPISODES_MAX - 1), default=None, metavar="I",
                        help="instead of --seed: test case I of the fixed test seed, the same "
                        "episode `hybridhrl evaluate` and `hybridhrl oracle` count as case I")
    parser.add_argument("--steps", type=int_in(1, MAX_EPISODE_STEPS), default=None,
                        help="episode length limit in steps (default: the scenario's max_steps)")
    parser.add_argument("--policy", default="scripted", metavar="NAME",
                        help=f"who drives: {policy_choices('scripted')}, or a checkpoint "
                        "(RUN_DIR or RUN_DIR/policy.ckpt from hybridhrl train)")
    parser.add_argument("--train-seed", type=int_in(0), default=None, metavar="I",
                        help="a checkpoint: its training seed I drives (default: 0)")
    parser.add_argument("--fps", type=float_in(0.0, 100.0), default=10.0,
                        help="frame rate (default: 10, real time at dt = 0.1 s)")
    parser.add_argument("--scale", type=float_in(0.0, 200.0), default=None, metavar="PX_PER_M",
                        help="pixels per metre (default: 5.5, i.e. about 51 m of each arm)")
    parser.add_argument("--size", type=int_in(16, 4096), default=640, metavar="PX",
                        help="square image size in pixels, 16 to 4096 (default: 640)")


def run(args) -> int:
    path = check_output_file(args.out, (".gif", ".mp4"))
    scenario = args.scenario.replace("-", "_")
    policy = check_policy(args.policy, scenario, train_seed=args.train_seed)
    if args.case is not None and args.seed is not None:
        raise UserError("give --seed or --case, not both")

    import jax

    from hybridhrl.env.render import (
        DEFAULT_VIEW,
        View,
        check_writer,
        option_caption,
        render_episode,
        rollout_frames,
    )
    from hybridhrl.evaluate.policies import env_for

    check_writer(path)
    make_parent(path)  # every check passed: only now is anything created
    env = env_for(scenario, policy)
    params = env.default_params
    scale = DEFAULT_VIEW.pixels_per_metre * args.size / 640 if args.scale is None else args.scale
    view = View(pixels_per_metre=scale, width=args.size, height=args.size)
    max_steps = int(params.max_steps) if args.steps is None else args.steps
    if args.case is None:
        key = jax.random.PRNGKey(0 if args.seed is None else args.seed)
    else:
        from hybridhrl.evaluate.rollout import case_keys

        key = case_keys(episodes=args.case + 1)[args.case]
    with progress(max_steps, f"{args.scenario} episode") as bar:
        frames, outcome = rollout_frames(
            env, params, key, policy, max_steps, view=view,
            caption_fn=option_caption(scenario), progress=bar.update, return_outcome=True)
    render_episode(frames, path, fps=args.fps)
    print(f"{args.scenario}: {len(frames) - 1} steps, outcome {outcome} -> {path}")
    return 0
