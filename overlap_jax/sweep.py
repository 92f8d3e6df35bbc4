"""Sweeps in one process: hyperparameter grids x seeds as rows of one program, sharded over
the local devices, split into sequential chunks when they would not fit in memory.

* **Rows.** ``sweep.lr=[1e-4,3e-4] sweep.clip_eps=[0.1,0.2] seeds=4`` gives R = 2 x 2 x 4 = 16
  rows: the cartesian grid (first key slowest) times the seeds (fastest). Row ``g * seeds + k`` is
  grid point ``g`` with seed ``seed + k`` and uses the same PRNG key as a plain run with
  ``seed=seed+k``, so every row is the run you would get by setting those values by hand.
  The traced hyperparameters (``config.Hyper``) get a leading axis R and are vmapped together
  with the keys: one compiled program trains every row.
* **Programs.** Shape-changing keys (``config.SWEEP_STATIC``: env, num_envs, network sizes, ...)
  cannot share a program: each combination is composed as if given on the command line and
  trained as its own program, in its own sub-directory ``RUN_DIR/p<i>-<key=value...>/`` (a
  complete run directory), listed in ``RUN_DIR/sweep.json``.
* **Devices.** The row axis is sharded over a 1-D ``Mesh`` of all local devices (``shard_map``
  of the vmapped program; inputs placed with ``NamedSharding``). R is padded to a multiple of
  the device count with copies of the last row; padding never reaches an output.
* **Memory.** The footprint of one row is estimated from shapes (``jax.eval_shape`` of the train
  state and of one rollout, no compilation) and printed; rows that would not fit in the device
  memory (or ``memory_limit_mb``) are trained as sequential chunks of rows, all of one shape.
* **Several hosts.** Under ``jax.distributed.initialize()`` each process takes the rows with
  ``row % process_count == process_index`` and trains them on its own local devices (rows are
  independent: no cross-host communication); give each process its own ``run_dir``.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import os
import re
import time
from typing import Any, Callable, Collection, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from overlap_jax import config as config_lib
from overlap_jax.config import HYPER_FIELDS, Config, Hyper
from overlap_jax.rollout import Transition

AXIS = "rows"


class Row(NamedTuple):
    """One trained row: its index, its seed and the values of every swept key."""

    row: int
    seed: int
    hyper: dict[str, Any]


# ---- rows ---------------------------------------------------------------------------------


def as_rows(rows: Sequence[Any], offset: int = 0) -> list[Row]:
    """``Row``s as they are; plain seeds become rows ``offset + i`` with no swept values."""
    return [r if isinstance(r, Row) else Row(offset + i, int(r), {}) for i, r in enumerate(rows)]


def rows(cfg: Config) -> list[Row]:
    """The rows of ``cfg``: grid points of the traced sweep (first key slowest) x seeds. The
    values of a static-sweep program (``cfg.program``) are part of every row's ``hyper``."""
    keys = [k for k, _ in cfg.sweep]
    grid = list(itertools.product(*(v for _, v in cfg.sweep)))  # [()] without a sweep
    fixed = dict(cfg.program)
    out = []
    for g, point in enumerate(grid):
        for k in range(cfg.seeds):
            out.append(Row(g * cfg.seeds + k, cfg.seed + k, {**fixed, **dict(zip(keys, point))}))
    return out


def row_inputs(cfg: Config, rows: Sequence[Row]) -> tuple[jax.Array, Hyper]:
    """PRNG keys [R, 2] and a ``Hyper`` of float32 arrays [R] for ``rows``. A row's value of a
    key is its swept value, else its algo's (multi-algo programs: ``cfg.algo_hyper``, as
    ``algo=<id>`` would give), else ``cfg.hyper``'s; ``algo_index`` says which of
    ``cfg.static.algo_ids`` it trains."""
    keys = jnp.stack([jax.random.PRNGKey(r.seed) for r in rows])
    ids = cfg.static.algo_ids
    per_algo = dict(cfg.algo_hyper)
    base = [per_algo.get(r.hyper.get("algo"), cfg.hyper) for r in rows]
    cols = {name: [float(r.hyper.get(name, getattr(b, name))) for r, b in zip(rows, base)]
            for name in HYPER_FIELDS}
    index = [ids.index(r.hyper["algo"]) if len(ids) > 1 else 0 for r in rows]
    return keys, Hyper(**{k: jnp.asarray(v, jnp.float32) for k, v in cols.items()},
                       algo_index=jnp.asarray(index, jnp.int32))


def hp_keys(cfg: Config) -> list[str]:
    """The swept keys, as they become ``hp_<key>`` columns (static-program keys first)."""
    return [k for k, _ in cfg.program] + [k for k, _ in cfg.sweep]


def process_share(all_rows: Sequence[Row], index: int, count: int) -> list[Row]:
    """The rows process ``index`` of ``count`` trains (round robin, so shares differ by <= 1)."""
    return [r for r in all_rows if r.row % count == index]


def local_rows(cfg: Config) -> list[Row]:
    """``rows(cfg)``, restricted to this process's share when several processes run."""
    r = rows(cfg)
    n = jax.process_count()
    return process_share(r, jax.process_index(), n) if n > 1 else r


# ---- devices ------------------------------------------------------------------------------


def row_mesh(devices: Sequence[Any] | None = None) -> Mesh:
    """A 1-D mesh (axis ``rows``) over ``devices`` (default: all local devices)."""
    return Mesh(np.asarray(list(devices or jax.local_devices())), (AXIS,))


def pad_rows(tree: Any, size: int) -> Any:
    """Pad the leading axis of every leaf to ``size`` with copies of the last row."""
    def pad(x):
        n = x.shape[0]
        if n == size:
            return x
        return jnp.concatenate([x, jnp.repeat(x[-1:], size - n, axis=0)])
    return jax.tree.map(pad, tree)


def place(tree: Any, mesh: Mesh) -> Any:
    """Put ``tree`` (leading row axis) on ``mesh``, the row axis split over its devices."""
    return jax.device_put(tree, NamedSharding(mesh, P(AXIS)))


def sharded(fn: Callable, mesh: Mesh, in_axes: tuple[int | None, ...],
            donate: tuple[int, ...] = ()) -> Callable:
    """``jit(shard_map(vmap(fn, in_axes)))``: arguments with ``in_axes`` 0 and every output have a
    leading row axis, split over the mesh (``None``: one value, replicated); each device runs the
    vmapped program on its own rows, with no communication."""
    specs = tuple(P(AXIS) if a == 0 else P() for a in in_axes)
    # check_vma=False: there are no collectives to check, and loops that start from constants
    # (the evaluation's while_loop) would otherwise need pcast on every carry
    f = jax.shard_map(jax.vmap(fn, in_axes=in_axes), mesh=mesh, in_specs=specs, out_specs=P(AXIS),
                      check_vma=False)
    shardings = tuple(NamedSharding(mesh, sp) for sp in specs)
    return jax.jit(f, in_shardings=shardings, out_shardings=NamedSharding(mesh, P(AXIS)),
                   donate_argnums=donate)


def unpad(tree: Any, n: int) -> Any:
    """The first ``n`` rows of every leaf (drops the padding)."""
    return jax.tree.map(lambda x: x[:n], tree)


# ---- memory -------------------------------------------------------------------------------


def tree_bytes(tree: Any) -> int:
    return int(sum(math.prod(x.shape) * np.dtype(x.dtype).itemsize for x in jax.tree.leaves(tree)))


def estimate_row_bytes(trainer: Any, hyper: Hyper, updates_per_call: int, n_metrics: int) -> int:
    """Device bytes one row needs while training, estimated from shapes (nothing compiles).

    The state is counted three times (the input, the output and the scan's working copy), the
    rollout's transitions four times (the trajectory, the flattened batch, the permuted
    minibatch copy and GAE's temporaries), the networks' activations over the whole batch 1.25
    times (the diagnostics' full-batch passes and the minibatch backward passes), plus the
    metrics of one call. On XLA:CPU this came out 1.1-1.8x above ``memory_analysis()`` of the
    compiled program (MountainCar, CartPole; 8k-33k batches; 64- and 256-wide networks). Env
    internals that never leave a step (MJX contact buffers) are not in it: the compiled
    program's own figure is checked after compiling (``train.run``).
    """
    s = trainer.static
    state = jax.eval_shape(trainer.init, jax.random.PRNGKey(0), hyper)
    traj = s.num_steps * tree_bytes(jax.eval_shape(lambda st: transition_shapes(trainer, st), state))
    activations = s.batch_size * (sum(s.policy_hidden) + sum(s.value_hidden)) * 4
    return int(3 * tree_bytes(state) + 4 * traj + 1.25 * activations
               + 4 * updates_per_call * n_metrics)


def transition_shapes(trainer: Any, state: Any) -> Transition:
    """One rollout step's ``Transition`` (for its shapes) from the policy alone: the env's step
    is not traced, which on MJX costs seconds; what it returns has the observation's shape and
    the dtypes that ``VecEnv.step`` gives (float32 rewards and returns, bool flags, int32 steps)."""
    vs = state.env_state
    dist_params, value = trainer.apply(state.params, vs.obs)
    dist = trainer.head.dist(dist_params)
    raw = dist.sample(seed=state.key)
    logp = dist.log_prob(raw)
    reward = jnp.zeros(vs.t.shape, jnp.float32)
    flag = jnp.zeros(vs.t.shape, bool)
    return Transition(vs.obs, raw, logp, value, reward, flag, flag, vs.obs, dist_params, reward, vs.t)


def compiled_bytes(compiled: Any) -> int | None:
    """Per-device bytes of a compiled program (arguments + outputs + temporaries - aliased),
    or None where the backend does not report them."""
    try:
        m = compiled.memory_analysis()
        return int(m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes
                   - m.alias_size_in_bytes)
    except Exception:  # not every backend / version reports it
        return None


def replan(p: Plan, n_rows: int, n_devices: int, used: int | None) -> Plan | None:
    """A new plan from the compiled program's measured ``used`` bytes per device, if the
    current one does not fit and can be split further; else None."""
    per_dev = p.rows_per_chunk // n_devices
    if used is None or used <= p.budget_bytes or per_dev <= 1:
        return None
    new = plan(n_rows, math.ceil(1.1 * used / per_dev), p.budget_bytes, n_devices, p.budget_source)
    return new._replace(basis="measured on the compiled program, +10%")


def _available_ram() -> int:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def device_budget(cfg: Config, mesh: Mesh) -> tuple[int, str]:
    """Bytes one device of ``mesh`` may use for rows, and where the number comes from.
    ``memory_limit_mb`` is taken as given (per device); otherwise 80% of what the device
    reports free (GPU: ``memory_stats()``; CPU: available RAM shared by the CPU devices),
    leaving room for XLA's workspace."""
    if cfg.memory_limit_mb is not None:
        return int(cfg.memory_limit_mb * 2**20), "memory_limit_mb"
    dev = mesh.devices.flat[0]
    stats = dev.memory_stats() if hasattr(dev, "memory_stats") else None
    if stats and "bytes_limit" in stats:
        free = stats["bytes_limit"] - stats.get("bytes_in_use", 0)
        return int(0.8 * free), f"{dev.platform} memory_stats"
    return int(0.8 * _available_ram() / mesh.devices.size), "available RAM"


class Plan(NamedTuple):
    """How R rows are trained: ``chunks`` sequential programs of ``rows_per_chunk`` rows (padded,
    a multiple of the device count), covering rows [a, b) each."""

    per_row_bytes: int
    budget_bytes: int
    budget_source: str
    rows_per_chunk: int
    spans: list[tuple[int, int]]
    basis: str = "estimated from shapes"

    @property
    def chunks(self) -> int:
        return len(self.spans)


def plan(n_rows: int, per_row_bytes: int, budget_bytes: int, n_devices: int,
         budget_source: str = "") -> Plan:
    """Split ``n_rows`` into the fewest equal chunks whose rows fit ``budget_bytes`` per device.
    All chunks have one padded shape, so they share one compiled program. When even one row
    per device does not fit, that is what runs (and the caller warns)."""
    fit = max(1, budget_bytes // max(per_row_bytes, 1))  # rows per device
    per_dev = math.ceil(n_rows / n_devices)
    chunks = math.ceil(per_dev / fit)
    size = math.ceil(per_dev / chunks) * n_devices  # rows per chunk, padded
    spans = [(a, min(a + size, n_rows)) for a in range(0, n_rows, size)]
    return Plan(per_row_bytes, budget_bytes, budget_source, size, spans)


def describe(p: Plan, n_rows: int, n_devices: int) -> str:
    mib = 2**20
    per_dev = math.ceil(n_rows / n_devices)
    text = (f"memory: ~{p.per_row_bytes / mib:.1f} MiB per row ({p.basis}), "
            f"{n_rows} rows on {n_devices} device(s) = ~{per_dev * p.per_row_bytes / mib:.1f} MiB "
            f"per device; budget {p.budget_bytes / mib:.0f} MiB per device ({p.budget_source})")
    if p.chunks > 1:
        text += f" -> {p.chunks} sequential chunks of {p.rows_per_chunk} rows"
    if p.per_row_bytes > p.budget_bytes:
        text += " (warning: one row per device already exceeds the budget; trying anyway)"
    return text


# ---- results ------------------------------------------------------------------------------


def row_records(rows: Sequence[Row]) -> list[dict[str, Any]]:
    """``summary.json``'s ``rows``: one ``{"row", "seed", "hyper"}`` per row."""
    return [{"row": r.row, "seed": r.seed, "hyper": jsonable(r.hyper)} for r in rows]


def grid_summary(rows: Sequence[Row], final: np.ndarray, eval_det: np.ndarray | None = None,
                 failed: Collection[int] = ()) -> list[dict[str, Any]]:
    """Per grid point (rows with equal ``hyper``): its rows, seeds, mean and IQM of ``final``
    (training episodes) and of ``eval_det`` (the last deterministic evaluation), if given. Rows
    whose ``row`` is in ``failed`` (stopped by the NaN/Inf guard) are left out of the means and
    listed as ``failed_rows``; a point whose rows all failed has None for them."""
    from overlap_jax.runs import iqm

    groups: dict[str, list[int]] = {}
    for i, r in enumerate(rows):
        groups.setdefault(json.dumps(jsonable(r.hyper)), []).append(i)
    out = []
    for key, idx in groups.items():
        ok = [i for i in idx if rows[i].row not in failed]
        x = np.asarray(final)[ok]
        g = {"hyper": json.loads(key), "rows": [rows[i].row for i in idx],
             "seeds": [rows[i].seed for i in idx],
             "final_return_mean": float(x.mean()) if ok else None,
             "final_return_iqm": iqm(x) if ok else None}
        if eval_det is not None:
            e = np.asarray(eval_det)[ok]
            g.update(final_eval_return_det_mean=float(e.mean()) if ok else None,
                     final_eval_return_det_iqm=iqm(e) if ok else None)
        if len(ok) < len(idx):
            g["failed_rows"] = [rows[i].row for i in idx if rows[i].row in failed]
        out.append(g)
    return out


def jsonable(h: dict[str, Any]) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in h.items()}


def hp_text(v: Any) -> str:
    """A swept value as a CSV cell: numbers as %.7g, lists as 64x64."""
    if isinstance(v, (list, tuple)):
        return "x".join(str(x) for x in v)
    if isinstance(v, float):
        return f"{v:.7g}"
    return str(v)


# ---- static sweeps: an outer loop of programs ---------------------------------------------


def programs(cfg: Config) -> list[Config]:
    """One validated ``Config`` per combination of the static sweep (just ``[cfg]`` without
    one), composed as if the values were given on the command line (so ``algo=`` / ``env=``
    bring their YAML defaults). Raises ``ConfigError`` for any invalid combination, before
    anything compiles."""
    if not cfg.static_sweep:
        return [cfg]
    keys = [k for k, _ in cfg.static_sweep]
    traced = [f"sweep.{k}=" + config_lib.hydra_value(list(v)) for k, v in cfg.sweep]
    # a swept key also given plainly (num_steps=16 sweep.num_steps=[16,8]): the sweep decides
    base = [o for o in cfg.overrides if o.partition("=")[0].lstrip("+~") not in keys]
    out = []
    for combo in itertools.product(*(v for _, v in cfg.static_sweep)):
        extra = [f"{k}={config_lib.hydra_value(v)}" for k, v in zip(keys, combo)]
        c = config_lib.load(base + extra + traced)
        out.append(dataclasses.replace(c, program=tuple(zip(keys, combo)), overrides=cfg.overrides))
    return out


def program_dirname(index: int, program: Sequence[tuple[str, Any]]) -> str:
    parts = [f"{k.split('.')[-1]}={hp_text(v)}" for k, v in program]
    return re.sub(r"[^A-Za-z0-9._=,-]", "_", f"p{index:02d}-" + ",".join(parts))


def run_programs(cfg: Config, run_dir: str | None, run_fn: Callable[..., dict], log=print
                 ) -> dict[str, Any]:
    """Train every program of ``cfg``'s static sweep in turn with ``run_fn(cfg, run_dir, log)``
    (``train.run``), each in ``run_dir/p<i>-.../``; ``run_dir/sweep.json`` lists them."""
    from overlap_jax import runs

    progs = programs(cfg)
    log(f"overlap_jax: static sweep over {', '.join(k for k, _ in cfg.static_sweep)}: "
        f"{len(progs)} compiled programs, one after another")
    t0 = time.perf_counter()
    entries, summaries = [], []
    for i, p in enumerate(progs):
        sub = None
        if run_dir:
            sub = os.path.join(run_dir, program_dirname(i, p.program))
            os.makedirs(sub, exist_ok=True)
            p = dataclasses.replace(p, run_dir=sub)
        log(f"--- program {i + 1}/{len(progs)}: "
            + " ".join(f"{k}={hp_text(v)}" for k, v in p.program))
        s = run_fn(p, sub, log)
        s.pop("_state", None)
        if s.get("skipped"):  # a stop request came before this program started
            continue
        summaries.append(s)
        entries.append({"index": i, "dir": os.path.basename(sub) if sub else None,
                        "program": jsonable(dict(p.program)),
                        "final_return_mean": s.get("final_return_mean"),
                        "compile_time_s": s.get("compile_time_s"),
                        "train_time_s": s.get("train_time_s"),
                        "interrupted": bool(s.get("interrupted"))})
    out = {"static_sweep": {k: [list(x) if isinstance(x, tuple) else x for x in v]
                            for k, v in cfg.static_sweep},
           "sweep": {k: list(v) for k, v in cfg.sweep},
           "programs": entries, "wall_time_s": time.perf_counter() - t0,
           "interrupted": len(entries) < len(progs) or any(e["interrupted"] for e in entries),
           "command": runs.command_line(), "device": str(jax.devices()[0]),
           "devices": jax.local_device_count()}
    if run_dir:
        runs.write_json(os.path.join(run_dir, "sweep.json"), out)
    out["summaries"] = summaries
    return out


__all__ = ["Row", "rows", "row_inputs", "hp_keys", "process_share", "local_rows", "row_mesh",
           "pad_rows", "place", "sharded", "unpad", "estimate_row_bytes", "device_budget", "plan",
           "Plan", "programs", "run_programs", "grid_summary", "row_records"]
