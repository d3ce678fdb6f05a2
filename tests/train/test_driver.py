"""The driver's pure bookkeeping on the curve rows: the divergence check, the validation curve."""

from __future__ import annotations

from hybridhrl.train.driver import DIVERGENCE_FACTOR, divergence_warning, diverging


def rows(seed, losses, key="loss_b"):
    return [{"chunk": i, "seed": seed, key: v} for i, v in enumerate(losses)]


def test_a_loss_far_above_its_earlier_median_is_reported_once_judged():
    history = rows(0, [0.3, 0.2, 0.25]) + rows(1, [0.3, 0.2, 0.25])
    new = [{"chunk": 3, "seed": 0, "loss_b": 0.25 * DIVERGENCE_FACTOR * 1.01},
           {"chunk": 3, "seed": 1, "loss_b": 0.25 * DIVERGENCE_FACTOR * 0.99}]
    hits = diverging(history, new)
    assert [(s, k) for s, k, _, _ in hits] == [(0, "loss_b")]  # seed 1 stays under the bound
    assert hits[0][3] == 0.25  # the median of seed 0's earlier chunks


def test_too_short_a_history_or_a_non_loss_column_is_not_judged():
    assert diverging(rows(0, [0.1, 0.1]), [{"chunk": 2, "seed": 0, "loss_b": 1e6}]) == []
    history = rows(0, [0.1, 0.1, 0.1], key="qmax_b")  # |Q| may grow: not a loss
    assert diverging(history, [{"chunk": 3, "seed": 0, "qmax_b": 1e6}]) == []
    zeros = rows(0, [0.0, 0.0, 0.0])  # warmup chunks with no update have no scale
    assert diverging(zeros, [{"chunk": 3, "seed": 0, "loss_b": 5.0}]) == []


def test_the_warning_names_the_seed_layer_chunk_and_ratio():
    msg = divergence_warning(49, 3, "loss_b", 1932.0, 0.27)
    assert msg.startswith("warning: seed 3: loss_b = 1.93e+03 in chunk 49")
    assert "7156x" in msg and "qmax_" in msg


def test_the_validation_curve_gives_each_seeds_best_its_chunk_and_last():
    from hybridhrl.train.driver import validation_curve

    rows = [{"chunk": c, "seed": s, "test_safe_success": v}
            for c, vals in ((4, (0.5, 0.9)), (9, (0.8, 0.7)), (14, (0.6, 0.95)))
            for s, v in enumerate(vals)]
    rows += [{"chunk": 15, "seed": s, "loss_b": 0.1} for s in range(2)]  # no validation there
    assert validation_curve(rows, 2) == {"best": [0.8, 0.95], "best_chunk": [9, 14],
                                         "last": [0.6, 0.95]}
    assert validation_curve(rows[-2:], 2) is None  # no validation point at all
