"""The host-env bridge: a ``VecEnv`` whose envs run in Python, called from the compiled rollout.

Envs with no JAX implementation (Gymnasium's Box2D and MuJoCo ``-v5`` tasks) are stepped on the
host through ``jax.pure_callback``. ``HostVecEnv`` has ``VecEnv``'s interface and contract
(``reset(key) -> VecState``, ``step(vs, action) -> (VecState, StepOut)``; terminated and
truncated kept apart, ``final_obs`` the observation reached before an auto-reset), so the
trainer, sweeps, seeds-as-rows and reports use it unchanged.

Rows: under ``jax.vmap`` over rows (seeds, grid points) the callbacks use
``vmap_method="expand_dims"``: one host call steps every row's envs as one batch of
rows x num_envs envs (a ``HostBatch``), not one call per row. Row r's envs are seeded from row r's
key alone, so a row steps the same envs whether it runs alone or among others.

State: the device holds only a handle (the pool's id) per row; the envs themselves live in this
process. They cannot be checkpointed: a resumed run resets them (``hostloop`` says so in one
line). A pool belongs to (the ``HostVecEnv``, the batch shape of rows, the device shard: each
device of a sharded program calls the callback with its own rows); a second ``reset`` there
re-seeds the same envs, so one state per pool is live (a new ``init`` starts over).

Why ``pure_callback`` and not ``io_callback``: io_callback's vmap rule loops over rows (one host
call per row); the env step is a function of (handle, actions) whose outputs always feed the
next step, so XLA neither drops nor merges the calls of one rollout.
"""

from __future__ import annotations

import contextlib
import itertools
import multiprocessing
import signal
import threading
from typing import Callable, NamedTuple, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from overlap_jax.envs.base import AXIS, EnvSpec, StepOut, VecState

Array = jax.Array


class HostBatch(Protocol):
    """``n`` host envs with same-step auto-reset (what a bridged source implements)."""

    n: int

    def reset(self, seeds: np.ndarray) -> np.ndarray:
        """Reset env i with ``seeds[i]``; returns obs [n, *spec.shape] (of spec.obs_dtype)."""

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, ...]:
        """(obs, reward, terminated, truncated, final_obs) of one step of every env; an env that
        finished is reset at once (obs is then its new first observation, final_obs the last)."""

    def close(self) -> None:
        """Release the envs."""


class _Raised(NamedTuple):
    """A worker's answer when its envs raised: the error in one phrase (its traceback would go to
    the worker's stderr, the cause lost to the caller)."""

    text: str


def _serve(conn, make: Callable[[], HostBatch]) -> None:
    """A worker process: build its slice of envs, then answer (method, argument) requests; an
    error of the envs is answered as ``_Raised`` (the worker stays up until closed)."""
    try:
        batch, failed = make(), None
    except Exception as e:  # noqa: BLE001 - reported to the caller at its first request
        batch, failed = None, _Raised(f"{describe_error(e)} while making its envs")
    while True:
        method, arg = conn.recv()
        if method == "close":
            if batch is not None:
                batch.close()
            conn.close()
            return
        try:
            conn.send(failed or getattr(batch, method)(arg))
        except Exception as e:  # noqa: BLE001 - the env's own error, for the caller's one line
            conn.send(_Raised(describe_error(e)))


class ProcessBatch:
    """``n`` envs split over ``workers`` spawned processes, each stepping its contiguous slice
    (a ``HostBatch`` from ``make(size)``, which must pickle); the same results as one
    in-process batch, with the envs' work on several cores. Spawned, not forked: this process
    runs XLA's threads."""

    def __init__(self, make: Callable[[int], HostBatch], n: int, workers: int):
        self.n = n
        if workers > n:  # one env per worker at most
            print(f"overlap_jax: env.workers={workers} is more than the {n} envs of this batch: "
                  f"{n} workers step one env each", flush=True)
        sizes = [len(s) for s in np.array_split(np.arange(n), min(workers, n))]
        ctx = multiprocessing.get_context("spawn")
        self._conns, self._procs = [], []
        for size in sizes:
            here, there = ctx.Pipe()
            p = ctx.Process(target=_serve, args=(there, _Bound(make, size)), daemon=True)
            p.start()
            self._conns.append(here)
            self._procs.append(p)
        self._bounds = np.cumsum([0] + sizes)

    def _call(self, method: str, arrays: np.ndarray):
        try:
            for c, a, b in zip(self._conns, self._bounds[:-1], self._bounds[1:]):
                c.send((method, arrays[a:b]))
            out = [c.recv() for c in self._conns]
        except (OSError, EOFError) as e:  # a worker died (its pipe broke or closed)
            raise WorkerDied(self._death()) from e
        for i, r in enumerate(out):
            if isinstance(r, _Raised):
                raise EnvFailed(f"env worker {i + 1} of {len(out)}: {r.text}")
        return out

    def _death(self) -> str:
        """Which worker died and how (recorded for ``take_failure``: the error reaches the
        training loop only as JAX's callback error)."""
        text = "an env worker's pipe broke"
        for i, p in enumerate(self._procs):
            p.join(timeout=1.0)  # reaped at once if it is dead
            if p.exitcode is not None:
                code = p.exitcode
                how = signal.Signals(-code).name if code < 0 else f"exit code {code}"
                text = f"env worker {i + 1} of {len(self._procs)} (pid {p.pid}) died ({how})"
                break
        _record(text)
        return text

    def reset(self, seeds: np.ndarray) -> np.ndarray:
        return np.concatenate(self._call("reset", seeds))

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, ...]:
        parts = self._call("step", actions)
        return tuple(np.concatenate([p[i] for p in parts]) for i in range(len(parts[0])))

    def close(self) -> None:
        for c, p in zip(self._conns, self._procs):
            try:
                c.send(("close", None))
            except OSError:  # died already
                pass
            p.join(timeout=10)


class WorkerDied(RuntimeError):
    """An env worker process ended while its envs were in use; the message says which and how."""


class EnvFailed(RuntimeError):
    """Host envs raised inside a callback (in this process or a worker); the message is the
    error in one phrase."""


_FAILURES: list[str] = []  # what ended host envs, newest last (``take_failure``)


def describe_error(e: BaseException) -> str:
    """``e`` in one phrase: its type and the first line of its message."""
    text = str(e).strip()
    return type(e).__name__ + (f" ({text.splitlines()[0]})" if text else "")


def _record(text: str) -> None:
    with _LOCK:
        _FAILURES.append(text)


def take_failure() -> str | None:
    """The newest recorded failure of host envs (e.g. "env worker 2 of 2 (pid N) died (SIGKILL)"),
    cleared; None if none. A failure inside a callback reaches the caller as JAX's error, whose
    text is a traceback: this says what happened in one phrase."""
    with _LOCK:
        text = _FAILURES[-1] if _FAILURES else None
        _FAILURES.clear()
    return text


class _Bound:
    """``make(size)`` as a picklable zero-argument callable."""

    def __init__(self, make: Callable[[int], HostBatch], size: int):
        self.make, self.size = make, size

    def __call__(self) -> HostBatch:
        return self.make(self.size)


_POOLS: dict[int, HostBatch] = {}
_IDS = itertools.count(1)
_LOCK = threading.Lock()


def env_seeds(keys: np.ndarray, num_envs: int) -> np.ndarray:
    """[rows..., num_envs] uint32 seeds: env j of a row from (that row's key, j) alone."""
    flat = keys.reshape(-1, keys.shape[-1]).astype(np.uint64)
    seeds = [np.random.SeedSequence([int(w) for w in k] + [j]).generate_state(1)[0]
             for k in flat for j in range(num_envs)]
    return np.asarray(seeds, np.uint32).reshape(keys.shape[:-1] + (num_envs,))


def close_all() -> None:
    """Close every host env of this process (their states become invalid)."""
    with _LOCK:
        for pool in _POOLS.values():
            close = getattr(pool, "close", None)
            if close:
                close()
        _POOLS.clear()


class HostVecEnv:
    """``num_envs`` host envs per row behind ``VecEnv``'s interface (see the module docstring).

    ``make_batch(rows, num_envs, limit)`` builds a ``HostBatch`` of rows x num_envs envs (row
    major) with the time limit applied; ``spec.max_episode_steps`` is that limit. ``eval_batch``
    (same signature; None: ``make_batch``) builds the evaluation envs (``for_eval``). Observations
    keep ``spec.shape`` and ``spec.obs_dtype`` (uint8 frames cross the callback as uint8).
    """

    host = True  # the envs are not in the device state (checkpoints cannot hold them)
    reset_mode = "fresh"

    def __init__(self, spec: EnvSpec, num_envs: int, make_batch: Callable[[int, int, int], HostBatch],
                 source: str, max_episode_steps: int | None = None,
                 eval_batch: Callable[[int, int, int], HostBatch] | None = None):
        self.spec = spec
        self.num_envs = num_envs
        self.source = source
        self.max_episode_steps = int(max_episode_steps or spec.max_episode_steps)
        self._make_batch = make_batch
        self._eval_batch = eval_batch
        self._pools: dict[tuple, int] = {}  # (batch shape of rows, device shard) -> pool id
        self._siblings: dict[tuple, HostVecEnv] = {}

    @property
    def env(self) -> "HostVecEnv":  # VecEnv.env's role: what evaluation builds its envs from
        return self

    def for_eval(self, num_envs: int, max_episode_steps: int) -> "HostVecEnv":
        """Separate host envs (their own pools) for evaluation episodes."""
        key = (num_envs, max_episode_steps)
        if key not in self._siblings:
            self._siblings[key] = HostVecEnv(self.spec, num_envs, self._eval_batch or self._make_batch,
                                             self.source, max_episode_steps)
        return self._siblings[key]

    # ---- host side ---------------------------------------------------------------------

    def _pool(self, rows: tuple, shard: int) -> int:
        with _LOCK:
            at = (rows, shard)
            if at not in self._pools or self._pools[at] not in _POOLS:
                pid = next(_IDS)
                _POOLS[pid] = self._make_batch(int(np.prod(rows, dtype=np.int64)), self.num_envs,
                                               self.max_episode_steps)
                self._pools[at] = pid
            return self._pools[at]

    @contextlib.contextmanager
    def _recording(self, call: str):
        """Record why the envs failed in ``call`` (``take_failure``): the error reaches the
        training loop only as JAX's callback error, whose text names no cause."""
        try:
            yield
        except WorkerDied:  # recorded with how the worker died
            raise
        except Exception as e:
            what = str(e) if isinstance(e, EnvFailed) else describe_error(e)
            _record(f"the envs failed in {call}: {what}")
            raise

    def _host_reset(self, keys: np.ndarray, shard: np.ndarray):
        keys = np.asarray(keys)
        rows = keys.shape[:-1]
        with self._recording("reset"):
            pid = self._pool(rows, int(np.asarray(shard).reshape(-1)[0]))
            obs = _POOLS[pid].reset(env_seeds(keys, self.num_envs).reshape(-1))
        return (np.full(rows, pid, np.int32),
                obs.reshape(rows + (self.num_envs,) + self.spec.shape).astype(self.spec.obs_dtype))

    def _host_step(self, handle: np.ndarray, actions: np.ndarray):
        actions = np.asarray(actions)
        per_row = 1 if self.spec.discrete else 2  # action dims of one row: [N] or [N, A]
        rows = actions.shape[:actions.ndim - per_row]
        pid = int(np.asarray(handle).reshape(-1)[0])
        pool = _POOLS.get(pid)
        if pool is None or pool.n != int(np.prod(rows, dtype=np.int64)) * self.num_envs:
            raise RuntimeError(f"host env pool {pid} is not in this process (a state from another "
                               "process or an earlier reset): reset the envs")
        flat = actions.reshape((pool.n,) + actions.shape[len(rows) + 1:])
        with self._recording("step"):
            obs, reward, term, trunc, final = pool.step(flat)
        shape, frame, dtype = rows + (self.num_envs,), self.spec.shape, self.spec.obs_dtype
        # copy=False: frames already of their dtype (Procgen's uint8) are not copied again here
        out = (obs.reshape(shape + frame).astype(dtype, copy=False), reward.reshape(shape).astype(np.float32),
               term.reshape(shape).astype(bool), trunc.reshape(shape).astype(bool))
        if not self.spec.truncates:  # final_obs is never read: not sent back across the callback
            return out
        return out + (final.reshape(shape + frame).astype(dtype, copy=False),)

    # ---- device side (VecEnv's interface) ----------------------------------------------

    def reset(self, key: Array) -> VecState:
        key, k = jax.random.split(key)
        data = jax.random.key_data(k) if jnp.issubdtype(k.dtype, jax.dtypes.prng_key) else k
        obs = jax.ShapeDtypeStruct((self.num_envs,) + self.spec.shape, self.spec.obs_dtype)
        n, shapes = self.num_envs, (jax.ShapeDtypeStruct((), jnp.int32), obs)
        handle, obs = jax.pure_callback(self._host_reset, shapes, data, _shard_index(),
                                        vmap_method="expand_dims")
        return VecState(env_state=handle, obs=obs, t=jnp.zeros(n, jnp.int32),
                        ep_return=jnp.zeros(n, jnp.float32), key=key)

    def step(self, vs: VecState, action: Array) -> tuple[VecState, StepOut]:
        n = self.num_envs
        obs = jax.ShapeDtypeStruct((n,) + self.spec.shape, self.spec.obs_dtype)
        flag = jax.ShapeDtypeStruct((n,), bool)
        shapes = (obs, jax.ShapeDtypeStruct((n,), jnp.float32), flag, flag) + (obs,) * self.spec.truncates
        if self.spec.discrete:
            action = action.astype(jnp.int32)
        obs, reward, terminated, truncated, *final = jax.pure_callback(
            self._host_step, shapes, vs.env_state, action, vmap_method="expand_dims")
        final_obs = final[0] if final else obs  # an env that never truncates: final_obs unused
        truncated = truncated & ~terminated
        done = terminated | truncated
        t, ep_return = vs.t + 1, vs.ep_return + reward
        new_vs = VecState(env_state=vs.env_state, obs=obs, t=jnp.where(done, 0, t),
                          ep_return=jnp.where(done, 0.0, ep_return), key=vs.key)
        return new_vs, StepOut(obs, reward, terminated, truncated, final_obs, ep_return, t)


def _shard_index() -> Array:
    """This device's index in a program sharded over ``base.AXIS`` (``program.build``), else 0."""
    try:
        return jax.lax.axis_index(AXIS)
    except NameError:  # not inside shard_map: one shard
        return jnp.zeros((), jnp.int32)


def rescale(action: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Policy actions in [-1, 1] -> the env's [low, high] (unbounded dims as they are)."""
    finite = np.isfinite(low) & np.isfinite(high)
    scaled = low + (np.clip(action, -1.0, 1.0) + 1.0) * 0.5 * (high - low)
    return np.where(finite, scaled, action).astype(np.float32)


__all__ = ["EnvFailed", "HostBatch", "HostVecEnv", "ProcessBatch", "WorkerDied", "close_all", "describe_error",
           "env_seeds", "rescale", "take_failure"]
