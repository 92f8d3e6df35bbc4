"""Minibatch SGD: the paper's Algorithm 1 update for every surrogate of ``overlap_jax.core.surrogates``
(epochs x shuffled minibatches, actor and critic under one loss and one clipped Adam; SPEC
section 4). It takes ``Segments`` (``recompute_adv=true``: GAE again per minibatch with the
current critic) and declares no options of its own: its layout (``epochs``, ``minibatches``)
and coefficients are the program's."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax

from overlap_jax.core import gae, optim
from overlap_jax.core.options import Hyper
from overlap_jax.core.rowmap import rowwise
from overlap_jax.core.rules import registry
from overlap_jax.core.rules.base import Batch, Rule, RuleMetrics, Segments
from overlap_jax.core.rules.losses import policy_terms, shuffled_epochs, value_loss

Array = jax.Array


def optimizer(hyper: Hyper) -> optax.GradientTransformation:
    """Global-norm clipping and Adam without the learning rate: the lr is applied by hand (it is
    annealed and reported). The state does not depend on any traced value, so it can be built
    inside any trace."""
    return optax.chain(optim.clip_by_global_norm(hyper.max_grad_norm),
                       optim.scale_by_adam(eps=hyper.adam_eps))


def adam_steps(static, loss, params, opt_state, data, hyper: Hyper, lr: Array, key: Array,
               rows_mapped: bool = False):
    """``epochs`` passes of shuffled minibatches of ``data``, each one step of ``optimizer``
    on ``loss(params, mb) -> (total, aux)``: ``(params, opt_state, outs)`` with ``outs`` each
    step's ``aux + (|gradient|,)`` stacked [epochs, minibatches]. ``rows_mapped``: the gradient
    runs one row after another under the program's vmap (``Model.rows_mapped``)."""
    opt = optimizer(hyper)
    grad_fn = jax.value_and_grad(loss, has_aux=True)
    if rows_mapped:
        grad_fn = rowwise(grad_fn)

    def minibatch(carry, mb):
        params, opt_state = carry
        (_, aux), grads = grad_fn(params, mb)
        updates, opt_state = opt.update(grads, opt_state, params)
        params = optax.apply_updates(params, jax.tree.map(lambda u: -lr * u, updates))
        return (params, opt_state), aux + (optax.tree.norm(grads),)

    (params, opt_state), outs = shuffled_epochs(static, minibatch, (params, opt_state), data, key)
    return params, opt_state, outs


class MinibatchSGD(Rule):
    """``epochs`` passes of shuffled minibatches of the surrogate + value loss - entropy bonus,
    one clipped Adam for actor and critic (SPEC section 4)."""

    name = "sgd"
    title = "minibatch SGD"
    accepts_segments = True

    def init(self, params, hyper: Hyper):
        return optimizer(hyper).init(params)

    def loss(self, params, mb: Batch | Segments, hyper: Hyper, beta: Array):
        if isinstance(mb, Segments):
            return self._segment_loss(params, mb, hyper, beta)
        dist_params, value = self.model.forward(params, mb)  # a recurrent core re-run over mb's sequences
        mb = mb.steps()
        return self._loss_terms(dist_params, value, mb.action, mb.logp, mb.dist_params, mb.adv,
                                mb.target, mb.value, hyper, beta)

    def _segment_loss(self, params, mb: Segments, hyper: Hyper, beta: Array):
        """The loss with GAE recomputed over the minibatch's segments by the current critic
        (targets and advantages are constants of the gradient, as in ``collect``)."""
        dist_params, value = self.model.apply(params, mb.obs)  # value: [m, L]
        v = jax.lax.stop_gradient(value)
        boot = jax.lax.stop_gradient(self.model.value(params, mb.boot_obs))
        nxt = jnp.where(mb.truncated, mb.trunc_value, jnp.concatenate([v[:, 1:], boot[:, None]], axis=1))
        tm = lambda x: jnp.swapaxes(x, 0, 1)  # noqa: E731  [m, L] <-> [L, m] (gae is time-major)
        adv, target = gae.gae(tm(mb.reward), tm(v), tm(nxt), tm(mb.terminated),
                              tm(mb.terminated | mb.truncated), hyper.gamma, hyper.gae_lambda,
                              unroll=self.static.segment_length <= 32)
        flat = lambda x: x.reshape((-1,) + x.shape[2:])  # noqa: E731
        return self._loss_terms(jax.tree.map(flat, dist_params), flat(value), flat(mb.action),
                                flat(mb.logp), jax.tree.map(flat, mb.dist_params), flat(tm(adv)),
                                flat(tm(target)), flat(mb.value), hyper, beta)

    def _loss_terms(self, dist_params, value, action, logp_old, dist_old, adv, target, value_old,
                    hyper: Hyper, beta: Array):
        pl, ent = policy_terms(self.model, dist_params, action, logp_old, dist_old, adv, hyper, beta)
        vl = value_loss(value, target, value_old, hyper.vf_clip)
        total = pl + hyper.vf_coef * vl - hyper.ent_coef * ent
        return total, (pl, vl, ent)

    def step(self, params, opt_state, batch: Batch | Segments, hyper: Hyper, beta: Array, lr: Array,
             key: Array) -> tuple[Any, Any, RuleMetrics]:
        """``epochs`` passes of shuffled minibatches over ``batch``'s leading axis (transitions,
        whole sequences for a recurrent core's batch, whole segments for ``Segments``)."""
        params, opt_state, aux = adam_steps(self.static, lambda p, mb: self.loss(p, mb, hyper, beta),
                                            params, opt_state, batch, hyper, lr, key,
                                            rows_mapped=self.model.rows_mapped)
        return params, opt_state, RuleMetrics(*jax.tree.map(jnp.mean, aux))


registry.register(MinibatchSGD)
