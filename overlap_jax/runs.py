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
                       update (see ``overlap_jax.checkpoint``)
      tb/              (logger=tensorboard) TensorBoard event files, one directory per row

``metrics.csv`` is appended after every compiled chunk, so an interrupted run keeps what it
measured. ``read_metrics`` / ``read_summary`` load them back (pandas / dict).
"""

from __future__ import annotations

import csv
import datetime as _dt
import json
import os
import platform
import sys
from typing import Any, Callable, Sequence

import numpy as np

from overlap_jax.config import Config, ConfigError, to_dict

# What a run directory owns: ``overwrite=true`` removes these and nothing else.
RUN_FILES = ("config.yaml", "config.json", "metrics.csv", "eval.csv", "summary.json", "checkpoints",
             "tb", "sweep.json")
CSV_FILES = ("metrics.csv", "eval.csv")  # per-update rows; a resume drops those after its checkpoint
RUN_FILE_PATTERNS = ("eval_*.json", "render_*.gif", "render_*.mp4", "render_*.html", "*.tmp",
                     "p[0-9][0-9]-*")  # the last: the program directories of a static sweep


class StorageError(RuntimeError):
    """Writing results failed (disk full, I/O error); its message is one line and says what
    survived."""


def default_run_dir(cfg: Config) -> str:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return os.path.join(cfg.runs_root, f"{cfg.static.env}-{cfg.static.algo}-{stamp}")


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


def _run_entries(path: str) -> list[str]:
    import fnmatch

    return sorted(n for n in os.listdir(path)
                  if n in RUN_FILES or any(fnmatch.fnmatch(n, p) for p in RUN_FILE_PATTERNS))


def prepare(cfg: Config) -> str:
    """Create the run directory (call it after the config validated, before any compilation).

    Refuses a non-empty existing directory with a one-line ``ConfigError`` unless
    ``cfg.overwrite``; then only an overlap_jax run directory (one holding config.yaml) is
    accepted, and only the files a run writes (``RUN_FILES``) are removed, after the directory
    proved writable. Unwritable locations are refused too.
    """
    import shutil

    path = cfg.run_dir or default_run_dir(cfg)
    if os.path.exists(path) and not os.path.isdir(path):
        raise ConfigError(f"run_dir {path!r} exists and is not a directory")
    if os.path.isdir(path) and os.listdir(path):
        if not cfg.overwrite:
            raise ConfigError(f"run_dir {path!r} already exists and is not empty; choose another "
                              f"run_dir, resume it with resume={path}, or pass overwrite=true")
        if not any(os.path.exists(os.path.join(path, f)) for f in ("config.yaml", "sweep.json")):
            raise ConfigError(f"run_dir {path!r} is not an overlap_jax run directory (no config.yaml "
                              "or sweep.json); refusing to overwrite it")
        check_writable(path)
        for name in _run_entries(path):
            p = os.path.join(path, name)
            shutil.rmtree(p) if os.path.isdir(p) else os.remove(p)
    check_writable(path)
    return path


def _write_atomic(path: str, text: str) -> None:
    """Write ``path`` through a temporary file and a rename: the old content survives a failure
    (``StorageError``)."""
    tmp = path + ".tmp"
    try:
        with open(tmp, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except OSError as e:
        try:
            os.remove(tmp)
        except OSError:
            pass
        raise StorageError(f"could not write {path}: {e.strerror or e}; its previous version is intact") from None


def write_text(path: str, text: str) -> None:
    """Write ``path`` all or nothing (a temporary file renamed into place)."""
    _write_atomic(path, text)


def write_config(run_dir: str, cfg: Config) -> None:
    import yaml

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


def truncate_csv(path: str, last_update: int, first_row: int = 0, end_row: int | None = None) -> int:
    """Drop the lines of a run CSV (metrics.csv, eval.csv) that a resume from a checkpoint after
    ``last_update`` updates of rows [first_row, end_row) recomputes: those rows' lines above
    ``last_update`` and every line of a row from ``end_row`` on (later memory spans); lines of
    rows before ``first_row`` (finished spans) stay. Files without a ``row`` column: every line
    above ``last_update``. Atomic: a temporary file replaces it. Returns the lines dropped."""
    if not os.path.exists(path):
        return 0
    with open(path, newline="") as f:
        lines = f.read().splitlines(keepends=True)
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
    if len(keep) < len(lines):
        try:
            _write_atomic(path, "".join(keep))
        except OSError as e:
            raise StorageError(f"could not rewrite {path}: {e.strerror or e}; it is unchanged") from None
    return len(lines) - len(keep)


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

    def append(self, rows: Sequence[Any], first_update: int, batch_size: int,
               metrics: dict[str, np.ndarray], updates: Sequence[int] | None = None) -> None:
        """``metrics[name]`` has shape [len(rows), K] for updates first_update .. +K-1;
        ``updates`` selects some of the K (default: all). ``rows`` are ``sweep.Row``s, or plain
        seeds (then the row is the seed's index). All or nothing (see ``append_text``)."""
        import io

        from overlap_jax.sweep import as_rows, hp_text

        rows = as_rows(rows)
        k = next(iter(metrics.values())).shape[1]
        updates = range(k) if updates is None else updates
        buf = io.StringIO()
        w = csv.writer(buf)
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
    from importlib import metadata

    out = {"python": platform.python_version()}
    for pkg in ("jax", "jaxlib", "flax", "optax", "distrax", "brax", "mujoco", "mujoco-mjx",
                "playground", "gymnax", "overlap_jax"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    return out


def iqm(x: Sequence[float]) -> float:
    """Interquartile mean (mean of the middle 50%, scipy's trim_mean at 25%)."""
    from scipy.stats import trim_mean

    return float(trim_mean(np.asarray(x, dtype=np.float64), 0.25))


def write_summary(run_dir: str, summary: dict[str, Any]) -> None:
    write_json(os.path.join(run_dir, "summary.json"), summary)


def write_json(path: str, obj: Any) -> None:
    _write_atomic(path, json.dumps(obj, indent=2))


def read_summary(run_dir: str) -> dict[str, Any]:
    with open(os.path.join(run_dir, "summary.json")) as f:
        return json.load(f)


def read_metrics(run_dir: str, filename: str = "metrics.csv"):
    """``metrics.csv`` (or ``eval.csv``) as a pandas DataFrame."""
    import pandas as pd

    return pd.read_csv(os.path.join(run_dir, filename))


def command_line() -> str:
    return " ".join([os.path.basename(sys.executable), "-m", "overlap_jax.train"] + sys.argv[1:])


def cli_exit(body: Callable[[], Any]) -> int:
    """Run a command-line entry point's ``body``: exit code 0, or the error's one line on
    stderr and 2 for a ``ConfigError`` (the user's input) / 1 for a ``StorageError``."""
    try:
        body()
    except ConfigError as e:
        print(f"overlap_jax: error: {e}", file=sys.stderr)
        return 2
    except StorageError as e:
        print(f"overlap_jax: error: {e}", file=sys.stderr)
        return 1
    return 0
