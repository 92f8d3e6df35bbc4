"""The natural step: TRPO (Schulman et al. 2015) and its overlap variant, as one update rule.

For the actor, on the whole batch: the surrogate's gradient g (the row's base term, plus the
entropy bonus), the natural direction d ~ F^-1 g by ``cg_iters`` of conjugate gradient on
Fisher-vector products (F: the Hessian of the mean closed-form KL at the policy before the
step, plus ``cg_damping``), the step scaled so the row's constraint's quadratic model sits on
its bound (``constraints``: KL, s^T F s / 2 = ``max_kl``; H^2, s^T F s / 8 = ``max_h2``; SPEC
section 2), then a line search that halves it up to ``line_search_steps`` times and accepts the
first step that improves the surrogate and keeps the measured constraint within the bound, else
keeps the old policy. The critic: ``epochs`` x ``minibatches`` of its own clipped Adam.

The pieces are pure functions of flat parameter vectors, written for ``vmap``: loops have a
fixed trip count (``lax.fori_loop``) or a data-dependent one that vmap runs to the batch's
maximum (``lax.while_loop``), so seeds and sweep rows stay rows of one program.

* ``fisher_vector_product``: F v for F the Hessian of the mean closed-form KL(old || new) at
  new = old (the Fisher information of the policy), by forward-over-reverse autodiff, plus
  ``damping`` v. The KL's gradient is zero there, so its Hessian is the Fisher (no
  Gauss-Newton approximation is needed).
* ``conjugate_gradient``: x ~ F^-1 g in ``iters`` iterations, and the residual norm.
* ``step_scale``: the step length that puts the constraint's quadratic model on its bound.
* ``line_search``: the full step, halved up to ``backtracks`` times, until the surrogate
  improves and the constraint holds; else no step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct
from jax.flatten_util import ravel_pytree

from overlap_jax.core import divergences, surrogates
from overlap_jax.core.constraints import Constraint
from overlap_jax.core.options import AT_LEAST_1, NON_NEGATIVE, POSITIVE, Hyper, Range, opt
from overlap_jax.core.rules import registry
from overlap_jax.core.rules.base import Batch, Model, Rule, RuleMetrics
from overlap_jax.core.rules.losses import policy_terms, value_loss
from overlap_jax.core.rules.sgd import adam_steps, optimizer

Array = jax.Array


# ---- the rule's options --------------------------------------------------------------------


@dataclass(frozen=True)
class NaturalStatic:
    """The natural step's options that decide the program (loop trip counts)."""

    cg_iters: int = opt(10, "trpo / btrpo_natural: conjugate-gradient iterations of the natural step",
                        sweep=True, allowed=AT_LEAST_1)
    line_search_steps: int = opt(10, "trpo / btrpo_natural: step sizes the line search tries (the full "
                                 "step, then halved each time) before it keeps the old policy",
                                 sweep=True, allowed=AT_LEAST_1)


@struct.dataclass
class NaturalTraced:
    """The natural step's traced options: the trust regions' bounds and the Fisher's damping."""

    max_kl: Any = opt(0.01, "trpo: trust region, mean KL(old || new) after the step", sweep=True,
                      allowed=POSITIVE)
    max_h2: Any = opt(0.0025, "btrpo_natural: trust region, squared Hellinger distance H^2 = 1 - BC "
                      "after the step (H^2 ~ KL / 4 locally; H^2 < 1 always)", sweep=True,
                      allowed=Range(0, 1, lo_open=True, hi_open=True))
    cg_damping: Any = opt(0.1, "trpo / btrpo_natural: damping added to the Fisher in conjugate gradient",
                          sweep=True, allowed=NON_NEGATIVE)


# ---- the pieces -------------------------------------------------------------------------------


def fisher_vector_product(kl_of: Callable[[Array], Array], x: Array, v: Array, damping: Array) -> Array:
    """(F + damping I) v, with F the Hessian of ``kl_of`` (the mean KL(old || new(x)), zero with
    zero gradient at ``x`` = old) at ``x``: forward-over-reverse, one jvp of the gradient."""
    return jax.jvp(jax.grad(kl_of), (x,), (v,))[1] + damping * v


class CGResult(NamedTuple):
    x: Array
    residual: Array  # |b - A x| after the last iteration


def conjugate_gradient(matvec: Callable[[Array], Array], b: Array, iters: int,
                       tol: float = 1e-10) -> CGResult:
    """Solve A x = b for symmetric positive definite A (given as ``matvec``) from x = 0 in
    ``iters`` iterations; an iteration whose squared residual is already below ``tol`` leaves
    the iterate unchanged (so the trip count is fixed and vmap-friendly)."""
    def body(_, carry):
        x, r, p, rr = carry
        ap = matvec(p)
        live = rr > tol
        alpha = jnp.where(live, rr / jnp.maximum(jnp.vdot(p, ap), 1e-30), 0.0)
        x, r_new = x + alpha * p, r - alpha * ap
        rr_new = jnp.vdot(r_new, r_new)
        p_new = r_new + jnp.where(live, rr_new / jnp.maximum(rr, 1e-30), 0.0) * p
        return (jnp.where(live, x, carry[0]), jnp.where(live, r_new, r),
                jnp.where(live, p_new, p), jnp.where(live, rr_new, rr))

    zero = jnp.zeros_like(b)
    x, r, _, rr = jax.lax.fori_loop(0, iters, body, (zero, b, b, jnp.vdot(b, b)))
    return CGResult(x, jnp.sqrt(rr))


def step_scale(direction: Array, fisher_dir: Array, bound: Array, coef: Array | float) -> Array:
    """The factor s such that the constraint's quadratic model c s^2 d^T F d at s * direction
    equals ``bound`` (``coef`` = c: ``Constraint.quadratic``)."""
    curvature = jnp.maximum(jnp.vdot(direction, fisher_dir), 1e-30)
    return jnp.sqrt(bound / (coef * curvature))


class SearchResult(NamedTuple):
    x: Array  # the accepted parameters (the old ones if no step was accepted)
    accepted: Array  # bool
    backtracks: Array  # halvings before the accepted step (``backtracks`` if none was)
    improvement: Array  # surrogate gain of the accepted step (0 if none)
    constraint: Array  # the sample constraint at the accepted step (0 if none)


def line_search(surrogate: Callable[[Array], Array], constraint: Callable[[Array], Array],
                x0: Array, full_step: Array, bound: Array, backtracks: int) -> SearchResult:
    """Try ``x0 + 0.5**k full_step`` for k = 0 .. backtracks - 1 and accept the first that
    increases ``surrogate`` (maximised) and keeps ``constraint`` <= ``bound``; else keep x0."""
    base = surrogate(x0)

    def test(k):
        x = x0 + (0.5 ** k.astype(jnp.float32)) * full_step
        gain, c = surrogate(x) - base, constraint(x)
        return x, gain, c, (gain > 0) & (c <= bound) & jnp.isfinite(gain) & jnp.isfinite(c)

    def cond(carry):
        k, ok = carry[0], carry[1]
        return (k < backtracks) & ~ok

    def body(carry):
        k = carry[0]
        x, gain, c, ok = test(k)
        return k + jnp.where(ok, 0, 1), ok, x, gain, c

    zero = jnp.zeros((), jnp.float32)
    k, ok, x, gain, c = jax.lax.while_loop(cond, body, (jnp.zeros((), jnp.int32), jnp.zeros((), bool),
                                                        x0, zero, zero))
    return SearchResult(jnp.where(ok, x, x0), ok, k, jnp.where(ok, gain, 0.0), jnp.where(ok, c, 0.0))


# ---- the rule ---------------------------------------------------------------------------------


class NaturalStep(Rule):
    """A trust-region natural-gradient step for the actor and ``epochs`` x ``minibatches`` of
    its own clipped Adam for the critic (the module docstring): TRPO for a table row with
    ``constraint=KL``, the overlap variant for ``constraint=HELLINGER``. Both constraints are
    measured in closed form per state and averaged over the batch's states (``constraints``)."""

    name = "natural"
    title = "the natural step (one step on the whole batch)"
    static_options = NaturalStatic
    traced_options = NaturalTraced
    metric_names = ("cg_residual", "step_size", "step_accepted", "backtracks", "constraint_after",
                    "surrogate_gain")

    def __init__(self, model: Model):
        super().__init__(model)
        self.constraints: list[Constraint] = [surrogates.get(a).constraint for a in model.algos]
        for a, c in zip(model.algos, self.constraints):
            if c is None or c.bound not in NaturalTraced.__dataclass_fields__:
                raise ValueError(f"algo={a}: the natural step needs a constraint whose bound is one of "
                                 f"its options ({', '.join(NaturalTraced.__dataclass_fields__)}), got {c!r}")

    def init(self, params, hyper: Hyper):
        return optimizer(hyper).init(params["critic"])

    def step(self, params, opt_state, batch: Batch, hyper: Hyper, beta: Array, lr: Array,
             key: Array) -> tuple[Any, Any, RuleMetrics]:
        actor, (pl, ent, gnorm, extra) = self.policy_step(params["actor"], batch, hyper, beta)
        critic, opt_state, vl = self.critic_steps(params["critic"], opt_state, batch, hyper, lr, key)
        return {"actor": actor, "critic": critic}, opt_state, RuleMetrics(pl, vl, ent, gnorm, extra)

    def per_row(self, value: Callable[[Constraint], Any], hyper: Hyper) -> Array:
        """``value`` of the row's constraint (rows of one program may hold different ones:
        ``sweep.algo=[trpo,btrpo_natural]``; selected by algo_index)."""
        if len(set(self.constraints)) == 1:
            return value(self.constraints[0])
        return jnp.stack([jnp.asarray(value(c), jnp.float32) for c in self.constraints])[hyper.algo_index]

    def policy_step(self, actor_params, batch: Batch, hyper: Hyper, beta: Array):
        """The actor's natural step: new parameters and (policy loss, entropy, |g|, extra metrics)."""
        model, opts = self.model, self.traced(hyper)
        x0, unravel = ravel_pytree(actor_params)
        dist_of = lambda x: model.policy(unravel(x), batch)  # noqa: E731  (recurrent: over the sequences)
        old = jax.lax.stop_gradient(dist_of(x0))  # the policy before the step, on this batch
        steps = batch.steps()

        def objective(x):  # maximised; the entropy is reported with it
            pl, ent = policy_terms(model, dist_of(x), steps.action, steps.logp, steps.dist_params,
                                   steps.adv, hyper, beta)
            return -pl + hyper.ent_coef * ent, (pl, ent)

        def measured(x):  # the constraint the line search checks
            new, d = dist_of(x), model.spec.discrete
            measures = {c: c.measure(d, old, new) for c in set(self.constraints)}
            return self.per_row(lambda c: measures[c], hyper)

        kl_of = lambda x: jnp.mean(divergences.policy_kl(model.spec.discrete, old, dist_of(x)))  # noqa: E731
        fvp = lambda v: fisher_vector_product(kl_of, x0, v, opts.cg_damping)  # noqa: E731
        g, (pl, ent) = jax.grad(objective, has_aux=True)(x0)
        cg = conjugate_gradient(fvp, g, self.options.cg_iters)
        bound = self.per_row(lambda c: getattr(opts, c.bound), hyper)
        coef = self.per_row(lambda c: c.quadratic, hyper)
        full = step_scale(cg.x, fvp(cg.x), bound, coef) * cg.x
        search = line_search(lambda x: objective(x)[0], measured, x0, full, bound,
                             self.options.line_search_steps)
        frac = jnp.where(search.accepted, 0.5 ** search.backtracks.astype(jnp.float32), 0.0)
        extra = {"cg_residual": cg.residual, "step_size": frac * jnp.sqrt(jnp.vdot(full, full)),
                 "step_accepted": search.accepted.astype(jnp.float32),
                 "backtracks": search.backtracks.astype(jnp.float32),
                 "constraint_after": search.constraint, "surrogate_gain": search.improvement}
        return unravel(search.x), (pl, ent, jnp.sqrt(jnp.vdot(g, g)), extra)

    def critic_steps(self, critic_params, opt_state, batch: Batch, hyper: Hyper, lr: Array, key: Array):
        """``epochs`` passes of shuffled minibatches of the value loss, the critic's own Adam."""
        def loss(p, mb):
            s = mb.steps()
            vl = value_loss(self.model.values(p, mb), s.target, s.value, hyper.vf_clip)
            return vl, (vl,)

        critic_params, opt_state, (vl, _) = adam_steps(self.static, loss, critic_params, opt_state,
                                                       batch, hyper, lr, key,
                                                       rows_mapped=self.model.rows_mapped)
        return critic_params, opt_state, jnp.mean(vl)


registry.register(NaturalStep)
