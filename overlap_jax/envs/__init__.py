"""Environment registry: short names -> (source, id). ``make_env(name)`` builds the adapter.

Imports of Brax and Playground are deferred until such an env is made, so CartPole starts fast.
"""

from __future__ import annotations

from typing import NamedTuple

from overlap_jax.envs.base import Env, EnvSpec, StepOut, VecEnv, VecState
from overlap_jax.envs.brax import BraxEnv
from overlap_jax.envs.playground import PlaygroundEnv


class EnvInfo(NamedTuple):
    source: str  # "gymnax" | "brax" | "playground"
    env_id: str  # the id in that source
    discrete: bool
    paper_name: str


ENVS: dict[str, EnvInfo] = {
    "cartpole": EnvInfo("gymnax", "CartPole-v1", True, "CartPole-v1"),
    "mountain_car_continuous": EnvInfo("gymnax", "MountainCarContinuous-v0", False,
                                       "MountainCarContinuous-v0"),
    "frozen_lake": EnvInfo("gymnax", "FrozenLake-misc", True, "FrozenLake-v1"),
    "ant": EnvInfo("brax", "ant", False, "Ant-v5"),
    "halfcheetah": EnvInfo("brax", "halfcheetah", False, "HalfCheetah-v5"),
    "hopper": EnvInfo("brax", "hopper", False, "Hopper-v5"),
    "humanoid": EnvInfo("brax", "humanoid", False, "Humanoid-v5"),
    "inverted_pendulum": EnvInfo("brax", "inverted_pendulum", False, "InvertedPendulum-v5"),
    "walker2d": EnvInfo("brax", "walker2d", False, "Walker2d-v5"),
    "cartpole_swingup": EnvInfo("playground", "CartpoleSwingup", False, "cartpole_swingup"),
    "cheetah_run": EnvInfo("playground", "CheetahRun", False, "cheetah_run"),
    "hopper_hop": EnvInfo("playground", "HopperHop", False, "hopper_hop"),
    "walker_walk": EnvInfo("playground", "WalkerWalk", False, "walker_walk"),
    "humanoid_walk": EnvInfo("playground", "HumanoidWalk", False, "humanoid_walk"),
}

# Source ids are accepted too ("CartPole-v1", "FrozenLake-v1", "CheetahRun", ...).
ALIASES: dict[str, str] = {}
for _short, _info in ENVS.items():
    ALIASES[_info.env_id] = _short
    ALIASES[_info.paper_name] = _short


def resolve(name: str) -> str:
    """The short name for ``name`` (a short name, a source id or the paper's id)."""
    if name in ENVS:
        return name
    if name in ALIASES:
        return ALIASES[name]
    raise ValueError(f"unknown env {name!r}; allowed: {', '.join(ENVS)}")


def make_env(name: str, backend: str | None = None, episode_length: int | None = None) -> Env:
    """Build the single-env adapter for ``name``.

    ``backend`` is the Brax physics backend (default ``mjx``) or the Playground ``impl``
    (default ``jax``, i.e. MJX); it is ignored for gymnax.
    """
    short = resolve(name)
    info = ENVS[short]
    if info.source == "gymnax":
        # gymnax: ~1.8 s, needed only by the classic envs (Brax/Playground runs never import it)
        from overlap_jax.envs.gymnax import GymnaxEnv

        return GymnaxEnv(info.env_id, name=short)
    if info.source == "brax":
        return BraxEnv(info.env_id, backend=backend or "mjx",
                       episode_length=episode_length or 1000, name=short)
    return PlaygroundEnv(info.env_id, impl=backend or "jax", episode_length=episode_length,
                         name=short)


__all__ = ["ENVS", "Env", "EnvSpec", "StepOut", "VecEnv", "VecState", "make_env", "resolve"]
