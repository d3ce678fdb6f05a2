"""Atomic file writes shared by checkpoints, evaluation results and presets, and where the
shipped presets live."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

# The shipped presets (training configs, the rule's tuned thresholds): package data, so a
# non-editable install has them too.
CONFIG_DIR = Path(__file__).resolve().parent / "configs"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write `data` to `path` via a fsynced temporary file and os.replace. The file gets the
    permissions of an ordinary new file (0666 less the umask), not mkstemp's 0600."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fchmod(f.fileno(), 0o666 & ~_umask())
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    try:
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    except OSError:
        pass


def atomic_write_text(path, text: str) -> None:
    """Write `text` (UTF-8) to `path` atomically."""
    atomic_write_bytes(Path(path), text.encode("utf-8"))


def atomic_write_json(path, doc) -> None:
    """Write `doc` as indented JSON (newline-terminated) to `path` atomically."""
    atomic_write_bytes(Path(path), (json.dumps(doc, indent=2) + "\n").encode())
