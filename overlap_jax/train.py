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
import os
import sys
from typing import Any, Sequence

from overlap_jax import checkpoint, config as config_lib, envs, memory, rows as rows_lib, runs, sweep
from overlap_jax import resume as resume_lib
from overlap_jax.config import Config
from overlap_jax.hostloop import Job, StopRequest, checkpoint_updates, report_nonfinite  # noqa: F401
from overlap_jax.program import chunk_size  # noqa: F401  (train.chunk_size: earlier API)
from overlap_jax.resume import RESUME_KEYS, finished_note, read_run_config, resume_config  # noqa: F401


# ---- the training run ---------------------------------------------------------------------


def run(cfg: Config, run_dir: str | None = None, log=print, resume: bool = False,
        stop_after: int | None = None, loggers: Sequence = ()) -> dict[str, Any]:
    """Train every row of ``cfg`` (seeds, or a hyperparameter grid x seeds, see ``sweep``) in
    one compiled program, sharded over the local devices; returns the summary. A static sweep
    (``sweep.num_envs=[...]``, ...) trains one program after another (``sweep.run_programs``).

    With ``run_dir`` (already prepared, see ``runs.prepare``) the config, per-update metrics,
    checkpoints (every row) and summary are written there. ``resume=True`` continues ``run_dir``
    from its latest checkpoint (CSV lines after it are dropped). SIGINT/SIGTERM, or
    ``stop_after`` updates (for tests), stop the run at the next chunk boundary with a
    checkpoint. ``loggers`` get every chunk's metrics too (e.g. ``loggers.InMemory()``).
    """
    if run_dir:  # one process trains into a run directory (held already after runs.prepare)
        runs.lock_run_dir(run_dir)
    try:
        with StopRequest() as stop:  # from the start: a signal during compilation stops after one chunk
            if cfg.static_sweep:
                return _run_static_sweep(cfg, run_dir, log, resume, stop, stop_after)
            return _run(cfg, run_dir, log, resume, stop_after, stop, loggers)
    finally:
        if run_dir:
            runs.unlock_run_dir(run_dir)


def _run(cfg: Config, run_dir: str | None, log, resume: bool, stop_after: int | None,
         stop: StopRequest, loggers: Sequence = ()) -> dict[str, Any]:
    """One program's rows, trained by the host loop's named steps (``overlap_jax.hostloop``)."""
    job = Job.start(cfg, log)
    stop.check("while building the program", run_dir, resume)  # a signal before training: stop now
    book = job.restore(run_dir) if resume else job.fresh()
    log(memory.describe(book.plan, job.n, job.prog.devices))
    stop.check("after planning memory", run_dir, resume)
    with job.outputs(run_dir, resume, loggers) as out:  # closed (W&B runs finished) on any exit
        job.compile(book, resume)
        stopped = job.train(book, out, stop, stop_after, run_dir)
    summary = job.summary(book, stopped, resume, run_dir)
    if run_dir:
        runs.write_summary(run_dir, summary)
    _log_results(summary, cfg, log)
    if run_dir:
        log(f"run directory: {run_dir}")
    if stopped:
        log(f"stopped by {stopped} after update {book.progress}/{job.N * book.plan.chunks}; checkpoint "
            f"{summary['checkpoint']} written")
        if run_dir:
            log(f"resume with: python -m overlap_jax.train resume={run_dir}")
    summary["_state"] = job.final_state(book)  # for in-process callers; not written to disk
    return summary


def _run_static_sweep(cfg: Config, run_dir: str | None, log, resume: bool, stop: StopRequest,
                      stop_after: int | None = None) -> dict[str, Any]:
    """The programs of a static sweep in turn (``sweep.run_programs``), each in its own run
    directory. RUN_DIR/config.yaml records the whole sweep; with ``resume`` a finished program
    is skipped, an unfinished one resumed from its checkpoint and a missing one trained. A stop
    request (or ``stop_after`` updates of one program, for tests) ends the sweep after that
    program's checkpoint."""
    if run_dir and not resume:
        runs.write_config(run_dir, dataclasses.replace(
            cfg, raw={**cfg.raw, "overrides": list(cfg.overrides)}))

    def one(p: Config, sub: str | None, log) -> dict[str, Any]:
        if stop.signal:  # stopped in an earlier program: leave the rest for the resume
            return {"interrupted": True, "skipped": True}
        if resume and sub and resume_lib.finished(sub):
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


# ---- results on the command line ----------------------------------------------------------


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
        print("      or env=<source>:<id> (the ids: an unknown id's error lists them):")
        print(envs.sources_text())
        print("algo: " + ", ".join(config_lib.available("algo")))
        print(config_lib.option_help())
        return 0

    def body(edge: runs.Boundary) -> None:
        with StopRequest() as stop:  # Ctrl-C / SIGTERM before training: stop at the next stage
            try:
                summary = _command(argv, edge, stop)
            finally:
                runs.unlock_all()
        if summary is not None:
            _check_scored(summary, edge.run_dir)

    return runs.cli_exit(body)


def _command(argv: list[str], edge: runs.Boundary, stop: StopRequest) -> dict[str, Any] | None:
    """The command line's run: a new one (``runs.prepare`` locks its directory) or a resume
    (its directory locked before anything in it is read); None when there is nothing to do."""
    config_lib.check_unique(argv)  # Hydra would silently take the last of a repeated key
    resume = next((a.partition("=")[2] for a in argv if a.startswith("resume=")), None)
    if resume not in (None, "", "null"):
        rest = [a for a in argv if not a.startswith("resume=")]
        if os.path.isdir(resume):
            runs.lock_run_dir(resume)
        note = finished_note(resume, read_run_config(resume, rest))
        if note:
            print(note)
            return None
        cfg = resume_config(resume, rest)
        stop.check("while checking the checkpoint", resume, True)
        edge.run_dir = resume
        return run(cfg, resume, resume=True)
    cfg = config_lib.load(argv)
    if cfg.static_sweep:  # compose and validate every program before anything is created
        sweep.programs(cfg)
    stop.check("while reading the configuration")  # before prepare: nothing created yet
    edge.run_dir = runs.prepare(cfg)
    return run(cfg, edge.run_dir)


if __name__ == "__main__":
    sys.exit(main())
