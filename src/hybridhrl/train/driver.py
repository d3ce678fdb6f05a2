"""The Python outer loop over compiled chunks: progress, logs, validation, model selection,
checkpoints, resume, and the final evaluation on the test cases.

Files written to `out_dir`:
  state.ckpt     the commit point: every seed's training state plus the run's bookkeeping
                 (curve rows, the kept best validation networks); resume reads only this
  curves.csv     one row per chunk and seed: training rates, rewards, epsilon, losses, and
                 test_* columns (held-out validation) on the rows where validation ran
  best.ckpt      with select_best: each seed's best validation networks so far (a policy)
  policy.ckpt    the shipped greedy networks of every seed (`hybridhrl evaluate --policy`)
  summary.json   config, wall-clock, steps and the final evaluation over seeds
  eval.json / eval_seed{i}.json  final evaluation on the test cases (harness format)
  eval_ensemble{g}.json  with ensemble_size K > 1: seeds gK .. gK+K-1 as one ensemble policy

Crash safety: state.ckpt is written atomically after a chunk (every `checkpoint_every`
chunks and at the end) and is the only file resume reads; curves.csv and best.ckpt are views
of the run rewritten from it on resume, and the final files are derived from it. A run killed
at any instant therefore resumes to exactly the result of the uninterrupted run.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from hybridhrl._io import atomic_write_json
from hybridhrl.agents import checkpoint as ckpt
from hybridhrl.agents.learned import ensemble_networks
from hybridhrl.env.rewards import OUTCOMES
from hybridhrl.evaluate.harness import evaluate_policy
from hybridhrl.evaluate.metrics import summarize
from hybridhrl.evaluate.seeds import NUM_TEST_CASES
from hybridhrl.train.config import TrainConfig
from hybridhrl.train.logs import TensorBoardLog, write_csv
from hybridhrl.train.loop import (
    LAYER_KEYS,
    LEARNING_STATS,
    TrainProgram,
    TrainState,
    make_train,
    seed_keys,
    validation_keys,
)


# ---------------------------------------------------------------------------- rows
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
            if k.startswith(LEARNING_STATS):
                row[k] = float(m[k][s])
        rows.append(row)
    return rows


def validation(program: TrainProgram, nets) -> list[dict]:
    """Held-out metrics (`evaluate.metrics` keys) of every seed's greedy networks (S, ...)
    on the run's validation cases."""
    rec = jax.device_get(program.validate(nets, validation_keys(program.config)))
    dt = float(program.eval_params.dt)
    return [summarize(jax.tree_util.tree_map(lambda a, s=s: a[s], rec), dt)
            for s in range(program.config.num_seeds)]


def validation_score(metrics: dict) -> float:
    """Model-selection score on the validation cases: the safe-success rate (a success that
    forced no hard brake: what success means on a road), ties broken by the mean return."""
    return float(metrics["safe_success"]) + 1e-4 * float(metrics["return"])


# ---------------------------------------------------------------------------- divergence
DIVERGENCE_FACTOR = 100.0  # a chunk's loss this many times the median of the earlier ones
DIVERGENCE_HISTORY = 3  # earlier chunks needed before a loss is judged


def diverging(rows: list[dict], new_rows: list[dict]) -> list[tuple[int, str, float, float]]:
    """(seed, loss column, this chunk's loss, median of the seed's earlier chunks) for every
    layer loss of `new_rows` (one chunk's rows) above DIVERGENCE_FACTOR times the median of
    that seed's earlier chunks in `rows` (at least DIVERGENCE_HISTORY of them, all positive):
    what a Q-network whose targets run away looks like in curves.csv."""
    out = []
    for row in new_rows:
        earlier = [r for r in rows if r["seed"] == row["seed"]]
        if len(earlier) < DIVERGENCE_HISTORY:
            continue
        for k, v in row.items():
            if not k.startswith("loss"):
                continue
            past = [r[k] for r in earlier if r.get(k) is not None and r[k] > 0]
            if len(past) < DIVERGENCE_HISTORY:
                continue
            median = float(np.median(past))
            if v > DIVERGENCE_FACTOR * median:
                out.append((int(row["seed"]), k, float(v), median))
    return out


def divergence_warning(chunk: int, seed: int, loss: str, value: float, median: float) -> str:
    return (f"warning: seed {seed}: {loss} = {value:.3g} in chunk {chunk} is "
            f"{value / median:.0f}x the median of its earlier chunks ({median:.3g}): the "
            "layer's Q-values may be diverging (curves.csv: qabs_*, qmax_*, td_*)")


# ---------------------------------------------------------------------------- model selection
class Best(NamedTuple):
    """Each seed's K = snapshot_ensemble best validation networks so far."""

    score: np.ndarray  # (S, K) validation scores, -inf for an empty slot
    chunk: np.ndarray  # (S, K) chunk of each kept network, -1 for an empty slot
    arrays: object  # array leaves of the networks, (S, K, ...)


def update_best(best: Best | None, nets, scores: np.ndarray, chunk: int, k: int) -> Best:
    """`best` with each seed's new networks in place of its worst kept ones when they score
    higher (the first K evaluations fill the K slots)."""
    arrays = eqx.filter(nets, eqx.is_array)
    if best is None:
        best = Best(score=np.full(scores.shape + (k,), -np.inf),
                    chunk=np.full(scores.shape + (k,), -1),
                    arrays=jax.tree_util.tree_map(lambda a: jnp.stack([a] * k, axis=1), arrays))
    worst = np.argmin(best.score, axis=1)  # (S,)
    better = scores > best.score[np.arange(scores.size), worst]
    if not better.any():
        return best
    slot = (np.arange(k)[None, :] == worst[:, None]) & better[:, None]  # (S, K)
    mask = jnp.asarray(slot)
    pick = lambda a, b: jnp.where(mask.reshape(mask.shape + (1,) * (b.ndim - 2)),  # noqa: E731
                                  a[:, None], b)
    return Best(score=np.where(slot, scores[:, None], best.score),
                chunk=np.where(slot, chunk, best.chunk),
                arrays=jax.tree_util.tree_map(pick, arrays, best.arrays))


def shipped(best: Best, like_nets, k: int):
    """(networks, scores, chunks) in the layout best.ckpt and policy.ckpt hold: (S, ...) and
    (S,) for K = 1, (S, K, ...) and (S, K) for a snapshot ensemble."""
    squeeze = (lambda x: x) if k > 1 else (lambda x: x[:, 0])
    static = eqx.filter(like_nets, eqx.is_array, inverse=True)
    nets = eqx.combine(jax.tree_util.tree_map(squeeze, best.arrays), static)
    return nets, squeeze(best.score), squeeze(best.chunk)


# ---------------------------------------------------------------------------- commit point
class Progress(NamedTuple):
    """Everything a run has committed after `chunks_done` chunks."""

    state: TrainState
    chunks_done: int
    rows: list
    best: Best | None


def header(config: TrainConfig, kind: str, chunk: int, step: int) -> dict:
    return {"kind": kind, "config": config.to_dict(), "scenario": config.scenario,
            "agent": config.agent, "chunk": chunk, "step": step, "num_seeds": config.num_seeds}


def _state_like(program: TrainProgram):
    return eqx.filter_eval_shape(program.init, seed_keys(0, program.config.num_seeds))


def _best_like(program: TrainProgram):
    k = program.config.snapshot_ensemble
    nets = _state_like(program).nets
    shaped = eqx.filter(nets, lambda x: isinstance(x, jax.ShapeDtypeStruct))
    return jax.tree_util.tree_map(
        lambda a: jax.ShapeDtypeStruct(a.shape[:1] + (k,) + a.shape[1:], a.dtype), shaped)


def save_progress(out: Path, config: TrainConfig, p: Progress) -> None:
    """Write state.ckpt: the training state, the kept best networks and the curve rows."""
    head = header(config, "train_state", p.chunks_done - 1, int(np.asarray(p.state.step)[0]))
    head["rows"] = p.rows
    head["best"] = None if p.best is None else {"score": p.best.score.tolist(),
                                                "chunk": p.best.chunk.tolist()}
    ckpt.save(out / "state.ckpt", (p.state, None if p.best is None else p.best.arrays), head)


def load_progress(out: Path, program: TrainProgram) -> Progress:
    """The committed progress of the run in `out` (its state.ckpt)."""
    path = out / "state.ckpt"
    head = ckpt.read_header(path)
    if not resumable_under(head.get("config"), program.config):
        raise ckpt.CheckpointError(
            f"checkpoint {str(path)!r} was written for another config; resume with the same "
            "preset and options (--steps may only grow), or use a fresh --out folder")
    has_best = head.get("best") is not None
    like = (_state_like(program), _best_like(program) if has_best else None)
    _, (state, arrays) = ckpt.load(path, like, kind="train_state")
    best = None
    if has_best:
        best = Best(score=np.asarray(head["best"]["score"], np.float64),
                    chunk=np.asarray(head["best"]["chunk"]), arrays=arrays)
    return Progress(state=state, chunks_done=int(head["chunk"]) + 1, rows=list(head["rows"]),
                    best=best)


def write_views(out: Path, program: TrainProgram, p: Progress) -> None:
    """The files derived from the progress: curves.csv and best.ckpt."""
    write_csv(out / "curves.csv", p.rows)
    if p.best is not None:
        k = program.config.snapshot_ensemble
        nets, score, chunk = shipped(p.best, p.state.nets, k)
        head = header(program.config, "policy", p.chunks_done - 1, -1)
        head["best_score"] = np.asarray(score).tolist()
        head["best_chunk"] = np.asarray(chunk).tolist()
        ckpt.save(out / "best.ckpt", nets, head)


def resumable_under(saved: dict | None, config: TrainConfig) -> bool:
    """Whether a training state saved under the config dict `saved` may go on under `config`:
    the same config, or the same with a larger `total_steps` (train on for longer). Nothing in
    the compiled program depends on `total_steps`, so training on from the shorter run gives
    the longer run exactly."""
    if not isinstance(saved, dict):
        return False
    now = config.to_dict()
    return saved == now or (config.total_steps > saved.get("total_steps", 0)
                            and {**saved, "total_steps": config.total_steps} == now)


# ---------------------------------------------------------------------------- final files
def final_evaluation(program: TrainProgram, nets, out: Path | None,
                     num_cases: int = NUM_TEST_CASES):
    """Evaluate every seed's shipped networks on the test cases, and with ensemble_size
    K > 1 every group of K seeds as an ensemble; write the eval JSON files (when `out`);
    return (per-seed, per-ensemble) result documents."""
    c = program.config
    cfg = c.to_dict()

    def evaluate(policy, name: str, **tags) -> dict:
        res = evaluate_policy(c.scenario, policy, policy_name=c.agent, episodes=num_cases,
                              params=program.eval_params, env=program.env,
                              chunk=min(250, num_cases))
        res.pop("records", None)
        res.update(tags)
        if out is not None:
            atomic_write_json(out / name, res)
        return res

    results = [evaluate(ckpt.policy_of(cfg, ckpt.seed_slice(nets, s, s + 1)),
                        f"eval_seed{s}.json", train_seed=s) for s in range(c.num_seeds)]
    if out is not None:
        atomic_write_json(out / "eval.json", results[0])
    k = c.ensemble_size
    ensembles = []
    for g in range(c.num_seeds // k if k > 1 else 0):
        group = ckpt.ensemble_members(ckpt.seed_slice(nets, g * k, (g + 1) * k),
                                      c.snapshot_ensemble)
        policy = program.policy(ensemble_networks(group))
        ensembles.append(evaluate(policy, f"eval_ensemble{g}.json",
                                  train_seeds=list(range(g * k, (g + 1) * k))))
    return results, ensembles


def seed_evaluations(out: Path, scenario: str, policies, name: str,
                     num_cases: int = NUM_TEST_CASES) -> list[dict]:
    """The harness's result documents of `policies` (one per training seed, in order) on the
    test cases, each written to out/eval_seed{s}.json and the first also to out/eval.json
    (the peer learners' and the distilled planner's final files)."""
    results = []
    for s, policy in enumerate(policies):
        res = evaluate_policy(scenario, policy, policy_name=name, episodes=num_cases,
                              chunk=min(250, num_cases))
        res.pop("records", None)
        res["train_seed"] = s
        atomic_write_json(out / f"eval_seed{s}.json", res)
        results.append(res)
    if results:
        atomic_write_json(out / "eval.json", results[0])
    return results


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


# ---------------------------------------------------------------------------- main loop
def run_training(config: TrainConfig, out_dir=None, *, seed: int = 0, resume: bool = False,
                 progress: bool = True, max_chunks: int | None = None, final_eval: bool = True,
                 test_cases: int = NUM_TEST_CASES, tensorboard_dir=None, log=print,
                 program: TrainProgram | None = None) -> dict:
    """Train `config.num_seeds` seeds side by side; returns a summary dict (with the final
    training state under "state").

    `max_chunks` stops after that many chunks in this call (as if interrupted; the state is
    committed first), so that a later `resume=True` call finishes the run. `tensorboard_dir`
    also writes the curves there as TensorBoard scalars (needs tensorboardX). `program`
    reuses an already compiled `make_train(config)`.
    """
    tb = TensorBoardLog(tensorboard_dir, config.num_seeds) if tensorboard_dir else None
    try:
        program = make_train(config) if program is None else program
        out = Path(out_dir) if out_dir is not None else None
        p = _start(program, out, seed, resume, log)
        p, wall = _train_chunks(program, out, p, progress, max_chunks, tb, log)
        return _finish(program, out, p, wall, final_eval, test_cases)
    finally:
        if tb is not None:
            tb.close()


def _start(program: TrainProgram, out: Path | None, seed: int, resume: bool, log) -> Progress:
    """The run's committed progress when resuming (its views rewritten from it), else a fresh
    start from `seed`."""
    c = program.config
    if resume and out is not None and (out / "state.ckpt").is_file():
        p = load_progress(out, program)
        write_views(out, program, p)
        log(f"resuming from chunk {p.chunks_done} of {c.num_chunks}")
        return p
    return Progress(state=program.init(seed_keys(seed, c.num_seeds)), chunks_done=0, rows=[],
                    best=None)


def _train_chunks(program: TrainProgram, out, p: Progress, show: bool, max_chunks, tb, log):
    """Run the remaining chunks (at most `max_chunks`); returns (progress, wall seconds).
    A layer loss that diverges (`diverging`) is warned about once per seed and layer."""
    c = program.config
    wall0 = time.time()
    bar = None
    warned = set()
    if show:
        from tqdm import tqdm

        bar = tqdm(total=c.num_chunks, initial=p.chunks_done, unit="chunk",
                   desc=f"{c.agent}/{c.scenario}")
    try:
        stop = c.num_chunks if max_chunks is None else min(c.num_chunks,
                                                           p.chunks_done + max_chunks)
        for chunk in range(p.chunks_done, stop):
            t0 = time.time()
            state, metrics = program.chunk(p.state)
            metrics = jax.device_get(metrics)
            rows = chunk_rows(metrics, chunk, c, time.time() - wall0)
            for seed, loss, value, median in diverging(p.rows, rows):
                if (seed, loss) not in warned:
                    warned.add((seed, loss))
                    (bar.write if bar is not None else log)(
                        divergence_warning(chunk, seed, loss, value, median))
            best = p.best
            last = chunk == c.num_chunks - 1
            if c.eval_every and ((chunk + 1) % c.eval_every == 0 or last):
                ev = validation(program, state.nets)
                for r, m in zip(rows, ev, strict=True):
                    r.update({f"test_{k}": v for k, v in m.items() if v is not None})
                if c.select_best:
                    scores = np.array([validation_score(m) for m in ev])
                    best = update_best(best, state.nets, scores, chunk, c.snapshot_ensemble)
            p = Progress(state=state, chunks_done=chunk + 1, rows=p.rows + rows, best=best)
            if tb is not None:
                tb.write(rows)
            if out is not None:
                if last or chunk + 1 == stop or (c.checkpoint_every
                                                 and (chunk + 1) % c.checkpoint_every == 0):
                    save_progress(out, c, p)  # the commit point
                write_views(out, program, p)
            if bar is not None:
                succ = float(np.sum(metrics["success"]) / max(np.sum(metrics["episodes"]), 1))
                sps = c.chunk_steps * c.num_envs * c.num_seeds / (time.time() - t0)
                bar.set_postfix(episodes=int(np.sum(metrics["total_episodes"])),
                                success=f"{succ:.2f}",
                                eps=f"{float(np.mean(metrics['epsilon'])):.2f}", sps=f"{sps:.0f}")
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return p, time.time() - wall0


def validation_curve(rows: list[dict], num_seeds: int) -> dict | None:
    """Each seed's best and last validation safe success, and the best's chunk, from the
    curves' rows; None without validation points. The best of many 200-case points sits
    above the last by chance (docs/experiments.md, "What the stability target can measure"):
    a gap of a few points is noise, not a collapse."""
    points = [[(int(r["chunk"]), float(r["test_safe_success"])) for r in rows
               if int(r["seed"]) == s and r.get("test_safe_success") is not None]
              for s in range(num_seeds)]
    if not all(points):
        return None
    best = [max(pts, key=lambda cv: cv[1]) for pts in points]
    return {"best": [v for _, v in best], "best_chunk": [ch for ch, _ in best],
            "last": [pts[-1][1] for pts in points]}


def _finish(program: TrainProgram, out, p: Progress, wall: float, final_eval: bool,
            test_cases: int) -> dict:
    """The summary; for a finished run also policy.ckpt, the final evaluation, summary.json."""
    c = program.config
    summary = {"config": c.to_dict(), "wall_s": wall, "chunks_done": p.chunks_done,
               "finished": p.chunks_done >= c.num_chunks,
               "steps_per_env": p.chunks_done * c.chunk_steps,
               "env_steps_per_seed": p.chunks_done * c.chunk_steps * c.num_envs}
    curve = validation_curve(p.rows, c.num_seeds)
    if curve is not None:
        summary["validation_safe_success"] = curve
    final_nets = p.state.nets
    if c.select_best and p.best is not None:
        final_nets, score, chunk = shipped(p.best, p.state.nets, c.snapshot_ensemble)
        summary["selected_chunks"] = np.asarray(chunk).tolist()
        summary["selected_validation_score"] = np.asarray(score, float).tolist()
    if summary["finished"] and out is not None:
        head = header(c, "policy", p.chunks_done - 1, int(np.asarray(p.state.step)[0]))
        head["selected_chunks"] = summary.get("selected_chunks")
        ckpt.save(out / "policy.ckpt", final_nets, head)
        if final_eval:
            res, ens = final_evaluation(program, final_nets, out, test_cases)
            summary["final_eval"] = aggregate_evals(res)
            if ens:
                summary["final_eval_ensemble"] = aggregate_evals(ens)
        atomic_write_json(out / "summary.json", summary)
    summary["state"] = p.state
    return summary
