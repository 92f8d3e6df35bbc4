"""Generalised advantage estimation with terminations and truncations kept apart (SPEC section 4)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

Array = jax.Array


def gae(
    rewards: Array,
    values: Array,
    next_values: Array,
    terminated: Array,
    done: Array,
    gamma: float | Array,
    lam: float | Array,
    unroll: int | bool = 1,
) -> tuple[Array, Array]:
    """GAE(gamma, lambda) over a time-major batch ``[T, ...]``.

    Args:
      rewards, values: r_t and V(s_t).
      next_values: the value to bootstrap from after step t: V(s_{t+1}) inside an episode, and
        V(final obs) where the episode was truncated (time limit). Ignored where terminated.
      terminated: true terminal transitions (no bootstrap).
      done: terminated or truncated (the advantage recursion stops at episode ends).
      unroll: ``lax.scan``'s unroll (``True`` for short segments: one fused kernel instead of a
        loop of tiny ones, which matters inside every minibatch on a GPU).

    Returns:
      ``(advantages, returns)`` with returns = advantages + values (the value targets).
    """
    not_term = 1.0 - terminated.astype(values.dtype)
    not_done = 1.0 - done.astype(values.dtype)
    deltas = rewards + gamma * next_values * not_term - values

    def step(carry, x):
        delta, nd = x
        adv = delta + gamma * lam * nd * carry
        return adv, adv

    _, adv = jax.lax.scan(step, jnp.zeros_like(values[0]), (deltas, not_done), reverse=True,
                          unroll=unroll)
    return adv, adv + values


def bootstrap_values(values: Array, last_value: Array, final_values: Array, truncated: Array) -> Array:
    """next_values for ``gae``: V(s_{t+1}) (the last step uses ``last_value``), replaced by
    V(final obs) where the step was truncated."""
    nxt = jnp.concatenate([values[1:], last_value[None]], axis=0)
    return jnp.where(truncated, final_values, nxt)
