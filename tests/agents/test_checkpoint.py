"""Checkpoints: bit-exact round trip; truncated, foreign, other-version and damaged files
refused; policy checkpoints load from their header alone."""

from __future__ import annotations

import json
import re
import struct

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.agents import checkpoint as ckpt
from hybridhrl.agents.learned import init_networks, spec_from_config
from hybridhrl.train.config import load_preset


@pytest.fixture(scope="module")
def config():
    return load_preset("smoke", scenario="go_straight", agent="hybrid2", num_seeds=2).to_dict()


@pytest.fixture(scope="module")
def nets(config):
    spec = spec_from_config(config)
    return jax.vmap(lambda k: init_networks(k, spec))(jax.random.split(jax.random.PRNGKey(3), 2))


def leaves_equal(a, b):
    la = jax.tree_util.tree_leaves(eqx.filter(a, eqx.is_array))
    lb = jax.tree_util.tree_leaves(eqx.filter(b, eqx.is_array))
    assert len(la) == len(lb)
    return all(x.dtype == y.dtype and np.array_equal(np.asarray(x), np.asarray(y))
               for x, y in zip(la, lb, strict=True))


def header(config, kind="policy"):
    return {"kind": kind, "config": config, "scenario": config["scenario"],
            "agent": config["agent"], "step": 4, "chunk": 0}


def rewrite_header(path, edit):
    """Rewrite the JSON header of the checkpoint at `path` with `edit(header) -> header`."""
    raw = path.read_bytes()
    m = len(ckpt.MAGIC)
    (n,) = struct.unpack("<Q", raw[m:m + 8])
    hb = json.dumps(edit(json.loads(raw[m + 8:m + 8 + n]))).encode()
    path.write_bytes(raw[:m] + struct.pack("<Q", len(hb)) + hb + raw[m + 8 + n:])


def test_round_trip_bit_exact(tmp_path, config, nets):
    path = tmp_path / "p.ckpt"
    ckpt.save(path, nets, header(config))
    head, loaded = ckpt.load(path, ckpt.policy_like(config), kind="policy")
    assert head["format_version"] == ckpt.FORMAT_VERSION and head["step"] == 4
    assert head["config"] == config
    assert leaves_equal(nets, loaded)
    assert not list(tmp_path.glob(".*.tmp"))  # the temporary file was renamed away


def test_truncated_refused(tmp_path, config, nets):
    path = tmp_path / "p.ckpt"
    ckpt.save(path, nets, header(config))
    raw = path.read_bytes()
    for cut in (len(raw) - 10, 30, 10):
        path.write_bytes(raw[:cut])
        with pytest.raises(ckpt.CheckpointError, match="truncated|bad magic"):
            ckpt.read_header(path)


def test_other_version_and_foreign_refused(tmp_path, config, nets):
    path = tmp_path / "p.ckpt"
    ckpt.save(path, nets, header(config))
    rewrite_header(path, lambda h: {**h, "format_version": 99})
    with pytest.raises(ckpt.CheckpointError, match="format version 99"):
        ckpt.read_header(path)
    foreign = tmp_path / "f.ckpt"
    foreign.write_bytes(b"\x80\x04 a pickle, or anything else")
    with pytest.raises(ckpt.CheckpointError, match="not a hybridhrl checkpoint"):
        ckpt.read_header(foreign)
    with pytest.raises(ckpt.CheckpointError, match="does not exist"):
        ckpt.read_header(tmp_path / "missing.ckpt")


@pytest.mark.parametrize("edit,match", [
    (lambda h: [h], "JSON list"),
    (lambda h: {k: v for k, v in h.items() if k != "config"}, "no 'config'"),
    (lambda h: {k: v for k, v in h.items() if k != "kind"}, "no 'kind'"),
    (lambda h: {k: v for k, v in h.items() if k != "scenario"}, "no 'scenario'"),
    (lambda h: {**h, "config": "x"}, "no 'config'"),
])
def test_damaged_header_refused(tmp_path, config, nets, edit, match):
    path = tmp_path / "p.ckpt"
    ckpt.save(path, nets, header(config))
    rewrite_header(path, edit)
    with pytest.raises(ckpt.CheckpointError, match=match):
        ckpt.read_header(path)


def test_config_this_version_cannot_read_is_refused(tmp_path, config, nets):
    path = tmp_path / "p.ckpt"
    ckpt.save(path, nets, header({k: v for k, v in config.items() if k != "network"}))
    with pytest.raises(ckpt.CheckpointError, match="cannot read"):
        ckpt.load_policy_checkpoint(path)


@pytest.mark.parametrize("edit,match", [
    (lambda c: {**c, "future_option": 1}, "does not know: 'future_option'"),
    (lambda c: {**c, "network": {**c["network"], "dropout": 0.1}},
     "does not know: 'network.dropout'"),
    (lambda c: {**c, "exploration": {**c["exploration"], "noise": 1}},
     "does not know: 'exploration.noise'"),
    (lambda c: {**c, "gamma": 2.0}, "cannot read (TrainConfig.gamma = 2.0 is out of range"),
])
def test_a_config_field_this_version_does_not_know_is_refused(tmp_path, config, nets, edit,
                                                               match):
    """A field from another version (or a value out of range) is refused by name, not
    ignored; options removed at their inert values still load."""
    from hybridhrl.train.config import check_checkpoint_config  # the CLI checks with it

    path = tmp_path / "p.ckpt"
    ckpt.save(path, nets, header(edit(config)))
    with pytest.raises(ckpt.CheckpointError, match=re.escape(match)):
        check_checkpoint_config(path, ckpt.read_header(path)["config"])
    ckpt.save(path, nets, header({**config, "grad_clip": 0.0}))  # removed, inert: read
    check_checkpoint_config(path, ckpt.read_header(path)["config"])
    assert ckpt.load_policy_checkpoint(path)[1]["config"]["grad_clip"] == 0.0


def test_corrupt_payload_and_wrong_kind(tmp_path, config, nets):
    path = tmp_path / "p.ckpt"
    ckpt.save(path, nets, header(config))
    raw = bytearray(path.read_bytes())
    raw[-5] ^= 0xFF
    path.write_bytes(bytes(raw))
    with pytest.raises(ckpt.CheckpointError, match="checksum"):
        ckpt.read_header(path)
    ckpt.save(path, nets, header(config, "train_state"))
    with pytest.raises(ckpt.CheckpointError, match="expected 'policy'"):
        ckpt.load(path, ckpt.policy_like(config), kind="policy")
    with pytest.raises(ckpt.CheckpointError, match="training state"):
        ckpt.load_policy_checkpoint(path)


def test_shape_mismatch_refused(tmp_path, config, nets):
    path = tmp_path / "p.ckpt"
    ckpt.save(path, nets, header(config))
    other = {**config, "network": {**config["network"], "hidden": [4]}}
    with pytest.raises(ckpt.CheckpointError, match="does not match"):
        ckpt.load(path, ckpt.policy_like(other))


def test_policy_checkpoint_loads_as_policy(tmp_path, config, nets):
    path = tmp_path / "p.ckpt"
    ckpt.save(path, nets, header(config))
    pol, head = ckpt.load_policy_checkpoint(path, seed=1)
    assert jnp.array_equal(pol.nets.behavior.mlp.layers[0].weight,
                           nets.behavior.mlp.layers[0].weight[1])
    assert pol.observation == config["observation"] and pol.spec == spec_from_config(config)
    with pytest.raises(ValueError, match="out of range"):
        ckpt.load_policy_checkpoint(path, seed=5)
    ens, _ = ckpt.load_policy_checkpoint(path, ensemble=True)
    obs = jnp.linspace(-1.0, 1.0, pol.spec.obs_size)
    q = jax.vmap(lambda n: n.behavior(obs))(nets)
    np.testing.assert_allclose(ens.nets.behavior(obs), q.mean(axis=0), rtol=1e-6)


def test_checkpoint_of_another_observation_is_evaluated_with_it(tmp_path, config):
    """A `conflict`-observation policy gets its own observation from the registry."""
    from hybridhrl.evaluate.harness import evaluate_policy
    from hybridhrl.evaluate.policies import env_for, load_policy

    conf = {**config, "observation": "conflict", "num_seeds": 1}
    spec = spec_from_config(conf)
    one = jax.vmap(lambda k: init_networks(k, spec))(jax.random.split(jax.random.PRNGKey(0), 1))
    path = tmp_path / "p.ckpt"
    ckpt.save(path, one, header(conf))
    pol = load_policy(str(path), conf["scenario"])
    assert env_for(conf["scenario"], pol).observation_size == 30
    res = evaluate_policy(conf["scenario"], pol, episodes=2)
    assert res["episodes"] == 2 and set(res["metrics"]) >= {"success", "collision"}
