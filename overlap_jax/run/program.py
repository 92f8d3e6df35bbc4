"""The program builder: the one place that jits, vmaps, shards and compiles the training programs
(the env-ceiling, render and profiling programs are others: docs/layout.md lists them).

``build(static, k, mesh)`` gives the ``Program`` of one static configuration: the row-vmapped
``init``, the chunk of ``k`` updates and the evaluation, each ``jit(shard_map(vmap(...)))`` over
the row mesh (``overlap_jax.run.devices``), compiled concurrently per row count and kept, so the
CLI (``train``), ``bench``, ``parity``, ``evaluate``, the profile scripts and the experiments
all run the very same executable for the same configuration. ``compile_lowered`` compiles any
lowered programs at once (XLA compiles release the GIL; for MJX envs each takes tens of
seconds).
"""

from __future__ import annotations

import concurrent.futures as cf
import functools
import time
from typing import Any, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh

from overlap_jax.run import devices, memory
from overlap_jax.core.options import ConfigError, Static
from overlap_jax.core.trainer import EVAL_NAMES, Trainer


def chunk_size(num_updates: int, requested: int | None, reports: int = 20) -> int:
    """Updates per compiled call: the requested number, or the largest divisor of
    ``num_updates`` giving at least ``reports`` progress reports (so every chunk has the same
    shape and compiles once)."""
    if requested is not None:
        if num_updates % requested:
            raise ConfigError(f"updates_per_chunk={requested} does not divide num_updates={num_updates}")
        return requested
    target = max(1, num_updates // reports)
    return max(d for d in range(1, target + 1) if num_updates % d == 0)


class Timed(NamedTuple):
    """A compile's result (the executable, or the exception it raised) and its wall time."""

    result: Any
    seconds: float


def compile_lowered(lowered: Sequence[Any], threads: int = 8) -> list[Timed]:
    """Compile every lowered program concurrently; each result is timed inside its thread (so
    it includes contention with the others). A failed compile is returned as its exception, so
    one broken program does not stop the others."""
    def one(low) -> Timed:
        t = time.perf_counter()
        try:
            return Timed(low.compile(), time.perf_counter() - t)
        except Exception as e:  # the caller raises it where that program is used
            return Timed(e, time.perf_counter() - t)

    if not lowered:
        return []
    with cf.ThreadPoolExecutor(max(1, min(threads, len(lowered)))) as ex:
        return list(ex.map(one, lowered))


class Compiled(NamedTuple):
    """The executables of a ``Program`` for one row count (``evaluate`` None without evaluation)."""

    init: Any
    step: Any
    evaluate: Any
    compile_time_s: float  # the longest of the concurrent compiles


class Program:
    """The jitted, row-sharded ``init``, ``update_chunk`` and evaluation of one static
    configuration, with their compiled executables per row count.

    With evaluation on, the chunk program does not hold the evaluation episodes: it returns the
    ``eval_snapshot`` of each evaluated update (``Trainer.update_chunk_snapshots``) and a separate
    program, compiled concurrently, evaluates them (``chunk``). ``make_train`` takes the same
    path inside one program (``Trainer.update_chunk``: the same snapshots, evaluated by the same
    ``evaluate_snapshot``); apart, the chunk program compiles 2.4-2.6x faster on MJX envs (CPU,
    BENCHMARKS.md)."""

    def __init__(self, static: Static, k: int, mesh: Mesh):
        self.trainer = trainer = Trainer(static)
        self.static, self.k, self.mesh = static, k, mesh
        self.init = devices.sharded(trainer.init, mesh, (0, 0))
        # the most evaluated updates in any chunk: the snapshot slots of the chunk program
        self.slots = max((len(self.due(c)) for c in range(static.num_updates // k)), default=0)
        if self.slots:
            self.step = devices.sharded(
                lambda st, h, u: trainer.update_chunk_snapshots(st, h, k, u, self.slots), mesh,
                (0, 0, None), donate=(0,))
            self.evaluate = devices.sharded(jax.vmap(trainer.evaluate_snapshot), mesh, (0,))
        else:
            self.step = devices.sharded(lambda st, h, u: trainer.update_chunk(st, h, k, u), mesh,
                                        (0, 0, None), donate=(0,))
            self.evaluate = None
        self._compiled: dict[int, Compiled] = {}

    @property
    def devices(self) -> int:
        return self.mesh.devices.size

    def due(self, c: int) -> list[int]:
        """The evaluated updates of chunk ``c`` (1-based update counts)."""
        return [d for d in range(c * self.k + 1, (c + 1) * self.k + 1) if self.trainer.eval_due(d)]

    def place(self, keys: jax.Array, hyper: Any, size: int | None = None) -> tuple[jax.Array, Any]:
        """Row inputs padded to ``size`` rows (default: a multiple of the device count) and
        placed on the mesh."""
        n = keys.shape[0]
        size = size or -(-n // self.devices) * self.devices
        return devices.place(devices.pad_rows((keys, hyper), size), self.mesh)

    def lower(self, keys: jax.Array, hyper: Any) -> tuple:
        """The lowered ``(init, step[, evaluate])`` for these (placed) row inputs."""
        abstract = jax.eval_shape(self.init, keys, hyper)
        first = jnp.zeros((), jnp.int32)
        out = [self.init.lower(keys, hyper), self.step.lower(abstract, hyper, first)]
        if self.evaluate is not None:
            out.append(self.evaluate.lower(jax.eval_shape(self.step, abstract, hyper, first)[2]))
        return tuple(out)

    def adopt(self, rows: int, timed: Sequence[Timed]) -> Compiled:
        """Keep compiled executables (``compile_lowered`` of ``lower``) for ``rows`` rows;
        raises the first compile error."""
        for t in timed:
            if isinstance(t.result, Exception):
                raise t.result
        res = [t.result for t in timed]
        self._compiled[rows] = Compiled(res[0], res[1], res[2] if len(res) > 2 else None,
                                        max(t.seconds for t in timed))
        return self._compiled[rows]

    def is_compiled(self, rows: int) -> bool:
        return rows in self._compiled

    def compiled(self, keys: jax.Array, hyper: Any, log=print) -> Compiled:
        """The executables for ``len(keys)`` (placed) rows, compiled now (all at once) if new."""
        n = keys.shape[0]
        if n not in self._compiled:
            log(f"compiling the init, the {self.k}-update chunk"
                + (" and the evaluation" if self.evaluate is not None else "")
                + f" for {n} rows (often 10-60 s) ...")
            self.adopt(n, compile_lowered(self.lower(keys, hyper)))
            used = memory.compiled_bytes(self._compiled[n].step)
            if used is not None:
                log(f"memory: the compiled program uses {used / 2**20:.1f} MiB per device")
        return self._compiled[n]

    def chunk(self, compiled: Compiled, state: Any, hyper: Any, c: int) -> tuple[Any, dict]:
        """Chunk ``c`` (updates ``c*k+1 .. (c+1)*k``): ``(state, metrics on the host)``, with
        EVAL_NAMES NaN except at the evaluated updates, as ``Trainer.update_chunk`` gives them."""
        out = compiled.step(state, hyper, jnp.asarray(c * self.k, jnp.int32))
        if compiled.evaluate is None:
            return out[0], jax.device_get(out[1])
        state, metrics, snaps = out
        metrics = jax.device_get(metrics)
        rows = np.asarray(metrics["episode_return"]).shape[0]
        due = self.due(c)
        ev = jax.device_get(compiled.evaluate(snaps)) if due else {}
        for name in EVAL_NAMES:
            m = np.full((rows, self.k), np.nan, np.float32)
            for slot, d in enumerate(due):
                m[:, d - c * self.k - 1] = ev[name][:, slot]
            metrics[name] = m
        return state, metrics


@functools.lru_cache(maxsize=16)
def _build_cached(static: Static, k: int, device_ids: tuple[int, ...]) -> Program:
    by_id = {d.id: d for d in jax.local_devices()}
    return Program(static, k, devices.row_mesh([by_id[i] for i in device_ids]))


def build(static: Static, k: int, mesh: Mesh | None = None) -> Program:
    """The ``Program`` of ``static`` with chunks of ``k`` updates on ``mesh`` (default: every
    local device); one object per (static, k, devices) in a process, so its compiled
    executables are shared by every caller (a resumed run in the same process, ``bench``)."""
    mesh = mesh or devices.row_mesh()
    return _build_cached(static, k, tuple(d.id for d in mesh.devices.flat))


@functools.lru_cache(maxsize=16)
def evaluator(static: Static, episodes: int):
    """``Trainer.evaluate`` of ``episodes`` episodes for every row of a restored state,
    ``f(params, obs_stats, keys) -> EvalResult`` of arrays [rows, episodes], sharded over every
    local device like the training programs (the caller pads the rows to a multiple of the
    device count: ``devices.pad_rows``)."""
    trainer = Trainer(static)
    return devices.sharded(lambda p, s, k: trainer.evaluate(p, s, k, episodes), devices.row_mesh(), (0, 0, 0))
