"""envpool source: Gymnasium's tasks (MuJoCo ``-v5``, Box2D, classic control) stepped in C++.

``env=envpool:<id>`` (``envpool:Hopper-v5``, ``envpool:Humanoid-v5``, ``envpool:LunarLander-v3``)
steps envpool's C++ ports of Gymnasium's envs in envpool's own thread pool, behind the host-env
bridge (``envs/host.py``): ``HostVecEnv`` with an ``EnvpoolBatch`` as its ``HostBatch``, so the
VecEnv contract, the rows (one host call steps every row's envs), the device shards, the one-line
failures and the resets on resume are the bridge's own. Install: ``pip install
'overlap_jax[envpool]'`` (envpool 1.2.5 and its asset wheels, about 600 MB installed).

Why one callback per step calling envpool's batched ``send``/``recv``, and not envpool's XLA
interface (``env.xla()``) inside the program:

* seeds: row r's envs are seeded from row r's key, a value the compiled program receives as an
  argument. envpool fixes each env's seed when its pool is made (``env_seed``), and its XLA
  functions carry the pool's address as a static attribute of the compiled call: a pool made
  before tracing cannot be seeded from those keys. The bridge makes the pool at the first
  reset, from the keys' values (``host.env_seeds``).
* rows: the XLA functions (``jax.ffi.ffi_call``) have no vmap rule; the bridge's ``expand_dims``
  callback steps rows x num_envs envs as one pool.
* float64: MuJoCo's observations and actions are float64 in envpool; its XLA result types are
  canonicalised to float32 where x64 is off (the C++ side still writes float64), and turning x64
  on would change the whole program. Here the host converts (float32 into the program, float64
  into the env) and x64 stays off.
* the auto-reset (next): with envpool's next-step reset inside the program, the step after each
  episode's end would be a wasted transition to mask out of the batch; in one host call it is
  replaced by an explicit reset of those envs.

Auto-reset: envpool resets an env that finished at its *next* step, ignoring that step's action
(the finishing step returns the real final observation). ``EnvpoolBatch.step`` resets the envs
that finished in the same call instead (``reset(env_ids)``: a second, partial send/recv), so the
bridge's same-step contract holds (obs: the new episode's first, final_obs: the reached one) and
no step of the batch ignores its action; envpool's own deferred reset never triggers (an
explicitly reset env is not done).

Time limit: envpool reports an episode that terminates on its time limit's last step as truncated
only (``trunc = done & at the limit``), where the bridge's contract says terminated (truncated is
``& ~terminated``). So envpool's limit is set one step past ours and ``EnvpoolBatch`` truncates
itself: its ``terminated`` is envpool's ``done``, which then is only ever a real terminal state.

Threads: ``env.workers`` (0: envpool's default, one per core up to the envs of the pool) is the
thread count of each pool here, not a number of processes.

The ports are not Gymnasium's code: from a noise-free reset (``reset_noise_scale=0``) Hopper-v5
and Walker2d-v5 step as Gymnasium's to ~1e-13; Humanoid-v5 and Ant-v5 differ from the first
step by ~1e-6-1e-5 in contact quantities (envpool 1.2.5 bundles MuJoCo 3.6.0; Gymnasium runs
the installed ``mujoco`` package). envpool's RNG is not Gymnasium's either: the same seed gives
different initial states (tests/test_envpool.py says what is compared instead).
"""

from __future__ import annotations

import functools
import os
import warnings

import numpy as np

from overlap_jax.envs.base import EnvSpec
from overlap_jax.envs.host import HostVecEnv, describe_error, rescale
from overlap_jax.envs.source import Source, register

INSTALL = "pip install 'overlap_jax[envpool]'"


def _envpool():
    # envpool: ~1.3 s to import; only when an envpool env is named. Its import sets
    # MPLBACKEND=Agg in os.environ where unset (a vendored viewer's setting), which every child
    # process then inherits: a Jupyter kernel started from this process would draw no inline
    # figures. Undone here; matplotlib in this process is unaffected either way.
    had = "MPLBACKEND" in os.environ
    try:
        import envpool
    except ImportError as e:
        raise ValueError(f"env source envpool is not installed ({e.name or e}): {INSTALL}") from None
    finally:
        if not had:
            os.environ.pop("MPLBACKEND", None)
    return envpool


def ids() -> list[str]:
    """Every task id envpool registers (Atari, Procgen, ... too: ``probe`` says which train here)."""
    return sorted(_envpool().list_all_envs())


@functools.lru_cache(maxsize=None)
def probe(env_id: str) -> tuple[EnvSpec, np.ndarray | None, np.ndarray | None]:
    """(spec, action low, action high) of ``env_id`` from envpool's spec (no env is made);
    ValueError (one line) for spaces the trainer cannot use (frames, multi-dim actions)."""
    import gymnasium as gym

    envpool = _envpool()
    try:
        spec = envpool.make_spec(env_id)
    except Exception as e:  # noqa: BLE001 - envpool's own error (e.g. a missing asset), in one line
        raise ValueError(f"envpool:{env_id}: envpool cannot make its spec: {describe_error(e)}") from None
    with warnings.catch_warnings():  # Gymnasium's Box warns that envpool's float64 bounds are cast
        warnings.simplefilter("ignore")
        obs, act = spec.gymnasium_observation_space, spec.gymnasium_action_space
    limit = int(spec.config.max_episode_steps)
    if not isinstance(obs, gym.spaces.Box) or len(obs.shape) != 1:
        raise ValueError(f"envpool:{env_id}: only vector (1-d Box) observations are supported, got {obs} "
                         "(Procgen's games: env=procgen:<game>)")
    if isinstance(act, gym.spaces.Discrete):
        return EnvSpec(env_id, int(obs.shape[0]), True, int(act.n), limit), None, None
    if isinstance(act, gym.spaces.Box) and len(act.shape) == 1:
        low, high = act.low.astype(np.float32), act.high.astype(np.float32)
        return EnvSpec(env_id, int(obs.shape[0]), False, int(act.shape[0]), limit), low, high
    raise ValueError(f"envpool:{env_id}: only Discrete or 1-d Box actions are supported, got {act}")


def check_supported(env_id: str) -> None:
    """ValueError (one line) unless ``env_id``'s spaces can train here (``probe``)."""
    probe(env_id)


def _int_seeds(seeds: np.ndarray) -> list[int]:
    """The bridge's uint32 seeds as envpool's ``env_seed`` (C++ ints: kept below 2**31)."""
    return [int(s) & 0x7FFF_FFFF for s in np.asarray(seeds).reshape(-1)]


class EnvpoolBatch:
    """``n`` envs of one envpool pool with same-step auto-reset and our own time limit
    (``HostBatch``; see the module docstring). The pool is made at ``reset``, from its seeds."""

    def __init__(self, env_id: str, n: int, max_episode_steps: int, threads: int = 0,
                 options: dict | None = None):
        self.n, self.env_id, self.limit = n, env_id, int(max_episode_steps)
        self.threads, self.options = int(threads), dict(options or {})
        spec, self._low, self._high = probe(env_id)
        self._dtype = spec.obs_dtype
        self._pool = None
        self._t = np.zeros(n, np.int64)  # steps of each env's current episode

    def _make(self, seeds: np.ndarray):
        # envpool's limit one past ours: its done is then always a true termination
        return _envpool().make(self.env_id, env_type="gymnasium", num_envs=self.n, batch_size=self.n,
                               env_seed=_int_seeds(seeds), max_episode_steps=self.limit + 1,
                               num_threads=self.threads, thread_affinity_offset=-1, **self.options)

    def reset(self, seeds: np.ndarray) -> np.ndarray:
        self._pool = None  # a second reset re-seeds: the old pool's threads end first
        self._pool = self._make(seeds)
        self._t[:] = 0
        return np.asarray(self._pool.reset()[0], self._dtype)

    def _env_actions(self, actions: np.ndarray) -> np.ndarray:
        if self._low is None:
            return np.asarray(actions, np.int32)
        return rescale(actions, self._low, self._high).astype(np.float64)  # MuJoCo's float64

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, ...]:
        if self._pool is None:
            raise RuntimeError(f"envpool:{self.env_id}: step before reset")
        reached, reward, done, _, _ = self._pool.step(self._env_actions(actions))
        final = np.asarray(reached, self._dtype)
        term = np.asarray(done, bool)
        self._t += 1
        trunc = (self._t >= self.limit) & ~term
        ended = term | trunc
        obs = final
        if ended.any():  # same-step reset of the finished envs (envpool's would be next step)
            ids = np.flatnonzero(ended).astype(np.int32)
            obs = final.copy()
            obs[ids] = np.asarray(self._pool.reset(ids)[0], self._dtype)
            self._t[ids] = 0
        return obs, np.asarray(reward, np.float32), term, trunc, final

    def close(self) -> None:
        self._pool = None


def make(env_id: str, num_envs: int, episode_length: int | None = None, name: str | None = None,
         workers: int = 0, options: dict | None = None) -> HostVecEnv:
    """The bridged ``VecEnv`` of ``num_envs`` envpool ``env_id`` envs per row, all rows in one pool
    of ``workers`` threads (0: envpool's default); ``options`` go to ``envpool.make`` (e.g.
    ``reset_noise_scale``)."""
    spec, _, _ = probe(env_id)
    spec = spec._replace(name=name or env_id)
    if episode_length:
        spec = spec._replace(max_episode_steps=int(episode_length))

    def batch(rows: int, per_row: int, limit: int) -> EnvpoolBatch:
        return EnvpoolBatch(env_id, rows * per_row, limit, workers, options)

    return HostVecEnv(spec, num_envs, batch, "envpool")


__all__ = ["INSTALL", "EnvpoolBatch", "check_supported", "ids", "make", "probe"]


class Envpool(Source):
    name = "envpool"
    what = ("envpool's C++ ports of Gymnasium's MuJoCo -v5, Box2D and classic control "
            f"(host, bridged, C++ threads; {INSTALL})")
    host = True
    port = "envpool"

    def ids(self) -> list[str]:
        return ids()

    def supported(self, env_id: str) -> None:
        check_supported(env_id)

    def spaces(self, env_id: str) -> tuple[bool, tuple[int, ...]]:
        return probe(env_id)[0].discrete, ()  # vector observations only (probe)

    def check(self, env_id: str) -> None:
        probe(env_id)

    def make_vec(self, env_id: str, num_envs: int, *, name: str, backend: str | None = None,
                 episode_length: int | None = None, reset_mode: str | None = None, workers: int = 0,
                 options=None) -> HostVecEnv:
        return make(env_id, num_envs, episode_length, name=name, workers=workers)


register(Envpool())
