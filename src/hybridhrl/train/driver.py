"""The Python outer loop over compiled chunks: progress bar, CSV/JSON logs, held-out
evaluation (test_X curves), checkpoints, resume, and the final 500-case evaluation.

Files written to `out_dir`:
  state.ckpt     full training state of every seed (resume with resume=True)
  policy.ckpt    greedy networks of every seed (what `hybridhrl evaluate --policy` loads)
  curves.csv     one row per chunk and seed: training rates, rewards, epsilon, losses, and
                 test_* columns on the rows where a held-out evaluation ran
  summary.json   config, wall-clock, steps and the final evaluation summary over seeds
  eval.json / eval_seed{i}.json  final evaluation on the test cases (harness format)
  eval_ensemble{g}.json  with ensemble_size K > 1: seeds gK .. gK+K-1 as one ensemble policy
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from hybridhrl.agents.hybrid import ensemble_networks
from hybridhrl.train import checkpoint as ckpt
from hybridhrl.train.config import TrainConfig, from_dict
from hybridhrl.train.greedy_eval import OUTCOMES, rollout_cases
from hybridhrl.train.loop import LAYER_KEYS, Trainer, make_train, seed_keys

NUM_TEST_CASES = 500


# ---------------------------------------------------------------------------- helpers
def chunk_rows(metrics: dict, chunk: int, config: TrainConfig, wall: float) -> list[dict]:
    """CSV rows (one per seed) from the chunk metrics (arrays of shape (S,))."""
    m = {k: np.asarray(v) for k, v in metrics.items()}
    rows = []
    for s in range(config.num_seeds):
        n = int(m["episodes"][s])
        den = max(n, 1)
        row = {"chunk": chunk, "seed": s, "steps": (chunk + 1) * config.chunk_steps,
               "env_steps": (chunk + 1) * config.chunk_steps * config.num_envs,
               "episodes": n, "total_episodes": int(m["total_episodes"][s]),
               "return": float(m["return"][s]) / den,
               "length": float(m["length"][s]) / den,
               "epsilon": float(m["epsilon"][s]), "wall_s": round(wall, 3)}
        for k in OUTCOMES:
            row[k] = float(m[k][s]) / den
        for k in LAYER_KEYS:
            row[k] = float(m[k][s]) / den
        for k in m:
            if k.startswith("loss"):
                row[k] = float(m[k][s])
        rows.append(row)
    return rows


def write_csv(path: Path, rows: list[dict]) -> None:
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols)
    w.writeheader()
    w.writerows(rows)
    ckpt.atomic_write_text(path, buf.getvalue())


def read_csv(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def eval_params(trainer: Trainer):
    """Evaluation world: the training params with the default reward weights (reward
    overrides shape training only, so evaluation rewards compare with the rule's)."""
    from hybridhrl.env import default_params

    return dataclasses.replace(trainer.env_params,
                               reward=default_params(trainer.config.scenario).reward)


def heldout_eval(trainer: Trainer, nets, num_cases: int, seed: int) -> dict:
    """Greedy evaluation of every seed's networks on `num_cases` fixed cases: (S,) means."""
    keys = jax.random.split(jax.random.PRNGKey(seed), num_cases)
    fn = _eval_fn(trainer, num_cases)
    res = fn(nets, keys)
    return {k: np.asarray(jnp.mean(jnp.asarray(v, jnp.float32), axis=-1)) for k, v in res.items()}


_EVAL_CACHE: dict = {}


def _eval_fn(trainer: Trainer, num_cases: int):
    key = (trainer.config, num_cases)
    if key not in _EVAL_CACHE:
        def one(nets, keys):
            return rollout_cases(trainer.env, eval_params(trainer), trainer.policy(nets), keys)

        _EVAL_CACHE[key] = eqx.filter_jit(eqx.filter_vmap(one, in_axes=(0, None)))
    return _EVAL_CACHE[key]


def policy_header(config: TrainConfig, kind: str, chunk: int, step: int) -> dict:
    return {"kind": kind, "config": config.to_dict(), "scenario": config.scenario,
            "agent": config.agent, "chunk": chunk, "step": step, "num_seeds": config.num_seeds}


def state_like(trainer: Trainer):
    return eqx.filter_eval_shape(trainer.init, seed_keys(0, trainer.config.num_seeds))


def nets_like(trainer: Trainer):
    """Shape of the shipped networks of every seed, what policy.ckpt and best.ckpt hold:
    (S, ...) leaves, or (S, K, ...) with snapshot_ensemble K > 1."""
    from hybridhrl.agents.hybrid import init_networks

    c = trainer.config
    keys = seed_keys(0, c.num_seeds)
    one = lambda k: init_networks(k, trainer.spec)  # noqa: E731
    if c.snapshot_ensemble > 1:
        keys = jax.vmap(lambda k: jax.random.split(k, c.snapshot_ensemble))(keys)
        return eqx.filter_eval_shape(jax.vmap(jax.vmap(one)), keys)
    return eqx.filter_eval_shape(jax.vmap(one), keys)


def _seed_slice(nets, lo: int, hi: int):
    """Seeds lo..hi-1 of stacked networks (hi = lo + 1 and squeezed: one seed's)."""
    if hi == lo + 1:
        return jax.tree_util.tree_map(lambda x: x[lo] if eqx.is_array(x) else x, nets)
    return jax.tree_util.tree_map(lambda x: x[lo:hi] if eqx.is_array(x) else x, nets)


def deployed_policy(trainer: Trainer, nets, snapshots: int = 1):
    """The greedy policy of one seed's shipped networks; with `snapshots` K > 1 their
    (K, ...) leaves are kept snapshots and act as one ensemble."""
    return trainer.policy(ensemble_networks(nets) if snapshots > 1 else nets)


def _members(nets, k: int):
    """Shipped networks of several seeds, (S, ...) or (S, K, ...) leaves, as one stack of
    ensemble members: (S, ...) or (S * K, ...)."""
    if k == 1:
        return nets
    return jax.tree_util.tree_map(
        lambda x: x.reshape((-1,) + x.shape[2:]) if eqx.is_array(x) else x, nets)


def load_policy_checkpoint(path, seed: int = 0, ensemble: bool = False):
    """The greedy `HybridPolicy` of seed `seed` stored in a checkpoint (policy or state), or
    with `ensemble` the policy acting on the mean Q-values of all its seeds (and of their
    kept snapshots, snapshot_ensemble > 1; a training state holds no snapshots)."""
    header = ckpt.read_header(path)
    config = from_dict(header["config"])
    trainer = make_train(config)
    k = config.snapshot_ensemble
    if header["kind"] == "policy":
        _, nets = ckpt.load(path, nets_like(trainer), kind="policy")
    else:
        _, state = ckpt.load(path, state_like(trainer), kind="train_state")
        nets, k = state.policy_nets, 1
    if ensemble:
        return trainer.policy(ensemble_networks(_members(nets, k))), header
    if not 0 <= seed < config.num_seeds:
        raise ValueError(f"train_seed = {seed} is out of range; the checkpoint holds seeds "
                         f"0 to {config.num_seeds - 1}")
    return deployed_policy(trainer, _seed_slice(nets, seed, seed + 1), k), header


def final_evaluation(trainer: Trainer, nets, out_dir: Path, num_cases: int = NUM_TEST_CASES):
    """Evaluate every seed's shipped networks on the test cases, and with ensemble_size
    K > 1 every group of K seeds as an ensemble; write the eval JSON files; return
    (per-seed, per-ensemble) dicts."""
    c = trainer.config
    k = c.ensemble_size

    def evaluate(policy, name: str, **tags) -> dict:
        res = {**_harness_evaluate(trainer, policy, num_cases), **tags}
        res.pop("records", None)
        ckpt.atomic_write_text(out_dir / name, json.dumps(res, indent=2))
        return res

    results = [evaluate(deployed_policy(trainer, _seed_slice(nets, s, s + 1),
                                        c.snapshot_ensemble), f"eval_seed{s}.json",
                        train_seed=s) for s in range(c.num_seeds)]
    ckpt.atomic_write_text(out_dir / "eval.json", json.dumps(results[0], indent=2))
    ensembles = []
    for g in range(c.num_seeds // k if k > 1 else 0):
        group = _members(_seed_slice(nets, g * k, (g + 1) * k), c.snapshot_ensemble)
        ensembles.append(evaluate(trainer.policy(ensemble_networks(group)),
                                  f"eval_ensemble{g}.json",
                                  train_seeds=list(range(g * k, (g + 1) * k))))
    return results, ensembles


def _harness_evaluate(trainer, policy, num_cases):
    """The evaluation harness's result document for `policy` on its fixed test cases."""
    from hybridhrl.evaluate.harness import evaluate_policy  # noqa: PLC0415

    return evaluate_policy(trainer.config.scenario, policy, policy_name=trainer.config.agent,
                           episodes=num_cases, params=eval_params(trainer), env=trainer.env,
                           chunk=min(250, num_cases))


def validation_score(ev: dict):
    """Per-seed model-selection score on the held-out (validation) cases: success rate,
    ties broken by the mean return."""
    return np.asarray(ev["success"], np.float64) + 1e-4 * np.asarray(ev["ret"], np.float64)


def _update_best(best, nets, ev, chunk, out, config):
    """Keep, per seed, the K = snapshot_ensemble networks with the best validation scores so
    far (best.ckpt): a new evaluation replaces the worst kept one when it scores higher, so
    the first K evaluations fill the K slots. `best` holds (S, K) scores and chunks and
    (S, K, ...) arrays whatever K; `shipped_best` gives the layout saved and shipped."""
    k = config.snapshot_ensemble
    score = validation_score(ev)  # (S,)
    arrays = eqx.filter(nets, eqx.is_array)
    if best is None:
        best = {"score": np.full(score.shape + (k,), -np.inf),
                "chunk": np.full(score.shape + (k,), -1),
                "arrays": jax.tree_util.tree_map(lambda a: jnp.stack([a] * k, axis=1), arrays),
                "static": eqx.filter(nets, eqx.is_array, inverse=True)}
    worst = np.argmin(best["score"], axis=1)  # (S,)
    better = score > best["score"][np.arange(score.size), worst]
    if not better.any():
        return best
    slot = (np.arange(k)[None, :] == worst[:, None]) & better[:, None]  # (S, K)
    mask = jnp.asarray(slot)
    pick = lambda a, b: jnp.where(mask.reshape(mask.shape + (1,) * (b.ndim - 2)),  # noqa: E731
                                  a[:, None], b)
    best = {"score": np.where(slot, score[:, None], best["score"]),
            "chunk": np.where(slot, chunk, best["chunk"]),
            "arrays": jax.tree_util.tree_map(pick, arrays, best["arrays"]),
            "static": best["static"]}
    if out is not None:
        shipped = shipped_best(best, k)
        head = policy_header(config, "policy", chunk, -1)
        head["best_score"] = shipped["score"].tolist()
        head["best_chunk"] = shipped["chunk"].tolist()
        ckpt.save(out / "best.ckpt", shipped["nets"], head)
    return best


def shipped_best(best, k: int) -> dict:
    """The kept networks in the layout best.ckpt and policy.ckpt hold: (S, ...) leaves and
    (S,) scores and chunks for K = 1, (S, K, ...) and (S, K) for a snapshot ensemble."""
    squeeze = (lambda x: x) if k > 1 else (lambda x: x[:, 0])
    return {"score": squeeze(best["score"]), "chunk": squeeze(best["chunk"]),
            "nets": eqx.combine(jax.tree_util.tree_map(squeeze, best["arrays"]),
                                best["static"])}


def _load_best(out, trainer):
    """best.ckpt of an interrupted run, in `_update_best`'s (S, K) layout (None if absent)."""
    path = out / "best.ckpt"
    if not path.is_file():
        return None
    head, nets = ckpt.load(path, nets_like(trainer), kind="policy")
    slots = (lambda x: x) if trainer.config.snapshot_ensemble > 1 else (lambda x: x[:, None])
    return {"score": slots(np.asarray(head["best_score"], np.float64)),
            "chunk": slots(np.asarray(head["best_chunk"])),
            "arrays": jax.tree_util.tree_map(slots, eqx.filter(nets, eqx.is_array)),
            "static": eqx.filter(nets, eqx.is_array, inverse=True)}


def resumable_under(saved: dict | None, config: TrainConfig) -> bool:
    """Whether a training state saved under the config dict `saved` may go on under `config`:
    the same config, or the same with a larger `total_steps` (train on for longer) while the
    step size is constant (a decaying one is scheduled over the saved run's length). Nothing
    else in the compiled program depends on `total_steps`, so training on from the shorter
    run gives the longer run exactly."""
    if not isinstance(saved, dict):
        return False
    now = config.to_dict()
    if saved == now:
        return True
    return (config.lr_end_factor == 1.0 and config.total_steps > saved.get("total_steps", 0)
            and {**saved, "total_steps": config.total_steps} == now)


# ---------------------------------------------------------------------------- main loop
def run_training(config: TrainConfig, out_dir=None, *, seed: int = 0, resume: bool = False,
                 progress: bool = True, max_chunks: int | None = None,
                 final_eval: bool = True, tensorboard_dir=None, log=print) -> dict:
    """Train `config.num_seeds` seeds side by side; returns a summary dict.

    `max_chunks` stops after that many chunks in this call (as if interrupted; the state
    checkpoint is written first), so that a later `resume=True` call finishes the run.
    `tensorboard_dir` also writes the curves there as TensorBoard scalars
    (hybridhrl.train.tensorboard; needs tensorboardX).
    """
    tb = None
    if tensorboard_dir is not None:
        from hybridhrl.train.tensorboard import TensorBoardLog

        tb = TensorBoardLog(tensorboard_dir, config.num_seeds)  # fails before any work
    try:
        return _run_training(config, out_dir, seed, resume, progress, max_chunks, final_eval,
                             tb, log)
    finally:
        if tb is not None:
            tb.close()


def _run_training(config, out_dir, seed, resume, progress, max_chunks, final_eval, tb, log):
    trainer = make_train(config)
    out = Path(out_dir) if out_dir is not None else None
    state_path = out / "state.ckpt" if out else None
    rows: list[dict] = []
    start_chunk = 0
    if resume and state_path is not None and state_path.is_file():
        header = ckpt.read_header(state_path)
        if not resumable_under(header.get("config"), config):
            raise ckpt.CheckpointError(
                f"checkpoint {str(state_path)!r} was written for another config; resume with "
                "the same preset and options (--steps may only grow), or use a fresh --out "
                "folder")
        _, state = ckpt.load(state_path, state_like(trainer), kind="train_state")
        start_chunk = int(header["chunk"]) + 1
        rows = [r for r in read_csv(out / "curves.csv") if int(r["chunk"]) < start_chunk]
        log(f"resuming from chunk {start_chunk} of {config.num_chunks}")
    else:
        state = trainer.init(seed_keys(seed, config.num_seeds))
    best = _load_best(out, trainer) if (resume and out is not None) else None
    wall0 = time.time()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=config.num_chunks, initial=start_chunk, unit="chunk",
                   desc=f"{config.agent}/{config.scenario}")
    chunks_run = 0
    last_chunk = start_chunk - 1
    for chunk in range(start_chunk, config.num_chunks):
        if max_chunks is not None and chunks_run >= max_chunks:
            break
        t0 = time.time()
        state, metrics = trainer.chunk(state)
        metrics = jax.device_get(metrics)
        dt = time.time() - t0
        new_rows = chunk_rows(metrics, chunk, config, time.time() - wall0)
        last = chunk == config.num_chunks - 1
        if config.eval_every and ((chunk + 1) % config.eval_every == 0 or last):
            ev = heldout_eval(trainer, state.policy_nets, config.eval_cases, config.eval_seed)
            for s, r in enumerate(new_rows):
                for k, v in ev.items():
                    r[f"test_{k}"] = float(v[s])
            if config.select_best:
                best = _update_best(best, state.policy_nets, ev, chunk, out, config)
        rows += new_rows
        if tb is not None:
            tb.write(new_rows)
        chunks_run += 1  # noqa: SIM113
        last_chunk = chunk
        if out is not None:
            write_csv(out / "curves.csv", rows)
            if last or (config.checkpoint_every and (chunk + 1) % config.checkpoint_every == 0) \
                    or (max_chunks is not None and chunks_run >= max_chunks):
                ckpt.save(state_path, state, policy_header(
                    config, "train_state", chunk, int(np.asarray(state.step)[0])))
        if bar is not None:
            succ = float(np.sum(metrics["success"]) / max(np.sum(metrics["episodes"]), 1))
            sps = config.chunk_steps * config.num_envs * config.num_seeds / dt
            bar.set_postfix(episodes=int(np.sum(metrics["total_episodes"])), success=f"{succ:.2f}",
                            eps=f"{float(np.mean(metrics['epsilon'])):.2f}", sps=f"{sps:.0f}")
            bar.update(1)
    if bar is not None:
        bar.close()
    wall = time.time() - wall0
    summary = {"config": config.to_dict(), "wall_s": wall, "chunks_done": last_chunk + 1,
               "finished": last_chunk + 1 >= config.num_chunks,
               "steps_per_env": (last_chunk + 1) * config.chunk_steps,
               "env_steps_per_seed": (last_chunk + 1) * config.chunk_steps * config.num_envs}
    final_nets = state.policy_nets
    if config.select_best and best is not None:
        shipped = shipped_best(best, config.snapshot_ensemble)
        final_nets = shipped["nets"]
        summary["selected_chunks"] = np.asarray(shipped["chunk"]).tolist()
        summary["selected_validation_score"] = np.asarray(shipped["score"], float).tolist()
    if summary["finished"] and out is not None:
        head = policy_header(config, "policy", last_chunk, int(np.asarray(state.step)[0]))
        head["selected_chunks"] = summary.get("selected_chunks")
        ckpt.save(out / "policy.ckpt", final_nets, head)
        if final_eval:
            res, ens = final_evaluation(trainer, final_nets, out)
            summary["final_eval"] = aggregate_evals(res)
            if ens:
                summary["final_eval_ensemble"] = aggregate_evals(ens)
        ckpt.atomic_write_text(out / "summary.json", json.dumps(summary, indent=2))
    summary["state"] = state
    return summary


def aggregate_evals(results: list[dict]) -> dict:
    """Mean and standard deviation over seeds of every numeric metric (None entries, e.g.
    time_to_cross without a success, are left out of that metric)."""
    metrics = [r.get("metrics", r) for r in results]
    keys = [k for k in metrics[0] if all(isinstance(m.get(k), int | float | type(None))
                                         for m in metrics)]
    out = {}
    for k in keys:
        vals = [float(m[k]) for m in metrics if m.get(k) is not None]
        if vals:
            out[k] = {"mean": float(np.mean(vals)), "std": float(np.std(vals)),
                      "per_seed": [None if m.get(k) is None else float(m[k]) for m in metrics]}
    return out
