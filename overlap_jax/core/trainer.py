"""The pure training program: rollout -> GAE -> the update rule -> diagnostics.

``Trainer(static)`` builds the env, networks and update rule for one static configuration (the
rule is the table row's ``Surrogate.rule``, built by ``rules.registry.make_rule`` from a
``rules.base.Model``, the networks and spaces it may read: the trainer calls only the contract
of ``overlap_jax.core.rules.base``, never a rule class) and exposes pure functions:

    init(key, hyper) -> TrainState
    update(state, hyper) -> (state, metrics)            one update (SPEC section 4)
    update_chunk(state, hyper, k) -> (state, metrics[k]) k updates under lax.scan

An update is collect (rollout + GAE) -> prepare (normaliser, segments) -> ``rule.step`` ->
diagnose (batch statistics of the new policy) -> bookkeeping (episode returns, adaptive beta via
``rule.next_beta``, the NaN/Inf guard). Its metrics are ``Trainer.metric_names``: METRIC_NAMES
(diagnose's, the rule's ``RuleMetrics`` and the bookkeeping's) then the rule's own
``metric_names``.

``make_train(config)`` returns ``train(key, hyper=None) -> (state, metrics[num_updates])``,
jit- and vmap-able end to end (``jax.jit(jax.vmap(train))(keys)`` trains many seeds in one
program). The CLI instead calls a jitted, vmapped ``update_chunk`` repeatedly so it can report
progress and stream metrics; nothing on the device grows with the number of updates.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple, Protocol, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from overlap_jax.core import cores, divergences, gae, surrogates
from overlap_jax.envs import VecState, make_vec_env
from overlap_jax.core.networks import Actor, ActionHead, Critic, pooled_shape, torso_for
from overlap_jax.core.normalize import RunningStats
from overlap_jax.core.options import Hyper, Static
from overlap_jax.core.rollout import recurrent_rollout, rollout
from overlap_jax.core.rules import registry
from overlap_jax.core.rules.base import Batch, Model, Segments
from overlap_jax.core.rules.losses import normalize_advantages

Array = jax.Array


@struct.dataclass
class TrainState:
    """Everything needed to continue training exactly; nothing else."""

    params: Any  # {"actor": ..., "critic": ...}
    opt_state: Any
    obs_stats: RunningStats
    env_state: VecState
    key: Array
    update: Array  # updates done so far (int32)
    beta: Array  # penalty weight in force (adapted if static.adaptive_beta)
    last_return: Array  # mean return of the most recent batch that finished an episode
    last_length: Array
    core: Any = None  # recurrent cores: {"actor": ..., "critic": ...}, each env's state before its next step


METRIC_NAMES = (
    "episode_return", "episode_length", "episodes",
    "ratio_mean", "ratio_p99", "ratio_max", "ratio_min",
    "logr_mean", "logr_p99", "logr_max", "logr_min",
    "kl", "bc", "h2", "kl_exact", "bc_exact", "clip_frac",
    "entropy", "policy_loss", "value_loss", "penalty", "explained_var", "grad_norm",
    "lr", "beta", "nonfinite",
)
"""Per-update, per-seed scalars (SPEC section 5), in the metrics CSV's column order: the one
list of them. ``update`` reports them from their producers without naming them again: ``diagnose``
(ratio statistics, divergences, ``clip_frac``, ``penalty``), the rule's ``RuleMetrics``
(``rules.base.CORE_METRICS``) and the trainer's bookkeeping (the rest); a rule's extra
``metric_names`` follow them (``Trainer.metric_names``). ``kl``/``bc``/``h2`` are the sample
estimates of SPEC section 3 on the whole batch after the last epoch; ``*_exact`` are the closed
forms between pi_old(.|s) and pi_theta(.|s) averaged over the batch states. ``nonfinite`` is
the NaN/Inf guard's bitmask for the update (see ``nonfinite_mask``); 0 when all was finite."""

NONFINITE_BITS = {1: "loss", 2: "gradient", 4: "parameters"}


def nonfinite_mask(losses: tuple[Array, ...], grad_norm: Array, params: Any) -> Array:
    """Bitmask of the quantities of one update that are not finite: 1 loss, 2 gradient,
    4 parameters (int32 scalar; see ``NONFINITE_BITS``)."""
    loss_bad = ~jnp.all(jnp.isfinite(jnp.stack(losses)))
    params_bad = ~jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(params)]))
    return (loss_bad.astype(jnp.int32) + 2 * (~jnp.isfinite(grad_norm)).astype(jnp.int32)
            + 4 * params_bad.astype(jnp.int32))


EVAL_NAMES = ("eval_return_det", "eval_return_stoch", "eval_length_det", "eval_length_stoch")
"""Per-update evaluation scalars (means over ``eval_episodes`` fresh episodes): NaN in updates
without an evaluation (see ``Static.eval_interval``)."""


class EvalResult(NamedTuple):
    """Undiscounted return and length of each evaluation episode, shape [num_episodes]."""

    return_det: Array  # deterministic policy (Gaussian mean / argmax)
    return_stoch: Array  # sampled actions
    length_det: Array
    length_stoch: Array


class Trainer:
    """The compiled-program factory for one ``Static`` configuration."""

    def __init__(self, static: Static):
        self.static = static
        self.algos = surrogates.algo_ids(static.algo)  # several: each row selects by hyper.algo_index
        self.env = make_vec_env(static.env, static.num_envs, static.env_backend, static.episode_length,
                                static.reset_mode, static.env_workers, static.env_options)
        self.spec = spec = self.env.spec
        if spec.discrete and surrogates.needs_dists(self.algos):  # the table row's flag
            raise ValueError(f"algo={static.algo} needs continuous actions; {static.env} is discrete")
        # null options resolved by the observations: frames get a CNN and no normalisation
        self.frame_shape = pooled_shape(spec.shape, static.frame_pool)  # what the CNN sees
        self.torso = torso_for(static.torso, self.frame_shape)
        self.normalize_obs = static.normalize_obs and not spec.pixels  # frames: scaled in the torso
        self.head = ActionHead(spec.discrete, static.squash)
        frames = dict(torso=self.torso, obs_rank=len(spec.shape), obs_scale=spec.obs_scale,
                      frame_pool=static.frame_pool)
        self.recurrent = cores.recurrent(static.core)
        if self.recurrent:  # each network its own core (docs/recurrent.md says why)
            frames.update(core=static.core, core_size=static.core_size)
        self.actor = Actor(spec.action_dim, spec.discrete, static.policy_hidden, static.activation,
                           static.std_type, static.init_std, weight_init=static.init, **frames)
        self.critic = Critic(static.value_hidden, static.activation, static.init, **frames)
        # what the rule may read; the rule owns the optimiser state, the losses and its options
        self.model = Model(static, self.algos, self.spec, self.head, self.actor, self.critic)
        self.rule = registry.make_rule(self.model)
        self.metric_names = metric_names(self.rule)

    # ---- networks ------------------------------------------------------------------------

    def normalize(self, stats: RunningStats, obs: Array) -> Array:
        return stats.normalize(obs) if self.normalize_obs else obs

    def batched(self, fn: Callable[[Array], Any], x: Array) -> Any:
        """``fn`` over a batch ``x`` [B, ...]: in one pass for an MLP; a CNN's in minibatch-sized
        chunks (``lax.map``), so a full-batch pass (diagnostics, the truncation bootstrap) holds
        one minibatch's conv activations, not the whole batch's."""
        if self.torso == "mlp":
            return fn(x)
        return jax.lax.map(fn, x, batch_size=self.static.minibatch_size)

    def act(self, params, stats: RunningStats, obs: Array, key: Array | None = None) -> Array:
        """Env action for raw observations: sampled if ``key`` is given, else the mode
        (feed-forward policies; ``act_step`` carries a recurrent core's state)."""
        if self.recurrent:
            raise ValueError("Trainer.act: a recurrent policy acts with act_step (its core's state)")
        dist_params = self.actor.apply(params["actor"], self.normalize(stats, obs))
        raw = self.head.mode(dist_params) if key is None else self.head.dist(dist_params).sample(seed=key)
        return self.head.env_action(raw)

    def act_step(self, params, stats: RunningStats, obs: Array, state: Any,
                 key: Array | None = None) -> tuple[Array, Any]:
        """``act`` for any policy: ``(action, the actor core's state after the step)``, from its
        ``state`` before it (``actor_state``; None and unchanged for a feed-forward one)."""
        if not self.recurrent:
            return self.act(params, stats, obs, key), state
        dist_params, state = self.model.actor_step(params["actor"], self.normalize(stats, obs), state)
        raw = self.head.mode(dist_params) if key is None else self.head.dist(dist_params).sample(seed=key)
        return self.head.env_action(raw), state

    def actor_state(self, batch: int) -> Any:
        """The actor core's state for ``batch`` fresh episodes (None: feed-forward)."""
        return cores.initial_state(self.static.core, self.static.core_size, batch) if self.recurrent else None

    def core_state(self, batch: int) -> Any:
        """Both networks' core states for ``batch`` fresh episodes (None: feed-forward)."""
        if not self.recurrent:
            return None
        return {"actor": self.actor_state(batch), "critic": self.actor_state(batch)}

    # ---- program -------------------------------------------------------------------------

    def init(self, key: Array, hyper: Hyper) -> TrainState:
        k_actor, k_critic, k_env, key = jax.random.split(key, 4)
        dummy = jnp.zeros((1,) + self.spec.shape, self.spec.obs_dtype)
        if self.recurrent:  # one sequence of one step
            one, done = self.core_state(1), jnp.zeros((1, 1), bool)
            params = {"actor": self.actor.init(k_actor, dummy[:, None], one["actor"], done),
                      "critic": self.critic.init(k_critic, dummy[:, None], one["critic"], done)}
        else:
            params = {"actor": self.actor.init(k_actor, dummy), "critic": self.critic.init(k_critic, dummy)}
        env_state = self.env.reset(k_env)
        stats = RunningStats.create(self.spec.shape)
        if self.normalize_obs:
            stats = stats.update(env_state.obs)
        return TrainState(
            params=params,
            opt_state=self.rule.init(params, hyper),
            obs_stats=stats,
            env_state=env_state,
            key=key,
            update=jnp.zeros((), jnp.int32),
            beta=jnp.asarray(hyper.beta, jnp.float32),
            last_return=jnp.zeros(()),
            last_length=jnp.zeros(()),
            core=self.core_state(self.static.num_envs),
        )

    def _flat(self, x: Array) -> Array:
        """[num_steps, num_envs, ...] -> [batch_size, ...]."""
        return x.reshape((self.static.batch_size,) + x.shape[2:])

    def _sequences(self, x: Array) -> Array:
        """[num_steps, num_envs, ...] -> [num_sequences, sequence_steps, ...], env-major (each
        env's rollout cut into consecutive sequences)."""
        s = self.static
        x = jnp.swapaxes(x, 0, 1)
        return x.reshape((s.num_sequences, s.sequence_steps) + x.shape[2:])

    def layout(self, x: Array) -> Array:
        """[num_steps, num_envs, ...] -> the batch's layout: flat [batch_size, ...] (feed-forward)
        or sequences [num_sequences, sequence_steps, ...] (recurrent)."""
        return self._sequences(x) if self.recurrent else self._flat(x)

    def collect(self, params, stats: RunningStats, env_state: VecState, key: Array,
                hyper: Hyper, core: Any = None) -> tuple[VecState, Any, Batch, Array, Any]:
        """Rollout of ``num_steps`` steps, then GAE once over it: ``(env_state, traj, batch,
        next_values, core)`` with ``batch`` in ``layout`` and ``next_values`` [T, N] the values
        bootstrapped after each step: V(s_{t+1}), or V(final obs) on truncation (never used on
        termination). Recurrent: the rollout starts from the cores' state ``core``, ``batch``
        holds the state at each sequence's start, ``core`` is the state after the rollout
        (None for feed-forward)."""
        s = self.static
        if self.recurrent:
            env_state, core, traj, starts = self._recurrent_rollout(params, stats, env_state, core, key)
            last_value = self.model.value_at(params["critic"], self.normalize(stats, env_state.obs),
                                             core["critic"])
            final_values = traj.value if traj.final_value is None else traj.final_value
        else:
            env_state, traj = rollout(self.model.apply, self.head, self.env, params, stats,
                                      self.normalize_obs, env_state, key, s.num_steps)
            last_value = self.model.value(params, self.normalize(stats, env_state.obs))
            if traj.final_obs is None:  # the env never truncates: V(final obs) is never read
                final_values = traj.value
            else:
                final_values = self.batched(lambda o: self.model.value(params, o), self._flat(
                    self.normalize(stats, traj.final_obs))).reshape(traj.value.shape)
        next_values = gae.bootstrap_values(traj.value, last_value, final_values, traj.truncated)
        cut = traj.terminated | traj.truncated
        terminated = self.terminal(traj)
        if s.unroll_length:  # the recursion also stops at every segment end (V bootstraps there)
            seg_end = (jnp.arange(s.num_steps) + 1) % s.unroll_length == 0
            cut = cut | seg_end.reshape((-1,) + (1,) * (cut.ndim - 1))
        adv, target = gae.gae(traj.reward * hyper.reward_scale, traj.value, next_values,
                              terminated, cut, hyper.gamma, hyper.gae_lambda)
        flat = self.layout
        batch = Batch(flat(self.normalize(stats, traj.obs)), flat(traj.action), flat(traj.logp),
                      flat(adv), flat(target), jax.tree.map(flat, traj.dist_params), flat(traj.value))
        if self.recurrent:  # starts [T/L, N, ...] -> [N * T/L, ...], the sequences' order
            starts = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1).reshape((-1,) + x.shape[2:]), starts)
            batch = batch._replace(core=starts, done=flat(traj.terminated | traj.truncated))
        return env_state, traj, batch, next_values, core

    def _recurrent_rollout(self, params, stats: RunningStats, env_state: VecState, core: Any, key: Array):
        """``rollout.recurrent_rollout`` with this program's networks: V(final obs) is computed
        in the step from the critic core's state where truncations are bootstrapped."""
        s = self.static
        bootstrap = self.spec.truncates and s.truncation == "bootstrap"
        return recurrent_rollout(self.model.step, self.model.value_at, self.head, self.env, params, stats,
                                 self.normalize_obs, env_state, core, key, s.num_steps, s.sequence_steps,
                                 bootstrap)

    def terminal(self, traj) -> Array:
        """Where GAE's return ends with no bootstrap: terminations, and truncations too with
        ``truncation=terminate`` (then V(final obs) is never read)."""
        if self.static.truncation == "terminate":
            return traj.terminated | traj.truncated
        return traj.terminated

    def segments(self, traj, env_state: VecState, next_values: Array, batch: Batch,
                 stats: RunningStats, hyper: Hyper) -> Segments:
        """``collect``'s trajectory ([T, N, ...]) cut into [N * T / L, L, ...] segments,
        env-major. Observations are ``batch.obs`` (already normalised, T-major flat) in segment
        order; the bootstrap observations are normalised with ``stats``, as ``batch.obs`` was."""
        s = self.static
        L, n = s.segment_length, s.num_segments

        def seg(x):  # [T, N, ...] -> [N, T/L, L, ...] -> [n, L, ...]
            x = jnp.swapaxes(x, 0, 1)
            return x.reshape((n, L) + x.shape[2:])

        next_obs = jnp.concatenate([traj.obs[1:], env_state.obs[None]], axis=0)
        boot = jnp.swapaxes(next_obs[L - 1::L], 0, 1).reshape((n,) + next_obs.shape[2:])
        obs = batch.obs.reshape(traj.obs.shape)
        return Segments(seg(obs), self.normalize(stats, boot), seg(traj.action), seg(traj.logp),
                        jax.tree.map(seg, traj.dist_params), seg(traj.reward * hyper.reward_scale),
                        seg(self.terminal(traj)), seg(traj.truncated), seg(next_values), seg(traj.value))

    def diagnose(self, params, batch: Batch, hyper: Hyper) -> dict[str, Array]:
        """Ratio statistics, sample and closed-form divergences and the penalty between the
        rollout policy (``batch``) and ``params``, over the whole batch (SPEC section 5)."""
        new_dist = self.batch_policy(params["actor"], batch)
        batch = batch.steps()  # recurrent: the sequences' steps, flat as new_dist
        logp_new = self.head.dist(new_dist).log_prob(batch.action)
        out = surrogates.ratio_diagnostics(self.algos, logp_new, batch.logp,
                                           normalize_advantages(batch.adv), hyper.clip_eps,
                                           index=hyper.algo_index)
        kl_exact = divergences.policy_kl(self.spec.discrete, batch.dist_params, new_dist)
        bc_exact = divergences.policy_bc(self.spec.discrete, batch.dist_params, new_dist)
        out["penalty"] = surrogates.penalty_value(  # reads the Gaussians where the row needs them
            self.algos, surrogates.ratios(logp_new, batch.logp), batch.dist_params, new_dist,
            index=hyper.algo_index)
        out["kl_exact"], out["bc_exact"] = jnp.mean(kl_exact), jnp.mean(bc_exact)
        return out

    def batch_policy(self, actor_params, batch: Batch) -> Any:
        """The actor's distribution parameters at every step of ``batch`` (flat [batch_size, ...]),
        a CNN's in minibatch-sized chunks (``batched``); a recurrent actor re-runs its core over
        each sequence from the state stored at its start."""
        if not self.recurrent:
            return self.batched(lambda o: self.actor.apply(actor_params, o), batch.obs)
        if self.torso == "mlp":
            return self.model.policy(actor_params, batch)
        one = lambda b: self.model.policy(actor_params, jax.tree.map(lambda x: x[None], b))  # noqa: E731
        out = jax.lax.map(one, batch, batch_size=self.static.num_sequences // self.static.minibatches)
        return jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), out)

    def prepare(self, stats: RunningStats, env_state: VecState, traj, batch: Batch,
                next_values: Array, hyper: Hyper) -> tuple[Batch | Segments, Batch, RunningStats]:
        """From ``collect``'s outputs (rolled out under ``stats``) to the SGD's input:
        ``(data, batch, new_stats)``. ``data`` is ``batch``, or its ``Segments`` when
        ``recompute_adv``; ``batch`` is re-normalised with ``new_stats`` when
        ``obs_norm_update=before``; ``new_stats`` have absorbed the rollout's observations."""
        s = self.static
        new_stats = stats.update(traj.obs) if self.normalize_obs else stats
        if self.normalize_obs and s.obs_norm_update == "before":
            # brax's order: the update sees the batch normalised by statistics that include it
            # (pi_old's log-probabilities stay those of the rollout)
            batch = batch._replace(obs=self.layout(new_stats.normalize(traj.obs)))
            train_stats = new_stats
        else:
            train_stats = stats
        data = (self.segments(traj, env_state, next_values, batch, train_stats, hyper)
                if s.recompute_adv else batch)
        return data, batch, new_stats

    def learning_rate(self, done: Array, hyper: Hyper) -> Array:
        """The lr of the update after ``done`` updates: annealed linearly to 0 (``anneal_lr``)."""
        s = self.static
        frac = done.astype(jnp.float32) / s.num_updates
        return hyper.lr * (1.0 - frac) if s.anneal_lr else hyper.lr * jnp.ones(())

    def update(self, state: TrainState, hyper: Hyper) -> tuple[TrainState, dict[str, Array]]:
        """One update: rollout, GAE, the rule's step, batch diagnostics, bookkeeping."""
        key, k_roll, k_rule = jax.random.split(state.key, 3)
        stats = state.obs_stats
        with jax.named_scope("collect"):  # names the phases in profiles
            env_state, traj, batch, next_values, core = self.collect(state.params, stats, state.env_state,
                                                                     k_roll, hyper, state.core)

        with jax.named_scope("prepare"):
            data, batch, new_stats = self.prepare(stats, env_state, traj, batch, next_values, hyper)

        with jax.named_scope("sgd"):  # the rule's step (the phase keeps its name in profiles)
            lr = self.learning_rate(state.update, hyper)
            params, opt_state, rule_metrics = self.rule.step(
                state.params, state.opt_state, data, hyper, state.beta, lr, k_rule)

        with jax.named_scope("diagnose"):
            diag = self.diagnose(params, batch, hyper)

        with jax.named_scope("bookkeeping"):
            beta = self.rule.next_beta(state.beta, diag["penalty"], hyper)
            episodes = self._episode_stats(traj, state)
            new_state = TrainState(params, opt_state, new_stats, env_state, key, state.update + 1,
                                   beta, episodes["episode_return"], episodes["episode_length"], core)
            # NaN/Inf guard: a failed update leaves the whole state at its last good value (the seed
            # is then frozen: the same inputs fail again); the host reports and checkpoints it.
            r = rule_metrics
            nonfinite = nonfinite_mask((r.policy_loss, r.value_loss, r.entropy), r.grad_norm, params)
            new_state = jax.tree.map(lambda new, old: jnp.where(nonfinite > 0, old, new), new_state, state)
            var_t = jnp.var(batch.target)
            explained = 1.0 - jnp.var(batch.target - batch.value) / jnp.maximum(var_t, 1e-8)
            metrics = {**diag, **rule_metrics.as_dict(), **episodes, "explained_var": explained,
                       "lr": lr, "beta": state.beta, "nonfinite": nonfinite}
        return new_state, self._in_order(metrics)

    def _episode_stats(self, traj, state: TrainState) -> dict[str, Array]:
        """Mean return and length of the episodes the rollout finished (the last ones reported
        when it finished none) and their number."""
        done = traj.terminated | traj.truncated
        n_done = jnp.sum(done)
        ep_ret = jnp.where(n_done > 0, jnp.sum(traj.ep_return * done) / jnp.maximum(n_done, 1),
                           state.last_return)
        ep_len = jnp.where(n_done > 0, jnp.sum(traj.ep_length * done) / jnp.maximum(n_done, 1),
                           state.last_length)
        return {"episode_return": ep_ret, "episode_length": ep_len,
                "episodes": n_done.astype(jnp.float32)}

    def _in_order(self, metrics: dict[str, Array]) -> dict[str, Array]:
        """``metrics`` in ``metric_names``' order; a name reported but not declared (or declared
        but not reported) is an error at trace time."""
        if set(metrics) != set(self.metric_names):
            raise ValueError(f"update rule {type(self.rule).__name__}: reported metrics differ from the "
                             f"declared ones: extra {sorted(set(metrics) - set(self.metric_names))}, "
                             f"missing {sorted(set(self.metric_names) - set(metrics))}")
        return {k: metrics[k] for k in self.metric_names}

    def evaluate(self, params, obs_stats: RunningStats, key: Array, num_episodes: int) -> EvalResult:
        """``num_episodes`` fresh episodes with the deterministic and as many with the stochastic
        policy, on their own envs (the training envs and RNG stream are untouched). Each env runs
        until its first episode ends or hits the time limit."""
        n, limit = num_episodes, self.env.max_episode_steps
        env = self.env.for_eval(2 * n, limit)
        k_env, k_act = jax.random.split(key)
        det = jnp.arange(2 * n) < n

        def cond(carry):
            t, alive = carry[0], carry[4]
            return (t < limit) & jnp.any(alive)

        def body(carry):
            t, vs, ret, length, alive, key, core = carry
            key, k = jax.random.split(key)
            if self.recurrent:  # the actor's core from a fresh state: each env plays one episode
                dist_params, core = self.model.actor_step(params["actor"], self.normalize(obs_stats, vs.obs),
                                                          core)
            else:
                dist_params = self.actor.apply(params["actor"], self.normalize(obs_stats, vs.obs))
            mode, sample = self.head.mode(dist_params), self.head.dist(dist_params).sample(seed=k)
            raw = jnp.where(det.reshape((-1,) + (1,) * (mode.ndim - 1)), mode, sample)
            vs, out = env.step(vs, self.head.env_action(raw))
            ret = ret + jnp.where(alive, out.reward, 0.0)
            length = length + alive.astype(jnp.int32)
            alive = alive & ~(out.terminated | out.truncated)
            return t + 1, vs, ret, length, alive, key, core

        zeros = jnp.zeros(2 * n)
        init = (jnp.zeros((), jnp.int32), env.reset(k_env), zeros, jnp.zeros(2 * n, jnp.int32),
                jnp.ones(2 * n, bool), k_act, self.actor_state(2 * n))
        _, _, ret, length, _, _, _ = jax.lax.while_loop(cond, body, init)
        length = length.astype(jnp.float32)
        return EvalResult(ret[:n], ret[n:], length[:n], length[n:])

    def eval_due(self, done: Array | int) -> Array | bool:
        """Whether the evaluation schedule evaluates after ``done`` updates: every
        ``eval_interval``-th update and the last one (never with ``eval_every=0``)."""
        every = self.static.eval_interval
        if every <= 0:
            return False
        return (done % every == 0) | (done == self.static.num_updates)

    def eval_snapshot(self, state: TrainState) -> tuple:
        """What an evaluation of ``state`` reads (actor, normaliser, RNG key): evaluating the
        snapshot (``evaluate_snapshot``) gives exactly the in-program evaluation's numbers."""
        return {"actor": state.params["actor"]}, state.obs_stats, state.key

    def evaluate_snapshot(self, snapshot: tuple) -> dict[str, Array]:
        """EVAL_NAMES (means over ``eval_episodes`` episodes) of one ``eval_snapshot``."""
        params, obs_stats, key = snapshot
        r = self.evaluate(params, obs_stats, jax.random.fold_in(key, 0x5EED), self.static.eval_episodes)
        return {name: jnp.mean(v) for name, v in zip(EVAL_NAMES, r)}

    def _scan_updates(self, state: TrainState, hyper: Hyper, num_updates: int,
                      first_update: Array | int, after: Callable, carry: Any):
        """The chunk loop: ``num_updates`` (static) updates under ``lax.scan``. After each,
        ``after(state, due, carry) -> (carry, more_metrics)`` with ``due`` whether the evaluation
        schedule evaluates that update (``eval_due``). Returns ``(state, metrics, carry)``."""
        def step(c, i):
            st, extra = c
            st, metrics = self.update(st, hyper)
            extra, more = after(st, self.eval_due(i + 1), extra)
            return (st, extra), {**metrics, **more}

        (state, carry), metrics = jax.lax.scan(
            step, (state, carry), first_update + jnp.arange(num_updates))
        return state, metrics, carry

    def update_chunk_snapshots(self, state: TrainState, hyper: Hyper, num_updates: int,
                               first_update: Array | int, slots: int):
        """The chunk's updates, recording the ``eval_snapshot`` of every evaluated update (in
        order, at most ``slots`` per chunk; unused slots hold zeros): ``(state, metrics,
        snapshots)``. ``update_chunk`` evaluates them inside its program; the CLI's chunk program
        (``program.py``) returns them to a separate evaluation program (``evaluate_snapshot``
        vmapped over the slots), so it holds one copy of the env step and compiles 2.4-2.6x
        faster for MJX envs (CPU, BENCHMARKS.md)."""
        template = self.eval_snapshot(state)
        snaps = jax.tree.map(lambda x: jnp.zeros((slots,) + x.shape, x.dtype), template)

        def record(st, due, carry):
            snaps, j = carry
            snaps = jax.tree.map(lambda buf, x: jnp.where(due, buf.at[j].set(x), buf),
                                 snaps, self.eval_snapshot(st))
            return (snaps, j + jnp.asarray(due, jnp.int32)), {}

        state, metrics, (snaps, _) = self._scan_updates(
            state, hyper, num_updates, first_update, record, (snaps, jnp.zeros((), jnp.int32)))
        return state, metrics, snaps

    def eval_slots(self, num_updates: int, first_update: Array | int = 0) -> int:
        """How many updates of a chunk of ``num_updates`` starting after ``first_update`` the
        schedule evaluates: exactly, for a Python int; else the most any such chunk can have."""
        if self.static.eval_interval <= 0:
            return 0
        if isinstance(first_update, int):
            return sum(bool(self.eval_due(d)) for d in range(first_update + 1, first_update + num_updates + 1))
        return min(num_updates, -(-num_updates // self.static.eval_interval) + 1)

    def update_chunk(self, state: TrainState, hyper: Hyper, num_updates: int,
                     first_update: Array | int = 0):
        """``num_updates`` (static) updates under ``lax.scan``; metrics have a leading axis.

        ``first_update`` is the number of updates done before this chunk, passed unbatched
        (``in_axes=None`` under vmap). Evaluation takes the one path the CLI takes
        (``program.py``), inside this program: the chunk records the ``eval_snapshot`` of every
        evaluated update (``update_chunk_snapshots``), then evaluates the recorded ones one after
        another (``lax.map`` of ``evaluate_snapshot``, one evaluation's memory; an unused slot
        is a real branch skipped) and writes EVAL_NAMES at those updates, NaN elsewhere."""
        slots = self.eval_slots(num_updates, first_update)
        if not slots:
            state, metrics, _ = self._scan_updates(state, hyper, num_updates, first_update,
                                                   lambda st, due, carry: (carry, {}), ())
            return state, metrics
        state, metrics, snaps = self.update_chunk_snapshots(state, hyper, num_updates, first_update, slots)
        due = self.eval_due(first_update + 1 + jnp.arange(num_updates))  # unbatched, as in the scan
        count = jnp.sum(due)
        skip = lambda snap: {name: jnp.full((), jnp.nan) for name in EVAL_NAMES}  # noqa: E731
        ev = jax.lax.map(lambda js: jax.lax.cond(js[0] < count, self.evaluate_snapshot, skip, js[1]),
                         (jnp.arange(slots), snaps))
        slot = jnp.maximum(jnp.cumsum(due) - 1, 0)
        return state, {**metrics, **{name: jnp.where(due, ev[name][slot], jnp.nan) for name in EVAL_NAMES}}


class Configured(Protocol):
    """What ``make_train`` reads of a run's configuration (``overlap_jax.run.schema.Config``): its
    program and its traced hyperparameters. The core takes the configuration by this shape rather
    than importing ``Config``: the core never imports the run layer (docs/layout.md)."""

    static: Static
    hyper: Hyper


def make_train(config: Configured | Static, hyper: Hyper | None = None
               ) -> Callable[..., tuple[TrainState, dict[str, Array]]]:
    """``train(key, hyper=None) -> (final TrainState, metrics of shape [num_updates])``.

    ``metrics`` holds METRIC_NAMES and, unless ``eval_every=0``, EVAL_NAMES (NaN in updates
    without an evaluation).

    Pure and jittable; vmap it over keys (and hypers) for seeds and sweeps::

        train = make_train(config.load(["env=cartpole", "algo=ppo"]))
        state, metrics = jax.jit(jax.vmap(train))(jax.random.split(jax.random.PRNGKey(0), 4))
    """
    if isinstance(config, Static):
        static, default = config, Hyper()
    else:  # a run's Config (overlap_jax.run.schema), read by shape: see Configured
        static, default = config.static, config.hyper
    default = (hyper or default).as_arrays()
    trainer = Trainer(static)

    def train(key: Array, hyper: Hyper | None = None):
        h = default if hyper is None else hyper
        return trainer.update_chunk(trainer.init(key, h), h, static.num_updates)

    train.trainer = trainer  # type: ignore[attr-defined]
    return train


def metric_names(rule: Any) -> tuple[str, ...]:
    """The per-update metric names of a trainer with ``rule``: METRIC_NAMES, then the rule's
    ``metric_names`` (which must be new names)."""
    extra = tuple(rule.metric_names)
    clash = sorted(set(extra) & set(METRIC_NAMES + EVAL_NAMES)) or sorted(
        {n for n in extra if extra.count(n) > 1})
    if clash:
        raise ValueError(f"update rule {type(rule).__name__}: metric_names repeats {clash}")
    return METRIC_NAMES + extra


def seed_keys(seed: int, seeds: int) -> Array:
    """Keys for seeds ``seed, ..., seed + seeds - 1``: seed k of a vmapped run uses the same key
    as ``seeds=1 seed=seed+k`` (``prng_keys``: one vectorised call)."""
    return prng_keys(range(seed, seed + seeds))


def prng_keys(seeds: Sequence[int]) -> jax.Array:
    """``PRNGKey(s)`` for every seed, [R, 2], in one vectorised call: the same keys bit for bit
    (tested), where stacking R keys built one by one takes time quadratic in R (minutes for
    100,000 rows). A Python int seed is taken modulo 2**32 without x64, as ``PRNGKey`` does.
    The rows' keys too (``overlap_jax.run.rows`` imports it from here)."""
    if jax.config.jax_enable_x64:
        arr = np.asarray(seeds, np.int64)
    else:
        arr = np.asarray([int(s) % 2**32 for s in seeds], np.uint32)
    return jax.vmap(jax.random.PRNGKey)(jnp.asarray(arr))


__all__ = ["EVAL_NAMES", "METRIC_NAMES", "NONFINITE_BITS", "EvalResult", "TrainState", "Trainer",
           "Configured", "make_train", "metric_names", "nonfinite_mask", "prng_keys", "seed_keys"]
