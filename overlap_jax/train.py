"""Command line: ``python -m overlap_jax.train [key=value ...]``.

Examples::

    python -m overlap_jax.train                                   # CartPole-v1, bppo, 4 seeds
    python -m overlap_jax.train env=humanoid algo=bppo seeds=9    # one program, 9 seeds
    python -m overlap_jax.train env=cheetah_run algo=btrpo beta=0.05
    python -m overlap_jax.train resume=runs/cartpole-bppo-...    # continue from its checkpoint

The host loop calls one compiled, row-vmapped chunk of updates at a time, writes the metrics
of every chunk to the run directory, checkpoints the train state of every row and updates the
progress bar. Configuration errors end with one line on stderr and exit code 2, before anything
is compiled; storage errors (disk full, ...) with one line and exit code 1 (where a third-party
library failed, its full traceback goes to RUN_DIR/error.log, named in that line); a run whose
every row the NaN/Inf guard stopped with one line and exit code 3. Resuming a finished run says
so and changes nothing.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import signal
import sys
import threading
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


def compile_concurrently(init, step, keys, hyper, evaluate=None):
    """Compile the init, the chunk program and (if given) the evaluation program at the same
    time (XLA compiles release the GIL; for MJX envs each takes tens of seconds): ``(compiled
    init, compiled step, compiled evaluate or None)``. ``init``, ``step`` and ``evaluate`` are
    jitted functions of ``(keys, hyper)``, ``(state, hyper, first_update)`` and of the
    snapshots that ``step`` returns third."""
    from concurrent.futures import ThreadPoolExecutor

    abstract = jax.eval_shape(init, keys, hyper)
    first = jnp.zeros((), jnp.int32)
    with ThreadPoolExecutor(3) as ex:
        f_init = ex.submit(lambda: init.lower(keys, hyper).compile())
        f_step = ex.submit(lambda: step.lower(abstract, hyper, first).compile())
        f_eval = None
        if evaluate is not None:
            snaps = jax.eval_shape(step, abstract, hyper, first)[2]
            f_eval = ex.submit(lambda: evaluate.lower(snaps).compile())
        return f_init.result(), f_step.result(), (f_eval.result() if f_eval else None)


class _Progress:
    """A tqdm bar on a terminal; one plain line per chunk otherwise (logs, CI, notebooks)."""

    def __init__(self, total: int, enabled: bool, log, start: int = 0):
        self.total, self.enabled, self.log, self.done = total, enabled, log, start
        self.bar = None
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=start, unit="upd", dynamic_ncols=True, file=sys.stderr)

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


def _eval_summary(last_eval: dict[str, np.ndarray], use: np.ndarray | None = None) -> dict[str, Any]:
    """summary.json fields of the last evaluation (empty when evaluation is off); mean and IQM
    over the rows ``use`` (default all; None when it selects none)."""
    out: dict[str, Any] = {}
    for mode in ("det", "stoch") if last_eval else ():
        x = np.asarray(last_eval[f"eval_return_{mode}"], np.float32)
        y = x if use is None else x[use]
        out[f"final_eval_return_{mode}"] = [float(v) for v in x]
        out[f"final_eval_return_{mode}_mean"] = float(y.mean()) if len(y) else None
        out[f"final_eval_return_{mode}_iqm"] = runs.iqm(y) if len(y) else None
    return out


def _means_text(d: dict[str, Any], ev: bool) -> str:
    """"return mean .. IQM .. | eval mean .. IQM .." of a summary or grid point."""
    text = f"return mean {d['final_return_mean']:.1f} IQM {d['final_return_iqm']:.1f}"
    if ev:
        text += f" | eval mean {d['final_eval_return_det_mean']:.1f} IQM {d['final_eval_return_det_iqm']:.1f}"
    return text


def _log_results(summary: dict[str, Any], cfg: Config, log) -> None:
    """The CLI's result lines; rows stopped by the NaN/Inf guard are marked wherever a number
    of theirs is shown and left out of every mean (a run whose rows all failed prints none:
    ``main`` ends it with one error line)."""
    from overlap_jax import sweep

    failed = {f["row"] for f in summary["failed"]}
    ev = "final_eval_return_det" in summary
    n = len(summary["rows"])
    if failed:
        log("failed rows (excluded from mean/IQM): "
            + ", ".join(f"row {f['row']} (seed {f['seed']})" for f in summary["failed"]))
    if cfg.sweep:
        for g in summary["grid"]:
            head = "  " + " ".join(f"{h}={sweep.hp_text(v)}" for h, v in g["hyper"].items())
            bad = len(g.get("failed_rows", []))
            if bad == len(g["rows"]):
                log(f"{head}: failed ({bad}/{bad} rows)")
            else:
                log(f"{head}: {_means_text(g, ev)}" + (f" ({bad} of {len(g['rows'])} rows failed)" if bad else ""))
    else:
        def per_row(xs) -> str:
            return " ".join(f"{x:.1f}" + ("*" if r["row"] in failed else "")
                            for x, r in zip(xs, summary["rows"])) + (" (* failed)" if failed else "")

        log(f"final return (mean of last {summary['final_window_updates']} updates) per seed: "
            + per_row(summary["final_return"]))
        if ev:
            log(f"final eval return (deterministic, {cfg.static.eval_episodes} episodes) per seed: "
                + per_row(summary["final_eval_return_det"]))
    if summary["scored_rows"]:
        rows = f"{summary['scored_rows']} of {n} rows ({n - summary['scored_rows']} left out)" \
            if summary["scored_rows"] < n else f"{n} rows"
        log(f"final {_means_text(summary, ev)} over {rows} | {summary['env_steps_per_sec']:,.0f} env steps/s "
            f"(compile {summary['compile_time_s']:.1f}s, train {summary['train_time_s']:.1f}s)")


# ---- checkpoints, stop requests, the NaN/Inf guard (host side) ----------------------------


def checkpoint_updates(num_updates: int, k: int, every: int | None) -> list[int]:
    """Update counts after which a checkpoint is written: the first chunk end at or past each
    multiple of ``every`` (None: a tenth of the run), and always the last update."""
    every = every or max(1, -(-num_updates // 10))
    out, due = [], every
    for end in range(k, num_updates + 1, k):
        if end >= due or end == num_updates:
            out.append(end)
            due = (end // every + 1) * every
    return out


class StopRequest:
    """While active, SIGINT / SIGTERM only set ``signal``; the host loop stops at the next chunk
    boundary (checkpoint, flush, exit 0). A second Ctrl-C interrupts at once. Nested uses (the
    programs of a static sweep) share the outermost one."""

    active: "StopRequest | None" = None

    def __init__(self) -> None:
        self.signal: str | None = None
        self._old: dict = {}
        self._outer: StopRequest | None = None

    def _handle(self, signum, frame) -> None:
        if self.signal is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.signal = signal.Signals(signum).name

    def __enter__(self) -> "StopRequest":
        if StopRequest.active is not None:
            self._outer = StopRequest.active
            return self._outer
        StopRequest.active = self
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        if self._outer is not None:
            return
        StopRequest.active = None
        for sig, old in self._old.items():
            signal.signal(sig, old)


def report_nonfinite(nonfinite: np.ndarray, first_update: int, rows: Sequence[Any],
                     failures: dict[str, dict], log, offset: int = 0) -> None:
    """Record (once per row) the first update whose ``nonfinite`` bitmask is set; ``nonfinite``
    has shape [len(rows), K] for updates first_update+1 .. first_update+K. ``rows`` are
    ``sweep.Row``s or plain seeds (then row ``offset + i`` is seed ``rows[i]``)."""
    from overlap_jax.sweep import as_rows, hp_text
    from overlap_jax.trainer import NONFINITE_BITS

    rows = as_rows(rows, offset)
    for i in np.flatnonzero((nonfinite != 0).any(axis=1)):
        r = rows[i]
        if str(r.row) in failures:
            continue
        j = int(np.argmax(nonfinite[i] != 0))
        mask, u = int(nonfinite[i, j]), first_update + j + 1
        what = [name for bit, name in NONFINITE_BITS.items() if mask & bit]
        failures[str(r.row)] = {"row": r.row, "seed": r.seed, "update": u, "quantity": what}
        hp = "".join(f", {h}={hp_text(v)}" for h, v in r.hyper.items())
        failures[str(r.row)].update({"hyper": dict(r.hyper)} if r.hyper else {})
        name = f"row {r.row} (seed {r.seed}{hp})" if r.hyper else f"seed {r.seed}"
        log(f"overlap_jax: {name}: non-finite {' and '.join(what)} at update {u}; this row "
            f"stays frozen at its last good state (after update {u - 1}), the other rows go on")


def _plan_record(p) -> dict[str, Any]:
    return {"per_row_bytes": p.per_row_bytes, "budget_bytes": p.budget_bytes,
            "budget_source": p.budget_source, "rows_per_chunk": p.rows_per_chunk,
            "spans": [list(x) for x in p.spans], "basis": p.basis}


def _plan_from_record(d: dict[str, Any]):
    from overlap_jax import sweep

    return sweep.Plan(int(d["per_row_bytes"]), int(d["budget_bytes"]), str(d["budget_source"]),
                      int(d["rows_per_chunk"]), [tuple(x) for x in d["spans"]],
                      str(d.get("basis", "from the checkpoint")))


def _concat_rows(parts: list) -> Any:
    parts = [jax.device_get(x) for x in parts]
    return parts[0] if len(parts) == 1 else jax.tree.map(lambda *xs: np.concatenate(xs), *parts)


# ---- the training run ---------------------------------------------------------------------


def run(cfg: Config, run_dir: str | None = None, log=print, resume: bool = False,
        stop_after: int | None = None) -> dict[str, Any]:
    """Train every row of ``cfg`` (seeds, or a hyperparameter grid x seeds, see ``sweep``) in
    one compiled program, sharded over the local devices; returns the summary. A static sweep
    (``sweep.num_envs=[...]``, ...) trains one program after another (``sweep.run_programs``).

    With ``run_dir`` (already prepared, see ``runs.prepare``) the config, per-update metrics,
    checkpoints (every row) and summary are written there. ``resume=True`` continues ``run_dir``
    from its latest checkpoint (CSV lines after it are dropped). SIGINT/SIGTERM, or
    ``stop_after`` updates (for tests), stop the run at the next chunk boundary with a
    checkpoint.
    """
    with StopRequest() as stop:  # from the start: a signal during compilation stops after one chunk
        if cfg.static_sweep:
            return _run_static_sweep(cfg, run_dir, log, resume, stop, stop_after)
        return _run(cfg, run_dir, log, resume, stop_after, stop)


def _run(cfg: Config, run_dir: str | None, log, resume: bool, stop_after: int | None,
         stop: StopRequest) -> dict[str, Any]:
    from overlap_jax import checkpoint, sweep
    from overlap_jax.trainer import EVAL_NAMES, METRIC_NAMES

    s = cfg.static
    rows = sweep.local_rows(cfg)
    n = len(rows)
    mesh = sweep.row_mesh()
    n_dev = mesh.devices.size
    k = chunk_size(s.num_updates, cfg.updates_per_chunk)
    N = s.num_updates
    prog = _program(s, k, mesh)
    n_chunks = N // k
    grid = f"{n // cfg.seeds} grid points x {cfg.seeds} seeds = {n} rows" if cfg.sweep else f"seeds={n}"
    log(f"overlap_jax: env={s.env} algo={s.algo} {grid} updates={N} "
        f"(batch {s.num_envs}x{s.num_steps}={s.batch_size}, {k} per chunk) "
        f"device={jax.devices()[0].platform} x{n_dev}")
    keys, hyper = sweep.row_inputs(cfg, rows)
    returns = np.zeros((n, N), np.float32)
    row_done = np.zeros(n, np.int64)  # updates each row has trained
    failures: dict[str, dict] = {}
    last_eval: dict[str, np.ndarray] = {}
    states: list = []  # final states of the finished spans (unpadded)
    span0, start = 0, 0  # where this session starts: span index, update within it
    restored = None

    if resume:
        if not run_dir:
            raise ConfigError("resume needs a run directory")
        abstract = jax.eval_shape(jax.vmap(prog.trainer.init), keys, hyper)
        restored, meta = checkpoint.restore(run_dir, cfg, abstract)
        host = meta["host"]
        plan = _plan_from_record(host["plan"])
        span0, start = int(host["span"]), int(host["span_update"])
        if start % k:
            raise ConfigError(f"checkpoint {meta['path']} is at update {start}, not at a chunk end "
                              f"of {k} updates (was updates_per_chunk changed?)")
        returns[:] = np.asarray(host["returns"], np.float32).reshape(n, N)
        row_done[:] = host["row_updates"]
        failures = dict(host.get("failures", {}))
        last_eval = {name: np.asarray(v, np.float32) for name, v in host.get("last_eval", {}).items()}
        dropped = sum(runs.truncate_csv(os.path.join(run_dir, f), start, *plan.spans[span0])
                      for f in runs.CSV_FILES)
        log(f"resuming {run_dir} from checkpoint {meta['update']} ({dropped} later csv lines dropped)")
        states = [sweep.unpad(jax.tree.map(lambda x: x[a:b], restored), b - a) for a, b in plan.spans[:span0]]
    else:
        budget, source = sweep.device_budget(cfg, mesh)
        plan = sweep.plan(n, sweep.estimate_row_bytes(prog.trainer, cfg.hyper.as_arrays(), k,
                                                      len(METRIC_NAMES) + len(EVAL_NAMES)),
                          budget, n_dev, source)
    log(sweep.describe(plan, n, n_dev))
    writer = eval_writer = None
    if run_dir:
        if not resume:
            runs.write_config(run_dir, cfg)
        log(f"run directory: {run_dir}")
        writer = runs.MetricsWriter(run_dir, METRIC_NAMES, hp_keys=sweep.hp_keys(cfg))
        eval_writer = runs.EvalWriter(run_dir, EVAL_NAMES, hp_keys=sweep.hp_keys(cfg))

    names = tblog.row_names([r.seed for r in rows],
                            [{"row": r.row, "seed": r.seed} for r in rows] if cfg.sweep else None)
    tb = tblog.open_logger(cfg.logger, run_dir, names, METRIC_NAMES, EVAL_NAMES)

    def inputs(a: int, b: int):  # rows [a, b), padded to one chunk and placed on the mesh
        return sweep.place(sweep.pad_rows((keys[a:b], jax.tree.map(lambda x: x[a:b], hyper)),
                                          plan.rows_per_chunk), mesh)

    t0 = time.perf_counter()
    # the estimate can miss env internals: check the compiled program's own figure (a resumed
    # run keeps the plan of its checkpoint: the rows' spans must not move)
    used = sweep.compiled_bytes(prog.compiled(*inputs(*plan.spans[0]), log)[1])
    new = None if resume else sweep.replan(plan, n, n_dev, used)
    if new is not None:
        plan = new
        log(sweep.describe(plan, n, n_dev))
    compile_time = time.perf_counter() - t0
    ckpt_at = set(checkpoint_updates(N, k, cfg.checkpoint_every)) if run_dir else set()

    def save(state, span: int, done: int) -> str:
        """Checkpoint ``state`` (rows of span ``span`` after ``done`` updates) with the finished
        spans' rows; rows of later spans hold placeholder copies (their ``row_updates`` is 0)."""
        a, b = plan.spans[span]
        full = sweep.pad_rows(_concat_rows(states + [sweep.unpad(state, b - a)]), n)
        host = {"returns": returns.tolist(), "row_updates": row_done.tolist(), "failures": failures,
                "last_eval": {name: np.asarray(v).tolist() for name, v in last_eval.items()},
                "plan": _plan_record(plan), "span": span, "span_update": done}
        return checkpoint.save(run_dir, full, cfg, span * N + done, host)

    bar = _Progress(N * plan.chunks, cfg.progress, log, span0 * N + start)
    train_time, stopped, progress, state = 0.0, None, span0 * N + start, None
    try:
        for i, (a, b) in enumerate(plan.spans):  # sequential chunks of rows (one unless memory is short)
            if i < span0:
                continue
            t0 = time.perf_counter()
            keys_c, hyper_c = inputs(a, b)
            compiled = prog.compiled(keys_c, hyper_c, log)
            init = compiled[0]
            if i == span0 and restored is not None:
                state = sweep.place(sweep.pad_rows(jax.tree.map(lambda x: x[a:b], restored),
                                                   plan.rows_per_chunk), mesh)
                first = start // k
            else:
                state, first = init(keys_c, hyper_c), 0
            jax.block_until_ready(state)
            compile_time += time.perf_counter() - t0

            t1 = time.perf_counter()
            for c in range(first, n_chunks):
                state, metrics = prog.chunk(compiled, state, hyper_c, c)
                metrics = sweep.unpad(metrics, b - a)
                returns[a:b, c * k:(c + 1) * k] = metrics["episode_return"]
                done = (c + 1) * k
                row_done[a:b] = done
                progress = i * N + done
                report_nonfinite(np.asarray(metrics["nonfinite"]), c * k, rows[a:b], failures, log)
                evals = runs.eval_rows(metrics, EVAL_NAMES)
                if run_dir:
                    writer.append(rows[a:b], c * k, s.batch_size, metrics)
                    eval_writer.append(rows[a:b], c * k, s.batch_size, metrics, evals)
                if tb:
                    tb.append(c * k, s.batch_size, metrics, evals, offset=a)
                r = metrics["episode_return"][:, -1]
                sps = (done - (start if i == span0 else 0)) * s.batch_size * (b - a) / (time.perf_counter() - t1)
                text = f"return {r.mean():.1f} ± {r.std():.1f}"
                if len(evals):
                    for name in EVAL_NAMES:
                        last_eval.setdefault(name, np.full(n, np.nan, np.float32))[a:b] = metrics[name][:, evals[-1]]
                    e = metrics["eval_return_det"][:, evals[-1]]
                    text += f" | eval {e.mean():.1f} ± {e.std():.1f}"
                bar.update(k, f"{text} | {sps:,.0f} steps/s")
                if stop.signal is None and stop_after is not None and progress >= stop_after:
                    stop.signal = "stop_after"
                last = progress == N * plan.chunks
                if run_dir and (done in ckpt_at or (stop.signal and not last)):
                    save(state, i, done)
                if stop.signal and not last:
                    stopped = stop.signal
                    break
            train_time += time.perf_counter() - t1
            states.append(sweep.unpad(state, b - a))
            if stopped:
                break
    except runs.StorageError as e:
        have = checkpoint.latest(run_dir) if run_dir else None
        hint = f"; resume with: python -m overlap_jax.train resume={run_dir}" if have is not None else ""
        raise runs.StorageError(f"{e}{hint}") from None
    finally:
        bar.close()
        if tb:
            tb.close()

    window = max(1, min(10, N // 10))
    final = np.array([returns[i, max(0, d - window):d].mean() if d else np.nan
                      for i, d in enumerate(row_done)], np.float32)
    healthy = np.array([str(r.row) not in failures for r in rows]) & (row_done > 0)
    good = final[healthy]  # failed rows never enter a mean; with none left the means are None
    scored = bool(healthy.any())
    env_steps = N * s.batch_size
    steps_now = int(row_done.sum() * s.batch_size) - (
        0 if restored is None else int(np.asarray(host["row_updates"]).sum() * s.batch_size))
    summary = {
        "env": s.env,
        "algo": s.algo,
        "seeds": list(range(cfg.seed, cfg.seed + cfg.seeds)),
        "rows": sweep.row_records(rows),
        "final_return": [float(x) for x in final],
        "final_return_mean": float(good.mean()) if scored else None,
        "final_return_std": float(good.std()) if scored else None,
        "final_return_iqm": runs.iqm(good) if scored else None,
        "scored_rows": int(healthy.sum()),  # rows in the means: trained and not failed
        "all_failed": len(failures) == n,
        "final_window_updates": window,
        **_eval_summary(last_eval, healthy),
        "num_updates": N,
        "updates_done": progress,
        "interrupted": stopped is not None,
        "failed": sorted(failures.values(), key=lambda f: f["row"]),
        "resumed_from": (span0 * N + start) if resume else None,
        "checkpoint": (checkpoint.latest(run_dir) if run_dir else None),
        "env_steps_per_seed": env_steps,
        "env_steps_total": env_steps * n,
        "env_steps_per_sec": steps_now / max(train_time, 1e-9),
        "env_steps_per_sec_per_seed": steps_now / n / max(train_time, 1e-9),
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
        summary["grid"] = sweep.grid_summary(rows, final, last_eval.get("eval_return_det"),
                                             {f["row"] for f in failures.values()})
    if run_dir:
        runs.write_summary(run_dir, summary)
    _log_results(summary, cfg, log)
    if run_dir:
        log(f"run directory: {run_dir}")
    if stopped:
        log(f"stopped by {stopped} after update {progress}/{N * plan.chunks}; checkpoint "
            f"{summary['checkpoint']} written")
        if run_dir:
            log(f"resume with: python -m overlap_jax.train resume={run_dir}")
    # for in-process callers; not written to disk
    summary["_state"] = states[0] if len(states) == 1 else jax.tree.map(
        lambda *xs: jnp.concatenate(xs), *states)
    return summary


def _run_static_sweep(cfg: Config, run_dir: str | None, log, resume: bool, stop: StopRequest,
                      stop_after: int | None = None) -> dict[str, Any]:
    """The programs of a static sweep in turn (``sweep.run_programs``), each in its own run
    directory. RUN_DIR/config.yaml records the whole sweep; with ``resume`` a finished program
    is skipped, an unfinished one resumed from its checkpoint and a missing one trained. A stop
    request (or ``stop_after`` updates of one program, for tests) ends the sweep after that
    program's checkpoint."""
    from overlap_jax import checkpoint, sweep

    if run_dir and not resume:
        runs.write_config(run_dir, dataclasses.replace(
            cfg, raw={**cfg.raw, "overrides": list(cfg.overrides)}))

    def one(p: Config, sub: str | None, log) -> dict[str, Any]:
        if stop.signal:  # stopped in an earlier program: leave the rest for the resume
            return {"interrupted": True, "skipped": True}
        if resume and sub and _finished(sub):
            log(f"{sub}: finished earlier, skipped")
            return runs.read_summary(sub)
        if resume and sub and checkpoint.latest(sub) is not None:
            return _run(p, sub, log, True, stop_after, stop)
        if sub:  # never started, or stopped before its first checkpoint: train it from the start
            for f in runs.RUN_FILES:
                path = os.path.join(sub, f)
                if os.path.isfile(path):
                    os.remove(path)
        return _run(p, sub, log, False, stop_after, stop)

    out = sweep.run_programs(cfg, run_dir, one, log)
    if stop.signal and run_dir:
        log(f"stopped by {stop.signal}; resume with: python -m overlap_jax.train resume={run_dir}")
    return out


def _finished(run_dir: str) -> bool:
    try:
        s = runs.read_summary(run_dir)
    except (OSError, ValueError):
        return False
    return not s.get("interrupted") and s.get("updates_done", s.get("num_updates")) == (
        s.get("num_updates", 0) * s.get("memory", {}).get("row_chunks", 1))


class _Program:
    """The jitted, row-sharded ``init``, ``update_chunk`` and evaluation of one static
    configuration, with their compiled executables per row count (reused by later runs in the
    same process, so a resumed run in the same process runs the very same executable).

    With evaluation on, the chunk program does not hold the evaluation episodes: it returns the
    ``eval_snapshot`` of each evaluated update (``Trainer.update_chunk_snapshots``) and a separate
    program, compiled concurrently, evaluates them (``chunk``); the numbers are those of the
    in-program evaluation of ``make_train``, and the chunk program compiles 2.4-2.6x faster on
    MJX envs (CPU, BENCHMARKS.md)."""

    def __init__(self, static, k: int, mesh):
        from overlap_jax import sweep
        from overlap_jax.trainer import Trainer

        self.trainer = trainer = Trainer(static)
        self.k = k
        self.init = sweep.sharded(trainer.init, mesh, (0, 0))
        # evaluated updates of each chunk (1-based update counts), and slots for the most of them
        self.due = [[d for d in range(c * k + 1, (c + 1) * k + 1) if trainer.eval_due(d)]
                    for c in range(static.num_updates // k)]
        self.slots = max(map(len, self.due), default=0)
        if self.slots:
            self.step = sweep.sharded(
                lambda st, h, u: trainer.update_chunk_snapshots(st, h, k, u, self.slots), mesh,
                (0, 0, None), donate=(0,))
            self.evaluate = sweep.sharded(jax.vmap(trainer.evaluate_snapshot), mesh, (0,))
        else:
            self.step = sweep.sharded(lambda st, h, u: trainer.update_chunk(st, h, k, u), mesh,
                                      (0, 0, None), donate=(0,))
            self.evaluate = None
        self._compiled: dict = {}

    def compiled(self, keys, hyper, log=print):
        """``(init, step, evaluate or None)`` compiled for ``len(keys)`` rows (all at once if new)."""
        n = keys.shape[0]
        if n not in self._compiled:
            log(f"compiling the init, the {self.k}-update chunk"
                + (" and the evaluation" if self.evaluate is not None else "")
                + f" for {n} rows (often 10-60 s) ...")
            self._compiled[n] = compile_concurrently(self.init, self.step, keys, hyper, self.evaluate)
            log_compiled_memory(self._compiled[n][1], log)
        return self._compiled[n]

    def chunk(self, compiled, state, hyper, c: int):
        """Chunk ``c`` (updates ``c*k+1 .. (c+1)*k``): ``(state, metrics on the host)``, with
        EVAL_NAMES NaN except at the evaluated updates, as ``Trainer.update_chunk`` gives them."""
        from overlap_jax.trainer import EVAL_NAMES

        _, step, evaluate = compiled
        out = step(state, hyper, jnp.asarray(c * self.k, jnp.int32))
        if evaluate is None:
            return out[0], jax.device_get(out[1])
        state, metrics, snaps = out
        metrics = jax.device_get(metrics)
        rows = np.asarray(metrics["episode_return"]).shape[0]
        ev = jax.device_get(evaluate(snaps)) if self.due[c] else {}
        for name in EVAL_NAMES:
            m = np.full((rows, self.k), np.nan, np.float32)
            for slot, d in enumerate(self.due[c]):
                m[:, d - c * self.k - 1] = ev[name][:, slot]
            metrics[name] = m
        return state, metrics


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


# ---- resume: reading a run directory back -------------------------------------------------


RESUME_KEYS = ("progress", "checkpoint_every", "keep_checkpoints")


def read_run_config(run_dir: str, overrides: Sequence[str] = (), allowed: Sequence[str] = RESUME_KEYS
                    ) -> Config:
    """The configuration of an existing run directory (its config.yaml, with its sweeps and, for
    a program of a static sweep, config.json's ``program``), with the host-side keys ``allowed``
    overridable; ``ConfigError`` (one line) for a missing or unreadable config."""
    import json

    import yaml

    path = os.path.join(run_dir, "config.yaml")
    if not os.path.isdir(run_dir):
        raise ConfigError(f"run directory {run_dir!r} does not exist")
    try:
        with open(path) as f:
            d = yaml.safe_load(f)
        if not isinstance(d, dict):
            raise ValueError("not a mapping")
    except FileNotFoundError:
        raise ConfigError(f"{path} is missing; {run_dir!r} is not an overlap_jax run directory") from None
    except (OSError, ValueError, yaml.YAMLError) as e:
        raise ConfigError(f"{path} is not a readable config: {config_lib._first_line(e)}") from None
    program = None
    try:
        with open(os.path.join(run_dir, "config.json")) as f:
            program = json.load(f).get("program")
    except (OSError, ValueError, AttributeError):
        pass
    for o in overrides:
        key, sep, value = o.partition("=")
        if key not in allowed or not sep:
            raise ConfigError(f"resume=RUN_DIR continues the run with its own config.yaml; only "
                              f"{', '.join(allowed)} may be given with it, got {o!r}")
        d[key] = yaml.safe_load(value)
    d["run_dir"] = run_dir
    try:
        return config_lib.from_saved(d, program)
    except (KeyError, TypeError) as e:
        raise ConfigError(f"{path} is not a complete overlap_jax config (missing {e})") from None


def resume_config(run_dir: str, overrides: Sequence[str] = ()) -> Config:
    """The configuration for ``resume=RUN_DIR``: the run's config.yaml with ``RESUME_KEYS``
    overridable; checks the run directory is writable and its latest checkpoint matches (every
    static field, and one row per row of the run), all before anything compiles. For a static
    sweep, every program directory that has a checkpoint is checked."""
    from overlap_jax import checkpoint, sweep

    cfg = read_run_config(run_dir, overrides)
    runs.check_writable(run_dir)
    if cfg.static_sweep:
        cfg = dataclasses.replace(cfg, overrides=cfg.overrides + tuple(overrides))
        for i, p in enumerate(sweep.programs(cfg)):
            sub = os.path.join(run_dir, sweep.program_dirname(i, p.program))
            if os.path.isdir(sub) and checkpoint.latest(sub) is not None and not _finished(sub):
                sub_cfg = read_run_config(sub, overrides)
                checkpoint.check_compatible(checkpoint.read_meta(sub), sub_cfg, len(sweep.local_rows(sub_cfg)))
        return cfg
    meta = checkpoint.read_meta(run_dir)
    checkpoint.check_compatible(meta, cfg, len(sweep.local_rows(cfg)))
    return cfg


def finished_note(run_dir: str, cfg: Config) -> str | None:
    """One line when ``run_dir`` (a run, or every program of a static sweep) finished: a resume
    has nothing to do there and must not touch it. None otherwise."""
    from overlap_jax import sweep

    if cfg.static_sweep:
        subs = [os.path.join(run_dir, sweep.program_dirname(i, p.program))
                for i, p in enumerate(sweep.programs(cfg))]
        if not all(_finished(d) for d in subs):
            return None
        what = f"all {len(subs)} programs of this static sweep"
    elif _finished(run_dir):
        s = runs.read_summary(run_dir)
        what = f"all {s.get('updates_done')} updates"
    else:
        return None
    return (f"overlap_jax: {run_dir} finished {what} earlier; nothing to resume, nothing was "
            f"changed (train longer with a new run_dir)")


def _check_scored(summary: dict[str, Any], run_dir: str | None) -> None:
    """``RunFailed`` (one line, exit code 3) when the NaN/Inf guard stopped every row: of the
    run, or of every program of a static sweep."""
    parts = summary.get("summaries", [summary])
    if not parts or not all(p.get("all_failed") for p in parts):
        return
    failed = [f for p in parts for f in p["failed"]]
    what = list(dict.fromkeys(q for f in failed for q in f["quantity"]))
    first = min(f["update"] for f in failed)
    where = f"; results in {run_dir}" if run_dir else ""
    raise runs.RunFailed(
        f"every row failed ({len(failed)} of {len(failed)}: non-finite {' / '.join(what)}, first at "
        f"update {first}; the NaN/Inf guard froze them), so nothing is scored: summary.json has "
        f"all_failed=true and no means{where}")


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__)
        print("env:  " + ", ".join(config_lib.available("env")))
        print("algo: " + ", ".join(config_lib.available("algo")))
        print("keys: " + ", ".join(config_lib.known_keys()))
        return 0

    def body(edge: runs.Boundary) -> None:
        config_lib.check_unique(argv)  # Hydra would silently take the last of a repeated key
        resume = next((a.partition("=")[2] for a in argv if a.startswith("resume=")), None)
        if resume not in (None, "", "null"):
            rest = [a for a in argv if not a.startswith("resume=")]
            note = finished_note(resume, read_run_config(resume, rest))
            if note:
                print(note)
                return
            cfg = resume_config(resume, rest)
            edge.run_dir = resume
            summary = run(cfg, resume, resume=True)
        else:
            cfg = config_lib.load(argv)
            if cfg.static_sweep:  # compose and validate every program before anything is created
                from overlap_jax.sweep import programs

                programs(cfg)
            edge.run_dir = runs.prepare(cfg)
            summary = run(cfg, edge.run_dir)
        _check_scored(summary, edge.run_dir)

    return runs.cli_exit(body)


if __name__ == "__main__":
    sys.exit(main())
