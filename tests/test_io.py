"""Atomic writes: the content lands whole, with an ordinary file's permissions."""

from __future__ import annotations

import os
import stat

from hybridhrl._io import atomic_write_json, atomic_write_text


def test_atomic_writes_replace_the_file_with_ordinary_permissions(tmp_path):
    mask = os.umask(0o022)
    try:
        path = tmp_path / "sub" / "report.md"
        atomic_write_text(path, "one")
        atomic_write_text(path, "two")
        assert path.read_text() == "two"
        assert stat.S_IMODE(path.stat().st_mode) == 0o644
        atomic_write_json(tmp_path / "doc.json", {"a": 1})
        assert (tmp_path / "doc.json").read_text() == '{\n  "a": 1\n}\n'
        assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    finally:
        os.umask(mask)
