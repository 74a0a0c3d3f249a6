"""Action latency: a FIFO that applies each action ``latency_steps`` control steps after it was
chosen.

This is the one place the deployment action path delays actions. The functions are pure and take
numpy or ``jax.numpy`` arrays alike (the queue is an array, not a Python deque), so a jitted env
can carry the queue in its state and share them.

With a latency of N steps, the action passed to the k-th control step after a reset (k = 0, 1, …)
drives the joints during step k + N; during steps 0 … N − 1 the queue's initial entries (the home
action: the action whose targets are the home pose) drive them. N = 0 is the undelayed loop.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array | np.ndarray


def _xp(x: Array):
    return jnp if isinstance(x, jax.Array) else np


def initial_queue(latency_steps: int, first_action: Array) -> Array:
    """[N, A] queue of N copies of ``first_action`` [A], oldest first (N = ``latency_steps``)."""
    if latency_steps < 0:
        raise ValueError(f"latency_steps must be >= 0, got {latency_steps}")
    xp = _xp(first_action)
    return xp.repeat(xp.asarray(first_action)[None], latency_steps, axis=0)


def delay(queue: Array, action: Array) -> tuple[Array, Array]:
    """Push ``action`` [A] into ``queue`` [N, A]; returns ``(applied [A], new queue [N, A])``.

    ``applied`` is the oldest entry (chosen N steps ago); for N = 0 it is ``action`` itself.
    """
    if queue.shape[0] == 0:
        return action, queue
    xp = _xp(queue)
    return queue[0], xp.concatenate([queue[1:], xp.asarray(action, queue.dtype)[None]], axis=0)
