"""Pure-JAX intersection world: geometry, signal, background traffic, ego dynamics, collisions.

Nothing in this package knows about reinforcement learning.
"""
