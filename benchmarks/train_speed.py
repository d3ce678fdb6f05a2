"""Training throughput: env steps/s and Double DQN updates/s for 1 and 8 seeds in one process,
and the update's arithmetic rate against this machine's own matmul peak.

    python benchmarks/train_speed.py [--preset paper] [--scenario left_turn] [--agent hybrid2]
                                     [--seeds 1 8] [--chunks 3] [--chunk-steps 200] [--json]

Per seed count: the compiled training chunk (env steps, replay writes, the preset's updates per
iteration) after one warm-up chunk, and the update alone (`TrainProgram.update` in a
`lax.scan`, on the replay that chunk filled). FLOPs per update come from XLA's cost analysis
of the compiled update; the peak is a chain of square float32 `jnp.dot`s of size 128 (the
network's hidden width) and 1024 in the same process. Scaling: N seeds in one process should
cost well under N times one seed (DESIGN.md §7).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import jax
import jax.numpy as jnp

UPDATES_TIMED = 200  # updates per timed run of the update alone
PEAK_SIZES = (128, 1024)


def _best_time(fn, *args, repeats: int = 3) -> float:
    jax.block_until_ready(fn(*args))  # compile and warm up
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return best


def matmul_peak(n: int) -> float:
    """GFLOP/s of a chain of (n, n) @ (n, n) float32 products (about 2 GFLOP in all)."""
    reps = max(4, int(2e9 / (2 * n**3)))
    a = jnp.full((n, n), 1.0, jnp.float32)
    b = jnp.full((n, n), 1.0 / n, jnp.float32)  # keeps the chain at 1.0

    @jax.jit
    def chain(a, b):
        return jax.lax.scan(lambda x, _: (x @ b, None), a, None, length=reps)[0]

    return 2 * n**3 * reps / _best_time(chain, a, b) / 1e9


def _flops(compiled) -> float:
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, list | tuple) else cost
    return float(cost.get("flops", float("nan")))


def measure(config, chunks: int) -> dict:
    """Training chunks and the update alone for `config` (its `num_seeds` side by side)."""
    from hybridhrl.train.loop import make_train, seed_keys

    program = make_train(config)
    state = program.init(seed_keys(0, config.num_seeds))
    t0 = time.perf_counter()
    state, m = program.chunk(state)  # compile + warm-up (also past the update warm-up)
    jax.block_until_ready(m)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(chunks):
        state, m = program.chunk(state)
    jax.block_until_ready(m)
    wall = time.perf_counter() - t0
    iters = chunks * config.chunk_steps * config.num_seeds

    keys = jax.random.split(jax.random.PRNGKey(1), (UPDATES_TIMED, config.num_seeds))

    @jax.jit
    def updates(st, ks):  # the networks come out, so no update is optimized away
        return jax.lax.scan(lambda s, k: (program.update(k, s)[0], None), st, ks)[0].nets

    update_s = _best_time(updates, state, keys) / UPDATES_TIMED
    flops = _flops(program.update.lower(keys[0], state).compile())  # one update, all seeds
    return {"seeds": config.num_seeds, "compile_s": compile_s, "wall_s": wall,
            "env_steps_per_s": iters * config.num_envs / wall,
            "updates_per_s": iters * config.updates_per_step / wall,
            "iterations_per_s_per_seed": chunks * config.chunk_steps / wall,
            "update_ms": 1e3 * update_s,
            "update_mflop_per_seed": flops / config.num_seeds / 1e6,
            "update_gflop_per_s": flops / update_s / 1e9}


def main(argv=None) -> int:
    from hybridhrl.train.config import load_preset

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", default="paper")
    p.add_argument("--scenario", default="left_turn")
    p.add_argument("--agent", default="hybrid2")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 8])
    p.add_argument("--chunks", type=int, default=3)
    p.add_argument("--chunk-steps", type=int, default=200)
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    args = p.parse_args(argv)
    if min(args.seeds) < 1 or args.chunks < 1 or args.chunk_steps < 1:
        p.error("--seeds, --chunks and --chunk-steps must be >= 1")
    peaks = {n: matmul_peak(n) for n in PEAK_SIZES}
    load = os.getloadavg()[0]
    if not args.json:
        print(f"{args.agent} on {args.scenario}, preset {args.preset}, devices {jax.devices()}, "
              f"load {load:.2f}; matmul peak "
              + ", ".join(f"{g:.1f} GFLOP/s at {n}" for n, g in peaks.items()))
    base = None
    for s in args.seeds:
        cfg = load_preset(args.preset, args.scenario, args.agent, num_seeds=s,
                          chunk_steps=args.chunk_steps, warmup_steps=0)
        r = measure(cfg, args.chunks)
        base = base or r
        r.update(scenario=args.scenario, agent=args.agent, preset=args.preset,
                 num_envs=cfg.num_envs, updates_per_step=cfg.updates_per_step,
                 batch_size=cfg.batch_size, cost_vs_first=r["wall_s"] / base["wall_s"],
                 load_avg=load, **{f"peak_gflop_per_s_{n}": g for n, g in peaks.items()})
        r["peak_fraction"] = r["update_gflop_per_s"] / peaks[max(PEAK_SIZES)]
        if args.json:
            print(json.dumps(r))
            continue
        print(f"seeds {s:3d}: {r['env_steps_per_s']:8.0f} env steps/s, "
              f"{r['updates_per_s']:6.0f} updates/s in training ({cfg.num_envs} envs, "
              f"{cfg.updates_per_step} x batch {cfg.batch_size} per iteration; cost "
              f"{r['cost_vs_first']:.2f} x {base['seeds']} seed(s)); update alone "
              f"{r['update_ms']:.2f} ms for {s} seed(s), {r['update_mflop_per_seed']:.0f} MFLOP "
              f"per seed: {r['update_gflop_per_s']:.1f} GFLOP/s = "
              f"{100 * r['peak_fraction']:.0f} % of the {max(PEAK_SIZES)} peak, "
              f"{100 * r['update_gflop_per_s'] / peaks[min(PEAK_SIZES)]:.0f} % of the "
              f"{min(PEAK_SIZES)} one (compile {r['compile_s']:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
