"""Brax adapter: ant, halfcheetah, hopper, humanoid, inverted_pendulum, walker2d."""

from __future__ import annotations

import functools

import jax

from overlap_jax.envs.base import Env, EnvSpec, StateEnv
from overlap_jax.envs.source import Source, register

BACKENDS = ("mjx", "generalized", "positional", "spring")


class BraxEnv(StateEnv):
    # "cached" resets (StateEnv): Brax's own training wrappers restore the first reset state;
    # doing the same keeps the (MJX) reset out of every step.

    def __init__(self, env_id: str, backend: str = "mjx", episode_length: int = 1000,
                 name: str | None = None):
        # brax.envs: ~4.5 s, and it imports mujoco, which reads MUJOCO_GL once (evaluate sets it
        # first for rendering); only a Brax env needs it
        from brax import envs as brax_envs

        if backend not in BACKENDS:
            raise ValueError(f"unknown brax backend {backend!r}; allowed: {', '.join(BACKENDS)}")
        self._env = brax_envs.get_environment(env_id, backend=backend)
        # Brax's ``observation_size`` runs a reset op by op, one small compile per op (MJX
        # humanoid: 68 s on CPU); the reset's abstract output gives the same size for free.
        obs = jax.eval_shape(self._reset, jax.random.PRNGKey(0)).obs  # the trace later resets reuse
        self.spec = EnvSpec(name or env_id, int(obs.shape[-1]), False,
                            int(self._env.action_size), int(episode_length))


class Brax(Source):
    name = "brax"
    what = "Brax MuJoCo-style tasks on MJX (JAX)"
    port = "Brax MJX"
    backends, backend_what = BACKENDS, "brax backend"

    def ids(self) -> list[str]:
        from brax import envs as brax_envs  # ~4.5 s, imports mujoco (see BraxEnv)

        return sorted(brax_envs._envs)  # brax keeps its registry in this dict; no public listing

    @functools.lru_cache(maxsize=None)  # noqa: B019 (one registered instance: see StateEnv)
    def make_env(self, env_id: str, *, name: str, backend: str | None, episode_length: int | None) -> Env:
        return BraxEnv(env_id, backend=backend or "mjx", episode_length=episode_length or 1000, name=name)


register(Brax())  # continuous control, vector observations: Source.spaces' defaults
