"""Gymnasium source, bridged (``envs/host.py``): Box2D, classic control and MuJoCo ``-v5`` tasks.

``env=gymnasium:<id>`` trains any registered Gymnasium id with a Box observation and a
Discrete or Box action space: a flat vector, or frames ([H, W, C], or [H, W] uint8 given a
channel axis) for a CNN torso, stored as uint8 when the env gives uint8 (scaled by 1/255 in the
network); the named envs (``lunar_lander``, ``bipedal_walker``, ``humanoid_v5``, ...) are such ids with a tuned
YAML. Envs are stepped in this process, one after
another (``GymnasiumBatch``), with same-step auto-reset as in ``VecEnv``.
"""

from __future__ import annotations

import functools
import sys

import numpy as np

from overlap_jax.envs.base import EnvSpec
from overlap_jax.envs.host import HostVecEnv, ProcessBatch, rescale
from overlap_jax.envs.source import Source, register

# what a missing optional dependency of an id family needs (one line, before anything compiles)
EXTRAS = {"box2d": "pip install 'overlap_jax[box2d]' (the Box2D wheel)",
          "mujoco": "pip install 'overlap_jax[mujoco]' (imageio, which Gymnasium's MuJoCo envs import)"}


def _gym():
    # gymnasium: ~0.3 s; imported only when a Gymnasium env is named
    import gymnasium

    return gymnasium


def ids() -> list[str]:
    """The registered Gymnasium ids (every installed family; ALE/Atari ids need their plugin)."""
    return sorted(_gym().envs.registration.registry)


class MissingDependency(ValueError):
    """A named env whose Gymnasium family needs a package that is not installed."""


def _make(env_id: str, max_episode_steps: int | None = None, **kwargs):
    gym = _gym()
    if env_id not in gym.envs.registration.registry:
        raise ValueError(f"unknown gymnasium env {env_id!r}; gymnasium offers: {', '.join(ids())}")
    if str(gym.spec(env_id).entry_point).startswith("gymnasium.envs.mujoco"):
        _quiet_mujoco_deprecations()
    try:
        return gym.make(env_id, max_episode_steps=max_episode_steps, disable_env_checker=True, **kwargs)
    except (gym.error.DependencyNotInstalled, ImportError) as e:
        # Box2D's family needs box2d and pygame; MuJoCo's needs mujoco and imageio (a plain
        # ImportError from its rendering module, not DependencyNotInstalled)
        text = str(e).lower()
        family = ("box2d" if any(w in text for w in ("box2d", "pygame")) else
                  "mujoco" if any(w in text for w in ("mujoco", "imageio")) else None)
        hint = EXTRAS.get(family, str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__)
        raise MissingDependency(f"env gymnasium:{env_id} needs {family or 'a missing package'}: {hint}") from None


def _quiet_mujoco_deprecations() -> None:
    """MuJoCo's compiler warns on stderr about deprecated attributes of Gymnasium's own model
    files (HalfCheetah-v5's ``settotalmass``), each time a model is built: nothing a user can act
    on. Drop those; every other MuJoCo warning is printed as MuJoCo prints it (its handler,
    ``mju_user_warning``, is process-wide: installed once, where Gymnasium's MuJoCo envs are made)."""
    try:
        import mujoco  # the env's module imports it next anyway
    except ImportError:
        return  # the env's own import error names the extra (_make)
    previous = mujoco.get_mju_user_warning()
    if getattr(previous, "overlap_jax", False):
        return

    def warn(msg: str) -> None:
        if "is deprecated" in msg:
            return
        if previous is not None:
            previous(msg)
        else:
            print(f"WARNING: {msg}", file=sys.stderr, flush=True)

    warn.overlap_jax = True  # type: ignore[attr-defined]
    mujoco.set_mju_user_warning(warn)


@functools.lru_cache(maxsize=None)
def probe(env_id: str) -> tuple[EnvSpec, np.ndarray | None, np.ndarray | None]:
    """(spec, action low, action high) of ``env_id``, read from one env made and closed."""
    gym = _gym()
    env = _make(env_id)
    obs_space, act_space = env.observation_space, env.action_space
    limit = env.spec.max_episode_steps if env.spec else None
    env.close()
    if not isinstance(obs_space, gym.spaces.Box):
        raise ValueError(f"gymnasium:{env_id}: only Box observations are supported, got {obs_space}")
    obs_dim = int(np.prod(obs_space.shape))
    frames = {}
    if is_image(obs_space):  # frames for a CNN torso (network.torso; null: impala)
        uint8 = obs_space.dtype == np.uint8
        frames = dict(obs_shape=tuple(obs_space.shape) + (() if len(obs_space.shape) == 3 else (1,)),
                      obs_dtype="uint8" if uint8 else "float32", obs_scale=1.0 / 255.0 if uint8 else 1.0)
    if isinstance(act_space, gym.spaces.Discrete):
        return EnvSpec(env_id, obs_dim, True, int(act_space.n), int(limit or 1000), **frames), None, None
    if isinstance(act_space, gym.spaces.Box) and len(act_space.shape) == 1:
        spec = EnvSpec(env_id, obs_dim, False, int(act_space.shape[0]), int(limit or 1000), **frames)
        return spec, act_space.low.astype(np.float32), act_space.high.astype(np.float32)
    raise ValueError(f"gymnasium:{env_id}: only Discrete or 1-d Box actions are supported, got {act_space}")


def is_image(space) -> bool:
    """Whether a Box observation space holds images: [H, W, C] (C 1, 3 or 4), or [H, W] uint8."""
    shape = tuple(space.shape)
    return (len(shape) == 3 and shape[-1] in (1, 3, 4)) or (len(shape) == 2 and space.dtype == np.uint8)


def _fresh_world(env) -> None:
    """Make ``reset(seed)`` a function of the seed alone for Box2D envs that keep their physics
    world across resets (BipedalWalker-v3 builds it once in ``__init__``: after earlier resets a
    seeded reset diverges from a fresh env's within a few steps; LunarLander builds a new one each
    reset). Measured: with a new world, runs after 0-5 earlier resets all equal a fresh env's."""
    u = env.unwrapped
    if hasattr(u, "world") and hasattr(u, "_destroy"):
        import Box2D  # present: this is a Box2D env

        u._destroy()
        u.world = Box2D.b2World()


class GymnasiumBatch:
    """``n`` Gymnasium envs stepped in turn, auto-reset in the same step (``HostBatch``)."""

    def __init__(self, env_id: str, n: int, max_episode_steps: int):
        self.n = n
        spec, self._low, self._high = probe(env_id)
        self._shape, self._dtype = spec.shape, spec.obs_dtype
        self.envs = [_make(env_id, max_episode_steps) for _ in range(n)]

    def _obs(self, o) -> np.ndarray:
        return np.asarray(o, self._dtype).reshape(self._shape)

    def reset(self, seeds: np.ndarray) -> np.ndarray:
        for env in self.envs:
            _fresh_world(env)
        return np.stack([self._obs(e.reset(seed=int(s))[0]) for e, s in zip(self.envs, seeds)])

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, ...]:
        if self._low is not None:
            actions = rescale(actions, self._low, self._high)
        obs, final = [], []
        reward = np.zeros(self.n, np.float32)
        term, trunc = np.zeros(self.n, bool), np.zeros(self.n, bool)
        for i, (env, a) in enumerate(zip(self.envs, actions)):
            o, reward[i], term[i], trunc[i], _ = env.step(a if self._low is not None else int(a))
            o = self._obs(o)
            final.append(o)
            obs.append(self._obs(env.reset()[0]) if term[i] or trunc[i] else o)
        return np.stack(obs), reward, term, trunc, np.stack(final)

    def close(self) -> None:
        for env in self.envs:
            env.close()


class _Maker:
    """Picklable ``(n) -> GymnasiumBatch`` for worker processes."""

    def __init__(self, env_id: str, limit: int):
        self.env_id, self.limit = env_id, limit

    def __call__(self, n: int) -> GymnasiumBatch:
        return GymnasiumBatch(self.env_id, n, self.limit)


def make(env_id: str, num_envs: int, episode_length: int | None = None,
         name: str | None = None, workers: int = 0) -> HostVecEnv:
    """The bridged ``VecEnv`` of ``num_envs`` ``env_id`` envs per row; ``workers`` > 0 steps
    them in that many worker processes (``ProcessBatch``), 0 in this process."""
    spec, _, _ = probe(env_id)
    spec = spec._replace(name=name or env_id)
    if episode_length:
        spec = spec._replace(max_episode_steps=int(episode_length))

    def batch(rows: int, per_row: int, limit: int):
        n = rows * per_row
        if workers > 0:
            return ProcessBatch(_Maker(env_id, limit), n, workers)
        return GymnasiumBatch(env_id, n, limit)

    return HostVecEnv(spec, num_envs, batch, "gymnasium")


class Gymnasium(Source):
    name = "gymnasium"
    what = "Gymnasium: Box2D, classic control, MuJoCo -v5 (host, bridged)"
    host = True

    def ids(self) -> list[str]:
        return ids()

    def spaces(self, env_id: str) -> tuple[bool, tuple[int, ...]]:
        spec = probe(env_id)[0]
        return spec.discrete, tuple(spec.obs_shape)

    def check(self, env_id: str) -> None:
        probe(env_id)  # one env made and closed (a missing optional package names its extra)

    def make_vec(self, env_id: str, num_envs: int, *, name: str, backend: str | None = None,
                 episode_length: int | None = None, reset_mode: str | None = None, workers: int = 0,
                 options=None) -> HostVecEnv:
        return make(env_id, num_envs, episode_length, name=name, workers=workers)


register(Gymnasium())
