"""The run-directory format.

    RUN_DIR/
      config.yaml      the resolved configuration (every key, after overrides)
      config.json      the same split into static / hyper, plus seeds
      metrics.csv      one line per (row, update): row, seed, hp_<key> per swept key, update,
                       env_steps, then METRIC_NAMES (a row is a seed, or grid point x seed)
      eval.csv         one line per (row, evaluation): row, seed, hp_<key>..., update, env_steps,
                       return_det, return_stoch, length_det, length_stoch (means over
                       eval_episodes episodes)
      summary.json     final return per row, mean, IQM, throughput, compile time, versions,
                       device; ``rows``: [{"row", "seed", "hyper": {swept key: value}}]
      sweep.json       (static sweeps only) the programs, each a run directory p<i>-.../
      checkpoints/     orbax checkpoints of the full train state (every row), one directory per
                       update (see ``overlap_jax.run.checkpoint``)
      tb/              (logger=tensorboard) TensorBoard event files, one directory per row
      wandb/           (logger=wandb) the W&B runs' local files, one run per row, and
                       run_ids.json (row -> W&B run id, for a resume); see overlap_jax.run.loggers
      error.log        only after a command failed inside a third-party library: the full
                       traceback and what those libraries printed (see ``Boundary``)

``metrics.csv`` is appended after every compiled chunk, so an interrupted run keeps what it
measured. ``read_metrics`` / ``read_summary`` load them back (pandas / dict).
"""

from __future__ import annotations

import csv
import datetime as _dt
import fnmatch
import functools
import gc
import gzip
import io
import json
import logging
import os
import platform
import subprocess
import re
import shutil
import sys
import tempfile
import threading
import time
import traceback
import warnings
from collections import Counter
from importlib import metadata
from typing import Any, Callable, NamedTuple, Sequence

import numpy as np
import yaml

from overlap_jax.core.options import ConfigError
from overlap_jax.run.config import to_dict
from overlap_jax.run.overrides import override_text
from overlap_jax.run.schema import Config
from overlap_jax.run.rows import as_rows, hp_text

# What a run directory owns: ``overwrite=true`` removes these and nothing else.
RUN_FILES = ("config.yaml", "config.json", "metrics.csv", "eval.csv", "summary.json", "checkpoints",
             "tb", "wandb", "sweep.json", "error.log")
CSV_FILES = ("metrics.csv", "eval.csv")  # per-update rows; a resume drops those after its checkpoint
PROGRAM_DIRS = "p[0-9][0-9]-*"  # the program directories of a static sweep
RUN_FILE_PATTERNS = ("eval_*.json", "render_*.gif", "render_*.mp4", "render_*.html", "*.tmp", PROGRAM_DIRS)


class StorageError(RuntimeError):
    """Writing results failed (disk full, I/O error); its message is one line and says what
    survived."""


class RunError(RuntimeError):
    """Training stopped by a failure outside the program (an env worker process died); its
    message is one line, says what survived and how to resume; exit code 1."""


class RunFailed(RuntimeError):
    """Training ended but nothing can be scored: every row was stopped by the NaN/Inf guard.
    Its message is one line; the command line exits with code 3."""


class Interrupted(RuntimeError):
    """A stop request (SIGINT / SIGTERM) that ends the command at once: before training started,
    or a second Ctrl-C. Its message is one line, "stopped by <signal> <what>"; the exit code is
    128 + the signal's number."""

    def __init__(self, signal_name: str, what: str):
        import signal as _signal

        self.code = 128 + int(getattr(_signal, signal_name, _signal.SIGINT))
        super().__init__(f"stopped by {signal_name} {what}")


def default_run_dir(cfg: Config) -> str:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    env = re.sub(r"[^A-Za-z0-9_.-]", "_", cfg.static.env)  # gymnasium:ALE/Pong-v5 -> one folder
    return os.path.join(cfg.runs_root, f"{env}-{cfg.static.algo}-{stamp}")


def resume_command(run_dir: str) -> str:
    """The command that resumes ``run_dir``, as one pasteable shell line (``resume=`` is read by
    Hydra's rules, so a directory with spaces or parentheses is quoted twice)."""
    return f"python -m overlap_jax.train {override_text('resume', run_dir)}"


def check_writable(path: str) -> None:
    """Create ``path`` if needed and prove a file can be written there (``ConfigError`` if not)."""
    try:
        os.makedirs(path, exist_ok=True)
        probe = os.path.join(path, ".write_test")
        with open(probe, "w") as f:
            f.write("ok")
        os.remove(probe)
    except OSError as e:
        raise ConfigError(f"cannot write to run_dir {path!r}: {e.strerror or e}") from None


# ---- the run directory's lock: one process trains into a run directory at a time ---------

LOCK_FILE = ".lock"  # RUN_DIR/.lock: held (flock) by the process training there; removed at its end
_HELD: dict[str, int] = {}  # realpath of a run directory -> the open lock file this process holds


def lock_run_dir(path: str) -> None:
    """Hold ``path``'s exclusive lock (``RUN_DIR/.lock``, an ``flock`` the kernel releases
    however the process ends, SIGKILL included) until ``unlock_run_dir``; idempotent within a
    process. A lock file left by a dead process (its pid inside) is stale: taken over. Another
    live holder: ``ConfigError`` (one line, naming its pid). ``path`` must exist."""
    import fcntl

    real = os.path.realpath(path)
    if real in _HELD:
        return
    lock = os.path.join(path, LOCK_FILE)
    for _ in range(10):  # retried only if the file was replaced under us (a holder released it)
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise ConfigError(f"cannot write to run_dir {path!r}: {e.strerror or e}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.read(fd, 400).decode(errors="replace").strip() or "a process that is starting"
            os.close(fd)
            raise ConfigError(f"run_dir {path!r} is in use by another overlap_jax process ({holder}); "
                              "wait for it to end, or choose another run_dir") from None
        try:
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    else:
        raise ConfigError(f"could not lock run_dir {path!r}: its {LOCK_FILE} kept changing")
    stamp = _dt.datetime.now().isoformat(timespec="seconds")
    os.ftruncate(fd, 0)
    os.write(fd, f"pid {os.getpid()} since {stamp}: {command_line()}\n".encode())
    _HELD[real] = fd


def unlock_run_dir(path: str) -> None:
    """Release ``path``'s lock if this process holds it (its lock file is removed first)."""
    fd = _HELD.pop(os.path.realpath(path), None)
    if fd is None:
        return
    try:
        os.remove(os.path.join(path, LOCK_FILE))
    except OSError:
        pass
    os.close(fd)


def unlock_all() -> None:
    """Release every run directory lock this process holds (a command's end)."""
    for real in list(_HELD):
        unlock_run_dir(real)


def _is_run_entry(name: str) -> bool:
    return name in RUN_FILES or any(fnmatch.fnmatch(name, p) for p in RUN_FILE_PATTERNS)


def _run_entries(path: str) -> list[str]:
    return sorted(n for n in os.listdir(path) if _is_run_entry(n))


# The folders of a run directory whose contents a resume prunes (checkpoints/) or overwrite=true
# removes: a run directory inside one of them would be deleted with them.
MANAGED_DIRS = ("checkpoints", "tb", "wandb")


def is_run_dir(path: str) -> bool:
    """Whether ``path`` holds an overlap_jax run: its config.yaml and config.json, a static
    sweep's sweep.json, or the lock of a process training there (W&B's own files/ folders
    hold a config.yaml too, never a config.json)."""
    def has(name: str) -> bool:
        return os.path.exists(os.path.join(path, name))

    return (has("config.yaml") and has("config.json")) or has("sweep.json") or has(LOCK_FILE)


def enclosing_run(path: str, entries: Callable[[str], bool] = _is_run_entry) -> tuple[str, str] | None:
    """``(run directory, entry)`` when ``path`` lies inside (or is) an ``entries`` entry of an
    enclosing run directory (default: anything the run owns, ``RUN_FILES`` and the program
    folders of a static sweep); None otherwise."""
    child = os.path.realpath(path)
    parent = os.path.dirname(child)
    while parent != child:
        if entries(os.path.basename(child)) and is_run_dir(parent):
            return parent, os.path.basename(child)
        child, parent = parent, os.path.dirname(parent)
    return None


def nested_runs(path: str, folders: Sequence[str] = MANAGED_DIRS) -> list[str]:
    """Run directories inside the ``folders`` of run directory ``path`` and of its static
    sweep's programs (what a resume's pruning or ``overwrite=true`` would delete with them)."""
    out: list[str] = []
    for name in _run_entries(path) if os.path.isdir(path) else ():
        p = os.path.join(path, name)
        if name in folders and os.path.isdir(p):
            for root, dirs, _ in os.walk(p):
                if root != p and is_run_dir(root):
                    out.append(root)
                    dirs[:] = []  # its own folders are its business
        elif fnmatch.fnmatch(name, PROGRAM_DIRS) and os.path.isdir(p):  # a program of a static sweep
            out += nested_runs(p, folders)
    return out


def check_not_nested(path: str, action: str, folders: Sequence[str] = MANAGED_DIRS) -> None:
    """``ConfigError`` (one line) when a run directory lies inside ``path``'s ``folders``:
    ``action`` (a resume's pruning of checkpoints/, ``overwrite=true``) would delete it."""
    found = nested_runs(path, folders)
    if found:
        folder = os.path.relpath(found[0], path).split(os.sep)
        folder = os.path.join(*folder[:2]) if fnmatch.fnmatch(folder[0], PROGRAM_DIRS) else folder[0]
        raise ConfigError(f"{found[0]} is a run directory inside {path}'s {folder}/ folder, which "
                          f"{action} would delete; move it out of {path} first")


def prepare(cfg: Config) -> str:
    """Create the run directory and lock it for this process (``lock_run_dir``; call it after
    the config validated, before any compilation; ``train.run`` releases the lock at its end).

    Refuses, with a one-line ``ConfigError``: a path inside what another run directory owns
    (``enclosing_run``: its checkpoints/, tb/, ..., which its resume or overwrite deletes); a
    run directory another process holds; a non-empty existing directory unless
    ``cfg.overwrite``, and then one that is not an overlap_jax run directory (no config.yaml)
    or that holds another run in its managed folders (``nested_runs``); only the files a run
    writes (``RUN_FILES``) are removed. Unwritable locations are refused too.
    """
    path = cfg.run_dir or default_run_dir(cfg)
    inside = enclosing_run(path)
    if inside:  # a resume or overwrite of that run would delete this one (or mix it into its own)
        raise ConfigError(f"run_dir {path!r} is within {os.path.join(*inside)}, which the run directory "
                          f"{inside[0]} manages (its resume prunes checkpoints/, overwrite=true removes "
                          "what it owns): choose a run_dir outside it")
    if os.path.exists(path) and not os.path.isdir(path):
        raise ConfigError(f"run_dir {path!r} exists and is not a directory")
    made = not os.path.exists(path)
    check_writable(path)  # creates it
    if made:
        _CREATED.add(os.path.realpath(path))
    held = os.path.realpath(path) in _HELD
    lock_run_dir(path)  # before looking inside: a second process on it is refused here
    try:
        _clear(cfg, path)
    except BaseException:
        if not held:
            unlock_run_dir(path)
        raise
    return path


_CREATED: set[str] = set()  # realpaths of the run directories ``prepare`` made in this process
UNTRAINED = ("config.yaml", "config.json")  # what a new run has written before its first chunk


def discard_untrained(path: str) -> bool:
    """Undo a new run that ended before anything trained (a stop request, a second Ctrl-C or a
    refusal while its program was built, planned or compiled): its lock and config files go,
    and the directory too where ``prepare`` made it, so nothing is left that looks like a run.
    A directory holding anything else (metrics, a checkpoint, tb/, wandb/, other files) is
    left as it is. Returns whether the run was undone."""
    try:
        names = set(os.listdir(path)) - {LOCK_FILE}
    except OSError:
        return False
    if not names <= set(UNTRAINED):
        return False
    unlock_run_dir(path)
    for name in names:
        os.remove(os.path.join(path, name))
    if os.path.realpath(path) in _CREATED:
        _CREATED.discard(os.path.realpath(path))
        try:
            os.rmdir(path)
        except OSError:  # something appeared meanwhile: keep it
            pass
    return True


def _clear(cfg: Config, path: str) -> None:
    """``prepare``'s check of a run directory's contents, and ``overwrite``'s removal."""
    if not [n for n in os.listdir(path) if n != LOCK_FILE]:
        return
    if not cfg.overwrite:
        if _has_checkpoint(path):
            raise ConfigError(f"run_dir {path!r} already exists and is not empty; choose another "
                              f"run_dir, resume it with: {resume_command(path)}, or pass overwrite=true")
        raise ConfigError(f"run_dir {path!r} already exists and is not empty, with no checkpoint to resume "
                          "from (a run stopped before its first checkpoint was complete, or other files); "
                          "choose another run_dir, or pass overwrite=true to train there again")
    if not any(os.path.exists(os.path.join(path, f)) for f in ("config.yaml", "sweep.json")):
        raise ConfigError(f"run_dir {path!r} is not an overlap_jax run directory (no config.yaml "
                          "or sweep.json); refusing to overwrite it")
    check_not_nested(path, "overwrite=true")
    for name in _run_entries(path):
        p = os.path.join(path, name)
        shutil.rmtree(p) if os.path.isdir(p) else os.remove(p)


def checkpoint_updates(run_dir: str) -> list[int]:
    """The updates of the complete checkpoints in ``run_dir/checkpoints/``, ascending: folders
    named by a number (orbax renames a finished write to one; its temporary folders are not),
    unless a run directory (given one as its run_dir before ``prepare`` refused that: never
    loaded, never pruned). ``overlap_jax.run.checkpoint`` writes and reads them."""
    d = os.path.join(run_dir, "checkpoints")
    if not os.path.isdir(d):
        return []
    return sorted(int(n) for n in os.listdir(d)
                  if n.isdigit() and os.path.isdir(os.path.join(d, n)) and not is_run_dir(os.path.join(d, n)))


def _has_checkpoint(path: str) -> bool:
    """Whether ``path`` (or a program of its static sweep) holds a checkpoint to resume from."""
    subs = [os.path.join(path, n) for n in os.listdir(path) if fnmatch.fnmatch(n, PROGRAM_DIRS)]
    return any(checkpoint_updates(d) for d in [path] + subs)


def _write_atomic(path: str, data: str | bytes) -> None:
    """Write ``path`` (text, or bytes) through a temporary file and a rename: the old content
    survives a failure (``StorageError``)."""
    tmp = path + ".tmp"
    existed = os.path.exists(path)
    try:
        with open(tmp, "wb" if isinstance(data, bytes) else "w") as f:
            f.write(data)
        os.replace(tmp, path)
    except OSError as e:
        try:
            os.remove(tmp)
        except OSError:
            pass
        kept = "its previous version is intact" if existed else "it was not created"
        raise StorageError(f"could not write {path}: {e.strerror or e}; {kept}") from None


def write_text(path: str, text: str | bytes) -> None:
    """Write ``path`` all or nothing (a temporary file renamed into place); bytes as they are."""
    _write_atomic(path, text)


def write_config(run_dir: str, cfg: Config) -> None:
    _write_atomic(os.path.join(run_dir, "config.yaml"), yaml.safe_dump(cfg.raw, sort_keys=False))
    _write_atomic(os.path.join(run_dir, "config.json"), json.dumps(to_dict(cfg), indent=2))


def append_text(path: str, text: str) -> None:
    """Append ``text`` to ``path`` all or nothing: if the write fails (disk full, I/O error) the
    file is cut back to its previous length and ``StorageError`` says so."""
    size = os.path.getsize(path) if os.path.exists(path) else 0
    try:
        with open(path, "a", newline="") as f:
            f.write(text)
            f.flush()
    except OSError as e:
        try:
            with open(path, "r+") as f:
                f.truncate(size)
        except OSError:
            pass
        raise StorageError(f"could not write {path}: {e.strerror or e}; its earlier rows are intact") from None


class CsvLines(NamedTuple):
    """A run CSV's lines (header first, line ends kept) without a last line cut off mid-write,
    and ``cut``: one sentence saying which line was cut and in which update (None if whole)."""

    lines: list[str]
    cut: str | None


def read_csv_lines(path: str) -> CsvLines:
    """The lines of a run CSV (metrics.csv, eval.csv, either gzipped). A last line with no line
    end, or fewer cells than the header, is what a process killed while appending leaves: it is
    left out and ``cut`` says so. Damage inside the file is ``ConfigError`` (one line): the
    header again (two processes wrote into one run directory) or a line of the wrong width."""
    opener = gzip.open if path.endswith(".gz") else open
    with opener(path, "rt", newline="") as f:
        lines = f.read().splitlines(keepends=True)
    if not lines:
        return CsvLines(lines, None)
    width, cut = lines[0].count(","), None
    last = lines[-1]
    if len(lines) > 1 and (not last.endswith("\n") or last.count(",") < width):
        lines.pop()
        cut = f"{path} is truncated: line {len(lines) + 1} is cut off mid-line ({_cut_update(lines, last)})"
    for i, ln in enumerate(lines[1:], 2):
        if ln == lines[0]:
            raise ConfigError(f"{path} is corrupt: line {i} repeats its header (two processes wrote "
                              "into this run directory); its metrics are mixed: train again into a "
                              "new run_dir")
        if ln.count(",") != width:
            raise ConfigError(f"{path} is corrupt: line {i} has {ln.count(',') + 1} cells, the header "
                              f"{width + 1}; repair or remove that line")
    return CsvLines(lines, cut)


def _cut_update(lines: list[str], cut: str) -> str:
    """Which update a cut-off line was writing ("while writing update U" where its update cell
    is whole, else "after update U" of the last whole line)."""
    col = next(csv.reader([lines[0]])).index("update") if "update" in lines[0] else None
    cells = cut.rstrip("\r\n").split(",")
    if col is not None and len(cells) > col + 1 and cells[col].isdigit():
        return f"while writing update {cells[col]}"
    if col is not None and len(lines) > 1:
        return f"after update {lines[-1].split(',')[col]}"
    return "no whole line before it"


def truncate_csv(path: str, last_update: int, first_row: int = 0, end_row: int | None = None) -> int:
    """Drop the lines of a run CSV (metrics.csv, eval.csv) that a resume from a checkpoint after
    ``last_update`` updates of rows [first_row, end_row) recomputes: those rows' lines above
    ``last_update`` and every line of a row from ``end_row`` on (later memory spans); lines of
    rows before ``first_row`` (finished spans) stay. Files without a ``row`` column: every line
    above ``last_update``. A last line cut off mid-write goes too; a corrupt file is refused
    (``read_csv_lines``). Atomic: a temporary file replaces it. Returns the lines dropped."""
    if not os.path.exists(path):
        return 0
    lines, cut = read_csv_lines(path)
    if not lines:
        return 0
    header = next(csv.reader([lines[0]]))
    col = header.index("update")
    row_col = header.index("row") if "row" in header else None

    def keep_line(ln: str) -> bool:
        cells = next(csv.reader([ln]))
        if row_col is None:
            return int(cells[col]) <= last_update
        r = int(cells[row_col])
        return r < first_row or ((end_row is None or r < end_row) and int(cells[col]) <= last_update)

    keep = [lines[0]] + [ln for ln in lines[1:] if keep_line(ln)]
    if len(keep) < len(lines) or cut:
        try:
            _write_atomic(path, "".join(keep))
        except OSError as e:
            raise StorageError(f"could not rewrite {path}: {e.strerror or e}; it is unchanged") from None
    return len(lines) - len(keep) + bool(cut)


class MetricsWriter:
    """Appends per-row, per-update lines to ``metrics.csv``: ``row, seed``, one ``hp_<key>``
    column per swept key (none without a sweep), ``update, env_steps``, then ``names``. Each
    chunk is appended all or nothing (``append_text``)."""

    def __init__(self, run_dir: str, names: Sequence[str], filename: str = "metrics.csv",
                 hp_keys: Sequence[str] = ()):
        self.path = os.path.join(run_dir, filename)
        self.names = list(names)
        self.columns = list(names)  # CSV header
        self.hp_keys = list(hp_keys)
        self._header = not os.path.exists(self.path)
        self._newline = "\n" if self._header else _line_end(self.path)

    def append(self, rows: Sequence[Any], first_update: int, batch_size: int,
               metrics: dict[str, np.ndarray], updates: Sequence[int] | None = None) -> None:
        """``metrics[name]`` has shape [len(rows), K] for updates first_update .. +K-1;
        ``updates`` selects some of the K (default: all). ``rows`` are ``rows.Row``s, or plain
        seeds (then the row is the seed's index). All or nothing (see ``append_text``)."""
        rows = as_rows(rows)
        k = next(iter(metrics.values())).shape[1]
        updates = range(k) if updates is None else updates
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator=self._newline)
        if self._header:
            w.writerow(["row", "seed"] + [f"hp_{h}" for h in self.hp_keys]
                       + ["update", "env_steps"] + self.columns)
        cols = [np.asarray(metrics[n]) for n in self.names]
        for i, r in enumerate(rows):
            head = [r.row, r.seed] + [hp_text(r.hyper[h]) for h in self.hp_keys]
            for j in updates:
                u = first_update + j + 1
                w.writerow(head + [u, u * batch_size] + [f"{c[i, j]:.7g}" for c in cols])
        append_text(self.path, buf.getvalue())
        self._header = False


def _line_end(path: str) -> str:
    """The line ending of an existing CSV ("\r\n" in files written before LF was the rule), so
    that appended lines (a resume) match it."""
    with open(path, "rb") as f:
        return "\r\n" if f.readline().endswith(b"\r\n") else "\n"


def eval_rows(metrics: dict[str, np.ndarray], names: Sequence[str]) -> np.ndarray:
    """Indices j of a chunk's updates that carry an evaluation (its values are not NaN)."""
    if not names or names[0] not in metrics:
        return np.zeros(0, int)
    return np.flatnonzero(~np.isnan(np.asarray(metrics[names[0]])[0]))


class EvalWriter(MetricsWriter):
    """Appends the evaluated updates of each chunk to ``eval.csv``."""

    def __init__(self, run_dir: str, names: Sequence[str], hp_keys: Sequence[str] = ()):
        super().__init__(run_dir, names, "eval.csv", hp_keys)
        self.columns = [n.removeprefix("eval_") for n in self.names]  # return_det, ...

    def append(self, rows, first_update, batch_size, metrics, updates=None) -> None:  # type: ignore[override]
        updates = eval_rows(metrics, self.names) if updates is None else updates
        if len(updates):
            super().append(rows, first_update, batch_size, metrics, updates)


def versions() -> dict[str, str]:
    """Python's and every installed package a run's numbers can depend on (the env sources'
    too: envpool bundles its own MuJoCo), by distribution name."""
    out = {"python": platform.python_version()}
    for pkg in ("jax", "jaxlib", "flax", "optax", "distrax", "brax", "mujoco", "mujoco-mjx",
                "playground", "gymnax", "gymnasium", "envpool", "procgen-mirror", "gym3", "overlap_jax"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    return out


def source_commit() -> str | None:
    """The overlap_jax commit that runs: ``$OVERLAP_JAX_COMMIT`` where set (a copy of the
    checkout without .git, as on a device machine: the caller knows the commit it sent), else
    ``git rev-parse HEAD`` beside the package, with ``+dirty`` for uncommitted changes to
    tracked files; None where neither tells. Read once per process, at the first call (a
    program's start, ``hostloop.Job.start``): commits made while a long run trains are not the
    code it runs."""
    return _commit(os.environ.get("OVERLAP_JAX_COMMIT") or None)


@functools.lru_cache(maxsize=None)
def _commit(given: str | None) -> str | None:
    if given:
        return given
    # the checkout around overlap_jax/ (this module is overlap_jax/run/runs.py)
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    if not os.path.isfile(os.path.join(root, "pyproject.toml")):  # installed, not a checkout: a
        return None  # git repository around site-packages would be some other project's
    try:
        head = subprocess.run(["git", "-C", root, "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", root, "diff", "--quiet", "HEAD", "--"], capture_output=True,
                               timeout=10).returncode != 0
        return head.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


def write_summary(run_dir: str, summary: dict[str, Any]) -> None:
    write_json(os.path.join(run_dir, "summary.json"), summary)


def write_json(path: str, obj: Any) -> None:
    _write_atomic(path, json.dumps(obj, indent=2))


def read_summary(run_dir: str) -> dict[str, Any]:
    with open(os.path.join(run_dir, "summary.json")) as f:
        return json.load(f)


def updates_total(summary: dict[str, Any]) -> int:
    """The updates a run trains over all its spans of rows: ``updates_total``, or (summaries
    before it) ``num_updates`` times the spans (``row_chunks``: the key before 2026-12-24)."""
    mem = summary.get("memory") or {}
    spans = mem.get("row_spans", mem.get("row_chunks", 1))
    return int(summary.get("updates_total") or int(summary.get("num_updates", 0) or 0) * int(spans or 1))


def finished(run_dir: str) -> bool:
    """Whether ``run_dir``'s summary says it trained every update of every span of rows."""
    try:
        s = read_summary(run_dir)
    except (OSError, ValueError):
        return False
    return not s.get("interrupted") and s.get("updates_done", s.get("num_updates")) == updates_total(s)


def csv_path(path: str) -> str:
    """``path``, or ``path + ".gz"`` where only that exists (a finished run's metrics.csv
    compressed for a repository, e.g. under results/; pandas reads either)."""
    return path + ".gz" if not os.path.exists(path) and os.path.exists(path + ".gz") else path


def read_metrics(run_dir: str, filename: str = "metrics.csv"):
    """``metrics.csv`` (or ``eval.csv``; either may be gzipped: ``csv_path``) as a pandas
    DataFrame. A last line cut off mid-write is left out, with a warning that says so; a corrupt
    file (a second header, a line of the wrong width) is one line of ``ConfigError``
    (``read_csv_lines``)."""
    import pandas as pd  # deferred: ~0.4 s, and the training path (which imports runs) never reads a CSV

    lines, cut = read_csv_lines(csv_path(os.path.join(run_dir, filename)))
    if cut:
        warnings.warn(cut + "; read without it", stacklevel=2)
    return pd.read_csv(io.StringIO("".join(lines)))


def command_line() -> str:
    return " ".join([os.path.basename(sys.executable), "-m", "overlap_jax.train"] + sys.argv[1:])


# ---- the command line's edge: one line per error -----------------------------------------

# Libraries that print on their own (orbax logs through absl's logger; asyncio its task errors).
# jax._src.callback logs the traceback of a failed host callback (a dead env worker) itself.
THIRD_PARTY_LOGGERS = ("absl", "orbax", "asyncio", "tensorstore", "jax._src.callback")


class _Hold(logging.Handler):
    def __init__(self, held: list[str]) -> None:
        super().__init__()
        self.held = held
        self.setFormatter(logging.Formatter("%(levelname)s:%(name)s:%(message)s"))

    def emit(self, record: logging.LogRecord) -> None:
        self.held.append(self.format(record))


class Boundary:
    """The edge of a command-line entry point (``cli_exit`` opens one around its body).

    While the command runs, what third-party libraries print by themselves is held back: the
    records of ``THIRD_PARTY_LOGGERS``, exceptions of background threads, and "unraisable" ones
    (tensorstore's callbacks into orbax's closed event loops). If the command succeeds, it is
    printed to stderr afterwards as it would have been; if it fails, it goes into
    ``RUN_DIR/error.log`` with the full traceback, once the body has set ``run_dir`` (a run
    directory it validated). Python callers of ``train.run`` & co. are not affected."""

    def __init__(self) -> None:
        self.run_dir: str | None = None
        self.held: list[str] = []
        self._handler = _Hold(self.held)
        self._saved: list = []

    def __enter__(self) -> "Boundary":
        for name in THIRD_PARTY_LOGGERS:
            lg = logging.getLogger(name)
            self._saved.append((lg, lg.propagate, list(lg.handlers)))
            for h in list(lg.handlers):
                lg.removeHandler(h)
            lg.addHandler(self._handler)
            lg.propagate = False
        self._hooks = (sys.unraisablehook, threading.excepthook)
        sys.unraisablehook = self._unraisable
        threading.excepthook = self._thread_exception
        return self

    def __exit__(self, *exc) -> None:
        for lg, propagate, handlers in self._saved:
            lg.removeHandler(self._handler)
            for h in handlers:
                lg.addHandler(h)
            lg.propagate = propagate
        sys.unraisablehook, threading.excepthook = self._hooks

    def _unraisable(self, u) -> None:
        head = f"Exception ignored in: {u.object!r}\n" if u.object is not None else ""
        self.held.append(head + "".join(traceback.format_exception(u.exc_type, u.exc_value, u.exc_traceback)))

    def _thread_exception(self, a) -> None:
        name = a.thread.name if a.thread is not None else "?"
        self.held.append(f"Exception in thread {name}:\n"
                         + "".join(traceback.format_exception(a.exc_type, a.exc_value, a.exc_traceback)))

    def settle(self, quiet_s: float = 0.5, limit_s: float = 5.0) -> None:
        """After a failure inside orbax, tensorstore's remaining reads and writes still finish
        on their own threads and report into the closed event loop: keep holding until nothing
        new has come for ``quiet_s`` (at most ``limit_s``), collecting garbage so that what
        their destructors report comes now too, not after the one line."""
        t_end, count, quiet_since = time.monotonic() + limit_s, -1, time.monotonic()
        while time.monotonic() < t_end:
            gc.collect()
            if len(self.held) != count:
                count, quiet_since = len(self.held), time.monotonic()
            elif time.monotonic() - quiet_since >= quiet_s:
                return
            time.sleep(0.05)

    def release(self) -> None:
        """Print what was held back to stderr (the command did not fail)."""
        for text in self.held:
            print(text.rstrip("\n"), file=sys.stderr)
        self.held.clear()

    def write_log(self, exc: BaseException) -> str:
        """Append ``exc``'s whole chain of tracebacks and the held-back output (identical ones
        once, with a count) to RUN_DIR/error.log (a temporary file before a run directory is
        known); returns the clause the error line ends with."""
        path = (os.path.join(self.run_dir, "error.log") if self.run_dir else  # before one exists
                os.path.join(tempfile.gettempdir(), f"overlap_jax-error-{os.getpid()}.log"))
        parts = [f"==== {_dt.datetime.now().isoformat(timespec='seconds')} {command_line()}",
                 full_traceback(exc)]
        if self.held:
            parts.append("---- printed meanwhile by third-party libraries:")
        for text, n in Counter(self.held).items():
            parts.append(text.rstrip("\n") + (f"\n(the same {n} times)" if n > 1 else ""))
        try:
            with open(path, "a") as f:
                f.write("\n".join(parts) + "\n")
        except OSError as e:
            return f"; the full traceback could not be written to {path} ({e.strerror or e})"
        self.held.clear()
        return f"; full traceback in {path}"


def full_traceback(exc: BaseException) -> str:
    """Every exception of ``exc``'s chain, oldest first, including those a ``raise ... from
    None`` hides (the orbax / tensorstore error behind a one-line ``StorageError``)."""
    chain: list[BaseException] = []
    e: BaseException | None = exc
    while e is not None and all(e is not c for c in chain):
        chain.append(e)
        e = e.__cause__ or e.__context__
    return "\nwhich led to:\n".join(
        "".join(traceback.format_exception(type(c), c, c.__traceback__, chain=False))
        for c in reversed(chain))


def _third_party(exc: BaseException) -> bool:
    """Whether an exception of ``exc``'s chain was raised inside an installed library."""
    e: BaseException | None = exc
    seen: list[BaseException] = []
    while e is not None and all(e is not c for c in seen):
        seen.append(e)
        if any("-packages" + os.sep in fr.filename for fr in traceback.extract_tb(e.__traceback__)):
            return True
        e = e.__cause__ or e.__context__
    return False


EXIT_CODES = ((ConfigError, 2), (StorageError, 1), (RunError, 1), (RunFailed, 3))


def cli_exit(body: Callable[[Boundary], Any]) -> int:
    """Run a command-line entry point's ``body(boundary)``: exit code 0, or one line on stderr
    and 2 for a ``ConfigError`` (the user's input), 1 for a ``StorageError`` (or an unexpected
    error once ``boundary.run_dir`` is set), 3 for ``RunFailed`` (every row failed). Where a
    third-party library was involved, the full traceback and what it printed go to
    RUN_DIR/error.log, which the line names (see ``Boundary``)."""
    with Boundary() as b:
        try:
            body(b)
            exc: Exception | None = None
        except KeyboardInterrupt:  # a second Ctrl-C, or one outside a stop request's reach
            where = f"; what was written is in {b.run_dir}" if b.run_dir else ""
            exc = Interrupted("SIGINT", "at once" + where)
        except Exception as e:  # noqa: BLE001 - the one place where errors become exit codes
            exc = e
            if b.held or _third_party(e):  # a library failed: let its threads finish first
                b.settle()
    known = exc.code if isinstance(exc, Interrupted) else next(
        (c for t, c in EXIT_CODES if isinstance(exc, t)), None)
    if exc is None or (known is None and b.run_dir is None):
        b.release()
        if exc is not None:  # a bug before any run directory exists: the ordinary traceback
            raise exc
        return 0
    if known is None:
        text = str(exc).strip()
        msg = f"unexpected {type(exc).__name__}" + (f": {text.splitlines()[0]}" if text else "")
    else:
        msg = str(exc)
    if b.held or known is None or (b.run_dir and _third_party(exc)):
        msg += b.write_log(exc)
    print(f"overlap_jax: {'' if isinstance(exc, Interrupted) else 'error: '}{msg}", file=sys.stderr)
    return 1 if known is None else known
