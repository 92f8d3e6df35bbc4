"""The run-directory format.

    RUN_DIR/
      config.yaml      the resolved configuration (every key, after overrides)
      config.json      the same split into static / hyper, plus seeds
      metrics.csv      one row per (seed, update): seed, update, env_steps, then METRIC_NAMES
      eval.csv         one row per (seed, evaluation): seed, update, env_steps, return_det,
                       return_stoch, length_det, length_stoch (means over eval_episodes episodes)
      summary.json     final return per seed, mean, IQM, throughput, compile time, versions, device
      checkpoints/     orbax checkpoints of the full train state, one directory per update
                       (see ``overlap_jax.checkpoint``)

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
from typing import Any, Sequence

import numpy as np

from overlap_jax.config import Config, ConfigError, to_dict

# What a run directory owns: ``overwrite=true`` removes these and nothing else.
RUN_FILES = ("config.yaml", "config.json", "metrics.csv", "eval.csv", "summary.json", "checkpoints")
CSV_FILES = ("metrics.csv", "eval.csv")  # per-update rows; a resume drops those after its checkpoint
RUN_FILE_PATTERNS = ("eval_*.json", "render_*.gif", "render_*.mp4", "render_*.html", "*.tmp")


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
        if not os.path.exists(os.path.join(path, "config.yaml")):
            raise ConfigError(f"run_dir {path!r} is not an overlap_jax run directory (no config.yaml); "
                              "refusing to overwrite it")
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


def truncate_csv(path: str, last_update: int) -> int:
    """Drop the rows of a run CSV (metrics.csv, eval.csv) whose ``update`` column is above
    ``last_update`` (atomically: a temporary file replaces it). Returns the rows dropped."""
    if not os.path.exists(path):
        return 0
    with open(path, newline="") as f:
        lines = f.read().splitlines(keepends=True)
    if not lines:
        return 0
    col = next(csv.reader([lines[0]])).index("update")
    keep = [lines[0]] + [ln for ln in lines[1:] if int(next(csv.reader([ln]))[col]) <= last_update]
    if len(keep) < len(lines):
        try:
            _write_atomic(path, "".join(keep))
        except OSError as e:
            raise StorageError(f"could not rewrite {path}: {e.strerror or e}; it is unchanged") from None
    return len(lines) - len(keep)


class MetricsWriter:
    """Appends per-seed, per-update rows to ``metrics.csv`` (each chunk all or nothing)."""

    def __init__(self, run_dir: str, names: Sequence[str], filename: str = "metrics.csv"):
        self.path = os.path.join(run_dir, filename)
        self.names = list(names)
        self.columns = list(names)  # CSV header
        self._header = not os.path.exists(self.path)

    def append(self, seeds: Sequence[int], first_update: int, batch_size: int,
               metrics: dict[str, np.ndarray], rows: Sequence[int] | None = None) -> None:
        """``metrics[name]`` has shape [num_seeds, K] for updates first_update .. +K-1; ``rows``
        selects some of the K (default: all). All or nothing (see ``append_text``)."""
        import io

        k = next(iter(metrics.values())).shape[1]
        rows = range(k) if rows is None else rows
        buf = io.StringIO()
        w = csv.writer(buf)
        if self._header:
            w.writerow(["seed", "update", "env_steps"] + self.columns)
        cols = [np.asarray(metrics[n]) for n in self.names]
        for i, seed in enumerate(seeds):
            for j in rows:
                u = first_update + j + 1
                w.writerow([seed, u, u * batch_size] + [f"{c[i, j]:.7g}" for c in cols])
        append_text(self.path, buf.getvalue())
        self._header = False


def eval_rows(metrics: dict[str, np.ndarray], names: Sequence[str]) -> np.ndarray:
    """Indices j of a chunk's updates that carry an evaluation (its values are not NaN)."""
    if not names or names[0] not in metrics:
        return np.zeros(0, int)
    return np.flatnonzero(~np.isnan(np.asarray(metrics[names[0]])[0]))


class EvalWriter(MetricsWriter):
    """Appends the evaluated updates of each chunk to ``eval.csv``."""

    def __init__(self, run_dir: str, names: Sequence[str]):
        super().__init__(run_dir, names, "eval.csv")
        self.columns = [n.removeprefix("eval_") for n in self.names]  # return_det, ...

    def append(self, seeds, first_update, batch_size, metrics, rows=None) -> None:  # type: ignore[override]
        rows = eval_rows(metrics, self.names) if rows is None else rows
        if len(rows):
            super().append(seeds, first_update, batch_size, metrics, rows)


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
    _write_atomic(os.path.join(run_dir, "summary.json"), json.dumps(summary, indent=2))


def read_summary(run_dir: str) -> dict[str, Any]:
    with open(os.path.join(run_dir, "summary.json")) as f:
        return json.load(f)


def read_metrics(run_dir: str, filename: str = "metrics.csv"):
    """``metrics.csv`` (or ``eval.csv``) as a pandas DataFrame."""
    import pandas as pd

    return pd.read_csv(os.path.join(run_dir, filename))


def command_line() -> str:
    return " ".join([os.path.basename(sys.executable), "-m", "overlap_jax.train"] + sys.argv[1:])
