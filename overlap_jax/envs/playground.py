"""MuJoCo Playground adapter (DM Control suite on MJX): CartpoleSwingup, CheetahRun, ..."""

from __future__ import annotations

import jax.numpy as jnp

from overlap_jax.envs.base import Env, EnvSpec

IMPLS = ("jax", "warp")


class PlaygroundEnv(Env):
    default_reset_mode = "cached"

    def __init__(self, env_id: str, impl: str = "jax", episode_length: int | None = None,
                 name: str | None = None):
        # mujoco_playground: ~4.5 s, and it imports mujoco, which reads MUJOCO_GL once (evaluate
        # sets it first for rendering); only a Playground env needs it
        from mujoco_playground import registry

        if impl not in IMPLS:
            raise ValueError(f"unknown playground impl {impl!r}; allowed: {', '.join(IMPLS)}")
        cfg = registry.get_default_config(env_id)
        # Playground 0.2 defaults DM Control to MuJoCo Warp; impl="jax" selects MJX.
        self._env = registry.load(env_id, config_overrides={"impl": impl})
        obs_size = self._env.observation_size
        if not isinstance(obs_size, int):
            raise ValueError(f"{env_id}: only flat (non-dict) observations are supported")
        self.spec = EnvSpec(name or env_id, int(obs_size), False, int(self._env.action_size),
                            int(episode_length or cfg.episode_length))

    def reset(self, key):
        s = self._env.reset(key)
        return s, s.obs

    def step(self, key, state, action):
        s = self._env.step(state, action)
        return s, s.obs, s.reward, jnp.asarray(s.done) > 0.5
