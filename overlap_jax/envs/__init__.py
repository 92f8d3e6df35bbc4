"""Environment registry: named envs and every env of each installed source.

An env is either a *named* env (``ENVS``: a short name with a tuned ``conf/env/<name>.yaml``) or
``<source>:<id>`` for any id a source offers (``gymnax:Pendulum-v1``, ``brax:reacher``,
``playground:AcrobotSwingup``, ``gymnasium:LunarLander-v3``), trained with that source's default
layout (``conf/env/source/<source>.yaml``, which the named envs' YAMLs refine).

Each source is a plug-in (``envs/source.py``): its module (``envs/gymnax.py``, ..., imported
below) registers a ``Source`` in ``SOURCES``, and the functions here look it up, naming none.
``make_vec_env`` builds the batched env the trainer steps (the source's ``make_vec``: ``VecEnv``
over a JAX adapter, or the host-env bridge, ``envs/host.py``). Source packages are imported only
when one of their envs is named, so CartPole starts fast.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

# the package's sources, registered in this order (each module imports its package lazily)
from overlap_jax.envs import gymnax, brax, playground, gymnasium, procgen, envpool  # noqa: F401
from overlap_jax.envs.base import Env, EnvSpec, StepOut, VecEnv, VecState
from overlap_jax.envs.host import HostVecEnv
from overlap_jax.envs import source as _source
from overlap_jax.envs.source import SOURCES, Source, register


class EnvInfo(NamedTuple):
    source: str  # one of SOURCES
    env_id: str  # the id in that source
    discrete: bool
    paper_name: str
    obs_shape: tuple[int, ...] = ()  # (): a vector; frames: (H, W, C)

    @property
    def label(self) -> str:
        """What ran, for figures and tables: the source's own id with the source named where it
        is a port (Brax's humanoid is not Gymnasium's Humanoid-v5, whose name ``paper_name`` is)."""
        source = SOURCES.get(self.source)
        return source.label(self.env_id) if source else self.env_id

    @property
    def pixels(self) -> bool:
        """Whether the observations are frames [H, W, C] (a CNN torso's input)."""
        return len(self.obs_shape) == 3


ENVS: dict[str, EnvInfo] = {
    "cartpole": EnvInfo("gymnax", "CartPole-v1", True, "CartPole-v1"),
    "mountain_car_continuous": EnvInfo("gymnax", "MountainCarContinuous-v0", False,
                                       "MountainCarContinuous-v0"),
    "frozen_lake": EnvInfo("gymnax", "FrozenLake-misc", True, "FrozenLake-v1"),
    # bsuite's memory task: the context bit is seen at the first step only and asked for at the
    # last; a feed-forward policy scores 0 in expectation (docs/recurrent.md)
    "memory_chain": EnvInfo("gymnax", "MemoryChain-bsuite", True, "MemoryChain-bsuite"),
    # Brax stand-ins for the paper's Gymnasium MuJoCo tasks (the *_v5 envs below are the real ones)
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
    # bridged: stepped on the host (envs/host.py)
    "lunar_lander": EnvInfo("gymnasium", "LunarLander-v3", True, "LunarLander-v3"),
    "lunar_lander_continuous": EnvInfo("gymnasium", "LunarLanderContinuous-v3", False,
                                       "LunarLanderContinuous-v3"),
    "bipedal_walker": EnvInfo("gymnasium", "BipedalWalker-v3", False, "BipedalWalker-v3"),
    # the paper's own Gymnasium -v5 MuJoCo tasks, stepped by envpool's C++ ports of them (the same
    # models and rules: tests/test_envpool.py; env=gymnasium:Hopper-v5 steps Gymnasium's Python)
    "ant_v5": EnvInfo("envpool", "Ant-v5", False, "Ant-v5"),
    "halfcheetah_v5": EnvInfo("envpool", "HalfCheetah-v5", False, "HalfCheetah-v5"),
    "hopper_v5": EnvInfo("envpool", "Hopper-v5", False, "Hopper-v5"),
    "humanoid_v5": EnvInfo("envpool", "Humanoid-v5", False, "Humanoid-v5"),
    "inverted_pendulum_v5": EnvInfo("envpool", "InvertedPendulum-v5", False, "InvertedPendulum-v5"),
    "walker2d_v5": EnvInfo("envpool", "Walker2d-v5", False, "Walker2d-v5"),
    # the paper's Procgen games (easy mode by default; bridged, one ProcgenGym3Env per row)
    **{g: EnvInfo("procgen", g, True, name, procgen.OBS_SHAPE) for g, name in (
        ("coinrun", "CoinRun"), ("heist", "Heist"), ("jumper", "Jumper"), ("ninja", "Ninja"))},
}

# Source ids are accepted too ("CartPole-v1", "CheetahRun", "LunarLander-v3", "Ant-v5", ...);
# a paper name names its env only where no env has it as its own id (Ant-v5 is ant_v5, not ant).
ALIASES: dict[str, str] = {info.env_id: short for short, info in ENVS.items() if info.env_id != short}
for _short, _info in ENVS.items():
    ALIASES.setdefault(_info.paper_name, _short)


# ---- sources ------------------------------------------------------------------------
# Each source is a plug-in (``envs/source.py``): its module registers it in ``SOURCES``; the
# functions below look it up and name none.


def sources_text() -> str:
    """One line per source: how to name its envs and what it offers."""
    return "\n".join(f"  {name}:<id>  {s.what}" for name, s in SOURCES.items())


@functools.lru_cache(maxsize=None)
def source_ids(source: str) -> tuple[str, ...]:
    """The ids ``source`` offers here (imports it); ValueError if it is not installed."""
    try:
        return tuple(SOURCES[source].ids())
    except ImportError as e:
        raise ValueError(f"env source {source} is not installed ({e.name or e}): pip install {source}") from None


def resolve(name: str) -> str:
    """The canonical env name for ``name``: a named env's short name (also for its source id or
    the paper's id), or ``<source>:<id>`` checked against what the source offers."""
    if name in ENVS:
        return name
    if name in ALIASES:
        return ALIASES[name]
    source, sep, env_id = name.partition(":")
    if not sep:
        raise ValueError(f"unknown env {name!r}; allowed: {', '.join(ENVS)}, or <source>:<id> with "
                         f"source one of {', '.join(SOURCES)} (e.g. gymnax:Pendulum-v1)")
    if source not in SOURCES:
        raise ValueError(f"unknown env source {source!r} in {name!r}; sources: {', '.join(SOURCES)}")
    ids = source_ids(source)
    if env_id not in ids:
        raise ValueError(f"unknown {source} env {env_id!r}; {source} offers: {', '.join(ids)}")
    SOURCES[source].supported(env_id)
    return name


@functools.lru_cache(maxsize=None)
def env_info(name: str) -> EnvInfo:
    """Source, id and action kind of a canonical env name (``resolve``'s result)."""
    if name in ENVS:
        return ENVS[name]
    source, _, env_id = resolve(name).partition(":")
    discrete, shape = SOURCES[source].spaces(env_id)
    return EnvInfo(source, env_id, discrete, env_id, tuple(shape))


def source_of(name: str) -> Source:
    """The registered source of env ``name``."""
    return SOURCES[env_info(resolve(name)).source]


def unregister(name: str) -> None:
    """Remove the registered source ``name`` and forget what was cached of its envs."""
    _source.unregister(name)
    source_ids.cache_clear()
    env_info.cache_clear()


def check_available(name: str) -> None:
    """ValueError (one line) unless ``name``'s env can be made here: for a bridged env, one env
    made and closed (a missing optional package names its extra)."""
    info = env_info(name)
    SOURCES[info.source].check(info.env_id)


def is_host(name: str) -> bool:
    """Whether ``name``'s envs run on the host (the bridge) rather than inside XLA."""
    return SOURCES[env_info(name).source].host


def make_env(name: str, backend: str | None = None, episode_length: int | None = None) -> Env:
    """Build the single-env JAX adapter for ``name`` (not for bridged envs: ``make_vec_env``).

    ``backend`` is the Brax physics backend (default ``mjx``) or the Playground ``impl``
    (default ``jax``, i.e. MJX); it is ignored for gymnax.
    """
    short = resolve(name)
    info = env_info(short)
    return SOURCES[info.source].make_env(info.env_id, name=short, backend=backend,
                                         episode_length=episode_length)


def make_vec_env(name: str, num_envs: int, backend: str | None = None,
                 episode_length: int | None = None, reset_mode: str | None = None,
                 workers: int = 0, options: Any = None) -> VecEnv | HostVecEnv:
    """The batched env (``num_envs`` per row) the trainer steps: ``VecEnv`` over the JAX adapter,
    or the host-env bridge for host sources (stepped in ``workers`` processes, 0: this one;
    ``options``: the source's own options, an instance of its ``Source.options``, e.g. Procgen's
    distribution_mode, num_levels, start_level; None: their defaults)."""
    short = resolve(name)
    info = env_info(short)
    return SOURCES[info.source].make_vec(info.env_id, num_envs, name=short, backend=backend,
                                         episode_length=episode_length, reset_mode=reset_mode,
                                         workers=workers, options=options)


__all__ = ["ENVS", "SOURCES", "Env", "Source", "register", "unregister", "source_of", "EnvInfo", "EnvSpec", "HostVecEnv", "StepOut", "VecEnv",
           "VecState", "check_available", "env_info", "is_host", "make_env", "make_vec_env", "resolve", "source_ids"]
