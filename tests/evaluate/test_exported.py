"""The on-disk exported rollout programs: what the key names, a hit traces nothing, a damaged
entry is a miss, and a rollout through them is bit for bit the jitted one."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hybridhrl.env.params import default_params
from hybridhrl.evaluate import exported
from hybridhrl.evaluate.policies import env_for, load_policy
from hybridhrl.evaluate.rollout import case_keys, rollout

pytest.importorskip("flatbuffers")


class Scaled(eqx.Module):
    weight: jnp.ndarray  # an input of the program
    factor: float  # baked in
    activation: object = jnp.tanh


def scaled_sum(tree, x):
    return {"y": tree.activation(tree.weight * x * tree.factor)}


OUT = jax.tree_util.tree_structure({"y": 0})


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.setattr(exported, "cache_folder", lambda: tmp_path)
    exported._deserialize.cache_clear()
    yield tmp_path
    exported._deserialize.cache_clear()


def test_the_key_names_statics_shapes_and_structure_but_not_array_values():
    x = jnp.ones(3)
    key = lambda tree, arg=x, statics=(): exported.program_key("p", tree, (arg,), statics)  # noqa: E731
    base = key(Scaled(jnp.ones(3), 2.0))
    assert base == key(Scaled(jnp.full(3, 7.0), 2.0))  # weights are inputs
    others = [key(Scaled(jnp.ones(3), 2.5)), key(Scaled(jnp.ones(4), 2.0)),
              key(Scaled(jnp.ones(3), 2.0), jnp.ones(5)), key(Scaled(jnp.ones(3), 2.0),
                                                              statics=(1,)),
              key(Scaled(jnp.ones(3), 2.0, jax.nn.relu)),
              exported.program_key("q", Scaled(jnp.ones(3), 2.0), (x,))]
    assert len({base, *others}) == len(others) + 1


def test_parts_without_a_stable_name_make_the_program_uncacheable():
    class Plain:
        pass

    x = (jnp.ones(3),)
    for bad in (lambda v: v, Plain(), Plain().__init__):
        assert exported.program_key("p", Scaled(jnp.ones(3), 2.0, bad), x) is None
    assert exported._stable(jnp.tanh) == exported._stable(jnp.tanh) is not None


def test_a_miss_writes_the_program_and_a_hit_calls_it_without_tracing(folder):
    traced = []

    def fn(tree, x):
        traced.append(1)
        return scaled_sum(tree, x)

    tree, x = Scaled(jnp.arange(3.0), 2.0), jnp.ones(3)
    first = exported.cached_program("p", fn, tree, (x,), OUT)(x)
    assert len(list(folder.glob("*.jaxexport"))) == 1 and len(traced) == 1
    exported._deserialize.cache_clear()  # as in a new process
    again = exported.cached_program("p", fn, Scaled(jnp.arange(3.0) + 1, 2.0), (x,), OUT)
    got = again(x)
    assert len(traced) == 1
    # (eager tanh and the compiled one may differ in the last bit)
    np.testing.assert_allclose(first["y"], scaled_sum(tree, x)["y"], rtol=1e-6)
    np.testing.assert_allclose(got["y"], scaled_sum(Scaled(jnp.arange(3.0) + 1, 2.0), x)["y"],
                               rtol=1e-6)


def test_a_damaged_entry_is_a_miss_and_is_written_again(folder):
    tree, x = Scaled(jnp.arange(3.0), 2.0), jnp.ones(3)
    exported.cached_program("p", scaled_sum, tree, (x,), OUT)
    (path,) = folder.glob("*.jaxexport")
    path.write_bytes(b"not a program")
    exported._deserialize.cache_clear()
    got = exported.cached_program("p", scaled_sum, tree, (x,), OUT)(x)
    np.testing.assert_allclose(got["y"], scaled_sum(tree, x)["y"], rtol=1e-6)
    assert path.read_bytes() != b"not a program"


def test_the_cache_off_or_an_unstable_key_leaves_the_caller_to_jit(folder, monkeypatch):
    x = jnp.ones(3)
    assert exported.cached_program("p", scaled_sum, Scaled(x, 2.0, lambda v: v), (x,), OUT) is None
    monkeypatch.setattr(exported, "cache_folder", lambda: None)
    assert exported.cached_program("p", scaled_sum, Scaled(x, 2.0), (x,), OUT) is None
    assert not list(folder.glob("*"))


def test_a_program_that_returns_another_structure_is_refused(folder):
    x = jnp.ones(3)
    with pytest.raises(ValueError, match="not the declared"):
        exported.cached_program("p", scaled_sum, Scaled(x, 2.0), (x,),
                                jax.tree_util.tree_structure((0,)))


@pytest.mark.parametrize("trajectory", [False, True])
def test_a_rollout_through_the_exported_program_is_the_jitted_rollout(folder, monkeypatch,
                                                                      trajectory):
    policy = load_policy("scripted", "left_turn")
    env, params = env_for("left_turn", policy), default_params("left_turn", max_steps=40)
    keys = case_keys(3, 6)
    miss = rollout(env, policy, params, keys, chunk=4, trajectory=trajectory)
    exported._deserialize.cache_clear()
    hit = rollout(env, policy, params, keys, chunk=4, trajectory=trajectory)
    monkeypatch.setattr(exported, "cache_folder", lambda: None)
    plain = rollout(env, policy, params, keys, chunk=4, trajectory=trajectory)
    assert len(list(folder.glob("*.jaxexport"))) == 1
    assert (plain[1] is None) == (not trajectory)
    for a, b, c in zip(jax.tree_util.tree_leaves(miss), jax.tree_util.tree_leaves(hit),
                       jax.tree_util.tree_leaves(plain), strict=True):
        np.testing.assert_array_equal(a, c)
        np.testing.assert_array_equal(b, c)
    assert dataclasses.fields(miss[0]) == dataclasses.fields(plain[0])
