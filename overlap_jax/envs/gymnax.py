"""gymnax adapter: CartPole-v1, MountainCarContinuous-v0, FrozenLake-v1 (``FrozenLake-misc``), the
MinAtar tasks and any other gymnax id.

Observations of three axes are frames [H, W, C], kept as such for a CNN torso: MinAtar's are
binary (its ``Box(0, 1)`` channels hold 0 or 1 only), so the rollout stores them as uint8 (4x
smaller, exact) and the torso reads them unscaled; other frames (``Pong-misc``) stay float32.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from overlap_jax.envs.base import Env, EnvSpec
from overlap_jax.envs.source import Source, register

# gymnax folds the time limit into ``done``; we give it an unreachable limit and apply the real
# one in VecEnv, so ``terminated`` below is a true termination only.
_NO_LIMIT = 2**30


class GymnaxEnv(Env):
    default_reset_mode = "fresh"

    def __init__(self, env_id: str, name: str | None = None):
        import gymnax  # ~1.8 s: only when a gymnax env is made (Brax/Playground runs never import it)
        from gymnax.environments import spaces

        self._env, params = gymnax.make(env_id)
        self._params = params.replace(max_steps_in_episode=_NO_LIMIT)
        obs_space = self._env.observation_space(params)
        act_space = self._env.action_space(params)
        # Discrete observations (FrozenLake's tile index) are one-hot encoded.
        self._obs_onehot = obs_space.n if isinstance(obs_space, spaces.Discrete) else None
        obs_dim = self._obs_onehot or int(jnp.prod(jnp.array(obs_space.shape)))
        frames = self._obs_onehot is None and len(obs_space.shape) == 3
        self._shape = tuple(int(x) for x in obs_space.shape) if frames else (obs_dim,)
        dtype = "uint8" if frames and env_id.endswith("-MinAtar") else "float32"
        discrete = isinstance(act_space, spaces.Discrete)
        if discrete:
            action_dim = int(act_space.n)
        else:
            action_dim = int(act_space.shape[0]) if act_space.shape else 1
            self._low = jnp.asarray(act_space.low, jnp.float32)
            self._high = jnp.asarray(act_space.high, jnp.float32)
        self._scalar_action = not discrete and not act_space.shape
        self.spec = EnvSpec(name or env_id, obs_dim, discrete, action_dim,
                            int(params.max_steps_in_episode),
                            self._shape if frames else (), dtype)

    def _obs(self, obs):
        if self._obs_onehot:
            return jax.nn.one_hot(obs, self._obs_onehot)
        return jnp.reshape(obs, self._shape).astype(self.spec.obs_dtype)

    def reset(self, key):
        obs, state = self._env.reset_env(key, self._params)
        return state, self._obs(obs)

    def step(self, key, state, action):
        if not self.spec.discrete:
            # policies act in [-1, 1]; rescale to the env's bounds
            action = self._low + (action + 1.0) * 0.5 * (self._high - self._low)
            if self._scalar_action:
                action = action[0]
        obs, state, reward, done, _ = self._env.step_env(key, state, action, self._params)
        return state, self._obs(obs), jnp.reshape(reward, ()), jnp.reshape(done, ())


class Gymnax(Source):
    name = "gymnax"
    what = "classic control, MinAtar, bsuite (JAX)"
    port = "gymnax"

    def ids(self) -> list[str]:
        import gymnax  # ~1.8 s: only when a gymnax env is named

        return list(gymnax.registered_envs)

    def spaces(self, env_id: str) -> tuple[bool, tuple[int, ...]]:
        import gymnax
        from gymnax.environments import spaces

        env, params = gymnax.make(env_id)
        obs = env.observation_space(params)
        frames = not isinstance(obs, spaces.Discrete) and len(obs.shape) == 3
        return isinstance(env.action_space(params), spaces.Discrete), tuple(obs.shape) if frames else ()

    def make_env(self, env_id: str, *, name: str, backend: str | None, episode_length: int | None) -> Env:
        return GymnaxEnv(env_id, name=name)  # backend: none for gymnax (ignored)


register(Gymnax())
