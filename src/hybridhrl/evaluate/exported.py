"""Rollout programs kept on disk as `jax.export` programs: a repeated command skips the
tracing and lowering of its rollout, not only the XLA compile.

JAX's persistent compilation cache (`harness.enable_compilation_cache`) spares a repeated
`hybridhrl evaluate` its XLA compile, but not the Python tracing and lowering that come first
(0.8 s of the rollout; a warm `hybridhrl evaluate --scenario left-turn --policy rule` takes
3.8 s with this cache against 4.4 s without, a first call 0.7 s more: docs/benchmarks.md). Where
that cache is on, the rollout of a (world, policy, shapes) is also written, serialized, under
`<cache>/exported/`; the next process with the same key deserializes it and calls it (its
compile then hits the persistent cache). `HYBRIDHRL_JAX_CACHE=0` turns both off.

The key (`program_key`) covers everything that shapes the program: the hybridhrl source (any
edit misses), the jax and jaxlib versions, the device kind, `XLA_FLAGS`, the pytree
structure and the static (non-array) parts of the world, the policy and the params by their
repr, the shapes and dtypes of the arrays, and the rollout's own statics. Arrays (network
weights, numeric params) are the program's inputs, not part of it: a new checkpoint of the
same architecture reuses the program. A static part without a stable repr (an object shown
by its address, a lambda or closure, a bound method) makes the program uncacheable: it is
traced and jitted as before. Entries are never evicted (as JAX's own cache): delete the
folder to reclaim it.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import inspect
import os
import re
from collections.abc import Callable
from pathlib import Path

import equinox as eqx
import jax

import hybridhrl
from hybridhrl._io import atomic_write_bytes

SUBDIR = "exported"
_ADDRESS = re.compile(r" at 0x[0-9a-fA-F]+")


def source_digest() -> str:
    """sha256 of this hybridhrl's source (every .py and .json file of the package)."""
    root = Path(hybridhrl.__file__).parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*")):
        if path.suffix in (".py", ".json") and "__pycache__" not in path.parts:
            digest.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def _stable(obj) -> str | None:
    """A repr of a static leaf that is the same in every process, or None."""
    owner = getattr(obj, "__self__", None)
    if owner is not None and not inspect.ismodule(owner):  # a bound method: the state of its
        return None                                        # instance is not in its name
    if callable(obj) and not isinstance(obj, type) and hasattr(obj, "__qualname__"):
        name = f"{getattr(obj, '__module__', '?')}.{obj.__qualname__}"
        return None if "<" in name else name  # a lambda or a closure: no stable name
    text = repr(obj)
    return None if _ADDRESS.search(text) else text


def program_key(name: str, tree, args=(), statics=()) -> str | None:
    """The cache key of program `name` over pytree `tree` (its arrays are inputs, the rest
    is baked in), extra array arguments `args` and hashable `statics`; None when some static
    part has no stable repr."""
    dynamic, static = eqx.partition(tree, eqx.is_array)
    leaves, treedef = jax.tree_util.tree_flatten(static)
    texts = [_stable(leaf) for leaf in leaves]
    structure = str(treedef)
    if any(t is None for t in texts) or _ADDRESS.search(structure):
        return None
    shapes = [(a.shape, str(a.dtype)) for a in jax.tree_util.tree_leaves((dynamic, args))]
    device = jax.devices()[0]
    parts = (name, source_digest(), jax.__version__, importlib.metadata.version("jaxlib"),
             device.platform, device.device_kind, os.environ.get("XLA_FLAGS", ""),
             structure, str(jax.tree_util.tree_structure(dynamic)), *texts, repr(shapes),
             repr(tuple(statics)))
    return hashlib.sha256("\0".join(map(str, parts)).encode()).hexdigest()


def cache_folder() -> Path | None:
    """`<compilation cache>/exported` when JAX's persistent compilation cache is on."""
    where = jax.config.jax_compilation_cache_dir
    return None if not where else Path(where) / SUBDIR


def cached_program(name: str, fn: Callable, tree, example_args, out_tree,
                   statics=()) -> Callable | None:
    """`program(*args) -> fn(tree, *args)` from the on-disk cache (written there on a miss),
    or None when the cache is off, the key unstable or serialization unavailable (the caller
    then jits as usual). `fn` is pure and returns a pytree of arrays of structure `out_tree`
    (a PyTreeDef the caller knows without tracing: a hit traces nothing; a mismatch is an
    error when it is exported); `example_args`: arrays of the shapes every call passes;
    `statics`: whatever else shapes the program (with stable reprs). Within a process the
    same key gives the same deserialized program, so its compiled form is reused."""
    folder = cache_folder()
    key = None if folder is None else program_key(name, tree, example_args, statics)
    if key is None:
        return None
    dynamic, static = eqx.partition(tree, eqx.is_array)
    flat, treedef = jax.tree_util.tree_flatten(dynamic)

    def flat_fn(flat, *args):
        leaves, got = jax.tree_util.tree_flatten(
            fn(eqx.combine(jax.tree_util.tree_unflatten(treedef, flat), static), *args))
        if got != out_tree:
            raise ValueError(f"program {name!r} returns {got}, not the declared {out_tree}")
        return leaves

    path = str(folder / f"{key}.jaxexport")
    exported = _load(path)
    if exported is None and _save(path, flat_fn, flat, example_args):
        exported = _load(path)
    if exported is None:
        return None
    return lambda *args: jax.tree_util.tree_unflatten(out_tree, exported.call(flat, *args))


@functools.lru_cache(maxsize=64)
def _deserialize(path: str):
    """The program in `path` (raises if unreadable; failures are not remembered)."""
    return jax.export.deserialize(bytearray(Path(path).read_bytes()))


def _load(path: str):
    try:
        return _deserialize(path)
    except Exception:  # noqa: BLE001 - missing, damaged or foreign: a miss, rewritten
        return None


def _save(path: str, flat_fn, flat, example_args) -> bool:
    try:
        exported = jax.export.export(jax.jit(flat_fn))(flat, *example_args)
        atomic_write_bytes(Path(path), exported.serialize())
    except (ImportError, OSError):  # no flatbuffers, or a read-only cache: not cached
        return False
    return True
