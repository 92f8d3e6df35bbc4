"""Divergence estimators between pi_old and pi_theta (SPEC section 3).

Every estimator is written as a function of the log-ratio ``log_r = log pi_theta - log pi_old``
of samples ``a ~ pi_old``; the divergence is the mean of the per-sample values. Each per-sample
value is >= 0, equals 0 at r = 1 and has zero derivative there, so every one is usable as a
trust-region penalty.

Closed forms for diagonal Gaussians and categoricals are provided for tests and diagnostics.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp

Array = jax.Array


def kl(log_r: Array) -> Array:
    """KL(old || new), the unbiased non-negative "k3" estimator: (r - 1) - log r."""
    return jnp.expm1(log_r) - log_r


def reverse_kl(log_r: Array) -> Array:
    """KL(new || old): r log r - (r - 1)."""
    r = jnp.exp(log_r)
    return r * log_r - jnp.expm1(log_r)


def chi2(log_r: Array) -> Array:
    """Pearson chi^2(new || old): (r - 1)^2."""
    return jnp.square(jnp.expm1(log_r))


def jeffreys(log_r: Array) -> Array:
    """Jeffreys divergence KL(old||new) + KL(new||old): (r - 1) log r."""
    return jnp.expm1(log_r) * log_r


def js(log_r: Array) -> Array:
    """Jensen-Shannon: 0.5 [r log r - (1 + r) log((1 + r) / 2)]."""
    r = jnp.exp(log_r)
    # log((1 + r) / 2) computed as logaddexp(0, log r) - log 2 stays finite for large |log r|.
    log_mid = jnp.logaddexp(0.0, log_r) - jnp.log(2.0)
    full = 0.5 * (r * log_r - (1.0 + r) * log_mid)
    # Near r = 1 the two terms cancel (float32 error ~4e-8 against a value ~x^2/8); use the
    # series x^2/8 + x^3/16 + x^4/64 (x = log r), accurate to O(x^5) there.
    x = log_r
    series = x * x * (0.125 + x * (0.0625 + x * 0.015625))
    return jnp.where(jnp.abs(x) < 2e-2, series, full)


def bc(log_r: Array) -> Array:
    """Bhattacharyya penalty (1 - q)^2 with q = sqrt(r); its mean is 2 (1 - BC) = 2 H^2."""
    return jnp.square(-jnp.expm1(0.5 * log_r))


ESTIMATORS: dict[str, Callable[[Array], Array]] = {
    "kl": kl,
    "reverse_kl": reverse_kl,
    "chi2": chi2,
    "jeffreys": jeffreys,
    "js": js,
    "bc": bc,
}
"""Per-sample estimators keyed by the names used in algo ids (``ppo_<name>``, ``bppo_<name>``)."""


def estimate(name: str, log_r: Array, weights: Array | None = None) -> Array:
    """Sample estimate of divergence ``name`` from log-ratios of samples drawn under pi_old.

    Args:
      name: one of ``ESTIMATORS``.
      log_r: log pi_theta(a|s) - log pi_old(a|s), any shape.
      weights: optional per-sample weights (e.g. a validity mask), same shape as ``log_r``.
    """
    if name not in ESTIMATORS:
        raise ValueError(f"unknown divergence {name!r}; allowed: {', '.join(ESTIMATORS)}")
    values = ESTIMATORS[name](log_r)
    if weights is None:
        return jnp.mean(values)
    return jnp.sum(values * weights) / jnp.maximum(jnp.sum(weights), 1.0)


def bhattacharyya_coefficient(log_r: Array) -> Array:
    """BC estimate E_old[q] = E_old[sqrt(r)]."""
    return jnp.mean(jnp.exp(0.5 * log_r))


# ---- closed forms -------------------------------------------------------------------------


def gaussian_kl(mean_old: Array, std_old: Array, mean_new: Array, std_new: Array) -> Array:
    """KL(N_old || N_new) for diagonal Gaussians, summed over the last axis."""
    var_ratio = jnp.square(std_old / std_new)
    t = jnp.square((mean_old - mean_new) / std_new)
    return 0.5 * jnp.sum(var_ratio + t - 1.0 - jnp.log(var_ratio), axis=-1)


def gaussian_bc(mean_old: Array, std_old: Array, mean_new: Array, std_new: Array) -> Array:
    """Bhattacharyya coefficient of two diagonal Gaussians (product over the last axis)."""
    var_sum = jnp.square(std_old) + jnp.square(std_new)
    log_bc = 0.5 * jnp.log(2.0 * std_old * std_new / var_sum) - jnp.square(mean_old - mean_new) / (
        4.0 * var_sum
    )
    return jnp.exp(jnp.sum(log_bc, axis=-1))


def gaussian_w2_sq(mean_old: Array, std_old: Array, mean_new: Array, std_new: Array) -> Array:
    """Squared 2-Wasserstein distance between diagonal Gaussians: |dmu|^2 + |dsigma|^2."""
    return jnp.sum(jnp.square(mean_old - mean_new) + jnp.square(std_old - std_new), axis=-1)


def categorical_kl(logits_old: Array, logits_new: Array) -> Array:
    """KL(Cat_old || Cat_new) over the last axis."""
    lp_old = jax.nn.log_softmax(logits_old)
    lp_new = jax.nn.log_softmax(logits_new)
    return jnp.sum(jnp.exp(lp_old) * (lp_old - lp_new), axis=-1)


def categorical_bc(logits_old: Array, logits_new: Array) -> Array:
    """Bhattacharyya coefficient sum_a sqrt(p_old p_new) over the last axis."""
    lp_old = jax.nn.log_softmax(logits_old)
    lp_new = jax.nn.log_softmax(logits_new)
    return jnp.sum(jnp.exp(0.5 * (lp_old + lp_new)), axis=-1)


def policy_kl(discrete: bool, old, new) -> Array:
    """KL(old || new) per state between two policies' distribution parameters: categorical
    logits, or diagonal Gaussians (mean, std) (a tanh squash is a bijection: the same KL)."""
    return categorical_kl(old, new) if discrete else gaussian_kl(*old, *new)


def policy_bc(discrete: bool, old, new) -> Array:
    """Bhattacharyya coefficient per state between two policies (see ``policy_kl``)."""
    return categorical_bc(old, new) if discrete else gaussian_bc(*old, *new)
