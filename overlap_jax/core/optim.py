"""Gradient clipping and Adam written so that vmapped and single-seed programs agree bit for bit.

optax's ``scale_by_adam`` computes ``1 - b2 ** count`` with a float power of the step count.
Under ``vmap`` that power is evaluated on a vector of counts, alone on a scalar, and XLA:CPU's
vector and scalar ``pow`` differ in the last bit; the cancellation in ``1 - 0.999**t`` turns that
into ~1e-4 relative differences in the first updates, so a seed trained inside a vmapped batch
would not equal the same seed trained alone. Multiplying ``b ** t`` forward one step at a time
uses only IEEE multiplications, which are exact the same way in both programs. Likewise every
array is scaled by a multiplication with a separately computed reciprocal: XLA rewrites
"array / broadcast scalar" differently in the two programs.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax


class AdamState(NamedTuple):
    mu: Any
    nu: Any
    b1_pow: jax.Array  # b1 ** t
    b2_pow: jax.Array  # b2 ** t


def scale_by_adam(b1: float = 0.9, b2: float = 0.999, eps: float = 1e-5) -> optax.GradientTransformation:
    """Adam's direction (no learning rate), numerically identical under vmap and alone."""

    def init(params):
        zeros = jax.tree.map(jnp.zeros_like, params)
        return AdamState(zeros, jax.tree.map(jnp.zeros_like, params), jnp.ones(()), jnp.ones(()))

    def update(grads, state, params=None):
        del params
        mu = jax.tree.map(lambda m, g: b1 * m + (1.0 - b1) * g, state.mu, grads)
        nu = jax.tree.map(lambda v, g: b2 * v + (1.0 - b2) * g * g, state.nu, grads)
        b1_pow, b2_pow = state.b1_pow * b1, state.b2_pow * b2
        inv_c1, inv_c2 = 1.0 / (1.0 - b1_pow), 1.0 / (1.0 - b2_pow)
        updates = jax.tree.map(lambda m, v: (m * inv_c1) / (jnp.sqrt(v * inv_c2) + eps), mu, nu)
        return updates, AdamState(mu, nu, b1_pow, b2_pow)

    return optax.GradientTransformation(init, update)


def clip_by_global_norm(max_norm) -> optax.GradientTransformation:
    """Scale the whole gradient by min(1, max_norm / ||g||) (``max_norm`` may be traced)."""

    def init(params):
        return optax.EmptyState()

    def update(grads, state, params=None):
        del params
        norm = optax.tree.norm(grads)
        scale = jnp.where(norm > max_norm, max_norm / norm, 1.0)
        return jax.tree.map(lambda g: g * scale, grads), state

    return optax.GradientTransformation(init, update)
