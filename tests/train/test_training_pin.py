"""Speed work changes no result: a fixed-seed `smoke` training (2-layer left turn, one seed, two
chunks, options held for 3 steps as the other presets hold them for 5) gives, bit for bit,
the chunk metrics and the network bytes pinned in tests/train/data/smoke_training.json (the
training guard of issue 17, beside the rule's 500-case pin), at the users' compiler flags in
a subprocess (tests/optimized.py). A change to the world, the agents or the loop's results
regenerates the file on purpose, with the reason in its commit:

    python tests/train/test_training_pin.py          # rewrites the pinned file
    python tests/train/test_training_pin.py --json   # prints the run's fingerprint
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import equinox as eqx
import jax
import numpy as np

from hybridhrl.train.config import load_preset
from hybridhrl.train.loop import LEARNING_STATS, make_train, seed_keys

PIN = Path(__file__).parent / "data" / "smoke_training.json"
CHUNKS = 2
# The Q statistics among the learning statistics (not the losses): compared to 1e-6.
Q_STATS = tuple(p for p in LEARNING_STATS if p != "loss")


def fingerprint() -> dict:
    # A hold > 1, so that the held-option path of the targets is pinned too (with smoke's
    # hold of 1, the held-option bootstrap tried in d6cce28 changed nothing here).
    config = load_preset("smoke", "left_turn", "hybrid2", num_seeds=1, option_hold=3)
    program = make_train(config)
    state = program.init(seed_keys(0, 1))
    chunks = []
    for _ in range(CHUNKS):
        state, metrics = program.chunk(state)
        chunks.append({k: np.asarray(v).tolist() for k, v in sorted(metrics.items())})
    digest = hashlib.sha256()
    for leaf in jax.tree_util.tree_leaves(eqx.filter(state.nets, eqx.is_array)):
        digest.update(np.asarray(leaf).tobytes())
    return {"chunks": chunks, "nets_sha256": digest.hexdigest(),
            "steps": np.asarray(state.step).tolist(), "updates": np.asarray(state.updates).tolist()}


def test_smoke_training_gives_the_pinned_metrics_and_networks():
    from optimized import at_users_flags

    want = json.loads(PIN.read_text())
    got = at_users_flags(Path(__file__))
    assert got["steps"] == want["steps"] and got["updates"] == want["updates"]
    for i, (g, w) in enumerate(zip(got["chunks"], want["chunks"], strict=True)):
        # Metrics added after the pin was written (diagnostics) are not results: the pinned
        # ones must all be there and equal. The Q statistics are means over a batch whose
        # summation order XLA chooses for the host's vector width: an AVX2 host and an
        # AVX-512 host differ in their last bit (the networks' bytes and every result do not).
        exact = {k: v for k, v in w.items() if not k.startswith(Q_STATS)}
        assert {k: g.get(k) for k in exact} == exact, \
            f"chunk {i}: " + ", ".join(k for k in exact if g.get(k) != w[k])
        for k in set(w) - set(exact):
            np.testing.assert_allclose(g[k], w[k], rtol=1e-6, err_msg=f"chunk {i}: {k}")
    assert got["nets_sha256"] == want["nets_sha256"]


if __name__ == "__main__" and sys.argv[1:] == ["--json"]:
    print(json.dumps(fingerprint()))
elif __name__ == "__main__":
    PIN.write_text(json.dumps(fingerprint(), indent=1) + "\n")
    print(f"wrote {PIN}")
