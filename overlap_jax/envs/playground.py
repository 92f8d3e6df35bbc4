"""MuJoCo Playground adapter (DM Control suite on MJX): CartpoleSwingup, CheetahRun, ..."""

from __future__ import annotations

import functools

from overlap_jax.envs.base import Env, EnvSpec, StateEnv
from overlap_jax.envs.source import Source, register

IMPLS = ("jax", "warp")


class PlaygroundEnv(StateEnv):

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


class Playground(Source):
    name = "playground"
    what = "MuJoCo Playground: the DM Control suite on MJX (JAX)"
    port = "Playground MJX"
    backends, backend_what = IMPLS, "playground impl"

    def ids(self) -> list[str]:
        from mujoco_playground import registry  # ~4.5 s, imports mujoco (importing it downloads nothing)

        return list(registry.ALL_ENVS)

    def supported(self, env_id: str) -> None:
        """ValueError (one line, with the supported ids) for a Playground task outside the DM Control
        suite: its locomotion and manipulation tasks load robot models from mujoco_menagerie, which
        ``registry.load`` would fetch with ``git clone`` on first use, and most have dict observations."""
        from mujoco_playground import dm_control_suite

        if env_id not in dm_control_suite.ALL_ENVS:
            raise ValueError(
                f"playground env {env_id!r} is not supported: Playground's locomotion and manipulation "
                f"tasks need the mujoco_menagerie robot models (Playground would download them with git "
                f"clone), and most have dict observations; supported: the DM Control suite: "
                f"{', '.join(dm_control_suite.ALL_ENVS)}")

    @functools.lru_cache(maxsize=None)  # noqa: B019 (one registered instance: see StateEnv)
    def make_env(self, env_id: str, *, name: str, backend: str | None, episode_length: int | None) -> Env:
        return PlaygroundEnv(env_id, impl=backend or "jax", episode_length=episode_length, name=name)


register(Playground())  # continuous control, vector observations: Source.spaces' defaults
