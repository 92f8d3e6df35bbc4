"""Trust-region constraints: the divergence a natural step bounds, measured and modelled.

A ``Constraint`` is a column of the surrogate table (``Surrogate.constraint``): which divergence
between the policy before the step and after it is bounded, how it is measured on a batch
(closed form per state, averaged over the batch's states), the coefficient c of its quadratic
model at the old policy, D(s) ~ c s^T F s (F the Fisher), and the name of the traced option
that holds its bound (an option of the rule that enforces it). A new trust region is one
``Constraint`` here and the rule option for its bound.

The closed forms (not the sample estimates of ``divergences.ESTIMATORS``): the sample estimate
1 - mean q has noise of first order in log r (~0.003 over CartPole's 512 samples, above a
0.0025 bound), so a line search on it accepts and rejects at random.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import jax
import jax.numpy as jnp

from overlap_jax.core import divergences

Array = jax.Array


@dataclass(frozen=True)
class Constraint:
    """One trust region: ``measure(discrete, old, new)`` (the batch mean of the divergence
    between two policies' distribution parameters), its quadratic model's coefficient and the
    traced option holding its bound."""

    name: str
    bound: str  # the traced option (of the enforcing rule) that holds the bound
    quadratic: float  # c in D(s) ~ c s^T F s at the old policy (SPEC section 2)
    measure: Callable[[bool, Any, Any], Array]

    def __repr__(self) -> str:
        return self.name


def _mean_kl(discrete: bool, old, new) -> Array:
    return jnp.mean(divergences.policy_kl(discrete, old, new))


def _mean_h2(discrete: bool, old, new) -> Array:
    return 1.0 - jnp.mean(divergences.policy_bc(discrete, old, new))


KL = Constraint("kl", "max_kl", 0.5, _mean_kl)
"""Mean KL(old || new) over the batch's states: TRPO's trust region (1/2 s^T F s)."""

HELLINGER = Constraint("hellinger", "max_h2", 0.125, _mean_h2)
"""Squared Hellinger distance H^2 = 1 - BC, BC averaged over the batch's states (H^2 ~ KL / 4
locally: s^T F s / 8)."""
