"""Environment registry: named envs and every env of each installed source.

An env is either a *named* env (``ENVS``: a short name with a tuned ``conf/env/<name>.yaml``) or
``<source>:<id>`` for any id a source offers (``gymnax:Pendulum-v1``, ``brax:reacher``,
``playground:AcrobotSwingup``, ``gymnasium:LunarLander-v3``), trained with that source's default
layout (``conf/env/source/<source>.yaml``, which the named envs' YAMLs refine).

``make_vec_env`` builds the batched env the trainer steps: ``VecEnv`` over a JAX adapter, or the
host-env bridge (``envs/host.py``) for Gymnasium. Source packages are imported only when one of
their envs is named, so CartPole starts fast.
"""

from __future__ import annotations

import functools
from typing import Callable, NamedTuple

from overlap_jax.envs import envpool, gymnasium, procgen
from overlap_jax.envs.base import Env, EnvSpec, StepOut, VecEnv, VecState
from overlap_jax.envs.brax import BraxEnv
from overlap_jax.envs.host import HostVecEnv
from overlap_jax.envs.playground import PlaygroundEnv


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
        port = {"brax": "Brax MJX", "playground": "Playground MJX", "gymnax": "gymnax",
                "envpool": "envpool"}.get(self.source)
        if self.source == "procgen":
            return f"Procgen {self.env_id}"
        return f"{self.env_id} ({port})" if port else self.env_id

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


# ---- sources --------------------------------------------------------------------------


def _gymnax_ids() -> list[str]:
    import gymnax  # ~1.8 s: only when a gymnax env is named

    return list(gymnax.registered_envs)


def _brax_ids() -> list[str]:
    from brax import envs as brax_envs  # ~4.5 s, imports mujoco (see envs/brax.py)

    return sorted(brax_envs._envs)  # brax keeps its registry in this dict; no public listing


def _playground_ids() -> list[str]:
    from mujoco_playground import registry  # ~4.5 s, imports mujoco (importing it downloads nothing)

    return list(registry.ALL_ENVS)


def _playground_supported(env_id: str) -> None:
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


def _gymnasium_ids() -> list[str]:
    return gymnasium.ids()


class Source(NamedTuple):
    ids: Callable[[], list[str]]
    what: str  # for --help and errors
    host: bool  # stepped on the host through the bridge
    supported: Callable[[str], None] | None = None  # ValueError for an id it offers that cannot train


SOURCES: dict[str, Source] = {
    "gymnax": Source(_gymnax_ids, "classic control, MinAtar, bsuite (JAX)", False),
    "brax": Source(_brax_ids, "Brax MuJoCo-style tasks on MJX (JAX)", False),
    "playground": Source(_playground_ids, "MuJoCo Playground: the DM Control suite on MJX (JAX)", False,
                         _playground_supported),
    "gymnasium": Source(_gymnasium_ids, "Gymnasium: Box2D, classic control, MuJoCo -v5 (host, bridged)", True),
    "procgen": Source(procgen.ids, "Procgen's 16 games, 64x64x3 frames, batched C++ envs (host, bridged; "
                      "python -m overlap_jax.install procgen)", True),
    "envpool": Source(envpool.ids, "envpool's C++ ports of Gymnasium's MuJoCo -v5, Box2D and classic control "
                      f"(host, bridged, C++ threads; {envpool.INSTALL})", True, envpool.check_supported),
}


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
    if SOURCES[source].supported:
        SOURCES[source].supported(env_id)
    return name


@functools.lru_cache(maxsize=None)
def env_info(name: str) -> EnvInfo:
    """Source, id and action kind of a canonical env name (``resolve``'s result)."""
    if name in ENVS:
        return ENVS[name]
    source, _, env_id = resolve(name).partition(":")
    shape: tuple[int, ...] = ()
    if source == "gymnax":
        discrete, shape = _gymnax_spaces(env_id)
    elif source == "gymnasium":
        spec = gymnasium.probe(env_id)[0]
        discrete, shape = spec.discrete, spec.obs_shape
    elif source == "procgen":
        discrete, shape = True, procgen.OBS_SHAPE
    elif source == "envpool":
        discrete = envpool.probe(env_id)[0].discrete
    else:  # brax and playground tasks are continuous control, vector observations
        discrete = False
    return EnvInfo(source, env_id, discrete, env_id, tuple(shape))


def _gymnax_spaces(env_id: str) -> tuple[bool, tuple[int, ...]]:
    """(discrete actions, the frame shape or () for vector observations) of a gymnax id."""
    import gymnax  # ~1.8 s, as in _gymnax_ids
    from gymnax.environments import spaces

    env, params = gymnax.make(env_id)
    obs = env.observation_space(params)
    frames = not isinstance(obs, spaces.Discrete) and len(obs.shape) == 3
    return isinstance(env.action_space(params), spaces.Discrete), tuple(obs.shape) if frames else ()


def check_available(name: str) -> None:
    """ValueError (one line) unless ``name``'s env can be made here: for a bridged env, one env
    made and closed (a missing optional package names its extra)."""
    info = env_info(name)
    if info.source == "gymnasium":
        gymnasium.probe(info.env_id)
    if info.source == "procgen":
        procgen.require()
    if info.source == "envpool":
        envpool.probe(info.env_id)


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
    if info.source == "gymnax":
        # gymnax: ~1.8 s, needed only by the classic envs (Brax/Playground runs never import it)
        from overlap_jax.envs.gymnax import GymnaxEnv

        return GymnaxEnv(info.env_id, name=short)
    if info.source == "brax":
        return BraxEnv(info.env_id, backend=backend or "mjx",
                       episode_length=episode_length or 1000, name=short)
    if info.source == "playground":
        return PlaygroundEnv(info.env_id, impl=backend or "jax", episode_length=episode_length,
                             name=short)
    raise ValueError(f"env {short} is a {info.source} env, stepped on the host: use make_vec_env")


def make_vec_env(name: str, num_envs: int, backend: str | None = None,
                 episode_length: int | None = None, reset_mode: str | None = None,
                 workers: int = 0, procgen_options: dict | None = None) -> VecEnv | HostVecEnv:
    """The batched env (``num_envs`` per row) the trainer steps: ``VecEnv`` over the JAX adapter,
    or the host-env bridge for host sources (stepped in ``workers`` processes, 0: this one;
    ``procgen_options``: ``procgen.make``'s distribution_mode, num_levels, start_level)."""
    short = resolve(name)
    info = env_info(short)
    if info.source == "gymnasium":
        return gymnasium.make(info.env_id, num_envs, episode_length, name=short, workers=workers)
    if info.source == "envpool":
        return envpool.make(info.env_id, num_envs, episode_length, name=short, workers=workers)
    if info.source == "procgen":
        return procgen.make(info.env_id, num_envs, name=short, **(procgen_options or {}))
    return VecEnv(make_env(short, backend, episode_length), num_envs, reset_mode, episode_length)


__all__ = ["ENVS", "SOURCES", "Env", "EnvInfo", "EnvSpec", "HostVecEnv", "StepOut", "VecEnv",
           "VecState", "check_available", "env_info", "is_host", "make_env", "make_vec_env", "resolve", "source_ids"]
