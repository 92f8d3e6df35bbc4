"""Update rules: how one prepared on-policy batch becomes new parameters.

The trainer is collect -> prepare -> rule -> diagnose. A rule owns its optimiser state (the
``opt_state`` of ``TrainState``), its losses and the per-update numbers it reports; the trainer
owns the envs, the networks, the batch, the diagnostics and the NaN/Inf guard. Which rule an algo
uses is a column of the surrogate table (``Surrogate.rule``, a key of ``RULES``); the trainer
builds it with ``make_rule`` and never names a rule class.

The contract a rule implements (``Rule`` is the base class; subclass it or implement the same
attributes). The rule is a class registered in ``RULES``, built once per program as
``rule = RULES[name](trainer)``; the trainer's static pieces it may read are ``trainer.static``
(``Static``), ``trainer.algos`` (the surrogate ids: several when ``hyper.algo_index`` selects the
row's), ``trainer.spec`` (the env's spaces), ``trainer.head`` (``networks.ActionHead``),
``trainer.actor`` / ``trainer.critic`` (flax modules) and ``trainer.apply`` / ``trainer.value``
(``params -> (dist_params, value)`` / ``value``; ``params = {"actor": ..., "critic": ...}``).
Then, all pure, jittable and vmappable (``Hyper``'s fields, ``beta``, ``lr`` and ``key`` are
traced; anything static was read at construction)::

    metric_names: tuple[str, ...]    the extra per-update metrics the rule reports (may be ())
    accepts_segments: bool           whether step takes ``Segments`` (``recompute_adv=true``)
    init(params, hyper) -> opt_state        any pytree, its structure independent of traced values
    step(params, opt_state, data, hyper, beta, lr, key) -> (params, opt_state, RuleMetrics)
    next_beta(beta, penalty, hyper) -> beta  the penalty weight for the next update

``data`` is a ``Batch`` (the rollout flattened to [batch_size, ...]), or its ``Segments`` when
``static.recompute_adv`` (``make_rule`` refuses that for a rule without ``accepts_segments``).
``lr`` is the update's (annealed) learning rate, reported by the trainer; a rule may ignore it.
``RuleMetrics`` holds the numbers every rule reports (``policy_loss``, ``value_loss``,
``entropy``, ``grad_norm``: scalars, means over the rule's steps, which the NaN/Inf guard checks)
and, in ``extra``, exactly the ``metric_names`` (scalars); the trainer's metrics are
``trainer.metric_names`` = ``trainer.METRIC_NAMES`` + the rule's ``metric_names``.
``penalty`` (for ``next_beta``) is the trainer's batch diagnostic after the step. The algos of
one program (``algo=ppo+bppo`` rows) must share a rule (``make_rule``). A rule reads the
surrogate through ``policy_terms`` (or ``surrogates.surrogate_loss``), which passes the two
policies' distribution parameters to the rows that declare ``Surrogate.needs_dists`` and the
rollout's noise to entropy estimates that need it, so a rule holds no algorithm's special case.
The run loop writes ``Trainer.metric_names`` (metrics.csv columns, TensorBoard, W&B), so a
rule's extra metrics appear there with no other change.

``MinibatchSGD`` is the paper's Algorithm 1 update for every surrogate of
``overlap_jax.surrogates`` (epochs x shuffled minibatches, actor and critic under one loss and
one Adam). A natural-gradient rule (real TRPO: conjugate gradient on Fisher-vector products and
a line search for the actor, the critic with its own Adam) is another class of this module plus
one ``RULES`` line and its table rows; ``policy_terms`` and ``value_loss`` are its losses too.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from jax.flatten_util import ravel_pytree

from overlap_jax import divergences, gae, natural, optim, surrogates
from overlap_jax.config import Hyper

if TYPE_CHECKING:  # the trainer builds the rule (and imports this module); annotations only
    from overlap_jax.trainer import Trainer

Array = jax.Array


class Batch(NamedTuple):
    """A rule's input: the rollout flattened to [batch_size, ...]."""

    obs: Array  # normalised (the rollout's statistics, or the updated ones: obs_norm_update)
    action: Array
    logp: Array
    adv: Array
    target: Array
    dist_params: Any
    value: Array  # the rollout critic's V(s) (value clipping: vf_clip)


class Segments(NamedTuple):
    """The batch as ``num_segments`` GAE segments of ``segment_length`` steps ([n, L, ...]), for
    ``recompute_adv``: each minibatch recomputes GAE over its segments with the current critic."""

    obs: Array  # [n, L, obs_dim], normalised as Batch.obs
    boot_obs: Array  # [n, obs_dim]: the observation after each segment's last step
    action: Array
    logp: Array
    dist_params: Any
    reward: Array  # scaled
    terminated: Array
    truncated: Array
    trunc_value: Array  # V(final obs) under the rollout critic, used where truncated
    value: Array  # [n, L]: the rollout critic's V(s) (value clipping: vf_clip)


class RuleMetrics(NamedTuple):
    """What every rule reports per update (scalars: means over its steps), and in ``extra`` the
    scalars named by the rule's ``metric_names``."""

    policy_loss: Array
    value_loss: Array
    entropy: Array
    grad_norm: Array
    extra: dict = {}  # noqa: RUF012  (never mutated: a rule passes its own dict)

    def as_dict(self) -> dict[str, Array]:
        """Every reported number by name: the four common ones, then ``extra``."""
        return {**{k: getattr(self, k) for k in CORE_METRICS}, **self.extra}


CORE_METRICS = RuleMetrics._fields[:-1]
"""The names every rule reports (``RuleMetrics`` without ``extra``)."""


def normalize_advantages(adv: Array) -> Array:
    """(A - mean) / (std + 1e-8), scaled by a reciprocal (see optim.py on vmap exactness)."""
    return (adv - adv.mean()) * (1.0 / (adv.std() + 1e-8))


# ---- the losses a rule combines ---------------------------------------------------------------


def policy_terms(trainer: "Trainer", dist_params, action: Array, logp_old: Array, dist_old,
                 adv: Array, hyper: Hyper, beta: Array) -> tuple[Array, Array]:
    """``(policy loss, mean entropy)`` of the trainer's surrogate (the row's, for several) at
    the current ``dist_params``, with the advantages normalised here (SPEC section 1).

    The surrogate reads the two policies' distribution parameters where its table row says so
    (``Surrogate.needs_dists``); the entropy estimate reads the rollout's reparameterised noise
    where it needs it (``ActionHead.noise``)."""
    head = trainer.head
    logp = head.dist(dist_params).log_prob(action)
    pl = surrogates.surrogate_loss(trainer.algos, logp, logp_old, normalize_advantages(adv),
                                   hyper.clip_eps, beta, dist_old=dist_old, dist_new=dist_params,
                                   index=hyper.algo_index)
    ent = jnp.mean(head.entropy(dist_params, trainer.static.entropy, head.noise(dist_old, action)))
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


def shuffled_epochs(static, minibatch, carry, data, key: Array):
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


# ---- rules ------------------------------------------------------------------------------------


class Rule:
    """The base of the rules: the module docstring's contract, with its defaults (no extra
    metrics, no ``Segments``, adaptive beta as SPEC section 4 describes it)."""

    metric_names: tuple[str, ...] = ()
    accepts_segments: bool = False

    def __init__(self, trainer: "Trainer"):
        self.tr = trainer
        self.static = trainer.static

    def init(self, params, hyper: Hyper):
        raise NotImplementedError

    def step(self, params, opt_state, data: Batch | Segments, hyper: Hyper, beta: Array, lr: Array,
             key: Array) -> tuple[Any, Any, RuleMetrics]:
        raise NotImplementedError

    def next_beta(self, beta: Array, penalty: Array, hyper: Hyper) -> Array:
        """Adaptive beta (``adaptive_beta=true``): doubled when the measured penalty (the row's
        own divergence: E[(1-q)^2] = 2 H^2 for btrpo, the KL estimate for ppo_kl) is above 1.5 x
        ``beta_target``, halved below ``beta_target`` / 1.5, kept in [``beta_min``,
        ``beta_max``]; for penalised surrogates only."""
        if not self.static.adaptive_beta:
            return beta
        adapted = jnp.where(penalty > 1.5 * hyper.beta_target, beta * 2.0,
                            jnp.where(penalty < hyper.beta_target / 1.5, beta * 0.5, beta))
        adapted = jnp.clip(adapted, hyper.beta_min, hyper.beta_max)
        return jnp.where(surrogates.has_penalty(self.tr.algos, hyper.algo_index), adapted, beta)


class MinibatchSGD(Rule):
    """``epochs`` passes of shuffled minibatches of the surrogate + value loss - entropy bonus,
    one clipped Adam for actor and critic (SPEC section 4)."""

    accepts_segments = True

    @staticmethod
    def optimizer(hyper: Hyper) -> optax.GradientTransformation:
        # The lr is applied by hand (it is annealed and reported); the state does not depend on
        # any traced value, so it can be built inside any trace.
        return optax.chain(optim.clip_by_global_norm(hyper.max_grad_norm),
                           optim.scale_by_adam(eps=hyper.adam_eps))

    def init(self, params, hyper: Hyper):
        return self.optimizer(hyper).init(params)

    # ---- the loss ------------------------------------------------------------------------

    def loss(self, params, mb: Batch | Segments, hyper: Hyper, beta: Array):
        if isinstance(mb, Segments):
            return self._segment_loss(params, mb, hyper, beta)
        dist_params, value = self.tr.apply(params, mb.obs)
        return self._loss_terms(dist_params, value, mb.action, mb.logp, mb.dist_params, mb.adv,
                                mb.target, mb.value, hyper, beta)

    def _segment_loss(self, params, mb: Segments, hyper: Hyper, beta: Array):
        """The loss with GAE recomputed over the minibatch's segments by the current critic
        (targets and advantages are constants of the gradient, as in ``collect``)."""
        dist_params, value = self.tr.apply(params, mb.obs)  # value: [m, L]
        v = jax.lax.stop_gradient(value)
        boot = jax.lax.stop_gradient(self.tr.value(params, mb.boot_obs))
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
        pl, ent = policy_terms(self.tr, dist_params, action, logp_old, dist_old, adv, hyper, beta)
        vl = value_loss(value, target, value_old, hyper.vf_clip)
        total = pl + hyper.vf_coef * vl - hyper.ent_coef * ent
        return total, (pl, vl, ent)

    # ---- the step ------------------------------------------------------------------------

    def step(self, params, opt_state, batch: Batch | Segments, hyper: Hyper, beta: Array, lr: Array,
             key: Array) -> tuple[Any, Any, RuleMetrics]:
        """``epochs`` passes of shuffled minibatches over ``batch``'s leading axis (transitions,
        or whole segments for ``Segments``)."""
        opt = self.optimizer(hyper)
        grad_fn = jax.value_and_grad(self.loss, has_aux=True)

        def minibatch(carry, mb):
            params, opt_state = carry
            (_, aux), grads = grad_fn(params, mb, hyper, beta)
            updates, opt_state = opt.update(grads, opt_state, params)
            params = optax.apply_updates(params, jax.tree.map(lambda u: -lr * u, updates))
            return (params, opt_state), aux + (optax.tree.norm(grads),)

        (params, opt_state), aux = shuffled_epochs(self.static, minibatch, (params, opt_state), batch, key)
        return params, opt_state, RuleMetrics(*jax.tree.map(jnp.mean, aux))


class NaturalStep(Rule):
    """A trust-region natural-gradient step for the actor and ``epochs`` x ``minibatches`` of
    its own clipped Adam for the critic: TRPO (Schulman et al. 2015) for a table row with
    ``constraint="kl"``, the overlap variant for ``constraint="hellinger"``.

    On the whole batch: the surrogate's gradient g (the row's base term, plus the entropy bonus),
    the natural direction d ~ F^-1 g by ``cg_iters`` of conjugate gradient on Fisher-vector
    products (F: the Hessian of the mean closed-form KL at the policy before the step, plus
    ``cg_damping``), the step scaled so the constraint's quadratic model sits on its bound
    (KL: s^T F s / 2 = ``max_kl``; H^2: s^T F s / 8 = ``max_h2``, SPEC section 2), then a line
    search that halves it up to ``line_search_steps`` times and accepts the first step that
    improves the surrogate and keeps the measured constraint within the bound, else keeps the
    old policy. Both constraints are measured in closed form per state and averaged over the
    batch's states (KL; H^2 = 1 - BC): the sample estimate 1 - mean q has noise of first order in
    log r (~0.003 over CartPole's 512 samples, above the 0.0025 bound), so a line search on it
    accepts and rejects at random."""

    metric_names = ("cg_residual", "step_size", "step_accepted", "backtracks", "constraint_after",
                    "surrogate_gain")

    def init(self, params, hyper: Hyper):
        return MinibatchSGD.optimizer(hyper).init(params["critic"])

    def step(self, params, opt_state, batch: Batch, hyper: Hyper, beta: Array, lr: Array,
             key: Array) -> tuple[Any, Any, RuleMetrics]:
        actor, (pl, ent, gnorm, extra) = self.policy_step(params["actor"], batch, hyper, beta)
        critic, opt_state, vl = self.critic_steps(params["critic"], opt_state, batch, hyper, lr, key)
        return {"actor": actor, "critic": critic}, opt_state, RuleMetrics(pl, vl, ent, gnorm, extra)

    def per_row(self, values: dict[str, Array], hyper: Hyper) -> Array:
        """The row's entry of a table keyed by constraint name (rows of one program may hold
        different constraints: ``sweep.algo=[trpo,btrpo_natural]``; selected by algo_index)."""
        kinds = [surrogates.get(a).constraint for a in self.tr.algos]
        if len(set(kinds)) == 1:
            return values[kinds[0]]
        return jnp.stack([jnp.asarray(values[k], jnp.float32) for k in kinds])[hyper.algo_index]

    def policy_step(self, actor_params, batch: Batch, hyper: Hyper, beta: Array):
        """The actor's natural step: new parameters and (policy loss, entropy, |g|, extra metrics)."""
        tr = self.tr
        kinds = {surrogates.get(a).constraint for a in tr.algos}
        x0, unravel = ravel_pytree(actor_params)
        dist_of = lambda x: tr.actor.apply(unravel(x), batch.obs)  # noqa: E731
        old = jax.lax.stop_gradient(dist_of(x0))  # the policy before the step, on this batch

        def objective(x):  # maximised; the entropy is reported with it
            pl, ent = policy_terms(tr, dist_of(x), batch.action, batch.logp, batch.dist_params,
                                   batch.adv, hyper, beta)
            return -pl + hyper.ent_coef * ent, (pl, ent)

        def measured(x):  # the constraint the line search checks: closed form per state, mean
            new, d = dist_of(x), tr.spec.discrete
            return self.per_row({k: jnp.mean(divergences.policy_kl(d, old, new)) if k == "kl" else
                                 1.0 - jnp.mean(divergences.policy_bc(d, old, new)) for k in kinds}, hyper)

        kl_of = lambda x: jnp.mean(divergences.policy_kl(tr.spec.discrete, old, dist_of(x)))  # noqa: E731
        fvp = lambda v: natural.fisher_vector_product(kl_of, x0, v, hyper.cg_damping)  # noqa: E731
        g, (pl, ent) = jax.grad(objective, has_aux=True)(x0)
        cg = natural.conjugate_gradient(fvp, g, self.static.cg_iters)
        bound = self.per_row({"kl": hyper.max_kl, "hellinger": hyper.max_h2}, hyper)
        coef = self.per_row(natural.QUADRATIC, hyper)
        full = natural.step_scale(cg.x, fvp(cg.x), bound, coef) * cg.x
        search = natural.line_search(lambda x: objective(x)[0], measured, x0, full, bound,
                                     self.static.line_search_steps)
        frac = jnp.where(search.accepted, 0.5 ** search.backtracks.astype(jnp.float32), 0.0)
        extra = {"cg_residual": cg.residual, "step_size": frac * jnp.sqrt(jnp.vdot(full, full)),
                 "step_accepted": search.accepted.astype(jnp.float32),
                 "backtracks": search.backtracks.astype(jnp.float32),
                 "constraint_after": search.constraint, "surrogate_gain": search.improvement}
        return unravel(search.x), (pl, ent, jnp.sqrt(jnp.vdot(g, g)), extra)

    def critic_steps(self, critic_params, opt_state, batch: Batch, hyper: Hyper, lr: Array, key: Array):
        """``epochs`` passes of shuffled minibatches of the value loss, the critic's own Adam."""
        opt = MinibatchSGD.optimizer(hyper)
        grad_fn = jax.value_and_grad(lambda p, mb: value_loss(self.tr.critic.apply(p, mb.obs), mb.target,
                                                              mb.value, hyper.vf_clip))

        def minibatch(carry, mb):
            p, st = carry
            vl, grads = grad_fn(p, mb)
            updates, st = opt.update(grads, st, p)
            return (optax.apply_updates(p, jax.tree.map(lambda u: -lr * u, updates)), st), vl

        (critic_params, opt_state), vl = shuffled_epochs(self.static, minibatch, (critic_params, opt_state),
                                                         batch, key)
        return critic_params, opt_state, jnp.mean(vl)


RULES: dict[str, type] = {"sgd": MinibatchSGD, "natural": NaturalStep}
"""Surrogate.rule -> the rule class (the module docstring's contract)."""


def make_rule(trainer: "Trainer") -> Any:
    """The update rule of the trainer's algos (all of a multi-algo program's algos share one)."""
    kinds = {surrogates.get(a).rule for a in trainer.algos}
    if len(kinds) > 1:
        raise ValueError(f"algo={trainer.static.algo}: its algos use different update rules "
                         f"({', '.join(sorted(kinds))}) and cannot share a program")
    kind = kinds.pop()
    if kind not in RULES:
        raise ValueError(f"algo={trainer.static.algo}: unknown update rule {kind!r}; "
                         f"registered: {', '.join(RULES)}")
    rule = RULES[kind](trainer)
    if trainer.static.recompute_adv and not rule.accepts_segments:
        raise ValueError(f"algo={trainer.static.algo}: update rule {kind!r} does not take "
                         "recompute_adv=true (GAE segments)")
    return rule
