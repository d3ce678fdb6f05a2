"""The compiled training loop: determinism, seeds, no retracing, interrupt and resume."""

from __future__ import annotations

import csv
import os

import equinox as eqx
import jax
import numpy as np
import pytest

from hybridhrl.agents.checkpoint import CheckpointError, load_policy_checkpoint
from hybridhrl.train.driver import run_training
from hybridhrl.train.loop import make_train, seed_keys


def arrays(tree):
    return [np.asarray(x) for x in jax.tree_util.tree_leaves(eqx.filter(tree, eqx.is_array))]


def same(a, b):
    return all(np.array_equal(x, y) for x, y in zip(arrays(a), arrays(b), strict=True))


@pytest.fixture(scope="module")
def program(tiny):
    return make_train(tiny)


def quiet(*_):
    pass


def test_seeds_differ_and_a_seed_repeats_exactly(program):
    s1, m1 = program.chunk(program.init(seed_keys(0, 2)))
    s2, m2 = program.chunk(program.init(seed_keys(0, 2)))
    assert same(s1, s2)
    assert all(np.array_equal(np.asarray(m1[k]), np.asarray(m2[k])) for k in m1)
    w = np.asarray(s1.nets.behavior.mlp.layers[0].weight)
    assert not np.array_equal(w[0], w[1])  # the two seeds differ
    obs = np.asarray(s1.slots.obs)
    assert not np.array_equal(obs[0], obs[1])
    # No retracing: one compiled chunk for repeated calls with the same shapes.
    program.chunk(s1)
    assert program.chunk._cache_size() == 1


def test_replay_and_counters_advance(program):
    s, m = program.chunk(program.init(seed_keys(1, 2)))
    assert np.asarray(s.step).tolist() == [4, 4]
    assert np.asarray(s.replay.size).tolist() == [8, 8]  # 4 iterations x 2 envs
    assert np.asarray(s.updates).tolist() == [2, 2]  # updates after the warmup of 2
    assert set(m) >= {"episodes", "success", "collision", "off_road", "timeout", "epsilon",
                      "loss_b", "loss_t", "loss_s"}


def test_option_replay_holds_one_entry_per_finished_option():
    from tests.train.conftest import tiny_config

    program = make_train(tiny_config(option_hold=2, num_seeds=1))
    s, _ = program.chunk(program.init(seed_keys(2, 1)))
    assert np.asarray(s.replay.size).tolist() == [8]  # 4 iterations x 2 envs
    assert np.asarray(s.option_replay.size).tolist() == [4]  # options end at steps 2 and 4
    r_b = np.asarray(s.replay.data.r_b)[0, :8].reshape(4, 2)  # (iteration, env)
    r_bn = np.asarray(s.option_replay.data.reward)[0, :4].reshape(2, 2)  # (option, env)
    np.testing.assert_allclose(r_bn, [r_b[0] + r_b[1], r_b[2] + r_b[3]], rtol=1e-6)
    obs = np.asarray(s.replay.data.obs)[0, :8].reshape(4, 2, -1)
    b_obs = np.asarray(s.option_replay.data.obs)[0, :4].reshape(2, 2, -1)
    np.testing.assert_array_equal(b_obs, obs[[0, 2]])  # each option's first state
    gamma = program.config.gamma
    np.testing.assert_allclose(np.asarray(s.option_replay.data.discount)[0, :4], gamma)


def test_option_runs_chain_each_envs_consecutive_options_and_learn():
    from tests.train.conftest import tiny_config

    config = tiny_config(option_hold=2, num_seeds=1, option_sequence=4, option_lambda=0.9,
                         total_steps=40, chunk_steps=40)
    program = make_train(config)
    s, m = program.chunk(program.init(seed_keys(2, 1)))
    data, links = s.option_replay.data, s.option_links
    size = int(s.option_replay.size[0])
    nxt = np.asarray(links.next)[0, :size]
    assert (nxt >= 0).sum() > size // 2  # most options have a successor
    obs, next_obs = np.asarray(data.obs)[0], np.asarray(data.next_obs)[0]
    for i in np.flatnonzero(nxt >= 0):  # a successor starts where its option ended
        np.testing.assert_array_equal(obs[nxt[i]], next_obs[i])
    discount = np.asarray(data.discount)[0, :size]
    assert (nxt[discount == 0] < 0).all()  # a termination ends the chain
    assert np.isfinite(np.asarray(m["loss_b"])).all() and float(m["loss_b"][0]) > 0


def test_chunk_metrics_carry_each_layers_q_statistics(program):
    _, m = program.chunk(program.init(seed_keys(6, 2)))
    for layer in ("b", "t", "s"):
        qabs, qmax, td = (np.asarray(m[f"{k}_{layer}"]) for k in ("qabs", "qmax", "td"))
        assert qabs.shape == (2,) and np.all(np.isfinite(qabs)), layer
        assert np.all(qmax >= qabs) and np.all(qmax > 0), layer  # a maximum is above the mean
        assert np.all(td > 0), layer


def test_update_alone_is_one_gradient_step_per_seed(program):
    s, _ = program.chunk(program.init(seed_keys(5, 2)))
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    s1, losses = program.update(keys, s)
    assert np.asarray(s1.updates).tolist() == (np.asarray(s.updates) + 1).tolist()
    assert not same(s1.nets, s.nets)
    assert same(s1.replay, s.replay) and same(s1.slots, s.slots)  # nothing but learning moves
    assert {k for k in losses if k.startswith("loss")} == {"loss_b", "loss_t", "loss_s"}
    assert set(losses) >= {"qabs_b", "qmax_t", "td_s"}  # each layer's Q statistics
    assert all(np.asarray(v).shape == (2,) for v in losses.values())
    s2, _ = program.update(keys, s)
    assert same(s1.nets, s2.nets)  # a pure function of its keys and state


def test_pure_train_matches_chunk_by_chunk(program, tiny):
    keys = seed_keys(3, 2)
    state, metrics = program.train(keys)
    s = program.init(keys)
    for _ in range(tiny.num_chunks):
        s, _ = program.chunk(s)
    assert metrics["episodes"].shape == (tiny.num_chunks, 2)
    w_a = np.asarray(state.nets.behavior.mlp.layers[0].weight)
    w_b = np.asarray(s.nets.behavior.mlp.layers[0].weight)
    np.testing.assert_allclose(w_a, w_b, rtol=1e-5, atol=1e-6)
    assert np.array_equal(np.asarray(state.step), np.asarray(s.step))


def test_every_architecture_trains_a_chunk():
    from tests.train.conftest import tiny_config

    for agent, losses in (("hybrid3", {"loss_b", "loss_p"}), ("ddqn", {"loss_q"}),
                          ("hybrid2-noheur", {"loss_b", "loss_t", "loss_s"})):
        program = make_train(tiny_config(agent=agent, num_seeds=1))
        s, m = program.chunk(program.init(seed_keys(4, 1)))
        assert {k for k in m if k.startswith("loss")} == losses, agent
        assert all(np.isfinite(np.asarray(m[k])).all() for k in losses), agent
        assert np.asarray(s.updates).tolist() == [2], agent


def test_interrupted_run_resumes_and_finishes(tmp_path, tiny, program):
    full = run_training(tiny, tmp_path / "full", seed=5, progress=False, final_eval=False,
                        program=program)
    part = run_training(tiny, tmp_path / "cut", seed=5, progress=False, final_eval=False,
                        max_chunks=1, log=quiet, program=program)
    assert not part["finished"] and (tmp_path / "cut" / "state.ckpt").is_file()
    assert not (tmp_path / "cut" / "policy.ckpt").exists()
    done = run_training(tiny, tmp_path / "cut", seed=5, progress=False, final_eval=False,
                        resume=True, log=quiet, program=program)
    assert done["finished"] and (tmp_path / "cut" / "policy.ckpt").is_file()
    assert same(full["state"], done["state"])
    with open(tmp_path / "cut" / "curves.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["chunk"]) for r in rows] == [c for c in range(tiny.num_chunks) for _ in (0, 1)]
    with open(tmp_path / "full" / "curves.csv") as f:
        rows_full = list(csv.DictReader(f))
    assert [r["episodes"] for r in rows] == [r["episodes"] for r in rows_full]


def test_resume_with_other_config_refused(tmp_path, tiny, program):
    run_training(tiny, tmp_path, seed=5, progress=False, final_eval=False, max_chunks=1,
                 log=quiet, program=program)
    with pytest.raises(CheckpointError, match="another config"):
        run_training(tiny.replace(learning_rate=0.5), tmp_path, resume=True, progress=False,
                     final_eval=False, log=quiet)


def test_a_finished_run_trains_on_to_a_larger_total_steps_exactly(tmp_path, tiny, program):
    short = tiny.replace(total_steps=2 * tiny.chunk_steps)
    assert run_training(short, tmp_path / "cut", seed=5, progress=False, final_eval=False,
                        log=quiet)["finished"]
    longer = run_training(tiny, tmp_path / "cut", seed=5, progress=False, final_eval=False,
                          resume=True, log=quiet, program=program)
    full = run_training(tiny, tmp_path / "full", seed=5, progress=False, final_eval=False,
                        program=program)
    assert longer["finished"] and same(full["state"], longer["state"])
    with pytest.raises(CheckpointError, match="--steps may only grow"):  # back to fewer
        run_training(short, tmp_path / "cut", resume=True, progress=False, final_eval=False,
                     log=quiet)


def test_select_best_keeps_validation_best_and_survives_resume(tmp_path, tiny):
    c = tiny.replace(eval_every=1, eval_cases=4, select_best=True)
    program = make_train(c)
    full = run_training(c, tmp_path / "a", progress=False, final_eval=False, program=program)
    run_training(c, tmp_path / "b", progress=False, final_eval=False, max_chunks=2, log=quiet,
                 program=program)
    resumed = run_training(c, tmp_path / "b", progress=False, final_eval=False, resume=True,
                           log=quiet, program=program)
    assert full["selected_chunks"] == resumed["selected_chunks"]
    assert all(0 <= ch < c.num_chunks for ch in full["selected_chunks"])
    with open(tmp_path / "a" / "curves.csv") as f:
        rows = list(csv.DictReader(f))
    # Every validation logs the README's four figures (curves.csv; TensorBoard's test/...).
    for key in ("test_success", "test_forced_brake", "test_safe_success", "test_comfortable"):
        assert all(0.0 <= float(r[key]) <= 1.0 for r in rows), key
    for s, ch in enumerate(full["selected_chunks"]):
        scores = [float(r["test_safe_success"]) + 1e-4 * float(r["test_return"]) for r in rows
                  if int(r["seed"]) == s]
        assert ch == int(np.argmax(scores))
    pol_a, head = load_policy_checkpoint(tmp_path / "a" / "policy.ckpt", seed=0)
    pol_b, _ = load_policy_checkpoint(tmp_path / "b" / "policy.ckpt", seed=0)
    assert head["selected_chunks"] == full["selected_chunks"]
    assert same(pol_a.nets, pol_b.nets)


def test_snapshot_ensemble_keeps_the_k_best_validation_checkpoints(tmp_path, tiny):
    from hybridhrl.agents import checkpoint as ckpt
    from hybridhrl.agents.networks import MeanQ
    from hybridhrl.train.driver import final_evaluation

    c = tiny.replace(eval_every=1, eval_cases=4, select_best=True, snapshot_ensemble=2)
    program = make_train(c)
    full = run_training(c, tmp_path / "a", progress=False, final_eval=False, program=program)
    with open(tmp_path / "a" / "curves.csv") as f:
        rows = list(csv.DictReader(f))
    for s, kept in enumerate(full["selected_chunks"]):
        scores = [float(r["test_success"]) + 1e-4 * float(r["test_return"]) for r in rows
                  if int(r["seed"]) == s]
        assert sorted(kept) == sorted(np.argsort(scores, kind="stable")[::-1][:2].tolist()) \
            or sorted(scores)[-2] == sorted(scores)[-3]  # a tie may keep either
    # Interrupted and resumed, it keeps the same snapshots.
    run_training(c, tmp_path / "b", progress=False, final_eval=False, max_chunks=2, log=quiet,
                 program=program)
    resumed = run_training(c, tmp_path / "b", progress=False, final_eval=False, resume=True,
                           log=quiet, program=program)
    assert resumed["selected_chunks"] == full["selected_chunks"]
    # The summary's validation curve covers the chunks before the interruption too.
    assert resumed["validation_safe_success"] == full["validation_safe_success"]
    assert full["validation_safe_success"]["last"] == [
        float(r["test_safe_success"]) for r in rows if int(r["chunk"]) == c.num_chunks - 1]
    pol, _ = load_policy_checkpoint(tmp_path / "a" / "policy.ckpt", seed=1)
    assert isinstance(pol.nets.behavior, MeanQ)
    assert pol.nets.behavior.stacked.mlp.layers[0].weight.shape[0] == 2
    ens, _ = load_policy_checkpoint(tmp_path / "a" / "policy.ckpt", ensemble=True)
    assert ens.nets.behavior.stacked.mlp.layers[0].weight.shape[0] == 4  # 2 seeds x 2
    # The final evaluation runs each seed's snapshot ensemble, and a seed group's.
    grouped = make_train(c.replace(ensemble_size=2))
    _, shipped = ckpt.load(tmp_path / "a" / "policy.ckpt",
                           ckpt.policy_like(grouped.config.to_dict()), kind="policy")
    res, groups = final_evaluation(grouped, shipped, tmp_path / "a", num_cases=4)
    assert len(res) == 2 and len(groups) == 1 and groups[0]["train_seeds"] == [0, 1]


def test_snapshot_ensemble_needs_select_best_and_enough_evaluations(tiny):
    with pytest.raises(ValueError, match="needs select_best"):
        tiny.replace(eval_every=1, snapshot_ensemble=2)
    with pytest.raises(ValueError, match="more than the run's 3 periodic evaluations"):
        tiny.replace(eval_every=1, select_best=True, snapshot_ensemble=4)


# ---------------------------------------------------------------- crash safety
class Killed(BaseException):
    """Stands for the process dying (not an Exception: nothing may catch it)."""


def _outputs(out):
    """What a finished run leaves that matters: the shipped networks, the selection, the
    final evaluation metrics."""
    import json

    head = load_policy_checkpoint(out / "policy.ckpt")[1]
    summary = json.loads((out / "summary.json").read_text())
    return ((out / "policy.ckpt").read_bytes()[-head["payload_bytes"]:],
            summary.get("selected_chunks"), summary["final_eval"]["success"]["per_seed"],
            summary["final_eval"]["return"]["per_seed"])


@pytest.mark.slow
def test_a_kill_before_or_after_any_file_write_resumes_to_the_same_result(tmp_path, tiny,
                                                                         monkeypatch):
    """The run of the issue's report, shortened: validation every chunk, two kept snapshots
    per seed, checkpoints every 2 chunks (one resumable checkpoint mid-run). Killed at every
    file write (just before its rename, or just after) and resumed, it ends exactly as the
    uninterrupted run."""
    c = tiny.replace(total_steps=4 * tiny.chunk_steps, eval_every=1, eval_cases=4,
                     select_best=True, snapshot_ensemble=2, checkpoint_every=2)
    program = make_train(c)
    kw = dict(seed=9, progress=False, test_cases=4, log=quiet, program=program)
    real_replace = os.replace
    writes = []

    def counting(src, dst, **k):
        writes.append(os.path.basename(dst))
        return real_replace(src, dst, **k)

    monkeypatch.setattr(os, "replace", counting)
    run_training(c, tmp_path / "ref", **kw)
    reference = _outputs(tmp_path / "ref")
    assert writes.count("state.ckpt") >= 2  # a checkpoint mid-run, then the last
    assert {"state.ckpt", "best.ckpt", "curves.csv", "policy.ckpt", "summary.json"} <= set(writes)
    for kill_at in range(len(writes)):
        for after in (False, True):
            calls = []

            def dying(src, dst, kill_at=kill_at, after=after, calls=calls, **k):
                calls.append(dst)
                if len(calls) - 1 == kill_at:
                    if after:
                        real_replace(src, dst, **k)
                    raise Killed(dst)
                return real_replace(src, dst, **k)

            out = tmp_path / f"k{kill_at}{'a' if after else 'b'}"
            monkeypatch.setattr(os, "replace", dying)
            with pytest.raises(Killed):
                run_training(c, out, **kw)
            monkeypatch.setattr(os, "replace", real_replace)
            run_training(c, out, resume=True, **kw)
            got = _outputs(out)
            assert got[1:] == reference[1:], (kill_at, after, writes[kill_at])
            assert got[0] == reference[0], (kill_at, after, writes[kill_at])


def test_loss_layer_statistics_and_chunk_reduction():
    from hybridhrl.train.loop import layer_stats, reduce_chunk

    q = jax.numpy.array([[1.0, -3.0], [0.5, 2.0]])
    st = layer_stats("loss_t", q, jax.numpy.array([-1.0, 0.5]))
    assert set(st) == {"qabs_t", "qmax_t", "td_t"}
    np.testing.assert_allclose([st["qabs_t"], st["qmax_t"], st["td_t"]], [1.625, 3.0, 0.75])
    v = jax.numpy.array([1.0, 4.0, 1.0])
    assert float(reduce_chunk("qmax_t", v)) == 4.0  # the chunk's largest |Q|
    assert float(reduce_chunk("qabs_t", v)) == 2.0 and float(reduce_chunk("loss_t", v)) == 2.0
    assert float(reduce_chunk("td_t", v)) == 2.0
    assert float(reduce_chunk("episodes", v)) == 6.0  # counts are summed


def test_under_commit_no_episode_goes_back_from_go_to_wait():
    """The loop acts through `hold_option`: with `network.commit`, along each env's stored
    steps no episode's option falls from GO (1) to WAIT (0); a step continues the episode
    where its state is the previous step's next state."""
    from tests.train.conftest import tiny_config

    steps, envs = 60, 4
    program = make_train(tiny_config(scenario="left_turn", num_seeds=1, num_envs=envs,
                                     total_steps=steps, chunk_steps=steps,
                                     replay_capacity=steps * envs, network={"hidden": (8,),
                                                                            "commit": True}))
    s, _ = program.chunk(program.init(seed_keys(5, 1)))
    data = s.replay.data
    option = np.asarray(data.option)[0].reshape(steps, envs)
    obs = np.asarray(data.obs)[0].reshape(steps, envs, -1)
    next_obs = np.asarray(data.next_obs)[0].reshape(steps, envs, -1)
    same_episode = np.all(obs[1:] == next_obs[:-1], axis=-1)
    assert (same_episode & (option[:-1] == 1)).sum() > 10  # GO held on, not vacuous
    assert not np.any(same_episode & (option[:-1] == 1) & (option[1:] == 0))
