"""Checkpoints: Equinox leaves plus a JSON header in one file, written atomically. No pickle.

File layout:
  MAGIC (16 bytes) | header length (8 bytes, little endian) | header (UTF-8 JSON) | payload
The payload is `equinox.tree_serialise_leaves` of the pytree; the header holds the format
version, the kind ('train_state' for resuming, 'policy' for the greedy networks of every
seed), the training config, scenario, agent, iteration step, chunk index, and the payload's
size and SHA-256, so that truncated or altered files are refused with a clear error.
Writes go to a temporary file in the same folder, are fsynced, then `os.replace`d.
"""

from __future__ import annotations

import hashlib
import io
import json
import struct
from pathlib import Path

import equinox as eqx

from hybridhrl._io import atomic_write_bytes

MAGIC = b"HYBRIDHRL-CKPT\x00\x01"
FORMAT_VERSION = 1
KINDS = ("train_state", "policy")


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used (truncated, foreign, other version, mismatch)."""




def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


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
    version = header.get("format_version")
    if version != FORMAT_VERSION:
        raise CheckpointError(f"checkpoint {str(path)!r} has format version {version!r}; this "
                              f"hybridhrl reads version {FORMAT_VERSION} only")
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
