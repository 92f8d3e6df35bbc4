"""The small environment interface and the vectorised auto-reset wrapper.

An adapter (one per source: gymnax, Brax, Playground) exposes a *single* environment with no
auto-reset and no time limit:

    reset(key) -> (state, obs)
    step(key, state, action) -> (state, obs, reward, terminated)

``VecEnv`` batches it over ``num_envs``, applies the time limit (truncation), tracks episode
returns and resets finished episodes, keeping the true pre-reset observation in
``StepOut.final_obs`` so that GAE can bootstrap V(final obs) on truncation.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct

Array = jax.Array

# The name of the mesh axis a program's rows are sharded over (``overlap_jax.run.devices`` builds
# the mesh). Declared here, in the lowest wing, because the host bridge (``envs/host.py``) asks for
# its shard's index inside the program, and envs import nothing above them; devices imports it.
AXIS = "rows"


class EnvSpec(NamedTuple):
    name: str
    obs_dim: int  # the observation's size (flat)
    discrete: bool
    action_dim: int  # number of actions (discrete) or action dimensions (continuous, in [-1, 1])
    max_episode_steps: int
    obs_shape: tuple[int, ...] = ()  # (): a vector [obs_dim]; frames: (H, W, C)
    obs_dtype: str = "float32"  # how the rollout stores observations (uint8 frames stay uint8)
    obs_scale: float = 1.0  # what the network's torso multiplies them by (1/255: uint8 pixels)
    truncates: bool = True  # False: episodes never end by truncation (gym3's Procgen has no signal)

    @property
    def shape(self) -> tuple[int, ...]:
        """One observation's shape: ``(obs_dim,)`` or the frame's (H, W, C)."""
        return tuple(self.obs_shape) or (self.obs_dim,)

    @property
    def pixels(self) -> bool:
        """Whether observations are frames [H, W, C] (a CNN torso's input)."""
        return len(self.shape) == 3


class Env:
    """Single-environment adapter interface (see module docstring)."""

    spec: EnvSpec
    #: "fresh": a new random reset for every finished episode (cheap envs);
    #: "cached": restore the slot's first reset state (Brax/MJX-style; the reset costs nothing).
    default_reset_mode: str = "fresh"

    def reset(self, key: Array) -> tuple[Any, Array]:
        raise NotImplementedError

    def step(self, key: Array, state: Any, action: Array) -> tuple[Any, Array, Array, Array]:
        raise NotImplementedError


class StateEnv(Env):
    """An ``Env`` over a JAX env whose ``reset(key)`` and ``step(state, action)`` return one state
    holding ``obs``, ``reward`` and ``done`` (Brax's and MuJoCo Playground's ``State``): it resets
    to a cached first state (its reset costs an MJX forward pass) and ends an episode where
    ``done`` is set. ``self._env`` is the wrapped env."""

    default_reset_mode = "cached"
    _env: Any

    # The wrapped reset and step go through jax.jit once per adapter, and the Brax and Playground
    # sources keep one adapter per env and settings in a process (their make_env is cached): the
    # programs that step the env (training, evaluation, rendering) then reuse a traced jaxpr
    # instead of tracing MJX's Python again (about 1.3 s a reset and 1.2 s a step on the 2-core
    # machine; `evaluate` traced reset 4 times, now 2). jit's cache is per tracing context, so a
    # trace inside a shard_map (its mesh) and one outside it (the spec's eval_shape) stay two.
    # XLA inlines the call.
    @functools.cached_property
    def _reset(self):
        return jax.jit(self._env.reset)

    @functools.cached_property
    def _step(self):
        return jax.jit(self._env.step)

    def reset(self, key: Array) -> tuple[Any, Array]:
        s = self._reset(key)
        return s, s.obs

    def step(self, key: Array, state: Any, action: Array) -> tuple[Any, Array, Array, Array]:
        s = self._step(state, action)
        return s, s.obs, s.reward, jnp.asarray(s.done) > 0.5


@struct.dataclass
class VecState:
    env_state: Any
    obs: Array  # [N, *spec.shape] of spec.obs_dtype, the observation the policy acts on next
    t: Array  # [N] steps taken in the current episode
    ep_return: Array  # [N] undiscounted return of the current episode so far
    key: Array
    init_state: Any = None  # cached reset states ("cached" mode)
    init_obs: Any = None


class StepOut(NamedTuple):
    obs: Array  # next observation (after auto-reset where done)
    reward: Array
    terminated: Array  # bool: a true terminal state (no bootstrap)
    truncated: Array  # bool: time limit reached and not terminated (bootstrap V(final_obs))
    final_obs: Array  # the observation reached by this step, before any reset
    ep_return: Array  # return of the episode that ended here (valid where done)
    ep_length: Array  # its length (valid where done)


def _where(mask: Array, a: Any, b: Any) -> Any:
    def sel(x, y):
        m = mask.reshape(mask.shape + (1,) * (x.ndim - mask.ndim))
        return jnp.where(m, x, y)

    return jax.tree.map(sel, a, b)


class VecEnv:
    """``num_envs`` copies of an adapter with time limit and auto-reset, as pure functions."""

    def __init__(self, env: Env, num_envs: int, reset_mode: str | None = None,
                 max_episode_steps: int | None = None):
        self.env = env
        self.spec = env.spec
        self.num_envs = num_envs
        self.reset_mode = reset_mode or env.default_reset_mode
        if self.reset_mode not in ("fresh", "cached"):
            raise ValueError(f"reset_mode must be 'fresh' or 'cached', got {self.reset_mode!r}")
        self.max_episode_steps = int(max_episode_steps or env.spec.max_episode_steps)

    host = False  # the envs' states are device arrays (the bridge's are not: envs/host.py)

    def for_eval(self, num_envs: int, max_episode_steps: int) -> "VecEnv":
        """Envs of the same adapter for evaluation episodes. "cached": the auto-reset after an
        episode ends is never observed there, so it is made free."""
        return VecEnv(self.env, num_envs, "cached", max_episode_steps)

    def reset(self, key: Array) -> VecState:
        key, k = jax.random.split(key)
        state, obs = jax.vmap(self.env.reset)(jax.random.split(k, self.num_envs))
        obs = obs.astype(self.spec.obs_dtype)
        cached = self.reset_mode == "cached"
        return VecState(
            env_state=state,
            obs=obs,
            t=jnp.zeros(self.num_envs, jnp.int32),
            ep_return=jnp.zeros(self.num_envs, jnp.float32),
            key=key,
            init_state=state if cached else None,
            init_obs=obs if cached else None,
        )

    def step(self, vs: VecState, action: Array) -> tuple[VecState, StepOut]:
        key, k_step, k_reset = jax.random.split(vs.key, 3)
        state, obs, reward, terminated = jax.vmap(self.env.step)(
            jax.random.split(k_step, self.num_envs), vs.env_state, action
        )
        obs = obs.astype(self.spec.obs_dtype)
        reward = reward.astype(jnp.float32)
        terminated = terminated.astype(bool)
        t = vs.t + 1
        truncated = (t >= self.max_episode_steps) & ~terminated
        done = terminated | truncated
        ep_return = vs.ep_return + reward
        if self.reset_mode == "cached":
            r_state, r_obs = vs.init_state, vs.init_obs
        else:
            r_state, r_obs = jax.vmap(self.env.reset)(jax.random.split(k_reset, self.num_envs))
            r_obs = r_obs.astype(self.spec.obs_dtype)
        new_vs = VecState(
            env_state=_where(done, r_state, state),
            obs=_where(done, r_obs, obs),
            t=jnp.where(done, 0, t),
            ep_return=jnp.where(done, 0.0, ep_return),
            key=key,
            init_state=vs.init_state,
            init_obs=vs.init_obs,
        )
        out = StepOut(new_vs.obs, reward, terminated, truncated, obs, ep_return, t)
        return new_vs, out
