"""Checkpoints: Equinox leaves plus a JSON header in one file, written atomically. No pickle;
and the greedy policy of a policy checkpoint, loaded from its header alone.

File layout:
  MAGIC (16 bytes) | header length (8 bytes, little endian) | header (UTF-8 JSON) | payload
The payload is `equinox.tree_serialise_leaves` of the pytree; the header holds the format
version, the kind ('train_state' for resuming, 'policy' for the greedy networks of every
seed), the training config, scenario, agent, iteration step, chunk index, and the payload's
size and SHA-256, so that truncated or altered files are refused with a clear error.
Writes go to a temporary file in the same folder, are fsynced, then `os.replace`d.

A policy checkpoint holds the shipped networks of every training seed, leaves (S, ...) or,
with a snapshot ensemble of K checkpoints per seed, (S, K, ...); `load_policy_checkpoint`
rebuilds their shapes from the header's config (`agents.learned.spec_from_config`). A peer
learner's run (config `agent` 'ppo' or 'pqn', `hybridhrl.train.peer`) holds every seed's
network (`agents.ppo.PPOActor`, leaves (S, ...)); a distilled run's (config `agent`
'distill', `hybridhrl.train.distill`) every seed's network and threshold
(`agents.distilled.DistilledNets`).
"""

from __future__ import annotations

import hashlib
import io
import json
import struct
from pathlib import Path

import equinox as eqx
import jax

from hybridhrl._io import atomic_write_bytes
from hybridhrl.agents import distilled, ppo
from hybridhrl.agents.learned import (
    LearnedPolicy,
    ensemble_networks,
    init_networks,
    spec_from_config,
)
from hybridhrl.agents.names import DISTILL_AGENT, PEER_AGENTS

MAGIC = b"HYBRIDHRL-CKPT\x00\x01"
FORMAT_VERSION = 1
KINDS = ("train_state", "policy")
REQUIRED_HEADER = {"kind": str, "config": dict, "scenario": str}


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used (truncated, foreign, other version, mismatch)."""



def save(path, tree, header: dict) -> None:
    """Write `tree` (a pytree of arrays / Equinox modules) with `header` to `path`."""
    if header.get("kind") not in KINDS:
        raise ValueError(f"checkpoint kind = {header.get('kind')!r}; choose one of {KINDS}")
    buf = io.BytesIO()
    eqx.tree_serialise_leaves(buf, tree)
    payload = buf.getvalue()
    head = {**header, "format_version": FORMAT_VERSION, "payload_bytes": len(payload),
            "payload_sha256": hashlib.sha256(payload).hexdigest()}
    head_bytes = json.dumps(head, sort_keys=True).encode("utf-8")
    atomic_write_bytes(path, MAGIC + struct.pack("<Q", len(head_bytes)) + head_bytes + payload)


def _read(path) -> tuple[dict, bytes]:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist")
    raw = path.read_bytes()
    if not raw.startswith(MAGIC[:14]):
        raise CheckpointError(f"{str(path)!r} is not a hybridhrl checkpoint (bad magic bytes)")
    if raw[: len(MAGIC)] != MAGIC:
        raise CheckpointError(f"{str(path)!r} has an unknown checkpoint container version")
    if len(raw) < len(MAGIC) + 8:
        raise CheckpointError(f"checkpoint {str(path)!r} is truncated (no header)")
    (n,) = struct.unpack("<Q", raw[len(MAGIC): len(MAGIC) + 8])
    start = len(MAGIC) + 8
    if len(raw) < start + n:
        raise CheckpointError(f"checkpoint {str(path)!r} is truncated (header cut short)")
    try:
        header = json.loads(raw[start: start + n].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CheckpointError(f"checkpoint {str(path)!r} has a corrupt header: {err}") from None
    if not isinstance(header, dict):
        raise CheckpointError(f"checkpoint {str(path)!r} has a corrupt header: a JSON "
                              f"{type(header).__name__}, not an object")
    version = header.get("format_version")
    if version != FORMAT_VERSION:
        raise CheckpointError(f"checkpoint {str(path)!r} has format version {version!r}; this "
                              f"hybridhrl reads version {FORMAT_VERSION} only")
    for key, kind in REQUIRED_HEADER.items():
        if not isinstance(header.get(key), kind):
            raise CheckpointError(f"checkpoint {str(path)!r} has a corrupt header: no "
                                  f"{key!r} {kind.__name__}")
    payload = raw[start + n:]
    if len(payload) != header.get("payload_bytes"):
        raise CheckpointError(f"checkpoint {str(path)!r} is truncated: payload has "
                              f"{len(payload)} of {header.get('payload_bytes')} bytes")
    if hashlib.sha256(payload).hexdigest() != header.get("payload_sha256"):
        raise CheckpointError(f"checkpoint {str(path)!r} is corrupt (payload checksum mismatch)")
    return header, payload


def read_header(path) -> dict:
    """The validated header of the checkpoint at `path` (raises CheckpointError)."""
    return _read(path)[0]


def load(path, like, kind: str | None = None) -> tuple[dict, object]:
    """(header, tree) from `path`; `like` gives the structure (e.g. from eqx.filter_eval_shape)."""
    header, payload = _read(path)
    if kind is not None and header.get("kind") != kind:
        raise CheckpointError(f"checkpoint {str(path)!r} holds {header.get('kind')!r}, "
                              f"expected {kind!r}")
    try:
        tree = eqx.tree_deserialise_leaves(io.BytesIO(payload), like)
    except Exception as err:  # shape/structure mismatch inside equinox
        raise CheckpointError(
            f"checkpoint {str(path)!r} does not match its config: {err}") from None
    return header, tree


def policy_like(config: dict):
    """Shapes of the networks a policy checkpoint of training config `config` holds."""
    spec = spec_from_config(config)
    seeds, k = int(config["num_seeds"]), int(config.get("snapshot_ensemble", 1))
    one = lambda key: init_networks(key, spec)  # noqa: E731

    def stacked():  # traced only (the keys too): reading a checkpoint compiles nothing
        keys = jax.random.split(jax.random.PRNGKey(0), seeds * k).reshape(
            (seeds, k, 2) if k > 1 else (seeds, 2))
        return (jax.vmap(jax.vmap(one)) if k > 1 else jax.vmap(one))(keys)

    return eqx.filter_eval_shape(stacked)


def seed_slice(nets, lo: int, hi: int):
    """Seeds lo..hi-1 of stacked networks (hi = lo + 1 and squeezed: one seed's)."""
    if hi == lo + 1:
        return jax.tree_util.tree_map(lambda x: x[lo] if eqx.is_array(x) else x, nets)
    return jax.tree_util.tree_map(lambda x: x[lo:hi] if eqx.is_array(x) else x, nets)


def ensemble_members(nets, k: int):
    """Shipped networks of several seeds, (S, ...) or (S, K, ...) leaves, as one stack of
    ensemble members: (S, ...) or (S * K, ...)."""
    if k == 1:
        return nets
    return jax.tree_util.tree_map(
        lambda x: x.reshape((-1,) + x.shape[2:]) if eqx.is_array(x) else x, nets)


def policy_of(config: dict, nets, name: str | None = None):
    """The greedy `LearnedPolicy` of one seed's shipped networks (with a snapshot ensemble,
    (K, ...) leaves acting as one ensemble)."""
    if int(config.get("snapshot_ensemble", 1)) > 1:
        nets = ensemble_networks(nets)
    return LearnedPolicy(nets=nets, spec=spec_from_config(config),
                         name=name or config["agent"], observation=config["observation"])


def load_policy_checkpoint(path, seed: int = 0, ensemble: bool = False):
    """(greedy policy, header) of training seed `seed` in policy checkpoint `path`, or with
    `ensemble` the policy acting on the mean Q-values of all its seeds (and their snapshots).

    Raises CheckpointError for a file that is not a readable policy checkpoint and
    ValueError for a seed out of range."""
    header = read_header(path)
    if header["kind"] != "policy":
        raise CheckpointError(f"checkpoint {str(path)!r} is a training state (for `hybridhrl "
                              "train --resume`); evaluate the run's policy.ckpt or best.ckpt")
    config = header["config"]
    agent = config.get("agent")
    # The module that reads a peer run's or a distilled run's networks; None: HybridHRL / DDQN.
    module = ppo if agent in PEER_AGENTS else distilled if agent == DISTILL_AGENT else None
    if module is not None and ensemble:
        raise ValueError(f"ensemble: checkpoint {str(path)!r} holds a {agent} run's "
                         "networks; an ensemble averages the Q-values of a HybridHRL or DDQN "
                         "checkpoint's seeds")
    try:
        like = (module.policy_like if module else policy_like)(config)
    except (KeyError, TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint {str(path)!r} has a config this version cannot "
                              f"read ({type(err).__name__}: {err})") from None
    seeds = int(config["num_seeds"])
    if not ensemble and not 0 <= seed < seeds:
        raise ValueError(f"train_seed = {seed} is out of range; the checkpoint holds seeds "
                         f"0 to {seeds - 1}")
    _, nets = load(path, like, kind="policy")
    if ensemble:
        members = ensemble_members(nets, int(config.get("snapshot_ensemble", 1)))
        return LearnedPolicy(nets=ensemble_networks(members), spec=spec_from_config(config),
                             name=config["agent"], observation=config["observation"]), header
    one = seed_slice(nets, seed, seed + 1)
    return (module.policy_of if module else policy_of)(config, one), header
