"""Training throughput: env steps/s and gradient updates/s for 1 and 8 seeds in one process.

    python benchmarks/train_speed.py [--preset quick] [--scenario left_turn] [--agent hybrid2]
                                     [--seeds 1 8] [--chunks 3]

Compilation is excluded (one warm-up chunk per seed count). Scaling: N seeds in one process
should cost well under N times one seed (DESIGN.md §7).
"""

from __future__ import annotations

import argparse
import time

import jax


def measure(config, chunks: int) -> dict:
    from hybridhrl.train.loop import make_train, seed_keys

    trainer = make_train(config)
    state = trainer.init(seed_keys(0, config.num_seeds))
    t0 = time.perf_counter()
    state, m = trainer.chunk(state)  # compile + warm-up (also past the update warm-up)
    jax.block_until_ready(m)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(chunks):
        state, m = trainer.chunk(state)
    jax.block_until_ready(m)
    wall = time.perf_counter() - t0
    iters = chunks * config.chunk_steps * config.num_seeds
    return {"seeds": config.num_seeds, "compile_s": compile_s, "wall_s": wall,
            "env_steps_per_s": iters * config.num_envs / wall,
            "updates_per_s": iters * config.updates_per_step / wall,
            "iterations_per_s_per_seed": chunks * config.chunk_steps / wall}


def main(argv=None) -> int:
    from hybridhrl.train.config import load_preset

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", default="quick")
    p.add_argument("--scenario", default="left_turn")
    p.add_argument("--agent", default="hybrid2")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 8])
    p.add_argument("--chunks", type=int, default=3)
    p.add_argument("--chunk-steps", type=int, default=500)
    args = p.parse_args(argv)
    print(f"{args.agent} on {args.scenario}, preset {args.preset}, devices {jax.devices()}")
    base = None
    for s in args.seeds:
        cfg = load_preset(args.preset, args.scenario, args.agent, num_seeds=s,
                          chunk_steps=args.chunk_steps, warmup_steps=0)
        r = measure(cfg, args.chunks)
        base = base or r
        scale = r["wall_s"] / base["wall_s"] * base["seeds"]
        print(f"seeds {s:3d}: {r['env_steps_per_s']:10.0f} env steps/s  "
              f"{r['updates_per_s']:8.0f} updates/s  ({cfg.num_envs} envs, "
              f"{cfg.updates_per_step} update x batch {cfg.batch_size} per iteration; "
              f"cost {scale:.2f} x one seed; compile {r['compile_s']:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
