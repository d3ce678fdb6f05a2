"""Steering XLA:CPU's fusion where it costs a large share of a step."""

from __future__ import annotations


def computed_once(x, positive):
    """`x` itself (x / 1 is exact), in a form that XLA:CPU computes once and reads back.

    XLA:CPU fuses a long chain of cheap elementwise ops into every consumer, recomputing it
    in each; a division by an array it cannot prove to be 1 (`positive > 0` as floats, for
    any array of positive values of x's shape) counts as expensive, so the chain ends there
    and its result is stored. `jax.lax.optimization_barrier` does not stop this fusion on CPU.
    Used where a chain fed several outputs: the leader gap in `step_traffic` (computed four
    times, a third of the step) and the vehicle poses (each consumer recomputed the routes'
    closed forms).
    """
    return x / (positive > 0).astype(x.dtype)
