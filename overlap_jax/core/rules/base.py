"""The contract of an update rule: what the trainer hands it, what it declares, what it returns.

The trainer is collect -> prepare -> rule -> diagnose. A rule owns its optimiser state (the
``opt_state`` of ``TrainState``), its losses, its options and the per-update numbers it
reports; the trainer owns the envs, the networks, the batch, the diagnostics and the NaN/Inf
guard. Which rule an algo uses is a column of the surrogate table (``Surrogate.rule``, a rule's
``name``); the trainer builds it with ``registry.make_rule(model)`` and never names a rule class.

A rule is a subclass of ``Rule`` in its own module of this package, registered by that module's
last line (``registry.register(MyRule)``). It declares, as class attributes:

    name: str                         the registry key, what a table row's ``rule`` says
    title: str                        how messages name it ("the natural step")
    static_options: type | None       a frozen dataclass of ``options.opt`` fields: its options
                                      that decide the program (``Static.rule`` holds an instance)
    traced_options: type | None       a ``flax.struct.dataclass`` of ``opt`` fields typed ``Any``:
                                      its traced options (``Hyper.rule``; vmapped, sweepable)
    checks: tuple                     cross-checks ``check(static, hyper)`` raising a one-line
                                      ``options.ConfigError``, run by ``checks.validate``
    accepts_segments: bool            whether ``step`` takes ``Segments`` (``recompute_adv=true``)
    metric_names: tuple[str, ...]     the extra per-update metrics it reports (may be ())

Its options are declared once there: ``config`` reads them from the YAML (each needs its line in
``conf/config.yaml``), validates them, lists them in ``--help`` and sweeps them like the
program's own. It is built once per program as ``rule = cls(model)`` from a ``Model`` (the
networks, action head, env spec, surrogates and ``Static``: never the trainer), and then
implements, all pure, jittable and vmappable (``Hyper``'s fields, ``beta``, ``lr`` and ``key``
are traced; anything static was read at construction)::

    init(params, hyper) -> opt_state        any pytree, its structure independent of traced values
    step(params, opt_state, data, hyper, beta, lr, key) -> (params, opt_state, RuleMetrics)
    next_beta(beta, penalty, hyper) -> beta  the penalty weight for the next update

``data`` is a ``Batch`` (the rollout flattened to [batch_size, ...]), or its ``Segments`` when
``static.recompute_adv``. ``lr`` is the update's (annealed) learning rate, reported by the
trainer; a rule may ignore it. ``RuleMetrics`` holds the numbers every rule reports
(``policy_loss``, ``value_loss``, ``entropy``, ``grad_norm``: scalars, means over the rule's
steps, which the NaN/Inf guard checks) and, in ``extra``, exactly the ``metric_names``; the run
loop writes them (metrics.csv columns, TensorBoard, W&B) with no other change. ``penalty`` (for
``next_beta``) is the trainer's batch diagnostic after the step. The algos of one program
(``algo=ppo+bppo`` rows) share a rule. A rule reads the surrogate through
``losses.policy_terms``, so it holds no algorithm's special case.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp

from overlap_jax.core import surrogates
from overlap_jax.envs.base import EnvSpec
from overlap_jax.core.networks import ActionHead, Actor, Critic
from overlap_jax.core.options import Hyper, Static

Array = jax.Array


@dataclass(frozen=True)
class Model:
    """What a rule may read of the program: the static configuration, the surrogates (several
    when ``hyper.algo_index`` selects the row's), the env's spaces, the action head and the
    actor and critic (flax modules; ``params = {"actor": ..., "critic": ...}``)."""

    static: Static
    algos: tuple[str, ...]
    spec: EnvSpec
    head: ActionHead
    actor: Actor
    critic: Critic

    def apply(self, params, obs: Array) -> tuple[Any, Array]:
        """``(dist_params, value)`` of both (feed-forward) networks at ``obs``."""
        return self.actor.apply(params["actor"], obs), self.critic.apply(params["critic"], obs)

    def value(self, params, obs: Array) -> Array:
        return self.critic.apply(params["critic"], obs)

    @property
    def rows_mapped(self) -> bool:
        """Whether SGD maps its gradients over the rows (``update_rows``; ``auto``: the IMPALA torso
        on a GPU, where vmapped per-row kernels make slow grouped convolutions: ``overlap_jax.core.rowmap``;
        MinAtar's small CNN trained faster vmapped, the nature CNN is not measured)."""
        mode = self.static.update_rows
        if mode == "auto":
            return "impala" in (self.actor.torso, self.critic.torso) and jax.default_backend() == "gpu"
        return mode == "map"

    # ---- any policy, on a rule's data: a Batch's steps, flat ------------------------------------

    def policy(self, actor_params, data: "Batch") -> Any:
        """The actor's distribution parameters at each step of ``data`` (a ``Batch``), in the
        order of ``data.steps()``: at ``data.obs`` for a feed-forward actor; a recurrent one re-runs
        its core over each sequence from its stored state ``data.core["actor"]``."""
        if data.done is None:
            return self.actor.apply(actor_params, data.obs)
        _, out = self.actor.apply(actor_params, data.obs, data.core["actor"], data.done)
        return jax.tree.map(flat_steps, out)

    def values(self, critic_params, data: "Batch") -> Array:
        """V at each step of ``data``, as ``policy``."""
        if data.done is None:
            return self.critic.apply(critic_params, data.obs)
        return flat_steps(self.critic.apply(critic_params, data.obs, data.core["critic"], data.done)[1])

    def forward(self, params, data: "Batch") -> tuple[Any, Array]:
        """``(policy, values)`` of both networks at each step of ``data``."""
        return self.policy(params["actor"], data), self.values(params["critic"], data)

    # ---- recurrent networks, one step of N envs -------------------------------------------------

    def actor_step(self, actor_params, obs: Array, state: Any) -> tuple[Any, Any]:
        """``(dist_params, state after the step)`` of the recurrent actor at ``obs`` [N, ...] from
        its core's ``state`` (reset by the caller where the step ends an episode)."""
        state, out = self.actor.apply(actor_params, obs[:, None], state, _no_done(obs))
        return jax.tree.map(lambda x: x[:, 0], out), state

    def value_at(self, critic_params, obs: Array, state: Any) -> Array:
        """The recurrent critic's V at ``obs`` [N, ...] from its core's ``state`` (kept)."""
        return self.critic.apply(critic_params, obs[:, None], state, _no_done(obs))[1][:, 0]

    def step(self, params, obs: Array, state: dict) -> tuple[Any, Array, dict]:
        """``(dist_params, value, state after)`` of both recurrent networks at ``obs`` [N, ...]."""
        dist_params, actor = self.actor_step(params["actor"], obs, state["actor"])
        critic, value = self.critic.apply(params["critic"], obs[:, None], state["critic"], _no_done(obs))
        return dist_params, value[:, 0], {"actor": actor, "critic": critic}


def _no_done(obs: Array) -> Array:
    """One step's ``done`` [N, 1] (false: the rollout resets the state after the env's step)."""
    return jnp.zeros(obs.shape[:1] + (1,), bool)


def flat_steps(x: Array) -> Array:
    """[sequences, L, ...] -> [sequences * L, ...]."""
    return x.reshape((-1,) + x.shape[2:])


class Batch(NamedTuple):
    """A rule's input: the rollout flattened to [batch_size, ...]; for recurrent networks its
    sequences [num_sequences, sequence_steps, ...] with ``core`` and ``done`` (a rule reads the
    networks' outputs through ``Model.policy`` / ``values`` / ``forward`` and the per-step
    fields through ``steps()``, so it serves both; its minibatches are whole sequences)."""

    obs: Array  # normalised (the rollout's statistics, or the updated ones: obs_norm_update)
    action: Array
    logp: Array
    adv: Array
    target: Array
    dist_params: Any
    value: Array  # the rollout critic's V(s) (value clipping: vf_clip)
    core: Any = None  # recurrent: {"actor": ..., "critic": ...} the cores' state at each sequence's start
    done: Array | None = None  # recurrent [n, L]: the episode ended at the step (the core restarts after)

    def steps(self) -> "Batch":
        """The per-step fields flat [steps, ...] (``Model.policy``'s order), without ``core`` and
        ``done``; a feed-forward batch is already that."""
        if self.done is None:
            return self
        return Batch(*(jax.tree.map(flat_steps, x) for x in self[:7]))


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


class Rule:
    """The base of the rules: the module docstring's contract, with its defaults (no options,
    no checks, no extra metrics, no ``Segments``, adaptive beta as SPEC section 4 says)."""

    name: str = ""
    title: str = ""
    static_options: type | None = None
    traced_options: type | None = None
    checks: tuple[Callable[[Static, Hyper], None], ...] = ()
    accepts_segments: bool = False
    metric_names: tuple[str, ...] = ()

    def __init__(self, model: Model):
        self.model = model
        self.static = model.static
        # the rule's static options: Static.rule as config read it, else the declared defaults
        self.options = model.static.rule if model.static.rule is not None else default_options(
            self.static_options)

    def traced(self, hyper: Hyper) -> Any:
        """The rule's traced options of ``hyper`` (``Hyper.rule``, else the declared defaults)."""
        return hyper.rule if hyper.rule is not None else default_options(self.traced_options)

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
        return jnp.where(surrogates.has_penalty(self.model.algos, hyper.algo_index), adapted, beta)


def default_options(cls: type | None) -> Any:
    """An option class's declared defaults (None for a rule without such options)."""
    return None if cls is None else cls(**{f.name: f.default for f in dataclasses.fields(cls)})
