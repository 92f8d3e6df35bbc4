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

import os
import sys
from typing import Any, Sequence

from overlap_jax.run import config as config_lib, runs, sweep
from overlap_jax import envs
from overlap_jax.core.options import ConfigError
from overlap_jax.run.overrides import check_unique, option_help, override_value
from overlap_jax.run.schema import Config, available
from overlap_jax.run.hostloop import StopRequest, train_program
from overlap_jax.run.resume import finished_note, read_run_config, resume_config


# ---- the training run ---------------------------------------------------------------------


def run(cfg: Config, run_dir: str | None = None, log=print, resume: bool = False,
        stop_after: int | None = None, loggers: Sequence = (),
        programs: Sequence[Config] | None = None) -> dict[str, Any]:
    """Train every row of ``cfg`` (seeds, or a hyperparameter grid x seeds, see ``rows``) in
    one compiled program, sharded over the local devices; returns the summary. A static sweep
    (``sweep.num_envs=[...]``, ...) trains one program after another (``sweep.run``; its
    ``programs``, if the caller composed them already: ``sweep.programs``).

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
                return sweep.run(cfg, run_dir, log, resume, stop, stop_after, programs)
            return train_program(cfg, run_dir, log, resume, stop_after, stop, loggers)
    finally:
        if run_dir:
            runs.unlock_run_dir(run_dir)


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
        print("env:  " + ", ".join(available("env")))
        print("      or env=<source>:<id> (the ids: an unknown id's error lists them):")
        print(envs.sources_text())
        print("algo: " + ", ".join(available("algo")))
        print(option_help())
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
    check_unique(argv)  # Hydra would silently take the last of a repeated key
    given = next((a for a in argv if a.startswith("resume=")), None)
    resume = _resume_dir(given) if given else None
    if resume is not None:
        rest = [a for a in argv if not a.startswith("resume=")]
        if os.path.isdir(resume):
            runs.lock_run_dir(resume)
        note = finished_note(resume, read_run_config(resume, rest))
        if note:
            print(note)
            return None
        runs.check_not_nested(resume, "resuming it (old checkpoints are pruned)", ("checkpoints",))
        cfg = resume_config(resume, rest)
        stop.check("while checking the checkpoint", resume, True)
        edge.run_dir = resume
        return run(cfg, resume, resume=True)
    cfg = config_lib.load(argv)
    # a static sweep: every program composed and validated before anything is created, once
    programs = sweep.programs(cfg) if cfg.static_sweep else None
    stop.check("while reading the configuration")  # before prepare: nothing created yet
    edge.run_dir = runs.prepare(cfg)
    try:
        return run(cfg, edge.run_dir, programs=programs)
    except (KeyboardInterrupt, runs.Interrupted, ConfigError) as e:
        if not runs.discard_untrained(edge.run_dir):  # it trained: what it wrote stays
            raise
        edge.run_dir = None  # nothing of the run is left (an error.log goes to a temporary file)
        if isinstance(e, KeyboardInterrupt):  # a second Ctrl-C while building or compiling
            raise runs.Interrupted("SIGINT", "at once, before training started: nothing was trained") from None
        raise


def _resume_dir(override: str) -> str | None:
    """The run directory of a ``resume=`` override, read by Hydra's rules as ``run_dir``'s value
    is (a value with spaces or parentheses quoted for Hydra too: ``"resume='my run (2)'"``);
    None for ``resume=null``. ``ConfigError`` (one line) for an empty value, or a directory
    inside another run's checkpoints/, tb/ or wandb/ (that run's resume or overwrite deletes it)."""
    value = override_value(override)
    if value is None:
        return None
    path = str(value)
    if not path.strip():
        raise ConfigError("resume= is empty; give the run directory to continue, e.g. resume=runs/cartpole-bppo-..., "
                          "or leave resume out to start a new run")
    inside = runs.enclosing_run(path, lambda name: name in runs.MANAGED_DIRS)
    if inside:
        raise ConfigError(f"resume={path}: it lies inside {os.path.join(*inside)}, which resuming or "
                          f"overwriting the run directory {inside[0]} deletes; move it out of {inside[0]} first")
    return path


if __name__ == "__main__":
    sys.exit(main())
