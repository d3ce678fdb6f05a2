"""Checkpoints: bit-exact round trip; truncated, foreign and other-version files refused."""

from __future__ import annotations

import json
import struct

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.train import checkpoint as ckpt
from hybridhrl.train.driver import state_like
from hybridhrl.train.loop import make_train, seed_keys


def leaves_equal(a, b):
    la = jax.tree_util.tree_leaves(eqx.filter(a, eqx.is_array))
    lb = jax.tree_util.tree_leaves(eqx.filter(b, eqx.is_array))
    assert len(la) == len(lb)
    return all(x.dtype == y.dtype and np.array_equal(np.asarray(x), np.asarray(y))
               for x, y in zip(la, lb, strict=True))


@pytest.fixture(scope="module")
def trained(tiny):
    trainer = make_train(tiny)
    state, _ = trainer.chunk(trainer.init(seed_keys(0, tiny.num_seeds)))
    return trainer, state


def header(tiny):
    return {"kind": "train_state", "config": tiny.to_dict(), "scenario": tiny.scenario,
            "agent": tiny.agent, "step": 4, "chunk": 0}


def test_round_trip_bit_exact(tmp_path, tiny, trained):
    trainer, state = trained
    path = tmp_path / "s.ckpt"
    ckpt.save(path, state, header(tiny))
    head, loaded = ckpt.load(path, state_like(trainer), kind="train_state")
    assert head["format_version"] == ckpt.FORMAT_VERSION and head["step"] == 4
    assert head["config"] == tiny.to_dict()
    assert leaves_equal(state, loaded)
    assert not list(tmp_path.glob(".*.tmp"))  # the temporary file was renamed away


def test_truncated_refused(tmp_path, tiny, trained):
    _, state = trained
    path = tmp_path / "s.ckpt"
    ckpt.save(path, state, header(tiny))
    raw = path.read_bytes()
    for cut in (len(raw) - 10, 30, 10):
        path.write_bytes(raw[:cut])
        with pytest.raises(ckpt.CheckpointError, match="truncated|bad magic"):
            ckpt.read_header(path)


def test_other_version_and_foreign_refused(tmp_path, tiny, trained):
    _, state = trained
    path = tmp_path / "s.ckpt"
    ckpt.save(path, state, header(tiny))
    raw = path.read_bytes()
    m = len(ckpt.MAGIC)
    (n,) = struct.unpack("<Q", raw[m:m + 8])
    head = json.loads(raw[m + 8:m + 8 + n])
    head["format_version"] = 99
    hb = json.dumps(head).encode()
    path.write_bytes(raw[:m] + struct.pack("<Q", len(hb)) + hb + raw[m + 8 + n:])
    with pytest.raises(ckpt.CheckpointError, match="format version 99"):
        ckpt.read_header(path)
    foreign = tmp_path / "f.ckpt"
    foreign.write_bytes(b"\x80\x04 a pickle, or anything else")
    with pytest.raises(ckpt.CheckpointError, match="not a hybridhrl checkpoint"):
        ckpt.read_header(foreign)
    with pytest.raises(ckpt.CheckpointError, match="does not exist"):
        ckpt.read_header(tmp_path / "missing.ckpt")


def test_corrupt_payload_and_wrong_kind(tmp_path, tiny, trained):
    trainer, state = trained
    path = tmp_path / "s.ckpt"
    ckpt.save(path, state, header(tiny))
    raw = bytearray(path.read_bytes())
    raw[-5] ^= 0xFF
    path.write_bytes(bytes(raw))
    with pytest.raises(ckpt.CheckpointError, match="checksum"):
        ckpt.read_header(path)
    ckpt.save(path, state, header(tiny))
    with pytest.raises(ckpt.CheckpointError, match="expected 'policy'"):
        ckpt.load(path, state_like(trainer), kind="policy")


def test_config_mismatch_refused(tmp_path, tiny, trained):
    _, state = trained
    path = tmp_path / "s.ckpt"
    ckpt.save(path, state, header(tiny))
    other = make_train(tiny.replace(network={"hidden": [4]}))
    with pytest.raises(ckpt.CheckpointError, match="does not match"):
        ckpt.load(path, state_like(other))


def test_policy_checkpoint_loads_as_policy(tmp_path, tiny, trained):
    from hybridhrl.train.driver import load_policy_checkpoint, policy_header

    _, state = trained
    path = tmp_path / "p.ckpt"
    ckpt.save(path, state.nets, policy_header(tiny, "policy", 0, 4))
    pol, head = load_policy_checkpoint(path, seed=1)
    w_saved = state.nets.behavior.mlp.layers[0].weight[1]
    assert jnp.array_equal(pol.nets.behavior.mlp.layers[0].weight, w_saved)
    with pytest.raises(ValueError, match="seed"):
        load_policy_checkpoint(path, seed=5)
    from hybridhrl.commands.policies import policy_env, resolve_policy

    env = policy_env(str(path), tiny.scenario)  # `hybridhrl render --train-seed`
    assert callable(resolve_policy(str(path), env, env.default_params, train_seed=1))
    for name, seed, match in ((str(path), 5, "out of range"), ("rule", 0, "not a checkpoint"),
                              ("scripted", 1, "not a checkpoint")):
        with pytest.raises(ValueError, match=match):
            resolve_policy(name, env, env.default_params, train_seed=seed)


def test_checkpoint_of_another_observation_is_evaluated_with_it(tmp_path, tiny):
    """A `conflict`-observation policy gets its own observation from the harness and render."""
    from hybridhrl.commands.policies import policy_env
    from hybridhrl.evaluate.harness import evaluate_policy
    from hybridhrl.evaluate.policies import env_for, load_policy
    from hybridhrl.train.driver import policy_header

    config = tiny.replace(observation="conflict", num_seeds=1)
    trainer = make_train(config)
    state = trainer.init(seed_keys(0, 1))
    path = tmp_path / "p.ckpt"
    ckpt.save(path, state.nets, policy_header(config, "policy", 0, 0))
    pol = load_policy(str(path), config.scenario)
    assert env_for(config.scenario, pol).observation_size == 30
    assert policy_env(str(path), config.scenario).config.observation == "conflict"
    assert policy_env(str(tmp_path), config.scenario).config.observation == "paper"
    res = evaluate_policy(config.scenario, pol, episodes=2)
    assert res["episodes"] == 2
