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


def default_run_dir(cfg: Config) -> str:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return os.path.join(cfg.runs_root, f"{cfg.static.env}-{cfg.static.algo}-{stamp}")


def prepare(cfg: Config) -> str:
    """Create the run directory (before any compilation). Refuses a non-empty existing one
    and unwritable locations with a one-line ``ConfigError``."""
    path = cfg.run_dir or default_run_dir(cfg)
    if os.path.exists(path) and not os.path.isdir(path):
        raise ConfigError(f"run_dir {path!r} exists and is not a directory")
    if os.path.isdir(path) and os.listdir(path):
        raise ConfigError(f"run_dir {path!r} already exists and is not empty; choose another run_dir")
    try:
        os.makedirs(path, exist_ok=True)
        probe = os.path.join(path, ".write_test")
        with open(probe, "w") as f:
            f.write("ok")
        os.remove(probe)
    except OSError as e:
        raise ConfigError(f"cannot write to run_dir {path!r}: {e.strerror or e}") from None
    return path


def _write_atomic(path: str, text: str) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def write_config(run_dir: str, cfg: Config) -> None:
    import yaml

    _write_atomic(os.path.join(run_dir, "config.yaml"), yaml.safe_dump(cfg.raw, sort_keys=False))
    _write_atomic(os.path.join(run_dir, "config.json"), json.dumps(to_dict(cfg), indent=2))


class MetricsWriter:
    """Appends per-row, per-update lines to ``metrics.csv``: ``row, seed``, one ``hp_<key>``
    column per swept key (none without a sweep), ``update, env_steps``, then ``names``."""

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
        seeds (then the row is the seed's index)."""
        from overlap_jax.sweep import Row, hp_text

        rows = [r if isinstance(r, Row) else Row(i, int(r), {}) for i, r in enumerate(rows)]
        k = next(iter(metrics.values())).shape[1]
        updates = range(k) if updates is None else updates
        with open(self.path, "a", newline="") as f:
            w = csv.writer(f)
            if self._header:
                w.writerow(["row", "seed"] + [f"hp_{h}" for h in self.hp_keys]
                           + ["update", "env_steps"] + self.columns)
                self._header = False
            cols = [np.asarray(metrics[n]) for n in self.names]
            for i, r in enumerate(rows):
                head = [r.row, r.seed] + [hp_text(r.hyper[h]) for h in self.hp_keys]
                for j in updates:
                    u = first_update + j + 1
                    w.writerow(head + [u, u * batch_size] + [f"{c[i, j]:.7g}" for c in cols])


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
