"""The losses and loops update rules combine: the surrogate's policy terms, the critic's value
loss, normalised advantages and shuffled minibatch epochs."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from overlap_jax.core import surrogates
from overlap_jax.core.options import Hyper, Static
from overlap_jax.core.rules.base import Model

Array = jax.Array


def normalize_advantages(adv: Array) -> Array:
    """(A - mean) / (std + 1e-8), scaled by a reciprocal (see optim.py on vmap exactness)."""
    return (adv - adv.mean()) * (1.0 / (adv.std() + 1e-8))


def policy_terms(model: Model, dist_params, action: Array, logp_old: Array, dist_old,
                 adv: Array, hyper: Hyper, beta: Array) -> tuple[Array, Array]:
    """``(policy loss, mean entropy)`` of the model's surrogate (the row's, for several) at
    the current ``dist_params``, with the advantages normalised here (SPEC section 1).

    The surrogate reads the two policies' distribution parameters where its table row says so
    (``Surrogate.needs_dists``); the entropy estimate reads the rollout's reparameterised noise
    where it needs it (``ActionHead.noise``)."""
    head = model.head
    logp = head.dist(dist_params).log_prob(action)
    pl = surrogates.surrogate_loss(model.algos, logp, logp_old, normalize_advantages(adv),
                                   hyper.clip_eps, beta, dist_old=dist_old, dist_new=dist_params,
                                   index=hyper.algo_index)
    ent = jnp.mean(head.entropy(dist_params, model.static.entropy, head.noise(dist_old, action)))
    return pl, ent


def value_loss(value: Array, target: Array, value_old: Array | None = None,
               vf_clip: Array | float = 0.0) -> Array:
    """0.5 * mean squared error of the critic; with ``vf_clip > 0`` (and ``value_old``, the
    rollout's values), per sample the larger of the errors of ``value`` and of ``value_old +
    clip(value - value_old, -vf_clip, vf_clip)`` (PureJaxRL's and CleanRL's value clipping)."""
    err = jnp.square(value - target)
    if value_old is None:
        return 0.5 * jnp.mean(err)
    clipped = value_old + jnp.clip(value - value_old, -vf_clip, vf_clip)
    err = jnp.where(vf_clip > 0, jnp.maximum(err, jnp.square(clipped - target)), err)
    return 0.5 * jnp.mean(err)


def shuffled_epochs(static: Static, minibatch, carry, data, key: Array):
    """``static.epochs`` passes over ``data``'s leading axis, each a fresh permutation cut into
    ``static.minibatches`` minibatches, scanned with ``minibatch(carry, mb) -> (carry, out)``:
    ``(carry, outs [epochs, minibatches, ...])``."""
    items = jax.tree.leaves(data)[0].shape[0]

    def epoch(carry, k):
        perm = jax.random.permutation(k, items)
        mbs = jax.tree.map(
            lambda x: x[perm].reshape((static.minibatches, items // static.minibatches) + x.shape[1:]), data)
        return jax.lax.scan(minibatch, carry, mbs)

    return jax.lax.scan(epoch, carry, jax.random.split(key, static.epochs))
