"""Shared helpers of the command-line tests.

`refused(argv, words)` runs `hybridhrl.cli.main(argv)` in-process (in a fresh `tmp_path` as
the working folder) and checks the refusal contract of every subcommand: exit code 2,
exactly one stderr line `hybridhrl: error: ...` (containing `words`), no traceback, nothing
new under `tmp_path`, and no JIT compilation (validation comes before any compile).

`ckpts` is a session folder of checkpoints made once (no training): tiny policy checkpoints
of each scenario, a training state, and damaged files.
"""

from __future__ import annotations

import json

import jax
import jax.monitoring
import pytest

from hybridhrl import cli

_COMPILES = [0]


def _count_compiles(event, *args, **kwargs):
    if event.endswith("backend_compile_duration"):
        _COMPILES[0] += 1


jax.monitoring.register_event_duration_secs_listener(_count_compiles)


def compile_count() -> int:
    """XLA compilations so far in this process."""
    return _COMPILES[0]


def tree_of(root) -> set[str]:
    """Every file and folder under `root`, relative."""
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def one_error_line(capsys) -> str:
    """The one stderr line of a refused command (asserts there is exactly one)."""
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("hybridhrl: error: "), lines[0]
    return lines[0]


@pytest.fixture
def refused(tmp_path, capsys, monkeypatch):
    """`refused(argv, words=None) -> line`: the refusal contract (see the module doc)."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("HYBRIDHRL_JAX_CACHE", "0")

    def check(argv: list[str], words: str | None = None) -> str:
        before = tree_of(tmp_path)
        compiles = compile_count()
        capsys.readouterr()
        code = cli.main([str(a) for a in argv])
        line = one_error_line(capsys)
        assert code == 2, (code, line)
        assert tree_of(tmp_path) == before, f"left behind: {tree_of(tmp_path) - before}"
        assert compile_count() == compiles, "compiled before refusing"
        if words is not None:
            assert words in line, line
        return line

    return check


def make_policy_checkpoint(path, scenario: str, num_seeds: int = 2, kind: str = "policy"):
    """A policy (or, with kind='train_state', a state-like) checkpoint of fresh tiny
    networks of the smoke preset, as `hybridhrl train` writes it."""
    from hybridhrl.agents import checkpoint as ckpt
    from hybridhrl.agents.learned import init_networks, spec_from_config
    from hybridhrl.train.config import load_preset

    config = load_preset("smoke", scenario=scenario, agent="hybrid2", num_seeds=num_seeds,
                         network={"hidden": [8]}).to_dict()
    spec = spec_from_config(config)
    nets = jax.vmap(lambda k: init_networks(k, spec))(
        jax.random.split(jax.random.PRNGKey(0), num_seeds))
    ckpt.save(path, nets, {"kind": kind, "config": config, "scenario": config["scenario"],
                           "agent": config["agent"], "step": 0, "chunk": 0,
                           "num_seeds": num_seeds, "rows": [], "best": None})
    return path


@pytest.fixture(scope="session")
def ckpts(tmp_path_factory):
    """A folder of checkpoints and damaged files, made once:

    lt_run/policy.ckpt (left turn, 2 seeds), gs.ckpt (go straight), state.ckpt (a training
    state), truncated.ckpt, foreign.ckpt, model.pt (foreign, another suffix), empty_run/ (no
    policy.ckpt), bad_header.ckpt (the config unreadable), unknown_field.ckpt (its config
    carries a field this version does not know)."""
    root = tmp_path_factory.mktemp("ckpts")
    (root / "lt_run").mkdir()
    lt = make_policy_checkpoint(root / "lt_run" / "policy.ckpt", "left_turn")
    make_policy_checkpoint(root / "gs.ckpt", "go_straight")
    make_policy_checkpoint(root / "state.ckpt", "left_turn", kind="train_state")
    raw = lt.read_bytes()
    (root / "truncated.ckpt").write_bytes(raw[: len(raw) - 100])
    (root / "foreign.ckpt").write_bytes(b"\x80\x04 a pickle, or anything else")
    (root / "model.pt").write_bytes(b"PK\x03\x04 a zip of torch tensors")
    (root / "empty_run").mkdir()
    _rewrite_config(raw, root / "bad_header.ckpt", lambda c: {"agent": "hybrid2"})
    _rewrite_config(raw, root / "unknown_field.ckpt", lambda c: {**c, "future_option": 1})
    # Load the good one once: the small arrays loading makes are compiled here, not in a test.
    from hybridhrl.evaluate.policies import load_policy

    load_policy(str(root / "lt_run"), "left_turn", train_seed=1)
    load_policy(str(root / "lt_run"), "left_turn", ensemble=True)
    return root


def _rewrite_config(raw: bytes, path, edit) -> None:
    """Write `raw` (a checkpoint) to `path` with its header's config replaced by
    `edit(config)` (the payload checksum still matches)."""
    import struct

    from hybridhrl.agents import checkpoint as ckpt

    m = len(ckpt.MAGIC)
    (n,) = struct.unpack("<Q", raw[m:m + 8])
    head = json.loads(raw[m + 8:m + 8 + n])
    head["config"] = edit(head["config"])
    hb = json.dumps(head).encode()
    path.write_bytes(raw[:m] + struct.pack("<Q", len(hb)) + hb + raw[m + 8 + n:])


@pytest.fixture
def blocker(tmp_path):
    """A file where a folder is needed."""
    path = tmp_path / "a_file"
    path.write_text("not a folder")
    return path


def expand(argv: list[str], **paths) -> list[str]:
    """`argv` with '{name}' placeholders filled from `paths` (e.g. ckpts, blocker); other
    braces (JSON values) are left alone."""
    import re

    fill = lambda m: str(paths[m.group(1)]) if m.group(1) in paths else m.group(0)  # noqa: E731
    return [re.sub(r"\{(\w+)\}", fill, a) for a in argv]
