"""Rollout: ``lax.scan`` over T steps of N parallel envs under the current policy; a recurrent
policy's (``recurrent_rollout``) carries its cores' state and keeps it at each sequence's start."""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp

from overlap_jax.core import cores
from overlap_jax.envs.base import VecEnv, VecState
from overlap_jax.core.networks import ActionHead
from overlap_jax.core.normalize import RunningStats

Array = jax.Array


class Transition(NamedTuple):
    """One step of N envs; a rollout stacks these to [T, N, ...]."""

    obs: Array  # raw observation the action was taken in
    action: Array  # stored raw (pre-squash) sample
    logp: Array  # log pi_old(a|s), cached here and never recomputed
    value: Array  # V(s) under the rollout parameters
    reward: Array  # raw env reward (scaling happens in the update)
    terminated: Array
    truncated: Array
    final_obs: Array | None  # raw observation reached by the step, before any reset; None where
    # the env never truncates (read only on truncation: frames are not stored twice for nothing)
    dist_params: Any  # pi_old's logits or (mean, std), for exact divergences and WPO
    ep_return: Array  # return of the episode that ended at this step (valid where done)
    ep_length: Array
    final_value: Array | None = None  # recurrent: V(final obs) from the critic core's state after
    # the step (read only on truncation; None where truncations are not bootstrapped)


def _normalizer(obs_stats: RunningStats, normalize_obs: bool) -> Callable[[Array], Array]:
    return obs_stats.normalize if normalize_obs else (lambda o: o)


def _act(head: ActionHead, env: VecEnv, vs: VecState, dist_params: Any, key: Array):
    """One step of both rollouts: an action sampled from ``dist_params`` (pi_old at ``vs.obs``),
    its log-probability, and the envs stepped with it: ``(raw, logp, new_vs, out)``."""
    dist = head.dist(dist_params)
    raw = dist.sample(seed=key)
    logp = dist.log_prob(raw)
    new_vs, out = env.step(vs, head.env_action(raw))
    return raw, logp, new_vs, out


def rollout(
    apply_fn: Callable[[Any, Array], tuple[Any, Array]],
    head: ActionHead,
    env: VecEnv,
    params: Any,
    obs_stats: RunningStats,
    normalize_obs: bool,
    env_state: VecState,
    key: Array,
    num_steps: int,
) -> tuple[VecState, Transition]:
    """Collect ``num_steps`` steps. ``apply_fn(params, norm_obs) -> (dist_params, value)``."""
    norm = _normalizer(obs_stats, normalize_obs)

    def step(carry, _):
        vs, key = carry
        key, k = jax.random.split(key)
        dist_params, value = apply_fn(params, norm(vs.obs))
        raw, logp, new_vs, out = _act(head, env, vs, dist_params, k)
        final = out.final_obs if env.spec.truncates else None
        tr = Transition(vs.obs, raw, logp, value, out.reward, out.terminated, out.truncated,
                        final, dist_params, out.ep_return, out.ep_length)
        return (new_vs, key), tr

    (env_state, _), traj = jax.lax.scan(step, (env_state, key), None, length=num_steps)
    return env_state, traj


def recurrent_rollout(
    step_fn: Callable[[Any, Array, Any], tuple[Any, Array, Any]],
    value_fn: Callable[[Any, Array, Any], Array],
    head: ActionHead,
    env: VecEnv,
    params: Any,
    obs_stats: RunningStats,
    normalize_obs: bool,
    env_state: VecState,
    core: Any,
    key: Array,
    num_steps: int,
    sequence_steps: int,
    bootstrap_final: bool,
) -> tuple[VecState, Any, Transition, Any]:
    """``rollout`` for recurrent networks: ``step_fn(params, norm_obs, core) -> (dist_params,
    value, core after)``; after each env step the cores restart where the episode ended
    (``cores.reset``). With ``bootstrap_final``, V(final obs) is ``value_fn(params["critic"],
    norm_final_obs, critic core after)`` in the step (the core's state is gone after it).
    Returns ``(env_state, core, traj [T, N, ...], starts)``: ``starts`` [T / sequence_steps, N, ...]
    the cores' state at each sequence's first step, what the update re-runs them from."""
    norm = _normalizer(obs_stats, normalize_obs)

    def step(carry, _):
        vs, core, key = carry
        key, k = jax.random.split(key)
        dist_params, value, after = step_fn(params, norm(vs.obs), core)
        raw, logp, new_vs, out = _act(head, env, vs, dist_params, k)
        final_value = value_fn(params["critic"], norm(out.final_obs), after["critic"]) if bootstrap_final else None
        tr = Transition(vs.obs, raw, logp, value, out.reward, out.terminated, out.truncated, None,
                        dist_params, out.ep_return, out.ep_length, final_value)
        return (new_vs, cores.reset(after, out.terminated | out.truncated), key), tr

    def sequence(carry, _):
        after, traj = jax.lax.scan(step, carry, None, length=sequence_steps)
        return after, (carry[1], traj)

    (env_state, core, _), (starts, traj) = jax.lax.scan(
        sequence, (env_state, core, key), None, length=num_steps // sequence_steps)
    traj = jax.tree.map(lambda x: x.reshape((num_steps,) + x.shape[2:]), traj)
    return env_state, core, traj, starts
