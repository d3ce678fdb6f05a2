"""The compiled training loop: determinism, seeds, no retracing, interrupt and resume."""

from __future__ import annotations

import csv

import equinox as eqx
import jax
import numpy as np

from hybridhrl.train.driver import run_training
from hybridhrl.train.loop import make_train, seed_keys


def arrays(tree):
    return [np.asarray(x) for x in jax.tree_util.tree_leaves(eqx.filter(tree, eqx.is_array))]


def same(a, b):
    return all(np.array_equal(x, y) for x, y in zip(arrays(a), arrays(b), strict=True))


def test_seeds_differ_and_a_seed_repeats_exactly(tiny):
    trainer = make_train(tiny)
    s1, m1 = trainer.chunk(trainer.init(seed_keys(0, 2)))
    s2, m2 = trainer.chunk(trainer.init(seed_keys(0, 2)))
    assert same(s1, s2)
    assert all(np.array_equal(np.asarray(m1[k]), np.asarray(m2[k])) for k in m1)
    w = np.asarray(s1.nets.behavior.mlp.layers[0].weight)
    assert not np.array_equal(w[0], w[1])  # the two seeds differ
    obs = np.asarray(s1.slots.obs)
    assert not np.array_equal(obs[0], obs[1])
    # No retracing: one compiled chunk for repeated calls with the same shapes.
    trainer.chunk(s1)
    assert trainer.chunk._cache_size() == 1


def test_replay_and_counters_advance(tiny):
    trainer = make_train(tiny)
    s, m = trainer.chunk(trainer.init(seed_keys(1, 2)))
    assert np.asarray(s.step).tolist() == [4, 4]
    assert np.asarray(s.replay.size).tolist() == [8, 8]  # 4 iterations x 2 envs
    assert np.asarray(s.updates).tolist() == [2, 2]  # updates after the warmup of 2
    assert set(m) >= {"episodes", "success", "collision", "off_road", "timeout", "epsilon",
                      "loss_b", "loss_t", "loss_s"}


def test_option_replay_holds_one_entry_per_finished_option():
    from tests.train.conftest import tiny_config

    trainer = make_train(tiny_config(option_hold=2, num_seeds=1))
    s, _ = trainer.chunk(trainer.init(seed_keys(2, 1)))
    assert np.asarray(s.replay.size).tolist() == [8]  # 4 iterations x 2 envs
    assert np.asarray(s.option_replay.size).tolist() == [4]  # options end at steps 2 and 4
    r_b = np.asarray(s.replay.data["r_b"])[0, :8].reshape(4, 2)  # (iteration, env)
    r_bn = np.asarray(s.option_replay.data["r_bn"])[0, :4].reshape(2, 2)  # (option, env)
    np.testing.assert_allclose(r_bn, [r_b[0] + r_b[1], r_b[2] + r_b[3]], rtol=1e-6)
    obs = np.asarray(s.replay.data["obs"])[0, :8].reshape(4, 2, -1)
    b_obs = np.asarray(s.option_replay.data["b_obs"])[0, :4].reshape(2, 2, -1)
    np.testing.assert_array_equal(b_obs, obs[[0, 2]])  # each option's first state
    gamma = trainer.config.gamma
    np.testing.assert_allclose(np.asarray(s.option_replay.data["disc_bn"])[0, :4], gamma)


def test_pure_train_matches_chunk_by_chunk(tiny):
    trainer = make_train(tiny)
    keys = seed_keys(3, 2)
    state, metrics = trainer.train(keys)
    s = trainer.init(keys)
    for _ in range(tiny.num_chunks):
        s, _ = trainer.chunk(s)
    assert metrics["episodes"].shape == (tiny.num_chunks, 2)
    w_a = np.asarray(state.nets.behavior.mlp.layers[0].weight)
    w_b = np.asarray(s.nets.behavior.mlp.layers[0].weight)
    np.testing.assert_allclose(w_a, w_b, rtol=1e-5, atol=1e-6)
    assert np.array_equal(np.asarray(state.step), np.asarray(s.step))


def test_interrupted_run_resumes_and_finishes(tmp_path, tiny):
    full = run_training(tiny, tmp_path / "full", seed=5, progress=False, final_eval=False)
    part = run_training(tiny, tmp_path / "cut", seed=5, progress=False, final_eval=False,
                        max_chunks=1, log=lambda *a: None)
    assert not part["finished"] and (tmp_path / "cut" / "state.ckpt").is_file()
    assert not (tmp_path / "cut" / "policy.ckpt").exists()
    done = run_training(tiny, tmp_path / "cut", seed=5, progress=False, final_eval=False,
                        resume=True, log=lambda *a: None)
    assert done["finished"] and (tmp_path / "cut" / "policy.ckpt").is_file()
    assert same(full["state"], done["state"])
    with open(tmp_path / "cut" / "curves.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["chunk"]) for r in rows] == [c for c in range(tiny.num_chunks) for _ in (0, 1)]
    with open(tmp_path / "full" / "curves.csv") as f:
        rows_full = list(csv.DictReader(f))
    assert [r["episodes"] for r in rows] == [r["episodes"] for r in rows_full]


def test_resume_with_other_config_refused(tmp_path, tiny):
    import pytest

    from hybridhrl.train.checkpoint import CheckpointError

    run_training(tiny, tmp_path, seed=5, progress=False, final_eval=False, max_chunks=1,
                 log=lambda *a: None)
    with pytest.raises(CheckpointError, match="another config"):
        run_training(tiny.replace(learning_rate=0.5), tmp_path, resume=True, progress=False,
                     final_eval=False, log=lambda *a: None)


def test_a_finished_run_trains_on_to_a_larger_total_steps_exactly(tmp_path, tiny):
    import pytest

    from hybridhrl.train.checkpoint import CheckpointError

    short = tiny.replace(total_steps=2 * tiny.chunk_steps)
    assert run_training(short, tmp_path / "cut", seed=5, progress=False, final_eval=False,
                        log=lambda *a: None)["finished"]
    longer = run_training(tiny, tmp_path / "cut", seed=5, progress=False, final_eval=False,
                          resume=True, log=lambda *a: None)
    full = run_training(tiny, tmp_path / "full", seed=5, progress=False, final_eval=False)
    assert longer["finished"] and same(full["state"], longer["state"])
    with pytest.raises(CheckpointError, match="--steps may only grow"):  # back to fewer
        run_training(short, tmp_path / "cut", resume=True, progress=False, final_eval=False,
                     log=lambda *a: None)
    decaying = run_training(short.replace(lr_end_factor=0.5), tmp_path / "lr", seed=5,
                            progress=False, final_eval=False, log=lambda *a: None)
    assert decaying["finished"]
    with pytest.raises(CheckpointError, match="another config"):  # its schedule would change
        run_training(tiny.replace(lr_end_factor=0.5), tmp_path / "lr", resume=True,
                     progress=False, final_eval=False, log=lambda *a: None)


def test_select_best_keeps_validation_best_and_survives_resume(tmp_path, tiny):
    from hybridhrl.train.driver import load_policy_checkpoint

    c = tiny.replace(eval_every=1, eval_cases=4, select_best=True)
    full = run_training(c, tmp_path / "a", progress=False, final_eval=False)
    run_training(c, tmp_path / "b", progress=False, final_eval=False, max_chunks=2,
                 log=lambda *a: None)
    resumed = run_training(c, tmp_path / "b", progress=False, final_eval=False, resume=True,
                           log=lambda *a: None)
    assert full["selected_chunks"] == resumed["selected_chunks"]
    assert all(0 <= ch < c.num_chunks for ch in full["selected_chunks"])
    with open(tmp_path / "a" / "curves.csv") as f:
        rows = list(csv.DictReader(f))
    for s, ch in enumerate(full["selected_chunks"]):
        scores = [float(r["test_success"]) + 1e-4 * float(r["test_ret"]) for r in rows
                  if int(r["seed"]) == s]
        assert ch == int(np.argmax(scores))
    pol_a, head = load_policy_checkpoint(tmp_path / "a" / "policy.ckpt", seed=0)
    pol_b, _ = load_policy_checkpoint(tmp_path / "b" / "policy.ckpt", seed=0)
    assert head["selected_chunks"] == full["selected_chunks"]
    assert same(pol_a.nets, pol_b.nets)


def test_polyak_target_moves_tau_of_the_way():
    from hybridhrl.train.loop import _polyak

    online = {"w": np.array([1.0, 3.0], np.float32), "name": "static"}
    target = {"w": np.array([0.0, 1.0], np.float32), "name": "static"}
    out = _polyak(online, target, 0.25)
    np.testing.assert_allclose(out["w"], [0.25, 1.5])
    assert out["name"] == "static"


def test_soft_targets_and_clipping_train(tiny):
    # Soft targets: after an update the target differs from both its start and the online net.
    trainer = make_train(tiny.replace(target_tau=0.5, grad_clip=1.0, lr_end_factor=0.1))
    s0 = trainer.init(seed_keys(4, 2))
    s, m = trainer.chunk(s0)
    assert np.isfinite(np.asarray(m["loss_b"])).all()
    w0 = np.asarray(s0.target.behavior.mlp.layers[0].weight)
    wt = np.asarray(s.target.behavior.mlp.layers[0].weight)
    wo = np.asarray(s.nets.behavior.mlp.layers[0].weight)
    assert not np.allclose(wt, w0) and not np.allclose(wt, wo)


def test_demo_margin_loss_trains_and_flags_rule_transitions(tiny):
    trainer = make_train(tiny.replace(demo_margin_weight=1.0))
    s, m = trainer.chunk(trainer.init(seed_keys(5, 2)))
    assert np.isfinite(np.asarray(m["loss_b"])).all()
    demo = np.asarray(s.replay.data["demo"])[:, :8]
    assert set(np.unique(demo)) <= {0.0, 1.0}
    # The first period explores (the rule drives): its transitions are demonstrations.
    assert demo.max() == 1.0


def test_policy_ema_averages_the_online_networks_and_is_what_ships(tmp_path, tiny):
    from hybridhrl.train.driver import load_policy_checkpoint

    assert make_train(tiny).init(seed_keys(6, 2)).avg_nets is None  # off by default
    # tau 1: the average is the online network after every update.
    s1 = make_train(tiny.replace(policy_ema=1.0)).train(seed_keys(6, 2))[0]
    assert same(s1.avg_nets, s1.nets)
    # tau 0.1: it lags, away from both its start and the online networks.
    c = tiny.replace(policy_ema=0.1)
    trainer = make_train(c)
    s0 = trainer.init(seed_keys(6, 2))
    s = trainer.train(seed_keys(6, 2))[0]
    w = [np.asarray(t.behavior.mlp.layers[0].weight) for t in (s0.avg_nets, s.avg_nets, s.nets)]
    assert not np.allclose(w[1], w[0]) and not np.allclose(w[1], w[2])
    # Training acts with the online networks: the online run is the one without the average.
    assert same(s.nets, make_train(tiny).train(seed_keys(6, 2))[0].nets)
    # The shipped policy (and the one read back from the state checkpoint) is the average.
    out = run_training(c, tmp_path, seed=6, progress=False, final_eval=False)
    for name in ("policy.ckpt", "state.ckpt"):
        pol, _ = load_policy_checkpoint(tmp_path / name, seed=1)
        want = jax.tree_util.tree_map(lambda x: x[1] if eqx.is_array(x) else x,
                                      out["state"].avg_nets)
        assert same(pol.nets, want)


def test_snapshot_ensemble_keeps_the_k_best_validation_checkpoints(tmp_path, tiny):
    from hybridhrl.agents.networks import MeanQ
    from hybridhrl.train import checkpoint as ckpt
    from hybridhrl.train.driver import final_evaluation, load_policy_checkpoint, nets_like

    c = tiny.replace(eval_every=1, eval_cases=4, select_best=True, snapshot_ensemble=2)
    full = run_training(c, tmp_path / "a", progress=False, final_eval=False)
    with open(tmp_path / "a" / "curves.csv") as f:
        rows = list(csv.DictReader(f))
    for s, kept in enumerate(full["selected_chunks"]):
        scores = [float(r["test_success"]) + 1e-4 * float(r["test_ret"]) for r in rows
                  if int(r["seed"]) == s]
        assert sorted(kept) == sorted(np.argsort(scores, kind="stable")[::-1][:2].tolist()) \
            or sorted(scores)[-2] == sorted(scores)[-3]  # a tie may keep either
    # Interrupted and resumed, it keeps the same snapshots.
    run_training(c, tmp_path / "b", progress=False, final_eval=False, max_chunks=2,
                 log=lambda *a: None)
    resumed = run_training(c, tmp_path / "b", progress=False, final_eval=False, resume=True,
                           log=lambda *a: None)
    assert resumed["selected_chunks"] == full["selected_chunks"]
    pol, _ = load_policy_checkpoint(tmp_path / "a" / "policy.ckpt", seed=1)
    assert isinstance(pol.nets.behavior, MeanQ)
    assert pol.nets.behavior.stacked.mlp.layers[0].weight.shape[0] == 2
    ens, _ = load_policy_checkpoint(tmp_path / "a" / "policy.ckpt", ensemble=True)
    assert ens.nets.behavior.stacked.mlp.layers[0].weight.shape[0] == 4  # 2 seeds x 2
    # The final evaluation runs each seed's snapshot ensemble, and a seed group's.
    grouped = make_train(c.replace(ensemble_size=2))
    _, shipped = ckpt.load(tmp_path / "a" / "policy.ckpt", nets_like(grouped), kind="policy")
    res, groups = final_evaluation(grouped, shipped, tmp_path / "a", num_cases=4)
    assert len(res) == 2 and len(groups) == 1 and groups[0]["train_seeds"] == [0, 1]


def test_snapshot_ensemble_needs_select_best_and_enough_evaluations(tiny):
    import pytest

    with pytest.raises(ValueError, match="needs select_best"):
        tiny.replace(eval_every=1, snapshot_ensemble=2)
    with pytest.raises(ValueError, match="more than the run's 3 periodic evaluations"):
        tiny.replace(eval_every=1, select_best=True, snapshot_ensemble=4)
