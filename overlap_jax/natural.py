"""Natural-gradient steps: conjugate gradient on Fisher-vector products, a trust-region step
length and a backtracking line search (TRPO, Schulman et al. 2015; and its overlap variant).

Everything here is a pure function of flat parameter vectors, written for ``vmap``: loops have
a fixed trip count (``lax.fori_loop``) or a data-dependent one that vmap runs to the batch's
maximum (``lax.while_loop``), so seeds and sweep rows stay rows of one program.

* ``fisher_vector_product``: F v for F the Hessian of the mean closed-form KL(old || new) at
  new = old (the Fisher information of the policy), by forward-over-reverse autodiff, plus
  ``damping`` v. The KL's gradient is zero there, so its Hessian is the Fisher (no
  Gauss-Newton approximation is needed).
* ``conjugate_gradient``: x ~ F^-1 g in ``iters`` iterations, and the residual norm.
* ``step_scale``: the step length that puts the quadratic model of the constraint on its bound:
  for KL, 1/2 s^T F s = max_kl; for the squared Hellinger distance, H^2 ~ s^T F s / 8 (SPEC
  section 2) = delta.
* ``line_search``: the full step, halved up to ``backtracks`` times, until the surrogate
  improves and the sample constraint holds; else no step.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

Array = jax.Array

# The quadratic models of the two constraints at the old policy: D(s) ~ c s^T F s.
QUADRATIC = {"kl": 0.5, "hellinger": 0.125}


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
    equals ``bound`` (``coef`` = c: ``QUADRATIC[name]``)."""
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
