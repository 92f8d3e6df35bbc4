"""The host loop of one training program: a few named steps around the compiled chunks.

``train_program`` composes them (``train.run`` calls it, or ``sweep.run`` for each program)::

    job = Job.start(cfg, log)                    rows, program, row inputs, the header line
    record = job.restore(run_dir) / job.fresh()  the host-side ``Record`` (a checkpoint's, or new)
    out = job.outputs(run_dir, resume)           the run directory's writers and loggers
    job.compile(record, resume)                  compile, check the memory plan (replan)
    job.train(record, out, ...)                  the spans of rows, the chunks of each span
    job.summary(record, ...)                     summary.json

The compiled work is ``program.Program``'s; everything here is host-side bookkeeping:
returns for the progress bar and the summary, the NaN/Inf guard's reports, evaluation results,
checkpoints and stop requests.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import sys
import threading
import time
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from overlap_jax.run import checkpoint, devices, loggers, memory, program, rows as rows_lib, runs, tblog
from overlap_jax.core.options import ConfigError
from overlap_jax.run import config as config_lib
from overlap_jax.run.schema import Config
from overlap_jax.envs import host as envs_host
from overlap_jax.run.stats import iqm
from overlap_jax.core.trainer import EVAL_NAMES, NONFINITE_BITS


# ---- stop requests, the NaN/Inf guard, checkpoint schedule, progress ----------------------


class StopRequest:
    """While active, SIGINT / SIGTERM only set ``signal``; the host loop stops at the next chunk
    boundary (checkpoint, flush, exit 0). A second Ctrl-C interrupts at once. Nested uses (the
    programs of a static sweep) share the outermost one."""

    active: "StopRequest | None" = None

    def __init__(self) -> None:
        self.signal: str | None = None
        self.training = False  # set once the first chunk starts: from then on, stop at a chunk end
        self._old: dict = {}
        self._outer: StopRequest | None = None

    def check(self, stage: str, run_dir: str | None = None, resume: bool = False) -> None:
        """Before training starts (``training`` unset), a pending stop request ends the command
        here: ``runs.Interrupted`` (one line, exit code 128 + the signal's number). ``stage``
        says where, e.g. "while planning memory"."""
        if self.signal is not None and not self.training:
            again = f"; the run is as it was: resume with: {runs.resume_command(run_dir)}" \
                if resume and run_dir else ""
            raise runs.Interrupted(self.signal, f"{stage}, before training started: nothing was "
                                                f"trained{again}")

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
    ``rows.Row``s or plain seeds (then row ``offset + i`` is seed ``rows[i]``)."""
    rows = rows_lib.as_rows(rows, offset)
    for i in np.flatnonzero((nonfinite != 0).any(axis=1)):
        r = rows[i]
        if str(r.row) in failures:
            continue
        j = int(np.argmax(nonfinite[i] != 0))
        mask, u = int(nonfinite[i, j]), first_update + j + 1
        what = [name for bit, name in NONFINITE_BITS.items() if mask & bit]
        failures[str(r.row)] = {"row": r.row, "seed": r.seed, "update": u, "quantity": what}
        hp = "".join(f", {h}={rows_lib.hp_text(v)}" for h, v in r.hyper.items())
        failures[str(r.row)].update({"hyper": dict(r.hyper)} if r.hyper else {})
        name = f"row {r.row} (seed {r.seed}{hp})" if r.hyper else f"seed {r.seed}"
        log(f"overlap_jax: {name}: non-finite {' and '.join(what)} at update {u}; this row "
            f"stays frozen at its last good state (after update {u - 1}), the other rows go on")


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


class Progress:
    """A tqdm bar on a terminal; one plain line per chunk otherwise (logs, CI, notebooks)."""

    def __init__(self, total: int, enabled: bool, log, start: int = 0):
        self.total, self.enabled, self.log, self.done = total, enabled, log, start
        self.bar = None
        if enabled and sys.stderr.isatty():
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


# ---- the host-side record of a run ---------------------------------------------------------


@dataclasses.dataclass
class Record:
    """The host-side record of one program's run: what a checkpoint's host metadata holds besides
    the train state (every row's returns and updates, the NaN/Inf guard's failures, the last
    evaluation, the memory plan), where this session starts (a resume: span, update within it,
    the checkpoint's state) and, as it trains, the updates done and the finished spans' states."""

    # what a checkpoint records (``host_record``)
    returns: np.ndarray  # [rows, num_updates]: each update's mean training episode return
    row_updates: np.ndarray  # [rows]: updates each row has trained
    plan: memory.Plan
    failures: dict[str, dict] = dataclasses.field(default_factory=dict)
    last_eval: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    csv_gaps: dict[str, int] = dataclasses.field(default_factory=dict)  # CSV -> checkpoint it lacks lines up to
    # where this session starts
    start_span: int = 0  # the span of rows (a memory-plan chunk) trained first
    start_update: int = 0  # updates that span has done already
    restored_state: Any = None  # the checkpoint's state (every row), or None
    row_updates_before: int = 0  # row-updates trained before this session (a resume)
    # as the session trains
    updates_done: int = 0  # over all spans (span * num_updates + update within it)
    span_states: list = dataclasses.field(default_factory=list)  # finished spans' states (unpadded)

    def host_record(self, span: int, done: int) -> dict[str, Any]:
        return {"returns": self.returns.tolist(), "row_updates": self.row_updates.tolist(),
                "failures": self.failures,
                "last_eval": {name: np.asarray(v).tolist() for name, v in self.last_eval.items()},
                "plan": memory.plan_record(self.plan), "span": span, "span_update": done,
                "csv_gaps": self.csv_gaps}


def missing_csvs(run_dir: str, record: Record, eval_interval: int) -> list[str]:
    """The run CSVs absent from ``run_dir`` that held lines before ``record``'s checkpoint
    (metrics.csv: any update; eval.csv: an evaluation was due)."""
    done = record.start_span > 0 or record.start_update > 0
    evaluated = eval_interval > 0 and (record.start_span > 0 or record.start_update >= eval_interval)
    return [name for name, had in (("metrics.csv", done), ("eval.csv", evaluated))
            if had and not os.path.exists(os.path.join(run_dir, name))]


def _concat_rows(parts: list) -> Any:
    parts = [jax.device_get(x) for x in parts]
    return parts[0] if len(parts) == 1 else jax.tree.map(lambda *xs: np.concatenate(xs), *parts)


# ---- the job: one program's rows, and the steps that train them -----------------------------


@dataclasses.dataclass
class Job:
    cfg: Config
    log: Any
    rows: list[rows_lib.Row]
    prog: program.Program
    keys: jax.Array
    hyper: Any
    compile_time: float = 0.0
    train_time: float = 0.0

    @property
    def num_rows(self) -> int:
        """This process's rows of the program."""
        return len(self.rows)

    @property
    def num_updates(self) -> int:
        """Updates per row (``Static.num_updates``)."""
        return self.cfg.static.num_updates

    @classmethod
    def start(cls, cfg: Config, log) -> "Job":
        """This process's rows of ``cfg``, the program that trains them (every local device) and
        their inputs; logs the run's header line."""
        s = cfg.static
        runs.source_commit()  # the code this process runs: read now, not when the summary is written
        rows = rows_lib.local_rows(cfg)
        k = program.chunk_size(s.num_updates, cfg.updates_per_chunk)
        prog = program.build(s, k)
        n = len(rows)
        grid = f"{n // cfg.seeds} grid points x {cfg.seeds} seeds = {n} rows" if cfg.sweep else f"seeds={n}"
        log(f"overlap_jax: env={s.env} algo={s.algo} {grid} updates={s.num_updates} "
            f"(batch {s.num_envs}x{s.num_steps}={s.batch_size}, {k} per chunk) "
            f"device={jax.devices()[0].platform} x{prog.devices}")
        return cls(cfg, log, rows, prog, *rows_lib.row_inputs(cfg, rows))

    def fresh(self) -> Record:
        """A new run's record, with the memory plan estimated from shapes."""
        budget, source = memory.device_budget(self.cfg, self.prog.mesh)
        per_row = memory.estimate_row_bytes(self.prog.trainer, self.cfg.hyper.as_arrays(), self.prog.k,
                                            len(self.prog.trainer.metric_names) + len(EVAL_NAMES))
        plan = memory.plan(self.num_rows, per_row, budget, self.prog.devices, source)
        rows = self.num_rows
        return Record(np.zeros((rows, self.num_updates), np.float32), np.zeros(rows, np.int64), plan)

    def restore(self, run_dir: str | None) -> Record:
        """The record and state of ``run_dir``'s latest checkpoint; CSV lines after it dropped."""
        if not run_dir:
            raise ConfigError("resume needs a run directory")
        k = self.prog.k
        abstract = jax.eval_shape(jax.vmap(self.prog.trainer.init), self.keys, self.hyper)
        restored, meta = checkpoint.restore(run_dir, self.cfg, abstract)
        host = meta["host"]
        record = Record(np.asarray(host["returns"], np.float32).reshape(self.num_rows, self.num_updates),
                    np.asarray(host["row_updates"], np.int64), memory.plan_from_record(host["plan"]),
                    dict(host.get("failures", {})),
                    {name: np.asarray(v, np.float32) for name, v in host.get("last_eval", {}).items()},
                    dict(host.get("csv_gaps", {})), int(host["span"]), int(host["span_update"]), restored)
        if record.start_update % k:
            raise ConfigError(f"checkpoint {meta['path']} is at update {record.start_update}, not at a chunk "
                              f"end of {k} updates (was updates_per_chunk changed?)")
        record.row_updates_before = int(record.row_updates.sum())
        record.updates_done = record.start_span * self.num_updates + record.start_update
        span = record.plan.spans[record.start_span]
        for name in missing_csvs(run_dir, record, self.cfg.static.eval_interval):
            record.csv_gaps[name] = meta["update"]
            self.log(f"overlap_jax: warning: {os.path.join(run_dir, name)} is missing (deleted?): its lines up "
                     f"to checkpoint {meta['update']} are lost; the resumed run writes the later ones "
                     "(summary.json's csv_gaps records the gap)")
        dropped = sum(runs.truncate_csv(os.path.join(run_dir, f), record.start_update, *span)
                      for f in runs.CSV_FILES)
        self.log(f"resuming {run_dir} from checkpoint {meta['update']} ({dropped} later csv lines dropped)")
        record.span_states = [devices.unpad(jax.tree.map(lambda x: x[a:b], restored), b - a)
                       for a, b in record.plan.spans[:record.start_span]]
        return record

    def outputs(self, run_dir: str | None, resume: bool, extra: Sequence = ()) -> loggers.Loggers:
        """The run's loggers (``cfg.logger``: csv with a run directory, tensorboard, wandb) and
        the caller's ``extra`` ones (e.g. ``loggers.InMemory``), as one fan-out."""
        cfg = self.cfg
        if run_dir:
            if not resume:
                runs.write_config(run_dir, cfg)
            self.log(f"run directory: {run_dir}")
        tb_names = tblog.row_names([r.seed for r in self.rows],
                                   [{"row": r.row, "seed": r.seed} for r in self.rows] if cfg.sweep else None)
        out = loggers.open_loggers(cfg.logger, run_dir, self.rows, self.prog.trainer.metric_names, EVAL_NAMES,
                                   config=config_lib.to_dict(cfg), hp_keys=rows_lib.hp_keys(cfg),
                                   project=cfg.wandb_project, group=cfg.wandb_group, resume=resume,
                                   tb_names=tb_names)
        out.loggers.extend(extra)
        return out

    def inputs(self, record: Record, a: int, b: int):
        """Rows [a, b), padded to one chunk of rows and placed on the mesh."""
        return self.prog.place(self.keys[a:b], jax.tree.map(lambda x: x[a:b], self.hyper),
                               record.plan.rows_per_span)

    def compile(self, record: Record, resume: bool) -> None:
        """Compile for the first span's rows, then check the plan against the compiled program's
        own memory figure (the estimate can miss env internals, or count far too much): where
        fewer, larger spans fit, they are compiled and checked in turn. A resumed run keeps the
        plan of its checkpoint: the rows' spans must not move."""
        t0 = time.perf_counter()
        first = self.prog.compiled(*self.inputs(record, *record.plan.spans[0]), self.log)
        used = memory.compiled_bytes(first.step)
        new = None if resume else memory.replan(record.plan, self.num_rows, self.prog.devices, used)
        if new is not None and new.rows_per_span > record.plan.rows_per_span:
            record.plan = new
            self.log(memory.describe(new, self.num_rows, self.prog.devices))
            first = self.prog.compiled(*self.inputs(record, *new.spans[0]), self.log)
            used = memory.compiled_bytes(first.step)
            new = memory.replan(record.plan, self.num_rows, self.prog.devices, used, grow=False)
        if new is not None:
            record.plan = new
            self.log(memory.describe(new, self.num_rows, self.prog.devices))
        if not resume:  # before anything runs: one row that cannot fit would fail as it allocates
            memory.check_fits(record.plan, self.prog.devices, None if new else used)
        self.compile_time += time.perf_counter() - t0

    def save(self, run_dir: str, record: Record, state: Any, span: int, done: int) -> str:
        """Checkpoint ``state`` (rows of span ``span`` after ``done`` updates) with the finished
        spans' rows; rows of later spans hold placeholder copies (their ``row_updates`` is 0)."""
        a, b = record.plan.spans[span]
        full = devices.pad_rows(_concat_rows(record.span_states + [devices.unpad(state, b - a)]), self.num_rows)
        return checkpoint.save(run_dir, full, self.cfg, span * self.num_updates + done,
                               record.host_record(span, done))

    def span_state(self, record: Record, i: int, keys: jax.Array, hyper: Any) -> tuple[Any, int, program.Compiled]:
        """The state span ``i`` starts from (the checkpoint's, or init), its first chunk and the
        executables that train it."""
        a, b = record.plan.spans[i]
        t0 = time.perf_counter()
        compiled = self.prog.compiled(keys, hyper, self.log)
        if i == record.start_span and record.restored_state is not None:
            state = devices.place(devices.pad_rows(jax.tree.map(lambda x: x[a:b], record.restored_state),
                                                   record.plan.rows_per_span), self.prog.mesh)
            first = record.start_update // self.prog.k
            if self.prog.trainer.env.host:  # the checkpoint holds a handle, not the envs
                fresh = compiled.init(keys, hyper)  # a recurrent core's state restarts with the envs
                state = state.replace(env_state=fresh.env_state, core=fresh.core)
                self.log(f"{self.cfg.static.env} is stepped on the host and its envs cannot be "
                         "checkpointed: they were reset (episodes in progress start over; the rest "
                         "of the state is the checkpoint's)")
        else:
            state, first = compiled.init(keys, hyper), 0
        jax.block_until_ready(state)
        self.compile_time += time.perf_counter() - t0
        return state, first, compiled

    def record(self, record: Record, out: loggers.Loggers, i: int, c: int, metrics: dict) -> str:
        """Record one chunk's metrics (returns, failures, evaluations, the writers); returns the
        progress text."""
        a, b = record.plan.spans[i]
        k = self.prog.k
        metrics = devices.unpad(metrics, b - a)
        record.returns[a:b, c * k:(c + 1) * k] = metrics["episode_return"]
        record.row_updates[a:b] = (c + 1) * k
        report_nonfinite(np.asarray(metrics["nonfinite"]), c * k, self.rows[a:b], record.failures, self.log)
        evals = runs.eval_rows(metrics, EVAL_NAMES)
        out.append(self.rows[a:b], c * k, self.cfg.static.batch_size, metrics, evals)
        r = metrics["episode_return"][:, -1]
        text = f"return {r.mean():.1f} ± {r.std():.1f}"
        if len(evals):
            for name in EVAL_NAMES:
                record.last_eval.setdefault(name, np.full(self.num_rows, np.nan, np.float32))[a:b] = \
                    metrics[name][:, evals[-1]]
            e = metrics["eval_return_det"][:, evals[-1]]
            text += f" | eval {e.mean():.1f} ± {e.std():.1f}"
        return text

    def train_span(self, record: Record, out: loggers.Loggers, i: int, bar: Progress, stop: StopRequest,
                   stop_after: int | None, run_dir: str | None, ckpt_at: set[int]) -> str | None:
        """Every remaining chunk of span ``i``; returns the stop signal if one stopped it."""
        a, b = record.plan.spans[i]
        keys, hyper = self.inputs(record, a, b)
        state, first, compiled = self.span_state(record, i, keys, hyper)
        k, bs = self.prog.k, self.cfg.static.batch_size
        total, stopped = self.num_updates * record.plan.n_spans, None
        t1 = time.perf_counter()
        try:  # the time counts also when a second Ctrl-C ends the loop
            for c in range(first, self.num_updates // k):
                state, metrics = self.prog.chunk(compiled, state, hyper, c)
                text = self.record(record, out, i, c, metrics)
                done = (c + 1) * k
                record.updates_done = progress = i * self.num_updates + done
                sps = (done - first * k) * bs * (b - a) / (time.perf_counter() - t1)
                bar.update(k, f"{text} | {sps:,.0f} steps/s")
                if stop.signal is None and stop_after is not None and progress >= stop_after:
                    stop.signal = "stop_after"
                last = progress == total
                if run_dir and (done in ckpt_at or (stop.signal and not last)):
                    self.save(run_dir, record, state, i, done)
                if stop.signal and not last:
                    stopped = stop.signal
                    break
        finally:
            self.train_time += time.perf_counter() - t1
        record.span_states.append(devices.unpad(state, b - a))
        return stopped

    def train(self, record: Record, out: loggers.Loggers, stop: StopRequest, stop_after: int | None,
              run_dir: str | None) -> str | None:
        """Every span of rows from where the record starts; the stop signal if one stopped it. A
        storage error says how to resume."""
        updates = self.num_updates
        ckpt_at = set(checkpoint_updates(updates, self.prog.k, self.cfg.checkpoint_every)) if run_dir else set()
        bar = Progress(updates * record.plan.n_spans, self.cfg.progress, self.log,
                       record.start_span * updates + record.start_update)
        stopped, stop.training = None, True
        try:
            for i in range(record.start_span, record.plan.n_spans):  # one span unless memory is short
                stopped = self.train_span(record, out, i, bar, stop, stop_after, run_dir, ckpt_at)
                if stopped:
                    break
        except runs.StorageError as e:
            raise runs.StorageError(f"{e}{_resume_hint(run_dir)}") from None
        except Exception as e:
            failure = envs_host.take_failure()  # an env worker died: JAX's error says only "callback"
            if failure is None:
                raise
            raise runs.RunError(f"{failure} while training {self.cfg.static.env}"
                                f"{_resume_hint(run_dir, True)}") from e
        finally:
            bar.close()
        return stopped

    def summary(self, record: Record, stopped: str | None, resume: bool, run_dir: str | None) -> dict[str, Any]:
        """summary.json: final returns per row, means and IQMs over the healthy rows (failed rows
        never enter a mean; with none left the means are None), throughput and provenance."""
        cfg, s, plan = self.cfg, self.cfg.static, record.plan
        rows, updates = self.num_rows, self.num_updates
        window = max(1, min(10, updates // 10))
        final = np.array([record.returns[i, max(0, d - window):d].mean() if d else np.nan
                          for i, d in enumerate(record.row_updates)], np.float32)
        healthy = np.array([str(r.row) not in record.failures for r in self.rows]) & (record.row_updates > 0)
        good, scored = final[healthy], bool(healthy.any())
        env_steps = updates * s.batch_size
        steps_now = int(record.row_updates.sum() - record.row_updates_before) * s.batch_size
        dev = jax.devices()[0]
        out = {
            "env": s.env, "algo": s.algo, "seeds": list(range(cfg.seed, cfg.seed + cfg.seeds)),
            "rows": rows_lib.row_records(self.rows),
            "final_return": [float(x) for x in final],
            "final_return_mean": float(good.mean()) if scored else None,
            "final_return_std": float(good.std()) if scored else None,
            "final_return_iqm": iqm(good) if scored else None,
            "scored_rows": int(healthy.sum()),  # rows in the means: trained and not failed
            "all_failed": len(record.failures) == rows,
            "final_window_updates": window,
            **eval_summary(record.last_eval, healthy),
            # num_updates: per row; updates_done of updates_total: over the row spans trained one
            # after another (the memory plan's spans), so both count the same unit
            "num_updates": updates, "updates_done": record.updates_done,
            "updates_total": updates * plan.n_spans, "interrupted": stopped is not None,
            "failed": sorted(record.failures.values(), key=lambda f: f["row"]),
            "csv_gaps": record.csv_gaps,  # a CSV found missing by a resume: lines up to that checkpoint lost
            "resumed_from": (record.start_span * updates + record.start_update) if resume else None,
            "checkpoint": (checkpoint.latest(run_dir) if run_dir else None),
            "env_steps_per_seed": env_steps, "env_steps_total": env_steps * rows,
            "env_steps_per_sec": steps_now / max(self.train_time, 1e-9),
            "env_steps_per_sec_per_seed": steps_now / rows / max(self.train_time, 1e-9),
            "compile_time_s": self.compile_time, "train_time_s": self.train_time,
            "device": str(dev), "device_kind": dev.device_kind, "platform": dev.platform,
            "devices": self.prog.devices, "commit": runs.source_commit(),
            "memory": {"estimated_bytes_per_row": plan.per_row_bytes, "budget_bytes_per_device": plan.budget_bytes,
                       "basis": plan.basis, "budget_source": plan.budget_source, "row_spans": plan.n_spans,
                       "rows_per_span": plan.rows_per_span},
            "versions": runs.versions(), "command": runs.command_line(), "run_dir": run_dir,
        }
        if cfg.sweep or cfg.program:
            out["grid"] = rows_lib.grid_summary(self.rows, final, record.last_eval.get("eval_return_det"),
                                                {f["row"] for f in record.failures.values()})
        return out

    def final_state(self, record: Record) -> Any:
        """Every row's final state (for in-process callers; not written to disk)."""
        st = record.span_states
        return st[0] if len(st) == 1 else jax.tree.map(lambda *xs: jnp.concatenate(xs), *st)


# ---- one program, start to end, and its result lines ---------------------------------------


def train_program(cfg: Config, run_dir: str | None, log, resume: bool, stop_after: int | None,
                  stop: StopRequest, loggers: Sequence = ()) -> dict[str, Any]:
    """One program's rows, trained by the named steps above; the summary (written to
    ``run_dir``), with the final state under ``_state`` for in-process callers."""
    job = Job.start(cfg, log)
    stop.check("while building the program", run_dir, resume)  # a signal before training: stop now
    record = job.restore(run_dir) if resume else job.fresh()
    log(memory.describe(record.plan, job.num_rows, job.prog.devices))
    if not resume:  # a resumed run keeps its checkpoint's plan
        memory.check_fits(record.plan, job.prog.devices)  # before compiling
    stop.check("after planning memory", run_dir, resume)
    with job.outputs(run_dir, resume, loggers) as out:  # closed (W&B runs finished) on any exit
        job.compile(record, resume)
        before = record.updates_done
        try:
            stopped = job.train(record, out, stop, stop_after, run_dir)
        except KeyboardInterrupt:  # a second Ctrl-C: the run directory says where it stands
            if run_dir and record.updates_done > before:
                runs.write_summary(run_dir, job.summary(record, "SIGINT", resume, run_dir))
            raise
    summary = job.summary(record, stopped, resume, run_dir)
    if run_dir:
        runs.write_summary(run_dir, summary)
    log_results(summary, cfg, log)
    if run_dir:
        log(f"run directory: {run_dir}")
    if stopped:
        total = job.num_updates * record.plan.n_spans
        log(f"stopped by {stopped} after update {record.updates_done}/{total}; checkpoint "
            f"{summary['checkpoint']} written")
        if run_dir:
            log(f"resume with: {runs.resume_command(run_dir)}")
    summary["_state"] = job.final_state(record)  # for in-process callers; not written to disk
    return summary


def means_text(d: dict[str, Any], ev: bool) -> str:
    """"return mean .. IQM .. | eval mean .. IQM .." of a summary or grid point."""
    text = f"return mean {d['final_return_mean']:.1f} IQM {d['final_return_iqm']:.1f}"
    if ev:
        text += f" | eval mean {d['final_eval_return_det_mean']:.1f} IQM {d['final_eval_return_det_iqm']:.1f}"
    return text


def log_results(summary: dict[str, Any], cfg: Config, log) -> None:
    """The CLI's result lines; rows stopped by the NaN/Inf guard are marked wherever a number
    of theirs is shown and left out of every mean (a run whose rows all failed prints none:
    ``main`` ends it with one error line)."""
    failed = {f["row"] for f in summary["failed"]}
    ev = "final_eval_return_det" in summary
    n = len(summary["rows"])
    if failed:
        log("failed rows (excluded from mean/IQM): "
            + ", ".join(f"row {f['row']} (seed {f['seed']})" for f in summary["failed"]))
    if cfg.sweep:
        for g in summary["grid"]:
            head = "  " + " ".join(f"{h}={rows_lib.hp_text(v)}" for h, v in g["hyper"].items())
            bad = len(g.get("failed_rows", []))
            if bad == len(g["rows"]):
                log(f"{head}: failed ({bad}/{bad} rows)")
            else:
                log(f"{head}: {means_text(g, ev)}" + (f" ({bad} of {len(g['rows'])} rows failed)" if bad else ""))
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
        log(f"final {means_text(summary, ev)} over {rows} | {summary['env_steps_per_sec']:,.0f} env steps/s "
            f"(compile {summary['compile_time_s']:.1f}s, train {summary['train_time_s']:.1f}s)")


def _resume_hint(run_dir: str | None, intact: bool = False) -> str:
    """"; [checkpoint N is intact;] resume with: ..." where ``run_dir`` has a checkpoint."""
    have = checkpoint.latest(run_dir) if run_dir else None
    if have is None:
        return "; no checkpoint was written yet: train again" if intact and run_dir else ""
    return (f"; checkpoint {have} is intact" if intact else "") + \
        f"; resume with: {runs.resume_command(run_dir)}"


def eval_summary(last_eval: dict[str, np.ndarray], use: np.ndarray | None = None) -> dict[str, Any]:
    """summary.json fields of the last evaluation (empty when evaluation is off); mean and IQM
    over the rows ``use`` (default all; None when it selects none)."""
    out: dict[str, Any] = {}
    for mode in ("det", "stoch") if last_eval else ():
        x = np.asarray(last_eval[f"eval_return_{mode}"], np.float32)
        y = x if use is None else x[use]
        out[f"final_eval_return_{mode}"] = [float(v) for v in x]
        out[f"final_eval_return_{mode}_mean"] = float(y.mean()) if len(y) else None
        out[f"final_eval_return_{mode}_iqm"] = iqm(y) if len(y) else None
    return out
