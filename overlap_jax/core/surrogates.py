"""The surrogate family of SPEC section 2, as one table.

Every algorithm is a *base term* (what multiplies the advantage) plus an optional *penalty*
(a divergence of ``overlap_jax.core.divergences`` or the Gaussian W2 distance), weighted by beta:

    objective = E[ base(r or q, A) ] - beta * D(pi_old, pi_theta)        (maximised)
    loss      = -objective

with r = pi_theta / pi_old = exp(delta), q = sqrt(r) = exp(delta / 2). A new variant is one line
in ``ALGOS``. ``clip_eps`` and ``beta`` are ordinary (traceable, vmappable) numbers.

The algo is a static (trace-time) choice: ``algo="ppo"`` compiles one surrogate. A program can
also hold several (``algo=("ppo", "bppo")`` with a traced ``index`` per row, as ``sweep.algo``
builds): every function below then computes each listed surrogate and selects the row's with
``lax.switch`` (under vmap, a select). The selected value is the one-algo value; the others
reach the gradient only through zero cotangents.

Public API: ``policy_loss`` (loss + cheap diagnostics, differentiable), ``surrogate_loss`` (the
loss alone: what an update rule differentiates), ``ratio_diagnostics`` (the SPEC section 5
statistics of a batch), ``penalty_value``, ``has_penalty``, ``needs_dists``, ``ALGOS``, ``get``
and ``algo_ids``. Callers pass both policies' distribution parameters wherever they have them;
a row reads them only where its penalty does (``Surrogate.needs_dists``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp

from overlap_jax.core import divergences
from overlap_jax.core.constraints import HELLINGER, KL, Constraint

Array = jax.Array


class Ratios(NamedTuple):
    """Per-sample quantities every base term can read."""

    logp: Array  # log pi_theta(a|s)
    log_r: Array  # delta = log pi_theta - log pi_old
    r: Array  # exp(delta)
    q: Array  # exp(delta / 2)


def ratios(logp: Array, logp_old: Array) -> Ratios:
    log_r = logp - logp_old
    return Ratios(logp=logp, log_r=log_r, r=jnp.exp(log_r), q=jnp.exp(0.5 * log_r))


# ---- base terms: per-sample objectives (SPEC section 2, left of the penalty) -----------------


def vpg_term(x: Ratios, adv: Array, eps: Array) -> Array:
    """log pi_theta(a|s) * A."""
    return x.logp * adv


def ratio_term(x: Ratios, adv: Array, eps: Array) -> Array:
    """r * A."""
    return x.r * adv


def ratio_clip_term(x: Ratios, adv: Array, eps: Array) -> Array:
    """min(r A, clip(r, 1 - eps, 1 + eps) A): PPO."""
    return jnp.minimum(x.r * adv, jnp.clip(x.r, 1.0 - eps, 1.0 + eps) * adv)


def sqrt_term(x: Ratios, adv: Array, eps: Array) -> Array:
    """2 q A: the Hellinger-weighted surrogate of BTRPO."""
    return 2.0 * x.q * adv


def sqrt_clip_term(x: Ratios, adv: Array, eps: Array) -> Array:
    """2 min(q A, clip(q, 1 - eps, 1 + eps) A): BPPO."""
    return 2.0 * jnp.minimum(x.q * adv, jnp.clip(x.q, 1.0 - eps, 1.0 + eps) * adv)


BASES: dict[str, Callable[[Ratios, Array, Array], Array]] = {
    "logp": vpg_term,
    "ratio": ratio_term,
    "ratio_clip": ratio_clip_term,
    "sqrt": sqrt_term,
    "sqrt_clip": sqrt_clip_term,
}


DIST_PENALTIES: dict[str, Callable[..., Array]] = {
    "w2": divergences.gaussian_w2_sq,
}
"""Penalties in closed form between the two policies' diagonal Gaussians, per sample:
``fn(mean_old, std_old, mean_new, std_new)``. They read the distribution parameters rather than
the log-ratio samples, so they need continuous actions."""


@dataclass(frozen=True)
class Surrogate:
    """One row of the family: a base term and an optional penalty.

    ``penalty`` is a key of ``divergences.ESTIMATORS`` (sample estimates from log r) or of
    ``DIST_PENALTIES`` (``"w2"``: squared 2-Wasserstein distance in closed form between diagonal
    Gaussians; continuous actions only). ``rule`` is the update rule that optimises it (a rule's
    ``name``: ``overlap_jax.core.rules.registry.RULES``); ``constraint`` the trust region a natural
    rule keeps (``overlap_jax.core.constraints``).
    """

    base: str
    penalty: str | None = None
    paper_name: str = ""
    rule: str = "sgd"
    constraint: Constraint | None = None  # the trust region of a natural-step rule

    @property
    def needs_dists(self) -> bool:
        """Whether the row reads the two policies' Gaussian (mean, std), not only log r."""
        return self.penalty in DIST_PENALTIES

    @property
    def continuous_only(self) -> bool:
        return self.needs_dists

    @property
    def clipped_variable(self) -> str:
        """Which variable the clip acts on (``r`` or ``q``); unclipped bases report ``r``."""
        return "q" if self.base == "sqrt_clip" else "r"


ALGOS: dict[str, Surrogate] = {
    "vpg": Surrogate("logp", paper_name="VPG"),
    "ppo": Surrogate("ratio_clip", paper_name="PPO"),
    "bppo": Surrogate("sqrt_clip", paper_name="BPPO"),
    "btrpo": Surrogate("sqrt", "bc", paper_name="BTRPO (BTRPO-BC)"),
    "trpo_kl": Surrogate("ratio", "kl", paper_name='"TRPO" / TRPO-KL (first-order, penalised)'),
    **{
        f"ppo_{d}": Surrogate("ratio_clip", d, paper_name=f"PPO-{d}")
        for d in ("kl", "reverse_kl", "js", "chi2", "jeffreys", "bc")
    },
    "bppo_kl": Surrogate("sqrt_clip", "kl", paper_name="BPPO-KL"),
    "bppo_bc": Surrogate("sqrt_clip", "bc", paper_name="BPPO-BC"),
    "wpo": Surrogate("ratio_clip", "w2", paper_name="WPO"),
    # beyond the paper: the natural-gradient rule (rules/natural.py) and adaptive beta
    "trpo": Surrogate("ratio", paper_name="TRPO (Schulman et al. 2015)", rule="natural", constraint=KL),
    "btrpo_natural": Surrogate("sqrt", paper_name="BTRPO, natural step with an H^2 trust region",
                               rule="natural", constraint=HELLINGER),
    "btrpo_adaptive": Surrogate("sqrt", "bc", paper_name="BTRPO with adaptive beta"),
    "ppo_kl_adaptive": Surrogate("ratio_clip", "kl", paper_name="PPO-KL with adaptive beta"),
}
"""algo id -> Surrogate. Every id the trainer accepts is a key here (the ``_adaptive`` rows are
their base rows' surrogates; their YAML turns ``adaptive_beta`` on)."""

NOT_IMPLEMENTED: dict[str, str] = {}


def get(algo: str) -> Surrogate:
    """The table row for ``algo``, with a clear error that lists the allowed ids."""
    if algo in ALGOS:
        return ALGOS[algo]
    if algo in NOT_IMPLEMENTED:
        raise ValueError(f"algo={algo}: {NOT_IMPLEMENTED[algo]}")
    raise ValueError(f"unknown algo {algo!r}; allowed: {', '.join(ALGOS)}")


def algo_ids(algo: str | Sequence[str]) -> tuple[str, ...]:
    """The ids of ``algo``: one id, ids joined by ``+`` (``Static.algo`` of a multi-algo
    program) or a sequence of ids; each is checked with ``get``."""
    ids = tuple(algo.split("+")) if isinstance(algo, str) else tuple(algo)
    for a in ids:
        get(a)
    return ids


def needs_dists(algo: str | Sequence[str]) -> bool:
    """Whether any surrogate of ``algo`` reads the Gaussians' (mean, std) (``Surrogate.needs_dists``)."""
    return any(get(a).needs_dists for a in algo_ids(algo))


def _dists(algo: str | Sequence[str], dist_old, dist_new) -> tuple[Any, Any]:
    """The distribution parameters as the rows of ``algo`` need them: dropped (None, None) when
    none reads them, so a program without such a row holds the same operations as without them."""
    return (dist_old, dist_new) if needs_dists(algo) else (None, None)


def _select(algo: str | Sequence[str], index: Array | None, fn: Callable[..., Any], *args) -> Any:
    """``fn(Surrogate, *args)`` for the row's surrogate: called once for a one-algo ``algo``;
    else every listed surrogate's value is computed and ``index`` (int32) picks one."""
    surs = [get(a) for a in algo_ids(algo)]
    if len(surs) == 1:
        return fn(surs[0], *args)
    if index is None:
        raise ValueError(f"algo={'+'.join(algo_ids(algo))} holds {len(surs)} surrogates: pass index")
    return jax.lax.switch(index, [functools.partial(fn, sur) for sur in surs], *args)


def has_penalty(algo: str | Sequence[str], index: Array | None = None) -> Array:
    """Whether the row's surrogate has a penalty (bool scalar; adaptive beta acts only then)."""
    return _select(algo, index, lambda sur: jnp.asarray(sur.penalty is not None))


def clip_active(sur: Surrogate, x: Ratios, adv: Array, eps: Array) -> Array:
    """Boolean per sample: the clipped branch of the min is the active one (zero gradient).

    For A > 0 that is ``v > 1 + eps``, for A < 0 ``v < 1 - eps``, where v is q for BPPO-style
    bases and r otherwise (for unclipped bases: where PPO's clip at the same eps would act).
    """
    v = x.q if sur.clipped_variable == "q" else x.r
    return jnp.where(adv > 0, v > 1.0 + eps, jnp.where(adv < 0, v < 1.0 - eps, False))


def penalty_value(
    sur: Surrogate | str | Sequence[str],
    x: Ratios,
    dist_old: tuple[Array, Array] | None = None,
    dist_new: tuple[Array, Array] | None = None,
    index: Array | None = None,
) -> Array:
    """The mean penalty D (0 for unpenalised algos) of a ``Surrogate``, or of the row's
    surrogate among the ids ``sur`` (see ``policy_loss``)."""
    if not isinstance(sur, Surrogate):
        return _select(sur, index, penalty_value, x, *_dists(sur, dist_old, dist_new))
    if sur.penalty is None:
        return jnp.zeros((), x.r.dtype)
    if sur.needs_dists:
        if dist_old is None or dist_new is None:
            raise ValueError(f"penalty {sur.penalty} needs dist_old=(mean, std) and dist_new=(mean, std)")
        return jnp.mean(DIST_PENALTIES[sur.penalty](*dist_old, *dist_new))
    return jnp.mean(divergences.ESTIMATORS[sur.penalty](x.log_r))


def policy_loss(
    algo: str | Sequence[str],
    logp: Array,
    logp_old: Array,
    adv: Array,
    clip_eps: float | Array = 0.2,
    beta: float | Array = 0.0,
    dist_old: tuple[Array, Array] | None = None,
    dist_new: tuple[Array, Array] | None = None,
    index: Array | None = None,
) -> tuple[Array, dict[str, Array]]:
    """Policy loss (negative surrogate objective) of ``algo`` and cheap diagnostics.

    Args:
      algo: a key of ``ALGOS`` (static); or several (a sequence, or ids joined by ``+``), of
        which ``index`` selects the row's.
      logp: log pi_theta(a|s) of the batch actions under the current parameters.
      logp_old: log pi_old(a|s) cached at rollout time.
      adv: advantages, already normalised as the caller wants (the trainer centres and scales
        them per minibatch, SPEC section 1).
      clip_eps: clip range eps (PPO clips r to [1-eps, 1+eps]; BPPO clips q, i.e. r to
        [(1-eps)^2, (1+eps)^2]).
      beta: penalty weight (ignored by unpenalised algos).
      dist_old, dist_new: ``(mean, std)`` of the diagonal Gaussians, read by the rows that
        ``needs_dists`` (``wpo``) only.
      index: int32 scalar, which of several algos this row trains (ignored for one algo).

    Returns:
      ``(loss, info)`` with info keys ``objective`` (the base term), ``penalty`` (D, before
      beta), ``clip_frac``, ``approx_kl`` and ``ratio_mean``.
    """
    x = ratios(logp, logp_old)
    base, pen, clipped = _select(algo, index, _terms, x, adv, clip_eps,
                                 *_dists(algo, dist_old, dist_new))
    loss = -(base - beta * pen)
    info = {
        "objective": base,
        "penalty": pen,
        "clip_frac": clipped,
        "approx_kl": jnp.mean(divergences.kl(x.log_r)),
        "ratio_mean": jnp.mean(x.r),
    }
    return loss, info


def surrogate_loss(*args, **kwargs) -> Array:
    """``policy_loss``'s loss alone (same arguments): what an update rule differentiates. Its
    ``info`` is dead code in a compiled program (XLA removes it): those numbers are
    per-minibatch, before-the-step versions of what the trainer's ``diagnose`` reports once per
    update on the whole batch after it."""
    return policy_loss(*args, **kwargs)[0]


def _base_and_penalty(sur: Surrogate, x: Ratios, adv: Array, eps: Array, dist_old, dist_new):
    """(mean base term, mean penalty) of one surrogate."""
    return jnp.mean(BASES[sur.base](x, adv, eps)), penalty_value(sur, x, dist_old, dist_new)


def _terms(sur: Surrogate, x: Ratios, adv: Array, eps: Array, dist_old, dist_new):
    """(mean base term, mean penalty, clip fraction) of one surrogate."""
    base, pen = _base_and_penalty(sur, x, adv, eps, dist_old, dist_new)
    return base, pen, jnp.mean(clip_active(sur, x, adv, eps))


def ratio_diagnostics(algo: str | Sequence[str], logp: Array, logp_old: Array, adv: Array, clip_eps,
                      index: Array | None = None) -> dict[str, Array]:
    """SPEC section 5 statistics over a whole batch (flattened): mean/p99/max/min of r and
    log r, the KL(old||new) and BC / H^2 estimates, and the clip fraction (of the row's
    surrogate, ``index`` selecting among several as in ``policy_loss``)."""
    x = ratios(logp.ravel(), logp_old.ravel())
    adv = adv.ravel()
    bc_est = jnp.mean(x.q)
    # One sort serves both p99s and the extremes: r = exp(log r) is monotone, so the sorted r
    # is exp(sorted log r), and p99 interpolates linearly between the same two order statistics
    # (numpy's default "linear" method, as jnp.quantile).
    sorted_log_r = jnp.sort(x.log_r)
    pos = 0.99 * (sorted_log_r.shape[0] - 1)
    lo, frac = int(pos), pos - int(pos)
    hi = min(lo + 1, sorted_log_r.shape[0] - 1)
    out = {}
    for name, v, f in (("ratio", x.r, jnp.exp), ("logr", x.log_r, lambda u: u)):
        a, b = f(sorted_log_r[lo]), f(sorted_log_r[hi])
        out[f"{name}_mean"] = jnp.mean(v)
        out[f"{name}_p99"] = a + (b - a) * frac
        out[f"{name}_max"] = f(sorted_log_r[-1])
        out[f"{name}_min"] = f(sorted_log_r[0])
    out["kl"] = jnp.mean(divergences.kl(x.log_r))
    out["bc"] = bc_est
    out["h2"] = 1.0 - bc_est
    out["clip_frac"] = _select(algo, index, lambda sur: jnp.mean(clip_active(sur, x, adv, clip_eps)))
    return out
