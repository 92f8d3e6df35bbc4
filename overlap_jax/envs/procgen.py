"""Procgen source, bridged (``envs/host.py``): ``env=procgen:<game>`` for its 16 games.

Each row's envs are one ``ProcgenGym3Env`` (Procgen's own batched C++ env, stepping its envs on
its own threads), not one Python object per env; a host call acts on every row's env first and
then observes them all, so the rows' envs step concurrently. Row r's env is made with
``rand_seed`` drawn from row r's key alone (``host.env_seeds``), so a row sees the same levels
whether it trains alone or among others. Observations are 64x64x3 uint8 frames, stored as uint8
and scaled by 1/255 inside the network (``EnvSpec.obs_scale``).

gym3's contract differs from Gymnasium's in two ways that matter for GAE: an env resets in the
step its episode ends and the final observation is never returned, and there is no truncation
signal (Procgen's own time limit, 1000 steps in most games, ends an episode like a
termination). So every episode end is reported as ``terminated``, ``truncated`` is always
false (``EnvSpec.truncates`` is False: neither the bridge's callback nor the rollout carries
``final_obs``, which would be the new episode's first frame; GAE never needs V(final obs)). The return of an episode cut
by the time limit is therefore not bootstrapped: V(s) is learnt as if the episode ended there,
as Cobbe et al.'s PPO (through gym3) does too; with gamma 0.999 that biases the values of states
near a timeout towards 0. ``env.episode_length`` is refused (the games keep their own limits).

Evaluation (the trainer's in-program episodes) runs on the full level distribution
(``num_levels=0``), i.e. levels the training envs (``num_levels`` from ``start_level``) almost
surely never saw: Cobbe et al.'s test protocol. Exploration mode is one level (procgen's own
choice per game), trained and evaluated on. Not every game has every ``distribution_mode``
(``GAME_MODES``): the configuration refuses a mode its game lacks (``mode_problem``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import io

import numpy as np

from overlap_jax.envs.base import EnvSpec
from overlap_jax.envs.host import HostVecEnv
from overlap_jax.envs.source import Bounds, Source, option, register

GAMES = ("bigfish", "bossfight", "caveflyer", "chaser", "climber", "coinrun", "dodgeball", "fruitbot",
         "heist", "jumper", "leaper", "maze", "miner", "ninja", "plunder", "starpilot")
MODES = ("easy", "hard", "extreme", "memory", "exploration")
# The modes each game has, as Procgen 0.10.7 checks them (github.com/openai/procgen): every game
# has easy and hard; extreme and memory only the games procgen/src/game.cpp's
# Game::parse_options lets through (any other game fails an fassert: the process exits, from
# inside the first env step of a compiled program); exploration only the games with a level
# in procgen/env.py's EXPLORATION_LEVEL_SEEDS (else an AssertionError).
_ONLY = {"extreme": ("chaser", "dodgeball", "leaper", "starpilot"),
         "memory": ("caveflyer", "dodgeball", "heist", "jumper", "maze", "miner"),
         "exploration": ("caveflyer", "climber", "coinrun", "heist", "jumper", "leaper", "maze", "ninja")}
GAME_MODES = {g: tuple(m for m in MODES if g in _ONLY.get(m, GAMES)) for g in GAMES}
OBS_SHAPE = (64, 64, 3)
NUM_ACTIONS = 15  # every game: the full 15-button action set
TIME_LIMIT = 1000  # Procgen's own episode limit in most games (its episodes end there by themselves)
DEFAULTS = {"distribution_mode": "easy", "num_levels": 200, "start_level": 0}
"""The paper's "standard easy-mode configuration" (Cobbe et al. 2020): easy, 200 training levels."""
INSTALL = "python -m overlap_jax.install procgen"


def ids() -> list[str]:
    """The 16 games (a fixed list: naming one does not import Procgen)."""
    return list(GAMES)


def _env_class():
    """``procgen.ProcgenGym3Env``; its import (gym 0.26) prints gym's deprecation notice: dropped."""
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        from procgen import ProcgenGym3Env
    return ProcgenGym3Env


def mode_problem(game: str, mode: str | None, num_levels: int | None, start_level: int | None) -> str | None:
    """Why ``game`` cannot be played in distribution ``mode`` (null: easy) with these level
    options, in one line; None if it can (``GAME_MODES``). Exploration mode is one level procgen
    fixes per game (num_levels=1 and its own start_level): level options are refused with it."""
    mode = mode or DEFAULTS["distribution_mode"]
    if game in GAME_MODES and mode not in GAME_MODES[game]:
        return (f"env.distribution_mode={mode}: procgen's {game} has no {mode} mode; its modes: "
                f"{', '.join(GAME_MODES[game])}")
    if mode == "exploration" and (num_levels is not None or start_level is not None):
        return (f"env.distribution_mode=exploration plays the one level procgen fixes for {game} "
                "(num_levels=1 and its own start_level): leave env.num_levels and env.start_level null")
    return None


def require() -> None:
    """ValueError (one line, naming the install) unless Procgen can be imported here."""
    try:
        _env_class()
    except ImportError as e:
        raise ValueError(f"env source procgen is not installed ({e.name or e}): {INSTALL}") from None


class ProcgenBatch:
    """``rows`` ``ProcgenGym3Env`` of ``num_envs`` envs each (a ``HostBatch`` of rows x num_envs
    envs, row-major). ``reset`` makes them anew: gym3 takes its seed at construction."""

    def __init__(self, game: str, rows: int, num_envs: int, distribution_mode: str, num_levels: int,
                 start_level: int, num_threads: int = 4):
        self.n, self.rows, self.num_envs = rows * num_envs, rows, num_envs
        # exploration mode sets its own level (procgen asserts that neither option is passed)
        levels = {} if distribution_mode == "exploration" else dict(num_levels=num_levels, start_level=start_level)
        self._kwargs = dict(env_name=game, distribution_mode=distribution_mode, num_threads=num_threads, **levels)
        self.envs: list = []

    def reset(self, seeds: np.ndarray) -> np.ndarray:
        self.close()
        cls = _env_class()
        # row r's env from its first env's seed: a function of row r's key alone
        self.envs = [cls(num=self.num_envs, rand_seed=int(s) % 2**31, **self._kwargs)
                     for s in np.asarray(seeds).reshape(self.rows, self.num_envs)[:, 0]]
        return np.concatenate([e.observe()[1]["rgb"] for e in self.envs])

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, ...]:
        acts = np.asarray(actions, np.int32).reshape(self.rows, self.num_envs)
        for env, a in zip(self.envs, acts):  # libenv's act starts the step; observe waits for it
            env.act(a)
        rew, obs, first = zip(*(env.observe() for env in self.envs))
        obs = obs[0]["rgb"] if self.rows == 1 else np.concatenate([o["rgb"] for o in obs])
        done = np.concatenate(first).astype(bool)  # first: this frame starts a new episode
        return obs, np.concatenate(rew).astype(np.float32), done, np.zeros(self.n, bool), obs

    def close(self) -> None:
        for env in self.envs:
            env.close()
        self.envs = []


def make(game: str, num_envs: int, name: str | None = None, distribution_mode: str | None = None,
         num_levels: int | None = None, start_level: int | None = None) -> HostVecEnv:
    """The bridged ``VecEnv`` of ``num_envs`` envs of ``game`` per row (null options: ``DEFAULTS``);
    its evaluation envs play the full level distribution (``num_levels=0``)."""
    require()
    mode = distribution_mode or DEFAULTS["distribution_mode"]
    levels = DEFAULTS["num_levels"] if num_levels is None else num_levels
    start = DEFAULTS["start_level"] if start_level is None else start_level
    spec = EnvSpec(name or f"procgen:{game}", int(np.prod(OBS_SHAPE)), True, NUM_ACTIONS, TIME_LIMIT,
                   OBS_SHAPE, "uint8", 1.0 / 255.0, truncates=False)

    def batch(rows: int, per_row: int, limit: int):  # Procgen applies its own time limit
        return ProcgenBatch(game, rows, per_row, mode, levels, start)

    def eval_batch(rows: int, per_row: int, limit: int):
        return ProcgenBatch(game, rows, per_row, mode, 0, start)

    return HostVecEnv(spec, num_envs, batch, "procgen", eval_batch=eval_batch)


@dataclasses.dataclass(frozen=True)
class ProcgenOptions:
    """Procgen's own options (``Static.env_options`` of a procgen env's program); null: ``DEFAULTS``."""

    distribution_mode: str | None = option(None, "procgen: the level distribution; null: easy",
                                           key="env.distribution_mode", allowed=MODES)
    num_levels: int | None = option(None, "procgen: training levels (0: unlimited); null: 200",
                                    key="env.num_levels", allowed=Bounds(0), hint="0: unlimited")
    start_level: int | None = option(None, "procgen: the first training level's seed; null: 0",
                                     key="env.start_level", allowed=Bounds(0), hint="0 or more")


class Procgen(Source):
    name = "procgen"
    what = ("Procgen's 16 games, 64x64x3 frames, batched C++ envs (host, bridged; "
            "python -m overlap_jax.install procgen)")
    host = True
    options = ProcgenOptions

    def ids(self) -> list[str]:
        return ids()

    def spaces(self, env_id: str) -> tuple[bool, tuple[int, ...]]:
        return True, OBS_SHAPE

    def check(self, env_id: str) -> None:
        require()

    def check_config(self, env_id: str, options: ProcgenOptions | None, *, workers: int,
                     episode_length: int | None, backend: str | None, reset_mode: str | None) -> None:
        if workers != 0:
            raise ValueError(f"env.workers does not apply to procgen envs (each row's envs are one "
                             f"ProcgenGym3Env stepping on its own threads), got {workers}; leave it 0")
        if episode_length is not None:
            raise ValueError(f"env.episode_length does not apply to procgen envs (each game ends its "
                             f"episodes at its own time limit), got {episode_length}; leave it null")
        o = options or ProcgenOptions()  # a mode the game lacks would fail inside the first env step
        problem = mode_problem(env_id, o.distribution_mode, o.num_levels, o.start_level)
        if problem:
            raise ValueError(problem)

    def label(self, env_id: str) -> str:
        return f"Procgen {env_id}"

    def make_vec(self, env_id: str, num_envs: int, *, name: str, backend: str | None = None,
                 episode_length: int | None = None, reset_mode: str | None = None, workers: int = 0,
                 options: ProcgenOptions | None = None) -> HostVecEnv:
        return make(env_id, num_envs, name=name, **dataclasses.asdict(options or ProcgenOptions()))


register(Procgen())
