"""Command line: ``python -m overlap_jax.train [key=value ...]``.

Examples::

    python -m overlap_jax.train                                   # CartPole-v1, bppo, 4 seeds
    python -m overlap_jax.train env=humanoid algo=bppo seeds=9    # one program, 9 seeds
    python -m overlap_jax.train env=cheetah_run algo=btrpo beta=0.05

The host loop calls one compiled, seed-vmapped chunk of updates at a time, writes the metrics
of every chunk to the run directory and updates the progress bar. Configuration errors end
with one line on stderr and exit code 2, before anything is compiled.
"""

from __future__ import annotations

import functools
import sys
import time
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from overlap_jax import config as config_lib
from overlap_jax import runs, tblog
from overlap_jax.config import Config, ConfigError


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


def compile_concurrently(init, step, keys, hyper):
    """Compile the init and the chunk program at the same time (XLA compiles release the GIL;
    for MJX envs each takes tens of seconds): ``(compiled init, compiled step)``."""
    from concurrent.futures import ThreadPoolExecutor

    abstract = jax.eval_shape(init, keys, hyper)
    first = jnp.zeros((), jnp.int32)
    with ThreadPoolExecutor(2) as ex:
        f_init = ex.submit(lambda: init.lower(keys, hyper).compile())
        f_step = ex.submit(lambda: step.lower(abstract, hyper, first).compile())
        return f_init.result(), f_step.result()


class _Progress:
    """A tqdm bar on a terminal; one plain line per chunk otherwise (logs, CI, notebooks)."""

    def __init__(self, total: int, enabled: bool, log):
        self.total, self.enabled, self.log, self.done = total, enabled, log, 0
        self.bar = None
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="upd", dynamic_ncols=True, file=sys.stderr)

    def update(self, n: int, text: str) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
            self.bar.set_postfix_str(text)
        elif self.enabled:
            self.log(f"  update {self.done:>6}/{self.total} | {text}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _eval_summary(last_eval: dict[str, np.ndarray]) -> dict[str, Any]:
    """summary.json fields of the last evaluation (empty when evaluation is off)."""
    out: dict[str, Any] = {}
    for mode in ("det", "stoch") if last_eval else ():
        x = last_eval[f"eval_return_{mode}"]
        out[f"final_eval_return_{mode}"] = [float(v) for v in x]
        out[f"final_eval_return_{mode}_mean"] = float(x.mean())
        out[f"final_eval_return_{mode}_iqm"] = runs.iqm(x)
    return out


def run(cfg: Config, run_dir: str | None = None, log=print) -> dict[str, Any]:
    """Train every row of ``cfg`` (seeds, or a hyperparameter grid x seeds, see ``sweep``) in
    one compiled program, sharded over the local devices; returns the summary. A static sweep
    (``sweep.num_envs=[...]``, ...) trains one program after another (``sweep.run_programs``).

    With ``run_dir`` (already prepared, see ``runs.prepare``) the config, per-update metrics and
    summary are written there.
    """
    from overlap_jax import sweep
    from overlap_jax.trainer import EVAL_NAMES, METRIC_NAMES

    if cfg.static_sweep:
        return sweep.run_programs(cfg, run_dir, run, log)
    s = cfg.static
    rows = sweep.local_rows(cfg)
    n = len(rows)
    mesh = sweep.row_mesh()
    n_dev = mesh.devices.size
    k = chunk_size(s.num_updates, cfg.updates_per_chunk)
    prog = _program(s, k, mesh)
    n_chunks = s.num_updates // k
    grid = f"{n // cfg.seeds} grid points x {cfg.seeds} seeds = {n} rows" if cfg.sweep else f"seeds={n}"
    log(f"overlap_jax: env={s.env} algo={s.algo} {grid} updates={s.num_updates} "
        f"(batch {s.num_envs}x{s.num_steps}={s.batch_size}, {k} per chunk) "
        f"device={jax.devices()[0].platform} x{n_dev}")
    budget, source = sweep.device_budget(cfg, mesh)
    plan = sweep.plan(n, sweep.estimate_row_bytes(prog.trainer, cfg.hyper.as_arrays(), k,
                                                  len(METRIC_NAMES) + len(EVAL_NAMES)),
                      budget, n_dev, source)
    log(sweep.describe(plan, n, n_dev))
    writer = eval_writer = None
    if run_dir:
        runs.write_config(run_dir, cfg)
        log(f"run directory: {run_dir}")
        writer = runs.MetricsWriter(run_dir, METRIC_NAMES, hp_keys=sweep.hp_keys(cfg))
        eval_writer = runs.EvalWriter(run_dir, EVAL_NAMES, hp_keys=sweep.hp_keys(cfg))

    names = tblog.row_names([r.seed for r in rows],
                            [{"row": r.row, "seed": r.seed} for r in rows] if cfg.sweep else None)
    tb = tblog.open_logger(cfg.logger, run_dir, names, METRIC_NAMES, EVAL_NAMES)
    keys, hyper = sweep.row_inputs(cfg, rows)

    def inputs(a: int, b: int):  # rows [a, b), padded to one chunk and placed on the mesh
        return sweep.place(sweep.pad_rows((keys[a:b], jax.tree.map(lambda x: x[a:b], hyper)),
                                          plan.rows_per_chunk), mesh)

    t0 = time.perf_counter()
    # the estimate can miss env internals: check the compiled program's own figure
    new = sweep.replan(plan, n, n_dev, sweep.compiled_bytes(prog.compiled(*inputs(*plan.spans[0]), log)[1]))
    if new is not None:
        plan = new
        log(sweep.describe(plan, n, n_dev))
    compile_time = time.perf_counter() - t0
    bar = _Progress(s.num_updates * plan.chunks, cfg.progress, log)
    returns = np.zeros((n, s.num_updates), np.float32)
    last_eval: dict[str, np.ndarray] = {}
    train_time = 0.0
    states = []
    for a, b in plan.spans:  # sequential chunks of rows (one span unless memory is short)
        t0 = time.perf_counter()
        keys_c, hyper_c = inputs(a, b)
        init, compiled = prog.compiled(keys_c, hyper_c, log)
        state = init(keys_c, hyper_c)
        jax.block_until_ready(state)
        compile_time += time.perf_counter() - t0

        t1 = time.perf_counter()
        for c in range(n_chunks):
            state, metrics = compiled(state, hyper_c, jnp.asarray(c * k, jnp.int32))
            metrics = sweep.unpad(jax.device_get(metrics), b - a)
            returns[a:b, c * k:(c + 1) * k] = metrics["episode_return"]
            evals = runs.eval_rows(metrics, EVAL_NAMES)
            if run_dir:
                writer.append(rows[a:b], c * k, s.batch_size, metrics)
                eval_writer.append(rows[a:b], c * k, s.batch_size, metrics, evals)
            if tb:
                tb.append(c * k, s.batch_size, metrics, evals, offset=a)
            r = metrics["episode_return"][:, -1]
            sps = (c + 1) * k * s.batch_size * (b - a) / (time.perf_counter() - t1)
            text = f"return {r.mean():.1f} ± {r.std():.1f}"
            if len(evals):
                for name in EVAL_NAMES:
                    last_eval.setdefault(name, np.full(n, np.nan, np.float32))[a:b] = metrics[name][:, evals[-1]]
                e = metrics["eval_return_det"][:, evals[-1]]
                text += f" | eval {e.mean():.1f} ± {e.std():.1f}"
            bar.update(k, f"{text} | {sps:,.0f} steps/s")
        train_time += time.perf_counter() - t1
        states.append(sweep.unpad(state, b - a))
    bar.close()
    if tb:
        tb.close()

    window = max(1, min(10, s.num_updates // 10))
    final = returns[:, -window:].mean(axis=1)
    env_steps = s.num_updates * s.batch_size
    summary = {
        "env": s.env,
        "algo": s.algo,
        "seeds": list(range(cfg.seed, cfg.seed + cfg.seeds)),
        "rows": sweep.row_records(rows),
        "final_return": [float(x) for x in final],
        "final_return_mean": float(final.mean()),
        "final_return_std": float(final.std()),
        "final_return_iqm": runs.iqm(final),
        "final_window_updates": window,
        **_eval_summary(last_eval),
        "num_updates": s.num_updates,
        "env_steps_per_seed": env_steps,
        "env_steps_total": env_steps * n,
        "env_steps_per_sec": env_steps * n / train_time,
        "env_steps_per_sec_per_seed": env_steps / train_time,
        "compile_time_s": compile_time,
        "train_time_s": train_time,
        "device": str(jax.devices()[0]),
        "platform": jax.devices()[0].platform,
        "devices": n_dev,
        "memory": {"estimated_bytes_per_row": plan.per_row_bytes, "budget_bytes_per_device": plan.budget_bytes,
                   "budget_source": plan.budget_source, "row_chunks": plan.chunks,
                   "rows_per_chunk": plan.rows_per_chunk},
        "versions": runs.versions(),
        "command": runs.command_line(),
        "run_dir": run_dir,
    }
    if cfg.sweep or cfg.program:
        summary["grid"] = sweep.grid_summary(rows, final, last_eval.get("eval_return_det"))
    if run_dir:
        runs.write_summary(run_dir, summary)
    if cfg.sweep:
        for g in summary["grid"]:
            log("  " + " ".join(f"{h}={sweep.hp_text(v)}" for h, v in g["hyper"].items())
                + f": return mean {g['final_return_mean']:.1f} IQM {g['final_return_iqm']:.1f}"
                + (f" | eval mean {g['final_eval_return_det_mean']:.1f} "
                   f"IQM {g['final_eval_return_det_iqm']:.1f}" if last_eval else ""))
    else:
        log(f"final return (mean of last {window} updates) per seed: "
            + " ".join(f"{x:.1f}" for x in final))
        if last_eval:
            log(f"final eval return (deterministic, {s.eval_episodes} episodes) per seed: "
                + " ".join(f"{x:.1f}" for x in summary["final_eval_return_det"]))
    log(f"final return mean {summary['final_return_mean']:.1f} IQM {summary['final_return_iqm']:.1f}"
        + (f" | eval mean {summary['final_eval_return_det_mean']:.1f} "
           f"IQM {summary['final_eval_return_det_iqm']:.1f}" if last_eval else "")
        + f" over {n} rows | {summary['env_steps_per_sec']:,.0f} env steps/s "
        f"(compile {compile_time:.1f}s, train {train_time:.1f}s)")
    if run_dir:
        log(f"run directory: {run_dir}")
    # for in-process callers; not written to disk
    summary["_state"] = states[0] if len(states) == 1 else jax.tree.map(
        lambda *xs: jax.numpy.concatenate(xs), *states)
    return summary


class _Program:
    """The jitted, row-sharded ``init`` and ``update_chunk`` of one static configuration, with
    their compiled executables per row count (reused by later runs in the same process)."""

    def __init__(self, static, k: int, mesh):
        from overlap_jax import sweep
        from overlap_jax.trainer import Trainer

        self.trainer = trainer = Trainer(static)
        self.init = sweep.sharded(trainer.init, mesh, (0, 0))
        self.step = sweep.sharded(lambda st, h, u: trainer.update_chunk(st, h, k, u), mesh,
                                  (0, 0, None), donate=(0,))
        self._compiled: dict = {}

    def compiled(self, keys, hyper, log=print):
        """``(init, step)`` compiled for ``len(keys)`` rows (compiling both at once if new)."""
        n = keys.shape[0]
        if n not in self._compiled:
            self._compiled[n] = compile_concurrently(self.init, self.step, keys, hyper)
            log_compiled_memory(self._compiled[n][1], log)
        return self._compiled[n]


@functools.lru_cache(maxsize=16)
def _program_cached(static, k: int, device_ids: tuple[int, ...]) -> _Program:
    from overlap_jax import sweep

    by_id = {d.id: d for d in jax.local_devices()}
    return _Program(static, k, sweep.row_mesh([by_id[i] for i in device_ids]))


def _program(static, k: int, mesh) -> _Program:
    return _program_cached(static, k, tuple(d.id for d in mesh.devices.flat))


def log_compiled_memory(compiled: Any, log) -> None:
    """The compiled program's own memory figure (per device), where the backend reports it."""
    from overlap_jax.sweep import compiled_bytes

    total = compiled_bytes(compiled)
    if total is not None:
        log(f"memory: the compiled program uses {total / 2**20:.1f} MiB per device")


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__)
        print("env:  " + ", ".join(config_lib.available("env")))
        print("algo: " + ", ".join(config_lib.available("algo")))
        return 0
    try:
        cfg = config_lib.load(argv)
        if cfg.static_sweep:  # compose and validate every program before anything is created
            from overlap_jax.sweep import programs

            programs(cfg)
        run_dir = runs.prepare(cfg)
    except ConfigError as e:
        print(f"overlap_jax: error: {e}", file=sys.stderr)
        return 2
    run(cfg, run_dir)
    return 0


if __name__ == "__main__":
    sys.exit(main())
